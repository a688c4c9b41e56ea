"""The boat's hardware on CAN, as the real-time loop's :class:`~autopilot.hardware.VehicleIO`.

Everything is the drivers' (``drivers/``); this only wires them to the loop:

* received frames go to the navigation sensor driver (:class:`drivers.nav_can.NavCanDriver`:
  NMEA 2000 PGNs → timestamped measurements) and to the thruster driver
  (:class:`drivers.thruster_can.ThrusterDriver`: drive status, E2E-checked);
* the newest command of the control tick goes out through the thruster driver at the driver's
  own fixed rate (counter + CRC), with the arm state as the drives' enable flag, and the
  autopilot heartbeat (armed, state, overrun count) at its rate;
* the clock is the boat's monotonic clock (``nav_driver.time_base: receiver``), or the
  simulation time the SITL plant publishes in System Time PGNs (``system_time``), so the
  autopilot runs on the plant's time when the plant runs faster than real time.

Link loss (docs/deployment.md): the drives zero their thrust by their own watchdog when no
valid command arrives for its period; this side reports a thruster fault when status is
missing, stale or says the watchdog tripped (:meth:`CanIO.health`), and the runner announces
every change of it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from autopilot.messages import ActuatorCommand
from drivers.can_bus import CanEndpoint, open_bus
from drivers.can_config import CanConfig, resolve_dbc
from drivers.can_dbc import load_database
from drivers.can_log import CandumpLogger
from drivers.nav_can import NavCanDriver
from drivers.thruster_can import AutopilotState, ThrusterDriver

MAX_FRAMES_PER_POLL = 200  # frames taken per call: a loop behind the bus still ticks between


class CanIO:
    """Sensors, drives and clock on one CAN bus.

    Parameters
    ----------
    cfg
        The autopilot's CAN configuration (``config/can.yaml``, ``config/can_sitl.yaml``).
    config_path
        The file ``cfg`` came from (the DBC path is relative to it).
    candump
        Write every frame sent and received to this candump ``.log`` (None: no log).
    endpoint
        An open endpoint to use instead of opening ``cfg.bus`` (in-process tests).
    wall
        The monotonic clock (seconds); injectable for tests.
    """

    def __init__(
        self,
        cfg: CanConfig,
        config_path: str | Path,
        *,
        candump: str | Path | None = None,
        endpoint: CanEndpoint | None = None,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        self.cfg = cfg
        self.db = load_database(resolve_dbc(config_path, cfg.dbc))
        self.endpoint = endpoint if endpoint is not None else CanEndpoint(open_bus(cfg.bus))
        self.logger = CandumpLogger(candump).attach(self.endpoint) if candump else None
        self.nav = NavCanDriver(cfg.nav_driver, self.db)
        self.sim_time = cfg.nav_driver.time_base == "system_time"
        self.clock_name = "sim" if self.sim_time else "wall"
        self._wall = wall
        self._w0 = wall()
        self.thrusters: ThrusterDriver | None = None  # made at the first valid time
        self._measurements: list[Any] = []
        self._command = ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0)
        self._armed = False
        self._overruns = 0
        self._t: float | None = None
        self.frames_in = 0

    # ---------------------------------------------------------------- frames
    def _take(self, frames: list[can.Message]) -> None:
        for msg in frames:
            now = self._clock()
            got = self.nav.handle(msg, now if now is not None else 0.0)
            if got:
                self._measurements.extend(got)
            if self.thrusters is not None and now is not None:
                self.thrusters.handle(msg, now)
        self.frames_in += len(frames)

    def _clock(self) -> float | None:
        if self.sim_time:
            return self.nav.clock.now_s
        return self._wall() - self._w0

    def _service(self, now: float) -> None:
        """Command and heartbeat frames due at ``now`` (the drivers keep their own rates)."""
        if self.thrusters is None:
            self.thrusters = ThrusterDriver(self.cfg.thruster_driver, self.db,
                                            self.endpoint.send, start_s=now)
        c = self._command
        self.thrusters.tick(now, c.thrust_port_N, c.thrust_stbd_N, c.rudder_port_rad,
                            c.rudder_stbd_rad, self._armed)
        state = AutopilotState.ACTIVE if self._armed else AutopilotState.STANDBY
        self.thrusters.send_heartbeat(now, self._armed, state, self._overruns)

    # ---------------------------------------------------------------- VehicleIO
    def wall_now(self) -> float:
        return self._wall()

    def now(self) -> float | None:
        """The autopilot's time after taking every frame that arrived (None: no time yet)."""
        self._take(self.endpoint.poll(0.0, MAX_FRAMES_PER_POLL))
        t = self._clock()
        if t is not None:
            if self._t is not None and t < self._t:
                raise RuntimeError(
                    f"the bus clock went back from {self._t:.3f} s to {t:.3f} s: the SITL "
                    "plant restarted; restart the autopilot")
            self._t = t
            self._service(t)
        return t

    def poll(self) -> list[Any]:
        out, self._measurements = self._measurements, []
        return out

    def send(self, t_s: float, command: ActuatorCommand, armed: bool, overruns: int = 0) -> None:
        self._command = command
        self._armed = bool(armed)
        self._overruns = int(overruns)
        if self._t is not None:
            self._service(self._t)

    def wait(self, timeout_s: float) -> None:
        # Block on the bus: System Time frames wake the loop on simulation time.
        self._take(self.endpoint.poll(max(0.0, timeout_s), MAX_FRAMES_PER_POLL))

    def health(self) -> dict[str, Any]:
        t = self._t
        out: dict[str, Any] = {"frames_in": self.frames_in,
                               "frames_out": self.endpoint.sent}
        if t is None or self.thrusters is None:
            out["thrusters_ok"] = False
            out["thrusters"] = "no time yet" if t is None else "starting"
            return out
        h = self.thrusters.health(t)
        out["thrusters_ok"] = h.ok
        # "waiting": inside the driver's start-up grace period, before any status is due
        out["thrusters_starting"] = any("waiting" in r for r in h.reasons.values())
        # the only fault is the drives' watchdog (no valid command for its period): what this
        # process's own stall causes; it clears with the next command frame
        out["thrusters_watchdog_only"] = not h.ok and all(
            r in ((), ("watchdog_tripped",)) for r in h.reasons.values())
        out["thrusters"] = "ok" if h.ok else "; ".join(
            f"{d}: {', '.join(r)}" for d, r in h.reasons.items() if r)
        out["stale_sensors"] = self.nav.stale_sources(t)
        out["commands_sent"] = self.thrusters.commands_sent
        return out

    def close(self) -> None:
        try:
            if self._t is not None:
                # Zero and disabled in the next command slot; if the process is gone before
                # it, the drives' watchdog zeroes the thrust within its period anyway.
                self.send(self._t, ActuatorCommand(self._t, 0.0, 0.0, 0.0, 0.0), False,
                          self._overruns)
        finally:
            try:
                if self.logger is not None:
                    self.logger.close()
            finally:
                self.endpoint.close()
