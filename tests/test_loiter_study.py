"""scripts/loiter_study.py: the LOITER figures of docs/guidance.md over seeds, by one command."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from scripts.loiter_study import main, parse_entry, parse_seeds, summarise

ROOT = Path(__file__).resolve().parents[1]


def test_entries_and_seeds_parse_and_bad_ones_say_what_is_allowed():
    assert parse_entry("rest") == ("rest", 0.0)
    assert parse_entry("adrift10") == ("adrift", 10.0)
    assert parse_entry("auto2.5") == ("auto", 2.5)
    assert parse_entry("guided") == ("guided", 0.0)
    assert parse_seeds("1-3") == [1, 2, 3] and parse_seeds("4,2") == [4, 2]
    for bad in ("drift10", "auto", "auto9", "rest1", "guided2"):
        with pytest.raises(ValueError, match=r"entry|cruise speed"):
            parse_entry(bad)
    for bad in ("a-b", "", "-1,2"):
        with pytest.raises(ValueError, match="seeds"):
            parse_seeds(bad)


@pytest.mark.parametrize(("argv", "phrase"), [
    (["--entries", "calm"], "expected rest, adriftT"),
    (["--seeds", "x"], "expected a range like 1-10"),
    (["--loiter-s", "0"], "--loiter-s must be a positive"),
    (["--loiter-s", "nan"], "--loiter-s must be a positive"),
    (["--loiter-s", "inf"], "--loiter-s must be a positive"),
    (["--jobs", "0"], "--jobs must be >= 1")])
def test_bad_arguments_exit_2_with_the_reason(argv, phrase, capsys):
    assert main(argv) == 2
    assert phrase in capsys.readouterr().err


def test_summary_medians_and_the_3_m_count():
    runs = [{"entry": "rest", "seed": s, "p95_distance_m": v, "p95_distance_after_60s_m": w}
            for s, v, w in ((1, 2.0, 1.0), (2, 4.0, 3.5), (3, 3.0, 2.0))]
    (row,) = summarise(runs, ["rest"])
    assert row["median_p95_m"] == 3.0 and row["within_target"] == 2
    assert row["median_p95_after_60s_m"] == 2.0 and row["within_target_after_60s"] == 2
    assert row["median_max_first_40s_m"] is None  # LOITER entries do not report it
    guided = [{"entry": "guided", "seed": s, "p95_distance_m": 5.0,
               "p95_distance_after_60s_m": 3.0, "max_distance_first_40s_m": v}
              for s, v in ((1, 9.0), (2, 4.0), (3, 6.0))]
    (row,) = summarise(guided, ["guided"])
    assert row["median_max_first_40s_m"] == 6.0


def test_a_short_study_gives_what_usv_demo_gives(tmp_path):
    """One seed, 20 s from rest, in this process: the same p95 as run_inprocess itself (the
    runs are deterministic), written to the JSON file."""
    from sitl.usv_demo import run_inprocess

    out = tmp_path / "study.json"
    assert main(["--seeds", "1", "--entries", "rest", "--loiter-s", "20", "--jobs", "1",
                 "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    (run,) = data["runs"]
    direct, _ok = run_inprocess(tmp_path / "direct", controller="rdo-mpc", seed=1,
                                loiter_s=20.0, log=lambda _m: None)
    assert run["p95_distance_m"] == direct["p95_distance_m"]
    assert data["summary"][0]["median_p95_after_60s_m"] is None  # nothing after 60 s
    assert run["p95_estimate_distance_after_60s_m"] is None


@pytest.mark.slow
def test_an_under_way_entry_flies_the_mission_first():
    """autoU: 60 s of the mission in AUTO at U m/s, then LOITER under way at the stopping point
    (seed 1 at 2 m/s: 1.85 m/s at the switch, the point 7.1 m ahead)."""
    from scripts.loiter_study import one_run

    r = one_run(("auto2", 1, 10.0, False))
    assert r["entry"] == "auto2" and r["seed"] == 1
    assert r["speed_at_switch_m_s"] > 1.5 and r["hold_point_ahead_m"] > 3.0, r


@pytest.mark.slow
def test_the_printed_table_counts_seeds(tmp_path, capsys):
    """The printed line gives "on K/N" with N the number of seeds, for both columns."""
    assert main(["--seeds", "1", "--entries", "rest", "--loiter-s", "70", "--jobs", "1"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.count("/1") == 2, line


def test_no_waves_runs_in_current_and_wind_only():
    """--no-waves (the issue's setting): the plant runs without waves, as usv-demo --no-waves
    does; the default keeps them."""
    from scripts.loiter_study import one_run

    calm = one_run(("rest", 1, 5.0, True))
    sea = one_run(("rest", 1, 5.0, False))
    assert calm["waves"] is False and sea["waves"] is True
    assert calm["p95_distance_m"] != sea["p95_distance_m"]


def test_the_guided_entry_flies_guided_to_the_gateway_tests_point(monkeypatch):
    """``guided`` runs usv-demo's GUIDED hold to GUIDED_TARGET_NE_M with the hold time."""
    import sitl.usv_demo
    from scripts.loiter_study import GUIDED_TARGET_NE_M, one_run

    seen = {}

    def fake(run_dir, **kw):
        seen.update(kw)
        return {"p95_distance_m": 1.0, "max_distance_first_40s_m": 2.0}, True

    monkeypatch.setattr(sitl.usv_demo, "run_inprocess", fake)
    run = one_run(("guided", 3, 120.0, False))
    assert seen["guided_to_ne_m"] == GUIDED_TARGET_NE_M == (28.0, 28.0)
    assert seen["loiter_s"] == 120.0 and seen["seed"] == 3
    assert "loiter_from_auto_s" not in seen and "loiter_after_s" not in seen
    assert run["max_distance_first_40s_m"] == 2.0


def test_the_mission_controllers_files_reach_every_run(tmp_path, monkeypatch):
    """--guidance-config: each run flies on that file (here the RTI prediction), given relative
    and recorded with its absolute path (a Dask worker may run elsewhere); without it the
    shipped file (the paper's incremental prediction)."""
    text = (ROOT / "config" / "guidance.yaml").read_text()
    assert "\n  prediction: incremental\n" in text
    rti = tmp_path / "rti.yaml"
    rti.write_text(text.replace("\n  prediction: incremental\n", "\n  prediction: rti\n"))
    out = tmp_path / "study.json"
    monkeypatch.chdir(tmp_path)
    assert main(["--seeds", "1", "--entries", "rest", "--loiter-s", "5", "--jobs", "1",
                 "--guidance-config", "rti.yaml", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    (run,) = data["runs"]
    assert run["mpc_prediction"] == "rti"
    assert run["guidance_config"] == str(rti.resolve()) == data["guidance_config"]
    assert data["controller_config"] is None
    plain = tmp_path / "plain.json"
    assert main(["--seeds", "1", "--entries", "rest", "--loiter-s", "5", "--jobs", "1",
                 "--json", str(plain)]) == 0
    assert json.loads(plain.read_text())["runs"][0]["mpc_prediction"] == "incremental"


def test_a_bad_config_file_is_named_before_any_run(tmp_path, capsys):
    assert main(["--guidance-config", str(tmp_path / "none.yaml"), "--seeds", "1"]) == 2
    assert "--guidance-config:" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text((ROOT / "config" / "guidance.yaml").read_text().replace(
        "\n  prediction: incremental\n", "\n  prediction: incremental\n  predicton: rti\n"))
    assert main(["--controller-config", str(bad), "--seeds", "1"]) == 2
    assert "--controller-config:" in capsys.readouterr().err
