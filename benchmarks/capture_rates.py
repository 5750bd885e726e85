"""Usage: capture_rates.py [SEEDS] [CONFIG]. Over the whole catalogue and novel set, SEEDS
captures each with capture preset CONFIG: how many give a 1024-point
cloud, how many are topped up (Poisson fill) or discarded, per class (target: >= 97% usable);
and how many kept points lie more than 10 mm from the true surface (target: < 1%).
``--smoke``: one seed (unless SEEDS is given) of the first object of each set, in seconds."""

from __future__ import annotations

import collections
import json
import os
import sys

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import numpy as np
import open3d as o3d

from grasp_bench.objects.catalogue import Catalogue
from grasp_bench.sensing.capture import capture, capture_seed, load_capture_config
from grasp_bench.sensing.scene import posed_mesh


def main(seeds: int = 3, config: str = "default", smoke: bool = False) -> None:
    cat = Catalogue.load()
    cfg = load_capture_config(config)
    rows: dict[str, list[tuple[str, bool, bool]]] = collections.defaultdict(list)
    far = kept = 0
    failures = []
    entries = list(cat)
    if smoke:  # the first object of each set
        entries = [next(e for e in entries if e.set == s) for s in ("catalogue", "novel")]
    for e in entries:
        group = e.class_name if e.set == "catalogue" else "novel"
        for s in range(seeds):
            c = capture(cat, e.name, cfg, capture_seed(2024, e.name, s))
            p = c.processed
            rows[group].append((e.name, p.points is not None, p.filled))
            if p.points is None:
                failures.append(f"{e.name}#{s}: {p.discarded}")
                continue
            v, f = posed_mesh(cat, e.name, c.placement.pose)
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                                o3d.core.Tensor(f.astype(np.uint32)))
            d = scene.compute_distance(o3d.core.Tensor(p.points)).numpy()
            far += int((d > 0.010).sum())
            kept += len(d)
    table = {}
    print(f"{'class':<20} {'captures':>8} {'usable':>7} {'filled':>7} {'discarded':>9}")
    for group, r in rows.items():
        n, ok, filled = len(r), sum(x[1] for x in r), sum(x[2] for x in r)
        table[group] = {"captures": n, "usable": ok, "filled": filled, "discarded": n - ok}
        print(f"{group:<20} {n:>8} {ok:>7} {filled:>7} {n - ok:>9}")
    total = sum(t["captures"] for t in table.values())
    usable = sum(t["usable"] for t in table.values())
    print(f"usable {usable}/{total} = {100 * usable / total:.1f}%; points > 10 mm from the "
          f"surface: {100 * far / max(kept, 1):.3f}%")
    for line in failures:
        print("  discarded", line)
    print(json.dumps({"benchmark": "capture_rates", "config": config,
                      "cores": os.cpu_count(), "seeds": seeds,
                      "captures": total, "usable": usable,
                      "usable_fraction": round(usable / total, 4),
                      "far_points_fraction": round(far / max(kept, 1), 5),
                      "per_class": table}))


if __name__ == "__main__":
    smoke = "--smoke" in sys.argv[1:]
    a = [x for x in sys.argv[1:] if x != "--smoke"]
    main(int(a[0]) if a else 1 if smoke else 3, a[1] if len(a) > 1 else "default", smoke)
