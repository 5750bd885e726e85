"""Usage: baseline_train.py [MODEL] [PRESET] [DATASET] [--seed N] [--out-dir DIR]. Wall time of
training baseline MODEL (default graspcaps-pointwise) at PRESET (default cpu) on DATASET (default:
the thesis dataset built by `grasp-bench generate --preset thesis` in datasets/) and predicting its
test split, as `grasp-bench baseline` does; the target for the cpu preset on the thesis dataset is
45 minutes on 2 cores. The checkpoint, its learning curves and the predictions stay in DIR
(default: a temporary folder) to be scored. ``--smoke``: PRESET (default tiny) cut to one epoch
a stage and no test-time votes, on the DATASET given (e.g. the tiny preset's), in seconds."""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import grasp_bench  # noqa: F401  (first: it pins numpy's CPU-dependent code)

# isort: split
import torch

from baselines.graspcaps.config import PRESETS
from baselines.graspcaps.train import run
from grasp_bench.api import load_toml
from grasp_bench.data.h5io import read
from grasp_bench.data.recipe import load_generate_config, output_path


def smoke_preset(preset: str, folder: str) -> str:
    """A copy of ``preset`` (a name or a TOML file) in ``folder`` with one epoch a stage and no
    test-time votes: the same run, in seconds."""
    import tomli_w

    source = Path(preset) if preset.endswith(".toml") else PRESETS / f"{preset}.toml"
    path = Path(folder) / f"{source.stem}.toml"
    path.write_text(tomli_w.dumps({**load_toml(source), "stage1_epochs": 1, "stage2_epochs": 1,
                                   "votes": 0}))
    return str(path)


def main(model: str, preset: str, dataset: str, seed: int, out: str | None,
         smoke: bool = False) -> None:
    _, attrs = read(dataset)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        r = run(model, smoke_preset(preset, tmp) if smoke else preset, dataset, out or tmp,
                seed=seed)
        wall = time.perf_counter() - t0
    print(f"{model} {preset} seed {seed} on {attrs['dataset_name']} "
          f"v{attrs['dataset_version']}: {wall:.0f} s (training {r['train_s']:.0f} s, "
          f"prediction of {r['clouds']} clouds {r['predict_s']:.0f} s); classification "
          f"{r['classification_accuracy']}, fitness accuracy {r['fitness_accuracy']}")
    print(json.dumps({"benchmark": "baseline_train", "model": model, "preset": preset,
                      "seed": seed, "dataset": f"{attrs['dataset_name']}@"
                      f"{attrs['dataset_version']}", "cores": os.cpu_count(),
                      "torch_threads": torch.get_num_threads(), "wall_s": round(wall, 1),
                      "train_s": r["train_s"], "predict_s": r["predict_s"],
                      "clouds": r["clouds"], "parameters": r["parameters"],
                      "classification_accuracy": r["classification_accuracy"],
                      "fitness_accuracy": r["fitness_accuracy"],
                      "target_wall_s": 2700 if preset == "cpu" else None}))


if __name__ == "__main__":
    args = sys.argv[1:]
    smoke = "--smoke" in args
    args = [a for a in args if a != "--smoke"]
    if smoke and len(args) < 3:
        raise SystemExit("baseline_train.py --smoke needs MODEL PRESET DATASET: a small dataset "
                         "(`grasp-bench generate --preset tiny`) and preset (tiny)")
    opts = {"--seed": "0", "--out-dir": None}
    for flag in list(opts):
        if flag in args:
            k = args.index(flag)
            opts[flag] = args[k + 1]
            del args[k:k + 2]
    defaults = ["graspcaps-pointwise", "cpu",
                str(output_path("datasets", load_generate_config("thesis")))]
    model, preset, dataset = (args + defaults[len(args):])[:3]
    main(model, preset, dataset, int(opts["--seed"] or 0), opts["--out-dir"], smoke)
