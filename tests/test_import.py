"""Importing a lab's own meshes: good ones in, each broken one reported in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.errors import BadMeshError, ConfigError
from grasp_bench.objects import meshes
from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.objects.importing import import_meshes, read_import_manifest


@pytest.fixture()
def mixed_folder(tmp_path):
    """Two good meshes (one in millimetres, one as an unwelded STL) and four broken files."""
    folder = tmp_path / "scans"
    folder.mkdir()
    box = trimesh.creation.box((0.12, 0.08, 0.05))
    box.apply_transform(trimesh.transformations.rotation_matrix(0.7, (1, 1, 0)))
    box.export(folder / "box.stl")
    ball = trimesh.creation.icosphere(subdivisions=3, radius=35.0)  # millimetres
    ball.export(folder / "ball.ply")
    (folder / "empty.obj").write_bytes(b"")
    nan = trimesh.creation.box((0.1, 0.1, 0.1))
    lines = [f"v {x} {y} {z}" for x, y, z in nan.vertices]
    lines[3] = "v nan 0.05 0.05"
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in nan.faces]
    (folder / "nan.obj").write_text("\n".join(lines) + "\n")
    # A closed tetrahedron whose four corners lie in one plane: watertight, no volume.
    flat = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]],
                           [[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]], process=False)
    flat.export(folder / "flat.obj")
    shell = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    shell.update_faces(shell.triangles_center[:, 2] > 0)  # a hemisphere: one big open rim
    shell.export(folder / "shell.obj")
    rows = [("box.stl", "box", ""), ("ball.ply", "ball", "scale = 0.001"),
            ("empty.obj", "box", ""), ("nan.obj", "box", ""), ("flat.obj", "box", ""),
            ("shell.obj", "bowl", "")]
    toml = "".join(f'[[objects]]\nfile = "{f}"\nclass = "{c}"\n{extra}\n' for f, c, extra in rows)
    (folder / "manifest.toml").write_text(toml)
    return folder


def test_import_keeps_good_meshes_and_reports_broken(mixed_folder, tmp_path):
    report = import_meshes(mixed_folder, tmp_path / "out")
    names = [e.name for e in report.catalogue.entries]
    assert names == ["box", "ball"]
    reasons = dict(report.failures)
    assert set(reasons) == {"empty.obj", "nan.obj", "flat.obj", "shell.obj"}
    assert "empty file" in reasons["empty.obj"]
    assert "NaN" in reasons["nan.obj"]
    assert "zero volume" in reasons["flat.obj"]
    assert "open" in reasons["shell.obj"]
    for reason in reasons.values():
        assert "\n" not in reason

    cat = Catalogue.load(tmp_path / "out")
    assert cat.verify() == []
    ball = cat.mesh("ball")
    assert ball.extents == pytest.approx([0.07, 0.07, 0.07], rel=0.02)  # mm became metres
    box = cat.mesh("box")
    # The tilted box was put down on its largest face, centred, on z = 0.
    assert sorted(box.extents) == pytest.approx([0.05, 0.08, 0.12], abs=1e-4)
    assert box.extents[2] == pytest.approx(0.05, abs=1e-4)
    assert box.bounds[0, 2] == 0.0
    assert np.allclose(box.center_mass[:2], 0, atol=1e-5)
    assert meshes.support_margin(box) > 0.02
    assert cat.entry("box").mass == pytest.approx(0.12 * 0.08 * 0.05 * 300.0, rel=1e-3)


def test_import_cli_one_line_per_broken_file(mixed_folder, tmp_path):
    result = CliRunner().invoke(main, ["objects", "import", str(mixed_folder),
                                       "--out-dir", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    refused = [line for line in result.stderr.splitlines() if line.startswith("refused ")]
    assert len(refused) == 4 and len(result.stderr.splitlines()) == 4  # each said once
    assert "Traceback" not in result.output
    assert "imported 2 mesh(es)" in result.stdout
    table = result.stdout.splitlines()
    assert table[0].split()[:3] == ["file", "object", "class"]
    assert [line.split()[1] for line in table[1:3]] == ["box", "ball"]
    listing = CliRunner().invoke(main, ["objects", "list", "--catalogue",
                                        str(tmp_path / "out"), "--json"])
    assert [r["name"] for r in json.loads(listing.stdout)] == ["box", "ball"]


def test_labels_report_on_a_set_the_catalogue_lacks_is_refused(mixed_folder, tmp_path):
    """An imported catalogue holds only the set "imported": the default --set catalogue
    selects nothing, which is an error naming the sets there, not a report of nan."""
    out = tmp_path / "out"
    CliRunner().invoke(main, ["objects", "import", str(mixed_folder), "--out-dir", str(out)])
    r = CliRunner().invoke(main, ["labels", "report", "--catalogue", str(out),
                                  "--out-dir", str(tmp_path / "report")])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1, r.output
    assert "no objects of set 'catalogue'" in r.stderr and "imported" in r.stderr
    assert not (tmp_path / "report").exists()
    r = CliRunner().invoke(main, ["labels", "report", "--catalogue", str(out), "--top", "0",
                                  "--spread", "0", "--set", "imported",
                                  "--out-dir", str(tmp_path / "report")])
    assert r.exit_code == 2 and "try no grasps" in r.stderr


def test_import_without_manifest_is_a_clear_error(tmp_path):
    (tmp_path / "a.stl").write_bytes(b"")
    with pytest.raises(ConfigError, match="missing import manifest"):
        import_meshes(tmp_path, tmp_path / "out")
    result = CliRunner().invoke(main, ["objects", "import", str(tmp_path), "--out-dir",
                                       str(tmp_path / "o")])
    assert result.exit_code == 2
    assert result.stderr.startswith("error: ") and len(result.stderr.splitlines()) == 1


def test_import_manifest_with_unknown_class(tmp_path):
    (tmp_path / "manifest.toml").write_text('[[objects]]\nfile = "a.stl"\nclass = "spoon"\n')
    with pytest.raises(ConfigError, match="unknown class 'spoon'; valid classes are: bowl"):
        import_meshes(tmp_path, tmp_path / "out")


def test_import_never_overwrites_a_catalogue(mixed_folder, tmp_path):
    out = tmp_path / "out"
    import_meshes(mixed_folder, out)
    before = sorted(p.name for p in (out / "meshes").iterdir())
    with pytest.raises(ConfigError, match="already holds a catalogue"):
        import_meshes(mixed_folder, out)
    assert sorted(p.name for p in (out / "meshes").iterdir()) == before


def test_import_names_cannot_escape_the_folder(tmp_path):
    (tmp_path / "manifest.toml").write_text(
        '[[objects]]\nfile = "a.stl"\nclass = "box"\nname = "../../escaped"\n')
    with pytest.raises(ConfigError, match="not allowed"):
        import_meshes(tmp_path, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("file", ["../outside/x.stl", "/abs/x.stl", "sub/../../x.stl",
                                  "link/x.stl"])
def test_import_files_cannot_lie_outside_the_folder(tmp_path, file):
    """A row's file outside the folder (a parent, an absolute path, a link out of it) is
    refused in one line with nothing written."""
    outside = tmp_path / "outside"
    outside.mkdir()
    trimesh.creation.box((0.05, 0.05, 0.05)).export(outside / "x.stl")
    folder = tmp_path / "meshes"
    folder.mkdir()
    (folder / "link").symlink_to(outside, target_is_directory=True)
    (folder / "manifest.toml").write_text(f'[[objects]]\nfile = "{file}"\nclass = "box"\n')
    r = CliRunner().invoke(main, ["objects", "import", str(folder), "--out-dir",
                                  str(tmp_path / "out")])
    assert r.exit_code == 2 and "lies outside" in r.output and r.output.count("\n") == 1, \
        r.output
    assert not (tmp_path / "out").exists()


def test_import_with_nothing_usable_writes_nothing(tmp_path):
    (tmp_path / "empty.obj").write_bytes(b"")
    (tmp_path / "manifest.toml").write_text('[[objects]]\nfile = "empty.obj"\nclass = "box"\n')
    report = import_meshes(tmp_path, tmp_path / "out")
    assert len(report.failures) == 1 and not (tmp_path / "out").exists()


def _bottle():
    """A bottle standing along the file's +z: a body and a neck, taller than wide."""
    body = trimesh.creation.cylinder(radius=0.035, height=0.18, sections=48)
    neck = trimesh.creation.cylinder(radius=0.012, height=0.06, sections=32)
    neck.apply_translation((0, 0, 0.12))
    return trimesh.boolean.union([body, neck], engine="manifold")


