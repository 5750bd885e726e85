#!/usr/bin/env bash
# The package as a user installs it, outside the source tree: the wheel built from this
# checkout goes into a fresh virtual environment, and from an empty folder the main commands
# run on the embedded default (objects list, generate tiny, a tiny baseline, score, a
# leaderboard of its own). CI runs it after the test suite (.ci/run). Needs scripts/setup.sh
# first (it builds the wheel with .venv's pip).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
t0=$SECONDS
pip=(-m pip -q --disable-pip-version-check)

"$root/.venv/bin/python" "${pip[@]}" wheel "$root" --no-deps -w "$work/dist"
wheel=("$work"/dist/grasp_bench-*.whl)
echo "wheel-smoke: built $(basename "${wheel[0]}") ($(du -k "${wheel[0]}" | cut -f1) KiB)"
"${PYTHON:-python3}" -m venv "$work/venv"
"$work/venv/bin/python" "${pip[@]}" install torch==2.13.0  # the CPU build, before anything asks for torch
"$work/venv/bin/python" "${pip[@]}" install -c "$root/constraints.txt" "${wheel[0]}"
echo "wheel-smoke: installed in a fresh environment ($((SECONDS - t0)) s)"

mkdir "$work/empty"
cd "$work/empty"
gb="$work/venv/bin/grasp-bench"
"$gb" objects list --json > objects.json
"$work/venv/bin/python" - <<'PY'
import json
rows = json.load(open("objects.json"))
assert len(rows) == 97, len(rows)
PY
"$gb" generate --preset tiny --workers 2 --out-dir datasets
data=(datasets/grasp_bench-tiny-*.h5)
"$gb" verify "${data[0]}" --samples 1
"$gb" baseline graspcaps --preset tiny --dataset "${data[0]}" --out-dir runs --seed 0 > baseline.json
params="$("$work/venv/bin/python" -c 'import json; print(json.load(open("baseline.json"))["parameters"])')"
"$gb" score runs/predictions-graspcaps-test-seed0.h5 --dataset "${data[0]}" --top-k 1 --out score.json
if "$gb" leaderboard 2> refused.txt; then
  echo "wheel-smoke: leaderboard ran without entries" >&2; exit 1
fi
grep -q "pass --entries DIR" refused.txt
"$gb" leaderboard --entries board/entries add score.json --seeds 0 \
    --parameters "$params" --command "grasp-bench baseline graspcaps --preset tiny --seed {seed}"
test -s board/index.html && test -s board/LEADERBOARD.md
case "$(pwd)" in "$root"*) echo "wheel-smoke: ran inside the checkout" >&2; exit 1;; esac
echo "wheel-smoke: passed from an empty folder in $((SECONDS - t0)) s"
