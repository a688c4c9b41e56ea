"""The simulated thruster drives' CAN side: what a real ESC + rudder servo does on the bus.

:class:`SimulatedDrives` takes every received frame (:meth:`handle`), checks counter and CRC
of each ``ThrusterCommand`` (AUTOSAR E2E profile 2, :mod:`drivers.e2e`), drops and counts bad
ones, and keeps the last valid setpoints. :meth:`setpoints` is what the plant's actuator
model gets: thrust is **zero** when no valid command arrived for ``watchdog_period_s``
(≤ 0.3 s), before the first valid command, or while the command's Enable flag is 0; the
rudder holds its last valid angle (a servo holds position when its command stops). The drives
publish one status frame each every ``status_period_s`` (:meth:`publish_status`) with the
delivered thrust and rudder angle the plant reports, the watchdog flag and the count of
rejected frames. No main loop here: time is passed in by the process that owns one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import can
from pydantic import BaseModel, ConfigDict, Field

from drivers.can_dbc import CanDatabase
from drivers.e2e import E2EChecker, E2ECounts
from drivers.thruster_can import (
    DRIVES,
    DriveFault,
    FixedRate,
    ThrusterSetpoints,
    decode_command,
    encode_status,
    frame,
)


class SimDrivesConfig(BaseModel):
    """Settings of the simulated drives (``drives`` in config/sitl_can.yaml)."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    # Watchdog: thrust goes to zero this long after the last valid command frame. The issue
    # bounds it at 0.3 s; 0.25 s is five command periods at 20 Hz.
    watchdog_period_s: float = Field(default=0.25, gt=0.0, le=0.3, allow_inf_nan=False)
    status_period_s: float = Field(default=0.05, gt=0.0, le=1.0, allow_inf_nan=False)
    max_delta_counter: int = Field(default=1, ge=1, le=14)


@dataclass(frozen=True, slots=True)
class DriveSetpoints:
    """What the drives apply at one instant (to the plant's actuator model)."""

    t_s: float  # time these apply from, s
    thrust_port_N: float  # positive forward; 0 when tripped/disabled
    thrust_stbd_N: float
    rudder_port_rad: float  # positive towards starboard
    rudder_stbd_rad: float
    watchdog_tripped: bool  # no valid command within the watchdog period (or none yet)
    enabled: bool  # the last valid command had Enable = 1 and the watchdog is not tripped


class SimulatedDrives:
    """Both drives' CAN endpoints.

    Parameters
    ----------
    config : SimDrivesConfig
    db : CanDatabase
    send : callable
        Puts one ``can.Message`` on the bus.
    start_s : float
        Clock value at start (status is published from here on).
    """

    def __init__(self, config: SimDrivesConfig, db: CanDatabase,
                 send: Callable[[can.Message], None], start_s: float) -> None:
        self.config = config
        self._db = db
        self._send = send
        self._command_id = db.message("ThrusterCommand").frame_id
        self._checker = E2EChecker(db.message("ThrusterCommand"), config.max_delta_counter)
        self._last: ThrusterSetpoints | None = None
        self._last_valid_s: float | None = None
        self._status_rate = FixedRate(start_s, config.status_period_s)
        self._status_counter = 0
        self._rejected_since_status = 0
        self.faults: dict[str, DriveFault] = dict.fromkeys(DRIVES, DriveFault.NONE)

    @property
    def e2e_counts(self) -> E2ECounts:
        """Counts of the command frames' E2E verdicts (rejected = dropped)."""
        return self._checker.counts

    def handle(self, msg: can.Message, now_s: float) -> bool:
        """Take one received frame; True if it was a command frame (valid or dropped)."""
        if (not msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame
                or msg.arbitration_id != self._command_id):
            return False
        data = bytes(msg.data)
        if self._checker.check(data).accepted:
            self._last = decode_command(self._db, data)
            self._last_valid_s = now_s
        else:
            self._rejected_since_status += 1
        return True

    def watchdog_tripped(self, now_s: float) -> bool:
        """True when the last valid command is ``watchdog_period_s`` old or older (or none)."""
        return (self._last_valid_s is None
                or now_s - self._last_valid_s >= self.config.watchdog_period_s)

    def setpoints(self, now_s: float) -> DriveSetpoints:
        """The setpoints the drives apply at ``now_s`` (zero thrust when tripped/disabled)."""
        tripped = self.watchdog_tripped(now_s)
        last = self._last
        if last is None:
            return DriveSetpoints(now_s, 0.0, 0.0, 0.0, 0.0, True, False)
        run = last.enable and not tripped
        return DriveSetpoints(
            t_s=now_s,
            thrust_port_N=last.thrust_port_N if run else 0.0,
            thrust_stbd_N=last.thrust_stbd_N if run else 0.0,
            rudder_port_rad=last.rudder_port_rad,
            rudder_stbd_rad=last.rudder_stbd_rad,
            watchdog_tripped=tripped,
            enabled=run,
        )

    def publish_status(self, now_s: float, thrust_port_N: float, thrust_stbd_N: float,
                       rudder_port_rad: float, rudder_stbd_rad: float) -> bool:
        """Send both status frames if due, with the delivered values the plant reports.

        Returns
        -------
        bool
            True if frames were sent.
        """
        if not self._status_rate.due(now_s):
            return False
        sp = self.setpoints(now_s)
        invalid = DriveFault.COMMAND_INVALID if self._rejected_since_status else DriveFault.NONE
        rejected = self._checker.counts.rejected
        actual = {"port": (thrust_port_N, rudder_port_rad), "stbd": (thrust_stbd_N,
                                                                      rudder_stbd_rad)}
        for drive in DRIVES:
            thrust_N, rudder_rad = actual[drive]
            data = encode_status(self._db, drive, self._status_counter, thrust_N, rudder_rad,
                                 sp.enabled, sp.watchdog_tripped,
                                 self.faults[drive] | invalid, rejected)
            name = "ThrusterStatusPort" if drive == "port" else "ThrusterStatusStbd"
            self._send(frame(self._db, name, data))
        self._status_counter = (self._status_counter + 1) % 16
        self._rejected_since_status = 0
        return True
