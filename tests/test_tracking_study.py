"""scripts/tracking_study.py: the tracking figures of docs/guidance.md over seeds, one command."""

from __future__ import annotations

from pathlib import Path

import pytest

from scripts.tracking_study import main, parse_speeds, summarise


def test_speeds_parse_and_bad_ones_say_what_is_allowed():
    assert parse_speeds("2,3,4") == [2.0, 3.0, 4.0]
    for bad in ("", "x", "0", "7", "nan", "2,inf"):
        with pytest.raises(ValueError, match=r"cruise .*m/s"):
            parse_speeds(bad)


@pytest.mark.parametrize(("argv", "phrase"), [
    (["--controllers", "asmc"], "give one or more of rdo-mpc, los-pid"),
    (["--controllers", ","], "give one or more of"),
    (["--cruise", "9"], "each in (0, 6] m/s"),
    (["--seeds", "x"], "expected a range like 1-10"),
    (["--jobs", "0"], "--jobs must be >= 1")])
def test_bad_arguments_exit_2_with_the_reason(argv, phrase, capsys):
    assert main(argv) == 2
    assert phrase in capsys.readouterr().err


def _run(c, u, seed, rms, mx, plan=None, t=300.0, done=True, path=None):
    prms, pmax = path if path is not None else (None, None)
    return {"controller_asked": c, "cruise_m_s": u, "seed": seed, "completed": done,
            "rms_cross_track_m": rms, "max_cross_track_m": mx, "rms_cross_track_to_plan_m": plan,
            "rms_path_error_m": prms, "max_path_error_m": pmax,
            "worst_turn_overshoot_m": mx / 2, "sim_time_s": t}


def test_summary_counts_lost_seeds_and_the_target_only_for_the_rdo_mpc_at_3_m_s():
    runs = [_run("rdo-mpc", 3.0, 1, 1.2, 4.0, 0.9), _run("rdo-mpc", 3.0, 2, 1.4, 6.0, 1.0),
            _run("rdo-mpc", 3.0, 3, 20.0, 80.0, 9.0, done=False),
            _run("rdo-mpc", 2.0, 1, 1.0, 3.0, 0.5),
            _run("los-pid", 3.0, 1, 1.0, 3.0)]
    rows = {(r["controller"], r["cruise_m_s"]): r for r in summarise(
        runs, ["rdo-mpc", "los-pid"], [2.0, 3.0])}
    r = rows[("rdo-mpc", 3.0)]
    assert r["median_rms_m"] == 1.4 and r["median_max_m"] == 6.0 and r["worst_max_m"] == 80.0
    assert r["lost"] == 1 and r["completed"] == 2
    assert r["target_met"] == 1  # seed 1 only: seed 2's max is over 5 m, seed 3 lost
    assert r["median_rms_to_plan_m"] == 1.0 and r["worst_turn_overshoot_m"] == 40.0
    assert rows[("rdo-mpc", 2.0)]["target_met"] is None  # the target is the 3 m/s one
    assert rows[("los-pid", 3.0)]["target_met"] is None
    assert rows[("los-pid", 3.0)]["median_rms_to_plan_m"] is None  # the LOS + PID has no plan
    assert r["track_alarms"] is None  # these runs did not record the off-track alarm
    assert r["runs_with_track_alarms"] is None


def test_summary_counts_the_off_track_alarms_and_the_runs_that_sounded_them():
    runs = [{**_run("los-pid", 4.0, s, 9.0, 25.0), "track_alarms": n}
            for s, n in ((1, 2), (2, 0), (3, 1))]
    (r,) = summarise(runs, ["los-pid"], [4.0])
    assert r["track_alarms"] == 3 and r["runs_with_track_alarms"] == 2


def test_no_waves_reaches_the_run_and_excludes_calm(monkeypatch, capsys):
    import sitl.usv_demo
    from scripts.tracking_study import one_run

    seen = {}

    def fake(run_dir, **kw):
        seen.update(kw)
        return {"rms_cross_track_m": 1.0}, True

    monkeypatch.setattr(sitl.usv_demo, "run_inprocess", fake)
    r = one_run(("rdo-mpc", 3.0, 7, False, "filter", True, False, "filter", None, None))
    assert seen["no_waves"] is True and seen["calm"] is False and seen["seed"] == 7
    assert seen["wave_preview"] is False and seen["current"] == "filter"
    assert seen["controller_config"] is None and seen["guidance_config"] is None
    assert r["rms_cross_track_m"] == 1.0 and r["completed"] is True
    one_run(("los-pid", 2.0, 1, True, "truth", False, False, "filter", None, None))
    assert seen["no_waves"] is False and seen["calm"] is True and seen["nav"] == "truth"
    one_run(("rdo-mpc", 3.0, 2, False, "filter", False, True, "truth", "/a/c.yaml",
             "/a/g.yaml"))
    assert seen["wave_preview"] is True and seen["current"] == "truth"
    assert seen["controller_config"] == Path("/a/c.yaml")
    assert seen["guidance_config"] == Path("/a/g.yaml")
    with pytest.raises(SystemExit) as exc:
        main(["--calm", "--no-waves"])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_wave_preview_is_the_rdo_mpcs_only(capsys):
    assert main(["--wave-preview", "--controllers", "rdo-mpc,los-pid", "--seeds", "1"]) == 2
    assert "--wave-preview needs --controllers rdo-mpc" in capsys.readouterr().err


def test_the_target_is_counted_on_the_path_error_too_when_every_run_has_it():
    runs = [_run("rdo-mpc", 3.0, 1, 1.6, 7.0, path=(1.3, 4.8)),  # the legs' switch floor only
            _run("rdo-mpc", 3.0, 2, 1.4, 6.9, path=(1.2, 5.3)),
            _run("rdo-mpc", 3.0, 3, 1.2, 6.8, path=(1.6, 4.0)),
            _run("rdo-mpc", 3.0, 4, 1.7, 6.5, path=(1.4, 4.9))]
    (r,) = summarise(runs, ["rdo-mpc"], [3.0])
    assert r["target_met"] == 0 and r["target_met_path"] == 2  # seeds 1 and 4
    assert r["median_path_rms_m"] == 1.35 and r["median_path_max_m"] == 4.85
    # a run without the path figures (a summary from before they existed): none counted
    (r,) = summarise([*runs, _run("rdo-mpc", 3.0, 5, 1.0, 3.0)], ["rdo-mpc"], [3.0])
    assert r["target_met_path"] is None and r["median_path_rms_m"] is None


def test_a_bad_config_file_is_named_before_any_run(tmp_path, capsys):
    """--controller-config / --guidance-config are read and checked first: a missing file or an
    unknown key exits 2 with the flag and the reason, before a single mission runs."""
    from explorer_config import default_path

    assert main(["--guidance-config", str(tmp_path / "none.yaml"), "--seeds", "1"]) == 2
    assert "--guidance-config:" in capsys.readouterr().err
    bad = tmp_path / "guidance.yaml"
    bad.write_text(default_path("guidance.yaml").read_text().replace(
        "\n  prediction: incremental\n", "\n  prediction: incremental\n  predicton: rti\n"))
    assert main(["--guidance-config", str(bad), "--seeds", "1"]) == 2
    err = capsys.readouterr().err
    assert "--guidance-config:" in err and "predicton" in err
    ctl = tmp_path / "controller.yaml"
    ctl.write_text("ours: {}\n")
    assert main(["--controller-config", str(ctl), "--seeds", "1"]) == 2
    assert "--controller-config:" in capsys.readouterr().err
