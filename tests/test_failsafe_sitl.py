"""Failsafes of the whole in-process system: the plant node and the boat's CAN drivers on one
python-can virtual bus (sitl.inprocess.InProcessCanPlant), the navigation filter on the decoded
sensors, the autopilot's own loop (autopilot.main.VehicleRunner) and a pymavlink ground station
on a real UDP link.

The plant's clock is driven by the test (a fake wall clock advanced one 0.05 s physics step per
loop), so the runs are deterministic in simulation time and need no sleeps; every wait is a
poll for a positive condition with a deadline in simulation time.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from pymavlink import mavutil

from autopilot.config import DEFAULT_CONFIG_PATH, load_config
from autopilot.estimation import NavigationFilter
from autopilot.main import VehicleRunner, build_parser
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vehicle.modes import Mode
from mission.items import make_item
from mission.storage import MissionStore
from sitl.inprocess import InProcessCanPlant

MAV = mavutil.mavlink
STEP_S = 0.05  # the plant node's exchange step
LINK = "udpin:127.0.0.1:0"

pytestmark = pytest.mark.slow


class System:
    """The in-process boat and a ground station, stepped in simulation time."""

    def __init__(self, tmp_path: Path, mutate: Callable[[dict], None] | None = None,
                 mission: list | None = None, fence: list | None = None, seed: int = 1,
                 speedup: float = 1.0, wall_step_s: float = STEP_S):
        raw = copy.deepcopy(yaml.safe_load(Path(DEFAULT_CONFIG_PATH).read_text()))
        if mutate is not None:
            mutate(raw)
        tmp_path.mkdir(parents=True, exist_ok=True)
        path = tmp_path / "explorer.yaml"
        path.write_text(yaml.safe_dump(raw))
        self.cfg = cfg = load_config(path)
        h = cfg.vehicle.home
        self.origin = GeoOrigin(h.latitude_deg, h.longitude_deg, h.altitude_m)
        state = tmp_path / "state"
        store = MissionStore(state / "missions")
        if mission is not None:
            store.replace(MAV.MAV_MISSION_TYPE_MISSION, mission)
        if fence is not None:
            store.replace(MAV.MAV_MISSION_TYPE_FENCE, fence)
        self.wall = 0.0
        self.wall_step_s = wall_step_s
        self.io = InProcessCanPlant(cfg, seed=seed, speedup=speedup, wall=lambda: self.wall)
        args = build_parser().parse_args(
            ["--config", str(path), "--state-dir", str(state), "--mavlink", LINK])
        self.log: list[str] = []
        self.runner = VehicleRunner(args, io=self.io, estimator=NavigationFilter(cfg, self.origin),
                                    log=self.log.append)
        port = self.runner.links.links[LINK].local_address[1]
        self.gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                              source_component=190, dialect="ardupilotmega")
        self.gcs_alive = True
        # the station beats once a second of simulation time, or (beat_on_wall) of the wall
        # clock, as a real station beside a faster-than-real-time plant does
        self.beat_on_wall = False
        self._last_beat = -1e9
        self.beats_s: list[float] = []  # simulation times of the heartbeats sent
        self.texts: list[str] = []
        self.acks: list = []
        self.last: dict[str, object] = {}

    @property
    def vehicle(self):
        return self.runner.vehicle

    @property
    def t_s(self) -> float:
        return self.io.node.t_s

    def close(self) -> None:
        try:
            self.gcs.close()
        finally:
            self.runner.close()

    def step(self) -> None:
        clock = self.wall if self.beat_on_wall else self.t_s
        if self.gcs_alive and clock - self._last_beat >= 1.0:
            self.gcs.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._last_beat = clock
            self.beats_s.append(self.t_s)
        self.wall += self.wall_step_s
        self.runner.step_once()
        while (m := self.gcs.recv_match(blocking=False)) is not None:
            kind = m.get_type()
            self.last[kind] = m
            if kind == "STATUSTEXT":
                self.texts.append(m.text)
            elif kind == "COMMAND_ACK":
                self.acks.append(m)

    def until(self, cond: Callable[[], bool], within_s: float, what: str) -> float:
        """Step until ``cond()``; the simulation time it became true. Fails at the deadline."""
        end = self.t_s + within_s
        while self.t_s < end:
            self.step()
            if cond():
                return self.t_s
        raise AssertionError(f"{what}: not within {within_s} s of simulation time "
                             f"(t = {self.t_s:.2f} s); log: {self.log[-8:]}; "
                             f"texts: {self.texts[-8:]}")

    def command(self, cmd: int, *p: float) -> int:
        """COMMAND_LONG, resent every 0.5 s without an ACK (as stations do); the result."""
        pp = list(p) + [0.0] * (7 - len(p))
        n = len(self.acks)
        for attempt in range(4):
            self.gcs.mav.command_long_send(1, 1, cmd, 0, *pp)
            try:
                self.until(lambda: any(a.command == cmd for a in self.acks[n:]), 0.5,
                           f"ACK of {cmd}")
                break
            except AssertionError:
                if attempt == 3:
                    raise
        return int(next(a for a in self.acks[n:] if a.command == cmd).result)

    def arm(self, within_s: float = 30.0) -> None:
        """Arm as a station does: retry until the filter has converged and the checks pass."""
        end = self.t_s + within_s
        while self.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) != 0:
            assert self.t_s < end, f"arming refused: {self.texts[-3:]}"
            for _ in range(10):
                self.step()

    def set_mode(self, mode: Mode) -> int:
        return self.command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                            int(mode))

    def thrust_N(self) -> float:
        c = self.runner.autopilot.command
        return max(abs(c.thrust_port_N), abs(c.thrust_stbd_N))


def _mission(cfg, n: int = 4, spacing_m: float = 60.0) -> list:
    h = cfg.vehicle.home
    o = GeoOrigin(h.latitude_deg, h.longitude_deg)
    items = [make_item(0, MAV.MAV_CMD_NAV_WAYPOINT, lat_deg=h.latitude_deg,
                       lon_deg=h.longitude_deg, frame=0)]
    for k in range(n):
        lat, lon = o.to_geodetic(spacing_m * (k + 1), 0.0)
        items.append(make_item(k + 1, MAV.MAV_CMD_NAV_WAYPOINT, lat_deg=lat, lon_deg=lon))
    return items


def _set(path: tuple[str, ...], value) -> Callable[[dict], None]:
    def mutate(raw: dict) -> None:
        node = raw
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return mutate


@pytest.fixture()
def system_factory(tmp_path):
    made: list[System] = []

    def make(**kw) -> System:
        s = System(tmp_path / f"s{len(made)}", **kw)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


def _start_auto(s: System) -> float:
    s.arm()
    assert s.command(MAV.MAV_CMD_MISSION_START, 0, 0) == 0
    s.until(lambda: s.vehicle.mode is Mode.AUTO, 1.0, "AUTO")
    s.until(lambda: s.vehicle.nav is not None and s.vehicle.nav.u_m_s > 0.5, 30.0, "under way")
    return s.t_s


@pytest.mark.parametrize(("action", "expected"), [(2, Mode.HOLD), (1, Mode.RTL)])
def test_gcs_heartbeat_loss_in_auto_takes_the_configured_action(system_factory, action,
                                                                 expected):
    """The station stops sending HEARTBEAT while the boat sails its mission in AUTO: within
    FS_GCS_TIMEOUT (5 s) plus one control period of the last heartbeat the vehicle switches to
    the configured mode (HOLD: zero thrust demand; RTL: heading home), and the station that
    comes back hears the STATUSTEXT."""
    s = system_factory(mutate=_set(("vehicle", "failsafe", "gcs_action"), action),
                       mission=_mission(load_config()))
    _start_auto(s)
    for _ in range(20):
        s.step()
    s.gcs_alive = False
    last_beat = s._last_beat
    timeout = s.cfg.vehicle.failsafe.gcs_timeout_s
    t = s.until(lambda: s.vehicle.mode is expected, timeout + 2.0, f"{expected.name} after loss")
    # one control period late at most, plus one harness step: the vehicle counts the silence
    # on the links' clock (the io's wall clock, Vehicle.link_now), which runs with this
    # harness's simulation time up to one step apart
    assert last_beat + timeout < t <= last_beat + timeout + 0.1 + STEP_S + 1e-6
    assert s.vehicle.mode is expected and s.vehicle.armed
    assert s.vehicle.failsafes["gcs"].active
    assert any("failsafe gcs triggered" in line and expected.name in line for line in s.log)
    req = s.vehicle.nav_request(s.t_s)
    if expected is Mode.RTL:
        hx, hy = s.vehicle.home_ned()
        assert req.kind.value == "goto" and (req.x_m, req.y_m) == pytest.approx((hx, hy))
    else:
        assert req.kind.value == "stop"
        s.until(lambda: s.thrust_N() < 1.0, 5.0, "thrust ramped to zero")
    s.gcs_alive = True
    s.until(lambda: any("GCS failsafe" in x for x in s.texts), 3.0, "notice at the station")
    s.until(lambda: not s.vehicle.failsafes["gcs"].active, 3.0, "cleared by a heartbeat")


def test_a_faster_plant_counts_the_stations_silence_on_the_wall_clock(system_factory):
    """At 10x real time a station's 1 Hz HEARTBEAT arrives every 10 s of simulation time.
    The GCS failsafe (5 s) counts the station's silence on the links' clock, the wall clock
    (Vehicle.link_now), so it never trips while the station beats, and trips 5 s of wall time
    (50 s of simulation time) after the last heartbeat once it stops."""
    s = system_factory(speedup=10.0, wall_step_s=0.01)  # 0.1 s of simulation time per step
    s.beat_on_wall = True
    s.until(lambda: s.t_s > 60.0, 70.0, "a minute of simulation time")
    gaps = [b - a for a, b in zip(s.beats_s, s.beats_s[1:], strict=False)]
    assert len(gaps) >= 4 and min(gaps) > 9.0, gaps  # 10 s apart on the plant's clock
    assert not any(e.name == "gcs" for e in s.vehicle.failsafes.events), s.log[-5:]
    s.gcs_alive = False
    last = s.beats_s[-1]
    t = s.until(lambda: s.vehicle.failsafes["gcs"].active, 70.0, "GCS failsafe after the loss")
    assert 50.0 < t - last <= 50.0 + 0.3, t - last  # + a control period (0.1 s) and steps


@pytest.mark.parametrize(("action", "armed"), [(2, True), (5, False)])
def test_drives_stop_answering_on_can_stop_the_boat(system_factory, action, armed):
    """The plant's drives stop sending their status frames (a drive lost power or its CAN
    transceiver): the thruster driver calls them stale after 0.3 s, the drive failsafe fires
    FS_DRV_TIMEOUT (0.5 s) later, the boat goes to HOLD (or HOLD and disarm), the commanded
    thrust goes to zero, and SYS_STATUS stops claiming healthy motor outputs."""
    s = system_factory(mutate=_set(("vehicle", "failsafe", "drive_action"), action),
                       mission=_mission(load_config()))
    _start_auto(s)
    bit = MAV.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    s.until(lambda: "SYS_STATUS" in s.last
            and s.last["SYS_STATUS"].onboard_control_sensors_health & bit, 2.0, "motors OK")
    assert s.thrust_N() > 100.0
    t_silent = s.t_s
    s.io.node.drives._send = lambda msg: None  # status frames no longer reach the bus
    t = s.until(lambda: s.vehicle.mode is Mode.HOLD, 3.0, "HOLD on the drive failsafe")
    fs = s.cfg.vehicle.failsafe
    assert t - t_silent >= 0.3 + fs.drive_timeout_s - 0.1  # not before stale + its delay
    assert s.vehicle.armed is armed
    assert any("Drive failsafe" in line or "failsafe drives triggered" in line
               for line in s.log + s.texts)
    s.until(lambda: s.thrust_N() < 1.0 or not s.runner.last_output.armed, 5.0, "thrust zero")
    s.until(lambda: not s.last["SYS_STATUS"].onboard_control_sensors_health & bit, 2.0,
            "SYS_STATUS motors unhealthy")


def test_gnss_outage_beyond_the_estimator_limit_holds(system_factory):
    """A GNSS outage (the receiver reports NO_FIX) starting at 25 s of simulation time while the
    boat is in AUTO: the filter dead-reckons and calls itself unhealthy after its GNSS timeout
    (2 s), the estimator failsafe holds FS_EKF_TIMEOUT (1 s) later; GPS_RAW_INT reports NO_FIX
    and SYS_STATUS clears the GPS and AHRS health bits."""
    start = 25.0
    s = system_factory(
        mutate=_set(("sensors", "faults", "gnss_outages"), [{"start_s": start,
                                                               "duration_s": 60.0}]),
        mission=_mission(load_config(), n=6))
    t0 = _start_auto(s)
    assert t0 < start - 2.0, f"under way too late for the outage at {start} s: {t0}"
    s.until(lambda: s.t_s >= start, start, "outage start")
    assert s.vehicle.mode is Mode.AUTO
    t = s.until(lambda: s.vehicle.mode is Mode.HOLD, 8.0, "HOLD on the estimator failsafe")
    hc, fs = s.cfg.estimator.health, s.cfg.vehicle.failsafe
    # At the latest the filter's GNSS timeout + the failsafe's delay (+ the fix latency and a
    # tick); earlier only if the filter was already unhealthy (a rejected fix) as the outage
    # began: its last test ratio then stands until the timeout (seed 3 does that, at 1.35 s).
    assert start < t <= start + hc.gnss_timeout_s + fs.estimator_timeout_s + 0.5
    assert any("Estimator failsafe" in x for x in s.texts) or any(
        "failsafe estimator triggered" in line for line in s.log)
    s.until(lambda: s.last["GPS_RAW_INT"].fix_type == MAV.GPS_FIX_TYPE_NO_FIX, 2.0, "NO_FIX")
    bits = MAV.MAV_SYS_STATUS_SENSOR_GPS | MAV.MAV_SYS_STATUS_AHRS
    s.until(lambda: not s.last["SYS_STATUS"].onboard_control_sensors_health & bits, 2.0,
            "GPS/AHRS unhealthy")


def test_fence_breach_takes_the_configured_action(system_factory):
    """An inclusion circle of 40 m about home and a mission leg that leaves it: the boat, on
    its estimate, crosses the circle and the fence failsafe switches to the configured RTL; the
    SYS_STATUS GEOFENCE bit is present, enabled and unhealthy while outside."""
    cfg = load_config()
    h = cfg.vehicle.home
    fence = [make_item(0, MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, lat_deg=h.latitude_deg,
                       lon_deg=h.longitude_deg, params=(40.0,), frame=0,
                       mission_type=MAV.MAV_MISSION_TYPE_FENCE)]
    s = system_factory(mutate=_set(("vehicle", "failsafe", "fence_action"), 1),
                       mission=_mission(cfg, n=2, spacing_m=80.0), fence=fence)
    bit = MAV.MAV_SYS_STATUS_GEOFENCE
    _start_auto(s)
    s.until(lambda: "SYS_STATUS" in s.last, 2.0, "SYS_STATUS")
    st = s.last["SYS_STATUS"]
    assert st.onboard_control_sensors_present & bit and st.onboard_control_sensors_enabled & bit
    t = s.until(lambda: s.vehicle.mode is Mode.RTL, 60.0, "RTL on the fence breach")
    x, y = s.vehicle.nav.x_m, s.vehicle.nav.y_m  # the fence's centre is the origin (0, 0)
    assert 40.0 < (x**2 + y**2) ** 0.5 < 41.0, (t, x, y)
    assert any("Fence failsafe" in x for x in s.texts) or any(
        "failsafe fence triggered" in line for line in s.log)
    s.until(lambda: not s.last["SYS_STATUS"].onboard_control_sensors_health & bit, 2.0,
            "GEOFENCE unhealthy")


def test_our_own_stall_trips_the_drive_watchdog_without_a_drive_failsafe(system_factory):
    """The autopilot process stalls twice for 1 s of simulation time with one loop iteration
    between (a loaded machine) while the plant runs on: the drives' watchdog trips (no command
    frames), and each time the loop comes back the newest status it reads says "tripped" — to
    the drive failsafe's clock, 1 s of continuous fault. It is the stall's own doing (the tick
    overran just before), so the boat carries on with its mission: no drive failsafe."""
    s = system_factory(mission=_mission(load_config()))
    _start_auto(s)
    trips = s.io.node.watchdog_trips
    for stall in range(2):
        for _ in range(20):  # 1 s: the plant steps, the autopilot's loop does not run
            s.wall += STEP_S
            s.io._advance()
        if stall == 0:
            s.step()  # one loop iteration: a tick, a command frame, a health sample
    for _ in range(60):  # 3 s of normal running
        s.step()
    assert s.io.node.watchdog_trips > trips, "the stall did not trip the drives' watchdog"
    assert s.runner.autopilot.schedule.overruns >= 1
    assert s.vehicle.mode is Mode.AUTO and not s.vehicle.failsafes["drives"].active
    assert not any(e.name == "drives" for e in s.vehicle.failsafes.events)
    s.until(lambda: s.thrust_N() > 100.0 and not s.io.node.drives.watchdog_tripped(s.t_s),
            2.0, "drives driving again")


def test_off_track_alarm_set_over_mavlink_sounds_in_auto_and_takes_its_action(system_factory):
    """A station sets the off-track alarm with PARAM_SET (FS_XTRACK_M 0.5 m, FS_XTRACK_ACT 2
    = HOLD) and starts the mission: on the filter's estimate in the default sea the boat is
    soon more than 0.5 m from the path guidance planned, and 2 s later (FS_XTRACK_TIME) the
    vehicle says so by STATUSTEXT and holds."""
    s = system_factory(mission=_mission(load_config()))
    for _ in range(5):  # the station heard first, as a real one is
        s.step()
    for name, value, kind in (("FS_XTRACK_M", 0.5, MAV.MAV_PARAM_TYPE_REAL32),
                              ("FS_XTRACK_ACT", 2.0, MAV.MAV_PARAM_TYPE_INT32)):
        s.gcs.mav.param_set_send(1, 1, name.encode(), value, kind)
    fs = lambda: s.vehicle.vcfg.failsafe  # noqa: E731
    s.until(lambda: fs().track_limit_m == 0.5 and fs().track_action == 2, 2.0, "params set")
    s.arm()
    assert s.command(MAV.MAV_CMD_MISSION_START, 0, 0) == 0
    t0 = s.until(lambda: s.vehicle.mode is Mode.AUTO, 1.0, "AUTO")
    s.until(lambda: s.vehicle.mode is Mode.HOLD, 60.0, "HOLD off the track")
    ev = next(e for e in s.vehicle.failsafes.events if e.name == "track" and e.active)
    assert ev.action == "HOLD" and ev.t_s >= t0 + fs().track_delay_s - 0.1  # its 2 s delay
    assert "of the planned track (limit 0.5 m)" in ev.reason
    s.until(lambda: any(x.startswith("Track failsafe:") for x in s.texts), 3.0,
            "notice at the station")
    assert any("failsafe track triggered" in line for line in s.log)
    # in HOLD there is no track: the alarm clears, and arming stays allowed
    s.until(lambda: not s.vehicle.failsafes["track"].active, 1.0, "cleared in HOLD")
