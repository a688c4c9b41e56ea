"""Failsafe reaction times and estimator health on the in-process system: the plant node and
the boat's CAN drivers on a python-can virtual bus, the EKF, the autopilot's own loop and a
MAVLink station (the harness of tests/test_failsafe_sitl.py), default sea, seeds 1-3.

    .venv/bin/python -m scripts.failsafe_study

Per seed: GCS heartbeat loss in AUTO → HOLD; the drives stop sending status → HOLD and zero
thrust; a GNSS outage at 25 s → HOLD; a 40 m inclusion circle crossed → RTL; and over 150 s
of a normal AUTO run the share of ticks the filter calls itself unhealthy and its longest run.
Simulation time, deterministic per seed (no wall-clock figures).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

# run as a file (python scripts/NAME.py): the checkout's root on the path, for its own packages
if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.config import load_config
from autopilot.vehicle.modes import Mode
from mission.items import make_item
from tests.test_failsafe_sitl import MAV, System, _mission, _set, _start_auto


def _run(seed: int, **kw) -> System:
    return System(Path(tempfile.mkdtemp(prefix="failsafe-study-")), seed=seed, **kw)


def main() -> None:
    cfg = load_config()
    h = cfg.vehicle.home
    for seed in (1, 2, 3):
        row = [f"seed {seed}"]
        s = _run(seed, mission=_mission(cfg))
        try:
            _start_auto(s)
            for _ in range(20):
                s.step()
            s.gcs_alive = False
            b = s._last_beat
            t = s.until(lambda: s.vehicle.mode is Mode.HOLD, 10, "gcs")  # noqa: B023
            row.append(f"GCS: HOLD {t - b:.2f} s after the last heartbeat")
        finally:
            s.close()
        s = _run(seed, mission=_mission(cfg))
        try:
            _start_auto(s)
            t0 = s.t_s
            s.io.node.drives._send = lambda m: None
            t = s.until(lambda: s.vehicle.mode is Mode.HOLD, 5, "drives")  # noqa: B023
            t2 = s.until(lambda: s.thrust_N() < 1.0, 10, "zero")  # noqa: B023
            row.append(f"drives: HOLD {t - t0:.2f} s after the last status, "
                       f"thrust < 1 N after {t2 - t0:.2f} s")
        finally:
            s.close()
        start = 25.0
        s = _run(seed, mission=_mission(cfg, n=6), mutate=_set(
            ("sensors", "faults", "gnss_outages"), [{"start_s": start, "duration_s": 60.0}]))
        try:
            _start_auto(s)
            t = s.until(lambda: s.vehicle.mode is Mode.HOLD, 40, "gnss")  # noqa: B023
            ev = [e for e in s.vehicle.failsafes.events if e.name == "estimator"][-1]
            row.append(f"GNSS: HOLD {t - start:.2f} s into the outage ({ev.reason})")
        finally:
            s.close()
        fence = [make_item(0, MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, lat_deg=h.latitude_deg,
                           lon_deg=h.longitude_deg, params=(40.0,), frame=0,
                           mission_type=MAV.MAV_MISSION_TYPE_FENCE)]
        s = _run(seed, mission=_mission(cfg, n=2, spacing_m=80.0), fence=fence,
                 mutate=_set(("vehicle", "failsafe", "fence_action"), 1))
        try:
            _start_auto(s)
            s.until(lambda: s.vehicle.mode is Mode.RTL, 60, "fence")  # noqa: B023
            x, y = s.vehicle.nav.x_m, s.vehicle.nav.y_m
            tx, ty = s.io.plant.state.x_m, s.io.plant.state.y_m
            row.append(f"fence: RTL at {(x * x + y * y) ** 0.5:.2f} m on the estimate "
                       f"({(tx * tx + ty * ty) ** 0.5:.2f} m true) from the centre")
        finally:
            s.close()
        s = _run(seed, mission=_mission(cfg, n=8, spacing_m=60.0))
        try:
            _start_auto(s)
            t0, n, bad, run, longest, last = s.t_s, 0, 0, 0, 0, None
            while s.t_s < t0 + 150.0 and s.vehicle.mode is Mode.AUTO:
                s.step()
                hr = s.vehicle.health
                if hr is None or hr.estimator is None or hr.t_s == last:
                    continue
                last, n = hr.t_s, n + 1
                run = run + 1 if not hr.estimator.healthy else 0
                bad += run > 0
                longest = max(longest, run)
            row.append(f"normal AUTO {s.t_s - t0:.0f} s: unhealthy on {100 * bad / n:.1f} % of "
                       f"{n} ticks, longest run {longest * s.runner.period_s:.1f} s, "
                       f"failsafes {len(s.vehicle.failsafes.events)}")
        finally:
            s.close()
        print("; ".join(row), flush=True)


if __name__ == "__main__":
    main()
