"""Closed loop: the RDO-MPC flies a short mission on the guidance reference (lockstep SITL)."""

from __future__ import annotations

import json

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.vehicle.geo import GeoOrigin
from mission.items import make_item
from mission.plan_files import dump_waypoints
from sitl.cli import main as usv_sim
from sitl.mission_run import run_mission

ORIGIN = GeoOrigin(31.2, 120.2)


def _items(points):
    wp = mavlink2.MAV_CMD_NAV_WAYPOINT
    items = [make_item(0, wp, lat_deg=31.2, lon_deg=120.2, frame=mavlink2.MAV_FRAME_GLOBAL)]
    for n, e in points:
        lat, lon = ORIGIN.to_geodetic(n, e)
        items.append(make_item(len(items), wp, lat_deg=lat, lon_deg=lon))
    return tuple(items)


SHORT = [(80.0, 0.0), (130.0, 60.0), (90.0, 120.0)]


@pytest.mark.slow
@pytest.mark.parametrize("controller, max_xt", [("rdo-mpc", 2.0), ("los-pid", 4.0)])
def test_short_mission_closed_loop_calm(cfg, controller, max_xt):
    m, _log = run_mission(cfg, _items(SHORT), controller, cruise_m_s=2.0, environment=False)
    assert m["mission_complete"]
    assert m["waypoints_reached"] == [1, 2, 3]
    assert m["max_cross_track_m"] <= max_xt, m
    assert m["rms_cross_track_m"] <= max_xt / 2, m


def test_cli_rejects_bad_input(tmp_path, capsys):
    f = tmp_path / "m.waypoints"
    f.write_text(dump_waypoints(_items(SHORT)))
    with pytest.raises(SystemExit):
        usv_sim(["mission", str(f), "--cruise", "-1"])
    assert "must be a finite number > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        usv_sim(["mission", str(f), "--controller", "nope"])


@pytest.mark.slow
def test_cli_writes_json(tmp_path):
    f = tmp_path / "m.waypoints"
    f.write_text(dump_waypoints(_items([(40.0, 0.0), (60.0, 30.0)])))
    out = tmp_path / "r.json"
    rc = usv_sim(["mission", str(f), "--controller", "los-pid", "--cruise", "1.5", "--calm",
                  "--json", str(out)])
    data = json.loads(out.read_text())
    assert rc == 0 and data["waypoints_reached"] == [1, 2] and data["waypoints_total"] == 2
    for key in ("rms_cross_track_m", "max_cross_track_m", "worst_turn_overshoot_m",
                "arrival_times_s", "sim_time_s", "controller"):
        assert key in data


def test_loiter_can_start_under_way():
    """usv-sim loiter --start-speed U (docs/guidance.md: LOITER entered under way): the boat
    switches to LOITER at U m/s with its drives at the straight-line thrust for U and the
    controller told so; the first samples show it still at U. Out-of-range speeds are refused,
    naming the argument."""
    import math

    import numpy as np

    from autopilot.config import load_config
    from sitl.mission_run import run_loiter

    cfg = load_config()
    metrics, log = run_loiter(cfg, "rdo-mpc", duration_s=2.0, start_speed_m_s=3.0,
                              disturbance="none")
    assert metrics["start_speed_m_s"] == 3.0
    x, y, _psi = log.pose[5]  # 0.5 s: about 1.5 m on along the start heading (north)
    assert x == pytest.approx(1.5, abs=0.2) and abs(y) < 0.3
    assert np.hypot(*np.asarray(log.pose)[-1, :2]) > 5.0  # still going: ≥ 2.5 m/s over 2 s
    for bad in (-0.1, 6.5, math.nan):
        with pytest.raises(ValueError, match="start_speed_m_s must be in"):
            run_loiter(cfg, "rdo-mpc", duration_s=1.0, start_speed_m_s=bad)
    with pytest.raises(SystemExit):
        usv_sim(["loiter", "--start-speed", "-1"])
    # the hold point is the stopping point: (U² − v₀²)/(2a) ahead along the start heading
    assert metrics["hold_point_ahead_m"] == pytest.approx((9.0 - 1.0) / 0.3)


@pytest.mark.slow
def test_loiter_on_the_navigation_filter_matches_the_product_path():
    """usv-sim loiter --estimator ekf: guidance and the RDO-MPC on the navigation filter's
    estimate, as the boat (and usv-demo --inprocess) run. Seeds 1–10: p95 2.3–3.7 m, median
    2.7 m (the product path: 2.1–5.5 m, median 2.85 m). On the true state the same loop
    wanders 23 m on seed 1: the truth's wave-frequency motion reaches the pendulum hold
    heading's rate term, which the filter smooths (docs/guidance.md, "LOITER entered under
    way"). Distances are true in both."""
    from autopilot.config import load_config
    from sitl.mission_run import run_loiter

    cfg = load_config()
    metrics, _log = run_loiter(cfg, "rdo-mpc", seed=1, estimator="ekf")
    assert metrics["estimator"] == "ekf"
    assert metrics["p95_distance_m"] <= 3.0, metrics
    assert metrics["p95_distance_after_60s_m"] <= 2.5, metrics
    with pytest.raises(ValueError, match="estimator must be 'truth' or 'ekf'"):
        run_loiter(cfg, "rdo-mpc", duration_s=1.0, estimator="kalman")
    with pytest.raises(ValueError, match="start_speed_m_s must be 0 with it"):
        run_loiter(cfg, "rdo-mpc", duration_s=1.0, estimator="ekf", start_speed_m_s=2.0)
    with pytest.raises(SystemExit):
        usv_sim(["loiter", "--estimator", "kalman"])