@pytest.mark.parametrize("pose,standing", [("as-is", True), ("stable", False)])
def test_a_bottle_stored_standing_stays_standing_as_is(tmp_path, pose, standing):
    folder = tmp_path / "scans"
    folder.mkdir()
    _bottle().export(folder / "bottle.stl")
    (folder / "manifest.toml").write_text(
        f'pose = "{pose}"\n[[objects]]\nfile = "bottle.stl"\nclass = "vertical_cylinder"\n'
        'mass = 0.25\n')
    r = CliRunner().invoke(main, ["objects", "import", str(folder), "--out-dir",
                                  str(tmp_path / "out"), "--json"])
    assert r.exit_code == 0, r.output
    entry = Catalogue.load(tmp_path / "out").entries[0]
    tall = entry.extents[2] > max(entry.extents[:2])
    assert tall == standing, entry.extents
    assert entry.mass == pytest.approx(0.25, rel=1e-3)  # the manifest's mass, not a density's
    turned = json.loads(r.stdout)["up_axis_turned"]
    assert (turned == []) == standing and all(t["degrees"] > 10 for t in turned)


def test_a_y_up_bottle_stands_when_its_up_axis_is_given(tmp_path):
    """OBJ files are often y-up: ``up = "y"`` turns the file's +y onto +z before the pose."""
    folder = tmp_path / "scans"
    folder.mkdir()
    lying = _bottle()
    lying.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)))
    assert lying.extents[1] > 2 * lying.extents[2]  # its file stands it along +y
    lying.export(folder / "bottle.obj")
    for up, standing in (("y", True), ("z", False)):
        (folder / "manifest.toml").write_text(
            f'up = "{up}"\n[[objects]]\nfile = "bottle.obj"\nclass = "vertical_object"\n')
        report = import_meshes(folder, tmp_path / f"out-{up}")
        e = report.catalogue.entries[0]
        assert (e.extents[2] > max(e.extents[:2])) == standing, (up, e.extents)
        assert report.turned == ()  # as-is: nothing turned beyond what the manifest said


