"""Measured MPC options that are off by default: the current-aware model and the surge-speed
error weight (config/controller.yaml explains why each is off)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import yaml

from autopilot.config import ExplorerConfig
from autopilot.control.base import tracking_error
from autopilot.control.mpc import IncrementalMpc, MpcBounds, current_in_body, step_model
from autopilot.control.params import load_controller_config, mpc_settings
from autopilot.messages import ActuatorCommand
from autopilot.trajectory import curvature_reference
from autopilot.vessel import HullParams
from sitl.environment import EnvironmentToggles
from sitl.plant import Plant

ROOT_CFG = "config/explorer.yaml"


def _steady_current_cfg() -> ExplorerConfig:
    from pathlib import Path

    d = yaml.safe_load((Path(__file__).resolve().parents[1] / ROOT_CFG).read_text())
    d["environment"]["current"]["speed_variation_m_s"] = 0.0
    d["environment"]["current"]["direction_variation_deg"] = 0.0
    return ExplorerConfig.model_validate(d)


def test_current_in_body_rotates_the_ned_current():
    assert current_in_body((1.0, 0.0), 0.0) == (1.0, 0.0)
    # heading east, current flowing north: the water moves to port (v < 0)
    uc, vc = current_in_body((1.0, 0.0), math.pi / 2)
    assert abs(uc) < 1e-12
    assert math.isclose(vc, -1.0)


def test_current_aware_model_predicts_the_increments_in_a_current_better():
    """In a steady 0.5 m/s current (no wind or waves), at 5 m/s, the one-step increment
    predicted by the current-aware model (velocities through the water) matches the plant
    within 1e-4 m/s (sway) and 1e-4 rad/s (yaw rate); the plain model is off by more than
    twice that. With zero current both models are identical."""
    cfg = _steady_current_cfg()
    hull = HullParams.from_config(cfg.vessel)
    s = replace(mpc_settings(load_controller_config().ours.mpc), linearize_about="state")
    ref = curvature_reference(250.0)
    r0 = ref.sample(20.0)
    errs = {}
    for aware in (False, True):
        p = Plant(cfg, seed=1, eta0=(r0.x_m + 1.0, r0.y_m - 0.5, r0.psi_rad + 0.05),
                  nu0=(5.0, 0.3, 0.02),
                  toggles=EnvironmentToggles(current=True, wind=False, waves=False))
        cur = p.environment.current_velocity_ned_m_s
        xs = []
        for k in range(4):
            st = p.state
            xe, ye, pe = tracking_error(st, ref.sample(20.0 + 0.1 * k))
            u, v = st.u_m_s, st.v_m_s
            if aware:
                uc, vc = current_in_body(cur, st.psi_rad)
                u, v = u - uc, v - vc
            xs.append(np.array([xe, ye, pe, u, v, st.r_rad_s]))
            p.step(ActuatorCommand(t_s=p.t_s, thrust_port_N=3000.0, thrust_stbd_N=3000.0,
                                   rudder_port_rad=0.0, rudder_stbd_rad=0.0), 0.1)
        e = []
        for k in (1, 2):
            win = ref.sample_many(20.0 + 0.1 * k + 0.1 * np.arange(61))
            _, a, _, dc = step_model(hull, s, xs[k], win, None, cur if aware else None)
            e.append(np.abs(a @ (xs[k] - xs[k - 1]) + dc[0] - (xs[k + 1] - xs[k])))
        errs[aware] = np.max(e, axis=0)
    assert errs[True][4] <= 1e-4 and errs[True][5] <= 1e-4, errs[True]
    assert errs[False][4] > 2 * errs[True][4] and errs[False][5] > 2 * errs[True][5]
    # zero current: the same model
    win = ref.sample_many(20.0 + 0.1 * np.arange(61))
    x = np.array([1.0, -0.5, 0.05, 5.0, 0.3, 0.02])
    m0 = step_model(hull, s, x, win, None, None)
    m1 = step_model(hull, s, x, win, None, (0.0, 0.0))
    for a_, b_ in zip(m0[1:], m1[1:], strict=True):
        np.testing.assert_array_equal(a_, b_)


def test_speed_error_weight_slows_an_overspeeding_boat(cfg):
    """With q_u_error > 0, a boat 2 m/s above u_d on the track gets a first move that brakes
    harder than without it (same state, same bounds)."""
    hull = HullParams.from_config(cfg.vessel)
    base = mpc_settings(load_controller_config().ours.mpc)
    du = np.array([300.0, 500.0])
    ref = curvature_reference(250.0)
    win = ref.sample_many(30.0 + 0.1 * np.arange(61))
    x = np.array([0.0, 0.0, 0.0, float(win[3, 0]) + 2.0, 0.0, float(win[5, 0])])
    b = MpcBounds(u_min=np.array([-2000.0, -20930.0]), u_max=np.array([12000.0, 20930.0]),
                  du_min=-du, du_max=du, slack_span=np.array([100.0, 466.0]))
    moves = {}
    for q in (0.0, 1e6):
        mpc = IncrementalMpc(hull, replace(base, q_u_error=q), du)
        moves[q] = mpc.solve(x, np.zeros(6), np.array([3000.0, 0.0]), win, b).delta_u[0]
    assert moves[1e6] < moves[0.0] - 1.0, moves


def test_current_aware_works_with_both_mpc_formulations(cfg):
    """current_aware with the pre-stabilised MPC as well as the plain one: 5 s of Test 2 with
    the true current fed in, no exception, every QP solved or flagged, moves within the rate
    limit (the combination used to raise a TypeError)."""
    from autopilot.control.params import load_controller_config
    from sitl.scenarios import run_scenario

    cc = load_controller_config()
    for prestabilise in (False, True):
        mpc = cc.ours.mpc.model_copy(update={"prestabilise": prestabilise})
        comp = cc.ours.composite.model_copy(update={"current_aware": True})
        ours = cc.ours.model_copy(update={"mpc": mpc, "composite": comp})
        res = run_scenario(cfg, "test2", "rdo-mpc", seed=1, duration_s=5.0,
                           controller_cfg=cc.model_copy(update={"ours": ours}),
                           current_feed="truth")
        assert len(res.log.t_s) == 50
        assert res.metrics["actuator_violations"] == {"magnitude": 0, "rate": 0}
        # every QP solved or flagged: each step reports its QP; a step whose QP was not solved
        # says so (qp_solved False, with the solver's status) and the count agrees
        statuses = res.log.status
        assert len(statuses) == 50 and all("qp_solved" in s for s in statuses)
        unsolved = [s for s in statuses if not s["qp_solved"]]
        assert all(s["qp_status"] != "solved" for s in unsolved), unsolved
        assert all(s["qp_status"] == "solved" for s in statuses if s["qp_solved"])
        assert res.metrics["qp"]["solves"] == 50
        assert res.metrics["qp"]["not_solved"] == len(unsolved)
        assert len(unsolved) <= 2, f"prestabilise={prestabilise}: {len(unsolved)} unsolved"


def _augmented(a: np.ndarray, b: np.ndarray, s) -> tuple[np.ndarray, ...]:
    """(Ã, B̃, Q̃, R) of ξ = [ΔX; Y] as IncrementalMpc._terminal_weight builds them."""
    at = np.zeros((9, 9))
    at[:6, :6], at[6:, :6], at[6:, 6:] = a, a[:3], np.eye(3)
    bt = np.zeros((9, 2))
    bt[:6], bt[6:] = b, b[:3]
    qt = np.zeros((9, 9))
    qt[6:, 6:] = np.diag(s.q_diag)
    return at, bt, qt, np.diag(s.r_diag)


# Operating points of the first solve (Test 2's first window): the current-aware model in a
# 0.5 m/s current from four directions, and the plain model at 3 m/s and 5 m/s. With the scipy
# of requirements.lock, scipy's DARE returns a non-stabilising solution (closed-loop eigenvalue
# 1.0 to 1e-14, entries 1e14–1e15) for the last three currents and at 3 m/s, and raises for the
# others.
_FIRST_SOLVES = [(5.0, (0.35, 0.35)), (5.0, (-0.5, 0.0)), (5.0, (0.0, 0.5)), (5.0, (0.5, 0.0)),
                 (3.0, None), (5.0, None)]


def test_the_incremental_models_dare_has_no_stabilising_solution(cfg):
    """ξ = [ΔX; Y] has three integrated outputs and two inputs: rank [Ã − I, B̃] = 8 < 9, an
    eigenvalue at 1 that no input moves, so there is no stabilising DARE solution for any
    model, and stabilising_dare says so instead of passing on what scipy returns."""
    from autopilot.control.mpc import stabilising_dare

    hull = HullParams.from_config(cfg.vessel)
    s = mpc_settings(load_controller_config().ours.mpc)
    for speed, cur in _FIRST_SOLVES:
        win = curvature_reference(250.0).sample_many(0.1 * np.arange(61))
        win[3] = speed
        _, a, b, _ = step_model(hull, s, np.array([0.0, 0.0, 0.0, speed, 0.0, 0.0]), win,
                                None, cur)
        at, bt, qt, rt = _augmented(a, b, s)
        assert np.linalg.matrix_rank(np.hstack([at - np.eye(9), 1e4 * bt])) == 8
        assert stabilising_dare(at, bt, qt, rt) is None, (speed, cur)


def test_first_terminal_weight_is_the_riccati_tail_from_q_not_a_non_stabilising_dare(cfg):
    """The first solve's terminal weight, with or without the current-aware model, is
    ``riccati_iterations`` Riccati steps from Q̃ (what the plain model always got, because
    scipy raised there): before the fix the current-aware model took scipy's non-stabilising
    DARE solution (entries ~4e14), which swamped the stage cost — full reverse thrust on the
    reference and 4 of 5 Test 2 seeds lost."""
    hull = HullParams.from_config(cfg.vessel)
    s = mpc_settings(load_controller_config().ours.mpc)
    for speed, cur in _FIRST_SOLVES:
        win = curvature_reference(250.0).sample_many(0.1 * np.arange(61))
        win[3] = speed
        x = np.array([0.0, 0.0, 0.0, speed, 0.0, 0.0])
        _, a, b, _ = step_model(hull, s, x, win, None, cur)
        for fast in (True, False):
            mpc = IncrementalMpc(hull, s, np.array([300.0, 500.0]))
            mpc.fast = fast
            p = mpc._terminal_weight(a, b).copy()
            ref = IncrementalMpc(hull, s, np.array([300.0, 500.0]))
            ref.fast = fast
            ref._p_term = ref._qt.copy()
            np.testing.assert_allclose(p, ref._terminal_weight(a, b), rtol=1e-12, atol=0.0)
            assert float(np.abs(p).max()) < 1e8, (speed, cur, float(np.abs(p).max()))


def test_current_aware_on_the_reference_moving_with_the_water_holds_test2(cfg, monkeypatch):
    """Started on the Test 2 reference at 5 m/s through the water (relative sway 0) in the
    seed-1 current (0.5 m/s) and 8 m/s wind, the current-aware rdo-mpc with the true current
    does not brake (it needs ~+3 kN to hold 5 m/s ground speed) and holds the track over 30 s.
    Before the fix (the non-stabilising terminal weight) it commanded τ_u = −2000 N within the
    first second and was 5 m off the track at 11 s, lost at 25 s."""
    import sitl.scenarios as scn

    class OnReference(Plant):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            uc, vc = current_in_body(self.environment.current_velocity_ned_m_s,
                                     self.state.psi_rad)
            self._u, self._v, self._r = 5.0 + uc, vc, 0.0

    monkeypatch.setattr(scn, "Plant", OnReference)
    monkeypatch.setattr(scn, "INITIAL_ERROR", (0.0, 0.0, 0.0))
    cc = load_controller_config()
    comp = cc.ours.composite.model_copy(update={"current_aware": True})
    ccfg = cc.model_copy(update={"ours": cc.ours.model_copy(update={"composite": comp})})
    res = scn.run_scenario(cfg, "test2", "rdo-mpc", seed=1, waves=False, duration_s=30.0,
                           current_feed="truth", controller_cfg=ccfg)
    assert not res.metrics["lost_track"]
    tau_u = np.array(res.log.demand)[:, 0]
    assert tau_u[:20].min() > -100.0, tau_u[:20].min()
    err = np.array(res.log.err)
    assert np.abs(err[:, 1]).max() < 2.5, np.abs(err[:, 1]).max()
    assert np.abs(err[:, 2]).max() < 0.3, np.abs(err[:, 2]).max()


def test_current_aware_increment_leaves_out_the_currents_own_change(cfg):
    """ΔX_k's relative velocities take both samples against the present current: a change of
    the current between two samples (the water moved, not the hull) does not enter ΔX_k's
    u_r, v_r (the model would extrapolate it as an acceleration); the rotation of the current
    in body axes with the heading does."""
    from autopilot.control.params import build_mpc_family
    from autopilot.messages import VesselState
    from sitl.scenarios import input_limits

    cc = load_controller_config()
    cs = cc.ours.model_copy(update={"composite": cc.ours.composite.model_copy(
        update={"current_aware": True})})
    hull = HullParams.from_config(cfg.vessel)
    ref = curvature_reference(250.0)
    r0 = ref.sample(20.0)

    def increments(cur1, psi1):
        ctrl = build_mpc_family("rdo-mpc", cs, hull, input_limits(cfg))
        for k, (cur, psi) in enumerate((((0.3, 0.4), r0.psi_rad), (cur1, psi1))):
            st = VesselState(t_s=20.0 + 0.1 * k, x_m=r0.x_m, y_m=r0.y_m, psi_rad=psi,
                             u_m_s=5.0, v_m_s=0.1, r_rad_s=0.0, current_n_m_s=cur[0],
                             current_e_m_s=cur[1])
            ctrl.step(st.t_s, st, ref, None)
        return ctrl._dx_used.copy()

    same = increments((0.3, 0.4), r0.psi_rad)
    moved = increments((0.32, 0.37), r0.psi_rad)  # the current changed, nothing else
    np.testing.assert_allclose(moved[3:5], same[3:5], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(same[3:5], 0.0, atol=1e-12)
    # a heading change rotates the (unchanged) current in body axes: that stays in ΔX_k
    turned = increments((0.3, 0.4), r0.psi_rad + 0.05)
    uc0, vc0 = current_in_body((0.3, 0.4), r0.psi_rad)
    uc1, vc1 = current_in_body((0.3, 0.4), r0.psi_rad + 0.05)
    np.testing.assert_allclose(turned[3:5], [-(uc1 - uc0), -(vc1 - vc0)], atol=1e-12)


def test_prestabilised_mpc_first_terminal_weight_is_not_a_non_stabilising_dare():
    """The pre-stabilised MPC's LQR (mpc_closed_loop._lqr) had the same unchecked DARE as the
    incremental MPC: on Test 1 scipy returned a non-stabilising P (~1e14) that swamped the QP
    (median J 7.0e8 without waves, seeds 1-5; 1.9e6 with the check)."""
    from autopilot.config import load_config
    from autopilot.control.params import build_mpc_family, load_controller_config
    from autopilot.messages import VesselState
    from autopilot.trajectory import initial_pose_from_error
    from autopilot.vessel import HullParams
    from sitl.scenarios import SCENARIOS, input_limits, reference_for

    cfg = load_config()
    cc = load_controller_config()
    ours = cc.ours.model_copy(update={"mpc": cc.ours.mpc.model_copy(
        update={"prestabilise": True})})
    hull = HullParams.from_config(cfg.vessel)
    ctrl = build_mpc_family("mpc", ours, hull, input_limits(cfg))
    ref = reference_for(SCENARIOS["test1"])
    x, y, psi = initial_pose_from_error(ref.sample(0.0), 5.0, 2.0, 0.0)
    st = VesselState(t_s=0.0, x_m=x, y_m=y, psi_rad=psi, u_m_s=0.0, v_m_s=0.0, r_rad_s=0.0)
    ctrl.step(0.0, st, ref, None)
    p = ctrl._mpc._p_term
    assert p is not None and np.all(np.isfinite(p))
    assert np.abs(p).max() < 1e8
