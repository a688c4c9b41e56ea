"""Environment (Eqs. 12–15): spectrum, seeding, force patterns, slow/first-order split."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.config import parse_config
from sitl.environment import (
    Environment,
    EnvironmentToggles,
    froude_krylov_box,
    jonswap_spectrum,
    relative_flow_load,
)


def _env(cfg, seed=1, step_s=0.01, toggles=None):
    return Environment(cfg.environment, cfg.vessel, seed=seed, step_s=step_s, toggles=toggles)


def _cfg_with(raw_cfg, **sections):
    """Config with parts of the environment section replaced: _cfg_with(raw, current={...})."""
    for name, changes in sections.items():
        raw_cfg["environment"][name].update(changes)
    return parse_config(raw_cfg)


# --------------------------------------------------------------------------- spectrum
@pytest.mark.parametrize(("hs", "tp", "gamma"), [(0.5, 3.0, 3.3), (1.2, 6.0, 1.0), (2.0, 9.0, 7.0)])
def test_jonswap_integrates_to_hs2_over_16(hs, tp, gamma):
    # Independent grid (log-spaced, wider than the one used for normalisation).
    w = np.geomspace(0.05, 200.0, 300_000)
    m0 = np.trapezoid(jonswap_spectrum(w, hs, tp, gamma), w)
    assert m0 == pytest.approx(hs * hs / 16.0, rel=0.02)


def test_jonswap_peaks_at_tp_and_gamma_sharpens_it():
    w = np.linspace(0.5, 6.0, 20001)
    s33 = jonswap_spectrum(w, 1.0, 3.0, 3.3)
    s10 = jonswap_spectrum(w, 1.0, 3.0, 1.0)
    assert w[np.argmax(s33)] == pytest.approx(2 * math.pi / 3.0, rel=2e-3)
    assert s33.max() > 1.8 * s10.max()  # same energy, sharper peak


@pytest.mark.parametrize(
    ("args", "phrase"),
    [((-0.1, 3.0, 3.3), "hs_m"), ((0.5, 0.0, 3.3), "tp_s"), ((0.5, 3.0, 0.5), "gamma")],
)
def test_jonswap_rejects_bad_parameters(args, phrase):
    with pytest.raises(ValueError, match=phrase):
        jonswap_spectrum(np.array([1.0]), *args)


def test_sampled_components_carry_the_spectrum_energy(cfg):
    env = _env(cfg)
    wv = cfg.environment.waves
    a = env.wave_amplitude_m
    assert a.size == wv.n_components
    # Σ a²/2 is the band's energy, the band holds all but ~1.2 % of H_s²/16.
    assert float(a @ a) / 2.0 == pytest.approx(wv.significant_height_m**2 / 16.0, rel=0.02)
    # Frequencies: one per bin, strictly increasing, inside the band.
    edges = np.linspace(wv.omega_min_rad_s, wv.omega_max_rad_s, wv.n_components + 1)
    w = env.wave_omega_rad_s
    assert np.all((w >= edges[:-1]) & (w <= edges[1:]))
    # The time record has that variance too (long average; tolerance for finite record).
    t = np.arange(0.0, 3000.0, 0.1)
    z = np.array([env.wave_elevation_m(tt) for tt in t])
    assert z.var() == pytest.approx(float(a @ a) / 2.0, rel=0.05)


# --------------------------------------------------------------------------- seeding
def _record(env, n=300):
    out = []
    eta, nu = np.array([3.0, -2.0, 0.4]), np.array([1.2, 0.1, 0.02])
    for k in range(n):
        env.advance()
        out.append(np.concatenate([env.sample(0.01 * k, eta, nu).total_N,
                                   env.sample(0.01 * k, eta, nu).slow_N]))
    return np.array(out)


def test_environment_is_reproducible_for_a_seed(cfg):
    np.testing.assert_array_equal(_record(_env(cfg, seed=5)), _record(_env(cfg, seed=5)))


def test_environment_differs_across_seeds(cfg):
    a, b = _record(_env(cfg, seed=5)), _record(_env(cfg, seed=6))
    assert np.max(np.abs(a - b)) > 100.0  # N: whole different realisations, not round-off
    e5, e6 = _env(cfg, seed=5), _env(cfg, seed=6)
    assert not np.allclose(e5.wave_phase_rad, e6.wave_phase_rad)
    assert not np.allclose(e5.wave_omega_rad_s, e6.wave_omega_rad_s)


def test_switching_a_component_off_keeps_the_others_realisation(cfg):
    full = _env(cfg, seed=9)
    no_wind = _env(cfg, seed=9, toggles=EnvironmentToggles(wind=False))
    for k in range(50):
        full.advance()
        no_wind.advance()
        assert full.wave_forces(0.01 * k, 1.0, 2.0, 0.3) == no_wind.wave_forces(
            0.01 * k, 1.0, 2.0, 0.3)
        assert full.current_velocity_ned_m_s == no_wind.current_velocity_ned_m_s
    assert no_wind.wind_speed_m_s == 0.0


def test_all_off_gives_zero(cfg):
    env = _env(cfg, toggles=EnvironmentToggles.none())
    env.advance()
    s = env.sample(12.3, np.array([5.0, 1.0, 0.7]), np.array([3.0, -0.4, 0.1]))
    assert np.all(s.total_N == 0.0)


# --------------------------------------------------------------------------- current and wind
def test_current_on_a_hull_at_rest_has_the_eq13_patterns(raw_cfg):
    cfg = _cfg_with(raw_cfg, current={"speed_variation_m_s": 0.0, "direction_variation_deg": 0.0})
    env = _env(cfg, toggles=EnvironmentToggles(wind=False, waves=False))
    c, rho, L = cfg.environment.current, cfg.environment.water_density_kg_m3, cfg.vessel.length_m
    q = 0.5 * rho * c.speed_m_s**2
    chi = math.radians(c.direction_deg)
    for psi in np.linspace(-math.pi, math.pi, 13):
        g = chi - psi  # flow direction relative to the bow
        s = env.sample(0.0, np.array([0.0, 0.0, psi]), np.zeros(3))
        np.testing.assert_allclose(
            s.current_N,
            [q * c.coeff_x * c.frontal_area_m2 * math.cos(g),
             q * c.coeff_y * c.lateral_area_m2 * math.sin(g),
             -q * c.coeff_n * c.lateral_area_m2 * L * math.sin(2 * g)],
            rtol=1e-12, atol=1e-9,
        )


def test_flow_load_uses_relative_velocity_and_vanishes_in_still_flow():
    k = (100.0, 3000.0, 5000.0)
    # Still flow: zero whatever the hull does (the hull's D(ν)ν owns the still-water drag).
    for u, v in [(0.0, 0.0), (5.0, 0.3), (-1.0, 2.0)]:
        assert relative_flow_load(*k, 0.0, 0.0, 0.8, 0.6, u, v) == pytest.approx((0, 0, 0))
    # Hull drifting with the current: relative flow zero, only the still-water part is removed.
    x, y, n = relative_flow_load(*k, 0.5, 0.0, 1.0, 0.0, 0.5, 0.0)
    assert (x, y, n) == pytest.approx((k[0] * 0.25, 0.0, 0.0))
    # Head current against a moving hull: more drag than in still water, by the Eq. 13 law.
    x, _, _ = relative_flow_load(*k, -0.5, 0.0, 1.0, 0.0, 2.0, 0.0)
    assert x == pytest.approx(-k[0] * (2.5**2 - 2.0**2))


def test_wind_pushes_downwind(cfg):
    env = _env(cfg, toggles=EnvironmentToggles(current=False, waves=False))
    frm = math.radians(cfg.environment.wind.direction_deg)
    head = env.sample(0.0, np.array([0.0, 0.0, frm]), np.zeros(3))  # bow into the wind
    beam = env.sample(0.0, np.array([0.0, 0.0, frm - math.pi / 2]), np.zeros(3))  # wind on stbd
    assert head.wind_N[0] < 0.0 and abs(head.wind_N[1]) < 1e-9
    assert beam.wind_N[1] < 0.0 and abs(beam.wind_N[0]) < 1e-6


def test_slow_processes_have_their_configured_statistics(cfg):
    env = _env(cfg, seed=3)
    wd, c = cfg.environment.wind, cfg.environment.current
    speeds, cur_dir = [], []
    for _ in range(200_000):  # 2000 s = 200 gust time constants
        env.advance()
        speeds.append(env.wind_speed_m_s)
        cur_dir.append(env.current_direction_rad)
    speeds = np.array(speeds)
    assert speeds.mean() == pytest.approx(wd.mean_speed_m_s, abs=0.3)
    assert speeds.std() == pytest.approx(wd.gust_std_m_s, rel=0.15)
    # held between updates of the slow period
    assert env.slow_period_s == pytest.approx(0.1)
    assert np.all(speeds[10:19] == speeds[9]) and speeds[19] != speeds[18]
    # the current only veers slowly: a 300 s process moves little in 2000 s steps of 0.01 s
    assert np.ptp(cur_dir) < math.radians(6 * c.direction_variation_deg)


# --------------------------------------------------------------------------- waves
def _wave_record(env, psi, t_end=2000.0, dt=0.05):
    t = np.arange(0.0, t_end, dt)
    return np.array([env.wave_forces(tt, 0.0, 0.0, psi) for tt in t])


def test_wave_force_patterns_follow_the_relative_direction(cfg):
    env = _env(cfg, toggles=EnvironmentToggles(current=False, wind=False))
    prop = math.radians(cfg.environment.waves.direction_deg) + math.pi
    following = _wave_record(env, prop, t_end=200.0)
    beam = _wave_record(env, prop - math.pi / 2, t_end=200.0)  # waves from port
    assert np.max(np.abs(following[:, [1, 2, 4, 5]])) < 1e-6 * np.max(np.abs(following[:, 0]))
    assert np.max(np.abs(beam[:, [0, 2, 3, 5]])) < 1e-6 * np.max(np.abs(beam[:, 1]))
    assert np.all(following[:, 3] >= 0.0)  # drift pushes along the propagation direction
    assert np.all(beam[:, 4] >= 0.0)  # ... to starboard for waves from port


def test_wave_rms_and_mean_drift_match_their_definitions(cfg):
    wv = cfg.environment.waves
    env = _env(cfg, toggles=EnvironmentToggles(current=False, wind=False))
    prop = math.radians(wv.direction_deg) + math.pi
    rec = _wave_record(env, prop - math.pi / 2)  # beam seas
    _, c_y, _ = froude_krylov_box(env.wave_omega_rad_s, cfg.vessel.length_m,
                                      cfg.vessel.beam_m, cfg.vessel.draft_m,
                                      cfg.environment.water_density_kg_m3,
                                      cfg.environment.gravity_m_s2)
    a = env.wave_amplitude_m
    rms_expected = math.sqrt(float(np.sum((wv.first_order_scale_y * c_y * a) ** 2)) / 2.0)
    assert np.sqrt(np.mean(rec[:, 1] ** 2)) == pytest.approx(rms_expected, rel=0.05)
    # Newman drift: mean D Σ a² = D H_s²/8 (band share); slowly varying, std of the same order.
    mean_expected = wv.mean_drift_coeff_y_N_m2 * float(a @ a)
    assert rec[:, 4].mean() == pytest.approx(mean_expected, rel=0.1)
    assert 0.5 * mean_expected < rec[:, 4].std() < 1.5 * mean_expected


def test_wave_encounter_depends_on_position(cfg):
    env = _env(cfg, toggles=EnvironmentToggles(current=False, wind=False))
    assert env.wave_forces(10.0, 0.0, 0.0, 0.3) != env.wave_forces(10.0, 3.0, 1.0, 0.3)


def test_total_is_slow_plus_first_order(cfg):
    env = _env(cfg)
    env.advance()
    s = env.sample(7.0, np.array([1.0, 2.0, 0.5]), np.array([1.5, 0.1, 0.05]))
    np.testing.assert_allclose(s.total_N, s.slow_N + np.array(s.wave_first_order_N))
    np.testing.assert_allclose(
        s.slow_N, np.array(s.current_N) + np.array(s.wind_N) + np.array(s.wave_drift_N))


# --------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(("kw", "phrase"), [({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"),
                                            ({"step_s": 0.0}, "step_s"),
                                            ({"step_s": float("nan")}, "step_s")])
def test_environment_rejects_bad_arguments(cfg, kw, phrase):
    args = {"seed": 1, "step_s": 0.01} | kw
    with pytest.raises(ValueError, match=phrase):
        Environment(cfg.environment, cfg.vessel, **args)


def test_block_wave_evaluation_matches_direct_evaluation(cfg):
    # The plant's blocked, position-corrected wave loads equal the direct sum at the step's
    # midpoint time and position, along a curving, accelerating track.
    env = _env(cfg, toggles=EnvironmentToggles(current=False, wind=False))
    h = env.step_s
    scale = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    worst = 0.0
    for k in range(0, 400):
        t = k * h
        x, y = 3.0 * t + 0.4 * t * t, 0.5 * t - 0.3 * t * t  # m
        xd, yd = 3.0 + 0.8 * t, 0.5 - 0.6 * t
        psi = 0.2 + 0.05 * t
        got = np.array(env.wave_forces_step(k, x, y, psi, xd, yd))
        ref = np.array(env.wave_forces((k + 0.5) * h, x + 0.5 * h * xd, y + 0.5 * h * yd, psi))
        worst = max(worst, float(np.max(np.abs(got - ref) * scale)))
        np.testing.assert_allclose(got[3:], ref[3:], rtol=1e-3, atol=1e-2)
    assert worst < 2.0  # N against first-order loads of several kN


def test_flow_forces_is_the_sum_of_the_flow_loads(cfg):
    env = _env(cfg, toggles=EnvironmentToggles(waves=False))
    for _ in range(5):
        env.advance()
    s = env.sample(0.0, np.array([0.0, 0.0, 0.7]), np.array([2.0, 0.3, 0.0]))
    got = env.flow_forces(math.cos(0.7), math.sin(0.7), 2.0, 0.3)
    np.testing.assert_allclose(got, np.array(s.current_N) + np.array(s.wind_N), rtol=1e-12)
