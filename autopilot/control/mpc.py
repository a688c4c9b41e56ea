"""Incremental LTV MPC of Section 3.1 (Eqs. 23–38), solved with OSQP.

Model. State X = [x_e, y_e, ψ_e, u, v, r], input U = [τ_u, τ_r], output Y = [x_e, y_e, ψ_e].
The error dynamics (Eqs. 19–22) are linearised once per step — about the reference
(``linearize_about="reference"``, the paper) or about the measured state ("state", ours) — and
Euler-discretised: A = I + T_s A_c, B = T_s B_c (Eq. 27). The incremental model (Eqs. 28–30)

    ΔX_{k+1} = A ΔX_k + B ΔU_k + Δc_k,     Y_{k+1} = Y_k + C ΔX_{k+1}

carries the last interval's model residual inside ΔX_k, so a constant disturbance is absorbed
without an observer. Δc_k is the known change of the reference-driven drift along the horizon
(u_d(t), r_d(t) vary) plus, when given, the change of an external disturbance estimate.

Prediction. Y = Ψ ξ_k + Θ ΔU (Eq. 32) is never formed with matrix powers: the free response is
propagated by recursion and Θ is block-Toeplitz, Θ[i, l] = C Σ_{m=0}^{i−l−1} A^m B, built from
the recursion G_n = G_{n−1} + A^n B. Beyond N_c the input is held (ΔU = 0).

QP (Eq. 38). Variables z = [w_0 … w_{N_c−1}, ζ] with ΔU_l = S w_l; S is the per-step rate
limit when ``scale_variables`` (ours: every variable is O(1), which OSQP needs), identity
otherwise (as printed: newtons). Constraints: rate bounds on ΔU_l (hard), magnitude bounds on
U(k−1) + Σ ΔU softened by L ζ with L = U_max − U_min (ζ = 1 lifts them entirely), 0 ≤ ζ ≤ 1.
The sparsity pattern is fixed; each step updates P's values, q, l and u in place and warm-starts.

If OSQP does not return ``solved``, the step falls back to the previous plan shifted by one
move, clipped to this step's bounds, and says so in the status (never an exception in the loop).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp
from scipy.linalg.lapack import dgesv as _dgesv

from autopilot.control import mpc_kernels as _kernels
from autopilot.gnc import sat
from autopilot.vessel import HullParams


@dataclass(frozen=True, slots=True)
class MpcSettings:
    period_s: float
    horizon_np: int
    horizon_nc: int
    # Lengths of the move blocks: within block b the per-step increment ΔU is one variable w_b
    # (a ramp), so N_c variables can shape the input over the whole horizon. The paper's N_c
    # single moves are (1, 1, 1, 1, 1); after the last block the input is held.
    move_blocks: tuple[int, ...]
    q_diag: tuple[float, float, float]  # weights on x_e (m), y_e (m), ψ_e (rad)
    r_diag: tuple[float, float]  # weights on Δτ_u (N), Δτ_r (N·m)
    rho_zeta: float  # slack weight ρ_ζ
    # Optional weight on the yaw-rate error r − r_d as a fourth predicted output (ours: damps
    # the open-loop-unstable sway–yaw mode); 0 = the paper's outputs [x_e, y_e, ψ_e] only.
    q_r_error: float
    # Optional weight on the surge-speed error u − u_d ((m/s)⁻²) as a further output (ours,
    # option: keeps a catch-up from running into the speed range where the linearisation about
    # the current state no longer holds); 0 = off.
    q_u_error: float
    scale_variables: bool
    linearize_about: str  # "reference" | "state"
    # Terminal cost ξ_Nᵀ P ξ_N with P the LQR cost-to-go of the incremental model (Q on Y,
    # R on ΔU), tracked by ``riccati_iterations`` Riccati steps per solve from the previous P.
    # 0 = no terminal cost (the paper).
    riccati_iterations: int
    # Pre-stabilised prediction (ours, autopilot/control/mpc_closed_loop.py): ΔU = −Kξ + c with
    # the LQR gain K inside the prediction. False = the paper's open-loop prediction.
    prestabilise: bool
    prestabiliser_r_factor: float  # the LQR of K uses R × this factor
    constrained_steps: int  # limits imposed on the first predicted moves (prestabilised)
    eps_abs: float
    eps_rel: float
    max_iter: int
    polishing: bool
    # Active-set refinement (ours, :func:`refine_active_set`): OSQP's polish done in numpy and
    # made to correct its guess — from OSQP's primal–dual estimate take the active constraints,
    # solve the equality-constrained KKT system exactly, fix the working set a few times if the
    # point fails the KKT check, and keep only a verified KKT point; otherwise finish with OSQP
    # at ``retry_eps``. A loose eps then gives an exact move. (OSQP 1.1.3's own polish prints to
    # stdout from C on every solve with no active constraint, and does not correct its guess.)
    refine_active_set: bool
    retry_eps: float
    # QP solver of the incremental MPC: "osqp" (the paper's; the eps, iteration and refinement
    # settings above apply) or "daqp" (a dual active-set method for small dense QPs, exact
    # like OSQP + the refinement; the OSQP settings are then unused). Both MPC formulations.
    qp_solver: str = "osqp"
    # Weight on Δτ_r while the reference is a catch-up (ours: ``Trajectory.catch_up_end_s``,
    # autopilot/guidance/catch_up.py); None = ``r_diag[1]`` throughout (the paper).
    r_tau_r_catch_up: float | None = None
    # The drives' first-order lag (s) on the input, inside the prediction (ours, option: the
    # mission controller's ``mission_mpc.model_actuator_lag``). 0 = the input acts at once (the
    # paper's model). With a lag T the incremental state gains the delivered input's increment:
    # see :func:`lag_augment`.
    actuator_lag_s: float = 0.0
    # The drives' shared thrust rate (ours, option: the mission controller's
    # ``mission_mpc.coupled_thrust_rates``): (a, b) per step, 1/N and 1/(N·m), for the rows
    # a |Δτ_u| + b |Δτ_r| ≤ 1 on every move. Two thrusters at ±B/2 whose thrust moves by at
    # most ΔT per step give T = τ_u/2 ± τ_r/B, so |Δτ_u|/2 + |Δτ_r|/B ≤ ΔT: a = 1/(2ΔT),
    # b = 1/(B ΔT). The box of rate limits alone lets the MPC plan the full yaw rate (which
    # takes both thrusters' whole rate) and a surge change at once; the yaw-first allocation
    # then leaves the surge where it was. None = the box only (the paper).
    thrust_rate_coupling: tuple[float, float] | None = None
    # The prediction (ours, option: the mission controller's ``mission_mpc.prediction``):
    # "incremental", the paper's, linearised once per step (``linearize_about``); "rti",
    # re-linearised period by period along the shifted last plan
    # (autopilot/control/rti_mpc.py). The QP is the same.
    prediction: str = "incremental"

    @property
    def r_diag_catch_up(self) -> tuple[float, float]:
        """R on (Δτ_u, Δτ_r) while the reference is a catch-up."""
        if self.r_tau_r_catch_up is None:
            return self.r_diag
        return (self.r_diag[0], self.r_tau_r_catch_up)

    def __post_init__(self) -> None:
        if self.r_tau_r_catch_up is not None and not (
            math.isfinite(self.r_tau_r_catch_up) and self.r_tau_r_catch_up > 0.0
        ):
            raise ValueError(
                f"r_tau_r_catch_up must be a finite number > 0 or None, "
                f"got {self.r_tau_r_catch_up!r}"
            )
        if not (math.isfinite(self.actuator_lag_s) and 0.0 <= self.actuator_lag_s <= 10.0):
            raise ValueError(
                f"actuator_lag_s must be a number of seconds in [0, 10], "
                f"got {self.actuator_lag_s!r}"
            )
        if self.thrust_rate_coupling is not None:
            tc = self.thrust_rate_coupling
            if len(tc) != 2 or not all(math.isfinite(v) and v > 0.0 for v in tc):
                raise ValueError("thrust_rate_coupling must be None or two finite numbers > 0 "
                                 f"(a 1/N, b 1/(N·m) per step), got {tc!r}")
            if self.prestabilise:
                raise ValueError("thrust_rate_coupling is not supported with prestabilise (its "
                                 "QP constrains the first moves only); set one of them off")
        if self.actuator_lag_s > 0.0 and self.prestabilise:
            raise ValueError("actuator_lag_s > 0 is not supported with prestabilise (the "
                             "pre-stabilised prediction has no drive-lag states); "
                             "set one of them off")
        if self.prediction not in ("incremental", "rti"):
            raise ValueError(
                f"prediction must be 'incremental' or 'rti', got {self.prediction!r}")
        if self.prediction == "rti" and self.prestabilise:
            raise ValueError("prediction 'rti' is not supported with prestabilise (its "
                             "prediction carries a feedback on the predicted state); "
                             "set one of them off")
        if self.qp_solver not in ("osqp", "daqp"):
            raise ValueError(f"qp_solver must be 'osqp' or 'daqp', got {self.qp_solver!r}")
        if self.horizon_nc < 1 or self.horizon_np < self.horizon_nc:
            raise ValueError(
                f"need 1 <= horizon_nc <= horizon_np, "
                f"got nc={self.horizon_nc}, np={self.horizon_np}"
            )
        if len(self.move_blocks) != self.horizon_nc or self.move_blocks[0] != 1:
            raise ValueError(
                f"move_blocks must have horizon_nc = {self.horizon_nc} entries and start with 1, "
                f"got {self.move_blocks}"
            )
        if any(b < 1 for b in self.move_blocks) or sum(self.move_blocks) > self.horizon_np:
            raise ValueError(
                f"move_blocks must be >= 1 and sum to <= horizon_np = {self.horizon_np}, "
                f"got {self.move_blocks}"
            )
        if self.linearize_about not in ("reference", "state"):
            raise ValueError(
                f"linearize_about must be 'reference' or 'state', got {self.linearize_about!r}"
            )


@dataclass(frozen=True, slots=True)
class MpcBounds:
    """Bounds for one solve: magnitude bounds on U (N, N·m) and per-step bounds on ΔU."""

    u_min: np.ndarray  # (2,)
    u_max: np.ndarray  # (2,)
    du_min: np.ndarray  # (2,) per step
    du_max: np.ndarray  # (2,) per step
    # L of Eq. 37 for this solve: how far ζ = 1 relaxes each magnitude bound (N, N·m), > 0.
    # The composite law passes the reconstruction margin |τ_comp| + U_safe, so ζ can give back
    # at most what the compensation took, never more than the physical limits.
    slack_span: np.ndarray  # (2,)
    # With MpcSettings.thrust_rate_coupling: the share of the drives' rate the MPC's moves may
    # use, a |Δτ_u| + b |Δτ_r| ≤ this (the composite law leaves the compensation its own step).
    coupled_rate_budget: float = 1.0


@dataclass(frozen=True, slots=True)
class MpcSolution:
    delta_u: np.ndarray  # (2,) first move ΔU(k|k)
    u_mpc: np.ndarray  # (2,) U(k−1) + ΔU(k|k)
    plan: np.ndarray  # (N_c, 2) all moves
    slack: float  # ζ
    solved: bool  # False → fallback used
    solver_status: str
    iterations: int
    qp_solve_ms: float
    build_ms: float
    predicted_y: np.ndarray  # (N_p, 3) predicted outputs
    # active-set refinement: "off", "exact after N changes" (KKT point verified) or "retried"
    # (OSQP finished the solve at retry_eps)
    refinement: str = "off"
    refine_ms: float = 0.0  # wall time of the refinement (qp_solve_ms is OSQP's own solve time)
    # (2,) the QP's own first move, before the post-solve clip to the rate bounds; None when the
    # QP was not solved (the fallback was used). Tests check it against the QP's bounds.
    qp_delta_u: np.ndarray | None = None


def error_jacobians(
    hull: HullParams,
    x: np.ndarray,
    u_d: float,
    v_d: float,
    r_d: float,
    current_body: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time A_c = ∂f/∂X and B_c = g of Eqs. 19–22 at the point X = ``x``.

    ``current_body`` = (u_c, v_c), the water current in body axes. With a current, the state's
    velocities are taken relative to the water (u_r, v_r) — the hull's dynamics are those of
    Eq. 17 in ν_r (irrotational current, constant in NED; Fossen 2021, §10.3) — and the
    kinematics gain u_c, v_c: ẋ_e = u_r + u_c − …, whose ψ-derivatives (∂u_c/∂ψ = v_c,
    ∂v_c/∂ψ = −u_c) enter column 2. With (0, 0) this is the paper's model exactly.
    """
    xe, ye, pe, u, v, r = (float(s) for s in x)
    m11, m22, m33 = hull.m11, hull.m22, hull.m33
    cp, sp_ = math.cos(pe), math.sin(pe)
    a = np.zeros((6, 6))
    # ẋ_e = u − u_d cos ψ_e − v_d sin ψ_e + r y_e
    a[0, 1] = r
    a[0, 2] = u_d * sp_ - v_d * cp
    a[0, 3] = 1.0
    a[0, 5] = ye
    # ẏ_e = v + u_d sin ψ_e − v_d cos ψ_e − r x_e
    a[1, 0] = -r
    a[1, 2] = u_d * cp + v_d * sp_
    a[1, 4] = 1.0
    a[1, 5] = -xe
    # ψ̇_e = r − r_d
    a[2, 5] = 1.0
    uc, vc = current_body
    a[0, 2] += vc
    a[1, 2] -= uc
    # dynamics, Eq. 17 with the cross damping Y_r, N_v
    a[3, 3] = -(hull.x_u_kg_s + 2.0 * hull.x_uu_kg_m * abs(u)) / m11
    a[3, 4] = m22 * r / m11
    a[3, 5] = m22 * v / m11
    a[4, 3] = -m11 * r / m22
    a[4, 4] = -(hull.y_v_kg_s + 2.0 * hull.y_vv_kg_m * abs(v)) / m22
    a[4, 5] = -(m11 * u + hull.y_r_kg_m_s) / m22
    a[5, 3] = (m11 - m22) * v / m33
    a[5, 4] = ((m11 - m22) * u - hull.n_v_kg_m_s) / m33
    a[5, 5] = -(hull.n_r_kg_m2_s + 2.0 * hull.n_rr_kg_m2 * abs(r)) / m33
    b = np.zeros((6, 2))
    b[3, 0] = 1.0 / m11
    b[5, 1] = 1.0 / m33
    return a, b


