"""Usage: trial_pictures.py [OUT_DIR]. The two pictures of docs/PHYSICS_TRIAL.md: a side view
of one grasp that holds and one that drops, drawn from grasp_trial's trace (the gripper's
boxes and the object at the end of the close and at the end of the trial, and the path of
the object's centre of mass). Built from the catalogue alone (no dataset); run without the
early stop, so that a dropped object is drawn where it lands. ``--smoke``: the pictures in a
temporary folder (unless OUT_DIR is given), in seconds. Prints one JSON object on its last
line."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.simulation.gripper import LEFT, RIGHT, GripperConfig, box_corners, gripper_boxes
from grasp_bench.simulation.physics import drop_object
from grasp_bench.simulation.trial import GraspTrialConfig, grasp_trial
from grasp_bench.transforms import matrix_to_quat, quat_to_matrix


def lying(cat: Catalogue, name: str) -> np.ndarray:
    """Rest pose of ``name`` dropped upright (object frame) at the origin."""
    return drop_object(cat, name, np.zeros(2), np.array([1.0, 0, 0, 0]), height=0.002,
                       duration=1.0, stop_at_rest=True).final_pose


def top_down(cat: Catalogue, name: str, pose: np.ndarray, along: float, depth: float
             ) -> tuple[np.ndarray, np.ndarray, float]:
    """A top-down grasp closing across the object's x axis at ``along`` (fraction of its
    length), the grasp origin ``depth`` m below the object's top but the fingertips no lower
    than 0.75 mm above the table."""
    g = GripperConfig()
    v = np.asarray(cat.mesh(name).vertices) @ pose[:3, :3].T + pose[:3, 3]
    axis = pose[:3, 0] * np.array([1.0, 1.0, 0.0])
    axis /= np.linalg.norm(axis)
    side = np.array([-axis[1], axis[0], 0.0])
    s = v @ axis
    at = s.min() + along * (s.max() - s.min())
    band = 0.015
    while not (np.abs(s - at) < band).any():
        band *= 1.5
    t = v[np.abs(s - at) < band] @ side
    centre = axis * at + side * (t.min() + t.max()) / 2
    centre[2] = max(v[:, 2].max() - depth, g.pad_length / 2 + 0.00075)
    x, y = np.array([0.0, 0.0, -1.0]), side
    return centre, matrix_to_quat(np.stack([x, y, np.cross(x, y)], -1)), float(np.ptp(t)) + 0.01


def boxes(rec: dict[str, Any], g: GripperConfig) -> np.ndarray:
    """The 8 corners (3, 8, 3) of the gripper's boxes in a trace record."""
    local, half = gripper_boxes(0.0, g)
    local[LEFT, 1], local[RIGHT, 1] = rec["fingers"]
    m = rec["gripper_pose"]
    centres = local @ m[:3, :3].T + m[:3, 3]
    return box_corners(centres, m[:3, :3], half)


def draw(ax: Any, cat: Catalogue, name: str, trace: list[dict[str, Any]], title: str,
         g: GripperConfig) -> None:
    from matplotlib.collections import PolyCollection
    from scipy.spatial import ConvexHull

    close = next(r for r in trace if r["phase"] == "close")
    end = trace[-1]
    # Look along the horizontal part of the grasp's z axis: the closing direction lies in
    # the picture.
    zg = close["gripper_pose"][:3, 2] * np.array([1.0, 1.0, 0.0])
    view = zg / np.linalg.norm(zg) if np.linalg.norm(zg) > 1e-6 else np.array([1.0, 0, 0])
    across = np.cross(np.array([0.0, 0.0, 1.0]), view)
    origin = np.asarray(close["gripper"])

    def proj(p: np.ndarray) -> np.ndarray:
        d = np.asarray(p) - origin
        return np.stack([d @ across, d[..., 2] + origin[2]], -1) * 1000

    mesh = cat.mesh(name)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    for rec, colour, alpha in ((close, "0.6", 0.25), (end, "tab:orange", 0.35)):
        m = rec["object_pose"]
        tri = proj(v @ m[:3, :3].T + m[:3, 3])[f]
        ax.add_collection(PolyCollection(tri, facecolors=colour, edgecolors="none",
                                         alpha=alpha))
    for rec, style in ((close, dict(fc="none", ec="0.5", ls="--")),
                       (end, dict(fc="tab:blue", ec="navy", alpha=0.5))):
        for corners in boxes(rec, g):
            pts = proj(corners)
            hull = pts[ConvexHull(pts).vertices]
            ax.fill(hull[:, 0], hull[:, 1], lw=1, **style)
    path = proj(np.array([r["object"] for r in trace if r["phase"] != "approach"]))
    ax.plot(path[:, 0], path[:, 1], color="tab:red", lw=1.2, label="object centre of mass")
    ax.axhline(0.0, color="k", lw=1.5)
    ax.set_aspect("equal")
    ax.set_xlim(-130, 130)
    ax.set_ylim(-10, 380)
    ax.set_xlabel("across the view (mm)")
    ax.set_ylabel("height above the table (mm)")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8)


def main(out_dir: str = "docs") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from grasp_bench.images import save_figure

    cat = Catalogue.load()
    g = GripperConfig()
    cases = [("held", "can_01", 0.5, 0.02), ("dropped", "padlock_01", 0.1, 0.003)]
    # No early stop, so that a dropped object is seen where it lands.
    cfg = dataclasses.replace(GraspTrialConfig(), early_stop=False)
    out: dict[str, Any] = {"benchmark": "trial_pictures", "cores": os.cpu_count()}
    for label, name, along, depth in cases:
        pose = lying(cat, name)
        position, q, width = top_down(cat, name, pose, along, depth)
        trace: list[dict[str, Any]] = []
        r = grasp_trial(cat, name, pose, position, q, width, gripper=g, cfg=cfg, trace=trace)
        fig, ax = plt.subplots(figsize=(6.4, 6.4), dpi=100)
        draw(ax, cat, name, trace,
             f"{name}: {'held' if r.success else 'dropped'} (lift {round(r.lift * 1000)} mm); "
             "grey: end of the close, colour: end of the trial", g)
        fig.tight_layout()
        path = save_figure(fig, Path(out_dir) / f"trial_{label}.png")
        out[label] = {"object": name, "success": r.success, "lift": round(r.lift, 4),
                      "picture": str(path), "x_axis_z": round(float(quat_to_matrix(q)[2, 0]), 3)}
        print(f"{path}: {name} success={r.success} lift={r.lift:.3f}")
    print(json.dumps(out))


if __name__ == "__main__":
    a = [x for x in sys.argv[1:] if x != "--smoke"]
    with tempfile.TemporaryDirectory() as tmp:
        main(a[0] if a else tmp if "--smoke" in sys.argv[1:] else "docs")
