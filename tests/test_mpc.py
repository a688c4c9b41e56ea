"""The incremental MPC, its QP and its observer: behaviour with stated tolerances."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.config import ConfigError
from autopilot.control.base import InputLimits
from autopilot.control.mpc import IncrementalMpc, MpcBounds, error_jacobians
from autopilot.control.mpc_closed_loop import PrestabilisedMpc
from autopilot.control.observer import RbfDisturbanceObserver
from autopilot.control.params import (
    build_mpc_family,
    load_controller_config,
    mpc_settings,
    observer_settings,
)
from autopilot.trajectory import curvature_reference, sinusoid_reference
from autopilot.vessel import HullParams, eta_dot, nu_dot_decoupled
from tests.mpc_helpers import recorded_solves

DU = np.array([300.0, 500.0])  # Table 2 rates × T_s
U_MIN = np.array([-9000.0, -20000.0])
U_MAX = np.array([12000.0, 20000.0])


@pytest.fixture(scope="module")
def hull(cfg) -> HullParams:
    return HullParams.from_config(cfg.vessel)


@pytest.fixture(scope="module")
def ccfg():
    return load_controller_config()


def _bounds(lo=U_MIN, hi=U_MAX, span=(100.0, 466.0)) -> MpcBounds:
    return MpcBounds(
        u_min=np.asarray(lo, float),
        u_max=np.asarray(hi, float),
        du_min=-DU,
        du_max=DU,
        slack_span=np.asarray(span, float),
    )


def _random_case(rng, ref):
    t = rng.uniform(0.0, 150.0)
    x = np.concatenate(
        [rng.uniform(-10, 10, 2), rng.uniform(-0.5, 0.5, 1), [rng.uniform(0, 6)],
         rng.uniform(-0.5, 0.5, 1), rng.uniform(-0.2, 0.2, 1)]
    )
    dx = rng.normal(0, [0.05, 0.05, 0.005, 0.02, 0.01, 0.003])
    u_prev = rng.uniform(U_MIN, U_MAX)
    return x, dx, u_prev, ref.sample_many(t + 0.1 * np.arange(61))


# The QP's own first move may exceed a rate bound by the solver's tolerance only: measured
# ≤ 0.17 % of the limit (ours, OSQP at 1e-4), ≤ 0.002 % (as printed, OSQP at 1e-3 in newtons).
QP_RATE_TOL = 5e-3  # share of the rate limit


def _check_qp_move(sol, u_prev, b, where):
    """The QP's solution itself (before the post-solve clip) within its rate and magnitude
    bounds; returns whether a rate bound was active (within 0.1 %)."""
    assert sol.solved and sol.qp_delta_u is not None, f"{where}: {sol.solver_status}"
    du = sol.qp_delta_u
    tol = QP_RATE_TOL * DU
    assert np.all(du <= b.du_max + tol) and np.all(du >= b.du_min - tol), (
        f"{where}: QP move {du} outside the rate bounds ±{DU}"
    )
    assert 0.0 <= sol.slack <= 1.0
    lo = b.u_min - sol.slack * b.slack_span - 1.0
    hi = b.u_max + sol.slack * b.slack_span + 1.0
    u = u_prev + du
    assert np.all(u >= lo) and np.all(u <= hi), (where, u, sol.slack)
    # and the clip after the solve only removes the solver's tolerance
    np.testing.assert_allclose(sol.delta_u, du, rtol=0, atol=QP_RATE_TOL * DU.max())
    return bool(np.any(np.abs(du) >= (1 - 1e-3) * DU))


@pytest.mark.parametrize("which", ["as_printed", "ours"])
def test_first_move_never_breaks_rate_or_magnitude(hull, ccfg, which):
    """Over 300 random states the QP's own first move (before the post-solve clip) respects the
    hard rate limits within 0.5 % of the limit and the magnitude bounds (relaxed by at most ζ·L,
    with ζ ∈ [0, 1]); seed 11. At least 40 of the 300 moves sit on a rate bound, so a QP that
    lost or loosened its rate rows would be caught."""
    rng = np.random.default_rng(11)
    ref = curvature_reference(200.0)
    mpc = IncrementalMpc(hull, mpc_settings(getattr(ccfg, which).mpc), DU)
    b = _bounds()
    at_limit = 0
    for k in range(300):
        x, dx, u_prev, win = _random_case(rng, ref)
        sol = mpc.solve(x, dx, u_prev, win, b)
        at_limit += _check_qp_move(sol, u_prev, b, f"seed 11 case {k}")
    assert at_limit >= 40, at_limit  # measured: 55 (as printed), 204 (ours)


def test_slack_zero_when_feasible_and_positive_when_not(hull, ccfg):
    ref = sinusoid_reference(60.0)
    win = ref.sample_many(10.0 + 0.1 * np.arange(61))
    x = np.array([0.5, -0.3, 0.02, 1.1, 0.0, 0.0])
    dx = np.zeros(6)
    mpc = IncrementalMpc(hull, mpc_settings(ccfg.ours.mpc), DU)
    # feasible: U(k−1) inside the box, any move within the rate limit keeps it inside
    sol = mpc.solve(x, dx, np.array([2000.0, 0.0]), win, _bounds())
    assert sol.solved and sol.slack == pytest.approx(0.0, abs=1e-4)
    # infeasible hard problem: the upper bound dropped 1000 N below U(k−1), and one step can
    # only move 300 N — the QP must use ζ and still return a move, without raising
    sol = mpc.solve(x, dx, np.array([5000.0, 0.0]), win,
                    _bounds(hi=(4000.0, 20000.0), span=(2000.0, 466.0)))
    assert sol.solved
    assert sol.slack > 0.05
    assert -300.0 - 1e-6 <= sol.delta_u[0] < 0.0  # heads back inside, within the rate limit
    assert sol.u_mpc[0] <= 4000.0 + sol.slack * 2000.0 + 1.0


def test_first_move_matches_tight_reference_solve(cfg, hull, ccfg):
    """The applied move at our OSQP settings agrees with a tight-tolerance, polished solve of
    the same QP within 0.01 N / 0.01 N·m (the issue asks ≤ 1) over the 300 QPs of a recorded
    closed-loop run (Test 1, 30 s, default environment, seed 1)."""

    recorded = recorded_solves("mpc", 30.0)
    assert len(recorded) == 300
    s = mpc_settings(ccfg.ours.mpc)
    tight = type(s)(**{**{k: getattr(s, k) for k in s.__slots__},
                       "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 100000,
                       "polishing": True, "qp_solver": "osqp"})
    lim = recorded[0][0][4].du_max
    ours, exact = IncrementalMpc(hull, s, lim), IncrementalMpc(hull, tight, lim)
    errs, unsolved_reference = [], 0
    for args, kw in recorded:
        a = ours.solve(*args, **kw)
        b = exact.solve(*args, **kw)
        assert a.solved
        if not b.solved:  # the 1e-9 reference itself can hit its iteration cap
            unsolved_reference += 1
            continue
        errs.append(np.abs(a.delta_u - b.delta_u))
    assert unsolved_reference <= 3, unsolved_reference
    errs = np.array(errs)
    # measured: ≤ 3e-4 N / N·m (OSQP at eps 1e-4 + the exact active-set refinement, none retried)
    assert errs[:, 0].max() <= 0.01 and errs[:, 1].max() <= 0.01, errs.max(axis=0)


def test_prediction_matches_nonlinear_hull_over_one_second(hull, ccfg):
    """Free response of the linearised incremental model vs the nonlinear hull (RK4), held
    input: position errors within 2 cm and heading within 2 mrad after 1 s."""
    ref = curvature_reference(120.0)
    mpc = IncrementalMpc(hull, mpc_settings(ccfg.ours.mpc), DU)
    t0, ts, h = 40.0, 0.1, 0.01
    tau = np.array([4000.0, 0.0, 3000.0])
    from autopilot.control.base import tracking_error
    from autopilot.messages import VesselState
    from autopilot.trajectory import initial_pose_from_error

    eta = np.array(initial_pose_from_error(ref.sample(t0 - ts), -3.0, 1.5, 0.1))
    nu = np.array([4.5, 0.1, 0.03])

    def step(eta, nu):
        def f(e, v):
            return eta_dot(e, v), nu_dot_decoupled(hull, v, tau)

        for _ in range(10):
            k1 = f(eta, nu)
            k2 = f(eta + h / 2 * k1[0], nu + h / 2 * k1[1])
            k3 = f(eta + h / 2 * k2[0], nu + h / 2 * k2[1])
            k4 = f(eta + h * k3[0], nu + h * k3[1])
            eta = eta + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            nu = nu + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return eta, nu

    def xstate(e, v, t):
        return np.array([*tracking_error(VesselState.from_arrays(t, e, v), ref.sample(t)), *v])

    e1, n1 = step(eta, nu)
    x0, x1 = xstate(eta, nu, t0 - ts), xstate(e1, n1, t0)
    win = ref.sample_many(t0 + ts * np.arange(61))
    from autopilot.control.mpc import reference_drift

    ac, bc = error_jacobians(hull, x1, win[3, 0], win[4, 0], win[5, 0])
    a, b = np.eye(6) + ts * ac, ts * bc
    dc = ts * np.diff(reference_drift(float(x1[2]), win[3], win[4], win[5]), axis=0)
    y_free, *_ = mpc._prediction(a, b, x1 - x0, x1[mpc._out], dc)
    e, n = e1, n1
    for _ in range(10):
        e, n = step(e, n)
    truth = xstate(e, n, t0 + 1.0)[:3]
    assert np.abs(y_free[9, :2] - truth[:2]).max() < 0.02
    assert abs(y_free[9, 2] - truth[2]) < 0.002


def test_prestabilised_mpc_respects_rate_limits(hull, ccfg):
    """The pre-stabilised QP's own first move (feedback + the QP's correction, before the clip)
    within the rate and magnitude bounds over 100 random states (seed 3); ≥ 20 on a rate
    bound."""
    rng = np.random.default_rng(3)
    ref = curvature_reference(200.0)
    s = mpc_settings(ccfg.ours.mpc)
    s = type(s)(**{**{k: getattr(s, k) for k in s.__slots__}, "prestabilise": True})
    mpc = PrestabilisedMpc(hull, s, DU)
    b = _bounds()
    at_limit = 0
    for k in range(100):
        x, dx, u_prev, win = _random_case(rng, ref)
        sol = mpc.solve(x, dx, u_prev, win, b)
        at_limit += _check_qp_move(sol, u_prev, b, f"seed 3 case {k}")
    assert at_limit >= 20, at_limit  # measured: 68


def test_observer_learns_constant_disturbance(hull, ccfg):
    """A constant surge/yaw disturbance (350 N, 1800 N·m) on the hull at 3 m/s: ours learns
    d̂ within 10 % after 60 s (low-pass 5 s included)."""
    obs = RbfDisturbanceObserver(hull, observer_settings(ccfg.ours.observer, 0.1))
    d_true = np.array([350.0, 0.0, 1800.0])
    nu = np.array([3.0, 0.0, 0.0])
    tau = np.array([hull.x_u_kg_s * 3 + hull.x_uu_kg_m * 9 - 350.0, 0.0, -1800.0])
    h = 0.01
    out = None
    for k in range(600):
        out = obs.step(k * 0.1, nu, tau[[0, 2]])
        for _ in range(10):
            nu = nu + h * nu_dot_decoupled(hull, nu, tau + d_true)
    assert out is not None
    assert out.d_slow_u_m_s2 == pytest.approx(350.0 / hull.m11, rel=0.10)
    assert out.d_slow_r_rad_s2 == pytest.approx(1800.0 / hull.m33, rel=0.10)
    assert abs(out.u_tilde_m_s) < 1e-3 and abs(out.r_tilde_rad_s) < 1e-4


def _track_with_disturbance(hull, ccfg, compensation: bool, duration_s: float) -> float:
    """rdo-mpc (ours) tracking the 60 s sinusoid on the controller's own hull model (RK4, 10 ms)
    with a known constant disturbance added to the thrust: 350 N astern, 1800 N·m to starboard.
    Returns the RMS position error (m) after the first third of the run (transient excluded)."""
    from autopilot.control.base import tracking_error
    from autopilot.messages import VesselState, WrenchDemand

    ours = ccfg.ours
    if not compensation:
        comp = ours.composite.model_copy(update={"compensation": False})
        ours = ours.model_copy(update={"composite": comp})
    lim = InputLimits(-9000.0, 12000.0, 20000.0, 3000.0, 5000.0)
    ctrl = build_mpc_family("rdo-mpc", ours, hull, lim)
    ref = sinusoid_reference(60.0)
    r0 = ref.sample(0.0)
    eta = np.array([r0.x_m, r0.y_m, r0.psi_rad])
    nu = np.array([r0.u_m_s, 0.0, r0.r_rad_s])
    d_true = np.array([-350.0, 0.0, 1800.0])
    ts, h = 0.1, 0.01
    prev, errs = None, []

    def f(e, v, tau):
        return eta_dot(e, v), nu_dot_decoupled(hull, v, tau)

    for k in range(round(duration_s / ts)):
        t = k * ts
        d = ctrl.step(t, VesselState.from_arrays(t, eta, nu), ref, prev).demand
        prev = WrenchDemand(d.t_s, d.tau_u_N, d.tau_r_Nm)
        tau = np.array([d.tau_u_N, 0.0, d.tau_r_Nm]) + d_true
        for _ in range(10):
            k1 = f(eta, nu, tau)
            k2 = f(eta + h / 2 * k1[0], nu + h / 2 * k1[1], tau)
            k3 = f(eta + h / 2 * k2[0], nu + h / 2 * k2[1], tau)
            k4 = f(eta + h * k3[0], nu + h * k3[1], tau)
            eta = eta + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            nu = nu + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        errs.append(tracking_error(VesselState.from_arrays(t + ts, eta, nu), ref.sample(t + ts)))
    e = np.asarray(errs)[len(errs) // 3 :]
    return float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))


@pytest.mark.slow
def test_observer_compensation_reduces_the_error_under_a_known_disturbance(hull, ccfg):
    """Behaviour of the compensation's sign, independent of the golden files: under a known
    constant disturbance (350 N astern, 1800 N·m), rdo-mpc with the observer's compensation
    tracks with an RMS position error at most 0.9 × that of the same controller with the
    compensation off (measured over 45 s: 0.85 ×; with the compensation's sign flipped the
    error grows instead, measured 1.3 ×). The incremental MPC absorbs a constant disturbance by
    itself, hence the modest margin."""
    with_comp = _track_with_disturbance(hull, ccfg, True, 45.0)
    without = _track_with_disturbance(hull, ccfg, False, 45.0)
    print(f"RMS position error: compensated {with_comp:.4f} m, uncompensated {without:.4f} m")
    assert with_comp <= 0.9 * without, (with_comp, without)


def test_as_printed_observer_barely_adapts(hull, ccfg):
    """Documented finding (Notes): raw inputs against centres over ±5 leave h small, so the
    printed observer's d̂ is still under half the disturbance after 60 s."""
    obs = RbfDisturbanceObserver(hull, observer_settings(ccfg.as_printed.observer, 0.1))
    nu = np.array([3.0, 0.0, 0.0])
    tau = np.array([hull.x_u_kg_s * 3 + hull.x_uu_kg_m * 9 - 350.0, -1800.0])
    d_true = np.array([350.0, 0.0, 1800.0])
    for k in range(600):
        out = obs.step(k * 0.1, nu, tau)
        for _ in range(10):
            nu = nu + 0.01 * nu_dot_decoupled(hull, nu, np.array([tau[0], 0, tau[1]]) + d_true)
    assert abs(out.d_hat_r_rad_s2) < 0.5 * 1800.0 / hull.m33


