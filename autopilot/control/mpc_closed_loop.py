"""Pre-stabilised ("closed-loop paradigm") incremental MPC — ours.

Why. The sway–yaw mode of Explorer is open-loop unstable (+1.45 s⁻¹ at 5 m/s, +2.8 s⁻¹ at
9.5 m/s). The paper's open-loop prediction Y = Ψξ + ΘΔU over a useful horizon multiplies that
mode by e^{growth·N_p·T_s} (≈ e^{17} at 9.5 m/s over 6 s): the free response is numerically
meaningless and dominates the QP. In Test 2's catch-up the open-loop MPC keeps full thrust while
30 m ahead of the reference, because the predicted heading divergence swamps everything else.

What. The standard remedy for unstable plants (Rossiter, Kouvaritakis & Rice, "A numerically
robust state-space approach to stable-predictive control strategies", Automatica 34(1), 1998;
Rossiter, *Model-based predictive control*, 2003, Ch. 6): predict with a stabilising state
feedback inside the model and optimise only perturbations c around it,

    ΔU_i = −K ξ_i + c_i,     ξ_{i+1} = (Ã − B̃K) ξ_i + B̃ c_i + Δc_i

on the same incremental model ξ = [ΔX; Y] of Eqs. 28–30. K and the terminal weight P are the
LQR solution (Q on Y, R·``prestabiliser_r_factor`` on ΔU), tracked each step by a few Riccati
iterations from the last P. c is parameterised by the same move blocks as the open-loop MPC.
The cost is Eq. 33 (plus the terminal P); the input limits are imposed on the first
``constrained_steps`` predicted moves — rate limits hard, magnitude limits softened by ζ (Eq. 37)
— which must lie in unit-length blocks so the rate rows are always feasible.
"""

from __future__ import annotations

import time

import numpy as np
import osqp
import scipy.sparse as sp

from autopilot.control.mpc import (
    _DAQP_SET_UP,
    _OSQP_INF,
    MpcBounds,
    MpcSettings,
    MpcSolution,
    _daqp,
    stabilising_dare,
    step_model,
)
from autopilot.gnc import sat
from autopilot.vessel import HullParams


