"""Transport-free pieces of the vehicle: geodesy, stream scheduling, waypoint navigation, and the
Vehicle state machine driven directly (time passed in, no sockets)."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import all as M

from autopilot.messages import VesselState
from autopilot.vehicle.commands import COMMANDS
from autopilot.vehicle.geo import GeoOrigin, geodesic_distance_m
from autopilot.vehicle.mission_glue import MissionGlue, make_mission_protocol
from autopilot.vehicle.signing import SigningPolicy, is_read_only
from autopilot.vehicle.telemetry import StreamScheduler, servo_pwm
from autopilot.vehicle.vehicle import Vehicle
from autopilot.waypoint_nav import NavKind, NavRequest, WaypointNav, los_geometry
from drivers.mavlink_signing import SignatureStatus

_E = M.MAVLink(None)


# ------------------------------------------------------------------------------ geo
@pytest.mark.parametrize("lat0", [0.0, 31.2, -45.0, 60.0, 80.0])
def test_ned_geodetic_roundtrip_and_accuracy(lat0):
    o = GeoOrigin(lat0, 120.2)
    for x, y in [(0.0, 0.0), (1000.0, 0.0), (0.0, 1000.0), (-3000.0, 4000.0), (5000.0, -5000.0)]:
        lat, lon = o.to_geodetic(x, y)
        x2, y2 = o.to_ned(lat, lon)
        assert x2 == pytest.approx(x, abs=1e-6) and y2 == pytest.approx(y, abs=1e-6)
        d = math.hypot(x, y)
        if d > 0:
            # Against the WGS-84 geodesic: the tangent plane is (r/R)^2/2 short, < 1e-6 at 7 km.
            assert geodesic_distance_m(lat0, 120.2, lat, lon) == pytest.approx(d, rel=1e-6)


def test_geo_origin_checks_and_dateline():
    with pytest.raises(ValueError, match="latitude"):
        GeoOrigin(89.5, 0.0)
    with pytest.raises(ValueError, match="longitude"):
        GeoOrigin(0.0, math.nan)
    o = GeoOrigin(0.0, 179.999)
    lat, lon = o.to_geodetic(0.0, 500.0)  # crosses the antimeridian
    assert lon < -179.99
    assert o.to_ned(lat, lon)[1] == pytest.approx(500.0, abs=1e-6)
    # One degree of latitude at the equator on WGS-84 is 110 574 m.
    assert GeoOrigin(0.0, 0.0).to_ned(0.5, 0.0)[0] == pytest.approx(110_574 / 2, rel=2e-4)


# ------------------------------------------------------------------------------ streams
def test_scheduler_rates_and_interval_changes(cfg):
    s = StreamScheduler(cfg.vehicle.telemetry)
    sent: dict[int, int] = {}
    t = 0.0
    while t < 10.0 - 1e-9:
        for mid in s.due(t):
            sent[mid] = sent.get(mid, 0) + 1
        t += 0.02
    assert sent[M.MAVLINK_MSG_ID_HEARTBEAT] == 10  # 1 Hz
    assert sent[M.MAVLINK_MSG_ID_ATTITUDE] == 100  # 10 Hz
    assert sent[M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] == 50
    assert sent[M.MAVLINK_MSG_ID_HOME_POSITION] == 1  # 0.1 Hz
    assert M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS not in sent  # on request only
    assert s.set_interval_us(M.MAVLINK_MSG_ID_ATTITUDE, 500_000)
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == 0.5
    assert s.set_interval_us(M.MAVLINK_MSG_ID_ATTITUDE, 1)  # clamped to the loop rate
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == 0.02
    assert s.set_interval_us(M.MAVLINK_MSG_ID_ATTITUDE, 0)  # back to the default
    assert s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(0.1)
    assert not s.set_interval_us(M.MAVLINK_MSG_ID_HIL_STATE, 1000)
    assert not s.set_interval_us(M.MAVLINK_MSG_ID_ATTITUDE, math.nan)


def test_servo_pwm_mapping():
    assert servo_pwm(0.0, 6500, 5000) == 1500
    assert servo_pwm(6500, 6500, 5000) == 1900
    assert servo_pwm(-5000, 6500, 5000) == 1100
    assert servo_pwm(-2500, 6500, 5000) == 1300
    assert servo_pwm(1e9, 6500, 5000) == 1900


# ------------------------------------------------------------------------------ navigation
def test_los_geometry_signs():
    # Path north along y = 0; boat 10 m to starboard (east): steer back to port (ψ_d < 0).
    psi_d, bearing, dist, xte = los_geometry(0.0, 10.0, (100.0, 0.0), (-100.0, 0.0), 20.0)
    assert xte == pytest.approx(10.0)
    assert psi_d == pytest.approx(-math.atan(10 / 20))
    assert dist == pytest.approx(math.hypot(100, 10))
    # Within the look-ahead: point straight at the target.
    psi_d, bearing, _, _ = los_geometry(95.0, 3.0, (100.0, 0.0), (-100.0, 0.0), 20.0)
    assert psi_d == bearing == pytest.approx(math.atan2(-3.0, 5.0))


def test_waypoint_nav_outputs_respect_limits_and_signs(cfg):
    nav = WaypointNav(cfg)
    s = VesselState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    req = NavRequest(0.0, NavKind.GOTO, 0.0, 500.0, speed_m_s=3.0)  # due east: turn starboard
    lim = cfg.limits
    prev_u = prev_r = 0.0
    for k in range(200):
        w, st = nav.update(k * 0.02, s, req, 0.02)
        assert lim.tau_u_min_N <= w.tau_u_N <= lim.tau_u_max_N
        assert abs(w.tau_r_Nm) <= lim.tau_r_max_Nm
        assert abs(w.tau_u_N - prev_u) <= lim.tau_u_rate_N_s * 0.02 + 1e-6
        assert abs(w.tau_r_Nm - prev_r) <= lim.tau_r_rate_Nm_s * 0.02 + 1e-6
        prev_u, prev_r = w.tau_u_N, w.tau_r_Nm
    assert w.tau_r_Nm > 0  # clockwise (to starboard)
    assert st.desired_heading_rad == pytest.approx(math.pi / 2)
    # 90° off heading is beyond the 45° slowdown: speed demand drops to cos(90°) → 0.
    assert st.desired_speed_m_s == pytest.approx(0.0, abs=1e-9)
    w, _ = nav.update(5.0, s, NavRequest(5.0, NavKind.STOP), 0.02)
    assert (w.tau_u_N, w.tau_r_Nm) == (0.0, 0.0)


def test_waypoint_nav_reaches_a_point_in_the_plant(cfg):
    """Closed loop on the plant (calm water): the boat gets within 5 m of a point 150 m away."""
    from autopilot.allocation import Allocator, ThrusterGeometry
    from autopilot.messages import ActuatorCommand
    from sitl.plant import Plant

    plant = Plant(cfg, env_enabled=False)
    alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
    cmd = ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0)
    nav = WaypointNav(cfg)
    target = (100.0, 110.0)
    best = math.inf
    for k in range(1200):  # 120 s
        s = plant.state
        req = NavRequest(s.t_s, NavKind.GOTO, *target, speed_m_s=3.0, stop_at_target=True)
        w, st = nav.update(s.t_s, s, req, 0.1)
        cmd = alloc.allocate(s.t_s, w.tau_u_N, w.tau_r_Nm, cmd, 0.1).command
        plant.step(cmd, 0.1)
        best = min(best, st.distance_m)
        if k > 0 and st.distance_m < 5.0:
            break
    assert best < 5.0, f"closest approach {best:.1f} m"


# ------------------------------------------------------------------------------ vehicle
@pytest.fixture()
def veh(cfg, tmp_path):
    holder: list[Vehicle] = []
    proto = make_mission_protocol(tmp_path, cfg.vehicle)
    glue = MissionGlue(proto, GeoOrigin(31.2, 120.2), lambda: holder[0].speed_m_s)
    v = Vehicle(cfg, mission=glue)
    holder.append(v)
    return v


def _state(t: float, x: float = 0.0, y: float = 0.0) -> VesselState:
    return VesselState(t, x, y, 0.0, 0.0, 0.0, 0.0)


def _cmd(cmd: int, *p: float):
    pp = list(p) + [0.0] * (7 - len(p))
    m = _E.command_long_encode(1, 1, cmd, 0, *pp)
    m._header.srcSystem, m._header.srcComponent = 255, 190
    return m


def _gcs_hb():
    m = _E.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    m._header.srcSystem, m._header.srcComponent = 255, 190
    return m


def _texts(msgs) -> str:
    return " | ".join(m.text for m in msgs if m.get_type() == "STATUSTEXT")


def test_gcs_failsafe_holds_in_guided_but_auto_continues(veh):
    veh.step(0.0, _state(0.0))
    veh.handle(0.0, _gcs_hb())
    assert veh.handle(0.0, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))[0].result == 0
    assert veh.set_mode(type(veh.mode).GUIDED) is None
    out = veh.step(4.0, _state(4.0))
    assert not veh.failsafe_active
    out = veh.step(5.5, _state(5.5))  # 5 s timeout passed
    assert veh.failsafe_active and veh.mode.name == "HOLD"
    assert "GCS failsafe" in _texts(out)
    assert veh.heartbeat().system_status == M.MAV_STATE_CRITICAL
    veh.handle(6.0, _gcs_hb())
    out = veh.step(6.0, _state(6.0))
    assert not veh.failsafe_active and "cleared" in _texts(out)


def _from_gcs(m):
    m._header.srcSystem, m._header.srcComponent = 255, 190
    return m


def _upload(veh, items) -> int:
    """A whole mission upload through Vehicle.handle; the final MISSION_ACK's type."""
    from mission.items import item_to_message

    out = veh.handle(0.0, _from_gcs(_E.mission_count_encode(1, 1, len(items), 0)))
    for _ in range(len(items) + 1):
        acks = [m for m in out if m.get_type() == "MISSION_ACK"]
        if acks:
            return acks[-1].type
        req = [m for m in out if m.get_type() == "MISSION_REQUEST_INT"][-1]
        out = veh.handle(0.0, _from_gcs(item_to_message(items[req.seq], 1, 1)))
    raise AssertionError("upload did not finish")