def test_a_hollow_object_has_its_mass_in_its_walls(tmp_path):
    """``shell``: a sphere scanned as one surface, hollowed to 3 mm walls, has a hollow
    sphere's inertia (2/5 m (R^5 - r^5) / (R^3 - r^3)), its mass the manifest's."""
    from grasp_bench.objects.mass import mass_properties, mesh_inertia

    big, t = 0.04, 0.003
    ball = trimesh.creation.icosphere(subdivisions=4, radius=big)
    vol, com, _ = mass_properties(ball, t)
    inner = big - t
    assert vol == pytest.approx(4 / 3 * np.pi * (big**3 - inner**3), rel=0.01)
    assert np.abs(com).max() < 1e-6
    hollow = 0.4 * 0.1 * (big**5 - inner**5) / (big**3 - inner**3)
    moments, _ = mesh_inertia(ball, 0.1, t)
    assert moments == pytest.approx(np.full(3, hollow), rel=0.01)
    assert mesh_inertia(ball, 0.1)[0].max() < 0.75 * hollow  # a solid one's: 2/5 m R^2
    with pytest.raises(BadMeshError, match="thicker than the object allows"):
        mass_properties(ball, 2.5 * big)

    folder = tmp_path / "scans"
    folder.mkdir()
    ball.export(folder / "ball.stl")
    (folder / "manifest.toml").write_text(
        '[[objects]]\nfile = "ball.stl"\nclass = "ball"\nmass = 0.1\nshell = 0.003\n')
    e = import_meshes(folder, tmp_path / "out").catalogue.entries[0]
    assert e.shell == 0.003 and e.mass == pytest.approx(0.1, rel=1e-3)
    assert json.loads((tmp_path / "out" / "manifest.json").read_text())["objects"][0][
        "shell"] == 0.003
    assert e.density == pytest.approx(0.1 / vol, rel=0.02)  # the walls' density
    solid = Catalogue.load(None).entries[0].to_json()
    assert "shell" not in solid  # solid objects' rows are as before


