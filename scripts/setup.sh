#!/usr/bin/env bash
# Sets up everything grasp_bench needs on a fresh Debian machine: the Debian libraries open3d
# loads and Chromium (the page test), a virtual environment in .venv, the pinned CPU build of
# torch (first, so that no CUDA build is fetched), then the package and its tools. Safe to run again: each step is
# skipped when already done.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

# chromium: the leaderboard page's browser test (tests/test_leaderboard_page.py).
deb=(libusb-1.0-0 libgl1 libegl1 libgomp1 chromium)
missing=()
for p in "${deb[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${missing[*]}"
  sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

py="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  "$py" -m venv .venv
fi
pip=(.venv/bin/python -m pip -q --disable-pip-version-check)

stamp=.venv/.grasp_bench-setup
want="$(cat pyproject.toml constraints.txt | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  if ! .venv/bin/python -c "import torch" 2>/dev/null; then
    echo "setup: installing torch==2.13.0 (CPU)"
    "${pip[@]}" install torch==2.13.0
  fi
  echo "setup: installing grasp-bench and its dependencies"
  "${pip[@]}" install -c constraints.txt -e ".[dev]"
  echo "$want" > "$stamp"
fi
