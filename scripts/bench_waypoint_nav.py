"""Measure the stop-gap waypoint navigation (LOS/ILOS + PID) on the plant: a 200 m square.

    .venv/bin/python scripts/bench_waypoint_nav.py [--speed 2.0] [--seeds 1 2 3] [--calm]

Prints, per seed, the time each corner is reached (within 5 m) and the cross-track error away
from the corners (> 50 m from the next and > 80 m from the previous corner): max and mean.
Lockstep (no clock), 0.1 s steps; figures quoted in docs/mavlink.md.
"""

from __future__ import annotations

import argparse
import math

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.config import load_config
from autopilot.messages import ActuatorCommand
from autopilot.waypoint_nav import NavKind, NavRequest, WaypointNav
from sitl.plant import Plant

SQUARE = [(0.0, 0.0), (200.0, 0.0), (200.0, 200.0), (0.0, 200.0), (0.0, 0.0)]


def run(cfg, *, seed: int, env: bool, speed: float, t_max_s: float = 600.0):
    plant = Plant(cfg, env_enabled=env, seed=seed)
    alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
    cmd = ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0)
    nav = WaypointNav(cfg)
    i, xte, reached = 1, [], []
    while plant.t_s < t_max_s and i < len(SQUARE):
        s = plant.state
        req = NavRequest(s.t_s, NavKind.GOTO, *SQUARE[i], *SQUARE[i - 1], speed_m_s=speed)
        w, st = nav.update(s.t_s, s, req, 0.1)
        cmd = alloc.allocate(s.t_s, w.tau_u_N, w.tau_r_Nm, cmd, 0.1).command
        plant.step(cmd, 0.1)
        px, py = SQUARE[i - 1]
        if st.distance_m > 50 and math.hypot(s.x_m - px, s.y_m - py) > 80:
            xte.append(abs(st.cross_track_m))
        if st.distance_m < 5.0:
            reached.append(round(s.t_s, 1))
            i += 1
    return reached, max(xte), sum(xte) / len(xte)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=None, help="m/s (default: WP_SPEED)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--calm", action="store_true", help="no current, wind or waves")
    a = ap.parse_args()
    cfg = load_config()
    speed = a.speed or cfg.vehicle.navigation.cruise_speed_m_s
    for seed in a.seeds:
        reached, mx, mean = run(cfg, seed=seed, env=not a.calm, speed=speed)
        print(f"seed {seed}: corners at {reached} s; |xte| max {mx:.1f} m, mean {mean:.1f} m")


if __name__ == "__main__":
    main()
