"""The feasible catch-up (autopilot/guidance/catch_up.py) and its use in the scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.config import ConfigError, load_config
from autopilot.control.params import load_controller_config
from autopilot.guidance.catch_up import CatchUpSettings, along_track_start, catch_up_reference
from autopilot.messages import VesselState
from autopilot.trajectory import (
    _FIELDS,
    Trajectory,
    curvature_reference,
    large_manoeuvre_reference,
    sinusoid_reference,
)
from sitl.scenarios import run_scenario

GS = CatchUpSettings(natural_frequency_rad_s=0.4, accel_max_m_s2=0.8, decel_max_m_s2=0.6,
                     speed_max_m_s=6.0, jerk_max_m_s3=0.29)


def _state(x=0.0, y=0.0, psi=0.0, u=0.0, v=0.0):
    return VesselState(t_s=0.0, x_m=x, y_m=y, psi_rad=psi, u_m_s=u, v_m_s=v, r_rad_s=0.0)


def test_on_the_reference_at_its_speed_is_the_reference_itself():
    ref = sinusoid_reference(60.0)
    r0 = ref.sample(0.0)
    g = catch_up_reference(ref, 0.0, r0.u_m_s, GS)
    assert np.array_equal(g.grid_values(), ref.grid_values())


@pytest.mark.parametrize("make", [curvature_reference, large_manoeuvre_reference])
def test_catch_up_from_rest_keeps_the_limits_and_merges(make):
    ref = make()
    g = catch_up_reference(ref, 5.0, 0.0, GS)
    t = ref.t_grid_s
    d = g.sample_many(t)
    u, a = d[3], d[6]
    dt = t[1] - t[0]
    # starts at the boat: 5 m along the path, at rest
    assert u[0] == 0.0
    assert math.hypot(d[0, 0] - 5.0, d[1, 0]) < 1e-3
    # within the hull's means (the grid's own finite differences, 1 % numerical slack)
    # (the jerk-limited approach of the speed limit overshoots it by the grid's discretisation)
    assert u.max() <= GS.speed_max_m_s + 0.01
    assert u.min() >= 0.0
    assert a.max() <= GS.accel_max_m_s2 * 1.01 and a.min() >= -GS.decel_max_m_s2 * 1.01
    jerk = np.diff(a) / dt
    assert np.abs(jerk).max() <= GS.jerk_max_m_s3 * 1.01
    # the speed is the integral of the acceleration it reports (to 1 mm/s over the run)
    assert np.abs(np.cumsum(a[:-1] * dt) - u[1:]).max() < 1e-2
    # the virtual vessel sails the reference's own path: ẋ = u cos ψ, ẏ = u sin ψ
    vx = np.gradient(d[0], dt)
    vy = np.gradient(d[1], dt)
    assert np.abs(vx - u * np.cos(d[2]))[1:-1].max() < 2e-3
    assert np.abs(vy - u * np.sin(d[2]))[1:-1].max() < 2e-3
    # r = ψ̇ on the same pace
    assert np.abs(np.gradient(d[2], dt) - d[5])[1:-1].max() < 1e-3
    # and from the merge on it *is* the reference (within the first 60 s here)
    late = t >= 60.0
    assert np.array_equal(g.grid_values()[:, late], ref.grid_values()[:, late])


def test_the_virtual_vessel_falls_behind_then_catches_up():
    ref = curvature_reference()
    g = catch_up_reference(ref, 5.0, 0.0, GS)
    t = np.array([0.0, 5.0, 10.0, 20.0])
    lag = [math.hypot(*(ref.sample_many([x])[:2, 0] - g.sample_many([x])[:2, 0])) for x in t]
    assert lag[0] == pytest.approx(5.0, abs=1e-3)  # ahead by 5 m at the start
    assert lag[2] > 10.0  # at rest it cannot keep up with a 5 m/s reference
    assert lag[3] < lag[2]  # then it closes the gap


def test_along_track_start_projects_on_the_start_tangent_and_clamps():
    ref = curvature_reference(20.0)  # starts at (0, 0) heading north
    assert along_track_start(ref, _state(x=5.0, y=2.0)) == pytest.approx((5.0, 0.0))
    assert along_track_start(ref, _state(x=3.0, u=2.0)) == pytest.approx((3.0, 2.0))
    # heading east at 2 m/s: no speed along a north-going path
    assert along_track_start(ref, _state(psi=math.pi / 2, u=2.0))[1] == pytest.approx(0.0,
                                                                                     abs=1e-12)
    # behind the start, or backing: the virtual vessel starts at the reference's start, at rest
    assert along_track_start(ref, _state(x=-4.0, u=-1.0)) == (0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        along_track_start(ref, _state(x=float("nan")))


@pytest.mark.parametrize("field,value", [
    ("natural_frequency_rad_s", 0.0), ("accel_max_m_s2", -1.0), ("decel_max_m_s2", float("inf")),
    ("speed_max_m_s", float("nan")), ("jerk_max_m_s3", 0.0)])
def test_bad_settings_name_the_key(field, value):
    kw = dict(natural_frequency_rad_s=0.4, accel_max_m_s2=0.8, decel_max_m_s2=0.6,
              speed_max_m_s=6.0, jerk_max_m_s3=0.29)
    kw[field] = value
    with pytest.raises(ValueError, match=field):
        CatchUpSettings(**kw)


def test_bad_start_and_a_reference_that_stops_are_errors():
    ref = curvature_reference(20.0)
    with pytest.raises(ValueError, match="s0_m"):
        catch_up_reference(ref, -1.0, 0.0, GS)
    with pytest.raises(ValueError, match="u0_m_s"):
        catch_up_reference(ref, 0.0, float("nan"), GS)
    t = np.linspace(0.0, 10.0, 101)
    arrays = {f: np.zeros_like(t) for f in ("x_m", "y_m", "psi_rad", "u_m_s", "v_m_s",
                                            "r_rad_s", "u_dot_m_s2", "r_dot_rad_s2")}
    arrays["u_m_s"] = np.where(t < 5.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="moves forward"):
        catch_up_reference(Trajectory(t, arrays, "stops"), 0.0, 0.0, GS)
    with pytest.raises(TypeError):
        catch_up_reference(ref, 0.0, 0.0, {"speed_max_m_s": 6.0})


def test_governor_block_rejects_unknown_keys_and_bad_values(tmp_path):
    from pathlib import Path

    from autopilot.control.params import DEFAULT_CONTROLLER_CONFIG

    text = Path(DEFAULT_CONTROLLER_CONFIG).read_text()
    bad = tmp_path / "c.yaml"
    bad.write_text(text.replace("    jerk_max_m_s3: 0.29\n", "    jerk_max_m_s3: 0.29\n"
                                "    jerkk: 1.0\n", 1))
    with pytest.raises(ConfigError, match="jerkk"):
        load_controller_config(bad)
    bad.write_text(text.replace("speed_max_m_s: 6.0", "speed_max_m_s: -6.0"))
    with pytest.raises(ConfigError, match="speed_max_m_s"):
        load_controller_config(bad)


def test_shipped_sets_governor_on_for_ours_off_as_printed():
    cc = load_controller_config()
    assert cc.ours.governor.enabled and not cc.as_printed.governor.enabled


def test_governor_holds_test2_where_the_bare_reference_loses_it():
    """Test 2, seed 2, current and wind: given the paper's reference as it stands the RDO-MPC
    catches up at over 8 m/s from rest and loses the heading (docs/controller.md); with the
    catch-up it holds. Both runs are scored against the paper's reference."""
    cfg = load_config()
    bare = run_scenario(cfg, "test2", "rdo-mpc", seed=2, waves=False, governor=False)
    gov = run_scenario(cfg, "test2", "rdo-mpc", seed=2, waves=False)
    assert gov.metrics["governor"] and not bare.metrics["governor"]
    assert bare.metrics["lost_track"]
    assert not gov.metrics["lost_track"]
    assert gov.metrics["max_abs_cross_track_m"] < 3.0
    # scored against the paper's reference: the first period's error is the paper's X(0)
    # (5 m ahead, 2 m aside) moved by one period, not the virtual vessel's (which starts at
    # the boat, 0 m along)
    for r in (bare, gov):
        assert r.log.err[0][0] == pytest.approx(4.5, abs=0.05)
        assert r.log.err[0][1] == pytest.approx(2.0, abs=0.05)
    assert gov.metrics["actuator_violations"] == {"magnitude": 0, "rate": 0}


