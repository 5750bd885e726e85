"""Usage: label_robustness.py DATASET [PER_CLASS] [--error MM,DEG]. How robust the kept labels
are: up to PER_CLASS (default 60) kept grasps of each class, drawn with a seeded Generator,
each executed 5 times (simulation/robust.py: at its pose and under 4 seeded execution errors of up
to MM mm per axis and DEG degrees about a random axis; default 1,1). Per class: the mean
fraction of executions held (a bootstrap 95 % interval over the grasps, whose executions
share a pose) and the share of grasps held in all 5. The target of the labels
issue: at least 80 % held under 1 mm / 1 degree for cutlery and hardware. Over all the drawn
grasps, how well the stored fitness ranks robustness: the ROC AUC of fitness for a grasp
held in all 5 executions (``fitness_auc_held_all``; 0.5 is no ranking), per class too.

One process; ``--smoke``: one grasp of each class (unless PER_CLASS is given), in seconds.
Prints one JSON object on its last line.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from grasp_bench.classes import CLASSES
from grasp_bench.data.h5io import read
from grasp_bench.labelling.labels import roc_auc
from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.simulation.robust import RobustConfig, robust_trial

sys.path.insert(0, str(Path(__file__).resolve().parent))
from trial_stability import grasp_args


def _r4(x: float) -> float | None:
    """``x`` to 4 places; None (JSON null) for NaN (a class with no grasp not held in all 5)."""
    return None if np.isnan(x) else round(float(x), 4)


def main(dataset: str, per_class: int = 60, error: tuple[float, float] = (1.0, 1.0)) -> None:
    arrays = read(dataset)[0]
    cat = Catalogue.load()
    gr, cl = arrays["grasps"], arrays["clouds"]
    cls = cl["class_id"][gr["cloud_index"]]
    cfg = RobustConfig(k=5, position_error=error[0] / 1000, rotation_error=np.deg2rad(error[1]))
    rng = np.random.default_rng(5)
    t0 = time.perf_counter()
    out: dict[str, dict[str, Any]] = {}
    fits, alls = [], []
    for k, c in enumerate(CLASSES):
        rows = rng.permutation(np.flatnonzero(gr["kept"] & (cls == k)))[:per_class]
        if len(rows) == 0:
            continue
        fr = np.array([robust_trial(cat, *grasp_args(arrays, int(i)),
                                    np.random.default_rng(int(i)), robust=cfg).fraction
                       for i in rows])
        # A 95 % interval of the share held: the grasps resampled (their executions share a
        # pose, so they are not independent draws).
        boot = fr[np.random.default_rng(6).integers(0, len(fr), (2000, len(fr)))].mean(axis=1)
        lo, hi = np.percentile(boot, [2.5, 97.5])
        fit, held_all = gr["fitness"][rows].astype(np.float64), fr >= 1.0
        fits.append(fit)
        alls.append(held_all)
        out[c] = {"grasps": len(rows), "held": round(float(fr.mean()), 4),
                  "held_ci95": [round(float(lo), 4), round(float(hi), 4)],
                  "held_all": round(float(held_all.mean()), 4),
                  "fitness_auc_held_all": _r4(roc_auc(fit, held_all))}
        print(f"{c:20s} {len(rows):3d} kept grasps: {fr.mean():.1%} [{lo:.1%}, {hi:.1%}] of "
              f"executions held, {(fr >= 1.0).mean():.1%} held in all 5", flush=True)
    fit, held_all = np.concatenate(fits), np.concatenate(alls)
    auc = roc_auc(fit, held_all)
    print(f"fitness ranks held-in-all-5 over the {len(fit)} grasps: ROC AUC {auc:.3f} "
          f"({int((~held_all).sum())} not held in all 5)")
    print(json.dumps({"benchmark": "label_robustness", "cores": os.cpu_count(),
                      "dataset": dataset, "position_error_mm": error[0],
                      "rotation_error_deg": error[1], "per_class": out,
                      "fitness_auc_held_all": _r4(auc),
                      "not_held_all": int((~held_all).sum()),
                      "wall_s": round(time.perf_counter() - t0, 1), "target_held": 0.8}))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    err = (1.0, 1.0)
    if "--error" in sys.argv:
        mm, deg = sys.argv[sys.argv.index("--error") + 1].split(",")
        err = (float(mm), float(deg))
        args = [a for a in args if a != sys.argv[sys.argv.index("--error") + 1]]
    per_class = int(args[1]) if len(args) > 1 else 1 if "--smoke" in sys.argv else 60
    main(args[0], per_class, error=err)
