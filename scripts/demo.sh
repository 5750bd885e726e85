#!/usr/bin/env bash
# The main job on the embedded default, end to end, after setting everything up.
# Today: rebuild the object catalogue from its recipe, check it against the committed
# manifest, draw its contact sheet, capture an object, label it with annealed grasps, check
# the labels of the novel objects in physics, generate, inspect and verify the `small`
# dataset, train the per-point GraspCaps (cpu-small) on it, predict its test split, score the
# predictions (a table, JSON and plots) beside the heuristic reference, compare the two cloud
# by cloud, and add the result to the leaderboard. Outputs go to
# outputs/ (ignored by git), except the leaderboard entry, which is committed data.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
gb=.venv/bin/grasp-bench
mkdir -p outputs/runs
$gb objects build --out-dir outputs/catalogue --check object_meshes
$gb objects list --catalogue outputs/catalogue
$gb objects sheet --catalogue outputs/catalogue --out outputs/catalogue_sheet.png
$gb capture mug_01 --seed 0 --out-dir outputs/capture_mug_01
$gb labels show mug_01 --seed 0 --out outputs/labels_mug_01.png
$gb labels report --set novel --top 4 --spread 4 --workers 2 --out-dir outputs/labels_novel
$gb generate --preset small --workers 2 --out-dir outputs/datasets
$gb info outputs/datasets/grasp_bench-small-v0.6.0.h5
$gb verify outputs/datasets/grasp_bench-small-v0.6.0.h5 --samples 3
ds=outputs/datasets/grasp_bench-small-v0.6.0.h5
# One training seed here; leaderboard entries average every seed given to `leaderboard add`.
$gb baseline graspcaps-pointwise --preset cpu-small --dataset "$ds" --out-dir outputs/runs --seed 0 \
    | tee outputs/runs/baseline-graspcaps-pointwise-seed0.json
params=$(.venv/bin/python -c 'import json,sys; print(json.load(open(sys.argv[1]))["parameters"])' \
    outputs/runs/baseline-graspcaps-pointwise-seed0.json)
$gb score outputs/runs/predictions-graspcaps-pointwise-test-seed0.h5 --dataset "$ds" --workers 2 \
    --out outputs/runs/score-graspcaps-pointwise-test-seed0.json --png outputs/runs/score-graspcaps-pointwise-test-seed0
# A score means something beside its references: the top-down heuristic, and a paired test.
$gb reference heuristic --dataset "$ds" --out outputs/runs/predictions-heuristic-test.h5
$gb score outputs/runs/predictions-heuristic-test.h5 --dataset "$ds" --workers 2 \
    --out outputs/runs/score-heuristic-test.json
$gb compare outputs/runs/score-graspcaps-pointwise-test-seed0.json outputs/runs/score-heuristic-test.json
$gb leaderboard add outputs/runs/score-graspcaps-pointwise-test-seed0.json --seeds 0 \
    --parameters "$params" --preset cpu-small \
    --command "grasp-bench baseline graspcaps-pointwise --preset cpu-small --dataset $ds --seed {seed}"
echo "demo: contact sheet in outputs/catalogue_sheet.png, a capture in outputs/capture_mug_01/,"
echo "      grasps in outputs/labels_mug_01.png, a label-quality report in outputs/labels_novel/,"
echo "      the small dataset in $ds,"
echo "      the per-point GraspCaps trained on it, its test predictions, score and plots in outputs/runs/,"
echo "      the heuristic reference's score and the paired comparison beside it,"
echo "      and its leaderboard entry in leaderboard/ (LEADERBOARD.md, index.html)"
