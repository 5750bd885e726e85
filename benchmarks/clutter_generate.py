"""Usage: clutter_generate.py [PRESET] [OUT_DIR] [WORKERS]. Generate a clutter dataset
(default: the `clutter` benchmark preset into datasets/ on 2 workers) and print its stages'
times (target for `clutter`: within 45 minutes on 2 cores). A finished file is regenerated
from nothing: its .work folder is removed first. ``--smoke``: the `clutter-tiny` preset into a
temporary folder on 1 worker (unless given), in seconds. Last line: one JSON object."""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
from grasp_bench.data.runner import Runner
from grasp_bench.data.scene_recipe import load_scene_generate_config
from grasp_bench.data.scenes import generate_scenes, scenes_output_path
from grasp_bench.objects.catalogue import Catalogue


def main(preset: str = "clutter", out_dir: str = "datasets", workers: int = 2) -> None:
    cfg = load_scene_generate_config(preset)
    out = scenes_output_path(out_dir, cfg)
    work = out.with_name(out.name.replace(".h5", ".work"))
    shutil.rmtree(work, ignore_errors=True)
    out.unlink(missing_ok=True)
    t0 = time.perf_counter()
    path, summary = generate_scenes(Catalogue.load(), cfg, out_dir, runner=Runner(workers))
    wall = time.perf_counter() - t0
    scenes = sum(summary["scenes"].values())
    print(f"wrote {path}")
    print(json.dumps({"cores": os.cpu_count(), "workers": workers, "preset": preset,
                      "wall_s": round(wall, 1), "wall_min": round(wall / 60, 2),
                      "scenes": summary["scenes"], "discarded": len(summary["discarded"]),
                      "seconds_per_scene_per_worker": round(wall * workers / max(scenes, 1), 2),
                      "stage_s": summary["stage_s"], "objects_placed": summary["objects_placed"],
                      "objects_removed": summary["objects_removed"],
                      "grasps": summary["grasps"], "kept_grasps": summary["kept_grasps"],
                      "objects_verified": summary["objects_verified"],
                      "objects_best_held": summary["objects_best_held"],
                      "content_hash": _hash(path)}))


def _hash(path: Path) -> str:
    import h5py

    with h5py.File(path, "r") as f:
        return str(f.attrs["content_hash"])


if __name__ == "__main__":
    smoke = "--smoke" in sys.argv[1:]
    a = [x for x in sys.argv[1:] if x != "--smoke"]
    with tempfile.TemporaryDirectory() as tmp:
        main(a[0] if a else "clutter-tiny" if smoke else "clutter",
             a[1] if len(a) > 1 else tmp if smoke else "datasets",
             int(a[2]) if len(a) > 2 else 1 if smoke else 2)