def reference_drift(
    psi_e: float,
    u_d: np.ndarray,
    v_d: np.ndarray,
    r_d: np.ndarray,
    psi_d: np.ndarray | None = None,
    current_ned: tuple[float, float] | None = None,
) -> np.ndarray:
    """The reference-driven part of Ẋ (Eq. 19) along the horizon: (len, 6). With a current
    (NED), also its body-axis components at the heading ψ_d + ψ_e the reference will have."""
    cp, sp_ = math.cos(psi_e), math.sin(psi_e)
    out = np.zeros((u_d.size, 6))
    out[:, 0] = -u_d * cp - v_d * sp_
    out[:, 1] = u_d * sp_ - v_d * cp
    out[:, 2] = -r_d
    if current_ned is not None and psi_d is not None:
        cn, ce = current_ned
        psi = psi_d + psi_e
        c, s_ = np.cos(psi), np.sin(psi)
        out[:, 0] += cn * c + ce * s_
        out[:, 1] += -cn * s_ + ce * c
    return out


def current_in_body(current_ned: tuple[float, float], psi_rad: float) -> tuple[float, float]:
    """(u_c, v_c): a NED current in body axes at heading ψ."""
    c, s_ = math.cos(psi_rad), math.sin(psi_rad)
    cn, ce = current_ned
    return (cn * c + ce * s_, -cn * s_ + ce * c)


