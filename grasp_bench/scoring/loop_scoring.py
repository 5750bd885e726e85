"""The loop's figures (docs/stages/loop.md#results), from the rounds' records.

- **grasp success** (GSR): successes / attempts;
- **declutter rate** (DR, declutter): successes / objects on the table at the rounds' starts;
- **target rate** (target): targets lifted / target-class objects at the starts.

Each pooled over every round of every protocol seed, with a 95 % interval from a bootstrap
over rounds (a round's attempts are not independent of each other), and the mean and
standard deviation of the per-seed values, as VGN and GIGA report them. ``compare_loops``
pairs two runs round by round on the same protocol and seeds.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from grasp_bench.errors import GraspBenchError

#: Bootstrap resamples of the rounds.
BOOTSTRAP = 2000


def _ratio(num: np.ndarray, den: np.ndarray, seed: int = 0) -> dict[str, Any]:
    """sum(num) / sum(den) with a bootstrap interval over the rows (rounds)."""
    total = float(den.sum())
    rate = float(num.sum()) / total if total else 0.0
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(num), (BOOTSTRAP, len(num)))
    dens = den[pick].sum(1)
    boots = np.where(dens > 0, num[pick].sum(1) / np.maximum(dens, 1), 0.0)
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return {"rate": round(rate, 4), "ci95": [round(float(lo), 4), round(float(hi), 4)],
            "successes": int(num.sum()), "n": int(den.sum())}


def _columns(records: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    return {"seed": np.array([r["seed"] for r in records], dtype=np.int64),
            "successes": np.array([r["successes"] for r in records], dtype=np.float64),
            "attempts": np.array([len(r["attempts"]) for r in records], dtype=np.float64),
            "objects": np.array([r["targets"] for r in records], dtype=np.float64)}


def summarise(records: Sequence[dict[str, Any]], cfg: Any, protocol_hash: str
              ) -> dict[str, Any]:
    """The result's figures (see the module) and what a leaderboard entry needs (the run's
    ``protocol_hash`` is its dataset content hash)."""
    if not records:
        raise GraspBenchError("no rounds to summarise")
    col = _columns(records)
    clear_key = "declutter_rate" if cfg.task == "declutter" else "target_rate"
    out: dict[str, Any] = {}
    for key, den in (("grasp_success", col["attempts"]), (clear_key, col["objects"])):
        m = _ratio(col["successes"], den)
        per_seed = []
        for s in cfg.seeds:
            rows = col["seed"] == s
            d = float(den[rows].sum())
            per_seed.append(round(float(col["successes"][rows].sum()) / d, 4) if d else 0.0)
        m["per_seed"] = per_seed
        m["seed_mean"] = round(float(np.mean(per_seed)), 4)
        m["seed_std"] = round(float(np.std(per_seed, ddof=1)), 4) if len(per_seed) > 1 else 0.0
        out[key] = m
    ends: dict[str, int] = {}
    for r in records:
        ends[r["end"]] = ends.get(r["end"], 0) + 1
    out["ends"] = dict(sorted(ends.items()))
    out["attempts_per_round"] = round(float(col["attempts"].mean()), 3)
    out["knocked_off"] = int(sum(len(a["fell"]) for r in records for a in r["attempts"]))
    out["clouds"] = len(records)
    out["dataset_content_hash"] = protocol_hash
    return out


def loop_table(result: dict[str, Any]) -> str:
    """A run's figures as text."""
    clear_key = "declutter_rate" if result["task"] == "declutter" else "target_rate"
    lines = [f"{result['model']} on {result['task']}, {result['kind']} "
             f"({result['clouds']} rounds, seeds {', '.join(map(str, result['config']['seeds']))})"]
    for key, label in (("grasp_success", "grasp success"),
                       (clear_key, clear_key.replace("_", " "))):
        m = result[key]
        lines.append(f"  {label:<16}{100 * m['rate']:6.1f} %  [{100 * m['ci95'][0]:.1f}, "
                     f"{100 * m['ci95'][1]:.1f}]   over seeds {100 * m['seed_mean']:.1f} ± "
                     f"{100 * m['seed_std']:.1f} %   ({m['successes']} of {m['n']})")
    ends = ", ".join(f"{k} {v}" for k, v in result["ends"].items())
    lines.append(f"  rounds ended: {ends}; {result['attempts_per_round']} attempts a round; "
                 f"{result['knocked_off']} objects knocked off the workspace")
    return "\n".join(lines)


