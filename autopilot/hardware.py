"""What the autopilot's real-time loop needs from the boat's hardware, as one small interface.

The loop in ``autopilot/main.py`` reads a clock, collects the sensor messages received since the
last tick, and hands each tick's command to the thruster driver. :class:`VehicleIO` is that
interface; its implementations are

* the CAN bus (:class:`autopilot.can_io.CanIO`): sensors decoded from NMEA 2000 PGNs, commands
  through the thruster driver, the clock the boat's or the SITL plant's simulation time;
* :class:`NoHardware`: nothing connected (a bench test of the MAVLink side), wall clock;
* in ``sitl/``, the plant in the same process (the in-process launcher). ``autopilot/`` never
  imports that: the launcher passes its object in.

This module reads the monotonic clock (:class:`NoHardware`): it is part of the real-time
wrapper, not of the tick.
"""

from __future__ import annotations

import time
from typing import Any, Protocol

from autopilot.messages import ActuatorCommand


class VehicleIO(Protocol):
    """The hardware side of the real-time loop."""

    clock_name: str  # "wall" or "sim" (what :meth:`now` counts), for logs

    def now(self) -> float | None:
        """The time the autopilot runs on [s] (never decreases); None while there is none yet
        (simulation time before the plant's first System Time)."""
        ...

    def wall_now(self) -> float:
        """The wall clock [s] (monotonic, any origin): where a ground station lives. The
        MAVLink links' silences are counted on it when :meth:`now` is simulation time."""
        ...

    def poll(self) -> list[Any]:
        """Sensor messages received since the previous call (may be empty)."""
        ...

    def send(self, t_s: float, command: ActuatorCommand, armed: bool, overruns: int = 0) -> None:
        """The newest command for the drives (``armed`` False: drives disabled, zero thrust);
        ``overruns``: the tick's deadline overruns so far (the CAN heartbeat carries it)."""
        ...

    def wait(self, timeout_s: float) -> None:
        """Block until input may be there or ``timeout_s`` of :meth:`now`'s clock passed."""
        ...

    def health(self) -> dict[str, Any]:
        """Counters for logs (frames, drops, faults …)."""
        ...

    def close(self) -> None:
        """Stop the drives and release the hardware."""
        ...


class NoHardware:
    """No sensors, no drives: the MAVLink side alone, on the monotonic clock."""

    clock_name = "wall"

    def __init__(self) -> None:
        self._t0 = time.monotonic()
        self.last_command: tuple[float, ActuatorCommand, bool] | None = None

    def now(self) -> float:
        return time.monotonic() - self._t0

    def wall_now(self) -> float:
        return self.now()

    def poll(self) -> list[Any]:
        return []

    def send(self, t_s: float, command: ActuatorCommand, armed: bool, overruns: int = 0) -> None:
        self.last_command = (t_s, command, armed)

    def wait(self, timeout_s: float) -> None:
        if timeout_s > 0:
            time.sleep(timeout_s)

    def health(self) -> dict[str, Any]:
        return {}

    def close(self) -> None:
        pass


class NoEstimate:
    """The estimator that goes with :class:`NoHardware`: no sensors, so never an estimate."""

    def push(self, m: Any) -> None:
        raise ValueError(f"NoEstimate: no sensors are connected, got a {type(m).__name__}")

    def estimate(self, t_s: float) -> None:
        return None
