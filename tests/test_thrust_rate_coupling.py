"""The MPC's moves share the drives' thrust rate (``MpcSettings.thrust_rate_coupling``,
``mission_mpc.coupled_thrust_rates``): what it plans, the yaw-first allocation can deliver."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.control.mpc import MpcBounds
from autopilot.control.params import load_controller_config
from autopilot.guidance.config import load_guidance_config
from autopilot.mission_mpc import (
    build_mission_mpc,
    mission_input_limits,
    thrust_rate_coupling,
)
from autopilot.trajectory import Trajectory
from autopilot.vessel import HullParams

SPEED_M_S = 3.0


def _mpc(cfg, coupled: bool):
    g = load_guidance_config()
    g = g.model_copy(update={"mission_mpc": g.mission_mpc.model_copy(
        update={"coupled_thrust_rates": coupled})})
    ctrl = build_mission_mpc(load_controller_config(), g, HullParams.from_config(cfg.vessel),
                             mission_input_limits(cfg), cfg.thrusters.time_constant_s,
                             thrusters=cfg.thrusters)
    return ctrl._mpc


def _first_move(cfg, coupled: bool, u_prev: np.ndarray) -> np.ndarray:
    """The first move with the boat 30° off a 3 m/s reference heading, turning away at
    0.2 rad/s and faster (0.2 rad/s², the sway–yaw mode running off), and 1 m/s too fast:
    it wants the full yaw rate back and the surge down, both at once."""
    mpc = _mpc(cfg, coupled)
    npred, ts = mpc.s.horizon_np, mpc.s.period_s
    t = np.arange(0.0, 20.0, ts)
    z = np.zeros_like(t)
    ref = Trajectory(t, {"x_m": SPEED_M_S * t, "y_m": z, "psi_rad": z,
                         "u_m_s": np.full_like(t, SPEED_M_S), "v_m_s": z, "r_rad_s": z,
                         "u_dot_m_s2": z, "r_dot_rad_s2": z})
    window = ref.sample_many(ts * np.arange(npred + 1))
    x = np.array([0.0, 0.0, math.radians(30.0), SPEED_M_S + 1.0, 0.0, 0.2])
    dx = np.zeros(mpc.nx)
    dx[2], dx[5] = ts * 0.2, ts * 0.2  # ΔX_k: ψ_e growing at r, r at 0.2 rad/s²
    rate = np.array([cfg.limits.tau_u_rate_N_s * ts, 6800.0 * ts])  # the tracking rates
    bounds = MpcBounds(u_min=np.array([-9000.0, -20000.0]), u_max=np.array([12000.0, 20000.0]),
                       du_min=-rate, du_max=rate, slack_span=np.ones(2))
    sol = mpc.solve(x, dx, u_prev, window, bounds)
    assert sol.solved
    return sol.delta_u


def test_the_coupling_is_the_thrusters_rate_per_step(cfg):
    a, b = thrust_rate_coupling(cfg.thrusters, 0.1)
    dt_n = cfg.thrusters.thrust_rate_limit_N_s * 0.1
    assert a == pytest.approx(1.0 / (2.0 * dt_n))
    assert b == pytest.approx(1.0 / (cfg.thrusters.spacing_m * dt_n))
    # the full differential-thrust yaw rate (both thrusters' whole rate) is the whole budget
    assert b * cfg.thrusters.spacing_m * dt_n == pytest.approx(1.0)


def test_with_the_coupling_the_allocation_delivers_what_the_mpc_plans(cfg):
    """Without the coupling the MPC asks for the full yaw rate and a surge cut at once; the
    yaw-first allocation gives the yaw and leaves the surge (the brake starved, seed 4's
    overspeed in GUIDED). With it, the move fits the drives and is delivered."""
    u_prev = np.array([4000.0, 0.0])
    geom = ThrusterGeometry.from_config(cfg.thrusters)
    alloc = Allocator(geom)
    prev = alloc.allocate(0.0, *u_prev).command
    a, b = thrust_rate_coupling(cfg.thrusters, 0.1)
    results = {}
    for coupled in (False, True):
        du = _first_move(cfg, coupled, u_prev)
        # turn back, and brake if it can: with the coupling the yaw takes the whole budget and
        # the surge move is zero to the solver's rounding (+2e-12 N seen on an AMD EPYC host),
        # so "not ahead" is within 1e-6 N
        assert du[0] <= 1e-6 and du[1] < 0.0
        got = alloc.allocate(0.1, *(u_prev + du), prev=prev, dt_s=0.1)
        results[coupled] = (a * abs(du[0]) + b * abs(du[1]), got.tau_u_N - (u_prev + du)[0],
                            got.tau_r_Nm - (u_prev + du)[1])
    use_box, surge_miss_box, _ = results[False]
    use, surge_miss, yaw_miss = results[True]
    assert use_box > 1.2 and abs(surge_miss_box) > 100.0
    assert use <= 1.0 + 1e-6
    assert abs(surge_miss) < 1.0 and abs(yaw_miss) < 1.0


def test_the_compensations_step_leaves_the_mpc_less_of_the_rate(cfg):
    mpc = _mpc(cfg, True)
    u_prev = np.array([4000.0, 0.0])
    npred = mpc.s.horizon_np
    window = np.zeros((8, npred + 1))
    window[3] = SPEED_M_S
    x = np.array([0.0, 0.0, math.radians(30.0), SPEED_M_S + 1.0, 0.0, 0.0])
    rate = np.array([300.0, 680.0])
    a, b = mpc.s.thrust_rate_coupling
    for budget in (1.0, 0.5, 0.0):
        bounds = MpcBounds(u_min=np.array([-9000.0, -20000.0]),
                           u_max=np.array([12000.0, 20000.0]), du_min=-rate, du_max=rate,
                           slack_span=np.ones(2), coupled_rate_budget=budget)
        du = mpc.solve(x, np.zeros(mpc.nx), u_prev, window, bounds).delta_u
        assert a * abs(du[0]) + b * abs(du[1]) <= budget + 1e-6
    with pytest.raises(ValueError, match="coupled_rate_budget"):
        mpc.solve(x, np.zeros(mpc.nx), u_prev, window, dataclasses.replace(
            bounds, coupled_rate_budget=math.nan))


@pytest.mark.parametrize("bad", [(0.0, 1.0), (1.0, -1.0), (math.nan, 1.0), (1.0,)])
def test_mpc_settings_reject_a_bad_coupling(cfg, bad):
    s = _mpc(cfg, False).s
    with pytest.raises(ValueError, match="thrust_rate_coupling"):
        dataclasses.replace(s, thrust_rate_coupling=bad)


def test_the_coupling_needs_the_thrusters(cfg):
    g = load_guidance_config()
    g = g.model_copy(update={"mission_mpc": g.mission_mpc.model_copy(
        update={"coupled_thrust_rates": True})})
    with pytest.raises(ValueError, match="needs the thrusters"):
        build_mission_mpc(load_controller_config(), g, HullParams.from_config(cfg.vessel),
                          mission_input_limits(cfg), 0.3)
