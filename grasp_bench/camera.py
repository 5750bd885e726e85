"""The simulated Kinect v1: its pose on the rig, depth rendering (Open3D ray casting, with
pybullet's TinyRenderer as a cross-check), the sensor's noise, and depth-to-cloud conversion.

Frames: the world is z up with the table top at z = 0 and the origin below the camera; the
camera's optical frame has x right, y down and z forward (along the optical axis). Depth
images hold z-depth in metres (0 where the sensor gave no return).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ConfigError


@dataclass(frozen=True)
class NoiseConfig:
    """Kinect v1 depth noise (Nguyen, Izadi and Lovell 2012) and the sensor's quantisation.

    Axial sigma (metres) at z-depth z and incidence angle theta:
    ``axial_a + axial_b * (z - axial_c)**2 + axial_angle / sqrt(z) * theta**2 / (pi/2 - theta)**2``.
    """

    enabled: bool = True
    axial_a: float = 0.0012
    axial_b: float = 0.0019
    axial_c: float = 0.4
    axial_angle: float = 0.0001
    #: Lateral noise: each pixel samples the scene at a point displaced by this sigma (pixels).
    lateral_px: float = 0.8
    #: Disparity is quantised in 1/subpixel pixel steps over the baseline (metres).
    subpixel: int = 8
    baseline: float = 0.075
    #: Beyond grazing_start (degrees of incidence) returns drop out with a probability that
    #: grows linearly to 1 at grazing_end.
    grazing_start: float = 65.0
    grazing_end: float = 80.0
    #: Pixels next to a depth jump larger than edge_jump (metres) drop out with this chance.
    edge_jump: float = 0.02
    edge_dropout: float = 0.5


@dataclass(frozen=True)
class CameraConfig:
    """The Kinect on the rig of the thesis: 0.80 m above the table, pitched down 0.8 rad,
    looking along +y. Intrinsics are the common Kinect v1 calibration (640 x 480, f = 525)."""

    width: int = 640
    height: int = 480
    fx: float = 525.0
    fy: float = 525.0
    cx: float = 319.5
    cy: float = 239.5
    #: Camera centre above the table (m), and its pitch below the horizon (rad).
    mount_height: float = 0.80
    pitch: float = 0.8
    #: Returns outside this range (m, z-depth) are dropped, as the Kinect gives none.
    min_range: float = 0.5
    max_range: float = 4.0
    noise: NoiseConfig = NoiseConfig()

    def intrinsics(self) -> np.ndarray:
        """(3, 3) pinhole matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def camera_pose(cfg: CameraConfig) -> np.ndarray:
    """(4, 4) world-from-camera transform of the optical frame (x right, y down, z forward)."""
    p = cfg.pitch
    forward = np.array([0.0, math.cos(p), -math.sin(p)])
    right = np.array([1.0, 0.0, 0.0])
    down = np.cross(forward, right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = right, down, forward
    m[:3, 3] = (0.0, 0.0, cfg.mount_height)
    return m


Mesh = tuple[np.ndarray, np.ndarray]  # (vertices (n, 3) world frame, faces (m, 3))


@dataclass(frozen=True)
class Render:
    """One rendered frame before noise: z-depth (h, w) metres, 0 for no hit; the cosine of
    the incidence angle (h, w); and which mesh each pixel hit (h, w) int, -1 for none."""

    depth: np.ndarray
    cos_incidence: np.ndarray
    mesh_id: np.ndarray


def _o3d() -> Any:
    import importlib

    return importlib.import_module("open3d")


def _rays(cfg: CameraConfig, pose: np.ndarray, du: np.ndarray | None = None,
          dv: np.ndarray | None = None) -> np.ndarray:
    """(h*w, 6) float32 rays: origin and direction with unit optical-axis component, so the
    ray parameter at a hit is the z-depth. ``du``, ``dv`` displace the pixel centres."""
    v, u = np.mgrid[0 : cfg.height, 0 : cfg.width].astype(np.float64)
    if du is not None and dv is not None:
        u = u + du
        v = v + dv
    x = (u.ravel() - cfg.cx) / cfg.fx
    y = (v.ravel() - cfg.cy) / cfg.fy
    d_cam = np.stack([x, y, np.ones_like(x)], axis=1)
    rays = np.empty((d_cam.shape[0], 6), dtype=np.float32)
    rays[:, :3] = pose[:3, 3]
    rays[:, 3:] = d_cam @ pose[:3, :3].T
    return rays


def render_depth(meshes: Sequence[Mesh], cfg: CameraConfig, pose: np.ndarray | None = None,
                 rng: np.random.Generator | None = None) -> Render:
    """Ray-cast the meshes (world frame) from the camera with Open3D's RaycastingScene.

    With noise enabled and ``rng`` given, each pixel's ray passes through a point displaced by
    the lateral noise; the depth noise itself is added by ``add_noise``.
    """
    o3d = _o3d()
    pose = camera_pose(cfg) if pose is None else pose
    scene = o3d.t.geometry.RaycastingScene()
    for v, f in meshes:
        scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(v, dtype=np.float32)),
                            o3d.core.Tensor(np.ascontiguousarray(f, dtype=np.uint32)))
    du = dv = None
    if cfg.noise.enabled and rng is not None and cfg.noise.lateral_px > 0:
        shape = (cfg.height, cfg.width)
        du = rng.normal(0.0, cfg.noise.lateral_px, shape)
        dv = rng.normal(0.0, cfg.noise.lateral_px, shape)
    rays = _rays(cfg, pose, du, dv)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy().reshape(cfg.height, cfg.width).astype(np.float64)
    gid = hit["geometry_ids"].numpy().reshape(cfg.height, cfg.width).astype(np.int64)
    normals = hit["primitive_normals"].numpy().reshape(-1, 3).astype(np.float64)
    dirs = rays[:, 3:].astype(np.float64)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    cos = np.abs(np.einsum("ij,ij->i", normals, dirs)).reshape(cfg.height, cfg.width)
    valid = np.isfinite(t)
    depth = np.where(valid, t, 0.0)
    gid = np.where(valid, gid, -1)
    return Render(depth, np.where(valid, cos, 0.0), gid)


