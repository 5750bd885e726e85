"""Usage: labeller_speed.py [CLOUDS] [TRIALS]. Annealed grasps per second per core at the
default settings (target >= 200), with the breakdown: time in the fitness, in collision
checks and the rest; and physics grasp trials per second, measured apart (TRIALS per cloud).
One process, the catalogue cycled through; captures are made first and not timed. ``--smoke``:
3 clouds (the first two have no kept grasp) and 1 trial a cloud, unless CLOUDS and TRIALS are
given, in seconds."""

from __future__ import annotations

import json
import os
import sys
import time

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from grasp_bench.labelling.annealing import AnnealConfig, label_cloud
from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.sensing.capture import capture, capture_seed, load_capture_config
from grasp_bench.sensing.scene import posed_mesh
from grasp_bench.simulation.trial import grasp_trial


def main(clouds: int = 12, trials: int = 4) -> None:
    cat = Catalogue.load()
    cfg = AnnealConfig()
    cap_cfg = load_capture_config()
    names = [e.name for e in cat if e.class_name != "cutlery"]
    picked = [names[(i * 7) % len(names)] for i in range(clouds)]
    caps = [capture(cat, n, cap_cfg, capture_seed(0, n, 0)) for n in picked]
    caps = [c for c in caps if c.processed.points is not None]
    timings = {"fitness": 0.0, "collision": 0.0}
    grasps = 0
    total = 0.0
    labelled = []
    for c in caps:
        meshes = posed_mesh(cat, c.name, c.placement.pose)
        t0 = time.perf_counter()
        labels = label_cloud(c.processed.points, c.processed.normals, cfg,
                             np.random.default_rng(0), true_mesh=meshes, timings=timings)
        total += time.perf_counter() - t0
        grasps += len(labels.fitness)
        labelled.append((c, labels))
    t0 = time.perf_counter()
    n_trials = 0
    for c, labels in labelled:
        for i in np.flatnonzero(labels.kept)[:trials]:
            grasp_trial(cat, c.name, c.placement.pose, labels.position[i],
                        labels.quaternion[i], float(labels.width[i]), cfg.gripper)
            n_trials += 1
    physics = time.perf_counter() - t0
    rate = grasps / total
    other = total - timings["fitness"] - timings["collision"]
    print(f"{grasps} grasps annealed in {total:.1f} s: {rate:.0f} grasps/s/core "
          f"(fitness {timings['fitness']:.1f} s, collision {timings['collision']:.1f} s, "
          f"other {other:.1f} s); {n_trials} physics trials: {n_trials / physics:.2f}/s")
    print(json.dumps({
        "benchmark": "labeller_speed", "cores": os.cpu_count(), "clouds": len(caps),
        "grasps": grasps, "iterations": cfg.iterations,
        "annealed_grasps_per_s_per_core": round(rate, 1),
        "fitness_s": round(timings["fitness"], 2),
        "collision_s": round(timings["collision"], 2), "other_s": round(other, 2),
        "fitness_evals_per_s": round(grasps * (cfg.iterations + 1) / timings["fitness"], 0),
        "collision_checks_per_s": round(grasps * cfg.iterations / timings["collision"], 0),
        "physics_trials": n_trials,
        "physics_trials_per_s": round(n_trials / physics, 3) if physics > 0 else None,
        "target_grasps_per_s_per_core": 200}))


if __name__ == "__main__":
    smoke = "--smoke" in sys.argv[1:]
    a = [int(x) for x in sys.argv[1:] if x != "--smoke"]
    clouds, trials = (a + ([3, 1] if smoke else [12, 4])[len(a):])[:2]
    main(clouds, trials)
