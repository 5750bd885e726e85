"""Every physics input of a dataset's objects is covered: an edit of the catalogue a file
carries, or of a ``--catalogue`` copy, is refused by score, release and info in one line, or
changes the physics sha256 the score records (data/physics_inputs.py)."""

from __future__ import annotations

import hashlib
import json
import shutil

import h5py
import pytest
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.data import h5io
from grasp_bench.data.h5io import read, read_attrs, read_files
from grasp_bench.data.physics_inputs import physics_inputs
from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.scoring.references import oracle_predictions


@pytest.fixture(scope="module")
def made(tiny_dataset, tmp_path_factory):
    """The tiny dataset, its oracle predictions and its first object's name."""
    path, _ = tiny_dataset
    tmp = tmp_path_factory.mktemp("physics_inputs")
    pred = oracle_predictions(path, "test", tmp / "oracle.h5")
    name = read(path)[0]["objects"]["name"][0].decode()
    return path, pred, name


def _edit_manifest(manifest: bytes, name: str, field: str, change) -> bytes:
    data = json.loads(manifest)
    rows = data["objects"] if isinstance(data, dict) else data
    row = next(r for r in rows if r["name"] == name)
    row[field] = change(row.get(field, 0.0))
    return json.dumps(data, indent=1).encode()


def _carried_edit(src, dst, name, field, change):
    """A copy of ``src`` whose carried manifest has ``field`` of ``name`` changed, and the
    root attribute that records the manifest's sha256 changed to match (a thorough edit)."""
    shutil.copy(src, dst)
    files = read_files(dst)
    files["manifest.json"] = _edit_manifest(files["manifest.json"], name, field, change)
    with h5py.File(dst, "a") as f:
        del f[h5io.FILES_GROUP]
        h5io._write_files(f, files)
        f.attrs["catalogue_manifest_sha256"] = hashlib.sha256(files["manifest.json"]).hexdigest()
    return dst


def _one_line_refusal(result, *needles):
    assert result.exit_code == 2, result.output
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    for n in needles:
        assert n in result.stderr, result.stderr


@pytest.mark.parametrize("field,change,needle", [
    ("friction", lambda v: 0.05, "friction"),
    ("mass", lambda v: v * 20, "mass"),
    ("rolling_friction", lambda v: float("nan"), "finite"),
    ("center_mass", lambda v: [v[0], v[1], v[2] + 0.01], None),
])
def test_an_edited_carried_catalogue_is_refused_or_changes_the_recorded_hash(
        made, tmp_path, field, change, needle):
    path, pred, name = made
    edited = _carried_edit(path, tmp_path / "edited.h5", name, field, change)
    runner = CliRunner()
    score = runner.invoke(main, ["score", str(pred), "--dataset", str(edited), "--top-k", "1"])
    release = runner.invoke(main, ["release", str(edited), "--out-dir", str(tmp_path / "rel")])
    info = runner.invoke(main, ["info", str(edited), "--json"])
    if needle is not None:
        for r in (score, release, info):
            _one_line_refusal(r, name, needle)
        assert not (tmp_path / "rel").exists() or not any((tmp_path / "rel").iterdir())
    else:  # not a hashed field: accepted, but the recorded physics hash moves
        assert info.exit_code == 0, info.output
        edited_hash = json.loads(info.output)["provenance"]["physics_sha256"]
        first = json.loads(runner.invoke(main, ["info", str(path), "--json"]).output)
        assert first["provenance"]["physics_sha256"] != edited_hash
        assert first["provenance"]["content_hash"] == json.loads(info.output)[
            "provenance"]["content_hash"]


def test_a_flipped_carried_mesh_byte_is_refused_by_info_and_release(made, tmp_path):
    path, _, _ = made
    changed = tmp_path / "changed.h5"
    shutil.copy(path, changed)
    with h5py.File(changed, "a") as f:
        blob = f[f"{h5io.FILES_GROUP}/bytes"][()]
        blob[-1] ^= 1
        f[f"{h5io.FILES_GROUP}/bytes"][...] = blob
    runner = CliRunner()
    for args in (["info", str(changed)], ["release", str(changed), "--out-dir",
                                          str(tmp_path / "rel")]):
        _one_line_refusal(runner.invoke(main, args), "manifest does not record")


@pytest.fixture()
def copy(catalogue, tmp_path):
    mine = tmp_path / "mine"
    shutil.copytree(catalogue.root, mine)
    return mine


def _edit_copy(mine, name, field, change):
    m = mine / "manifest.json"
    m.write_bytes(_edit_manifest(m.read_bytes(), name, field, change))


@pytest.mark.parametrize("field,change,needle", [
    ("friction", lambda v: 0.05, "friction"),
    ("mass", lambda v: v * 20, "mass"),
    ("spinning_friction", lambda v: -1.0, ">= 0"),
    ("extents", lambda v: [0.0, v[1], v[2]], "> 0"),
])
def test_an_edited_catalogue_copy_is_refused_by_score(made, copy, field, change, needle):
    path, pred, name = made
    _edit_copy(copy, name, field, change)
    r = CliRunner().invoke(main, ["score", str(pred), "--dataset", str(path), "--top-k", "1",
                                  "--catalogue", str(copy)])
    _one_line_refusal(r, name, needle)


def test_a_replaced_collision_file_is_refused_even_with_its_manifest_changed(made, copy):
    path, pred, name = made
    obj = copy / "collision" / f"{name}.obj"
    runner = CliRunner()
    obj.write_bytes(obj.read_bytes() + b"v 0 0 0.5\n")  # a changed shape, manifest as it was
    _one_line_refusal(runner.invoke(main, ["score", str(pred), "--dataset", str(path),
                                           "--top-k", "1", "--catalogue", str(copy)]),
                      "not the file the catalogue's manifest records")
    obj.write_bytes(b"o nan\nv nan nan nan\nv 0 0 0\nv 0 1 0\nf 1 2 3\n")
    _edit_copy(copy, name, "collision_sha256", lambda v: hashlib.sha256(
        obj.read_bytes()).hexdigest())
    _one_line_refusal(runner.invoke(main, ["score", str(pred), "--dataset", str(path),
                                           "--top-k", "1", "--catalogue", str(copy)]),
                      "not a finite number")


def test_unhashed_fields_move_the_physics_hash_and_the_score_records_it(made, copy, catalogue):
    path, pred, name = made
    objects = read(path)[0]["objects"]
    first = physics_inputs(catalogue, objects)
    for field, change in (("rolling_friction", lambda v: v + 0.01),
                          ("center_mass", lambda v: [v[0] + 0.001, v[1], v[2]]),
                          ("shell", lambda v: 0.002)):
        _edit_copy(copy, name, field, change)
        moved = physics_inputs(Catalogue.load(copy), objects)
        assert moved["physics_sha256"] != first["physics_sha256"], field
        first = moved
    r = CliRunner().invoke(main, ["score", str(pred), "--dataset", str(path), "--top-k", "1",
                                  "--json"])
    assert r.exit_code == 0, r.output
    recorded = json.loads(r.output)
    carried = physics_inputs(Catalogue.load(catalogue.root), objects)
    assert recorded["catalogue_manifest_sha256"] == read_attrs(path)[
        "catalogue_manifest_sha256"]
    assert recorded["physics_sha256"] == carried["physics_sha256"]
