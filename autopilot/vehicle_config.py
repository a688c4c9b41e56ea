"""The ``vehicle:`` config section: MAVLink identity, home/origin, navigation, failsafes,
telemetry rates and the signing policy.

Same rules as every section of :mod:`autopilot.config`: every key required, unknown keys
rejected, numbers range-checked. The ``Field`` bounds here are also the ranges the parameter
protocol enforces on PARAM_SET (:mod:`autopilot.vehicle.param_table` reads them), so a value a
ground station may set is exactly a value the YAML may hold.
"""

from __future__ import annotations

import enum
from typing import Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)


class _Section(BaseModel):
    # Same base as autopilot.config._Section (not imported to keep this module importable by
    # autopilot.config without a cycle).
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _rate(**kw):
    return Field(ge=0.0, le=50.0, allow_inf_nan=False, **kw)


class HomeConfig(_Section):
    """Default home, which is also the origin of the local NED frame (x north, y east)."""

    latitude_deg: float = Field(ge=-89.0, le=89.0, allow_inf_nan=False)
    longitude_deg: float = Field(ge=-180.0, le=180.0, allow_inf_nan=False)
    altitude_m: float = Field(ge=-500.0, le=9000.0, allow_inf_nan=False)  # AMSL


class NavigationConfig(_Section):
    """Navigation: which mission controller flies, the speeds and radii every controller uses,
    and the LOS + PID fallback's gains (autopilot/waypoint_nav.py)."""

    # "rdo-mpc": guidance + RDO-MPC (autopilot/mission_mpc.py); "los-pid": the LOS + PID fallback
    controller: Literal["rdo-mpc", "los-pid"]
    cruise_speed_m_s: float = Field(gt=0.0, le=6.0, allow_inf_nan=False)
    max_speed_m_s: float = Field(gt=0.0, le=8.0, allow_inf_nan=False)  # cap for DO_CHANGE_SPEED
    acceptance_radius_m: float = Field(ge=0.5, le=500.0, allow_inf_nan=False)
    loiter_radius_m: float = Field(ge=0.5, le=500.0, allow_inf_nan=False)
    los_lookahead_m: float = Field(ge=1.0, le=500.0, allow_inf_nan=False)
    los_integral_gain: float = Field(ge=0.0, le=2.0, allow_inf_nan=False)  # κ of integral LOS
    speed_kp_N_s_m: float = Field(ge=0.0, le=1e5, allow_inf_nan=False)
    speed_ki_N_m: float = Field(ge=0.0, le=1e5, allow_inf_nan=False)
    heading_kp_Nm_rad: float = Field(ge=0.0, le=1e6, allow_inf_nan=False)
    heading_kd_Nm_s_rad: float = Field(ge=0.0, le=1e6, allow_inf_nan=False)
    heading_ki_Nm_rad_s: float = Field(ge=0.0, le=1e5, allow_inf_nan=False)
    # Speed demand scales down when |heading error| exceeds this, so the boat turns on the spot
    # rather than drawing a wide arc at full speed.
    turn_slowdown_deg: float = Field(gt=0.0, le=180.0, allow_inf_nan=False)
    # LOITER / GUIDED entered by a mode change hold the point where the boat stops braking at
    # this deceleration (ArduPilot Rover's stopping point; its ATC_DECEL_MAX) down to
    # stop_min_speed_m_s, which the station keeper takes off on the spot
    stop_decel_m_s2: float = Field(ge=0.05, le=2.0, allow_inf_nan=False)
    stop_min_speed_m_s: float = Field(ge=0.0, le=3.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _speeds(self) -> NavigationConfig:
        if self.cruise_speed_m_s > self.max_speed_m_s:
            raise ValueError(
                f"cruise_speed_m_s ({self.cruise_speed_m_s}) must not exceed max_speed_m_s "
                f"({self.max_speed_m_s})"
            )
        return self


class FailsafeAction(enum.IntEnum):
    """What a failsafe does when it triggers while armed.

    Numbered as ArduPilot Rover's ``FENCE_ACTION`` (and ``FS_ACTION`` where they overlap: 1 RTL,
    2 HOLD), so one table serves every failsafe; each failsafe allows the subset that makes
    sense for it (:data:`ALLOWED_ACTIONS`).
    """

    REPORT = 0  # announce (STATUSTEXT, log) and do nothing else
    RTL = 1  # RTL; HOLD if RTL cannot be entered (no valid position)
    HOLD = 2  # HOLD: zero thrust demand
    DISARM = 5  # HOLD and disarm: the drives are disabled (ArduPilot's "Terminate")
    LOITER = 6  # LOITER where the boat is; HOLD if it cannot be entered


ACTION_TEXT: dict[FailsafeAction, str] = {
    FailsafeAction.REPORT: "report only",
    FailsafeAction.RTL: "RTL (HOLD if RTL cannot be entered)",
    FailsafeAction.HOLD: "HOLD",
    FailsafeAction.DISARM: "HOLD and disarm",
    FailsafeAction.LOITER: "LOITER (HOLD if LOITER cannot be entered)",
}

# Failsafe (field of FailsafeConfig) → the actions it may be configured with.
ALLOWED_ACTIONS: dict[str, tuple[FailsafeAction, ...]] = {
    # GCS link loss: the enable flag is "report nothing"; every action moves the boat to safety
    "gcs_action": (FailsafeAction.RTL, FailsafeAction.HOLD, FailsafeAction.LOITER),
    # a drive that does not answer or reports a fault: stop (issue 10)
    "drive_action": (FailsafeAction.HOLD, FailsafeAction.DISARM),
    # the navigation filter unhealthy (GNSS outage beyond its limit …): ArduPilot's FS_EKF_ACTION
    # offers Hold and report only; RTL/LOITER would need the position that is in doubt
    "estimator_action": (FailsafeAction.REPORT, FailsafeAction.HOLD, FailsafeAction.DISARM),
    "fence_action": tuple(FailsafeAction),
    # off the planned track (the cross-track alarm of a marine track-control system): tell the
    # operator, or stop where the boat is; RTL would sail a new plan from a boat that lost this one
    "track_action": (FailsafeAction.REPORT, FailsafeAction.HOLD, FailsafeAction.LOITER),
    # mission complete (the last item done): REPORT would leave AUTO with nothing to do
    "mission_done_action": (
        FailsafeAction.RTL, FailsafeAction.HOLD, FailsafeAction.DISARM, FailsafeAction.LOITER,
    ),
}


def allowed_actions_text(field: str) -> str:
    """``"1 = RTL (…), 2 = HOLD, 6 = LOITER (…)"`` for a field of :class:`FailsafeConfig`."""
    return ", ".join(f"{int(a)} = {ACTION_TEXT[a]}" for a in ALLOWED_ACTIONS[field])


def _action(field: str):
    allowed = [int(a) for a in ALLOWED_ACTIONS[field]]
    return Field(ge=min(allowed), le=max(allowed))


class FailsafeConfig(_Section):
    """Failsafes: their actions and timeouts (docs/mavlink.md, "Failsafes").

    Names follow ArduPilot Rover where it has the same failsafe: FS_GCS_ENABLE, FS_TIMEOUT,
    FS_ACTION (GCS), FS_EKF_ACTION (estimator), FENCE_ENABLE / FENCE_ACTION (geofence); action
    numbers are those of :class:`FailsafeAction`.
    """

    # GCS heartbeat loss, in every mode (AUTO included) once a station has been heard
    gcs_enabled: bool
    gcs_timeout_s: float = Field(ge=1.0, le=120.0, allow_inf_nan=False)
    gcs_action: int = _action("gcs_action")
    # a drive fault or lost drive status (thruster driver on CAN) lasting this long
    drive_timeout_s: float = Field(ge=0.0, le=10.0, allow_inf_nan=False)
    drive_action: int = _action("drive_action")
    # the navigation filter unhealthy (EstimatorHealth) this long while armed in a mode that moves
    estimator_timeout_s: float = Field(ge=0.0, le=60.0, allow_inf_nan=False)
    estimator_action: int = _action("estimator_action")
    # geofence: the uploaded inclusion/exclusion polygons and circles
    fence_enabled: bool
    fence_action: int = _action("fence_action")
    # the mission's last item done, in AUTO
    mission_done_action: int = _action("mission_done_action")
    # off track: the boat farther than this from the path guidance planned (m; 0 = off) for
    # track_delay_s, while AUTO, GUIDED or RTL sail it (not while holding a point). A config
    # written before the alarm existed has none of the three keys: the alarm is then off (the
    # shipped config/explorer.yaml sets 25 m, report only).
    track_limit_m: float = Field(default=0.0, ge=0.0, le=1000.0, allow_inf_nan=False)
    track_delay_s: float = Field(default=2.0, ge=0.0, le=60.0, allow_inf_nan=False)
    track_action: int = Field(default=0, ge=0, le=6)

    @field_validator(
        "gcs_action", "drive_action", "estimator_action", "fence_action", "mission_done_action",
        "track_action", mode="before",
    )
    @classmethod
    def _allowed(cls, v: object, info: ValidationInfo) -> object:
        # before the range check, so any wrong number gets the list of allowed actions; a
        # non-integer goes on to the strict type check and its own message
        name = info.field_name or ""
        if isinstance(v, int) and not isinstance(v, bool) and v not in [
                int(a) for a in ALLOWED_ACTIONS[name]]:
            raise ValueError(f"{v} is not an action for this failsafe; allowed: "
                             f"{allowed_actions_text(name)}")
        return v


# MAVLink 2 framing around a payload: 10-byte header + 2-byte CRC (a signature adds 13 more).
FRAME_OVERHEAD_BYTES = 12
HEARTBEAT_HZ = 1.0  # always streamed


def frame_bytes(msg_id: int) -> int:
    """Bytes of one unsigned MAVLink 2 frame of ``msg_id`` (full payload, no truncation)."""
    from pymavlink.dialects.v20 import all as mavlink2

    return FRAME_OVERHEAD_BYTES + mavlink2.mavlink_map[msg_id].unpacker.size


def stream_msg_id(field_name: str) -> int:
    """``attitude_hz`` → MAVLINK_MSG_ID_ATTITUDE (the rate fields are named after messages)."""
    from pymavlink.dialects.v20 import all as mavlink2

    return getattr(mavlink2, "MAVLINK_MSG_ID_" + field_name.removesuffix("_hz").upper())


class TelemetryConfig(_Section):
    """Default stream rates in Hz (0 = off); SET_MESSAGE_INTERVAL changes them at run time.

    ``link_budget_bytes_s`` caps what the streams may take of every link (each stream goes to
    every link): defaults, PARAM_SET of an SR_* rate, SET_MESSAGE_INTERVAL and
    REQUEST_DATA_STREAM can never ask for more, counting HEARTBEAT and unsigned frames.
    """

    sys_status_hz: float = _rate()
    gps_raw_int_hz: float = _rate()
    global_position_int_hz: float = _rate()
    local_position_ned_hz: float = _rate()
    attitude_hz: float = _rate()
    vfr_hud_hz: float = _rate()
    nav_controller_output_hz: float = _rate()
    servo_output_raw_hz: float = _rate()
    mission_current_hz: float = _rate()
    home_position_hz: float = _rate()
    link_budget_bytes_s: float = Field(ge=100.0, le=1e7, allow_inf_nan=False)

    def rates_hz(self) -> dict[int, float]:
        """Default rate of every stream by message id (HEARTBEAT included)."""
        from pymavlink.dialects.v20 import all as mavlink2

        out = {stream_msg_id(f): getattr(self, f) for f in type(self).model_fields
               if f.endswith("_hz")}
        out[mavlink2.MAVLINK_MSG_ID_HEARTBEAT] = HEARTBEAT_HZ
        return out

    @model_validator(mode="after")
    def _within_budget(self) -> TelemetryConfig:
        load = sum(hz * frame_bytes(mid) for mid, hz in self.rates_hz().items())
        if load > self.link_budget_bytes_s:
            raise ValueError(
                f"the default stream rates need {load:.0f} B/s per link (HEARTBEAT included), "
                f"more than link_budget_bytes_s = {self.link_budget_bytes_s:g}; lower a rate or "
                "raise the budget"
            )
        return self


class SigningConfig(_Section):
    """MAVLink 2 signing policy (docs/mavlink.md, "Signing")."""

    # Accept unsigned commands from 127.0.0.1/::1 while signing is on (a GCS on the same host).
    loopback_exempt: bool
    # Honour SETUP_SIGNING. With signing on, it must itself be signed with the current key.
    accept_setup_signing: bool
    # While signing is off a SETUP_SIGNING is necessarily unsigned: where it may come from.
    # "loopback": a station on this host only (127.0.0.1/::1); "any": any link (a radio or
    # network peer could then set a key and lock the owner out); "none": never (keys only by
    # --signing-key). ArduPilot, with no key set, takes it on any link.
    unsigned_setup_signing_from: Literal["none", "loopback", "any"]


class VehicleConfig(_Section):
    system_id: int = Field(ge=1, le=254)
    component_id: int = Field(ge=1, le=254)
    # Largest mission (items, home excluded) accepted by upload; beyond it: MAV_MISSION_NO_SPACE.
    mission_capacity: int = Field(ge=1, le=10000)
    home: HomeConfig
    navigation: NavigationConfig
    failsafe: FailsafeConfig
    telemetry: TelemetryConfig
    signing: SigningConfig
