"""The plant: hull maths, steady speed, passivity, RK4 order, determinism, API checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.config import parse_config
from autopilot.messages import ActuatorCommand
from autopilot.vessel import (
    HullParams,
    kinetic_energy_J,
    mass_matrix,
    nu_dot_decoupled,
    nu_dot_matrix,
    steady_surge_speed_m_s,
)
from sitl.environment import EnvironmentToggles
from sitl.plant import Plant


def _cmd(tp=0.0, ts=0.0, dp=0.0, ds=0.0, t=0.0):
    return ActuatorCommand(t_s=t, thrust_port_N=tp, thrust_stbd_N=ts, rudder_port_rad=dp,
                           rudder_stbd_rad=ds)


def _state(p: Plant) -> np.ndarray:
    s = p.state
    return np.array([s.x_m, s.y_m, p.psi_unwrapped_rad, s.u_m_s, s.v_m_s, s.r_rad_s])


# --------------------------------------------------------------------------- hull maths
@pytest.mark.parametrize("x_g", [0.0, 0.35])
def test_scalar_hull_model_matches_vessel_module(cfg, x_g):
    from dataclasses import replace

    hull = replace(HullParams.from_config(cfg.vessel), x_g_m=x_g)
    plant = Plant(cfg, hull=hull, env_enabled=False)
    m_inv = np.linalg.inv(mass_matrix(hull))
    rng = np.random.default_rng(4)
    for _ in range(300):
        nu = rng.uniform([-3, -2, -0.5], [10, 2, 0.5])
        tau = rng.uniform([-1e4, -2e3, -4e4], [1.3e4, 2e3, 4e4])
        ref = nu_dot_matrix(hull, nu, tau, m_inv)
        np.testing.assert_allclose(plant.nu_dot(*nu, *tau), ref, rtol=1e-10, atol=1e-12)
        if x_g == 0.0:
            np.testing.assert_allclose(plant.nu_dot(*nu, *tau), nu_dot_decoupled(hull, nu, tau),
                                       rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- issue 2 checks
@pytest.mark.parametrize("thrust_each_N", [1500.0, 6500.0])
def test_steady_surge_speed_is_the_damping_root(cfg, thrust_each_N):
    plant = Plant(cfg, env_enabled=False)
    cmd = _cmd(thrust_each_N, thrust_each_N)
    for _ in range(300):
        s = plant.step(cmd, 1.0)
    expected = steady_surge_speed_m_s(plant.hull, 2 * thrust_each_N)
    assert abs(s.state.u_m_s - expected) < 1e-3
    assert s.state.v_m_s == 0.0 and s.state.r_rad_s == 0.0  # symmetric: no sway or yaw
    np.testing.assert_allclose(s.tau_actuator_N, [2 * thrust_each_N, 0.0, 0.0], atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_kinetic_energy_never_rises_without_forcing(cfg, seed):
    rng = np.random.default_rng(seed)
    nu0 = tuple(rng.uniform([-3.0, -1.5, -0.4], [8.0, 1.5, 0.4]))
    plant = Plant(cfg, env_enabled=False, nu0=nu0)
    e_prev = kinetic_energy_J(plant.hull, plant.state.nu)
    for _ in range(600):  # 60 s
        s = plant.step(_cmd(), 0.1)
        e = kinetic_energy_J(plant.hull, s.state.nu)
        assert e <= e_prev * (1.0 + 1e-12), f"seed {seed}: energy rose {e_prev} -> {e}"
        e_prev = e
    assert e_prev < 0.5 * kinetic_energy_J(plant.hull, np.array(nu0))


def _smooth_run(cfg, h):
    # Smooth in every internal step: thrust commands inside the lag's linear band (no rate
    # limit switch), rudders held, turning through differential thrust. 20 s.
    plant = Plant(cfg, env_enabled=False, integration_step_s=h, nu0=(1.0, 0.1, 0.08),
                  eta0=(0.0, 0.0, 0.3))
    cmd = _cmd(1100.0, 100.0)
    for _ in range(20):
        plant.step(cmd, 1.0)
    return _state(plant)


def test_rk4_converges_at_fourth_order(cfg):
    y1, y2, y3 = (_smooth_run(cfg, h) for h in (0.01, 0.005, 0.0025))
    d12, d23 = np.abs(y1 - y2), np.abs(y2 - y3)
    ratio = np.linalg.norm(d12) / np.linalg.norm(d23)
    # Richardson: (y_h − y_h/2)/(y_h/2 − y_h/4) = 2⁴ for a 4th-order method; ±15 % for the
    # higher-order terms and round-off.
    assert 16.0 * 0.85 < ratio < 16.0 * 1.15, f"error ratio {ratio}"
    assert np.linalg.norm(d12) > 1e-11  # the differences are above round-off


def test_reported_actuator_wrench_is_the_eq11_geometry(cfg):
    plant = Plant(cfg, env_enabled=False)
    tp, ts, th, de = 3000.0, 1000.0, 0.2, -0.1
    for _ in range(30):
        s = plant.step(_cmd(tp, ts, th, de), 0.5)
    b, xt = cfg.thrusters.spacing_m / 2, cfg.thrusters.x_position_m
    expected = [tp * math.cos(th) + ts * math.cos(de), tp * math.sin(th) + ts * math.sin(de),
                b * (tp * math.cos(th) - ts * math.cos(de)) + xt * (tp * math.sin(th)
                                                                     + ts * math.sin(de))]
    np.testing.assert_allclose(s.tau_actuator_N, expected, rtol=1e-9)
    assert (s.thrust_port_N, s.rudder_stbd_rad) == (pytest.approx(tp), pytest.approx(de))


def test_plant_actuators_never_exceed_limits(cfg):
    th = cfg.thrusters
    rng = np.random.default_rng(8)
    plant = Plant(cfg, seed=3, nu0=(2.0, 0.0, 0.0))
    for _ in range(400):
        tp, ts = rng.uniform(-2e4, 2e4, 2)
        dp, ds = rng.uniform(-1.5, 1.5, 2)
        s = plant.step(_cmd(tp, ts, dp, ds), 0.1)
        assert -th.max_reverse_thrust_N <= s.thrust_port_N <= th.max_forward_thrust_N
        assert -th.max_reverse_thrust_N <= s.thrust_stbd_N <= th.max_forward_thrust_N
        assert abs(s.rudder_port_rad) <= th.rudder_max_angle_rad
        assert abs(s.rudder_stbd_rad) <= th.rudder_max_angle_rad


# --------------------------------------------------------------------------- environment
def _run_env(cfg, seed, dt=0.1, n=300, **kw):
    plant = Plant(cfg, seed=seed, nu0=(1.5, 0.0, 0.0), **kw)
    out = []
    for _ in range(n):
        s = plant.step(_cmd(3000.0, 2600.0, 0.05, 0.05, t=plant.t_s), dt)
        out.append(np.concatenate([_state(plant), s.tau_env_N, s.tau_env_slow_N]))
    return np.array(out)


def test_plant_with_environment_is_reproducible_and_seeded(cfg):
    a, b, c = _run_env(cfg, 11), _run_env(cfg, 11), _run_env(cfg, 12)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a[:, 6:] - c[:, 6:])) > 100.0


def test_result_does_not_depend_on_the_callers_period(cfg):
    fine = Plant(cfg, seed=4, nu0=(1.5, 0.0, 0.0))
    coarse = Plant(cfg, seed=4, nu0=(1.5, 0.0, 0.0))
    cmd = _cmd(3000.0, 2500.0, 0.1, 0.1)
    for _ in range(20):
        for _ in range(10):
            fine.step(cmd, 0.05)
        coarse.step(cmd, 0.5)
    np.testing.assert_allclose(_state(fine), _state(coarse), rtol=0, atol=1e-9)


def test_slow_part_and_toggles(cfg):
    plant = Plant(cfg, seed=2, nu0=(1.0, 0.0, 0.0), toggles=EnvironmentToggles(waves=False))
    s = plant.step(_cmd(), 0.1)
    np.testing.assert_array_equal(s.tau_env_N, s.tau_env_slow_N)  # no first-order part
    assert np.linalg.norm(s.tau_env_N) > 10.0
    waves = Plant(cfg, seed=2, toggles=EnvironmentToggles(current=False, wind=False))
    sw = [waves.step(_cmd(), 0.1) for _ in range(100)]
    first = np.array([q.tau_env_wave_first_order_N for q in sw])
    slow = np.array([q.tau_env_slow_N for q in sw])
    assert np.std(first[:, 1]) > 5.0 * np.std(slow[:, 1])  # wave-frequency part dominates
    calm = Plant(cfg, env_enabled=False).step(_cmd(), 0.1)
    assert np.all(calm.tau_env_N == 0.0)


def test_reported_env_load_explains_the_momentum_change(cfg):
    # With the hull held still by nothing, Δ(M ν) over a short step ≈ ∫(τ + τ_env − Cν − Dν).
    plant = Plant(cfg, seed=6, toggles=EnvironmentToggles(current=False, wind=False))
    for _ in range(50):
        plant.step(_cmd(), 0.1)
    nu0 = plant.state.nu
    s = plant.step(_cmd(), 0.01)  # one internal step: forces nearly constant
    m11 = plant.hull.m11
    du = s.state.u_m_s - nu0[0]
    drag = plant.hull.x_u_kg_s * nu0[0]
    assert du * m11 / 0.01 == pytest.approx(s.tau_env_N[0] - drag, rel=0.05, abs=5.0)


def test_parameter_perturbation_from_config(raw_cfg):
    raw_cfg["simulation"]["parameter_perturbation"] = 0.1
    cfg = parse_config(raw_cfg)
    plant = Plant(cfg, env_enabled=False)
    assert plant.hull == HullParams.from_config(cfg.vessel).perturbed(0.1)
    given = HullParams.from_config(cfg.vessel)
    assert Plant(cfg, hull=given, env_enabled=False).hull == given


# --------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize("dt", [0.0, -0.1, float("nan"), float("inf"), 0.015, 1e-4, "0.1", True])
def test_bad_dt_raises_with_a_clear_message(cfg, dt):
    plant = Plant(cfg, env_enabled=False)
    with pytest.raises(ValueError, match="dt_s"):
        plant.step(_cmd(), dt)


def test_dt_within_tolerance_of_a_multiple_is_accepted(cfg):
    plant = Plant(cfg, env_enabled=False)
    plant.step(_cmd(), 0.1 + 5e-10)
    plant.step(_cmd(), 0.3)  # 0.3 / 0.01 is not exact in binary
    assert plant.t_s == pytest.approx(0.4, abs=1e-12)


@pytest.mark.parametrize(
    ("kw", "exc", "phrase"),
    [
        ({"integration_step_s": 0.02}, ValueError, "integration_step_s"),
        ({"integration_step_s": 0.0}, ValueError, "integration_step_s"),
        ({"eta0": (0.0, float("nan"), 0.0)}, ValueError, "eta0"),
        ({"nu0": (1.0, 2.0)}, ValueError, "nu0"),
        ({"hull": "nominal"}, TypeError, "HullParams"),
        ({"seed": -3}, ValueError, "seed"),
    ],
)
def test_bad_constructor_arguments(cfg, kw, exc, phrase):
    with pytest.raises(exc, match=phrase):
        Plant(cfg, **kw)


def test_bad_command_raises(cfg):
    plant = Plant(cfg, env_enabled=False)
    with pytest.raises(ValueError, match="rudder_stbd_rad"):
        plant.step(_cmd(ds=float("nan")), 0.1)
    with pytest.raises(TypeError, match="ActuatorCommand"):
        plant.step((0.0, 0.0, 0.0, 0.0), 0.1)  # type: ignore[arg-type]
