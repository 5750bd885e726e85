"""Mesh-level geometry: canonical frame, validation and repair, support, decomposition."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grasp_bench.errors import BadMeshError
from grasp_bench.files import write_atomic
from grasp_bench.objects import meshes


def test_canonicalise_puts_com_on_axis_and_base_on_table():
    box = trimesh.creation.box((0.1, 0.05, 0.02))
    box.apply_translation((0.3, -0.2, 0.5))
    out = meshes.canonicalise(box)
    assert out.bounds[0, 2] == 0.0
    assert np.allclose(out.center_mass[:2], 0.0, atol=2e-6)
    # Snapped to the 1 µm grid.
    assert np.allclose(out.vertices / meshes.QUANTUM, np.round(out.vertices / meshes.QUANTUM))


def test_canonicalise_is_deterministic_bytes():
    a = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    b = a.copy()
    b.apply_translation((1.0, 2.0, 3.0))
    assert meshes.mesh_bytes(meshes.canonicalise(a)) == meshes.mesh_bytes(meshes.canonicalise(b))


def test_validate_accepts_a_box_and_refuses_broken_meshes():
    meshes.validate(trimesh.creation.box((0.1, 0.1, 0.1)))
    open_box = trimesh.creation.box((0.1, 0.1, 0.1))
    open_box.update_faces(np.arange(len(open_box.faces)) > 1)
    with pytest.raises(BadMeshError, match="open"):
        meshes.validate(open_box)
    nan = trimesh.creation.box((0.1, 0.1, 0.1))
    nan.vertices[0, 0] = np.nan
    with pytest.raises(BadMeshError, match="NaN"):
        meshes.validate(nan)
    with pytest.raises(BadMeshError, match="empty"):
        meshes.validate(trimesh.Trimesh())


def test_support_margin_signs():
    box = meshes.canonicalise(trimesh.creation.box((0.1, 0.06, 0.02)))
    assert meshes.support_margin(box) == pytest.approx(0.03, abs=1e-5)
    # A tall thin box leaning over its edge: the centre of mass falls outside the base.
    lean = trimesh.Trimesh([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0.01, 0.01, 0],
                            [0.05, 0, 0.1], [0.06, 0, 0.1], [0.05, 0.01, 0.1], [0.06, 0.01, 0.1]],
                           process=False).convex_hull
    lean.vertices[:, 2] -= lean.vertices[:, 2].min()
    assert meshes.support_margin(lean) < -0.005
    # A sphere touches at a point: neutral, margin about zero.
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    ball.apply_translation((0, 0, 0.03 - ball.vertices[:, 2].max() + 0.0))
    ball.vertices[:, 2] -= ball.vertices[:, 2].min()
    assert meshes.support_margin(ball) == pytest.approx(0.0, abs=1e-6)


def test_convex_pieces_keep_the_mug_open(mug_solid):
    single = mug_solid.hull().volume() / mug_solid.volume()
    pieces = meshes.convex_pieces(mug_solid)
    assert single > 3.0
    assert len(pieces.pieces) > 4
    assert 1.0 <= pieces.excess_ratio < 1.5
    # Every piece is convex and closed.
    for v, f in pieces.pieces:
        piece = trimesh.Trimesh(v, f, process=False)
        assert piece.is_watertight
        assert piece.volume == pytest.approx(piece.convex_hull.volume, rel=1e-6)
    # The cup's inside stays free: its centre, 5 cm up, lies in no piece.
    inside = np.array([[0.0, 0.0, 0.05]])
    for v, f in pieces.pieces:
        assert not trimesh.Trimesh(v, f).contains(inside)[0]


def test_convex_shape_stays_one_piece():
    import manifold3d as m3

    cube = m3.Manifold.cube((0.1, 0.05, 0.02))
    pieces = meshes.convex_pieces(cube)
    assert len(pieces.pieces) == 1
    assert pieces.excess_ratio == pytest.approx(1.0)


def test_collision_obj_loads_in_pybullet_as_compound(tmp_path, mug_solid):
    import pybullet as p

    pieces = meshes.convex_pieces(mug_solid)
    path = tmp_path / "mug.obj"
    write_atomic(path, meshes.collision_obj_text(pieces))
    client = p.connect(p.DIRECT)
    try:
        shape = p.createCollisionShape(p.GEOM_MESH, fileName=str(path), physicsClientId=client)
        assert shape >= 0
        body = p.createMultiBody(0.2, shape, physicsClientId=client)
        assert len(p.getCollisionShapeData(body, -1, physicsClientId=client)) == len(
            pieces.pieces)
    finally:
        p.disconnect(client)


def test_load_mesh_file_reasons(tmp_path):
    empty = tmp_path / "empty.obj"
    empty.write_bytes(b"")
    with pytest.raises(BadMeshError, match="empty file"):
        meshes.load_mesh_file(empty)
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"\x00garbage" * 3)
    with pytest.raises(BadMeshError):
        meshes.load_mesh_file(junk)


@pytest.mark.parametrize("pose,tilt", [("as-is", 0.0), ("stable", 90.0)])
def test_a_dense_scan_rests_on_its_reduced_hull(pose, tilt):
    """A dense convex scan (a bottle-like cylinder of 8,000 hull vertices, standing): its hull
    is reduced before the stable-pose analysis (quadratic in the hull: an 82k-face ellipsoid
    took 21 s, 1.6 s reduced), and the poses are still right: as-is keeps it standing,
    stable lays it down."""
    from grasp_bench.objects.meshes import MAX_HULL_VERTICES, _pose_hull, rest_pose, up_axis_change

    mesh = trimesh.creation.cylinder(radius=0.03, height=0.2, sections=4000)
    reduced = _pose_hull(mesh)
    assert len(mesh.convex_hull.vertices) > MAX_HULL_VERTICES >= len(reduced.vertices)
    assert reduced.is_convex and reduced.volume > 0.95 * mesh.volume
    assert abs(up_axis_change(rest_pose(mesh, pose)) - tilt) < 2.0
