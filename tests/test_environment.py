"""Environment (Eqs. 12–15): spectrum, seeding, force patterns, slow/first-order split."""

from __future__ import annotations

import math
import re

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
def test_current_on_a_hull_at_rest_is_the_hulls_own_cross_flow_drag(raw_cfg):
    """At rest in a current the load is the hull's damping at ν_r = −ν_c (per heading, 1e-9)."""
    from autopilot.vessel import HullParams

    cfg = _cfg_with(raw_cfg, current={"speed_variation_m_s": 0.0, "direction_variation_deg": 0.0})
    env = _env(cfg, toggles=EnvironmentToggles(wind=False, waves=False))
    p = HullParams.from_config(cfg.vessel)
    c = cfg.environment.current
    chi = math.radians(c.direction_deg)
    for psi in np.linspace(-math.pi, math.pi, 13):
        uc = c.speed_m_s * math.cos(chi - psi)
        vc = c.speed_m_s * math.sin(chi - psi)
        s = env.sample(0.0, np.array([0.0, 0.0, psi]), np.zeros(3))
        # −C_A(ν_r)ν_r − D(ν_r)ν_r at ν_r = −ν_c: drag along the flow, and the Munk moment
        expected = [p.x_u_kg_s * uc + p.x_uu_kg_m * abs(uc) * uc,
                    p.y_v_kg_s * vc + p.y_vv_kg_m * abs(vc) * vc,
                    -(p.y_vdot_kg - p.x_udot_kg) * uc * vc + p.n_v_kg_m_s * vc]
        np.testing.assert_allclose(s.current_N, expected, rtol=1e-12, atol=1e-9)


def test_current_load_is_the_relative_velocity_model_in_matrix_form(cfg):
    """current_load = C_A(ν)ν + D(ν)ν − C_A(ν_r)ν_r − D(ν_r)ν_r + M_A ν̇_c, from the matrices of
    autopilot.vessel, over 200 random states (seed 4), within 1e-9 relative."""
    from autopilot.vessel import HullParams, current_load, damping_matrix

    p = HullParams.from_config(cfg.vessel)

    def c_a(nu):
        a13, a23 = -p.y_vdot_kg * nu[1], p.x_udot_kg * nu[0]
        return np.array([[0.0, 0.0, a13], [0.0, 0.0, a23], [-a13, -a23, 0.0]])

    m_a = np.diag([p.x_udot_kg, p.y_vdot_kg, p.n_rdot_kg_m2])
    rng = np.random.default_rng(4)
    for _ in range(200):
        nu = rng.uniform([-2, -1, -0.5], [8, 1, 0.5])
        nuc = np.array([*rng.uniform(-1, 1, 2), 0.0])
        nur = nu - nuc
        nuc_dot = np.array([nu[2] * nuc[1], -nu[2] * nuc[0], 0.0])
        want = (c_a(nu) @ nu + damping_matrix(p, nu) @ nu - c_a(nur) @ nur
                - damping_matrix(p, nur) @ nur + m_a @ nuc_dot)
        got = current_load(p, nuc[0], nuc[1], *nu)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-6)


def test_a_hull_in_a_uniform_current_moves_as_in_calm_water_plus_the_drift(raw_cfg):
    """Galilean invariance: a constant, uniform current carries the whole motion along. A
    manoeuvring hull (thrust and rudders changing) in a 0.5 m/s current ends where the calm-water
    run ends plus V_c·t, with the same heading, within 1 mm and 1e-6 rad after 60 s."""
    from autopilot.messages import ActuatorCommand
    from sitl.plant import Plant

    cfg = _cfg_with(raw_cfg, current={"speed_variation_m_s": 0.0, "direction_variation_deg": 0.0})
    c = cfg.environment.current
    chi = math.radians(c.direction_deg)
    runs = {}
    for on in (False, True):
        # same motion relative to the water at the start: ν(0) = ν_r(0) + ν_c (heading 0)
        drift = (c.speed_m_s * math.cos(chi), c.speed_m_s * math.sin(chi)) if on else (0.0, 0.0)
        plant = Plant(cfg, seed=3, nu0=(2.0 + drift[0], drift[1], 0.0),
                      toggles=EnvironmentToggles(current=on, wind=False, waves=False))
        for k in range(600):
            a = 0.4 * math.sin(0.02 * k)
            port = 3000.0 + 1000.0 * math.sin(0.01 * k)
            plant.step(ActuatorCommand(t_s=plant.t_s, thrust_port_N=port, thrust_stbd_N=2500.0,
                                       rudder_port_rad=a, rudder_stbd_rad=a), 0.1)
        runs[on] = (plant.state, plant.environment.current_velocity_ned_m_s, plant.t_s)
    calm, (moved, (cn, ce), t) = runs[False][0], runs[True]
    assert math.hypot(cn, ce) == pytest.approx(cfg.environment.current.speed_m_s)
    assert moved.x_m == pytest.approx(calm.x_m + cn * t, abs=1e-3)
    assert moved.y_m == pytest.approx(calm.y_m + ce * t, abs=1e-3)
    assert moved.psi_rad == pytest.approx(calm.psi_rad, abs=1e-6)
    assert moved.r_rad_s == pytest.approx(calm.r_rad_s, abs=1e-6)


