"""Failsafes: debounced conditions → triggered / cleared, and the configured action.

Each failsafe is a :class:`Monitor`, a small state machine on the times it is given:

::

    OK ──bad──▶ PENDING ──bad for delay_s──▶ ACTIVE ──good──▶ OK (cleared)
     ▲            │good
     └────────────┘

:meth:`Failsafes.evaluate` turns this tick's inputs (:class:`FailsafeInputs`: last GCS
heartbeat, drive and estimator health, fence breach, the distance from the path sailed) into
the transitions of the five monitors:

========== ================================================ ============== ====================
failsafe   condition                                        delay          action (config)
========== ================================================ ============== ====================
gcs        a station was heard, then silence > timeout      (in condition) ``gcs_action``
drives     the thruster driver reports a fault or stale     drive_timeout  ``drive_action``
           status (not while it is still starting, nor a
           watchdog trip right after our own overrun)
estimator  armed and the navigation filter unhealthy        estimator_     ``estimator_action``
                                                            timeout        (moving modes only)
fence      the position is outside the fence                0              ``fence_action``
track      armed, sailing a plan (AUTO, GUIDED, RTL under   track_delay_s  ``track_action``
           way) and farther than track_limit_m from it
========== ================================================ ============== ====================

GCS and drives clear at the first good sample; the fence after 2 s back inside, the
estimator after 1 s healthy and the track after 5 s back within its limit
(:data:`FENCE_CLEAR_S`, :data:`ESTIMATOR_CLEAR_S`, :data:`TRACK_CLEAR_S`).

A transition to ACTIVE takes its action (:func:`take_action`) once; the vehicle announces
every transition by STATUSTEXT and keeps it in its event log (:class:`FailsafeEvent`), which
the process logs. While a failsafe is active the pilot may still change mode (the action is
not repeated), except that the drive and estimator failsafes refuse the modes that move the
boat (:meth:`Failsafes.blocks_moving`) and any active failsafe refuses arming.

Nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Protocol

from autopilot.messages import EstimatorHealth
from autopilot.vehicle.interfaces import DriveHealth
from autopilot.vehicle.modes import Mode
from autopilot.vehicle_config import FailsafeAction, FailsafeConfig

TIME_TOL_S = 1e-9  # a delay reached to float rounding counts as reached
EVENT_LOG_LENGTH = 200  # transitions kept in memory (the process log has them all)
# Good this long before a failsafe clears: the fence (a boat held at the line jitters across
# it on its estimate) and the estimator (healthy/unhealthy alternate tick by tick while fixes
# are being rejected, as at a sensor's noise edge) would otherwise flap.
FENCE_CLEAR_S = 2.0
ESTIMATOR_CLEAR_S = 1.0
# The cross-track error swings with the waves (from astern at 3 m/s at 0.15 Hz, 7 s, on the
# demonstration mission): back within the limit this long before the off-track alarm clears,
# so one excursion across the limit is announced once.
TRACK_CLEAR_S = 5.0
# The controller's NavStatus older than this is not the boat's track any more (a mode change).
TRACK_STATUS_MAX_AGE_S = 1.0


@dataclass(frozen=True, slots=True)
class Transition:
    """One monitor changed state."""

    t_s: float  # when, s (the clock passed in)
    name: str  # "gcs", "drives", "estimator", "fence", "track"
    active: bool  # True: triggered; False: cleared
    reason: str  # why it triggered (the condition's own words); on clearing, why it had


@dataclass(frozen=True, slots=True)
class FailsafeEvent:
    """A transition with what the vehicle did about it (logged, never consumed)."""

    t_s: float  # s
    name: str  # failsafe ("gcs", "drives", "estimator", "fence", "track", "mission")
    active: bool  # triggered (True) or cleared (False)
    reason: str
    action: str  # what was done: "HOLD", "RTL", "none (disarmed)", "cleared" …
    mode: str  # mode after the action


class Monitor:
    """A debounced condition: bad for ``delay_s`` → ACTIVE; good → cleared at once."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.active = False
        self.reason = ""
        self.bad_since_s: float | None = None
        self.good_since_s: float | None = None  # while active: good since (clearing)

    @property
    def pending(self) -> bool:
        """Bad, but not yet for its delay."""
        return self.bad_since_s is not None and not self.active

    def update(self, t_s: float, bad: bool, reason: str, delay_s: float,
               clear_s: float = 0.0) -> Transition | None:
        """Feed the condition at ``t_s``; returns the transition it causes, if any.

        ``delay_s``: how long it must be bad to trigger; ``clear_s``: how long it must then be
        good to clear (0: at the first good sample), so a condition flapping at a threshold (a
        boat stopped on the fence line, its estimate jittering across it) is announced once.
        """
        if not bad:
            self.bad_since_s = None
            if self.active:
                if self.good_since_s is None:
                    self.good_since_s = t_s
                if t_s - self.good_since_s >= clear_s - TIME_TOL_S:
                    self.active = False
                    self.good_since_s = None
                    return Transition(t_s, self.name, False, self.reason)
            return None
        self.good_since_s = None
        if self.bad_since_s is None:
            self.bad_since_s = t_s
        if not self.active and t_s - self.bad_since_s >= delay_s - TIME_TOL_S:
            self.active = True
            self.reason = reason
            return Transition(t_s, self.name, True, reason)
        return None


