"""Pictures made of many renders: the catalogue's contact sheet, a capture's cloud drawn
over its view, and a sheet of grasps on a cloud."""

from __future__ import annotations

import io
import os
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from grasp_bench.errors import BadMeshError, GraspBenchError
from grasp_bench.images import finish_part, part_path, save_png
from grasp_bench.pictures.render import render_mesh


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
    if len(items) == 0:
        raise GraspBenchError("nothing to draw: contact_sheet got an empty list of items")
    if columns < 1 or thumb_px < 8:
        raise GraspBenchError(
            f"columns must be ≥ 1 and thumb_px ≥ 8; found columns={columns}, thumb_px={thumb_px}"
        )
    out, part = part_path(out)
    groups: dict[str, list[SheetItem]] = {}
    for item in items:
        groups.setdefault(item.group, []).append(item)
    thumbs = _thumbnails(items, thumb_px)
    layout = _SheetLayout.plan(groups, columns, thumb_px, title)
    canvas, texts = _compose(groups, thumbs, layout, title)
    agg = _draw(canvas, texts, layout)
    try:
        with open(part, "wb") as fh:
            agg.print_png(fh)
        return finish_part(part, out)
    except OSError as exc:
        part.unlink(missing_ok=True)
        raise GraspBenchError(f"cannot write {out}: {exc.strerror or exc}") from None


def _thumbnails(items: Sequence[SheetItem], thumb_px: int) -> dict[int, np.ndarray]:
    """Each item's ``(thumb_px, thumb_px, 3)`` uint8 render, keyed by ``id(item)``."""
    thumbs = {}
    for item in items:
        try:
            thumbs[id(item)] = render_mesh(item.vertices, item.faces, size=(thumb_px, thumb_px))
        except BadMeshError as exc:
            raise BadMeshError(f"sheet item {item.name!r}: {exc}") from None
    return thumbs


@dataclass(frozen=True)
class _SheetLayout:
    """Where everything of a contact sheet goes: sizes in pixels at 100 dpi (1 pt = 100/72
    px), font sizes in points, all following the thumbnail size."""

    thumb_px: int
    columns: int
    dpi: float
    px: float
    name_pt: float
    cap_pt: float
    head_pt: float
    title_pt: float
    margin: int
    gap: int
    cell_w: int
    cell_h: int
    head_h: int
    group_gap: int
    title_h: int
    width: int
    height: int

    @classmethod
    def plan(cls, groups: dict[str, list[SheetItem]], columns: int, thumb_px: int,
             title: str) -> _SheetLayout:
        """The layout of ``groups`` in rows of ``columns``, under ``title`` if any."""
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
        return cls(thumb_px, columns, dpi, px, name_pt, cap_pt, head_pt, title_pt, margin, gap,
                   cell_w, cell_h, head_h, group_gap, title_h, width, height)


#: One label of a sheet: x, y of its top (pixels from the top left), text, size (pt),
#: weight, colour.
_Text = tuple[float, float, str, float, str, str]


def _compose(groups: dict[str, list[SheetItem]], thumbs: dict[int, np.ndarray],
             layout: _SheetLayout, title: str) -> tuple[np.ndarray, list[_Text]]:
    """The sheet's pixels ``(height, width, 3)`` uint8 (thumbnails, frames, rules) and its
    labels, block after block."""
    lay = layout
    canvas = np.full((lay.height, lay.width, 3), 255, dtype=np.uint8)
    texts: list[_Text] = []
    y = lay.margin
    if title:
        texts.append((lay.margin, y, title, lay.title_pt, "bold", "#111111"))
        y += lay.title_h
    for k, (group, members) in enumerate(groups.items()):
        y += lay.group_gap if k else 0
        texts.append((lay.margin, y, f"{group}  ({len(members)})", lay.head_pt, "bold",
                      "#111111"))
        rule_y = y + lay.head_h - 6
        canvas[rule_y, lay.margin : lay.width - lay.margin] = (190, 190, 190)
        y += lay.head_h
        for j, item in enumerate(members):
            r, c = divmod(j, lay.columns)
            x0, y0 = lay.margin + c * lay.cell_w, y + r * lay.cell_h
            _paste_thumbnail(canvas, thumbs[id(item)], x0, y0)
            ty: float = y0 + lay.thumb_px + 3
            texts.append((x0, ty, item.name, lay.name_pt, "normal", "#111111"))
            if item.caption:
                cy = ty + 1.35 * lay.px * lay.name_pt
                texts.append((x0, cy, item.caption, lay.cap_pt, "normal", "#666666"))
        y += -(-len(members) // lay.columns) * lay.cell_h
    return canvas, texts


def _paste_thumbnail(canvas: np.ndarray, thumb: np.ndarray, x0: int, y0: int) -> None:
    """Put ``thumb`` on ``canvas`` with its top left corner at pixel (x0, y0), framed."""
    n = thumb.shape[0]
    frame = np.array([222, 222, 222], dtype=np.uint8)
    canvas[y0 : y0 + n, x0 : x0 + n] = thumb
    # A faint frame shows the thumbnail's extent against the white page.
    canvas[y0, x0 : x0 + n] = frame
    canvas[y0 + n - 1, x0 : x0 + n] = frame
    canvas[y0 : y0 + n, x0] = frame
    canvas[y0 : y0 + n, x0 + n - 1] = frame


def _draw(canvas: np.ndarray, texts: Sequence[_Text], layout: _SheetLayout) -> Any:
    """A matplotlib Agg canvas with ``canvas`` at exact pixels and every label over it,
    shortened to fit (no pyplot, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.font_manager import FontProperties
    from matplotlib.transforms import IdentityTransform

    width, height, dpi = layout.width, layout.height, layout.dpi
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="white")
    agg = FigureCanvasAgg(fig)
    renderer = agg.get_renderer()
    fig.figimage(canvas, xo=0, yo=0, origin="upper", resize=False)
    for x, ty, text, pt, weight, colour in texts:
        prop = FontProperties(size=pt, weight=weight)

        def measure(s: str, prop=prop) -> float:
            return renderer.get_text_width_height_descent(s, prop, ismath=False)[0]

        # Headings may use the whole width; labels only their thumbnail's.
        limit = width - layout.margin - x if weight == "bold" else layout.thumb_px
        # Display coordinates put the origin at the bottom left, hence height - y.
        fig.text(
            x, height - ty, _fit(text, limit, measure), fontproperties=prop, color=colour,
            va="top", ha="left", transform=IdentityTransform(), parse_math=False,
        )
    return agg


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

    from grasp_bench.simulation.gripper import GripperConfig, box_corners, world_boxes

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
