"""Station keeping: hold a point with the bow into the resultant disturbance (weathervaning).

Two laws find that heading (``station_keeping.heading_law``): :class:`PendulumHeading` (the
default) turns the hold heading by the boat's own offset from the hold axis and needs no force
estimate; :class:`Weathervane` turns it towards an estimated force. The second law:

The hull cannot push sideways on its own (τ_v = 0 in the controller's model), so a boat that
holds a point must turn until the environment's resultant force F lies along its axis, bow
first: ψ_wv = atan2(−F_e, −F_n), the direction F comes from. Turning straight to ψ_wv would
overshoot — a hull at an angle α to a current feels a force far off its axis (its sway
damping is ≈ 15× its surge damping) — so the hold heading creeps towards it:

    ψ̇_h = sat(k (ψ_wv − ψ_h), ±ṙ_max),   with ψ̇_h slewed at ≤ ṙ_max / 10 s per second

a gradient law whose only stable rest point is the bow-into-the-force heading (F along the
axis, pointing aft); F is low-passed with ``force_filter_time_s`` so waves and gusts do not
steer it. Below ``min_force_N`` the heading is kept.

F is the caller's estimate (the SITL harness passes the plant's slowly varying environmental
load; on the boat: the navigation filter's current estimate through :func:`current_force_ned`,
plus wind where a wind estimate exists).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.gnc import sat, wrap_pi
from autopilot.guidance.config import PendulumParams, StationKeepingParams
from autopilot.vessel import HullParams, current_load


def weathervane_heading_rad(force_n_N: float, force_e_N: float) -> float:
    """Heading with the bow towards where the force (N, NED) comes from: atan2(−F_e, −F_n)."""
    return math.atan2(-force_e_N, -force_n_N)


def current_force_ned(
    hull: HullParams, psi_rad: float, current_n_m_s: float, current_e_m_s: float
) -> tuple[float, float]:
    """The load (N, NED) a water current puts on the hull at rest at heading ψ.

    Uses the hull's own relative-velocity model (:func:`autopilot.vessel.current_load`).
    """
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    uc = c * current_n_m_s + s * current_e_m_s
    vc = -s * current_n_m_s + c * current_e_m_s
    x, y, _n = current_load(hull, uc, vc, 0.0, 0.0, 0.0)
    return c * x - s * y, s * x + c * y


class Weathervane:
    """The hold heading ψ_h and its rate, advanced with :meth:`step` (see the module docstring).

    Parameters
    ----------
    params : station-keeping parameters.
    psi_rad : initial hold heading (the reference's heading when station keeping starts).
    force_ned_N : the filtered force estimate to start from (an earlier hold's), or ``None``.
    """

    def __init__(self, params: StationKeepingParams, psi_rad: float,
                 force_ned_N: tuple[float, float] | None = None) -> None:
        self.p = params
        self.psi_rad = float(psi_rad)
        self.rate_rad_s = 0.0
        self._f: np.ndarray | None = (
            None if force_ned_N is None else np.asarray(force_ned_N, dtype=float))

    @property
    def filtered_force_ned_N(self) -> tuple[float, float] | None:
        return None if self._f is None else (float(self._f[0]), float(self._f[1]))

    def _rate(self, psi: float, rate: float, f: np.ndarray | None, dt: float) -> float:
        p = self.p
        want = 0.0
        if f is not None and math.hypot(f[0], f[1]) >= p.min_force_N:
            err = float(wrap_pi(weathervane_heading_rad(float(f[0]), float(f[1])) - psi))
            want = max(-p.max_turn_rate_rad_s, min(p.max_turn_rate_rad_s,
                                                   p.heading_gain_per_s * err))
        slew = p.max_turn_rate_rad_s / 10.0 * dt
        return max(rate - slew, min(rate + slew, want))

    def step(self, dt_s: float, force_ned_N: tuple[float, float] | None) -> None:
        """Advance by ``dt_s`` with the latest force estimate (``None``: no new estimate)."""
        if dt_s <= 0.0:
            return
        if force_ned_N is not None:
            f = np.asarray(force_ned_N, dtype=float)
            if self._f is None or self.p.force_filter_time_s <= 0.0:
                self._f = f.copy()
            else:
                a = dt_s / (self.p.force_filter_time_s + dt_s)
                self._f += a * (f - self._f)
        self.rate_rad_s = self._rate(self.psi_rad, self.rate_rad_s, self._f, dt_s)
        self.psi_rad += self.rate_rad_s * dt_s

    def predict(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ψ, ψ̇) over ``times_s`` (from 0, increasing) with the force held at its estimate."""
        n = times_s.size
        psi = np.empty(n)
        rate = np.empty(n)
        p, r = self.psi_rad, self.rate_rad_s
        psi[0], rate[0] = p, r
        for k in range(1, n):
            dt = float(times_s[k] - times_s[k - 1])
            r = self._rate(p, r, self._f, dt)
            p += r * dt
            psi[k], rate[k] = p, r
        return psi, rate


def hold_axis_offset(px: float, py: float, psi_h: float, state_x_m: float, state_y_m: float,
                     vn_m_s: float = 0.0, ve_m_s: float = 0.0) -> tuple[float, float]:
    """The boat's offset e from the hold axis (the line through P along ψ_h, positive to
    starboard) and its rate ė for a ground velocity (v_N, v_E)."""
    c, s = math.cos(psi_h), math.sin(psi_h)
    return -(state_x_m - px) * s + (state_y_m - py) * c, -vn_m_s * s + ve_m_s * c


class PendulumHeading:
    """The hold heading ψ_h turned by the boat's offset from the hold axis (the default law).

    A hull that cannot push sideways is at rest at a point only with the resultant disturbance
    along its axis: held at a heading δ off it, the side component pushes it across the hold axis
    at ė ≈ a δ. Turning the hold heading by that offset,

        ψ̇_h = sat(k c, ±r_max),   c = sat(−atan((e + T_e ė) / Δ), ±c_max),

    with the reference heading ψ_h + c₀ (c₀ = c without the rate term: the ferry glide of
    :func:`~autopilot.guidance.guidance.station_reference`), swings the bow into whatever pushes
    the boat, the way a pendulum hangs in gravity (cf. Fossen and Strand's weather-optimal
    positioning control, Automatica 2001, where the vessel is kept bow-on to the unmeasured
    environmental force by the same geometry). No force or current estimate enters, so nothing
    can be learnt wrong; ``T_e`` damps the loop (config comments: without it the loop is lightly
    damped, ζ ≈ 0.12, and limit-cycles at ≈ 60 s). The rate reaches a new value within
    ``rate_slew_time_s``.
    """

    def __init__(self, params: PendulumParams, lookahead_m: float, max_correction_rad: float,
                 psi_rad: float) -> None:
        self.p = params
        self.lookahead_m = float(lookahead_m)
        self.max_correction_rad = float(max_correction_rad)
        self.psi_rad = float(psi_rad)
        self.rate_rad_s = 0.0

    def correction_rad(self, e_m: float, e_dot_m_s: float) -> float:
        """c: the heading correction for the offset e (m, starboard +) and its rate."""
        c = -math.atan((e_m + self.p.lateral_rate_time_s * e_dot_m_s) / self.lookahead_m)
        return sat(c, -self.max_correction_rad, self.max_correction_rad)

    def step(self, dt_s: float, e_m: float, e_dot_m_s: float) -> float:
        """Advance by ``dt_s`` with the offset from the current hold axis; returns c."""
        c = self.correction_rad(e_m, e_dot_m_s)
        if dt_s <= 0.0:
            return c
        p = self.p
        want = sat(p.heading_gain_per_s * c, -p.max_turn_rate_rad_s, p.max_turn_rate_rad_s)
        slew = p.max_turn_rate_rad_s / p.rate_slew_time_s * dt_s
        self.rate_rad_s = sat(want, self.rate_rad_s - slew, self.rate_rad_s + slew)
        self.psi_rad += self.rate_rad_s * dt_s
        return c
