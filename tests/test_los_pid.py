"""LOS-PID baseline: path projection, LOS geometry, anti-windup, limits, closed loop, config."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from autopilot.config import ConfigError
from autopilot.control.base import InputLimits
from autopilot.control.baselines import (
    DEFAULT_BASELINES_PATH,
    load_baselines_config,
    make_baseline,
)
from autopilot.control.los_pid import (
    LosPidController,
    LosPidParams,
    project_on_osculating_circle,
)
from autopilot.messages import VesselState, WrenchDemand
from tests.test_asmc import (  # the shared lockstep loop and fixtures
    DISTURBANCE,
    assert_within_limits,
    hull,
    limits,
    run_closed_loop,
    test1,
    test2,
)

__all__ = ["hull", "limits", "test1", "test2"]  # fixtures re-used from test_asmc


# --------------------------------------------------------------------------- pure maths
@pytest.mark.parametrize("kappa", [0.05, -0.05, 0.01])
@pytest.mark.parametrize(("sigma", "e"), [(3.0, 0.0), (-6.0, 1.5), (10.0, -2.0)])
def test_projection_is_exact_on_the_osculating_circle(kappa, sigma, e):
    """A point at arc σ and normal offset e from p_d on a circle comes back as (σ, e, κσ)."""
    radius = 1.0 / kappa
    phi = kappa * sigma
    # path point and starboard normal at arc σ, in the path frame at p_d (x tangent, y starboard)
    px, py = radius * math.sin(phi), radius * (1.0 - math.cos(phi))
    nx, ny = -math.sin(phi), math.cos(phi)
    s_m, e_m = px + e * nx, py + e * ny
    got = project_on_osculating_circle(s_m, e_m, kappa)
    assert got == pytest.approx((sigma, e, phi), abs=1e-9)


def test_projection_straight_path():
    assert project_on_osculating_circle(4.0, -1.0, 0.0) == (4.0, -1.0, 0.0)


def test_los_steers_back_towards_the_path(hull, limits, test1):
    """Boat 3 m to starboard of the path, on its heading: the LOS course points to port."""
    c = make_baseline("los-pid", hull, limits)
    ref = test1.sample(0.0)  # ψ_d ≈ 0.675 rad, starboard normal (−sin ψ_d, cos ψ_d)
    x = ref.x_m - 3.0 * math.sin(ref.psi_rad)
    y = ref.y_m + 3.0 * math.cos(ref.psi_rad)
    out = c.step(0.0, VesselState(0.0, x, y, ref.psi_rad, ref.u_m_s, 0.0, 0.0), test1, None)
    assert out.status["cross_track_m"] == pytest.approx(3.0, abs=1e-6)
    assert out.status["chi_los_rad"] < ref.psi_rad - 0.05
    assert out.status["r_cmd_rad_s"] < 0.0  # turn to port


# --------------------------------------------------------------------------- class behaviour
def test_name_period_and_status(hull, limits, test1):
    c = make_baseline("los-pid", hull, limits)
    assert c.name == "los-pid" and c.period_s == pytest.approx(0.1)
    out = c.step(0.0, VesselState(0.0, 1.0, 2.0, 0.0, 0.0, 0.0, 0.0), test1, None)
    for key in ("x_e_m", "y_e_m", "psi_e_rad", "along_track_m", "cross_track_m", "u_des_m_s",
                "int_ilos_m", "int_along_track_m_s", "int_speed_N", "int_yaw_rate_Nm",
                "saturated_u", "saturated_r", "speed_demand_clipped", "r_cmd_rad_s"):
        assert key in out.status, key
    assert abs(out.demand.tau_u_N) <= limits.tau_u_rate_N_s * 0.1 + 1e-9
    assert abs(out.demand.tau_r_Nm) <= limits.tau_r_rate_Nm_s * 0.1 + 1e-9


def test_rejects_wrong_params_type(hull, limits):
    with pytest.raises(TypeError, match="LosPidParams"):
        LosPidController(hull, limits, load_baselines_config().asmc)  # type: ignore[arg-type]


def test_speed_demand_is_reference_plus_bounded_catch_up(hull, limits, test2):
    """Far behind the reference the desired speed is u_d + the along-track limit, no more."""
    c = make_baseline("los-pid", hull, limits)
    ref = test2.sample(20.0)
    x = ref.x_m - 200.0 * math.cos(ref.psi_rad)
    y = ref.y_m - 200.0 * math.sin(ref.psi_rad)
    out = c.step(20.0, VesselState(20.0, x, y, ref.psi_rad, 5.0, 0.0, 0.0), test2, None)
    p = c.params
    assert out.status["u_des_m_s"] == pytest.approx(ref.u_m_s + p.along_track_speed_limit_m_s)
    assert out.status["speed_demand_clipped"]
    assert out.status["int_along_track_m_s"] == 0.0  # frozen while the demand is clipped


def test_anti_windup_when_saturated(hull, test1):
    """Held at tight limits, the yaw-rate and speed integrators do not wind up."""
    tight = InputLimits(-200.0, 200.0, 300.0, 3000.0, 5000.0)
    c = make_baseline("los-pid", hull, tight)
    ref = test1.sample(10.0)
    # 0.5 rad to starboard of the LOS course and 1 m/s too slow: both channels push the limits
    st = VesselState(10.0, ref.x_m, ref.y_m, ref.psi_rad + 0.5, ref.u_m_s - 1.0, 0.0, 0.0)
    prev = WrenchDemand(9.9, 200.0, -300.0)
    outs = [c.step(10.0, st, test1, prev) for _ in range(50)]
    assert all(o.status["saturated_u"] and o.status["saturated_r"] for o in outs)
    assert outs[-1].status["int_yaw_rate_Nm"] == 0.0
    assert outs[-1].status["int_speed_N"] == 0.0
    assert outs[-1].demand == WrenchDemand(10.0, 200.0, -300.0)


def test_integrator_acts_when_not_saturated(hull, limits, test1):
    """Counter-check of the test above: with room, a persistent speed error integrates."""
    c = make_baseline("los-pid", hull, limits)
    ref = test1.sample(10.0)
    st = VesselState(10.0, ref.x_m, ref.y_m, ref.psi_rad, ref.u_m_s - 0.2, 0.0, ref.r_rad_s)
    prev = None
    for _ in range(20):
        out = c.step(10.0, st, test1, prev)
        prev = out.demand
    assert out.status["int_speed_N"] > 0.0


# --------------------------------------------------------------------------- closed loop
def test_tracks_test1_calm_and_converges_from_x0(hull, limits, test1):
    run = run_closed_loop(make_baseline("los-pid", hull, limits), test1, hull, 200.0)
    t = run["t"]
    assert np.max(run["dist"][t >= 60.0]) < 1.5  # converged from 5.4 m within 60 s
    steady = t >= 100.0
    assert np.sqrt(np.mean(run["y_e"][steady] ** 2)) < 0.6  # m, steady RMS cross-track
    assert_within_limits(run, limits, 0.1)


def test_limits_hold_under_constant_disturbance(hull, limits, test2):
    c = make_baseline("los-pid", hull, limits)
    run = run_closed_loop(c, test2, hull, 80.0, DISTURBANCE)
    assert_within_limits(run, limits, c.period_s)
    assert np.max(run["tau_u"]) == pytest.approx(limits.tau_u_max_N)
    assert run["dist"][-1] < 5.0


@pytest.mark.slow
@pytest.mark.parametrize("disturbed", [False, True])
def test_test2_keeps_track(hull, limits, test2, disturbed):
    run = run_closed_loop(make_baseline("los-pid", hull, limits), test2, hull, 250.0,
                          DISTURBANCE if disturbed else (0.0, 0.0, 0.0))
    assert run["dist"][-1] < 50.0
    assert np.max(run["dist"][run["t"] >= 100.0]) < 2.0


# --------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("mutate", "key", "phrase"),
    [
        (lambda d: d["controller_baselines"]["los_pid"].__setitem__("lookahed_min_m", 5.0),
         "controller_baselines.los_pid.lookahed_min_m", "unknown key"),
        (lambda d: d["controller_baselines"]["los_pid"].__setitem__("lookahead_min_m", 0.0),
         "controller_baselines.los_pid.lookahead_min_m", "greater than 0"),
        (lambda d: d["controller_baselines"]["los_pid"].__setitem__("max_speed_m_s", 99.0),
         "controller_baselines.los_pid.max_speed_m_s", "less than or equal to 15"),
        (lambda d: d["controller_baselines"]["los_pid"].pop("sideslip_gain_kg"),
         "controller_baselines.los_pid.sideslip_gain_kg", "missing required key"),
        (lambda d: d["controller_baselines"].pop("los_pid"),
         "controller_baselines.los_pid", "missing required key"),
    ],
)
def test_bad_config_names_file_and_key(tmp_path: Path, mutate, key, phrase):
    data = yaml.safe_load(DEFAULT_BASELINES_PATH.read_text())
    mutate(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as exc:
        load_baselines_config(path)
    msg = str(exc.value)
    assert str(path) in msg and f"'{key}'" in msg and phrase in msg, msg


def test_duplicate_key_is_an_error(tmp_path: Path):
    text = DEFAULT_BASELINES_PATH.read_text().replace(
        "  los_pid:\n", "  los_pid:\n    period_s: 0.2\n", 1
    )
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="duplicate key 'period_s'"):
        load_baselines_config(path)


def test_params_strict_types():
    base = load_baselines_config().los_pid.model_dump()
    base["period_s"] = "0.1"
    with pytest.raises(ValueError, match="period_s"):
        LosPidParams.model_validate(base)