def test_composite_total_meets_limits_with_compensation(hull, ccfg):
    """Ours: the total U_mpc + U_comp never leaves the magnitude box nor moves faster than the
    rate limits, even with a large compensation demand (projection, compensation yields)."""
    lim = InputLimits(-9000.0, 12000.0, 20000.0, 3000.0, 5000.0)
    ctrl = build_mpc_family("rdo-mpc", ccfg.ours, hull, lim)
    from autopilot.messages import VesselState, WrenchDemand

    ref = sinusoid_reference(60.0)
    prev = None
    rng = np.random.default_rng(2)
    for k in range(150):
        st = VesselState(k * 0.1, k * 0.1 + rng.normal(0, 0.3), rng.normal(0, 0.5), 0.0,
                         1.0 + rng.normal(0, 0.2), rng.normal(0, 0.05), rng.normal(0, 0.02))
        d = ctrl.step(k * 0.1, st, ref, prev).demand
        assert lim.tau_u_min_N - 1e-6 <= d.tau_u_N <= lim.tau_u_max_N + 1e-6
        assert abs(d.tau_r_Nm) <= lim.tau_r_max_Nm + 1e-6
        if prev is not None:
            assert abs(d.tau_u_N - prev.tau_u_N) <= 300.0 + 1e-6
            assert abs(d.tau_r_Nm - prev.tau_r_Nm) <= 500.0 + 1e-6
        prev = WrenchDemand(d.t_s, d.tau_u_N, d.tau_r_Nm)


