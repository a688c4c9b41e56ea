"""The MPC whose prediction follows its own plan (autopilot/control/rti_mpc.py).

What it must do: its prediction of the outputs under a plan is the model's own run under
that plan (exactly at the nominal inputs, to second order near them), where the incremental
MPC's single linearisation drifts; it plans with the rest of the MPC unchanged; it carries its
plan over to the next step; bad settings are named."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.config import load_config
from autopilot.control import mpc_kernels
from autopilot.control.mpc import IncrementalMpc, MpcBounds, lag_coefficients
from autopilot.control.params import load_controller_config, mpc_settings
from autopilot.control.rti_mpc import (
    RtiMpc,
    block_counts,
    forecast_increments,
    rti_prediction_reference,
)
from autopilot.vessel import HullParams, nu_dot_decoupled

CFG = load_config()
HULL = HullParams.from_config(CFG.vessel)
TS = 0.1
LAG_S = CFG.thrusters.time_constant_s
DU = np.array([300.0, 680.0])  # per-step rate limits (N, N·m), the mission controller's


def _settings(prediction="rti", lag=True, **kw):
    s = mpc_settings(load_controller_config().ours.mpc, None)
    return dataclasses.replace(s, prediction=prediction,
                               actuator_lag_s=LAG_S if lag else 0.0, **kw)


def _hull_coef():
    h = HULL
    return np.array([h.m11, h.m22, h.m33, h.x_u_kg_s, h.x_uu_kg_m, h.y_v_kg_s, h.y_vv_kg_m,
                     h.y_r_kg_m_s, h.n_v_kg_m_s, h.n_r_kg_m2_s, h.n_rr_kg_m2])


def _turning_window(npred, u_d=3.0, r_d=0.05):
    """(8, N_p + 1) a reference at u_d turning at r_d, speeding up slightly."""
    ref = np.zeros((8, npred + 1))
    ref[3] = u_d + 0.005 * np.arange(npred + 1)
    ref[5] = r_d
    ref[2] = r_d * TS * np.arange(npred + 1)
    return ref


def _model_run(x0, tau_a0, inputs, ref, d, lagged, current=None):
    """The error state's run under ``inputs`` (N_p, 2), from vessel.py's hull and the error
    kinematics of Eqs. 19–22, with the drives' lag: an implementation apart from the kernel."""
    alpha, beta = lag_coefficients(TS, LAG_S) if lagged else (1.0, 1.0)
    x, ta = np.array(x0, dtype=float), np.array(tau_a0, dtype=float)
    out = [x.copy()]
    for i, u in enumerate(inputs):
        tau = (1 - beta) * ta + beta * u
        ud, vd, rd = ref[3, i], ref[4, i], ref[5, i]
        uc = vc = 0.0
        if current is not None:
            psi = ref[2, i] + x[2]
            uc = current[0] * math.cos(psi) + current[1] * math.sin(psi)
            vc = -current[0] * math.sin(psi) + current[1] * math.cos(psi)
        c, s = math.cos(x[2]), math.sin(x[2])
        xdot = np.array([x[3] + uc - ud * c - vd * s + x[5] * x[1],
                         x[4] + vc + ud * s - vd * c - x[5] * x[0],
                         x[5] - rd,
                         *nu_dot_decoupled(HULL, x[3:], np.array([tau[0], 0.0, tau[1]]))])
        x = x + TS * xdot + d
        ta = ta + alpha * (u - ta)
        out.append(x.copy())
    return np.array(out)


def _kernel_outputs(npred, nc, ny, nx):
    return [np.empty((npred, ny)), np.empty((ny * npred, 2 * nc)), np.empty(nx),
            np.empty((nx, 2 * nc)), np.empty((nx, nx)), np.empty((nx, 2)),
            np.empty((npred + 1, nx))]


