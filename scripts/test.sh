#!/usr/bin/env bash
# Sets everything up, then runs the test suite on two pytest-xdist workers. Extra arguments
# go to pytest (e.g. `bash scripts/test.sh -m heavy` for the end-to-end checks CI adds,
# `-m slow` for the slow, whole-catalogue tests, `-n 0` for one process).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
.venv/bin/ruff check grasp_bench tests benchmarks baselines docs/examples docs/site_hooks
.venv/bin/mypy
# The documentation site, warnings as errors (a broken link or a stale API page fails).
NO_MKDOCS_2_WARNING=1 .venv/bin/mkdocs build --strict --quiet
.venv/bin/python -m pytest -n 2 --dist worksteal "$@"
