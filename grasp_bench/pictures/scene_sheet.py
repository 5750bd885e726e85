"""A sheet of clutter scenes, one row a scene: what the camera sees (the settled objects,
each in its own colour, shaded by incidence), the segmented cloud (each point in its
instance's colour, table points grey) and the top grasps (the best kept grasp of each object,
the gripper's boxes over the cloud)."""

from __future__ import annotations

import os
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from grasp_bench.images import save_figure

#: Instance colours (RGB in [0, 1]); instance i takes row i mod len.
PALETTE = np.array([[0.90, 0.35, 0.25], [0.25, 0.55, 0.85], [0.35, 0.70, 0.35],
                    [0.90, 0.70, 0.20], [0.60, 0.40, 0.75], [0.20, 0.75, 0.75],
                    [0.85, 0.45, 0.65], [0.55, 0.45, 0.30]])
_TABLE = np.array([0.82, 0.80, 0.76])


@dataclass(frozen=True)
class ScenePanel:
    """One scene of the sheet: the render's ``cos_incidence`` and ``mesh_id`` (h, w; id 0
    the table, i + 1 object i), the cloud ``points`` (n, 3) and ``instance`` (n,), grasps as
    (position (3,), quaternion (4,), width, instance) and a title."""

    cos_incidence: np.ndarray
    mesh_id: np.ndarray
    points: np.ndarray
    instance: np.ndarray
    grasps: Sequence[tuple[np.ndarray, np.ndarray, float, int]]
    title: str
    grasps_title: str = "best kept grasp of each object"


def instance_colours(instance: np.ndarray) -> np.ndarray:
    """RGB (n, 3) of each point's instance; grey for -1 (the table)."""
    inst = np.asarray(instance, dtype=np.int64)
    out = np.tile(_TABLE * 0.7, (len(inst), 1))
    obj = inst >= 0
    out[obj] = PALETTE[inst[obj] % len(PALETTE)]
    return out


def view_image(cos_incidence: np.ndarray, mesh_id: np.ndarray, margin: int = 20
               ) -> np.ndarray:
    """The camera's view cropped to the objects (with ``margin`` pixels): RGB float (h', w',
    3), each object in its palette colour, the table grey, shaded by incidence."""
    ids = np.asarray(mesh_id)
    rs, cs = np.nonzero(ids > 0)
    if len(rs):
        r0, r1 = max(rs.min() - margin, 0), min(rs.max() + margin + 1, ids.shape[0])
        c0, c1 = max(cs.min() - margin, 0), min(cs.max() + margin + 1, ids.shape[1])
        ids = ids[r0:r1, c0:c1]
        cos = np.asarray(cos_incidence)[r0:r1, c0:c1]
    else:
        cos = np.asarray(cos_incidence)
    colour = np.where((ids > 0)[..., None], PALETTE[np.maximum(ids - 1, 0) % len(PALETTE)],
                      _TABLE)
    shade = (0.35 + 0.65 * np.clip(cos, 0.0, 1.0))[..., None]
    img = np.where((ids >= 0)[..., None], colour * shade, 1.0)
    return np.clip(img, 0.0, 1.0) ** (1 / 2.2)


def scene_sheet(panels: Sequence[ScenePanel], out: str | os.PathLike[str],
                gripper: object = None) -> pathlib.Path:
    """Write the sheet of ``panels`` as a PNG (atomically) and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    from grasp_bench.simulation.gripper import GripperConfig, box_corners, world_boxes

    g = gripper if isinstance(gripper, GripperConfig) else GripperConfig()
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    n = max(len(panels), 1)
    fig = plt.figure(figsize=(11, 3.4 * n), dpi=90)
    for row, panel in enumerate(panels):
        ax = fig.add_subplot(n, 3, 3 * row + 1)
        ax.imshow(view_image(panel.cos_incidence, panel.mesh_id))
        ax.set_axis_off()
        ax.set_title(panel.title, fontsize=8)
        pts = np.asarray(panel.points, dtype=np.float64)
        colours = instance_colours(panel.instance)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre, span = (lo + hi) / 2, float(max(hi[0] - lo[0], hi[1] - lo[1], 0.1))
        for col, with_grasps in ((2, False), (3, True)):
            ax3 = fig.add_subplot(n, 3, 3 * row + col, projection="3d")
            ax3.scatter(*pts.T, s=0.6, c=colours, depthshade=False)
            if with_grasps:
                for pos, q, width, inst in panel.grasps:
                    c, r, h = world_boxes(np.asarray(pos), np.asarray(q), np.asarray(width), g)
                    colour = PALETTE[int(inst) % len(PALETTE)] * 0.6
                    for box in box_corners(c, r, h):
                        ax3.add_collection3d(Line3DCollection(
                            [box[list(e)] for e in edges], colors=[colour], linewidths=0.7))
            ax3.set_xlim(centre[0] - span / 2, centre[0] + span / 2)
            ax3.set_ylim(centre[1] - span / 2, centre[1] + span / 2)
            ax3.set_zlim(0, span / 2)
            ax3.set_box_aspect((1, 1, 0.5))
            ax3.view_init(elev=40, azim=-80)
            ax3.set_axis_off()
            ax3.set_title(panel.grasps_title if with_grasps else "cloud by instance",
                          fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out)
