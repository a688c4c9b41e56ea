"""The mission oracle (sitl/mission_oracle.py): its reference, its sea, its objectives, its score.

The solves here are short (a few seconds of a straight reference), enough to show that each
objective does what it names and that the bound tightens and loosens as its inputs say; the
bound on the demonstration mission itself is a study (`scripts/mission_oracle_study.py`).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

from autopilot.config import load_config
from autopilot.flight_log import FlightLogRecord, FlightLogWriter
from sitl.environment import EnvironmentToggles
from sitl.oracle import record_disturbance

pytest.importorskip("casadi", reason="the oracle needs CasADi (the study extra)")

from sitl.mission_oracle import (
    MissionReference,
    oracle_limits,
    reference_from_flight_log,
    score_mission,
    solve_mission_oracle,
)

CFG = load_config()


def _log(path, n: int, *, t0: float = 0.45, ref_from: int = 2, step: float = 0.1,
         speed_from: int | None = None):
    """A flight log of ``n`` ticks whose reference (x = 2 t north) starts at tick ``ref_from``
    (its speed and yaw rate at ``speed_from``, default the same tick)."""
    nan = math.nan
    with FlightLogWriter(path, chunk_rows=7) as w:
        for k in range(n):
            vals = {f.name: 0.0 for f in dataclasses.fields(FlightLogRecord)}
            t = t0 + step * k
            has = k >= ref_from
            moves = k >= (ref_from if speed_from is None else speed_from)
            vals.update(t_s=t, qp_status="solved", x_ref_m=2.0 * t if has else nan,
                        y_ref_m=0.0 if has else nan, psi_ref_rad=0.0 if has else nan,
                        u_ref_m_s=2.0 if moves else nan, r_ref_rad_s=0.0 if moves else nan)
            w.write(FlightLogRecord(**vals))
    return path


def test_the_reference_is_the_logs_from_its_first_tick_with_one(tmp_path):
    ref = reference_from_flight_log(_log(tmp_path / "a.log", 40))
    assert ref.n == 37 and ref.t_s[0] == pytest.approx(0.65)
    assert np.allclose(ref.ref[0], 2.0 * ref.t_s) and np.allclose(ref.ref[1:], 0.0)
    assert ref.motion.shape == (2, 38)
    assert np.allclose(ref.motion[0], 2.0) and np.allclose(ref.motion[1], 0.0)
    short = reference_from_flight_log(tmp_path / "a.log", duration_s=1.0)
    assert short.n == 10 and short.t_s[-1] == pytest.approx(1.65)


def test_a_log_without_a_usable_reference_is_refused_with_the_reason(tmp_path):
    with pytest.raises(ValueError, match=r"no reference .* LOS \+ PID"):
        reference_from_flight_log(_log(tmp_path / "none.log", 10, ref_from=10))
    with pytest.raises(ValueError, match=r"0\.1 s apart"):
        reference_from_flight_log(_log(tmp_path / "fast.log", 10, step=0.05))
    with pytest.raises(ValueError, match="u_ref_m_s and r_ref_rad_s must be on every tick"):
        reference_from_flight_log(_log(tmp_path / "still.log", 10, speed_from=4))
    for bad in (0.0, -1.0, math.nan, 100.0, "3"):
        with pytest.raises(ValueError, match="duration_s must be a number of seconds in"):
            reference_from_flight_log(_log(tmp_path / f"d{bad}.log", 20), duration_s=bad)


def test_the_sea_is_the_plants_from_the_references_first_tick():
    toggles = EnvironmentToggles(current=True, wind=True, waves=False)
    whole = record_disturbance(CFG, 3, toggles, 25)
    later = record_disturbance(CFG, 3, toggles, 10, 1.5)
    assert np.allclose(later.flow, whole.flow[15:25])
    assert not np.allclose(later.flow, whole.flow[:10])
    for bad in (-0.1, 0.455, math.nan, "1"):
        with pytest.raises(ValueError, match="t0_s must be a time >= 0 on the plant's"):
            record_disturbance(CFG, 3, toggles, 5, bad)


def test_the_score_measures_from_the_legs_and_from_the_plan():
    t = np.arange(11) * 0.1
    ref = np.vstack([10.0 + 2.0 * t, np.zeros_like(t), np.zeros_like(t)])  # on leg 1
    s = score_mission(ref[0], ref[1] + 2.0, ref)  # 2 m east of it: right of a northward plan
    assert s["rms_path_error_m"] == pytest.approx(2.0)
    assert s["max_lateral_to_plan_m"] == pytest.approx(2.0)
    assert s["plan_max_path_error_m"] == pytest.approx(0.0, abs=1e-12)
    behind = score_mission(ref[0] - 3.0, ref[1], ref)
    assert behind["max_along_to_plan_m"] == pytest.approx(3.0)
    assert behind["max_path_error_m"] == pytest.approx(0.0, abs=1e-12)


def _straight(duration_s: float, t0_s: float = 10.0, accel_m_s2: float = 0.2
              ) -> MissionReference:
    """Gathering way north at ``accel_m_s2`` from rest: the oracle's start (at rest on it)
    fits."""
    t = t0_s + np.arange(round(duration_s / 0.1) + 1) * 0.1
    tau = t - t0_s
    return MissionReference(t_s=t, ref=np.vstack([accel_m_s2 / 2 * tau**2, 0 * tau, 0 * tau]))


def test_bad_arguments_are_named():
    ref = _straight(0.5)
    with pytest.raises(ValueError, match="objective must be one of"):
        solve_mission_oracle(CFG, ref, objective="mean")
    with pytest.raises(ValueError, match="along_max_m must be a finite distance"):
        solve_mission_oracle(CFG, ref, along_max_m=0.0)
    with pytest.raises(ValueError, match="max_iter must be an integer"):
        solve_mission_oracle(CFG, ref, max_iter=0)
    with pytest.raises(ValueError, match="waves and calm must be True or False"):
        solve_mission_oracle(CFG, ref, calm="yes")
    with pytest.raises(ValueError, match="tau_r_rate_Nm_s must be a finite rate"):
        oracle_limits(CFG, tau_r_rate_Nm_s=-1.0)
    with pytest.raises(ValueError, match=r"init must be \(states \(6, 8\)"):
        solve_mission_oracle(CFG, ref, init=(np.zeros((3, 8)), np.zeros((2, 2))))


@pytest.fixture(scope="module")
def sea_solves():
    ref = _straight(15.0)
    rms = solve_mission_oracle(CFG, ref, seed=2, waves=True, objective="rms")
    mx = solve_mission_oracle(CFG, ref, seed=2, waves=True, objective="max",
                              init=(rms["states"], rms["U_N"]))
    return ref, rms, mx


def test_in_calm_water_the_oracle_sails_a_straight_plan_exactly():
    o = solve_mission_oracle(CFG, _straight(5.0), calm=True)
    assert o["converged"] and o["max_defect"] < 1e-6
    assert o["max_lateral_to_plan_m"] < 1e-3
    assert o["max_along_to_plan_m"] < 0.5  # the thrust's ramp and lag from rest


def test_each_objective_is_the_best_at_what_it_names(sea_solves):
    _, rms, mx = sea_solves
    assert rms["converged"] and mx["converged"]
    assert rms["max_lateral_to_plan_m"] > 0.01  # the sea pushes the boat off
    assert mx["max_lateral_to_plan_m"] <= rms["max_lateral_to_plan_m"] + 1e-6
    assert rms["mean_square_m2"] <= mx["mean_square_m2"] + 1e-9
    assert mx["max_lateral_to_plan_m"] < rms["max_lateral_to_plan_m"] - 0.01


def test_slower_drives_give_a_looser_bound_and_the_limits_hold(sea_solves):
    ref, rms, _ = sea_solves
    lim = oracle_limits(CFG, tau_r_rate_Nm_s=50.0)  # next to no steering
    slow = solve_mission_oracle(CFG, ref, seed=2, waves=True, objective="rms", limits=lim,
                                init=(rms["states"], rms["U_N"]))
    assert slow["converged"] and slow["tau_r_rate_Nm_s"] == 50.0
    assert slow["rms_lateral_to_plan_m"] > 2.0 * rms["rms_lateral_to_plan_m"]
    du = np.diff(np.vstack([np.zeros((1, 2)), slow["U_N"]]), axis=0)
    assert np.max(np.abs(du[:, 1])) <= 50.0 * 0.1 + 1e-3  # IPOPT's bound tolerance
    assert np.max(np.abs(du[:, 0])) <= lim.tau_u_rate_N_s * 0.1 + 1e-3


def test_the_drives_shared_rate_holds_on_every_step_when_asked():
    ref = _straight(5.0, accel_m_s2=1.0)  # hard on the surge: its steps want the box's corners
    bd, step = CFG.thrusters.spacing_m, CFG.thrusters.thrust_rate_limit_N_s * 0.1

    def diamond(o):
        du = np.diff(np.vstack([np.zeros((1, 2)), o["U_N"]]), axis=0)
        return np.abs(du[:, 0]) / 2 + np.abs(du[:, 1]) / bd

    wide = oracle_limits(CFG, tau_u_rate_N_s=8000.0)  # the box beside the drives' 8 kN/s
    box = solve_mission_oracle(CFG, ref, seed=2, waves=True, objective="rms", limits=wide)
    shared = solve_mission_oracle(CFG, ref, seed=2, waves=True, objective="rms", limits=wide,
                                  drive_rates=True, init=(box["states"], box["U_N"]))
    assert box["converged"] and shared["converged"] and shared["drive_rates"] is True
    assert np.max(diamond(box)) > step + 1.0  # the box alone uses more than the drives have
    assert np.max(diamond(shared)) <= step + 1e-3
    assert shared["mean_square_m2"] >= box["mean_square_m2"] - 1e-9
    with pytest.raises(ValueError, match="drive_rates must be True or False"):
        solve_mission_oracle(CFG, ref, drive_rates=1)


def test_the_study_runs_resumes_and_names_bad_arguments(tmp_path, capsys):
    from scripts.mission_oracle_study import main

    log = _log(tmp_path / "plan.log", 20)
    out = tmp_path / "out"
    args = ["--reference", str(log), "--duration-s", "1.0", "--seeds", "1", "--runs",
            "oracle,causal,held,preview:3,motion:2,rdo-mpc,rdo-mpc-motion,rti-motion,"
            "rdo-mpc-motion+rti+current",
            "--horizon-steps", "5", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "oracle" in text and "causal" in text and "the plan itself from the legs" in text
    assert "held" in text and "preview:3" in text
    first = json.loads((out / "causal_s1.json").read_text())
    assert first["rms"]["horizon_steps"] == 5 and first["rms"]["knows_waves"] is False
    held = json.loads((out / "held_s1.json").read_text())["rms"]
    assert held["holds_wave_load"] is True and held["knows_waves"] is False
    reach = json.loads((out / "preview-p3_s1.json").read_text())["rms"]
    assert reach["knows_waves"] is True and reach["preview_steps"] == 3
    motion = json.loads((out / "motion-p2_s1.json").read_text())["rms"]
    assert motion["forecast_along"] == "present-motion" and motion["preview_steps"] == 2
    rdo = json.loads((out / "rdo-mpc_s1.json").read_text())["rms"]
    told = json.loads((out / "rdo-mpc-motion_s1.json").read_text())["rms"]
    assert rdo["controller"] == "rdo-mpc" and not rdo["knows_waves"] and told["knows_waves"]
    assert "rdo-mpc-motion" in text
    both = json.loads((out / "rdo-mpc-motion-rti-current_s1.json").read_text())["rms"]
    assert both["modifiers"] == ["rti", "current"] and both["knows_waves"]
    assert "rdo-mpc-motion+rti+current" in text
    # the modifiers change the controller: its moves differ from the unmodified run's
    moves = [np.load(out / f"{stem}_s1.npz")["U_N"] for stem in
             ("rdo-mpc-motion", "rdo-mpc-motion-rti-current")]
    assert np.max(np.abs(moves[0] - moves[1])) > 1.0
    rti = json.loads((out / "rti-motion_s1.json").read_text())["rms"]
    assert rti["controller"] == "rti-mpc" and rti["knows_waves"] and rti["horizon_steps"] == 5
    assert (out / "oracle_s1.npz").exists() and (out / "summary.json").exists()
    mtime = (out / "oracle_s1.json").stat().st_mtime_ns
    assert main(args) == 0  # resumed: nothing solved again
    assert (out / "oracle_s1.json").stat().st_mtime_ns == mtime
    for bad, phrase in ((["--runs", "oracle,nmpc"], "expected a comma list of"),
                        (["--runs", "preview:0"], "expected a comma list of"),
                        (["--runs", "preview:x"], "expected a comma list of"),
                        (["--runs", "motion:0"], "preview:P or motion:P"),
                        (["--runs", "rti:3"], "expected a comma list of"),
                        (["--runs", "rdo-mpc-sea"], "expected a comma list of"),
                        (["--runs", "rdo-mpc+rti+rti"], "optionally with +rti +current"),
                        (["--runs", "rdo-mpc+nmpc"], "optionally with +rti +current"),
                        (["--runs", "rti+current"], "optionally with +rti +current"),
                        (["--runs", "motion:9", "--horizon-steps", "5"],
                         "motion:9: the forecast's reach must be within --horizon-steps"),
                        (["--runs", "preview:9", "--horizon-steps", "5"],
                         "preview:9: the forecast's reach must be within --horizon-steps"),
                        (["--seeds", "x"], "expected a range like"),
                        (["--cruise", "9"], "--cruise must be in"),
                        (["--horizon-steps", "2"], "--horizon-steps must be in"),
                        (["--duration-s", "-1"], "--duration-s must be a number of seconds"),
                        (["--duration-s", "nan"], "--duration-s must be a number of seconds"),
                        (["--jobs", "0"], "--jobs must be >= 1"),
                        (["--reference", str(log), "--duration-s", "60"],
                         "duration_s must be a number of seconds in"),
                        (["--reference", str(tmp_path / "none")], "no such file")):
        assert main(["--out", str(out), *bad]) == 2
        assert phrase in capsys.readouterr().err


def test_the_causal_controller_keeps_the_box_and_is_told_the_waves_only_when_asked():
    """The plumbing of the receding-horizon run on a short plan (a short horizon: what it can
    do on the mission is the study's, docs/guidance.md "The bound on the mission")."""
    from sitl.mission_oracle import receding_horizon_run

    ref = _straight(3.0)
    blind = receding_horizon_run(CFG, ref, seed=2, knows_waves=False, horizon_steps=10)
    told = receding_horizon_run(CFG, ref, seed=2, knows_waves=True, horizon_steps=10)
    assert blind["solver_failures"] == 0 and told["solver_failures"] == 0
    assert blind["knows_waves"] is False and told["knows_waves"] is True
    assert len(blind["states"]) == ref.n + 1 and len(blind["U_N"]) == ref.n
    assert np.all(np.isfinite(blind["states"])) and blind["max_lateral_to_plan_m"] < 1.0
    assert np.max(np.abs(told["U_N"] - blind["U_N"])) > 10.0  # the waves change its moves
    du = np.diff(np.vstack([np.zeros((1, 2)), blind["U_N"]]), axis=0)
    lim = oracle_limits(CFG)
    assert np.max(np.abs(du[:, 1])) <= lim.tau_r_rate_Nm_s * 0.1 + 1e-3
    assert np.max(np.abs(du[:, 0])) <= lim.tau_u_rate_N_s * 0.1 + 1e-3
    with pytest.raises(ValueError, match="horizon_steps must be an integer in"):
        receding_horizon_run(CFG, ref, horizon_steps=2)
    with pytest.raises(ValueError, match="knows_waves must be True or False"):
        receding_horizon_run(CFG, ref, knows_waves="no")


def test_a_held_body_load_moves_the_hull_as_the_waves_load_it_stands_for():
    """The held-load model (``_model_functions(..., body_load=True)``, the ``held`` causal run):
    the waves' mean load over a period, taken off the sea and held in the body frame, moves the
    hull over that period as the waves did, within what the load's change inside the period
    explains; the same load with its sign or its axes wrong does not."""
    from autopilot.allocation import Allocator, ThrusterGeometry
    from autopilot.vessel import HullParams
    from sitl.oracle import _model_functions, side_force_table

    lim = oracle_limits(CFG)
    hull = HullParams.from_config(CFG.vessel)
    table = side_force_table(Allocator(ThrusterGeometry.from_config(CFG.thrusters)), lim)
    sea = record_disturbance(CFG, 2, EnvironmentToggles(current=True, wind=True, waves=True), 40)
    calm = dataclasses.replace(sea, waves_on=False)
    lag = CFG.thrusters.time_constant_s
    wavy, _ = _model_functions(hull, sea, lag, table, 1)
    flat, _ = _model_functions(hull, calm, lag, table, 1)
    held, _ = _model_functions(hull, calm, lag, table, 1, body_load=True)
    moved = []
    for k, psi in ((5, 0.3), (17, 2.5), (33, -1.9)):  # three headings, three moments
        s = np.array([3.0, -2.0, psi, 3.0, 0.2, 0.05, 6.0, 1.5])  # forces in kN
        u = np.array([6.2, 1.2])
        t = 0.1 * k
        with_waves, load_all = (np.array(v).ravel() for v in wavy(s, u, t, sea.flow[k]))
        _, load_flat = flat(s, u, t, sea.flow[k])
        wave_load = load_all - np.array(load_flat).ravel()
        assert np.max(np.abs(wave_load)) > 500.0  # a real wave load (N, N·m)
        same = np.array(held(s, u, t, sea.flow[k], wave_load)[0]).ravel()
        wrong_sign = np.array(held(s, u, t, sea.flow[k], -wave_load)[0]).ravel()
        swapped = np.array(held(s, u, t, sea.flow[k], wave_load[[1, 0, 2]])[0]).ravel()
        err = np.abs(same[3:6] - with_waves[3:6])
        moved.append(np.abs(with_waves[3:6] - np.array(flat(s, u, t, sea.flow[k])[0]).ravel()[3:6]))
        # the velocities over 0.1 s within a tenth of what the waves changed them by
        assert np.all(err <= 0.1 * moved[-1] + 1e-9), (err, moved[-1])
        assert np.max(np.abs(wrong_sign[3:6] - with_waves[3:6])) > 5 * np.max(err)
        assert np.max(np.abs(swapped[3:6] - with_waves[3:6])) > 5 * np.max(err)


def test_the_held_load_controller_is_neither_blind_nor_told_the_forecast():
    from sitl.mission_oracle import receding_horizon_run

    ref = _straight(3.0)
    blind = receding_horizon_run(CFG, ref, seed=2, horizon_steps=10)
    held = receding_horizon_run(CFG, ref, seed=2, holds_wave_load=True, horizon_steps=10)
    told = receding_horizon_run(CFG, ref, seed=2, knows_waves=True, horizon_steps=10)
    assert held["solver_failures"] == 0
    assert held["holds_wave_load"] is True and blind["holds_wave_load"] is False
    assert held["knows_waves"] is False
    # its first move is blind's (no load seen yet), its later moves answer the load it holds
    assert np.allclose(held["U_N"][0], blind["U_N"][0], atol=1e-3)
    assert np.max(np.abs(held["U_N"] - blind["U_N"])) > 10.0
    assert np.max(np.abs(held["U_N"] - told["U_N"])) > 10.0
    # what it held at step k is the waves' mean load over step k − 1, from the state and move
    # of that step (the sea's load less the wave-free model's)
    from autopilot.allocation import Allocator, ThrusterGeometry
    from autopilot.vessel import HullParams
    from sitl.oracle import _model_functions, side_force_table

    lim = oracle_limits(CFG)
    table = side_force_table(Allocator(ThrusterGeometry.from_config(CFG.thrusters)), lim)
    hull, lag = HullParams.from_config(CFG.vessel), CFG.thrusters.time_constant_s
    sea = record_disturbance(CFG, 2, EnvironmentToggles(current=True, wind=True, waves=True),
                             ref.n, float(ref.t_s[0]))
    wavy, _ = _model_functions(hull, sea, lag, table, 1)
    flat, _ = _model_functions(hull, dataclasses.replace(sea, waves_on=False), lag, table, 1)
    st = held["states"].copy()
    st[:, 6:] /= 1000.0  # the model's forces are in kN
    loads = held["wave_load_held"]
    assert loads.shape == (ref.n, 3) and np.all(loads[0] == 0.0)
    for k in (1, ref.n // 2, ref.n - 1):
        t = float(ref.t_s[0]) + 0.1 * (k - 1)
        u = held["U_N"][k - 1] / 1000.0
        true = (np.array(wavy(st[k - 1], u, t, sea.flow[k - 1])[1]).ravel()
                - np.array(flat(st[k - 1], u, t, sea.flow[k - 1])[1]).ravel())
        assert np.max(np.abs(true)) > 100.0
        assert np.allclose(loads[k], true, rtol=1e-6, atol=1e-3)
    assert "wave_load_held" not in blind
    with pytest.raises(ValueError, match="holds_wave_load must be True or False"):
        receding_horizon_run(CFG, ref, holds_wave_load=1)
    with pytest.raises(ValueError, match="knows_waves and holds_wave_load exclude each other"):
        receding_horizon_run(CFG, ref, knows_waves=True, holds_wave_load=True)


def test_the_forecasts_reach_ends_where_it_is_asked_to():
    """``preview_steps``: the waves known over the first P periods, then their last load held.
    The whole horizon is the full forecast; a shorter reach plans otherwise, and only a reach
    the horizon holds is allowed."""
    from sitl.mission_oracle import receding_horizon_run

    ref = _straight(3.0)

    def run(**kw):
        return receding_horizon_run(CFG, ref, seed=2, horizon_steps=10, **kw)

    told = run(knows_waves=True)
    whole = run(knows_waves=True, preview_steps=10)
    assert told["preview_steps"] == 10 and run()["preview_steps"] == 0
    assert np.allclose(whole["U_N"], told["U_N"], atol=1e-6)

    def off(r):  # RMS distance of a run's moves from the full forecast's (N, N·m)
        return float(np.sqrt(np.mean((r["U_N"] - told["U_N"]) ** 2)))

    # the longer the reach, the nearer the moves to the full forecast's (measured: blind
    # 6.1, held 5.0, reach 1 3.9, 2 2.8, 5 0.75)
    runs = [run(), run(holds_wave_load=True)] + [run(knows_waves=True, preview_steps=p)
                                                 for p in (1, 2, 5)]
    assert all(r["solver_failures"] == 0 for r in runs)
    d = [off(r) for r in runs]
    assert all(a > b for a, b in itertools.pairwise(d)) and d[-1] > 0.1, d
    for bad in (0, 11, 2.0, True):
        with pytest.raises(ValueError, match=r"preview_steps must be an integer in \[1, "):
            receding_horizon_run(CFG, ref, knows_waves=True, preview_steps=bad,
                                 horizon_steps=10)
    with pytest.raises(ValueError, match="preview_steps is the reach of the wave forecast"):
        receding_horizon_run(CFG, ref, preview_steps=3, horizon_steps=10)


def test_the_wave_load_function_is_the_plants():
    """sitl.oracle.wave_load_function: the seed's first-order and drift wave load, as the
    plant's Environment computes it, anywhere and at any heading; zero without waves."""
    from sitl.environment import Environment
    from sitl.oracle import wave_load_function

    toggles = EnvironmentToggles(current=True, wind=True, waves=True)
    sea = record_disturbance(CFG, 4, toggles, 3)
    env = Environment(CFG.environment, CFG.vessel, seed=4,
                      step_s=CFG.simulation.integration_step_s, toggles=toggles)
    f = wave_load_function(sea)
    for t, x, y, psi in ((0.0, 0.0, 0.0, 0.0), (37.3, 120.0, -45.0, 2.1), (150.0, -8.0, 60.0,
                                                                              -1.3)):
        w = env.wave_forces(t, x, y, psi)
        want = np.array([w[0] + w[3], w[1] + w[4], w[2] + w[5]])
        got = np.array(f(t, x, y, psi)).ravel()
        assert np.max(np.abs(want)) > 50.0
        assert np.allclose(got, want, rtol=1e-9, atol=1e-6)
    calm = wave_load_function(dataclasses.replace(sea, waves_on=False))
    assert np.all(np.array(calm(3.0, 1.0, 2.0, 0.5)) == 0.0)


def test_a_forecast_along_the_present_motion_is_the_waves_where_the_hull_would_be():
    """``forecast_along="present-motion"``: the waves over the horizon where the hull would be
    holding its present heading and velocity over ground, a load in time only (what the
    RDO-MPC's ``--wave-preview`` gets). Its first period's load is the waves' at the middle of
    the period, half a period along the present motion; it plans near the forecast along the
    prediction (measured 0.64 N RMS from it, blind 6.1) but not as it."""
    from sitl.mission_oracle import FORECAST_ALONG, receding_horizon_run
    from sitl.oracle import wave_load_function

    ref = _straight(3.0)

    def run(**kw):
        return receding_horizon_run(CFG, ref, seed=2, horizon_steps=10, **kw)

    told = run(knows_waves=True)
    along = run(knows_waves=True, forecast_along="present-motion")
    blind = run()
    assert along["solver_failures"] == 0 and along["forecast_along"] == "present-motion"
    assert told["forecast_along"] == "prediction" and blind["forecast_along"] is None

    def off(r):
        return float(np.sqrt(np.mean((r["U_N"] - told["U_N"]) ** 2)))

    assert 0.01 < off(along) < 0.3 * off(blind)
    sea = record_disturbance(CFG, 2, EnvironmentToggles(current=True, wind=True, waves=True),
                             ref.n, float(ref.t_s[0]))
    f = wave_load_function(sea)
    first = along["wave_forecast_first"]
    assert first.shape == (ref.n, 3)
    for k in (0, ref.n // 2, ref.n - 1):
        x, y, psi, u, v = along["states"][k, :5]
        half = 0.05
        xn = x + (u * math.cos(psi) - v * math.sin(psi)) * half
        yn = y + (u * math.sin(psi) + v * math.cos(psi)) * half
        want = np.array(f(float(ref.t_s[0]) + 0.1 * k + half, xn, yn, psi)).ravel()
        assert np.allclose(first[k], want, rtol=1e-9, atol=1e-6)
    assert FORECAST_ALONG == ("prediction", "present-motion")
    with pytest.raises(ValueError, match="forecast_along must be one of prediction, "):
        run(knows_waves=True, forecast_along="path")
    with pytest.raises(ValueError, match="forecast_along says where the forecast's waves"):
        run(forecast_along="present-motion")


def _straight_with_motion(duration_s: float, accel_m_s2: float = 0.2) -> MissionReference:
    ref = _straight(duration_s, accel_m_s2=accel_m_s2)
    tau = ref.t_s - ref.t_s[0]
    return MissionReference(t_s=ref.t_s, ref=ref.ref,
                            motion=np.vstack([accel_m_s2 * tau, 0.0 * tau]))


def _turning_with_motion(duration_s: float = 20.0) -> MissionReference:
    """Gathering way at 0.4 m/s² to 3 m/s, then a 30° turn to starboard (r_d a sin² pulse
    peaking at 10°/s, 9–15 s), integrated into (x_d, y_d, ψ_d)."""
    t = 10.0 + np.arange(round(duration_s / 0.1) + 1) * 0.1
    tau = t - t[0]
    u = np.minimum(0.4 * tau, 3.0)
    r = np.where((tau > 9.0) & (tau < 15.0),
                 math.radians(10.0) * np.sin(math.pi * (tau - 9.0) / 6.0) ** 2, 0.0)

    def integrate(rate):
        return np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * 0.1)])

    psi = integrate(r)
    x, y = integrate(u * np.cos(psi)), integrate(u * np.sin(psi))
    return MissionReference(t_s=t, ref=np.vstack([x, y, psi]), motion=np.vstack([u, r]))


