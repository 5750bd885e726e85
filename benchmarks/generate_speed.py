"""Usage: generate_speed.py [PRESET] [WORKERS...] [--keep DIR]. Wall time of `generate --preset
PRESET` from scratch with each number of local workers (default: thesis with 2; target under
15 minutes on 2 cores), the time of each stage (captures, labels, physics, assembly), and
the speed-up over the first worker count given. With ``--keep DIR`` the dataset of the first
worker count is kept in DIR (one run: it is the same file with any worker count).
``--smoke``: PRESET (default tiny) cut to one cloud a class, 4 grasps annealed for 3 steps and
one execution of one candidate, on 1 worker (unless WORKERS are given), in seconds."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile

from grasp_bench.data.generate import generate
from grasp_bench.data.recipe import load_generate_config
from grasp_bench.data.runner import Runner
from grasp_bench.objects.catalogue import Catalogue


def main(preset: str = "thesis", workers: tuple[int, ...] = (2,), keep: str | None = None,
         smoke: bool = False) -> None:
    cat = Catalogue.load()
    cfg = load_generate_config(preset)
    if smoke:
        cfg = dataclasses.replace(cfg, per_class=1, n_grasps=4, iterations=3, robust_k=1,
                                  verify_candidates=1)
    runs = {}
    for w in workers:
        with tempfile.TemporaryDirectory() as tmp:
            out = keep if keep and w == workers[0] else tmp
            _, s = generate(cat, cfg, out, runner=Runner(workers=w))
        runs[w] = s
        print(f"{preset} with {w} worker(s): {s['wall_s']:.1f} s; stages {s['stage_s']}; "
              f"{s['clouds']} clouds, {s['captures_rendered']} rendered, "
              f"{s['grasping_clouds']} labelled, {s['physics_trials']} trials")
    first = workers[0]
    print(json.dumps({"benchmark": "generate_speed", "preset": preset,
                      "cores": os.cpu_count(),
                      "wall_s": {str(w): r["wall_s"] for w, r in runs.items()},
                      "stage_s": {str(w): r["stage_s"] for w, r in runs.items()},
                      "speedup": {str(w): round(runs[first]["wall_s"] / r["wall_s"], 2)
                                  for w, r in runs.items()},
                      "clouds": runs[first]["clouds"],
                      "captures_rendered": runs[first]["captures_rendered"],
                      "grasps": runs[first]["grasps"],
                      "physics_trials": runs[first]["physics_trials"],
                      "target_wall_s": 900 if preset == "thesis" else None}))


if __name__ == "__main__":
    smoke = "--smoke" in sys.argv[1:]
    args = [a for a in sys.argv[1:] if a != "--smoke"]
    keep_dir = None
    if "--keep" in args:
        k = args.index("--keep")
        keep_dir = args[k + 1]
        del args[k:k + 2]
    main(args[0] if args else "tiny" if smoke else "thesis",
         tuple(int(a) for a in args[1:]) or ((1,) if smoke else (2,)), keep_dir, smoke)