@pytest.mark.parametrize("lagged", [True, False])
@pytest.mark.parametrize("use_current", [False, True])
def test_the_compiled_prediction_matches_its_reference(lagged, use_current):
    """The kernel (analytic Jacobians) against the plain version (central differences of the
    model) on an off-reference state in a turn with random nominal inputs, a disturbance and a
    forecast: every output to 1e-6 of its scale."""
    rng = np.random.default_rng(3)
    npred, blocks = 60, (1, 1, 1, 2, 4, 8, 13, 30)
    nblk = block_counts(blocks, npred)
    out = np.array([0, 1, 2, 5, 3])
    nx = 8 if lagged else 6
    alpha, beta = lag_coefficients(TS, LAG_S)
    args = (_hull_coef(), np.array([1.0, -2.0, 0.3, 2.8, 0.2, 0.05]),
            np.array([3000.0, 2000.0]), np.array([2950.0, 2030.0]), np.array([3200.0, 1500.0]),
            3200.0 + rng.normal(0, 300, (npred, 2)), rng.normal(0, 0.01, nx),
            rng.normal(0, 1e-3, (npred, 6)), _turning_window(npred), TS, alpha, beta, lagged,
            np.array([0.3, -0.2]), use_current, nblk, out)
    fast, ref = _kernel_outputs(npred, 8, 5, nx), _kernel_outputs(npred, 8, 5, nx)
    mpc_kernels.rti_prediction(*args, *fast)
    rti_prediction_reference(*args, *ref)
    names = ("y_free", "theta", "dxn_free", "phi", "a_last", "b_last", "run")
    for name, f, r in zip(names, fast, ref, strict=True):
        assert np.allclose(f, r, rtol=1e-6, atol=1e-6 * max(1.0, float(np.abs(r).max()))), name


@pytest.mark.parametrize("lagged", [True, False])
@pytest.mark.parametrize("current", [None, (0.4, -0.3)])
def test_the_prediction_at_the_nominal_plan_is_the_models_run(lagged, current):
    """With the nominal inputs equal to a plan (u_prev + the plan's block moves), the free
    response plus Θ × the plan is the model's run under that plan (an independent run, from
    vessel.py's hull), to rounding: the first-order terms cancel exactly there. The run
    includes the disturbance d the increment carries beyond the model's step (held)."""
    npred, blocks = 60, (1, 1, 1, 2, 4, 8, 13, 30)
    nblk = block_counts(blocks, npred)
    out = np.array([0, 1, 2, 5])
    nx = 8 if lagged else 6
    alpha, beta = lag_coefficients(TS, LAG_S) if lagged else (1.0, 1.0)
    x0 = np.array([2.0, -3.0, 0.25, 2.6, 0.3, -0.04])
    tau_a0, tau_a_prev = np.array([4000.0, -3000.0]), np.array([3900.0, -2800.0])
    u_prev = np.array([4200.0, -3500.0])
    plan = np.array([[200, 500], [150, 300], [-100, 400], [50, -200], [20, -80], [-10, 30],
                     [5, 10], [0, -5]], dtype=float)
    inputs = u_prev + nblk @ plan
    ref = _turning_window(npred)
    d_true = np.array([0.001, -0.002, 0.0005, 0.004, -0.01, 0.002])
    # the increment the controller would pass: the model's step from x0 under the last
    # period's input, plus d
    tau_back = (1 - beta) * tau_a_prev + beta * u_prev if lagged else u_prev
    step = _model_run(x0, tau_back, [tau_back], ref, np.zeros(6), False, current)[1] - x0
    dx0 = np.concatenate([step + d_true, tau_a0 - tau_a_prev]) if lagged else step + d_true
    o = _kernel_outputs(npred, 8, 4, nx)
    mpc_kernels.rti_prediction(
        _hull_coef(), x0, tau_a0, tau_a_prev, u_prev, inputs, dx0, np.zeros((npred, 6)), ref,
        TS, alpha, beta, lagged, np.array(current or (0.0, 0.0)), current is not None, nblk,
        out, *o)
    y_free, theta, run = o[0], o[1], o[6]
    predicted = y_free + (theta @ plan.ravel()).reshape(npred, 4)
    truth = _model_run(x0, tau_a0 if lagged else u_prev, inputs, ref, d_true, lagged, current)
    assert np.allclose(run[:, :6], truth, atol=1e-9)
    assert np.allclose(predicted, truth[1:][:, out], atol=1e-7)
    # the prediction is the run's, 6 s ahead through the turn (the check has teeth)
    assert abs(truth[-1, 2] - x0[2]) > 0.05


