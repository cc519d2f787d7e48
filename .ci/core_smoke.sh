#!/usr/bin/env bash
# The core without extras: a fresh venv in a temporary directory, `pip install -c constraints.txt .` (the
# project's dependencies only, no service / plots / test / lint extra), then .ci/core_smoke.py from outside the
# source tree: every graspgrid module imports, nothing of the service stack or matplotlib is installed or
# imported, and grid -> filter -> simulate runs on the built-in box.
#
#   bash .ci/core_smoke.sh            (PYTHON=/path/to/python3.11 to pick the interpreter; KEEP=1 keeps the venv)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || { echo "core_smoke: need $PYTHON (Python 3.11) on PATH, or PYTHON=/path/to/python3.11" >&2; exit 1; }

WORK="$(mktemp -d "${TMPDIR:-/tmp}/graspgrid-core-smoke.XXXXXX")"
cleanup() { if [ "${KEEP:-0}" = 1 ]; then echo "core_smoke: kept $WORK"; else rm -rf "$WORK"; fi; }
trap cleanup EXIT

start=$(date +%s)
"$PYTHON" -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install --quiet --upgrade pip
# A copy of the source: the build writes build/ and *.egg-info next to pyproject.toml, never into the checkout.
mkdir "$WORK/src"
tar -C "$ROOT" --exclude=__pycache__ --exclude='*.egg-info' -cf - \
  pyproject.toml constraints.txt README.md LICENSE graspgrid cli service workers scheduler | tar -C "$WORK/src" -xf -
"$WORK/venv/bin/python" -m pip install --quiet -c "$ROOT/constraints.txt" "$WORK/src"
installed=$(date +%s)
echo "core_smoke: core installed in $((installed - start)) s"

cd "$WORK"  # not the checkout: graspgrid must come from the venv's site-packages
"$WORK/venv/bin/python" "$ROOT/.ci/core_smoke.py"
echo "core_smoke: $(($(date +%s) - start)) s in all"
