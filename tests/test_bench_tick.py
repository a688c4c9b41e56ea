"""scripts/bench_tick.py: its arguments, and that what it times is a controller flying (no
timing is asserted: that is the benchmark's to report)."""
import pytest

from scripts import bench_tick


@pytest.mark.parametrize(("args", "phrase"), [
    (["--controllers", "mpc"], "give one or more of rdo-mpc, los-pid"),
    (["--controllers", ","], "give one or more of rdo-mpc, los-pid"),
    (["--ticks", "99"], "--ticks must be >= 100"),
    (["--guidance-config", "no-such.yaml"], "--guidance-config: no-such.yaml: cannot read"),
])
def test_bench_tick_rejects_bad_arguments(args, phrase, capsys):
    assert bench_tick.main(args) == 2
    assert phrase in capsys.readouterr().err


@pytest.mark.parametrize("name", ["rdo-mpc", "los-pid"])
def test_bench_tick_times_a_controller_that_flies_to_its_point(name):
    ts, made_good_m = bench_tick.tick_times_s(name, 500)  # 50 s at 10 Hz
    assert len(ts) == 500 and all(t > 0.0 for t in ts)
    # from rest, 50 s toward a point 360 m away: the RDO-MPC made good 65 m, the LOS + PID
    # 101 m; a boat left idle (never in GUIDED) drifts 28 m that way with the current and wind
    assert made_good_m > 45.0, made_good_m


def test_bench_tick_reports_each_controller_and_the_ratio(capsys):
    assert bench_tick.main(["--ticks", "100"]) == 0
    out = capsys.readouterr().out
    assert "rdo-mpc: Autopilot.step median" in out and "los-pid: Autopilot.step median" in out
    assert "median ratio rdo-mpc / los-pid:" in out


def test_bench_tick_times_the_rdo_mpc_of_a_guidance_file_beside_the_others(tmp_path, capsys,
                                                                          monkeypatch):
    """The extra row's controller is built from the file (its MPC has that prediction), the
    others from the shipped one; both are timed in the same run."""
    from explorer_config import default_path

    built = []
    make = bench_tick.make_mission_controller

    def spy(*a, **k):
        c = make(*a, **k)
        built.append(c.mpc.prediction)
        return c

    monkeypatch.setattr(bench_tick, "make_mission_controller", spy)
    g = tmp_path / "rti.yaml"
    g.write_text(default_path("guidance.yaml").read_text().replace(
        "\n  prediction: incremental\n", "\n  prediction: rti\n"))
    assert bench_tick.main(["--ticks", "100", "--controllers", "rdo-mpc",
                            "--guidance-config", str(g)]) == 0
    out = capsys.readouterr().out
    assert "rdo-mpc (rti.yaml, prediction rti): Autopilot.step median" in out
    assert "median ratio rdo-mpc (rti.yaml, prediction rti) / rdo-mpc:" in out
    assert built == ["rti", "incremental"]
