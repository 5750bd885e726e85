"""Single-shot scoring of a clutter split (``grasp-bench score`` on a scene-predictions file):
each scene's rank-0 grasp executed in the whole scene (simulation/scene_trial.py), at its pose
and ``robust_k - 1`` times under the scorer's seeded execution error.

A scene's outcome: for task "any", the grasped object lifted and held (grasp success rate,
VGN's); for task "target", that object of the scene's target class. The seed of a scene's
executions is keyed by the scene's identity, never by the file scored, so every model meets
the same errors and two files compare on equal terms. ``knocked``: the grasp moved another
object more than 1 cm. One job a scene on the runner (in process, a local pool or Dask).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.classes import CLASSES
from grasp_bench.data.jobs import catalogue_at
from grasp_bench.errors import SplitError
from grasp_bench.scoring import metrics as M
from grasp_bench.seeds import seed_for

if TYPE_CHECKING:
    from grasp_bench.data.runner import Runner
    from grasp_bench.objects.catalogue import Catalogue
    from grasp_bench.scoring.trials import ScoreConfig


def scene_job(args: tuple[Any, ...]) -> dict[str, Any]:
    """One scene's top grasp executed robust_k times; its outcomes."""
    from grasp_bench.simulation.robust import RobustConfig
    from grasp_bench.simulation.scene_trial import SceneModel, robust_scene_trial

    cat_root, names, poses, grasp, target_class, k, pos_err, rot_err, seed = args
    cat = catalogue_at(cat_root)
    model = SceneModel(cat, names, np.asarray(poses))
    classes = [cat.entry(n).class_id for n in names]
    position, quaternion, width = grasp
    rng = np.random.default_rng(seed)
    _, trials = robust_scene_trial(model, np.asarray(position), np.asarray(quaternion),
                                   float(width), rng,
                                   robust=RobustConfig(k=k, position_error=pos_err,
                                                       rotation_error=float(np.deg2rad(rot_err))))
    held_any = [t.success for t in trials]
    held_target = [t.success and classes[t.grasped] == target_class for t in trials]
    return {"grasped_class": int(classes[trials[0].grasped]), "any": held_any,
            "target": held_target, "knocked": int(trials[0].disturbed > 0),
            "infeasible": trials[0].infeasible}


def score_scenes(dataset: str | Path, predictions: str | Path, catalogue: Catalogue,
                 cfg: ScoreConfig, runner: Runner) -> dict[str, Any]:
    """Validate a scene-predictions file against its clutter dataset and score it."""
    from grasp_bench.data.h5io import read_scenes
    from grasp_bench.data.scene_predictions import read_scene_predictions
    from grasp_bench.scoring.validate import MAX_WIDTH

    arrays, attrs = read_scenes(dataset, verify=True)
    pred, pattrs = read_scene_predictions(predictions)
    sc = arrays["scenes"]
    where = f"{predictions}"
    if pattrs["dataset_content_hash"] != attrs["content_hash"]:
        raise SplitError(f"{where} answers another file (content hash "
                         f"{str(pattrs['dataset_content_hash'])[:12]}, this dataset "
                         f"{str(attrs['content_hash'])[:12]}); score it against the file it "
                         "answers")
    split = str(pattrs["split"])
    rows = np.flatnonzero(sc["split"].astype(str) == split)
    answered = np.asarray(pred["scenes"]["scene_index"], np.int64)
    if sorted(answered.tolist()) != rows.tolist():
        raise SplitError(f"{where}: answers {len(answered)} scenes, split {split} has "
                         f"{len(rows)}; answer every scene of the split once")
    g = pred["grasps"]
    _check_values(where, g, MAX_WIDTH)
    from grasp_bench.data.physics_inputs import physics_inputs

    inputs = physics_inputs(catalogue, arrays["objects"])  # checked before any trial
    jobs = _trial_jobs(arrays, attrs, rows, g, catalogue, cfg, where)
    results = runner.map(scene_job, jobs, "scenes") if cfg.physics else []
    task = str(pattrs["task"])
    per = []
    for r, res in zip(rows, results, strict=True):
        held = res[task]
        per.append({"cloud_index": int(r), "kind": sc["kind"][r].decode(),
                    "physics": int(held[0]), "robust": float(np.mean(held)),
                    "any": int(res["any"][0]), "target": int(res["target"][0]),
                    "knocked": res["knocked"], "grasped_class": res["grasped_class"],
                    "target_class": int(sc["target_class"][r]),
                    "infeasible": res["infeasible"]})
    out: dict[str, Any] = {"dataset": f"{attrs['dataset_name']}@{attrs['dataset_version']}",
                           "dataset_version": attrs["dataset_version"],
                           "dataset_content_hash": attrs["content_hash"], "split": split,
                           "model": pattrs["model"], "task": task, "scenes": len(rows),
                           "physics": cfg.physics, "robust_k": cfg.robust_k, **inputs}
    for kind in ("pile", "packed", "all"):
        rows_k = [p for p in per if kind == "all" or p["kind"] == kind]
        if not rows_k:
            continue
        out[kind] = {
            "success": M.rate(sum(p["physics"] for p in rows_k), len(rows_k)),
            "robust": M.bootstrap_mean(np.array([p["robust"] for p in rows_k])),
            "knocked": M.rate(sum(p["knocked"] for p in rows_k), len(rows_k)),
            "infeasible": M.rate(sum(bool(p["infeasible"]) for p in rows_k), len(rows_k))}
    key = "target_class" if task == "target" else "grasped_class"
    out["per_class"] = {c: M.rate(sum(p["physics"] for p in per if p[key] == i),
                                  sum(p[key] == i for p in per))
                        for i, c in enumerate(CLASSES) if any(p[key] == i for p in per)}
    # The keys a leaderboard entry reads (scoring/leaderboard.make_entry): physics success is
    # both layouts' grasp success; what a clutter score does not measure is not given.
    from grasp_bench.files import file_sha256

    out.update({"clouds": len(rows), "predictions_sha256": file_sha256(predictions),
                "checkpoint_sha256": pattrs.get("checkpoint_sha256"),
                "classification": None, "fitness_accuracy": None,
                "physics_success": out.get("all", {}).get("success"),
                "robust_success": out.get("all", {}).get("robust"),
                "pile_success": out.get("pile", {}).get("success"),
                "packed_success": out.get("packed", {}).get("success"),
                "knocked": out.get("all", {}).get("knocked")})
    out["per_cloud"] = per
    return out