class PrestabilisedMpc:
    """Same ``solve`` signature and output as :class:`~autopilot.control.mpc.IncrementalMpc`."""

    def __init__(self, hull: HullParams, settings: MpcSettings, du_scale: np.ndarray) -> None:
        ncon = settings.constrained_steps
        if settings.riccati_iterations < 1:
            raise ValueError("the pre-stabilised MPC needs riccati_iterations >= 1")
        if not 1 <= ncon <= settings.horizon_nc or any(
            b != 1 for b in settings.move_blocks[:ncon]
        ):
            raise ValueError(
                f"constrained_steps ({ncon}) must be in [1, horizon_nc] and cover only "
                f"unit-length move blocks, got move_blocks={settings.move_blocks}"
            )
        self.hull = hull
        self.nx = 6  # the incremental state ΔX (no drive-lag states: MpcSettings rejects them)
        self.s = settings
        self._np = settings.horizon_np
        self._nc = settings.horizon_nc
        self._ncon = ncon
        self._scale = (
            np.asarray(du_scale, dtype=float) if settings.scale_variables else np.ones(2)
        )
        blocks = np.asarray(settings.move_blocks)
        starts = np.concatenate([[0], np.cumsum(blocks)[:-1]])
        self._block_of_step = np.full(self._np, -1, dtype=int)
        for j, (s0, n) in enumerate(zip(starts, blocks, strict=True)):
            self._block_of_step[s0 : s0 + n] = j
        self._q = np.asarray(settings.q_diag, dtype=float)
        self._r_base = np.asarray(settings.r_diag, dtype=float)
        self._r_catch_up = np.asarray(settings.r_diag_catch_up, dtype=float)
        self._r = self._r_base
        self._r_lqr = self._r * settings.prestabiliser_r_factor
        self._p_term: np.ndarray | None = None
        self._prob: osqp.OSQP | object | None = None  # object: _DAQP_SET_UP
        self._obj_scale = 1.0
        self.last_model: tuple[np.ndarray, np.ndarray] | None = None
        nz = 2 * self._nc + 1
        self._nz = nz
        cols_, rows_ = np.nonzero(np.tril(np.ones((nz, nz))))
        self._p_rows, self._p_cols = rows_, cols_
        self._n_rows = 6 * ncon + 1
        pat = np.zeros((self._n_rows, nz))
        pat[:, :-1] = 1.0
        pat[2 * ncon : 6 * ncon, -1] = 1.0
        pat[-1, -1] = 1.0
        c_idx, r_idx = np.nonzero(pat.T)  # CSC order: by column, rows ascending
        self._a_rows, self._a_cols = r_idx, c_idx

    def _lqr(self, at: np.ndarray, bt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qt = np.zeros((9, 9))
        qt[6:, 6:] = np.diag(self._q)
        rt = np.diag(self._r_lqr)
        if self._p_term is None:
            # only a stabilising DARE solution (there is none for this model: mpc.py,
            # stabilising_dare); scipy's non-stabilising ones reach ~1e14
            p0 = stabilising_dare(at, bt, qt, rt)
            self._p_term = qt + np.eye(9) if p0 is None else p0
        p = self._p_term
        for _ in range(self.s.riccati_iterations):
            pb = p @ bt
            k = np.linalg.solve(rt + bt.T @ pb, pb.T @ at)
            p = qt + at.T @ p @ (at - bt @ k)
            p = 0.5 * (p + p.T)
        if not np.all(np.isfinite(p)):
            p = qt + np.eye(9)
        self._p_term = p
        pb = p @ bt
        return np.linalg.solve(rt + bt.T @ pb, pb.T @ at), p

    def set_catch_up(self, active: bool) -> None:
        """R on the moves from ``settings.r_tau_r_catch_up`` (``active``) or ``r_diag``; the
        pre-stabilising gain K keeps its own R (``prestabiliser_r_factor`` × ``r_diag``)."""
        self._r = self._r_catch_up if active else self._r_base

    def solve(
        self,
        x: np.ndarray,
        dx: np.ndarray,
        u_prev: np.ndarray,
        ref_window: np.ndarray,
        bounds: MpcBounds,
        d_accel_rate: np.ndarray | None = None,
        current_ned: tuple[float, float] | None = None,
    ) -> MpcSolution:
        t0 = time.perf_counter()
        s = self.s
        npred, nc, ncon, nz = self._np, self._nc, self._ncon, self._nz
        ref_window, a, b, dc = step_model(self.hull, s, x, ref_window, d_accel_rate, current_ned)
        self.last_model = (a, b)
        at = np.zeros((9, 9))
        at[:6, :6] = a
        at[6:, :6] = a[:3]
        at[6:, 6:] = np.eye(3)
        bt = np.vstack([b, b[:3]])
        k, p_term = self._lqr(at, bt)
        acl = at - bt @ k
        dcaug = np.hstack([dc, dc[:, :3]])  # Y_{i+1} = Y_i + C ΔX_{i+1}

        # ξ_i and ΔU_i as affine maps of [1; w] (w: scaled block variables, c = S w)
        bs = bt * self._scale
        ds = np.diag(self._scale)
        m = np.zeros((9, nz))
        m[:6, 0] = dx
        m[6:, 0] = x[:3]
        ys = np.empty((npred, 3, nz))
        dus = np.empty((npred, 2, nz))
        blk = self._block_of_step
        for i in range(npred):
            du = -k @ m
            j = blk[i]
            m = acl @ m
            if j >= 0:
                du[:, 1 + 2 * j : 3 + 2 * j] += ds
                m[:, 1 + 2 * j : 3 + 2 * j] += bs
            m[:, 0] += dcaug[i]
            dus[i] = du
            ys[i] = m[6:]
        fy = ys.reshape(3 * npred, nz)
        fu = dus.reshape(2 * npred, nz)
        wy = np.tile(self._q, npred)
        wu = np.tile(self._r, npred)
        hfull = fy.T @ (fy * wy[:, None]) + fu.T @ (fu * wu[:, None]) + m.T @ p_term @ m
        p_full = np.zeros((nz, nz))
        p_full[:-1, :-1] = hfull[1:, 1:]
        p_full[-1, -1] = s.rho_zeta
        q = np.zeros(nz)
        q[:-1] = hfull[1:, 0]
        if self._prob is None:
            self._obj_scale = 1.0 / max(float(np.max(np.abs(np.diag(hfull[1:, 1:])))), 1e-12)
        p_full *= self._obj_scale
        q *= self._obj_scale

        span = np.asarray(bounds.slack_span, dtype=float)
        if span.shape != (2,) or not np.all(span > 0) or not np.all(np.isfinite(span)):
            raise ValueError(f"slack_span must be two positive finite numbers, got {span!r}")
        du_c = fu[: 2 * ncon]
        cum = np.cumsum(dus[:ncon], axis=0).reshape(2 * ncon, nz)
        amat = np.zeros((self._n_rows, nz))
        amat[: 2 * ncon, :-1] = du_c[:, 1:]
        amat[2 * ncon : 4 * ncon, :-1] = cum[:, 1:]
        amat[2 * ncon : 4 * ncon, -1] = -np.tile(span, ncon)
        amat[4 * ncon : 6 * ncon, :-1] = cum[:, 1:]
        amat[4 * ncon : 6 * ncon, -1] = np.tile(span, ncon)
        amat[-1, -1] = 1.0
        inf = np.full(2 * ncon, np.inf)
        lo = np.concatenate(
            [np.tile(bounds.du_min, ncon) - du_c[:, 0], -inf,
             np.tile(bounds.u_min - u_prev, ncon) - cum[:, 0], [0.0]]
        )
        hi = np.concatenate(
            [np.tile(bounds.du_max, ncon) - du_c[:, 0],
             np.tile(bounds.u_max - u_prev, ncon) - cum[:, 0], inf, [1.0]]
        )
        build_ms = (time.perf_counter() - t0) * 1e3
        px = p_full[self._p_rows, self._p_cols]
        ax = amat[self._a_rows, self._a_cols]
        try:
            if s.qp_solver == "daqp":
                self._prob = _DAQP_SET_UP  # (fixes the objective normalisation above)
                x_sol, _, flag, info = _daqp().solve(
                    p_full, q, amat, np.minimum(hi, _OSQP_INF), np.maximum(lo, -_OSQP_INF)
                )
                status = "solved" if flag == 1 else f"daqp exitflag {flag}"
                iters, solve_s = int(info["iterations"]), float(info["solve_time"])
            elif self._prob is None:
                pm = sp.csc_matrix((px, (self._p_rows, self._p_cols)), shape=(nz, nz))
                am = sp.csc_matrix((ax, (self._a_rows, self._a_cols)), shape=amat.shape)
                if pm.nnz != px.size or am.nnz != ax.size:
                    raise ValueError("constraint or cost pattern lost explicit zeros")
                self._prob = osqp.OSQP()
                self._prob.setup(
                    P=pm, q=q, A=am, l=lo, u=hi, verbose=False,
                    eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter,
                    polishing=s.polishing, warm_starting=True,
                )
                res = self._prob.solve(raise_error=False)
                status = str(res.info.status)
                x_sol, iters, solve_s = res.x, int(res.info.iter), float(res.info.solve_time)
            else:
                self._prob.update(Px=px, Ax=ax, q=q, l=lo, u=hi)
                res = self._prob.solve(raise_error=False)
                status = str(res.info.status)
                x_sol, iters, solve_s = res.x, int(res.info.iter), float(res.info.solve_time)
        except (osqp.OSQPException, ValueError) as exc:
            self._prob = None
            status, x_sol, iters, solve_s = f"osqp error: {exc}", None, 0, 0.0
        solved = status == "solved" and x_sol is not None and np.all(np.isfinite(x_sol))
        if solved:
            w = x_sol[:-1]
            slack = float(sat(x_sol[-1], 0.0, 1.0))
        else:
            # fallback: the pre-stabilising feedback alone (c = 0), clipped to the bounds
            w = np.zeros(2 * nc)
            slack = 0.0
        coef = np.concatenate([[1.0], w])
        du_seq = dus @ coef
        du0 = du_seq[0].copy()
        qp_du0 = du0.copy() if solved else None
        if not solved:
            du0 = np.clip(u_prev + du0, bounds.u_min, bounds.u_max) - u_prev
        # the rate limit is physical: remove what the solver's tolerance left (≤ eps)
        du0 = np.clip(du0, bounds.du_min, bounds.du_max)
        return MpcSolution(
            delta_u=du0,
            u_mpc=u_prev + du0,
            plan=du_seq[:nc],
            slack=slack,
            solved=bool(solved),
            solver_status=status,
            iterations=iters,
            qp_solve_ms=solve_s * 1e3,
            build_ms=build_ms,
            predicted_y=ys @ coef,
            qp_delta_u=qp_du0,
        )
