"""One capture of a clutter scene: the scene laid out and settled (sensing/clutter.py), seen
by the thesis' Kinect, and preprocessed into a fixed-size cloud with each point's true
instance and class.

The chain is the single-object one (sensing/preprocess.py) adapted to a scene: the table plane
is removed by the same RANSAC, the basket cut becomes a crop to the workspace (its square on
the table, up to ``crop_height``), the same local density filter takes the table's salt noise,
and the 0.20 m radius filter is left out (it is there to drop a lone object's stray
neighbours; in a scene the crop does that). The instance of a point is the mesh its pixel's
ray hit, so it is exact even where noise moves the point; a point of the table that survived
the cut is instance -1, class -1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from grasp_bench.config import load_preset, require
from grasp_bench.sensing.camera import (
    CameraConfig,
    Render,
    add_noise,
    camera_pose,
    depth_to_points,
    render_depth,
)
from grasp_bench.sensing.clutter import ClutterConfig, ClutterScene, build_scene, scene_meshes
from grasp_bench.sensing.preprocess import (
    PreprocessConfig,
    density_filter,
    estimate_normals,
    remove_plane,
    sample_down,
)

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue


@dataclass(frozen=True)
class SceneCaptureConfig:
    """Everything a scene capture depends on. ``preprocess`` supplies the table cut, the
    density filter, the normals and the point counts (``n_points``, ``min_points``)."""

    clutter: ClutterConfig = field(default_factory=ClutterConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    preprocess: PreprocessConfig = field(
        default_factory=lambda: PreprocessConfig(plane_threshold=0.0015, n_points=2048,
                                                 min_points=1024))
    #: Points higher than this (m) above the table are dropped with the workspace crop.
    crop_height: float = 0.40
    #: The crop reaches this far (m) beyond the workspace's square, for objects at its edge.
    crop_margin: float = 0.05

    def __post_init__(self) -> None:
        require(self.crop_height > 0 and self.crop_margin >= 0,
                "need crop_height > 0 and crop_margin >= 0")


def load_scene_capture_config(name_or_path: str | Path = "default") -> SceneCaptureConfig:
    """A shipped scene-capture preset (``presets/scene-capture-NAME.toml``) or a TOML file."""
    return load_preset(SceneCaptureConfig, name_or_path, "scene-capture")


@dataclass(frozen=True)
class SceneCloud:
    """The chain's result for one scene capture.

    ``points``, ``normals`` (n_points, 3) float32 world frame and ``instance`` (n_points,)
    int16 (index into the scene's objects, -1 for table points), or None when the capture was
    discarded (``discarded`` says why). ``counts``: points left after each step;
    ``visible`` (n_objects,): raw pixels of each object before the chain.
    """

    points: np.ndarray | None
    normals: np.ndarray | None
    instance: np.ndarray | None
    counts: dict[str, int]
    visible: np.ndarray
    discarded: str | None


@dataclass(frozen=True)
class SceneCapture:
    """One synthetic scene capture: the settled scene, the camera, the render before noise
    (camera.Render: mesh id i + 1 is object i), the cloud, the timings."""

    scene: ClutterScene
    camera_pose: np.ndarray
    render: Render
    cloud: SceneCloud
    timings: dict[str, float]


def workspace_crop(points: np.ndarray, cfg: SceneCaptureConfig) -> np.ndarray:
    """Mask of the points over the workspace's square (grown by crop_margin), below
    crop_height."""
    lo, hi = cfg.clutter.bounds()
    m = cfg.crop_margin
    xy = points[:, :2]
    return (np.all(xy >= lo - m, axis=1) & np.all(xy <= hi + m, axis=1)
            & (points[:, 2] <= cfg.crop_height))


def process_scene(raw: np.ndarray, raw_instance: np.ndarray, n_objects: int,
                  cfg: SceneCaptureConfig, rng: np.random.Generator,
                  camera_position: np.ndarray) -> SceneCloud:
    """The scene chain on a raw world-frame cloud (n, 3) and each point's instance (n,)."""
    prep = cfg.preprocess
    pts = np.asarray(raw, dtype=np.float32).astype(np.float64)
    inst = np.asarray(raw_instance, dtype=np.int64)
    visible = np.bincount(inst[inst >= 0], minlength=n_objects)[:n_objects]
    counts = {"raw": len(pts)}

    def discard(reason: str) -> SceneCloud:
        return SceneCloud(None, None, None, counts, visible, reason)

    if len(pts) < prep.min_points:
        return discard(f"only {len(pts)} valid points in the capture")
    keep, _ = remove_plane(pts, prep, rng, camera_position)
    pts, inst = pts[keep], inst[keep]
    counts["after_plane"] = len(pts)
    keep = workspace_crop(pts, cfg)
    pts, inst = pts[keep], inst[keep]
    counts["after_crop"] = len(pts)
    keep = density_filter(pts, prep.local_radius, prep.local_neighbours)
    pts, inst = pts[keep], inst[keep]
    counts["after_density"] = len(pts)
    if len(pts) < prep.min_points:
        return discard(f"{len(pts)} scene points, fewer than {prep.min_points}")
    if len(pts) >= prep.n_points:
        rows = sample_down(pts, prep.n_points, rng)
    else:
        # Short of n_points: every point once, and a random few twice (the count is chosen so
        # that this is rare: docs/stages/clutter.md#point-count).
        short = prep.n_points - len(pts)
        extra = np.sort(rng.choice(len(pts), short, replace=short > len(pts)))
        rows = np.sort(np.concatenate([np.arange(len(pts)), extra]))
    pts, inst = pts[rows], inst[rows]
    normals = estimate_normals(pts, prep.normal_neighbours, camera_position)
    return SceneCloud(pts.astype(np.float32), normals.astype(np.float32),
                      inst.astype(np.int16), counts, visible, None)


def capture_scene(catalogue: Catalogue, names: list[str] | tuple[str, ...], kind: str,
                  cfg: SceneCaptureConfig, seed: int | np.random.SeedSequence
                  ) -> SceneCapture:
    """Lay out and settle ``names`` as a ``kind`` scene, render it with sensor noise and
    preprocess the cloud. The scene, sensor and chain draw from independent child Generators
    of ``seed``."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    scene_rng, sensor_rng, prep_rng = (np.random.default_rng(s) for s in ss.spawn(3))
    t: dict[str, float] = {}
    t0 = time.perf_counter()
    scene = build_scene(catalogue, names, kind, cfg.clutter, scene_rng)
    t["settle"] = time.perf_counter() - t0
    return capture_layout(catalogue, scene, cfg, sensor_rng, prep_rng, t)


def capture_layout(catalogue: Catalogue, scene: ClutterScene, cfg: SceneCaptureConfig,
                   sensor_rng: np.random.Generator, prep_rng: np.random.Generator,
                   timings: dict[str, float] | None = None) -> SceneCapture:
    """Render a settled ``scene`` as it lies, with sensor noise, and preprocess the cloud
    (capture_scene's second half; the loop of protocols/ sees each new layout through it)."""
    t = dict(timings or {})
    pose = camera_pose(cfg.camera)
    t0 = time.perf_counter()
    lo, hi = cfg.clutter.bounds()
    m = cfg.crop_margin + 0.5
    table = ((float(lo[0] - m), float(hi[0] + m)), (float(lo[1] - m), float(hi[1] + m)))
    render = render_depth(scene_meshes(catalogue, scene), cfg.camera, pose, sensor_rng,
                          table=table)
    depth = add_noise(render, cfg.camera, sensor_rng)
    raw, pix = depth_to_points(depth, cfg.camera, pose)
    raw_instance = render.mesh_id[pix[:, 0], pix[:, 1]].astype(np.int64) - 1
    t["render"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    cloud = process_scene(raw, raw_instance, len(scene.names), cfg, prep_rng, pose[:3, 3])
    t["preprocess"] = time.perf_counter() - t0
    return SceneCapture(scene, pose, render, cloud, t)


def point_classes(instance: np.ndarray, class_ids: np.ndarray) -> np.ndarray:
    """Each point's class id (n,) int8 from its instance and the scene's objects' class ids;
    -1 for table points."""
    inst = np.asarray(instance, dtype=np.int64)
    out = np.full(len(inst), -1, dtype=np.int8)
    obj = inst >= 0
    out[obj] = np.asarray(class_ids, dtype=np.int8)[inst[obj]]
    return out