def test_the_rdo_mpc_in_the_oracles_loop_tracks_in_calm_water_and_uses_the_forecast():
    """sitl.mission_oracle.rdo_mpc_run: the product's RDO-MPC on the oracle's plant and plan.
    In calm water (no waves, current or wind) it gathers way along a straight plan within
    centimetres; in the sea it drifts off it, and the forecast changes its moves."""
    from sitl.mission_oracle import rdo_mpc_run

    ref = _straight_with_motion(8.0)
    calm = rdo_mpc_run(CFG, ref, seed=2, waves=False, flow=False)
    assert calm["qp_unsolved"] == 0 and calm["controller"] == "rdo-mpc"
    assert calm["max_lateral_to_plan_m"] < 0.01 and calm["max_along_to_plan_m"] < 0.3
    assert calm["states"].shape == (ref.n + 1, 8) and calm["U_N"].shape == (ref.n, 2)
    sea = rdo_mpc_run(CFG, ref, seed=2)
    told = rdo_mpc_run(CFG, ref, seed=2, knows_waves=True)
    assert sea["max_lateral_to_plan_m"] > 0.05
    assert told["knows_waves"] is True and told["forecast_along"] == "present-motion"
    assert np.max(np.abs(told["U_N"][:, 1] - sea["U_N"][:, 1])) > 100.0


