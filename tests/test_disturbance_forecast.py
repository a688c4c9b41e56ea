"""A disturbance forecast for the RDO-MPC (autopilot/control/rdo_mpc.py) and the SITL's
wave-load oracle that is its one user (sitl/wave_forecast.py, ``usv-demo --wave-preview``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.rdo_mpc import forecast_trend
from autopilot.messages import VesselState
from autopilot.mission_mpc import MpcMissionController
from autopilot.trajectory import Trajectory
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vessel import HullParams
from sitl.environment import EnvironmentToggles
from sitl.plant import Plant
from sitl.wave_forecast import WaveLoadForecast

SPEED_M_S = 3.0


def _straight_north(speed_m_s: float) -> Trajectory:
    t = np.arange(0.0, 30.0, 0.1)
    z = np.zeros_like(t)
    return Trajectory(t, {"x_m": speed_m_s * t, "y_m": z, "psi_rad": z,
                          "u_m_s": np.full_like(t, speed_m_s), "v_m_s": z, "r_rad_s": z,
                          "u_dot_m_s2": z, "r_dot_rad_s2": z})


def _controller(cfg, **mission_mpc) -> MpcMissionController:
    """The mission controller, with config/guidance.yaml's ``mission_mpc`` changed as given."""
    from autopilot.guidance.config import load_guidance_config

    g = load_guidance_config()
    g = g.model_copy(update={"mission_mpc": g.mission_mpc.model_copy(update=mission_mpc)})
    h = cfg.vehicle.home
    return MpcMissionController(cfg, None, GeoOrigin(h.latitude_deg, h.longitude_deg),
                                guidance_cfg=g)


def _yaw_step_in(after_s: float, accel_rad_s2: float):
    """A forecast of a yaw acceleration that starts ``after_s`` from now."""

    def forecast(t_s, times_s):
        d = np.zeros((len(times_s), 3))
        d[np.asarray(times_s) >= t_s + after_s - 1e-9, 2] = accel_rad_s2
        return d

    return forecast


def _tau_r_after_steps(cfg, forecast, speed_m_s: float = SPEED_M_S, steps: int = 4,
                       **mission_mpc):
    """τ_r (N·m) and the status of the MPC's last step, the boat exactly on a straight
    reference; the forecast is given on the last step only."""
    mpc = _controller(cfg, **mission_mpc).mpc
    ref = _straight_north(speed_m_s)
    out = None
    for k in range(steps):
        t = 0.1 * k
        mpc.disturbance_forecast = forecast if k == steps - 1 else None
        st = VesselState(t, speed_m_s * t, 0.0, 0.0, speed_m_s, 0.0, 0.0)
        out = mpc.step(t, st, ref, None)
    return out.demand.tau_r_Nm, out.status


def test_a_forecast_yaw_moment_is_met_before_it_arrives(cfg):
    """Told that a yaw acceleration of +0.25 rad/s² (11 kN·m on this hull: 1.6 s of the
    drives' 6.8 kN·m/s to meet) starts in 1 s, the MPC begins turning the other way now;
    without the forecast it does nothing on the reference. Fails if the forecast does not
    reach the QP, or reaches it with its sign flipped."""
    base, st0 = _tau_r_after_steps(cfg, None)
    told, st1 = _tau_r_after_steps(cfg, _yaw_step_in(1.0, 0.25))
    rate = cfg.limits.tau_r_rate_Nm_s * 0.1  # the smallest per-step rate the MPC may use
    assert abs(base) < 0.05 * rate
    assert told < base - 0.2 * rate
    assert st0["disturbance_forecast"] is False and st1["disturbance_forecast"] is True


