"""The oracle bound: the best any controller could do on a scenario and seed.

An offline optimal-control problem on the plant's own hull (perturbed where the scenario
perturbs it), the controllers' input box (magnitude and per-period rate limits, as
:func:`sitl.scenarios.input_limits` gives them to every controller), the thrusters' 0.3 s lag
and the whole disturbance realisation of the seed known in advance, minimising the same realised
Eq. 33 cost that :func:`sitl.scenarios.score_run` charges a controller:

    J = Σ_{k=1..N} e_kᵀ Q e_k + Σ_{k=0..N−1} ΔU_kᵀ R ΔU_k,   ΔU_0 = U_0 (the loop starts from 0)

Transcription: direct multiple shooting on the 0.1 s control grid (one piecewise-constant
command U_k = [τ_u, τ_r] per period, exactly what a controller can do), CasADi expression graphs,
IPOPT (MUMPS) with the exact Hessian.

Model (state s = [x, y, ψ, u, v, r, a_u, a_r], a = the wrench the thrusters deliver):

* hull: the plant's M ν̇ + C(ν)ν + D(ν)ν = τ + τ_env (the scalar form of
  :func:`sitl.plant._make_nu_dot`, x_g and the cross terms included);
* actuators: ȧ = (U − a)/T_lag with T_lag = ``thrusters.time_constant_s`` (0.3 s) for the
  surge force and the yaw moment; the side force the allocation needs for a yaw moment larger
  than differential thrust gives is a smooth table τ_v(a_u, a_r) of the allocator's own static
  solution (:meth:`autopilot.allocation.Allocator.allocate` on a grid, cubic B-spline);
* current and wind: the plant's relative-flow loads (:func:`sitl.plant._make_flow_load`) with
  the seed's realised current and wind velocities, recorded from an :class:`Environment` with
  the plant's seed and step (they do not depend on the hull's motion), averaged per period;
* waves: the seed's 60 components summed symbolically at every RK4 stage at the stage's time,
  position and heading (first-order Froude–Krylov + Newman drift, as
  :meth:`sitl.environment.Environment.wave_forces`).

RK4 with ``substeps`` sub-steps per 0.1 s period (default 1: against the plant, 2 sub-steps
changed the one-step errors by < 1e-6; docs/limits.md).
:func:`validate_model` measures, on a recorded closed-loop plant run, how far one oracle step
from the plant's true state lands from the plant's next state, and how far the oracle's
environment load is from the plant's. The discretisation must not flatter the bound: the solved
cost is compared with the same inputs integrated at 4× the sub-steps (``refined_cost``), and a
plant-side replay is left to :func:`replay_in_plant`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from autopilot.allocation import Allocator, ThrusterGeometry, thruster_wrench
from autopilot.config import ExplorerConfig
from autopilot.control.base import InputLimits, tracking_error
from autopilot.gnc import wrap_pi
from autopilot.trajectory import initial_pose_from_error
from autopilot.vessel import HullParams
from sitl.environment import Environment, EnvironmentToggles
from sitl.scenarios import (
    INITIAL_ERROR,
    LOST_TRACK_M,
    Q_COST,
    R_COST,
    SCENARIOS,
    input_limits,
    reference_for,
)

PERIOD_S = 0.1  # the controllers' period (Table 3)
_KN = 1e3  # the NLP carries forces in kN (scaling)


def _require_casadi():
    from sitl.extras import require

    return require("casadi", "the oracle bound", extra="study")  # CasADi + IPOPT


@dataclass(frozen=True)
class DisturbanceRecord:
    """The seed's realised disturbance, everything the oracle knows in advance.

    ``flow`` is (n_periods, 4): current north/east and wind north/east velocity (m/s, NED),
    the mean over each 0.1 s period of what the plant's internal steps see. The wave arrays are
    the components of :class:`Environment` (empty when waves are off).
    """

    flow: np.ndarray
    current_on: bool
    wind_on: bool
    waves_on: bool
    wind_coefficients: tuple[float, float, float]  # (K_X, K_Y, K_N L) of Eq. 14
    wave_phase_rad: np.ndarray
    wave_omega_rad_s: np.ndarray
    wave_number_rad_m: np.ndarray
    wave_w: np.ndarray  # (4, n): rows Wx, Wy, Wn, a of the one complex mat-vec
    wave_chi_rad: float  # propagation direction (NED)
    wave_drift: tuple[float, float, float]  # Newman drift coefficients X, Y, N


def record_disturbance(cfg: ExplorerConfig, seed: int, toggles: EnvironmentToggles,
                       n_periods: int, t0_s: float = 0.0) -> DisturbanceRecord:
    """Step an :class:`Environment` exactly as the plant does (its seed, its internal step) and
    record the flow velocities per period, the periods starting at ``t0_s`` on the plant's
    clock (a time >= 0 on its internal step); copy the wave components."""
    h = cfg.simulation.integration_step_s
    k0 = round(t0_s / h) if isinstance(t0_s, float | int) and math.isfinite(t0_s) else -1
    if not (k0 >= 0 and abs(k0 * h - t0_s) < 1e-9):
        raise ValueError(f"t0_s must be a time >= 0 on the plant's {h} s step, got {t0_s!r}")
    env = Environment(cfg.environment, cfg.vessel, seed=seed, step_s=h, toggles=toggles)
    for _ in range(k0):
        env.advance()
    per = round(PERIOD_S / h)
    flow = np.zeros((n_periods, 4))
    for k in range(n_periods):
        acc = np.zeros(4)
        for _ in range(per):
            env.advance()  # the plant advances before each internal step's loads
            acc += env.flow_velocities_ned_m_s
        flow[k] = acc / per
    return DisturbanceRecord(
        flow=flow, current_on=env.current_on, wind_on=env.wind_on, waves_on=env.waves_on,
        wind_coefficients=env.wind_coefficients,
        wave_phase_rad=np.array(env.wave_phase_rad), wave_omega_rad_s=np.array(
            env.wave_omega_rad_s), wave_number_rad_m=np.array(env.wave_number_rad_m),
        wave_w=np.array(env._wave_w.real), wave_chi_rad=float(env._wave_chi),
        wave_drift=tuple(float(d) for d in env._drift),
    )


def side_force_table(alloc: Allocator, limits: InputLimits, n_u: int = 29, n_r: int = 57):
    """Grid (τ_u, τ_r, τ_v) of the allocator's static solution over the controller box."""
    us = np.linspace(limits.tau_u_min_N, limits.tau_u_max_N, n_u)
    rs = np.linspace(-limits.tau_r_max_Nm, limits.tau_r_max_Nm, n_r)
    tv = np.array([[alloc.allocate(0.0, float(u), float(r)).tau_v_N for r in rs] for u in us])
    return us, rs, tv


