"""Thruster/rudder drives on CAN: frame codecs and the autopilot-side driver.

Frames (``config/explorer.dbc``, docs/can.md): ``ThrusterCommand`` (autopilot → both drives,
every ``command_period_s``), ``ThrusterStatusPort`` / ``ThrusterStatusStbd`` (each drive →
autopilot) and ``AutopilotHeartbeat``. All four are protected by AUTOSAR E2E profile 2
(:mod:`drivers.e2e`).

The codecs take and return plain SI values (N, rad); degrees exist only on the wire. This
module imports nothing else of ours but :mod:`drivers` itself, so the autopilot hands it plain
floats (its own ``ActuatorCommand`` stays in ``autopilot/``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum, IntFlag

import can
from pydantic import BaseModel, ConfigDict, Field

from drivers.can_dbc import (
    CanDatabase,
    decode_raw,
    encode_raw,
    from_raw,
    reserved_fields,
    to_raw,
)
from drivers.e2e import E2EChecker, E2ECounts, E2EResult, protect

DRIVES = ("port", "stbd")
_STATUS_MESSAGE = {"port": "ThrusterStatusPort", "stbd": "ThrusterStatusStbd"}


class DriveFault(IntFlag):
    """Fault bits a drive reports in its status frame."""

    NONE = 0
    OVERCURRENT = 1
    OVERTEMPERATURE = 2
    UNDERVOLTAGE = 4
    RUDDER_SENSOR = 8
    COMMAND_INVALID = 16  # the drive rejected command frames since its last status
    EMERGENCY_STOP = 32


_FAULT_SIGNALS = (
    ("FaultOvercurrent", DriveFault.OVERCURRENT),
    ("FaultOvertemperature", DriveFault.OVERTEMPERATURE),
    ("FaultUndervoltage", DriveFault.UNDERVOLTAGE),
    ("FaultRudderSensor", DriveFault.RUDDER_SENSOR),
    ("FaultCommandInvalid", DriveFault.COMMAND_INVALID),
    ("FaultEmergencyStop", DriveFault.EMERGENCY_STOP),
)


class AutopilotState(IntEnum):
    """Autopilot state carried by the heartbeat (VAL_ table of ``AutopilotHeartbeat.State``)."""

    BOOT = 0
    STANDBY = 1
    ACTIVE = 2
    FAILSAFE = 3
    EMERGENCY = 4


# ------------------------------------------------------------------------------ messages
@dataclass(frozen=True, slots=True)
class ThrusterSetpoints:
    """The values a ``ThrusterCommand`` frame carries (as decoded, after wire quantisation)."""

    thrust_port_N: float  # port thrust setpoint, positive forward
    thrust_stbd_N: float  # starboard thrust setpoint, positive forward
    rudder_port_rad: float  # port thrust-vector angle, positive towards starboard
    rudder_stbd_rad: float  # starboard thrust-vector angle, positive towards starboard
    enable: bool  # drives follow the setpoints; False: hold zero thrust


@dataclass(frozen=True, slots=True)
class DriveStatus:
    """One drive's status frame, decoded."""

    t_s: float  # receiver's clock when the frame arrived, s
    drive: str  # "port" or "stbd"
    thrust_N: float  # delivered thrust, positive forward
    rudder_rad: float  # actual thrust-vector angle, positive towards starboard
    enabled: bool  # the drive follows setpoints (armed and not tripped)
    watchdog_tripped: bool  # no valid command for the drive's watchdog period
    faults: DriveFault  # fault bits
    rejected_frames: int  # command frames the drive's E2E check rejected, modulo 256


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """The autopilot heartbeat, decoded."""

    armed: bool
    state: AutopilotState
    overrun_count: int  # control-loop deadline overruns, modulo 65536
    uptime_s: int  # whole seconds since the autopilot started, modulo 2**24


