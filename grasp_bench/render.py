"""Headless pictures of meshes: ray-cast shaded views and the catalogue's contact sheet."""

from __future__ import annotations

import io
import os
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import BadMeshError, GraspBenchError


def _open3d() -> Any:
    """open3d, typed as Any: its bundled stubs are partial (Tensor, RaycastingScene)."""
    import importlib

    return importlib.import_module("open3d")

__all__ = ["SheetItem", "contact_sheet", "grasp_sheet", "render_mesh", "save_png"]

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


@dataclass(frozen=True)
class SheetItem:
    """One object of a contact sheet.

    Attributes
    ----------
    name : str
        Object name, shown under its thumbnail.
    group : str
        Block the object belongs to (e.g. its class name); blocks appear in the order their
        groups first appear in the item list.
    vertices : numpy.ndarray, shape (n, 3), float
        Vertex positions, metres, z up.
    faces : numpy.ndarray, shape (m, 3), int
        Triangle vertex indices.
    caption : str
        Small second label line, e.g. the real extents "120×80×60 mm" (thumbnails are each
        scaled to fill their frame, so the picture alone does not tell the size).
    """

    name: str
    group: str
    vertices: np.ndarray
    faces: np.ndarray
    caption: str = ""


def _part_path(out) -> tuple[pathlib.Path, pathlib.Path]:
    """Return ``(out, out + '.part')`` with the parent folder created, or raise."""
    out = pathlib.Path(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GraspBenchError(
            f"cannot create the folder for {out}: {exc.strerror or exc}; "
            "choose an output path in a writable folder"
        ) from None
    return out, out.with_name(out.name + ".part")


def _finish(part: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    """Atomically move the finished ``part`` file to ``out``."""
    os.replace(part, out)
    return out


def save_png(image: np.ndarray, out) -> pathlib.Path:
    """Write one RGB image as a PNG file.

    The file is written to ``out`` + ``.part`` and then renamed, so ``out`` is never left
    half-written; parent folders are created.

    Parameters
    ----------
    image : numpy.ndarray, shape (h, w, 3), uint8
        RGB image, row 0 at the top.
    out : str or pathlib.Path
        Destination PNG path.

    Returns
    -------
    pathlib.Path
        ``out``.
    """
    from PIL import Image

    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise GraspBenchError(
            f"image must be an (h, w, 3) uint8 array; found {image.shape} {image.dtype}"
        )
    out, part = _part_path(out)
    try:
        Image.fromarray(image).save(part, format="PNG")
        return _finish(part, out)
    except OSError as exc:
        part.unlink(missing_ok=True)
        raise GraspBenchError(f"cannot write {out}: {exc.strerror or exc}") from None


def save_figure(fig: Any, out) -> pathlib.Path:
    """Write a matplotlib figure as a PNG (atomically, like save_png) and close it."""
    import matplotlib.pyplot as plt

    from .meshes import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    out = pathlib.Path(out)
    write_atomic(out, buf.getvalue())
    return out


def _fit(text: str, max_px: float, measure) -> str:
    """Return ``text``, shortened with an ellipsis until ``measure(text)`` is ≤ ``max_px``."""
    if measure(text) <= max_px:
        return text
    lo, hi = 0, len(text)
    # Binary search on the kept prefix length; width grows monotonically with it.
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if measure(text[:mid] + "…") <= max_px:
            lo = mid
        else:
            hi = mid - 1
    return text[:lo] + "…"


def contact_sheet(
    items: Sequence[SheetItem],
    out: pathlib.Path | str,
    *,
    title: str = "",
    columns: int = 12,
    thumb_px: int = 160,
) -> pathlib.Path:
    """Render every item and write one PNG contact sheet.

    Items are grouped by ``group`` (blocks in order of first appearance, items in their given
    order within a block); each block starts with a bold heading and a thin rule, then rows of
    ``columns`` thumbnails, each labelled with the item's name and, smaller, its caption.
    Labels too wide for a thumbnail are shortened with an ellipsis. The sheet is composed at
    exact pixel positions on a matplotlib Agg figure (no pyplot, no display).

    Parameters
    ----------
    items : sequence of SheetItem
        Objects to draw.
    out : str or pathlib.Path
        Destination PNG path; written to ``out`` + ``.part`` and then renamed, parent folders
        are created.
    title : str
        Heading of the whole sheet; none if empty.
    columns : int
        Thumbnails per row.
    thumb_px : int
        Side of each square thumbnail, pixels.

    Returns
    -------
    pathlib.Path
        ``out``.

    Raises
    ------
    GraspBenchError
        ``items`` is empty, or the output folder cannot be created or written.
    BadMeshError
        An item's mesh cannot be rendered; the message names the item.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.font_manager import FontProperties
    from matplotlib.transforms import IdentityTransform

    if len(items) == 0:
        raise GraspBenchError("nothing to draw: contact_sheet got an empty list of items")
    if columns < 1 or thumb_px < 8:
        raise GraspBenchError(
            f"columns must be ≥ 1 and thumb_px ≥ 8; found columns={columns}, thumb_px={thumb_px}"
        )
    out, part = _part_path(out)

    groups: dict[str, list[SheetItem]] = {}
    for item in items:
        groups.setdefault(item.group, []).append(item)

    thumbs = {}
    for i, item in enumerate(items):
        try:
            thumbs[i] = render_mesh(item.vertices, item.faces, size=(thumb_px, thumb_px))
        except BadMeshError as exc:
            raise BadMeshError(f"sheet item {item.name!r}: {exc}") from None
    index = {id(item): i for i, item in enumerate(items)}

    # Layout in pixels at 100 dpi (1 pt = 100/72 px); font sizes follow the thumbnail size.
    dpi = 100.0
    px = dpi / 72.0
    name_pt = float(np.clip(thumb_px / 20.0, 6.0, 10.0))
    cap_pt = name_pt - 1.5
    head_pt, title_pt = name_pt + 4.0, name_pt + 7.0
    margin = 24
    gap = max(6, thumb_px // 14)
    label_h = int(np.ceil(1.35 * px * (name_pt + cap_pt))) + 6
    cell_w, cell_h = thumb_px + gap, thumb_px + label_h + gap
    head_h = int(np.ceil(2.0 * px * head_pt))
    group_gap = int(np.ceil(0.8 * head_h))
    title_h = int(np.ceil(2.2 * px * title_pt)) if title else 0
    ncols = min(columns, max(len(g) for g in groups.values()))
    width = 2 * margin + ncols * cell_w - gap
    height = 2 * margin + title_h - gap
    for k, members in enumerate(groups.values()):
        rows = -(-len(members) // columns)
        height += (group_gap if k else 0) + head_h + rows * cell_h

    canvas = np.full((height, width, 3), 255, dtype=np.uint8)
    texts: list[tuple[float, float, str, float, str, str]] = []  # x, y_top, text, pt, weight, c
    y = margin
    if title:
        texts.append((margin, y, title, title_pt, "bold", "#111111"))
        y += title_h
    frame = np.array([222, 222, 222], dtype=np.uint8)
    for k, (group, members) in enumerate(groups.items()):
        y += group_gap if k else 0
        texts.append((margin, y, f"{group}  ({len(members)})", head_pt, "bold", "#111111"))
        rule_y = y + head_h - 6
        canvas[rule_y, margin : width - margin] = (190, 190, 190)
        y += head_h
        for j, item in enumerate(members):
            r, c = divmod(j, columns)
            x0, y0 = margin + c * cell_w, y + r * cell_h
            canvas[y0 : y0 + thumb_px, x0 : x0 + thumb_px] = thumbs[index[id(item)]]
            # A faint frame shows the thumbnail's extent against the white page.
            canvas[y0, x0 : x0 + thumb_px] = frame
            canvas[y0 + thumb_px - 1, x0 : x0 + thumb_px] = frame
            canvas[y0 : y0 + thumb_px, x0] = frame
            canvas[y0 : y0 + thumb_px, x0 + thumb_px - 1] = frame
            ty: float = y0 + thumb_px + 3
            texts.append((x0, ty, item.name, name_pt, "normal", "#111111"))
            if item.caption:
                cy = ty + 1.35 * px * name_pt
                texts.append((x0, cy, item.caption, cap_pt, "normal", "#666666"))
        y += -(-len(members) // columns) * cell_h

    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="white")
    agg = FigureCanvasAgg(fig)
    renderer = agg.get_renderer()
    fig.figimage(canvas, xo=0, yo=0, origin="upper", resize=False)
    for x, ty, text, pt, weight, colour in texts:
        prop = FontProperties(size=pt, weight=weight)

        def measure(s: str, prop=prop) -> float:
            return renderer.get_text_width_height_descent(s, prop, ismath=False)[0]

        # Headings may use the whole width; labels only their thumbnail's.
        limit = width - margin - x if weight == "bold" else thumb_px
        # Display coordinates put the origin at the bottom left, hence height - y.
        fig.text(
            x, height - ty, _fit(text, limit, measure), fontproperties=prop, color=colour,
            va="top", ha="left", transform=IdentityTransform(), parse_math=False,
        )
    try:
        with open(part, "wb") as fh:
            agg.print_png(fh)
        return _finish(part, out)
    except OSError as exc:
        part.unlink(missing_ok=True)
        raise GraspBenchError(f"cannot write {out}: {exc.strerror or exc}") from None


#: Colours of the capture picture by mesh id: table, object, basket (linear RGB).
_SCENE_COLOURS = np.array([[0.80, 0.78, 0.74], [0.55, 0.65, 0.80], [0.65, 0.50, 0.35]])


def cloud_overlay(cos_incidence: np.ndarray, mesh_id: np.ndarray, uv: np.ndarray, *,
                  object_id: int = 1, margin: int = 30, min_size: int = 480, dot_px: int = 2,
                  dot_colour: tuple[int, int, int] = (220, 30, 30)) -> np.ndarray:
    """The camera's view of a scene, shaded by incidence, with a cloud drawn over it.

    Parameters
    ----------
    cos_incidence : (h, w) float, cosine of each pixel's incidence angle (0 where no hit).
    mesh_id : (h, w) int, which mesh each pixel shows (0 table, 1 object, 2 basket; -1 none).
    uv : (n, 2) float, pixel coordinates (column, row) of the cloud's points.
    object_id : the mesh to crop around, with ``margin`` pixels on each side; the crop is
        enlarged by a whole factor to at least ``min_size`` pixels on its longer side, and
        the points are drawn as ``dot_px`` squares on the enlarged image.

    Returns
    -------
    (h', w', 3) uint8 RGB.
    """
    h, w = mesh_id.shape
    rs, cs = np.nonzero(mesh_id == object_id)
    if len(rs):
        r0, r1 = max(rs.min() - margin, 0), min(rs.max() + margin + 1, h)
        c0, c1 = max(cs.min() - margin, 0), min(cs.max() + margin + 1, w)
    else:
        r0, r1, c0, c1 = 0, h, 0, w
    ids = mesh_id[r0:r1, c0:c1]
    colour = _SCENE_COLOURS[np.clip(ids, 0, len(_SCENE_COLOURS) - 1)]
    shade = (0.35 + 0.65 * np.clip(cos_incidence[r0:r1, c0:c1], 0.0, 1.0))[..., None]
    img = np.where((ids >= 0)[..., None], colour * shade, 1.0)
    img = (np.clip(img, 0.0, 1.0) ** (1 / 2.2) * 255).astype(np.uint8)
    k = max(1, -(-min_size // max(img.shape[:2])))
    img = np.repeat(np.repeat(img, k, axis=0), k, axis=1)
    cols = np.round((np.asarray(uv)[:, 0] - c0 + 0.5) * k - 0.5).astype(int)
    rows = np.round((np.asarray(uv)[:, 1] - r0 + 0.5) * k - 0.5).astype(int)
    for dr in range(-(dot_px // 2), dot_px - dot_px // 2):
        for dc in range(-(dot_px // 2), dot_px - dot_px // 2):
            r, c = rows + dr, cols + dc
            ok = (r >= 0) & (r < img.shape[0]) & (c >= 0) & (c < img.shape[1])
            img[r[ok], c[ok]] = dot_colour
    return img


def grasp_sheet(points: np.ndarray, grasps: Sequence[tuple[np.ndarray, np.ndarray, float, float]],
                out: str | os.PathLike[str], *, columns: int = 4, gripper: Any = None,
                title: str = "") -> pathlib.Path:
    """A PNG of grasps over a cloud, one panel each, as in the thesis' Figure 4.5: the cloud
    in dark blue, the gripper's three boxes in light blue with red edges, the table plane in
    light blue. ``grasps``: (position (3,), quaternion (4,), width, fitness) tuples."""

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    from .gripper import GripperConfig, box_corners, world_boxes

    g = gripper if gripper is not None else GripperConfig()
    pts = np.asarray(points, dtype=np.float64)
    n = max(len(grasps), 1)
    cols = min(columns, n)
    rows = -(-n // cols)
    fig = plt.figure(figsize=(3.2 * cols, 3.2 * rows + (0.4 if title else 0)), dpi=100)
    # Corner index = 4 sx + 2 sy + sz: the 6 faces and 12 edges of a box.
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    centre = pts.mean(axis=0)
    span = 0.16
    for k, (pos, q, width, fit) in enumerate(grasps):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        c, r, h = world_boxes(np.asarray(pos), np.asarray(q), np.asarray(width), g)
        corners = box_corners(c, r, h)
        lo = centre - span / 2
        table = np.array([[lo[0], lo[1], 0], [lo[0] + span, lo[1], 0],
                          [lo[0] + span, lo[1] + span, 0], [lo[0], lo[1] + span, 0]])
        ax.add_collection3d(Poly3DCollection([table], facecolor=(0.75, 0.85, 0.95, 0.35)))
        ax.scatter(*pts[::2].T, s=1.0, color=(0.1, 0.15, 0.5), depthshade=False)
        for box in corners:
            ax.add_collection3d(Poly3DCollection([box[list(f)] for f in quads],
                                                 facecolor=(0.6, 0.8, 1.0, 0.35)))
            ax.add_collection3d(Line3DCollection([box[list(e)] for e in edges],
                                                 colors="red", linewidths=0.6))
        ax.set_xlim(centre[0] - span / 2, centre[0] + span / 2)
        ax.set_ylim(centre[1] - span / 2, centre[1] + span / 2)
        ax.set_zlim(0, span)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=35, azim=-60)
        ax.set_axis_off()
        ax.set_title(f"fitness {fit:.2f}, width {100 * width:.1f} cm", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"))
    return save_png(image, out)
