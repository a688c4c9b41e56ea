"""Failsafe state machines, actions, the geofence and the health reports, with time passed in.

The in-process system tests (plant on the virtual CAN bus, the EKF, a MAVLink station) are in
tests/test_failsafe_sitl.py.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import all as M

from autopilot.messages import EstimatorHealth, VesselState
from autopilot.vehicle.failsafe import FailsafeInputs, Failsafes, Monitor, take_action
from autopilot.vehicle.fence import FenceZone, Geofence, point_in_polygon
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vehicle.interfaces import DriveHealth, HealthReport
from autopilot.vehicle.mission_glue import MissionGlue, make_mission_protocol
from autopilot.vehicle.modes import Mode
from autopilot.vehicle.vehicle import Vehicle
from autopilot.vehicle_config import FailsafeAction
from drivers.measurements import GnssFix, GnssFixType
from mission.items import make_item

_E = M.MAVLink(None)
FENCE = M.MAV_MISSION_TYPE_FENCE


# ------------------------------------------------------------------------------ helpers
def est_health(t_s: float, healthy: bool = True, reason: str = "ok",
               since_heading_s: float = 0.0) -> EstimatorHealth:
    return EstimatorHealth(
        t_s=t_s, healthy=healthy, reason=reason, initialised=True, position_variance_m2=1.0,
        gnss_position_test_ratio=0.1, gnss_velocity_test_ratio=0.1, heading_test_ratio=0.1,
        yaw_rate_test_ratio=0.1, time_since_gnss_s=0.1, time_since_gnss_velocity_s=0.1,
        time_since_heading_s=since_heading_s, time_since_yaw_rate_s=0.0,
        rejected_gnss_position=0, rejected_gnss_velocity=0, rejected_heading=0,
        rejected_yaw_rate=0, late_dropped=0, gnss_resets=0, gnss_velocity_resets=0,
        heading_resets=0, yaw_rate_resets=0,
    )


def fix(t_s: float, fix_type: GnssFixType = GnssFixType.FIX_3D, lat=31.2, lon=120.2) -> GnssFix:
    return GnssFix(t_s=t_s, lat_deg=lat, lon_deg=lon, sog_m_s=1.5, cog_rad=0.5,
                   fix_type=fix_type, satellites_used=11, hdop=0.9, eph_m=1.8,
                   sigma_sog_m_s=0.1, sigma_cog_rad=0.05)


def drives(t_s: float, ok: bool = True, starting: bool = False,
           reason: str = "ok") -> DriveHealth:
    return DriveHealth(t_s, ok, starting, reason)


def inputs(t_s: float, **kw) -> FailsafeInputs:
    base = dict(t_s=t_s, armed=True, last_gcs_heartbeat_s=None, drives=None, estimator=None,
                fence_breach=None)
    base.update(kw)
    return FailsafeInputs(**base)


def _cfg_with(cfg, **fs):
    f = cfg.vehicle.failsafe.model_copy(update=fs)
    return cfg.model_copy(update={"vehicle": cfg.vehicle.model_copy(update={"failsafe": f})})


def make_vehicle(cfg, tmp_path: Path, **fs) -> Vehicle:
    cfg = _cfg_with(cfg, **fs)
    holder: list[Vehicle] = []
    proto = make_mission_protocol(tmp_path, cfg.vehicle)
    glue = MissionGlue(proto, GeoOrigin(31.2, 120.2), lambda: holder[0].speed_m_s)
    v = Vehicle(cfg, mission=glue)
    holder.append(v)
    return v


def _state(t: float, x: float = 0.0, y: float = 0.0) -> VesselState:
    return VesselState(t, x, y, 0.0, 1.0, 0.0, 0.0)


def _texts(msgs) -> str:
    """STATUSTEXTs joined by " | ", chunks (same id) reassembled."""
    parts: list[str] = []
    last_id = 0
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id and m.id == last_id:
            parts[-1] += m.text
        else:
            parts.append(m.text)
        last_id = m.id
    return " | ".join(parts)


def _arm(v: Vehicle, t: float = 0.0) -> None:
    assert v.arm() is None, v.arming_checks()


def _ok(t: float) -> HealthReport:
    return HealthReport(t, est_health(t), fix(t), drives(t))


# ------------------------------------------------------------------------------ Monitor
def test_monitor_triggers_after_its_delay_once_and_clears_at_once():
    m = Monitor("x")
    assert m.update(0.0, False, "", 1.0) is None
    assert m.update(1.0, True, "bad", 1.0) is None and m.pending
    assert m.update(1.99, True, "bad", 1.0) is None and not m.active
    tr = m.update(2.0, True, "bad", 1.0)
    assert tr is not None and tr.active and tr.t_s == 2.0 and tr.reason == "bad" and m.active
    assert m.update(2.5, True, "worse", 1.0) is None  # once
    tr = m.update(3.0, False, "", 1.0)
    assert tr is not None and not tr.active and tr.reason == "bad" and not m.active


def test_monitor_a_good_sample_restarts_the_delay():
    m = Monitor("x")
    m.update(0.0, True, "bad", 1.0)
    m.update(0.9, False, "", 1.0)
    assert m.update(1.5, True, "bad", 1.0) is None
    assert m.update(2.4, True, "bad", 1.0) is None
    assert m.update(2.5, True, "bad", 1.0) is not None


def test_monitor_clear_delay_rides_out_flapping():
    m = Monitor("fence")
    assert m.update(0.0, True, "out", 0.0, 2.0).active
    for t, bad in ((0.1, False), (0.2, True), (0.3, False), (1.0, False), (2.0, False)):
        assert m.update(t, bad, "out", 0.0, 2.0) is None  # back out at 0.2 restarts the 2 s
    assert m.active
    tr = m.update(2.3, False, "", 0.0, 2.0)
    assert tr is not None and not tr.active


def test_monitor_zero_delay_triggers_on_the_first_bad_sample():
    m = Monitor("x")
    assert m.update(5.0, True, "now", 0.0).active


# ------------------------------------------------------------------------------ conditions
def test_gcs_condition_needs_a_station_heard_then_silence_beyond_the_timeout(cfg):
    fs = Failsafes()
    c = cfg.vehicle.failsafe  # 5 s
    assert fs.evaluate(c, inputs(100.0)) == []  # never heard: no failsafe
    assert fs.evaluate(c, inputs(104.9, last_gcs_heartbeat_s=100.0)) == []
    assert fs.evaluate(c, inputs(105.0, last_gcs_heartbeat_s=100.0)) == []  # not beyond yet
    (tr,) = fs.evaluate(c, inputs(105.1, last_gcs_heartbeat_s=100.0))
    assert tr.name == "gcs" and tr.active and "no heartbeat for 5.1 s" in tr.reason
    off = c.model_copy(update={"gcs_enabled": False})
    (tr,) = fs.evaluate(off, inputs(106.0, last_gcs_heartbeat_s=100.0))
    assert tr.name == "gcs" and not tr.active  # disabling clears it


def test_drive_condition_waits_for_the_start_up_grace_and_its_delay(cfg):
    fs = Failsafes()
    c = cfg.vehicle.failsafe  # 0.5 s
    bad = dict(ok=False, reason="port: stale")
    assert fs.evaluate(c, inputs(0.0, drives=drives(0.0, ok=False, starting=True))) == []
    assert fs.evaluate(c, inputs(1.0, drives=drives(1.0, **bad))) == []
    assert fs.evaluate(c, inputs(1.4, drives=drives(1.4, **bad))) == []
    (tr,) = fs.evaluate(c, inputs(1.5, drives=drives(1.5, **bad)))
    assert tr.name == "drives" and tr.active and tr.reason == "port: stale"
    (tr,) = fs.evaluate(c, inputs(1.6, drives=drives(1.6)))
    assert not tr.active


def test_a_watchdog_trip_from_our_own_stall_is_not_a_drive_failsafe(cfg):
    """The drives' watchdog trips when this autopilot's command frames pause (its tick overran):
    the runner marks that ``own_stall`` and the drive failsafe does not count it."""
    fs = Failsafes()
    c = cfg.vehicle.failsafe
    trip = DriveHealth(0.0, False, False, "port: watchdog_tripped", own_stall=True)
    for t in (0.0, 0.5, 1.0, 2.0):
        assert fs.evaluate(c, inputs(t, drives=replace(trip, t_s=t))) == []
    # not explained by a stall: the delay starts, and the failsafe fires after it
    assert fs.evaluate(c, inputs(3.0, drives=replace(trip, t_s=3.0, own_stall=False))) == []
    (tr,) = fs.evaluate(c, inputs(3.5, drives=replace(trip, t_s=3.5, own_stall=False)))
    assert tr.active and "watchdog_tripped" in tr.reason


def test_estimator_condition_only_while_armed(cfg):
    fs = Failsafes()
    c = cfg.vehicle.failsafe.model_copy(update={"estimator_timeout_s": 1.0})
    e = est_health(0.0, healthy=False, reason="no GNSS position fused for 2.1 s: dead reckoning")
    assert fs.evaluate(c, inputs(0.0, armed=False, estimator=e)) == []
    assert fs.evaluate(c, inputs(5.0, armed=False, estimator=e)) == []
    assert fs.evaluate(c, inputs(6.0, estimator=e)) == []
    (tr,) = fs.evaluate(c, inputs(7.0, estimator=e))
    assert tr.name == "estimator" and "dead reckoning" in tr.reason
    (tr,) = fs.evaluate(c, inputs(7.1, armed=False, estimator=e))
    assert not tr.active  # disarmed: nothing left to protect


# ------------------------------------------------------------------------------ actions
class _Target:
    def __init__(self, mode: Mode, armed: bool = True, refuse: frozenset[Mode] = frozenset()):
        self.mode, self.armed, self.refuse = mode, armed, refuse
        self.calls: list[str] = []

    def set_mode(self, mode: Mode, *, reason: str = "") -> str | None:
        if mode in self.refuse:
            return f"{mode.name} needs a valid position"
        self.mode = mode
        self.calls.append(mode.name)
        return None

    def disarm(self, reason: str = "") -> None:
        self.armed = False
        self.calls.append("disarm")


@pytest.mark.parametrize(
    ("action", "mode", "kw", "done", "after", "armed"),
    [
        (FailsafeAction.REPORT, Mode.AUTO, {}, "reported only", Mode.AUTO, True),
        (FailsafeAction.HOLD, Mode.AUTO, {}, "HOLD", Mode.HOLD, True),
        (FailsafeAction.RTL, Mode.AUTO, {}, "RTL", Mode.RTL, True),
        (FailsafeAction.LOITER, Mode.GUIDED, {}, "LOITER", Mode.LOITER, True),
        (FailsafeAction.RTL, Mode.HOLD, {}, "none (already HOLD)", Mode.HOLD, True),
        (FailsafeAction.RTL, Mode.RTL, {}, "none (already RTL)", Mode.RTL, True),
        (FailsafeAction.DISARM, Mode.AUTO, {}, "HOLD and disarmed", Mode.HOLD, False),
        (FailsafeAction.HOLD, Mode.MANUAL, {"moving_only": True},
         "none (MANUAL is not an autonomous mode)", Mode.MANUAL, True),
        (FailsafeAction.HOLD, Mode.MANUAL, {}, "HOLD", Mode.HOLD, True),
    ],
)
def test_take_action(action, mode, kw, done, after, armed):
    t = _Target(mode)
    assert take_action(t, action, "X failsafe", **kw) == done
    assert t.mode is after and t.armed is armed


def test_take_action_falls_back_to_hold_and_does_nothing_disarmed():
    t = _Target(Mode.AUTO, refuse=frozenset({Mode.RTL}))
    assert take_action(t, FailsafeAction.RTL, "X").startswith("HOLD (RTL refused")
    assert t.mode is Mode.HOLD
    t = _Target(Mode.AUTO, armed=False)
    assert take_action(t, FailsafeAction.HOLD, "X") == "none (disarmed)" and t.calls == []


# ------------------------------------------------------------------------------ fence geometry
SQUARE = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0))
CONCAVE = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (50.0, 20.0), (0.0, 100.0))


@pytest.mark.parametrize(
    ("poly", "pt", "inside"),
    [
        (SQUARE, (50.0, 50.0), True), (SQUARE, (150.0, 50.0), False),
        (SQUARE, (-0.1, 50.0), False), (SQUARE, (0.0, 50.0), True),  # on an edge
        (SQUARE, (100.0, 100.0), True),  # on a vertex
        (CONCAVE, (50.0, 60.0), False),  # in the notch
        (CONCAVE, (50.0, 10.0), True), (CONCAVE, (90.0, 60.0), True),
        (tuple(reversed(CONCAVE)), (50.0, 60.0), False),  # either winding
    ],
)
def test_point_in_polygon(poly, pt, inside):
    assert point_in_polygon(*pt, poly) is inside


def test_point_in_polygon_rejects_degenerate_polygons():
    with pytest.raises(ValueError, match="at least 3 vertices"):
        point_in_polygon(0.0, 0.0, ((0.0, 0.0), (1.0, 1.0)))


def test_fence_rule_groups_and_exclusions():
    a = FenceZone(0, True, 0, SQUARE)
    b = FenceZone(4, True, 0, (), (100.0, 100.0), 60.0)  # same group: inside both
    far = FenceZone(5, True, 1, (), (1000.0, 0.0), 50.0)  # another group: or inside this
    hole = FenceZone(6, False, 0, (), (80.0, 80.0), 10.0)
    f = Geofence([a, b, far, hole])
    assert f.breach(70.0, 60.0) is None  # in a and b
    assert f.breach(20.0, 20.0) == "outside the inclusion circle at item 4"  # in a, not b
    assert f.breach(1010.0, 0.0) is None  # in group 1
    assert f.breach(80.0, 85.0) == "inside the exclusion circle at item 6"
    assert Geofence([hole]).breach(0.0, 0.0) is None  # only exclusions: anywhere else is fine
    assert not Geofence([])


def test_fence_from_uploaded_items_in_local_ned():
    o = GeoOrigin(31.2, 120.2)

    def ll(x, y):
        return o.to_geodetic(x, y)

    verts = [(-50.0, -50.0), (50.0, -50.0), (50.0, 50.0), (-50.0, 50.0)]
    items = [make_item(i, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                       lat_deg=ll(*p)[0], lon_deg=ll(*p)[1], params=(4.0, 0.0), frame=0,
                       mission_type=FENCE) for i, p in enumerate(verts)]
    items.append(make_item(4, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, lat_deg=ll(20.0, 0.0)[0],
                           lon_deg=ll(20.0, 0.0)[1], params=(5.0,), frame=0,
                           mission_type=FENCE))
    f = Geofence.from_items(items, o)
    assert [z.kind for z in f.zones] == ["polygon", "circle"]
    assert f.zones[0].vertices_ned_m[2] == pytest.approx((50.0, 50.0), abs=0.01)
    assert f.breach(0.0, 0.0) is None
    assert f.breach(49.0, 0.0) is None and f.breach(51.0, 0.0) is not None
    assert f.breach(22.0, 0.0) == "inside the exclusion circle at item 4"


# ------------------------------------------------------------------------------ in the vehicle
def test_drive_fault_stops_the_boat_after_its_delay(cfg, tmp_path):
    v = make_vehicle(cfg, tmp_path)  # drive_action 2 = HOLD, 0.5 s
    v.step(0.0, _state(0.0), health=_ok(0.0))
    _arm(v)
    assert v.set_mode(Mode.GUIDED) is None
    bad = DriveHealth(1.0, False, False, "port: stale")
    out = v.step(1.0, _state(1.0), health=replace(_ok(1.0), drives=bad))
    assert v.mode is Mode.GUIDED and "Drive failsafe" not in _texts(out)
    out = v.step(1.5, _state(1.5), health=replace(_ok(1.5), drives=bad))
    assert v.mode is Mode.HOLD and v.armed
    assert "Drive failsafe: port: stale" in _texts(out)
    assert "Mode HOLD (Drive failsafe)" in _texts(out)
    assert v.nav_request(1.5).kind.value == "stop"
    # moving modes and arming are refused while it lasts
    assert v.set_mode(Mode.LOITER) == "LOITER refused: Drive failsafe active"
    v.disarm()
    assert v.arm() == "Arm: Drive failsafe active"
    out = v.step(2.0, _state(2.0), health=_ok(2.0))
    assert "Drive failsafe cleared" in _texts(out) and v.arm() is None
    sys = v.sys_status()
    assert sys.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS


def test_drive_fault_can_disarm(cfg, tmp_path):
    v = make_vehicle(cfg, tmp_path, drive_action=5)
    v.step(0.0, _state(0.0), health=_ok(0.0))
    _arm(v)
    bad = DriveHealth(0.0, False, False, "port: watchdog_tripped")
    v.step(0.1, _state(0.1), health=replace(_ok(0.1), drives=bad))
    v.step(0.7, _state(0.7), health=replace(_ok(0.7), drives=bad))
    assert not v.armed and v.mode is Mode.HOLD
    sys = v.sys_status()
    assert not sys.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    ev = list(v.failsafes.events)[-1]
    assert ev.name == "drives" and ev.active and ev.action == "HOLD and disarmed"


def test_estimator_unhealthy_holds_an_autonomous_mode_but_not_manual(cfg, tmp_path):
    v = make_vehicle(cfg, tmp_path, estimator_timeout_s=1.0)  # HOLD
    v.step(0.0, _state(0.0), health=_ok(0.0))
    _arm(v)
    assert v.set_mode(Mode.MANUAL) is None
    sick = est_health(0.0, healthy=False, reason="no GNSS position fused for 2.0 s")
    for t in (0.5, 1.0, 1.6):
        out = v.step(t, _state(t), health=replace(_ok(t), estimator=sick))
    assert v.failsafes["estimator"].active and v.mode is Mode.MANUAL  # the pilot drives
    assert v.set_mode(Mode.GUIDED) == "GUIDED refused: Estimator failsafe active"
    v2 = make_vehicle(cfg, tmp_path / "b", estimator_timeout_s=1.0)
    v2.step(0.0, _state(0.0), health=_ok(0.0))
    _arm(v2)
    assert v2.set_mode(Mode.LOITER) is None
    v2.step(0.5, _state(0.5), health=replace(_ok(0.5), estimator=sick))
    assert v2.mode is Mode.LOITER
    out = v2.step(1.5, _state(1.5), health=replace(_ok(1.5), estimator=sick))
    assert v2.mode is Mode.HOLD and "Estimator failsafe: no GNSS position" in _texts(out)
    assert not v2.sys_status().onboard_control_sensors_health & M.MAV_SYS_STATUS_AHRS


def test_arming_refused_while_the_estimator_is_not_ready(cfg, tmp_path):
    v = make_vehicle(cfg, tmp_path)
    sick = replace(est_health(0.0, healthy=False, reason="not initialised: waiting for heading"),
                   initialised=False)
    v.step(0.0, _state(0.0), health=replace(_ok(0.0), estimator=sick))
    assert v.arm() == "Arm: estimator not ready: not initialised: waiting for heading"
    blind = replace(est_health(1.0, healthy=False, reason="no GNSS"), time_since_gnss_s=2.5)
    v.step(1.0, _state(1.0), health=replace(_ok(1.0), estimator=blind))
    assert v.arm() == "Arm: estimator not ready: no GNSS position fused for 2.5 s"
    # one rejected innovation (the latest test ratio > 1) is no reason to refuse
    rejected = est_health(2.0, healthy=False, reason="gnss position innovation rejected")
    v.step(2.0, _state(2.0), health=replace(_ok(2.0), estimator=rejected))
    assert v.arm() is None


def _store_fence(v: Vehicle, zones_xy_r: list[tuple[int, float, float, float]]) -> None:
    """Circles (command, x m, y m, radius m) straight into the store (as an upload leaves it)."""
    items = []
    for i, (cmd, x, y, r) in enumerate(zones_xy_r):
        lat, lon = v.origin.to_geodetic(x, y)
        items.append(make_item(i, cmd, lat_deg=lat, lon_deg=lon, params=(r,), frame=0,
                               mission_type=FENCE))
    assert isinstance(v.mission, MissionGlue)
    v.mission.store.replace(FENCE, items)


@pytest.mark.parametrize(("action", "mode"), [(2, Mode.HOLD), (1, Mode.RTL), (0, Mode.GUIDED)])
def test_fence_breach_takes_the_configured_action(cfg, tmp_path, action, mode):
    v = make_vehicle(cfg, tmp_path, fence_action=action)
    _store_fence(v, [(M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0.0, 0.0, 30.0)])
    v.step(0.0, _state(0.0, 10.0, 0.0), health=_ok(0.0))
    sys = v.sys_status()
    for field in ("present", "enabled", "health"):
        assert getattr(sys, f"onboard_control_sensors_{field}") & M.MAV_SYS_STATUS_GEOFENCE
    _arm(v)
    assert v.set_mode(Mode.GUIDED) is None
    out = v.step(1.0, _state(1.0, 29.0, 0.0), health=_ok(1.0))
    assert v.mode is Mode.GUIDED
    out = v.step(1.1, _state(1.1, 31.0, 0.0), health=_ok(1.1))
    assert "Fence failsafe: outside the inclusion circle at item 0" in _texts(out)
    assert v.mode is mode
    assert not v.sys_status().onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
    # the estimate jitters across the line: announced once, cleared 2 s after it is back inside
    texts = ""
    for k in range(10):
        t = 1.2 + 0.1 * k
        texts += _texts(v.step(t, _state(t, 29.0 if k % 2 else 31.0, 0.0), health=_ok(t)))
    assert "Fence failsafe" not in texts and v.failsafes["fence"].active
    out = []
    for k in range(22):
        t = 2.2 + 0.1 * k
        out += v.step(t, _state(t, 29.0, 0.0), health=_ok(t))
    assert "Fence failsafe cleared" in _texts(out) and not v.failsafes["fence"].active
    assert v.sys_status().onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
    v.step(4.5, _state(4.5, 31.0, 0.0), health=_ok(4.5))
    v.disarm()
    assert v.arm() == "Arm: Fence failsafe active"


def test_no_fence_or_fence_disabled_claims_nothing(cfg, tmp_path):
    v = make_vehicle(cfg, tmp_path)
    v.step(0.0, _state(0.0, 500.0, 0.0), health=_ok(0.0))
    s = v.sys_status()
    assert not s.onboard_control_sensors_present & M.MAV_SYS_STATUS_GEOFENCE
    assert not s.onboard_control_sensors_enabled & M.MAV_SYS_STATUS_GEOFENCE
    assert s.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE  # = not breached
    v2 = make_vehicle(cfg, tmp_path / "b", fence_enabled=False)
    _store_fence(v2, [(M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0.0, 0.0, 30.0)])
    v2.step(0.0, _state(0.0, 500.0, 0.0), health=_ok(0.0))
    s = v2.sys_status()
    assert s.onboard_control_sensors_present & M.MAV_SYS_STATUS_GEOFENCE
    assert not s.onboard_control_sensors_enabled & M.MAV_SYS_STATUS_GEOFENCE
    assert s.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE
    assert not v2.failsafe_active and v2.arm() is None


@pytest.mark.parametrize(("action", "mode", "armed"),
                         [(2, Mode.HOLD, True), (6, Mode.LOITER, True), (5, Mode.HOLD, False),
                          (1, Mode.RTL, True)])
def test_mission_done_takes_the_configured_action(cfg, tmp_path, action, mode, armed):
    """A one-waypoint mission run by the real sequencer: reaching the waypoint ends it and the
    vehicle takes MIS_DONE_ACTION (RTL then heads home, LOITER keeps station where it is)."""
    v = make_vehicle(cfg, tmp_path, mission_done_action=action)
    lat, lon = v.origin.to_geodetic(50.0, 0.0)
    assert isinstance(v.mission, MissionGlue)
    v.mission.store.replace(M.MAV_MISSION_TYPE_MISSION, [
        make_item(0, M.MAV_CMD_NAV_WAYPOINT, lat_deg=31.2, lon_deg=120.2, frame=0),
        make_item(1, M.MAV_CMD_NAV_WAYPOINT, lat_deg=lat, lon_deg=lon)])
    v.mission.sequencer.load(v.mission.store.items(M.MAV_MISSION_TYPE_MISSION))
    v.step(0.0, _state(0.0), health=_ok(0.0))
    _arm(v)
    assert v.mission.start(0.0) == M.MAV_RESULT_ACCEPTED and v.set_mode(Mode.AUTO) is None
    out = v.step(1.0, _state(1.0, 20.0, 0.0), health=_ok(1.0))
    assert v.mode is Mode.AUTO
    out = v.step(2.0, _state(2.0, 50.0, 0.0), health=_ok(2.0))
    out += v.step(2.1, _state(2.1, 50.0, 0.0), health=_ok(2.1))
    assert "Mission finished" in _texts(out)
    assert v.mode is mode and v.armed is armed
    ev = list(v.failsafes.events)[-1]
    assert ev.name == "mission" and ev.mode == mode.name
    req = v.nav_request(2.1)
    if mode is Mode.RTL:
        assert req.kind.value == "goto" and math.hypot(req.x_m, req.y_m) < 1.0
    elif mode is Mode.LOITER:
        assert req.kind.value == "loiter" and req.x_m == pytest.approx(50.0)


def test_failsafe_parameters_refuse_actions_not_allowed(cfg):
    """PARAM_SET / stored overrides go through the same typed config: a wrong action is refused
    with the allowed list, and a stored override in the old numbering (FS_GCS_ACTION 0 = HOLD
    before) is skipped with a reason rather than read as another action."""
    from autopilot.vehicle.param_table import ParamTable, explorer_source

    t = ParamTable([explorer_source(cfg)])
    why = t.apply("FS_GCS_ACTION", 3.0)
    assert why is not None and "allowed: 1 = RTL" in why and "6 = LOITER" in why
    assert t.apply("FS_DRV_ACTION", 5.0) is None and t.get("FS_DRV_ACTION") == 5.0
    assert t.apply("FENCE_ENABLE", 0.0) is None and t.get("FENCE_ENABLE") == 0.0
    assert t.apply("FS_EKF_TIMEOUT", 2.5) is None
    applied, problems = t.load_overrides({"FS_GCS_ACTION": 0.0, "MIS_DONE_ACTION": 6.0})
    assert applied == {"MIS_DONE_ACTION": 6.0}
    assert len(problems) == 1 and "FS_GCS_ACTION" in problems[0]


# ------------------------------------------------------------------------------ health reports
def test_gps_raw_int_reports_the_receiver_fix(cfg, tmp_path):
    v = make_vehicle(cfg, tmp_path)
    v.step(10.0, _state(10.0, 1000.0, 0.0), health=_ok(10.0))
    g = v.build_message(M.MAVLINK_MSG_ID_GPS_RAW_INT)[0]
    assert g.fix_type == M.GPS_FIX_TYPE_3D_FIX and g.satellites_visible == 11
    assert g.eph == 90 and g.h_acc == 1800 and g.vel == 150 and g.vel_acc == 100
    assert g.lat == round(31.2e7) and g.lon == round(120.2e7)  # the fix's, not the state's
    assert g.cog == round(math.degrees(0.5) * 100)
    out = replace(_ok(11.0), gnss=fix(11.0, GnssFixType.NO_FIX))
    v.step(11.0, _state(11.0), health=out)
    g = v.build_message(M.MAVLINK_MSG_ID_GPS_RAW_INT)[0]
    assert g.fix_type == M.GPS_FIX_TYPE_NO_FIX and g.lat == 0 and g.eph == 65535
    bits = v.sys_status().onboard_control_sensors_health
    assert not bits & M.MAV_SYS_STATUS_SENSOR_GPS and bits & M.MAV_SYS_STATUS_AHRS
    # a receiver that went silent: NO_FIX once the estimator's GNSS timeout (2 s) has passed
    v.step(12.0, _state(12.0), health=_ok(12.0))
    v.step(14.5, _state(14.5), health=replace(_ok(14.5), gnss=fix(12.0)))
    g = v.build_message(M.MAVLINK_MSG_ID_GPS_RAW_INT)[0]
    assert g.fix_type == M.GPS_FIX_TYPE_NO_FIX
    assert not v.sys_status().onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS


def test_sys_status_heading_bit_follows_the_heading_sensor(cfg, tmp_path):
    v = make_vehicle(cfg, tmp_path)
    h = replace(_ok(0.0), estimator=est_health(0.0, since_heading_s=0.5))
    v.step(0.0, _state(0.0), health=h)
    assert v.sys_status().onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_3D_MAG
    h = replace(_ok(2.0), estimator=est_health(2.0, healthy=False, since_heading_s=1.5))
    v.step(2.0, _state(2.0), health=h)
    assert not v.sys_status().onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_3D_MAG


def _store_rally(v: Vehicle, points_xy: list[tuple[float, float]]) -> None:
    """Rally points (x m, y m) straight into the store, as an upload of MAV_MISSION_TYPE_RALLY
    leaves it (no home item; the store refuses other commands in a rally plan)."""
    items = []
    for i, (x, y) in enumerate(points_xy):
        lat, lon = v.origin.to_geodetic(x, y)
        items.append(make_item(i, M.MAV_CMD_NAV_RALLY_POINT, lat_deg=lat, lon_deg=lon, frame=0,
                               mission_type=M.MAV_MISSION_TYPE_RALLY))
    assert isinstance(v.mission, MissionGlue)
    v.mission.store.replace(M.MAV_MISSION_TYPE_RALLY, items)


@pytest.mark.parametrize(
    ("rally", "boat", "expected"),
    [([], (200.0, 0.0), (0.0, 0.0)),                         # no rally points: home
     ([(180.0, 30.0), (-50.0, 0.0)], (200.0, 0.0), (180.0, 30.0)),  # the nearest rally point
     ([(400.0, 0.0)], (100.0, 0.0), (0.0, 0.0))],             # home is nearer than the rally
)
def test_rtl_goes_to_home_or_the_nearest_rally_point(cfg, tmp_path, rally, boat, expected):
    """RTL's destination is home or the stored rally point nearest the boat, whichever is nearer
    (ArduPilot Rover with RALLY_INCL_HOME = 1), chosen when RTL is entered: the boat moving on
    does not change it, nor does a rally plan uploaded during RTL."""
    v = make_vehicle(cfg, tmp_path)
    _store_rally(v, rally)
    v.step(0.0, _state(0.0), health=_ok(0.0))
    _arm(v)  # home: where the boat is armed, the origin
    v.step(0.5, _state(0.5, *boat), health=_ok(0.5))
    assert v.set_mode(Mode.RTL) is None
    req = v.nav_request(0.5)
    assert req.kind.value == "goto"
    assert (req.x_m, req.y_m) == pytest.approx(expected, abs=0.02)  # 1e-7° on the wire
    v.step(1.0, _state(1.0, boat[0] - 90.0, 0.0), health=_ok(1.0))  # nearer home now
    _store_rally(v, [(boat[0] - 90.0, 1.0)])
    req = v.nav_request(1.0)
    assert (req.x_m, req.y_m) == pytest.approx(expected, abs=0.02)  # 1e-7° on the wire


def test_rtl_on_gcs_loss_takes_the_nearest_rally_point(cfg, tmp_path):
    """The GCS failsafe's RTL (FS_GCS_ACTION 1) goes the same way."""
    v = make_vehicle(cfg, tmp_path, gcs_action=1)
    _store_rally(v, [(150.0, 20.0), (-100.0, 0.0)])
    v.step(0.0, _state(0.0), health=_ok(0.0))
    _arm(v)  # home at the origin
    v.step(0.5, _state(0.5, 160.0, 0.0), health=_ok(0.5))
    assert v.set_mode(Mode.GUIDED) is None
    v.last_gcs_heartbeat_s = 1.0  # a station was heard (dispatch sets this on its HEARTBEAT)
    t = 1.0
    while v.mode is Mode.GUIDED and t < 10.0:
        t += 0.1
        v.step(t, _state(t, 160.0, 0.0), health=_ok(t))
    assert v.mode is Mode.RTL, v.mode
    req = v.nav_request(t)
    assert (req.x_m, req.y_m) == pytest.approx((150.0, 20.0), abs=0.02)