def render_depth_tiny(meshes: Sequence[Mesh], cfg: CameraConfig, pose: np.ndarray | None = None,
                      ) -> np.ndarray:
    """The same z-depth image (h, w) rendered by pybullet's TinyRenderer (no noise).

    A second, independent renderer, used to cross-check the geometry of render_depth. Its
    projection is symmetric, so the principal point is taken at the image centre.
    """
    import tempfile
    from pathlib import Path

    import pybullet as p

    pose = camera_pose(cfg) if pose is None else pose
    near, far = 0.05, cfg.max_range * 1.5
    client = p.connect(p.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i, (v, f) in enumerate(meshes):
                path = Path(tmp) / f"m{i}.obj"
                lines = [f"v {a:.7f} {b:.7f} {c:.7f}" for a, b, c in v]
                lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
                path.write_text("\n".join(lines) + "\n")
                vis = p.createVisualShape(p.GEOM_MESH, fileName=str(path),
                                          physicsClientId=client)
                p.createMultiBody(0, -1, vis, physicsClientId=client)
        eye = pose[:3, 3]
        target = eye + pose[:3, 2]
        up = -pose[:3, 1]
        view = p.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist(),
                                   physicsClientId=client)
        fov = math.degrees(2.0 * math.atan(0.5 * cfg.height / cfg.fy))
        proj = p.computeProjectionMatrixFOV(fov, cfg.width / cfg.height * cfg.fy / cfg.fx,
                                            near, far, physicsClientId=client)
        _, _, _, zbuf, _ = p.getCameraImage(cfg.width, cfg.height, view, proj,
                                            renderer=p.ER_TINY_RENDERER,
                                            physicsClientId=client)
    finally:
        p.disconnect(client)
    zbuf = np.asarray(zbuf, dtype=np.float64).reshape(cfg.height, cfg.width)
    depth = far * near / (far - (far - near) * zbuf)
    return np.where(zbuf < 1.0 - 1e-7, depth, 0.0)


def axial_sigma(z: np.ndarray, theta: np.ndarray | float, noise: NoiseConfig) -> np.ndarray:
    """Axial noise sigma (metres) at z-depth ``z`` (m) and incidence ``theta`` (rad)."""
    z = np.asarray(z, dtype=np.float64)
    theta = np.minimum(np.asarray(theta, dtype=np.float64), math.pi / 2 - 1e-3)
    grazing = noise.axial_angle / np.sqrt(np.maximum(z, 1e-6)) * theta**2 / (
        math.pi / 2 - theta) ** 2
    return noise.axial_a + noise.axial_b * (z - noise.axial_c) ** 2 + grazing