def _vehicle_with_failsafe_action(cfg, tmp_path, action: int) -> Vehicle:
    fs = cfg.vehicle.failsafe.model_copy(update={"gcs_action": action})
    cfg = cfg.model_copy(update={"vehicle": cfg.vehicle.model_copy(update={"failsafe": fs})})
    holder: list[Vehicle] = []
    proto = make_mission_protocol(tmp_path, cfg.vehicle)
    glue = MissionGlue(proto, GeoOrigin(31.2, 120.2), lambda: holder[0].speed_m_s)
    v = Vehicle(cfg, mission=glue)
    holder.append(v)
    return v


@pytest.mark.parametrize("mode", ["MANUAL", "GUIDED", "LOITER"])
@pytest.mark.parametrize(("action", "expected"), [(2, "HOLD"), (1, "RTL")])
def test_gcs_failsafe_action_from_each_mode(cfg, tmp_path, mode, action, expected):
    """FS_GCS_ACTION 2 → HOLD, 1 → RTL (ArduPilot's FS_ACTION numbers), from every mode it
    applies to; RTL then steers home and stops there. Not before the timeout (5 s), and only
    once."""
    veh = _vehicle_with_failsafe_action(cfg, tmp_path, action)
    veh.step(0.0, _state(0.0, 40.0, -30.0))
    veh.handle(0.0, _gcs_hb())
    assert veh.handle(0.0, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))[0].result == 0
    # home is where the boat was armed: move it so RTL has somewhere to go
    veh.handle(0.0, _cmd(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 31.2, 120.2, 0))
    assert veh.set_mode(getattr(type(veh.mode), mode)) is None
    veh.step(4.9, _state(4.9, 40.0, -30.0))
    assert not veh.failsafe_active and veh.mode.name == mode
    out = veh.step(5.1, _state(5.1, 40.0, -30.0))
    assert veh.failsafe_active and veh.mode.name == expected
    assert f"Mode {expected} (GCS failsafe)" in _texts(out)
    req = veh.nav_request(5.1)
    if expected == "RTL":
        assert req.kind is NavKind.GOTO and req.stop_at_target
        assert (req.x_m, req.y_m) == pytest.approx((0.0, 0.0), abs=1e-6)  # home
    else:
        assert req.kind is NavKind.STOP
    assert veh.handle(5.2, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 0))[0].result == 0
    assert "Arm: GCS failsafe active" in _texts(
        veh.handle(5.3, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    )


@pytest.mark.parametrize(("action", "expected"), [(2, "HOLD"), (1, "RTL")])
def test_gcs_failsafe_in_auto_takes_its_action(cfg, tmp_path, action, expected):
    """In AUTO too (issue 10; ArduPilot's FS_GCS_ENABLE = 1): the failsafe fires after its
    timeout (CRITICAL notice, system status CRITICAL) and the boat leaves the mission for the
    configured action, still armed; the mission is paused, not lost."""
    from tests.mission_helpers import sample_mission

    veh = _vehicle_with_failsafe_action(cfg, tmp_path, action)
    veh.step(0.0, _state(0.0, 20.0, 10.0))
    assert _upload(veh, sample_mission(3, lat0=31.2, lon0=120.2)) == M.MAV_MISSION_ACCEPTED
    veh.handle(0.0, _gcs_hb())
    assert veh.handle(0.0, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))[0].result == 0
    veh.handle(0.0, _cmd(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 31.2, 120.2, 0))
    assert veh.handle(0.0, _cmd(M.MAV_CMD_MISSION_START, 0, 0))[0].result == 0
    assert veh.mode.name == "AUTO"
    assert veh.nav_request(0.0).kind is NavKind.GOTO
    veh.step(4.9, _state(4.9, 20.0, 10.0))
    assert veh.mode.name == "AUTO" and not veh.failsafe_active
    out = veh.step(5.1, _state(5.1, 20.0, 10.0))
    assert veh.failsafe_active and "GCS failsafe: no heartbeat" in _texts(out)
    assert f"Mode {expected} (GCS failsafe)" in _texts(out)
    assert veh.heartbeat().system_status == M.MAV_STATE_CRITICAL
    assert veh.mode.name == expected and veh.armed
    req = veh.nav_request(5.1)
    if expected == "RTL":
        assert req.kind is NavKind.GOTO and (req.x_m, req.y_m) == pytest.approx((0.0, 0.0),
                                                                                abs=1e-6)
    else:
        assert req.kind is NavKind.STOP
    ev = [e for e in veh.failsafes.events if e.name == "gcs"]
    assert ev[-1].active and ev[-1].action == expected and ev[-1].mode == expected


