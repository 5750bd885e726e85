#!/usr/bin/env bash
# The main job on the embedded default, end to end, after setting everything up.
# Today: rebuild the object catalogue from its recipe, check it against the committed
# manifest, draw its contact sheet, capture an object, label it with annealed grasps, check
# the labels of the novel objects in physics, generate, inspect and verify the `small`
# dataset, train GraspCaps (cpu-small) on it, predict its test split and score the
# predictions. Outputs go to outputs/ (ignored by git).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
gb=.venv/bin/grasp-bench
mkdir -p outputs
$gb objects build --out outputs/catalogue --check object_meshes
$gb objects list --catalogue outputs/catalogue
$gb objects sheet --catalogue outputs/catalogue --out outputs/catalogue_sheet.png
$gb capture mug_01 --seed 0 --out outputs/capture_mug_01
$gb labels show mug_01 --seed 0 --out outputs/labels_mug_01.png
$gb labels report --objects novel --top 4 --spread 4 --workers 2 --out outputs/labels_novel
$gb generate --preset small --workers 2 --out outputs/datasets
$gb info outputs/datasets/grasp_bench-small-v0.1.0.h5
$gb verify outputs/datasets/grasp_bench-small-v0.1.0.h5 --samples 3
$gb baseline graspcaps --preset cpu-small --dataset outputs/datasets/grasp_bench-small-v0.1.0.h5 \
    --out outputs/runs
$gb score outputs/runs/predictions-graspcaps-test.h5 \
    --dataset outputs/datasets/grasp_bench-small-v0.1.0.h5 --json outputs/runs/score-graspcaps-test.json
echo "demo: contact sheet in outputs/catalogue_sheet.png, a capture in outputs/capture_mug_01/,"
echo "      grasps in outputs/labels_mug_01.png, a label-quality report in outputs/labels_novel/,"
echo "      the small dataset in outputs/datasets/grasp_bench-small-v0.1.0.h5,"
echo "      GraspCaps trained on it, its test predictions and their score in outputs/runs/"
