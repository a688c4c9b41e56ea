"""The incremental MPC with a prediction that follows its own plan (a real-time iteration).

:class:`~autopilot.control.mpc.IncrementalMpc` linearises the model once per step, about the
reference (or the measured state), and predicts all N_p periods with that one (A, B). The
sway–yaw mode of the hull is unstable about a reference at speed (+0.76 s⁻¹ at 3 m/s), so a
prediction from one linearisation drifts from what the hull does within 2–3 s when the boat
is off the reference; measured in the oracle's loop, 8.6° of heading (median) 3 s ahead in
the default sea (docs/guidance.md, "The RDO-MPC on the oracle's plant").

:class:`RtiMpc` keeps everything else of the MPC — the move blocks, the weights, the terminal
cost, the bounds, the slack, the QP and its solver — and changes the prediction only
(``MpcSettings.prediction = "rti"``). Every step:

1. the nominal inputs Ū_i are the last plan shifted by one period (the last held), or U(k−1)
   held before the first plan;
2. the model (the error kinematics and the hull of ``RdoMpcController._model_step``, with the
   drives' lag when ``actuator_lag_s`` > 0) is run from the present state along Ū, with the
   disturbance that the last increment ΔX_k carries beyond the model's own step held over
   the horizon (d = ΔX_k − T_s f(X_k, the last period's input); with the model-based
   increments that is the low-passed residual), plus a forecast's change of it when given;
3. the model is linearised period by period along that run (analytic Jacobians, A_i, B_i),
   and the outputs' free response (every move zero) and their sensitivity Θ to the block
   moves follow to first order about the run;
4. the QP of Eq. 38 is built from them as :class:`IncrementalMpc` builds it (one QP, solved
   once: a Gauss–Newton step, not an iterated nonlinear solve).

The compiled prediction is :func:`~autopilot.control.mpc_kernels.rti_prediction`; its plain
counterpart for tests is :func:`rti_prediction_reference`. The study that motivated it is
``sitl/mission_oracle.rti_mpc_run`` (the same idea on the oracle's CasADi model).
"""

from __future__ import annotations

import numpy as np

from autopilot.control import mpc_kernels as _kernels
from autopilot.control.mpc import (
    IncrementalMpc,
    MpcBounds,
    MpcSettings,
    MpcSolution,
    lag_coefficients,
)
from autopilot.vessel import HullParams


def block_counts(move_blocks: tuple[int, ...], horizon_np: int) -> np.ndarray:
    """(N_p, N_c): how many of block b's per-step moves the input U_i of period i includes
    (U_i = U(k−1) + Σ_b n[i, b] ΔU_b; after the last block the input is held)."""
    blocks = np.asarray(move_blocks, dtype=float)
    starts = np.concatenate([[0.0], np.cumsum(blocks)[:-1]])
    i = np.arange(horizon_np, dtype=float)[:, None]
    return np.clip(i + 1.0 - starts[None, :], 0.0, blocks[None, :])


def forecast_increments(d_accel_rate: np.ndarray, period_s: float, horizon_np: int) -> np.ndarray:
    """(N_p, 6) what a forecast adds to each period's increment of the run: T_s × the mean,
    over period i, of the acceleration's change since now (``d_accel_rate`` (N_p, 6) is that
    change per step, :func:`~autopilot.control.rdo_mpc.forecast_trend`; today's value is in
    the increment ΔX_k already). A ramp of c per step adds c N² T_s / 2 of velocity over N
    periods. Raises ``ValueError`` unless ``d_accel_rate`` is a finite (N_p, 6) array."""
    trend = np.asarray(d_accel_rate, dtype=float)
    if trend.shape != (horizon_np, 6) or not np.isfinite(trend).all():
        raise ValueError(f"d_accel_rate must be a finite ({horizon_np}, 6) array, "
                         f"got shape {trend.shape}")
    cum = np.vstack([np.zeros((1, 6)), np.cumsum(trend, axis=0)])
    return period_s * 0.5 * (cum[:-1] + cum[1:])