def test_unsigned_heartbeat_does_not_feed_the_failsafe_when_signing(veh):
    veh.signing = SigningPolicy(enabled=True)
    veh.step(0.0, _state(0.0))
    veh.handle(0.0, _gcs_hb(), signature=SignatureStatus.GOOD)
    veh.handle(4.0, _gcs_hb(), signature=SignatureStatus.UNSIGNED)  # spoofed keep-alive
    veh.step(5.5, _state(5.5))
    assert veh.failsafe_active


def test_signing_rejections_are_reported_rate_limited(veh):
    veh.signing = SigningPolicy(enabled=True)
    veh.step(0.0, _state(0.0))
    for t in (0.1, 0.2, 0.3):
        assert veh.handle(t, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), link="a") == []
    assert veh.signing.rejected["a"]["unsigned"] == 3
    assert "rejected 3" in _texts(veh.step(0.4, _state(0.4)))
    veh.handle(0.5, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), signature=SignatureStatus.REPLAY)
    assert "rejected" not in _texts(veh.step(1.0, _state(1.0)))  # within 5 s: quiet
    assert "rejected 1" in _texts(veh.step(5.5, _state(5.5)))
    assert not veh.armed


def _setup_signing(key: bytes):
    m = _E.setup_signing_encode(1, 1, list(key), 0)
    m._header.srcSystem, m._header.srcComponent = 255, 190
    return m


