"""Usage: label_robustness.py DATASET [PER_CLASS] [--error MM,DEG]. How robust the kept labels
are: up to PER_CLASS (default 60) kept grasps of each class, drawn with a seeded Generator,
each executed 5 times (world/robust.py: at its pose and under 4 seeded execution errors of up
to MM mm per axis and DEG degrees about a random axis; default 1,1). Per class: the mean
fraction of executions held (a bootstrap 95 % interval over the grasps, whose executions
share a pose) and the share of grasps held in all 5. The target of the labels
issue: at least 80 % held under 1 mm / 1 degree for cutlery and hardware.

One process. Prints one JSON object on its last line.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from grasp_bench.classes import CLASSES
from grasp_bench.data.h5io import read
from grasp_bench.world.catalogue import Catalogue
from grasp_bench.world.robust import RobustConfig, robust_trial

sys.path.insert(0, str(Path(__file__).resolve().parent))
from trial_stability import grasp_args


def main(dataset: str, per_class: int = 60, error: tuple[float, float] = (1.0, 1.0)) -> None:
    arrays = read(dataset)[0]
    cat = Catalogue.load()
    gr, cl = arrays["grasps"], arrays["clouds"]
    cls = cl["class_id"][gr["cloud_index"]]
    cfg = RobustConfig(k=5, position_error=error[0] / 1000, rotation_error=np.deg2rad(error[1]))
    rng = np.random.default_rng(5)
    t0 = time.perf_counter()
    out: dict[str, dict[str, float]] = {}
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
        out[c] = {"grasps": len(rows), "held": round(float(fr.mean()), 4),
                  "held_ci95": [round(float(lo), 4), round(float(hi), 4)],
                  "held_all": round(float((fr >= 1.0).mean()), 4)}
        print(f"{c:20s} {len(rows):3d} kept grasps: {fr.mean():.1%} [{lo:.1%}, {hi:.1%}] of "
              f"executions held, {(fr >= 1.0).mean():.1%} held in all 5", flush=True)
    print(json.dumps({"benchmark": "label_robustness", "cores": os.cpu_count(),
                      "dataset": dataset, "position_error_mm": error[0],
                      "rotation_error_deg": error[1], "per_class": out,
                      "wall_s": round(time.perf_counter() - t0, 1), "target_held": 0.8}))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    err = (1.0, 1.0)
    if "--error" in sys.argv:
        mm, deg = sys.argv[sys.argv.index("--error") + 1].split(",")
        err = (float(mm), float(deg))
        args = [a for a in args if a != sys.argv[sys.argv.index("--error") + 1]]
    main(args[0], *(int(a) for a in args[1:2]), error=err)