def test_wind_load_uses_relative_velocity_and_vanishes_in_still_air():
    k = (100.0, 3000.0, 5000.0)
    # Still air: zero whatever the hull does (the hull's identified damping owns that drag).
    for u, v in [(0.0, 0.0), (5.0, 0.3), (-1.0, 2.0)]:
        assert relative_flow_load(*k, 0.0, 0.0, 0.8, 0.6, u, v) == pytest.approx((0, 0, 0))
    # Hull moving with the wind: relative flow zero, only the still-air part is removed.
    x, y, n = relative_flow_load(*k, 0.5, 0.0, 1.0, 0.0, 0.5, 0.0)
    assert (x, y, n) == pytest.approx((k[0] * 0.25, 0.0, 0.0))
    # Head wind against a moving hull: more drag than in still air, by the Eq. 14 law.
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


def test_plant_flow_load_is_wind_plus_current(cfg):
    """The plant's fast scalar load equals the environment's wind plus vessel.current_load."""
    from sitl.plant import Plant

    plant = Plant(cfg, seed=2, toggles=EnvironmentToggles(waves=False))
    env = plant.environment
    for _ in range(5):
        env.advance()
    s = env.sample(0.0, np.array([0.0, 0.0, 0.7]), np.array([2.0, 0.3, 0.05]))
    got = plant._flow(math.cos(0.7), math.sin(0.7), 2.0, 0.3, 0.05, env.flow_velocities_ned_m_s)
    np.testing.assert_allclose(got, np.array(s.current_N) + np.array(s.wind_N), rtol=1e-12)



def test_relative_motion_wave_check_is_the_plants_wave_load_at_rest():
    """scripts/wave_model_check.py (docs/controller.md, "With waves") swaps strip theory's
    relative-motion wave load into a plant. For a hull at rest its first-order force must be
    the plant's own (the ω_e/ω factor is 1), and its orbital velocity ν_o must be the one whose
    time derivative × M gives the Froude–Krylov part C_b F_box = F × C_b / scale (sign and
    quadrature checked per DOF, to 1e-3 of the RMS force)."""
    from autopilot.config import load_config
    from scripts.wave_model_check import RelativeMotionWaves
    from sitl.plant import Plant

    cfg = load_config()
    wv = cfg.environment.waves
    plant_ref = Plant(cfg, seed=3)
    plant = Plant(cfg, seed=3)
    rm = RelativeMotionWaves(plant)
    p = plant.hull
    cb = p.mass_kg / (1025.0 * cfg.vessel.length_m * cfg.vessel.beam_m * cfg.vessel.draft_m)
    scales = (wv.first_order_scale_x, wv.first_order_scale_y, wv.first_order_scale_n)
    inertia = (p.mass_kg, p.mass_kg, p.izz_kg_m2)
    h = plant.h_s
    forces, derivs = [], []
    for k in range(1000, 3000, 7):
        for psi in (0.3, 1.9):
            f_ref = plant_ref.environment.wave_forces_step(k, 4.0, -2.0, psi, 0.0, 0.0)
            f = rm.wave_forces_step(k, 4.0, -2.0, psi, 0.0, 0.0)
            assert f == pytest.approx(f_ref, rel=1e-9, abs=1e-6)
            rm.wave_forces_step(k - 1, 4.0, -2.0, psi, 0.0, 0.0)
            before = rm.nu_o
            rm.wave_forces_step(k + 1, 4.0, -2.0, psi, 0.0, 0.0)
            after = rm.nu_o
            forces.append([f[i] * cb / scales[i] for i in range(3)])
            derivs.append([inertia[i] * (after[i] - before[i]) / (2 * h) for i in range(3)])
    forces, derivs = np.array(forces), np.array(derivs)
    rms = np.sqrt(np.mean(forces**2, axis=0))
    assert np.all(rms > 0)
    # central difference over ±h: error ≤ (ω h)²/6 ≈ 6e-4 of a component at ω = 6 rad/s
    assert np.all(np.max(np.abs(derivs - forces), axis=0) < 2e-3 * rms)
    # under way the diffraction part follows the encounter frequency: smaller in a following
    # sea (hull moving with the waves), larger in a head sea, than the plant's load
    chi = math.radians(wv.direction_deg) + math.pi
    for sdot, smaller in ((3.0, True), (-3.0, False)):
        xd, yd = sdot * math.cos(chi), sdot * math.sin(chi)
        ours = [rm.wave_forces_step(k, 0.0, 0.0, chi + 1.2, xd, yd)[1] for k in range(0, 4000, 3)]
        plant_y = [plant_ref.environment.wave_forces_step(k, 0.0, 0.0, chi + 1.2, xd, yd)[1]
                   for k in range(0, 4000, 3)]
        assert (np.std(ours) < 0.9 * np.std(plant_y)) == smaller