def _signing_vehicle(cfg, tmp_path) -> tuple[Vehicle, list[bytes]]:
    """A vehicle that records the keys it is given by SETUP_SIGNING, stepped once."""
    holder: list[Vehicle] = []
    keys: list[bytes] = []
    proto = make_mission_protocol(tmp_path, cfg.vehicle)
    glue = MissionGlue(proto, GeoOrigin(31.2, 120.2), lambda: holder[0].speed_m_s)
    v = Vehicle(cfg, mission=glue, on_setup_signing=lambda k, ts: keys.append(k))
    holder.append(v)
    v.step(0.0, _state(0.0))
    return v, keys


@pytest.mark.parametrize("source,loopback,accepted", [
    ("loopback", True, True), ("loopback", False, False),
    ("any", False, True), ("none", True, False),
])
def test_unsigned_setup_signing_only_from_where_the_config_allows(cfg, tmp_path, source,
                                                                  loopback, accepted):
    """With signing off a SETUP_SIGNING is unsigned: by default only a station on this host may
    set a key; from a remote link (a radio, the network) it is refused with a STATUSTEXT that
    says why, and no key is set — else anyone in range could lock the owner out."""
    sig = cfg.vehicle.signing.model_copy(update={"unsigned_setup_signing_from": source})
    vcfg = cfg.vehicle.model_copy(update={"signing": sig})
    cfg2 = cfg.model_copy(update={"vehicle": vcfg})
    v, keys = _signing_vehicle(cfg2, tmp_path)
    out = _texts(v.handle(0.1, _setup_signing(bytes(range(32))), loopback=loopback))
    if accepted:
        assert keys == [bytes(range(32))] and v.signing.enabled
        assert "Signing key set" in out
    else:
        assert keys == [] and not v.signing.enabled
        why = "unsigned not allowed" if source == "none" else "unsigned, remote link"
        assert out == f"SETUP_SIGNING refused: {why}"  # one STATUSTEXT, ≤ 50 characters


