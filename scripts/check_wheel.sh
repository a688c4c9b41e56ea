#!/usr/bin/env bash
# Build the wheel, install it into fresh virtual environments outside the checkout (at the
# versions of requirements.lock) and run the installed commands there, so that nothing can
# lean on the source tree (config files, scripts, the current directory). Run by .ci/run.
#   1. the boat's install (no extras): usv-autopilot --help, usv-sim maneuver speed-trial;
#      a plot request says which extra is missing;
#   2. with the 'sim' extra: usv-sim maneuver speed-trial --plots DIR writes its figure.
set -euo pipefail
cd "$(dirname "$0")/.."
SRC=$PWD
PY=${PYTHON:-python3}
WORK=$(mktemp -d /tmp/usv-wheel.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
"$SRC/.venv/bin/python" -m pip wheel --quiet --no-deps "$SRC" -w "$WORK/dist"
WHEEL=$(ls "$WORK"/dist/explorer_usv-*.whl)
echo "check_wheel: built $(basename "$WHEEL")"
"$PY" -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install --quiet -c "$SRC/requirements.lock" "$WHEEL"
cd "$WORK"  # outside the checkout: only the installed package is importable
BIN="$WORK/venv/bin"
if "$BIN/python" -c 'import matplotlib' 2>/dev/null || "$BIN/python" -c 'import tqdm' 2>/dev/null
then
  echo "check_wheel: the boat's install pulled in matplotlib or tqdm" >&2; exit 1
fi
"$BIN/usv-autopilot" --help > /dev/null
"$BIN/usv-sim" maneuver speed-trial --json "$WORK/speed.json" > /dev/null
"$BIN/python" -c 'import json, sys; r = json.load(open(sys.argv[1])); assert r, r' "$WORK/speed.json"
set +e
"$BIN/usv-sim" maneuver speed-trial --plots "$WORK/plots" > /dev/null 2> "$WORK/err.txt"
rc=$?
set -e
if [ "$rc" -ne 3 ] || ! grep -q "explorer-usv\[sim\]" "$WORK/err.txt"; then
  echo "check_wheel: a plot without the sim extra gave exit $rc and:" >&2
  cat "$WORK/err.txt" >&2; exit 1
fi
echo "check_wheel: boat install OK (usv-autopilot --help, speed trial; plots ask for [sim])"
"$BIN/python" -m pip install --quiet -c "$SRC/requirements.lock" "${WHEEL}[sim]"
"$BIN/usv-sim" maneuver speed-trial --plots "$WORK/plots" > /dev/null
ls "$WORK"/plots/*.png > /dev/null
echo "check_wheel: sim install OK (speed trial with its plot)"