def test_near_its_nominal_plan_the_prediction_beats_one_linearisation_about_the_reference():
    """Off the reference at 3 m/s, where the sway–yaw mode is unstable, under a plan 10 % of
    the move range away from the nominal one: the RTI prediction's heading 6 s ahead is the
    model's to a small fraction of the incremental MPC's error (one (A, B) about the reference,
    the paper's), measured on the same plan from the same state."""
    npred, blocks = 60, (1, 1, 1, 2, 4, 8, 13, 30)
    nblk = block_counts(blocks, npred)
    out = np.array([0, 1, 2])
    x0 = np.array([1.0, 4.0, 0.35, 2.9, 0.4, 0.06])
    u_prev = np.array([4000.0, 8000.0])
    plan = np.array([[-300, -680]] * 3 + [[-100, -300]] * 5, dtype=float)
    inputs = u_prev + nblk @ plan
    nominal = u_prev + nblk @ (0.9 * plan)
    ref = _turning_window(npred, r_d=0.0)
    truth = _model_run(x0, u_prev, inputs, ref, np.zeros(6), False)
    # ΔX_k as the model's step from x0 under U(k−1) (the model-based increments)
    step = _model_run(x0, u_prev, [u_prev], ref, np.zeros(6), False)[1] - x0
    o = _kernel_outputs(npred, 8, 3, 6)
    mpc_kernels.rti_prediction(_hull_coef(), x0, np.zeros(2), np.zeros(2), u_prev, nominal,
                               step, np.zeros((npred, 6)), ref, TS, 1.0, 1.0, False,
                               np.zeros(2), False, nblk, out, *o)
    rti = o[0] + (o[1] @ plan.ravel()).reshape(npred, 3)
    inc = IncrementalMpc(HULL, _settings("incremental", lag=False), DU)
    _, a, b, dc = inc._step_model_fast(x0, ref, None)
    y_free, theta, _, _ = inc._prediction(a, b, step, x0[inc._out], dc)
    incremental = (y_free + (theta @ plan.ravel()).reshape(npred, inc._ny))[:, :3]
    err_rti = abs(rti[-1, 2] - truth[-1, 2])
    err_inc = abs(incremental[-1, 2] - truth[-1, 2])
    assert err_inc > math.radians(5.0)  # the single linearisation is far off 6 s ahead
    assert err_rti < 0.05 * err_inc, (math.degrees(err_rti), math.degrees(err_inc))


def test_the_mpc_carries_its_plan_to_the_next_step_as_its_nominal_inputs():
    """The first step linearises along U(k−1) held; each later one along the last plan
    shifted by one period (the last input held), whatever the QP then chooses."""
    mpc = RtiMpc(HULL, _settings(), DU)
    bounds = MpcBounds(u_min=np.array([-2000.0, -20000.0]), u_max=np.array([12000.0, 20000.0]),
                       du_min=-DU, du_max=DU, slack_span=np.array([100.0, 466.0]))
    x = np.array([0.5, 2.0, 0.1, 2.9, 0.1, 0.0])
    u_prev = np.array([4000.0, 0.0])
    ref = _turning_window(mpc.s.horizon_np, r_d=0.02)
    sol = mpc.solve(x, np.zeros(8), u_prev, ref, bounds)
    assert sol.solved
    assert np.allclose(mpc._step_args[1], np.repeat(u_prev[None], 60, axis=0))
    planned = u_prev + block_counts(mpc.s.move_blocks, 60) @ sol.plan
    assert np.abs(sol.plan).max() > 10.0  # the plan moves (the shift is visible)
    u_next = sol.u_mpc
    mpc.solve(x, np.concatenate([np.zeros(6), [1.0, 1.0]]), u_next, ref, bounds)
    nominal = mpc._step_args[1]
    assert np.allclose(nominal[:-1], planned[1:]) and np.allclose(nominal[-1], planned[-1])
    assert mpc.last_run is not None and mpc.last_run.shape == (61, 8)


