"""The mission MPC's two options against the calm-water heading swing (docs/guidance.md, "The
calm-water swing"): the drives' lag inside the prediction (autopilot/control/mpc.py,
lag_augment) and model-based increments (autopilot/control/rdo_mpc.py, CompositeSettings)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from autopilot.control.base import tracking_error
from autopilot.control.mpc import (
    IncrementalMpc,
    MpcBounds,
    lag_augment,
    lag_coefficients,
)
from autopilot.control.params import build_mpc_family, load_controller_config, mpc_settings
from autopilot.control.rdo_mpc import CompositeSettings
from autopilot.guidance.config import load_guidance_config
from autopilot.messages import VesselState, WrenchDemand
from autopilot.mission_mpc import (
    build_mission_mpc,
    mission_controller_set,
    mission_input_limits,
    mission_tracking_rates,
)
from autopilot.trajectory import Trajectory
from autopilot.vessel import HullParams, eta_dot, nu_dot_decoupled


@pytest.fixture(scope="module")
def hull(cfg) -> HullParams:
    return HullParams.from_config(cfg.vessel)


def _lag_step(tau0: np.ndarray, cmd: np.ndarray, lag_s: float, period_s: float, n: int = 2000):
    """The first-order lag over one period, integrated finely: (end value, mean)."""
    h = period_s / n
    tau, acc = tau0.astype(float).copy(), np.zeros_like(tau0, dtype=float)
    for _ in range(n):
        mid = tau + 0.5 * h / lag_s * (cmd - tau)
        acc += mid * h
        tau = tau + h / lag_s * (cmd - mid)
    return tau, acc / period_s


def test_lag_coefficients_match_the_lag_over_a_period():
    """α moves the delivered value's end point, β its mean over the period (input held): both
    match a fine integration of τ̇ = (U − τ)/T to 1e-6."""
    for lag_s in (0.05, 0.3, 1.0):
        alpha, beta = lag_coefficients(0.1, lag_s)
        end, mean = _lag_step(np.array([0.0]), np.array([1.0]), lag_s, 0.1)
        assert end[0] == pytest.approx(alpha, abs=1e-6)
        assert mean[0] == pytest.approx(beta, abs=1e-6)
    assert lag_coefficients(0.1, 0.0) == (1.0, 1.0)  # no lag: the input acts at once


def test_lag_augmented_model_predicts_the_response_to_a_command_step():
    """On a linear hull (ẋ = A_c x + B_c τ_a, τ_a lagging the command by 0.3 s), after a command
    step the lag-aware increments (lag_augment) predict the next 20 increments of X within a
    tenth of the error of the instant-input model, which believes the step acts at once."""
    rng = np.random.default_rng(3)
    ac = -0.3 * np.eye(6) + 0.05 * rng.standard_normal((6, 6))
    bc = 0.01 * rng.standard_normal((6, 2))
    ts, lag = 0.1, 0.3
    a, b = np.eye(6) + ts * ac, ts * bc
    a2, b2, _ = lag_augment(a, b, np.zeros((1, 6)), ts, lag)
    # truth, finely: settled at U = 0, command step to U = (1, −1) at k = 0
    x, tau = np.zeros(6), np.zeros(2)
    u = np.array([1.0, -1.0])
    xs, taus = [x.copy()], [tau.copy()]
    h = ts / 200
    for _ in range(20):
        for _ in range(200):
            tau = tau + h / lag * (u - tau)
            x = x + h * (ac @ x + bc @ tau)
        xs.append(x.copy())
        taus.append(tau.copy())
    dx_true = np.diff(np.array(xs), axis=0)
    # predictions from the settled state: ΔX_0 = 0, Δτ_a = 0, ΔU_0 = u, then ΔU = 0
    lagged, instant = np.zeros(8), np.zeros(6)
    pl, pi = [], []
    for k in range(20):
        du = u if k == 0 else np.zeros(2)
        lagged = a2 @ lagged + b2 @ du
        instant = a @ instant + b @ du
        pl.append(lagged[:6])
        pi.append(instant)
    err_lag = float(np.abs(np.array(pl) - dx_true).max())
    err_inst = float(np.abs(np.array(pi) - dx_true).max())
    assert err_lag < 0.1 * err_inst, (err_lag, err_inst)


def _line_run(hull, cfg, *, lag_model: bool, model_increments: bool, seed: int = 1,
              delay_steps: int = 3, noise_v_m_s: float = 0.037, duration_s: float = 60.0):
    """The mission RDO-MPC holding a straight line at 3 m/s on the controller's own hull model
    (Euler at 10 ms) whose wrench lags the command by the drives' 0.3 s, fed a state 0.3 s old
    with white noise of the navigation filter's size on v (0.037 m/s). Starts 2 m off the
    line, 0.1 rad off its heading. Returns (RMS y_e, max |ψ_e|) over the second half."""
    lag_s = cfg.thrusters.time_constant_s
    gcfg = load_guidance_config()
    cs = mission_controller_set(load_controller_config(), gcfg)
    ctrl = build_mpc_family(
        "rdo-mpc", cs, hull, mission_input_limits(cfg),
        actuator_lag_s=lag_s if lag_model else 0.0, model_increments=model_increments,
        increment_residual_time_constant_s=gcfg.mission_mpc.increment_residual_time_constant_s)
    speed = 3.0
    t = np.arange(0.0, duration_s + 20.0, 0.1)
    z = np.zeros_like(t)
    ref = Trajectory(t, {"x_m": speed * t, "y_m": z, "psi_rad": z, "u_m_s": speed + z,
                         "v_m_s": z, "r_rad_s": z, "u_dot_m_s2": z, "r_dot_rad_s2": z})
    trim = hull.x_u_kg_s * speed + hull.x_uu_kg_m * speed**2
    eta, nu = np.array([0.0, 2.0, 0.1]), np.array([speed, 0.0, 0.0])
    tau_a = np.array([trim, 0.0, 0.0])
    prev = WrenchDemand(0.0, trim, 0.0)
    rng = np.random.default_rng(seed)
    hist, errs = [], []
    for k in range(round(duration_s / 0.1)):
        ts = 0.1 * k
        hist.append((eta.copy(), nu.copy()))
        e_old, n_old = hist[max(0, len(hist) - 1 - delay_steps)]
        n_fed = n_old + np.array([0.0, noise_v_m_s * rng.standard_normal(), 0.0])
        d = ctrl.step(ts, VesselState.from_arrays(ts, e_old, n_fed), ref, prev).demand
        prev = WrenchDemand(ts, d.tau_u_N, d.tau_r_Nm)
        cmd = np.array([d.tau_u_N, 0.0, d.tau_r_Nm])
        for _ in range(10):
            tau_a = tau_a + 0.01 / lag_s * (cmd - tau_a)
            nu = nu + 0.01 * nu_dot_decoupled(hull, nu, tau_a)
            eta = eta + 0.01 * eta_dot(eta, nu)
        errs.append(tracking_error(VesselState.from_arrays(ts, eta, nu), ref.sample(ts + 0.1)))
    e = np.array(errs)[len(errs) // 2:]
    return float(np.sqrt(np.mean(e[:, 1] ** 2))), float(np.abs(e[:, 2]).max())


def test_noise_and_delay_need_both_the_lag_model_and_model_increments(hull, cfg):
    """With noise on v and 0.3 s of delay (above), the MPC with both options holds the line
    within 0.5 m RMS and 0.1 rad (measured 0.074 m, 0.020 rad; seeds 2, 3: 0.090, 0.075 m);
    with either off it swings and loses the line, beyond 5 m RMS (measured: model increments
    alone 66 m, the lag alone 58 m, neither 55 m; seeds 2 and 3 alike). With the lag only in
    the increments' input and not in the prediction (lag_augment's states inert) it loses the
    line too (67, 59, 67 m), so both halves of the lag are tested here."""
    both = _line_run(hull, cfg, lag_model=True, model_increments=True)
    assert both[0] < 0.5 and both[1] < 0.1, both
    for lag_model, incr in ((False, True), (True, False)):
        rms, _ = _line_run(hull, cfg, lag_model=lag_model, model_increments=incr)
        assert rms > 5.0, (lag_model, incr, rms)


def test_without_noise_or_delay_both_hold_the_line(hull, cfg):
    """The options change nothing that was right: without noise or delay, both on and both
    off hold the line within 0.1 m RMS (measured 0.021 m either way)."""
    for on in (False, True):
        rms, psi = _line_run(hull, cfg, lag_model=on, model_increments=on, delay_steps=0,
                             noise_v_m_s=0.0)
        assert rms < 0.1 and psi < 0.05, (on, rms, psi)


def test_build_mission_mpc_takes_the_lag_from_the_thrusters(hull, cfg):
    """``mission_mpc.model_actuator_lag`` on: the MPC's prediction carries the drives' lag
    (``thrusters.time_constant_s``) as two more incremental states; off: the paper's six."""
    gcfg = load_guidance_config()
    lim = mission_input_limits(cfg)
    ctrl = build_mission_mpc(load_controller_config(), gcfg, hull, lim,
                             cfg.thrusters.time_constant_s,
                             thrusters=cfg.thrusters)
    assert ctrl._mpc.s.actuator_lag_s == cfg.thrusters.time_constant_s
    assert ctrl._mpc.nx == 8
    assert ctrl.cs.model_increments
    off = gcfg.model_copy(update={"mission_mpc": gcfg.mission_mpc.model_copy(
        update={"model_actuator_lag": False, "model_increments": False})})
    ctrl = build_mission_mpc(load_controller_config(), off, hull, lim, 0.3, thrusters=cfg.thrusters)
    assert ctrl._mpc.s.actuator_lag_s == 0.0 and ctrl._mpc.nx == 6
    assert not ctrl.cs.model_increments


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf, 11.0])
def test_mpc_settings_reject_a_bad_lag(bad):
    s = mpc_settings(load_controller_config().ours.mpc)
    with pytest.raises(ValueError, match="actuator_lag_s must be a number of seconds"):
        dataclasses.replace(s, actuator_lag_s=bad)