def test_with_the_papers_increments_only_the_forecasts_change_is_used(cfg):
    """The paper's incremental model carries today's disturbance in the measured ΔX_k: a
    forecast that stays at one value over the horizon changes nothing."""
    base, _ = _tau_r_after_steps(cfg, None, model_increments=False)
    flat, st = _tau_r_after_steps(cfg, _yaw_step_in(0.0, 0.05), model_increments=False)
    assert st["disturbance_forecast"] is True
    assert flat == pytest.approx(base, abs=1e-6)


def test_with_model_increments_the_forecasts_load_enters_the_models_step(cfg):
    """``mission_mpc.model_increments`` (the product's) replaces the measured ΔX_k by the
    model's step plus a residual low-passed over 0.5 s, which would bring today's load in
    only slowly while the forecast's trend already changes it: the model's step carries the
    forecast's mean load over the period. On the first step with a steady yaw acceleration
    c forecast, the increment's yaw-rate row is T_s c higher, less the residual's share
    a_r = T_s / (τ + T_s) of it; the residual then takes back a load the fed motion does not
    show, by (1 − a_r) per step (with the hull's own step taken out of the model)."""
    ts, c = 0.1, 0.02  # s, rad/s²
    tau = _controller(cfg).mpc.cs.increment_residual_time_constant_s
    a_r = ts / (tau + ts)
    ref = _straight_north(SPEED_M_S)

    def increments(forecast):
        mpc = _controller(cfg).mpc
        # the hull's own step taken out (zero), so the runs' different moves do not enter it
        mpc._model_step = lambda *a: np.zeros(6)
        mpc.disturbance_forecast = forecast
        out = []
        for k in range(4):
            t = ts * k
            mpc.step(t, VesselState(t, SPEED_M_S * t, 0.0, 0.0, SPEED_M_S, 0.0, 0.0), ref,
                     None)
            out.append(mpc._dx_used.copy())
        return np.array(out)

    base, told = increments(None), increments(_yaw_step_in(0.0, c))
    diff = told - base
    for k in (1, 2, 3):
        assert diff[k, 5] == pytest.approx(ts * c * (1.0 - a_r) ** k, rel=1e-6)
    assert np.allclose(diff[:, :5], 0.0, atol=1e-12)


def test_the_forecast_is_not_used_while_holding_a_point(cfg):
    """As the tracking options: below tracking_options_min_speed_m_s (station keeping) the
    MPC keeps the paper's model."""
    base, _ = _tau_r_after_steps(cfg, None, speed_m_s=0.0)
    told, st1 = _tau_r_after_steps(cfg, _yaw_step_in(1.0, 0.25), speed_m_s=0.0)
    assert st1["disturbance_forecast"] is False
    assert told == pytest.approx(base, abs=1e-9)


def test_the_mpc_predicts_the_heading_a_forecast_yaw_acceleration_gives(cfg):
    """With the input held (rate bounds 0), the prediction is the free response: a yaw
    acceleration d from the first step on turns the heading by about ½ d t² (more, not less:
    at 3 m/s the hull's sway–yaw mode is unstable, which outweighs the yaw damping over 2 s),
    and the track follows the heading. The trend must go through A to reach ψ_e: added to the
    increments as the reference drift is, it moved r − r_d but left ψ_e at 0."""
    from autopilot.control.mpc import MpcBounds

    mpc = _controller(cfg).mpc._mpc
    npred, ts = mpc.s.horizon_np, mpc.s.period_s
    window = _straight_north(SPEED_M_S).sample_many(ts * np.arange(npred + 1))
    x = np.array([0.0, 0.0, 0.0, SPEED_M_S, 0.0, 0.0])
    held = MpcBounds(u_min=np.array([-1e4, -2e4]), u_max=np.array([1e4, 2e4]),
                     du_min=np.zeros(2), du_max=np.zeros(2), slack_span=np.ones(2))
    d = 0.01  # rad/s²
    trend = np.zeros((npred, 6))
    trend[0, 5] = d  # the acceleration steps from 0 to d between t_k and t_k+1
    free = mpc.solve(x, np.zeros(mpc.nx), np.zeros(2), window, held).predicted_y
    told = mpc.solve(x, np.zeros(mpc.nx), np.zeros(2), window, held,
                     d_accel_rate=trend).predicted_y
    t = ts * np.arange(1, npred + 1)  # Y_i at t_k + i T_s
    k = np.searchsorted(t, 2.0 - 1e-9)  # 2 s ahead
    dt = t[k] - ts  # the acceleration acts from t_k+1
    assert 0.9 <= (told[k, 2] - free[k, 2]) / (0.5 * d * dt * dt) <= 1.5
    # and the track follows the heading: y_e ≈ U d t³ / 6 at the horizon's end, to starboard
    dt = t[-1] - ts
    assert 0.9 <= (told[-1, 1] - free[-1, 1]) / (SPEED_M_S * d * dt ** 3 / 6.0) <= 2.0