def _wave_load(ca, dist: DisturbanceRecord, t, x, y, psi):
    """The waves' load (X N, Y N, N N·m; body frame: first order and Newman drift) on a hull
    at (x, y) m NED heading ψ at time t, as the plant's :class:`Environment` computes it."""
    chi = dist.wave_chi_rad
    sp = x * math.cos(chi) + y * math.sin(chi)
    th = dist.wave_phase_rad + dist.wave_omega_rad_s * t - dist.wave_number_rad_m * sp
    sn, cs = ca.sin(th), ca.cos(th)
    W = dist.wave_w
    sx = ca.dot(ca.DM(W[0]), sn)
    sy = ca.dot(ca.DM(W[1]), sn)
    sn_ = ca.dot(ca.DM(W[2]), cs)
    ec, es = ca.dot(ca.DM(W[3]), cs), ca.dot(ca.DM(W[3]), sn)
    beta = chi - psi
    cb, sb = ca.cos(beta), ca.sin(beta)
    env2 = ec * ec + es * es
    ddx, ddy, ddn = dist.wave_drift
    return (-cb * sx + ddx * cb * env2, -sb * sy + ddy * sb * env2,
            2.0 * sb * cb * sn_ + ddn * 2.0 * sb * cb * env2)


def wave_load_function(dist: DisturbanceRecord):
    """A CasADi function (t s, x m, y m, ψ rad) → the waves' body-frame load (3,) in N, N,
    N·m (:func:`_wave_load`); zero when the record's waves are off."""
    ca = _require_casadi()
    t, x, y, psi = (ca.SX.sym(n) for n in ("t", "x", "y", "psi"))
    load = _wave_load(ca, dist, t, x, y, psi) if dist.waves_on else (0, 0, 0)
    return ca.Function("wave_load", [t, x, y, psi], [ca.vertcat(*load)])