def test_setup_signing_is_refused_while_armed(cfg, tmp_path):
    v, keys = _signing_vehicle(cfg, tmp_path)
    v.handle(0.05, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), loopback=True)
    assert v.armed
    out = _texts(v.handle(0.1, _setup_signing(bytes(range(32))), loopback=True))
    assert out == "SETUP_SIGNING refused: armed" and keys == [] and not v.signing.enabled


def test_unsigned_setup_signing_source_is_checked_config(tmp_path):
    from pathlib import Path

    from autopilot.config import DEFAULT_CONFIG_PATH, ConfigError, load_config

    bad = tmp_path / "e.yaml"
    bad.write_text(Path(DEFAULT_CONFIG_PATH).read_text().replace(
        "unsigned_setup_signing_from: loopback", "unsigned_setup_signing_from: anywhere"))
    with pytest.raises(ConfigError, match="unsigned_setup_signing_from"):
        load_config(bad)


def test_read_only_whitelist():
    assert is_read_only(_cmd(M.MAV_CMD_REQUEST_MESSAGE, 148))
    assert not is_read_only(_cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 1000))
    assert not is_read_only(_cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    assert is_read_only(_gcs_hb())
    assert not is_read_only(_E.setup_signing_encode(1, 1, [1] * 32, 0))
    assert not is_read_only(_E.mission_clear_all_encode(1, 1, 0))


def test_manual_mode_from_rc_override_and_timeout(veh):
    veh.step(0.0, _state(0.0))
    veh.handle(0.0, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    veh.set_mode(type(veh.mode).MANUAL)
    rc = _E.rc_channels_override_encode(1, 1, 1700, 0, 1900, 0, 0, 0, 0, 0)
    rc._header.srcSystem = 255
    veh.handle(0.1, rc)
    req = veh.nav_request(0.2)
    assert req.kind is NavKind.MANUAL
    assert req.throttle == pytest.approx(1.0) and req.steering == pytest.approx(0.5)
    assert veh.nav_request(1.5).kind is NavKind.STOP  # input older than 1 s
    mc = _E.manual_control_encode(1, -500, 0, 0, 250, 0)
    veh.handle(2.0, mc)
    req = veh.nav_request(2.0)
    assert req.throttle == pytest.approx(-0.5) and req.steering == pytest.approx(0.25)


def test_disarmed_or_hold_means_stop_and_guided_goto(veh):
    veh.step(0.0, _state(0.0))
    assert veh.nav_request(0.0).kind is NavKind.STOP
    veh.handle(0.0, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    assert veh.nav_request(0.0).kind is NavKind.STOP  # HOLD
    ack = veh.handle(0.1, _cmd(M.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, 31.201, 120.2, 0))
    assert ack[0].result == M.MAV_RESULT_ACCEPTED and veh.mode.name == "GUIDED"
    req = veh.nav_request(0.1)
    assert req.kind is NavKind.GOTO and req.x_m == pytest.approx(110.9, abs=0.5)
    # Arrived: keep station there.
    veh.step(50.0, _state(50.0, req.x_m - 1.0, 0.0))
    assert veh.nav_request(50.0).kind is NavKind.LOITER
    # Home is where the boat was armed.
    assert veh.home.lat_deg == pytest.approx(31.2)


_floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    cmd=st.sampled_from([*sorted(COMMANDS), 0, 1, 31999, 65535]),
    params=st.lists(_floats, min_size=7, max_size=7),
    as_int=st.booleans(),
    frame=st.sampled_from([0, 2, 3, 5, 6, 99]),
)
def test_any_command_gets_exactly_one_ack_and_never_raises(veh, cmd, params, as_int, frame):
    veh.step(0.0, _state(0.0))
    if as_int:
        def toint(v):
            return 0 if not math.isfinite(v) else max(-(2**31), min(2**31 - 1, int(v * 1e7)))

        m = _E.command_int_encode(1, 1, frame, cmd, 0, 0, *params[:4], toint(params[4]),
                                  toint(params[5]), params[6])
    else:
        m = _E.command_long_encode(1, 1, cmd, 0, *params)
    m._header.srcSystem, m._header.srcComponent = 255, 190
    out = veh.handle(0.1, m)
    acks = [o for o in out if o.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].command == cmd
    assert acks[0].result in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED,
                              M.MAV_RESULT_UNSUPPORTED)
    if cmd not in COMMANDS:
        assert acks[0].result == M.MAV_RESULT_UNSUPPORTED
    veh.step(0.2, _state(0.2))  # and the vehicle still steps


# ------------------------------------------------------------------------------ telemetry budget
def _tel_cfg(raw_cfg, **changes):
    from autopilot.config import ExplorerConfig

    raw_cfg["vehicle"]["telemetry"].update(changes)
    return ExplorerConfig.model_validate(raw_cfg)


@pytest.mark.parametrize(
    ("changes", "phrase"),
    [
        ({"link_budget_bytes_s": 1000.0}, "need 1331 B/s per link"),  # defaults need 1331 B/s
        ({"attitude_hz": 50.0, "link_budget_bytes_s": 1500.0}, "more than link_budget_bytes_s"),
        ({"link_budget_bytes_s": 0.0}, "greater than or equal to 100"),
        ({"link_budget_bytes_s": float("nan")}, "finite number"),
    ],
)
def test_telemetry_budget_is_validated_in_the_config(raw_cfg, tmp_path, changes, phrase):
    import yaml

    from autopilot.config import ConfigError, load_config

    raw_cfg["vehicle"]["telemetry"].update(changes)
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(raw_cfg))
    with pytest.raises(ConfigError) as info:
        load_config(p)
    msg = str(info.value)
    assert "vehicle.telemetry" in msg and phrase in msg, msg


