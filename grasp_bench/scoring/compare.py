"""Two scores of the same split compared cloud by cloud (``grasp-bench compare``): the exact
McNemar test on the paired physics outcomes, and for every per-cloud metric the mean
difference A - B with a paired bootstrap interval. Two models are told apart by a paired
test on the same clouds, not by eye."""

from __future__ import annotations

from typing import Any

import numpy as np

from grasp_bench.errors import GraspBenchError
from grasp_bench.scoring import metrics as M

#: Per-cloud values compared: (key in a score's per_cloud rows, label, higher is better).
PER_CLOUD: tuple[tuple[str, str, bool], ...] = (
    ("correct", "classification", True),
    ("fitness_mae", "fitness MAE", False),
    ("rotation_deg", "rotation error (deg)", False),
    ("collision_free", "collision-free", True),
    ("physics", "physics success", True),
    ("robust", "robust success", True),
    ("precision", "precision of the top k", True),
)


#: The range of each per-cloud value a score may hold (None: not measured).
_RANGE = {"correct": (0.0, 1.0), "fitness_mae": (0.0, 1.0), "rotation_deg": (0.0, 180.0),
          "collision_free": (0.0, 1.0), "physics": (0.0, 1.0), "robust": (0.0, 1.0),
          "precision": (0.0, 1.0)}


def check_score(score: Any, name: str) -> None:
    """Raise GraspBenchError naming the first thing that makes ``score`` not a score JSON of
    `grasp-bench score` (its identity, one row a cloud, each value in its range)."""
    how = "give the JSON `grasp-bench score --out FILE` wrote"
    if not isinstance(score, dict):
        raise GraspBenchError(f"score {name} is a JSON {type(score).__name__}, not an object; "
                              f"{how}")
    for key in ("model", "dataset", "dataset_content_hash", "split"):
        if not isinstance(score.get(key), str) or not score[key]:
            raise GraspBenchError(f"score {name} has no {key!r} (a string); {how}")
    rows = score.get("per_cloud")
    if not isinstance(rows, list) or not rows:
        raise GraspBenchError(f"score {name} has no per-cloud rows (a non-empty list "
                              "'per_cloud'); score the whole split again with this version")
    seen: set[int] = set()
    for k, row in enumerate(rows):
        where = f"score {name}, per_cloud[{k}]"
        if not isinstance(row, dict):
            raise GraspBenchError(f"{where} is not an object; {how}")
        ident = row.get("cloud_index")
        if isinstance(ident, bool) or not isinstance(ident, int) or ident < 0 or ident in seen:
            raise GraspBenchError(f"{where}: cloud_index must be a whole number >= 0, once a "
                                  f"cloud (found {ident!r}); {how}")
        seen.add(ident)
        for key, (low, high) in _RANGE.items():
            v = row.get(key)
            if v is None:
                continue
            if not isinstance(v, int | float) or not np.isfinite(v) or not low <= v <= high:
                raise GraspBenchError(f"{where}: {key} {v!r} is not a number in [{low:g}, "
                                      f"{high:g}]; {how}")


def _column(score: dict[str, Any], key: str) -> np.ndarray:
    return np.array([np.nan if row.get(key) is None else float(row[key])
                     for row in score["per_cloud"]], dtype=np.float64)


def compare(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Paired comparison of two score dicts (``Evaluator.score``) of one dataset and split."""
    check_score(a, "A")
    check_score(b, "B")
    for k in ("dataset", "dataset_content_hash", "split"):
        if a.get(k) != b.get(k):
            raise GraspBenchError(f"the two scores are of different {k}s ({a.get(k)!r} and "
                                  f"{b.get(k)!r}); compare scores of one dataset and split")
    if a.get("physics_sha256") and b.get("physics_sha256") and (
            a["physics_sha256"] != b["physics_sha256"]):  # one file, other catalogues
        raise GraspBenchError("the two scores' trials read other physics (physics_sha256 "
                              f"{a['physics_sha256'][:12]} and {b['physics_sha256'][:12]}); "
                              "score both against the catalogue the dataset carries")
    for s, name in ((a, "A"), (b, "B")):
        if "per_cloud" not in s:
            raise GraspBenchError(f"score {name} has no per-cloud results; score it again "
                                  "with this version of grasp-bench")
    ids_a = [r["cloud_index"] for r in a["per_cloud"]]
    ids_b = [r["cloud_index"] for r in b["per_cloud"]]
    if ids_a != ids_b:
        raise GraspBenchError("the two scores cover different clouds; score both files on the "
                              "whole split")
    out: dict[str, Any] = {"a": a["model"], "b": b["model"], "dataset": a["dataset"],
                           "split": a["split"], "clouds": len(ids_a), "metrics": {}}
    for key, label, higher in PER_CLOUD:
        va, vb = _column(a, key), _column(b, key)
        if not (np.isfinite(va) & np.isfinite(vb)).any():
            continue
        d = M.paired_bootstrap(va, vb)
        d["label"] = label
        d["higher_is_better"] = higher
        d["a_mean"] = round(float(np.nanmean(va[np.isfinite(vb)])), 4)
        d["b_mean"] = round(float(np.nanmean(vb[np.isfinite(va)])), 4)
        out["metrics"][key] = d
    if "physics" in out["metrics"]:
        out["mcnemar_physics"] = M.mcnemar(_column(a, "physics") > 0.5,
                                           _column(b, "physics") > 0.5)
        # Clutter scores: each layout apart too (its rows carry "kind").
        kinds = [r.get("kind") for r in a["per_cloud"]]
        if all(k is not None for k in kinds):
            out["by_kind"] = {}
            for kind in sorted(set(kinds)):
                rows = np.array([k == kind for k in kinds])
                va, vb = _column(a, "physics")[rows], _column(b, "physics")[rows]
                d = M.paired_bootstrap(va, vb)
                d["mcnemar"] = M.mcnemar(va > 0.5, vb > 0.5)
                d["a_mean"], d["b_mean"] = round(float(va.mean()), 4), round(float(vb.mean()), 4)
                out["by_kind"][kind] = d
    return out


def compare_table(result: dict[str, Any]) -> str:
    """The comparison as text: one line a metric."""
    lines = [f"A = {result['a']}, B = {result['b']} on {result['dataset']} {result['split']} "
             f"({result['clouds']} clouds, paired)",
             f"  {'metric':<24}{'A':>9}{'B':>9}{'A - B':>9}  95 % interval    p"]
    for m in result["metrics"].values():
        lo, hi = m["ci95"]
        lines.append(f"  {m['label']:<24}{m['a_mean']:>9.4f}{m['b_mean']:>9.4f}"
                     f"{m['difference']:>+9.4f}  [{lo:+.4f}, {hi:+.4f}]  {m['p_value']:.4f}"
                     f"  (n {m['n']})")
    mc = result.get("mcnemar_physics")
    if mc:
        lines.append(f"  physics, McNemar exact: only A held {mc['only_a']}, only B held "
                     f"{mc['only_b']}, both {mc['both']}, neither {mc['neither']}: "
                     f"p = {mc['p_value']:.4g}")
    for kind, d in result.get("by_kind", {}).items():
        lo, hi = d["ci95"]
        k = d["mcnemar"]
        lines.append(f"  {kind}: physics {d['a_mean']:.4f} vs {d['b_mean']:.4f}, "
                     f"{d['difference']:+.4f} [{lo:+.4f}, {hi:+.4f}]; McNemar only A "
                     f"{k['only_a']}, only B {k['only_b']}: p = {k['p_value']:.4g} (n {d['n']})")
    return "\n".join(lines)
