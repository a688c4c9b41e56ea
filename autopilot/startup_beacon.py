"""Keep the ground station informed while the autopilot prepares (the start-up beacon).

Building the RDO-MPC compiles its numba kernels on a first start without a cache: 20 s on
an idle machine here, about a minute under load (docs/deployment.md, "The first start
compiles"). The links are open by then but the control tick is not running, so a ground
station would see nothing at all and could take the boat for lost or switched off.

ArduPilot has the same problem in its long initialisation and answers it in
``AP_Vehicle::scheduler_delay_callback`` (libraries/AP_Vehicle/AP_Vehicle.cpp): while the
vehicle sets itself up it keeps the links alive, heartbeats included, and says
"Initialising ArduPilot" every 5 s. This does the same: once the preparation has taken
longer than ``quiet_s``, a HEARTBEAT every ``heartbeat_period_s`` with system status
MAV_STATE_BOOT (the vehicle's own type, mode and base mode otherwise), and a STATUSTEXT saying
what it is doing every ``text_period_s``. A preparation shorter than ``quiet_s`` (a warm cache:
0.6 s) sends nothing, so a normal start is unchanged.

Nothing is read from the links meanwhile: what a station sends waits in the socket and is
served by the first ticks. The beacon runs in its own thread only while the main thread is
busy preparing and is joined before the main loop starts, so the links are never used from two
threads at once. Its clock is the wall clock (``wait`` and ``clock`` can be given for tests):
it paces messages to people, not control.

Use::

    with StartupBeacon(links.send, boot_heartbeat, "Initialising: compiling the MPC"):
        controller = make_mission_controller(...)
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

#: MAV_SEVERITY_INFO, as ArduPilot's "Initialising ArduPilot"
SEVERITY_INFO = 6


class StartupBeacon:
    """A context manager: heartbeats (MAV_STATE_BOOT) and a STATUSTEXT while the body runs.

    ``send(msg)`` puts one message on every link; ``heartbeat()`` builds the boot heartbeat;
    ``text(severity, text)`` builds the STATUSTEXT message(s) for ``message``. ``sent`` counts
    what went out (heartbeats, texts), for the start-up log.
    """

    def __init__(self, send: Callable[[Any], None], heartbeat: Callable[[], Any],
                 text: Callable[[int, str], list[Any]], message: str, *,
                 quiet_s: float = 1.0, heartbeat_period_s: float = 1.0,
                 text_period_s: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        for name, value in (("quiet_s", quiet_s), ("heartbeat_period_s", heartbeat_period_s),
                            ("text_period_s", text_period_s)):
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ValueError(f"StartupBeacon {name} must be a finite number of seconds "
                                 f"> 0, got {value!r}")
        if not message or not isinstance(message, str):
            raise ValueError("StartupBeacon needs a message to announce (non-empty text)")
        self._send, self._heartbeat, self._text, self.message = send, heartbeat, text, message
        self.quiet_s, self.heartbeat_period_s = float(quiet_s), float(heartbeat_period_s)
        self.text_period_s = float(text_period_s)
        self._clock = clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.heartbeats_sent = 0
        self.texts_sent = 0
        self.error: BaseException | None = None  # a send that failed (the beacon then stops)

    def __enter__(self) -> StartupBeacon:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="startup-beacon", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _run(self) -> None:
        t0 = self._clock()
        if self._stop.wait(self.quiet_s):
            return
        next_hb = next_text = t0 + self.quiet_s
        try:
            while not self._stop.is_set():
                now = self._clock()
                if now >= next_text - 1e-9:
                    for m in self._text(SEVERITY_INFO, self.message):
                        self._send(m)
                    self.texts_sent += 1
                    next_text = now + self.text_period_s
                if now >= next_hb - 1e-9:
                    self._send(self._heartbeat())
                    self.heartbeats_sent += 1
                    next_hb = now + self.heartbeat_period_s
                self._stop.wait(max(0.0, min(next_hb, next_text) - self._clock()))
        except Exception as exc:  # a link that fails here fails again in the main loop, loudly
            self.error = exc