def test_applies_to_names_are_checked_and_asmc_keeps_its_own_guidance():
    cfg = load_config()
    cc = load_controller_config()
    gov = cc.ours.governor.model_copy(update={"applies_to": ["rdo-mpc", "pid"]})
    bad = cc.model_copy(update={"ours": cc.ours.model_copy(update={"governor": gov})})
    with pytest.raises(ValueError, match="pid"):
        run_scenario(cfg, "test1", "mpc", duration_s=1.0, controller_cfg=bad)
    r = run_scenario(cfg, "test2", "asmc", duration_s=1.0, environment=False)
    assert not r.metrics["governor"]
    r = run_scenario(cfg, "test2", "mpc", duration_s=1.0, environment=False)
    assert r.metrics["governor"]
    r = run_scenario(cfg, "test2", "mpc", duration_s=1.0, environment=False, as_printed=True)
    assert not r.metrics["governor"]
    # Test 1 starts 1.28 m/s short of its reference: below min_speed_deficit_m_s (2 m/s)
    r = run_scenario(cfg, "test1", "mpc", duration_s=1.0, environment=False)
    assert not r.metrics["governor"]
    r = run_scenario(cfg, "test1", "mpc", duration_s=1.0, environment=False, governor=True)
    assert r.metrics["governor"]


