"""Usage: selection_drop.py CHECKPOINT PRESET DATASET SCORE_JSON [DROP_MM] [WORKERS]. What the
selection's guarded move down (selection.py ``drop``, the presets' ``tip_drop``) changes for a
trained network, in physics, on the split its score JSON covers.

The checkpoint predicts the split twice without test-time votes (they decide the class alone,
not the grasps): without the move (``tip_drop`` 0) and with grasps from above that end at
most DROP_MM (default 10) over the fingertip height taken down to it. Only the clouds whose
top grasp moved are executed, both ways, with the scorer's trials and seeds (keyed by the
cloud), so the others keep the score JSON's outcomes and the split's success before and after
is exact. SCORE_JSON may score a file predicted with either selection (the clouds that did not
move have the same grasp both ways): ``score_selection`` says which one its moved clouds'
outcomes match ("either" when both do), and ``rescored_mismatch`` counts the moved clouds
whose grasp under that selection, executed again, does not give the scored outcome (0 when the
file is this checkpoint's prediction). Prints the moved clouds per class and the paired
difference over the split (McNemar's exact test on the clouds only one held).

``--smoke`` changes nothing but is accepted as every benchmark's is: the inputs set the size
(a checkpoint trained for an epoch on the tiny preset and its score run in seconds).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from baselines.graspcaps.train import load_checkpoint, load_preset, predict
from grasp_bench.data.runner import Runner
from grasp_bench.scoring import metrics as M
from grasp_bench.scoring.evaluate import Evaluator, ScoreConfig
from grasp_bench.scoring.trials import execute


def main(checkpoint: str, preset: str, dataset: str, score_json: str, drop_mm: str = "10",
         workers: str = "1") -> None:
    score = json.loads(Path(score_json).read_text())
    ev = Evaluator(dataset, score["split"])
    net, _ = load_checkpoint(checkpoint, dataset)
    base = dataclasses.replace(load_preset(preset), votes=0)
    top: dict[str, dict[int, Any]] = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for key, drop in (("without", 0.0), ("drop", float(drop_mm) / 1000)):
            path, _ = predict(net, dataset, score["split"],
                              dataclasses.replace(base, tip_drop=drop), Path(tmp) / f"{key}.h5")
            pred, _ = ev.validate(path)
            # The validated file has a rank-0 grasp for every cloud.
            top[key] = {r: g[0] for r, g in ev.ranked_grasps(pred, 1).items()}
    predict_s = time.perf_counter() - t0
    moved = [r for r in map(int, ev.rows)
             if not np.allclose(top["without"][r][0], top["drop"][r][0], atol=1e-9)]
    cfg = ScoreConfig(precision_k=1)
    runner = Runner(workers=int(workers))
    t0 = time.perf_counter()
    try:
        before = execute(ev, {r: [top["without"][r]] for r in moved}, cfg, None, runner)
        after = execute(ev, {r: [top["drop"][r]] for r in moved}, cfg, None, runner)
    finally:
        runner.close()
    trials_s = time.perf_counter() - t0
    rows = {int(c["cloud_index"]): c for c in score["per_cloud"]}
    # The scored file's selection, executed again, gives its outcomes (same grasp, same seed).
    misses = {key: sum(done[r]["physics"] != rows[int(r)]["physics"] for r in moved)
              for key, done in (("without", before), ("drop", after))}
    # "either" where both selections' outcomes match the score (no moved cloud changed).
    scored = ("either" if misses["without"] == misses["drop"]
              else min(misses, key=lambda key: misses[key]))
    mismatch = misses.get(scored, misses["drop"])
    ids = sorted(rows)
    a = {k: np.array([(after[r] if r in after else rows[r])[k] for r in ids], dtype=float)
         for k in ("physics", "robust")}
    b = {k: np.array([(before[r] if r in before else rows[r])[k] for r in ids], dtype=float)
         for k in ("physics", "robust")}
    per_class: dict[str, list[int]] = {}
    for r in moved:
        c = per_class.setdefault(rows[int(r)]["class"], [0, 0, 0])
        c[0] += 1
        c[1] += int(before[r]["physics"])
        c[2] += int(after[r]["physics"])
    print(f"{len(moved)} of {len(ids)} top grasps moved down (at most {drop_mm} mm); held "
          f"before / after, per class:")
    for name, (n, hb, ha) in sorted(per_class.items()):
        print(f"  {name:22s} {n:4d} moved: {hb:4d} -> {ha:4d} held")
    diff = {k: M.paired_bootstrap(a[k], b[k]) for k in a}
    test = M.mcnemar(a["physics"].astype(bool), b["physics"].astype(bool))
    print(f"physics {b['physics'].mean():.1%} -> {a['physics'].mean():.1%} "
          f"({100 * diff['physics']['difference']:+.1f} points "
          f"[{100 * diff['physics']['ci95'][0]:+.1f}, {100 * diff['physics']['ci95'][1]:+.1f}]), "
          f"robust {b['robust'].mean():.1%} -> {a['robust'].mean():.1%}; McNemar "
          f"{test['only_a']} vs {test['only_b']} (p = {test['p_value']:.2g}); re-executed "
          f"grasps differing from the score ({scored}): {mismatch}")
    print(json.dumps({"benchmark": "selection_drop", "cores": os.cpu_count(),
                      "workers": int(workers), "model": score["model"],
                      "dataset": score["dataset"], "split": score["split"],
                      "drop_mm": float(drop_mm), "clouds": len(ids), "moved": len(moved),
                      "moved_per_class": per_class, "physics_before": round(b["physics"].mean(), 4),
                      "physics_after": round(a["physics"].mean(), 4),
                      "robust_before": round(b["robust"].mean(), 4),
                      "robust_after": round(a["robust"].mean(), 4),
                      "physics_difference": diff["physics"], "robust_difference": diff["robust"],
                      "mcnemar": test, "score_selection": scored, "rescored_mismatch": mismatch,
                      "predict_s": round(predict_s, 1), "trials_s": round(trials_s, 1)}))


if __name__ == "__main__":
    main(*[a for a in sys.argv[1:] if a != "--smoke"][:6])
