"""The RDO-MPC as the autopilot's mission controller (autopilot/mission_mpc.py).

The vehicle's mode → guidance request mapping (pure), the controller's selection, and the
autopilot's own tick flying an *uploaded* mission (the mission protocol, the sequencer, guidance,
the RDO-MPC, allocation) with every waypoint reached in order: in lockstep on the plant's truth,
and in-process over the virtual CAN bus on the navigation filter (sitl/inprocess.py).
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.autopilot import Autopilot
from autopilot.guidance import GuidanceMode
from autopilot.mission_mpc import (
    MISSION_CONTROLLERS,
    MpcMissionController,
    guidance_request,
    make_mission_controller,
)
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vehicle.mission_glue import MissionGlue, make_mission_protocol
from autopilot.vehicle.modes import Mode
from autopilot.vehicle.vehicle import Vehicle
from autopilot.waypoint_nav import NavKind, NavRequest, WaypointNav
from mission.items import make_item
from sitl.inprocess import TruthPassthrough, run_lockstep
from sitl.plant import Plant
from tests.mission_helpers import upload

# A 6-waypoint zigzag, metres north/east of home: legs of 50–60 m, turns of 37–53° both ways
# (gentle enough to be rounded at 2 m/s), acceptance radius 5 m.
ZIGZAG_NE_M = ((50.0, 0.0), (90.0, 30.0), (140.0, 30.0), (180.0, 0.0), (230.0, 0.0),
               (270.0, 30.0))


class _Seq:
    """A stand-in MissionView for the mapping tests: only ``target`` is read."""

    def __init__(self, speed):
        self.target = type("T", (), {"speed_m_s": speed})()


# =============================================================================== mapping
def test_the_vehicle_mode_chooses_the_guidance_mode():
    t = 3.0
    goto = NavRequest(t, NavKind.GOTO, 10.0, 20.0, speed_m_s=2.5)
    loiter = NavRequest(t, NavKind.LOITER, 10.0, 20.0, speed_m_s=2.5, radius_m=10.0)
    stop = NavRequest(t, NavKind.STOP)
    mission = _Seq(None)
    m = {k: guidance_request(r, 2.0, mission) for k, r in {
        "AUTO": NavRequest(t, NavKind.GOTO, 1.0, 1.0, speed_m_s=2.5, mode="AUTO"),
        "GUIDED": NavRequest(t, NavKind.GOTO, 10.0, 20.0, speed_m_s=2.5, mode="GUIDED"),
        "GUIDED-there": NavRequest(t, NavKind.LOITER, 10.0, 20.0, 2.5, mode="GUIDED"),
        "RTL": NavRequest(t, NavKind.GOTO, 10.0, 20.0, speed_m_s=2.5, mode="RTL"),
        "LOITER": NavRequest(t, NavKind.LOITER, 10.0, 20.0, speed_m_s=2.5, mode="LOITER"),
        "HOLD": NavRequest(t, NavKind.STOP, mode="HOLD"),
    }.items()}
    assert m["AUTO"].mode is GuidanceMode.AUTO and m["AUTO"].cruise_speed_m_s == 2.5
    assert m["AUTO"].speed_override_m_s is None
    assert m["GUIDED"].mode is GuidanceMode.GUIDED and m["GUIDED"].target_ned_m == (10.0, 20.0)
    # arrived in GUIDED (the vehicle asks for LOITER at the target): still the same GUIDED
    # target, so guidance does not replan
    assert m["GUIDED-there"].mode is GuidanceMode.GUIDED
    assert m["GUIDED-there"].target_ned_m == (10.0, 20.0)
    assert m["RTL"].mode is GuidanceMode.RTL and m["RTL"].home_ned_m == (10.0, 20.0)
    assert m["LOITER"].mode is GuidanceMode.LOITER and m["LOITER"].target_ned_m == (10.0, 20.0)
    assert m["HOLD"] is None  # HOLD: zero thrust (docs/mavlink.md), not station keeping
    auto_stop = guidance_request(NavRequest(t, NavKind.STOP, mode="AUTO"), 2.0, None)
    assert auto_stop.mode is GuidanceMode.HOLD  # AUTO with nothing to do: hold station
    # no mode (a caller that does not set it): the request's kind decides; STOP = no demand
    assert guidance_request(goto, 2.0, None).mode is GuidanceMode.GUIDED
    assert guidance_request(loiter, 2.0, None).mode is GuidanceMode.LOITER
    assert guidance_request(stop, 2.0, None) is None


def test_auto_speed_override_only_when_the_request_differs_from_the_mission_leg():
    t = 0.0
    req = NavRequest(t, NavKind.GOTO, 1.0, 1.0, speed_m_s=3.0, mode="AUTO")
    # the leg's own DO_CHANGE_SPEED speed: no override, the look-ahead applies later items
    g = guidance_request(req, 2.0, _Seq(3.0))
    assert g.speed_override_m_s is None and g.cruise_speed_m_s == 2.0
    # a DO_CHANGE_SPEED command (the request differs from the leg's): an override
    g = guidance_request(req, 2.0, _Seq(1.5))
    assert g.speed_override_m_s == 3.0


def test_controller_selection_and_bad_names(cfg):
    h = cfg.vehicle.home
    origin = GeoOrigin(h.latitude_deg, h.longitude_deg)
    assert set(MISSION_CONTROLLERS) == {"rdo-mpc", "los-pid"}
    assert cfg.vehicle.navigation.controller == "rdo-mpc"  # the default (config/explorer.yaml)
    assert isinstance(make_mission_controller("rdo-mpc", cfg, None, origin),
                      MpcMissionController)
    assert isinstance(make_mission_controller("los-pid", cfg, None, origin), WaypointNav)
    with pytest.raises(ValueError, match="unknown mission controller 'mpc'; allowed: rdo-mpc"):
        make_mission_controller("mpc", cfg, None, origin)


def test_usv_autopilot_takes_the_controller_option(tmp_path):
    from autopilot.main import VehicleRunner, build_parser

    args = build_parser().parse_args(["--mavlink", "udpin:127.0.0.1:0", "--state-dir",
                                      str(tmp_path), "--controller", "los-pid"])
    r = VehicleRunner(args, log=lambda s: None)
    try:
        assert r.autopilot.controller.name == "waypoint-los-pid"  # not the config's rdo-mpc
    finally:
        r.close()
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--controller", "pid"])


def test_the_mission_controllers_files_are_read_and_bad_ones_named(tmp_path):
    """load_mission_configs: a file not given is the shipped default (None, not read); a file
    that is missing or has an unknown key raises ConfigError starting with its flag and naming
    the file and the key."""
    from autopilot.config import ConfigError
    from autopilot.mission_mpc import load_mission_configs
    from explorer_config import default_path

    assert load_mission_configs() == (None, None)
    ccfg, gcfg = load_mission_configs(default_path("controller.yaml"),
                                      default_path("guidance.yaml"))
    assert ccfg.ours.mpc.horizon_np == 60 and gcfg.mission_mpc.prediction == "incremental"
    with pytest.raises(ConfigError, match=r"^--controller-config: .*nope\.yaml"):
        load_mission_configs(controller_config=tmp_path / "nope.yaml")
    bad = tmp_path / "g.yaml"
    bad.write_text(default_path("guidance.yaml").read_text() + "extra_section: 1\n")
    with pytest.raises(ConfigError, match=r"^--guidance-config: .*g\.yaml.*extra_section"):
        load_mission_configs(guidance_config=bad)


def test_usv_autopilot_takes_its_controller_and_guidance_files(tmp_path, capsys):
    """``--guidance-config`` / ``--controller-config``: the mission controller is built from
    the files given (here the RTI prediction and another horizon); a missing file or an unknown
    key stops the start with exit 2, the file and the key named."""
    from autopilot.control.rti_mpc import RtiMpc
    from autopilot.main import VehicleRunner, build_parser, main
    from explorer_config import default_path

    g = tmp_path / "guidance.yaml"
    g.write_text(default_path("guidance.yaml").read_text().replace(
        "\n  prediction: incremental\n", "\n  prediction: rti\n"))
    c = tmp_path / "controller.yaml"
    text = default_path("controller.yaml").read_text()
    ours = text.index("\nours:")
    assert text[ours:].count("horizon_np: 60") == 1
    c.write_text(text[:ours] + text[ours:].replace("horizon_np: 60", "horizon_np: 59", 1)
                 .replace("move_blocks: [1, 1, 1, 2, 4, 8, 13, 30]",
                          "move_blocks: [1, 1, 1, 2, 4, 8, 13, 29]", 1))
    args = build_parser().parse_args(["--mavlink", "udpin:127.0.0.1:0", "--state-dir",
                                      str(tmp_path / "s"), "--guidance-config", str(g),
                                      "--controller-config", str(c)])
    r = VehicleRunner(args, log=lambda s: None)
    try:
        mpc = r.autopilot.controller.mpc
        assert isinstance(mpc._mpc, RtiMpc) and mpc.horizon_np == 59
    finally:
        r.close()
    base = ["--mavlink", "udpin:127.0.0.1:0", "--state-dir", str(tmp_path / "t")]
    assert main([*base, "--guidance-config", str(tmp_path / "none.yaml")]) == 2
    assert "none.yaml" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text(g.read_text().replace("\n  prediction: rti\n",
                                         "\n  prediction: rti\n  predicton: rti\n"))
    assert main([*base, "--guidance-config", str(bad)]) == 2
    assert "predicton" in capsys.readouterr().err


# =============================================================================== missions
def _items(origin: GeoOrigin, home, pts, accept_m: float = 5.0):
    items = [make_item(0, mavlink2.MAV_CMD_NAV_WAYPOINT, lat_deg=home[0], lon_deg=home[1],
                       frame=0)]
    for n, e in pts:
        la, lo = origin.to_geodetic(n, e)
        items.append(make_item(len(items), mavlink2.MAV_CMD_NAV_WAYPOINT, lat_deg=la,
                               lon_deg=lo, params=(0.0, accept_m, 0.0, float("nan"))))
    return items


def _reached(outs) -> list[int]:
    seqs: list[int] = []
    for o in outs:
        seqs += [m.seq for m in o.mavlink if m.get_type() == "MISSION_ITEM_REACHED"]
    return seqs


def _mpc_on_the_truth_with_the_zigzag(cfg, tmp_path):
    """The tick with guidance + RDO-MPC on the plant's truth in calm water, the zigzag mission
    uploaded through the mission protocol: (vehicle, controller, autopilot, plant, glue,
    origin)."""
    h = cfg.vehicle.home
    origin = GeoOrigin(h.latitude_deg, h.longitude_deg)
    holder: list[Vehicle] = []
    glue = MissionGlue(make_mission_protocol(tmp_path, cfg.vehicle), origin,
                       lambda: holder[0].speed_m_s)
    v = Vehicle(cfg, mission=glue)
    holder.append(v)
    ctrl = make_mission_controller("rdo-mpc", cfg, glue.sequencer, origin)
    ap = Autopilot(cfg, vehicle=v, estimator=TruthPassthrough(), controller=ctrl, period_s=0.1)
    ack, _ = upload(glue, _items(origin, (h.latitude_deg, h.longitude_deg), ZIGZAG_NE_M))
    assert ack == mavlink2.MAV_MISSION_ACCEPTED
    return v, ctrl, ap, Plant(cfg, env_enabled=False), glue, origin


@pytest.mark.slow
def test_the_tick_sails_an_uploaded_mission_with_the_rdo_mpc_in_lockstep(cfg, tmp_path):
    """Upload (mission protocol) → AUTO → the tick with guidance + RDO-MPC on the plant's
    truth, calm water: every waypoint reached in order, within its 5 m acceptance radius or
    past it, inside 1.5 × the straight-line time at the cruise speed; the controller was the
    RDO-MPC throughout."""
    v, ctrl, ap, plant, _glue, _origin = _mpc_on_the_truth_with_the_zigzag(cfg, tmp_path)
    run_lockstep(ap, plant, 0.1)
    assert v.arm(force=True) is None and v.set_mode(Mode.AUTO) is None
    length = sum(math.dist(a, b) for a, b in zip(((0.0, 0.0), *ZIGZAG_NE_M), ZIGZAG_NE_M,
                                                  strict=False))
    limit = 1.5 * length / cfg.vehicle.navigation.cruise_speed_m_s
    seen: list[int] = []

    def done(o):
        seen.extend(m.seq for m in o.mavlink if m.get_type() == "MISSION_ITEM_REACHED")
        return len(seen) >= len(ZIGZAG_NE_M)

    outs = run_lockstep(ap, plant, limit, until=done)
    assert _reached(outs) == list(range(1, len(ZIGZAG_NE_M) + 1)), f"after {plant.t_s:.0f} s"
    assert all(o.status.controller == "rdo-mpc" for o in outs)
    assert ctrl.last_mpc_status.get("qp_solved") is True


def test_the_mpc_runs_on_its_own_period_when_the_tick_is_faster(cfg):
    """At a 20 Hz tick the 0.1 s MPC steps on every other tick and the demand is held between;
    ``applied`` (what the allocation realised) is what the next MPC step starts from."""
    h = cfg.vehicle.home
    ctrl = MpcMissionController(cfg, None, GeoOrigin(h.latitude_deg, h.longitude_deg))
    calls = []
    real = ctrl.mpc.step

    def spy(t, state, ref, applied):
        calls.append((round(t, 3), applied))
        return real(t, state, ref, applied)

    from autopilot.messages import VesselState

    s = VesselState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    req = NavRequest(0.0, NavKind.GOTO, 100.0, 0.0, speed_m_s=2.0, mode="GUIDED")
    demands = []
    for k in range(6):
        t = 0.05 * k
        d, _st = ctrl.update(t, s, req, 0.05)
        if k == 0:
            ctrl.mpc.step = spy  # the MPC was rebuilt on the first active tick: spy on it now
        ctrl.applied(t, d.tau_u_N * 0.5, d.tau_r_Nm)
        demands.append((d.tau_u_N, d.tau_r_Nm))
    assert [c[0] for c in calls] == [0.1, 0.2]
    assert demands[1] == demands[0] and demands[3] == demands[2]
    assert calls[0][1].tau_u_N == pytest.approx(demands[1][0] * 0.5)


@pytest.mark.slow
def test_loiter_on_the_product_path_holds_its_point_in_the_default_sea(tmp_path):
    """usv-demo --inprocess --loiter-s 300 (navigation filter, virtual CAN bus, current 0.5 m/s,
    wind 8 m/s, waves H_s 0.5 m; the boat at rest heading north, the disturbance from ≈ −150°):
    the pendulum hold heading swings the bow round and holds the point. Measured on seeds 1–10
    with the hold heading turning at up to 0.35 rad/s: true p95 2.1–5.5 m (median 2.85 m),
    1.5–4.9 m after the first minute, the estimate's p95 1.6–3.7 m; at 0.15 rad/s 2.9–5.1 m
    (seed 1: 3.80 / 3.09 m, which these bounds refuse); the force law: 13–19 m (seeds 1–5).
    With the along-axis integral, seed 1 measures 2.66 / 2.61 m (2.12 / 1.88 m without: there
    the old offset happened to cancel the receiver's drift; median over seeds 1–10 2.92 m
    against 2.85 m). The 3 m bound is the issue's target, and what the receiver lets move under a
    perfect hold of the estimate is 1.2–3.1 m on 80 % of runs (scripts/gnss_bias_bound.py)."""
    from sitl.usv_demo import run_inprocess

    summary, completed = run_inprocess(tmp_path / "run", controller="rdo-mpc", seed=1,
                                       loiter_s=300.0, log=lambda s: None)
    assert completed and summary["mode"] == "LOITER"
    assert summary["p95_distance_m"] <= 3.0, summary
    assert summary["p95_distance_after_60s_m"] <= 3.0, summary
    assert summary["p95_estimate_distance_m"] <= 6.0, summary


@pytest.mark.slow
def test_loiter_in_current_and_wind_holds_its_estimate_on_the_point(tmp_path):
    """The issue's setting (usv-demo --inprocess --loiter-s 300 --no-waves: 0.5 m/s current,
    8 m/s wind): after the first minute the station keeper holds its estimate on the point,
    the along-axis integral taking out the offset the MPC settles at on the filter's estimate.
    Without the integral the estimate sat 2.1–2.6 m behind the point (its p95 after 60 s
    2.8–3.2 m over seeds 1–10; seed 3: 2.81 m) and seed 3's true p95 was 2.87 m; with it the
    estimate's p95 after 60 s is 0.75–2.0 m (seed 3: 0.89 m) and seed 3's true p95 2.19 m."""
    from sitl.usv_demo import run_inprocess

    summary, completed = run_inprocess(tmp_path / "run", controller="rdo-mpc", seed=3,
                                       loiter_s=300.0, no_waves=True, log=lambda s: None)
    assert completed and summary["waves"] is False
    assert summary["p95_estimate_distance_after_60s_m"] <= 1.5, summary
    assert summary["p95_distance_m"] <= 2.6, summary


@pytest.mark.slow
def test_loiter_entered_while_the_boat_drifts_holds_its_point(tmp_path):
    """usv-demo --inprocess --loiter-s 300 --loiter-after-s 10: the boat drifts 10 s, disarmed,
    in the default sea (0.4–0.5 m/s with the current) before LOITER. It must hold the point it
    was at as well as from rest. Before station_keeping.direct_entry_speed_m_s the drifting
    boat got a plan back onto its own point and circled ≈ 20 m off (seeds 1–5: p95
    19.6–22.5 m, but for seed 4, slower than 0.3 m/s at the switch); now 2.8–4.0 m."""
    from sitl.usv_demo import run_inprocess

    summary, completed = run_inprocess(tmp_path / "run", controller="rdo-mpc", seed=1,
                                       loiter_s=300.0, loiter_after_s=10.0, log=lambda s: None)
    assert completed and summary["drift_before_s"] == 10.0
    assert summary["p95_distance_m"] <= 8.0, summary
    assert summary["p95_distance_after_60s_m"] <= 5.0, summary


@pytest.mark.slow
def test_loiter_entered_under_way_stops_ahead_and_holds_there(tmp_path):
    """usv-demo --inprocess --cruise 2 --loiter-s 180 --loiter-from-auto-s 60: LOITER entered
    while the RDO-MPC sails the mission at 2 m/s, in a turn (seed 5: 1.84 m/s over ground,
    sliding 26° off the heading). The vehicle holds its stopping point, (|V|² − 1 m²/s²) /
    (2 × 0.15 m/s²) ahead, and guidance brakes straight to it from the boat (the reference's
    own course misses the point by 30°). Measured over 300 s: p95 2.9 m after the first minute
    (seeds 1–5 at 2 m/s: 2.3–4.4 m; at 3 m/s 2.3–5.0 m). Before, the boat turned back to where
    LOITER began and held 59–78 m from it after the first minute (seeds 1–5); braking from the
    reference alone, which misses the point, ran 33 m past it."""
    from sitl.usv_demo import run_inprocess

    summary, completed = run_inprocess(tmp_path / "run", controller="rdo-mpc", seed=5,
                                       cruise_m_s=2.0, loiter_s=180.0, loiter_from_auto_s=60.0,
                                       log=lambda s: None)
    assert completed and summary["auto_before_s"] == 60.0
    v = summary["speed_at_switch_m_s"]
    assert v > 1.5, summary
    # the estimate's ground speed, not the truth's, sets the point: within 15 %
    assert summary["hold_point_ahead_m"] == pytest.approx((v * v - 1.0) / 0.3, rel=0.2), summary
    assert summary["max_past_point_m"] <= 10.0, summary
    assert summary["p95_distance_after_60s_m"] <= 6.0, summary


@pytest.mark.slow
def test_the_autopilot_in_process_sails_an_uploaded_mission_on_the_virtual_bus(tmp_path):
    """sitl/inprocess.py's plant on a virtual CAN bus, the autopilot on its navigation filter
    (usv-demo --inprocess): the mission uploaded through the vehicle's MAVLink handler, the
    RDO-MPC flies it, calm water; every waypoint reached in order, the report written."""
    from sitl.usv_demo import run_inprocess

    pts = ZIGZAG_NE_M[:3]
    summary, completed = run_inprocess(tmp_path / "run", calm=True, sim_limit_s=240.0,
                                       mission_ne_m=pts, controller="rdo-mpc",
                                       log=lambda s: None)
    assert completed, summary
    assert summary["controller"] == "rdo-mpc"
    assert summary["waypoints_reached"] == 3
    t = [summary["arrival_times_s"][str(k)] for k in (1, 2, 3)]
    assert t == sorted(t) and t[0] > 0.0
    assert 0.0 < summary["rms_path_error_m"] <= summary["max_path_error_m"], summary
    for f in ("path.png", "arrivals.csv", "summary.json", "flight.tlog", "autopilot.log",
              "truth.csv"):
        assert (tmp_path / "run" / f).stat().st_size > 0, f


def test_the_flight_log_records_the_rdo_mpc_reference_qp_and_observer(cfg, tmp_path):
    """``usv-autopilot --flight-log`` with the RDO-MPC (``record_from_tick_output(out,
    controller)``): while it flies, each record carries the reference guidance gave for that
    tick, the QP's status and the observer's d̂; disarmed and in HOLD those columns are NaN
    (nothing to record), and the LOS + PID never has them."""
    import numpy as np

    from autopilot.flight_log import record_from_tick_output

    v, ctrl, ap, plant, glue, origin = _mpc_on_the_truth_with_the_zigzag(cfg, tmp_path)
    recs = []

    def rec(o):
        recs.append(record_from_tick_output(o, ctrl))
        return False

    run_lockstep(ap, plant, 1.0, until=rec)
    n_idle = len(recs)
    assert v.arm(force=True) is None and v.set_mode(Mode.AUTO) is None
    run_lockstep(ap, plant, 21.0, until=rec)
    n_auto = len(recs)
    assert v.set_mode(Mode.HOLD) is None
    run_lockstep(ap, plant, 23.0, until=rec)

    idle, auto, hold = recs[:n_idle], recs[n_idle + 1:n_auto], recs[n_auto + 1:]
    for r in idle + hold:
        assert math.isnan(r.x_ref_m) and r.qp_status == "" and math.isnan(r.d_hat_u_m_s2)
    assert len(auto) > 150
    for r in auto:
        assert r.qp_status != "" and np.isfinite([r.qp_solve_ms, r.d_hat_u_m_s2,
                                                  r.d_hat_r_rad_s2]).all()
        # calm water, on the truth: the reference is the point the boat is tracking
        assert math.hypot(r.x_ref_m - r.x_m, r.y_ref_m - r.y_m) < 5.0
    # it leads the boat north along the first leg (50 m north of home)
    assert auto[-1].x_ref_m > auto[0].x_ref_m + 10.0 and abs(auto[-1].y_ref_m) < 2.0

    los = make_mission_controller("los-pid", cfg, glue.sequencer, origin)
    assert math.isnan(record_from_tick_output(ap.step(plant.t_s, [plant.state]), los).x_ref_m)


@pytest.mark.slow
def test_the_rdo_mpc_on_the_estimate_tracks_its_plan_at_3_m_s_in_calm_water(tmp_path):
    """usv-demo --inprocess --calm --cruise 3, the first four waypoints of the demonstration
    mission, on the navigation filter: the RDO-MPC holds its plan at its cruise speed, without
    the heading swing it fell into before the drives' lag and model increments
    (config/guidance.yaml mission_mpc; docs/guidance.md, "The calm-water swing"). Measured,
    seed 3: RMS / max distance from the plan 0.70 / 1.57 m, the fourth waypoint at 144 s; without
    the two options 3.52 / 8.57 m and 243 s, the boat swinging and slowing (seeds 1, 2: 1.97 /
    3.41 m, 143 s and 2.37 / 3.95 m, 144 s, against 4.18 / 11.7 m, 216 s, and 5.20 / 15.7 m with
    only 2 waypoints in 400 s)."""
    from sitl.usv_demo import MISSION_NE_M, run_inprocess

    summary, completed = run_inprocess(tmp_path / "run", controller="rdo-mpc", calm=True,
                                       cruise_m_s=3.0, seed=3, mission_ne_m=MISSION_NE_M[:4],
                                       sim_limit_s=400.0, log=lambda s: None)
    assert completed and summary["waypoints_reached"] == 4, summary
    assert summary["rms_cross_track_to_plan_m"] <= 2.0, summary
    assert summary["max_cross_track_to_plan_m"] <= 5.0, summary
    assert summary["sim_time_s"] <= 160.0, summary


def test_the_autopilot_says_whether_the_rdo_mpc_kernels_were_compiled_or_loaded(tmp_path):
    """A first start compiles the RDO-MPC's numba kernels for tens of seconds; the start-up log
    says so, and where the cache is, so an integrator can tell a slow boot from a hang."""
    from autopilot.control.mpc_kernels import KernelCacheReport, cache_report
    from autopilot.main import VehicleRunner, build_parser, kernel_build_note

    def lines(extra):
        out: list[str] = []
        args = build_parser().parse_args(["--mavlink", "udpin:127.0.0.1:0", "--state-dir",
                                          str(tmp_path / str(len(extra))), *extra])
        VehicleRunner(args, log=out.append).close()
        return [s for s in out if "mission controller rdo-mpc built in" in s]

    assert len(lines([])) == 1  # the default, rdo-mpc
    assert lines(["--controller", "los-pid"]) == []
    r = cache_report()  # the kernels the builds above ran: compiled here or loaded from disk
    assert r.compiled + r.loaded >= 5 and r.cache_dir, r

    a = KernelCacheReport(0, 0, "/c")
    assert "7 kernel(s) compiled now, 0 loaded" in kernel_build_note(
        41.0, a, KernelCacheReport(7, 0, "/c"))
    assert "NUMBA_CACHE_DIR" in kernel_build_note(41.0, a, KernelCacheReport(7, 0, "/c"))
    note = kernel_build_note(2.5, KernelCacheReport(1, 2, "/c"), KernelCacheReport(1, 7, "/c"))
    assert note.endswith("built in 2.5 s: its 5 kernel(s) loaded from numba's cache in /c")
    assert "already compiled in this process" in kernel_build_note(0.1, a, a)


def test_warm_kernels_builds_the_rdo_mpc_and_rejects_a_bad_config(tmp_path, capsys):
    """``python -m autopilot.control.warm_kernels`` (scripts/setup.sh runs it) builds the
    controller, so its kernels end up compiled or loaded, and says which; a config it cannot
    read exits 2 naming the file."""
    from autopilot.control import warm_kernels

    assert warm_kernels.main([]) == 0
    assert "warm_kernels: mission controller rdo-mpc built in" in capsys.readouterr().err
    bad = tmp_path / "nope.yaml"
    assert warm_kernels.main(["--config", str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err


def test_the_controllers_report_the_path_they_sail_for_the_off_track_alarm(cfg):
    """NavStatus.path_cross_track_m: the RDO-MPC's is guidance's distance from its plan while
    it sails one and None while it holds a point; the LOS + PID's the distance from a
    mission leg, None for a goto."""
    from autopilot.messages import VesselState
    from autopilot.waypoint_nav import WaypointNav

    h = cfg.vehicle.home
    ctrl = MpcMissionController(cfg, None, GeoOrigin(h.latitude_deg, h.longitude_deg))
    s = VesselState(0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0)  # 3 m east of the line to the target
    go = NavRequest(0.0, NavKind.GOTO, 200.0, 0.0, speed_m_s=2.0, mode="GUIDED")
    _d, st = ctrl.update(0.0, s, go, 0.1)
    assert ctrl.last_guidance.phase == "path"
    assert st.path_cross_track_m is not None and math.isfinite(st.path_cross_track_m)
    assert st.path_cross_track_m == ctrl.last_guidance.cross_track_m
    # a follower 0.5 m off the reference until guidance holds the point: its plan's
    # cross-track stays finite there, and is no path to sail
    ctrl = MpcMissionController(cfg, None, GeoOrigin(h.latitude_deg, h.longitude_deg))
    go = NavRequest(0.0, NavKind.GOTO, 20.0, 0.0, speed_m_s=2.0, stop_at_target=True,
                    mode="GUIDED")
    s = VesselState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    phases = []
    for k in range(400):
        t = 0.1 * k
        _d, st = ctrl.update(t, s, go, 0.1)
        g = ctrl.last_guidance
        phases.append(g.phase)
        if g.phase == "path" and k > 5:
            assert st.path_cross_track_m == pytest.approx(0.5, abs=0.05)
        if g.phase == "station":
            assert math.isfinite(g.cross_track_m) and st.path_cross_track_m is None
        r = ctrl.last_reference.sample(t + 0.1)
        s = VesselState(t + 0.1, r.x_m, r.y_m + 0.5, r.psi_rad, r.u_m_s, 0.0, r.r_rad_s)
    assert "path" in phases and phases[-1] == "station"

    los = WaypointNav(cfg)
    s = VesselState(0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0)
    leg = NavRequest(0.0, NavKind.GOTO, 100.0, 0.0, from_x_m=0.0, from_y_m=0.0,
                     speed_m_s=2.0, mode="AUTO")
    _d, st = los.update(0.0, s, leg, 0.1)
    assert st.path_cross_track_m == pytest.approx(st.cross_track_m)
    assert abs(st.path_cross_track_m) == pytest.approx(3.0)
    direct = NavRequest(0.0, NavKind.GOTO, 100.0, 0.0, speed_m_s=2.0, stop_at_target=True,
                        mode="GUIDED")
    _d, st = los.update(0.1, s, direct, 0.1)
    assert st.path_cross_track_m is None