def test_mpc_settings_reject_the_lag_with_the_prestabilised_prediction():
    s = mpc_settings(load_controller_config().ours.mpc)
    with pytest.raises(ValueError, match="not supported with prestabilise"):
        dataclasses.replace(s, actuator_lag_s=0.3, prestabilise=True)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan])
def test_composite_settings_reject_a_bad_residual_time_constant(bad):
    with pytest.raises(ValueError, match="increment_residual_time_constant_s"):
        CompositeSettings(compensation=False, reconstruction="none", u_safe=(0.0, 0.0),
                          comp_rate_fraction=0.0, comp_max_fraction=0.0, rate_aware=False,
                          project_total=False, residual_filter_time_constant_s=0.0,
                          model_increments=True, increment_residual_time_constant_s=bad)


@pytest.mark.parametrize("bad", [-0.5, math.nan, math.inf])
def test_composite_settings_reject_a_bad_speed_threshold(bad):
    with pytest.raises(ValueError, match="tracking_options_min_speed_m_s must be a finite"):
        CompositeSettings(compensation=False, reconstruction="none", u_safe=(0.0, 0.0),
                          comp_rate_fraction=0.0, comp_max_fraction=0.0, rate_aware=False,
                          project_total=False, residual_filter_time_constant_s=0.0,
                          tracking_options_min_speed_m_s=bad)


