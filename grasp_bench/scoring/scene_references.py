"""Reference predictions for clutter splits (``grasp-bench reference NAME`` on a clutter
file), scored like any model's:

- ``oracle``: the labels. For task "any", every object's best label (its rank 0: physics'
  verified pick) ranked by verified robust success, then fitness; for task "target", the
  same over the objects of the target class only.
- ``heuristic``: a rule with no learning: the cloud split into clusters of points closer
  than 8 mm to each other, and the single-object rule (labelling/starts.top_down: straight
  down on the cluster's middle, across its narrow axis, as deep as the palm allows) on the
  highest cluster whose width fits the stroke (the highest cluster if none does); the next
  clusters by height follow as ranks 1.. . It is class-blind: on the target task it answers
  as on the other.
- ``constant``: one grasp for every scene: straight down at the workspace's middle, its
  fingertips 5 mm above the table (the centre 3.75 cm up), opened 8 cm, closing along x.
- ``random``: a random cloud point, rotation and opening.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from grasp_bench.errors import ConfigError
from grasp_bench.labelling.starts import top_down
from grasp_bench.transforms import canonical

SCENE_REFERENCES = ("oracle", "heuristic", "constant", "random")
#: Points closer than this (m) belong to one cluster of the heuristic.
CLUSTER_GAP = 0.008
#: The heuristic's smallest cluster (points): smaller ones are noise or slivers.
CLUSTER_MIN = 20
RANKS = 5
#: The constant grasp's centre above the table (m): half a pad (3.25 cm) and 5 mm, so that
#: its fingertips clear the table (lower, no arm could execute it).
CONSTANT_HEIGHT = 0.0375


def clusters(points: np.ndarray, gap: float = CLUSTER_GAP, min_points: int = CLUSTER_MIN
             ) -> list[np.ndarray]:
    """The cloud's clusters (row indices), points closer than ``gap`` joined (scipy's
    connected components of the radius graph: the same on every run), largest first among
    equals by their first row; clusters under ``min_points`` dropped."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    pairs = cKDTree(pts).query_pairs(gap, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(pts), len(pts)))
    _, label = connected_components(graph, directed=False)
    out = [np.flatnonzero(label == k) for k in np.unique(label)]
    return [c for c in out if len(c) >= min_points]


def heuristic_grasps(points: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The rule's ranked grasps of a scene cloud (see the module)."""
    from grasp_bench.scoring.validate import MAX_WIDTH

    pts = np.asarray(points, dtype=np.float64)
    parts = clusters(pts) or [np.arange(len(pts))]
    parts.sort(key=lambda c: -float(pts[c, 2].max()))
    grasps = [top_down(pts[c]) for c in parts]
    fits = [g for g in grasps if g[2] < MAX_WIDTH]
    rest = [g for g in grasps if g[2] >= MAX_WIDTH]
    return (fits + rest)[:RANKS]


def scene_reference_predictions(name: str, dataset: str | Path, split: str, out: str | Path,
                                task: str = "any", seed: int = 0) -> Path:
    """Write reference ``name`` for ``split`` of a clutter ``dataset`` into ``out``."""
    from grasp_bench.data.h5io import read_scenes
    from grasp_bench.data.scene_predictions import ScenePredictionsBuilder
    from grasp_bench.scoring.validate import MAX_WIDTH

    if name not in SCENE_REFERENCES:
        raise ConfigError(f"unknown reference {name!r}; valid: {', '.join(SCENE_REFERENCES)}")
    builder = ScenePredictionsBuilder(dataset, split, model=name, task=task)
    arrays, attrs = read_scenes(dataset)
    sc, so, gr = arrays["scenes"], arrays["scene_objects"], arrays["grasps"]
    rng = np.random.default_rng(seed)
    lo, hi = _workspace(attrs)
    for r in builder.scenes:
        pts = sc["points"][r].astype(np.float64)
        if name == "oracle":
            grasps = _oracle(sc, so, gr, int(r), task) or heuristic_grasps(pts)
        elif name == "heuristic":
            grasps = heuristic_grasps(pts)
        elif name == "constant":
            mid = (lo + hi) / 2
            grasps = [(np.array([mid[0], mid[1], CONSTANT_HEIGHT]),
                       np.array([0.0, 0.70710678, 0.70710678, 0.0]), 0.08)]
        else:
            k = rng.choice(len(pts), RANKS, replace=False)
            grasps = [(pts[i], canonical(rng.standard_normal(4)),
                       float(rng.uniform(0, MAX_WIDTH))) for i in k]
        builder.add(int(r), np.array([g[0] for g in grasps]), np.array([g[1] for g in grasps]),
                    np.array([g[2] for g in grasps]),
                    np.array([1.0 - i / RANKS for i in range(len(grasps))]))
    return builder.write(out)


def _workspace(attrs: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The workspace square's corners (x, y) recorded in a clutter file's config."""
    from grasp_bench.data.h5io import config_of

    clutter = config_of(attrs)["capture"]["clutter"]
    centre = np.asarray(clutter["workspace_centre"], dtype=np.float64)
    half = float(clutter["workspace_size"]) / 2
    return centre - half, centre + half


def _oracle(sc: dict[str, np.ndarray], so: dict[str, np.ndarray], gr: dict[str, np.ndarray],
            r: int, task: str) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Each object's rank-0 label (of the target class only, for "target"), best first by
    verified robust success then fitness."""
    g0, n = int(sc["grasp_offset"][r]), int(sc["grasp_count"][r])
    o0 = int(sc["object_offset"][r])
    rows = np.arange(g0, g0 + n)
    best = rows[(gr["rank"][rows] == 0) & gr["kept"][rows]]
    if task == "target":
        cls = so["class_id"][o0 + gr["instance"][best].astype(np.int64)]
        best = best[cls == sc["target_class"][r]]
    order = np.lexsort((-gr["fitness"][best], -gr["physics_robust"][best]))
    return [(gr["position"][b].astype(np.float64), gr["quaternion"][b].astype(np.float64),
             float(gr["width"][b])) for b in best[order][:RANKS]]
