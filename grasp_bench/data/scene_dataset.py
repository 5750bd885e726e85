"""A PyTorch ``Dataset`` over a clutter file (torch is imported lazily): GraspDataset's
counterpart for scenes.

Each item is one scene: its 2,048 points normalised as single-object clouds are (x, y
centred on their mean, z kept, divided by the largest absolute coordinate: see
sensing/preprocess.normalise), each point's instance and class (-1 for a table point), the
scene's target class, and the per-point grasp targets of every object's grasps
(data/dataset.point_targets: fitness where a grasp was annealed, quaternion, width and
approach offset where one was kept).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.data.dataset import (
    SPLITS,
    TARGET_FIELDS,
    as_tensors,
    augmented,
    point_targets,
)
from grasp_bench.data.h5io import read_scenes
from grasp_bench.errors import GraspBenchError


class SceneDataset:
    """Scenes of one split of a clutter file, as dicts of numpy arrays (or torch tensors with
    ``as_torch=True``): ``points`` (2048, 3) float32 normalised, ``instance`` (2048,) int64,
    ``point_class`` (2048,) int64, ``target_class`` int64, ``quaternion`` (2048, 4),
    ``width``, ``offset``, ``fitness`` (2048,), ``annealed``, ``labelled`` (2048,) bool and
    ``index`` the scene row. ``kind`` keeps pile or packed scenes only (None: both).
    ``world_cloud(i)`` gives item i's cloud in the world frame with its normalisation."""

    def __init__(self, path: str | Path, split: str = "train", *, kind: str | None = None,
                 augment: bool = False, seed: int = 0, as_torch: bool = True):
        from grasp_bench.sensing.clutter import KINDS

        if split not in SPLITS:
            raise GraspBenchError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
        if kind is not None and kind not in KINDS:
            raise GraspBenchError(f"unknown scene kind {kind!r}; choose one of "
                                  f"{', '.join(KINDS)}")
        self.path = Path(path)
        arrays, self.attrs = read_scenes(self.path, verify=True)
        self.scenes, self.grasps = arrays["scenes"], arrays["grasps"]
        keep = self.scenes["split"].astype(str) == split
        if kind is not None:
            keep &= self.scenes["kind"].astype(str) == kind
        self.rows = np.flatnonzero(keep)
        self.augment, self.as_torch = augment, as_torch
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return len(self.rows)

    def world_cloud(self, i: int) -> dict[str, Any]:
        """Item ``i``'s cloud as captured: ``points``, ``normals`` (2048, 3) float64 world
        frame, ``instance`` (2048,), its normalisation ``centre`` (3,), ``scale``, and
        ``index`` the scene row."""
        from grasp_bench.sensing.preprocess import normalise

        r = int(self.rows[i])
        pts = self.scenes["points"][r].astype(np.float64)
        _, centre, scale = normalise(pts)
        return {"points": pts, "normals": self.scenes["normals"][r].astype(np.float64),
                "instance": self.scenes["instance"][r].astype(np.int64), "centre": centre,
                "scale": scale, "index": r}

    def __getitem__(self, i: int) -> dict[str, Any]:
        from grasp_bench.sensing.preprocess import normalise

        r = int(self.rows[i])
        x, _, _ = normalise(self.scenes["points"][r])
        s, n = int(self.scenes["grasp_offset"][r]), int(self.scenes["grasp_count"][r])
        targets = point_targets(len(x), {k: self.grasps[k][s:s + n] for k in TARGET_FIELDS})
        xf = x.astype(np.float64)
        if self.augment:
            xf, targets["quaternion"] = augmented(xf, targets["quaternion"], self.rng)
        item = {"points": xf.astype(np.float32),
                "instance": self.scenes["instance"][r].astype(np.int64),
                "point_class": self.scenes["point_class"][r].astype(np.int64),
                "target_class": np.int64(self.scenes["target_class"][r]), **targets,
                "index": np.int64(r)}
        return as_tensors(item) if self.as_torch else item
