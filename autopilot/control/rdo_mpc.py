"""RDO-MPC (Section 3.3): observer → compensation → constraint reconstruction → MPC → total.

One class covers the paper's controller and its baselines, by configuration:

* ``rdo-mpc``  observer on, compensation on, reconstruction on (as printed or ours);
* ``mpc``      the same incremental MPC without observer, compensation or reconstruction
               (the paper's MPC baseline);
* ``mpc-wf``   plain MPC whose model residual is low-pass filtered (the wave filter of ours),
               no observer — so the observer's own share of any gain is visible.

Per step k (Steps 1–4 of Section 3.3):

1. X_k from the state and the reference; ΔX_k = X_k − X_{k−1}. With a wave filter, ΔX_k is
   replaced by the model's prediction plus the low-passed residual: the motion the model
   explains is used at once, the unexplained (wave-frequency) part only through a filter.
   With model-based increments (ours, the mission controller's option) ΔX_k is the model's
   step from X_k under the drives' delivered wrench plus the low-passed residual of the
   measured increments, so one sample's noise is not carried on as a trend; with the drives'
   lag in the MPC (``MpcSettings.actuator_lag_s``) ΔX_k also carries the delivered input's
   increment. Both only while the reference moves at ≥ ``tracking_options_min_speed_m_s``.
2. The observer updates d̂ with X_k and U_total(k−1); U_comp = −g⁺ d̂ = [−m11 d̂_u, −m33 d̂_r].
   Ours rate-limits U_comp to a fraction of the rate budget and caps its magnitude.
3. Reconstruction: the paper's symmetric rule τ_max_eff = τ_lim − |τ_comp| − U_safe (both
   sides), or the exact shifted bounds U_min − U_comp ≤ U_mpc ≤ U_max − U_comp; ours also
   shrinks the MPC's rate bounds by the compensation's own step, so the total meets both.
4. The QP gives U_mpc; U_total = U_mpc + U_comp. Ours projects U_total onto the physical
   magnitude and rate limits (the compensation yields first), so the thrusters never see an
   infeasible demand; as printed, U_total is passed on unchanged and violations are counted.

A disturbance forecast (:class:`DisturbanceForecast`, ``RdoMpcController.disturbance_forecast``,
``None`` in the product) can tell the MPC how the disturbance acceleration will change over
its horizon; the incremental model otherwise holds it at today's value. It acts only while
tracking (as the tracking options). The SITL's wave-load oracle (``sitl/wave_forecast.py``,
``usv-demo --inprocess --wave-preview``) is the one user: a diagnostic that gives the MPC the
plant's true future wave loads, to measure what knowing the waves in advance is worth.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from autopilot.control.base import ControlOutput, InputLimits, tracking_error
from autopilot.control.mpc import (
    IncrementalMpc,
    MpcBounds,
    MpcSettings,
    MpcSolution,
    current_in_body,
    lag_augment,
    lag_coefficients,
    refine_active_set,
)
from autopilot.control.mpc_closed_loop import PrestabilisedMpc
from autopilot.control.observer import ObserverSettings, RbfDisturbanceObserver
from autopilot.control.rti_mpc import RtiMpc
from autopilot.control.wave_filter import NotchWaveFilter
from autopilot.gnc import wrap_pi
from autopilot.messages import VesselState, WrenchDemand
from autopilot.trajectory import ReferencePoint, Trajectory
from autopilot.vessel import HullParams, nu_dot_decoupled


class DisturbanceForecast(Protocol):
    """The disturbance's body-frame acceleration over the MPC's horizon.

    Called once per MPC step with the controller's time ``t_s`` and the horizon's sample
    times ``times_s`` (``t_s + i T_s``, i = 0 … N_p); returns a (len(times_s), 3) array of
    (u̇ m/s², v̇ m/s², ṙ rad/s²): the acceleration the disturbance gives the hull at each
    time (force over the MPC hull's m11, m22, m33). With the paper's increments only its
    change along the horizon is used (the measured ΔX_k already carries today's value); with
    the model-based increments (``model_increments``) the model's step also takes its mean
    over the first period, so that ΔX_k carries it at once rather than through the residual's
    low-pass.
    """

    def __call__(self, t_s: float, times_s: np.ndarray) -> np.ndarray: ...


def forecast_accelerations(forecast: DisturbanceForecast, t_s: float, period_s: float,
                           horizon_np: int) -> np.ndarray:
    """(N_p + 1, 3) ``forecast``'s (u̇, v̇, ṙ) at t_s + i T_s, i = 0 … N_p, checked.

    Raises ``ValueError`` if the forecast is not a finite (N_p + 1, 3) array.
    """
    times = t_s + period_s * np.arange(horizon_np + 1)
    d = np.asarray(forecast(t_s, times), dtype=float)
    if d.shape != (horizon_np + 1, 3):
        raise ValueError(f"disturbance forecast must be ({horizon_np + 1}, 3): (u̇, v̇, ṙ) at "
                         f"t_s + i T_s for i = 0 … N_p, got shape {d.shape}")
    if not np.isfinite(d).all():
        raise ValueError("disturbance forecast must be finite (m/s², m/s², rad/s²), "
                         f"got {d[~np.isfinite(d).all(axis=1)][:1].tolist()} among its rows")
    return d


def forecast_trend(forecast: DisturbanceForecast, t_s: float, period_s: float,
                   horizon_np: int) -> np.ndarray:
    """The MPC's ``d_accel_rate`` (N_p, 6) from ``forecast``: the change per step of the
    forecast acceleration, in the rows of u, v, r (the kinematic rows stay 0).

    Raises ``ValueError`` if the forecast is not a finite (N_p + 1, 3) array.
    """
    return _trend(forecast_accelerations(forecast, t_s, period_s, horizon_np))


def _trend(d: np.ndarray) -> np.ndarray:
    out = np.zeros((d.shape[0] - 1, 6))
    out[:, 3:] = np.diff(d, axis=0)
    return out


@dataclass(frozen=True, slots=True)
class CompositeSettings:
    compensation: bool
    reconstruction: str  # "none" | "symmetric" | "shifted"
    u_safe: tuple[float, float]  # U_safe (N, N·m)
    comp_rate_fraction: float  # 0 = unlimited (as printed); else share of the per-step rate
    comp_max_fraction: float  # cap |U_comp| at this share of the magnitude limit; 0 = no cap
    rate_aware: bool  # shrink the MPC's rate bounds by the compensation's step
    project_total: bool  # project U_total onto the physical limits
    residual_filter_time_constant_s: float  # wave filter on the model residual; 0 = off
    # notch wave filter on the fed-back (ψ_e, u, v, r) at the peak wave period; 0 = off
    wave_notch_period_s: float = 0.0
    wave_notch_quality: float = 1.0
    # current-aware model (ours, option): velocities relative to the water, from the current
    # estimate in VesselState (autopilot/control/mpc.py, error_jacobians)
    current_aware: bool = False
    # Model-based increments (ours, option; the mission controller's
    # ``mission_mpc.model_increments``): ΔX_k is the model's own step from this sample,
    # T_s f(X_k, τ), plus the low-passed residual of the measured increments against the
    # model's (time constant below), instead of X_k − X_{k−1}. The difference of two noisy
    # samples is noise over one period, which the incremental model carries on as a trend
    # over the horizon; the residual still brings in a steady disturbance (docs/guidance.md).
    model_increments: bool = False
    increment_residual_time_constant_s: float = 2.0
    # The tracking options (model increments, the drives' lag in the prediction) apply while
    # the reference's speed u_d is at least this; below it the paper's differenced increments
    # and the instant-input prediction. 0 = always.
    tracking_options_min_speed_m_s: float = 0.0
    # The rate limits (τ_u N/s, τ_r N·m/s) the MPC plans with while tracking (the same speed
    # rule), in place of the limits' own (ours, option; the mission controller's
    # ``mission_mpc.tau_*_rate``: the drives' rate instead of Table 2's). None = the limits'.
    tracking_rate_limits: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.tracking_rate_limits is not None:
            r = self.tracking_rate_limits
            if not (isinstance(r, tuple) and len(r) == 2
                    and all(isinstance(v, float | int) and not isinstance(v, bool)
                            and math.isfinite(v) and v > 0.0 for v in r)):
                raise ValueError(
                    "tracking_rate_limits must be None or two finite rates > 0 "
                    f"(τ_u N/s, τ_r N·m/s), got {r!r}")
        if not (math.isfinite(self.tracking_options_min_speed_m_s)
                and self.tracking_options_min_speed_m_s >= 0.0):
            raise ValueError(
                "tracking_options_min_speed_m_s must be a finite speed >= 0 m/s, "
                f"got {self.tracking_options_min_speed_m_s!r}"
            )
        if not (math.isfinite(self.increment_residual_time_constant_s)
                and self.increment_residual_time_constant_s > 0.0):
            raise ValueError(
                "increment_residual_time_constant_s must be a finite number of seconds > 0, "
                f"got {self.increment_residual_time_constant_s!r}"
            )
        if self.reconstruction not in ("none", "symmetric", "shifted"):
            raise ValueError(
                "reconstruction must be 'none', 'symmetric' or 'shifted', "
                f"got {self.reconstruction!r}"
            )


def _warm_up(
    hull: HullParams,
    mpc: MpcSettings,
    du: np.ndarray,
    observer: ObserverSettings | None,
) -> None:
    """Run the compiled kernels (autopilot/control/mpc_kernels.py) once through the very
    wrappers the control step calls, on a throwaway MPC and observer, so that they are compiled
    — or loaded from numba's cache — when the controller is built and not in its first control
    period (tests/test_mpc_fast.py checks that the periods then compile nothing)."""
    x = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    if not mpc.prestabilise:
        m = RtiMpc(hull, mpc, du) if mpc.prediction == "rti" else IncrementalMpc(hull, mpc, du)
        window = np.zeros((8, mpc.horizon_np + 1))
        window[3] = 1.0
        ref_window, a, b, dc = m._step_model_fast(x, window, None)
        if mpc.actuator_lag_s > 0.0:
            a, b, dc = lag_augment(a, b, dc, mpc.period_s, mpc.actuator_lag_s)
        if isinstance(m, RtiMpc):
            bounds = MpcBounds(u_min=-du, u_max=du, du_min=-du, du_max=du,
                               slack_span=np.ones(2))
            m.solve(x, np.zeros(m.nx), np.zeros(2), window, bounds)
        else:
            m._condense_fast(a, b, np.zeros(m.nx), x, dc, ref_window, True)
        one = np.ones((1, 1))
        refine_active_set(one, np.ones(1), one, -np.ones(1), np.ones(1), np.zeros(1),
                          np.zeros(1))
    if observer is not None:
        obs = RbfDisturbanceObserver(hull, observer)
        for k in range(2):
            obs._step_fast(0.1 * k, 1.0, 0.0, 0.0, np.zeros(2))


class RdoMpcController:
    """The composite controller. ``step`` is called once per ``period_s``."""

    def __init__(
        self,
        name: str,
        hull: HullParams,
        limits: InputLimits,
        mpc: MpcSettings,
        composite: CompositeSettings,
        observer: ObserverSettings | None,
    ) -> None:
        self.name = name
        self.period_s = mpc.period_s
        self.hull = hull
        self.limits = limits
        self.cs = composite
        ts = mpc.period_s
        self._u_min = np.array([limits.tau_u_min_N, -limits.tau_r_max_Nm])
        self._u_max = np.array([limits.tau_u_max_N, limits.tau_r_max_Nm])
        self._du = np.array([limits.tau_u_rate_N_s * ts, limits.tau_r_rate_Nm_s * ts])
        # per-period rate bounds: the limits' (holding a point) and while tracking
        self._du_hold = self._du.copy()
        self._du_track = (self._du.copy() if composite.tracking_rate_limits is None
                          else np.asarray(composite.tracking_rate_limits, dtype=float) * ts)
        self._mpc: IncrementalMpc | PrestabilisedMpc
        if mpc.prestabilise:
            self._mpc = PrestabilisedMpc(hull, mpc, self._du)
        elif mpc.prediction == "rti":
            self._mpc = RtiMpc(hull, mpc, self._du)
        else:
            self._mpc = IncrementalMpc(hull, mpc, self._du)
        self._obs = RbfDisturbanceObserver(hull, observer) if observer is not None else None
        _warm_up(hull, mpc, self._du, observer)
        self._notch = (
            NotchWaveFilter(ts, composite.wave_notch_period_s, composite.wave_notch_quality, 4)
            if composite.wave_notch_period_s > 0.0
            else None
        )
        self._psi_e_unwrapped: float | None = None
        self._x_prev: np.ndarray | None = None
        # current-aware: the current (NED) and heading of the last sample (see step 1 below)
        self._current_prev: tuple[float, float] | None = None
        self._psi_prev = 0.0
        self._dx_used = np.zeros(6)
        self._resid_lp = np.zeros(6)
        self._u_comp = np.zeros(2)
        self._u_total_prev = np.zeros(2)
        self._u_mpc_prev = np.zeros(2)
        self._last_model: tuple[np.ndarray, np.ndarray] | None = None
        # the MPC's last solution (planned_wrench, predicted_errors)
        self._last_solution: MpcSolution | None = None
        # the drives' lag (MpcSettings.actuator_lag_s): the delivered total and the delivered
        # share of the MPC's own input, each a first-order lag of what was commanded
        self._lag_alpha, self._lag_beta = lag_coefficients(ts, mpc.actuator_lag_s)
        self._tau_a_total: np.ndarray | None = None
        self._tau_a_mpc: np.ndarray | None = None
        # model-based increments: the model's step over the last period, its input, and the
        # low-passed residual of the measured increments against it
        self._f_prev: np.ndarray | None = None
        self._input_prev = np.zeros(2)
        self._inc_resid = np.zeros(6)
        #: optional forecast of the disturbance over the horizon (a diagnostic; None: the
        #: incremental model holds today's disturbance, as the paper's)
        self.disturbance_forecast: DisturbanceForecast | None = None

    def _model_step(self, x: np.ndarray, tau: np.ndarray, ref: np.ndarray,
                    current: tuple[float, float] | None, psi_rad: float) -> np.ndarray:
        """T_s Ẋ of the error state X = [x_e, y_e, ψ_e, u, v, r] (Eqs. 19–22 and the hull
        of Eq. 17 with its cross damping) under the wrench ``tau`` = (τ_u, τ_r), the reference
        at ``ref`` (its column: x_d … r_d); with ``current`` the velocities are relative to
        the water (the kinematics gain the current in body axes at heading ``psi_rad``)."""
        u_d, v_d, r_d = float(ref[3]), float(ref[4]), float(ref[5])
        u, v = float(x[3]), float(x[4])
        if current is not None:
            uc, vc = current_in_body(current, psi_rad)
            u, v = u + uc, v + vc
        c, s_ = math.cos(float(x[2])), math.sin(float(x[2]))
        r = float(x[5])
        out = np.empty(6)
        out[0] = u - u_d * c - v_d * s_ + r * float(x[1])
        out[1] = v + u_d * s_ - v_d * c - r * float(x[0])
        out[2] = r - r_d
        out[3:] = nu_dot_decoupled(self.hull, x[3:], np.array([tau[0], 0.0, tau[1]]))
        return self.period_s * out

    def planned_wrench(self) -> np.ndarray | None:
        """(N_p, 2) the wrench (τ_u N, τ_r N·m) the last step planned over its horizon, period
        by period from its own: the MPC's moves (the input held after the last block) plus that
        step's compensation, held. ``None`` before the first step, and with the pre-stabilised
        MPC (its moves are corrections to a feedback on the predicted state). A diagnostic: set
        beside :meth:`predicted_errors`, what the MPC expects its moves to do."""
        sol = self._last_solution
        if sol is None or not isinstance(self._mpc, IncrementalMpc):
            return None
        npred = self._mpc.s.horizon_np
        steps = np.repeat(sol.plan, np.asarray(self._mpc.s.move_blocks), axis=0)[:npred]
        u_prev = sol.u_mpc - sol.delta_u
        u = u_prev + np.cumsum(steps, axis=0)
        if u.shape[0] < npred:
            u = np.vstack([u, np.repeat(u[-1:], npred - u.shape[0], axis=0)])
        return u + self._u_comp

    def predicted_errors(self) -> np.ndarray | None:
        """(N_p, 3) the last step's predicted tracking errors (x_e m, y_e m, ψ_e rad) at t_k +
        i T_s, i = 1 … N_p (Eq. 18: in the vessel's body axes), under :meth:`planned_wrench`;
        None before the first step."""
        sol = self._last_solution
        return None if sol is None else sol.predicted_y.copy()

    @property
    def prediction(self) -> str:
        """The MPC's prediction, ``MpcSettings.prediction``: "incremental" (the paper's, and
        the pre-stabilised MPC's) or "rti" (re-linearised along the plan)."""
        return self._mpc.s.prediction

    @property
    def horizon_np(self) -> int:
        """N_p, the MPC's prediction horizon in periods (a forecast covers N_p + 1 times)."""
        return self._mpc.s.horizon_np

    @property
    def observer(self) -> RbfDisturbanceObserver | None:
        return self._obs

    def _comp_bounds(self, u_comp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cs = self.cs
        safe = np.asarray(cs.u_safe)
        if cs.reconstruction == "none":
            return self._u_min.copy(), self._u_max.copy()
        if cs.reconstruction == "symmetric":
            lo = self._u_min + np.abs(u_comp) + safe
            hi = self._u_max - np.abs(u_comp) - safe
        else:
            lo = self._u_min - u_comp + safe
            hi = self._u_max - u_comp - safe
        return lo, np.maximum(hi, lo)

    def step(
        self,
        t_s: float,
        state: VesselState,
        reference: Trajectory,
        applied_prev: WrenchDemand | None,
    ) -> ControlOutput:
        t0 = time.perf_counter()
        ts = self.period_s
        npred = self._mpc.s.horizon_np
        window = reference.sample_many(t_s + ts * np.arange(npred + 1))
        ref_now = ReferencePoint(t_s, *window[:, 0].tolist())
        xe, ye, pe = tracking_error(state, ref_now)
        current = None
        u_m_s, v_m_s = state.u_m_s, state.v_m_s
        if self.cs.current_aware:
            current = (state.current_n_m_s, state.current_e_m_s)
            uc, vc = current_in_body(current, state.psi_rad)
            u_m_s, v_m_s = u_m_s - uc, v_m_s - vc  # relative to the water
        x = np.array([xe, ye, pe, u_m_s, v_m_s, state.r_rad_s])
        x_meas = x
        if self._notch is not None:
            # filter ψ_e continuously across ±π, then wrap back
            if self._psi_e_unwrapped is None:
                self._psi_e_unwrapped = pe
            else:
                self._psi_e_unwrapped += float(wrap_pi(pe - self._psi_e_unwrapped))
            xf = self._notch.step(
                np.array([self._psi_e_unwrapped, u_m_s, v_m_s, state.r_rad_s])
            )
            x = np.array([xe, ye, float(wrap_pi(xf[0])), xf[1], xf[2], xf[3]])
        u_total_prev = (
            np.array([applied_prev.tau_u_N, applied_prev.tau_r_Nm])
            if applied_prev is not None
            else self._u_total_prev
        )
        # what the MPC itself contributed last period (the plant saw u_total_prev)
        u_mpc_prev = u_total_prev - self._u_comp

        # 1. ΔX_k, optionally with the residual wave filter
        if self._x_prev is None:
            dx_meas = np.zeros(6)
        else:
            dx_meas = x - self._x_prev
            dx_meas[2] = float(wrap_pi(dx_meas[2]))
            if current is not None and self._current_prev is not None:
                # Both samples' velocities against this sample's current: the current's own
                # change since k−1 (the water moved, not the hull) is not motion the hull's
                # dynamics explain, and the model would extrapolate it as an acceleration over
                # the horizon (the simulated current drifts by ~1.7 mm/s per 0.1 s step: ~20× the
                # one-step model error in u_r, v_r). The rotation of the current in body axes
                # with the heading stays in ΔX_k.
                duc, dvc = current_in_body(
                    (current[0] - self._current_prev[0], current[1] - self._current_prev[1]),
                    self._psi_prev,
                )
                dx_meas[3] += duc
                dx_meas[4] += dvc
        # the drives' lag: what they deliver now of the totals and of the MPC's own input
        alpha, beta = self._lag_alpha, self._lag_beta
        if self._tau_a_total is None:
            # first step: the drives are taken as settled on what they were last given
            self._tau_a_total, self._tau_a_mpc = u_total_prev.copy(), u_mpc_prev.copy()
            dtau_a_mpc = np.zeros(2)
        else:
            self._tau_a_total = self._tau_a_total + alpha * (u_total_prev - self._tau_a_total)
            new_mpc = self._tau_a_mpc + alpha * (u_mpc_prev - self._tau_a_mpc)
            dtau_a_mpc = new_mpc - self._tau_a_mpc
            self._tau_a_mpc = new_mpc
        # the tracking options hold while the reference moves fast enough (CompositeSettings)
        tracking = float(window[3, 0]) >= self.cs.tracking_options_min_speed_m_s
        # this period's rate bounds (compensation step, reconstruction, projection)
        self._du = self._du_track if tracking else self._du_hold
        # the forecast disturbance (a diagnostic), while tracking
        accel = None
        if self.disturbance_forecast is not None and tracking:
            accel = forecast_accelerations(self.disturbance_forecast, t_s, ts, npred)
        if self.cs.model_increments:
            # the model's step from this sample under the last period's input, plus the
            # low-passed residual of the measured increment against the model's step (the
            # residual is followed at every speed, so the switch does not jump)
            if self._x_prev is not None and self._f_prev is not None:
                a_r = ts / (self.cs.increment_residual_time_constant_s + ts)
                self._inc_resid += a_r * ((dx_meas - self._f_prev) - self._inc_resid)
                if tracking:
                    dx_meas = self._model_step(x, self._input_prev, window[:, 0], current,
                                               state.psi_rad) + self._inc_resid
                    if accel is not None:
                        # the model's step knows the forecast's load of this period, so the
                        # increment carries today's disturbance and the trend only its change
                        dx_meas[3:] += ts * 0.5 * (accel[0] + accel[1])
        tc = self.cs.residual_filter_time_constant_s
        if tc > 0.0 and self._last_model is not None:
            a, b = self._last_model
            dx_pred = a @ self._dx_used + b @ (u_mpc_prev - self._u_mpc_prev)
            resid = dx_meas - dx_pred
            alpha = ts / (tc + ts)
            self._resid_lp += alpha * (resid - self._resid_lp)
            dx_used = dx_pred + self._resid_lp
        else:
            dx_used = dx_meas
        t_obs = time.perf_counter()

        # 2. observer and compensation
        status: dict[str, float | int | bool | str] = {}
        u_comp = np.zeros(2)
        if self._obs is not None:
            o = self._obs.step(t_s, x_meas[3:], u_total_prev)
            status.update(
                d_hat_u_m_s2=o.d_hat_u_m_s2,
                d_hat_r_rad_s2=o.d_hat_r_rad_s2,
                d_slow_u_m_s2=o.d_slow_u_m_s2,
                d_slow_r_rad_s2=o.d_slow_r_rad_s2,
                u_tilde_m_s=o.u_tilde_m_s,
                r_tilde_rad_s=o.r_tilde_rad_s,
                w_norm_u=o.w_norm_u,
                w_norm_r=o.w_norm_r,
            )
            if self.cs.compensation:
                target = np.array(
                    [-self.hull.m11 * o.d_slow_u_m_s2, -self.hull.m33 * o.d_slow_r_rad_s2]
                )
                if self.cs.comp_max_fraction > 0.0:
                    cap = self.cs.comp_max_fraction * np.minimum(-self._u_min, self._u_max)
                    target = np.minimum(np.maximum(target, -cap), cap)
                if self.cs.comp_rate_fraction > 0.0:
                    step = self.cs.comp_rate_fraction * self._du
                    target = np.minimum(
                        np.maximum(target, self._u_comp - step), self._u_comp + step
                    )
                u_comp = target
        obs_ms = (time.perf_counter() - t_obs) * 1e3
        du_comp = u_comp - self._u_comp

        # 3. reconstruction
        lo, hi = self._comp_bounds(u_comp)
        if self.cs.rate_aware:
            du_max = np.maximum(self._du - np.maximum(du_comp, 0.0), 0.0)
            du_min = -np.maximum(self._du + np.minimum(du_comp, 0.0), 0.0)
        else:
            du_max, du_min = self._du.copy(), -self._du
        span = np.maximum(np.abs(u_comp) + np.asarray(self.cs.u_safe), 1e-3)
        budget = 1.0
        tc = self._mpc.s.thrust_rate_coupling
        if tc is not None:
            # the drives' shared rate: what the compensation's own step uses is not the MPC's
            budget = max(1.0 - tc[0] * abs(float(du_comp[0])) - tc[1] * abs(float(du_comp[1])),
                         0.0)
        bounds = MpcBounds(u_min=lo, u_max=hi, du_min=du_min, du_max=du_max, slack_span=span,
                           coupled_rate_budget=budget)

        # 4. MPC and the total; a catch-up reference may carry its own weight on Δτ_r
        end = reference.catch_up_end_s
        catching_up = end is not None and t_s < end
        self._mpc.set_catch_up(catching_up)
        status["catch_up"] = catching_up
        dx_mpc = dx_used if self._mpc.nx == 6 else np.concatenate([dx_used, dtau_a_mpc])
        trend = None if accel is None else _trend(accel)
        status["disturbance_forecast"] = trend is not None
        if self._mpc.nx == 6:
            sol = self._mpc.solve(x, dx_mpc, u_mpc_prev, window, bounds, d_accel_rate=trend,
                                  current_ned=current)
        else:
            sol = self._mpc.solve(x, dx_mpc, u_mpc_prev, window, bounds, d_accel_rate=trend,
                                  current_ned=current, lag_active=tracking)
        status["tracking_options"] = bool(tracking and (self.cs.model_increments
                                                        or self._mpc.nx > 6))
        u_total = sol.u_mpc + u_comp
        projected = False
        if self.cs.project_total:
            lo_t = np.maximum(self._u_min, u_total_prev - self._du)
            hi_t = np.minimum(self._u_max, u_total_prev + self._du)
            clipped = np.minimum(np.maximum(u_total, lo_t), np.maximum(lo_t, hi_t))
            if float(np.abs(clipped - u_total).max()) > 1e-9:
                projected = True
                # the MPC sees next period what was really applied: U(k) = U_total − U_comp
                u_total = clipped

        if self.cs.model_increments:
            # the input the hull sees over the coming period (its mean under the drives' lag)
            # and the model's step over it from this sample: the next step's residual
            self._input_prev = (1.0 - beta) * self._tau_a_total + beta * u_total
            self._f_prev = self._model_step(x, self._input_prev, window[:, 0], current,
                                            state.psi_rad)
            if accel is not None:  # with the forecast's load over the period, as above
                self._f_prev[3:] += ts * 0.5 * (accel[0] + accel[1])
        self._x_prev = x
        self._current_prev = current
        self._psi_prev = state.psi_rad
        self._dx_used = dx_used
        self._u_comp = u_comp
        self._u_total_prev = u_total
        self._u_mpc_prev = u_mpc_prev
        self._last_model = self._mpc.last_model
        self._last_solution = sol
        status.update(
            qp_solve_ms=sol.qp_solve_ms,
            refine_ms=sol.refine_ms,
            qp_refinement=sol.refinement,
            build_ms=sol.build_ms,
            observer_ms=obs_ms,
            step_ms=(time.perf_counter() - t0) * 1e3,
            qp_iterations=sol.iterations,
            qp_solved=sol.solved,
            qp_status=sol.solver_status,
            slack=sol.slack,
            tau_comp_u_N=float(u_comp[0]),
            tau_comp_r_Nm=float(u_comp[1]),
            tau_mpc_u_N=float(sol.u_mpc[0]),
            tau_mpc_r_Nm=float(sol.u_mpc[1]),
            bound_u_min_N=float(lo[0]),
            bound_u_max_N=float(hi[0]),
            bound_r_min_Nm=float(lo[1]),
            bound_r_max_Nm=float(hi[1]),
            total_projected=projected,
            active_mag_u=bool(abs(sol.u_mpc[0] - hi[0]) < 1.0 or abs(sol.u_mpc[0] - lo[0]) < 1.0),
            active_mag_r=bool(abs(sol.u_mpc[1] - hi[1]) < 1.0 or abs(sol.u_mpc[1] - lo[1]) < 1.0),
            active_rate_u=bool(abs(abs(sol.delta_u[0]) - self._du[0]) < 1.0),
            active_rate_r=bool(abs(abs(sol.delta_u[1]) - self._du[1]) < 1.0),
            x_e_m=xe,
            y_e_m=ye,
            psi_e_rad=pe,
        )
        return ControlOutput(
            demand=WrenchDemand(t_s=t_s, tau_u_N=float(u_total[0]), tau_r_Nm=float(u_total[1])),
            status=status,
        )