def test_no_request_can_push_the_streams_over_the_link_budget(raw_cfg):
    """1000 seeded random SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM-style requests (intervals
    from 1 µs to 10 s, stops, defaults) against a 3000 B/s budget: the load never exceeds it;
    an over-budget interval is refused with the reason; within budget it is accepted."""
    import numpy as np

    from autopilot.vehicle.telemetry import STREAMS

    cfg = _tel_cfg(raw_cfg, link_budget_bytes_s=3000.0)
    s = StreamScheduler(cfg.vehicle.telemetry)
    assert s.load_bytes_s() == pytest.approx(1331.2)
    assert not s.set_interval_us(M.MAVLINK_MSG_ID_ATTITUDE, 20_000) or s.load_bytes_s() <= 3000
    ok = s.set_interval_us(M.MAVLINK_MSG_ID_ATTITUDE, 50_000)  # 20 Hz: +400 B/s, fits
    assert ok and s.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(0.05)
    for mid in STREAMS:
        s.set_interval_us(mid, 20_000)  # everything at 50 Hz: must stop at the budget
    assert s.load_bytes_s() <= 3000.0
    refused = not s.set_interval_us(M.MAVLINK_MSG_ID_SYS_STATUS, 20_000)
    assert refused and "over the telemetry budget of 3000 B/s" in s.refusal
    rng = np.random.default_rng(5)
    ids = [*STREAMS, M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_CURRENT_MODE]
    for _ in range(1000):
        mid = ids[int(rng.integers(len(ids)))]
        if rng.random() < 0.5:
            s.set_interval_us(mid, float(rng.choice([-1, 0, 1, 10**rng.uniform(0, 7)])))
        else:
            s.set_rate_hz(mid, float(rng.choice([0.0, 50.0, 1000.0, rng.uniform(0, 60)])))
        assert s.load_bytes_s() <= 3000.0 + 1e-6


