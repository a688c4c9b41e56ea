"""What the vehicle reports: HEARTBEAT, AUTOPILOT_VERSION, HOME_POSITION, modes, SYS_STATUS,
GPS_RAW_INT and the streamed telemetry, built from the vehicle's state.

The per-message encoders of plain values are in :mod:`autopilot.vehicle.telemetry`; this
module picks the values off a :class:`~autopilot.vehicle.vehicle.Vehicle` and says which
message a REQUEST_MESSAGE or a due stream gets (:func:`build_message`).

SYS_STATUS health bits report the parts' own health when the tick passed it in
(:class:`~autopilot.vehicle.interfaces.HealthReport`):

========== ======================= ==================================== =======================
bit        present                 enabled                              healthy
========== ======================= ==================================== =======================
GPS        always                  always                               a fix of 3D or better
                                                                        within the estimator's
                                                                        GNSS timeout
AHRS       always                  always                               the estimator healthy
3D_MAG     always (heading sensor) always                               a heading fused within
                                                                        the heading timeout
MOTORS     always                  armed                                the drives' status OK
GEOFENCE   a fence is uploaded     and FENCE_ENABLE                     not breached
========== ======================= ==================================== =======================

Without a health report (ground truth in-process, a bench without sensors) the sensor bits
follow "a navigation state less than 1 s old" and MOTORS "commands are being computed", as
before. GEOFENCE without a fence uploaded: not present, not enabled, health set (= not
breached, which is true; MAVProxy reads a clear bit as a breach).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import all as mavlink2

from autopilot.vehicle import telemetry as tm
from autopilot.vehicle.interfaces import Message
from autopilot.vehicle.modes import MODE_ORDER, MODE_TO_STANDARD, Mode
from drivers.measurements import GnssFixType

if TYPE_CHECKING:
    from autopilot.vehicle.vehicle import Vehicle

_M = mavlink2.MAVLink(None)
MAV = mavlink2

FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | mavlink2.FIRMWARE_VERSION_TYPE_DEV

SUPPORTED_CAPABILITIES = (
    MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT  # legacy MISSION_ITEM accepted and answered
    | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST  # ints travel cast to float
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE  # stored, transferred and enforced
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY  # stored and transferred, not yet used by RTL
)


# ====================================================================== identity and modes
def base_mode(v: Vehicle) -> int:
    b = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if v.armed:
        b |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
    if v.mode is Mode.MANUAL:
        b |= MAV.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    else:
        b |= MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
    if v.mode in (Mode.AUTO, Mode.GUIDED, Mode.RTL, Mode.LOITER):
        b |= MAV.MAV_MODE_FLAG_GUIDED_ENABLED
    if v.mode is Mode.AUTO:
        b |= MAV.MAV_MODE_FLAG_AUTO_ENABLED
    return b


def system_status(v: Vehicle) -> int:
    if v.failsafe_active:
        return MAV.MAV_STATE_CRITICAL
    return MAV.MAV_STATE_ACTIVE if v.armed else MAV.MAV_STATE_STANDBY


def heartbeat(v: Vehicle) -> Message:
    return _M.heartbeat_encode(
        MAV.MAV_TYPE_SURFACE_BOAT, MAV.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode(v), int(v.mode),
        system_status(v),
    )


def boot_heartbeat(v: Vehicle) -> Message:
    """The heartbeat while the autopilot is still preparing (autopilot/startup_beacon.py):
    as :func:`heartbeat`, with system status MAV_STATE_BOOT."""
    return _M.heartbeat_encode(
        MAV.MAV_TYPE_SURFACE_BOAT, MAV.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode(v), int(v.mode),
        MAV.MAV_STATE_BOOT,
    )


def autopilot_version(v: Vehicle) -> Message:
    return _M.autopilot_version_encode(
        SUPPORTED_CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, bytes(8), bytes(8), bytes(8),
        0, 0, v.uid,
    )


def home_position(v: Vehicle) -> Message:
    x, y = v.home_ned()
    h = v.home
    return _M.home_position_encode(
        round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_m * 1000), x, y, 0.0,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(v.t_boot_s() * 1e6),
    )


def available_modes(index: int = 0) -> list[Message]:
    """AVAILABLE_MODES: all (index 0) or the one at 1-based ``index``."""
    n = len(MODE_ORDER)
    idxs = range(1, n + 1) if index == 0 else [index]
    out = []
    for i in idxs:
        if not 1 <= i <= n:
            continue
        m = MODE_ORDER[i - 1]
        out.append(
            _M.available_modes_encode(
                n, i, MODE_TO_STANDARD.get(m, MAV.MAV_STANDARD_MODE_NON_STANDARD), int(m), 0,
                m.name.encode(),
            )
        )
    return out


def current_mode(v: Vehicle) -> Message:
    std = MODE_TO_STANDARD.get(v.mode, MAV.MAV_STANDARD_MODE_NON_STANDARD)
    return _M.current_mode_encode(std, int(v.mode), int(v.mode))


# ====================================================================== health
def gnss_fresh(v: Vehicle) -> bool:
    """A receiver fix delivered within the estimator's GNSS timeout."""
    h = v.health
    if h is None or h.gnss is None:
        return False
    return v.t_s - h.gnss.t_s <= v.cfg.estimator.health.gnss_timeout_s