def _trial_jobs(arrays: dict[str, Any], attrs: dict[str, Any], rows: np.ndarray,
                g: dict[str, np.ndarray], catalogue: Catalogue, cfg: ScoreConfig,
                where: str) -> list[tuple[Any, ...]]:
    """One trial job a scene of ``rows``: its objects as they lay and its rank-0 grasp."""
    sc, so = arrays["scenes"], arrays["scene_objects"]
    names = arrays["objects"]["name"].astype(str)
    jobs = []
    for r in rows:
        top = np.flatnonzero((g["scene_index"] == r) & (g["rank"] == 0))
        if len(top) != 1:
            raise SplitError(f"{where}: scene {r} has {len(top)} rank-0 grasps; give one")
        t = int(top[0])
        o0, n = int(sc["object_offset"][r]), int(sc["object_count"][r])
        ident = (sc["split"][r].decode(), sc["kind"][r].decode(), int(sc["scene_index"][r]))
        seed = seed_for(int(attrs["master_seed"]), "score", *ident)
        jobs.append((str(catalogue.root), [names[i] for i in so["object_id"][o0:o0 + n]],
                     so["pose"][o0:o0 + n].tolist(),
                     (g["position"][t].astype(np.float64).tolist(),
                      g["quaternion"][t].astype(np.float64).tolist(), float(g["width"][t])),
                     int(sc["target_class"][r]), cfg.robust_k, cfg.position_error,
                     cfg.rotation_error_deg, seed))
    return jobs


def _check_values(where: str, g: dict[str, np.ndarray], max_width: float) -> None:
    """Refuse non-finite grasps, quaternions far from unit length and widths off the
    stroke, naming the first bad row."""
    from grasp_bench.errors import SchemaError

    for name in ("position", "quaternion", "width", "score"):
        bad = ~np.isfinite(g[name].reshape(len(g[name]), -1)).all(axis=1)
        if bad.any():
            raise SchemaError(f"{where}: grasps/{name} is not finite in row "
                              f"{int(np.argmax(bad))}")
    norm = np.linalg.norm(g["quaternion"].astype(np.float64), axis=1)
    if (np.abs(norm - 1) > 1e-3).any():
        raise SchemaError(f"{where}: grasps/quaternion row {int(np.argmax(np.abs(norm - 1)))} "
                          f"has norm {norm.max():.4f}; give unit quaternions (w, x, y, z)")
    if ((g["width"] < 0) | (g["width"] > max_width + 1e-6)).any():
        raise SchemaError(f"{where}: a width outside the stroke 0-{max_width} m")


def scene_score_table(r: dict[str, Any]) -> str:
    """A short text table of a scene score."""
    lines = [f"{r['model']} on {r['dataset']} {r['split']} "
             f"(task {r['task']}, {r['scenes']} scenes)"]
    for kind in ("pile", "packed", "all"):
        if kind in r:
            s, rb, kn = r[kind]["success"], r[kind]["robust"], r[kind]["knocked"]
            lines.append(f"  {kind:7s} success {100 * (s['rate'] or 0):5.1f} % "
                         f"[{100 * s['ci95'][0]:.1f}, {100 * s['ci95'][1]:.1f}]  robust "
                         f"{100 * (rb['mean'] or 0):5.1f} %  knocked "
                         f"{100 * (kn['rate'] or 0):.1f} %  (n {s['n']})")
    for c, v in r["per_class"].items():
        lines.append(f"  {c:20s} {100 * (v['rate'] or 0):5.1f} % of {v['n']}")
    return "\n".join(lines)