# ------------------------------------------------------------------------------ off track
def _track_cfg(cfg, **kw):
    return _cfg_with(cfg, **{"track_limit_m": 10.0, "track_delay_s": 2.0, **kw}).vehicle.failsafe


def test_track_condition_needs_the_limit_exceeded_for_its_delay_while_armed(cfg):
    fs, f = Failsafes(), _track_cfg(cfg)
    assert fs.evaluate(f, inputs(0.0, cross_track_m=9.9)) == []
    assert fs.evaluate(f, inputs(1.0, cross_track_m=-12.0)) == [] and fs["track"].pending
    (tr,) = fs.evaluate(f, inputs(3.0, cross_track_m=-12.5))
    assert tr.name == "track" and tr.active
    assert tr.reason == "12.5 m port of the planned track (limit 10 m)"  # when it sounds
    # back within the limit: cleared only after TRACK_CLEAR_S (5 s) of it, so a swing back
    # out in between is no new alarm
    assert fs.evaluate(f, inputs(4.0, cross_track_m=8.0)) == []
    assert fs.evaluate(f, inputs(6.0, cross_track_m=11.0)) == []
    assert fs.evaluate(f, inputs(7.0, cross_track_m=3.0)) == []
    (tr,) = fs.evaluate(f, inputs(12.0, cross_track_m=3.0))
    assert not tr.active
    # not sailing a plan (None), or disarmed: no alarm, however far off
    fs2 = Failsafes()
    for t in (0.0, 5.0):
        assert fs2.evaluate(f, inputs(t, cross_track_m=None)) == []
        assert fs2.evaluate(f, inputs(t + 1, armed=False, cross_track_m=50.0)) == []
    assert not fs2["track"].pending
    # a limit of 0 turns it off
    fs3, off = Failsafes(), _track_cfg(cfg, track_limit_m=0.0)
    assert fs3.evaluate(off, inputs(0.0, cross_track_m=500.0)) == []
    assert fs3.evaluate(off, inputs(10.0, cross_track_m=500.0)) == []