def test_on_reference_start_moves_with_the_water_and_holds_test2():
    """The diagnostic start: on the reference's pose, at u_d through the water (so the velocity
    over ground is u_d plus the current). From there the default RDO-MPC holds Test 2 with
    current and wind (docs/controller.md: the catch-up, not the tracking, lost it)."""
    cfg = load_config()
    r = run_scenario(cfg, "test2", "rdo-mpc", seed=1, waves=False, start="on-reference",
                     duration_s=60.0)
    assert r.metrics["start"] == "on-reference" and not r.metrics["governor"]
    x0, y0, _ = r.log.pose[0]
    assert math.hypot(x0 - 0.5, y0) < 0.3  # one period along the reference at ≈ 5 m/s
    assert not r.metrics["lost_track"]
    assert r.metrics["max_abs_cross_track_m"] < 2.5
    with pytest.raises(ValueError, match="start must be one of"):
        run_scenario(cfg, "test2", "rdo-mpc", duration_s=1.0, start="moving")


@pytest.mark.parametrize("controller", ["rdo-mpc", "los-pid"])
def test_on_reference_start_is_trimmed(controller, monkeypatch):
    """On the reference means sailing it: the drives start at the straight-line thrust for u_d
    (X_u u + X_|u|u u² = 3375 N at 5 m/s) and the controller is told that thrust was applied,
    so in calm water the boat neither slows nor waits for its thrust. Before, the drives started
    at zero and the controllers from a zero previous input: u fell to 4.72 m/s within 2 s."""
    import sitl.scenarios as scen

    samples = []
    plant_step = scen.Plant.step

    def step(self, cmd, dt_s):
        samples.append(plant_step(self, cmd, dt_s))
        return samples[-1]

    monkeypatch.setattr(scen.Plant, "step", step)
    r = run_scenario(load_config(), "test2", controller, seed=1, environment=False,
                     start="on-reference", duration_s=5.0)
    trim_N = 200.0 * 5.0 + 95.0 * 25.0  # Table 1's X_u, X_|u|u at u_d = 5 m/s
    assert samples[0].tau_actuator_N[0] == pytest.approx(trim_N, rel=0.01)
    assert max(abs(s.state.u_m_s - 5.0) for s in samples) < 0.01
    assert r.metrics["max_abs_cross_track_m"] < 0.1


