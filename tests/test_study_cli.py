"""``usv-sim study | ablation | table4 | sensitivity``: the studies as subcommands, their JSON
and the figures beside it. The runs are shortened to 1 s (a monkeypatched runner) so that the
plumbing, not the controllers, is what is tested here."""

from __future__ import annotations

import functools
import json
import logging

import pytest

import sitl.control_cli as control_cli
import sitl.study_cli as study_cli
from sitl.cli import main
from sitl.scenarios import run_scenario


@pytest.fixture()
def short_runs(monkeypatch):
    short = functools.partial(run_scenario, duration_s=1.0)
    monkeypatch.setattr(control_cli, "run_scenario", short)
    monkeypatch.setattr(study_cli, "run_scenario", short)


def _figures_ok(json_path, *names):
    for n in names:
        f = json_path.with_name(f"{json_path.stem}_{n}.png")
        assert f.stat().st_size > 5000, f


@pytest.mark.slow
def test_study_writes_runs_and_figures(short_runs, tmp_path, capsys):
    out = tmp_path / "study.json"
    assert main(["study", "--seeds", "2", "--jobs", "1", "--controllers", "los-pid,rdo-mpc",
                 "--scenarios", "test1", "--json", str(out)]) == 0
    runs = json.loads(out.read_text())["runs"]
    # los-pid: ours × waves on/off; rdo-mpc: ours and as printed × waves on/off; 2 seeds each
    assert len(runs) == 2 * (2 + 4)
    assert all("path_ned" not in m and m["sim_time_s"] == pytest.approx(1.0) for m in runs)
    assert "test1" in capsys.readouterr().out
    _figures_ok(out, "cost", "paths")


@pytest.mark.slow
def test_table4_and_sensitivity_write_figures_beside_their_json(short_runs, tmp_path):
    t4 = tmp_path / "t4.json"
    assert main(["table4", "--seeds", "1", "--jobs", "1", "--json", str(t4)]) == 0
    assert len(json.loads(t4.read_text())["runs"]) == 2 * len(control_cli.TABLE4_CONTROLLERS)
    _figures_ok(t4, "cost", "paths")
    se = tmp_path / "sens.json"
    assert main(["sensitivity", "--seeds", "1", "--jobs", "1", "--json", str(se)]) == 0
    assert len(json.loads(se.read_text())["runs"]) == len(control_cli.RHO_SWEEP)
    _figures_ok(se, "cost", "paths")


@pytest.mark.slow
def test_ablation_rows(short_runs, tmp_path):
    out = tmp_path / "abl.json"
    assert main(["ablation", "--seeds", "1", "--jobs", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [r["row"] for r in data["rows"]] == list(range(len(data["rows"])))
    assert data["rows"][0]["change"] == "as printed" and len(data["rows"]) == 9
    assert data["rows"][-1]["change"].endswith("= ours")
    assert len(data["runs"]) == 9 * len(study_cli.CASES)


@pytest.mark.parametrize("argv, phrase", [
    (["study", "--controllers", "mpc,pid"], "unknown controller 'pid'; choose from"),
    (["study", "--scenarios", "test9"], "unknown scenario 'test9'; choose from test1"),
    (["study", "--controllers", ""], "unknown controller (none given)"),
    (["study", "--seeds", "0"], "expected a positive integer, got 0"),
    (["ablation", "--jobs", "x"], "expected a positive integer, got 'x'"),
])
def test_bad_options_name_what_is_allowed(argv, phrase, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2 and phrase in capsys.readouterr().err


def test_the_ablations_last_row_is_ours_exactly():
    from autopilot.control.params import load_controller_config

    cc = load_controller_config()
    rows = study_cli.configurations(cc)
    assert rows[-1][1].as_printed == cc.ours
    assert all(r[1].as_printed != cc.ours for r in rows[:-1])


def test_parallel_jobs_run_on_dask_in_order(monkeypatch):
    """--jobs > 1 runs on a Dask LocalCluster (the sweeps' engine, not a pool of our own) and
    gives the results in the jobs' order."""
    from sitl import sweep

    made = []
    real = sweep.make_client

    def spy(scheduler, n):
        made.append(n)
        out = real(scheduler, n)
        # distributed's own INFO handler follows the command's level (no worker chatter)
        levels.append(logging.getLogger("distributed").getEffectiveLevel())
        return out

    levels: list[int] = []
    monkeypatch.setattr(sweep, "make_client", spy)
    jobs = [-3, 1, -2, 5, -8]
    assert control_cli._run_jobs(jobs, 2, "test", fn=abs) == [3, 1, 2, 5, 8]
    assert made == [2]
    assert levels == [logging.getLogger().getEffectiveLevel()] and levels[0] > logging.INFO
