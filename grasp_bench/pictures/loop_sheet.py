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
    for k, cap in enumerate(record.captures):
        cloud = cap.cloud
        pts = cloud.points if cloud.points is not None else np.zeros((1, 3), np.float32)
        inst = cloud.instance if cloud.instance is not None else np.full(1, -1, np.int16)
        grasp = record.grasps[k] if k < len(record.grasps) else None
        if k < len(attempts):
            a = attempts[k]
            outcome = "lifted and held" if a["success"] else (
                f"infeasible ({a['infeasible']})" if a["infeasible"] else
                ("lifted the wrong object" if a["lifted"] else "failed"))
            title = f"attempt {k + 1}: {len(cap.scene.names)} on the table; {a['grasped']}: " \
                    f"{outcome}"
            names = list(cap.scene.names)
            who = names.index(a["grasped"]) if a["grasped"] in names else 0
            grasps = [(grasp[0], grasp[1], grasp[2], who)] if grasp is not None else []
            gtitle = "the grasp executed"
        else:
            title = (f"after {len(attempts)} attempts: {len(cap.scene.names)} left "
                     f"(round ended: {result['end']})")
            grasps, gtitle = [], "left on the table"
        panels.append(ScenePanel(cap.render.cos_incidence, cap.render.mesh_id, pts, inst,
                                 grasps, title, gtitle))
    return scene_sheet(panels, out, gripper)
