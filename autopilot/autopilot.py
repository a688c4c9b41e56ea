"""The autopilot's control tick: one loop, read top to bottom, on a clock passed in.

::

    out = autopilot.step(t_s, measurements)     # once per control period

Each tick, in the order data flows on the boat:

1. **sensor messages → estimator**: every measurement received since the last tick is pushed
   into the estimator, which then gives its navigation estimate at ``t_s``;
2. **vehicle logic and guidance**: the MAVLink vehicle (modes, arming, mission sequencing,
   telemetry) takes the estimate and says what navigation should do now (a
   :class:`~autopilot.waypoint_nav.NavRequest`);
3. **controller**: the mission controller turns that request and the estimate into a wrench
   demand (τ_u, τ_r) — the RDO-MPC behind its guidance (:mod:`autopilot.mission_mpc`, the
   default) or the LOS + PID fallback (:mod:`autopilot.waypoint_nav`); any object with the
   :class:`MissionController` shape plugs in;
4. **allocation**: the online Eq. 11 allocator turns the demand into thrusts and rudder
   angles inside the drives' magnitude and rate limits;
5. **→ thruster driver**: the caller sends :attr:`TickOutput.command` (with
   :attr:`TickOutput.armed` as the drives' enable flag) and broadcasts
   :attr:`TickOutput.mavlink`.

Time is passed in: the boat's real-time loop passes its monotonic clock, the SITL process the
plant's simulation time (received on the bus), the lockstep runner its step counter. Nothing
here reads a clock. The schedule is a grid of ``period_s``: :meth:`Autopilot.due` says when the
next tick is due; a tick that starts one or more whole periods after its due time has missed
those periods (its computation, or the loop around it, overran the deadline), which is counted
and reported in the :class:`TickStatus` rather than made up by a burst of catch-up ticks.

The same object is run by the boat's ``usv-autopilot`` process, by the SITL launchers in
``sitl/`` and by a lockstep loop in tests; none of them adds logic of its own to the tick.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.config import ExplorerConfig
from autopilot.gnc import sat
from autopilot.messages import ActuatorCommand, AppliedWrench, VesselState, WrenchDemand
from autopilot.vehicle.interfaces import DriveHealth, HealthReport
from autopilot.waypoint_nav import NavKind, NavRequest, NavStatus
from drivers.mavlink_signing import SignatureStatus
from drivers.measurements import GnssFix

MIN_PERIOD_S = 0.002  # 500 Hz: above that the Python tick cannot keep its deadline
MAX_PERIOD_S = 1.0  # 1 Hz: slower and the heading loop is no longer a control loop
TIME_TOL_S = 1e-6  # a tick this close to its grid point is on it (float sums of the step)


# =============================================================================== interfaces
class NavSolution(Protocol):
    """What the tick needs from an estimator's output (``autopilot.messages.NavEstimate``):
    the estimated state and whether its position and heading are usable for control."""

    @property
    def state(self) -> VesselState: ...

    @property
    def xy_valid(self) -> bool: ...

    @property
    def heading_valid(self) -> bool: ...


class Estimator(Protocol):
    """Sensor messages in, a navigation estimate out (``autopilot/estimation/``'s filter)."""

    def push(self, m: Any) -> None:
        """Take one measurement (its ``t_s`` is its time of validity)."""
        ...

    def estimate(self, t_s: float) -> NavSolution | None:
        """The estimate at ``t_s``, or ``None`` while the estimator has none."""
        ...

    # optional: ``push_wrench(AppliedWrench)`` takes the wrench commanded each armed tick
    # (the navigation filter's kinetic model); estimators without it are not given one


class MissionController(Protocol):
    """Navigation request + estimated state → wrench demand, with a status record.

    :class:`autopilot.mission_mpc.MpcMissionController` (guidance + RDO-MPC) and
    :class:`autopilot.waypoint_nav.WaypointNav` (LOS + PID) have this shape.
    """

    name: str

    def configure(self, cfg: ExplorerConfig) -> None:
        """Take new gains and limits after a PARAM_SET."""
        ...

    def update(
        self, t_s: float, state: VesselState, req: NavRequest, dt_s: float
    ) -> tuple[WrenchDemand, NavStatus]:
        """The demand for this tick; ``dt_s`` is the time since the previous tick."""
        ...

    def applied(self, t_s: float, tau_u_N: float, tau_r_Nm: float) -> None:
        """What the allocation realised of the demand (τ_u N, τ_r N·m, body) this tick."""
        ...


class VehicleLogic(Protocol):
    """The MAVLink vehicle as the tick uses it (:class:`autopilot.vehicle.vehicle.Vehicle`)."""

    armed: bool
    mode: Any  # the flight mode (an enum with ``.name``: "AUTO", "HOLD", …)

    def configure(self, cfg: ExplorerConfig) -> None: ...

    def handle(self, t_s: float, msg: Any, *, signature: SignatureStatus = ...,
               loopback: bool = False, link: str = "",
               link_t_s: float | None = None) -> list[Any]: ...

    def step(
        self,
        t_s: float,
        nav: VesselState | None,
        actuators: ActuatorCommand | None = None,
        nav_status: NavStatus | None = None,
        health: HealthReport | None = None,
        link_t_s: float | None = None,
    ) -> list[Any]: ...

    def nav_request(self, t_s: float) -> NavRequest: ...


# =============================================================================== messages
@dataclass(frozen=True, slots=True)
class TickStatus:
    """One tick's status record: logged and plotted, consumed by no component."""

    t_s: float  # the tick's time on the clock in use, s
    tick: int  # ticks run so far, this one included
    dt_s: float  # time since the previous tick, s (the period on the first)
    missed_periods: int  # whole periods this tick started after its due time (0 = on time)
    overruns: int  # ticks so far that started one or more periods late
    missed_periods_total: int  # periods skipped so far
    controller: str  # the mission controller's name
    estimate_valid: bool  # the estimator gave a state with valid position and heading
    nav_kind: str  # what the vehicle asked navigation for ("stop", "goto", …)
    armed: bool  # the drives' enable flag sent with the command
    tau_u_demand_N: float  # controller's surge demand, body
    tau_r_demand_Nm: float  # controller's yaw demand, body
    tau_u_N: float  # surge force the allocated command gives, body
    tau_v_N: float  # side force it gives, body (positive to starboard)
    tau_r_Nm: float  # yaw moment it gives, body (positive clockwise from above)
    saturated: bool  # the allocation could not realise the demand
    active_limits: frozenset[str] = field(default_factory=frozenset)  # allocation limits


@dataclass(frozen=True, slots=True)
class TickOutput:
    """What one tick hands back to the loop that runs it."""

    t_s: float  # the tick's time, s
    command: ActuatorCommand  # setpoints for the drives (→ thruster driver)
    armed: bool  # drives enabled (False: the drives hold zero thrust)
    status: TickStatus
    nav_status: NavStatus | None  # navigation's record (NAV_CONTROLLER_OUTPUT)
    mavlink: list[Any]  # broadcasts from the vehicle (heartbeat, telemetry, notices)
    estimate: VesselState | None = None  # the state the tick ran on (None: none usable)


# =============================================================================== schedule
class TickSchedule:
    """A grid of ``period_s`` from the first tick; counts the periods a late tick missed.

    Pure bookkeeping on the times it is given. A tick at ``t_s`` is due when
    ``t_s >= next_due_s``; if it arrives ``n >= 1`` whole periods after its due time, those
    ``n`` periods are counted as missed and the next tick is due at the next grid point after
    ``t_s`` (no burst of catch-up ticks).
    """

    def __init__(self, period_s: float) -> None:
        if not (isinstance(period_s, int | float) and math.isfinite(period_s)
                and MIN_PERIOD_S <= period_s <= MAX_PERIOD_S):
            raise ValueError(
                f"period_s = {period_s!r}: must be a finite number of seconds in "
                f"[{MIN_PERIOD_S}, {MAX_PERIOD_S}]"
            )
        self.period_s = float(period_s)
        self.t0_s: float | None = None
        self.next_due_s = -math.inf
        self.last_s: float | None = None
        self.ticks = 0
        self.overruns = 0
        self.missed_periods_total = 0

    def due(self, t_s: float) -> bool:
        """True if a tick is due at ``t_s``."""
        return t_s >= self.next_due_s - TIME_TOL_S

    def mark(self, t_s: float) -> tuple[float, int]:
        """Record a tick at ``t_s``; returns (dt since the previous tick, periods missed)."""
        if not math.isfinite(t_s):
            raise ValueError(f"t_s = {t_s!r}: must be a finite time in seconds")
        p = self.period_s
        if self.last_s is not None and t_s < self.last_s:
            raise ValueError(
                f"t_s = {t_s!r}: the clock went backwards (previous tick at {self.last_s!r} s)"
            )
        if self.t0_s is None:
            self.t0_s = t_s
            missed, dt = 0, p
        else:
            dt = t_s - self.last_s if self.last_s is not None else p
            missed = max(0, math.floor((t_s - self.next_due_s + TIME_TOL_S) / p))
        self.ticks += 1
        if missed:
            self.overruns += 1
            self.missed_periods_total += missed
        k = math.floor((t_s - self.t0_s + TIME_TOL_S) / p) + 1
        self.next_due_s = self.t0_s + k * p
        self.last_s = t_s
        return (dt if dt > 0.0 else p), missed


# =============================================================================== the tick
class Autopilot:
    """Estimator → vehicle logic → controller → allocation, one :meth:`step` per period.

    Parameters
    ----------
    cfg
        Validated configuration (``thrusters:`` for the allocation).
    vehicle
        The MAVLink vehicle logic (modes, arming, mission, telemetry).
    estimator
        Sensor messages → navigation estimate.
    controller
        Navigation request + estimate → wrench demand.
    period_s
        Control period in seconds of the clock the caller passes in.
    """

    def __init__(
        self,
        cfg: ExplorerConfig,
        *,
        vehicle: VehicleLogic,
        estimator: Estimator,
        controller: MissionController,
        period_s: float,
    ) -> None:
        self.schedule = TickSchedule(period_s)
        self.vehicle = vehicle
        self.estimator = estimator
        self.controller = controller
        self.cfg = cfg
        self.allocator = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
        self.command = ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0)
        self.nav_status: NavStatus | None = None
        self.last_status: TickStatus | None = None
        self.last_gnss: GnssFix | None = None  # newest receiver fix (GPS_RAW_INT, health)

    @property
    def period_s(self) -> float:
        return self.schedule.period_s

    # ------------------------------------------------------------------ configuration
    def configure(self, cfg: ExplorerConfig) -> None:
        """A PARAM_SET changed the config: new limits for the allocation and the controller.

        The previous command is brought inside the new thruster limits, or the rate-limited
        allocation would refuse it as its starting point.
        """
        self.cfg = cfg
        self.vehicle.configure(cfg)
        self.controller.configure(cfg)
        self.allocator = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
        c, th = self.command, cfg.thrusters
        fwd, rev, a = th.max_forward_thrust_N, th.max_reverse_thrust_N, th.rudder_max_angle_rad
        self.command = ActuatorCommand(
            c.t_s, sat(c.thrust_port_N, -rev, fwd), sat(c.thrust_stbd_N, -rev, fwd),
            sat(c.rudder_port_rad, -a, a), sat(c.rudder_stbd_rad, -a, a),
        )

    # ------------------------------------------------------------------ MAVLink in
    def handle(self, t_s: float, msg: Any, **kwargs: Any) -> list[Any]:
        """One received MAVLink message → the replies for its link (the vehicle answers)."""
        return self.vehicle.handle(t_s, msg, **kwargs)

    # ------------------------------------------------------------------ the tick
    def due(self, t_s: float) -> bool:
        """True if the next tick is due at ``t_s`` on the caller's clock."""
        return self.schedule.due(t_s)

    def step(self, t_s: float, measurements: Iterable[Any] = (),
             drives: DriveHealth | None = None, link_t_s: float | None = None) -> TickOutput:
        """Run one control tick at ``t_s``.

        Parameters
        ----------
        t_s
            The tick's time on the caller's clock [s]; never decreasing.
        measurements
            Sensor messages received since the previous tick, any order (each carries its own
            time of validity).
        drives
            The thruster drives' health as their driver reports it now (``None``: no drives
            on a bus); feeds the drive failsafe and SYS_STATUS.
        link_t_s
            Now on the MAVLink links' clock, when it is not ``t_s``'s: a simulation run faster
            than real time passes the wall clock, on which a station's HEARTBEAT and
            MANUAL_CONTROL silence is counted (give :meth:`handle` the same clock). ``None``:
            the links share ``t_s``'s clock (the boat, the lockstep loop).

        Returns
        -------
        TickOutput
            The command for the thruster driver, the drives' enable flag, the status record
            and the vehicle's MAVLink broadcasts.
        """
        dt_s, missed = self.schedule.mark(t_s)

        # 1. sensor messages → estimator
        for m in measurements:
            self.estimator.push(m)
            if isinstance(m, GnssFix) and (self.last_gnss is None or m.t_s >= self.last_gnss.t_s):
                self.last_gnss = m
        est = self.estimator.estimate(t_s)
        usable = est is not None and est.xy_valid and est.heading_valid
        state = est.state if usable else None
        # the parts' own health: failsafes and SYS_STATUS / GPS_RAW_INT (ground truth has none)
        health = HealthReport(t_s, getattr(est, "health", None), self.last_gnss, drives)

        # 2. vehicle logic: failsafes, modes, mission progress, telemetry; what navigation
        #    should do now
        mavlink = self.vehicle.step(t_s, state, self.command, self.nav_status, health,
                                    link_t_s=link_t_s)
        req = self.vehicle.nav_request(t_s)
        armed = bool(self.vehicle.armed)

        # 3. controller: request + estimate → (τ_u, τ_r)
        if state is None or not armed:
            req = NavRequest(t_s, NavKind.STOP)
        elif not req.mode:
            # the flight mode, for a controller whose guidance follows it (AUTO, HOLD, …)
            mode = getattr(self.vehicle, "mode", None)
            req = replace(req, mode=str(getattr(mode, "name", mode or "")))
        if state is not None:
            demand, self.nav_status = self.controller.update(t_s, state, req, dt_s)
        else:
            demand, self.nav_status = WrenchDemand(t_s, 0.0, 0.0), None

        # 4. allocation: (τ_u, τ_r) → thrusts and rudder angles within the drives' limits
        res = self.allocator.allocate(t_s, demand.tau_u_N, demand.tau_r_Nm, self.command, dt_s)
        self.command = res.command
        # the estimator's process input: the wrench commanded from now on (only while the
        # drives are enabled; disarmed, the boat may be moored and the wrench is unknown)
        push_wrench = getattr(self.estimator, "push_wrench", None)
        if push_wrench is not None and armed:
            push_wrench(AppliedWrench(t_s, res.tau_u_N, res.tau_v_N, res.tau_r_Nm))
        self.controller.applied(t_s, res.tau_u_N, res.tau_r_Nm)

        s = self.schedule
        status = TickStatus(
            t_s=t_s, tick=s.ticks, dt_s=dt_s, missed_periods=missed, overruns=s.overruns,
            missed_periods_total=s.missed_periods_total, controller=self.controller.name,
            estimate_valid=state is not None, nav_kind=req.kind.value, armed=armed,
            tau_u_demand_N=demand.tau_u_N, tau_r_demand_Nm=demand.tau_r_Nm,
            tau_u_N=res.tau_u_N, tau_v_N=res.tau_v_N, tau_r_Nm=res.tau_r_Nm,
            saturated=res.saturated, active_limits=res.active_limits,
        )
        self.last_status = status
        # 5. → thruster driver (the caller sends it)
        return TickOutput(t_s, res.command, armed, status, self.nav_status, mavlink, state)