def _model_functions(hull: HullParams, dist: DisturbanceRecord, lag_s: float,
                     table: tuple, substeps: int, *, body_load: bool = False):
    """CasADi functions of one period: step(s, U, t0, flow) -> (s_next, mean env load).

    With ``body_load`` the step takes a fifth input, a load (X N, Y N, N N·m) in the body frame
    held over the period and added to the environment's (a disturbance estimate held by a
    causal controller, :func:`sitl.mission_oracle.receding_horizon_run`); the mean env load
    returned includes it."""
    ca = _require_casadi()
    p = hull
    m, xg = p.mass_kg, p.x_g_m
    a22, d33, b23 = p.m22, p.m33 + m * xg * xg, m * xg
    det = a22 * d33 - b23 * b23
    i22, i23, i33 = d33 / det, -b23 / det, a22 / det
    cv, cr, cu = m + p.y_vdot_kg, m * xg, m + p.x_udot_kg
    dm = p.x_udot_kg - p.y_vdot_kg
    kx, ky, kn = dist.wind_coefficients
    us, rs, tv = table
    tv_fn = ca.interpolant("tau_v", "bspline", [us / _KN, rs / _KN], (tv / _KN).ravel(order="F"))

    def absq(z):  # |z| z, written smooth enough for IPOPT (C¹, as the plant's)
        return ca.fabs(z) * z

    def env_load(t, x, y, psi, u, v, r, flow):
        c, s = ca.cos(psi), ca.sin(psi)
        fx = fy = fn = 0
        if dist.wind_on:
            wn, we = flow[2], flow[3]
            wx, wy = wn * c + we * s - u, we * c - wn * s - v
            w = ca.sqrt(wx * wx + wy * wy + 1e-12)
            w0 = ca.sqrt(u * u + v * v + 1e-12)
            fx += kx * (w * wx + w0 * u)
            fy += ky * (w * wy + w0 * v)
            fn += -2.0 * kn * (wx * wy - u * v)
        if dist.current_on:
            cn, ce = flow[0], flow[1]
            uc, vc = cn * c + ce * s, ce * c - cn * s
            ur, vr = u - uc, v - vc
            fx += p.x_u_kg_s * uc + p.x_uu_kg_m * (absq(u) - absq(ur)) + dm * r * vc
            fy += p.y_v_kg_s * vc + p.y_vv_kg_m * (absq(v) - absq(vr)) + dm * r * uc
            fn += -dm * (u * v - ur * vr) + p.n_v_kg_m_s * vc
        if dist.waves_on:
            wx_, wy_, wn_ = _wave_load(ca, dist, t, x, y, psi)
            fx, fy, fn = fx + wx_, fy + wy_, fn + wn_
        return fx, fy, fn

    def rhs(t, st, U, flow, held):
        x, y, psi, u, v, r, au, ar = (st[i] for i in range(8))
        tu, tr = au * _KN, ar * _KN
        tvv = tv_fn(ca.vertcat(au, ar)) * _KN
        ex, ey, en = env_load(t, x, y, psi, u, v, r, flow)
        if held is not None:
            ex, ey, en = ex + held[0], ey + held[1], en + held[2]
        c13 = -cv * v - cr * r
        c23 = cu * u
        fu = tu + ex - c13 * r - (p.x_u_kg_s + p.x_uu_kg_m * ca.fabs(u)) * u
        fv = tvv + ey - c23 * r - (p.y_v_kg_s + p.y_vv_kg_m * ca.fabs(v)) * v - p.y_r_kg_m_s * r
        fr = tr + en + c13 * u + c23 * v - p.n_v_kg_m_s * v - (
            p.n_r_kg_m2_s + p.n_rr_kg_m2 * ca.fabs(r)) * r
        c, s = ca.cos(psi), ca.sin(psi)
        d = ca.vertcat(c * u - s * v, s * u + c * v, r, fu / p.m11,
                       i22 * fv + i23 * fr, i23 * fv + i33 * fr,
                       (U[0] - au) / lag_s, (U[1] - ar) / lag_s)
        return d, ca.vertcat(ex, ey, en)

    st = ca.SX.sym("s", 8)
    U = ca.SX.sym("U", 2)
    t0 = ca.SX.sym("t0")
    flow = ca.SX.sym("flow", 4)
    held = ca.SX.sym("load", 3) if body_load else None
    h = PERIOD_S / substeps
    xk = st
    load = ca.SX.zeros(3)
    for j in range(substeps):
        t = t0 + j * h
        k1, l1 = rhs(t, xk, U, flow, held)
        k2, l2 = rhs(t + h / 2, xk + h / 2 * k1, U, flow, held)
        k3, l3 = rhs(t + h / 2, xk + h / 2 * k2, U, flow, held)
        k4, l4 = rhs(t + h, xk + h * k3, U, flow, held)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        load = load + (l1 + 2 * l2 + 2 * l3 + l4) / (6 * substeps)
    inputs = [st, U, t0, flow] + ([held] if body_load else [])
    step = ca.Function("oracle_step", inputs, [xk, load])
    return step, tv_fn


