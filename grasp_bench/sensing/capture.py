"""One capture, end to end: a catalogue object settled in the scene, seen by the simulated
Kinect, and preprocessed into the benchmark's 1024-point cloud; and the same chain for real
captures read from PLY or PCD clouds or depth PNGs.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.config import config_hash, load_json, load_preset
from grasp_bench.errors import ConfigError, GraspBenchError
from grasp_bench.seeds import seed_for
from grasp_bench.sensing.camera import (
    CameraConfig,
    add_noise,
    camera_pose,
    depth_to_points,
    render_depth,
)
from grasp_bench.sensing.preprocess import PreprocessConfig, Processed, run
from grasp_bench.sensing.scene import (
    Placement,
    SceneConfig,
    place_object,
    posed_mesh,
    static_meshes,
)

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue


@dataclass(frozen=True)
class CaptureConfig:
    """Everything one capture depends on: the scene, the camera and the preprocessing."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)


def load_capture_config(name_or_path: str | Path = "default") -> CaptureConfig:
    """A shipped capture preset (``presets/capture-NAME.toml``) or a TOML file."""
    return load_preset(CaptureConfig, name_or_path, "capture")


def capture_seed(master_seed: int, name: str, index: int) -> np.random.SeedSequence:
    """The seed of capture ``index`` of object ``name``: keyed by identity, never by order."""
    return seed_for(master_seed, name, index)


@dataclass(frozen=True)
class Capture:
    """One synthetic capture: where the object lay, what the sensor saw, what the chain made.

    ``depth`` is the noisy z-depth image (h, w) metres; ``raw`` the world-frame cloud of its
    valid pixels; ``processed`` the chain's result; ``timings`` seconds per stage.
    """

    name: str
    placement: Placement
    camera_pose: np.ndarray
    depth: np.ndarray
    cos_incidence: np.ndarray
    mesh_id: np.ndarray
    raw: np.ndarray
    processed: Processed
    timings: dict[str, float]