def test_forecast_trend_is_the_change_per_step_in_the_velocity_rows():
    def f(t_s, times_s):
        times = np.asarray(times_s)
        return np.stack([times, 2.0 * times, -times * times], axis=1)

    out = forecast_trend(f, 1.0, 0.1, 3)
    assert out.shape == (3, 6)
    assert np.all(out[:, :3] == 0.0)
    assert out[:, 3] == pytest.approx([0.1, 0.1, 0.1])
    assert out[:, 4] == pytest.approx([0.2, 0.2, 0.2])
    assert out[:, 5] == pytest.approx([-(1.1**2 - 1.0), -(1.2**2 - 1.1**2), -(1.3**2 - 1.2**2)])


@pytest.mark.parametrize("bad, message", [
    (lambda t, ts: np.zeros((len(ts), 2)), r"must be \(4, 3\)"),
    (lambda t, ts: np.zeros((len(ts) - 1, 3)), r"must be \(4, 3\)"),
    (lambda t, ts: np.full((len(ts), 3), np.nan), "must be finite"),
])
def test_a_bad_forecast_is_refused_with_what_it_must_be(bad, message):
    with pytest.raises(ValueError, match=message):
        forecast_trend(bad, 0.0, 0.1, 3)


def test_the_mission_controller_hands_its_forecast_to_every_mpc_it_builds(cfg):
    ctrl = _controller(cfg)
    f = _yaw_step_in(1.0, 0.0)
    ctrl.disturbance_forecast = f
    assert ctrl.mpc.disturbance_forecast is f
    assert ctrl._new_mpc().disturbance_forecast is f  # a (re)start builds a fresh MPC
    ctrl.disturbance_forecast = None
    assert ctrl.mpc.disturbance_forecast is None
    with pytest.raises(TypeError, match="must be callable"):
        ctrl.disturbance_forecast = 3.0


# ------------------------------------------------------------------ the wave-load oracle
def test_the_oracle_gives_the_plants_wave_loads_over_the_hull_masses(cfg):
    plant = Plant(cfg, seed=3, nu0=(3.0, 0.2, 0.0), eta0=(10.0, -5.0, 0.4))
    hull = HullParams.from_config(cfg.vessel)
    f = WaveLoadForecast(plant, hull)
    times = 7.0 + 0.1 * np.arange(31)  # the controller's clock need not be the plant's
    d = f(7.0, times)
    assert d.shape == (31, 3)
    st = plant.state
    env = plant.environment
    c, s = math.cos(st.psi_rad), math.sin(st.psi_rad)
    vn, ve = 3.0 * c - 0.2 * s, 3.0 * s + 0.2 * c
    for i in (0, 12, 30):
        dt = 0.1 * i
        w = env.wave_forces(st.t_s + dt, st.x_m + vn * dt, st.y_m + ve * dt, st.psi_rad)
        assert d[i] == pytest.approx([(w[0] + w[3]) / hull.m11, (w[1] + w[4]) / hull.m22,
                                      (w[2] + w[5]) / hull.m33], rel=1e-12, abs=1e-15)
    assert np.ptp(d[:, 2]) > 0.0  # the waves' yaw moment does change over 3 s


