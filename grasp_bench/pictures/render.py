"""Headless pictures of meshes: ray-cast shaded views and the catalogue's contact sheet."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from grasp_bench.errors import BadMeshError, GraspBenchError


def _open3d() -> Any:
    """open3d, typed as Any: its bundled stubs are partial (Tensor, RaycastingScene)."""
    import importlib

    return importlib.import_module("open3d")

__all__ = ["render_mesh"]

#: Vertical (or, for a portrait image, horizontal) field of view of the pinhole camera, radians.
#: Narrow enough that perspective does not distort small objects much.
_FOV = np.deg2rad(30.0)
#: Fraction of the shorter image side the bounding sphere's silhouette spans.
_FILL = 0.8
#: Display gamma applied to the linear shade; mild, so dark sides keep some detail.
_GAMMA = 1.0 / 1.2
#: Shading weights: ambient, key light and fill light (Lambert).
_AMBIENT, _KEY, _FILL_LIGHT = 0.3, 0.62, 0.2
#: Ground colours (linear, grey level): under the object, in shadow, and far away (white).
_GROUND, _SHADOW = 0.93, 0.8
#: Ground fades from `_GROUND` to white between these multiples of the bounding radius.
_GROUND_FADE = (1.4, 3.2)


def _check_mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(vertices, faces)`` as float64 (n, 3) and int64 (m, 3), or raise BadMeshError."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise BadMeshError(f"vertices must have shape (n, 3); found {v.shape}")
    if f.size == 0:
        raise BadMeshError("mesh has no faces; nothing to render")
    if f.ndim != 2 or f.shape[1] != 3:
        raise BadMeshError(f"faces must have shape (m, 3); found {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        raise BadMeshError(f"faces must be integer vertex indices; found dtype {f.dtype}")
    if not np.isfinite(v).all():
        raise BadMeshError(
            f"mesh has {int((~np.isfinite(v)).any(axis=1).sum())} non-finite vertices (NaN/inf)"
        )
    f = f.astype(np.int64, copy=False)
    if f.min() < 0 or f.max() >= len(v):
        raise BadMeshError(
            f"face indices must lie in [0, {len(v) - 1}]; found [{f.min()}, {f.max()}]"
        )
    return v, f


def _camera(
    elevation: float, azimuth: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return unit ``(towards_camera, right, up)`` vectors (world frame) of the orbit camera.

    ``right`` is written in closed form from the azimuth rather than as ``forward × z``, so the
    camera stays defined when looking straight down (elevation = ±π/2).
    """
    ce, se = np.cos(elevation), np.sin(elevation)
    ca, sa = np.cos(azimuth), np.sin(azimuth)
    back = np.array([ce * ca, ce * sa, se])
    right = np.array([-sa, ca, 0.0])
    up = np.cross(right, -back)
    return back, right, up


