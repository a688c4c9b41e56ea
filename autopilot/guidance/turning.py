"""How tight the hull can turn at a given speed: the steady turn and the minimum radius.

Steady turn (ν̇ = 0) of the 3-DOF model (autopilot/vessel.py, Eq. 17 with the Y_r/N_v cross
damping) at surge u and yaw rate r, with the side force τ_v = 0 that the controller's model
assumes (the rudder side force the allocation adds in a hard turn pushes the hull into the turn
and lowers the moment needed, so leaving it out is on the safe side):

    sway:  0 = −m11 u r − Y_v v − Y_|v|v |v| v − Y_r r        → v_ss(u, r)  (a quadratic in v)
    surge: τ_u = X_u u + X_|u|u |u| u − m22 v r
    yaw:   τ_r = N_r r + N_|r|r |r| r + N_v v + (m22 − m11) u v

The hull is directionally unstable above ≈ 1 m/s, so in a steady turn the Munk moment
(m22 − m11) u v exceeds the damping and τ_r has the opposite sign of r: the controller holds the
turn back. |τ_r| grows with r; a planned turn may use the share ``yaw_moment_fraction`` = η of
the yaw moment attainable at that surge force (the controller's box, Table 2 ∩ the thrusters'
attainable set, :func:`autopilot.allocation.controller_limits`, and the allocator's exact maximum
yaw at τ_u), the rest is the feedback's:

    r_max(u) = largest r with |τ_r(u, r')| ≤ η · min(τ_r,box, τ_r,att(τ_u(u, r'))) ∀ r' ≤ r
               and τ_u(u, r') ≤ τ_u,box
    R_min(u) = max(u / r_max(u),  u² / a_lat,max,  R_floor)

with a second bound on r_max: the steady-turn sideslip |β| = |atan(v_ss/u)| ≤ β_max. The
reference vessel turns with v_d = 0 (the RDO-MPC loses track on references with v_d ≠ 0, see
docs/guidance.md), so the hull's sideslip in the turn is a heading error the controller must
absorb; β_max keeps it small.

made non-decreasing in u, so that the inverse — the fastest speed for a radius — exists.
docs/guidance.md tabulates the result for the Explorer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.allocation import Allocator
from autopilot.control.base import InputLimits
from autopilot.guidance.config import SpeedParams, TurningParams
from autopilot.vessel import HullParams


def steady_turn(
    hull: HullParams, u_m_s: np.ndarray | float, r_rad_s: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sway speed, surge force and yaw moment of the steady turn at (u, r) with τ_v = 0.

    Parameters
    ----------
    hull : the hull model.
    u_m_s : surge speed(s), body (m/s).
    r_rad_s : yaw rate(s), body (rad/s), broadcast against ``u_m_s``.

    Returns
    -------
    (v_m_s, tau_u_N, tau_r_Nm) arrays of the broadcast shape.
    """
    u = np.asarray(u_m_s, dtype=float)
    r = np.asarray(r_rad_s, dtype=float)
    u, r = np.broadcast_arrays(u, r)
    rhs = -hull.m11 * u * r - hull.y_r_kg_m_s * r  # = Y_v v + Y_|v|v |v| v
    a, b = hull.y_vv_kg_m, hull.y_v_kg_s
    mag = np.abs(rhs)
    if a > 0.0:
        vmag = (-b + np.sqrt(b * b + 4.0 * a * mag)) / (2.0 * a)
    else:
        vmag = mag / b
    v = np.sign(rhs) * vmag
    tau_u = hull.x_u_kg_s * u + hull.x_uu_kg_m * np.abs(u) * u - hull.m22 * v * r
    tau_r = (
        hull.n_r_kg_m2_s * r
        + hull.n_rr_kg_m2 * np.abs(r) * r
        + hull.n_v_kg_m_s * v
        + (hull.m22 - hull.m11) * u * v
    )
    return v, tau_u, tau_r