def test_the_rdo_mpc_run_names_bad_arguments():
    from sitl.mission_oracle import rdo_mpc_run

    ref = _straight_with_motion(1.0)
    with pytest.raises(ValueError, match="knows_waves tells the controller the plant's waves"):
        rdo_mpc_run(CFG, ref, knows_waves=True, waves=False)
    for name in ("knows_waves", "waves", "flow"):
        with pytest.raises(ValueError, match=f"{name} must be True or False"):
            rdo_mpc_run(CFG, ref, **{name: 1})
    with pytest.raises(ValueError, match="the RDO-MPC needs the plan's speed and yaw rate"):
        rdo_mpc_run(CFG, _straight(1.0))


def test_the_rdo_mpc_runs_prediction_check_compares_its_plan_with_the_plant():
    """``check_prediction``: the plant run over the horizon under the wrench the MPC planned,
    against what the MPC predicted. In a current and wind (no waves) a straight plan's heading
    is predicted within a quarter of a degree 1 s ahead, and the error grows with the reach
    (measured 0.25, 1.4, 3.7, 18° at 1, 2, 3, 6 s); in the sea the forecast halves the 3 s
    error (measured 18° against 35°)."""
    from sitl.mission_oracle import rdo_mpc_run

    ref = _straight_with_motion(8.0)
    flow = rdo_mpc_run(CFG, ref, seed=2, waves=False, check_prediction=True)
    e = flow["prediction_heading_error_deg"]
    assert e.shape == (ref.n, 60) and np.isfinite(e).all()
    assert flow["prediction_cross_error_m"].shape == (ref.n, 60)
    med = {k: v[0] for k, v in flow["prediction_summary"].items()}
    assert med["heading_deg_1s"] < 0.5
    assert med["heading_deg_1s"] < med["heading_deg_2s"] < med["heading_deg_3s"] \
        < med["heading_deg_6s"]
    blind = rdo_mpc_run(CFG, ref, seed=2, check_prediction=True)["prediction_summary"]
    told = rdo_mpc_run(CFG, ref, seed=2, knows_waves=True,
                       check_prediction=True)["prediction_summary"]
    assert told["heading_deg_3s"][0] < 0.7 * blind["heading_deg_3s"][0]
    assert "prediction_summary" not in rdo_mpc_run(CFG, _straight_with_motion(0.5), seed=2)
    # one period ahead, in calm water through a 30° turn, the prediction is the plant's to a
    # small fraction of the turn's 1° per period (measured 0.07° at most): the comparison
    # is made at the right time (one period late it read 0.96°)
    turn = rdo_mpc_run(CFG, _turning_with_motion(), seed=2, waves=False, flow=False,
                       check_prediction=True)
    assert np.max(np.abs(turn["prediction_heading_error_deg"][:, 0])) < 0.2
    with pytest.raises(ValueError, match="check_prediction must be True or False"):
        rdo_mpc_run(CFG, ref, check_prediction="yes")


