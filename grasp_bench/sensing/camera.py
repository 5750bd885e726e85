"""The simulated Kinect v1: its pose on the rig, depth rendering (Open3D ray casting, with
pybullet's TinyRenderer as a cross-check), the sensor's noise, and depth-to-cloud conversion.

Frames: the world is z up with the table top at z = 0 and the origin below the camera; the
camera's optical frame has x right, y down and z forward (along the optical axis). Depth
images hold z-depth in metres (0 where the sensor gave no return).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from grasp_bench.config import require
from grasp_bench.errors import ConfigError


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

    def __post_init__(self) -> None:
        require(min(self.axial_a, self.axial_b, self.axial_angle, self.lateral_px) >= 0,
                "noise sigmas must be >= 0")
        require(self.subpixel >= 1 and self.baseline > 0, "need subpixel >= 1 and baseline > 0")
        require(0 <= self.grazing_start < self.grazing_end <= 90,
                "need 0 <= grazing_start < grazing_end <= 90 (degrees)")
        require(0 <= self.edge_dropout <= 1 and self.edge_jump > 0,
                "need 0 <= edge_dropout <= 1 and edge_jump > 0")


@dataclass(frozen=True)
class CameraConfig:
    """The Kinect on the rig of the thesis: 0.80 m above the table, pitched down 0.8 rad,
    looking along +y. Intrinsics are those of the Gazebo Kinect the thesis used: 640 x 480
    with a 60 degree horizontal field of view, f = 320 / tan(30 deg) = 554.26 (a real Kinect
    v1's common calibration is f = 525; set fx, fy for it). The narrower view puts about 11 %
    more pixels on each object, which is what lets the smallest balls and padlocks reach the
    800 points the chain needs (measured: benchmarks/capture_rates.py)."""

    width: int = 640
    height: int = 480
    fx: float = 554.26
    fy: float = 554.26
    cx: float = 319.5
    cy: float = 239.5
    #: Camera centre above the table (m), and its pitch below the horizon (rad).
    mount_height: float = 0.80
    pitch: float = 0.8
    #: Returns outside this range (m, z-depth) are dropped, as the Kinect gives none.
    min_range: float = 0.5
    max_range: float = 4.0
    noise: NoiseConfig = NoiseConfig()

    def __post_init__(self) -> None:
        require(self.width >= 1 and self.height >= 1, "camera width and height must be >= 1")
        require(self.fx > 0 and self.fy > 0, "camera fx and fy must be > 0")
        require(0 < self.min_range < self.max_range, "need 0 < min_range < max_range")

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


@functools.lru_cache(maxsize=8)
def _base_rays(width: int, height: int, fx: float, fy: float, cx: float, cy: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """The pixel-centre ray of every pixel in the optical frame with unit z, as two (h, w)
    float32 arrays x = (u - cx) / fx and y = (v - cy) / fy (cached: it depends on the
    intrinsics only)."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    x = (u - np.float32(cx)) / np.float32(fx)
    y = (v - np.float32(cy)) / np.float32(fy)
    x.flags.writeable = False
    y.flags.writeable = False
    return x, y


def _mesh_window(v: np.ndarray, cfg: CameraConfig, pose: np.ndarray, pad: int
                 ) -> tuple[int, int, int, int] | None:
    """Pixel rows and columns (r0, r1, c0, c1) that can see mesh vertices ``v``, or None
    when it is out of view; the whole frame when part of it is behind the camera."""
    cam = (np.asarray(v, dtype=np.float64) - pose[:3, 3]) @ pose[:3, :3]
    if (cam[:, 2] <= 1e-6).any():
        return 0, cfg.height, 0, cfg.width
    u = cfg.fx * cam[:, 0] / cam[:, 2] + cfg.cx
    w = cfg.fy * cam[:, 1] / cam[:, 2] + cfg.cy
    c0, c1 = int(np.floor(u.min())) - pad, int(np.ceil(u.max())) + pad + 1
    r0, r1 = int(np.floor(w.min())) - pad, int(np.ceil(w.max())) + pad + 1
    c0, c1, r0, r1 = max(c0, 0), min(c1, cfg.width), max(r0, 0), min(r1, cfg.height)
    if c0 >= c1 or r0 >= r1:
        return None
    return r0, r1, c0, c1


def render_depth(meshes: Sequence[Mesh], cfg: CameraConfig, pose: np.ndarray | None = None,
                 rng: np.random.Generator | None = None,
                 table: tuple[tuple[float, float], tuple[float, float]] | None = None,
                 ) -> Render:
    """Render the z-depth the camera sees: a table rectangle at z = 0 (x and y ranges, if
    given) and the meshes (world frame), ray-cast with Open3D's RaycastingScene.

    The table is intersected analytically and only the pixels that can see a mesh are ray
    cast, which keeps a 640 x 480 frame of a small object to a few thousand cast rays. With
    noise enabled and ``rng`` given, each pixel's ray passes through a point displaced by the
    lateral noise; the depth noise itself is added by ``add_noise``. Mesh ids: 0 the table,
    i + 1 the i-th mesh, -1 nothing. Arrays are float32: at 4 m its resolution is 0.5 µm.
    """
    pose = camera_pose(cfg) if pose is None else pose
    h, w = cfg.height, cfg.width
    x, y = _base_rays(w, h, cfg.fx, cfg.fy, cfg.cx, cfg.cy)
    n = cfg.noise
    if n.enabled and rng is not None and n.lateral_px > 0:
        x = x + rng.standard_normal((h, w), dtype=np.float32) * np.float32(n.lateral_px / cfg.fx)
        y = y + rng.standard_normal((h, w), dtype=np.float32) * np.float32(n.lateral_px / cfg.fy)
    r = pose[:3, :3].astype(np.float32)
    eye = pose[:3, 3]
    depth = np.full((h, w), np.inf, dtype=np.float32)
    cos = np.zeros((h, w), dtype=np.float32)
    gid = np.full((h, w), -1, dtype=np.int32)
    if table is not None:
        (x0, x1), (y0, y1) = table
        table_hits(x, y, r, eye, np.array([x0, x1, y0, y1]), depth, cos, gid)
    windows = [_mesh_window(v, cfg, pose, 4) for v, _ in meshes]
    if any(win is not None for win in windows):
        o3d = _o3d()
        scene = o3d.t.geometry.RaycastingScene()
        for v, f in meshes:
            scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(v, dtype=np.float32)),
                                o3d.core.Tensor(np.ascontiguousarray(f, dtype=np.uint32)))
        mask = np.zeros((h, w), dtype=bool)
        for win in windows:
            if win is not None:
                r0, r1, c0, c1 = win
                mask[r0:r1, c0:c1] = True
        rows, cols = np.nonzero(mask)
        d_cam = np.stack([x[rows, cols], y[rows, cols]], 1)
        rays = np.empty((len(rows), 6), dtype=np.float32)
        rays[:, :3] = eye
        for i in range(3):
            rays[:, 3 + i] = r[i, 0] * d_cam[:, 0] + r[i, 1] * d_cam[:, 1] + r[i, 2]
        hit = scene.cast_rays(o3d.core.Tensor(rays))
        t_mesh = hit["t_hit"].numpy()
        closer = np.isfinite(t_mesh) & (t_mesh < depth[rows, cols])
        rr, cc = rows[closer], cols[closer]
        normals = hit["primitive_normals"].numpy()[closer]
        depth[rr, cc] = t_mesh[closer]
        d = rays[closer, 3:]
        # Element-wise dot products: no BLAS, whose last bits differ between CPUs.
        dot = normals[:, 0] * d[:, 0] + normals[:, 1] * d[:, 1] + normals[:, 2] * d[:, 2]
        cos[rr, cc] = np.abs(dot) / np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
                                            + d[:, 2] * d[:, 2])
        gid[rr, cc] = hit["geometry_ids"].numpy()[closer].astype(np.int32) + 1
    depth[~np.isfinite(depth)] = 0.0
    return Render(depth, cos, gid)


