"""Cost of one control tick, per mission controller: ``Autopilot.step`` (vehicle + mission
controller + allocation, the plant's ground truth as the estimate) in lockstep on the plant in
the default sea, GUIDED to a point 360 m away, 2000 ticks at the autopilot's 10 Hz. The
controllers run in one process, one after the other, on the same plant seed; the report gives
each one's median and p99 and the ratio of the medians (wall-clock figures are noisy on a
shared machine: compare the ratio, and run it where nothing else runs). What an integrator
needs from it: the tick's share of its period on the boat's computer.

    .venv/bin/python scripts/bench_tick.py [--controllers rdo-mpc,los-pid] [--ticks 2000]
        [--guidance-config FILE]

``--guidance-config FILE`` adds a row: the RDO-MPC built from that guidance file (e.g. with
``mission_mpc.prediction: rti``), timed in the same run as the others.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

from autopilot.autopilot import Autopilot
from autopilot.config import load_config
from autopilot.main import DEFAULT_RATE_HZ, home_origin
from autopilot.mission_mpc import MISSION_CONTROLLERS, make_mission_controller
from autopilot.vehicle.mission_glue import MissionGlue, make_mission_protocol
from autopilot.vehicle.modes import Mode
from autopilot.vehicle.vehicle import Vehicle
from sitl.inprocess import TruthPassthrough
from sitl.plant import Plant

PERIOD_S = 1.0 / DEFAULT_RATE_HZ  # usv-autopilot's default tick


TARGET_NED_M = (300.0, 200.0)


def tick_times_s(name: str, ticks: int, seed: int = 1,
                 guidance_cfg=None) -> tuple[list[float], float]:
    """Wall-clock seconds of each of ``ticks`` calls of ``Autopilot.step`` with mission
    controller ``name`` (the RDO-MPC on ``guidance_cfg`` when given), GUIDED to
    ``TARGET_NED_M`` from home in the default sea, and how many metres the boat made good
    toward that point (so a controller that sat idle shows)."""
    cfg = load_config()
    holder: list[Vehicle] = []
    origin = home_origin(cfg)
    with tempfile.TemporaryDirectory(prefix="bench-tick-") as d:
        glue = MissionGlue(make_mission_protocol(Path(d), cfg.vehicle), origin,
                           lambda: holder[0].speed_m_s)
        v = Vehicle(cfg, mission=glue)
        holder.append(v)
        ap = Autopilot(cfg, vehicle=v, estimator=TruthPassthrough(),
                       controller=make_mission_controller(name, cfg, glue.sequencer, origin,
                                                          guidance_cfg=guidance_cfg),
                       period_s=PERIOD_S)
        plant = Plant(cfg, env_enabled=True, seed=seed)
        out = ap.step(0.0, [plant.state])
        v.arm(force=True)
        v.set_mode(Mode.GUIDED)
        v._guided_goto(*v.origin.to_geodetic(*TARGET_NED_M))
        d0 = math.hypot(TARGET_NED_M[0] - plant.state.x_m, TARGET_NED_M[1] - plant.state.y_m)
        ts = []
        for _ in range(ticks):
            plant.step(out.command, PERIOD_S)
            t0 = time.perf_counter()
            out = ap.step(plant.t_s, [plant.state])
            ts.append(time.perf_counter() - t0)
        d1 = math.hypot(TARGET_NED_M[0] - plant.state.x_m, TARGET_NED_M[1] - plant.state.y_m)
    return ts, d0 - d1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default=",".join(MISSION_CONTROLLERS),
                    help=f"comma-separated, of {', '.join(MISSION_CONTROLLERS)} (default: all)")
    ap.add_argument("--ticks", type=int, default=2000, help="ticks per controller (>= 100)")
    ap.add_argument("--guidance-config", type=Path, default=None, metavar="FILE",
                    help="also time the RDO-MPC built from this guidance file")
    a = ap.parse_args(argv)
    names = [n.strip() for n in a.controllers.split(",") if n.strip()]
    bad = [n for n in names if n not in MISSION_CONTROLLERS]
    if not names or bad:
        print(f"bench_tick: --controllers {a.controllers!r}: give one or more of "
              f"{', '.join(MISSION_CONTROLLERS)}", file=sys.stderr)
        return 2
    if a.ticks < 100:
        print(f"bench_tick: --ticks must be >= 100 (a p99 needs them), got {a.ticks}",
              file=sys.stderr)
        return 2
    runs = [(n, n, None) for n in names]
    if a.guidance_config is not None:
        from autopilot.config import ConfigError
        from autopilot.mission_mpc import load_mission_configs

        try:
            _, gcfg = load_mission_configs(guidance_config=a.guidance_config)
        except ConfigError as exc:
            print(f"bench_tick: {exc}", file=sys.stderr)
            return 2
        label = (f"rdo-mpc ({a.guidance_config.name}, prediction "
                 f"{gcfg.mission_mpc.prediction})")
        runs.insert(0, (label, "rdo-mpc", gcfg))
    medians = {}
    for label, n, gcfg in runs:
        ts, made_good = tick_times_s(n, a.ticks, guidance_cfg=gcfg)
        ts.sort()
        medians[label] = statistics.median(ts)
        p99 = ts[min(len(ts) - 1, int(0.99 * len(ts)))]
        print(f"{label:>8}: Autopilot.step median {medians[label] * 1e3:.3f} ms, p99 "
              f"{p99 * 1e3:.3f} ms, max {ts[-1] * 1e3:.3f} ms over {len(ts)} ticks "
              f"(median {100 * medians[label] / PERIOD_S:.1f} % of the {PERIOD_S * 1e3:g} ms "
              f"period; the boat made good {made_good:.0f} m toward its point)")
    if len(runs) > 1:
        base = runs[-1][0]
        for label, _, _ in runs[:-1]:
            print(f"median ratio {label} / {base}: {medians[label] / medians[base]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