def test_the_rti_mpc_plans_as_the_nonlinear_mpc_on_the_same_problem():
    """sitl.mission_oracle.rti_mpc_run: one QP per step, linearised along its own plan, on the
    nonlinear MPC's model, objective and box. On a short straight plan in the sea its moves
    are the nonlinear MPC's within a few per cent of what the forecast changes in them
    (measured: 0.14 N RMS told the waves along the present motion, 0.46 N blind, against 6.4 N
    between told and blind)."""
    from sitl.mission_oracle import receding_horizon_run, rti_mpc_run

    ref = _straight(3.0)

    def off(a, b):
        return float(np.sqrt(np.mean((a["U_N"] - b["U_N"]) ** 2)))

    nl_told = receding_horizon_run(CFG, ref, seed=2, knows_waves=True,
                                   forecast_along="present-motion", horizon_steps=10)
    nl_blind = receding_horizon_run(CFG, ref, seed=2, horizon_steps=10)
    told = rti_mpc_run(CFG, ref, seed=2, knows_waves=True, horizon_steps=10)
    blind = rti_mpc_run(CFG, ref, seed=2, horizon_steps=10)
    assert told["qp_failures"] == 0 and blind["qp_failures"] == 0
    assert told["controller"] == "rti-mpc" and told["forecast_along"] == "present-motion"
    assert blind["knows_waves"] is False and blind["forecast_along"] is None
    gap = off(nl_told, nl_blind)
    assert gap > 1.0
    assert off(told, nl_told) < 0.1 * gap and off(blind, nl_blind) < 0.2 * gap
    assert told["states"].shape == (ref.n + 1, 8) and told["U_N"].shape == (ref.n, 2)
    with pytest.raises(ValueError, match="knows_waves must be True or False"):
        rti_mpc_run(CFG, ref, knows_waves=1)
    for bad in (4, 601, 10.0, True):
        with pytest.raises(ValueError, match=r"horizon_steps must be an integer in \[5, 600\]"):
            rti_mpc_run(CFG, ref, horizon_steps=bad)