def stabilising_dare(
    at: np.ndarray, bt: np.ndarray, qt: np.ndarray, rt: np.ndarray
) -> np.ndarray | None:
    """The stabilising solution P of the DARE for (Ã, B̃, Q̃, R), or None when there is none.

    A solution is kept only if it is finite and Ã − B̃K, K = (R + B̃ᵀPB̃)⁻¹B̃ᵀPÃ, has all its
    eigenvalues inside the unit circle. The incremental model's ξ = [ΔX; Y] never has one: the
    Y columns of Ã − I are zero, so rank [Ã − I, B̃] ≤ 6 + 2 < 9 — an eigenvalue at exactly 1
    that no ΔU moves (three integrated outputs, two inputs; a steady disturbance that needs a
    standing ψ_e, such as a cross current, excites it). scipy then either raises or, depending on
    rounding, returns a non-stabilising solution (closed-loop eigenvalue 1.0, entries up to
    ~1e15) — with the current-aware Jacobian's v_c term (error_jacobians) at 4 of 5 Test 2 seeds,
    and with the plain model at 2–4 m/s — which swamps the stage cost of the QP.
    """
    try:
        p = scipy.linalg.solve_discrete_are(at, bt, qt, rt)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(p)):
        return None
    try:
        k = np.linalg.solve(rt + bt.T @ p @ bt, bt.T @ p @ at)
    except np.linalg.LinAlgError:
        return None
    if float(np.max(np.abs(np.linalg.eigvals(at - bt @ k)))) >= 1.0 - 1e-7:
        return None
    return p