def test_a_forecast_enters_the_run_as_the_velocity_it_adds():
    """A disturbance acceleration rising by c per step adds c N² T_s / 2 of velocity over N
    periods (its change since now, each period's mean), in the rows it acts on only; and the
    MPC's run from rest under a surge forecast gains about that much surge speed (the hull's
    damping at low speed takes a little)."""
    c = np.array([0.0, 0.0, 0.0, 1e-3, 0.0, 0.0])
    extra = forecast_increments(np.tile(c, (60, 1)), TS, 60)
    assert extra.shape == (60, 6)
    assert np.allclose(extra.sum(axis=0), c * 60**2 * TS / 2, rtol=1e-12, atol=1e-15)
    assert np.all(extra[:, [0, 1, 2, 4, 5]] == 0.0) and np.all(np.diff(extra[:, 3]) > 0)
    mpc = RtiMpc(HULL, _settings(lag=False), DU)
    bounds = MpcBounds(u_min=-DU * 40, u_max=DU * 40, du_min=-DU, du_max=DU,
                       slack_span=np.ones(2))
    x, ref = np.zeros(6), _turning_window(60, u_d=0.0, r_d=0.0)
    runs = []
    for trend in (None, np.tile(c, (60, 1))):
        mpc._u_nom = None
        mpc.solve(x, np.zeros(6), np.zeros(2), ref, bounds, d_accel_rate=trend)
        runs.append(mpc.last_run.copy())
    du = runs[1][-1, 3] - runs[0][-1, 3]
    assert 0.8 * 0.18 < du <= 0.18, du  # c N² T_s / 2 = 0.18 m/s


