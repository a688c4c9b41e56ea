"""Mission executor that knows no vehicle (ArduPilot AP_Mission style). Pure; time passed in.

Public API (stable)
-------------------
``MissionSequencer(items=(), *, home_seq0=True, default_acceptance_radius_m=3.0,
default_loiter_radius_m=10.0, distance_m=local_distance_m)``

- ``load(items)``: a new plan; state NOT_STARTED (or NO_MISSION), jump counters reset.
- ``start(t_s)``: run from the first item with jump counters reset (MAV_CMD_MISSION_START).
- ``resume(t_s)``: continue from the current item (restarting its navigation); a COMPLETE
  mission restarts from the beginning (ArduPilot); NO_MISSION stays put.
- ``pause(t_s)``: stop advancing (the vehicle left AUTO); ``resume`` continues.
- ``set_current(t_s, seq, reset_jumps=False) -> (ok, events)``: MISSION_SET_CURRENT /
  MAV_CMD_DO_SET_MISSION_CURRENT semantics (seq -1 = keep the item, only reset; reset also turns
  COMPLETE into PAUSED, as the MAVLink spec says).
- ``update(t_s, lat_deg, lon_deg) -> tuple[event, ...]``: feed the boat's position; returns what
  happened. Nothing happens unless the state is ACTIVE.
- ``set_home(lat_deg, lon_deg)``: home used by NAV_RETURN_TO_LAUNCH (the vehicle sets it when
  arming; DO_SET_HOME items change it; before either, the planned home at seq 0 is used).
- Read-only: ``state`` (MISSION_STATE_*), ``current_seq``, ``target`` (:class:`NavTarget` or
  ``None``), ``speed_m_s`` (``None`` = vehicle default), ``home``, ``total``, ``first_seq``
  (1 when the plan's seq 0 is home, 0 when it is a real item: ``mission.items.plan_home_seq0``).

Events (frozen): :class:`ItemStarted`, :class:`ItemReached` (→ MISSION_ITEM_REACHED),
:class:`CurrentChanged` (→ MISSION_CURRENT), :class:`SpeedChanged`, :class:`HomeChanged`,
:class:`MissionFinished`.

Execution rules (as AP_Mission does them)
-----------------------------------------
- Navigation commands are NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME,
  NAV_RETURN_TO_LAUNCH. The DO_/CONDITION_ items between two navigation commands form the
  "do block" of the second: they run, in order, once it has started; CONDITION_DELAY holds the
  rest of the block back for its delay. If the navigation command completes first, what is left
  of its do block is dropped (ArduPilot does the same).
- DO_JUMP is resolved while searching for the next navigation command: it jumps ``repeat`` times
  (param2; -1 = forever), then falls through. Counters reset on ``start`` and on a reset.
- NAV_WAYPOINT is reached within its acceptance radius (param2; 0/NaN → default) or, when it has
  no hold time, once the boat has passed the line through the waypoint perpendicular to the leg
  (ArduPilot Rover), to within :data:`PASS_LINE_TOLERANCE_M`. Then it holds for param1 s
  (target flagged ``loiter``) and completes.
- NAV_LOITER_TIME: reach the point, loiter param1 s, complete. NAV_LOITER_UNLIM: reach, loiter
  until the current item is changed. NAV_RETURN_TO_LAUNCH: go to home, complete on arrival.
- DO_CHANGE_SPEED: param2 > 0 sets the speed, -2 returns to the vehicle default (``None``), -1
  and 0 change nothing (0 as in ArduPilot Rover: a boat must not stall mid-mission).
- ``autocontinue`` is stored but not acted on (ArduPilot ignores it as well).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from mission.geo import local_distance_m, local_offset_m
from mission.items import NAV_COMMANDS, MissionItem, plan_home_seq0, position_deg

#: Upper bound on DO_JUMP resolutions while looking for one navigation command.
MAX_JUMP_STEPS = 65_536
#: A boat this close short of the line through a waypoint perpendicular to its leg counts as
#: past it. Twice the resolution of a MISSION_ITEM_INT position (1e-7 deg, 1.1 cm of latitude):
#: on a 90° corner the next leg runs along that line, and a boat riding it is on the line to
#: within the waypoints' quantisation, so a strict test would pass or not by rounding.
#: Guidance sizes its corners against the same tolerance (autopilot/guidance/plan.py).
PASS_LINE_TOLERANCE_M = 0.02


# --- Events and outputs ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ItemStarted:
    t_s: float  # s, caller's clock
    seq: int  # mission item started (navigation or do item)
    command: int  # MAV_CMD


@dataclass(frozen=True, slots=True)
class ItemReached:
    t_s: float
    seq: int  # navigation item whose position was reached (MISSION_ITEM_REACHED)


@dataclass(frozen=True, slots=True)
class CurrentChanged:
    t_s: float
    seq: int  # new current navigation item (MISSION_CURRENT)


@dataclass(frozen=True, slots=True)
class SpeedChanged:
    t_s: float
    seq: int  # the DO_CHANGE_SPEED item
    speed_m_s: float | None  # None = back to the vehicle's default speed


@dataclass(frozen=True, slots=True)
class HomeChanged:
    t_s: float
    seq: int  # the DO_SET_HOME item
    lat_deg: float
    lon_deg: float


@dataclass(frozen=True, slots=True)
class MissionFinished:
    t_s: float
    reason: str  # "complete", "no home for RTL", "jump loop"


MissionEvent = (
    ItemStarted | ItemReached | CurrentChanged | SpeedChanged | HomeChanged | MissionFinished
)


@dataclass(frozen=True, slots=True)
class NavTarget:
    """Where guidance should take the boat now."""

    seq: int  # navigation item
    command: int  # MAV_CMD of that item
    lat_deg: float  # target latitude
    lon_deg: float  # target longitude
    origin_lat_deg: float | None  # start of the leg (previous target or position at start)
    origin_lon_deg: float | None
    speed_m_s: float | None  # commanded speed; None = vehicle default
    loiter: bool  # True: keep station / loiter at the point (holding, loitering, arrived)
    loiter_radius_m: float  # radius to loiter at when ``loiter``
    acceptance_radius_m: float  # reached within this distance


# --- Sequencer ---------------------------------------------------------------------------------

_DO_SET_HOME = mavlink2.MAV_CMD_DO_SET_HOME
_DO_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED
_DO_JUMP = mavlink2.MAV_CMD_DO_JUMP
_CONDITION_DELAY = mavlink2.MAV_CMD_CONDITION_DELAY
_WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT
_LOITER_UNLIM = mavlink2.MAV_CMD_NAV_LOITER_UNLIM
_LOITER_TIME = mavlink2.MAV_CMD_NAV_LOITER_TIME
_RTL = mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH


class MissionSequencer:
    """Executes a stored mission against positions and times passed in (see module doc)."""

    def __init__(
        self,
        items: Sequence[MissionItem] = (),
        *,
        home_seq0: bool = True,
        default_acceptance_radius_m: float = 3.0,
        default_loiter_radius_m: float = 10.0,
        distance_m: Callable[[float, float, float, float], float] = local_distance_m,
    ) -> None:
        for name, v in (
            ("default_acceptance_radius_m", default_acceptance_radius_m),
            ("default_loiter_radius_m", default_loiter_radius_m),
        ):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r}; must be a finite number > 0")
        self.home_seq0 = home_seq0
        self.default_acceptance_radius_m = float(default_acceptance_radius_m)
        self.default_loiter_radius_m = float(default_loiter_radius_m)
        self._distance_m = distance_m
        self._home: tuple[float, float] | None = None
        self._home_from_vehicle = False
        self._position: tuple[float, float] | None = None
        self.load(items)

    # --- plan ----------------------------------------------------------------------------------

    def load(self, items: Sequence[MissionItem]) -> None:
        """Take a new plan; the mission stops (NOT_STARTED, or NO_MISSION when nothing to run)."""
        self._items: tuple[MissionItem, ...] = tuple(items)
        # seq 0 is home under ArduPilot's convention, unless this plan's seq 0 is a real item
        # (MAVSDK's Mission plugin: mission.items.plan_home_seq0)
        self._first = 1 if plan_home_seq0(self._items[0] if self._items else None,
                                          home_seq0=self.home_seq0) else 0
        self._jumps: dict[int, int] = {}
        self._nav: int | None = None
        self._phase = "idle"  # "approach" | "hold" | "loiter_unlim"
        self._phase_t_s = 0.0
        self._do_queue: list[int] = []
        self._do_wait_until_s: float | None = None
        self._speed_m_s: float | None = None
        self._origin: tuple[float, float] | None = None
        self._target_pos: tuple[float, float] | None = None
        self._resume_from: int | None = None
        self._current = self._first
        self._state = (
            mavlink2.MISSION_STATE_NOT_STARTED
            if len(self._items) > self._first
            else mavlink2.MISSION_STATE_NO_MISSION
        )
        if not self._home_from_vehicle:
            self._home = self._planned_home()

    def _planned_home(self) -> tuple[float, float] | None:
        if self._first == 1 and self._items:
            return position_deg(self._items[0])
        return None

    # --- read-only state -----------------------------------------------------------------------

    @property
    def state(self) -> int:
        """MISSION_STATE_* (NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE)."""
        return self._state

    @property
    def current_seq(self) -> int:
        """Current item (the navigation item being executed, or where execution will start)."""
        return self._current

    @property
    def first_seq(self) -> int:
        """The first executable seq of the loaded plan: 1 when its seq 0 is home, else 0."""
        return self._first

    @property
    def total(self) -> int:
        """Number of executable items (home excluded), as MISSION_CURRENT.total wants it."""
        return max(0, len(self._items) - self._first)

    @property
    def speed_m_s(self) -> float | None:
        return self._speed_m_s

    @property
    def jump_counts(self) -> dict[int, int]:
        """DO_JUMP item seq → jumps done so far (a copy), so a planner can look ahead."""
        return dict(self._jumps)

    @property
    def home(self) -> tuple[float, float] | None:
        """(lat_deg, lon_deg) used by RTL, or None."""
        return self._home

    @property
    def items(self) -> tuple[MissionItem, ...]:
        return self._items

    @property
    def target(self) -> NavTarget | None:
        """The navigation target while ACTIVE or PAUSED (None otherwise)."""
        if (
            self._nav is None
            or self._target_pos is None
            or self._state
            not in (
                mavlink2.MISSION_STATE_ACTIVE,
                mavlink2.MISSION_STATE_PAUSED,
            )
        ):
            return None
        item = self._items[self._nav]
        lat, lon = self._target_pos
        return NavTarget(
            seq=self._nav,
            command=item.command,
            lat_deg=lat,
            lon_deg=lon,
            origin_lat_deg=None if self._origin is None else self._origin[0],
            origin_lon_deg=None if self._origin is None else self._origin[1],
            speed_m_s=self._speed_m_s,
            loiter=self._phase in ("hold", "loiter_unlim"),
            loiter_radius_m=self._loiter_radius(item),
            acceptance_radius_m=self._acceptance_radius(item),
        )

    def set_home(self, lat_deg: float, lon_deg: float) -> None:
        """Set home (RTL target); a vehicle-set home survives later ``load`` calls."""
        if (
            not (math.isfinite(lat_deg) and math.isfinite(lon_deg))
            or abs(lat_deg) > 90
            or abs(lon_deg) > 180
        ):
            raise ValueError(f"home ({lat_deg!r}, {lon_deg!r}) is not a valid lat/lon in degrees")
        self._home = (float(lat_deg), float(lon_deg))
        self._home_from_vehicle = True

    # --- control -------------------------------------------------------------------------------

    def start(self, t_s: float) -> tuple[MissionEvent, ...]:
        """Start from the first item with jump counters reset."""
        if self._state == mavlink2.MISSION_STATE_NO_MISSION:
            return ()
        self._jumps.clear()
        self._speed_m_s = None
        self._state = mavlink2.MISSION_STATE_ACTIVE
        self._origin = self._position
        self._nav = None  # the new first leg starts where the boat is
        events: list[MissionEvent] = []
        self._advance(t_s, self._first, events)
        return tuple(events)

    def resume(self, t_s: float) -> tuple[MissionEvent, ...]:
        """Continue from the current item (its navigation restarts); COMPLETE → start over."""
        if self._state == mavlink2.MISSION_STATE_NO_MISSION:
            return ()
        if self._state == mavlink2.MISSION_STATE_ACTIVE:
            return ()
        if self._state == mavlink2.MISSION_STATE_COMPLETE:
            return self.start(t_s)
        events: list[MissionEvent] = []
        self._state = mavlink2.MISSION_STATE_ACTIVE
        self._origin = self._position
        if self._resume_from is not None or self._nav is None:
            index = self._current if self._resume_from is None else self._resume_from
            self._resume_from = None
            self._nav = None
            self._advance(t_s, index, events)
        else:
            self._start_nav(t_s, self._nav, events, announce=False)
        return tuple(events)

    def pause(self, t_s: float) -> tuple[MissionEvent, ...]:
        """Stop advancing (state PAUSED) until :meth:`resume`."""
        if self._state == mavlink2.MISSION_STATE_ACTIVE:
            self._state = mavlink2.MISSION_STATE_PAUSED
        return ()

    def set_current(
        self, t_s: float, seq: int, reset_jumps: bool = False
    ) -> tuple[bool, tuple[MissionEvent, ...]]:
        """Make ``seq`` the current item (see module doc). Returns (accepted, events).

        ``seq`` = -1 keeps the current item (only meaningful with ``reset_jumps``); seq 0 under
        the home convention means the first real item. Out of range → (False, ()).
        """
        n = len(self._items)
        if seq == -1:
            if reset_jumps:
                self._reset()
            return True, ()
        if n <= self._first or not 0 <= seq < n:
            return False, ()
        seq = max(seq, self._first)
        if reset_jumps:
            self._reset()
        events: list[MissionEvent] = []
        if self._state == mavlink2.MISSION_STATE_ACTIVE:
            self._origin = self._position
            self._nav = None  # "on the shortest path": the leg starts where the boat is
            self._advance(t_s, seq, events)
        else:
            self._resume_from = seq
            self._nav = None
            if self._current != seq:
                self._current = seq
                events.append(CurrentChanged(t_s, seq))
        return True, tuple(events)

    def _reset(self) -> None:
        self._jumps.clear()
        if self._state == mavlink2.MISSION_STATE_COMPLETE:
            self._state = mavlink2.MISSION_STATE_PAUSED
            self._resume_from = self._current

    # --- execution -----------------------------------------------------------------------------

    def note_position(self, lat_deg: float, lon_deg: float) -> None:
        """Where the boat is, without advancing (the vehicle outside AUTO): a later start or
        resume begins its first leg here, so that leg has a start and the passed-line rule."""
        if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)
                and -90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
            raise ValueError(f"position ({lat_deg!r}, {lon_deg!r}) is not a valid lat/lon in "
                             "degrees")
        self._position = (float(lat_deg), float(lon_deg))

    def update(self, t_s: float, lat_deg: float, lon_deg: float) -> tuple[MissionEvent, ...]:
        """Advance with the boat at (lat_deg, lon_deg) at time ``t_s``."""
        self._position = (float(lat_deg), float(lon_deg))
        if self._state != mavlink2.MISSION_STATE_ACTIVE or self._nav is None:
            return ()
        events: list[MissionEvent] = []
        if self._verify_nav(t_s, events):
            self._complete_nav(t_s, events)
        else:
            self._run_do_block(t_s, events)
        return tuple(events)

    def _acceptance_radius(self, item: MissionItem) -> float:
        if item.command == _WAYPOINT and math.isfinite(item.param2) and item.param2 > 0:
            return item.param2
        return self.default_acceptance_radius_m

    def _loiter_radius(self, item: MissionItem) -> float:
        if item.command in (_LOITER_UNLIM, _LOITER_TIME) and math.isfinite(item.param3):
            if item.param3 != 0:
                return abs(item.param3)
        return self.default_loiter_radius_m

    def _advance(self, t_s: float, index: int, events: list[MissionEvent]) -> None:
        """Search from ``index`` for the next navigation command (resolving DO_JUMP) and start it,
        with the do items met on the way as its do block."""
        items = self._items
        do_block: list[int] = []
        steps = 0
        i = index
        while True:
            if i >= len(items):
                # The do items at the tail still run (e.g. a final DO_CHANGE_SPEED), then finish.
                self._nav = None
                self._do_queue = do_block
                self._do_wait_until_s = None
                self._run_do_block(t_s, events, final=True)
                self._finish(t_s, "complete", events)
                return
            item = items[i]
            if item.command == _DO_JUMP:
                repeat, done = int(item.param2), self._jumps.get(i, 0)
                if repeat == -1 or done < repeat:
                    self._jumps[i] = done + 1
                    i = int(item.param1)
                else:
                    i += 1
                steps += 1
                if steps > MAX_JUMP_STEPS:
                    self._finish(t_s, "jump loop", events)
                    return
                continue
            if item.command in NAV_COMMANDS:
                break
            do_block.append(i)
            i += 1
        self._do_queue = do_block
        self._do_wait_until_s = None
        if not self._start_nav(t_s, i, events):
            return
        self._run_do_block(t_s, events)

    def _start_nav(
        self, t_s: float, i: int, events: list[MissionEvent], announce: bool = True
    ) -> bool:
        item = self._items[i]
        if self._nav is not None and self._target_pos is not None and announce:
            self._origin = self._target_pos
        if item.command == _RTL:
            if self._home is None:
                self._finish(t_s, "no home for RTL", events)
                return False
            pos = self._home
        else:
            pos = position_deg(item)
        self._nav = i
        self._target_pos = pos
        self._phase = "approach"
        self._phase_t_s = t_s
        if self._current != i:
            self._current = i
            events.append(CurrentChanged(t_s, i))
        events.append(ItemStarted(t_s, i, item.command))
        return True

    def _verify_nav(self, t_s: float, events: list[MissionEvent]) -> bool:
        """True when the current navigation command is complete."""
        assert self._nav is not None and self._target_pos is not None
        item = self._items[self._nav]
        if self._phase == "approach":
            if self._position is None:
                return False
            lat, lon = self._position
            tlat, tlon = self._target_pos
            reached = self._distance_m(lat, lon, tlat, tlon) <= self._acceptance_radius(item)
            if not reached and item.command == _WAYPOINT and item.param1 == 0:
                reached = self._passed(lat, lon)
            if not reached:
                return False
            events.append(ItemReached(t_s, self._nav))
            self._phase_t_s = t_s
            if item.command == _WAYPOINT:
                if item.param1 > 0:
                    self._phase = "hold"
                    return False
                return True
            if item.command == _LOITER_TIME:
                self._phase = "hold"
                return item.param1 <= 0
            if item.command == _LOITER_UNLIM:
                self._phase = "loiter_unlim"
                return False
            return True  # RTL: arrived
        if self._phase == "hold":
            return t_s - self._phase_t_s >= item.param1
        return False  # loiter_unlim never completes by itself

    def _passed(self, lat: float, lon: float) -> bool:
        """Past the line through the target perpendicular to the leg (ArduPilot Rover), to
        within :data:`PASS_LINE_TOLERANCE_M`."""
        if self._origin is None or self._target_pos is None:
            return False
        tlat, tlon = self._target_pos
        leg_n, leg_e = local_offset_m(self._origin[0], self._origin[1], tlat, tlon)
        if math.hypot(leg_n, leg_e) < 1e-3:
            return False
        off_n, off_e = local_offset_m(tlat, tlon, lat, lon)
        along_m = (leg_n * off_n + leg_e * off_e) / math.hypot(leg_n, leg_e)
        return along_m > -PASS_LINE_TOLERANCE_M

    def _complete_nav(self, t_s: float, events: list[MissionEvent]) -> None:
        assert self._nav is not None
        self._advance(t_s, self._nav + 1, events)

    def _run_do_block(self, t_s: float, events: list[MissionEvent], final: bool = False) -> None:
        while self._do_queue:
            if self._do_wait_until_s is not None:
                if t_s < self._do_wait_until_s or final:
                    return
                self._do_wait_until_s = None
            i = self._do_queue.pop(0)
            item = self._items[i]
            events.append(ItemStarted(t_s, i, item.command))
            if item.command == _DO_CHANGE_SPEED:
                speed = item.param2
                if speed == -2.0:
                    self._speed_m_s = None
                    events.append(SpeedChanged(t_s, i, None))
                elif speed > 0:
                    self._speed_m_s = speed
                    events.append(SpeedChanged(t_s, i, speed))
            elif item.command == _DO_SET_HOME:
                pos = self._position if item.param1 == 1.0 else position_deg(item)
                if pos is not None:
                    self._home = pos
                    self._home_from_vehicle = True
                    events.append(HomeChanged(t_s, i, pos[0], pos[1]))
            elif item.command == _CONDITION_DELAY:
                self._do_wait_until_s = t_s + item.param1
                if final:
                    return

    def _finish(self, t_s: float, reason: str, events: list[MissionEvent]) -> None:
        self._state = mavlink2.MISSION_STATE_COMPLETE
        self._nav = None
        self._phase = "idle"
        self._do_queue = []
        events.append(MissionFinished(t_s, reason))
