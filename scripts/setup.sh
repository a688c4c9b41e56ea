#!/usr/bin/env bash
# Set up a fresh machine in one command: a virtual environment in .venv with the project
# (editable) with its runtime, simulator and dev dependencies and the limit studies' CasADi and
# Dask (the `study` extra), at the exact versions of requirements.lock (installed as
# constraints, so the install is reproducible). Safe to run again. To change a dependency: edit pyproject.toml, run `bash scripts/lock.sh`, commit both.
#
# The install itself is uv's (the dev extra's uv, at the lock's version, which pip installs
# first): the same packages at the same versions as pip installs from the lock (`pip freeze`
# of the two venvs identical), in about 30 s against pip's 2 minutes on a 2-core machine with
# cold caches (measured 2026-12-16). If uv cannot be installed, pip does it all, as before.
# SETUP_INSTALLER=pip forces pip.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "setup: Python >= 3.11 is required (found $("$PY" --version 2>&1))" >&2
  exit 1
fi
case "${SETUP_INSTALLER:-uv}" in
  uv|pip) ;;
  *) echo "setup: SETUP_INSTALLER=${SETUP_INSTALLER}: must be uv or pip" >&2; exit 1 ;;
esac
[ -x .venv/bin/python ] || "$PY" -m venv .venv
UV_PIN="$(grep -E '^uv==' requirements.lock || true)"
if [ "${SETUP_INSTALLER:-uv}" = uv ] && [ -n "$UV_PIN" ] \
    && .venv/bin/python -m pip install --quiet --disable-pip-version-check "$UV_PIN"; then
  UV=(.venv/bin/uv pip install --python .venv/bin/python --quiet --compile-bytecode)
  "${UV[@]}" pip==24.3.1
  "${UV[@]}" -c requirements.lock -e '.[dev,study]'
else
  [ "${SETUP_INSTALLER:-uv}" = pip ] || echo "setup: uv not installable, installing with pip" >&2
  .venv/bin/python -m pip install --quiet --upgrade pip==24.3.1
  .venv/bin/python -m pip install --quiet -c requirements.lock -e '.[dev,study]'
fi
# The RDO-MPC's numba kernels, compiled once into their cache beside the code (20 s on an idle
# 2-core machine, up to a minute under load), so that no autopilot start (the main job's, a test's) has to: a start
# that compiles is that much late for its clock (docs/deployment.md, "The first start
# compiles"). Loading them when they are already cached takes a few seconds.
.venv/bin/python -m autopilot.control.warm_kernels
echo "setup: ready (.venv)"