def compare_loops(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Two runs of one protocol paired round by round: for each figure the difference A - B
    with a paired bootstrap over rounds, and the rounds each did better in; McNemar on the
    rounds' first attempts (the same scene and view for both)."""
    from grasp_bench.scoring import metrics as M

    for k in ("protocol_hash", "task", "kind"):
        if a.get(k) != b.get(k):
            raise GraspBenchError(f"the two loop results are of different {k}s ({a.get(k)!r} "
                                  f"and {b.get(k)!r}); compare runs of one protocol")
    ids_a = [(r["seed"], r["round"]) for r in a["rounds"]]
    ids_b = [(r["seed"], r["round"]) for r in b["rounds"]]
    if ids_a != ids_b:
        raise GraspBenchError("the two loop results cover different rounds; run both with the "
                              "same --seeds and --rounds")
    ca, cb = _columns(a["rounds"]), _columns(b["rounds"])
    clear_key = "declutter_rate" if a["task"] == "declutter" else "target_rate"
    out: dict[str, Any] = {"a": a["model"], "b": b["model"], "task": a["task"],
                           "kind": a["kind"], "rounds": len(ids_a), "metrics": {}}
    rng = np.random.default_rng(0)
    pick = rng.integers(0, len(ids_a), (BOOTSTRAP, len(ids_a)))
    for key, den in (("grasp_success", "attempts"), (clear_key, "objects")):
        def rates(c: dict[str, np.ndarray], den: str = den) -> np.ndarray:
            d = c[den][pick].sum(1)
            return np.where(d > 0, c["successes"][pick].sum(1) / np.maximum(d, 1), 0.0)

        diff = rates(ca) - rates(cb)
        lo, hi = np.percentile(diff, [2.5, 97.5])
        # From the rounds, not the file's summary: what is compared is what was played.
        ra, rb = (float(c["successes"].sum() / max(c[den].sum(), 1)) for c in (ca, cb))
        out["metrics"][key] = {"a": round(ra, 4), "b": round(rb, 4),
                               "diff": round(ra - rb, 4),
                               "ci95": [round(float(lo), 4), round(float(hi), 4)]}
    # Per round: who cleared more (declutter / target rate of the round).
    cleared_a = ca["successes"] / np.maximum(ca["objects"], 1)
    cleared_b = cb["successes"] / np.maximum(cb["objects"], 1)
    out["round_clearance"] = M.paired_bootstrap(cleared_a, cleared_b)
    out["rounds_better"] = {"a": int((cleared_a > cleared_b).sum()),
                            "b": int((cleared_b > cleared_a).sum()),
                            "tied": int((cleared_a == cleared_b).sum())}
    first_a = np.array([bool(r["attempts"]) and r["attempts"][0]["success"]
                        for r in a["rounds"]])
    first_b = np.array([bool(r["attempts"]) and r["attempts"][0]["success"]
                        for r in b["rounds"]])
    out["mcnemar_first_attempt"] = M.mcnemar(first_a, first_b)
    out["first_attempt"] = {"a": round(float(first_a.mean()), 4),
                            "b": round(float(first_b.mean()), 4)}
    return out


def compare_loops_table(r: dict[str, Any]) -> str:
    lines = [f"A = {r['a']}, B = {r['b']} on {r['task']}, {r['kind']} ({r['rounds']} rounds, "
             "paired)", f"  {'figure':<22}{'A':>8}{'B':>8}{'A - B':>9}  95 % interval"]
    for key, m in r["metrics"].items():
        lines.append(f"  {key.replace('_', ' '):<22}{100 * m['a']:7.1f}%{100 * m['b']:7.1f}%"
                     f"{100 * m['diff']:+8.1f}  [{100 * m['ci95'][0]:+.1f}, "
                     f"{100 * m['ci95'][1]:+.1f}]")
    mc, rc, rb = r["mcnemar_first_attempt"], r["round_clearance"], r["rounds_better"]
    lines.append(f"  first attempt: A {100 * r['first_attempt']['a']:.1f} %, B "
                 f"{100 * r['first_attempt']['b']:.1f} %; McNemar exact: only A held "
                 f"{mc['only_a']}, only B held {mc['only_b']}: p = {mc['p_value']:.4g}")
    if rc["difference"] is not None:
        lines.append(f"  a round's share cleared, A - B: {100 * rc['difference']:+.1f} "
                     f"[{100 * rc['ci95'][0]:+.1f}, {100 * rc['ci95'][1]:+.1f}], "
                     f"p = {rc['p_value']:.4g}; rounds A cleared more {rb['a']}, B "
                     f"{rb['b']}, tied {rb['tied']}")
    return "\n".join(lines)