def render_depth_tiny(meshes: Sequence[Mesh], cfg: CameraConfig, pose: np.ndarray | None = None,
                      ) -> np.ndarray:
    """The same z-depth image (h, w) rendered by pybullet's TinyRenderer (no noise).

    A second, independent renderer, used to cross-check the geometry of render_depth. Its
    projection is symmetric, so the principal point is taken at the image centre.
    """
    import tempfile
    from pathlib import Path

    from grasp_bench.simulation.physics import pybullet_module

    p = pybullet_module()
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
    z = np.asarray(z)
    theta = np.minimum(np.asarray(theta), math.pi / 2 - 1e-3)
    grazing = noise.axial_angle / np.sqrt(np.maximum(z, 1e-6)) * theta**2 / (
        math.pi / 2 - theta) ** 2
    return noise.axial_a + noise.axial_b * (z - noise.axial_c) ** 2 + grazing


def quantise_depth(z: np.ndarray, cfg: CameraConfig) -> np.ndarray:
    """Snap z-depths (m) to the sensor's steps: disparity fx * baseline / z rounded to
    1/subpixel pixels. Zeros stay zero. Keeps the input's float type."""
    z = np.asarray(z)
    fbk = z.dtype.type(cfg.fx * cfg.noise.baseline * cfg.noise.subpixel)
    with np.errstate(divide="ignore"):
        steps = np.round(fbk / z)
    return np.where((z > 0) & (steps > 0), fbk / np.maximum(steps, 1), 0).astype(z.dtype)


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
    """The depth image (h, w, metres, float32) the Kinect would report for ``render``: axial
    noise, disparity quantisation, dropout at grazing angles and depth edges, and the range
    limits. With noise disabled only the range limits apply."""
    depth = np.ascontiguousarray(render.depth, dtype=np.float32)
    n = cfg.noise
    if not n.enabled:
        return range_limit(depth, cfg.min_range, cfg.max_range)
    normal = rng.standard_normal(depth.shape, dtype=np.float32)
    uniform = rng.random(depth.shape, dtype=np.float32)
    params = np.array([n.axial_a, n.axial_b, n.axial_c, n.axial_angle,
                       cfg.fx * n.baseline * n.subpixel, math.radians(n.grazing_start),
                       max(math.radians(n.grazing_end - n.grazing_start), 1e-9), n.edge_jump,
                       n.edge_dropout, cfg.min_range, cfg.max_range])
    cos = np.ascontiguousarray(render.cos_incidence, dtype=np.float32)
    return sensor_noise(depth, cos, normal, uniform, params)