@dataclass(frozen=True)
class TurnTable:
    """R_min(u) and the steady-turn sideslip on a speed grid (see the module docstring).

    Build with :meth:`build`; query with :meth:`min_radius_m`, :meth:`max_speed_for_radius_m_s`
    and :meth:`sideslip_m_s`.
    """

    speeds_m_s: np.ndarray  # (n,) increasing
    max_rate_rad_s: np.ndarray  # (n,) r_max(u) from the yaw-moment budget
    min_radius_table_m: np.ndarray  # (n,) R_min(u), non-decreasing
    yaw_moment_budget_Nm: np.ndarray  # (n,) η · attainable yaw moment at straight-line τ_u
    hull: HullParams

    @classmethod
    def build(
        cls,
        hull: HullParams,
        limits: InputLimits,
        turning: TurningParams,
        speed: SpeedParams,
        alloc: Allocator | None = None,
        speed_step_m_s: float = 0.05,
        rate_step_rad_s: float = 0.001,
    ) -> TurnTable:
        """Tabulate R_min(u) for u in [min_speed, max_speed].

        Parameters
        ----------
        hull : nominal hull model (the controller's).
        limits : the controller's box on (τ_u, τ_r).
        turning, speed : guidance parameters.
        alloc : the allocator of the thrusters; when given, its exact maximum yaw moment at the
            turn's surge force also bounds the budget (else the box alone does).
        """
        us = np.arange(speed.min_speed_m_s, speed.max_speed_m_s + 0.5 * speed_step_m_s,
                       speed_step_m_s)
        rs = np.arange(0.0, turning.max_yaw_rate_rad_s + 0.5 * rate_step_rad_s, rate_step_rad_s)
        uu, rr = np.meshgrid(us, rs, indexing="ij")
        _v, tau_u, tau_r = steady_turn(hull, uu, rr)
        att = np.full_like(tau_u, limits.tau_r_max_Nm)
        if alloc is not None:
            grid = np.linspace(limits.tau_u_min_N, limits.tau_u_max_N, 301)
            ymax = np.array([alloc.max_yaw_Nm(float(g)) for g in grid])
            att = np.minimum(att, np.interp(tau_u, grid, ymax))
        budget = turning.yaw_moment_fraction * att
        beta = np.abs(np.arctan2(_v, uu))
        ok = ((np.abs(tau_r) <= budget) & (tau_u <= limits.tau_u_max_N)
              & (beta <= math.radians(turning.max_sideslip_deg)))
        # r_max: the last rate before the first infeasible one (feasible all the way from 0)
        first_bad = np.where(ok.all(axis=1), rs.size, np.argmin(ok, axis=1))
        idx = np.maximum(first_bad - 1, 0)
        r_max = rs[idx]
        with np.errstate(divide="ignore"):
            r_yaw = np.where(r_max > 0.0, us / np.maximum(r_max, 1e-12), np.inf)
        r_lat = us**2 / turning.max_lateral_accel_m_s2
        r_min = np.maximum.reduce([r_yaw, r_lat, np.full_like(us, turning.min_radius_m)])
        r_min = np.maximum.accumulate(r_min)  # non-decreasing in u: the inverse exists
        return cls(
            speeds_m_s=us,
            max_rate_rad_s=r_max,
            min_radius_table_m=r_min,
            yaw_moment_budget_Nm=budget[:, 0],
            hull=hull,
        )

    def min_radius_m(self, u_m_s: float) -> float:
        """R_min at speed ``u_m_s`` (clamped to the table's speed range)."""
        return float(np.interp(u_m_s, self.speeds_m_s, self.min_radius_table_m))

    def max_speed_for_radius_m_s(self, radius_m: float) -> float:
        """The fastest tabulated speed whose R_min is ≤ ``radius_m`` (the slowest speed if none).
        """
        ok = np.flatnonzero(self.min_radius_table_m <= radius_m + 1e-9)
        if ok.size == 0:
            return float(self.speeds_m_s[0])
        return float(self.speeds_m_s[ok[-1]])

    def sideslip_m_s(self, u_m_s: np.ndarray, curvature_per_m: np.ndarray) -> np.ndarray:
        """Steady-turn sway speed v_ss at speed ``u`` on a path of signed curvature κ (r = κ u)."""
        u = np.asarray(u_m_s, dtype=float)
        v, _tu, _tr = steady_turn(self.hull, u, np.asarray(curvature_per_m) * u)
        return v


def fillet_tangent_length_m(radius_m: float, turn_rad: float) -> float:
    """Distance from the corner to each tangent point of a fillet arc: R tan(|Δχ|/2)."""
    return radius_m * math.tan(0.5 * abs(turn_rad))