def quantise_depth(z: np.ndarray, cfg: CameraConfig) -> np.ndarray:
    """Snap z-depths (m) to the sensor's steps: disparity fx * baseline / z rounded to
    1/subpixel pixels. Zeros stay zero."""
    z = np.asarray(z, dtype=np.float64)
    fb = cfg.fx * cfg.noise.baseline
    k = cfg.noise.subpixel
    with np.errstate(divide="ignore"):
        disparity = np.where(z > 0, fb / np.where(z > 0, z, 1.0), 0.0)
    steps = np.round(disparity * k)
    return np.where(steps > 0, fb * k / np.maximum(steps, 1.0), 0.0)


def expected_depth_std(z: float, theta: float, cfg: CameraConfig) -> float:
    """Standard deviation (m) the configured model gives at true depth ``z``: Gaussian axial
    noise followed by disparity quantisation, integrated numerically over the noise."""
    sigma = float(axial_sigma(np.array(z), theta, cfg.noise))
    xs = np.linspace(-6.0, 6.0, 4001)
    w = np.exp(-0.5 * xs**2)
    w /= w.sum()
    q = quantise_depth(z + sigma * xs, cfg)
    mean = float(np.sum(w * q))
    return float(np.sqrt(np.sum(w * (q - mean) ** 2)))


def add_noise(render: Render, cfg: CameraConfig, rng: np.random.Generator) -> np.ndarray:
    """The depth image (h, w, metres) the Kinect would report for ``render``: axial noise,
    disparity quantisation, dropout at grazing angles and depth edges, and the range limits.
    With noise disabled only the range limits apply."""
    depth = render.depth.copy()
    n = cfg.noise
    valid = depth > 0
    if n.enabled:
        theta = np.arccos(np.clip(render.cos_incidence, 0.0, 1.0))
        noisy = depth + rng.normal(0.0, 1.0, depth.shape) * axial_sigma(depth, theta, n)
        depth = np.where(valid, quantise_depth(np.maximum(noisy, 1e-3), cfg), 0.0)
        span = max(n.grazing_end - n.grazing_start, 1e-9)
        p_graze = np.clip((np.degrees(theta) - n.grazing_start) / span, 0.0, 1.0)
        edge = _depth_edges(render.depth, n.edge_jump)
        p_drop = 1.0 - (1.0 - p_graze) * (1.0 - np.where(edge, n.edge_dropout, 0.0))
        depth = np.where(rng.random(depth.shape) < p_drop, 0.0, depth)
    depth = np.where((depth >= cfg.min_range) & (depth <= cfg.max_range), depth, 0.0)
    return depth


def _depth_edges(depth: np.ndarray, jump: float) -> np.ndarray:
    """Pixels whose 4-neighbourhood holds a depth jump above ``jump`` metres or no return."""
    d = np.where(depth > 0, depth, np.inf)
    edge = np.zeros(depth.shape, dtype=bool)
    for axis in (0, 1):
        diff = np.abs(np.diff(d, axis=axis))
        big = ~(diff <= jump)  # inf - inf is nan: a hole next to a hole is no edge either way
        big &= np.isfinite(np.minimum(np.take(d, range(d.shape[axis] - 1), axis=axis),
                                      np.take(d, range(1, d.shape[axis]), axis=axis)))
        if axis == 0:
            edge[:-1] |= big
            edge[1:] |= big
        else:
            edge[:, :-1] |= big
            edge[:, 1:] |= big
    return edge & (depth > 0)


def depth_to_points(depth: np.ndarray, cfg: CameraConfig, pose: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """World-frame points (n, 3) float64 of the valid pixels of a z-depth image, and their
    (row, column) pixel indices (n, 2)."""
    if depth.shape != (cfg.height, cfg.width):
        raise ConfigError(
            f"depth image is {depth.shape[1]}x{depth.shape[0]}, the camera config expects "
            f"{cfg.width}x{cfg.height}"
        )
    pose = camera_pose(cfg) if pose is None else pose
    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols].astype(np.float64)
    x = (cols - cfg.cx) / cfg.fx * z
    y = (rows - cfg.cy) / cfg.fy * z
    cam = np.stack([x, y, z], axis=1)
    return cam @ pose[:3, :3].T + pose[:3, 3], np.stack([rows, cols], axis=1)


def depth_png_bytes(depth: np.ndarray) -> bytes:
    """A 16-bit PNG of the depth image in millimetres (0 = no return), as Kinect tools write."""
    import io

    from PIL import Image

    mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(mm).save(buf, format="PNG")
    return buf.getvalue()
