"""The simulated navigation sensors' CAN side: measurements → NMEA 2000 PGNs + System Time.

Each call of :meth:`SimulatedCanSensors.publish` is one sensor step of the plant at
simulation time ``t_s``: it sends PGN 126992 System Time carrying ``t_s`` (as UTC =
``sim_epoch_utc`` + t_s) with a new SID, then every measurement of that step with the same
SID (docs/can.md, "Simulation time on the bus"). Call it with no measurements to advance the
autopilot's simulation clock alone (it should be called at least at the autopilot's control
rate). The sensor models themselves (noise, rates) live elsewhere; this only puts their
output on the wire.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import can

from drivers.can_dbc import CanDatabase
from drivers.measurements import Measurement
from drivers.nav_can import NavAddresses, NavCanEncoder


class SimulatedCanSensors:
    """Publishes measurement messages as PGNs.

    Parameters
    ----------
    db : CanDatabase
    send : callable
        Puts one ``can.Message`` on the bus.
    sim_epoch_utc : str
        The UTC instant simulation time 0 maps to (must match the autopilot's
        ``nav_driver.sim_epoch_utc``).
    addresses : NavAddresses, optional
        Source addresses of GNSS, compass and gyro.
    """

    def __init__(self, db: CanDatabase, send: Callable[[can.Message], None],
                 sim_epoch_utc: str = "2026-01-01T00:00:00Z",
                 addresses: NavAddresses | None = None) -> None:
        self._encoder = NavCanEncoder(db, sim_epoch_utc, addresses)
        self._send = send
        self.frames_sent = 0
        self.steps = 0

    def publish(self, t_s: float, measurements: Sequence[Measurement] = ()) -> int:
        """Send System Time(t_s) and the measurements valid at ``t_s``; returns frames sent."""
        frames = self._encoder.step_frames(t_s, measurements)
        for f in frames:
            self._send(f)
        self.frames_sent += len(frames)
        self.steps += 1
        return len(frames)
