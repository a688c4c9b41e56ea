"""Received MAVLink → the vehicle: which handler a message goes to, and the small ones.

:func:`handle_message` is :meth:`Vehicle.handle <autopilot.vehicle.vehicle.Vehicle.handle>`'s
body: the signing policy first, then by message type — HEARTBEAT (feeds the GCS failsafe),
COMMAND_LONG/INT (:mod:`autopilot.vehicle.commands`), PARAM_* (the parameter protocol),
MISSION_* (the mission side, except a MISSION_ITEM with ``current = 2``: a GUIDED target),
SET_MODE, REQUEST_DATA_STREAM, SET_POSITION_TARGET_GLOBAL_INT, RC_CHANNELS_OVERRIDE,
MANUAL_CONTROL and SETUP_SIGNING. Anything else is ignored (no reply).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import all as mavlink2

from autopilot.gnc import sat
from autopilot.vehicle import commands
from autopilot.vehicle import telemetry as tm
from autopilot.vehicle.interfaces import Message
from autopilot.vehicle.modes import mode_from_number
from drivers.mavlink_signing import SignatureStatus

if TYPE_CHECKING:
    from autopilot.vehicle.vehicle import Vehicle

_M = mavlink2.MAVLink(None)
MAV = mavlink2


def clip1(x: float) -> float:
    """Clip to [-1, 1]; NaN/inf → 0."""
    """A stick or PWM fraction into [-1, 1]; NaN or ±inf from the wire is "centred" (0)."""
    return sat(float(x), -1.0, 1.0) if math.isfinite(x) else 0.0


def for_us(v: Vehicle, msg: Message) -> bool:
    ts = getattr(msg, "target_system", v.sysid)
    tc = getattr(msg, "target_component", 0)
    return ts in (0, v.sysid) and tc in (0, v.compid)


def handle_message(
    v: Vehicle,
    t_s: float,
    msg: Message,
    signature: SignatureStatus,
    loopback: bool,
    link: str,
) -> list[Message]:
    """Replies to one received message (for the link it came on)."""
    if not v.signing.accept(msg, signature, loopback, link):
        return []
    kind = msg.get_type()
    src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
    if kind == "HEARTBEAT":
        if msg.type == MAV.MAV_TYPE_GCS and v.signing.trusted(signature, loopback):
            v.last_gcs_heartbeat_s = v.link_now()
        return []
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        if not for_us(v, msg):
            return []
        return commands.run_command(v, t_s, msg)
    if kind.startswith("PARAM_"):
        return v.params.handle(t_s, msg) if v.params is not None else []
    if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and msg.current == 2:
        return guided_mission_item(v, msg) if for_us(v, msg) else []
    if kind.startswith("MISSION_"):
        return v.mission.handle(t_s, msg, src_sys, src_comp)
    if kind == "SET_MODE":
        if msg.target_system != v.sysid:
            return []
        if not msg.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return v.text(MAV.MAV_SEVERITY_WARNING, "SET_MODE: only custom modes")
        _, out = v.mode_result(mode_from_number(msg.custom_mode), str(msg.custom_mode))
        return out
    if kind == "REQUEST_DATA_STREAM":
        if for_us(v, msg):
            request_data_stream(v, msg)
        return []
    if kind == "SET_POSITION_TARGET_GLOBAL_INT":
        if for_us(v, msg):
            return v.guided_goto(msg.lat_int * 1e-7, msg.lon_int * 1e-7)
        return []
    if kind == "RC_CHANNELS_OVERRIDE":
        if for_us(v, msg):
            rc_override(v, t_s, msg)
        return []
    if kind == "MANUAL_CONTROL":
        if msg.target == v.sysid:
            # x: forward −1000..1000 → throttle; r: yaw −1000..1000 → steering.
            v.manual = (v.link_now(), clip1(msg.x / 1000.0), clip1(msg.r / 1000.0))
        return []
    if kind == "SETUP_SIGNING":
        return setup_signing(v, msg, loopback) if for_us(v, msg) else []
    return []


def rc_override(v: Vehicle, t_s: float, msg: Message) -> None:
    # ArduPilot Rover: channel 1 steering, channel 3 throttle; 0 or 65535 = no override.
    def norm(pwm: int) -> float | None:
        if pwm in (0, 65535) or not 800 <= pwm <= 2200:
            return None
        return clip1((pwm - 1500) / 400.0)

    steer, thr = norm(msg.chan1_raw), norm(msg.chan3_raw)
    if steer is None and thr is None:
        v.manual = None
        return
    v.manual = (v.link_now(), thr or 0.0, steer or 0.0)


def request_data_stream(v: Vehicle, msg: Message) -> None:
    groups = (
        list(tm.DATA_STREAM_GROUPS)
        if msg.req_stream_id == MAV.MAV_DATA_STREAM_ALL
        else [msg.req_stream_id]
    )
    for g in groups:
        for mid in tm.DATA_STREAM_GROUPS.get(g, ()):
            v.streams.set_rate_hz(mid, msg.req_message_rate if msg.start_stop else 0.0)


def setup_signing(v: Vehicle, msg: Message, loopback: bool) -> list[Message]:
    """Set (or, with an all-zero key, remove) the signing key. With signing on, the policy has
    already checked the signature; with it off the message is unsigned, and is taken only from
    where ``vehicle.signing.unsigned_setup_signing_from`` allows."""
    sc = v.vcfg.signing
    if not sc.accept_setup_signing or v.on_setup_signing is None:
        return v.text(MAV.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused (disabled)")
    if v.armed:
        # as ArduPilot: a new key mid-mission would cut off every station still on the old one
        return v.text(MAV.MAV_SEVERITY_WARNING, "SETUP_SIGNING refused: armed")
    if not v.signing.enabled:
        source = sc.unsigned_setup_signing_from
        if source == "none" or (source == "loopback" and not loopback):
            # one STATUSTEXT (≤ 50 characters): why, not how to change it (docs/mavlink.md)
            return v.text(
                MAV.MAV_SEVERITY_WARNING,
                "SETUP_SIGNING refused: unsigned not allowed" if source == "none"
                else "SETUP_SIGNING refused: unsigned, remote link",
            )
    key = bytes(msg.secret_key)
    v.on_setup_signing(key, int(msg.initial_timestamp))
    on = key != bytes(32)
    v.signing.enabled = on
    return v.text(MAV.MAV_SEVERITY_NOTICE, "Signing " + ("key set" if on else "disabled"))


def guided_mission_item(v: Vehicle, msg: Message) -> list[Message]:
    """MISSION_ITEM(_INT) with ``current = 2``: a GUIDED target, answered by MISSION_ACK."""
    if msg.get_type() == "MISSION_ITEM_INT":
        lat, lon = msg.x * 1e-7, msg.y * 1e-7
    else:
        lat, lon = msg.x, msg.y
    out = v.guided_goto(lat, lon)
    result = MAV.MAV_MISSION_ACCEPTED if not out else MAV.MAV_MISSION_ERROR
    return [
        _M.mission_ack_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), result, msg.mission_type
        ),
        *out,
    ]