@pytest.mark.parametrize(("key", "value"), [("tracking_options_min_speed_m_s", -1.0),
                                            ("increment_residual_time_constant_s", 0.0),
                                            ("model_increments", "yes"),
                                            ("tau_r_rate_Nm_s", 0.0), ("tau_r_rate_Nm_s", -5e3),
                                            ("tau_r_rate_Nm_s", "fast"),
                                            ("tau_r_rate_Nm_s", float("inf")),
                                            ("tau_u_rate_N_s", -1.0), ("tau_u_rate_N_s", 2e6),
                                            ("coupled_thrust_rates", "sometimes")])
def test_guidance_config_rejects_bad_mission_mpc_options(tmp_path, key, value):
    """An out-of-range or mistyped option is an error that names the key."""
    from autopilot.config import ConfigError
    from explorer_config import default_path

    d = yaml.safe_load(open(default_path("guidance.yaml")).read())
    d["mission_mpc"][key] = value
    p = tmp_path / "guidance.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError, match=key):
        load_guidance_config(p)


def test_mission_mpc_rate_limits_replace_table_2s_in_the_mission_controller_only(hull, cfg):
    """``mission_mpc.tau_u_rate_N_s`` / ``tau_r_rate_Nm_s``: set, the mission controller's MPC
    plans with them while tracking (its per-period move bound is rate × T_s); null, with
    Table 2's. Holding a point, the box and the limits guidance plans from are not touched,
    and the lockstep scenarios' limits (``mission_input_limits``) stay Table 2's."""
    gcfg = load_guidance_config()
    lim = mission_input_limits(cfg)
    assert (lim.tau_u_rate_N_s, lim.tau_r_rate_Nm_s) == (cfg.limits.tau_u_rate_N_s,
                                                         cfg.limits.tau_r_rate_Nm_s)
    null = gcfg.model_copy(update={"mission_mpc": gcfg.mission_mpc.model_copy(
        update={"tau_u_rate_N_s": None, "tau_r_rate_Nm_s": None})})
    assert mission_tracking_rates(lim, null) == (lim.tau_u_rate_N_s, lim.tau_r_rate_Nm_s)
    ctrl = build_mission_mpc(load_controller_config(), null, hull, lim, 0.3,
                             thrusters=cfg.thrusters)
    ts = ctrl.period_s
    table2 = [lim.tau_u_rate_N_s * ts, lim.tau_r_rate_Nm_s * ts]
    assert ctrl._du_track.tolist() == pytest.approx(table2)
    assert ctrl._du_hold.tolist() == pytest.approx(table2)
    both = gcfg.model_copy(update={"mission_mpc": gcfg.mission_mpc.model_copy(
        update={"tau_u_rate_N_s": 7000.0, "tau_r_rate_Nm_s": 9000.0})})
    assert mission_tracking_rates(lim, both) == (7000.0, 9000.0)
    ctrl = build_mission_mpc(load_controller_config(), both, hull, lim, 0.3,
                             thrusters=cfg.thrusters)
    # the box is the limits' own
    assert ctrl._u_min.tolist() == [lim.tau_u_min_N, -lim.tau_r_max_Nm]
    assert ctrl._u_max.tolist() == [lim.tau_u_max_N, lim.tau_r_max_Nm]
    assert ctrl._du_track.tolist() == pytest.approx([7000.0 * ts, 9000.0 * ts])
    assert ctrl._du_hold.tolist() == pytest.approx(table2)  # holding a point: Table 2's
    one = gcfg.model_copy(update={"mission_mpc": gcfg.mission_mpc.model_copy(
        update={"tau_u_rate_N_s": None, "tau_r_rate_Nm_s": 9000.0})})
    assert mission_tracking_rates(lim, one) == (lim.tau_u_rate_N_s, 9000.0)


