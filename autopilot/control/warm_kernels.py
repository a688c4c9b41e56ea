"""Compile (or load from numba's cache) the RDO-MPC's kernels once, by building the mission
controller the autopilot builds (with either prediction), and say which it was.
``scripts/setup.sh`` runs it, so that no autopilot start after it compiles; run it again after
editing
``autopilot/control/mpc_kernels.py`` or on a machine whose cache folder was wiped.

    .venv/bin/python -m autopilot.control.warm_kernels [--config FILE]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from autopilot.config import DEFAULT_CONFIG_PATH, ConfigError, load_config
    from autopilot.control.mpc_kernels import cache_report
    from autopilot.guidance.config import load_guidance_config
    from autopilot.main import home_origin, kernel_build_note
    from autopilot.mission_mpc import make_mission_controller

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG_PATH,
                    help="the vehicle config whose controller settings to build with")
    a = ap.parse_args(argv)
    try:
        cfg = load_config(a.config)
    except (ConfigError, OSError) as exc:
        print(f"warm_kernels: {exc}", file=sys.stderr)
        return 2
    before, t0 = cache_report(), time.monotonic()
    make_mission_controller("rdo-mpc", cfg, None, home_origin(cfg))
    # and the other prediction (config/guidance.yaml mission_mpc.prediction), whose kernel
    # differs, so that a configuration that switches it compiles nothing either
    g = load_guidance_config()
    other = "rti" if g.mission_mpc.prediction == "incremental" else "incremental"
    make_mission_controller("rdo-mpc", cfg, None, home_origin(cfg), guidance_cfg=g.model_copy(
        update={"mission_mpc": g.mission_mpc.model_copy(update={"prediction": other})}))
    print(f"warm_kernels: {kernel_build_note(time.monotonic() - t0, before, cache_report())}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
