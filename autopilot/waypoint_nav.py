"""Simple waypoint navigation: LOS guidance and speed/heading PID → (τ_u, τ_r).

This is the fallback mission controller of the autopilot's tick (``autopilot/autopilot.py``,
``--controller los-pid``); the default is the RDO-MPC behind its guidance
(:mod:`autopilot.mission_mpc`). Like ArduPilot's
navigation library it only turns a target into a demand; it never touches thrusters (allocation
does).

Guidance (Fossen's line-of-sight law): on the path P0 → P1 with course α and cross-track error
e (positive to starboard of the path), the desired heading is ψ_d = α − atan(e / Δ) with the
look-ahead Δ (``NAV_LOS_DIST``); the integral variant (ILOS, Børhaug et al. 2008) adds κ y_int to
e, with ẏ_int = Δ e / (Δ² + (e + κ y_int)²), so current and wind leave no steady cross-track
error. Within Δ of P1, or without a P0, the boat points straight at P1.

Control: τ_u = X_u u_d + X_|u|u |u_d| u_d (the hull's drag at the demanded speed, so the PI only
trims) + k_p,u (u_d − u) + k_i,u ∫(u_d − u); τ_r = k_p,ψ ψ̃ + k_i,ψ ∫ψ̃ − k_d,ψ r with ψ̃ =
wrap(ψ_d − ψ). The speed demand falls as cos ψ̃ beyond ``turn_slowdown_deg`` and, when the target
is a stopping point, as 0.15 s⁻¹ × distance. Outputs are clamped to Table 2's magnitudes and
rates; integrators are clamped (anti-windup) and only run while the error is small.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from autopilot.config import ExplorerConfig
from autopilot.gnc import sat, wrap_pi
from autopilot.messages import VesselState, WrenchDemand

APPROACH_GAIN_1_S = 0.15  # speed demand per metre of remaining distance at a stopping point
HEADING_I_WINDOW_RAD = math.radians(20.0)  # heading integrator runs only inside ±20°
SPEED_I_FRACTION = 0.2  # |speed integrator term| ≤ this × τ_u,max
HEADING_I_FRACTION = 0.3  # |heading integrator term| ≤ this × τ_r,max


class NavKind(enum.Enum):
    STOP = "stop"  # zero demand (HOLD, disarmed, no target)
    GOTO = "goto"  # follow P0 → P1 (or head to P1)
    LOITER = "loiter"  # stay within radius of P1: drive back when outside, drift inside
    MANUAL = "manual"  # throttle/steering straight from the station


@dataclass(frozen=True, slots=True)
class NavRequest:
    """What the vehicle wants from navigation this tick (all positions local NED)."""

    t_s: float
    kind: NavKind
    x_m: float = 0.0  # target north
    y_m: float = 0.0  # target east
    from_x_m: float | None = None  # path start north (None: head straight for the target)
    from_y_m: float | None = None  # path start east
    speed_m_s: float = 0.0  # demanded speed through the water, ≥ 0
    radius_m: float = 0.0  # loiter radius (LOITER)
    stop_at_target: bool = False  # slow down to stop at the target (last item, RTL, GUIDED)
    throttle: float = 0.0  # MANUAL, −1 … 1 (full reverse … full ahead)
    steering: float = 0.0  # MANUAL, −1 … 1 (full port … full starboard)
    # The vehicle's flight mode name ("AUTO", "GUIDED", "RTL", "HOLD", "LOITER", "MANUAL"; ""
    # unknown), for controllers whose guidance follows the mode (autopilot/mission_mpc.py).
    mode: str = ""


@dataclass(frozen=True, slots=True)
class NavStatus:
    """For telemetry (NAV_CONTROLLER_OUTPUT), logs and the off-track alarm (the vehicle's
    failsafes); consumed by no controller."""

    t_s: float
    desired_heading_rad: float  # ψ_d, clockwise from north
    target_bearing_rad: float  # bearing from the boat to the target
    distance_m: float  # to the target
    cross_track_m: float  # positive: boat to starboard of the path
    desired_speed_m_s: float
    speed_error_m_s: float  # u_d − u
    # the boat's distance from the path it is sailing (m, starboard +), what the off-track
    # alarm watches; None while it sails none (holding or braking to a point, idle, MANUAL)
    path_cross_track_m: float | None = None


def los_geometry(
    x_m: float,
    y_m: float,
    target: tuple[float, float],
    start: tuple[float, float] | None,
    lookahead_m: float,
) -> tuple[float, float, float, float]:
    """(ψ_d, bearing to target, distance, cross-track) for a boat at (x, y)."""
    dx, dy = target[0] - x_m, target[1] - y_m
    dist = math.hypot(dx, dy)
    bearing = math.atan2(dy, dx)
    if start is None:
        return bearing, bearing, dist, 0.0
    px, py = target[0] - start[0], target[1] - start[1]
    seg = math.hypot(px, py)
    if seg < 1.0:
        return bearing, bearing, dist, 0.0
    alpha = math.atan2(py, px)
    e = -(x_m - start[0]) * math.sin(alpha) + (y_m - start[1]) * math.cos(alpha)
    if dist < lookahead_m:
        return bearing, bearing, dist, e
    return float(wrap_pi(alpha - math.atan(e / lookahead_m))), bearing, dist, e


class WaypointNav:
    """Stateful PID around :func:`los_geometry`; one instance per vehicle.

    A :class:`autopilot.autopilot.MissionController`: the tick calls :meth:`update` once per
    control period.
    """

    name = "waypoint-los-pid"

    def __init__(self, cfg: ExplorerConfig) -> None:
        self.configure(cfg)
        self.reset()

    def configure(self, cfg: ExplorerConfig) -> None:
        """Take new gains/limits (after a PARAM_SET); keeps the integrators."""
        self.nav = cfg.vehicle.navigation
        self.lim = cfg.limits
        self.x_u = cfg.vessel.linear_damping.x_u_kg_s
        self.x_uu = cfg.vessel.quadratic_damping.x_uu_kg_m

    def applied(self, t_s: float, tau_u_N: float, tau_r_Nm: float) -> None:
        """What the allocation realised (unused: the PID's own rate limiter is its state)."""

    def reset(self) -> None:
        self._i_u = 0.0
        self._i_psi = 0.0
        self._tau_u = 0.0
        self._tau_r = 0.0
        self._loiter_driving = False
        self._y_int = 0.0
        self._segment: tuple | None = None

    def _limit(self, tau_u: float, tau_r: float, dt_s: float) -> WrenchDemand:
        lim = self.lim
        tau_u = sat(tau_u, lim.tau_u_min_N, lim.tau_u_max_N)
        tau_r = sat(tau_r, -lim.tau_r_max_Nm, lim.tau_r_max_Nm)
        du = lim.tau_u_rate_N_s * dt_s
        dr = lim.tau_r_rate_Nm_s * dt_s
        self._tau_u = sat(tau_u, self._tau_u - du, self._tau_u + du)
        self._tau_r = sat(tau_r, self._tau_r - dr, self._tau_r + dr)
        return WrenchDemand(0.0, self._tau_u, self._tau_r)

    def _integral_los(
        self,
        psi_d: float,
        xte: float,
        start: tuple[float, float] | None,
        target: tuple[float, float],
        dist: float,
        dt_s: float,
    ) -> float:
        """Integral LOS (Børhaug, Pavlov & Pettersen 2008): removes the steady cross-track error
        a current or a side wind leaves, by integrating the error into the look-ahead law."""
        kappa = self.nav.los_integral_gain
        seg = (start, target)
        if seg != self._segment:
            self._segment, self._y_int = seg, 0.0
        la = self.nav.los_lookahead_m
        if start is None or kappa <= 0 or dist < la:
            return psi_d
        e_i = xte + kappa * self._y_int
        self._y_int += dt_s * la * xte / (la * la + e_i * e_i)
        # Bound the integral so the corrective angle stays below 45°.
        lim = la / kappa
        self._y_int = sat(self._y_int, -lim, lim)
        alpha = math.atan2(target[1] - start[1], target[0] - start[0])
        return float(wrap_pi(alpha - math.atan((xte + kappa * self._y_int) / la)))

    def update(
        self, t_s: float, state: VesselState, req: NavRequest, dt_s: float
    ) -> tuple[WrenchDemand, NavStatus]:
        """Demand for this tick. ``dt_s`` is the time since the previous call (> 0)."""
        dt_s = max(float(dt_s), 1e-6)
        nav = self.nav
        if req.kind is NavKind.STOP:
            self.reset()
            return WrenchDemand(t_s, 0.0, 0.0), NavStatus(
                t_s, state.psi_rad, state.psi_rad, 0.0, 0.0, 0.0, -state.u_m_s
            )
        if req.kind is NavKind.MANUAL:
            th, st = sat(req.throttle, -1.0, 1.0), sat(req.steering, -1.0, 1.0)
            tau_u = th * (self.lim.tau_u_max_N if th >= 0 else -self.lim.tau_u_min_N)
            w = self._limit(tau_u, st * self.lim.tau_r_max_Nm, dt_s)
            self._i_u = self._i_psi = 0.0
            return WrenchDemand(t_s, w.tau_u_N, w.tau_r_Nm), NavStatus(
                t_s, state.psi_rad, state.psi_rad, 0.0, 0.0, 0.0, 0.0
            )

        start = None
        if req.from_x_m is not None and req.from_y_m is not None:
            start = (req.from_x_m, req.from_y_m)
        psi_d, bearing, dist, xte = los_geometry(
            state.x_m, state.y_m, (req.x_m, req.y_m), start, nav.los_lookahead_m
        )
        psi_d = self._integral_los(psi_d, xte, start, (req.x_m, req.y_m), dist, dt_s)
        speed = max(0.0, req.speed_m_s)
        if req.kind is NavKind.LOITER:
            # Hysteresis: drive back once outside the radius, coast once inside half of it.
            if dist > req.radius_m:
                self._loiter_driving = True
            elif dist < 0.5 * req.radius_m:
                self._loiter_driving = False
            if not self._loiter_driving:
                self._i_u = self._i_psi = 0.0
                w = self._limit(0.0, 0.0, dt_s)
                return WrenchDemand(t_s, w.tau_u_N, w.tau_r_Nm), NavStatus(
                    t_s, state.psi_rad, bearing, dist, xte, 0.0, -state.u_m_s
                )
        if req.stop_at_target or req.kind is NavKind.LOITER:
            speed = min(speed, APPROACH_GAIN_1_S * dist)
        err = float(wrap_pi(psi_d - state.psi_rad))
        slow = math.radians(nav.turn_slowdown_deg)
        if abs(err) > slow:
            speed *= sat(math.cos(abs(err)) / max(math.cos(slow), 1e-3), 0.0, 1.0)
        e_u = speed - state.u_m_s

        # Speed loop with drag feed-forward.
        ff = self.x_u * speed + self.x_uu * speed * abs(speed)
        i_max = SPEED_I_FRACTION * self.lim.tau_u_max_N
        if nav.speed_ki_N_m > 0:
            self._i_u = sat(self._i_u + e_u * dt_s, -i_max / nav.speed_ki_N_m,
                            i_max / nav.speed_ki_N_m)
        tau_u = ff + nav.speed_kp_N_s_m * e_u + nav.speed_ki_N_m * self._i_u

        # Heading loop: PD on the rate measured, I only near the desired heading.
        r_max = HEADING_I_FRACTION * self.lim.tau_r_max_Nm
        if nav.heading_ki_Nm_rad_s > 0 and abs(err) < HEADING_I_WINDOW_RAD:
            k = nav.heading_ki_Nm_rad_s
            self._i_psi = sat(self._i_psi + err * dt_s, -r_max / k, r_max / k)
        tau_r = (
            nav.heading_kp_Nm_rad * err
            + nav.heading_ki_Nm_rad_s * self._i_psi
            - nav.heading_kd_Nm_s_rad * state.r_rad_s
        )
        w = self._limit(tau_u, tau_r, dt_s)
        # a leg (from the previous waypoint) is a path; a goto or a loiter drive is not
        on_leg = start is not None and req.kind is not NavKind.LOITER
        return WrenchDemand(t_s, w.tau_u_N, w.tau_r_Nm), NavStatus(
            t_s, psi_d, bearing, dist, xte, speed, e_u, xte if on_leg else None
        )
