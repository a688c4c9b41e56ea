#!/usr/bin/env bash
# Set up a fresh machine: a virtual environment in .venv with the project and its pinned
# dependencies (runtime + dev + the limit studies' CasADi and Dask). Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "setup: Python >= 3.11 is required (found $("$PY" --version 2>&1))" >&2
  exit 1
fi
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip==24.3.1
.venv/bin/python -m pip install --quiet -e '.[dev,study]'
echo "setup: ready (.venv)"