def test_bad_controller_config_names_key(tmp_path):
    import yaml

    from autopilot.control.params import DEFAULT_CONTROLLER_CONFIG

    data = yaml.safe_load(DEFAULT_CONTROLLER_CONFIG.read_text())
    data["ours"]["mpc"]["horizon_npp"] = 3
    data["as_printed"]["observer"]["k_u"] = -1.0
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_controller_config(p)
    msg = str(info.value)
    assert "'ours.mpc.horizon_npp': unknown key" in msg
    assert "'as_printed.observer.k_u'" in msg and "greater than 0" in msg


@pytest.mark.parametrize(
    ("section", "key", "value", "says"),
    [
        ("observer", "estimate", "both", "'ours.observer.estimate'"),
        ("composite", "wave_notch_quality", 0.0, "'ours.composite.wave_notch_quality'"),
        ("composite", "wave_notch_period_s", -1.0, "'ours.composite.wave_notch_period_s'"),
        ("composite", "current_aware", "yes", "'ours.composite.current_aware'"),
        ("mpc", "osqp_retry_eps", 0.0, "'ours.mpc.osqp_retry_eps'"),
        ("mpc", "q_u_error", -1.0, "'ours.mpc.q_u_error'"),
        ("mpc", "active_set_refinement", 1, "'ours.mpc.active_set_refinement'"),
        ("mpc", "qp_solver", "gurobi", "'ours.mpc.qp_solver'"),
    ],
)
def test_bad_new_controller_keys_are_named(tmp_path, section, key, value, says):
    import yaml

    from autopilot.control.params import DEFAULT_CONTROLLER_CONFIG

    data = yaml.safe_load(DEFAULT_CONTROLLER_CONFIG.read_text())
    data["ours"][section][key] = value
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_controller_config(p)
    assert says in str(info.value)


