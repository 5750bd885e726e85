"""Mesh repair: each defect a scanner leaves, made by hand, repaired without moving the
surface (or remeshed within the tolerance), and what cannot be repaired refused once with its
true defect."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.errors import BadMeshError
from grasp_bench.objects import meshes
from grasp_bench.objects.repair import REMESH_TOLERANCE, defects, hausdorff, repair


def _merged(*parts: trimesh.Trimesh) -> trimesh.Trimesh:
    m = trimesh.util.concatenate(list(parts))
    m = trimesh.Trimesh(m.vertices, m.faces, process=False)
    m.merge_vertices()
    return m


def _cube(at=(0.0, 0.0, 0.0), size=0.05) -> trimesh.Trimesh:
    c = trimesh.creation.box((size,) * 3)
    c.apply_translation(at)
    return c


def edge_pinch():
    """Two cubes sharing one edge: four faces on it, no hole."""
    return _merged(_cube(), _cube((0.05, 0.05, 0.0)))


def vertex_pinch():
    """Two cubes sharing one corner: every edge has two faces, the vertex is not manifold."""
    return _merged(_cube(), _cube((0.05, 0.05, 0.05)))


def holed():
    s = trimesh.creation.icosphere(3, 0.04)
    keep = s.triangles_center[:, 2] < 0.035  # a cap cut off
    return trimesh.Trimesh(s.vertices, s.faces[keep], process=False)


def flipped():
    b = trimesh.creation.box((0.05, 0.03, 0.02))
    f = b.faces.copy()
    f[:3] = f[:3, ::-1]
    return trimesh.Trimesh(b.vertices, f, process=False)


def duplicated():
    c = trimesh.creation.cylinder(0.03, 0.1)
    return trimesh.Trimesh(c.vertices, np.vstack([c.faces, c.faces[:10]]), process=False)


def unwelded_inside_out():
    """As STL files store a box: every triangle with its own vertices, all wound inwards."""
    b = trimesh.creation.box((0.1, 0.1, 0.1))
    return trimesh.Trimesh(b.vertices[b.faces].reshape(-1, 3),
                           np.arange(len(b.faces) * 3).reshape(-1, 3)[:, ::-1], process=False)


def with_debris():
    flap = trimesh.Trimesh([[0.1, 0, 0], [0.11, 0, 0], [0.1, 0.01, 0]], [[0, 1, 2]])
    return trimesh.Trimesh(*_parts(_cube(), flap), process=False)


def _parts(*ms):
    m = trimesh.util.concatenate(list(ms))
    return m.vertices, m.faces


def soup():
    """A sphere's triangles, each with its own slightly moved vertices: nothing to weld."""
    s = trimesh.creation.icosphere(3, 0.04)
    tri = s.triangles + np.random.default_rng(0).normal(0, 1e-4, s.triangles.shape)
    return trimesh.Trimesh(tri.reshape(-1, 3), np.arange(tri.size // 3).reshape(-1, 3),
                           process=False)


CASES = {
    # name: (mesh, the defect found, a step taken, the volume it must keep)
    "edge_pinch": (edge_pinch, "1 non-manifold edges", "split", 2 * 0.05**3),
    "vertex_pinch": (vertex_pinch, "no surface defects", "split", 2 * 0.05**3),
    "holed": (holed, "open edges", "filled", None),
    "flipped": (flipped, "no surface defects", "fixed the winding", 0.05 * 0.03 * 0.02),
    "duplicated": (duplicated, "10 duplicate faces", "dropped degenerate and duplicate",
                   None),
    "unwelded_inside_out": (unwelded_inside_out, "no surface defects", "fixed the winding",
                            1e-3),
    "with_debris": (with_debris, "3 open edges", "dropped 1 loose pieces", 0.05**3),
    "soup": (soup, "open edges", "remeshed", None),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_defect_is_repaired_into_a_solid(name):
    make, found, step, volume = CASES[name]
    mesh = make()
    r = repair(mesh)
    meshes.validate(r.mesh)
    meshes.trimesh_to_manifold(r.mesh)  # a closed manifold for the convex decomposition
    assert found in r.found.describe(), r.found.describe()
    assert any(step in s for s in r.steps), r.steps
    if volume is not None:
        assert r.mesh.volume == pytest.approx(volume, rel=1e-6)
    limit = REMESH_TOLERANCE * float(np.linalg.norm(mesh.extents))
    if "filled" in " ".join(r.steps):  # a cap spans its hole: its distance is reported
        assert r.hausdorff > 0
        assert r.hausdorff == pytest.approx(hausdorff(r.mesh, mesh, one_way=True))
    else:
        assert r.hausdorff <= limit and hausdorff(r.mesh, mesh, one_way=True) <= limit


def test_split_moves_no_vertex_and_the_remesh_stays_close():
    mesh = edge_pinch()
    r = repair(mesh)
    assert {tuple(v) for v in r.mesh.vertices} == {tuple(v) for v in mesh.vertices}
    s = soup()
    remeshed = repair(s)
    assert remeshed.remeshed and 0 < remeshed.hausdorff < 0.001  # 80 mm ball, < 1 mm off


def test_a_surface_that_encloses_nothing_is_refused_with_its_defect():
    sheet = trimesh.creation.box((0.1, 0.1, 0.02))
    sheet.update_faces(sheet.face_normals[:, 2] > 0.5)  # the top face alone
    assert defects(sheet).open_edges == 4
    with pytest.raises(BadMeshError) as err:
        meshes.validate(repair(sheet).mesh)
    assert "zero volume" in str(err.value) or "encloses nothing" in str(err.value)


def test_import_repairs_a_pinched_scan_and_refuses_once(tmp_path):
    folder = tmp_path / "scans"
    folder.mkdir()
    edge_pinch().export(folder / "pinched.stl")
    holed().export(folder / "holed.obj")
    sheet = trimesh.creation.box((0.1, 0.1, 0.02))
    sheet.update_faces(sheet.face_normals[:, 2] > 0.5)
    sheet.export(folder / "sheet.obj")
    (folder / "manifest.toml").write_text(
        "".join(f'[[objects]]\nfile = "{f}"\nclass = "box"\n' for f in
                ("pinched.stl", "holed.obj", "sheet.obj")))
    r = CliRunner().invoke(main, ["objects", "import", str(folder), "--out-dir",
                                  str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    assert "imported 2 mesh(es)" in r.stdout
    assert r.stderr.count("sheet.obj") == 1, r.stderr  # refused once, with its defect
    assert "4 open edges" in r.stderr, r.stderr
    row = next(line for line in r.stdout.splitlines() if line.startswith("pinched.stl"))
    assert "split 2 non-manifold vertices" in row, r.stdout  # the import table's repairs


def test_a_textured_file_s_seams_are_not_holes(tmp_path):
    """An OBJ whose vertices are split along texture seams (each face its own corners, each
    with its own uv): merged by position alone, no hole is found or capped."""
    ball = trimesh.creation.icosphere(2, 0.04)
    corners = ball.vertices[ball.faces].reshape(-1, 3)
    uv = np.random.default_rng(0).random((len(corners), 2))
    seamed = trimesh.Trimesh(corners, np.arange(len(corners)).reshape(-1, 3), process=False,
                             visual=trimesh.visual.TextureVisuals(uv=uv))
    seamed.export(tmp_path / "ball.obj")
    loaded = meshes.load_mesh_file(tmp_path / "ball.obj")
    r = repair(loaded)
    assert r.found.open_edges == 0 and r.steps == (), (r.found, r.steps)
    meshes.validate(r.mesh)
