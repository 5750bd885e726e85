"""One round of the loop as a sheet, one row an attempt: what the camera saw, the cloud, and
the grasp executed with what came of it; the last row is the scene the round left."""

from __future__ import annotations

import os
import pathlib
from typing import Any

import numpy as np

from grasp_bench.pictures.scene_sheet import ScenePanel, scene_sheet


def round_sheet(record: Any, result: dict[str, Any], out: str | os.PathLike[str],
                gripper: object = None) -> pathlib.Path:
    """Write the sheet of a round (``record``: loop.protocol.RoundState; ``result``: its
    run_round record) as a PNG and return its path."""
    panels = []
    attempts = result["attempts"]
    # An object keeps its colour over the round: its index among the objects at the start.
    start = {n: i for i, n in enumerate(result["objects"])}
    for k, cap in enumerate(record.captures):
        cloud = cap.cloud
        to_start = np.array([start.get(n, i) for i, n in enumerate(cap.scene.names)] + [-1])
        pts = cloud.points if cloud.points is not None else np.zeros((1, 3), np.float32)
        inst = cloud.instance if cloud.instance is not None else np.full(1, -1, np.int16)
        inst = to_start[np.where(inst >= 0, inst, -1)]
        ids = np.asarray(cap.render.mesh_id)
        mesh_id = np.where(ids > 0, to_start[np.maximum(ids - 1, 0)] + 1, ids)
        grasp = record.grasps[k] if k < len(record.grasps) else None
        if k < len(attempts):
            a = attempts[k]
            outcome = "lifted and held" if a["success"] else (
                f"infeasible ({a['infeasible']})" if a["infeasible"] else
                ("lifted the wrong object" if a["lifted"] else "failed"))
            title = f"attempt {k + 1}: {len(cap.scene.names)} on the table; {a['grasped']}: " \
                    f"{outcome}"
            who = start.get(a["grasped"], 0)
            grasps = [(grasp[0], grasp[1], grasp[2], who)] if grasp is not None else []
            gtitle = "the grasp executed"
        else:
            title = (f"after {len(attempts)} attempts: {len(cap.scene.names)} left "
                     f"(round ended: {result['end']})")
            grasps, gtitle = [], "left on the table"
        panels.append(ScenePanel(cap.render.cos_incidence, mesh_id, pts, inst,
                                 grasps, title, gtitle))
    return scene_sheet(panels, out, gripper)