def test_the_oracle_is_zero_without_waves_and_refuses_bad_times(cfg):
    plant = Plant(cfg, seed=3, toggles=EnvironmentToggles(waves=False))
    f = WaveLoadForecast(plant, HullParams.from_config(cfg.vessel))
    assert np.all(f(0.0, np.arange(5) * 0.1) == 0.0)
    with pytest.raises(ValueError, match="finite"):
        f(0.0, np.array([0.0, np.inf]))
    with pytest.raises(ValueError, match="1-D"):
        f(0.0, np.zeros((2, 2)))


def test_usv_demo_allows_the_wave_preview_only_where_it_means_something(capsys):
    from sitl.usv_demo import main

    for argv, why in [
        (["--wave-preview"], "needs --inprocess"),
        (["--inprocess", "--wave-preview", "--loiter-s", "10"], "is for the mission"),
        (["--inprocess", "--wave-preview", "--controller", "los-pid"],
         "needs the rdo-mpc controller; los-pid (give --controller rdo-mpc)"),
    ]:
        assert main(argv) == 2
        assert why in capsys.readouterr().err


def test_usv_demo_refuses_the_wave_preview_when_the_config_flies_the_los_pid(
        cfg, monkeypatch, tmp_path, capsys):
    import sitl.usv_demo as demo

    nav = cfg.vehicle.navigation.model_copy(update={"controller": "los-pid"})
    other = cfg.model_copy(update={"vehicle": cfg.vehicle.model_copy(
        update={"navigation": nav})})
    monkeypatch.setattr(demo, "load_config", lambda: other)
    report = tmp_path / "r"
    assert demo.main(["--inprocess", "--wave-preview", "--report", str(report)]) == 2
    assert "config's is los-pid (give --controller rdo-mpc)" in capsys.readouterr().err
    assert not report.exists()  # refused before anything ran or was written


@pytest.mark.parametrize("kw, message", [
    ({"wave_preview": 1}, "wave_preview must be True or False"),
    ({"wave_preview": True, "loiter_s": 10.0}, "is for the mission"),
    ({"wave_preview": True, "guided_to_ne_m": (10.0, 0.0), "loiter_s": 10.0},
     "is for the mission"),
    ({"wave_preview": True, "controller": "los-pid"}, "needs the rdo-mpc controller; los-pid"),
])
def test_run_inprocess_refuses_a_bad_wave_preview_before_it_writes(tmp_path, kw, message):
    from sitl.usv_demo import run_inprocess

    run_dir = tmp_path / "run"
    with pytest.raises(ValueError, match=message):
        run_inprocess(run_dir, log=lambda _m: None, **kw)
    assert not run_dir.exists()


def test_the_mpc_refuses_a_trend_of_the_wrong_shape_or_not_finite(cfg):
    from autopilot.control.mpc import MpcBounds

    mpc = _controller(cfg).mpc._mpc
    npred, ts = mpc.s.horizon_np, mpc.s.period_s
    window = _straight_north(SPEED_M_S).sample_many(ts * np.arange(npred + 1))
    x = np.array([0.0, 0.0, 0.0, SPEED_M_S, 0.0, 0.0])
    b = MpcBounds(u_min=np.array([-1e4, -2e4]), u_max=np.array([1e4, 2e4]),
                  du_min=-np.ones(2), du_max=np.ones(2), slack_span=np.ones(2))
    bad_nan = np.zeros((npred, 6))
    bad_nan[3, 5] = np.nan
    for bad in (np.zeros((npred, 3)), np.zeros((npred - 1, 6)), bad_nan):
        with pytest.raises(ValueError, match=r"d_accel_rate must be a finite \(60, 6\)"):
            mpc.solve(x, np.zeros(mpc.nx), np.zeros(2), window, b, d_accel_rate=bad)