@dataclass(frozen=True)
class OracleSetup:
    """Everything one oracle problem needs, built by :func:`setup_problem`."""

    scenario: str
    seed: int
    n: int  # periods
    hull: HullParams
    limits: InputLimits
    lag_s: float
    dist: DisturbanceRecord
    ref: np.ndarray  # (8, n + 1) reference fields at t_k (autopilot.trajectory._FIELDS order)
    s0: np.ndarray  # (8,) initial state, forces in kN
    table: tuple


def setup_problem(cfg: ExplorerConfig, scenario: str, *, seed: int = 1, waves: bool = True,
                  environment: bool = True, duration_s: float | None = None,
                  alloc: Allocator | None = None) -> OracleSetup:
    """The scenario's hull, limits, reference and the seed's disturbance, as run_scenario has
    them."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {tuple(SCENARIOS)}")
    sc = SCENARIOS[scenario]
    if duration_s is not None:
        if not (math.isfinite(duration_s) and duration_s >= PERIOD_S):
            raise ValueError(f"duration_s must be a finite number >= {PERIOD_S} s, "
                             f"got {duration_s!r}")
        sc = replace(sc, duration_s=duration_s)
    ref = reference_for(sc)
    hull = HullParams.from_config(cfg.vessel).perturbed(sc.parameter_perturbation)
    alloc = alloc or Allocator(ThrusterGeometry.from_config(cfg.thrusters))
    limits = input_limits(cfg, alloc)
    toggles = (EnvironmentToggles(current=True, wind=True, waves=waves) if environment
               else EnvironmentToggles.none())
    n = round(sc.duration_s / PERIOD_S)
    dist = record_disturbance(cfg, seed, toggles, n)
    t = np.arange(n + 1) * PERIOD_S
    refs = ref.sample_many(t)
    eta0 = initial_pose_from_error(ref.sample(0.0), *INITIAL_ERROR)
    s0 = np.array([*eta0, 0.0, 0.0, 0.0, 0.0, 0.0])
    return OracleSetup(scenario=scenario, seed=seed, n=n, hull=hull, limits=limits,
                       lag_s=cfg.thrusters.time_constant_s, dist=dist, ref=refs, s0=s0,
                       table=side_force_table(alloc, limits))


def _errors(ca, X, ref):
    """Eq. 18 errors of states X (8, m) against reference columns ref (8, m)."""
    dx, dy = X[0, :] - ref[0, :], X[1, :] - ref[1, :]
    c, s = ca.cos(X[2, :]), ca.sin(X[2, :])
    return c * dx + s * dy, -s * dx + c * dy, X[2, :] - ref[2, :]


def _steady_thrust_N(hull: HullParams, u: np.ndarray) -> np.ndarray:
    return hull.x_u_kg_s * u + hull.x_uu_kg_m * np.abs(u) * u


def solve_oracle(cfg: ExplorerConfig, scenario: str, *, seed: int = 1, waves: bool = True,
                 environment: bool = True, duration_s: float | None = None, substeps: int = 1,
                 max_iter: int = 400, refine_check: bool = True, verbose: bool = False,
                 setup: OracleSetup | None = None,
                 init: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """Solve the oracle problem and score its trajectory as :func:`score_run` scores a run.

    Returns the metrics (``cumulative_cost``, ``error_cost``, ``input_change_cost``, ``held``,
    ``max_cross_track_m``, ``rms_cross_track_m``, ``final_position_error_m``, ``solve_s``,
    ``ipopt_status``, ``max_defect``, ``refined_cost``), the inputs ``U_N`` (n, 2) and the states
    ``states`` (n + 1, 8; forces in N).

    ``init`` = (states, U_N) of an earlier solution (another seed, another test with the same
    reference, the same seed without waves) as IPOPT's starting point, cut or padded to this
    horizon; it changes where IPOPT starts, not the problem. Default: on the reference.
    """
    ca = _require_casadi()
    if not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    if not isinstance(max_iter, int) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    su = setup or setup_problem(cfg, scenario, seed=seed, waves=waves, environment=environment,
                                duration_s=duration_s)
    n, lim = su.n, su.limits
    t_build = time.perf_counter()
    step, _ = _model_functions(su.hull, su.dist, su.lag_s, su.table, substeps)
    F = step.map(n, "serial")
    opti = ca.Opti()
    X = opti.variable(8, n + 1)
    U = opti.variable(2, n)  # kN, kN·m
    tk = ca.DM(np.arange(n) * PERIOD_S).T
    flow = ca.DM(su.dist.flow.T)
    xn, _ = F(X[:, :-1], U, tk, flow)
    opti.subject_to(X[:, 1:] == xn)
    opti.subject_to(X[:, 0] == ca.DM(su.s0))
    opti.subject_to(opti.bounded(lim.tau_u_min_N / _KN, U[0, :], lim.tau_u_max_N / _KN))
    opti.subject_to(opti.bounded(-lim.tau_r_max_Nm / _KN, U[1, :], lim.tau_r_max_Nm / _KN))
    dU = ca.horzcat(U[:, :1], U[:, 1:] - U[:, :-1])
    du_max = lim.tau_u_rate_N_s * PERIOD_S / _KN
    dr_max = lim.tau_r_rate_Nm_s * PERIOD_S / _KN
    opti.subject_to(opti.bounded(-du_max, dU[0, :], du_max))
    opti.subject_to(opti.bounded(-dr_max, dU[1, :], dr_max))
    ref = ca.DM(su.ref[:, 1:])
    xe, ye, pe = _errors(ca, X[:, 1:], ref)
    err_cost = Q_COST[0] * ca.sumsqr(xe) + Q_COST[1] * ca.sumsqr(ye) + Q_COST[2] * ca.sumsqr(pe)
    du_cost = (R_COST[0] * ca.sumsqr(dU[0, :]) + R_COST[1] * ca.sumsqr(dU[1, :])) * _KN**2
    scale = 1.0 / (1e3 * n)
    opti.minimize(scale * (err_cost + du_cost))
    # initial guess: on the reference at its speed, drag-balancing thrust
    guess = np.array(su.ref[:6], dtype=float)
    guess[4] = 0.0
    thr = np.clip(_steady_thrust_N(su.hull, su.ref[3]), lim.tau_u_min_N, lim.tau_u_max_N)
    guess = np.vstack([guess, thr / _KN, np.zeros(n + 1)])
    guess[:, 0] = su.s0
    uguess = np.vstack([thr[:-1] / _KN, np.zeros(n)])
    if init is not None:
        xs, us = np.asarray(init[0], dtype=float), np.asarray(init[1], dtype=float)
        if xs.ndim != 2 or xs.shape[1] != 8 or us.ndim != 2 or us.shape[1] != 2 \
                or len(xs) != len(us) + 1:
            raise ValueError("init must be (states (m + 1, 8), U_N (m, 2)) of a solution, got "
                             f"shapes {xs.shape}, {us.shape}")
        m = min(n, len(us))
        guess[:, : m + 1] = (xs[: m + 1] / np.r_[np.ones(6), _KN, _KN]).T
        uguess[:, :m] = (us[:m] / _KN).T
        guess[:, 0] = su.s0
    opti.set_initial(X, guess)
    opti.set_initial(U, uguess)
    t0 = time.perf_counter()
    status, Xv, Uv, solve_s, iters = solve_with_ipopt(opti, X, U, max_iter, verbose)
    if verbose:
        print({k: round(v, 2) for k, v in opti.stats().items() if k.startswith("t_wall")})
    xnext = np.array(F(Xv[:, :-1], Uv, tk, flow)[0])
    max_defect = float(np.max(np.abs(xnext - Xv[:, 1:])))
    out = score_trajectory(su, Xv, Uv * _KN)
    out.update(ipopt_status=status, iterations=iters, solve_s=solve_s,
               build_s=t0 - t_build, max_defect=max_defect, substeps=substeps,
               scenario=scenario, seed=su.seed, waves=su.dist.waves_on,
               environment=su.dist.current_on or su.dist.wind_on or su.dist.waves_on)
    converged = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    out["converged"] = converged
    out["held"] = bool(converged and max_defect < 1e-4 and out["held"])
    if refine_check:
        out["refined_cost"] = refined_cost(su, Uv * _KN, substeps * 4, Xv)
    out["U_N"] = (Uv * _KN).T
    st = Xv.T.copy()
    st[:, 6:] *= _KN
    out["states"] = st
    return out


def solve_with_ipopt(opti, X, U, max_iter: int, verbose: bool = False):
    """Solve ``opti`` with IPOPT (exact Hessian, MUMPS, tolerance 1e-8): returns (status,
    X value, U value (2, n), solve seconds, iterations), the last iterate when IPOPT stops
    without converging."""
    opti.solver("ipopt", {"print_time": False, "ipopt.max_iter": max_iter, "ipopt.tol": 1e-8,
                          "ipopt.acceptable_tol": 1e-6, "ipopt.print_level": 5 if verbose else 0,
                          "ipopt.sb": "yes", "ipopt.mu_strategy": "adaptive"})
    n = U.shape[1]
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        status = sol.stats()["return_status"]
        Xv, Uv = np.array(sol.value(X)), np.array(sol.value(U)).reshape(2, n)
    except RuntimeError:
        status = opti.stats()["return_status"]
        Xv, Uv = np.array(opti.debug.value(X)), np.array(opti.debug.value(U)).reshape(2, n)
    return status, Xv, Uv, time.perf_counter() - t0, int(opti.stats().get("iter_count", -1))


def score_trajectory(su: OracleSetup, X: np.ndarray, U_N: np.ndarray) -> dict:
    """The realised Eq. 33 cost and track metrics of a state/input sequence, as score_run."""
    dx, dy = X[0, 1:] - su.ref[0, 1:], X[1, 1:] - su.ref[1, 1:]
    c, s = np.cos(X[2, 1:]), np.sin(X[2, 1:])
    xe, ye = c * dx + s * dy, -s * dx + c * dy
    pe = wrap_pi(np.asarray(X[2, 1:] - su.ref[2, 1:], dtype=float))
    du = np.diff(np.hstack([np.zeros((2, 1)), U_N]), axis=1)
    err = float(Q_COST[0] * np.sum(xe**2) + Q_COST[1] * np.sum(ye**2) + Q_COST[2] * np.sum(pe**2))
    duc = float(R_COST[0] * np.sum(du[0] ** 2) + R_COST[1] * np.sum(du[1] ** 2))
    dist = np.hypot(xe, ye)
    final = float(dist[-1])
    held = bool(np.all(np.isfinite(dist)) and np.max(dist) <= 200.0 and final <= LOST_TRACK_M)
    return {"cumulative_cost": err + duc, "error_cost": err, "input_change_cost": duc,
            "max_cross_track_m": float(np.max(np.abs(ye))),
            "rms_cross_track_m": float(np.sqrt(np.mean(ye**2))),
            "final_position_error_m": final, "held": held,
            "max_abs_tau_r_Nm": float(np.max(np.abs(U_N[1]))),
            "max_abs_heading_error_rad": float(np.max(np.abs(pe)))}


def refined_cost(su: OracleSetup, U_N: np.ndarray, substeps: int, X: np.ndarray) -> float:
    """The oracle's cost re-evaluated with each period integrated at ``substeps`` sub-steps from
    the solved state at its start (multiple shooting: the open-loop hull is unstable, so a
    single long replay measures the instability, not the discretisation)."""
    step, _ = _model_functions(su.hull, su.dist, su.lag_s, su.table, substeps)
    F = step.map(su.n, "serial")
    tk = np.arange(su.n) * PERIOD_S
    xn = np.array(F(X[:, :-1], U_N / _KN, tk.reshape(1, -1), su.dist.flow.T)[0])
    Xr = np.hstack([X[:, :1], xn])
    return score_trajectory(su, Xr, U_N)["cumulative_cost"]


def validate_model(cfg: ExplorerConfig, scenario: str, *, seed: int = 1, waves: bool = True,
                   controller: str = "los-pid", duration_s: float | None = None,
                   substeps: int = 1) -> dict:
    """One-step agreement of the oracle model with :class:`sitl.plant.Plant` on a closed-loop run.

    Runs ``controller`` on the scenario in the plant (as run_scenario does) and, at every period,
    integrates the oracle's model for one period from the plant's true state and delivered
    wrench with the command the controller gave; compares with the plant's next state, and the
    oracle's mean environment load over the period with the plant's (``tau_env_N``). Returns
    the median and max absolute differences per component.
    """
    from autopilot.messages import WrenchDemand
    from sitl.plant import Plant
    from sitl.scenarios import make_controller

    su = setup_problem(cfg, scenario, seed=seed, waves=waves, duration_s=duration_s)
    step, tv_fn = _model_functions(su.hull, su.dist, su.lag_s, su.table, substeps)
    sc = SCENARIOS[scenario]
    geom = ThrusterGeometry.from_config(cfg.thrusters)
    alloc = Allocator(geom)
    ctrl = make_controller(controller, HullParams.from_config(cfg.vessel), su.limits,
                           observer_k=sc.observer_k)
    toggles = EnvironmentToggles(current=True, wind=True, waves=waves)
    # the plant's hull built as run_scenario builds it, not taken from the oracle's setup
    plant_hull = HullParams.from_config(cfg.vessel).perturbed(sc.parameter_perturbation)
    plant = Plant(cfg, seed=seed, hull=plant_hull, eta0=tuple(su.s0[:3]), nu0=(0.0, 0.0, 0.0),
                  toggles=toggles)
    ref = reference_for(replace(sc, duration_s=su.n * PERIOD_S))
    prev, applied = None, None
    d_state, d_load, d_tauv = [], [], []
    psi_c = float(su.s0[2])
    state = plant.state
    for k in range(su.n):
        t = k * PERIOD_S
        out = ctrl.step(t, state, ref, applied)
        res = alloc.allocate(t, out.demand.tau_u_N, out.demand.tau_r_Nm, prev,
                             PERIOD_S if prev else None)
        wa = thruster_wrench(geom, *plant.actuators.actual)
        s_k = np.array([state.x_m, state.y_m, psi_c, state.u_m_s, state.v_m_s,
                        state.r_rad_s, wa[0] / _KN, wa[2] / _KN])
        tv_model = float(tv_fn(np.array([wa[0], wa[2]]) / _KN)) * _KN
        xn, load = step(s_k, np.array([res.tau_u_N, res.tau_r_Nm]) / _KN, t, su.dist.flow[k])
        sample = plant.step(res.command, PERIOD_S)
        psi_c = psi_c + float(np.angle(np.exp(1j * (sample.state.psi_rad - psi_c))))
        xn = np.array(xn).ravel()
        nxt = np.array([sample.state.x_m, sample.state.y_m, psi_c, sample.state.u_m_s,
                        sample.state.v_m_s, sample.state.r_rad_s])
        d_state.append(xn[:6] - nxt)
        d_load.append(np.array(load).ravel() - np.asarray(sample.tau_env_N))
        d_tauv.append(tv_model - wa[1])
        prev = res.command
        applied = WrenchDemand(t_s=t, tau_u_N=res.tau_u_N, tau_r_Nm=res.tau_r_Nm)
        state = sample.state
        e = tracking_error(state, ref.sample(sample.t_s))
        if math.hypot(e[0], e[1]) > 200.0:
            break
    ds, dl = np.abs(np.array(d_state)), np.abs(np.array(d_load))
    names = ("x_m", "y_m", "psi_rad", "u_m_s", "v_m_s", "r_rad_s")
    return {
        "scenario": scenario, "seed": seed, "waves": waves, "controller": controller,
        "substeps": substeps, "periods": len(d_state),
        "state_error_median": dict(zip(names, np.median(ds, axis=0).tolist(), strict=True)),
        "state_error_max": dict(zip(names, ds.max(axis=0).tolist(), strict=True)),
        "load_error_median_N": np.median(dl, axis=0).tolist(),
        "load_error_max_N": dl.max(axis=0).tolist(),
        "load_rms_N": np.sqrt(np.mean(np.array(d_load) ** 2, axis=0)).tolist(),
        "side_force_error_median_N": float(np.median(np.abs(d_tauv))),
        "side_force_error_max_N": float(np.max(np.abs(d_tauv))),
    }