# -------------------------------------------------------------------------------- codecs
def encode_command(db: CanDatabase, counter: int, thrust_port_N: float, thrust_stbd_N: float,
                   rudder_port_rad: float, rudder_stbd_rad: float, enable: bool) -> bytes:
    """Encode and E2E-protect one ``ThrusterCommand`` payload.

    Parameters
    ----------
    db : CanDatabase
    counter : int
        E2E counter 0..15.
    thrust_port_N, thrust_stbd_N : float
        Thrust setpoints, N, positive forward; the wire holds ±8191 N in 1 N steps.
    rudder_port_rad, rudder_stbd_rad : float
        Thrust-vector angles, rad, positive towards starboard; ±51.1° in 0.1° steps.
    enable : bool
        Drives follow the setpoints when True.

    Returns
    -------
    bytes
        8-byte payload.

    Raises
    ------
    ValueError
        For a non-finite or out-of-range value (the message names the signal and the range).
    """
    msg = db.message("ThrusterCommand")
    raw = reserved_fields(msg)
    raw.update(
        E2E_CRC=0,
        E2E_Counter=counter,
        Enable=1 if enable else 0,
        ThrustPort=to_raw(msg, "ThrustPort", thrust_port_N),
        ThrustStbd=to_raw(msg, "ThrustStbd", thrust_stbd_N),
        RudderPort=to_raw(msg, "RudderPort", math.degrees(rudder_port_rad)),
        RudderStbd=to_raw(msg, "RudderStbd", math.degrees(rudder_stbd_rad)),
    )
    return protect(msg, encode_raw(msg, raw), counter)


def decode_command(db: CanDatabase, data: bytes) -> ThrusterSetpoints:
    """Decode a ``ThrusterCommand`` payload (no E2E check: use :class:`E2EChecker` first)."""
    msg = db.message("ThrusterCommand")
    raw = decode_raw(msg, data)
    return ThrusterSetpoints(
        thrust_port_N=from_raw(msg, "ThrustPort", raw["ThrustPort"]),
        thrust_stbd_N=from_raw(msg, "ThrustStbd", raw["ThrustStbd"]),
        rudder_port_rad=math.radians(from_raw(msg, "RudderPort", raw["RudderPort"])),
        rudder_stbd_rad=math.radians(from_raw(msg, "RudderStbd", raw["RudderStbd"])),
        enable=bool(raw["Enable"]),
    )


def encode_status(db: CanDatabase, drive: str, counter: int, thrust_N: float,
                  rudder_rad: float, enabled: bool, watchdog_tripped: bool,
                  faults: DriveFault, rejected_frames: int) -> bytes:
    """Encode and E2E-protect one drive's status payload.

    Parameters
    ----------
    db : CanDatabase
    drive : str
        "port" or "stbd".
    counter : int
        E2E counter 0..15.
    thrust_N : float
        Delivered thrust, N (±8191).
    rudder_rad : float
        Actual thrust-vector angle, rad (±51.1°).
    enabled, watchdog_tripped : bool
    faults : DriveFault
    rejected_frames : int
        Rejected command frames; sent modulo 256.

    Returns
    -------
    bytes
    """
    msg = db.message(_status_name(drive))
    raw = reserved_fields(msg)
    raw.update(
        E2E_CRC=0,
        E2E_Counter=counter,
        WatchdogTripped=1 if watchdog_tripped else 0,
        Enabled=1 if enabled else 0,
        ThrustActual=to_raw(msg, "ThrustActual", thrust_N),
        RudderActual=to_raw(msg, "RudderActual", math.degrees(rudder_rad)),
        RejectedFrames=int(rejected_frames) % 256,
    )
    for name, bit in _FAULT_SIGNALS:
        raw[name] = 1 if faults & bit else 0
    return protect(msg, encode_raw(msg, raw), counter)


def decode_status(db: CanDatabase, drive: str, data: bytes, t_s: float) -> DriveStatus:
    """Decode one drive's status payload (no E2E check)."""
    msg = db.message(_status_name(drive))
    raw = decode_raw(msg, data)
    faults = DriveFault.NONE
    for name, bit in _FAULT_SIGNALS:
        if raw[name]:
            faults |= bit
    return DriveStatus(
        t_s=t_s,
        drive=drive,
        thrust_N=from_raw(msg, "ThrustActual", raw["ThrustActual"]),
        rudder_rad=math.radians(from_raw(msg, "RudderActual", raw["RudderActual"])),
        enabled=bool(raw["Enabled"]),
        watchdog_tripped=bool(raw["WatchdogTripped"]),
        faults=faults,
        rejected_frames=raw["RejectedFrames"],
    )


def encode_heartbeat(db: CanDatabase, counter: int, armed: bool, state: AutopilotState,
                     overrun_count: int, uptime_s: float) -> bytes:
    """Encode and E2E-protect one ``AutopilotHeartbeat`` payload.

    ``overrun_count`` is sent modulo 2**16 and ``uptime_s`` floored to whole seconds modulo
    2**24 (194 days), as rolling diagnostic counters.
    """
    if not (math.isfinite(uptime_s) and uptime_s >= 0.0):
        raise ValueError(f"AutopilotHeartbeat.Uptime must be finite and >= 0, got {uptime_s!r}")
    if overrun_count < 0:
        raise ValueError(f"AutopilotHeartbeat.OverrunCount must be >= 0, got {overrun_count!r}")
    msg = db.message("AutopilotHeartbeat")
    raw = reserved_fields(msg)
    raw.update(
        E2E_CRC=0,
        E2E_Counter=counter,
        Armed=1 if armed else 0,
        State=int(AutopilotState(state)),
        OverrunCount=int(overrun_count) % (1 << 16),
        Uptime=int(uptime_s) % (1 << 24),
    )
    return protect(msg, encode_raw(msg, raw), counter)