class RtiMpc(IncrementalMpc):
    """:class:`IncrementalMpc` whose prediction is re-linearised along its shifted last plan
    (see the module docstring). The same constructor and :meth:`solve`."""

    def __init__(self, hull: HullParams, settings: MpcSettings, du_scale: np.ndarray) -> None:
        if settings.prestabilise:
            raise ValueError("prediction 'rti' is not supported with prestabilise")
        super().__init__(hull, settings, du_scale)
        self._n_blk = block_counts(settings.move_blocks, settings.horizon_np)
        self._alpha, self._beta = lag_coefficients(settings.period_s, settings.actuator_lag_s)
        self._u_nom: np.ndarray | None = None  # (N_p, 2) this step's nominal inputs
        self._tau_a: np.ndarray | None = None  # the delivered input (the MPC's share), now
        self._tau_a_prev: np.ndarray | None = None
        self._step_args: tuple = ()
        #: (N_p + 1, nx) the last step's nominal run (a diagnostic)
        self.last_run: np.ndarray | None = None

    def solve(
        self,
        x: np.ndarray,
        dx: np.ndarray,
        u_prev: np.ndarray,
        ref_window: np.ndarray,
        bounds: MpcBounds,
        d_accel_rate: np.ndarray | None = None,
        current_ned: tuple[float, float] | None = None,
        lag_active: bool = True,
    ) -> MpcSolution:
        """:meth:`IncrementalMpc.solve`, on the re-linearised prediction. ``dx`` must be ΔX_k
        (and, with the drives' lag, the delivered input's increment Δτ_a,k, which this MPC
        sums to know the delivered input)."""
        u_prev = np.asarray(u_prev, dtype=float)
        dx = np.asarray(dx, dtype=float)
        if dx.shape != (self.nx,):
            raise ValueError(f"dx must be ({self.nx},), got shape {dx.shape}")
        if self.nx > 6:
            if self._tau_a is None:
                # first step: the drives are taken as settled on U(k−1), as the composite does
                self._tau_a = u_prev.copy()
            else:
                self._tau_a = self._tau_a + dx[6:]
            self._tau_a_prev = self._tau_a - dx[6:]
        npred = self._np
        extra = (np.zeros((npred, 6)) if d_accel_rate is None
                 else forecast_increments(d_accel_rate, self.s.period_s, npred))
        lag = self.s.actuator_lag_s > 0.0 and lag_active
        alpha, beta = (self._alpha, self._beta) if lag else (1.0, 1.0)
        u_nom = (np.repeat(u_prev[None, :], npred, axis=0) if self._u_nom is None
                 else self._u_nom)
        self._step_args = (u_prev, u_nom, extra, alpha, beta, current_ned)
        sol = super().solve(x, dx, u_prev, ref_window, bounds, d_accel_rate=None,
                            current_ned=current_ned, lag_active=lag_active)
        # the next step's nominal inputs: this plan, shifted by one period, the last held
        u_plan = u_prev + self._n_blk @ sol.plan
        self._u_nom = np.vstack([u_plan[1:], u_plan[-1:]])
        return sol

    def _rti(self, x: np.ndarray, dx: np.ndarray, ref_window: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(Y_free, Θ, ΔX_N free, Φ, A_{N−1}, B_{N−1}) of this step's run (the kernel's
        outputs; the weighted extra outputs less their reference rows)."""
        u_prev, u_nom, extra, alpha, beta, current_ned = self._step_args
        npred, nc, ny, nx = self._np, self._nc, self._ny, self.nx
        lagged = nx > 6
        tau_a = self._tau_a if lagged else self._zero2
        tau_a_prev = self._tau_a_prev if lagged else self._zero2
        cur = (np.array([float(current_ned[0]), float(current_ned[1])])
               if current_ned is not None else self._zero2)
        ref_c = np.ascontiguousarray(ref_window[:, : npred + 1], dtype=np.float64)
        y_free = np.empty((npred, ny))
        theta = np.empty((ny * npred, 2 * nc))
        dxn_free, phi = np.empty(nx), np.empty((nx, 2 * nc))
        a_last, b_last = np.empty((nx, nx)), np.empty((nx, 2))
        run = np.empty((npred + 1, nx))
        fn = _kernels.rti_prediction if self.fast else rti_prediction_reference
        fn(self._hull_coef, np.ascontiguousarray(x, dtype=np.float64), tau_a, tau_a_prev,
           u_prev, np.ascontiguousarray(u_nom), dx, extra, ref_c, float(self.s.period_s),
           float(alpha), float(beta), lagged, cur, current_ned is not None, self._n_blk,
           self._out_arr, y_free, theta, dxn_free, phi, a_last, b_last, run)
        for col, row in self._extra_out:
            y_free[:, col] -= ref_c[row, 1:]  # r − r_d, u − u_d
        self.last_run = run
        return y_free, theta, dxn_free, phi, a_last, b_last

    def _condense_reference(self, a, b, dx, x, dc, ref_window, first):
        y_free, theta, dxn_free, phi, a_l, b_l = self._rti(x, dx, ref_window)
        p_full, q = self._qp_from_prediction(y_free, theta, dxn_free, phi, a_l, b_l, first)
        return y_free, theta, p_full, q

    def _condense_fast(self, a, b, dx, x, dc, ref_window, first):
        y_free, theta, p_full, q = self._condense_reference(a, b, dx, x, dc, ref_window, first)
        return y_free, theta, p_full, q, p_full[self._p_rows_all, self._p_cols_all]


def rti_prediction_reference(hull, x0, tau_a0, tau_a_prev, u_prev, u_nom, dx0, extra, ref, ts,
                             alpha, beta, lagged, current, use_current, n_blk, out, y_free,
                             theta, dxn_free, phi, a_last, b_last, x_nom) -> None:
    """:func:`~autopilot.control.mpc_kernels.rti_prediction` in plain numpy, with the
    Jacobians by central differences of the model (tests pin the kernel against it)."""
    m11, m22, m33, x_u, x_uu, y_v, y_vv, y_r, n_v, n_r, n_rr = (float(v) for v in hull)
    npred, nc = u_nom.shape[0], n_blk.shape[1]
    nx = 8 if lagged else 6

    def f_x(xs: np.ndarray, tau: np.ndarray, col: int) -> np.ndarray:
        xe, ye, pe, u, v, r = xs
        ud, vd, rd = ref[3, col], ref[4, col], ref[5, col]
        uc = vc = 0.0
        if use_current:
            psi = ref[2, col] + pe
            uc = current[0] * np.cos(psi) + current[1] * np.sin(psi)
            vc = -current[0] * np.sin(psi) + current[1] * np.cos(psi)
        return np.array([
            u + uc - ud * np.cos(pe) - vd * np.sin(pe) + r * ye,
            v + vc + ud * np.sin(pe) - vd * np.cos(pe) - r * xe,
            r - rd,
            (tau[0] + m22 * v * r - x_u * u - x_uu * abs(u) * u) / m11,
            (-m11 * u * r - y_v * v - y_vv * abs(v) * v - y_r * r) / m22,
            (tau[1] + (m11 - m22) * u * v - n_r * r - n_rr * abs(r) * r - n_v * v) / m33,
        ])

    def step(z: np.ndarray, u: np.ndarray, col: int, d: np.ndarray, ex: np.ndarray):
        tau = (1.0 - beta) * z[6:] + beta * u if lagged else u
        zn = np.empty(nx)
        zn[:6] = z[:6] + ts * f_x(z[:6], tau, col) + d + ex
        if lagged:
            zn[6:] = z[6:] + alpha * (u - z[6:])
        return zn

    tau_back = (1.0 - beta) * tau_a_prev + beta * u_prev if lagged else u_prev
    d = dx0[:6] - ts * f_x(np.asarray(x0, dtype=float), tau_back, 0)
    z = np.concatenate([x0, tau_a0]) if lagged else np.array(x0, dtype=float)
    x_nom[0] = z
    dz = np.zeros(nx)
    sens = np.zeros((nx, 2 * nc))
    eye2 = np.eye(2)
    for i in range(npred):
        u = u_nom[i]
        zero = np.zeros(6)
        a = np.empty((nx, nx))
        bm = np.empty((nx, 2))
        for j in range(nx):
            e = np.zeros(nx)
            e[j] = 1e-6 * max(1.0, abs(z[j]))
            a[:, j] = (step(z + e, u, i, zero, zero) - step(z - e, u, i, zero, zero)) / (2 * e[j])
        for j in range(2):
            e = 1e-3 * eye2[j] * max(1.0, abs(u[j]))
            bm[:, j] = (step(z, u + e, i, zero, zero) - step(z, u - e, i, zero, zero)) / (
                2 * e[j])
        z_new = step(z, u, i, d, extra[i])
        dz_new = a @ dz + bm @ (u_prev - u)
        e_i = np.zeros((2, 2 * nc))
        for b_ in range(nc):
            e_i[:, 2 * b_:2 * b_ + 2] = n_blk[i, b_] * eye2
        sens_new = a @ sens + bm @ e_i
        if i == npred - 1:
            prev_free, prev_sens = z + dz, sens.copy()
            a_last[:], b_last[:] = a, bm
        z, dz, sens = z_new, dz_new, sens_new
        x_nom[i + 1] = z
        y_free[i] = (z + dz)[out]
        theta[i * out.size:(i + 1) * out.size] = sens[out]
    dxn_free[:] = z + dz - prev_free
    phi[:] = sens - prev_sens
