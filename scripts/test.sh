#!/usr/bin/env bash
# Sets everything up, then runs the test suite. Extra arguments go to pytest
# (e.g. `bash scripts/test.sh -m slow` for the slow, whole-catalogue tests).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
.venv/bin/ruff check grasp_bench tests benchmarks
.venv/bin/mypy
.venv/bin/python -m pytest "$@"