def decode_heartbeat(db: CanDatabase, data: bytes) -> Heartbeat:
    """Decode an ``AutopilotHeartbeat`` payload (no E2E check)."""
    raw = decode_raw(db.message("AutopilotHeartbeat"), data)
    return Heartbeat(armed=bool(raw["Armed"]), state=AutopilotState(raw["State"]),
                     overrun_count=raw["OverrunCount"], uptime_s=raw["Uptime"])


def _status_name(drive: str) -> str:
    try:
        return _STATUS_MESSAGE[drive]
    except KeyError:
        raise ValueError(f"drive must be one of {DRIVES}, got {drive!r}") from None


def frame(db: CanDatabase, name: str, data: bytes) -> can.Message:
    """A python-can extended frame for DBC message ``name`` with its DBC identifier."""
    return can.Message(arbitration_id=db.message(name).frame_id, is_extended_id=True,
                       data=data)


# -------------------------------------------------------------------------------- driver
class FixedRate:
    """Due times on the grid ``start_s + k·period_s``; a late call skips missed slots.

    1 ns tolerance, because callers tick on ``k·dt`` grids that are not exact in binary.
    """

    def __init__(self, start_s: float, period_s: float) -> None:
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"period_s must be finite and > 0, got {period_s!r}")
        self._start_s = float(start_s)
        self._period_s = float(period_s)
        self._slot = 0

    def due(self, now_s: float) -> bool:
        """True (and advance to the next slot after ``now_s``) if a slot is due at ``now_s``."""
        if now_s + 1e-9 < self._start_s + self._slot * self._period_s:
            return False
        self._slot = max(self._slot + 1,
                         math.floor((now_s - self._start_s) / self._period_s + 1e-9) + 1)
        return True


class ThrusterDriverConfig(BaseModel):
    """Autopilot-side thruster driver settings (``thruster_driver`` in config/can.yaml)."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    # Command frame period; 50 ms (20 Hz) is at least the controller rate and leaves ≥ 5
    # frames inside the drives' 0.3 s watchdog.
    command_period_s: float = Field(default=0.05, gt=0.0, le=0.1, allow_inf_nan=False)
    # A drive whose last valid status is older than this is a fault ("stale"); also the grace
    # period after start before "missing" is reported.
    status_timeout_s: float = Field(default=0.3, gt=0.0, le=2.0, allow_inf_nan=False)
    # E2E MaxDeltaCounter for the status frames (docs/can.md).
    max_delta_counter: int = Field(default=1, ge=1, le=14)
    heartbeat_period_s: float = Field(default=1.0, gt=0.0, le=10.0, allow_inf_nan=False)


@dataclass(frozen=True, slots=True)
class ThrusterHealth:
    """The driver's view of the drives at one instant."""

    t_s: float  # the time this was evaluated at, s (caller's clock)
    ok: bool  # both drives report fresh, valid, untripped, fault-free status
    reasons: dict[str, tuple[str, ...]]  # per drive: "missing", "stale", "watchdog_tripped",
    #                                     "fault:<NAME>" ... (empty tuple when healthy)


