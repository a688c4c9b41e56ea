"""The lockstep runner, its metrics and the ``usv-sim run`` front end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from autopilot.control.base import InputLimits
from sitl.cli import main
from sitl.scenarios import RunLog, run_scenario, score_run

LIM = InputLimits(-9000.0, 12000.0, 20000.0, 3000.0, 5000.0)


def _log(demand, applied, err=None) -> RunLog:
    n = len(demand)
    log = RunLog()
    log.demand = [tuple(d) for d in demand]
    log.applied = [(a[0], 0.0, a[1]) for a in applied]
    log.err = err if err is not None else [(0.0, 0.0, 0.0)] * n
    log.step_ms = [0.1] * n
    return log


def test_cost_is_eq33_with_table3_weights():
    err = [(1.0, 2.0, 0.1), (0.5, -1.0, 0.0)]
    app = [(100.0, 0.0), (300.0, -200.0)]
    m = score_run(_log(app, app, err), LIM, 0.1, diverged=False)
    expected_err = 1e3 * (1 + 4 + 0.25 + 1) + 5e3 * 0.01
    expected_du = 0.1 * (100.0**2) + 0.1 * (200.0**2 + 200.0**2)
    assert m["error_cost"] == pytest.approx(expected_err)
    assert m["input_change_cost"] == pytest.approx(expected_du)
    assert m["cumulative_cost"] == pytest.approx(expected_err + expected_du)


def test_violations_counted_against_limits_and_previous_command():
    dem = [(0.0, 0.0), (299.0, 499.0), (13000.0, 0.0), (12000.0, 0.0), (12000.0, 25000.0)]
    app = [(0.0, 0.0), (299.0, 499.0), (12000.0, 0.0), (12000.0, 0.0), (12000.0, 20000.0)]
    m = score_run(_log(dem, app), LIM, 0.1, diverged=False)
    # step 2: 13 kN > 12 kN (magnitude) and +12.7 kN in one step (rate); step 4: 25 kN·m
    # (magnitude) and +25 kN·m (rate)
    assert m["actuator_violations"] == {"magnitude": 2, "rate": 2}


def test_lost_track_when_diverged_or_far():
    m = score_run(_log([(0, 0)], [(0, 0)], [(60.0, 0.0, 0.0)]), LIM, 0.1, diverged=False)
    assert m["lost_track"]
    m = score_run(_log([(0, 0)], [(0, 0)], [(1.0, 1.0, 0.0)]), LIM, 0.1, diverged=True)
    assert m["lost_track"]


def test_calm_test1_tracks_for_every_controller(cfg):
    """30 s of Test 1 in calm water: every controller closes from X(0) = [5, 2, 0, 0, 0, 0]
    to within 3 m and never asks the thrusters for more than they can give."""
    for ctrl in ("rdo-mpc", "mpc", "mpc-wf", "asmc", "los-pid"):
        r = run_scenario(cfg, "test1", ctrl, environment=False, duration_s=30.0)
        assert r.metrics["final_position_error_m"] < 3.0, (ctrl, r.metrics)
        assert r.metrics["actuator_violations"] == {"magnitude": 0, "rate": 0}, ctrl


def test_unknown_scenario_and_controller(cfg):
    with pytest.raises(ValueError, match="unknown scenario 'test9'"):
        run_scenario(cfg, "test9", "mpc")
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        run_scenario(cfg, "test1", "pid", duration_s=1.0)


def test_cli_run_writes_json_with_the_documented_keys(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(["run", "test1", "--controller", "los-pid", "--calm", "--json", str(out)])
    assert rc == 0
    data = json.loads(out.read_text())
    for key in ("scenario", "controller", "seed", "sim_time_s", "wall_time_s",
                "cumulative_cost", "rms_cross_track_m", "max_abs_cross_track_m",
                "rms_heading_error_rad", "actuator_violations", "qp", "step_time_ms",
                "lost_track"):
        assert key in data, key
    assert set(data["actuator_violations"]) == {"magnitude", "rate"}
    assert set(data["qp"]) >= {"solves", "not_solved", "max_slack"}
    assert set(data["step_time_ms"]) == {"median", "p99", "max"}
    assert data["sim_time_s"] == pytest.approx(200.0)
    assert np.isfinite(data["cumulative_cost"])


@pytest.mark.parametrize(
    ("argv", "phrase"),
    [
        (["run", "test1", "--controller", "mpc", "--seed", "-3"], "seed must be in"),
        (["run", "test1", "--controller", "mpc", "--rho-zeta", "nan"], "finite number >= 0"),
        (["run", "test7", "--controller", "mpc"], "invalid choice: 'test7'"),
        (["table4", "--seeds", "0"], "positive integer"),
    ],
)
def test_cli_bad_arguments_say_what_is_allowed(argv, phrase, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert phrase in capsys.readouterr().err


def test_cli_bad_config_for_control_commands(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("vessel: {}\n")
    for sub in (["run", "test1", "--controller", "mpc"], ["table4"], ["sensitivity"], ["bench"]):
        assert main(["--config", str(bad), *sub]) == 2
        assert "vessel.mass_kg" in capsys.readouterr().err


def test_table4_gains_skip_lost_tracks():
    from sitl.control_cli import table4_rows

    def run(scen, ctrl, seed, cost, lost=False):
        return {"scenario": scen, "controller": ctrl, "seed": seed, "cumulative_cost": cost,
                "error_cost": cost, "lost_track": lost,
                "actuator_violations": {"magnitude": 0, "rate": 0}}

    runs = []
    for ctrl in ("mpc", "mpc-wf", "asmc", "los-pid"):
        runs += [run("test1", ctrl, 1, 100.0), run("test1", ctrl, 2, 100.0, lost=True)]
        runs += [run("test2", ctrl, 1, 100.0, lost=True), run("test2", ctrl, 2, 100.0, True)]
    runs += [run("test1", "rdo-mpc", 1, 90.0), run("test1", "rdo-mpc", 2, 50.0)]
    runs += [run("test2", "rdo-mpc", 1, 90.0), run("test2", "rdo-mpc", 2, 50.0)]
    rows = {(r["test"], r["controller"]): r for r in table4_rows(runs, 2)}
    assert rows[(1, "mpc")]["rdo_mpc_gain_pct_median"] == pytest.approx(10.0)  # seed 2 skipped
    assert rows[(1, "mpc")]["gain_seeds"] == 1
    assert rows[(1, "mpc")]["lost_tracks"] == 1
    assert rows[(2, "mpc")]["rdo_mpc_gain_pct_median"] is None
    assert rows[(1, "rdo-mpc")]["cumulative_cost"] == pytest.approx(70.0)