def test_track_alarm_clears_at_once_when_the_boat_stops_sailing_a_plan(cfg):
    fs, f = Failsafes(), _track_cfg(cfg, track_delay_s=0.0)
    (tr,) = fs.evaluate(f, inputs(0.0, cross_track_m=20.0))
    assert tr.active
    (tr,) = fs.evaluate(f, inputs(0.1, cross_track_m=None))  # e.g. switched to LOITER
    assert not tr.active


def _nav(t: float, xt: float | None):
    from autopilot.waypoint_nav import NavStatus

    return NavStatus(t, 0.0, 0.0, 100.0, 0.0 if xt is None else xt, 2.0, 0.0, xt)


@pytest.mark.parametrize(("action", "mode", "done"), [
    (FailsafeAction.REPORT, Mode.AUTO, "reported only"),
    (FailsafeAction.HOLD, Mode.HOLD, "HOLD"),
    (FailsafeAction.LOITER, Mode.LOITER, "LOITER")])
def test_off_track_in_auto_is_announced_and_takes_its_action(cfg, tmp_path, action, mode, done):
    v = make_vehicle(cfg, tmp_path, track_limit_m=10.0, track_delay_s=1.0,
                     track_action=int(action))
    v.step(0.0, _state(0.0), health=_ok(0.0))
    _arm(v)
    v.mode = Mode.AUTO  # the mode alone: no mission is needed to watch the track
    out = v.step(1.0, _state(1.0), nav_status=_nav(1.0, 14.0), health=_ok(1.0))
    assert "Track failsafe" not in _texts(out)
    out = v.step(2.0, _state(2.0), nav_status=_nav(2.0, 14.5), health=_ok(2.0))
    assert "Track failsafe: 14.5 m starboard of the planned track (limit 10 m)" in _texts(out)
    assert v.mode is mode and v.armed
    ev = [e for e in v.failsafes.events if e.name == "track"][-1]
    assert ev.active and ev.action == done
    assert v.heartbeat().system_status == M.MAV_STATE_CRITICAL


