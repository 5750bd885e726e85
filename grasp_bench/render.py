"""Headless pictures of meshes: ray-cast shaded views and the catalogue's contact sheet."""

from __future__ import annotations

import os
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import BadMeshError, GraspBenchError

__all__ = ["SheetItem", "contact_sheet", "render_mesh", "save_png"]

#: Vertical (or, for a portrait image, horizontal) field of view of the pinhole camera, radians.
#: Narrow enough that perspective does not distort small objects much.
_FOV = np.deg2rad(30.0)
#: Fraction of the shorter image side the bounding sphere's silhouette spans.
_FILL = 0.8
#: Supersampling factor: render this many times larger, then downsample (antialiasing).
_SUPERSAMPLE = 2
#: Display gamma applied to the linear shade; mild, so dark sides keep some detail.
_GAMMA = 1.0 / 1.2
#: Shading weights: ambient, key light and fill light (Lambert).
_AMBIENT, _KEY, _FILL_LIGHT = 0.22, 0.68, 0.18
#: Ground colours (linear, grey level): under the object, in shadow, and far away (white).
_GROUND, _SHADOW = 0.88, 0.72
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
    pixel casts one ray (at 2× resolution, then downsampled for antialiasing); hits are shaded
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
    import open3d as o3d  # heavy; imported only when something is drawn
    from PIL import Image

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
    w2, h2 = width * _SUPERSAMPLE, height * _SUPERSAMPLE
    # Half-extent of the image plane at unit depth; the shorter side gets the nominal FOV.
    half = np.tan(_FOV / 2.0)
    half_x, half_y = (half * w2 / h2, half) if w2 >= h2 else (half, half * h2 / w2)
    # The sphere's silhouette has half-angle asin(r/d); make its tangent _FILL × the half side.
    distance = radius / np.sin(np.arctan(_FILL * half))
    eye = back * distance

    # Ray directions stay unnormalised (forward + x·right + y·up): Open3D does not need unit
    # directions, the shading only uses the sign of normal·ray, and the ground intersection
    # is scale-invariant. Everything is float32 and flat (one row per pixel) for speed.
    xs = (((np.arange(w2) + 0.5) / w2 * 2.0 - 1.0) * half_x).astype(np.float32)
    ys = ((1.0 - (np.arange(h2) + 0.5) / h2 * 2.0) * half_y).astype(np.float32)
    rays = np.empty((h2, w2, 6), dtype=np.float32)
    rays[..., :3] = eye
    # Two broadcast adds of small (h2, 1, 3) and (1, w2, 3) terms: no full-size temporaries.
    rays[..., 3:] = ys[:, None, None] * up.astype(np.float32) - back.astype(np.float32)
    rays[..., 3:] += xs[None, :, None] * right.astype(np.float32)
    rays = rays.reshape(-1, 6)
    dirs = rays[:, 3:]
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    on_mesh = np.isfinite(hit["t_hit"].numpy())
    idx = np.flatnonzero(on_mesh)

    # Lights fixed relative to the camera, so every view of every object is lit alike: the key
    # from upper left, the fill from the right, both from the camera's side.
    key = -0.45 * right + 0.65 * up + 0.6 * back
    fill = 0.7 * right - 0.2 * up + 0.7 * back
    key, fill = key / np.linalg.norm(key), fill / np.linalg.norm(fill)

    # Per-pixel grey level (linear) and tint; gamma is applied to the grey level only, since
    # (tint·grey)^γ = tint^γ · grey^γ.
    grey = np.ones(len(rays), dtype=np.float32)
    n = hit["primitive_normals"].numpy()[idx]  # unit triangle normals
    towards = np.where(np.einsum("ij,ij->i", n, dirs[idx]) > 0.0, -1.0, 1.0).astype(np.float32)
    n_key = towards * (n @ key.astype(np.float32))
    n_fill = towards * (n @ fill.astype(np.float32))
    grey[idx] = np.clip(
        _AMBIENT + _KEY * np.clip(n_key, 0.0, None) + _FILL_LIGHT * np.clip(n_fill, 0.0, None),
        0.0,
        1.0,
    )

    ground_z = min(0.0, float(lo[2])) - centre[2]
    if eye[2] > ground_z:
        # Background rays going down meet the ground plane in front of the camera; only the
        # part near the object is grey (beyond the fade it is white, so skip it).
        dz = dirs[:, 2]
        down = np.flatnonzero(~on_mesh & (dz < 0.0))
        t_g = (ground_z - eye[2]) / dz[down]
        p = eye + t_g[:, None] * dirs[down]
        rho = np.linalg.norm(p[:, :2], axis=1) / radius
        a, b = _GROUND_FADE
        near = rho < b
        down, p, rho = down[near], p[near], rho[near]
        fade = np.clip((rho - a) / (b - a), 0.0, 1.0)
        fade = fade * fade * (3.0 - 2.0 * fade)  # smoothstep: no visible edge to the disc
        # Shadow: a second cast from each ground point towards the key light.
        shadow_rays = np.empty((len(p), 6), dtype=np.float32)
        shadow_rays[:, :3] = p
        shadow_rays[:, 2] += 1e-4 * radius  # start just above the plane, not on it
        shadow_rays[:, 3:] = key
        blocked = np.isfinite(scene.cast_rays(o3d.core.Tensor(shadow_rays))["t_hit"].numpy())
        g = np.where(blocked, _SHADOW, _GROUND)
        grey[down] = g + (1.0 - g) * fade

    tint = np.where(
        on_mesh[:, None], np.asarray(color, np.float32) ** _GAMMA, np.float32(1.0)
    )
    image = (grey[:, None] ** _GAMMA * tint * 255.0 + 0.5).astype(np.uint8)
    image = image.reshape(h2, w2, 3)
    if _SUPERSAMPLE > 1:
        image = np.asarray(
            Image.fromarray(image).resize((width, height), Image.Resampling.LANCZOS)
        )
    return image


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
            ty = y0 + thumb_px + 3
            texts.append((x0, ty, item.name, name_pt, "normal", "#111111"))
            if item.caption:
                texts.append((x0, ty + 1.35 * px * name_pt, item.caption, cap_pt, "normal", "#666666"))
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