def step_model(
    hull: HullParams,
    s: MpcSettings,
    x: np.ndarray,
    ref_window: np.ndarray,
    d_accel_rate: np.ndarray | None = None,
    current_ned: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """This step's discrete model, shared by both MPC formulations.

    With ``current_ned`` the state's velocities are relative to the water (see
    :func:`error_jacobians`).

    Checks ``ref_window`` is (8, ≥ N_p + 1) and keeps its first N_p + 1 columns; linearises
    about the reference or the measured state (``s.linearize_about``); returns
    (window, A = I + T_s A_c, B = T_s B_c, Δc (N_p, 6): the known change per step of the
    reference-driven drift, plus the optional disturbance trend T_s ``d_accel_rate``, for a
    prediction that propagates Δc through A, as :class:`~autopilot.control.mpc_closed_loop.
    PrestabilisedMpc` does; :class:`IncrementalMpc` does not, and adds the trend itself with
    :func:`trend_increments`).
    """
    npred = s.horizon_np
    if ref_window.ndim != 2 or ref_window.shape[0] != 8 or ref_window.shape[1] < npred + 1:
        raise ValueError(
            f"ref_window must be (8, >= N_p + 1 = {npred + 1}), got {ref_window.shape}"
        )
    ref_window = ref_window[:, : npred + 1]
    u_d, v_d, r_d = ref_window[3], ref_window[4], ref_window[5]
    if s.linearize_about == "reference":
        x_lin = np.array([0.0, 0.0, 0.0, u_d[0], v_d[0], r_d[0]])
    else:
        x_lin = x
    cb = (0.0, 0.0)
    if current_ned is not None:
        cb = current_in_body(current_ned, float(ref_window[2, 0] + x[2]))
    ac, bc = error_jacobians(hull, x_lin, float(u_d[0]), float(v_d[0]), float(r_d[0]), cb)
    ts = s.period_s
    drift = reference_drift(float(x[2]), u_d, v_d, r_d, ref_window[2], current_ned)
    dc = ts * np.diff(drift, axis=0)
    if d_accel_rate is not None:
        dc = dc + ts * d_accel_rate
    return ref_window, np.eye(6) + ts * ac, ts * bc, dc


def trend_increments(a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """A disturbance trend as Δc rows that the prediction's ``cumsum(Δc)`` carries exactly.

    :class:`IncrementalMpc`'s prediction adds Σ_{j<i} Δc_j to the free ΔX_i without
    propagating Δc through A (right for the reference drift, which acts on the rows it
    changes). A change ``c_j`` of
    the disturbance's acceleration (rows u, v, r, times T_s) must go through A to move
    x_e, y_e and ψ_e: ΔX_i gains s_i = A s_{i−1} + c_{i−1}, s_0 = 0. Returns the rows whose
    running sum is s_1 … s_{N_p}, so ``cumsum`` of them is exactly that response.
    """
    c = np.asarray(c, dtype=float)
    s = np.zeros((c.shape[0] + 1, c.shape[1]))
    for i in range(c.shape[0]):
        s[i + 1] = a @ s[i] + c[i]
    return np.diff(s, axis=0)


def lag_coefficients(period_s: float, lag_s: float) -> tuple[float, float]:
    """(α, β) of a first-order lag T sampled at T_s with the input held over each period:
    the delivered value moves by α = 1 − e^(−T_s/T) of the way to the command per period, and
    its mean over the period is (1 − β) of the start value plus β of the command,
    β = 1 − (T/T_s) α."""
    if lag_s <= 0.0:
        return 1.0, 1.0
    alpha = -math.expm1(-period_s / lag_s)
    return alpha, 1.0 - lag_s / period_s * alpha


def lag_augment(
    a: np.ndarray, b: np.ndarray, dc: np.ndarray, period_s: float, lag_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The incremental model with the drives' lag T on the input (``lag_s`` > 0).

    The hull sees the delivered input τ_a, which follows the command U through
    τ_a,k+1 = (1 − α) τ_a,k + α U_k; over period k it sees the mean (1 − β) τ_a,k + β U_k
    (:func:`lag_coefficients`). In increments, with ΔX' = [ΔX; Δτ_a]:

        ΔX_{k+1}  = A ΔX_k + (1 − β) B Δτ_a,k + β B ΔU_k
        Δτ_a,k+1 = (1 − α) Δτ_a,k + α ΔU_k

    Returns (A' (n+2, n+2), B' (n+2, 2), Δc' (N_p, n+2)); the outputs stay rows 0–2 of X."""
    alpha, beta = lag_coefficients(period_s, lag_s)
    n = a.shape[0]
    a2 = np.zeros((n + 2, n + 2))
    a2[:n, :n] = a
    a2[:n, n:] = (1.0 - beta) * b
    a2[n:, n:] = (1.0 - alpha) * np.eye(2)
    b2 = np.zeros((n + 2, 2))
    b2[:n] = beta * b
    b2[n:] = alpha * np.eye(2)
    dc2 = np.zeros((dc.shape[0], n + 2))
    dc2[:, :n] = dc
    return a2, b2, dc2


def refine_active_set(
    p: np.ndarray,
    q: np.ndarray,
    a: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    max_changes: int = 8,
    tol: float = 1e-9,
) -> tuple[np.ndarray | None, int]:
    """:func:`refine_active_set_reference`, compiled (autopilot/control/mpc_kernels.py):
    the same working-set rule and checks, the KKT system by a hand-written LU with partial
    pivoting. tests/test_mpc_fast.py pins the two together."""
    f8 = np.float64
    z, ok, changes = _kernels.refine(
        np.ascontiguousarray(p, dtype=f8), np.ascontiguousarray(q, dtype=f8),
        np.ascontiguousarray(a, dtype=f8), np.ascontiguousarray(lo, dtype=f8),
        np.ascontiguousarray(hi, dtype=f8), np.ascontiguousarray(x, dtype=f8),
        np.ascontiguousarray(y, dtype=f8), int(max_changes), float(tol),
    )
    return (z if ok else None), int(changes)


def refine_active_set_reference(
    p: np.ndarray,
    q: np.ndarray,
    a: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    max_changes: int = 8,
    tol: float = 1e-9,
) -> tuple[np.ndarray | None, int]:
    """The exact minimiser of ½zᵀPz + qᵀz s.t. lo ≤ Az ≤ hi, from an approximate primal–dual
    pair (x, y) of OSQP; returns (z or None, working-set changes made).

    The first working set is read as OSQP's polish reads it (lower bound active where
    Az − lo < −y, upper where hi − Az < y). Each round solves the equality-constrained KKT
    system [P Aᵂᵀ; Aᵂ 0][z; yᵂ] = [−q; bᵂ] exactly (LU with pivoting), then either
    accepts z — feasible to ``tol`` (relative) with every multiplier of its bound's sign, i.e. a
    KKT point of the convex QP and so its minimiser — or changes the working set by one
    constraint (adds the most violated, else drops the multiplier of the wrong sign) and tries
    again, at most ``max_changes`` times.
    A singular KKT matrix (a dependent working set, or ρ_ζ = 0 with ζ off its bounds) or no
    success returns None: the caller falls back.
    """
    # The full KKT matrix, LU with pivoting. (A Schur complement on P would be cheaper but P⁻¹
    # carries 1/ρ_ζ, orders of magnitude above the move block, and loses ~10 digits.)
    n = x.size
    ax = a @ x
    lower = (ax - lo) < -y
    upper = ((hi - ax) < y) & ~lower
    lo_chk = lo - tol * (1.0 + np.abs(lo))  # ±inf bounds stay ±inf
    hi_chk = hi + tol * (1.0 + np.abs(hi))
    sign_tol = tol * (1.0 + float(np.abs(q).max()))
    for change in range(max_changes + 1):
        work = lower | upper
        idx = np.flatnonzero(work)
        m = idx.size
        if m > n:  # more working rows than variables: dependent, the KKT matrix is singular
            return None, change
        kkt = np.zeros((n + m, n + m))
        kkt[:n, :n] = p
        aw = a[idx]
        kkt[:n, n:] = aw.T
        kkt[n:, :n] = aw
        low_w = lower[idx]
        rhs = np.concatenate([-q, np.where(low_w, lo[idx], hi[idx])])
        _, _, sol, info = _dgesv(kkt, rhs)
        if info != 0 or not np.isfinite(sol).all():
            return None, change  # singular: P not positive definite or a dependent working set
        z, yw = sol[:n], sol[n:]
        az = a @ z
        viol = np.maximum(lo_chk - az, az - hi_chk)
        viol[work] = -np.inf
        i = int(viol.argmax())
        if viol[i] > 0.0:
            if az[i] < lo_chk[i]:
                lower[i] = True
            else:
                upper[i] = True
            continue
        if m:
            wrong = np.where(low_w, yw, -yw)  # > 0: the multiplier pulls the wrong way
            j = int(wrong.argmax())
            if wrong[j] > sign_tol:
                lower[idx[j]] = upper[idx[j]] = False
                continue
        return z, change
    return None, max_changes


_OSQP_INF = float(osqp.constant("OSQP_INFTY"))
_DAQP_SET_UP = object()  # IncrementalMpc._prob with DAQP: the constraint matrix is built


def _daqp():
    """The daqp module, imported on first use (only a qp_solver: daqp configuration needs it)."""
    import daqp

    return daqp


def _update_and_solve(
    prob: osqp.OSQP, px: np.ndarray, ax: np.ndarray, q: np.ndarray, lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[str, np.ndarray, np.ndarray, int, float]:
    """``prob.update(Px=px, Ax=ax, q=q, l=lo, u=hi)`` then ``prob.solve()``, made directly on
    the C solver under osqp's Python wrapper (``prob._solver``, osqp 1.x): the same calls in the
    same order, without the wrapper's bookkeeping (a derivative cache, a namespace of every info
    field, constants looked up through importlib), which cost about as much as the solve.
    Returns (status, x, y, iterations, solve time in s)."""
    solver = prob._solver
    solver.update_data_vec(q=q, l=np.maximum(lo, -_OSQP_INF), u=np.minimum(hi, _OSQP_INF))
    solver.update_data_mat(P_x=px, P_i=None, A_x=ax, A_i=None)
    solver.solve()
    info, sol = solver.info, solver.solution
    return str(info.status), sol.x, sol.y, int(info.iter), float(info.solve_time)


class IncrementalMpc:
    """The RMPC of Section 3.1 with a persistent OSQP problem (set up once, updated in place)."""

    def __init__(
        self,
        hull: HullParams,
        settings: MpcSettings,
        du_scale: np.ndarray,
    ) -> None:
        """``du_scale``: the physical per-step rate limits, the unit of the scaled variables."""
        self.hull = hull
        self.s = settings
        nc, npred = settings.horizon_nc, settings.horizon_np
        self._nc, self._np = nc, npred
        self._nz = 2 * nc + 1
        self._blk = max(1, int(np.ceil(np.sqrt(npred + 1))))
        blocks = np.asarray(settings.move_blocks)
        self._block_len = blocks.astype(float)
        starts = np.concatenate([[0], np.cumsum(blocks)[:-1]])
        ends = np.cumsum(blocks)
        i = np.arange(1, npred + 1)
        self._hi_idx = [np.clip(i - s0, 0, None) for s0 in starts]
        self._lo_idx = [np.clip(i - np.minimum(e0, i), 0, None) for e0 in ends]
        self._hi_all = np.array(self._hi_idx)  # (N_c, N_p)
        self._lo_all = np.array(self._lo_idx)

        self._nblk = int(np.ceil((npred + 1) / self._blk))
        # the incremental state: ΔX (6), plus the delivered input's increment with a drive lag
        self.nx = nx = 6 if settings.actuator_lag_s <= 0.0 else 8
        self._pw = np.empty((self._blk, nx, nx))  # work arrays of the prediction
        self._pw[0] = np.eye(nx)
        self._big = np.empty((self._nblk, nx, nx))
        self._big[0] = np.eye(nx)
        self._inf = np.full(2 * nc, np.inf)
        # outputs: x_e, y_e, ψ_e, then r − r_d and u − u_d when weighted
        self._out = [0, 1, 2]
        qy = list(settings.q_diag)
        self._extra_out: list[tuple[int, int]] = []  # (output column, reference row)
        if settings.q_r_error > 0:
            self._extra_out.append((len(self._out), 5))
            self._out.append(5)
            qy.append(settings.q_r_error)
        if settings.q_u_error > 0:
            self._extra_out.append((len(self._out), 3))
            self._out.append(3)
            qy.append(settings.q_u_error)
        self._ny = len(self._out)
        self._qbar = np.tile(np.asarray(qy, dtype=float), npred)  # (ny Np,)
        self._r_base = np.asarray(settings.r_diag, dtype=float)
        self._r_catch_up = np.asarray(settings.r_diag_catch_up, dtype=float)
        self._r = self._r_base
        self._catch_up = False
        self._scale = (
            np.asarray(du_scale, dtype=float) if settings.scale_variables else np.ones(2)
        )
        if self._scale.shape != (2,) or not np.all(self._scale > 0):
            raise ValueError(f"du_scale must be two positive numbers, got {du_scale!r}")
        # index and weight arrays reused every solve (np.tile is slow on tiny arrays)
        self._tile = np.tile(np.arange(2), nc)
        self._sfull = self._scale[self._tile]
        self._diag = np.diag_indices(2 * nc)
        self._set_r(self._r)
        qt = np.zeros((nx + 3, nx + 3))
        qt[nx:, nx:] = np.diag(settings.q_diag)
        self._qt = qt
        self._at = np.zeros((nx + 3, nx + 3))
        self._at[nx:, nx:] = np.eye(3)
        self._bt = np.zeros((nx + 3, 2))
        self._prev_plan: np.ndarray | None = None
        self._p_term: np.ndarray | None = None
        # (A, B) of the last solve: the hull's 6-state model, without the drive lag's states
        self.last_model: tuple[np.ndarray, np.ndarray] | None = None
        self._prob: osqp.OSQP | object | None = None  # object: _DAQP_SET_UP
        self._p_idx: np.ndarray | None = None
        self._obj_scale = 1.0
        # the compiled model and condensation (mpc_kernels); False = the plain-numpy reference
        self.fast = True
        h = hull
        self._hull_coef = np.array([
            h.m11, h.m22, h.m33, h.x_u_kg_s, h.x_uu_kg_m, h.y_v_kg_s, h.y_vv_kg_m,
            h.y_r_kg_m_s, h.n_v_kg_m_s, h.n_r_kg_m2_s, h.n_rr_kg_m2,
        ], dtype=float)
        self._zero2 = np.zeros(2)
        self._out_arr = np.asarray(self._out, dtype=np.int64)
        self._qy = np.asarray(qy, dtype=float)
        self._ext_cols = np.asarray([c for c, _ in self._extra_out], dtype=np.int64)
        self._ext_rows = np.asarray([r for _, r in self._extra_out], dtype=np.int64)
        self._no_ext = np.zeros((0, npred))
        self._no_term = np.zeros((nx + 3, nx + 3))
        # P's upper triangle in CSC order (column-major, rows ascending), zeros kept explicit
        cols_, rows_ = np.nonzero(np.tril(np.ones((self._nz, self._nz))))
        self._p_rows_all, self._p_cols_all = rows_, cols_

    def _set_r(self, r: np.ndarray) -> None:
        """R on ΔU: the per-variable Hessian diagonal and the terminal cost's R."""
        self._r = r
        self._r_diag_full = self._r[self._tile] * self._sfull**2 * np.repeat(self._block_len, 2)
        self._rt = np.diag(self._r)

    def set_catch_up(self, active: bool) -> None:
        """Use ``settings.r_tau_r_catch_up`` on Δτ_r (``active``) or ``r_diag`` from the next
        solve on. The terminal cost follows through its Riccati iterations."""
        active = bool(active)
        if active != self._catch_up:
            self._catch_up = active
            self._set_r(self._r_catch_up if active else self._r_base)

    # ------------------------------------------------------------------ model
    def _prediction(
        self, a: np.ndarray, b: np.ndarray, dx0: np.ndarray, y0: np.ndarray, dc: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Free response Y_free (N_p, 3), Θ (3 N_p, 2 N_c), and the terminal ΔX_N: its free
        value (nx,) and its sensitivity to the block variables (nx, 2 N_c); nx = 6, or 8 with
        the drives' lag (:func:`lag_augment`)."""
        npred, nc = self._np, self._nc
        # Powers A^0 … A^{N_p} by blocks, with two batched products instead of N_p small ones:
        # A^{bj+i} = (A^b)^j A^i. Column 0 of M is ΔX_k, columns 1–2 are B.
        blk = self._blk
        pw = self._pw  # pw[0] = I, set at construction
        for i in range(1, blk):
            np.matmul(a, pw[i - 1], out=pw[i])
        ab = a @ pw[blk - 1]
        nb = self._nblk
        big = self._big  # big[0] = I
        for j in range(1, nb):
            np.matmul(ab, big[j - 1], out=big[j])
        m = np.empty((self.nx, 3))
        m[:, 0] = dx0
        m[:, 1:] = b
        pm = pw @ m  # (blk, nx, 3)
        cols = np.matmul(big[:, None], pm[None, :]).reshape(nb * blk, self.nx, 3)[: npred + 1]
        # free ΔX_i = A^i ΔX_k + Σ_{j<i} A^{i−1−j} Δc_j; the known reference change Δc is small
        # (T_s times the change of u_d, r_d per step) and is propagated without A (A ≈ I for
        # this correction) — second order in T_s, and it saves N_p products.
        dxs = cols[1:, :, 0] + np.cumsum(dc, axis=0)
        y_free = y0 + np.cumsum(dxs[:, self._out], axis=0)
        g = np.cumsum(cols[:npred, :, 1:], axis=0)  # G_n = Σ_{m≤n} A^m B, (Np, nx, 2)
        # Θ for ramp blocks: block b = steps [s_b, e_b) contributes to Y_i (i = 1..N_p)
        # Σ_{l=s_b}^{min(e_b, i)−1} C G_{i−1−l} = CGG[i − s_b] − CGG[i − min(e_b, i)],
        # with CGG[n] = Σ_{m<n} C G_m.
        ny = self._ny
        cgg = np.zeros((npred + 1, ny, 2))
        np.cumsum(g[:, self._out, :], axis=0, out=cgg[1:])
        theta = (cgg[self._hi_all] - cgg[self._lo_all]).transpose(1, 2, 0, 3)  # (Np, ny, Nc, 2)
        # ΔX_N = A^N ΔX_k + Σ_b Σ_{l∈b} A^{N−1−l} B w_b ;  Σ_{l=s}^{e−1} A^{N−1−l} B = G_{N−1−s} −
        # G_{N−1−e} with G_{−1} = 0
        nx = self.nx
        gz = np.zeros((npred + 1, nx, 2))
        gz[1:] = g
        phi = (gz[self._hi_all[:, -1]] - gz[self._lo_all[:, -1]]).transpose(1, 0, 2)  # (nx, Nc, 2)
        return y_free, theta.reshape(ny * npred, 2 * nc), dxs[-1], phi.reshape(nx, 2 * nc)

    def _terminal_weight(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """LQR cost-to-go P of ξ_{k+1} = Ã ξ_k + B̃ ΔU_k (Eq. 29) for Q on Y and R on ΔU,
        refined by a few Riccati iterations from the last step's P (the model changes slowly).
        The first step starts from the DARE's stabilising solution when there is one, else from
        Q̃ (:func:`stabilising_dare`: for this model there never is one)."""
        nx = self.nx
        at = self._at  # its constant blocks (0 and I) were set at construction
        at[:nx, :nx] = a
        at[nx:, :nx] = a[:3]
        bt = self._bt
        bt[:nx] = b
        bt[nx:] = b[:3]
        qt, rt = self._qt, self._rt
        if self._p_term is None:
            p0 = stabilising_dare(at, bt, qt, rt)
            self._p_term = qt.copy() if p0 is None else p0
        if self.fast:
            p, ok = _kernels.riccati(self._p_term, at, bt, qt, rt, self.s.riccati_iterations)
            self._p_term = p if ok else qt.copy()
            return self._p_term
        p = self._p_term
        for _ in range(self.s.riccati_iterations):
            pb = p @ bt
            # (R + B̃ᵀPB̃)⁻¹ of the 2 × 2 block in closed form (np.linalg.solve costs ~30 µs here);
            # R is positive definite and P positive semidefinite, so det > 0
            (s00, s01), (s10, s11) = bt.T @ pb + rt
            det = s00 * s11 - s01 * s10
            if not det > 0.0:
                p = np.full_like(p, np.nan)
                break
            inv = np.array([[s11, -s01], [-s10, s00]]) / det
            k = inv @ (pb.T @ at)
            p = qt + at.T @ (p @ at - pb @ k)
            p = 0.5 * (p + p.T)
        if not np.all(np.isfinite(p)):
            p = qt.copy()
        self._p_term = p
        return p

    # ------------------------------------------------------------------ condensation
    def _step_model_fast(
        self,
        x: np.ndarray,
        ref_window: np.ndarray,
        current_ned: tuple[float, float] | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:func:`step_model` (without a disturbance trend) with the Jacobians and Δc in one
        compiled kernel (mpc_kernels.linearise); the same checks and return values."""
        s = self.s
        npred = self._np
        if ref_window.ndim != 2 or ref_window.shape[0] != 8 or ref_window.shape[1] < npred + 1:
            raise ValueError(
                f"ref_window must be (8, >= N_p + 1 = {npred + 1}), got {ref_window.shape}"
            )
        ref_window = ref_window[:, : npred + 1]
        ref_c = np.ascontiguousarray(ref_window, dtype=np.float64)
        x = np.asarray(x, dtype=np.float64)
        if s.linearize_about == "reference":
            x_lin = np.array([0.0, 0.0, 0.0, ref_c[3, 0], ref_c[4, 0], ref_c[5, 0]])
        else:
            x_lin = np.ascontiguousarray(x)
        if current_ned is not None:
            cur = np.array([float(current_ned[0]), float(current_ned[1])])
            cb = np.array(current_in_body(current_ned, float(ref_c[2, 0] + x[2])))
        else:
            cur = cb = self._zero2
        a, b, dc = np.empty((6, 6)), np.empty((6, 2)), np.empty((npred, 6))
        _kernels.linearise(
            self._hull_coef, x_lin, float(x[2]), ref_c, cur, current_ned is not None, cb,
            float(s.period_s), a, b, dc,
        )
        return ref_window, a, b, dc

    def _condense_reference(
        self,
        a: np.ndarray,
        b: np.ndarray,
        dx: np.ndarray,
        x: np.ndarray,
        dc: np.ndarray,
        ref_window: np.ndarray,
        first: bool,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The condensed QP of Eq. 38 in plain numpy, the reference of :meth:`_condense_fast`:
        (Y_free (N_p, ny), Θ (ny N_p, 2 N_c), P (n_z, n_z), q (n_z,)), P and q normalised."""
        y_free, theta, dxn_free, phi = self._prediction(a, b, dx, x[self._out], dc)
        for col, row in self._extra_out:
            y_free[:, col] -= ref_window[row, 1:]  # r − r_d, u − u_d
        p_full, q = self._qp_from_prediction(y_free, theta, dxn_free, phi, a, b, first)
        return y_free, theta, p_full, q

    def _qp_from_prediction(
        self,
        y_free: np.ndarray,
        theta: np.ndarray,
        dxn_free: np.ndarray,
        phi: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        first: bool,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The condensed QP's (P (n_z, n_z), q (n_z,)), normalised, from a prediction: Y_free
        (N_p, ny) and Θ (ny N_p, 2 N_c) of the outputs, the last increment's free value and
        sensitivity (ΔX_N, Φ) and the model (A, B) of the terminal cost's Riccati steps."""
        s = self.s
        sfull = self._sfull
        theta_s = theta * sfull[None, :]
        h = theta_s.T @ (theta_s * self._qbar[:, None])
        # Σ_l ‖ΔU_l‖²_R over every step of every block
        h[self._diag] += self._r_diag_full
        g = theta_s.T @ (self._qbar * y_free.ravel())
        if s.riccati_iterations > 0:
            p_t = self._terminal_weight(a, b)
            # ξ_N = [ΔX_N; Y_N], both affine in w
            ny = self._ny
            xi_free = np.concatenate([dxn_free, y_free[-1, :3]])
            last = (self._np - 1) * ny
            xi_w = np.vstack([phi, theta[last : last + 3]])
            xi_w = xi_w * sfull[None, :]
            pw_ = p_t @ xi_w
            h += xi_w.T @ pw_
            g += pw_.T @ xi_free
        nz = self._nz
        p_full = np.zeros((nz, nz))
        p_full[:-1, :-1] = h
        p_full[-1, -1] = s.rho_zeta
        q = np.zeros(nz)
        q[:-1] = g
        # objective normalisation (does not change the minimiser)
        if first:
            self._obj_scale = 1.0 / max(float(np.max(np.abs(np.diag(h)))), 1e-12)
        p_full *= self._obj_scale
        q *= self._obj_scale
        return p_full, q

    def _condense_fast(
        self,
        a: np.ndarray,
        b: np.ndarray,
        dx: np.ndarray,
        x: np.ndarray,
        dc: np.ndarray,
        ref_window: np.ndarray,
        first: bool,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_condense_reference` in one compiled kernel (mpc_kernels.condense), plus P's
        upper triangle in CSC order for OSQP. Fresh output arrays each step (the caller keeps
        Θ and Y_free in its solution)."""
        s = self.s
        npred, ny, nz = self._np, self._ny, self._nz
        use_term = s.riccati_iterations > 0
        p_t = self._terminal_weight(a, b) if use_term else self._no_term
        y_free = np.empty((npred, ny))
        theta = np.empty((ny * npred, 2 * self._nc))
        p_full = np.empty((nz, nz))
        q = np.empty(nz)
        px = np.empty(self._p_rows_all.size)
        ext = self._ext_rows
        ref_rows = ref_window[ext, 1:] if ext.size else self._no_ext
        self._obj_scale = _kernels.condense(
            a, b, dx, np.ascontiguousarray(x[self._out_arr]), dc, self._out_arr,
            self._ext_cols, ref_rows,
            self._hi_all, self._lo_all, self._qy, self._sfull, self._r_diag_full, p_t,
            use_term, float(s.rho_zeta), -1.0 if first else self._obj_scale,
            y_free, theta, p_full, q, px,
        )
        return y_free, theta, p_full, q, px

    # ------------------------------------------------------------------ QP
    def _setup(self, p_full: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        self._constraints()
        self._setup_osqp(p_full, q, lo, hi)

    def _constraints(self) -> None:
        """The constraint matrix: dense (``_a_dense``, the refinement's and DAQP's) and CSC."""
        nc, nz = self._nc, self._nz
        # rate rows: w_l (one per variable)
        rate = np.hstack([np.eye(2 * nc), np.zeros((2 * nc, 1))])
        # cumulative magnitude rows: Σ_{l≤j} S w_l − L ζ ≤ …   and   Σ S w_l + L ζ ≥ …
        cum = np.zeros((2 * nc, 2 * nc))
        for j in range(nc):
            for l_ in range(j + 1):
                cum[2 * j : 2 * j + 2, 2 * l_ : 2 * l_ + 2] = np.diag(
                    self._scale * self._block_len[l_]
                )
        ell = np.tile(self._l_vec, nc)[:, None]  # placeholder values; updated every solve
        upper = np.hstack([cum, -ell])
        lower = np.hstack([cum, ell])
        zeta = np.zeros((1, nz))
        zeta[0, -1] = 1.0
        blocks = [rate, upper, lower, zeta]
        tc = self.s.thrust_rate_coupling
        if tc is not None:
            # |a Δτ_u| + |b Δτ_r| ≤ c  ⇔  |a Δτ_u + b Δτ_r| ≤ c and |a Δτ_u − b Δτ_r| ≤ c, per
            # move (w is in units of the per-step rate scale)
            au, br = tc[0] * self._scale[0], tc[1] * self._scale[1]
            coupled = np.zeros((2 * nc, nz))
            for j in range(nc):
                coupled[2 * j, 2 * j : 2 * j + 2] = (au, br)
                coupled[2 * j + 1, 2 * j : 2 * j + 2] = (au, -br)
            blocks.append(coupled)
        rows = np.vstack(blocks)
        self._a_dense = rows
        self._a_mat = sp.csc_matrix(rows)
        # the ζ column (last) holds −L (upper rows), +L (lower rows) and 1 (its box), in order
        self._a_data = self._a_mat.data.copy()
        self._zeta_col = int(self._a_mat.indptr[-2])
        if self._a_mat.indptr[-1] - self._zeta_col != 4 * nc + 1:
            raise AssertionError("unexpected sparsity in the slack column")

    def _setup_osqp(
        self, p_full: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> None:
        nz = self._nz
        # dense upper triangle in CSC order (column-major, rows ascending), zeros kept explicit
        cols_, rows_ = np.nonzero(np.tril(np.ones((nz, nz))))  # transposed lower = upper, CSC
        self._p_rows, self._p_cols = rows_, cols_
        self._p_order = np.arange(rows_.size)
        p_triu = sp.csc_matrix((p_full[rows_, cols_], (rows_, cols_)), shape=(nz, nz))
        if p_triu.nnz != rows_.size:
            raise AssertionError("P pattern lost entries")
        self._prob = osqp.OSQP()
        self._prob.setup(
            P=p_triu,
            q=q,
            A=self._a_mat,
            l=lo,
            u=hi,
            verbose=False,
            eps_abs=self.s.eps_abs,
            eps_rel=self.s.eps_rel,
            max_iter=self.s.max_iter,
            polishing=self.s.polishing,
            warm_starting=True,
        )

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
        """One receding-horizon solve.

        Parameters
        ----------
        x : (6,) current X = [x_e, y_e, ψ_e, u, v, r].
        dx : (6,) ΔX_k = X_k − X_{k−1} (possibly wave-filtered by the caller); (8,) with an
            actuator lag: then also Δτ_a,k, the delivered input's increment (:func:`lag_augment`).
        u_prev : (2,) U(k−1), the input applied over the last interval (N, N·m).
        ref_window : (8, N_p + 1) reference samples at t_k … t_{k+N_p} (Trajectory.sample_many).
        bounds : magnitude and per-step rate bounds for this solve.
        d_accel_rate : optional (N_p, 6) change per step of a disturbance acceleration along
            the horizon (a forecast's trend), propagated through A (:func:`trend_increments`).
        current_ned : optional water current (north, east) m/s; then x[3:5] and dx[3:5] are
            velocities relative to the water (the current-aware model).
        lag_active : with ``settings.actuator_lag_s`` > 0, False predicts this step as if the
            input acted at once (the lag's states kept, inert: α = β = 1 in
            :func:`lag_augment`), so a caller can use the lag only where it helps.
        """
        t0 = time.perf_counter()
        s = self.s
        refine, refine_s = "off", 0.0
        if self.fast:
            ref_window, a, b, dc = self._step_model_fast(x, ref_window, current_ned)
        else:
            ref_window, a, b, dc = step_model(self.hull, s, x, ref_window, None, current_ned)
        if d_accel_rate is not None:
            trend = np.asarray(d_accel_rate, dtype=float)
            if trend.shape != dc.shape or not np.isfinite(trend).all():
                raise ValueError(f"d_accel_rate must be a finite {dc.shape} array (N_p, 6), "
                                 f"got shape {trend.shape}")
            dc = dc + trend_increments(a, s.period_s * trend)
        self.last_model = (a, b)
        if s.actuator_lag_s > 0.0:
            a, b, dc = lag_augment(a, b, dc, s.period_s, s.actuator_lag_s if lag_active else 0.0)
        if dx.shape != (self.nx,):
            raise ValueError(
                f"dx must be ({self.nx},): ΔX_k"
                + (" and the delivered input's increment" if self.nx > 6 else "")
                + f", got shape {dx.shape}"
            )
        first = self._prob is None
        scale = self._scale
        if self.fast:
            y_free, theta, p_full, q, px = self._condense_fast(a, b, dx, x, dc, ref_window, first)
        else:
            y_free, theta, p_full, q = self._condense_reference(
                a, b, dx, x, dc, ref_window, first
            )
            px = p_full[self._p_rows_all, self._p_cols_all]

        nc = self._nc
        du_lo = (bounds.du_min / scale)[self._tile]
        du_hi = (bounds.du_max / scale)[self._tile]
        mag_hi = (bounds.u_max - u_prev)[self._tile]
        mag_lo = (bounds.u_min - u_prev)[self._tile]
        inf = self._inf
        lo = np.concatenate([du_lo, -inf, mag_lo, [0.0]])
        hi = np.concatenate([du_hi, mag_hi, inf, [1.0]])
        if s.thrust_rate_coupling is not None:
            budget = float(bounds.coupled_rate_budget)
            if not (math.isfinite(budget) and budget >= 0.0):
                raise ValueError(f"coupled_rate_budget must be a finite number >= 0, "
                                 f"got {budget!r}")
            lo = np.concatenate([lo, np.full(2 * nc, -budget)])
            hi = np.concatenate([hi, np.full(2 * nc, budget)])
        span = np.asarray(bounds.slack_span, dtype=float)
        if span.shape != (2,) or not (0.0 < span[0] < math.inf and 0.0 < span[1] < math.inf):
            raise ValueError(f"slack_span must be two positive finite numbers, got {span!r}")
        self._l_vec = span
        try:
            if s.qp_solver == "daqp":
                if first:
                    self._constraints()
                    self._prob = _DAQP_SET_UP
                build_ms = (time.perf_counter() - t0) * 1e3
                ls = span[self._tile]
                self._a_dense[2 * nc : 6 * nc, -1] = np.concatenate([-ls, ls])
                x_sol, _, flag, info = _daqp().solve(
                    p_full, q, self._a_dense, np.minimum(hi, _OSQP_INF),
                    np.maximum(lo, -_OSQP_INF),
                )
                status = "solved" if flag == 1 else f"daqp exitflag {flag}"
                iters, solve_s = int(info["iterations"]), float(info["solve_time"])
            elif first:
                self._setup(p_full, q, lo, hi)
                build_ms = (time.perf_counter() - t0) * 1e3
                res = self._prob.solve(raise_error=False)
                status, x_sol, y_sol = str(res.info.status), res.x, res.y
                iters, solve_s = int(res.info.iter), float(res.info.solve_time)
            else:
                build_ms = (time.perf_counter() - t0) * 1e3
                ax = self._a_data.copy()
                ls = span[self._tile]
                ax[self._zeta_col:] = np.concatenate([-ls, ls, [1.0]])
                status, x_sol, y_sol, iters, solve_s = _update_and_solve(
                    self._prob, px, ax, q, lo, hi
                )
            if s.refine_active_set and status == "solved" and s.qp_solver == "osqp":
                t_ref = time.perf_counter()
                ls = span[self._tile]
                self._a_dense[2 * nc : 6 * nc, -1] = np.concatenate([-ls, ls])
                refine_fn = refine_active_set if self.fast else refine_active_set_reference
                refined, changes = refine_fn(p_full, q, self._a_dense, lo, hi, x_sol, y_sol)
                refine_s = time.perf_counter() - t_ref
                if refined is not None:
                    x_sol, refine = refined, f"exact after {changes} changes"
                else:
                    # the estimate's active set failed the KKT check: finish with OSQP
                    self._prob.update_settings(eps_abs=s.retry_eps, eps_rel=s.retry_eps)
                    res = self._prob.solve(raise_error=False)
                    self._prob.update_settings(eps_abs=s.eps_abs, eps_rel=s.eps_rel)
                    status = str(res.info.status)
                    x_sol = res.x
                    iters += int(res.info.iter)
                    solve_s += float(res.info.solve_time)
                    refine = "retried"
        except (osqp.OSQPException, ValueError) as exc:
            # e.g. a numerically indefinite Hessian at setup: never raise in the loop; set the
            # problem up again next step
            self._prob = None
            build_ms = (time.perf_counter() - t0) * 1e3
            status, x_sol, iters, solve_s = f"osqp error: {exc}", None, 0, 0.0
        solved = status == "solved" and x_sol is not None and bool(np.isfinite(x_sol).all())
        if solved:
            w = x_sol[:-1].reshape(nc, 2)
            plan = w * scale
            slack = float(sat(x_sol[-1], 0.0, 1.0))
        else:
            if self._prev_plan is not None:
                plan = np.vstack([self._prev_plan[1:], np.zeros((1, 2))])
            else:
                plan = np.zeros((nc, 2))
            plan = np.clip(plan, bounds.du_min, bounds.du_max)
            first_u = np.clip(u_prev + plan[0], bounds.u_min, bounds.u_max)
            plan[0] = np.clip(first_u - u_prev, bounds.du_min, bounds.du_max)
            slack = 0.0
        qp_du0 = plan[0].copy() if solved else None
        # the rate limit is physical: remove what the solver's tolerance left (≤ eps)
        plan[0] = np.minimum(np.maximum(plan[0], bounds.du_min), bounds.du_max)
        self._prev_plan = plan
        du0 = plan[0].copy()
        pred = (y_free + (theta @ plan.ravel()).reshape(self._np, self._ny))[:, :3]
        return MpcSolution(
            delta_u=du0,
            u_mpc=u_prev + du0,
            plan=plan,
            slack=slack,
            solved=bool(solved),
            solver_status=status,
            iterations=iters,
            qp_solve_ms=solve_s * 1e3,
            refine_ms=refine_s * 1e3,
            build_ms=build_ms,
            predicted_y=pred,
            refinement=refine,
            qp_delta_u=qp_du0,
        )