def test_off_track_is_not_watched_in_loiter_or_on_a_stale_status(cfg, tmp_path):
    v = make_vehicle(cfg, tmp_path, track_limit_m=10.0, track_delay_s=0.0, track_action=2)
    v.step(0.0, _state(0.0), health=_ok(0.0))
    _arm(v)
    assert v.set_mode(Mode.LOITER) is None
    out = v.step(1.0, _state(1.0), nav_status=_nav(1.0, 30.0), health=_ok(1.0))
    assert "Track failsafe" not in _texts(out) and v.mode is Mode.LOITER
    v.mode = Mode.AUTO
    # the controller's last status is 2 s old (it has not reported since): not the track now
    out = v.step(3.0, _state(3.0), health=_ok(3.0))
    assert "Track failsafe" not in _texts(out) and v.mode is Mode.AUTO
    # a status that sails no path (holding a waypoint's hold time): nothing either
    out = v.step(3.1, _state(3.1), nav_status=_nav(3.1, None), health=_ok(3.1))
    assert "Track failsafe" not in _texts(out) and v.mode is Mode.AUTO
    out = v.step(3.2, _state(3.2), nav_status=_nav(3.2, -30.0), health=_ok(3.2))
    assert "Track failsafe: 30.0 m port" in _texts(out) and v.mode is Mode.HOLD


