"""Prediction for the GraspCaps baselines: the network's per-point outputs for every cloud of
a split, the class by test-time votes, the top grasps chosen as a robot would (selection.py),
written through ``PredictionsBuilder``."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import torch

from grasp_bench.api import MAX_WIDTH, GraspDataset, PredictionsBuilder, progress, quat_to_matrix

from .config import TrainConfig
from .model import GraspNet
from .selection import preference, select


def smooth_fitness(points: np.ndarray, fitness: np.ndarray, k: int, sigma: float
                   ) -> np.ndarray:
    """Each point's fitness averaged over its k nearest neighbours with Gaussian weights."""
    from scipy.spatial import cKDTree

    k = min(k, len(points))
    d, idx = cKDTree(points).query(points, k=k)
    w = np.exp(-0.5 * (d / sigma) ** 2)
    return (w * fitness[idx]).sum(axis=1) / w.sum(axis=1)


@torch.no_grad()
def forward_all(net: GraspNet, points: list[np.ndarray], batch: int, device: str,
                 classify: bool = False, desc: str = "forward") -> dict[str, np.ndarray]:
    """The network's outputs for many clouds, ``batch`` at a time (eval mode: each cloud's
    outputs do not depend on its batch-mates), as float32 arrays stacked over the clouds;
    with ``classify`` the class scores alone (the heads are not run)."""
    keys = ("class_scores",) if classify else ("class_scores", "quaternion", "quality",
                                               "width", "offset")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for s in progress(range(0, len(points), batch), desc=desc, unit="batch"):
        x = torch.as_tensor(np.stack(points[s:s + batch])).to(device)
        with torch.autocast("cuda", dtype=torch.bfloat16, enabled=device.startswith("cuda")):
            o = {"class_scores": net.classify(x)} if classify else net(x)
        for k in keys:
            parts[k].append(o[k].float().cpu().numpy())
    return {k: (np.concatenate(v) if v else np.zeros((0,), np.float32))
            for k, v in parts.items()}


def cloud_grasps(data: GraspDataset, i: int, points: np.ndarray, out: dict[str, np.ndarray],
                 cfg: TrainConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Item ``i`` of ``data``'s ranked grasps (choose's five outputs) from its normalised
    ``points`` and the network's per-point outputs ``out`` for it (forward_all's, one cloud)."""
    cloud = data.world_cloud(i)
    world = points.astype(np.float64) * cloud["scale"] + cloud["centre"]
    smooth = preference(world, smooth_fitness(points, out["quality"], cfg.smooth_k,
                                              cfg.smooth_sigma), cfg.centre_weight)
    # The head is unbounded above (softplus); the gripper is not: clip to its stroke.
    width = np.clip(out["width"], 0.0, MAX_WIDTH)
    return choose(world, smooth, out["quaternion"], width, out["offset"].astype(np.float64),
                  cfg)


@torch.no_grad()
def predict(net: GraspNet, dataset: str | Path, split: str, cfg: TrainConfig, out: str | Path,
            device: str = "cpu", checkpoint_sha256: str | None = None
            ) -> tuple[Path, dict[str, Any]]:
    """Predictions for every cloud of ``split``, written as predictions.h5 (naming the
    checkpoint they came from); returns the path and accuracies (classification; fitness
    accuracy 1 - |y - y^| at annealed points).

    Voting: the dataset stores the 1024 processed points, not the full cloud the thesis drew
    its 7 subsets from, so the 7 votes are 7 augmented copies (rotation about z and jitter,
    the training augmentation); the class is the mode of the votes.
    """
    net = net.to(device).eval()
    plain = GraspDataset(dataset, split, as_torch=False)
    items = [plain[i] for i in range(len(plain))]
    outs = forward_all(net, [it["points"] for it in items], cfg.batch_predict, device,
                        desc=f"predict {split}")
    # The votes' classes (clouds, votes); each copy draws its augmentation from its own
    # generator, cloud after cloud.
    ballots = np.zeros((len(items), 0), dtype=np.int64)
    for v in range(cfg.votes if items else 0):
        copy = GraspDataset(dataset, split, augment=True, seed=cfg.seed + 100 + v,
                            as_torch=False)
        scores_v = forward_all(net, [copy[i]["points"] for i in range(len(copy))],
                                cfg.batch_predict, device, classify=True,
                                desc=f"vote {v + 1}/{cfg.votes}")["class_scores"]
        ballots = np.column_stack([ballots, scores_v.argmax(axis=1)])
    builder = PredictionsBuilder(dataset, split, model=net.name,
                                 checkpoint_sha256=checkpoint_sha256)
    correct, fit_err, skipped = 0, [], 0
    for i, item in enumerate(progress(items, desc="grasp selection", unit="cloud")):
        scores = outs["class_scores"][i]
        pred = (Counter(ballots[i].tolist()).most_common(1)[0][0] if ballots.shape[1]
                else int(scores.argmax()))
        correct += pred == int(item["class_id"])
        quality = outs["quality"][i]
        if item["annealed"].any():
            fit_err.extend(np.abs(quality[item["annealed"]] - item["fitness"][item["annealed"]]))
        position, rotation, opening, score, skip = cloud_grasps(
            plain, i, item["points"], {k: v[i] for k, v in outs.items()}, cfg)
        skipped += skip
        builder.add(int(item["index"]), position, rotation, opening, score,
                    class_scores=scores, predicted_class=pred,
                    point_quaternion=outs["quaternion"][i],
                    point_width=np.clip(outs["width"][i], 0.0, MAX_WIDTH), point_fitness=quality)
    path = builder.write(out)
    n = max(len(plain), 1)
    return path, {"split": split, "clouds": len(plain),
                  "classification_accuracy": round(correct / n, 4),
                  "fitness_accuracy": round(1 - float(np.mean(fit_err)), 4) if fit_err else None,
                  "skipped_per_cloud": round(skipped / n, 2)}


def choose(world: np.ndarray, smooth: np.ndarray, quat: np.ndarray, width: np.ndarray,
            offset: np.ndarray, cfg: TrainConfig
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """A cloud's ranked grasps, best first, from its per-point outputs: world points (n, 3)
    metres, the smoothed preference (n,), quaternions (n, 4), widths (n,) and approach
    offsets (n,) metres. The candidates are the best points by preference (the selection's,
    selection.py, unless ``cfg.candidates`` is 0); returns the top_k's centres (k, 3),
    quaternions (k, 4) with w >= 0, openings (k,), scores (k,) (their preference), and how
    many candidates the selection skipped before its top grasp."""
    order = np.argsort(-smooth, kind="stable")[: max(cfg.candidates, cfg.top_k)]
    q = quat[order].astype(np.float64)
    q = q * np.where(q[:, :1] >= 0, 1.0, -1.0)
    # The grasp centre: the point moved by the predicted offset along the approach.
    at = world[order] - offset[order, None] * quat_to_matrix(q)[:, :, 0]
    # The selection opens for what the cloud shows; a predicted width only opens it wider.
    opening = (width[order] if cfg.predicted_width else np.zeros(len(order))).astype(np.float64)
    skipped = 0
    if cfg.candidates:
        chosen, at, opening, skipped = select(world, at, q, opening, cfg.top_k,
                                              drop=cfg.tip_drop)
    else:
        chosen = np.arange(min(cfg.top_k, len(order)))
    return at[chosen], q[chosen], opening[chosen], smooth[order[chosen]], skipped
