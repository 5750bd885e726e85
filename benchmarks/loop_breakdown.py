"""Usage: loop_breakdown.py RESULT.json [RESULT.json ...]. Where a loop run's grasps fail, from
its rounds (`grasp-bench declutter --out`): for each result, the attempts, how many aimed at an
object of the round's target class (target task; the object a grasp is aimed at is the one
whose surface is nearest its centre, simulation/scene_trial.py), grasp success when aimed at a
target and when not, success by the aimed object's class, the infeasible attempts and how the
rounds ended. ``--smoke`` with no RESULT: the results of one round of the rule (`heuristic`)
on a pile of 2 objects for each task, played here first, in seconds. Last line: one JSON
object."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
from collections import Counter
from pathlib import Path

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
from grasp_bench.classes import CLASSES


def _rate(hits: int, n: int) -> float | None:
    return round(hits / n, 4) if n else None


def breakdown(result: dict) -> dict:
    attempts = [(r, a) for r in result["rounds"] for a in r["attempts"]]
    by_class: dict[str, list[int]] = {}
    aimed = [0, 0]  # attempts aimed at a target, their successes
    other = [0, 0]
    for r, a in attempts:
        name = CLASSES[a["class"]] if a.get("class") is not None else "nothing"
        row = by_class.setdefault(name, [0, 0])
        row[0] += 1
        row[1] += bool(a["success"])
        if r.get("target_class") is not None:
            bucket = aimed if a.get("class") == r["target_class"] else other
            bucket[0] += 1
            bucket[1] += bool(a["success"])
    out = {
        "model": result["model"], "task": result["task"], "kind": result["kind"],
        "rounds": len(result["rounds"]), "attempts": len(attempts),
        "grasp_success": _rate(sum(bool(a["success"]) for _, a in attempts), len(attempts)),
        "infeasible": _rate(sum(bool(a.get("infeasible")) for _, a in attempts),
                            len(attempts)),
        "ends": dict(Counter(r["end"] for r in result["rounds"])),
        "by_class": {k: {"attempts": n, "success": _rate(s, n)}
                     for k, (n, s) in sorted(by_class.items())},
    }
    if result["task"] == "target":
        out["aimed_at_target"] = _rate(aimed[0], len(attempts))
        out["success_aimed_at_target"] = _rate(aimed[1], aimed[0])
        out["success_aimed_elsewhere"] = _rate(other[1], other[0])
    return out


def smoke_results(folder: Path) -> list[str]:
    """One round of the rule on a pile of 2 objects, for each task, played into ``folder``:
    the results' paths."""
    from grasp_bench.loop.protocol import load_loop_config
    from grasp_bench.loop.runner import run_loop

    paths = []
    for task in ("declutter", "target"):
        cfg = dataclasses.replace(load_loop_config("default"), task=task, rounds=1, objects=2,
                                  seeds=(0,))
        out = folder / f"heuristic-{task}-pile.json"
        run_loop("heuristic", {}, cfg, out)
        paths.append(str(out))
    return paths


def main(paths: list[str]) -> None:
    if not paths:
        raise SystemExit(__doc__.splitlines()[0])
    rows = [breakdown(json.loads(Path(p).read_text())) for p in paths]
    for row in rows:
        print(f"{row['model']:<24} {row['task']:<9} {row['kind']:<6} rounds {row['rounds']:>4} "
              f"attempts {row['attempts']:>5} success {row['grasp_success']} "
              + (f"aimed at target {row['aimed_at_target']} (success "
                 f"{row['success_aimed_at_target']}) " if "aimed_at_target" in row else "")
              + f"ends {row['ends']}")
    print(json.dumps({"cores": os.cpu_count(), "results": rows}))


if __name__ == "__main__":
    given = [a for a in sys.argv[1:] if a != "--smoke"]
    with tempfile.TemporaryDirectory() as tmp:
        smoke = "--smoke" in sys.argv[1:] and not given
        main(smoke_results(Path(tmp)) if smoke else given)
