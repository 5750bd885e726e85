"""Usage: trial_stability.py DATASET [GRASPS] [--reference]. How often the physics trial's
outcome survives a change of the grasp pose too small to matter.

GRASPS (default 200) grasps are drawn from the dataset, stratified by class (the same number
of each of the 8 classes, 60 % of them kept grasps and 40 % not kept, every one a grasp the
trial simulates: not below the table, not starting inside the object). Each is executed at
its stored pose and at three neighbours: the pose rounded to float32 (the case the issue
reported: 1e-8 m apart), and two poses moved 0.1 mm along a random direction and turned
0.1 degree about a random axis. A grasp is stable when all four outcomes agree.

One process; ``--reference`` runs physics.REFERENCE_TRIAL (slow) instead of the default
trial; ``--smoke``: 8 grasps, one of each class (unless GRASPS is given), in seconds. Prints
one JSON object on its last line.
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Any

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from grasp_bench.classes import CLASSES
from grasp_bench.data.h5io import read
from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.simulation.feasibility import trial_feasibility
from grasp_bench.simulation.trial import REFERENCE_TRIAL, GraspTrialConfig, grasp_trial
from grasp_bench.transforms import canonical, quat_multiply

#: The pose change (m, degrees) an outcome must survive.
POSITION_STEP = 1e-4
ROTATION_STEP = 0.1


def sample_grasps(arrays: dict[str, Any], catalogue: Catalogue, n: int, seed: int = 12,
                  kept_fraction: float = 0.6) -> list[int]:
    """Rows of ``grasps/``: ``n // 8`` per class, ``kept_fraction`` of them kept, each one a
    grasp the trial simulates (trial_feasibility == ""), drawn with a seeded Generator."""
    rng = np.random.default_rng(seed)
    gr, cl = arrays["grasps"], arrays["clouds"]
    cls = cl["class_id"][gr["cloud_index"]]
    per = n // len(CLASSES)
    out: list[int] = []
    for c in range(len(CLASSES)):
        for kept, k in ((True, round(per * kept_fraction)),
                        (False, per - round(per * kept_fraction))):
            got = 0
            for i in rng.permutation(np.flatnonzero((cls == c) & (gr["kept"] == kept))):
                if got == k:
                    break
                if trial_feasibility(catalogue, *grasp_args(arrays, int(i))) == "":
                    out.append(int(i))
                    got += 1
    return out


def grasp_args(arrays: dict[str, Any], i: int) -> tuple[str, np.ndarray, np.ndarray,
                                                        np.ndarray, float]:
    """(name, object pose, position, quaternion, width) of grasp row ``i``, as stored."""
    gr, cl, ob = arrays["grasps"], arrays["clouds"], arrays["objects"]
    r = int(gr["cloud_index"][i])
    name = ob["name"][cl["object_id"][r]].decode()
    return (name, cl["object_pose"][r], gr["position"][i].astype(np.float64),
            gr["quaternion"][i].astype(np.float64), float(gr["width"][i]))


def neighbours(position: np.ndarray, quaternion: np.ndarray, rng: np.random.Generator
               ) -> list[tuple[np.ndarray, np.ndarray]]:
    """The float32-rounded pose and two poses POSITION_STEP / ROTATION_STEP away."""
    out = [(position.astype(np.float32).astype(np.float64),
            quaternion.astype(np.float32).astype(np.float64))]
    for _ in range(2):
        d = rng.normal(size=3)
        axis = rng.normal(size=3)
        d /= np.linalg.norm(d)
        axis /= np.linalg.norm(axis)
        half = np.radians(ROTATION_STEP) / 2
        turn = np.concatenate([[np.cos(half)], axis * np.sin(half)])
        out.append((position + POSITION_STEP * d, canonical(quat_multiply(turn, quaternion))))
    return out


def main(dataset: str, n: int = 200, reference: bool = False) -> None:
    cat = Catalogue.load()
    arrays = read(dataset)[0]
    cfg = REFERENCE_TRIAL if reference else GraspTrialConfig()
    rows = sample_grasps(arrays, cat, n)
    cls = arrays["clouds"]["class_id"][arrays["grasps"]["cloud_index"]]
    changed: list[int] = []
    success = 0
    per_class: dict[str, list[int]] = {c: [0, 0] for c in CLASSES}
    trials = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for i in rows:
        name, pose, position, q, width = grasp_args(arrays, i)
        base = grasp_trial(cat, name, pose, position, q, width, cfg=cfg).success
        rng = np.random.default_rng(np.random.SeedSequence([12, i]))
        others = [grasp_trial(cat, name, pose, p, qq, width, cfg=cfg).success
                  for p, qq in neighbours(position, q, rng)]
        trials += 1 + len(others)
        success += base
        stable = all(o == base for o in others)
        per_class[CLASSES[cls[i]]][0] += stable
        per_class[CLASSES[cls[i]]][1] += 1
        if not stable:
            changed.append(i)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stable_frac = 1 - len(changed) / len(rows)
    print(f"{len(rows)} grasps, {trials} trials in {wall:.0f} s: outcome stable for "
          f"{stable_frac:.1%} under a {POSITION_STEP * 1e3:.1f} mm / {ROTATION_STEP} degree "
          f"change (and float32 rounding); success {success / len(rows):.1%}")
    print(json.dumps({
        "benchmark": "trial_stability", "cores": os.cpu_count(), "dataset": dataset,
        "config": "reference" if reference else "default", "grasps": len(rows),
        "trials": trials, "stable": round(stable_frac, 4), "changed": changed,
        "success_rate": round(success / len(rows), 4),
        "per_class_stable": {c: round(s / max(t, 1), 3) for c, (s, t) in per_class.items()},
        "position_step_m": POSITION_STEP, "rotation_step_deg": ROTATION_STEP,
        "wall_s": round(wall, 1), "cpu_s": round(cpu, 1)}))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    n = int(args[1]) if len(args) > 1 else 8 if "--smoke" in sys.argv else 200
    main(args[0], n, reference="--reference" in sys.argv)
