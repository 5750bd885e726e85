"""Tests of grasp_bench.pictures.render: ray-cast views, PNG writing and the contact sheet."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from grasp_bench.errors import BadMeshError, GraspBenchError
from grasp_bench.images import save_png
from grasp_bench.pictures.render import render_mesh
from grasp_bench.pictures.sheets import SheetItem, contact_sheet


def _on_table(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Return a copy of ``mesh`` resting on the table plane z = 0."""
    mesh = mesh.copy()
    mesh.apply_translation([0.0, 0.0, -mesh.bounds[0, 2]])
    return mesh


@pytest.fixture
def box() -> trimesh.Trimesh:
    return _on_table(trimesh.creation.box((0.12, 0.08, 0.06)))


@pytest.fixture
def sphere() -> trimesh.Trimesh:
    return _on_table(trimesh.creation.icosphere(subdivisions=2, radius=0.03))


def _object_mask(image: np.ndarray) -> np.ndarray:
    """Pixels of the (bluish) object: the ground and background are neutral grey/white."""
    rgb = image.astype(int)
    return rgb[..., 2] - rgb[..., 0] > 20


def test_render_box_shape_background_shading_centred(box):
    image = render_mesh(box.vertices, box.faces, size=(200, 150))
    assert image.shape == (150, 200, 3)
    assert image.dtype == np.uint8
    # The top corners look past the object at the sky: pure white.
    assert (image[:3, :3] == 255).all()
    assert (image[:3, -3:] == 255).all()
    mask = _object_mask(image)
    assert mask.mean() > 0.1
    # Lit and unlit faces differ: the object is shaded, not one flat colour.
    assert np.unique(image[mask], axis=0).shape[0] > 10
    rows, cols = np.nonzero(mask)
    assert abs(rows.mean() - 75) < 0.1 * 150
    assert abs(cols.mean() - 100) < 0.1 * 200


def test_render_is_deterministic(sphere):
    a = render_mesh(sphere.vertices, sphere.faces, size=(96, 96))
    b = render_mesh(sphere.vertices, sphere.faces, size=(96, 96))
    assert np.array_equal(a, b)


def test_render_inverted_winding_looks_the_same(box):
    a = render_mesh(box.vertices, box.faces, size=(96, 96))
    b = render_mesh(box.vertices, box.faces[:, ::-1], size=(96, 96))
    assert np.array_equal(a, b)


def test_render_is_scale_invariant(box):
    # Thumbnails fill their frame whatever the object's size.
    small = render_mesh(box.vertices * 0.1, box.faces, size=(96, 96))
    large = render_mesh(box.vertices * 3.0, box.faces, size=(96, 96))
    assert abs(_object_mask(small).mean() - _object_mask(large).mean()) < 0.01


def test_render_rejects_empty_and_non_finite(box):
    with pytest.raises(BadMeshError):
        render_mesh(box.vertices, np.zeros((0, 3), dtype=int))
    bad = box.vertices.copy()
    bad[0, 1] = np.nan
    with pytest.raises(BadMeshError):
        render_mesh(bad, box.faces)
    bad[0, 1] = np.inf
    with pytest.raises(BadMeshError):
        render_mesh(bad, box.faces)


def test_save_png_round_trip(tmp_path, box):
    image = render_mesh(box.vertices, box.faces, size=(64, 48))
    out = save_png(image, tmp_path / "sub" / "view.png")
    assert out == tmp_path / "sub" / "view.png"
    assert np.array_equal(np.asarray(Image.open(out).convert("RGB")), image)
    assert not list(tmp_path.rglob("*.part"))


def _items(box, sphere, groups: list[str]) -> list[SheetItem]:
    meshes = [box, sphere]
    return [
        SheetItem(
            name=f"object_{i}",
            group=group,
            vertices=meshes[i % 2].vertices,
            faces=meshes[i % 2].faces,
            caption="120×80×60 mm",
        )
        for i, group in enumerate(groups)
    ]


def test_contact_sheet_writes_png_growing_with_groups(tmp_path, box, sphere):
    one = contact_sheet(
        _items(box, sphere, ["box", "box"]), tmp_path / "one.png", title="t", thumb_px=48
    )
    two = contact_sheet(
        _items(box, sphere, ["box", "ball"]), tmp_path / "deep" / "two.png", thumb_px=48
    )
    assert one == tmp_path / "one.png"
    assert two.exists()
    with Image.open(one) as a, Image.open(two) as b:
        a.verify()
        b.verify()
    with Image.open(one) as a, Image.open(two) as b:
        assert a.format == b.format == "PNG"
        # Same items, but two groups need two headings and two rows.
        assert b.size[1] > a.size[1]
    assert not list(tmp_path.rglob("*.part"))


def test_contact_sheet_wraps_rows(tmp_path, box, sphere):
    few = contact_sheet(_items(box, sphere, ["g"] * 3), tmp_path / "a.png", columns=3, thumb_px=32)
    many = contact_sheet(_items(box, sphere, ["g"] * 7), tmp_path / "b.png", columns=3, thumb_px=32)
    with Image.open(few) as a, Image.open(many) as b:
        assert a.size[0] == b.size[0]
        assert b.size[1] > a.size[1]


def test_contact_sheet_errors(tmp_path, box, sphere):
    with pytest.raises(GraspBenchError, match="nothing to draw"):
        contact_sheet([], tmp_path / "empty.png")
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "sheet.png"
    with pytest.raises(GraspBenchError, match="a_file"):
        contact_sheet(_items(box, sphere, ["g"]), out)
    with pytest.raises(GraspBenchError, match="a_file"):
        save_png(np.zeros((4, 4, 3), dtype=np.uint8), out)
    broken = SheetItem("broken", "g", box.vertices, np.zeros((0, 3), dtype=int))
    with pytest.raises(BadMeshError, match="broken"):
        contact_sheet([broken], tmp_path / "broken.png")
    assert not (tmp_path / "broken.png").exists()
    assert not list(tmp_path.rglob("*.part"))


def test_cloud_overlay_crops_enlarges_and_draws_points():
    from grasp_bench.pictures.sheets import cloud_overlay

    ids = np.full((48, 64), 0)
    ids[20:30, 30:40] = 1
    cos = np.full((48, 64), 0.8)
    uv = np.array([[35.0, 25.0]])
    img = cloud_overlay(cos, ids, uv, margin=2, min_size=140)
    assert img.dtype == np.uint8 and max(img.shape[:2]) >= 140
    red = (img[..., 0] > 200) & (img[..., 1] < 60)
    assert red.any()
    rows, cols = np.nonzero(red)
    # The point sits in the middle of the crop (object at 20..30 x 30..40, margin 2).
    assert abs(cols.mean() / img.shape[1] - 0.5) < 0.1
    assert abs(rows.mean() / img.shape[0] - 0.5) < 0.1
