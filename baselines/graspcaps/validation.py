"""Early checkpoint choice on a validation set drawn from the train split, never from test,
and judged as the scorer judges: the top grasp executed in physics.

``val_clouds`` train clouds outside the grasping set, drawn with ``val_seed`` (the same set
for every training seed), are held out of stage 1; stage 2's labelled clouds, few (280 of
thesis 1.5.0's 3,190 train clouds), are all kept: physics needs no labels. Every
``val_every`` stage-2 epochs and at its last, the network's top grasp on each
(``predict.cloud_grasps``, as the test prediction makes it) is executed once at its pose
with the scorer's trial, once for each centre weight of ``val_centre_weights``; the weights
of the network and the centre weight with the most successes are kept (ties: the earlier
epoch, then the first weight listed). Why and what it changed:
docs/measurements/2026-12-22-seed-robustness.md.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.api import ConfigError, Evaluator, GraspDataset, ScoreConfig

from .config import TrainConfig
from .model import GraspNet
from .predict import cloud_grasps, forward_all

#: One execution at the pose: the validation counts what ``physics_success`` counts.
AT_THE_POSE = ScoreConfig(robust_k=1, precision_k=1)


def held_out_rows(dataset: str | Path, cfg: TrainConfig) -> np.ndarray:
    """The dataset rows of the validation clouds (sorted; empty when ``val_clouds`` is 0):
    train clouds outside the grasping set."""
    if cfg.val_clouds <= 0:
        return np.zeros(0, dtype=np.int64)
    train = GraspDataset(dataset, "train", as_torch=False).rows
    grasping = GraspDataset(dataset, "train", grasping_only=True, as_torch=False).rows
    rows = np.setdiff1d(train, grasping)
    if cfg.val_clouds > len(rows):
        raise ConfigError(f"val_clouds = {cfg.val_clouds}: {dataset} has only {len(rows)} "
                          "train clouds outside its grasping set; hold out fewer")
    pick = np.random.default_rng(cfg.val_seed).permutation(len(rows))[:cfg.val_clouds]
    return np.sort(rows[pick]).astype(np.int64)


class Validation:
    """The validation set of one run and the best network seen on it."""

    def __init__(self, dataset: str | Path, rows: np.ndarray, cfg: TrainConfig, device: str):
        self.data = GraspDataset(dataset, "train", as_torch=False)
        self.positions = np.flatnonzero(np.isin(self.data.rows, rows))
        self.points = [self.data[int(i)]["points"] for i in self.positions]
        self.evaluator = Evaluator(dataset, "train")
        self.cfg, self.device = cfg, device
        self.history: list[dict[str, Any]] = []
        self.best: tuple[int, int, float, dict[str, Any]] | None = None

    def due(self, epoch: int, last: int) -> bool:
        """Whether stage-2 epoch ``epoch`` (1-based) of ``last`` is validated."""
        return epoch == last or epoch % max(self.cfg.val_every, 1) == 0

    def __call__(self, net: GraspNet, epoch: int) -> dict[str, Any]:
        """Validate ``net`` after stage-2 epoch ``epoch``; keeps it if it is the best yet.
        Returns the epoch's row: the success rate at each centre weight."""
        modes = {m: m.training for m in net.modules()}
        net.eval()
        outs = forward_all(net, self.points, self.cfg.batch_predict, self.device,
                           desc=f"validate epoch {epoch}")
        for m, training in modes.items():
            m.train(training)
        row: dict[str, Any] = {"epoch": epoch}
        for weight in self.cfg.val_centre_weights:
            cfg = dataclasses.replace(self.cfg, centre_weight=weight, top_k=1)
            grasps: dict[int, list[tuple[np.ndarray, np.ndarray, float] | None]] = {}
            for j, i in enumerate(self.positions):
                at, quat, width, _, _ = cloud_grasps(self.data, int(i), self.points[j],
                                                     {k: v[j] for k, v in outs.items()}, cfg)
                grasps[int(self.data.rows[i])] = [(at[0], quat[0], float(width[0]))]
            held = sum(r["physics"] for r in self.evaluator.trials(grasps, AT_THE_POSE).values())
            row[f"{weight:g}"] = round(held / max(len(grasps), 1), 4)
            if self.best is None or held > self.best[0]:
                self.best = (held, epoch, weight, copy.deepcopy(net.state_dict()))
        self.history.append(row)
        return row

    def choose(self, net: GraspNet) -> dict[str, Any]:
        """Load the best network into ``net``; returns what was chosen and the history."""
        if self.best is None:
            return {}
        held, epoch, weight, state = self.best
        net.load_state_dict(state)
        return {"clouds": len(self.positions), "seed": self.cfg.val_seed, "epoch": epoch,
                "centre_weight": weight, "success": round(held / max(len(self.positions), 1), 4),
                "history": self.history}