@dataclass(frozen=True, slots=True)
class FailsafeInputs:
    """What the failsafes look at in one tick."""

    t_s: float  # the tick's time, s
    armed: bool
    # trusted GCS HEARTBEAT last received (None: never), on the links' clock
    last_gcs_heartbeat_s: float | None
    drives: DriveHealth | None  # None: no drives on a bus
    estimator: EstimatorHealth | None  # None: no estimator health (ground truth)
    fence_breach: str | None  # why the position is outside the fence (None: inside / no fence)
    # now on the links' clock (None: t_s). A simulation run faster than real time counts the
    # station's silence on the wall clock, where the station lives (Vehicle.link_now).
    link_t_s: float | None = None
    # the boat's distance from the path it sails (m, starboard +; None: not sailing one now:
    # holding a point, a mode that follows no plan, or no fresh controller status)
    cross_track_m: float | None = None


LABELS: dict[str, str] = {
    "gcs": "GCS",
    "drives": "Drive",
    "estimator": "Estimator",
    "fence": "Fence",
    "track": "Track",
}
ACTION_FIELDS: dict[str, str] = {
    "gcs": "gcs_action",
    "drives": "drive_action",
    "estimator": "estimator_action",
    "fence": "fence_action",
    "track": "track_action",
}


class Failsafes:
    """The five monitors and the event log."""

    def __init__(self) -> None:
        self.monitors: dict[str, Monitor] = {n: Monitor(n) for n in LABELS}
        self.events: deque[FailsafeEvent] = deque(maxlen=EVENT_LOG_LENGTH)
        self._unlogged: list[FailsafeEvent] = []

    def __getitem__(self, name: str) -> Monitor:
        return self.monitors[name]

    @property
    def any_active(self) -> bool:
        return any(m.active for m in self.monitors.values())

    def active_names(self) -> list[str]:
        return [n for n, m in self.monitors.items() if m.active]

    def action(self, name: str, cfg: FailsafeConfig) -> FailsafeAction:
        """The configured action of failsafe ``name``."""
        return FailsafeAction(getattr(cfg, ACTION_FIELDS[name]))

    def blocks_moving(self, cfg: FailsafeConfig) -> str | None:
        """The active failsafe that forbids the modes that move the boat, or ``None``."""
        for name in ("drives", "estimator"):
            if self.monitors[name].active and self.action(name, cfg) != FailsafeAction.REPORT:
                return name
        return None

    def evaluate(self, cfg: FailsafeConfig, x: FailsafeInputs) -> list[Transition]:
        """This tick's transitions, in a fixed order (gcs, drives, estimator, fence, track)."""
        t = x.t_s
        out: list[Transition | None] = []

        last = x.last_gcs_heartbeat_s
        link_t = x.link_t_s if x.link_t_s is not None else t
        silent = link_t - last if last is not None else 0.0
        gcs_bad = cfg.gcs_enabled and last is not None and silent > cfg.gcs_timeout_s
        out.append(self.monitors["gcs"].update(
            t, gcs_bad, f"no heartbeat for {silent:.1f} s", 0.0))

        d = x.drives
        drive_bad = d is not None and not d.ok and not d.starting and not d.own_stall
        out.append(self.monitors["drives"].update(
            t, drive_bad, d.reason if d is not None else "", cfg.drive_timeout_s))

        e = x.estimator
        est_bad = e is not None and x.armed and not e.healthy
        out.append(self.monitors["estimator"].update(
            t, est_bad, e.reason if e is not None else "", cfg.estimator_timeout_s,
            ESTIMATOR_CLEAR_S if x.armed else 0.0))  # disarmed: nothing left to protect

        out.append(self.monitors["fence"].update(
            t, x.fence_breach is not None, x.fence_breach or "", 0.0, FENCE_CLEAR_S))

        xt, limit = x.cross_track_m, cfg.track_limit_m
        off = (limit > 0.0 and x.armed and xt is not None and math.isfinite(xt)
               and abs(xt) > limit)
        reason = (f"{abs(xt):.1f} m {'starboard' if xt > 0 else 'port'} of the planned track "
                  f"(limit {limit:g} m)") if off and xt is not None else ""
        # disarmed, or no longer sailing a plan, there is no track to be off: cleared at once
        sailing = x.armed and xt is not None
        out.append(self.monitors["track"].update(
            t, off, reason, cfg.track_delay_s, TRACK_CLEAR_S if sailing else 0.0))
        return [tr for tr in out if tr is not None]

    def record(self, ev: FailsafeEvent) -> None:
        self.events.append(ev)
        self._unlogged.append(ev)

    def take_unlogged(self) -> list[FailsafeEvent]:
        """Events not yet handed to the process log (the runner drains them every tick)."""
        out, self._unlogged = self._unlogged, []
        return out


