"""An unmodified MAVSDK (MAVSDK-Python 4: MAVSDK's C++ core in the wheel, through ctypes) flies
a mission on the vehicle as a MAVSDK app would: its Mission plugin uploads the waypoints, Action
arms, the Mission plugin starts it and follows its progress to the end. The vehicle runs in a
thread of this process on the in-process plant (``--direct``, 4× real time); what MAVSDK sees
of it (MISSION_ITEM_REACHED, STATUSTEXT) is read from MAVSDK's side, through its MavlinkDirect
plugin.

MAVSDK's Mission plugin puts its first waypoint at seq 0 (GLOBAL_RELATIVE_ALT), where
ArduPilot's convention has home: the vehicle must sail it (``mission.items.plan_home_seq0``).
"""

from __future__ import annotations

import contextlib
import json
import threading
import time

import pytest

from autopilot.vehicle.geo import GeoOrigin
from autopilot.vehicle.modes import Mode
from tests.test_vehicle_udp import LAT0, LON0, VehicleThread, wait_for

mavsdk = pytest.importorskip("mavsdk", reason="MAVSDK-Python is not installed (the dev extra)")
from mavsdk import Autopilot, ComponentType, Configuration, Mavsdk, MavsdkError  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mavlink_direct import MavlinkDirect  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

pytestmark = pytest.mark.slow

# 4x: the in-process tick keeps up beside the rest of the suite (at 10x a loaded machine's
# tick fell behind and AUTO was refused for a stale position)
SPEEDUP = 4.0
MISSION_WALL_S = 150.0  # ≈ 25 s of wall time at 4× on an idle machine
# local (north, east) m of the waypoints; 25-30 m legs, corners of 90° and less
POINTS_NE = [(25.0, 0.0), (25.0, 25.0), (0.0, 30.0), (-5.0, 5.0)]
HOME = GeoOrigin(LAT0, LON0)


def _latlon(north_m: float, east_m: float) -> tuple[float, float]:
    return HOME.to_geodetic(north_m, east_m)


class Collector:
    """MAVLink messages of some names, as MAVSDK received them (its own io thread calls us)."""

    def __init__(self, direct: MavlinkDirect, *names: str) -> None:
        self.lock = threading.Lock()
        self.got: dict[str, list[dict]] = {n: [] for n in names}
        self._handles = [direct.subscribe_message(n, self._on) for n in names]

    def _on(self, msg, _user_data) -> None:
        with self.lock:
            self.got[msg.message_name].append(json.loads(msg.fields_json))

    def __call__(self, name: str) -> list[dict]:
        with self.lock:
            return list(self.got[name])


@contextlib.contextmanager
def connected(tmp_path):
    """The vehicle in a thread and a MAVSDK ground station that has found it: (vehicle,
    MAVSDK's System)."""
    v = VehicleThread(tmp_path, "--speedup", f"{SPEEDUP:g}")
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert int(m.add_any_connection(f"udpout://127.0.0.1:{v.port}")) == 0  # SUCCESS
        system = m.first_autopilot(15.0)
        assert system is not None, "MAVSDK found no autopilot"
        assert system.autopilot_type() == Autopilot.ARDUPILOT  # HEARTBEAT ARDUPILOTMEGA
        yield v, system
    finally:
        m.destroy()
        v.close()