def depth_to_points(depth: np.ndarray, cfg: CameraConfig, pose: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """World-frame points (n, 3) float32 of the valid pixels of a z-depth image, at the pixel
    centres, and their (row, column) pixel indices (n, 2)."""
    if depth.shape != (cfg.height, cfg.width):
        raise ConfigError(
            f"depth image is {depth.shape[1]}x{depth.shape[0]}, the camera config expects "
            f"{cfg.width}x{cfg.height}"
        )
    pose = camera_pose(cfg) if pose is None else pose
    x, y = _base_rays(cfg.width, cfg.height, cfg.fx, cfg.fy, cfg.cx, cfg.cy)
    t = pose[:3, 3].astype(np.float32)
    pts, flat = back_project(np.ascontiguousarray(depth, dtype=np.float32), x, y,
                                     pose[:3, :3].astype(np.float32), t)
    rows, cols = np.divmod(flat, cfg.width)
    return pts, np.stack([rows, cols], axis=1)


def depth_png_bytes(depth: np.ndarray) -> bytes:
    """A 16-bit PNG of the depth image in millimetres (0 = no return), as Kinect tools write."""
    import io

    from PIL import Image

    mm = np.clip(np.round(np.asarray(depth, dtype=np.float64) * 1000.0), 0, 65535)
    mm = mm.astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(mm).save(buf, format="PNG")
    return buf.getvalue()


def project(points: np.ndarray, cfg: CameraConfig, pose: np.ndarray | None = None
            ) -> np.ndarray:
    """Pixel coordinates (n, 2) as (u = column, v = row), float, of world points (n, 3)."""
    pose = camera_pose(cfg) if pose is None else pose
    cam = (np.asarray(points, dtype=np.float64) - pose[:3, 3]) @ pose[:3, :3]
    z = np.maximum(cam[:, 2], 1e-9)
    return np.stack([cfg.fx * cam[:, 0] / z + cfg.cx, cfg.fy * cam[:, 1] / z + cfg.cy], axis=1)

# --------------------------------------------------------------------------- compiled loops
# Compiled with numba. They use only +, -, *, /, sqrt (exact in IEEE arithmetic) and the C
# library's acos in float64, never fastmath or a BLAS product, so they give the same bits on
# every x86-64 CPU; random numbers are drawn by numpy beforehand and passed in. Compiled
# functions are cached on disk beside this file (numba's ``cache=True``): the first call on a
# fresh install compiles for a few seconds, later processes load the cache.

@njit(cache=True)
def table_hits(x: np.ndarray, y: np.ndarray, r: np.ndarray, eye: np.ndarray,
               bounds: np.ndarray, depth: np.ndarray, cos: np.ndarray,
               gid: np.ndarray) -> None:  # pragma: no cover - compiled
    """Where each pixel ray (optical-frame direction (x, y, 1), float32 (h, w)) meets the
    table z = 0 inside ``bounds`` (x0, x1, y0, y1): writes its distance along the ray in units
    of the optical axis (= z-depth), the cosine of incidence, and mesh id 0, in place."""
    h, w = x.shape
    ex, ey, ez = np.float32(eye[0]), np.float32(eye[1]), np.float32(eye[2])
    x0, x1 = np.float32(bounds[0]), np.float32(bounds[1])
    y0, y1 = np.float32(bounds[2]), np.float32(bounds[3])
    one = np.float32(1.0)
    for i in range(h):
        for j in range(w):
            a, b = x[i, j], y[i, j]
            dz = r[2, 0] * a + r[2, 1] * b + r[2, 2]
            if dz >= 0:
                continue
            t = -ez / dz
            px = ex + t * (r[0, 0] * a + r[0, 1] * b + r[0, 2])
            py = ey + t * (r[1, 0] * a + r[1, 1] * b + r[1, 2])
            if px < x0 or px > x1 or py < y0 or py > y1 or t >= depth[i, j]:
                continue
            depth[i, j] = t
            cos[i, j] = -dz / np.float32(math.sqrt(a * a + b * b + one))
            gid[i, j] = 0


@njit(cache=True)
def sensor_noise(depth: np.ndarray, cos: np.ndarray, normal: np.ndarray, uniform: np.ndarray,
                 params: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """The Kinect's reading of a true z-depth frame (float32 (h, w), 0 = no hit).

    ``params``: axial a, b, c, angle coefficient; f * baseline * subpixel; grazing start and
    span (rad); edge jump (m), edge dropout; min and max range (m). Per pixel: Gaussian
    axial noise of the Nguyen sigma (``normal`` holds standard normal draws), disparity
    quantisation, dropout with a probability rising over the grazing span and raised next to
    depth jumps (``uniform`` holds the uniform draws), then the range limits.
    """
    a, b, c, k_angle = params[0], params[1], params[2], params[3]
    fbk = np.float32(params[4])
    g0, span, jump, p_edge = params[5], params[6], params[7], params[8]
    lo, hi = params[9], params[10]
    half_pi = 0.5 * math.pi
    h, w = depth.shape
    out = np.zeros((h, w), dtype=np.float32)
    for i in range(h):
        for j in range(w):
            z = np.float64(depth[i, j])
            if z <= 0:
                continue
            cz = min(max(np.float64(cos[i, j]), 0.0), 1.0)
            theta = min(math.acos(cz), half_pi - 1e-3)
            sigma = (a + b * (z - c) ** 2
                     + k_angle / math.sqrt(z) * theta**2 / (half_pi - theta) ** 2)
            noisy = max(np.float32(z + np.float64(normal[i, j]) * sigma), np.float32(1e-3))
            steps = np.rint(fbk / noisy)  # float32, as quantise_depth computes it
            if steps < 1:
                continue
            zq = fbk / steps
            p = min(max((theta - g0) / span, 0.0), 1.0)
            edge = False
            for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                ni, nj = i + di, j + dj
                if 0 <= ni < h and 0 <= nj < w and depth[ni, nj] > 0:
                    if abs(np.float64(depth[ni, nj]) - z) > jump:
                        edge = True
            if edge:
                p = 1.0 - (1.0 - p) * (1.0 - p_edge)
            if uniform[i, j] < p:
                continue
            if lo <= zq <= hi:
                out[i, j] = zq
    return out


@njit(cache=True)
def range_limit(depth: np.ndarray, lo: float, hi: float) -> np.ndarray:  # pragma: no cover
    """The frame with returns outside [lo, hi] metres set to 0 (an ideal sensor)."""
    h, w = depth.shape
    out = np.zeros((h, w), dtype=np.float32)
    for i in range(h):
        for j in range(w):
            z = depth[i, j]
            if z > 0 and lo <= z <= hi:
                out[i, j] = z
    return out


@njit(cache=True)
def back_project(depth: np.ndarray, x: np.ndarray, y: np.ndarray, r: np.ndarray,
                 t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """World points (n, 3) float32 of the pixels with a return, in row-major pixel order,
    and their flat pixel indices: p = R (x z, y z, z) + t, in float32."""
    h, w = depth.shape
    n = 0
    for i in range(h):
        for j in range(w):
            if depth[i, j] > 0:
                n += 1
    pts = np.empty((n, 3), dtype=np.float32)
    flat = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(h):
        for j in range(w):
            z = depth[i, j]
            if z > 0:
                xz, yz = x[i, j] * z, y[i, j] * z
                for m in range(3):
                    pts[k, m] = r[m, 0] * xz + r[m, 1] * yz + r[m, 2] * z + t[m]
                flat[k] = i * w + j
                k += 1
    return pts, flat