def test_bad_settings_and_inputs_are_named():
    with pytest.raises(ValueError, match="prediction must be 'incremental' or 'rti'"):
        _settings("nonlinear")
    with pytest.raises(ValueError, match="prediction 'rti' is not supported with prestabilise"):
        _settings("rti", lag=False, prestabilise=True)
    mpc = RtiMpc(HULL, _settings(), DU)
    bounds = MpcBounds(u_min=-DU * 10, u_max=DU * 10, du_min=-DU, du_max=DU,
                       slack_span=np.ones(2))
    ref = _turning_window(60)
    x = np.array([0.0, 0.0, 0.0, 3.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"dx must be \(8,\)"):
        mpc.solve(x, np.zeros(6), np.zeros(2), ref, bounds)
    with pytest.raises(ValueError, match=r"d_accel_rate must be a finite \(60, 6\) array"):
        mpc.solve(x, np.zeros(8), np.zeros(2), ref, bounds, d_accel_rate=np.zeros((59, 6)))
    with pytest.raises(ValueError, match=r"d_accel_rate must be a finite \(60, 6\) array"):
        mpc.solve(x, np.zeros(8), np.zeros(2), ref, bounds,
                  d_accel_rate=np.full((60, 6), np.nan))


def test_the_mission_config_chooses_the_prediction_and_rejects_unknown_ones(tmp_path):
    """config/guidance.yaml ``mission_mpc.prediction`` builds the mission controller's MPC
    with that prediction; anything but the two names is an error that lists them."""
    from autopilot.allocation import Allocator, ThrusterGeometry
    from autopilot.config import ConfigError
    from autopilot.guidance.config import load_guidance_config
    from autopilot.mission_mpc import build_mission_mpc, mission_input_limits
    from explorer_config import default_path

    text = default_path("guidance.yaml").read_text()
    assert "\n  prediction: incremental\n" in text
    g = load_guidance_config()
    limits = mission_input_limits(CFG, Allocator(ThrusterGeometry.from_config(CFG.thrusters)))
    for name, cls in (("incremental", IncrementalMpc), ("rti", RtiMpc)):
        gc = g.model_copy(update={"mission_mpc": g.mission_mpc.model_copy(
            update={"prediction": name})})
        ctl = build_mission_mpc(load_controller_config(), gc, HULL, limits, LAG_S,
                                thrusters=CFG.thrusters)
        assert type(ctl._mpc) is cls
    bad = tmp_path / "guidance.yaml"
    bad.write_text(text.replace("\n  prediction: incremental\n", "\n  prediction: nmpc\n"))
    with pytest.raises(ConfigError, match="prediction") as exc:
        load_guidance_config(bad)
    assert "incremental" in str(exc.value) and "rti" in str(exc.value)


_BUILD_AND_RUN = """
import numpy as np
from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.config import load_config
from autopilot.control import mpc_kernels
from autopilot.control.params import load_controller_config
from autopilot.guidance.config import load_guidance_config
from autopilot.messages import VesselState
from autopilot.mission_mpc import build_mission_mpc, mission_input_limits
from autopilot.trajectory import Trajectory
from autopilot.vessel import HullParams

cfg = load_config()
g = load_guidance_config()
g = g.model_copy(update={"mission_mpc": g.mission_mpc.model_copy(update={"prediction": "rti"})})
limits = mission_input_limits(cfg, Allocator(ThrusterGeometry.from_config(cfg.thrusters)))
before = len(mpc_kernels.rti_prediction.signatures)
ctl = build_mission_mpc(load_controller_config(), g, HullParams.from_config(cfg.vessel), limits,
                        cfg.thrusters.time_constant_s, thrusters=cfg.thrusters)
built = len(mpc_kernels.rti_prediction.signatures)
t = np.arange(0.0, 30.0, 0.1)
u_d = np.minimum(0.3 * t, 2.0)
z = np.zeros_like(t)
ref = Trajectory(t, {"x_m": np.concatenate([[0.0], np.cumsum(u_d[:-1] * 0.1)]), "y_m": z,
                     "psi_rad": z, "u_m_s": u_d, "v_m_s": z, "r_rad_s": z,
                     "u_dot_m_s2": np.gradient(u_d, 0.1), "r_dot_rad_s2": z}, "straight")
applied, solved = None, 0
for k in range(20):
    out = ctl.step(0.1 * k, VesselState(t_s=0.1 * k, x_m=0.0, y_m=0.0, psi_rad=0.0, u_m_s=0.0,
                                        v_m_s=0.0, r_rad_s=0.0), ref, applied)
    applied, solved = out.demand, solved + bool(out.status["qp_solved"])
print(type(ctl._mpc).__name__, before, built, len(mpc_kernels.rti_prediction.signatures),
      solved, applied.tau_u_N)
"""


def test_the_controller_with_this_prediction_compiles_it_when_built_and_runs_its_periods():
    """Built with ``prediction: rti`` the mission controller's RDO-MPC runs the RTI kernel in
    its constructor (``_warm_up``), so that its control periods compile nothing (in a fresh
    process: no kernel is there before the build); on a straight reference from a standing
    start its steps solve and push the boat ahead."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", _BUILD_AND_RUN], capture_output=True,
                         text=True, timeout=300, check=True)
    name, before, built, after, solved, tau_u = res.stdout.split()
    assert name == "RtiMpc"
    assert (int(before), int(built), int(after)) == (0, 1, 1)
    assert int(solved) == 20 and float(tau_u) > 500.0
