"""The main job's (``usv-demo``, scripts/demo.sh) pieces that can be checked without flying the
mission; the flight itself: tests/test_usv_demo_e2e.py."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from autopilot.vehicle.geo import GeoOrigin


# ------------------------------------------------------------------------------ usv-demo
def test_usv_demo_cross_track_is_signed_per_active_leg():
    from sitl.usv_demo import cross_track

    legs = [((0.0, 0.0), (100.0, 0.0)), ((100.0, 0.0), (100.0, 100.0))]
    rows = [
        {"t_s": 0.5, "x_m": 50.0, "y_m": 3.0},  # before the first leg starts: not counted
        {"t_s": 1.0, "x_m": 50.0, "y_m": 3.0},  # northbound leg, 3 m east: right, +3
        {"t_s": 2.0, "x_m": 60.0, "y_m": -2.0},  # 2 m west: left, −2
        {"t_s": 5.0, "x_m": 104.0, "y_m": 50.0},  # eastbound leg, 4 m north: left, −4
    ]
    out = cross_track(rows, legs, [1.0, 4.0])
    assert [t for t, _ in out] == [1.0, 2.0, 5.0]
    assert [e for _, e in out] == pytest.approx([3.0, -2.0, -4.0], abs=1e-9)


def test_path_error_has_no_floor_at_the_waypoint_switch_and_sees_overshoots_and_far_legs():
    from sitl.usv_demo import cross_track, path_error

    # north 100 m, then a 60° turn to starboard; the waypoint is reached 8 m before the corner
    c = math.radians(60.0)
    legs = [((0.0, 0.0), (100.0, 0.0)), ((100.0, 0.0), (100.0 + 100 * math.cos(c),
                                                        100 * math.sin(c)))]
    on_path = [{"t_s": float(k), "x_m": float(k), "y_m": 0.0} for k in range(93)]
    on_path += [{"t_s": 100.0 + k, "x_m": 100.0 + k * math.cos(c), "y_m": k * math.sin(c)}
                for k in range(0, 100, 5)]
    starts = [0.0, 92.0]  # at x = 92 m: within 8 m of the corner
    xt = cross_track(on_path, legs, starts)
    assert max(abs(e) for _, e in xt) == pytest.approx(8.0 * math.sin(c), abs=1e-9)  # 6.93 m
    assert max(e for _, e in path_error(on_path, legs, starts)) == pytest.approx(0.0, abs=1e-9)
    # 2 m past the corner, then 3 m to the outside (port) of the new leg half-way along it
    off = [{"t_s": 93.0, "x_m": 102.0, "y_m": 0.0},
           {"t_s": 120.0, "x_m": 100.0 + 50 * math.cos(c) - 3 * math.sin(c),
            "y_m": 50 * math.sin(c) + 3 * math.cos(c)}]
    assert [e for _, e in path_error(off, legs, starts)] == pytest.approx(
        [2.0 * math.sin(c), 3.0], abs=1e-9)  # the nearest point of the new leg; then 3 m
    # a boat on leg 0 next to a leg three legs on is measured against legs 0 and 1 only
    far = [*legs, ((200.0, 100.0), (200.0, 200.0)), ((50.0, 10.0), (50.0, 60.0))]
    got = path_error([{"t_s": 1.0, "x_m": 50.0, "y_m": 10.5}], far, [0.0, 92.0, 200.0, 300.0])
    assert got == [(1.0, pytest.approx(10.5))]


def test_usv_demo_mission_has_at_least_six_waypoints_and_distinct_legs():
    from sitl.usv_demo import MISSION_NE_M

    assert len(MISSION_NE_M) >= 6
    pts = [(0.0, 0.0), *MISSION_NE_M]
    for (n1, e1), (n2, e2) in itertools.pairwise(pts):
        assert math.hypot(n2 - n1, e2 - e1) >= 40.0


@pytest.mark.parametrize(
    ("args", "phrase"),
    [(["--speedup", "0"], "--speedup must be in"), (["--speedup", "25"], "--speedup must be in"),
     (["--speedup", "nan"], "--speedup must be in"),
     (["--timeout-s", "-1"], "--timeout-s must be a positive"),
     (["--timeout-s", "nan"], "--timeout-s must be a positive"),
     (["--cruise", "7"], "--cruise must be a speed in (0, 6]"),
     (["--inprocess", "--serve"], "exclude each other"),
     (["--loiter-s", "60"], "--loiter-s needs --inprocess"),
     (["--inprocess", "--loiter-after-s", "10"], "--loiter-after-s needs --loiter-s"),
     (["--inprocess", "--loiter-s", "60", "--loiter-after-s", "-1"],
      "--loiter-after-s must be in [0, 3600]"),
     (["--inprocess", "--loiter-s", "60", "--loiter-after-s", "nan"],
      "--loiter-after-s must be in [0, 3600]"),
     (["--inprocess", "--loiter-s", "60", "--loiter-from-auto-s", "-5"],
      "--loiter-from-auto-s must be in [0, 3600]"),
     (["--inprocess", "--loiter-s", "60", "--loiter-from-auto-s", "inf"],
      "--loiter-from-auto-s must be in [0, 3600]"),
     (["--inprocess", "--loiter-from-auto-s", "30"], "--loiter-from-auto-s needs --loiter-s"),
     (["--inprocess", "--loiter-s", "60", "--loiter-after-s", "5", "--loiter-from-auto-s",
       "30"], "excludes --loiter-after-s"),
     (["--serve", "--serve-port", "80"], "--serve-port must be a UDP port in 1024"),
     (["--serve-port", "14551"], "--serve-port needs --serve"),
     (["--bus", "vcan0"], "expected INTERFACE:ARGUMENTS"),
     (["--bus", "udp_multicast:x"], "unknown interface 'udp_multicast'"),
     (["--bus", "socketcan:vcan0", "--inprocess"], "--bus and --inprocess exclude"),
     (["--seed", "-2"], "--seed must be >= 0"),
     (["--nav", "truth"], "--nav truth needs --inprocess"),
     (["--current", "truth"], "--current truth needs --inprocess"),
     (["--inprocess", "--guidance-config", "no-such-guidance.yaml"],
      "--guidance-config: no-such-guidance.yaml: cannot read config file"),
     (["--controller-config", "no-such-controller.yaml"],
      "--controller-config: no-such-controller.yaml: cannot read config file"),
     (["--inprocess", "--calm", "--no-waves"], "--calm and --no-waves exclude each other"),
     (["--inprocess", "--loiter-s", "60", "--guided-to", "28"],
      "--guided-to '28': give two numbers, metres north and east of home"),
     (["--inprocess", "--loiter-s", "60", "--guided-to", "a,b"], "give two numbers"),
     (["--inprocess", "--loiter-s", "60", "--guided-to", "1,2,3"], "give two numbers"),
     (["--inprocess", "--loiter-s", "60", "--guided-to", "28,nan"],
      "north and east must be finite and within ±5000 m of home"),
     (["--inprocess", "--loiter-s", "60", "--guided-to", "6000,0"], "within ±5000 m"),
     (["--inprocess", "--guided-to", "28,28"], "--guided-to needs --loiter-s"),
     (["--inprocess", "--loiter-s", "60", "--loiter-after-s", "5", "--guided-to", "28,28"],
      "excludes --loiter-after-s and --loiter-from-auto-s"),
     (["--flight-log", "x.usvlog"], "--flight-log needs --inprocess")],
)
def test_usv_demo_bad_arguments_exit_2(args, phrase, capsys):
    from sitl.usv_demo import main as demo_main

    assert demo_main(args) == 2
    assert phrase in capsys.readouterr().err


def test_usv_demo_refuses_a_report_folder_that_is_not_empty(tmp_path, capsys):
    from sitl.usv_demo import main as demo_main

    (tmp_path / "old.txt").write_text("x")
    assert demo_main(["--report", str(tmp_path)]) == 2
    assert "not empty" in capsys.readouterr().err


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "10"])
def test_run_inprocess_refuses_a_bad_drift_time_before_it_starts(tmp_path, bad):
    """run_inprocess(loiter_after_s=...) names the argument and what it allows, and refuses
    before it creates the report folder, the bus or any file."""
    from sitl.usv_demo import run_inprocess

    with pytest.raises(ValueError, match="loiter_after_s must be a finite number of seconds >= 0"):
        run_inprocess(tmp_path / "run", loiter_s=60.0, loiter_after_s=bad, log=lambda s: None)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(("kw", "phrase"), [
    ({"loiter_s": 60.0, "loiter_from_auto_s": -1.0}, "loiter_from_auto_s must be a finite"),
    ({"loiter_s": 60.0, "loiter_from_auto_s": float("nan")}, "loiter_from_auto_s must be a"),
    ({"loiter_s": 60.0, "loiter_from_auto_s": "30"}, "loiter_from_auto_s must be a finite"),
    ({"loiter_from_auto_s": 30.0}, "loiter_from_auto_s needs loiter_s"),
    ({"loiter_s": 60.0, "loiter_after_s": 5.0, "loiter_from_auto_s": 30.0},
     "excludes loiter_after_s"),
    ({"nav": "gps"}, r"nav must be one of \('filter', 'truth'\), got 'gps'"),
    ({"current": "adcp"}, r"current must be one of \('filter', 'truth'\), got 'adcp'"),
    ({"loiter_s": 60.0, "guided_to_ne_m": (28.0,)}, "GUIDED target .* give two numbers"),
    ({"loiter_s": 60.0, "guided_to_ne_m": (28.0, float("inf"))}, "must be finite and within"),
    ({"guided_to_ne_m": (28.0, 28.0)}, "guided_to_ne_m needs loiter_s"),
    ({"loiter_s": 60.0, "loiter_from_auto_s": 30.0, "guided_to_ne_m": (28.0, 28.0)},
     "excludes loiter_after_s and loiter_from_auto_s"),
    ({"calm": True, "no_waves": True}, "calm and no_waves exclude each other")])
def test_run_inprocess_refuses_a_bad_time_in_auto_before_it_starts(tmp_path, kw, phrase):
    """run_inprocess(loiter_from_auto_s=...) says what was wrong and what is allowed, before
    it creates the report folder, the bus or any file."""
    from sitl.usv_demo import run_inprocess

    with pytest.raises(ValueError, match=phrase):
        run_inprocess(tmp_path / "run", log=lambda s: None, **kw)
    assert not (tmp_path / "run").exists()


class _FixedFilter:
    def __init__(self, est) -> None:
        self.est = est

    def estimate(self, t_s):
        return self.est


def test_nav_truth_gives_the_controller_the_true_state_once_the_filter_is_valid(cfg):
    """``--nav truth``: a valid estimate's pose and velocity become the plant's truth, its
    validity, variances and current estimate stay the filter's; an invalid one is passed on
    as it is (the vehicle must still see an unusable estimate as unusable)."""
    import dataclasses

    from autopilot.estimation import NavigationFilter
    from autopilot.messages import VesselState
    from sitl.usv_demo import _LastEstimate

    est0 = NavigationFilter(cfg, GeoOrigin(31.2, 120.2)).estimate(0.0)
    assert not est0.xy_valid
    truth = VesselState(5.0, 10.0, -20.0, 0.5, 2.9, 0.3, -0.05)
    valid = dataclasses.replace(est0, xy_valid=True, eph_m=1.5, state=dataclasses.replace(
        est0.state, current_n_m_s=0.2, current_e_m_s=-0.1))
    got = _LastEstimate(_FixedFilter(valid), truth=lambda: truth).estimate(5.0)
    s = got.state
    assert (s.x_m, s.y_m, s.psi_rad, s.u_m_s, s.v_m_s, s.r_rad_s) == (10.0, -20.0, 0.5, 2.9,
                                                                      0.3, -0.05)
    assert (s.current_n_m_s, s.current_e_m_s, got.eph_m, got.xy_valid) == (0.2, -0.1, 1.5, True)
    assert _LastEstimate(_FixedFilter(est0), truth=lambda: truth).estimate(5.0) is est0
    assert _LastEstimate(_FixedFilter(valid)).estimate(5.0) is valid  # the product: untouched
    # --current truth: the plant's current in a valid estimate, the rest the filter's
    got = _LastEstimate(_FixedFilter(valid), current=lambda: (0.35, 0.35)).estimate(5.0)
    assert (got.state.current_n_m_s, got.state.current_e_m_s) == (0.35, 0.35)
    assert (got.state.x_m, got.state.u_m_s, got.eph_m) == (valid.state.x_m, valid.state.u_m_s,
                                                            1.5)
    assert _LastEstimate(_FixedFilter(est0), current=lambda: (0.3, 0.3)).estimate(5.0) is est0


def test_no_waves_reaches_the_plant_in_process_and_as_a_process(tmp_path):
    """``usv-demo --no-waves``: the in-process plant runs without waves (the summary says so,
    from the plant's own environment), and the plant process is started with ``--no-waves``,
    which its parser accepts."""
    from sitl.launch import SitlSystem
    from sitl.sitl_cli import build_parser
    from sitl.usv_demo import run_inprocess

    m, _ok = run_inprocess(tmp_path / "a", controller="rdo-mpc", loiter_s=2.0, no_waves=True,
                      log=lambda s: None)
    assert m["waves"] is False and m["calm"] is False
    m, _ok = run_inprocess(tmp_path / "b", controller="rdo-mpc", loiter_s=2.0,
                           log=lambda s: None)
    assert m["waves"] is True
    cmd = SitlSystem(tmp_path / "c", no_waves=True).sitl_command(["--gateway-port", "5000"])
    assert "--no-waves" in cmd and "--calm" not in cmd
    assert "--no-waves" not in SitlSystem(tmp_path / "d").sitl_command([])
    assert build_parser().parse_args(cmd[cmd.index("run"):]).no_waves


def test_segment_distance_is_to_the_nearest_point_of_the_segment_not_its_line():
    from autopilot.gnc import segment_distance_m

    a, b = (0.0, 0.0), (10.0, 0.0)
    assert segment_distance_m(5.0, 3.0, a, b) == pytest.approx(3.0)  # abeam: to the line
    assert segment_distance_m(13.0, 4.0, a, b) == pytest.approx(5.0)  # beyond b: to b
    assert segment_distance_m(-3.0, -4.0, a, b) == pytest.approx(5.0)  # before a: to a
    assert segment_distance_m(3.0, 4.0, a, a) == pytest.approx(5.0)  # a degenerate leg: to a


def test_guided_goes_to_the_point_sent_and_holds_it(tmp_path):
    """usv-demo --inprocess --guided-to 20,0 --loiter-s 75 in calm water: GUIDED from rest, the
    point sent with SET_POSITION_TARGET_GLOBAL_INT, is reached (the estimate within the 5 m
    acceptance radius) and then held. What is held is the point the boat navigates on: the
    estimate stays within 2 m of it after the first minute (measured 1.33 m p95); the truth is
    further by the receiver's slow drift (measured 3.76 m p95, within 6 m here)."""
    from sitl.usv_demo import run_inprocess

    s, ok = run_inprocess(tmp_path / "run", controller="rdo-mpc", calm=True, loiter_s=75.0,
                          guided_to_ne_m=(20.0, 0.0), log=lambda _m: None)
    assert ok and s["mode"] == "GUIDED" and s["target_ne_m"] == [20.0, 0.0]
    assert 5.0 < s["arrival_s"] < 60.0  # 20 m from rest at the cruise speed, not at once
    assert s["p95_estimate_distance_after_60s_m"] <= 2.0, s
    assert s["p95_distance_after_60s_m"] <= 6.0, s
    assert s["max_distance_first_40s_m"] <= 8.0, s
    assert (tmp_path / "run" / "summary.json").exists()


def test_usv_demo_refuses_a_flight_log_that_exists(tmp_path, capsys):
    from sitl.usv_demo import main as demo_main

    old = tmp_path / "old.usvlog"
    old.write_bytes(b"kept")
    assert demo_main(["--inprocess", "--flight-log", str(old)]) == 2
    assert "the file exists; give a new one" in capsys.readouterr().err
    assert old.read_bytes() == b"kept"


def test_usv_demo_inprocess_writes_the_autopilots_flight_log(tmp_path):
    """--flight-log FILE: the lockstep run's autopilot writes its onboard flight log, which
    reads back with a row per tick and the RDO-MPC's reference once it is holding."""
    from autopilot.flight_log import read_flight_log
    from sitl.usv_demo import run_inprocess

    log_path = tmp_path / "run.usvlog"
    s, _ok = run_inprocess(tmp_path / "run", controller="rdo-mpc", calm=True, loiter_s=5.0,
                           flight_log=log_path, log=lambda _m: None)
    log = read_flight_log(log_path)
    t = log["t_s"]
    assert len(log) >= 0.9 * s["sim_time_s"] / 0.1  # 10 Hz from the clock's start
    assert (t[1:] > t[:-1]).all()
    held = np.isfinite(log["x_ref_m"])
    assert held[-40:].all()  # the LOITER reference over the last 4 s
    assert (log["qp_status"][-40:] != "").all()


def test_the_demo_station_waits_past_boot_heartbeats(monkeypatch):
    """usv-demo's station starts its upload on a heartbeat that is not MAV_STATE_BOOT: while
    the autopilot is still preparing (autopilot/startup_beacon.py) it would not be served."""
    from types import SimpleNamespace

    from pymavlink import mavutil

    from sitl.usv_demo import Station

    st = Station(9)  # udpout to a port nobody serves: nothing is received but what is fed
    boot, standby = mavutil.mavlink.MAV_STATE_BOOT, mavutil.mavlink.MAV_STATE_STANDBY
    fed = [SimpleNamespace(system_status=boot)] * 3 + [SimpleNamespace(system_status=standby)]
    taken = []

    def recv(types, timeout_s=0.2):
        taken.append(fed.pop(0) if fed else None)
        return taken[-1]

    monkeypatch.setattr(st, "recv", recv)
    st.wait_heartbeat(5.0)
    assert [m.system_status for m in taken] == [boot, boot, boot, standby]
    fed[:] = [SimpleNamespace(system_status=boot)] * 1000
    with pytest.raises(RuntimeError, match=r"no HEARTBEAT from the autopilot within 0\.5 s"):
        st.wait_heartbeat(0.5)
    st.m.close()


def _current_aware_controller_file(folder):
    """A copy of the shipped controller.yaml with ``ours.composite.current_aware: true``."""
    from explorer_config import default_path

    text = default_path("controller.yaml").read_text()
    ours = text.index("\nours:")
    assert text[ours:].count("current_aware: false") == 1
    path = folder / "controller_current.yaml"
    path.write_text(text[:ours] + text[ours:].replace("current_aware: false",
                                                      "current_aware: true"))
    return path


def test_current_truth_is_refused_where_no_controller_would_use_it(tmp_path, capsys):
    """``--current truth`` feeds the current-aware RDO-MPC only: with the LOS + PID, or with the
    shipped controller set (current_aware false), it would change nothing, so it is refused
    before anything runs, saying what to give."""
    from sitl.usv_demo import main as demo_main
    from sitl.usv_demo import run_inprocess

    assert demo_main(["--inprocess", "--current", "truth"]) == 2
    assert "ours.composite.current_aware: true" in capsys.readouterr().err
    assert demo_main(["--inprocess", "--current", "truth", "--controller", "los-pid",
                      "--controller-config", str(_current_aware_controller_file(tmp_path))]) == 2
    assert "--current truth needs the rdo-mpc controller" in capsys.readouterr().err
    with pytest.raises(ValueError, match="needs the current-aware RDO-MPC"):
        run_inprocess(tmp_path / "run", loiter_s=2.0, current="truth", log=lambda s: None)
    with pytest.raises(ValueError, match=r"--guidance-config: .*none\.yaml"):
        run_inprocess(tmp_path / "run", loiter_s=2.0, guidance_config=tmp_path / "none.yaml",
                      log=lambda s: None)
    assert not (tmp_path / "run").exists()


def test_the_in_process_demo_runs_the_autopilot_on_the_files_given(tmp_path):
    """``usv-demo --inprocess --guidance-config FILE --current truth``: the autopilot's
    mission controller is built from the file (the summary names the RDO-MPC's prediction
    and the file), and the diagnostic is recorded; without them, the shipped defaults."""
    from explorer_config import default_path
    from sitl.usv_demo import run_inprocess

    g = tmp_path / "guidance.yaml"
    g.write_text(default_path("guidance.yaml").read_text().replace(
        "\n  prediction: incremental\n", "\n  prediction: rti\n"))
    c = _current_aware_controller_file(tmp_path)
    m, _ok = run_inprocess(tmp_path / "a", controller="rdo-mpc", loiter_s=2.0,
                           guidance_config=g, controller_config=c, current="truth",
                           log=lambda s: None)
    assert m["mpc_prediction"] == "rti" and m["guidance_config"] == str(g)
    assert m["current"] == "truth" and m["controller_config"] == str(c)
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["mpc_prediction"] == "rti"
    m, _ok = run_inprocess(tmp_path / "b", controller="rdo-mpc", loiter_s=2.0,
                           log=lambda s: None)
    assert m["mpc_prediction"] == "incremental" and m["current"] == "filter"
    assert m["guidance_config"] is None


def test_usv_demo_passes_the_controller_and_guidance_files_to_the_autopilot_process(
        tmp_path, monkeypatch, capsys):
    """As processes, ``--controller-config`` / ``--guidance-config`` reach usv-autopilot's
    command line as absolute paths (the processes' working folder is not the caller's)."""
    import types

    import sitl.usv_demo as demo
    from explorer_config import default_path

    seen = {}

    class FakeSystem:
        def __init__(self, run_dir, **kw):
            seen.update(kw)

        def start(self):
            raise RuntimeError("not started in this test")

        def stop(self):
            return types.SimpleNamespace(autopilot=0, sitl=0, gateway=0)

    monkeypatch.setattr(demo, "SitlSystem", FakeSystem)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "g.yaml").write_text(default_path("guidance.yaml").read_text())
    (tmp_path / "c.yaml").write_text(default_path("controller.yaml").read_text())
    assert demo.main(["--report", str(tmp_path / "r"), "--guidance-config", "g.yaml",
                      "--controller-config", "c.yaml"]) == 1
    args = list(seen["autopilot_args"])
    assert args[args.index("--guidance-config") + 1] == str(tmp_path / "g.yaml")
    assert args[args.index("--controller-config") + 1] == str(tmp_path / "c.yaml")
    assert "not started in this test" in capsys.readouterr().err
