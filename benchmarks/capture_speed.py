"""Captures per second per core: render + noise + preprocessing (target >= 20), with the
breakdown, and the physics settling time reported beside it (one process, one object at a
time, the catalogue cycled through).

Usage: capture_speed.py [N] [CONFIG] [--smoke]: N captures (default 60; ``--smoke``: 2) with
capture preset CONFIG (default ``default``)."""

from __future__ import annotations

import json
import os
import statistics
import sys

from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.sensing.capture import capture, capture_seed, load_capture_config


def main(n: int = 60, config: str = "default") -> None:
    cat = Catalogue.load()
    cfg = load_capture_config(config)
    names = [e.name for e in cat]
    capture(cat, names[0], cfg, 0)  # warm-up: imports, Open3D and pybullet start-up
    stages: dict[str, list[float]] = {"settle": [], "render": [], "noise": [], "preprocess": []}
    for i in range(n):
        name = names[(i * 7) % len(names)]
        result = capture(cat, name, cfg, capture_seed(0, name, i))
        for k, v in result.timings.items():
            stages[k].append(v)
    mean = {k: statistics.mean(v) for k, v in stages.items()}
    sensor = mean["render"] + mean["noise"] + mean["preprocess"]
    for k, v in mean.items():
        print(f"{k:>10}: {1000 * v:7.1f} ms mean")
    print(f"render + noise + preprocess: {1 / sensor:.1f} captures/s/core "
          f"(with settling: {1 / (sensor + mean['settle']):.1f})")
    print(json.dumps({"benchmark": "capture_speed", "cores": os.cpu_count(), "captures": n,
                      **{f"{k}_ms": round(1000 * v, 2) for k, v in mean.items()},
                      "captures_per_s_per_core": round(1 / sensor, 2),
                      "with_settle_per_s_per_core": round(1 / (sensor + mean["settle"]), 2),
                      "target_per_s_per_core": 20}))


if __name__ == "__main__":
    smoke = "--smoke" in sys.argv[1:]
    a = [x for x in sys.argv[1:] if x != "--smoke"]
    main(int(a[0]) if a else 2 if smoke else 60, a[1] if len(a) > 1 else "default")
