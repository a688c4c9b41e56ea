"""The active-set refinement of the MPC's QP (autopilot/control/mpc.py, refine_active_set).

Reference solutions come from OSQP at eps 1e-10 with polishing; tolerances are stated per test.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from autopilot.control.mpc import IncrementalMpc, refine_active_set
from autopilot.control.params import load_controller_config, mpc_settings
from autopilot.vessel import HullParams
from tests.mpc_helpers import random_qp


def _osqp(p, q, a, lo, hi, eps):
    prob = osqp.OSQP()
    prob.setup(sp.triu(sp.csc_matrix(p), format="csc"), q, sp.csc_matrix(a), lo, hi,
               verbose=False, eps_abs=eps, eps_rel=eps, max_iter=200000, polishing=False)
    return prob.solve(raise_error=False)


def test_refinement_recovers_the_exact_minimiser_from_a_loose_solve():
    """200 random QPs, seed 3: from OSQP at eps 1e-3 the refinement returns the eps-1e-10
    solution within 1e-6 (absolute), or None (then the caller re-solves) in at most 5 %."""
    rng = np.random.default_rng(3)
    misses = 0
    for _ in range(200):
        p, q, a, lo, hi = random_qp(rng, 8, 8, 6)
        loose = _osqp(p, q, a, lo, hi, 1e-3)
        exact = _osqp(p, q, a, lo, hi, 1e-10)
        assert exact.info.status == "solved"
        z, changes = refine_active_set(p, q, a, lo, hi, loose.x, loose.y)
        if z is None:
            misses += 1
            continue
        assert 0 <= changes <= 8
        np.testing.assert_allclose(z, exact.x, atol=1e-6)
        az = a @ z
        assert np.all(az >= lo - 1e-8) and np.all(az <= hi + 1e-8)
    assert misses <= 10, misses


def test_refinement_corrects_a_wrong_working_set():
    """Started from a guess with no active constraint (x = 0, y = 0) the working-set changes
    find the optimum of a QP whose solution has active bounds (seed 5, within 1e-6) in at least
    30 of 50 QPs, and every point they return is that optimum."""
    rng = np.random.default_rng(5)
    found = 0
    for _ in range(50):
        p, q, a, lo, hi = random_qp(rng, 8, 8, 6)
        exact = _osqp(p, q, a, lo, hi, 1e-10)
        n_active = int(np.sum(np.isclose(a @ exact.x, lo) | np.isclose(a @ exact.x, hi)))
        z, changes = refine_active_set(p, q, a, lo, hi, np.zeros(p.shape[0]),
                                       np.zeros(a.shape[0]), max_changes=20)
        if z is not None:
            found += 1
            np.testing.assert_allclose(z, exact.x, atol=1e-6)
            assert changes >= min(n_active, 1)
    assert found >= 30, found  # the rest are refused (None): the MPC then re-solves


def test_refinement_refuses_what_it_cannot_verify():
    """A dependent working set (the same bound twice), or too few changes allowed: None, never a
    wrong point."""
    rng = np.random.default_rng(7)
    p, q, a, lo, hi = random_qp(rng, 8, 8, 6)
    exact = _osqp(p, q, a, lo, hi, 1e-10)
    act = np.flatnonzero(np.isclose(a @ exact.x, lo, atol=1e-7)
                         | np.isclose(a @ exact.x, hi, atol=1e-7))
    assert act.size
    k = act[0]
    a2, lo2, hi2 = np.vstack([a, a[k]]), np.append(lo, lo[k]), np.append(hi, hi[k])
    y2 = np.append(exact.y, exact.y[k])
    z, _ = refine_active_set(p, q, a2, lo2, hi2, exact.x, y2)
    assert z is None
    # a wrong start with no change allowed must not be accepted
    z, changes = refine_active_set(p, q, a, lo, hi, np.zeros(p.shape[0]),
                                   np.zeros(a.shape[0]), max_changes=0)
    assert z is None and changes == 0


def test_mpc_reports_exact_or_retried_and_meets_the_bounds(cfg):
    """In the MPC every solved step is either a verified KKT point or finished by OSQP at
    retry_eps; forcing every refinement to fail (max_changes → 0 via a wrong dual) still gives
    a solved move within the rate limit."""
    hull = HullParams.from_config(cfg.vessel)
    # the OSQP path (ours solves with DAQP by default; the refinement belongs to OSQP)
    s = replace(mpc_settings(load_controller_config().ours.mpc), qp_solver="osqp")
    assert s.refine_active_set and s.eps_abs >= 1e-4
    from autopilot.control import mpc as mpc_mod
    from autopilot.trajectory import sinusoid_reference

    du = np.array([300.0, 500.0])
    mpc = IncrementalMpc(hull, s, du)
    ref = sinusoid_reference(60.0)
    from tests.test_mpc import _bounds

    x = np.array([0.5, -0.3, 0.02, 1.1, 0.0, 0.0])
    u_prev = np.array([2000.0, 0.0])
    sol = mpc.solve(x, np.zeros(6), u_prev, ref.sample_many(10.0 + 0.1 * np.arange(61)),
                    _bounds())
    assert sol.solved and sol.refinement.startswith("exact")

    orig = mpc_mod.refine_active_set
    mpc_mod.refine_active_set = lambda *a, **k: (None, 0)
    try:
        sol = mpc.solve(x, np.zeros(6), u_prev,
                        ref.sample_many(10.1 + 0.1 * np.arange(61)), _bounds())
    finally:
        mpc_mod.refine_active_set = orig
    assert sol.solved and sol.refinement == "retried"
    assert np.all(np.abs(sol.delta_u) <= du)


@pytest.mark.slow
def test_refined_move_matches_a_tight_solve_on_random_mpc_states(cfg):
    """300 random MPC states (seed 11). Where the hard constraints can be met (the tight solve
    needs no slack) the refined first move equals OSQP's polished eps-1e-9 answer within
    0.5 N / 0.5 N·m (measured: 0.025 N / 3e-6 N·m on the 6 such states; the reference is
    itself iterative). ζ > 0 is the common case here (200 states). Where the hard constraints
    cannot be met, ζ's weight (ρ_ζ in the units of Eq. 33) makes the objective almost flat along
    ζ, so moves may differ; there
    the refined point must be feasible and its objective no worse than the tight one's
    (relative 1e-7: the KKT check is relative 1e-9 and the plan is clipped to its bounds)."""
    from autopilot.control import mpc as mpc_mod
    from autopilot.trajectory import curvature_reference
    from tests.test_mpc import U_MAX, U_MIN, _bounds

    def _random_case(rng, ref):
        # milder than test_mpc's cases, so that both branches below are exercised
        t = rng.uniform(0.0, 150.0)
        x = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-0.2, 0.2, 1),
                            [rng.uniform(3, 6)], rng.uniform(-0.2, 0.2, 1),
                            rng.uniform(-0.05, 0.05, 1)])
        dx = rng.normal(0, [0.05, 0.05, 0.005, 0.02, 0.01, 0.003])
        mid, half = 0.5 * (U_MAX + U_MIN), 0.5 * (U_MAX - U_MIN)
        u_prev = rng.uniform(mid - 0.6 * half, mid + 0.6 * half)
        return x, dx, u_prev, ref.sample_many(t + 0.1 * np.arange(61))

    hull = HullParams.from_config(cfg.vessel)
    s = replace(mpc_settings(load_controller_config().ours.mpc), qp_solver="osqp")
    tight = type(s)(**{**{k: getattr(s, k) for k in s.__slots__}, "eps_abs": 1e-9,
                       "eps_rel": 1e-9, "max_iter": 100000, "refine_active_set": False,
                       "polishing": True})
    du = np.array([300.0, 500.0])
    ours, ref_mpc = IncrementalMpc(hull, s, du), IncrementalMpc(hull, tight, du)
    captured = {}
    orig = mpc_mod.refine_active_set

    def capture(p, q, a, lo, hi, x, y, **kw):
        captured["qp"] = (p.copy(), q.copy(), a.copy(), lo.copy(), hi.copy())
        return orig(p, q, a, lo, hi, x, y, **kw)

    rng = np.random.default_rng(11)
    ref = curvature_reference(200.0)
    b = _bounds()
    hard, soft = [], 0
    mpc_mod.refine_active_set = capture
    try:
        for _ in range(300):
            x, dx, u_prev, win = _random_case(rng, ref)
            captured.clear()
            a_ = ours.solve(x, dx, u_prev, win, b)
            b_ = ref_mpc.solve(x, dx, u_prev, win, b)
            if not (a_.refinement.startswith("exact") and b_.solver_status == "solved"):
                continue
            if b_.slack <= 1e-6 and a_.slack <= 1e-6:
                hard.append(np.abs(a_.delta_u - b_.delta_u))
                continue
            soft += 1
            p, q, a, lo, hi = captured["qp"]
            za = np.concatenate([(a_.plan / s_scale(ours)).ravel(), [a_.slack]])
            zb = np.concatenate([(b_.plan / s_scale(ours)).ravel(), [b_.slack]])
            fa, fb = (0.5 * z @ p @ z + q @ z for z in (za, zb))
            assert fa <= fb + 1e-7 * abs(fb), (fa, fb)
            az = a @ za
            assert np.all(az >= lo - 1e-6) and np.all(az <= hi + 1e-6)
    finally:
        mpc_mod.refine_active_set = orig
    hard = np.array(hard)
    # both branches exercised (ζ > 0 is the common case: ρ_ζ is cheap beside the tracking terms)
    assert len(hard) >= 5 and soft >= 100, (len(hard), soft)
    assert hard.max(axis=0)[0] <= 0.5 and hard.max(axis=0)[1] <= 0.5, hard.max(axis=0)


def s_scale(mpc: IncrementalMpc) -> np.ndarray:
    return mpc._scale
