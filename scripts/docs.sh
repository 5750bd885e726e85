#!/usr/bin/env bash
# The documentation site: `bash scripts/docs.sh` serves it at http://127.0.0.1:8000 with live
# reload; `bash scripts/docs.sh build` builds it into outputs/site with warnings as errors.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
case "${1:-serve}" in
  build) NO_MKDOCS_2_WARNING=1 .venv/bin/mkdocs build --strict --quiet ;;
  serve) .venv/bin/mkdocs serve --dev-addr 127.0.0.1:8000 ;;
  *) echo "usage: bash scripts/docs.sh [serve|build]" >&2; exit 2 ;;
esac
