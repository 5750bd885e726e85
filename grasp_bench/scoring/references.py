"""Reference predictions, made by shipped commands (``grasp-bench reference NAME``) and scored
like any model's: a number means something only beside them.

- ``oracle``: the dataset's own labels submitted as predictions (the ceiling the labels set),
  ranked as the dataset ranks them (``grasps/rank``: physics' verified pick first).
- ``heuristic``: a rule with no learning, the labeller's ``top`` starts (labelling/starts.py)
  as they are. Straight down onto the middle of the cloud, closing across its narrow
  horizontal axis, as deep as the palm allows over the object's top with the fingertips
  clear of the table, opened 2 cm wider than the cloud across the fingers. Ranks 1-4 turn
  the closing axis by 30, -30, 60 and 90 degrees.
- ``random``: random classes, per-point outputs and grasps at random cloud points.
- ``constant``: one answer for every cloud: the median fitness and the best single rotation
  of the train split's labels at every point, the most common train class, the heuristic's
  top grasp turned to that rotation. Any constant scores a fitness and rotation skill <= 0.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.classes import CLASSES
from grasp_bench.data.h5io import PredictionsBuilder, read
from grasp_bench.errors import ConfigError
from grasp_bench.labelling.starts import TOP_TURNS, Grasp, top_down
from grasp_bench.scoring.validate import MAX_WIDTH
from grasp_bench.transforms import canonical

#: The grasps each reference ranks per cloud (the scorer's precision of the top 5).
RANKS = 5


def _heuristic_cloud(points: np.ndarray, rng: np.random.Generator, ctx: dict[str, Any]
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[Grasp]]:
    grasps = [top_down(points, np.deg2rad(t)) for t in TOP_TURNS]
    n = len(points)
    pos, quat, width = grasps[0]
    # Per point: the top grasp's rotation and width; fitness falls with the distance from the
    # cloud's middle (the labeller's first factor), 1 at the middle, 0 at 0.1 m.
    d = np.linalg.norm(points[:, :2] - pos[:2], axis=1)
    fit = np.clip(1.0 - d / 0.1, 0.0, 1.0)
    return (ctx["class_scores"], np.tile(quat, (n, 1)), np.full(n, width), fit, grasps)


def _random_cloud(points: np.ndarray, rng: np.random.Generator, ctx: dict[str, Any]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[Grasp]]:
    n = len(points)
    quat = canonical(rng.standard_normal((n, 4)))
    width = rng.uniform(0, MAX_WIDTH, n)
    fit = rng.random(n)
    picks = rng.choice(n, RANKS, replace=False)
    order = picks[np.argsort(-fit[picks])]
    return (rng.random(len(CLASSES)), quat, width, fit,
            [(points[p].astype(np.float64), quat[p], float(width[p])) for p in order])


def _constant_cloud(points: np.ndarray, rng: np.random.Generator, ctx: dict[str, Any]
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[Grasp]]:
    n = len(points)
    pos, _, width = top_down(points)
    q = ctx["rotation"]
    return (ctx["class_scores"], np.tile(q, (n, 1)), np.full(n, width),
            np.full(n, ctx["fitness"]), [(pos, q, width)])


def _oracle_cloud(points: np.ndarray, rng: np.random.Generator, ctx: dict[str, Any]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[Grasp]]:
    gr, s, c = ctx["grasps"], ctx["offset"], ctx["count"]
    n = len(points)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    width = np.zeros(n)
    fit = np.zeros(n)
    order = s + np.argsort(-gr["rank"][s:s + c].astype(np.int64), kind="stable")
    for g in order:  # the best (rank 0) last, so a point shared by two grasps shows the better
        p = int(gr["point_index"][g])
        fit[p] = gr["fitness"][g]
        if gr["kept"][g]:
            quat[p], width[p] = gr["quaternion"][g], gr["width"][g]
    best = order[::-1][:RANKS]
    grasps = [(gr["position"][b].astype(np.float64), gr["quaternion"][b].astype(np.float64),
               float(gr["width"][b])) for b in best]
    if not grasps:  # an unlabelled cloud: the labels say nothing, the answer is a guess
        grasps = [(points[0].astype(np.float64), np.array([1.0, 0.0, 0.0, 0.0]), 0.05)]
    return ctx["class_scores"], quat, width, fit, grasps


REFERENCES: dict[str, Callable[..., Any]] = {
    "oracle": _oracle_cloud, "heuristic": _heuristic_cloud, "random": _random_cloud,
    "constant": _constant_cloud}


def reference_predictions(name: str, dataset: str | Path, split: str, out: str | Path,
                          seed: int = 0) -> Path:
    """Write reference ``name`` (see the module) for ``split`` of ``dataset`` into ``out``."""
    from grasp_bench.scoring.metrics import best_constant_rotation

    if name not in REFERENCES:
        raise ConfigError(f"unknown reference {name!r}; valid: {', '.join(REFERENCES)}")
    builder = PredictionsBuilder(dataset, split, model=name)
    arrays, _ = read(dataset)  # the builder has checked its content hash
    clouds, gr = arrays["clouds"], arrays["grasps"]
    rng = np.random.default_rng(seed)
    ctx: dict[str, Any] = {"grasps": gr}
    train = np.flatnonzero(clouds["split"].astype(str) == "train")
    common = int(np.bincount(clouds["class_id"][train], minlength=len(CLASSES)).argmax()
                 ) if len(train) else 0
    ctx["class_scores"] = np.eye(len(CLASSES))[common]
    if name == "constant":
        in_train = np.isin(gr["cloud_index"], train)
        ctx["fitness"] = float(np.median(gr["fitness"][in_train])) if in_train.any() else 0.5
        kept = in_train & gr["kept"]
        ctx["rotation"] = (best_constant_rotation(gr["quaternion"][kept])[0] if kept.any()
                           else np.array([1.0, 0.0, 0.0, 0.0]))
    for r in builder.clouds:
        points = clouds["points"][r].astype(np.float64)
        if name == "oracle":
            ctx["class_scores"] = np.eye(len(CLASSES))[int(clouds["class_id"][r])]
            ctx["offset"] = int(clouds["grasp_offset"][r])
            ctx["count"] = int(clouds["grasp_count"][r])
        scores, quat, width, fit, grasps = REFERENCES[name](points, rng, ctx)
        builder.add(r, np.array([g[0] for g in grasps]), np.array([g[1] for g in grasps]),
                    np.array([g[2] for g in grasps]),
                    np.array([1.0 - rank / RANKS for rank in range(len(grasps))]),
                    class_scores=scores, point_quaternion=quat, point_width=width,
                    point_fitness=fit)
    return builder.write(out)


def oracle_predictions(dataset: str | Path, split: str, out: str | Path) -> Path:
    """The dataset's own labels written as predictions (see the module)."""
    return reference_predictions("oracle", dataset, split, out)


def random_predictions(dataset: str | Path, split: str, out: str | Path, seed: int = 0
                       ) -> Path:
    """Random predictions (see the module): they score near chance."""
    return reference_predictions("random", dataset, split, out, seed=seed)