def sensor_health_bits(v: Vehicle) -> int:
    gps = MAV.MAV_SYS_STATUS_SENSOR_GPS
    ahrs = MAV.MAV_SYS_STATUS_AHRS
    mag = MAV.MAV_SYS_STATUS_SENSOR_3D_MAG
    motors = MAV.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    h = v.health
    bits = 0
    est = h.estimator if h is not None else None
    if est is None:
        if v.position_valid():
            bits |= gps | ahrs | mag
    else:
        hc = v.cfg.estimator.health
        if est.healthy:
            bits |= ahrs
        if est.time_since_heading_s <= hc.heading_timeout_s:
            bits |= mag
    if h is not None and h.gnss is not None:
        if gnss_fresh(v) and h.gnss.fix_type >= GnssFixType.FIX_3D:
            bits |= gps
    elif est is None and v.position_valid():
        bits |= gps
    if h is not None and h.drives is not None:
        if h.drives.ok:
            bits |= motors
    elif v.actuators is not None:
        bits |= motors
    return bits


def sys_status(v: Vehicle) -> Message:
    gps = MAV.MAV_SYS_STATUS_SENSOR_GPS
    ahrs = MAV.MAV_SYS_STATUS_AHRS
    mag = MAV.MAV_SYS_STATUS_SENSOR_3D_MAG  # heading source
    motors = MAV.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    fence = MAV.MAV_SYS_STATUS_GEOFENCE
    present = gps | ahrs | mag | motors
    enabled = gps | ahrs | mag | (motors if v.armed else 0)
    health = sensor_health_bits(v)
    if v.fence():
        present |= fence
        if v.vcfg.failsafe.fence_enabled:
            enabled |= fence
    if not v.failsafes["fence"].active:
        health |= fence
    return _M.sys_status_encode(present, enabled, health, 0, 65535, -1, -1, 0, 0, 0, 0, 0, 0)


def gps_raw_int(v: Vehicle) -> Message:
    """From the receiver's fix when there is one; else from the state (ground truth)."""
    t = v.t_boot_s()
    h = v.health
    if h is not None and h.gnss is not None:
        return tm.gps_raw_int_from_fix(t, h.gnss, gnss_fresh(v), v.home.alt_m)
    if h is not None and h.estimator is not None:
        # an estimator but no receiver fix yet: nothing to report as a fix
        return tm.gps_raw_int(t, None, None)
    s = v.nav if v.position_valid() else None
    return tm.gps_raw_int(t, s, v.fix() if s is not None else None)


def throttle_pct(v: Vehicle) -> int:
    a = v.actuators
    if a is None:
        return 0
    t = v.cfg.thrusters
    mean = 0.5 * (a.thrust_port_N + a.thrust_stbd_N)
    frac = mean / t.max_forward_thrust_N if mean >= 0 else mean / t.max_reverse_thrust_N
    return round(100 * max(-1.0, min(1.0, frac)))


# ====================================================================== by message id
def build_message(v: Vehicle, msg_id: int, p2: float = 0.0) -> list[Message] | None:
    """The message(s) for REQUEST_MESSAGE / a due stream; ``None`` if we cannot make it."""
    t = v.t_boot_s()
    s = v.nav if v.position_valid() else None
    fix = v.fix() if s is not None else None
    if msg_id == MAV.MAVLINK_MSG_ID_HEARTBEAT:
        return [heartbeat(v)]
    if msg_id == MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        return [autopilot_version(v)]
    if msg_id == MAV.MAVLINK_MSG_ID_HOME_POSITION:
        return [home_position(v)]
    if msg_id == MAV.MAVLINK_MSG_ID_AVAILABLE_MODES:
        idx = int(p2) if math.isfinite(p2) else 0
        return available_modes(idx) or None
    if msg_id == MAV.MAVLINK_MSG_ID_CURRENT_MODE:
        return [current_mode(v)]
    if msg_id == MAV.MAVLINK_MSG_ID_SYS_STATUS:
        return [sys_status(v)]
    if msg_id == MAV.MAVLINK_MSG_ID_GPS_RAW_INT:
        return [gps_raw_int(v)]
    if msg_id == MAV.MAVLINK_MSG_ID_MISSION_CURRENT:
        return [v.mission.mission_current()]
    if msg_id == MAV.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
        th = v.cfg.thrusters
        return [
            tm.servo_output_raw(
                t, v.actuators, th.max_forward_thrust_N, th.max_reverse_thrust_N,
                th.rudder_max_angle_rad,
            )
        ]
    if msg_id == MAV.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
        return [tm.actuator_output_status(t, v.actuators)]
    if msg_id in (
        MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        MAV.MAVLINK_MSG_ID_ATTITUDE,
        MAV.MAVLINK_MSG_ID_VFR_HUD,
        MAV.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
    ):
        if s is None or fix is None:
            return []  # known but nothing to say without a position
        if msg_id == MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return [tm.global_position_int(t, s, fix, v.home.alt_m)]
        if msg_id == MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return [tm.local_position_ned(t, s)]
        if msg_id == MAV.MAVLINK_MSG_ID_ATTITUDE:
            return [tm.attitude(t, s)]
        if msg_id == MAV.MAVLINK_MSG_ID_VFR_HUD:
            return [tm.vfr_hud(s, throttle_pct(v), fix.alt_m)]
        ns = v.nav_status
        if ns is None or not v.mode.moves:
            return [tm.nav_controller_output(s.psi_rad, s.psi_rad, 0.0, 0.0, 0.0)]
        return [
            tm.nav_controller_output(
                ns.desired_heading_rad, ns.target_bearing_rad, ns.distance_m,
                ns.speed_error_m_s, ns.cross_track_m,
            )
        ]
    return None