class ThrusterDriver:
    """Sends the thrust/rudder setpoints at a fixed rate and watches the drives' status.

    Time is passed in (``now_s``, the caller's clock: monotonic on the boat, simulation time
    in SITL). The driver never blocks; the caller feeds it received frames with
    :meth:`handle` and calls :meth:`tick` every control step.

    Parameters
    ----------
    config : ThrusterDriverConfig
    db : CanDatabase
    send : callable
        Puts one ``can.Message`` on the bus (e.g. ``CanEndpoint.send``).
    start_s : float
        Clock value at start; "missing" status is reported from ``start_s +
        status_timeout_s`` on.
    """

    def __init__(self, config: ThrusterDriverConfig, db: CanDatabase,
                 send: Callable[[can.Message], None], start_s: float) -> None:
        self.config = config
        self._db = db
        self._send = send
        self._start_s = float(start_s)
        self._command_rate = FixedRate(start_s, config.command_period_s)
        self._heartbeat_rate = FixedRate(start_s, config.heartbeat_period_s)
        self._counter = 0
        self._hb_counter = 0
        self._status_ids = {db.message(_STATUS_MESSAGE[d]).frame_id: d for d in DRIVES}
        self._checkers = {d: E2EChecker(db.message(_STATUS_MESSAGE[d]),
                                        config.max_delta_counter) for d in DRIVES}
        self._latest: dict[str, DriveStatus | None] = dict.fromkeys(DRIVES)
        self.commands_sent = 0
        self.heartbeats_sent = 0

    def tick(self, now_s: float, thrust_port_N: float, thrust_stbd_N: float,
             rudder_port_rad: float, rudder_stbd_rad: float, enable: bool) -> bool:
        """Send the command frame if one is due at ``now_s``.

        Call it every control step with the latest setpoints; it sends at most one frame per
        call, on the grid ``start_s + k·command_period_s`` (a late call sends once and does
        not burst to catch up).

        Returns
        -------
        bool
            True if a frame was sent.
        """
        if not self._command_rate.due(now_s):
            return False
        data = encode_command(self._db, self._counter, thrust_port_N, thrust_stbd_N,
                              rudder_port_rad, rudder_stbd_rad, enable)
        self._send(frame(self._db, "ThrusterCommand", data))
        self._counter = (self._counter + 1) % 16
        self.commands_sent += 1
        return True

    def send_heartbeat(self, now_s: float, armed: bool, state: AutopilotState,
                       overrun_count: int) -> bool:
        """Send the heartbeat if one is due (every ``heartbeat_period_s``)."""
        if not self._heartbeat_rate.due(now_s):
            return False
        data = encode_heartbeat(self._db, self._hb_counter, armed, state, overrun_count,
                                max(0.0, now_s - self._start_s))
        self._send(frame(self._db, "AutopilotHeartbeat", data))
        self._hb_counter = (self._hb_counter + 1) % 16
        self.heartbeats_sent += 1
        return True

    def handle(self, msg: can.Message, now_s: float) -> bool:
        """Take one received frame; returns True if it was a drive status frame (valid or not).

        Invalid frames (E2E) are dropped and counted in :meth:`e2e_counts`.
        """
        if not msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return False
        drive = self._status_ids.get(msg.arbitration_id)
        if drive is None:
            return False
        result = self._checkers[drive].check(bytes(msg.data))
        if result.accepted:
            self._latest[drive] = decode_status(self._db, drive, bytes(msg.data), now_s)
        return True

    def status(self, drive: str) -> DriveStatus | None:
        """Latest valid status of ``drive`` ("port" or "stbd"), or None."""
        _status_name(drive)
        return self._latest[drive]

    def e2e_counts(self, drive: str) -> E2ECounts:
        """E2E verdict counts of ``drive``'s status frames."""
        _status_name(drive)
        return self._checkers[drive].counts

    def health(self, now_s: float) -> ThrusterHealth:
        """Fault reasons per drive at ``now_s``.

        A drive is in fault when its status is missing (none ever, and ``status_timeout_s``
        has passed since start), stale (the last valid one is older than
        ``status_timeout_s``), says the watchdog tripped, or carries fault bits.
        """
        timeout = self.config.status_timeout_s
        reasons: dict[str, tuple[str, ...]] = {}
        for drive in DRIVES:
            st = self._latest[drive]
            r: list[str] = []
            if st is None:
                if now_s - self._start_s >= timeout:
                    r.append("missing")
                else:
                    r.append("waiting")
            else:
                if now_s - st.t_s >= timeout:
                    r.append("stale")
                if st.watchdog_tripped:
                    r.append("watchdog_tripped")
                for _name, bit in _FAULT_SIGNALS:
                    if st.faults & bit:
                        r.append(f"fault:{bit.name}")
            reasons[drive] = tuple(r)
        ok = all(not r for r in reasons.values())
        return ThrusterHealth(t_s=now_s, ok=ok, reasons=reasons)


__all__ = [
    "DRIVES",
    "AutopilotState",
    "DriveFault",
    "DriveStatus",
    "E2EResult",
    "Heartbeat",
    "ThrusterDriver",
    "ThrusterDriverConfig",
    "ThrusterHealth",
    "ThrusterSetpoints",
    "decode_command",
    "decode_heartbeat",
    "decode_status",
    "encode_command",
    "encode_heartbeat",
    "encode_status",
    "frame",
]
