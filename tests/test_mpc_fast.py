"""The compiled fast path of the incremental MPC (autopilot/control/mpc_kernels.py) against
its plain-numpy reference (autopilot/control/mpc.py): condensation, terminal weight and
active-set refinement agree to 1e-9 (relative) on random LTV models and QPs, and whole solves
give the same move."""

from __future__ import annotations

import dataclasses

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from autopilot.control.mpc import (
    IncrementalMpc,
    lag_augment,
    refine_active_set,
    refine_active_set_reference,
    step_model,
)
from autopilot.control.params import load_controller_config, mpc_settings
from autopilot.vessel import HullParams
from tests.mpc_helpers import random_qp, recorded_solves

DU = np.array([300.0, 500.0])
RTOL = 1e-9


def _settings(which: str):
    ccfg = load_controller_config()
    s = mpc_settings(getattr(ccfg, "as_printed" if which == "as_printed" else "ours").mpc)
    if which != "as_printed":  # the OSQP path, which has the refinement (ours' default: DAQP)
        s = dataclasses.replace(s, qp_solver="osqp")
    if which == "ours+u":  # every optional output: r − r_d and u − u_d
        s = dataclasses.replace(s, q_u_error=50.0)
    if which == "ours-term":
        s = dataclasses.replace(s, riccati_iterations=0)
    if which == "ours+lag":  # the drives' lag in the prediction: eight incremental states
        s = dataclasses.replace(s, actuator_lag_s=0.3)
    return s


def _random_ltv(rng, npred):
    """A random LTV step: A = I + T_s A_c with a dense random A_c (some unstable modes), B with
    random entries, random ΔX_k, X_k and Δc."""
    a = np.eye(6) + 0.1 * rng.normal(scale=0.6, size=(6, 6))
    b = rng.normal(scale=1e-4, size=(6, 2))
    dx = rng.normal(0, [0.05, 0.05, 0.005, 0.02, 0.01, 0.003])
    x = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-0.5, 0.5, 1), [rng.uniform(0, 6)],
                        rng.uniform(-0.5, 0.5, 2)])
    dc = rng.normal(scale=1e-3, size=(npred, 6))
    win = rng.normal(size=(8, npred + 1))
    return a, b, dx, x, dc, win


def _close(new, ref, what):
    scale = max(float(np.abs(ref).max()), 1e-300)
    err = float(np.abs(new - ref).max()) / scale
    assert err <= RTOL, f"{what}: max relative difference {err:.3g}"


@pytest.mark.parametrize("which", ["ours", "as_printed", "ours+u", "ours-term", "ours+lag"])
def test_fast_condensation_matches_the_reference_on_random_ltv_models(cfg, which):
    hull = HullParams.from_config(cfg.vessel)
    s = _settings(which)
    mpc = IncrementalMpc(hull, s, DU)
    rng = np.random.default_rng(5)
    for trial in range(40):
        a, b, dx, x, dc, win = _random_ltv(rng, s.horizon_np)
        if s.actuator_lag_s > 0.0:
            a, b, dc = lag_augment(a, b, dc, s.period_s, s.actuator_lag_s)
            dx = np.concatenate([dx, rng.normal(0, [30.0, 50.0])])
            assert a.shape == (8, 8) and mpc.nx == 8
        first = trial % 2 == 0
        p_start = mpc._p_term
        scale_start = mpc._obj_scale
        mpc.fast = False
        y_r, th_r, p_r, q_r = mpc._condense_reference(a, b, dx, x, dc, win, first)
        pterm_r, scale_r = mpc._p_term, mpc._obj_scale
        mpc._p_term, mpc._obj_scale = p_start, scale_start
        mpc.fast = True
        y_f, th_f, p_f, q_f, px_f = mpc._condense_fast(a, b, dx, x, dc, win, first)
        where = f"{which}, trial {trial}"
        _close(y_f, y_r, f"Y_free ({where})")
        _close(th_f, th_r, f"Θ ({where})")
        _close(p_f, p_r, f"P ({where})")
        _close(q_f, q_r, f"q ({where})")
        _close(px_f, p_r[mpc._p_rows_all, mpc._p_cols_all], f"P's CSC values ({where})")
        if s.riccati_iterations > 0:
            _close(mpc._p_term, pterm_r, f"terminal weight ({where})")
        assert mpc._obj_scale == pytest.approx(scale_r, rel=RTOL)