def test_pose_and_mass_are_checked_in_the_manifest(tmp_path):
    for text, word in (('pose = "upright"\n', "pose"),
                       ('up = "w"\n', "up"),
                       ('[[objects]]\nfile = "a.stl"\nclass = "box"\nshell = -1\n', "shell"),
                       ('[[objects]]\nfile = "a.stl"\nclass = "box"\nmass = 1\ndensity = 2\n',
                        "both density and mass"),
                       ('colour = "red"\n', "unknown top-level")):
        (tmp_path / "manifest.toml").write_text(
            text + ('[[objects]]\nfile = "a.stl"\nclass = "box"\n' if "objects" not in text
                    else ""))
        with pytest.raises(ConfigError, match=word):
            read_import_manifest(tmp_path / "manifest.toml")


def test_import_into_an_existing_catalogue_adds_and_refuses_clashes(mixed_folder, tmp_path,
                                                                    catalogue):
    import shutil

    mine = tmp_path / "mine"
    shutil.copytree(catalogue.root, mine)
    before = len(Catalogue.load(mine))
    r = CliRunner().invoke(main, ["objects", "import", str(mixed_folder), "--into", str(mine),
                                  "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["imported"] == ["box", "ball"]
    grown = Catalogue.load(mine)
    assert len(grown) == before + 2 and grown.entry("box").set == "imported"
    assert grown.entry("mug_01").sha256 == catalogue.entry("mug_01").sha256
    assert grown.meta["imports"][0]["objects"] == ["box", "ball"]
    again = CliRunner().invoke(main, ["objects", "import", str(mixed_folder), "--into",
                                      str(mine)])
    assert again.exit_code == 2 and "already holds an object called 'box'" in again.stderr
    assert len(Catalogue.load(mine)) == before + 2
    committed = CliRunner().invoke(main, ["objects", "import", str(mixed_folder), "--into",
                                          str(catalogue.root)])
    assert committed.exit_code == 2 and "copy it first" in committed.stderr


def test_a_dataset_from_an_extended_catalogue_is_scored_and_verified_without_it(
        tmp_path, catalogue):
    """The dataset carries its objects' catalogue files and records the catalogue (path and
    manifest sha256): score and verify need only the file, also once the catalogue has
    gone; a file without them names the catalogue, one whose carried files were changed is
    refused."""
    import dataclasses
    import shutil

    import h5py

    from grasp_bench.data.generate import generate
    from grasp_bench.data.h5io import read, read_attrs, read_files
    from grasp_bench.data.recipe import load_generate_config
    from grasp_bench.scoring.references import oracle_predictions

    mine = tmp_path / "mine"
    shutil.copytree(catalogue.root, mine)
    scans = tmp_path / "scans"
    scans.mkdir()
    trimesh.creation.box((0.09, 0.06, 0.05)).export(scans / "crate.stl")
    (scans / "manifest.toml").write_text(
        '[[objects]]\nfile = "crate.stl"\nclass = "box"\nname = "aaa_crate"\n')
    assert CliRunner().invoke(main, ["objects", "import", str(scans), "--into",
                                     str(mine)]).exit_code == 0
    cfg = dataclasses.replace(load_generate_config("tiny"), objects="all")
    path, _ = generate(Catalogue.load(mine), cfg, tmp_path / "data")
    attrs = read_attrs(path)
    assert attrs["catalogue"] == "folder:mine" and len(attrs["catalogue_manifest_sha256"])
    assert str(tmp_path) not in json.dumps({k: str(v) for k, v in attrs.items()})  # no path
    names = read(path)[0]["objects"]["name"].astype(str)
    assert "aaa_crate" in names  # an imported object
    carried = read_files(path)
    assert carried["manifest.json"] == (mine / "manifest.json").read_bytes()
    assert sorted(carried) == sorted(["manifest.json"] + [f"meshes/{n}.ply" for n in names]
                                     + [f"collision/{n}.obj" for n in names])
    pred = oracle_predictions(path, "test", tmp_path / "oracle.h5")
    shutil.move(mine, tmp_path / "moved")  # the catalogue has gone: the file is enough
    score = CliRunner().invoke(main, ["score", str(pred), "--dataset", str(path), "--top-k",
                                      "1"])
    assert score.exit_code == 0 and "physics" in score.output, score.output
    verify = CliRunner().invoke(main, ["verify", str(path), "--samples", "2"])
    assert verify.exit_code == 0 and "regenerate identically" in verify.output, verify.output

    bare = tmp_path / "bare.h5"
    shutil.copy(path, bare)
    with h5py.File(bare, "a") as f:
        del f["catalogue"]
    gone = CliRunner().invoke(main, ["verify", str(bare), "--samples", "1"])
    assert gone.exit_code == 2 and "catalogue folder 'mine'" in gone.stderr, gone.output
    assert "pass --catalogue" in gone.stderr
    back = CliRunner().invoke(main, ["verify", str(bare), "--samples", "1", "--catalogue",
                                     str(tmp_path / "moved")])
    assert back.exit_code == 0, back.output

    changed = tmp_path / "changed.h5"
    shutil.copy(path, changed)
    with h5py.File(changed, "a") as f:
        blob = f["catalogue/bytes"][()]
        blob[-1] ^= 1  # the last byte of the last file (a mesh)
        f["catalogue/bytes"][...] = blob
    refused = CliRunner().invoke(main, ["score", str(pred), "--dataset", str(changed),
                                        "--top-k", "1"])
    assert refused.exit_code == 2 and "which its manifest does not record" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1


@pytest.mark.heavy
def test_import_with_two_workers_gives_the_same_catalogue(mixed_folder, tmp_path):
    one = import_meshes(mixed_folder, tmp_path / "one")
    two = import_meshes(mixed_folder, tmp_path / "two", workers=2)
    assert [(e.name, e.sha256, e.collision_sha256) for e in one.catalogue.entries] == [
        (e.name, e.sha256, e.collision_sha256) for e in two.catalogue.entries]
    assert one.failures == two.failures and one.repairs == two.repairs


def test_a_track_of_imported_objects_alone(tmp_path, catalogue):
    """objects = "imported" (the real-scans track's setting) makes a dataset of the imported
    objects only, every cloud test under the all-test split; on a catalogue with none it is
    refused in one line that says how to import, before any work folder is made."""
    import dataclasses

    from grasp_bench.data.generate import generate
    from grasp_bench.data.h5io import read
    from grasp_bench.data.recipe import load_generate_config

    scans = tmp_path / "scans"
    scans.mkdir()
    trimesh.creation.box((0.09, 0.06, 0.05)).export(scans / "crate.stl")
    (scans / "manifest.toml").write_text(
        '[[objects]]\nfile = "crate.stl"\nclass = "box"\nname = "crate"\n')
    mine = tmp_path / "mine"
    assert CliRunner().invoke(main, ["objects", "import", str(scans), "--out-dir",
                                     str(mine)]).exit_code == 0
    cfg = dataclasses.replace(load_generate_config("tiny"), objects="imported",
                              splits="all-test", per_class=2, grasping_per_class=0)
    path, _ = generate(Catalogue.load(mine), cfg, tmp_path / "data")
    arrays = read(path)[0]
    assert set(arrays["objects"]["name"].astype(str)) == {"crate"}
    assert set(arrays["objects"]["set"].astype(str)) == {"imported"}
    assert set(arrays["clouds"]["split"].astype(str)) == {"test"}
    with pytest.raises(ConfigError, match=r"no objects of set 'imported'.*objects import"):
        generate(catalogue, cfg, tmp_path / "none")
    assert not (tmp_path / "none").exists()