def test_vehicle_refuses_an_interval_over_the_budget_and_says_why(veh):
    veh.step(0.0, _state(0.0))
    for mid in (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_VFR_HUD,
                M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT):
        out = veh.handle(0.1, _cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 20_000))
    assert out[0].result == M.MAV_RESULT_DENIED
    assert "telemetry budget" in _texts(out)
    assert veh.streams.load_bytes_s() <= veh.vcfg.telemetry.link_budget_bytes_s
    rds = _from_gcs(_E.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_ALL, 50, 1))
    veh.handle(0.2, rds)
    assert veh.streams.load_bytes_s() <= veh.vcfg.telemetry.link_budget_bytes_s


@pytest.mark.parametrize("mode", ["LOITER", "GUIDED"])
def test_loiter_and_guided_entered_under_way_hold_the_stopping_point(cfg, tmp_path, mode):
    """LOITER (and GUIDED before a target) entered by a mode change hold where the boat stops
    braking at navigation.stop_decel_m_s2 (ATC_DECEL_MAX) down to stop_min_speed_m_s,
    (|V|² − v₀²)/(2 a) ahead along its course over ground, as ArduPilot Rover's Loiter does;
    slower than v₀ (a drift), where it is. Before, they held where the mode changed, and a boat
    under way turned round and came back (held 48–78 m from it)."""
    veh = _vehicle_with_failsafe_action(cfg, tmp_path, 2)
    a, v0 = cfg.vehicle.navigation.stop_decel_m_s2, cfg.vehicle.navigation.stop_min_speed_m_s
    assert (a, v0) == (0.15, 1.0)
    psi, u, v = math.radians(60.0), 3.0, -0.5  # sliding to port, as in a turn
    moving = VesselState(0.0, 40.0, -30.0, psi, u, v, 0.0)
    veh.step(0.0, moving)
    veh.handle(0.0, _gcs_hb())
    assert veh.handle(0.0, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))[0].result == 0
    assert veh.set_mode(getattr(type(veh.mode), mode)) is None
    req = veh.nav_request(0.1)
    assert req.kind is NavKind.LOITER
    chi = psi + math.atan2(v, u)
    d = (u * u + v * v - v0 * v0) / (2.0 * a)
    assert req.x_m == pytest.approx(40.0 + d * math.cos(chi), abs=1e-9)
    assert req.y_m == pytest.approx(-30.0 + d * math.sin(chi), abs=1e-9)
    # drifting at 0.9 m/s: where it is
    veh2 = _vehicle_with_failsafe_action(cfg, tmp_path / "b", 2)
    veh2.step(0.0, VesselState(0.0, 40.0, -30.0, psi, 0.0, 0.9, 0.0))
    veh2.handle(0.0, _gcs_hb())
    assert veh2.handle(0.0, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))[0].result == 0
    assert veh2.set_mode(getattr(type(veh2.mode), mode)) is None
    r2 = veh2.nav_request(0.1)
    assert (r2.x_m, r2.y_m) == (40.0, -30.0)