def render_mesh(
    vertices,
    faces,
    *,
    size: tuple[int, int] = (256, 256),
    elevation: float = 0.6,
    azimuth: float = -0.9,
    color: tuple[float, float, float] = (0.55, 0.65, 0.8),
) -> np.ndarray:
    """Ray-cast a shaded picture of a triangle mesh.

    The camera orbits the centre of the mesh's axis-aligned bounding box at the given
    elevation and azimuth, at the distance where the bounding sphere (about that centre) spans
    ~80 % of the shorter image side, so every object fills its frame whatever its size. Each
    pixel casts one ray, and pixels on an edge (silhouette, crease, shadow) 4 more that are
    averaged in (antialiasing at a fraction of the cost of 2× supersampling); hits are shaded
    with Lambert key + fill lights fixed relative to the camera plus ambient, using the hit
    triangle's normal turned towards the camera (so meshes with inverted winding look right).
    Where the camera is above it, the table plane ``z = min(0, lowest vertex)`` is drawn as a
    light grey ground, fading to white, with the object's shadow on it.

    Parameters
    ----------
    vertices : array_like, shape (n, 3), float
        Vertex positions in metres, world frame, z up.
    faces : array_like, shape (m, 3), int
        Triangle vertex indices.
    size : (int, int)
        Image ``(width, height)`` in pixels.
    elevation : float
        Camera elevation above the xy plane, radians, in [-π/2, π/2].
    azimuth : float
        Camera azimuth about +z, radians, measured from +x towards +y.
    color : (float, float, float)
        Object RGB albedo in [0, 1].

    Returns
    -------
    numpy.ndarray, shape (height, width, 3), uint8
        RGB image, white background, row 0 at the top.

    Raises
    ------
    BadMeshError
        No faces, non-finite vertices, malformed arrays or a zero-size mesh.
    """
    o3d = _open3d()  # heavy; imported only when something is drawn
    v, f = _check_mesh(vertices, faces)
    width, height = int(size[0]), int(size[1])
    if width < 1 or height < 1:
        raise GraspBenchError(f"image size must be positive; found {size}")
    used = v[np.unique(f)]
    lo, hi = used.min(axis=0), used.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = float(np.linalg.norm(used - centre, axis=1).max())
    if not radius > 0.0:
        raise BadMeshError("mesh has zero size (all vertices coincide)")

    # Work in a frame centred on the object, so float32 (all Embree takes) keeps precision
    # even for meshes far from the origin.
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.ascontiguousarray(v - centre, dtype=np.float32)),
        o3d.core.Tensor(np.ascontiguousarray(f, dtype=np.uint32)),
    )

    back, right, up = _camera(elevation, azimuth)
    # Half-extent of the image plane at unit depth; the shorter side gets the nominal FOV.
    half = np.tan(_FOV / 2.0)
    half_x, half_y = (half * width / height, half) if width >= height else (
        half, half * height / width
    )
    # The sphere's silhouette has half-angle asin(r/d); make its tangent _FILL × the half side.
    distance = radius / np.sin(np.arctan(_FILL * half))
    view = _View(
        scene=scene,
        eye=(back * distance).astype(np.float32),
        # Lights fixed relative to the camera, so every view of every object is lit alike:
        # the key from upper left, the fill from the right, both from the camera's side.
        key=_unit(-0.5 * right + 0.55 * up + 0.7 * back),
        fill=_unit(0.7 * right - 0.2 * up + 0.7 * back),
        radius=radius,
        ground_z=min(0.0, float(lo[2])) - float(centre[2]),
    )
    # Pixel (row, col) centre ↦ image-plane offsets at unit depth along right and up.
    sx, sy = 2.0 * half_x / width, 2.0 * half_y / height
    xs = ((np.arange(width) + 0.5) * sx - half_x).astype(np.float32)
    ys = (half_y - (np.arange(height) + 0.5) * sy).astype(np.float32)
    forward, right32, up32 = (-back).astype(np.float32), right.astype(np.float32), up.astype(
        np.float32
    )
    dirs = np.empty((height, width, 3), dtype=np.float32)
    # Two broadcast adds of small (h, 1, 3) and (1, w, 3) terms: no full-size temporaries.
    dirs[:] = ys[:, None, None] * up32 + forward
    dirs += xs[None, :, None] * right32
    grey, on_mesh = _shade(view, dirs.reshape(-1, 3))
    lut = _colour_lut(color)
    image = lut[on_mesh.astype(np.intp), _levels(grey)].astype(np.float32)

    # Adaptive antialiasing: only pixels at a silhouette, crease or shadow edge (a jump in
    # hit/miss or grey level to a 4-neighbour) get 4 more rays on a rotated grid; averaging
    # them costs a fraction of rendering everything at 2×.
    g2, m2 = grey.reshape(height, width), on_mesh.reshape(height, width)
    jump_x = (m2[:, 1:] != m2[:, :-1]) | (np.abs(g2[:, 1:] - g2[:, :-1]) > _EDGE)
    jump_y = (m2[1:, :] != m2[:-1, :]) | (np.abs(g2[1:, :] - g2[:-1, :]) > _EDGE)
    edge = np.zeros((height, width), dtype=bool)
    edge[:, 1:] |= jump_x
    edge[:, :-1] |= jump_x
    edge[1:, :] |= jump_y
    edge[:-1, :] |= jump_y
    rows, cols = np.nonzero(edge)
    if len(rows):
        offsets = np.array(_RGSS, dtype=np.float32)  # (4, 2) sub-pixel (dx, dy), pixels
        sub_x = xs[cols][:, None] + offsets[None, :, 0] * np.float32(sx)
        sub_y = ys[rows][:, None] - offsets[None, :, 1] * np.float32(sy)
        sub_dirs = (
            forward + sub_x.reshape(-1, 1) * right32 + sub_y.reshape(-1, 1) * up32
        ).astype(np.float32)
        sub_grey, sub_mesh = _shade(view, sub_dirs)
        samples = lut[sub_mesh.astype(np.intp), _levels(sub_grey)].reshape(-1, 4, 3)
        flat = rows * width + cols
        image[flat] = (image[flat] + samples.sum(axis=1, dtype=np.float32)) / 5.0
    return (image + 0.5).astype(np.uint8).reshape(height, width, 3)


#: Rotated-grid 4× supersampling pattern, sub-pixel offsets (dx, dy) in pixels.
_RGSS = ((-0.125, -0.375), (0.375, -0.125), (0.125, 0.375), (-0.375, 0.125))
#: Grey-level jump between neighbours (linear) that marks a pixel for antialiasing.
_EDGE = 0.06


def _unit(v: np.ndarray) -> np.ndarray:
    """Return ``v`` scaled to unit length, as float32."""
    return (v / np.linalg.norm(v)).astype(np.float32)


@dataclass(frozen=True)
class _View:
    """What shading a ray needs; all vectors in the object-centred world frame, metres."""

    scene: Any  # open3d.t.geometry.RaycastingScene
    eye: np.ndarray  # (3,) float32, camera centre
    key: np.ndarray  # (3,) float32, unit direction towards the key light
    fill: np.ndarray  # (3,) float32, unit direction towards the fill light
    radius: float  # bounding-sphere radius
    ground_z: float  # height of the table plane