def capture(catalogue: Catalogue, name: str, cfg: CaptureConfig,
            seed: int | np.random.SeedSequence) -> Capture:
    """Settle ``name`` in the scene, render it with sensor noise, and preprocess the cloud.

    The three random stages (scene, sensor, preprocessing) draw from independent child
    Generators of ``seed``, so changing one stage's settings leaves the others' draws alone.
    """
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    scene_rng, sensor_rng, prep_rng = (np.random.default_rng(s) for s in ss.spawn(3))
    t: dict[str, float] = {}
    t0 = time.perf_counter()
    placement = place_object(catalogue, name, cfg.scene, scene_rng)
    t["settle"] = time.perf_counter() - t0
    pose = camera_pose(cfg.camera)
    meshes = [posed_mesh(catalogue, name, placement.pose), *static_meshes(cfg.scene)]
    t0 = time.perf_counter()
    render = render_depth(meshes, cfg.camera, pose, sensor_rng,
                          table=(cfg.scene.table_x, cfg.scene.table_y))
    t["render"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    depth = add_noise(render, cfg.camera, sensor_rng)
    raw, _ = depth_to_points(depth, cfg.camera, pose)
    t["noise"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    processed = run(raw, cfg.preprocess, prep_rng, pose[:3, 3])
    t["preprocess"] = time.perf_counter() - t0
    return Capture(name, placement, pose, depth, render.cos_incidence, render.mesh_id,
                   raw.astype(np.float32), processed, t)


# --------------------------------------------------------------------------- real captures


def read_pose(path: str | Path) -> np.ndarray:
    """A (4, 4) world-from-camera pose from JSON: ``{"matrix": [[...] x 4]}``."""
    data = load_json(path, "camera pose file")
    try:
        m = np.asarray(data["matrix"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise ConfigError(f"{path}: expected {{\"matrix\": 4x4 numbers}}") from None
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise ConfigError(f"{path}: camera pose must be a finite 4x4 matrix, found {m.shape}")
    r = m[:3, :3]
    if (not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) <= 0
            or not np.allclose(m[3], [0, 0, 0, 1])):
        raise ConfigError(f"{path}: camera pose is not a rigid transform (check its rotation)")
    return m


def read_cloud_file(path: str | Path, pose: np.ndarray | None = None) -> np.ndarray:
    """Points (n, 3) float32 of a PLY or PCD cloud, in the world frame.

    A cloud in the camera's optical frame is moved to the world with ``pose``. Points with
    NaN coordinates (a Kinect's organised clouds mark no-return pixels so) are dropped; a
    cloud with no finite point at all is an error.
    """
    import importlib

    o3d: Any = importlib.import_module("open3d")  # its stubs are partial
    path = Path(path)
    if path.suffix.lower() not in (".ply", ".pcd"):
        raise ConfigError(f"{path}: unsupported cloud format {path.suffix!r}; use .ply or .pcd")
    if not path.exists():
        raise ConfigError(f"{path}: file not found")
    if path.stat().st_size == 0:
        raise ConfigError(f"{path}: empty file")
    pcd = o3d.io.read_point_cloud(str(path), remove_nan_points=False,
                                  remove_infinite_points=False)
    pts = np.asarray(pcd.points)
    if pts.size == 0:
        raise ConfigError(f"{path}: holds no points (unreadable or empty cloud)")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ConfigError(f"{path}: points have shape {pts.shape}, expected (n, 3)")
    finite = np.isfinite(pts).all(axis=1)
    if not finite.any():
        raise ConfigError(f"{path}: every point is NaN or infinite")
    pts = pts[finite]
    if pose is not None:
        pts = pts @ pose[:3, :3].T + pose[:3, 3]
    return pts.astype(np.float32)


def read_depth_png(path: str | Path, intrinsics: str | Path, cfg: CameraConfig,
                   pose: np.ndarray | None = None) -> tuple[np.ndarray, CameraConfig]:
    """World-frame points (n, 3) float32 of a 16-bit depth PNG, and the camera it implies.

    ``intrinsics`` is JSON with fx, fy, cx, cy, width, height and depth_scale (metres per
    unit; 0.001 for millimetres, the Kinect's convention). Depth that is clearly in another
    unit (a median beyond 0.3-6 m once scaled) is an error that says which scale fits.
    """
    import dataclasses

    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    k = load_json(intrinsics, "intrinsics file")
    try:
        fx, fy, cx, cy = (float(k[n]) for n in ("fx", "fy", "cx", "cy"))
        width, height = int(k["width"]), int(k["height"])
        scale = float(k.get("depth_scale", 0.001))
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(
            f"{intrinsics}: needs fx, fy, cx, cy, width, height (and depth_scale), {exc}"
        ) from None
    if not (fx > 0 and fy > 0 and np.isfinite([cx, cy]).all() and width >= 1 and height >= 1
            and scale > 0 and np.isfinite([fx, fy, scale]).all()):
        raise ConfigError(f"{intrinsics}: need fx, fy > 0, finite cx, cy, width and height "
                          f">= 1 and depth_scale > 0")
    try:
        with Image.open(path) as img:
            depth = np.asarray(img)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except (UnidentifiedImageError, OSError) as exc:
        raise ConfigError(f"{path}: not a readable PNG ({exc})") from None
    if depth.ndim != 2:
        raise ConfigError(f"{path}: depth must be one channel, found shape {depth.shape}")
    if depth.shape != (height, width):
        raise ConfigError(
            f"{path}: image is {depth.shape[1]}x{depth.shape[0]}, intrinsics say {width}x{height}"
        )
    metres = depth.astype(np.float64) * scale
    valid = metres[metres > 0]
    if len(valid) == 0:
        raise ConfigError(f"{path}: depth image has no valid pixel (all zero)")
    median = float(np.median(valid))
    if not 0.3 <= median <= 6.0:
        # The power of ten that puts the median nearest the middle of the Kinect's range.
        raw_median = median / scale
        guess = 10.0 ** np.round(np.log10(1.5 / raw_median))
        raise ConfigError(
            f"{path}: median depth {median:.3g} m with depth_scale {scale:g} is outside "
            f"0.3-6 m; the depth is in another unit (try depth_scale = {guess:g})"
        )
    cam = dataclasses.replace(cfg, width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy)
    pts, _ = depth_to_points(metres, cam, pose if pose is not None else camera_pose(cam))
    return pts.astype(np.float32), cam


def process_real(raw: np.ndarray, cfg: CaptureConfig, seed: int,
                 pose: np.ndarray | None = None) -> Processed:
    """The preprocessing chain on a real world-frame cloud (the same chain as synthetic)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2])
    cam = camera_pose(cfg.camera) if pose is None else pose
    return run(raw, cfg.preprocess, rng, cam[:3, 3])


# --------------------------------------------------------------------------- writing


def write_outputs(out: str | Path, processed: Processed, meta: dict[str, Any], *,
                  depth: np.ndarray | None = None, picture: np.ndarray | None = None) -> Path:
    """Write a capture's files into ``out``: ``cloud.ply`` (the 1024 points with normals),
    ``depth.png`` (16-bit millimetres), ``view.png`` (the cloud over the object) and
    ``capture.json`` (counts, poses, seed, config hash). A discarded capture has no
    ``cloud.ply``; its JSON says why."""
    from grasp_bench.files import write_atomic
    from grasp_bench.images import save_png
    from grasp_bench.sensing.camera import depth_png_bytes

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GraspBenchError(f"{out}: cannot create the output folder ({exc.strerror})") from None
    text = json.dumps(meta, indent=1, allow_nan=False) + "\n"
    written = {"capture.json"}
    if processed.points is not None and processed.normals is not None:
        write_atomic(out / "cloud.ply", _ply_bytes(processed.points, processed.normals))
        written.add("cloud.ply")
    if depth is not None:
        write_atomic(out / "depth.png", depth_png_bytes(depth))
        written.add("depth.png")
    if picture is not None:
        save_png(picture, out / "view.png")
        written.add("view.png")
    # Files an earlier capture left here would be taken for this one's: remove them.
    for stale in ("cloud.ply", "depth.png", "view.png"):
        if stale not in written and (out / stale).exists():
            (out / stale).unlink()
    write_atomic(out / "capture.json", text)
    return out


def _ply_bytes(points: np.ndarray, normals: np.ndarray) -> bytes:
    """Binary little-endian PLY of float32 points with normals."""
    n = len(points)
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {n}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property float nx\nproperty float ny\nproperty float nz\nend_header\n"
    )
    body = np.concatenate([points, normals], axis=1).astype("<f4").tobytes()
    return header.encode() + body


def capture_meta(cap: Capture | None, processed: Processed, cfg: CaptureConfig,
                 extra: dict[str, Any]) -> dict[str, Any]:
    """The JSON record of a capture."""
    meta: dict[str, Any] = dict(extra)
    meta.update(
        counts=processed.counts,
        filled=processed.filled,
        discarded=processed.discarded,
        config_hash=config_hash(cfg),
        table_plane=None if processed.plane is None else processed.plane.tolist(),
    )
    if cap is not None:
        meta.update(
            object=cap.name,
            object_pose=cap.placement.pose.tolist(),
            settled=cap.placement.settled,
            settle_time=(cap.placement.settle_time if np.isfinite(cap.placement.settle_time)
                         else None),
            camera_pose=cap.camera_pose.tolist(),
            arm_bases=[list(b) for b in cfg.scene.arm_bases],
            timings=cap.timings,
        )
    return meta