def test_the_drives_yaw_rate_only_while_tracking(hull, cfg):
    """The mission MPC plans with ``mission_mpc.tau_r_rate_Nm_s`` (the drives' 6.8 kN·m/s)
    only while the reference moves at ≥ ``tracking_options_min_speed_m_s``: holding a point it
    demands exactly what it demands with Table 2's rates (LOITER measured slightly worse with
    the faster rate, docs/guidance.md); at 3 m/s it moves τ_r by more than Table 2's 500 N·m
    per period and never by more than 680."""
    gcfg = load_guidance_config()
    mm = gcfg.mission_mpc
    assert mm.tau_r_rate_Nm_s == 6800.0 and mm.tau_u_rate_N_s is None
    t2 = gcfg.model_copy(update={"mission_mpc": mm.model_copy(
        update={"tau_r_rate_Nm_s": None})})
    lim = mission_input_limits(cfg)
    lag = cfg.thrusters.time_constant_s
    ts = 0.1
    for speed in (0.0, 3.0):
        a, _fa = _demands(build_mission_mpc(load_controller_config(), gcfg, hull, lim, lag,
                                            thrusters=cfg.thrusters),
                          speed)
        b, _fb = _demands(build_mission_mpc(load_controller_config(), t2, hull, lim, lag,
                                            thrusters=cfg.thrusters),
                          speed)
        da, db = np.abs(np.diff(a[:, 1])).max(), np.abs(np.diff(b[:, 1])).max()
        assert db <= lim.tau_r_rate_Nm_s * ts + 1e-6
        if speed == 0.0:
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
        else:
            assert lim.tau_r_rate_Nm_s * ts + 1.0 < da <= 6800.0 * ts + 1e-6, (da, db)


def test_composite_settings_reject_bad_tracking_rates():
    for bad in ((0.0, 6800.0), (3000.0, -1.0), (3000.0, math.inf), (3000.0,), "fast",
                (True, 6800.0)):
        with pytest.raises(ValueError, match="tracking_rate_limits must be None or two"):
            CompositeSettings(compensation=False, reconstruction="none", u_safe=(0.0, 0.0),
                              comp_rate_fraction=0.0, comp_max_fraction=0.0, rate_aware=False,
                              project_total=False, residual_filter_time_constant_s=0.0,
                              tracking_rate_limits=bad)