def _shade(view: _View, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cast rays from the eye and return their linear grey level and whether they hit the mesh.

    Parameters
    ----------
    view : _View
        Scene, camera and lights.
    dirs : numpy.ndarray, shape (k, 3), float32
        Ray directions, not necessarily unit: Open3D does not need them normalised, shading only
        uses the sign of normal·ray, and the ground intersection is scale-invariant.

    Returns
    -------
    grey : numpy.ndarray, shape (k,), float32
        Linear brightness in [0, 1] (background 1).
    on_mesh : numpy.ndarray, shape (k,), bool
        Whether the ray hit the mesh (to be tinted with the object colour).
    """
    o3d = _open3d()

    rays = np.empty((len(dirs), 6), dtype=np.float32)
    rays[:, :3] = view.eye
    rays[:, 3:] = dirs
    hit = view.scene.cast_rays(o3d.core.Tensor(rays))
    on_mesh = np.isfinite(hit["t_hit"].numpy())
    idx = np.flatnonzero(on_mesh)

    grey = np.ones(len(dirs), dtype=np.float32)
    n = hit["primitive_normals"].numpy()[idx]  # unit triangle normals
    # Turn each normal towards the camera, so inverted or inconsistent winding still shades.
    towards = np.where(np.einsum("ij,ij->i", n, dirs[idx]) > 0.0, -1.0, 1.0).astype(np.float32)
    n_key, n_fill = towards * (n @ view.key), towards * (n @ view.fill)
    grey[idx] = np.clip(
        _AMBIENT + _KEY * np.clip(n_key, 0.0, None) + _FILL_LIGHT * np.clip(n_fill, 0.0, None),
        0.0,
        1.0,
    )

    eye, key, gz, radius = view.eye, view.key, np.float32(view.ground_z), view.radius
    if eye[2] <= gz:
        return grey, on_mesh  # camera below the table: no ground to see
    # Background rays going down meet the ground plane in front of the camera; only the part
    # near the object is grey (beyond the fade it is white, so skip it).
    down = np.flatnonzero((dirs[:, 2] < 0.0) & ~on_mesh)
    d = dirs[down]
    t_g = (gz - eye[2]) / d[:, 2]
    px, py = eye[0] + t_g * d[:, 0], eye[1] + t_g * d[:, 1]
    a, b = _GROUND_FADE
    rho = np.sqrt(px * px + py * py) * np.float32(1.0 / radius)
    near = np.flatnonzero(rho < b)
    down, px, py, rho = down[near], px[near], py[near], rho[near]
    fade = np.clip((rho - np.float32(a)) * np.float32(1.0 / (b - a)), 0.0, 1.0)
    fade = fade * fade * (3.0 - 2.0 * fade)  # smoothstep: no visible edge to the disc
    # Shadow: a second cast towards the key light, only from the ground points whose light ray
    # passes through the bounding sphere (the rest cannot be shadowed).
    along = px * key[0] + py * key[1] + gz * key[2]
    off2 = px * px + py * py + gz * gz - along * along
    maybe = np.flatnonzero((along < 0.0) & (off2 < np.float32(radius * radius)))
    shadow_rays = np.empty((len(maybe), 6), dtype=np.float32)
    shadow_rays[:, 0], shadow_rays[:, 1] = px[maybe], py[maybe]
    shadow_rays[:, 2] = gz + np.float32(1e-4 * radius)  # just above the plane, not on it
    shadow_rays[:, 3:] = key
    blocked = np.zeros(len(down), dtype=bool)
    if len(maybe):
        blocked[maybe] = np.isfinite(
            view.scene.cast_rays(o3d.core.Tensor(shadow_rays))["t_hit"].numpy()
        )
    g = np.where(blocked, np.float32(_SHADOW), np.float32(_GROUND))
    grey[down] = g + (1.0 - g) * fade
    return grey, on_mesh


def _colour_lut(color: tuple[float, float, float]) -> np.ndarray:
    """Return the (2, 1024, 3) float32 sRGB-ish [background | object] × grey-level table.

    Gamma and tint through one lookup are much cheaper per pixel than pow and a multiply;
    gamma can go on the grey level alone since (tint·grey)^γ = tint^γ · grey^γ.
    """
    levels = np.linspace(0.0, 1.0, 1024)[:, None] ** _GAMMA
    tints = np.stack([np.ones(3), np.clip(np.asarray(color, dtype=np.float64), 0, 1) ** _GAMMA])
    return (tints[:, None, :] * levels[None, :, :] * 255.0).astype(np.float32)


def _levels(grey: np.ndarray) -> np.ndarray:
    """Return the lookup-table row (0..1023) of each linear grey level in [0, 1]."""
    return (np.clip(grey, 0.0, 1.0) * np.float32(1023.0) + np.float32(0.5)).astype(np.intp)
