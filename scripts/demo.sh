#!/usr/bin/env bash
# The main job: the SITL Explorer + the autopilot + a mission uploaded over MAVLink (sitl/demo.py).
# Run after scripts/setup.sh. Takes about as long as the mission (the boat runs in real time).
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/python -m sitl.demo "$@"
