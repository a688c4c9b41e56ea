"""A MAVSDK app flying a mission on the Explorer autopilot, as a MAVSDK user would write it.

::

    .venv/bin/python scripts/mavsdk_mission.py [--connect URL] [--side-m M] [--speed U]

With the SITL up (``python -m sitl.inprocess`` or ``usv-demo --serve``: both send to udp
127.0.0.1:14550, where the default ``--connect udpin://127.0.0.1:14550`` listens), it waits for
the autopilot, puts a square of four waypoints of ``--side-m`` north-east of the boat, uploads
it with MAVSDK's Mission plugin, arms, starts it, prints the progress to the end and exits 0
(1: MAVSDK refused something, 2: bad arguments). MAVSDK-Python 4 (``pip install mavsdk``, in the
dev extra) carries MAVSDK's C++ core; nothing else is needed. The first waypoint is sailed too:
the vehicle takes MAVSDK's seq 0 for a waypoint, not a home (docs/mission.md, "One exception").
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from autopilot.vehicle.geo import GeoOrigin


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="scripts/mavsdk_mission.py",
                                description=__doc__.split("\n")[0])
    p.add_argument("--connect", default="udpin://127.0.0.1:14550",
                   help="MAVSDK connection URL (default: listen where the SITL sends)")
    p.add_argument("--side-m", type=float, default=40.0, help="side of the square, m (10-500)")
    p.add_argument("--speed", type=float, default=2.5, help="speed over each leg, m/s (0.5-5)")
    p.add_argument("--timeout-s", type=float, default=600.0,
                   help="wall-clock seconds to wait for the mission's end")
    return p


def check_args(a: argparse.Namespace) -> str | None:
    """Why the arguments are unusable, or None."""
    if not (math.isfinite(a.side_m) and 10.0 <= a.side_m <= 500.0):
        return f"--side-m must be in [10, 500] m, got {a.side_m}"
    if not (math.isfinite(a.speed) and 0.5 <= a.speed <= 5.0):
        return f"--speed must be in [0.5, 5] m/s (the guidance plans at most 5), got {a.speed}"
    if not (math.isfinite(a.timeout_s) and a.timeout_s > 0):
        return f"--timeout-s must be > 0, got {a.timeout_s}"
    if "://" not in a.connect:
        return f"--connect must be a MAVSDK URL such as udpin://127.0.0.1:14550, got {a.connect!r}"
    return None


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    why = check_args(a)
    if why is not None:
        print(f"mavsdk_mission: {why}", file=sys.stderr)
        return 2
    try:
        from mavsdk import ComponentType, Configuration, Mavsdk, MavsdkError
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
        from mavsdk.plugins.telemetry import Telemetry
    except ImportError:
        print("mavsdk_mission: MAVSDK-Python is not installed: pip install 'mavsdk>=4.1,<5'",
              file=sys.stderr)
        return 2

    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        result = m.add_any_connection(a.connect)
        if int(result) != 0:  # ConnectionResult.SUCCESS
            print(f"mavsdk_mission: --connect {a.connect!r} refused by MAVSDK ({result!r}); "
                  "give e.g. udpin://127.0.0.1:14550 or udpout://127.0.0.1:14551",
                  file=sys.stderr)
            return 2
        print(f"mavsdk_mission: waiting for the autopilot on {a.connect}", flush=True)
        system = m.first_autopilot(60.0)
        if system is None:
            print("mavsdk_mission: no autopilot within 60 s", file=sys.stderr)
            return 1
        telemetry, mission, action = Telemetry(system), Mission(system), Action(system)
        lat0 = lon0 = math.nan
        for _ in range(120):  # the navigation filter converges before the position is sent
            pos = telemetry.position()
            lat0, lon0 = pos.latitude_deg, pos.longitude_deg
            if math.isfinite(lat0) and math.isfinite(lon0) and (lat0, lon0) != (0.0, 0.0):
                break
            time.sleep(0.5)
        else:
            print("mavsdk_mission: the boat reported no position within 60 s", file=sys.stderr)
            return 1
        here, side = GeoOrigin(lat0, lon0), a.side_m
        corners = [here.to_geodetic(n, e) for n, e in ((side, 0.0), (side, side), (0.0, side),
                                                         (0.0, 0.0))]
        items = [MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=0.0,
                             speed_m_s=a.speed, is_fly_through=True, acceptance_radius_m=5.0)
                 for lat, lon in corners]
        mission.upload_mission(MissionPlan(items))
        print(f"mavsdk_mission: uploaded {len(items)} waypoints, a {a.side_m:g} m square")
        for attempt in range(30):  # the vehicle refuses to arm until its filter has converged
            try:
                action.arm()
                break
            except MavsdkError as exc:
                if attempt == 29:
                    raise
                print(f"mavsdk_mission: arm refused ({exc}); retrying", flush=True)
                time.sleep(1.0)
        mission.start_mission()
        end, last = time.monotonic() + a.timeout_s, None
        while time.monotonic() < end:
            p = mission.mission_progress()
            if (p.current, p.total) != last:
                print(f"mavsdk_mission: progress {p.current}/{p.total}", flush=True)
                last = (p.current, p.total)
            if mission.is_mission_finished():
                print("mavsdk_mission: mission finished")
                return 0
            time.sleep(0.5)
        print(f"mavsdk_mission: not finished within {a.timeout_s:g} s", file=sys.stderr)
        return 1
    except MavsdkError as exc:
        print(f"mavsdk_mission: {exc}", file=sys.stderr)
        return 1
    finally:
        m.destroy()


if __name__ == "__main__":
    sys.exit(main())