def test_run_cli_start_and_governor_options(capsys):
    """`usv-sim run --start` takes only the named starts (the error lists them); `--no-governor`
    reaches the run (its summary line says governor off)."""
    from sitl.cli import main

    with pytest.raises(SystemExit) as e:
        main(["run", "test2", "--controller", "mpc", "--start", "moving"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "'moving'" in err and "paper" in err and "on-reference" in err
    assert main(["run", "test2", "--controller", "mpc", "--no-governor", "--calm"]) == 0
    assert "governor off" in capsys.readouterr().out


def test_the_catch_up_reference_says_when_it_ends():
    """The re-timed reference carries the merge time; from then on it is the reference."""
    ref = curvature_reference()
    g = catch_up_reference(ref, 5.0, 0.0, GS)
    end = g.catch_up_end_s
    assert end is not None and 30.0 < end < 90.0
    t = ref.t_grid_s
    after, before = t >= end, t < end
    assert np.array_equal(g.grid_values()[:, after], ref.grid_values()[:, after])
    # just before the merge it still differs (the virtual vessel is not yet there)
    assert not np.array_equal(g.grid_values()[:, before][:, -5:],
                              ref.grid_values()[:, before][:, -5:])
    # a start on the reference merges at once; a plain reference is no catch-up
    assert catch_up_reference(ref, 0.0, ref.sample(0.0).u_m_s, GS).catch_up_end_s == t[0]
    assert ref.catch_up_end_s is None
    arrays = dict(zip(_FIELDS, ref.grid_values(), strict=True))
    with pytest.raises(ValueError, match="catch_up_end_s"):
        Trajectory(t, arrays, "bad", catch_up_end_s=float("nan"))


@pytest.mark.parametrize("prestabilise", [False, True])
def test_the_mpc_uses_the_catch_up_weight_only_during_the_catch_up(prestabilise):
    """With the same state and the same reference values, a catch-up reference makes the MPC
    move τ_r harder (R on Δτ_r 0.04 against 0.1) until its end, and the same afterwards (both
    MPC formulations)."""
    from autopilot.control.params import build_mpc_family
    from autopilot.vessel import HullParams
    from sitl.scenarios import input_limits

    cfg = load_config()
    hull = HullParams.from_config(cfg.vessel)
    limits = input_limits(cfg)
    cc = load_controller_config()
    assert cc.ours.mpc.r_tau_r_catch_up == pytest.approx(0.04)
    ours = cc.ours.model_copy(update={
        "mpc": cc.ours.mpc.model_copy(update={"prestabilise": prestabilise})})
    ref = sinusoid_reference(60.0)
    t = ref.t_grid_s
    arrays = dict(zip(_FIELDS, ref.grid_values(), strict=True))
    marked = Trajectory(t, arrays, "marked", catch_up_end_s=20.0)
    r10 = ref.sample(10.0)
    r30 = ref.sample(30.0)

    def first_move(reference, t_s, rp):
        ctrl = build_mpc_family("mpc", ours, hull, limits)
        # 0.3 rad off the reference's heading, on its position and speed
        s = VesselState(t_s=t_s, x_m=rp.x_m, y_m=rp.y_m, psi_rad=rp.psi_rad + 0.3,
                        u_m_s=rp.u_m_s, v_m_s=0.0, r_rad_s=rp.r_rad_s)
        out = ctrl.step(t_s, s, reference, None)
        return out.demand.tau_r_Nm, out.status["catch_up"]

    plain10, flag_p = first_move(ref, 10.0, r10)
    marked10, flag_m = first_move(marked, 10.0, r10)
    assert flag_m and not flag_p
    assert plain10 < 0.0 and marked10 < 0.0  # both turn back towards the reference heading
    assert abs(marked10) > abs(plain10) + 1.0  # harder with the lighter weight on Δτ_r
    plain30, _ = first_move(ref, 30.0, r30)
    marked30, flag30 = first_move(marked, 30.0, r30)
    assert not flag30 and marked30 == pytest.approx(plain30, abs=1e-9)


@pytest.mark.parametrize("seed", [1, 19, 36])
def test_test3_is_held_from_rest_across_the_current(seed):
    """Test 3 with current and wind from the paper's X(0): on these seeds the RDO-MPC lost the
    heading at the end of the acceleration (t ≈ 10 s) with R = 0.1 on Δτ_r during the catch-up,
    and holds with the catch-up's weight (config/controller.yaml, r_tau_r_catch_up)."""
    cfg = load_config()
    cc = load_controller_config()
    r = run_scenario(cfg, "test3", "rdo-mpc", seed=seed, waves=False)
    assert r.metrics["governor"]
    assert not r.metrics["lost_track"]
    assert r.metrics["max_abs_cross_track_m"] < 5.0
    assert r.metrics["actuator_violations"] == {"magnitude": 0, "rate": 0}
    # the same run with the paper's weight during the catch-up departs
    mpc = cc.ours.mpc.model_copy(update={"r_tau_r_catch_up": None})
    paper_r = cc.model_copy(update={"ours": cc.ours.model_copy(update={"mpc": mpc})})
    lost = run_scenario(cfg, "test3", "rdo-mpc", seed=seed, waves=False,
                        controller_cfg=paper_r)
    assert lost.metrics["lost_track"]


def test_catch_up_weight_config_errors_name_the_key(tmp_path):
    from pathlib import Path

    from autopilot.control.params import DEFAULT_CONTROLLER_CONFIG

    text = Path(DEFAULT_CONTROLLER_CONFIG).read_text()
    bad = tmp_path / "c.yaml"
    bad.write_text(text.replace("r_tau_r_catch_up: 0.04", "r_tau_r_catch_up: -0.04"))
    with pytest.raises(ConfigError, match="r_tau_r_catch_up"):
        load_controller_config(bad)
    bad.write_text(text.replace("    r_tau_r_catch_up: null", "", 1))
    with pytest.raises(ConfigError, match="r_tau_r_catch_up"):
        load_controller_config(bad)
    from autopilot.control.mpc import MpcSettings
    from autopilot.control.params import mpc_settings

    cc = load_controller_config()
    good = mpc_settings(cc.ours.mpc)
    for bad_value in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="r_tau_r_catch_up"):
            MpcSettings(**{**{k: getattr(good, k) for k in good.__slots__},
                           "r_tau_r_catch_up": bad_value})