def test_stopping_point_geometry_and_bad_deceleration():
    from autopilot.gnc import stopping_point_ned_m

    assert stopping_point_ned_m(1.0, 2.0, 0.7, 0.0, 0.0, 0.15) == (1.0, 2.0)
    x, y = stopping_point_ned_m(0.0, 0.0, math.pi / 2, 3.0, 0.0, 0.15)  # east at 3 m/s
    assert (x, y) == pytest.approx((0.0, 30.0), abs=1e-9)
    x, y = stopping_point_ned_m(0.0, 0.0, 0.0, 0.0, -2.0, 0.5)  # sliding to port
    assert (x, y) == pytest.approx((0.0, -4.0), abs=1e-9)
    # v₀ = 1 m/s taken off on the spot: 3 m/s → (9 − 1)/(2 · 0.15) m; at or below v₀, here
    x, y = stopping_point_ned_m(0.0, 0.0, math.pi / 2, 3.0, 0.0, 0.15, 1.0)
    assert (x, y) == pytest.approx((0.0, 8.0 / 0.3), abs=1e-9)
    assert stopping_point_ned_m(5.0, 6.0, 0.0, 1.0, 0.0, 0.15, 1.0) == (5.0, 6.0)
    for bad in (0.0, -0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="decel_m_s2 must be a finite number > 0"):
            stopping_point_ned_m(0.0, 0.0, 0.0, 1.0, 0.0, bad)
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="min_speed_m_s must be a finite number >= 0"):
            stopping_point_ned_m(0.0, 0.0, 0.0, 1.0, 0.0, 0.15, bad)


def test_a_stations_inputs_age_on_the_links_clock(veh):
    """Given a links' clock (a plant 10x faster than the station's wall clock), MANUAL_CONTROL
    and the GCS HEARTBEAT age on it: 5 s of simulation time is 0.5 s for the station."""
    veh.step(0.0, _state(0.0), link_t_s=100.0)
    veh.handle(0.0, _gcs_hb(), link_t_s=100.0)
    veh.handle(0.0, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), link_t_s=100.0)
    veh.set_mode(type(veh.mode).MANUAL)
    veh.handle(0.1, _E.manual_control_encode(1, 500, 0, 0, 0, 0), link_t_s=100.01)
    veh.step(5.0, _state(5.0), link_t_s=100.5)  # 5 s on the plant, 0.5 s on the links
    assert veh.nav_request(5.0).kind is NavKind.MANUAL
    veh.step(9.0, _state(9.0), link_t_s=100.9)
    assert not veh.failsafe_active  # 0.9 s without a heartbeat, not 9 s
    veh.step(12.0, _state(12.0), link_t_s=101.2)
    assert veh.nav_request(12.0).kind is NavKind.STOP  # 1.19 s old on the links: stale
    veh.step(60.0, _state(60.0), link_t_s=106.0)
    assert veh.failsafe_active  # 6 s of the station's silence


def test_mission_start_goes_on_with_a_mission_under_way_or_paused(veh):
    """MAV_CMD_MISSION_START as ArduPilot's: a switch to AUTO, which resumes. MAVSDK's
    start_mission sends it (param1 0) right after its own switch to AUTO, so after MAVSDK's
    pause (HOLD) the boat must go on from its current item, not start over; a later item named
    in param1 is started there; a mission not started yet starts at its first item."""
    from tests.mission_helpers import sample_mission

    veh.step(0.0, _state(0.0))
    assert _upload(veh, sample_mission(3, lat0=31.2, lon0=120.2)) == M.MAV_MISSION_ACCEPTED
    veh.handle(0.0, _gcs_hb())
    assert veh.handle(0.0, _cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))[0].result == 0
    seq = veh.mission.sequencer
    start = _cmd(M.MAV_CMD_MISSION_START, 0, 0)
    assert veh.handle(0.0, start)[0].result == 0 and veh.mode.name == "AUTO"
    assert seq.current_seq == 1  # not started before: the first item (seq 0 is home)
    assert seq.set_current(0.1, 2)[0] and seq.current_seq == 2  # under way at item 2
    assert veh.handle(0.2, start)[0].result == 0 and seq.current_seq == 2  # running: goes on
    assert veh.set_mode(type(veh.mode).HOLD) is None  # MAVSDK's pause_mission
    assert veh.set_mode(type(veh.mode).AUTO) is None  # MAVSDK's start_mission: the mode...
    assert veh.handle(0.3, start)[0].result == 0  # ...then MISSION_START 0
    assert seq.current_seq == 2 and veh.mode.name == "AUTO"
    assert veh.set_mode(type(veh.mode).HOLD) is None
    assert veh.handle(0.4, start)[0].result == 0  # from HOLD: AUTO again, item 2 still
    assert seq.current_seq == 2 and veh.mode.name == "AUTO"
    assert veh.handle(0.5, _cmd(M.MAV_CMD_MISSION_START, 3, 0))[0].result == 0
    assert seq.current_seq == 3  # a later item named: started there
