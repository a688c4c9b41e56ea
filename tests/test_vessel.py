"""The hull model: the full matrix form agrees with Eq. 17, and the closed-form checks hold."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.vessel import (
    HullParams,
    coriolis_matrix,
    damping_matrix,
    mass_matrix,
    nu_dot_decoupled,
    nu_dot_matrix,
    steady_surge_speed_m_s,
    sway_yaw_growth_rate_s,
)


@pytest.fixture(scope="module")
def hull(cfg) -> HullParams:
    return HullParams.from_config(cfg.vessel)


def test_eq17_masses(hull):
    assert (hull.m11, hull.m22, hull.m33) == (10290.0, 20772.0, 43874.0)


def test_matrix_model_matches_decoupled_form(hull):
    rng = np.random.default_rng(7)
    m_inv = np.linalg.inv(mass_matrix(hull))
    for _ in range(500):
        nu = rng.uniform([-3, -2, -0.5], [10, 2, 0.5])
        tau = rng.uniform([-1e4, -2e3, -4e4], [1.3e4, 2e3, 4e4])
        np.testing.assert_allclose(
            nu_dot_matrix(hull, nu, tau, m_inv), nu_dot_decoupled(hull, nu, tau),
            rtol=1e-10, atol=1e-12,
        )


def test_coriolis_is_skew_and_damping_dissipative(hull):
    rng = np.random.default_rng(3)
    for _ in range(200):
        nu = rng.uniform(-5, 5, 3)
        c = coriolis_matrix(hull, nu)
        np.testing.assert_allclose(c, -c.T, atol=1e-9)
        assert nu @ c @ nu == pytest.approx(0.0, abs=1e-6)
        assert nu @ damping_matrix(hull, nu) @ nu >= 0.0


def test_steady_surge_speed_is_root_of_damping(hull):
    for thrust in (500.0, 6500.0, 13000.0):
        u = steady_surge_speed_m_s(hull, thrust)
        assert hull.x_u_kg_s * u + hull.x_uu_kg_m * u * u == pytest.approx(thrust, rel=1e-12)


def test_sway_yaw_mode_unstable_at_speed_as_documented(hull):
    # config/explorer.yaml documents these growth rates for the chosen Y_r, N_v.
    assert sway_yaw_growth_rate_s(hull, 0.0) < 0.0
    assert sway_yaw_growth_rate_s(hull, 1.0) == pytest.approx(0.038, abs=2e-3)
    assert sway_yaw_growth_rate_s(hull, 5.0) == pytest.approx(1.45, abs=1e-2)


def test_perturbation_pattern(hull):
    p = hull.perturbed(0.1)
    assert p.mass_kg == pytest.approx(1.1 * hull.mass_kg)
    assert p.x_u_kg_s == pytest.approx(0.9 * hull.x_u_kg_s)
    assert hull.perturbed(0.0) == hull
    with pytest.raises(ValueError, match=r"\[-0.5, 0.5\]"):
        hull.perturbed(0.7)
