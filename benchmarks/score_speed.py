"""Usage: score_speed.py DATASET PREDICTIONS|oracle [SPLIT]. Time to score a predictions file
with and without physics, and physics trials per second per core (one process).

Grasps that no arm could execute (under the table, starting inside the object) fail without
being simulated; the trial rate counts only the simulated ones. ``oracle`` scores the
dataset's own labels. Trials counted: every execution (robust_k of each top grasp, one of
each further ranked grasp), infeasible ones included (they end before any simulation).
``--smoke``: 2 executions of each top grasp and 2 ranks (the scorer's defaults: 5 and 5), for
a small dataset's split in seconds."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.scoring.evaluate import Evaluator, ScoreConfig
from grasp_bench.scoring.references import oracle_predictions


def main(dataset: str, predictions: str, split: str = "test", smoke: bool = False) -> None:
    cat = Catalogue.load()
    ev = Evaluator(dataset, split)
    if predictions == "oracle":
        import tempfile

        predictions = str(oracle_predictions(dataset, split,
                                             Path(tempfile.mkdtemp()) / "oracle.h5"))
    t0 = time.perf_counter()
    ev.score(predictions, physics=False)
    without = time.perf_counter() - t0
    t0 = time.perf_counter()
    cfg = ScoreConfig(robust_k=2, precision_k=2) if smoke else None
    r = ev.score(predictions, physics=True, catalogue=cat, cfg=cfg)
    with_physics = time.perf_counter() - t0
    ex = r["execution"]
    # Each cloud: robust_k executions of its top grasp, one of each further rank it gives.
    trials = sum(ex["robust_k"] + len(t["ranks_held"]) - 1 for t in r["per_cloud"])
    infeasible = sum(bool(t["infeasible"]) for t in r["per_cloud"])
    rate = trials / max(with_physics - without, 1e-9)
    print(f"{split}: {r['clouds']} clouds scored in {without:.2f} s without physics, "
          f"{with_physics:.2f} s with ({trials} executions, {infeasible} top grasps infeasible; "
          f"{rate:.2f} trials/s/core)")
    print(json.dumps({"benchmark": "score_speed", "cores": os.cpu_count(), "split": split,
                      "model": r["model"], "clouds": r["clouds"],
                      "score_s_no_physics": round(without, 3),
                      "score_s_physics": round(with_physics, 3), "physics_trials": trials,
                      "infeasible_top_grasps": infeasible,
                      "physics_trials_per_s_per_core": round(rate, 3)}))


if __name__ == "__main__":
    a = [x for x in sys.argv[1:] if x != "--smoke"]
    if len(a) < 2:
        raise SystemExit(__doc__.splitlines()[0])
    main(a[0], a[1], a[2] if len(a) > 2 else "test", smoke="--smoke" in sys.argv[1:])