def test_mavsdk_uploads_and_flies_a_mission_its_first_waypoint_included(tmp_path):
    with connected(tmp_path) as (v, system):
        seen = Collector(MavlinkDirect(system), "MISSION_ITEM_REACHED", "STATUSTEXT")
        mission, action, telemetry = Mission(system), Action(system), Telemetry(system)

        items = [MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=0.0,
                             speed_m_s=2.5, is_fly_through=True, acceptance_radius_m=5.0)
                 for lat, lon in (_latlon(n, e) for n, e in POINTS_NE)]
        mission.upload_mission(MissionPlan(items))
        got = mission.download_mission().mission_items
        assert [(round(i.latitude_deg, 7), round(i.longitude_deg, 7), i.speed_m_s) for i in got] \
            == [(round(i.latitude_deg, 7), round(i.longitude_deg, 7), 2.5) for i in items]
        stored = v.stored()
        # MAVSDK's seq 0 is its first waypoint, in GLOBAL_RELATIVE_ALT (MAVSDK 4 sends the
        # non-_INT frame in MISSION_ITEM_INT, as MAVLink now asks), not a home
        assert (stored[0].frame, stored[0].command) == (3, 16), stored[0]
        assert wait_for(lambda: "sailed as item 0" in "".join(
            s["text"] for s in seen("STATUSTEXT")), 10), seen("STATUSTEXT")

        assert wait_for(lambda: _try(action.arm), 15), "MAVSDK could not arm the vehicle"
        assert v.wait_armed()
        progress = []
        mission.subscribe_mission_progress(lambda p, _u: progress.append((p.current, p.total)))
        assert wait_for(lambda: _try(mission.start_mission), 15), (
            "start refused: " + " | ".join(t["text"] for t in seen("STATUSTEXT")[-6:]))
        assert wait_for(lambda: telemetry.flight_mode() == FlightMode.MISSION, 10)

        # pause after the first waypoint (MAVSDK: HOLD), then go on (MAVSDK: AUTO again)
        assert wait_for(lambda: any(r["seq"] == 0 for r in seen("MISSION_ITEM_REACHED")),
                        MISSION_WALL_S), seen("MISSION_ITEM_REACHED")
        mission.pause_mission()
        assert wait_for(lambda: v.vehicle.mode is Mode.HOLD, 5)
        assert wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD, 5)
        paused_at = v.runner.mission.sequencer.current_seq
        time.sleep(1.0)  # 4 s of the boat's time in HOLD
        assert v.runner.mission.sequencer.current_seq == paused_at
        mission.start_mission()
        assert wait_for(lambda: v.vehicle.mode is Mode.AUTO, 5)
        assert v.runner.mission.sequencer.current_seq == paused_at, v.logs[-12:]  # resumed

        assert wait_for(mission.is_mission_finished, MISSION_WALL_S), (
            f"progress {progress[-5:]}, reached {seen('MISSION_ITEM_REACHED')}; "
            + "\n".join(v.logs[-20:]))

        # every waypoint, the first (seq 0) included, in order; the DO_CHANGE_SPEED after each
        # one (seq 1, 3, 5, 7) is not a navigation item
        reached = [r["seq"] for r in seen("MISSION_ITEM_REACHED")]
        assert sorted(set(reached)) == [0, 2, 4, 6] and reached == sorted(reached), reached
        assert progress and progress[-1] == (len(items), len(items)), progress
        currents = [c for c, _t in progress]
        assert currents == sorted(currents), progress
        assert wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD, 10)  # complete → HOLD



def test_mavsdk_actions_goto_hold_and_return(tmp_path):
    """MAVSDK's Action plugin on this vehicle: goto_location (MAVSDK switches ArduPilot to
    GUIDED, then DO_REPOSITION as COMMAND_INT) sets the GUIDED target; hold → HOLD; return to
    launch → RTL."""
    with connected(tmp_path) as (v, system):
        action, telemetry = Action(system), Telemetry(system)
        assert wait_for(lambda: _try(action.arm), 15), "MAVSDK could not arm the vehicle"
        lat, lon = _latlon(40.0, 30.0)
        assert wait_for(lambda: _try(lambda: action.goto_location(lat, lon, 0.0, 0.0)), 15)
        assert wait_for(lambda: v.vehicle.mode is Mode.GUIDED, 5)
        x, y = v.vehicle.hold_point
        assert (x, y) == pytest.approx((40.0, 30.0), abs=0.05)  # the target, in local NED m
        assert wait_for(lambda: v.vehicle.nav is not None and v.vehicle.nav.u_m_s > 0.3, 30)
        action.hold()
        assert wait_for(lambda: v.vehicle.mode is Mode.HOLD, 5)
        assert wait_for(lambda: telemetry.flight_mode() == FlightMode.HOLD, 5)
        action.return_to_launch()
        assert wait_for(lambda: v.vehicle.mode is Mode.RTL, 5)
        assert wait_for(lambda: telemetry.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 5)

def _try(call) -> bool:
    try:
        call()
    except MavsdkError:  # ActionError / MissionError: refused (not ready yet); a station retries
        time.sleep(0.5)
        return False
    return True


@pytest.mark.parametrize(("args", "phrase"), [
    (["--side-m", "5"], "--side-m must be in [10, 500] m"),
    (["--side-m", "nan"], "--side-m must be in"),
    (["--speed", "6"], "--speed must be in [0.5, 5] m/s"),
    (["--timeout-s", "0"], "--timeout-s must be > 0"),
    (["--connect", "127.0.0.1:14550"], "--connect must be a MAVSDK URL"),
    (["--connect", "carrier-pigeon://127.0.0.1:14550"], "refused by MAVSDK"),
])
def test_the_example_app_names_a_bad_argument(capsys, args, phrase):
    """scripts/mavsdk_mission.py (the MAVSDK example of docs/howto-qgc-sitl.md) refuses a bad
    argument before it connects: exit 2 and what is allowed."""
    from scripts.mavsdk_mission import main

    assert main(args) == 2
    assert phrase in capsys.readouterr().err
