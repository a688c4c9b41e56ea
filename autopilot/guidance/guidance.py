"""Guidance: from the mission (or a GUIDED/RTL/HOLD/LOITER target) to the reference vessel.

One object, one verb, time passed in, no transport::

    out = guidance.update(t_s, nav_state, request, mission)

``out.reference`` is a short :class:`~autopilot.trajectory.Trajectory` window (from ``t_s``,
``reference.window_s`` long) of the virtual reference vessel (x_d, y_d, ψ_d, u_d, v_d, r_d) —
what the RDO-MPC samples over its horizon and the LOS + PID fallback samples at ``t_s``, so both
controllers take the same reference. ``out.status`` is for logs and telemetry; ``out.events``
says when a plan was (re)built or station keeping began.

Progress stays where it is today: the caller feeds the boat's position to the
:class:`~mission.sequencer.MissionSequencer` (``MissionGlue.update`` on the vehicle), which emits
MISSION_CURRENT / MISSION_ITEM_REACHED; guidance only *reads* it through :class:`MissionView`
and plans ahead from the current item, unrolling DO_JUMPs with the sequencer's jump counters
and applying DO_CHANGE_SPEED items to the legs after them.

The reference vessel moves along the plan at the planned speed v(s), and waits for a boat that
lags: ṡ = g v(s), g = clip(1 − (lag − wait_start)/wait_span, 0, 1), lag the arc length between
the reference and the boat's projection. Every new plan starts at the reference's own state
(pose, sideslip, speed), so the reference is continuous across replans; only a boat that is far
from the reference (start, after RTL or a failsafe) gets a plan from its own pose, and then the
reference starts at the boat — also without a jump for the controller.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.allocation import Allocator
from autopilot.control.base import InputLimits
from autopilot.gnc import sat, wrap_pi
from autopilot.guidance.config import GuidanceConfig, load_guidance_config
from autopilot.guidance.plan import Plan, PlanWaypoint, StartState, accel_limits, build_plan
from autopilot.guidance.station import (
    PendulumHeading,
    Weathervane,
    current_force_ned,
    hold_axis_offset,
)
from autopilot.guidance.turning import TurnTable
from autopilot.messages import VesselState
from autopilot.trajectory import Trajectory
from autopilot.vessel import HullParams
from mission.items import MissionItem, position_deg
from mission.sequencer import NavTarget

_WAYPOINT = mavlink2.MAV_CMD_NAV_WAYPOINT
_LOITER_UNLIM = mavlink2.MAV_CMD_NAV_LOITER_UNLIM
_LOITER_TIME = mavlink2.MAV_CMD_NAV_LOITER_TIME
_RTL = mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH
_DO_JUMP = mavlink2.MAV_CMD_DO_JUMP
_DO_CHANGE_SPEED = mavlink2.MAV_CMD_DO_CHANGE_SPEED
_NAV = frozenset({_WAYPOINT, _LOITER_UNLIM, _LOITER_TIME, _RTL})
_ACTIVE = (mavlink2.MISSION_STATE_ACTIVE, mavlink2.MISSION_STATE_PAUSED)
_STOPPED_M_S = 0.05  # a reference slower than this at its plan's end has arrived


class GuidanceMode(enum.Enum):
    IDLE = "idle"  # no reference (disarmed, MANUAL)
    AUTO = "auto"  # the mission
    GUIDED = "guided"  # go to ``target_ned_m`` and hold there
    RTL = "rtl"  # go to home or the nearest rally point and hold there
    HOLD = "hold"  # stop (straight ahead, at the planned deceleration) and hold that point
    LOITER = "loiter"  # hold ``target_ned_m`` (None: stop and hold, as HOLD)


@dataclass(frozen=True, slots=True)
class GuidanceRequest:
    """What the vehicle asks of guidance this tick (positions local NED, metres)."""

    t_s: float
    mode: GuidanceMode
    cruise_speed_m_s: float  # the cruise-speed parameter (used when nothing else sets a speed)
    speed_override_m_s: float | None = None  # DO_CHANGE_SPEED sent as a command (None: none)
    target_ned_m: tuple[float, float] | None = None  # GUIDED goto / LOITER point (north, east)
    home_ned_m: tuple[float, float] | None = None  # RTL home (north, east)
    rally_ned_m: tuple[tuple[float, float], ...] = ()  # rally points (north, east)
    # resultant environmental force on the hull (N, NED); None: from the current estimate in
    # the navigation state (current_force_ned)
    disturbance_ned_N: tuple[float, float] | None = None


class MissionView(Protocol):
    """What guidance reads of the mission (a :class:`~mission.sequencer.MissionSequencer`)."""

    @property
    def state(self) -> int: ...  # MISSION_STATE_*

    @property
    def current_seq(self) -> int: ...

    @property
    def target(self) -> NavTarget | None: ...

    @property
    def items(self) -> tuple[MissionItem, ...]: ...

    @property
    def speed_m_s(self) -> float | None: ...

    @property
    def home(self) -> tuple[float, float] | None: ...  # (lat_deg, lon_deg)

    @property
    def jump_counts(self) -> Mapping[int, int]: ...

    @property
    def first_seq(self) -> int: ...  # 1 when the plan's seq 0 is home, else 0

    default_acceptance_radius_m: float  # for items whose param2 gives none


class LocalFrame(Protocol):
    """lat/lon → local NED (e.g. :class:`~autopilot.vehicle.geo.GeoOrigin`)."""

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]: ...


@dataclass(frozen=True, slots=True)
class GuidanceStatus:
    """For logs and telemetry; consumed by no controller."""

    t_s: float
    mode: str  # GuidanceMode value
    phase: str  # "idle" | "path" | "station"
    plan_count: int  # plans built so far
    s_m: float  # reference arc length on the current plan
    plan_length_m: float
    target_seq: int  # mission item the plan is heading for (-1: none / not a mission)
    cross_track_m: float  # boat's distance from the planned path, positive to starboard
    along_track_lag_m: float  # reference ahead of the boat's projection (m)
    wait_factor: float  # g: 1 = the reference runs at the planned speed, 0 = it waits
    reference_speed_m_s: float
    hold_heading_rad: float  # station keeping: the weathervane heading (NaN otherwise)
    hold_x_m: float  # station-keeping point (NaN otherwise)
    hold_y_m: float
    crab_rad: float = 0.0  # ψ offset into the current at the reference (ψ_d = χ − crab)
    current_n_m_s: float = 0.0  # the integral current estimate (NED, m/s)
    current_e_m_s: float = 0.0
    # station keeping: how far the reference point is moved ahead of the hold point along the
    # hold axis by the along-axis integral (m; 0 off, NaN when not holding)
    hold_shift_m: float = math.nan


@dataclass(frozen=True, slots=True)
class Replanned:
    t_s: float
    reason: str  # why a new plan was built
    start: str  # "reference" (continuous) or "boat" (rejoin from the boat's pose)
    plan_length_m: float
    first_seq: int  # first mission item planned (-1: not a mission)


@dataclass(frozen=True, slots=True)
class StationKeepingStarted:
    t_s: float
    x_m: float  # hold point, north
    y_m: float  # east
    heading_rad: float  # initial hold heading


GuidanceEvent = Replanned | StationKeepingStarted


@dataclass(frozen=True)
class GuidanceOutput:
    reference: Trajectory | None
    status: GuidanceStatus
    events: tuple[GuidanceEvent, ...] = field(default_factory=tuple)


def _is_stop_item(item: MissionItem) -> bool:
    if item.command in (_RTL, _LOITER_UNLIM, _LOITER_TIME):
        return True
    return item.command == _WAYPOINT and math.isfinite(item.param1) and item.param1 > 0.0


def upcoming_waypoints(
    mission: MissionView,
    frame: LocalFrame,
    default_speed_m_s: float,
    override_m_s: float | None,
    max_items: int,
) -> tuple[list[PlanWaypoint], tuple[float, float] | None]:
    """The current navigation target and the ones after it, as planned waypoints.

    Walks the items like the sequencer does (DO_JUMP with a copy of its jump counters,
    DO_CHANGE_SPEED applying to the legs after it) up to the first stop (hold time, loiter,
    RTL, the last item) or ``max_items``. Returns (waypoints, leg origin in NED or ``None``).
    """
    tgt = mission.target
    if tgt is None:
        return [], None
    items = mission.items
    first = mission.first_seq
    speed = override_m_s if override_m_s is not None else (
        mission.speed_m_s if mission.speed_m_s is not None else default_speed_m_s)
    x, y = frame.to_ned(tgt.lat_deg, tgt.lon_deg)
    item = items[tgt.seq]
    stop = tgt.loiter or _is_stop_item(item)
    default_acc = float(getattr(mission, "default_acceptance_radius_m", math.inf))
    out = [PlanWaypoint(tgt.seq, x, y, speed, stop, tgt.acceptance_radius_m,
                        item.command == _WAYPOINT and tgt.origin_lat_deg is not None)]
    origin = None
    if tgt.origin_lat_deg is not None and tgt.origin_lon_deg is not None:
        origin = frame.to_ned(tgt.origin_lat_deg, tgt.origin_lon_deg)
    if stop:
        return out, origin
    jumps = dict(mission.jump_counts)
    i = tgt.seq + 1
    steps = 0
    while len(out) < max_items and steps < 10_000:
        steps += 1
        if i >= len(items):
            break
        it = items[i]
        if it.command == _DO_JUMP:
            repeat, done = int(it.param2), jumps.get(i, 0)
            if repeat == -1 or done < repeat:
                jumps[i] = done + 1
                i = max(int(it.param1), first)
            else:
                i += 1
            continue
        if it.command == _DO_CHANGE_SPEED:
            if it.param2 == -2.0:
                speed = default_speed_m_s
            elif it.param2 > 0:
                speed = float(it.param2)
            i += 1
            continue
        if it.command in _NAV:
            if it.command == _RTL:
                if mission.home is None:
                    break
                px, py = frame.to_ned(*mission.home)
            else:
                px, py = frame.to_ned(*position_deg(it))
            st = _is_stop_item(it)
            acc = it.param2 if (it.command == _WAYPOINT and math.isfinite(it.param2)
                                and it.param2 > 0) else default_acc
            out.append(PlanWaypoint(i, px, py, speed, st, acc, it.command == _WAYPOINT))
            if st:
                return out, origin
        i += 1
    else:
        return out, origin  # look-ahead limit: the plan is truncated
    out[-1] = replace(out[-1], stop=True)
    return out, origin


class Guidance:
    """Mission → reference vessel (see the module docstring).

    Parameters
    ----------
    hull : the controller's nominal hull (turn table, sideslip, accelerations).
    limits : the controller's box on (τ_u, τ_r).
    frame : lat/lon → local NED.
    cfg : guidance parameters (default ``config/guidance.yaml``).
    alloc : the thrusters' allocator (tightens the turn table to the exact attainable yaw).
    """

    def __init__(
        self,
        hull: HullParams,
        limits: InputLimits,
        frame: LocalFrame,
        cfg: GuidanceConfig | None = None,
        alloc: Allocator | None = None,
    ) -> None:
        self.cfg = cfg or load_guidance_config()
        self.hull = hull
        self.limits = limits
        self.frame = frame
        self.table = TurnTable.build(hull, limits, self.cfg.turning, self.cfg.speed, alloc)
        # integral (equivalent) current estimate, NED m/s: the environment's, kept by reset()
        self._c_int = np.zeros(2)
        self.reset()

    def reset(self) -> None:
        """Forget every plan (the next update starts from the boat)."""
        self._plan: Plan | None = None
        self._leg_origin: tuple[float, float] | None = None
        self._tt: np.ndarray | None = None  # nominal time along the plan, per grid point
        self._acc = np.zeros(0)  # nominal acceleration in each grid cell
        self._s = 0.0
        self._g = 1.0
        self._t_prev: float | None = None
        self._wp_index = 0
        self._key: tuple | None = None
        self._mode: GuidanceMode | None = None
        self._sk: PendulumHeading | Weathervane | None = None
        self._sk_point: tuple[float, float] | None = None
        # where station keeping holds once a plan ending at ``_station_wp`` ends (None: the
        # plan's end); kept across a rejoin that replans to the same waypoint
        self._station_at: tuple[float, float] | None = None
        self._station_wp: tuple[float, float] | None = None
        self._plan_count = 0
        self._last_ref: tuple[float, float, float, float, float] | None = None
        self._last_window: Trajectory | None = None
        self._fresh = False
        self._last_rejoin_t: float | None = None
        self._xt = math.nan  # boat's cross-track / along-track lag on the plan (status)
        self._lag = math.nan
        self._mission_id: int | None = None
        self._crab = 0.0  # crab angle at the reference now (status)
        self._sk_int = 0.0  # integral of the offset from the hold axis (station keeping), m·s
        self._sk_shift = 0.0  # the pendulum hold's point moved ahead along its axis, m
        # station keeping's return to its point: (s, v), the reference's place along the hold
        # axis relative to P (m, < 0 behind) and its speed towards P (m/s); None: held at P
        self._sk_return: tuple[float, float] | None = None
        # turn on the spot before a plan: (t0, x, y, ψ0, turn, waypoints, origin, reason)
        self._pivot: tuple | None = None

    @property
    def plan(self) -> Plan | None:
        return self._plan

    # ------------------------------------------------------------------ helpers
    def _speed_for(self, req: GuidanceRequest, mission_speed: float | None = None) -> float:
        if req.speed_override_m_s is not None:
            return req.speed_override_m_s
        return mission_speed if mission_speed is not None else req.cruise_speed_m_s

    def _start_state(self, nav: VesselState) -> tuple[StartState, str]:
        """Start from the reference (where the last window puts it now) when the boat is near
        it, else from the boat."""
        rj = self.cfg.rejoin
        if self._last_window is not None:
            r = self._last_window.sample(nav.t_s if self._t_prev is None else self._t_prev)
            speed = math.hypot(r.u_m_s, r.v_m_s)
            beta = math.atan2(r.v_m_s, r.u_m_s) if speed > 1e-6 else 0.0
            x, y, psi = r.x_m, r.y_m, r.psi_rad
            d = math.hypot(nav.x_m - x, nav.y_m - y)
            dpsi = abs(float(wrap_pi(nav.psi_rad - psi)))
            if d <= rj.replan_distance_m and dpsi <= rj.replan_heading_rad:
                return StartState(x, y, psi, beta, speed), "reference"
        return self._boat_start(nav)

    @staticmethod
    def _boat_start(nav: VesselState) -> tuple[StartState, str]:
        u, v = nav.u_m_s, nav.v_m_s
        ground = math.hypot(u, v)
        if u <= 0.0 or ground < 0.3:
            return StartState(nav.x_m, nav.y_m, nav.psi_rad, 0.0, max(u, 0.0)), "boat"
        return StartState(nav.x_m, nav.y_m, nav.psi_rad, math.atan2(v, u), ground), "boat"

    def _new_plan(
        self, t_s: float, nav: VesselState, wps: list[PlanWaypoint],
        origin: tuple[float, float] | None, reason: str, events: list[GuidanceEvent],
        start: tuple[StartState, str] | None = None,
    ) -> None:
        start, kind = self._start_state(nav) if start is None else start
        pv = self.cfg.pivot
        if pv.enabled and wps and start.speed_m_s <= pv.max_speed_m_s:
            w = wps[0]
            if origin is not None and math.hypot(start.x_m - origin[0],
                                                 start.y_m - origin[1]) < pv.on_origin_m:
                course = math.atan2(w.y_m - origin[1], w.x_m - origin[0])
            else:
                course = math.atan2(w.y_m - start.y_m, w.x_m - start.x_m)
            turn = float(wrap_pi(course - start.psi_rad))
            far = math.hypot(w.x_m - start.x_m, w.y_m - start.y_m) > pv.on_origin_m
            if far and abs(turn) > pv.min_turn_rad:
                # at rest and pointing away: turn on the spot first (a plan from rest would
                # need a loop of R_min(min speed) around the start), then plan straight on
                self._plan = None
                self._sk = None
                self._sk_point = None
                self._pivot = (t_s, start.x_m, start.y_m, start.psi_rad, turn, wps, origin,
                               reason)
                events.append(Replanned(t_s, reason + ": turn on the spot first", kind,
                                        0.0, w.seq))
                return
        plan = build_plan(start, origin, wps, self.table, self.hull, self.limits, self.cfg,
                          direct_join=kind == "boat")
        self._set_plan(plan, origin if origin is not None else (start.x_m, start.y_m))
        events.append(Replanned(t_s, reason, kind, plan.length_m, wps[0].seq if wps else -1))

    def _pivot_angle(self, tau_s: np.ndarray, turn: float) -> tuple[np.ndarray, np.ndarray]:
        """(angle turned, rate) ``tau_s`` after a pivot of ``turn`` rad began: a trapezoid
        in the rate (accelerate, hold ``rate_rad_s``, decelerate), ending at rest."""
        pv = self.cfg.pivot
        w, a = pv.rate_rad_s, pv.accel_rad_s2
        big = abs(turn)
        t_a = w / a
        if a * t_a * t_a >= big:  # triangular
            t_a = math.sqrt(big / a)
            w = a * t_a
        t_c = (big - a * t_a * t_a) / w
        t_end = 2.0 * t_a + t_c
        tau = np.clip(np.asarray(tau_s, dtype=float), 0.0, t_end)
        ang = np.where(tau < t_a, 0.5 * a * tau**2,
                       np.where(tau < t_a + t_c, 0.5 * a * t_a**2 + w * (tau - t_a),
                                big - 0.5 * a * (t_end - tau) ** 2))
        rate = np.where(tau < t_a, a * tau, np.where(tau < t_a + t_c, w, a * (t_end - tau)))
        sgn = 1.0 if turn >= 0 else -1.0
        return sgn * ang, sgn * rate

    def _pivot_end_s(self, turn: float) -> float:
        pv = self.cfg.pivot
        w, a, big = pv.rate_rad_s, pv.accel_rad_s2, abs(turn)
        t_a = w / a
        if a * t_a * t_a >= big:
            return 2.0 * math.sqrt(big / a)
        return 2.0 * t_a + (big - a * t_a * t_a) / w

    def _set_plan(self, plan: Plan, leg_origin: tuple[float, float]) -> None:
        self._pivot = None
        self._plan = plan
        self._leg_origin = leg_origin  # where the plan's first leg starts (its polyline)
        v = plan.speed_m_s
        # constant acceleration in each grid cell: the time through it is 2 Δs / (v_i + v_i+1)
        vm = np.maximum(0.5 * (v[1:] + v[:-1]), 1e-3)
        self._tt = np.concatenate([[0.0], np.cumsum(np.diff(plan.s_m) / vm)])
        self._acc = (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * np.maximum(np.diff(plan.s_m), 1e-12))
        self._s = 0.0
        self._g = 1.0
        self._wp_index = 0
        self._sk = None
        self._sk_point = None
        last = plan.waypoints[-1] if plan.waypoints else None
        if last is None or self._station_wp != (last.x_m, last.y_m):
            self._station_at = self._station_wp = None
        self._plan_count += 1
        self._fresh = True  # the plan starts at this tick's reference: do not advance it now

    def _at_time(self, tau_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(s, v) of the nominal motion along the plan at nominal times ``tau_s``: within a cell
        the reference accelerates uniformly, so s(τ) is exact (no step in speed at a stop)."""
        plan, tt = self._plan, self._tt
        assert plan is not None and tt is not None
        tau = np.clip(np.asarray(tau_s, dtype=float), 0.0, tt[-1])
        i = np.clip(np.searchsorted(tt, tau, side="right") - 1, 0, tt.size - 2)
        dt = tau - tt[i]
        v0 = plan.speed_m_s[i]
        a = self._acc[i]
        v = np.maximum(v0 + a * dt, 0.0)
        s = np.minimum(plan.s_m[i] + v0 * dt + 0.5 * a * dt * dt, plan.s_m[i + 1])
        return s, v

    def _time_at(self, s_m: float) -> float:
        """Inverse of :meth:`_at_time` for one arc length."""
        plan, tt = self._plan, self._tt
        assert plan is not None and tt is not None
        i = sat(int(np.searchsorted(plan.s_m, s_m, side="right")) - 1, 0, tt.size - 2)
        ds = s_m - float(plan.s_m[i])
        v0, a = float(plan.speed_m_s[i]), float(self._acc[i])
        if abs(a) < 1e-9:
            dt = ds / max(v0, 1e-3)
        else:
            disc = max(v0 * v0 + 2.0 * a * ds, 0.0)
            dt = (math.sqrt(disc) - v0) / a
        return float(tt[i]) + sat(dt, 0.0, float(tt[i + 1] - tt[i]))

    def _stop_point(self, nav: VesselState) -> list[PlanWaypoint]:
        """A single stop straight ahead of the reference (or boat) at the planned deceleration.
        """
        start, _kind = self._start_state(nav)
        u = start.speed_m_s
        _a, d = accel_limits(self.hull, self.limits, self.cfg, np.array([u]))
        dist = max(u * u / (2.0 * float(d[0])) * 1.3, 2.0)
        chi = start.psi_rad + start.beta_rad
        return [PlanWaypoint(-1, start.x_m + dist * math.cos(chi),
                             start.y_m + dist * math.sin(chi), max(u, 0.5), True)]

    def _start_station(self, t_s: float, x: float, y: float, psi: float,
                       events: list[GuidanceEvent]) -> None:
        sk = self.cfg.station_keeping
        self._sk = (PendulumHeading(sk.pendulum, sk.lookahead_m, sk.max_correction_rad, psi)
                    if sk.heading_law == "pendulum" else Weathervane(sk, psi))
        self._sk_int = 0.0
        self._sk_shift = 0.0
        self._sk_return = None
        self._pivot = None
        self._sk_point = (x, y)
        events.append(StationKeepingStarted(t_s, x, y, psi))

    def _station_here(self, t_s: float, nav: VesselState, events: list[GuidanceEvent]) -> None:
        start, _k = self._start_state(nav)
        self._plan = None
        self._start_station(t_s, start.x_m, start.y_m, start.psi_rad, events)

    # ------------------------------------------------------------------ the step
    def update(
        self,
        t_s: float,
        nav: VesselState,
        request: GuidanceRequest,
        mission: MissionView | None = None,
    ) -> GuidanceOutput:
        """One guidance step at time ``t_s`` (s, the caller's clock).

        Parameters
        ----------
        t_s : now; must not go backwards.
        nav : the navigation state (estimate or truth), local NED.
        request : mode and targets.
        mission : the mission (needed in AUTO).

        Returns
        -------
        GuidanceOutput with the reference window (``None`` in IDLE), status and events.
        """
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        if self._t_prev is not None and t_s < self._t_prev - 1e-9:
            raise ValueError(f"time went backwards: {t_s} after {self._t_prev}")
        if not isinstance(request.mode, GuidanceMode):
            raise TypeError(f"request.mode must be a GuidanceMode, got {request.mode!r}")
        if not (math.isfinite(request.cruise_speed_m_s) and request.cruise_speed_m_s > 0):
            raise ValueError(
                f"cruise_speed_m_s must be a finite number > 0, got {request.cruise_speed_m_s!r}")
        dt = 0.0 if self._t_prev is None else t_s - self._t_prev
        self._t_prev = t_s
        events: list[GuidanceEvent] = []
        mode = request.mode
        mode_changed = mode != self._mode
        self._mode = mode
        if mode is GuidanceMode.IDLE:
            self._plan = None
            self._pivot = None
            self._sk = None
            self._last_ref = None
            self._last_window = None
            self._key = None
            return GuidanceOutput(None, self._status(t_s, nav, "idle"), ())

        if mode is GuidanceMode.AUTO:
            self._update_auto(t_s, nav, request, mission, mode_changed, events)
        elif mode is GuidanceMode.GUIDED:
            if request.target_ned_m is None:
                raise ValueError("GUIDED needs request.target_ned_m (north, east)")
            key = ("guided", request.target_ned_m, self._speed_for(request))
            if key != self._key:
                self._key = key
                tx, ty = request.target_ned_m
                # GUIDED just entered under way holds the stopping point, as LOITER does
                if not (mode_changed and self._brake_to(t_s, nav, (tx, ty), events)):
                    self._new_plan(t_s, nav, [PlanWaypoint(-1, tx, ty, self._speed_for(request),
                                                           True)], None, "guided target", events)
        elif mode is GuidanceMode.RTL:
            if mode_changed or self._key is None or self._key[0] != "rtl":
                pts = ([request.home_ned_m] if request.home_ned_m is not None else []) + list(
                    request.rally_ned_m)
                if not pts:
                    raise ValueError("RTL needs request.home_ned_m or a rally point")
                best = min(pts, key=lambda p: math.hypot(p[0] - nav.x_m, p[1] - nav.y_m))
                self._key = ("rtl", best)
                self._new_plan(t_s, nav, [PlanWaypoint(-1, best[0], best[1],
                                                       self._speed_for(request), True)],
                               None, "rtl", events)
        else:  # HOLD / LOITER
            point = request.target_ned_m if mode is GuidanceMode.LOITER else None
            key = (mode.value, point)
            if mode_changed or key != self._key:
                self._key = key
                self._hold(t_s, nav, point, events)

        if not events:
            self._rejoin_if_far(t_s, nav, request, mission, events)
        if not events:
            self._return_to_missed_waypoint(t_s, nav, request, mission, events)
        return self._advance_and_window(t_s, dt, nav, request, events)

    def _return_to_missed_waypoint(
        self, t_s: float, nav: VesselState, req: GuidanceRequest, mission: MissionView | None,
        events: list[GuidanceEvent],
    ) -> None:
        """The boat has left the sequencer's current waypoint behind on the plan without the
        sequencer counting it (it passed outside the acceptance radius of a waypoint it can
        only reach within that radius: the first leg without a known start, a turn sharper
        than the passed rule allows): plan again through that waypoint instead of running the
        reference on along a mission the sequencer does not follow. With the waypoint still
        the target, the new plan joins the path at or before it (:func:`build_plan`)."""
        plan = self._plan
        if (self._mode is not GuidanceMode.AUTO or mission is None or plan is None
                or self._sk is not None or self._pivot is not None):
            return
        tgt = mission.target
        if tgt is None or mission.state not in _ACTIVE or self._wp_index >= len(plan.waypoints):
            return
        w = plan.waypoints[self._wp_index]
        s_w = plan.waypoint_s_m[self._wp_index]
        if w.seq != tgt.seq or w.stop or not math.isfinite(s_w):
            return
        # left behind: the boat's projection is past the end of the waypoint's fillet (past
        # the waypoint itself when it is not rounded) by more than its acceptance radius. A
        # fillet the passed rule applies to crosses the waypoint's passed line before its end
        # (turns below 90°), so a waypoint the sequencer can count that way is never "missed".
        i = min(int(np.searchsorted(plan.s_m, s_w)), plan.s_m.size - 1)
        straight = np.flatnonzero(np.abs(plan.kappa_per_m[i:]) < 1e-9)
        s_end = float(plan.s_m[i + straight[0]]) if straight.size else plan.length_m
        reach = w.acceptance_radius_m if math.isfinite(w.acceptance_radius_m) else 0.0
        s_boat, _xt = plan.nearest_s(nav.x_m, nav.y_m, self._s - 60.0, self._s + 20.0)
        if s_boat <= s_end + reach:
            return
        if self._last_rejoin_t is not None and t_s - self._last_rejoin_t < 5.0:
            return
        self._last_rejoin_t = t_s
        wps, origin = upcoming_waypoints(mission, self.frame, req.cruise_speed_m_s,
                                         req.speed_override_m_s,
                                         self.cfg.path.max_lookahead_items)
        if origin is None:
            # the sequencer knows no start of this leg: fly it again along the leg it was
            # planned on (the previous planned waypoint, or where that plan's first leg began),
            # not from wherever the boat is now straight at it
            prev = plan.waypoints[self._wp_index - 1] if self._wp_index > 0 else None
            origin = (prev.x_m, prev.y_m) if prev is not None else self._leg_origin
        if wps:
            self._new_plan(t_s, nav, wps, origin, f"missed waypoint {tgt.seq}: back to it",
                           events)

    def _rejoin_if_far(
        self, t_s: float, nav: VesselState, req: GuidanceRequest, mission: MissionView | None,
        events: list[GuidanceEvent],
    ) -> None:
        """A boat far from the reference (pushed off, a controller that lost it) gets a new
        plan from its own pose back onto the same path or hold point; at most every 5 s."""
        if self._last_window is None:
            return
        r = self._last_window.sample(t_s)
        if math.hypot(nav.x_m - r.x_m, nav.y_m - r.y_m) <= self.cfg.rejoin.far_distance_m:
            return
        if self._last_rejoin_t is not None and t_s - self._last_rejoin_t < 5.0:
            return
        self._last_rejoin_t = t_s
        reason = "rejoin: boat far from the reference"
        if self._sk is not None and self._sk_point is not None:
            px, py = self._sk_point
            speed = sat(2.0, self.cfg.speed.min_speed_m_s, self.cfg.speed.max_speed_m_s)
            self._new_plan(t_s, nav, [PlanWaypoint(-1, px, py, speed, True)], None, reason,
                           events)
            return
        plan = self._plan
        if plan is None:
            return
        if self._mode is GuidanceMode.AUTO and mission is not None and mission.target is not None:
            wps, origin = upcoming_waypoints(mission, self.frame, req.cruise_speed_m_s,
                                             req.speed_override_m_s,
                                             self.cfg.path.max_lookahead_items)
        else:
            wps, origin = list(plan.waypoints[self._wp_index:]), None
        if wps:
            self._new_plan(t_s, nav, wps, origin, reason, events)

    def _brake_to(self, t_s: float, nav: VesselState, point: tuple[float, float],
                  events: list[GuidanceEvent]) -> bool:
        """Under way with ``point`` ahead on the course (the vehicle's stopping point: LOITER
        or GUIDED entered by a mode change): brake straight along the course to abeam of it and
        keep station at the point; ``False`` (nothing done) if the boat is not under way or the
        point is not ahead within the planned stopping distance (a GUIDED target further on
        is flown to at the requested speed). A plan *to* the point from a pose a few degrees
        off its bearing is a Dubins loop of R_min (measured: LOITER entered at 1.9 m/s in a
        turn, a 50–70 m excursion for three minutes). From the reference if the point is
        ahead of it, else from the boat, whose course it was projected along (the plan's
        heading starts at the boat's own: its sideslip is blended in)."""
        sk = self.cfg.station_keeping
        for st, kind in (self._start_state(nav), self._boat_start(nav)):
            if st.speed_m_s <= sk.direct_entry_speed_m_s:
                continue
            chi = st.psi_rad + st.beta_rad
            dx, dy = point[0] - st.x_m, point[1] - st.y_m
            along = dx * math.cos(chi) + dy * math.sin(chi)
            across = -dx * math.sin(chi) + dy * math.cos(chi)
            _a, d = accel_limits(self.hull, self.limits, self.cfg, np.array([st.speed_m_s]))
            reach = st.speed_m_s ** 2 / (2.0 * float(d[0]))  # at the planned deceleration
            if 0.0 < along <= reach and abs(across) <= max(sk.brake_lateral_share * along, 2.0):
                wp = PlanWaypoint(-1, st.x_m + along * math.cos(chi),
                                  st.y_m + along * math.sin(chi),
                                  max(st.speed_m_s, self.cfg.speed.min_speed_m_s), True)
                self._station_wp, self._station_at = (wp.x_m, wp.y_m), point
                self._new_plan(t_s, nav, [wp], None, "brake to the stopping point", events,
                               start=(st, kind))
                return True
        return False

    def _hold(self, t_s: float, nav: VesselState, point: tuple[float, float] | None,
              events: list[GuidanceEvent]) -> None:
        start, _k = self._start_state(nav)
        if point is None:
            if start.speed_m_s < 0.3:
                self._station_here(t_s, nav, events)
                return
            self._new_plan(t_s, nav, self._stop_point(nav), None, "hold: stop ahead", events)
            return
        sk = self.cfg.station_keeping
        if (math.hypot(point[0] - start.x_m, point[1] - start.y_m) < 2.0
                and start.speed_m_s <= sk.direct_entry_speed_m_s):
            self._plan = None
            self._start_station(t_s, point[0], point[1], start.psi_rad, events)
            return
        if self._brake_to(t_s, nav, point, events):
            return
        speed = sat(2.0, self.cfg.speed.min_speed_m_s, self.cfg.speed.max_speed_m_s)
        self._new_plan(t_s, nav, [PlanWaypoint(-1, point[0], point[1], speed, True)], None,
                       "loiter point", events)

    def _update_auto(
        self, t_s: float, nav: VesselState, req: GuidanceRequest, mission: MissionView | None,
        mode_changed: bool, events: list[GuidanceEvent],
    ) -> None:
        if mission is None:
            raise ValueError("AUTO needs the mission view")
        tgt = mission.target
        if tgt is None or mission.state not in _ACTIVE:
            # mission complete or not running: hold where the reference ends up
            if self._key is None or self._key[0] != "auto-done":
                self._key = ("auto-done",)
                if self._plan is None and self._sk is None:
                    self._station_here(t_s, nav, events)
            return
        speed = self._speed_for(req, mission.speed_m_s)
        tx, ty = self.frame.to_ned(tgt.lat_deg, tgt.lon_deg)
        key = ("auto", id(mission.items), tgt.seq, round(tx, 2), round(ty, 2), speed, tgt.loiter)
        if key == self._key and not mode_changed:
            return
        old = self._key
        self._key = key
        plan = self._plan
        reason = "mode auto" if mode_changed else "new target"
        if plan is not None and not mode_changed and old is not None and old[0] == "auto" \
                and old[1] == id(mission.items):
            # progression along the plan: the new target is a later planned waypoint
            for j in range(self._wp_index, len(plan.waypoints)):
                w = plan.waypoints[j]
                if w.seq == tgt.seq and math.hypot(w.x_m - tx, w.y_m - ty) < 0.5 and abs(
                        w.speed_m_s - speed) < 1e-6:
                    near_end = j >= len(plan.waypoints) - 2 and plan.truncated and not (
                        j == len(plan.waypoints) - 1)
                    if not near_end:
                        self._wp_index = j
                        return
                    reason = "look-ahead extended"
                    break
            else:
                reason = "target not in plan" if old[2] != tgt.seq else "speed changed"
                if old[2] != tgt.seq and self.cfg.pivot.enabled and self._sk is None \
                        and plan.waypoints[-1].seq == old[2] and self._s < plan.length_m:
                    # the plan stops at the waypoint the sequencer has just counted reached
                    # (within its acceptance radius): let the reference finish its stop, then
                    # plan on from rest (turning on the spot) instead of from a moving
                    # reference at the slowest turn radius
                    self._key = old
                    return
        wps, origin = upcoming_waypoints(mission, self.frame, req.cruise_speed_m_s,
                                         req.speed_override_m_s, self.cfg.path.max_lookahead_items)
        if not wps:
            return
        self._new_plan(t_s, nav, wps, origin, reason, events)

    def _advance_and_window(
        self, t_s: float, dt: float, nav: VesselState, req: GuidanceRequest,
        events: list[GuidanceEvent],
    ) -> GuidanceOutput:
        rc = self.cfg.reference
        k = round(rc.window_s / rc.step_s) + 1
        times = np.arange(k) * rc.step_s
        plan = self._plan
        if self._fresh:
            dt, self._fresh = 0.0, False
        if self._pivot is not None:
            t0, px, py, psi0, turn, wps, origin, reason = self._pivot
            if t_s - t0 >= self._pivot_end_s(turn) - 1e-9:
                start = StartState(px, py, psi0 + turn, 0.0, 0.0)
                plan = build_plan(start, origin, wps, self.table, self.hull, self.limits,
                                  self.cfg)
                self._set_plan(plan, origin if origin is not None else (px, py))
                events.append(Replanned(t_s, reason, "reference", plan.length_m,
                                        wps[0].seq if wps else -1))
                dt, self._fresh = 0.0, False
            else:
                ang, rate = self._pivot_angle(t_s - t0 + times, turn)
                return self._still_window(t_s, times, px, py, psi0 + ang, rate, "pivot", nav,
                                          events)
        if plan is not None and self._sk is None:
            # wait for a lagging boat
            s_boat, self._xt = plan.nearest_s(nav.x_m, nav.y_m, self._s - 60.0, self._s + 20.0)
            lag = self._lag = self._s - s_boat
            self._g = float(np.clip(1.0 - (lag - rc.wait_start_m) / rc.wait_span_m, 0.0, 1.0))
            tau = self._time_at(self._s) + self._g * dt
            self._s = float(self._at_time(np.array([tau]))[0][0])
            if self._s >= plan.length_m - 1e-6:
                self._s = plan.length_m
                xe, ye = ((float(plan.x_m[-1]), float(plan.y_m[-1]))
                          if self._station_at is None else self._station_at)
                self._start_station(t_s, xe, ye, float(plan.psi_rad[-1]), events)
        if self._sk is not None:
            sk = self.cfg.station_keeping
            px, py = self._sk_point if self._sk_point is not None else (nav.x_m, nav.y_m)
            if isinstance(self._sk, PendulumHeading):
                cb, sb = math.cos(nav.psi_rad), math.sin(nav.psi_rad)
                e, e_dot = hold_axis_offset(px, py, self._sk.psi_rad, nav.x_m, nav.y_m,
                                            nav.u_m_s * cb - nav.v_m_s * sb,
                                            nav.u_m_s * sb + nav.v_m_s * cb)
                self._sk.step(dt, e, e_dot)
                ph, rate0 = self._sk.psi_rad, self._sk.rate_rad_s
                ch, shh = math.cos(ph), math.sin(ph)
                ka = sk.pendulum.along_integral_gain_per_s
                if (dt > 0.0 and ka > 0.0 and self._sk_return is None
                        and abs(rate0) <= sk.pendulum.along_integral_max_turn_rate_rad_s):
                    # the boat's offset ahead of P along the hold axis, integrated while the
                    # hold heading is settled: the shift of the reference point that takes out
                    # a steady along-axis offset (while the axis swings, "along" turns with it,
                    # and the shifted point circling P drove a kinematic hull round: frozen)
                    # Only within along_integral_band_m of P (conditional integration, the
                    # anti-windup): a boat pushed or braking 15 m off is a transient the MPC
                    # closes, and integrating it wound the shift up to its bound on the way in
                    # and took the boat 3 m past P for a minute after (docs/guidance.md).
                    along = (nav.x_m - px) * ch + (nav.y_m - py) * shh
                    if abs(along) <= sk.pendulum.along_integral_band_m:
                        lim = sk.pendulum.max_along_shift_m
                        self._sk_shift = sat(self._sk_shift - ka * along * dt, -lim, lim)
                # the reference point P (shifted against the steady offset) moved abeam of the
                # boat (only the along-axis error is the MPC's), the heading ψ_h + c at the
                # offset now, turning at ψ̇_h
                sx, sy, c_now = station_reference(px + self._sk_shift * ch,
                                                  py + self._sk_shift * shh, ph, nav.x_m,
                                                  nav.y_m, sk.lookahead_m, sk.max_correction_rad)
                psi_w = ph + c_now + rate0 * times
                rate_w = np.full(times.size, rate0)
                s_w = self._station_return(dt, nav, px, py, ch, shh, times)
                if s_w is not None:
                    # returning: the reference sails up the hold axis to P at s_w[1]
                    return self._station_window(t_s, times, sx + s_w[0] * ch,
                                                sy + s_w[0] * shh, psi_w, rate_w, s_w[1],
                                                "station", nav, events)
                return self._still_window(t_s, times, sx, sy, psi_w, rate_w, "station", nav,
                                          events)
            if dt > 0.0 and sk.current_gain_per_s2 > 0.0:
                # the boat's offset across its heading: a current pushing it that way
                c, s_ = math.cos(nav.psi_rad), math.sin(nav.psi_rad)
                e_lat = -(nav.x_m - px) * s_ + (nav.y_m - py) * c
                self._learn_current(sk.current_gain_per_s2 * e_lat * dt, (-s_, c))
            force = req.disturbance_ned_N
            if force is None:
                cn, ce = self._current_estimate(nav)
                force = current_force_ned(self.hull, self._sk.psi_rad, cn, ce)
            self._sk.step(dt, force)
            psi, rate = self._sk.predict(times)
            c, s_ = math.cos(float(psi[0])), math.sin(float(psi[0]))
            e_axis = -(nav.x_m - px) * s_ + (nav.y_m - py) * c
            if dt > 0.0 and sk.integral_gain_per_s > 0.0:
                lim = sk.lookahead_m * math.tan(sk.max_correction_rad) / sk.integral_gain_per_s
                self._sk_int = sat(self._sk_int + e_axis * dt, -lim, lim)
            sx, sy, dpsi = station_reference(px, py, float(psi[0]), nav.x_m, nav.y_m,
                                             sk.lookahead_m, sk.max_correction_rad,
                                             sk.integral_gain_per_s * self._sk_int)
            return self._still_window(t_s, times, sx, sy, psi + dpsi, rate, "station", nav,
                                      events)
        assert plan is not None and self._tt is not None
        s, v_nom = self._at_time(self._time_at(self._s) + self._g * times)
        v = self._g * v_nom
        beta = np.interp(s, plan.s_m, plan.beta_rad)
        psi = np.interp(s, plan.s_m, plan.psi_rad)
        r = np.interp(s, plan.s_m, plan.dpsi_ds_per_m) * v
        u_d = v * np.cos(beta)
        arrays = {
            "x_m": np.interp(s, plan.s_m, plan.x_m), "y_m": np.interp(s, plan.s_m, plan.y_m),
            "psi_rad": psi, "u_m_s": u_d, "v_m_s": v * np.sin(beta), "r_rad_s": r,
            "u_dot_m_s2": _rate_of(u_d, rc.step_s), "r_dot_rad_s2": _rate_of(r, rc.step_s),
        }
        self._last_ref = (float(arrays["x_m"][0]), float(arrays["y_m"][0]), float(psi[0]),
                          float(beta[0]), float(v[0]))
        # planning (start states, rejoin distance) works on the reference without the crab
        self._last_window = Trajectory(t_s + times, arrays, "guidance-path")
        cb = self.cfg.crab
        if cb.enabled:
            chi = np.interp(s, plan.s_m, plan.chi_rad)
            if dt > 0.0 and math.isfinite(self._xt) and abs(self._xt) <= cb.max_cross_track_m \
                    and v[0] >= cb.min_speed_m_s:
                c0 = float(chi[0])
                self._learn_current(cb.integral_gain_per_s2 * self._xt * dt,
                                    (-math.sin(c0), math.cos(c0)))
            cn, ce = self._current_estimate(nav)
            c_cross = -cn * np.sin(chi) + ce * np.cos(chi)  # to starboard of the path
            lim = math.sin(cb.max_angle_rad)
            crab = np.arcsin(np.clip(c_cross / np.maximum(v, cb.min_speed_m_s), -lim, lim))
            self._crab = float(crab[0])
            arrays = dict(arrays)
            arrays["psi_rad"] = psi - crab
            arrays["r_rad_s"] = r - _rate_of(crab, rc.step_s)
            arrays["r_dot_rad_s2"] = _rate_of(arrays["r_rad_s"], rc.step_s)
            ref = Trajectory(t_s + times, arrays, "guidance-path")
        else:
            self._crab = 0.0
            ref = self._last_window
        return GuidanceOutput(ref, self._status(t_s, nav, "path"), tuple(events))

    def _station_return(
        self, dt: float, nav: VesselState, px: float, py: float, ch: float, shh: float,
        times: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Station keeping's return to its point (``station_keeping.return_to_point``).

        A boat pushed (or overrun while braking) more than ``start_distance_m`` behind P along
        the hold axis (ψ_h = (ch, shh)) is given a reference that sails up the axis to P, at
        most ``speed_m_s`` and within the planned acceleration and deceleration
        (:func:`~autopilot.guidance.plan.accel_limits`), instead of a still point that far
        away: the mission MPC weighs the surge error u − u_d (``mission_mpc.q_u_error``)
        against the position error, and towards a reference at rest it closed 15 m at about
        d / 16 s (docs/guidance.md, "LOITER: the return to the point"). It starts where the boat is
        along the axis, at its speed over ground along it (≥ 0), and ends at P.
        Returns (s, v) over ``times`` (s ≤ 0 relative to P along the axis, v ≥ 0 towards P),
        or ``None`` while the reference is held at P."""
        rp = self.cfg.station_keeping.return_to_point
        if not rp.enabled:
            return None
        along = (nav.x_m - px) * ch + (nav.y_m - py) * shh
        if self._sk_return is None:
            if along >= -rp.start_distance_m:
                return None
            cb, sb = math.cos(nav.psi_rad), math.sin(nav.psi_rad)
            v_along = ((nav.u_m_s * cb - nav.v_m_s * sb) * ch
                       + (nav.u_m_s * sb + nav.v_m_s * cb) * shh)
            self._sk_return = (along, sat(v_along, 0.0, rp.speed_m_s))
        s0, v0 = self._sk_return
        a_, d_ = accel_limits(self.hull, self.limits, self.cfg, np.array([v0]))
        acc, dec = float(a_[0]), float(d_[0])  # at its speed now, kept over the window

        def advance(s: float, v: float, h: float) -> tuple[float, float]:
            want = min(rp.speed_m_s, math.sqrt(2.0 * dec * max(-s, 0.0)))
            v = sat(want, v - dec * h, v + acc * h)
            return min(s + v * h, 0.0), v

        if dt > 0.0:
            s0, v0 = advance(s0, v0, dt)
            if s0 >= -1e-3:
                self._sk_return = None  # at P: held there from now on
                return None
            self._sk_return = (s0, v0)
        n = times.size
        s_arr, v_arr = np.empty(n), np.empty(n)
        s_arr[0], v_arr[0] = s0, v0
        for k in range(1, n):
            s_arr[k], v_arr[k] = advance(float(s_arr[k - 1]), float(v_arr[k - 1]),
                                         float(times[k] - times[k - 1]))
        return s_arr, v_arr

    def _station_window(self, t_s: float, times: np.ndarray, x_m: np.ndarray, y_m: np.ndarray,
                        psi: np.ndarray, rate: np.ndarray, u_m_s: np.ndarray, phase: str,
                        nav: VesselState, events: list) -> GuidanceOutput:
        """A reference over (x_m, y_m) at surge speed u_m_s (no sway), turning along
        ``psi``/``rate``: a pivot turn, station keeping, or its return to the point (the
        reference's own speed then shows as the status' ``reference_speed_m_s``)."""
        step = self.cfg.reference.step_s
        arrays = {
            "x_m": np.asarray(x_m, dtype=float), "y_m": np.asarray(y_m, dtype=float),
            "psi_rad": psi, "u_m_s": np.asarray(u_m_s, dtype=float),
            "v_m_s": np.zeros(times.size), "r_rad_s": rate,
            "u_dot_m_s2": _rate_of(np.asarray(u_m_s, dtype=float), step),
            "r_dot_rad_s2": _rate_of(rate, step),
        }
        self._last_ref = (float(x_m[0]), float(y_m[0]), float(psi[0]), 0.0, float(u_m_s[0]))
        self._crab = 0.0
        ref = Trajectory(t_s + times, arrays, f"guidance-{phase}")
        self._last_window = ref
        return GuidanceOutput(ref, self._status(t_s, nav, phase), tuple(events))

    def _learn_current(self, step_m_s: float, normal_ned: tuple[float, float]) -> None:
        """Add ``step`` (m/s) along ``normal`` to the integral current estimate (bounded)."""
        self._c_int += step_m_s * np.asarray(normal_ned)
        cap = self.cfg.crab.max_current_m_s
        n = float(np.hypot(*self._c_int))
        if n > cap:
            self._c_int *= cap / n

    def _current_estimate(self, nav: VesselState) -> tuple[float, float]:
        """The navigation state's current estimate plus the integral one (NED, m/s)."""
        return (nav.current_n_m_s + float(self._c_int[0]),
                nav.current_e_m_s + float(self._c_int[1]))

    @property
    def current_estimate_ned_m_s(self) -> tuple[float, float]:
        """The integral (equivalent) current estimate, NED m/s (what the crab and the
        weathervane add to the navigation state's own)."""
        return float(self._c_int[0]), float(self._c_int[1])

    def _still_window(self, t_s: float, times: np.ndarray, x_m: float, y_m: float,
                      psi: np.ndarray, rate: np.ndarray, phase: str, nav: VesselState,
                      events: list) -> GuidanceOutput:
        """A reference that stays at (x_m, y_m) turning along ``psi``/``rate`` (a pivot turn
        or station keeping), and the output that carries it."""
        k = times.size
        return self._station_window(t_s, times, np.full(k, float(x_m)), np.full(k, float(y_m)),
                                    psi, rate, np.zeros(k), phase, nav, events)

    def _status(self, t_s: float, nav: VesselState, phase: str) -> GuidanceStatus:
        plan = self._plan
        nan = math.nan
        xt = lag = nan
        seq = -1
        if plan is not None:
            xt, lag = self._xt, self._lag
            if self._wp_index < len(plan.waypoints):
                seq = plan.waypoints[self._wp_index].seq
        sk = self._sk
        hx, hy = self._sk_point if (sk is not None and self._sk_point is not None) else (nan, nan)
        return GuidanceStatus(
            t_s=t_s,
            mode=self._mode.value if self._mode is not None else "idle",
            phase=phase,
            plan_count=self._plan_count,
            s_m=self._s if plan is not None else nan,
            plan_length_m=plan.length_m if plan is not None else nan,
            target_seq=seq,
            cross_track_m=xt,
            along_track_lag_m=lag,
            wait_factor=self._g,
            reference_speed_m_s=self._last_ref[4] if self._last_ref is not None else 0.0,
            hold_heading_rad=sk.psi_rad if sk is not None else nan,
            hold_x_m=hx,
            hold_y_m=hy,
            crab_rad=self._crab,
            current_n_m_s=float(self._c_int[0]),
            current_e_m_s=float(self._c_int[1]),
            hold_shift_m=self._sk_shift if sk is not None else nan,
        )


def station_reference(
    px: float, py: float, psi_h: float, x: float, y: float, lookahead_m: float,
    max_correction_rad: float, e_int_m: float = 0.0,
) -> tuple[float, float, float]:
    """The station-keeping reference for an underactuated hull: (x_d, y_d, Δψ).

    The hull cannot push sideways, so guidance closes the lateral loop by heading (ferry
    gliding: a hull held bow-on against a current moves through the water, and a bow turned by
    δ drifts the boat that way at about U_c sin δ): with e the boat's offset from the hold axis
    (the line through the hold point P along the weathervane heading ψ_h, positive to
    starboard) and e_int its integral (× the integral gain, m), the reference heading is
    ψ_h − atan((e + e_int) / Δ), clipped to ±``max_correction_rad``; the reference point is P
    moved abeam of the boat, so the controller sees only the along-axis error it can close
    with surge. On the axis (e = 0, e_int = 0) it is P itself with heading ψ_h.
    """
    c, s = math.cos(psi_h), math.sin(psi_h)
    e = -(x - px) * s + (y - py) * c
    corr = max(-max_correction_rad, min(max_correction_rad,
                                        -math.atan((e + e_int_m) / lookahead_m)))
    return px - e * s, py + e * c, corr


def _rate_of(y: np.ndarray, dt_s: float) -> np.ndarray:
    """Time derivative on a uniform grid (central inside, one-sided at the ends)."""
    d = np.empty_like(y)
    if y.size < 2:
        d[:] = 0.0
        return d
    d[1:-1] = (y[2:] - y[:-2]) / (2.0 * dt_s)
    d[0] = (y[1] - y[0]) / dt_s
    d[-1] = (y[-1] - y[-2]) / dt_s
    return d


def nearest_rally(
    x_m: float, y_m: float, home: tuple[float, float] | None,
    rally: Sequence[tuple[float, float]],
) -> tuple[float, float]:
    """The RTL destination: the nearest of home and the rally points to (x, y)."""
    pts = ([home] if home is not None else []) + list(rally)
    if not pts:
        raise ValueError("no home and no rally point to return to")
    return min(pts, key=lambda p: math.hypot(p[0] - x_m, p[1] - y_m))