def test_track_parameters_are_mavlink_parameters_with_their_allowed_actions(cfg):
    from autopilot.vehicle.param_table import ParamTable, explorer_source

    t = ParamTable([explorer_source(cfg)])
    assert t.get("FS_XTRACK_M") == cfg.vehicle.failsafe.track_limit_m
    assert t.apply("FS_XTRACK_M", 40.0) is None and t.get("FS_XTRACK_M") == 40.0
    assert t.apply("FS_XTRACK_TIME", 3.0) is None
    why = t.apply("FS_XTRACK_ACT", 1.0)  # RTL: not for this one
    assert why is not None and "allowed: 0 = report only, 2 = HOLD, 6 = LOITER" in why
    why = t.apply("FS_XTRACK_M", -1.0)
    assert why == "FS_XTRACK_M: Input should be greater than or equal to 0 (got -1.0)"
    why = t.apply("FS_XTRACK_TIME", 90.0)  # beyond its 60 s
    assert why is not None and why.startswith("FS_XTRACK_TIME:") and "60" in why
    assert "(got 90.0)" in why
    assert t.get("FS_XTRACK_M") == 40.0 and t.get("FS_XTRACK_TIME") == 3.0  # kept


def test_a_config_without_the_track_keys_has_the_alarm_off_and_bad_ones_are_named(cfg):
    from pydantic import ValidationError

    from autopilot.vehicle_config import FailsafeConfig

    raw = cfg.vehicle.failsafe.model_dump()
    assert raw["track_limit_m"] == 25.0 and raw["track_action"] == 0  # the shipped config
    old = {k: v for k, v in raw.items() if not k.startswith("track_")}
    f = FailsafeConfig.model_validate(old)
    assert f.track_limit_m == 0.0  # written before the alarm existed: off
    fs = Failsafes()
    assert fs.evaluate(f, inputs(0.0, cross_track_m=900.0)) == []
    with pytest.raises(ValidationError, match="allowed: 0 = report only, 2 = HOLD, 6 = LOITER"):
        FailsafeConfig.model_validate({**raw, "track_action": 1})
    with pytest.raises(ValidationError, match="track_limit_m"):
        FailsafeConfig.model_validate({**raw, "track_limit_m": -5.0})