@pytest.mark.parametrize("about", ["reference", "state"])
def test_fast_step_model_matches_the_reference(cfg, about):
    """The compiled linearisation (A, B, Δc) against step_model on random states and reference
    windows, with and without a current."""
    hull = HullParams.from_config(cfg.vessel)
    s = dataclasses.replace(_settings("ours"), linearize_about=about)
    mpc = IncrementalMpc(hull, s, DU)
    rng = np.random.default_rng(2)
    for trial in range(60):
        _, _, _, x, _, _ = _random_ltv(rng, s.horizon_np)
        win = np.vstack([rng.normal(size=(3, s.horizon_np + 5)),
                         rng.uniform(0.0, 6.0, (1, s.horizon_np + 5)),
                         rng.normal(scale=0.3, size=(4, s.horizon_np + 5))])
        current = tuple(rng.normal(scale=0.5, size=2)) if trial % 2 else None
        ref = step_model(hull, s, x, win, None, current)
        new = mpc._step_model_fast(x, win, current)
        np.testing.assert_array_equal(new[0], ref[0])
        for name, n_, r_ in zip(("A", "B", "Δc"), new[1:], ref[1:], strict=True):
            _close(n_, r_, f"{name} ({about}, trial {trial})")


def test_fast_refinement_matches_the_reference_on_random_qps():
    """Same verdict, same number of working-set changes and the same point (1e-9) from the
    same primal–dual guesses (OSQP at eps 1e-3, as is or perturbed); both refuse the same
    cases."""
    rng = np.random.default_rng(8)
    accepted = refused = changed = 0
    for _ in range(300):
        p, q, a, lo, hi = random_qp(rng, 9, 9, 8)
        prob = osqp.OSQP()
        prob.setup(sp.triu(sp.csc_matrix(p), format="csc"), q, sp.csc_matrix(a), lo, hi,
                   verbose=False, eps_abs=1e-3, eps_rel=1e-3, polishing=False)
        res = prob.solve(raise_error=False)
        # OSQP's loose estimate, and a perturbed one (wrong working sets, some refused)
        noise = float(rng.choice([0.0, 0.05, 0.5]))
        x = res.x + rng.normal(scale=noise, size=p.shape[0])
        y = res.y + rng.normal(scale=noise, size=a.shape[0])
        mc = int(rng.integers(0, 9))
        z_f, c_f = refine_active_set(p, q, a, lo, hi, x, y, max_changes=mc)
        z_r, c_r = refine_active_set_reference(p, q, a, lo, hi, x, y, max_changes=mc)
        assert c_f == c_r
        assert (z_f is None) == (z_r is None)
        if z_r is None:
            refused += 1
            continue
        accepted += 1
        changed += c_r > 0
        _close(z_f, z_r, "refined point")
    assert accepted >= 100 and refused >= 10 and changed >= 20, (accepted, refused, changed)


def test_fast_and_reference_solves_give_the_same_move(cfg):
    """The 200 QPs of a recorded closed-loop run (Test 1, 20 s, default sea, seed 1, rdo-mpc)
    replayed through the fast and the reference implementation (each with its own warm-started
    OSQP problem): the same refinement outcome, the first move within 1e-6 N / N·m (measured
    ≤ 1.2e-10) and the predicted outputs within 1e-9."""

    recorded = recorded_solves("rdo-mpc", 20.0)
    assert len(recorded) == 200
    hull = HullParams.from_config(cfg.vessel)
    s = _settings("ours")
    lim = recorded[0][0][4].du_max
    fast, ref_mpc = IncrementalMpc(hull, s, lim), IncrementalMpc(hull, s, lim)
    ref_mpc.fast = False
    worst = np.zeros(2)
    for args, kw in recorded:
        a_ = fast.solve(*args, **kw)
        b_ = ref_mpc.solve(*args, **kw)
        assert a_.solved and b_.solved
        assert a_.refinement == b_.refinement
        worst = np.maximum(worst, np.abs(a_.delta_u - b_.delta_u))
        np.testing.assert_allclose(a_.predicted_y, b_.predicted_y, rtol=0, atol=1e-9)
    assert worst.max() <= 1e-6, worst


def test_daqp_gives_the_moves_of_osqp_with_the_refinement(cfg):
    """qp_solver: daqp on the 200 QPs of a recorded Test 1 run (as above): every QP solved and
    the first move within 1e-6 N / N·m of OSQP + the exact refinement (measured ≤ 1e-10)."""

    recorded = recorded_solves("rdo-mpc", 20.0)
    assert len(recorded) == 200
    hull = HullParams.from_config(cfg.vessel)
    s = _settings("ours")
    lim = recorded[0][0][4].du_max
    osqp_mpc = IncrementalMpc(hull, s, lim)  # _settings pins OSQP
    daqp_mpc = IncrementalMpc(hull, dataclasses.replace(s, qp_solver="daqp"), lim)
    worst = np.zeros(2)
    for args, kw in recorded:
        a_ = osqp_mpc.solve(*args, **kw)
        b_ = daqp_mpc.solve(*args, **kw)
        assert a_.refinement.startswith("exact") and b_.solved, (a_.refinement, b_.solver_status)
        worst = np.maximum(worst, np.abs(a_.delta_u - b_.delta_u))
    assert worst.max() <= 1e-6, worst


def test_unknown_qp_solver_is_rejected():
    with pytest.raises(ValueError, match="qp_solver"):
        dataclasses.replace(_settings("ours"), qp_solver="qpoases")


