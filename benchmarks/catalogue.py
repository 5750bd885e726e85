"""Catalogue build time (1 and 2 workers) and drop-test speed over the committed catalogue.
``--smoke``: one can and one cuboid (convex: few collision pieces) built the same two ways, and
the drop test of the catalogue's first two objects, in seconds."""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np

from grasp_bench.objects.catalogue import (
    DEFAULT_CATALOGUE,
    Catalogue,
    build_catalogue,
    load_recipe,
)
from grasp_bench.simulation.physics import drop_test


def main(smoke: bool = False) -> None:
    cfg = load_recipe(DEFAULT_CATALOGUE / "recipe.toml")
    if smoke:
        cfg = dataclasses.replace(cfg, objects=tuple(dataclasses.replace(t, count=1)
                                                     for t in cfg.objects
                                                     if t.template in ("can", "cuboid")))
    build = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            t0 = time.perf_counter()
            cat = build_catalogue(cfg, Path(tmp) / f"w{workers}", workers=workers)
            build[workers] = time.perf_counter() - t0
            print(f"build, {workers} worker(s): {len(cat)} objects in {build[workers]:.1f} s")
    cat = Catalogue.load()
    entries = list(cat)[:2] if smoke else list(cat)
    drops, rest = [], []
    for i, e in enumerate(entries):
        t0 = time.perf_counter()
        r = drop_test(cat, e.name, np.random.default_rng(i))
        drops.append(time.perf_counter() - t0)
        rest.append(r.rest_time)
    print(f"drop test: {len(drops)} objects, median {statistics.median(drops):.2f} s wall "
          f"per 2 s simulated, slowest {max(drops):.2f} s; rest time median "
          f"{statistics.median(rest):.2f} s, max {max(rest):.2f} s")
    print(json.dumps({
        "benchmark": "catalogue", "cores": os.cpu_count(), "objects": len(entries),
        "build_s_1_worker": round(build[1], 2), "build_s_2_workers": round(build[2], 2),
        "speedup_2_workers": round(build[1] / build[2], 2),
        "drop_wall_s_median": round(statistics.median(drops), 3),
        "drop_wall_s_max": round(max(drops), 3),
        "rest_time_s_median": round(statistics.median(rest), 3),
        "rest_time_s_max": round(max(rest), 3),
        "pieces_median": statistics.median(e.n_collision_pieces for e in entries),
    }))


if __name__ == "__main__":
    main("--smoke" in sys.argv[1:])
