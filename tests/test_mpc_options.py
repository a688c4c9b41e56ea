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