def test_prestabilised_mpc_with_daqp_solves_its_qp_exactly(cfg, monkeypatch):
    """The pre-stabilised formulation with qp_solver: daqp on the QPs of a recorded Test 1 run
    (10 s): every QP solved, and DAQP's point is the exact minimiser — the KKT point that the
    active-set refinement verifies from OSQP's eps-1e-10 estimate — to 1e-6 N / N·m on the first
    move. (OSQP's own answer at eps 1e-10 is not: this QP's Hessian has condition ~6e7, and
    measured, OSQP's "solved" first move is up to 147 N·m off with a higher objective.)"""
    from autopilot.control import mpc_closed_loop

    recorded = recorded_solves("rdo-mpc", 10.0)
    assert len(recorded) == 100

    real = mpc_closed_loop._daqp()
    captured = {}

    class _Capture:
        @staticmethod
        def solve(p, q, a, hi, lo):
            captured["qp"] = (p.copy(), q.copy(), a.copy(), lo.copy(), hi.copy())
            return real.solve(p, q, a, hi, lo)

    monkeypatch.setattr(mpc_closed_loop, "_daqp", lambda: _Capture)
    hull = HullParams.from_config(cfg.vessel)
    s = dataclasses.replace(_settings("ours"), prestabilise=True, qp_solver="daqp")
    lim = recorded[0][0][4].du_max
    mpc = mpc_closed_loop.PrestabilisedMpc(hull, s, lim)
    worst, verified = np.zeros(2), 0
    for args, kw in recorded:
        sol = mpc.solve(*args, **kw)
        assert sol.solved, sol.solver_status
        p, q, a, lo, hi = captured["qp"]
        prob = osqp.OSQP()
        prob.setup(sp.triu(sp.csc_matrix(p), format="csc"), q, sp.csc_matrix(a), lo, hi,
                   verbose=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=200000,
                   polishing=False)
        res = prob.solve(raise_error=False)
        z, _ = refine_active_set(p, q, a, lo, hi, res.x, res.y)
        if z is None:
            continue
        verified += 1
        z_daqp = real.solve(p, q, a, hi, lo)[0]
        worst = np.maximum(worst, np.abs(z_daqp[:2] - z[:2]) * lim)
    assert verified >= 90, verified
    assert worst.max() <= 1e-6, worst


@pytest.mark.parametrize("which", ["ours", "as_printed", "ours-total"])
def test_fast_observer_matches_the_reference(cfg, which):
    """The compiled observer update against the plain one over 400 steps of random ν and
    τ(k−1): every output and both weight vectors to 1e-9 (relative)."""
    from autopilot.control.observer import RbfDisturbanceObserver
    from autopilot.control.params import observer_settings

    ccfg = load_controller_config()
    sets = ccfg.as_printed if which == "as_printed" else ccfg.ours
    os_ = observer_settings(sets.observer, sets.mpc.period_s)
    if which == "ours-total":
        os_ = dataclasses.replace(os_, estimate="total", width_r=0.7)
    hull = HullParams.from_config(cfg.vessel)
    fast, ref = RbfDisturbanceObserver(hull, os_), RbfDisturbanceObserver(hull, os_)
    ref.fast = False
    rng = np.random.default_rng(4)
    nu = np.array([3.0, 0.0, 0.0])
    for k in range(400):
        nu = nu + rng.normal(0, [0.05, 0.02, 0.01])
        tau = rng.uniform([-9000.0, -20000.0], [12000.0, 20000.0])
        a, b = fast.step(0.1 * k, nu, tau), ref.step(0.1 * k, nu, tau)
        for f in a.__slots__:
            _close(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)), f"{f} step {k}")
    for wa, wb in zip(fast.weights, ref.weights, strict=True):
        _close(wa, wb, "weights")


def test_building_the_controller_compiles_every_kernel_it_uses(cfg):
    """The RDO-MPC's constructor runs the kernels once (autopilot/control/rdo_mpc.py,
    _warm_up): its control periods then compile nothing (a first-step compile would stall the
    loop for seconds)."""
    from autopilot.control import mpc_kernels
    from sitl import scenarios

    kernels = [getattr(mpc_kernels, n) for n in
               ("linearise", "condense", "riccati", "refine", "rbf_observer")]
    built = {}
    orig = scenarios.make_controller

    def spy(*a, **k):
        ctrl = orig(*a, **k)
        built["n"] = [len(f.signatures) for f in kernels]
        return ctrl

    scenarios.make_controller = spy
    try:
        scenarios.run_scenario(cfg, "test1", "rdo-mpc", seed=1, duration_s=5.0)
    finally:
        scenarios.make_controller = orig
    assert [len(f.signatures) for f in kernels] == built["n"]
    assert all(n >= 1 for n in built["n"][:3]) and built["n"][4] >= 1, built["n"]