class ActionTarget(Protocol):
    """What an action needs of the vehicle."""

    mode: Mode
    armed: bool

    def set_mode(self, mode: Mode, *, reason: str = "") -> str | None: ...

    def disarm(self, reason: str = "") -> None: ...


_ACTION_MODE = {
    FailsafeAction.RTL: Mode.RTL,
    FailsafeAction.HOLD: Mode.HOLD,
    FailsafeAction.LOITER: Mode.LOITER,
}


def take_action(v: ActionTarget, action: FailsafeAction, reason: str, *,
                moving_only: bool = False) -> str:
    """Do ``action`` to the vehicle; returns what was done, for the log.

    Nothing happens while disarmed (the drives are already off) or, with ``moving_only``, in a
    mode that does not move the boat by itself (MANUAL, HOLD). HOLD is never left for another
    mode: it is already the safest state short of disarming. RTL and LOITER fall back to HOLD
    when they cannot be entered (no valid position, a drive or estimator failsafe).
    """
    if action == FailsafeAction.REPORT:
        return "reported only"
    if not v.armed:
        return "none (disarmed)"
    if moving_only and not v.mode.moves:
        return f"none ({v.mode.name} is not an autonomous mode)"
    if action == FailsafeAction.DISARM:
        v.set_mode(Mode.HOLD, reason=reason)  # HOLD is always allowed
        v.disarm(reason=reason)
        return "HOLD and disarmed"
    want = _ACTION_MODE[action]
    if v.mode is Mode.HOLD or v.mode is want:
        return f"none (already {v.mode.name})"
    why = v.set_mode(want, reason=reason)
    if why is None:
        return want.name
    v.set_mode(Mode.HOLD, reason=reason)
    return f"HOLD ({want.name} refused: {why})"
