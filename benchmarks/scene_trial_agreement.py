"""Usage: scene_trial_agreement.py DATASET [N] [--seed S] [--part K/M]. How often the grasp
trial in a clutter scene (simulation/scene_trial.py) and the independent trial of
tests/independent_trial.py, extended to scenes (the neighbours as further bodies, the grasp
judged on the object it was annealed on), agree. Samples N grasps (default 240) of DATASET's
test scenes, half kept labels and half not (collision-free), and runs both on each; prints
the confusion matrix, the agreement by layout, how many of the sampled kept labels held in
the scene trial, and each disagreement; ``--part K/M`` runs the
K-th of M interleaved parts of the same sample (one process a core). ``--smoke``: 2 grasps
(unless N is given), in seconds. Last line: JSON."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from independent_trial import independent_trial

from grasp_bench.data.carried import catalogue_of
from grasp_bench.data.h5io import read_scenes
from grasp_bench.logs import progress
from grasp_bench.simulation.scene_trial import SceneModel, scene_trial


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("n", nargs="?", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--part", default="1/1")
    ap.add_argument("--smoke", action="store_true", help="2 grasps, unless N is given")
    a = ap.parse_args()
    if a.n is None:
        a.n = 2 if a.smoke else 240
    k, m = (int(x) for x in a.part.split("/"))
    arrays, attrs = read_scenes(a.dataset, verify=True)
    cat = catalogue_of(attrs, None, Path(a.dataset))
    sc, so, gr = arrays["scenes"], arrays["scene_objects"], arrays["grasps"]
    names = arrays["objects"]["name"].astype(str)
    scored = np.isin(gr["scene_index"], np.flatnonzero(sc["split"] != b"train"))
    free = scored & gr["collision_free"]
    rng = np.random.default_rng(a.seed)
    kept, other = np.flatnonzero(free & gr["kept"]), np.flatnonzero(free & ~gr["kept"])
    pick = np.sort(np.concatenate([rng.choice(kept, min(a.n // 2, len(kept)), replace=False),
                                   rng.choice(other, min(a.n - a.n // 2, len(other)),
                                              replace=False)]))[k - 1::m]
    confusion = np.zeros((2, 2), dtype=int)  # rows: scene trial, columns: independent
    by_kind: dict[str, list[int]] = {}
    worse = []
    kept_held: list[int] = []
    models: dict[int, SceneModel] = {}
    t0 = time.perf_counter()
    for g in progress(pick, desc="grasps"):
        r = int(gr["scene_index"][g])
        o0, n = int(sc["object_offset"][r]), int(sc["object_count"][r])
        obj_names = [names[i] for i in so["object_id"][o0:o0 + n]]
        poses = so["pose"][o0:o0 + n]
        if r not in models:
            models[r] = SceneModel(cat, obj_names, poses)
        i = int(gr["instance"][g])
        pos, q, w = (gr["position"][g].astype(np.float64), gr["quaternion"][g].astype(np.float64),
                     float(gr["width"][g]))
        ours = scene_trial(models[r], pos, q, w, target=i).success
        theirs, info = independent_trial(cat, obj_names[i], poses[i], pos, q, w,
                                         neighbours=[(obj_names[j], poses[j]) for j in range(n)
                                                     if j != i])
        confusion[int(ours), int(theirs)] += 1
        if gr["kept"][g]:
            kept_held.append(int(ours))
        kind = sc["kind"][r].decode()
        by_kind.setdefault(kind, []).append(int(ours == theirs))
        if ours != theirs:
            worse.append({"scene": r, "kind": kind, "object": obj_names[i],
                          "fitness": round(float(gr["fitness"][g]), 3), "ours": bool(ours),
                          "independent": bool(theirs), "lift": round(info["lift"], 3),
                          "infeasible": info["infeasible"]})
    for d in worse:
        print("disagree:", d)
    agree = int(np.trace(confusion))
    print(json.dumps({"cores": os.cpu_count(), "dataset": attrs["dataset_name"],
                      "grasps": int(confusion.sum()),
                      "agreement": round(agree / confusion.sum(), 4),
                      "confusion_scene_by_independent": confusion.tolist(),
                      "kept_sampled": len(kept_held),
                      "kept_held_in_scene": int(sum(kept_held)),
                      "agreement_by_kind": {k: round(float(np.mean(v)), 4)
                                            for k, v in by_kind.items()},
                      "wall_s": round(time.perf_counter() - t0, 1)}))


if __name__ == "__main__":
    main()
