"""usv-sim: manoeuvres, modes, open-loop schedules, and bad-config handling."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
import yaml

from autopilot.vessel import HullParams, steady_surge_speed_m_s
from sitl import cli
from sitl.maneuvers import growth_rates, turning_circle, zigzag

EXAMPLE = Path(__file__).resolve().parent.parent / "config" / "schedules" / "example.yaml"


def _bad_config(tmp_path: Path, raw_cfg: dict) -> Path:
    raw_cfg["vessel"]["mas_kg"] = 1.0
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(raw_cfg))
    return p


@pytest.mark.parametrize(
    "argv",
    [["maneuver", "speed-trial"], ["maneuver", "turning-circle"], ["maneuver", "zigzag"],
     ["modes"], ["open-loop", str(EXAMPLE)]],
)
def test_bad_config_fails_every_subcommand_with_the_message(tmp_path, raw_cfg, capsys, argv):
    bad = _bad_config(tmp_path, raw_cfg)
    assert cli.main(["--config", str(bad), *argv]) == cli.EXIT_CONFIG_ERROR
    err = capsys.readouterr().err
    assert str(bad) in err and "'vessel.mas_kg'" in err and "unknown key" in err


def test_subcommands_are_registered_by_module():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"maneuver", "modes", "open-loop", "run", "table4", "sensitivity", "bench"} <= set(
        sub.choices
    )
    assert cli.SUBCOMMAND_MODULES[:2] == ["sitl.maneuvers", "sitl.schedule"]
    assert "sitl.control_cli" in cli.SUBCOMMAND_MODULES


def test_speed_trial_reaches_the_damping_root(tmp_path, cfg, capsys):
    out = tmp_path / "s.json"
    assert cli.main(["maneuver", "speed-trial", "--json", str(out), "--plots",
                     str(tmp_path)]) == 0
    res = json.loads(out.read_text())
    assert res["total_thrust_N"] == 2 * cfg.thrusters.max_forward_thrust_N
    u = steady_surge_speed_m_s(HullParams.from_config(cfg.vessel), res["total_thrust_N"])
    assert abs(res["steady_speed_m_s"] - u) < 1e-3
    assert (tmp_path / "speed_trial.png").stat().st_size > 1000
    assert json.loads(capsys.readouterr().out) == res


def test_turning_circle_keys_and_geometry(tmp_path, cfg):
    out, csv_path = tmp_path / "t.json", tmp_path / "t.csv"
    assert cli.main(["maneuver", "turning-circle", "--json", str(out), "--csv",
                     str(csv_path), "--plots", str(tmp_path)]) == 0
    res = json.loads(out.read_text())
    for key in ("advance_m", "transfer_m", "tactical_diameter_m", "steady_turn_rate_rad_s"):
        assert isinstance(res[key], float) and math.isfinite(res[key]), key
    assert res["steady_turn_rate_rad_s"] > 0.0  # hard over to starboard turns to starboard
    assert res["advance_m"] > 0.0 and res["transfer_m"] > 0.0
    assert res["tactical_diameter_m"] > res["transfer_m"]
    rows = list(csv.DictReader(csv_path.open()))
    assert {"t_s", "x_m", "psi_rad", "rudder_port_rad", "tau_env_slow_u_N"} <= set(rows[0])
    # the rudders really went hard over
    assert float(rows[-1]["rudder_port_rad"]) == pytest.approx(
        -cfg.thrusters.rudder_max_angle_rad)
    assert (tmp_path / "turning_circle.png").exists()


def test_turning_circle_in_calm_water_matches_a_circle(cfg):
    # Once steady, the track is a circle of diameter 2 U / r.
    res, rec = turning_circle(cfg, approach_speed_m_s=2.0)
    k = [i for i, p in enumerate(rec.psi_rad) if p >= math.radians(360)]
    assert k, "the turn did not reach 360°"
    import numpy as np

    x, y = np.array(rec.x_m)[k], np.array(rec.y_m)[k]
    d = max(np.ptp(x), np.ptp(y))
    assert d == pytest.approx(res["steady_turning_diameter_m"], rel=0.05)


def test_zigzag_keys_and_reversal_logic(tmp_path):
    out = tmp_path / "z.json"
    assert cli.main(["maneuver", "zigzag", "--approach-speed", "5", "--json", str(out),
                     "--plots", str(tmp_path)]) == 0
    res = json.loads(out.read_text())
    assert res["angle_deg"] == 10.0
    assert res["first_overshoot_deg"] > 0.0 and res["second_overshoot_deg"] > 0.0
    assert res["completed"] is True
    assert (tmp_path / "zigzag_10_u5.png").exists()


def test_zigzag_rejects_an_angle_beyond_the_rudder_stop(cfg):
    with pytest.raises(ValueError, match="angle_deg"):
        zigzag(cfg, angle_deg=40.0)


def test_modes_table(tmp_path, cfg, capsys):
    out = tmp_path / "m.json"
    assert cli.main(["modes", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res == json.loads(json.dumps(growth_rates(cfg)))
    rates = [r["growth_rate_s"] for r in res["rows"]]
    assert rates[0] < 0.0 < rates[-1]  # stable when slow, unstable at speed
    assert 0.5 < res["neutral_speed_m_s"] < 1.5
    assert "neutral" in capsys.readouterr().out


# --------------------------------------------------------------------------- open loop
def test_open_loop_example_writes_csv_and_plot(tmp_path):
    csv_path, png = tmp_path / "ol.csv", tmp_path / "ol.png"
    assert cli.main(["open-loop", str(EXAMPLE), "--csv", str(csv_path), "--plot", str(png),
                     "--quiet"]) == 0
    rows = list(csv.DictReader(csv_path.open()))
    sched = yaml.safe_load(EXAMPLE.read_text())
    assert len(rows) == round(sched["duration_s"] / sched["sample_period_s"])
    assert float(rows[-1]["t_s"]) == pytest.approx(sched["duration_s"])
    # the last segment (reverse thrust) is what the drives deliver at the end
    assert float(rows[-1]["thrust_port_N"]) == pytest.approx(
        sched["segments"][-1]["thrust_port_N"], rel=1e-6)
    assert png.stat().st_size > 1000


def _schedule(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load(EXAMPLE.read_text())
    mutate(data)
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize(
    ("mutate", "key", "phrase"),
    [
        (lambda d: d["segments"][1].__setitem__("thrust_prot_N", 1.0), "segments.1.thrust_prot_N",
         "unknown key"),
        (lambda d: d.pop("duration_s"), "duration_s", "missing required key"),
        (lambda d: d["segments"][0].__setitem__("thrust_port_N", 9000.0),
         "segments.0.thrust_port_N", "drive limits"),
        (lambda d: d["segments"][2].__setitem__("rudder_stbd_deg", 40.0),
         "segments.2.rudder_stbd_deg", "rudder_max_angle_deg"),
        (lambda d: d["segments"][2].__setitem__("t_start_s", 10.0), "segments.2.t_start_s",
         "greater than"),
        (lambda d: d["segments"][0].__setitem__("t_start_s", 1.0), "segments.0.t_start_s",
         "must be 0.0"),
        (lambda d: d.__setitem__("sample_period_s", 0.015), "sample_period_s", "multiple"),
        (lambda d: d.__setitem__("segments", []), "segments", "at least 1"),
    ],
)
def test_bad_schedule_names_file_and_key(tmp_path, capsys, mutate, key, phrase):
    path = _schedule(tmp_path, mutate)
    assert cli.main(["open-loop", str(path), "--quiet"]) == cli.EXIT_CONFIG_ERROR
    err = capsys.readouterr().err
    assert str(path) in err and key in err and phrase in err