def test_run_scenario_rejects_an_unknown_current_feed(cfg):
    from sitl.scenarios import run_scenario

    with pytest.raises(ValueError, match="current_feed must be 'none' or 'truth'"):
        run_scenario(cfg, "test1", "mpc", current_feed="oracle")


def test_bad_move_blocks_rejected(ccfg):
    s = mpc_settings(ccfg.ours.mpc)
    with pytest.raises(ValueError, match="move_blocks"):
        type(s)(**{**{k: getattr(s, k) for k in s.__slots__}, "move_blocks": (2, 1)})


def test_observer_total_estimate_includes_the_feedback_terms(hull, ccfg):
    """With estimate = "total" the observer's d̂ is Ŵᵀh plus its correction terms, so one step
    after a constant disturbance appears it already carries the k·x̃ part; "rbf" does not.
    Bad values are rejected."""
    from dataclasses import replace

    base = observer_settings(ccfg.ours.observer, 0.1)
    outs = {}
    for est in ("rbf", "total"):
        obs = RbfDisturbanceObserver(hull, replace(base, estimate=est))
        u = 2.0
        obs.step(0.0, np.array([u, 0.0, 0.0]), np.zeros(2))
        # the boat accelerates 0.05 m/s² more than the model says (a constant push)
        fu = (-hull.x_u_kg_s * u - hull.x_uu_kg_m * u * u) / hull.m11
        u1 = u + 0.1 * (fu + 0.05)
        outs[est] = obs.step(0.1, np.array([u1, 0.0, 0.0]), np.zeros(2))
    o_rbf, o_tot = outs["rbf"], outs["total"]
    assert o_tot.d_hat_u_m_s2 - o_rbf.d_hat_u_m_s2 == pytest.approx(
        base.k_u * o_tot.u_tilde_m_s + base.k_s1 * np.tanh(base.beta1 * o_tot.u_tilde_m_s),
        rel=1e-9,
    )
    assert o_tot.u_tilde_m_s > 0.0
    with pytest.raises(ValueError, match="estimate"):
        replace(base, estimate="both")