def test_solve_names_the_increment_it_needs(hull):
    """With the lag the MPC needs ΔX_k and the delivered input's increment (8 values): a
    6-vector is an error that says so."""
    s = dataclasses.replace(mpc_settings(load_controller_config().ours.mpc), actuator_lag_s=0.3)
    m = IncrementalMpc(hull, s, np.array([300.0, 500.0]))
    window = np.zeros((8, s.horizon_np + 1))
    window[3] = 3.0
    bounds = MpcBounds(u_min=np.array([-2000.0, -20000.0]), u_max=np.array([12000.0, 20000.0]),
                       du_min=np.array([-300.0, -500.0]), du_max=np.array([300.0, 500.0]),
                       slack_span=(1000.0, 1000.0))
    x = np.array([0.0, 0.0, 0.0, 3.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"dx must be \(8,\).*delivered input"):
        m.solve(x, np.zeros(6), np.zeros(2), window, bounds)
    sol = m.solve(x, np.zeros(8), np.zeros(2), window, bounds)
    assert sol.solved


def test_guidance_config_requires_the_mission_mpc_options(tmp_path):
    """The keys are required, like every other: a guidance.yaml without one is an error that
    names it."""
    from autopilot.config import ConfigError
    from explorer_config import default_path

    d = yaml.safe_load(open(default_path("guidance.yaml")).read())
    del d["mission_mpc"]["model_actuator_lag"]
    p = tmp_path / "guidance.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(ConfigError, match="model_actuator_lag"):
        load_guidance_config(p)


def _demands(ctrl, speed_m_s: float, steps: int = 30) -> tuple[np.ndarray, list[bool]]:
    """Demands of ``ctrl`` fed a fixed noisy sequence of states near a reference moving north
    at ``speed_m_s`` (0: holding a point), and its status' ``tracking_options`` flags."""
    t = np.arange(0.0, 20.0, 0.1)
    z = np.zeros_like(t)
    ref = Trajectory(t, {"x_m": speed_m_s * t, "y_m": z, "psi_rad": z, "u_m_s": speed_m_s + z,
                         "v_m_s": z, "r_rad_s": z, "u_dot_m_s2": z, "r_dot_rad_s2": z})
    rng = np.random.default_rng(7)
    prev, out, flags = WrenchDemand(0.0, 0.0, 0.0), [], []
    for k in range(steps):
        ts = 0.1 * k
        st = VesselState(ts, speed_m_s * ts + 0.5 * rng.standard_normal(),
                         1.0 + 0.5 * rng.standard_normal(), 0.05 * rng.standard_normal(),
                         speed_m_s + 0.03 * rng.standard_normal(), 0.037 * rng.standard_normal(),
                         0.005 * rng.standard_normal())
        o = ctrl.step(ts, st, ref, prev)
        prev = WrenchDemand(ts, o.demand.tau_u_N, o.demand.tau_r_Nm)
        out.append((o.demand.tau_u_N, o.demand.tau_r_Nm))
        flags.append(o.status["tracking_options"])
    return np.array(out), flags


def test_below_the_speed_threshold_the_mpc_is_the_papers(hull, cfg):
    """Holding a point (u_d = 0 < ``tracking_options_min_speed_m_s``) the mission MPC with both
    options demands exactly what it demands without them (station keeping keeps the paper's
    increments and instant-input prediction; LOITER in the default sea needs them); at 3 m/s
    the two differ."""
    gcfg = load_guidance_config()
    assert gcfg.mission_mpc.tracking_options_min_speed_m_s == 1.0
    off = gcfg.model_copy(update={"mission_mpc": gcfg.mission_mpc.model_copy(
        update={"model_actuator_lag": False, "model_increments": False})})
    lim = mission_input_limits(cfg)
    lag = cfg.thrusters.time_constant_s

    def pair(speed):
        a, fa = _demands(build_mission_mpc(load_controller_config(), gcfg, hull, lim, lag,
                                           thrusters=cfg.thrusters), speed)
        b, fb = _demands(build_mission_mpc(load_controller_config(), off, hull, lim, lag,
                                           thrusters=cfg.thrusters), speed)
        return a, b, fa, fb

    a, b, fa, fb = pair(0.0)
    assert not any(fa) and not any(fb)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
    a, b, fa, fb = pair(3.0)
    assert all(fa) and not any(fb)
    assert float(np.abs(a - b).max()) > 100.0
