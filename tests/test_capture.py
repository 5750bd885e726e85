"""Captures end to end: deterministic, the object and only the object, real files round-trip."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.errors import ConfigError
from grasp_bench.sensing.capture import (
    capture,
    capture_seed,
    load_capture_config,
    process_real,
    read_cloud_file,
    read_depth_png,
)
from grasp_bench.sensing.scene import posed_mesh

CFG = load_capture_config()
KINECT = load_capture_config("kinect")
PRESETS = pytest.mark.parametrize("cfg", [CFG, KINECT], ids=["default", "kinect"])


@PRESETS
def test_same_seed_same_bytes_other_seed_other_pose(catalogue, cfg):
    a = capture(catalogue, "mug_01", cfg, capture_seed(1, "mug_01", 0))
    b = capture(catalogue, "mug_01", cfg, capture_seed(1, "mug_01", 0))
    c = capture(catalogue, "mug_01", cfg, capture_seed(1, "mug_01", 1))
    assert a.processed.points is not None
    assert a.processed.points.tobytes() == b.processed.points.tobytes()
    assert a.depth.tobytes() == b.depth.tobytes()
    assert not np.allclose(a.placement.pose, c.placement.pose)


def _far_fraction(catalogue, cap, limit=0.010):
    v, f = posed_mesh(catalogue, cap.name, cap.placement.pose)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                        o3d.core.Tensor(f.astype(np.uint32)))
    d = scene.compute_distance(o3d.core.Tensor(cap.processed.points)).numpy()
    return (d > limit).sum(), len(d)


@PRESETS
def test_chain_keeps_the_object_and_only_the_object(catalogue, cfg):
    # One object of every class (and a novel one): table, basket and outliers are gone.
    names = ["bowl_01", "can_01", "lying_can_01", "cuboid_01", "ball_02", "spatula_01",
             "vase_01", "hammer_01", "tissue_box"]
    far = total = 0
    for name in names:
        cap = capture(catalogue, name, cfg, capture_seed(3, name, 0))
        assert cap.processed.points is not None, (name, cap.processed.discarded)
        assert cap.processed.points.shape == (1024, 3)
        n_far, n = _far_fraction(catalogue, cap)
        far, total = far + n_far, total + n
    assert far / total < 0.01


def test_real_cloud_files_give_the_in_memory_result(catalogue, tmp_path):
    cap = capture(catalogue, "can_02", KINECT, capture_seed(5, "can_02", 0))
    memory = process_real(cap.raw, KINECT, seed=11)
    assert memory.points is not None
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cap.raw.astype(np.float64)))
    for suffix in ("ply", "pcd"):
        path = tmp_path / f"cloud.{suffix}"
        assert o3d.io.write_point_cloud(str(path), pcd)
        from_file = process_real(read_cloud_file(path), KINECT, seed=11)
        assert from_file.points.tobytes() == memory.points.tobytes(), suffix


def test_bad_real_files_are_one_line_errors(tmp_path):
    empty = tmp_path / "empty.ply"
    empty.write_bytes(b"")
    with pytest.raises(ConfigError, match="empty file"):
        read_cloud_file(empty)
    with pytest.raises(ConfigError, match="unsupported cloud format"):
        read_cloud_file(tmp_path / "x.xyz")
    nan = tmp_path / "nan.pcd"
    o3d.io.write_point_cloud(str(nan), o3d.geometry.PointCloud(
        o3d.utility.Vector3dVector(np.full((10, 3), np.nan))))
    with pytest.raises(ConfigError, match="NaN"):
        read_cloud_file(nan)
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a ply at all")
    with pytest.raises(ConfigError, match="no points"):
        read_cloud_file(junk)


def test_depth_png_in_the_wrong_unit_is_refused(tmp_path):
    from PIL import Image

    intr = tmp_path / "k.json"
    intr.write_text(json.dumps({"fx": 525, "fy": 525, "cx": 319.5, "cy": 239.5,
                                "width": 64, "height": 48, "depth_scale": 1.0}))
    png = tmp_path / "d.png"
    Image.fromarray(np.full((48, 64), 900, dtype=np.uint16)).save(png)  # millimetres
    with pytest.raises(ConfigError, match="another unit"):
        read_depth_png(png, intr, CFG.camera)
    intr.write_text(json.dumps({"fx": 525, "fy": 525, "cx": 31.5, "cy": 23.5,
                                "width": 64, "height": 48, "depth_scale": 0.001}))
    pts, cam = read_depth_png(png, intr, CFG.camera)
    assert len(pts) == 64 * 48 and cam.width == 64
    (tmp_path / "bad.png").write_bytes(b"nope")
    with pytest.raises(ConfigError, match="not a readable PNG"):
        read_depth_png(tmp_path / "bad.png", intr, CFG.camera)


def test_capture_cli_writes_cloud_depth_and_picture(catalogue, tmp_path):
    out = tmp_path / "cap"
    result = CliRunner().invoke(main, ["capture", "can_01", "--seed", "3", "--out-dir", str(out)])
    assert result.exit_code == 0, result.output
    assert {p.name for p in out.iterdir()} == {"cloud.ply", "depth.png", "view.png",
                                               "capture.json"}
    meta = json.loads((out / "capture.json").read_text())
    assert meta["object"] == "can_01" and meta["discarded"] is None
    cloud = o3d.io.read_point_cloud(str(out / "cloud.ply"))
    assert len(cloud.points) == 1024 and cloud.has_normals()
    raw = capture(catalogue, "can_01", CFG, 3).raw
    scan = tmp_path / "scan.pcd"
    o3d.io.write_point_cloud(str(scan), o3d.geometry.PointCloud(
        o3d.utility.Vector3dVector(raw.astype(np.float64))))
    real = CliRunner().invoke(main, ["capture", "--real", str(scan), "--out-dir",
                                     str(tmp_path / "real")])
    assert real.exit_code == 0, real.output
    assert (tmp_path / "real" / "cloud.ply").exists()
    bad = CliRunner().invoke(main, ["capture", "--real", str(tmp_path / "missing.ply"),
                                    "--out-dir", str(tmp_path / "r2")])
    assert bad.exit_code == 2 and bad.stderr.startswith("error: ")


def test_an_object_that_has_not_settled_is_said(tmp_path):
    """A drop cut short (5 ms of settling) leaves the object in the air: the capture is
    written, capture.json says settled: false, and the command says so; a settled one is
    silent."""
    preset = tmp_path / "short-drop.toml"
    preset.write_text("[scene]\nsettle_time = 0.005\n")
    r = CliRunner().invoke(main, ["capture", "can_01", "--seed", "3", "--preset", str(preset),
                                  "--out-dir", str(tmp_path / "a")])
    assert json.loads((tmp_path / "a" / "capture.json").read_text())["settled"] is False
    assert "had not settled" in r.stderr and r.stderr.count("\n") == 1, r.stderr
    ok = CliRunner().invoke(main, ["capture", "can_01", "--seed", "3", "--out-dir",
                                   str(tmp_path / "b")])
    assert ok.exit_code == 0 and "settled" not in ok.stderr


def test_pose_files_must_be_rigid(tmp_path):
    from grasp_bench.sensing.capture import read_pose

    path = tmp_path / "pose.json"
    path.write_text(json.dumps({"matrix": np.diag([-1.0, 1.0, 1.0, 1.0]).tolist()}))
    with pytest.raises(ConfigError, match="not a rigid transform"):
        read_pose(path)
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(ConfigError, match="not valid JSON"):
        read_pose(path)


def test_degenerate_real_cloud_is_a_clear_error(tmp_path):
    path = tmp_path / "same.ply"
    o3d.io.write_point_cloud(str(path), o3d.geometry.PointCloud(
        o3d.utility.Vector3dVector(np.tile([[0.1, 0.5, 0.02]], (2000, 1)))))
    with pytest.raises(ConfigError, match="coincide or are collinear"):
        process_real(read_cloud_file(path), CFG, seed=0)


def test_a_discarded_capture_leaves_no_stale_cloud(tmp_path):
    out = tmp_path / "o"
    assert CliRunner().invoke(main, ["capture", "can_01", "--out-dir", str(out)]).exit_code == 0
    strict = tmp_path / "strict.toml"
    strict.write_text("[preprocess]\nmin_points = 1024\nn_points = 1024\n"
                      "[scene]\nspawn_x = [5.0, 5.0]\n")  # the object is out of view
    result = CliRunner().invoke(main, ["capture", "can_01", "--out-dir", str(out),
                                       "--preset", str(strict)])
    assert result.exit_code == 1 and "discarded" in result.stdout
    assert not (out / "cloud.ply").exists()
    assert json.loads((out / "capture.json").read_text())["discarded"]
    bad = CliRunner().invoke(main, ["capture", "can_01", "--seed", "-1", "--out-dir", str(out)])
    assert bad.exit_code == 2


def test_depth_png_capture_matches_the_in_memory_path(catalogue, tmp_path):
    from grasp_bench.sensing.camera import depth_png_bytes, depth_to_points

    cap = capture(catalogue, "can_03", CFG, capture_seed(9, "can_03", 0))
    png = tmp_path / "depth.png"
    png.write_bytes(depth_png_bytes(cap.depth))
    cam = CFG.camera
    intr = tmp_path / "k.json"
    intr.write_text(json.dumps({"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy,
                                "width": cam.width, "height": cam.height,
                                "depth_scale": 0.001}))
    pose = tmp_path / "pose.json"
    pose.write_text(json.dumps({"matrix": cap.camera_pose.tolist()}))
    raw, _ = read_depth_png(png, intr, cam, cap.camera_pose)
    # In memory: the same depth, in whole millimetres as the PNG holds it.
    mm = np.round(cap.depth.astype(np.float64) * 1000.0) * 0.001
    expected, _ = depth_to_points(mm, cam, cap.camera_pose)
    assert np.array_equal(raw, expected)
    a = process_real(raw, CFG, seed=4, pose=cap.camera_pose)
    b = process_real(expected, CFG, seed=4, pose=cap.camera_pose)
    assert a.points is not None and a.points.tobytes() == b.points.tobytes()
    result = CliRunner().invoke(main, ["capture", "--real", str(png), "--intrinsics", str(intr),
                                       "--camera-pose", str(pose), "--seed", "4",
                                       "--out-dir", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    cloud = o3d.io.read_point_cloud(str(tmp_path / "out" / "cloud.ply"))
    assert np.allclose(np.asarray(cloud.points), a.points, atol=1e-6)