def test_no_waves_toggles_reach_the_can_plant_and_keep_current_and_wind(cfg):
    """``--no-waves`` (usv-sitl run, usv-demo): the CAN plant (PlantNode, through
    InProcessCanPlant) built with the waves toggled off has current and wind as configured and
    no wave load; without the toggles it has waves."""
    from sitl.environment import EnvironmentToggles
    from sitl.inprocess import InProcessCanPlant

    assert cfg.environment.waves.enabled  # the default sea has waves
    io = InProcessCanPlant(cfg, seed=3, toggles=EnvironmentToggles(waves=False))
    try:
        env = io.node.plant.environment
        assert env.current_on and env.wind_on and not env.waves_on
        assert env.wave_forces_step(0, 0.0, 0.0, 0.3, 0.0, 0.0) == (0.0,) * 6
    finally:
        io.close()
    io = InProcessCanPlant(cfg, seed=3)
    try:
        assert io.node.plant.environment.waves_on
    finally:
        io.close()


# --------------------------------------------------------------------------- yaw-moment demand
def _one_wave_cfg(raw_cfg):
    """One wave component near ω = 2 rad/s, nothing else."""
    return _cfg_with(raw_cfg, waves={"n_components": 1, "omega_min_rad_s": 2.0,
                                     "omega_max_rad_s": 2.001})


@pytest.mark.parametrize(("speed", "rel"), [(0.0, 45.0), (3.0, 45.0), (3.0, 135.0), (2.0, 30.0)])
def test_wave_yaw_moment_demand_is_the_single_waves_sinusoid_at_its_encounter_frequency(
        raw_cfg, speed, rel):
    from sitl.environment import wave_yaw_moment_demand

    cfg = _one_wave_cfg(raw_cfg)
    env = _env(cfg)
    w = float(env.wave_omega_rad_s[0])
    k = w * w / cfg.environment.gravity_m_s2
    w_e = abs(w - k * speed * math.cos(math.radians(rel)))  # β = rel: propagation off the bow
    probe = wave_yaw_moment_demand(cfg.environment, cfg.vessel, speed_m_s=speed,
                                   heading_rel_waves_deg=rel, rate_limit_Nm_s=1.0,
                                   duration_s=600.0, dt_s=0.02)
    amp_rate = math.sqrt(2.0) * probe["rate_rms_Nm_s"]
    half = wave_yaw_moment_demand(cfg.environment, cfg.vessel, speed_m_s=speed,
                                  heading_rel_waves_deg=rel, rate_limit_Nm_s=0.5 * amp_rate,
                                  duration_s=600.0, dt_s=0.02)
    assert probe["yaw_rms_Nm"] > 100.0
    assert probe["peak_encounter_hz"] == pytest.approx(w_e / (2 * math.pi), abs=2.0 / 600.0)
    # a sinusoid: its rate's RMS is ω_e times its own; |rate| > half its amplitude 2/3 of the time
    assert probe["rate_rms_Nm_s"] == pytest.approx(w_e * probe["yaw_rms_Nm"], rel=0.01)
    assert half["share_above_rate_limit"] == pytest.approx(2.0 / 3.0, abs=0.02)
    below = 1.0 if w_e / (2 * math.pi) < 0.25 else 0.0  # a single line, bar leakage
    assert probe["share_below_0_25_hz"] == pytest.approx(below, abs=0.01)


def test_wave_yaw_moment_demand_rejects_bad_arguments(cfg):
    from sitl.environment import wave_yaw_moment_demand

    ok = {"speed_m_s": 3.0, "heading_rel_waves_deg": 45.0, "rate_limit_Nm_s": 6800.0}
    for key, bad, phrase in (("speed_m_s", -1.0, "speed_m_s = -1.0: must be a finite number >= 0"),
                             ("rate_limit_Nm_s", 0.0, "rate_limit_Nm_s = 0.0: must be a finite"),
                             ("heading_rel_waves_deg", math.nan, "heading_rel_waves_deg"),
                             ("duration_s", 1.0, "at least 64 samples"),
                             ("dt_s", math.inf, "dt_s = inf"),
                             ("seed", -1, "seed must be an integer >= 0, got -1")):
        with pytest.raises(ValueError, match=re.escape(phrase)):
            wave_yaw_moment_demand(cfg.environment, cfg.vessel, **{**ok, key: bad})


def test_wave_yaw_moment_demand_in_head_seas_has_no_moment_and_no_peak(cfg):
    from sitl.environment import wave_yaw_moment_demand

    d = wave_yaw_moment_demand(cfg.environment, cfg.vessel, speed_m_s=3.0,
                               heading_rel_waves_deg=180.0, rate_limit_Nm_s=6800.0,
                               duration_s=60.0)
    assert d["yaw_rms_Nm"] < 1e-6 and d["share_above_rate_limit"] == 0.0
    assert d["peak_encounter_hz"] == 0.0 and d["share_below_0_25_hz"] == 0.0
