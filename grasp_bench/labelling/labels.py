"""How good are the labels? Execute annealed grasps in physics and compare with their fitness.

For each object, one capture is labelled (annealing.label_cloud) and a sample of its
collision-free grasps, the best ``top`` by fitness and ``spread`` more drawn at random from
the rest, is executed with physics.grasp_trial on the true object. The report gives the
success rate per fitness bin and per class, the ROC AUC of fitness (and of each factor) as a
predictor of success, and a calibration plot.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.labelling.annealing import AnnealConfig, cloud_mesh, label_cloud, perturbed_fitness
from grasp_bench.labelling.fitness import FACTORS, combine
from grasp_bench.logs import progress
from grasp_bench.seeds import seed_for
from grasp_bench.sensing.capture import CaptureConfig, capture, capture_seed
from grasp_bench.sensing.scene import posed_mesh
from grasp_bench.simulation.collision import CollisionScene, collide_reference
from grasp_bench.simulation.gripper import world_boxes
from grasp_bench.simulation.trial import grasp_trial

if TYPE_CHECKING:
    from grasp_bench.objects.catalogue import Catalogue


@dataclass(frozen=True)
class Trial:
    """One executed grasp: which cloud, its labeller outputs, and what physics said."""

    name: str
    class_name: str
    fitness: float
    factors: tuple[float, ...]
    width: float
    kept: bool
    success: bool
    lift: float
    #: annealing.perturbed_fitness: the fitness under a 1 mm / 1 degree execution error.
    robust_fitness: float = float("nan")


def why_ungraspable(vertices: np.ndarray, stroke: float) -> str:
    """The geometry that limits a parallel-jaw grasp of an object lying on the table: its
    narrowest horizontal width (over closing directions 1 degree apart; a closing axis
    with a finger under the object is blocked by the table) against the gripper's stroke,
    and its height. Said for each cloud that gets no kept grasp, so that an object no
    two-finger gripper can close on is named as such rather than counted as a labeller
    failure."""
    v = np.asarray(vertices, dtype=np.float64)
    a = np.radians(np.arange(180.0))
    proj = v[:, :2] @ np.stack([np.cos(a), np.sin(a)])
    widths = proj.max(axis=0) - proj.min(axis=0)
    narrow, height = float(widths.min()), float(v[:, 2].max() - v[:, 2].min())
    if narrow > stroke:
        return (f"wider than the {stroke:.2f} m stroke across every horizontal closing "
                f"direction (narrowest {narrow:.3f} m) and {height * 1000:.0f} mm high: "
                "only a pinch of an edge or rim could hold it")
    return (f"narrowest horizontal width {narrow:.3f} m fits the {stroke:.2f} m stroke "
            f"({height * 1000:.0f} mm high): graspable in principle, the labeller found "
            "no grasp above the threshold")


def _object_trials(args: tuple[Any, ...]) -> tuple[list[Trial], dict[str, Any]]:
    """Label one capture of one object and execute a sample of its grasps (one worker)."""
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.simulation.physics import reset_kept_worlds

    reset_kept_worlds()  # the same trials whichever objects this worker did before
    cat_dir, name, capture_cfg, anneal_cfg, master_seed, top, spread = args
    cat = Catalogue.load(cat_dir)
    entry = cat.entry(name)
    cap = capture(cat, name, capture_cfg, capture_seed(master_seed, name, 0))
    info: dict[str, Any] = {"name": name, "class": entry.class_name, "grasps": 0,
                            "colliding": 0, "kept": 0, "reason": cap.processed.discarded}
    p = cap.processed
    if p.points is None or p.normals is None:
        return [], info
    rng = np.random.default_rng(seed_for(master_seed, name, "label"))
    true_mesh = posed_mesh(cat, name, cap.placement.pose)
    eye = cap.camera_pose[:3, 3]
    labels = label_cloud(p.points, p.normals, anneal_cfg, rng, true_mesh=true_mesh,
                         camera_position=eye)
    # The independent check: every kept grasp through plain FCL against the same mesh.
    v, f = true_mesh if anneal_cfg.collision_mesh == "true" else cloud_mesh(p.points,
                                                                           p.normals, eye)
    kept = np.flatnonzero(labels.kept)
    centres, rot, half = world_boxes(labels.position[kept], labels.quaternion[kept],
                                     labels.width[kept], anneal_cfg.gripper)
    recheck = (collide_reference(v, f, centres, rot, half).any(axis=1) if len(kept)
               else np.zeros(0, dtype=bool))
    reason = labels.reason
    if reason is not None and not labels.kept.any():
        reason = f"{reason}; {why_ungraspable(true_mesh[0], anneal_cfg.gripper.max_width)}"
    info.update(grasps=len(labels.fitness), colliding=int(labels.colliding.sum()),
                kept=int(labels.kept.sum()), reason=reason,
                kept_colliding_recheck=int(np.sum(recheck)))
    free = np.flatnonzero(~labels.colliding)
    order = free[np.argsort(-labels.fitness[free], kind="stable")]
    rest = order[top:]
    pick = np.concatenate([order[:top],
                           np.sort(rng.choice(rest, min(spread, len(rest)), replace=False))])
    pick = pick.astype(int)
    robust_fit = perturbed_fitness(p.points, p.normals, labels.index[pick], labels.position[pick],
                                   labels.quaternion[pick], labels.width[pick],
                                   CollisionScene(v, f), anneal_cfg, rng)
    trials = []
    for i, rf in zip(pick, robust_fit, strict=True):
        r = grasp_trial(cat, name, cap.placement.pose, labels.position[i],
                        labels.quaternion[i], float(labels.width[i]), anneal_cfg.gripper)
        trials.append(Trial(name, entry.class_name, float(labels.fitness[i]),
                            tuple(float(x) for x in labels.factors[i]),
                            float(labels.width[i]), bool(labels.kept[i]), r.success, r.lift,
                            float(rf)))
    return trials, info


def run_trials(catalogue: Catalogue, names: Sequence[str], capture_cfg: CaptureConfig,
               anneal_cfg: AnnealConfig, *, master_seed: int = 0, top: int = 8,
               spread: int = 8, workers: int = 1
               ) -> tuple[list[Trial], list[dict[str, Any]]]:
    """Trials over ``names`` (one capture each), and per-cloud labelling counts."""
    jobs = [(catalogue.root, n, capture_cfg, anneal_cfg, master_seed, top, spread)
            for n in names]
    trials: list[Trial] = []
    infos: list[dict[str, Any]] = []
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            results = list(progress(pool.map(_object_trials, jobs), total=len(jobs),
                                    desc="labels"))
    else:
        results = [_object_trials(j) for j in progress(jobs, desc="labels")]
    for t, info in results:
        trials.extend(t)
        infos.append(info)
    return trials, infos


def roc_auc(score: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve of ``score`` for binary ``positive`` (Mann-Whitney, ties
    counted half); NaN when either class is missing."""
    from scipy.stats import rankdata

    s = np.asarray(score, dtype=np.float64)
    y = np.asarray(positive, dtype=bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(s)
    return float((ranks[y].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def refit(trials: Sequence[Trial], cfg: AnnealConfig) -> np.ndarray:
    """The trials' fitness under ``cfg``'s weights, from their stored factors (so that
    weights can be tuned without running physics again)."""
    f = np.array([t.factors for t in trials]).reshape(-1, len(FACTORS))
    return combine(f, np.zeros(len(f), dtype=bool), cfg.fitness)


def _bins(fitness: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """The non-empty tenths of [0, 1]: (b, mask of the fitness values in [b/10, (b+1)/10)),
    1.0 counted in the last."""
    b = np.minimum(np.floor(np.asarray(fitness) * 10 + 1e-9).astype(int), 9)
    return [(k, b == k) for k in range(10) if (b == k).any()]


def summarise(trials: Sequence[Trial], threshold: float,
              fitness: np.ndarray | None = None) -> dict[str, Any]:
    """Success per fitness bin and per class (above the threshold), and ROC AUCs."""
    fit = np.array([t.fitness for t in trials]) if fitness is None else np.asarray(fitness)
    ok = np.array([t.success for t in trials], dtype=bool)
    classes = np.array([t.class_name for t in trials])
    factors = np.array([t.factors for t in trials]).reshape(-1, len(FACTORS))
    robust = np.array([t.robust_fitness for t in trials], dtype=np.float64)
    bins = [{"bin": f"{b / 10:.1f}-{(b + 1) / 10:.1f}", "trials": int(m.sum()),
             "success": round(float(ok[m].mean()), 4)} for b, m in _bins(fit)]
    above = fit >= threshold
    per_class = {}
    for c in dict.fromkeys(classes.tolist()):
        m = above & (classes == c)
        per_class[c] = {"trials": int(m.sum()),
                        "success": round(float(ok[m].mean()), 4) if m.any() else None}
    return {
        "trials": len(trials),
        "threshold": threshold,
        "above_threshold": int(above.sum()),
        "success_above": round(float(ok[above].mean()), 4) if above.any() else None,
        "success_all": round(float(ok.mean()), 4) if len(ok) else None,
        "roc_auc": round(roc_auc(fit, ok), 4),
        # Within the labels (at or above the threshold): does fitness rank what holds?
        "roc_auc_kept": round(roc_auc(fit[above], ok[above]), 4),
        "robust_fitness_auc": round(roc_auc(robust, ok), 4),
        "robust_fitness_auc_kept": round(roc_auc(robust[above], ok[above]), 4),
        "factor_auc": {n: round(roc_auc(factors[:, i], ok), 4) for i, n in enumerate(FACTORS)},
        "bins": bins,
        "per_class": per_class,
    }


def calibration_plot(trials: Sequence[Trial], out: str | Path, threshold: float,
                     fitness: np.ndarray | None = None) -> Path:
    """A PNG: physics success rate against fitness (10 bins, with counts), and the diagonal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from grasp_bench.images import save_figure

    fit = np.array([t.fitness for t in trials]) if fitness is None else np.asarray(fitness)
    ok = np.array([t.success for t in trials], dtype=float)
    centres, rates, counts = [], [], []
    for b, m in _bins(fit):
        centres.append((b + 0.5) / 10)
        rates.append(ok[m].mean())
        counts.append(int(m.sum()))
    fig, ax = plt.subplots(figsize=(5.5, 4.5), dpi=110)
    ax.plot([0, 1], [0, 1], color="0.7", lw=1, ls="--", label="fitness = success rate")
    ax.plot(centres, rates, "o-", color="tab:blue", label="physics success rate")
    for x, y, n in zip(centres, rates, counts, strict=True):
        ax.annotate(str(n), (x, y), textcoords="offset points", xytext=(0, 6), ha="center",
                    fontsize=7, color="0.3")
    ax.axvline(threshold, color="tab:red", lw=1, label=f"threshold {threshold:.2f}")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("annealed fitness (bin centre; trials per bin above the points)")
    ax.set_ylabel("grasps that held in physics")
    above = fit >= threshold
    ax.set_title(f"Label calibration: AUC {roc_auc(fit, ok.astype(bool)):.2f} "
                 f"({roc_auc(fit[above], ok[above].astype(bool)):.2f} within the labels), "
                 f"{len(fit)} trials", fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out)


def write_report(trials: Sequence[Trial], infos: Sequence[dict[str, Any]], out_dir: str | Path,
                 cfg: AnnealConfig) -> dict[str, Any]:
    """Write trials.json, report.json and calibration.png to ``out_dir``; return the summary."""
    from grasp_bench.files import json_text, write_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(trials, cfg.threshold)
    summary["clouds"] = len(infos)
    summary["grasps_per_cloud"] = round(float(np.mean([i["grasps"] for i in infos])), 1)
    summary["kept_per_cloud"] = round(float(np.mean([i["kept"] for i in infos])), 1)
    summary["kept_colliding_recheck"] = int(sum(i.get("kept_colliding_recheck", 0)
                                                for i in infos))
    summary["clouds_without_grasps"] = {i["name"]: i["reason"] for i in infos if not i["kept"]}
    per_class: dict[str, dict[str, int]] = {}
    for i in infos:
        c = per_class.setdefault(i["class"], {"clouds": 0, "kept": 0, "colliding": 0})
        c["clouds"] += 1
        c["kept"] += i["kept"]
        c["colliding"] += i["colliding"]
    summary["labels_per_class"] = per_class
    write_atomic(out / "trials.json", json_text([t.__dict__ for t in trials], indent=None))
    write_atomic(out / "clouds.json", json_text(list(infos)))
    write_atomic(out / "report.json", json_text(summary))
    calibration_plot(trials, out / "calibration.png", cfg.threshold)
    return summary
