"""Guidance: turn radius, speed profile, continuity on rejoin, DO_JUMP, RTL, hold, weathervane."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.config import ConfigError
from autopilot.gnc import stopping_point_ned_m, wrap_pi
from autopilot.guidance import (
    Guidance,
    GuidanceMode,
    GuidanceRequest,
    PlanWaypoint,
    Replanned,
    StartState,
    StationKeepingStarted,
    build_plan,
    load_guidance_config,
    nearest_rally,
    steady_turn,
    upcoming_waypoints,
)
from autopilot.guidance.path import Path, dubins_csc
from autopilot.guidance.plan import accel_limits
from autopilot.guidance.station import Weathervane, current_force_ned, weathervane_heading_rad
from autopilot.messages import VesselState
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vessel import HullParams, nu_dot_decoupled
from mission.items import make_item
from mission.sequencer import ItemReached, ItemStarted, MissionSequencer
from sitl.scenarios import input_limits

ORIGIN = GeoOrigin(31.2, 120.2)
WP = mavlink2.MAV_CMD_NAV_WAYPOINT


@pytest.fixture(scope="module")
def setup(cfg):
    hull = HullParams.from_config(cfg.vessel)
    alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
    limits = input_limits(cfg, alloc)
    gcfg = load_guidance_config()
    return hull, alloc, limits, gcfg


def _guidance(setup) -> Guidance:
    hull, alloc, limits, gcfg = setup
    return Guidance(hull, limits, ORIGIN, gcfg, alloc=alloc)


def _mission(points_ne, holds=None, extra=None):
    """Home + waypoints at local (north, east); ``extra`` = {index: item} inserted after it."""
    items = [make_item(0, WP, lat_deg=31.2, lon_deg=120.2, frame=mavlink2.MAV_FRAME_GLOBAL)]
    holds = holds or {}
    for n, e in points_ne:
        lat, lon = ORIGIN.to_geodetic(n, e)
        k = len(items)
        items.append(make_item(k, WP, lat_deg=lat, lon_deg=lon, params=(holds.get(k, 0.0), 0, 0,
                                                                         0)))
        if extra and k in extra:
            for it in extra[k]:
                items.append(make_item(len(items), it[0], params=it[1]))
    return tuple(items)


def _follow(g: Guidance, seq: MissionSequencer | None, modes, t_end_s: float, dt: float = 0.1,
            nav0: VesselState | None = None, cruise: float = 3.0, jump_at=None):
    """Fly a perfect follower (the boat is where the reference is). ``modes(t) -> request``."""
    nav = nav0 or VesselState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    refs, events, seq_events = [], [], []
    t = 0.0
    while t <= t_end_s + 1e-9:
        if jump_at is not None and abs(t - jump_at[0]) < dt / 2:
            nav = jump_at[1]
        if seq is not None:
            lat, lon = ORIGIN.to_geodetic(nav.x_m, nav.y_m)
            seq_events += [(t, e) for e in seq.update(t, lat, lon)]
        out = g.update(t, nav, modes(t), seq)
        events += [(t, e) for e in out.events]
        r = out.reference.sample(t)
        refs.append((t, r.x_m, r.y_m, r.psi_rad, r.u_m_s, r.v_m_s, r.r_rad_s))
        r1 = out.reference.sample(t + dt)
        nav = VesselState(t + dt, r1.x_m, r1.y_m, float(wrap_pi(r1.psi_rad)), r1.u_m_s, r1.v_m_s,
                          r1.r_rad_s)
        t = round(t + dt, 6)
    return np.array(refs), events, seq_events


# ---------------------------------------------------------------------------- turning
def test_steady_turn_is_an_equilibrium_of_the_hull_model(setup):
    hull = setup[0]
    for u, r in [(2.0, 0.1), (3.0, -0.08), (4.0, 0.03), (1.0, 0.3)]:
        v, tu, tr = steady_turn(hull, u, r)
        nd = nu_dot_decoupled(hull, np.array([u, float(v), r]), np.array([float(tu), 0.0,
                                                                          float(tr)]))
        assert np.max(np.abs(nd)) < 1e-9, (u, r, nd)


def test_min_radius_respects_the_yaw_budget_and_grows_with_speed(setup):
    hull, _alloc, _limits, gcfg = setup
    g = _guidance(setup)
    tt = g.table
    assert np.all(np.diff(tt.min_radius_table_m) >= -1e-12)
    for i, u in enumerate(tt.speeds_m_s):
        r = u / tt.min_radius_table_m[i]
        _v, _tu, tr = steady_turn(hull, u, r)
        assert abs(float(tr)) <= tt.yaw_moment_budget_Nm[i] + 1.0, (u, r, tr)
        assert u * u / tt.min_radius_table_m[i] <= gcfg.turning.max_lateral_accel_m_s2 + 1e-9
        v, _tu, _tr = steady_turn(hull, u, r)
        assert abs(math.degrees(math.atan2(float(v), u))) <= gcfg.turning.max_sideslip_deg + 1e-9
    # at 4 m/s the yaw budget binds: a 10 % tighter turn needs more than the budget
    i4 = int(np.argmin(np.abs(tt.speeds_m_s - 4.0)))
    _v, _tu, tr = steady_turn(hull, 4.0, 1.1 * 4.0 / tt.min_radius_table_m[i4])
    assert abs(float(tr)) > tt.yaw_moment_budget_Nm[i4]
    # at 3 m/s the sideslip bound binds: 10 % tighter slips more than 8°
    i3 = int(np.argmin(np.abs(tt.speeds_m_s - 3.0)))
    v3, _tu, _tr = steady_turn(hull, 3.0, 1.1 * 3.0 / tt.min_radius_table_m[i3])
    assert abs(math.degrees(math.atan2(float(v3), 3.0))) > gcfg.turning.max_sideslip_deg


def test_dubins_reaches_the_goal_pose():
    rng = np.random.default_rng(7)
    for _ in range(300):
        start = (0.0, 0.0, float(rng.uniform(-3, 3)))
        goal = (float(rng.uniform(-80, 80)), float(rng.uniform(-80, 80)), float(rng.uniform(-3, 3)))
        rho = float(rng.uniform(5, 25))
        res = dubins_csc(start, goal, rho)
        assert res is not None
        prims, length = res
        if length < 1e-6:
            continue
        x, y, c = Path(prims).end_pose()
        assert math.hypot(x - goal[0], y - goal[1]) < 1e-6
        assert abs(float(wrap_pi(c - goal[2]))) < 1e-6
        assert all(abs(p.kappa_per_m) <= 1 / rho + 1e-12 for p in prims)


# ---------------------------------------------------------------------------- plan geometry
def _plan(setup, points, speed=3.0, start=None, stop_last=True):
    hull, _alloc, limits, gcfg = setup
    g = _guidance(setup)
    wps = [PlanWaypoint(i + 1, x, y, speed, stop_last and i == len(points) - 1)
           for i, (x, y) in enumerate(points)]
    st = start or StartState(0.0, 0.0, 0.0, 0.0, 0.0)
    return build_plan(st, None, wps, g.table, hull, limits, gcfg), g


def test_a_start_from_the_boat_just_off_the_leg_starts_on_it(setup):
    """A mission started 0.4 m beside its first leg (the estimate's offset at AUTO, measured)
    starts on the leg at the boat's projection, at the leg's speed profile: no rejoin S-curve
    at R_min(min speed), which slowed the start to 0.5 m/s on two 5° arcs. From the reference
    (continuity), further off, or pointing away, the rejoin curve stays."""
    hull, _alloc, limits, gcfg = setup
    g = _guidance(setup)
    rj = gcfg.rejoin
    wps = [PlanWaypoint(1, 100.0, 0.0, 3.0, False), PlanWaypoint(2, 150.0, 86.6, 3.0, True)]
    origin = (0.0, 0.38)
    start = StartState(0.0, 0.0, 0.0, 0.0, 0.0)
    direct = build_plan(start, origin, wps, g.table, hull, limits, gcfg, direct_join=True)
    assert direct.join_s_m == 0.0
    # its first point is the boat's projection on the leg, and the first 40 m are straight
    assert math.hypot(direct.x_m[0] - 0.0, direct.y_m[0] - 0.38) < 0.01
    first = direct.s_m <= 40.0
    assert np.all(np.abs(direct.kappa_per_m[first]) < 1e-9)
    # the speed only rises from rest until the leg's cruise speed
    v = direct.speed_m_s[first]
    assert np.all(np.diff(v) >= -1e-9) and v[-1] == pytest.approx(3.0)
    curved = build_plan(start, origin, wps, g.table, hull, limits, gcfg, direct_join=False)
    assert curved.join_s_m > 1.0
    assert np.max(np.abs(curved.kappa_per_m[curved.s_m <= 10.0])) > 0.05
    assert np.any(np.diff(curved.speed_m_s[curved.s_m <= 10.0]) < -1e-3)  # the old slow-down
    # beyond the distance, or pointing away, a rejoin curve
    far = StartState(0.0, 0.38 - rj.direct_join_distance_m - 0.5, 0.0, 0.0, 0.0)
    assert build_plan(far, origin, wps, g.table, hull, limits, gcfg,
                      direct_join=True).join_s_m > 1.0
    turned = StartState(0.0, 0.0, rj.direct_join_heading_rad + 0.05, 0.0, 0.0)
    assert build_plan(turned, origin, wps, g.table, hull, limits, gcfg,
                      direct_join=True).join_s_m > 1.0


def test_guidance_starts_a_mission_from_the_boat_on_the_leg(setup):
    """A mission started 0.4 m beside its first leg: guidance plans from the boat with
    direct_join (only a plan from the boat gets it; from the reference it would be a jump), so
    the reference starts on the leg abeam of the boat."""
    g = _guidance(setup)
    seq = MissionSequencer(_mission([(100.0, 0.0), (150.0, 86.6)]))
    seq.update(0.0, *ORIGIN.to_geodetic(0.0, 0.0))  # the position at the start: home
    seq.start(0.0)  # so the first leg starts at home
    assert seq.target.origin_lat_deg is not None
    nav = VesselState(0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.0)  # 0.4 m east of the leg, along it
    out = g.update(0.0, nav, GuidanceRequest(0.0, GuidanceMode.AUTO, 3.0), seq)
    assert [e.start for e in out.events if isinstance(e, Replanned)] == ["boat"]
    assert g.plan.join_s_m == 0.0
    r = out.reference.sample(0.0)
    assert math.hypot(r.x_m - 0.0, r.y_m - 0.0) < 0.01  # on the leg, abeam of the boat


SQUAREISH = [(200.0, 0.0), (300.0, 160.0), (220.0, 330.0), (300.0, 500.0), (180.0, 620.0)]
SHORT = [(100.0, 0.0), (160.0, 80.0), (110.0, 170.0), (160.0, 250.0), (100.0, 320.0)]


@pytest.mark.parametrize("speed", [2.0, 3.0, 4.0])
def test_turn_radius_respected_at_the_planned_speed(setup, speed):
    plan, g = _plan(setup, SQUAREISH, speed)
    assert plan.waypoints[-1].seq == 5  # every corner fits (no pivot stop)
    k = np.abs(plan.kappa_per_m)
    curved = k > 1e-9
    assert curved.any()
    radius = 1.0 / k[curved]
    need = np.array([g.table.min_radius_m(v) for v in plan.speed_m_s[curved]])
    assert np.all(radius >= need - 1e-6)
    # the legs are long enough: every corner is planned at R_min(cruise), not tighter or slower
    assert plan.corner_radii_m == pytest.approx([g.table.min_radius_m(speed)] * 4)


def test_plan_is_continuous(setup):
    plan, _g = _plan(setup, SQUAREISH, 3.0)
    step = np.hypot(np.diff(plan.x_m), np.diff(plan.y_m))
    ds = np.diff(plan.s_m)
    assert np.all(step <= ds + 1e-6)
    assert np.max(np.abs(np.diff(plan.chi_rad))) <= np.max(ds) * np.max(np.abs(
        plan.kappa_per_m)) + 1e-6
    assert np.max(np.abs(np.diff(plan.psi_rad))) < 0.02
    # v(s) = √(2 a s) near a stop: continuous in v², i.e. in time (the closed-loop tests)
    assert np.max(np.abs(np.diff(plan.speed_m_s**2))) < 0.2


def test_speed_profile_limits(setup):
    hull, _alloc, limits, gcfg = setup
    plan, g = _plan(setup, SQUAREISH, 4.0)
    v, s = plan.speed_m_s, plan.s_m
    assert v[0] == pytest.approx(0.0) and v[-1] == pytest.approx(0.0)
    assert np.all(v <= 4.0 + 1e-9) and np.all(v >= 0.0)
    dv2 = np.diff(v**2) / np.diff(s)
    a, d = accel_limits(hull, limits, gcfg, v[:-1])
    assert np.all(dv2 <= 2 * a + 1e-6)
    _a2, d2 = accel_limits(hull, limits, gcfg, v[1:])
    assert np.all(-dv2 <= 2 * np.maximum(d, d2) + 1e-6)
    # on the arcs the speed is one whose R_min fits the arc
    curved = np.abs(plan.kappa_per_m) > 1e-9
    for vi, ki in zip(v[curved], plan.kappa_per_m[curved], strict=True):
        assert g.table.min_radius_m(vi) <= 1.0 / abs(ki) + 1e-6
    # slows for turns: legs too short for R_min(4 m/s) = 114 m force slower, tighter corners
    short, _g2 = _plan(setup, [(80.0, 0.0), (80.0, 80.0), (0.0, 80.0), (0.0, 160.0)], 4.0)
    curved2 = np.abs(short.kappa_per_m) > 1e-9
    assert np.max(short.speed_m_s[curved2]) <= 3.0 + 1e-6
    assert np.max(short.speed_m_s) > np.max(short.speed_m_s[curved2]) + 0.1  # faster between
    # and ends slowly: the last 10 m below 1.2 m/s
    assert np.all(v[s > s[-1] - 10.0] < 1.2)


def _with_corner_offset(setup, offset_m):
    hull, alloc, limits, gcfg = setup
    path = gcfg.path.model_copy(update={"max_corner_offset_m": offset_m})
    return hull, alloc, limits, gcfg.model_copy(update={"path": path})


def _legs_distance(plan, points):
    """Each plan sample's distance from the nearest mission leg (the polyline from the start)."""
    pts = np.array([(0.0, 0.0), *points])
    p = np.c_[plan.x_m, plan.y_m]
    out = np.full(len(p), np.inf)
    for a, b in itertools.pairwise(pts):
        ab = b - a
        t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
        out = np.minimum(out, np.hypot(*(p - a - t[:, None] * ab).T))
    return out


# the usv-demo mission's shape: 100 m legs, 60° turns alternating port and starboard
_H60 = 50.0 * math.sqrt(3.0)
ZIGZAG60 = [(100.0, 0.0), (150.0, _H60), (250.0, _H60), (300.0, 2 * _H60), (400.0, 2 * _H60)]


@pytest.mark.parametrize("offset_m", [3.0, 5.0])
def test_corner_offset_limit_keeps_the_plan_within_it_of_the_legs(setup, offset_m):
    """60° corners at 3 m/s: R_min(3 m/s) = 43.5 m passes R (1 − cos 30°) = 5.8 m inside the
    legs. With path.max_corner_offset_m = c the plan passes at most c from them (and c itself:
    no tighter than it must be), and each corner is flown at the fastest speed its smaller
    radius allows, faster again between the corners."""
    free, g = _plan(_with_corner_offset(setup, None), ZIGZAG60, 3.0)
    r_free = g.table.min_radius_m(3.0)
    assert free.corner_radii_m == pytest.approx([r_free] * 4)
    # the distance from the legs has a kink at the arc's midpoint (slope sin 30° either side)
    # and the plan is sampled every 0.25 m: the largest sample is within 0.07 m of the peak
    assert np.max(_legs_distance(free, ZIGZAG60)) == pytest.approx(
        r_free * (1.0 - math.cos(math.radians(30.0))), abs=0.07)
    plan, g = _plan(_with_corner_offset(setup, offset_m), ZIGZAG60, 3.0)
    assert plan.waypoints[-1].seq == 5 and not plan.truncated  # no corner became a stop
    r = offset_m / (1.0 - math.cos(math.radians(30.0)))
    assert plan.corner_radii_m == pytest.approx([r] * 4, rel=1e-9)
    d = _legs_distance(plan, ZIGZAG60)
    assert np.max(d) <= offset_m + 1e-3 and np.max(d) >= offset_m - 0.07
    curved = np.abs(plan.kappa_per_m) > 1e-9
    u_corner = g.table.max_speed_for_radius_m_s(r)
    assert u_corner < 3.0 - 0.3
    assert np.max(plan.speed_m_s[curved]) <= u_corner + 1e-6
    assert np.max(plan.speed_m_s[~curved]) > u_corner + 0.3


def test_a_corner_offset_below_the_smallest_radius_makes_the_corner_a_stop(setup):
    """c = 1 m needs R = 7.5 m on a 60° corner, below the 10 m floor: the plan stops at the
    first waypoint (a pivot turn there) instead of cutting the corner wider than asked."""
    plan, g = _plan(_with_corner_offset(setup, 1.0), ZIGZAG60, 3.0)
    assert 1.0 / (1.0 - math.cos(math.radians(30.0))) < float(g.table.min_radius_table_m[0])
    assert plan.waypoints[-1].seq == 1 and plan.waypoints[-1].stop and plan.truncated
    assert plan.speed_m_s[-1] == 0.0
    assert np.max(_legs_distance(plan, ZIGZAG60)) < 1e-6


def test_sharp_turn_becomes_a_stop(setup):
    # a 100° turn whose fillet would fit (R_min(3 m/s) tan 50° = 52 m on legs of 100 and 200 m)
    plan, _g = _plan(setup, [(100.0, 0.0), (65.3, 197.0), (30.0, 400.0)], 3.0)
    assert plan.waypoints[-1].seq == 1 and plan.waypoints[-1].stop and plan.truncated
    assert plan.speed_m_s[-1] == 0.0


def test_a_right_angle_rounded_on_the_wire_is_filleted_and_a_sharper_turn_stops(setup):
    # A mission's right angle arrives 90° ± a few 1e-5 rad (the items' 1e-7° rounding, and the
    # local frame's parallels not being straight lines): it must not flip between a fillet and
    # a stop on that rounding. The fillet stays r·δ short of the waypoint's perpendicular line,
    # within the sequencer's PASS_LINE_TOLERANCE_M.
    for lean_m in (-0.01, 0.0, 0.01):
        plan, _g = _plan(setup, [(200.0, 0.0), (200.0 + lean_m, 200.0)], 3.0)
        assert not plan.truncated and plan.waypoints[-1].seq == 2, lean_m
        assert plan.corner_radii_m[0] > 20.0
    plan, _g = _plan(setup, [(200.0, 0.0), (196.5, 200.0)], 3.0)  # a 91° turn
    assert plan.truncated and plan.waypoints[-1].seq == 1 and plan.waypoints[-1].stop


# ---------------------------------------------------------------------------- mission look-ahead
def test_do_jump_is_unrolled_with_the_sequencer_counters(setup):
    pts = [(100.0, 0.0), (100.0, 100.0), (0.0, 100.0)]
    # after item 3: DO_JUMP to 1, repeat once; then the mission ends at 3 again
    items = _mission(pts, extra={3: [(mavlink2.MAV_CMD_DO_JUMP, (1, 1, 0, 0))]})
    seq = MissionSequencer(items)
    seq.update(0.0, 31.2, 120.2)
    seq.start(0.0)
    wps, _o = upcoming_waypoints(seq, ORIGIN, 3.0, None, 30)
    assert [w.seq for w in wps] == [1, 2, 3, 1, 2, 3]
    assert [w.stop for w in wps] == [False] * 5 + [True]
    # pretend the jump has been done: the look-ahead falls through
    seq._jumps[4] = 1
    wps, _o = upcoming_waypoints(seq, ORIGIN, 3.0, None, 30)
    assert [w.seq for w in wps] == [1, 2, 3]



def test_a_plan_without_home_is_looked_ahead_from_seq0(setup):
    """MAVSDK's Mission plugin puts its first waypoint at seq 0 (a relative-altitude frame):
    guidance plans it, and a DO_JUMP to 0 goes back to it, not to the next item."""
    home_plan = _mission([(100.0, 0.0), (100.0, 100.0), (0.0, 100.0)],
                         extra={3: [(mavlink2.MAV_CMD_DO_JUMP, (0, 1, 0, 0))]})
    items = tuple(it.replace(seq=it.seq - 1) for it in home_plan[1:])  # the same, without home
    assert items[0].frame == mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
    seq = MissionSequencer(items)
    seq.update(0.0, 31.2, 120.2)
    seq.start(0.0)
    wps, _o = upcoming_waypoints(seq, ORIGIN, 3.0, None, 30)
    assert [w.seq for w in wps] == [0, 1, 2, 0, 1, 2]

def test_do_change_speed_applies_to_later_legs(setup):
    pts = [(100.0, 0.0), (100.0, 100.0), (0.0, 100.0)]
    items = _mission(pts, extra={1: [(mavlink2.MAV_CMD_DO_CHANGE_SPEED, (1, 1.5, -1, 0))]})
    seq = MissionSequencer(items)
    seq.update(0.0, 31.2, 120.2)
    seq.start(0.0)
    wps, _o = upcoming_waypoints(seq, ORIGIN, 3.0, None, 30)
    assert [w.speed_m_s for w in wps] == [3.0, 1.5, 1.5]


# ---------------------------------------------------------------------------- closed loops
def _auto(cruise=3.0, override=None):
    return lambda t: GuidanceRequest(t, GuidanceMode.AUTO, cruise, speed_override_m_s=override)


def _max_steps(refs, dt=0.1):
    d_pos = np.hypot(np.diff(refs[:, 1]), np.diff(refs[:, 2])) - np.maximum(
        refs[:-1, 4], refs[1:, 4]) * dt
    d_psi = np.abs(wrap_pi(np.diff(refs[:, 3])))
    d_u = np.abs(np.diff(refs[:, 4]))
    return float(np.max(d_pos)), float(np.max(d_psi)), float(np.max(d_u))


@pytest.mark.slow
def test_mission_progress_and_continuity_across_replans(setup):
    g = _guidance(setup)
    items = _mission(SHORT)
    seq = MissionSequencer(items)
    seq.update(0.0, 31.2, 120.2)
    seq.start(0.0)
    # a DO_CHANGE_SPEED as a command at t = 60 s: the plan is rebuilt from the reference
    refs, events, sev = _follow(g, seq, lambda t: _auto(3.0, 2.0 if t >= 60 else None)(t), 330.0)
    reached = [e.seq for _t, e in sev if isinstance(e, ItemReached)]
    assert reached == [1, 2, 3, 4, 5]
    replans = [e for _t, e in events if isinstance(e, Replanned)]
    assert [e.start for e in replans] == ["boat", "reference"]
    dp, dpsi, du = _max_steps(refs)
    # speed changes at most at the emergency deceleration (a closer corner after the slow-down)
    du_max = g.cfg.speed.emergency_decel_m_s2 * 0.1 + 1e-6
    assert dp < 0.03 and dpsi < 0.03 and du <= du_max, (dp, dpsi, du)
    assert any(isinstance(e, StationKeepingStarted) for _t, e in events)


@pytest.mark.slow
def test_rejoin_after_being_moved_off_the_path_starts_at_the_boat(setup):
    hull, alloc, limits, gcfg = setup
    # without the crab: its integral learns from the 60 m offset and would turn the heading by
    # a few mrad from the boat's (that the crab works is test_crab_*)
    gcfg = gcfg.model_copy(update={"crab": gcfg.crab.model_copy(update={"enabled": False})})
    g = Guidance(hull, limits, ORIGIN, gcfg, alloc=alloc)
    items = _mission([(200.0, 0.0), (200.0, 200.0)])
    seq = MissionSequencer(items)
    seq.update(0.0, 31.2, 120.2)
    seq.start(0.0)
    moved = VesselState(50.0, 60.0, 60.0, math.radians(-150.0), 1.0, 0.0, 0.0)
    # 360 s: the 90° corner is a stop (its fillet would miss the 3 m acceptance radius)
    plans = {}

    def modes(t):
        if abs(t - 60.0) < 0.05:  # the rejoin plan (made at 50 s), before the corner's stop
            plans["rejoin"] = g.plan
        return _auto(3.0)(t)

    refs, events, sev = _follow(g, seq, modes, 360.0, jump_at=(50.0, moved))
    k = int(np.argmin(np.abs(refs[:, 0] - 50.0)))
    # at the jump the reference is the boat's pose: the controller sees no step
    assert refs[k, 1] == pytest.approx(60.0, abs=1e-6) and refs[k, 2] == pytest.approx(60.0,
                                                                                    abs=1e-6)
    assert float(wrap_pi(refs[k, 3] - math.radians(-150.0))) == pytest.approx(0.0, abs=1e-6)
    after = refs[k:]
    dp, dpsi, du = _max_steps(after)
    assert dp < 0.05 and dpsi < 0.05 and du < 0.05
    # the rejoin plan respects the radius at its planned speed
    plan = plans["rejoin"]
    assert plan.join_s_m > 20.0  # it did need a curve to get back
    curved = np.abs(plan.kappa_per_m) > 1e-9
    need = np.array([g.table.min_radius_m(v) for v in plan.speed_m_s[curved]])
    assert np.all(1.0 / np.abs(plan.kappa_per_m[curved]) >= need - 1e-6)
    assert [e.seq for _t, e in sev if isinstance(e, ItemReached)] == [1, 2]
    # start, rejoin, then (after the stop at the 90° corner) a turn on the spot and on from
    # the stopped reference
    assert [e.start for _t, e in events if isinstance(e, Replanned)] == ["boat", "boat",
                                                                         "reference",
                                                                         "reference"]


# The demonstration mission's waypoints 3 → 4 → 5 → 6 (sitl/usv_demo.py MISSION_NE_M): 60° turns
DEMO_3456 = [(250.0, 86.6), (300.0, 0.0), (400.0, 0.0), (450.0, 86.6)]


def _closest_m(plan, x, y) -> float:
    return float(np.min(np.hypot(plan.x_m - x, plan.y_m - y)))


def test_a_rejoin_from_the_boat_never_skips_the_current_waypoint(setup):
    """A plan from a boat off the leg joins the path at the latest where the first waypoint's
    fillet ends: it passes that waypoint as the waypoint path does. Measured on the product
    path (usv-demo --inprocess, rdo-mpc, 3 m/s, seed 1): the rejoin from this pose (the
    boat 7 m off the leg 3 → 4, heading 29° at 3 m/s after losing its heading) joined the last
    leg near waypoint 6 instead, 59 m from the legs, and the sequencer counted waypoints 4 and
    5 by their passed lines 0.1 s apart, 63 m from them."""
    hull, _alloc, limits, gcfg = setup
    g = _guidance(setup)
    origin, wps_xy = DEMO_3456[0], DEMO_3456[1:]
    wps = [PlanWaypoint(4 + i, x, y, 3.0, i == len(wps_xy) - 1, 8.0, True)
           for i, (x, y) in enumerate(wps_xy)]
    on_path = build_plan(StartState(*origin, math.radians(-60.0), 0.0, 3.0), origin, wps,
                         g.table, hull, limits, gcfg)
    def fillet_miss(plan):  # R (sec 30° − 1): 6.7 m at R_min(3 m/s) = 43.5 m
        return plan.corner_radii_m[0] * (1.0 / math.cos(math.radians(30.0)) - 1.0)

    assert _closest_m(on_path, *wps_xy[0]) == pytest.approx(fillet_miss(on_path), abs=0.1)
    assert 5.0 < fillet_miss(on_path) < 8.0
    starts = [StartState(284.5, 40.7, math.radians(29.0), 0.3, 3.0)]  # the measured case
    rng = np.random.default_rng(3)
    for _ in range(40):  # boats up to 40 m off the leg 3 → 4, any heading, 0.5–4 m/s
        f = float(rng.uniform(0.1, 0.9))
        px, py = origin[0] + f * (wps_xy[0][0] - origin[0]), origin[1] + f * (
            wps_xy[0][1] - origin[1])
        starts.append(StartState(px + float(rng.uniform(-40, 40)), py + float(rng.uniform(-40, 40)),
                                 float(rng.uniform(-math.pi, math.pi)), 0.0,
                                 float(rng.uniform(0.5, 4.0))))
    for st in starts:
        plan = build_plan(st, origin, wps, g.table, hull, limits, gcfg)
        assert math.isfinite(plan.waypoint_s_m[0]), st  # the first waypoint is on the plan
        assert _closest_m(plan, *wps_xy[0]) <= fillet_miss(plan) + 0.1, st
        for w in wps_xy[1:]:  # and the waypoints after it
            assert _closest_m(plan, *w) <= 8.0, st


def test_a_rejoin_from_a_boat_faster_than_the_leg_curves_at_the_leg_speed(setup):
    """A boat thrown off at more than the leg's speed (a spin-out) gets a rejoin curve of
    R_min at the leg's speed, and the reference slows on it at up to the emergency
    deceleration; a curve of R_min(start speed) onto a short leg before its waypoint was a
    long loop. Measured on the product path (usv-demo --inprocess, rdo-mpc, 3 m/s, seed 2):
    the boat at 4.1 m/s heading east near waypoint 3, R_min 124 m, a 1278 m curve."""
    hull, _alloc, limits, gcfg = setup
    g = _guidance(setup)
    origin, wps_xy = DEMO_3456[0], DEMO_3456[1:]
    wps = [PlanWaypoint(4 + i, x, y, 3.0, i == len(wps_xy) - 1, 8.0, True)
           for i, (x, y) in enumerate(wps_xy)]
    st = StartState(256.95, 94.58, math.radians(96.6), math.atan2(-0.555, 4.063), 4.1)
    plan = build_plan(st, origin, wps, g.table, hull, limits, gcfg)
    assert plan.join_s_m < 400.0
    rho = g.table.min_radius_m(3.0)
    curved = np.abs(plan.kappa_per_m) > 1e-9
    assert np.all(1.0 / np.abs(plan.kappa_per_m[curved]) >= rho - 1e-6)
    assert plan.speed_m_s[0] == pytest.approx(4.1)
    dv2 = np.diff(plan.speed_m_s ** 2) / np.diff(plan.s_m)  # never cut harder than allowed
    assert np.all(dv2 >= -2.0 * gcfg.speed.emergency_decel_m_s2 - 1e-6)
    assert _closest_m(plan, *wps_xy[0]) <= plan.corner_radii_m[0] * (
        1.0 / math.cos(math.radians(30.0)) - 1.0) + 0.1


@pytest.mark.slow
def test_a_waypoint_missed_outside_its_acceptance_radius_is_flown_again(setup):
    """The first leg without a known start (the sequencer started without a position) has no
    passed rule: its waypoint counts only within the acceptance radius. A boat that passes it
    16 m off (it cut the corner) is brought back to it, and the mission goes on;
    the reference does not run on along waypoints the sequencer does not follow. Measured on
    the product path before (usv-demo --inprocess, rdo-mpc, 3 m/s, seed 2): the boat passed
    waypoint 1 about 12 m off, the reference flew the whole mission to waypoint 6 and held
    there, 0/6 waypoints in 1500 s."""
    g = _guidance(setup)
    items = _mission([(100.0, 0.0), (150.0, 86.6)])
    seq = MissionSequencer(items, default_acceptance_radius_m=8.0)
    seq.start(0.0)  # no position given: the first leg has no origin
    assert seq.target is not None and seq.target.origin_lat_deg is None
    nav = VesselState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    reached, reasons = [], []
    again = None
    t = 0.0
    while t <= 400.0 and len(reached) < 2:
        lat, lon = ORIGIN.to_geodetic(nav.x_m, nav.y_m)
        reached += [e.seq for e in seq.update(t, lat, lon) if isinstance(e, ItemReached)]
        out = g.update(t, nav, _auto(3.0)(t), seq)
        reasons += [e.reason for e in out.events if isinstance(e, Replanned)]
        if len(reasons) == 2 and again is None:
            again = g.plan
        r1 = out.reference.sample(t + 0.1)
        # the boat follows the reference, but 12 m to starboard (cutting the corner) until
        # guidance replans
        off = 12.0 if len(reasons) < 2 else 0.0
        nav = VesselState(t + 0.1, r1.x_m, r1.y_m + off, float(wrap_pi(r1.psi_rad)),
                          r1.u_m_s, r1.v_m_s, r1.r_rad_s)
        t = round(t + 0.1, 6)
    assert reached == [1, 2], (reached, reasons)
    assert reasons[1].startswith("missed waypoint 1"), reasons
    # flown again along its leg from home (course 0°; 30° at the fillet's midpoint), not
    # straight at it from where the boat turned back
    k = int(np.argmin(np.hypot(again.x_m - 100.0, again.y_m)))
    assert abs(math.degrees(float(wrap_pi(again.chi_rad[k])))) <= 31.0


@pytest.mark.slow
def test_hold_time_and_acceptance(setup):
    g = _guidance(setup)
    items = _mission([(100.0, 0.0), (100.0, 100.0)], holds={1: 20.0})
    seq = MissionSequencer(items, default_acceptance_radius_m=3.0)
    seq.update(0.0, 31.2, 120.2)
    seq.start(0.0)
    refs, _events, sev = _follow(g, seq, _auto(3.0), 220.0)
    t_reached = next(t for t, e in sev if isinstance(e, ItemReached) and e.seq == 1)
    t_next = next(t for t, e in sev if isinstance(e, ItemStarted) and e.seq == 2)
    assert t_next - t_reached == pytest.approx(20.0, abs=0.11)
    # during the hold the reference stays within the acceptance radius of the waypoint, still
    hold = refs[(refs[:, 0] > t_reached) & (refs[:, 0] < t_next)]
    assert np.all(np.hypot(hold[:, 1] - 100.0, hold[:, 2]) <= 3.0)
    assert np.all(hold[:, 4] < 0.6) and np.all(hold[-50:, 4] == 0.0)
    assert [e.seq for _t, e in sev if isinstance(e, ItemReached)] == [1, 2]


@pytest.mark.slow
def test_rtl_goes_to_the_nearest_rally_point_and_holds(setup):
    assert nearest_rally(10.0, 10.0, (0.0, 0.0), [(100.0, 100.0), (12.0, 9.0)]) == (12.0, 9.0)
    assert nearest_rally(90.0, 90.0, (0.0, 0.0), [(100.0, 100.0)]) == (100.0, 100.0)
    g = _guidance(setup)
    nav0 = VesselState(0.0, 80.0, 80.0, 0.0, 0.0, 0.0, 0.0)

    def req(t):
        return GuidanceRequest(t, GuidanceMode.RTL, 2.0, home_ned_m=(0.0, 0.0),
                               rally_ned_m=((150.0, 40.0), (60.0, 160.0)))

    refs, events, _sev = _follow(g, None, req, 250.0, nav0=nav0)
    assert math.hypot(refs[-1, 1] - 150.0, refs[-1, 2] - 40.0) < 0.5  # 80.6 m vs 82.5 m
    assert any(isinstance(e, StationKeepingStarted) for _t, e in events)
    with pytest.raises(ValueError, match="RTL needs"):
        _guidance(setup).update(0.0, nav0, GuidanceRequest(0.0, GuidanceMode.RTL, 2.0))


# ---------------------------------------------------------------------------- weathervane
def test_weathervane_heading_points_into_the_force():
    assert weathervane_heading_rad(-100.0, 0.0) == pytest.approx(0.0)  # pushed south: face N
    assert weathervane_heading_rad(0.0, -100.0) == pytest.approx(math.pi / 2)


def test_weathervane_converges_into_the_current(setup):
    hull, _a, _l, gcfg = setup
    p = gcfg.station_keeping
    # current flowing towards the north-east: the bow must end up facing south-west (225°)
    cn, ce = 0.5 * math.cos(math.radians(45)), 0.5 * math.sin(math.radians(45))
    for psi0 in (0.0, 2.0, -2.5):
        wv = Weathervane(p, psi0)
        for _ in range(6000):
            wv.step(0.1, current_force_ned(hull, wv.psi_rad, cn, ce))
            assert abs(wv.rate_rad_s) <= p.max_turn_rate_rad_s + 1e-12
        assert float(wrap_pi(wv.psi_rad - math.radians(225.0))) == pytest.approx(0.0, abs=0.03)


def _hold_in_current(g: Guidance, psi0: float, current_ne: tuple[float, float],
                     t_end_s: float = 400.0, dt: float = 0.1, lag_m: float = 0.0,
                     gain_per_s: float = 0.3, kick: tuple[float, float, float] | None = None):
    """LOITER at the origin with a kinematic hull in a current: the boat moves at its speed
    through the water along its heading plus the current (it cannot push sideways), turns
    towards the reference heading with a 3 s lag (≤ 0.2 rad/s) and closes the along-axis error
    to the reference point with surge at the reference's speed + ``gain_per_s`` × the error
    (the MPC's job, here with the current's axial part known), settling ``lag_m`` behind it (a
    controller with a steady along-axis offset, as the MPC has on the navigation filter's
    estimate). ``kick`` = (t, dx,
    dy): at t the boat is moved by (dx, dy) m (pushed off). Returns (t, x, y, ψ, ψ_h) per
    tick."""
    x = y = 0.0
    psi = psi0
    cn, ce = current_ne
    out = []
    t = 0.0
    ug = vg = r = 0.0
    while t <= t_end_s + 1e-9:
        if kick is not None and abs(t - kick[0]) < dt / 2:
            x, y = x + kick[1], y + kick[2]
        nav = VesselState(t, x, y, psi, ug, vg, r)
        o = g.update(t, nav, GuidanceRequest(t, GuidanceMode.LOITER, 2.0,
                                             target_ned_m=(0.0, 0.0)))
        ref = o.reference.sample(t)
        out.append((t, x, y, psi, o.status.hold_heading_rad))
        c, s_ = math.cos(psi), math.sin(psi)
        r = max(-0.2, min(0.2, float(wrap_pi(ref.psi_rad - psi)) / 3.0))
        e_ax = (ref.x_m - x) * c + (ref.y_m - y) * s_
        u_w = max(-0.5, min(1.5, ref.u_m_s + gain_per_s * (e_ax - lag_m)
                            - (cn * c + ce * s_)))
        vn, ve = u_w * c + cn, u_w * s_ + ce
        ug, vg = vn * c + ve * s_, -vn * s_ + ve * c
        x, y, psi = x + vn * dt, y + ve * dt, float(wrap_pi(psi + r * dt))
        t += dt
    return np.array(out)


@pytest.mark.parametrize("speed_m_s, holds_at_once", [(0.0, True), (0.5, True), (1.0, True),
                                                      (1.5, False)])
def test_loiter_entered_while_drifting_holds_its_point_at_once(setup, speed_m_s,
                                                               holds_at_once):
    """LOITER where the boat is, the boat drifting (station_keeping.direct_entry_speed_m_s,
    1 m/s): up to that ground speed station keeping starts at once on the point, with no plan;
    faster, guidance plans to the point first. With the old 0.3 m/s a boat drifting at 0.5 m/s
    in the default current got a plan back onto the point it was on, and circled ~20 m off."""
    g = _guidance(setup)
    assert g.cfg.station_keeping.direct_entry_speed_m_s == 1.0
    nav = VesselState(0.0, 0.5, 0.3, 0.4, speed_m_s * math.cos(0.3), speed_m_s * math.sin(0.3),
                      0.0)
    o = g.update(0.0, nav, GuidanceRequest(0.0, GuidanceMode.LOITER, 2.0,
                                           target_ned_m=(0.0, 0.0)))
    started = [e for e in o.events if isinstance(e, StationKeepingStarted)]
    planned = [e for e in o.events if isinstance(e, Replanned)]
    if holds_at_once:
        assert len(started) == 1 and not planned
        assert (started[0].x_m, started[0].y_m) == (0.0, 0.0)
    else:
        assert not started and planned and planned[0].reason == "loiter point"


def test_a_stop_closer_than_the_planned_deceleration_brakes_uniformly(setup):
    """A boat at 1.5 m/s with its stop 7.5 m ahead (a LOITER stopping point at 0.15 m/s²)
    brakes uniformly at the 0.15 m/s² the stop needs. Before, the profile braked at the
    emergency deceleration (0.6 m/s²) until it met the planned one: the reference stopped
    within 2 m while the boat, whose reverse thrust in the controller's box gives 0.19–0.24
    m/s² at these speeds, ran 25 m past it."""
    hull, _alloc, limits, gcfg = setup
    g = _guidance(setup)
    plan = build_plan(StartState(0.0, 0.0, 0.0, 0.0, 1.5), None,
                      [PlanWaypoint(-1, 7.5, 0.0, 1.5, True)], g.table, hull, limits, gcfg)
    v, s = plan.speed_m_s, plan.s_m
    assert s[-1] == pytest.approx(7.5, abs=0.05) and v[0] == pytest.approx(1.5)
    assert v[-1] == pytest.approx(0.0, abs=1e-6)
    decel = -np.diff(v ** 2) / (2.0 * np.diff(s))
    assert np.all(np.abs(decel - 0.15) < 0.005), decel
    # a stop the planned deceleration manages is unchanged: it does not brake harder
    far = build_plan(StartState(0.0, 0.0, 0.0, 0.0, 1.5), None,
                     [PlanWaypoint(-1, 200.0, 0.0, 1.5, True)], g.table, hull, limits, gcfg)
    _a, d = accel_limits(hull, limits, gcfg, far.speed_m_s[1:])
    assert np.all(-np.diff(far.speed_m_s ** 2) / (2.0 * np.diff(far.s_m)) <= d + 1e-6)


@pytest.mark.parametrize("beta_deg", [0.0, 25.0])
def test_loiter_entered_under_way_brakes_straight_to_its_stopping_point(setup, beta_deg):
    """LOITER at the vehicle's stopping point (|V|²/(2 a) ahead along the course over ground)
    from a boat at 2.5 m/s, also sliding 25° off its heading as in a turn: the reference brakes
    straight along the course, never turning back (before: a plan *to* the point from the
    reference's pose, a Dubins loop of R_min that took the boat 50–70 m away), its heading
    starting at the boat's own, and station keeping then holds the requested point itself."""
    g = _guidance(setup)
    b = math.radians(beta_deg)
    psi, speed = 0.3, 2.5
    nav0 = VesselState(0.0, 10.0, -5.0, psi, speed * math.cos(b), speed * math.sin(b), 0.0)
    point = stopping_point_ned_m(nav0.x_m, nav0.y_m, psi, nav0.u_m_s, nav0.v_m_s, 0.15)
    chi = psi + b
    assert math.hypot(point[0] - 10.0, point[1] + 5.0) == pytest.approx(speed ** 2 / 0.3)

    def req(t):
        return GuidanceRequest(t, GuidanceMode.LOITER, 2.0, target_ned_m=point)

    refs, events, _s = _follow(g, None, req, 60.0, nav0=nav0)
    planned = [e for _t, e in events if isinstance(e, Replanned)]
    assert [e.reason for e in planned] == ["brake to the stopping point"]
    assert abs(float(wrap_pi(refs[0, 3] - psi))) < 0.02  # no heading step at the switch
    # along the course, never past the point, never back
    along = (refs[:, 1] - 10.0) * math.cos(chi) + (refs[:, 2] + 5.0) * math.sin(chi)
    across = -(refs[:, 1] - 10.0) * math.sin(chi) + (refs[:, 2] + 5.0) * math.cos(chi)
    assert np.all(np.diff(along) >= -1e-6) and along.max() <= speed ** 2 / 0.3 + 0.05
    assert np.abs(across).max() < 0.05
    started = [e for _t, e in events if isinstance(e, StationKeepingStarted)]
    assert len(started) == 1
    assert (started[0].x_m, started[0].y_m) == pytest.approx(point, abs=1e-9)
    # a point 10° off the course (the brake ends 3.6 m abeam of it), the boat pushed 30 m off
    # during the brake: the rejoin replans to the same stop, and station keeping still holds
    # the requested point, not the rejoin plan's end
    d = speed ** 2 / 0.3
    p10 = (10.0 + d * math.cos(chi + 0.175), -5.0 + d * math.sin(chi + 0.175))
    g3 = _guidance(setup)
    off = VesselState(2.0, 10.0 + 30.0 * math.sin(chi), -5.0 - 30.0 * math.cos(chi), psi,
                      speed, 0.0, 0.0)
    _r, ev3, _s3 = _follow(
        g3, None, lambda t: GuidanceRequest(t, GuidanceMode.LOITER, 2.0, target_ned_m=p10),
        200.0, nav0=nav0, jump_at=(2.0, off))
    reasons = [e.reason for _t, e in ev3 if isinstance(e, Replanned)]
    assert reasons[0] == "brake to the stopping point" and any(
        r.startswith("rejoin") for r in reasons), reasons
    st3 = [e for _t, e in ev3 if isinstance(e, StationKeepingStarted)]
    assert st3 and (st3[0].x_m, st3[0].y_m) == pytest.approx(p10, abs=1e-9)
    # a point behind the boat (a LOITER where it was) is still planned to
    g2 = _guidance(setup)
    o = g2.update(0.0, nav0, GuidanceRequest(0.0, GuidanceMode.LOITER, 2.0,
                                             target_ned_m=(10.0, -5.0)))
    assert [e.reason for e in o.events if isinstance(e, Replanned)] == ["loiter point"]


def test_guided_entered_under_way_brakes_to_its_stopping_point_and_flies_to_a_target(setup):
    """GUIDED entered by a mode change holds the vehicle's stopping point the way LOITER does
    (measured on the product path, 2 m/s, seeds 3 and 5, the switch in a turn: 65 and 115 m
    off after the first minute with a plan to the point, 5.1 and 2.5 m braking to it). A
    target set while in GUIDED, or one beyond the planned stopping distance, is flown to."""
    g = _guidance(setup)
    nav0 = VesselState(0.0, 0.0, 0.0, 0.0, 2.5, 0.0, 0.0)
    point = stopping_point_ned_m(0.0, 0.0, 0.0, 2.5, 0.0, 0.15, 1.0)
    o = g.update(0.0, nav0, GuidanceRequest(0.0, GuidanceMode.GUIDED, 2.0, target_ned_m=point))
    assert [e.reason for e in o.events if isinstance(e, Replanned)] == [
        "brake to the stopping point"]
    o = g.update(0.1, nav0, GuidanceRequest(0.1, GuidanceMode.GUIDED, 2.0,
                                            target_ned_m=(point[0] + 5.0, 0.0)))
    assert [e.reason for e in o.events if isinstance(e, Replanned)] == ["guided target"]
    g2 = _guidance(setup)  # entered with a target 300 m ahead: a plan at the GUIDED speed
    o = g2.update(0.0, nav0, GuidanceRequest(0.0, GuidanceMode.GUIDED, 2.0,
                                             target_ned_m=(300.0, 0.0)))
    assert [e.reason for e in o.events if isinstance(e, Replanned)] == ["guided target"]


def test_pendulum_hold_swings_the_bow_into_the_current_without_an_estimate(setup):
    """The default law (station_keeping.heading_law: pendulum) finds the weathervane heading
    from the boat's own drift: a 0.5 m/s current flowing towards the north-east, never told to
    guidance, must leave the bow facing south-west (225°) and the boat on its point."""
    assert setup[3].station_keeping.heading_law == "pendulum"
    p = setup[3].station_keeping.pendulum
    cur = (0.5 * math.cos(math.radians(45)), 0.5 * math.sin(math.radians(45)))
    for psi0 in (0.0, 2.0, -2.5):
        g = _guidance(setup)
        run = _hold_in_current(g, psi0, cur)
        late = run[run[:, 0] >= 300.0]
        assert np.all(np.abs(wrap_pi(late[:, 3] - math.radians(225.0))) < 0.05), psi0
        assert np.hypot(late[:, 1], late[:, 2]).max() < 0.5, psi0
        # transient: pushed off while it turns up to 180°, never beyond 8 m (4.7 m measured)
        assert np.hypot(run[:, 1], run[:, 2]).max() < 8.0, psi0
        rate = np.diff(np.unwrap(run[:, 4])) / 0.1
        assert np.abs(rate).max() <= p.max_turn_rate_rad_s + 1e-9


def _with_along_integral(setup, gain_per_s: float, max_shift_m: float = 5.0,
                         band_m: float | None = None, return_to_point: bool = True):
    hull, alloc, limits, gcfg = setup
    sk = gcfg.station_keeping
    sk = sk.model_copy(update={"return_to_point": sk.return_to_point.model_copy(
        update={"enabled": return_to_point})})
    pe = sk.pendulum.model_copy(update={"along_integral_gain_per_s": gain_per_s,
                                        "max_along_shift_m": max_shift_m})
    if band_m is not None:
        pe = pe.model_copy(update={"along_integral_band_m": band_m})
    cfg = gcfg.model_copy(update={"station_keeping": sk.model_copy(update={"pendulum": pe})})
    return Guidance(hull, limits, ORIGIN, cfg, alloc=alloc)


def test_pendulum_hold_takes_out_a_steady_along_axis_offset(setup):
    """The along-axis integral (station_keeping.pendulum.along_integral_gain_per_s) moves the
    reference point ahead of P until the boat sits on P: a follower that settles 2 m behind its
    reference ends within 0.3 m of P with it, and 2 m off without it (the MPC on the filter's
    estimate sat 2.1–2.6 m behind its point in current and wind, docs/guidance.md). The shift
    is bounded by max_along_shift_m, and starts from zero at every new hold."""
    cur = (0.5 * math.cos(math.radians(45)), 0.5 * math.sin(math.radians(45)))
    default = setup[3].station_keeping.pendulum.along_integral_gain_per_s
    assert default > 0.0
    for gain, bound, lo, hi in ((default, 5.0, 0.0, 0.3), (0.0, 5.0, 1.8, 2.2),
                                (default, 1.0, 0.8, 1.2)):
        g = _with_along_integral(setup, gain, bound)
        run = _hold_in_current(g, 0.0, cur, t_end_s=500.0, lag_m=2.0)
        late = run[run[:, 0] >= 400.0]
        d = np.hypot(late[:, 1], late[:, 2])
        assert lo <= d.min() and d.max() <= hi, (gain, bound, d.min(), d.max())
        # bow still into the current: the shift is along the axis, not across it
        assert np.all(np.abs(wrap_pi(late[:, 3] - math.radians(225.0))) < 0.05)
    o = g.update(500.1, VesselState(500.1, *run[-1, 1:4], 0.0, 0.0, 0.0),
                 GuidanceRequest(500.1, GuidanceMode.LOITER, 2.0, target_ned_m=(0.0, 0.0)))
    assert o.status.hold_shift_m == pytest.approx(1.0)  # at its bound, ahead of P
    nav = VesselState(600.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    g.update(600.0, nav, GuidanceRequest(600.0, GuidanceMode.HOLD, 2.0))
    o = g.update(600.1, nav, GuidanceRequest(600.1, GuidanceMode.LOITER, 2.0,
                                             target_ned_m=(0.0, 0.0)))
    assert o.status.hold_shift_m == 0.0  # a new hold starts without the old one's shift
    o = g.update(600.2, nav, GuidanceRequest(600.2, GuidanceMode.GUIDED, 2.0,
                                             target_ned_m=(300.0, 0.0)))
    assert o.status.phase != "station" and math.isnan(o.status.hold_shift_m)  # not holding


def test_along_axis_integral_does_not_wind_up_on_a_large_offset(setup):
    """Anti-windup (station_keeping.pendulum.along_integral_band_m): a boat pushed 15 m
    behind its point, closed by a follower as slow as the MPC at rest (0.07 × the error, the
    MPC on the truth in calm water approached at about d / 16 s; the return to the point,
    tested below, off), must not run far past the point: the integral waits until the boat is
    within the band. Without the band it winds up on the way in (the MPC's run: to its 5 m
    bound) and the boat runs metres past P."""
    band = setup[3].station_keeping.pendulum.along_integral_band_m
    assert 0.0 < band < 15.0
    past = {}
    for b in (band, 100.0):
        g = _with_along_integral(setup, setup[3].station_keeping.pendulum
                                 .along_integral_gain_per_s, 5.0, b, return_to_point=False)
        run = _hold_in_current(g, 0.0, (0.0, 0.0), t_end_s=250.0, gain_per_s=0.07,
                               kick=(50.0, -15.0, 0.0))
        after = run[run[:, 0] > 50.0]
        assert after[0, 1] == pytest.approx(-15.0, abs=0.1)  # the kick, behind P on its axis
        assert np.abs(after[:, 2]).max() < 1e-6  # along the axis only
        past[b] = float(after[:, 1].max())  # how far past P (ahead along ψ_h = 0)
        # it gets back: within 1.5 m of P for the last 50 s
        assert np.hypot(after[-500:, 1], after[-500:, 2]).max() < 1.5, (b, past)
    assert past[band] < 1.2 and past[100.0] > 2.0, past  # measured 0.76 and 2.85 m


def _with_return(setup, enabled: bool):
    hull, alloc, limits, gcfg = setup
    sk = gcfg.station_keeping
    rp = sk.return_to_point.model_copy(update={"enabled": enabled})
    cfg = gcfg.model_copy(update={"station_keeping": sk.model_copy(
        update={"return_to_point": rp})})
    return Guidance(hull, limits, ORIGIN, cfg, alloc=alloc)


def test_station_keeping_returns_to_its_point_from_far_behind(setup):
    """station_keeping.return_to_point: a boat pushed 15 m behind its point gets a reference
    that sails up the hold axis to the point (at most speed_m_s, braking to rest at P), not a
    still point 15 m off. The follower is as slow on a position error as the MPC at rest
    (0.07 × the error; it adds the reference's speed, as the MPC's feedforward does). With the
    return it is back within 1 m in under 26 s (21 s measured) and never runs more than 0.5 m
    past P; without it, it takes over 30 s (33 s, the along-axis integral helping). The
    reference's speed never exceeds speed_m_s, and the return ends (u_d = 0, the still point,
    the along-axis integral running again) once at P."""
    rp = setup[3].station_keeping.return_to_point
    assert rp.enabled and rp.start_distance_m < 15.0
    back_s = {}
    for enabled in (True, False):
        g = _with_return(setup, enabled)
        seen = []
        orig = g.update

        def update(t, nav, req, mission=None, _o=orig, _seen=seen):
            o = _o(t, nav, req, mission)
            _seen.append((t, o.reference.sample(t).u_m_s))
            return o
        g.update = update
        run = _hold_in_current(g, 0.0, (0.0, 0.0), t_end_s=200.0, gain_per_s=0.07,
                               kick=(50.0, -15.0, 0.0))
        after = run[run[:, 0] > 50.0]
        d = np.hypot(after[:, 1], after[:, 2])
        far = np.flatnonzero(d > 1.0)
        back_s[enabled] = float(after[far[-1] + 1, 0] - 50.0)
        u_ref = np.array([x[1] for x in seen])
        if enabled:
            assert float(after[:, 1].max()) < 0.5  # not past P
            assert u_ref.max() == pytest.approx(rp.speed_m_s, abs=1e-6)  # sailed, capped
            assert np.all(u_ref >= 0.0)
            assert np.all(u_ref[-200:] == 0.0)  # held at P again: the still point
        else:
            assert np.all(u_ref == 0.0)
    assert back_s[True] < 26.0 and back_s[False] > 30.0, back_s  # measured 21.1 and 33.4 s
    # the return ends at P, and the along-axis integral, frozen while it runs, takes out a
    # follower's steady 2 m offset after it (as in the test above, within 0.3 m)
    run = _hold_in_current(_with_return(setup, True), 0.0, (0.0, 0.0), t_end_s=500.0,
                           gain_per_s=0.07, lag_m=2.0, kick=(1.0, -15.0, 0.0))
    assert np.hypot(run[-500:, 1], run[-500:, 2]).max() < 0.3


@pytest.mark.slow
def test_loiter_reference_weathervanes(setup):
    # the force law (heading_law: force) turns to the force it is given
    hull, alloc, limits, gcfg = setup
    sk = gcfg.station_keeping.model_copy(update={"heading_law": "force"})
    g = Guidance(hull, limits, ORIGIN, gcfg.model_copy(update={"station_keeping": sk}),
                 alloc=alloc)

    def req(t):
        return GuidanceRequest(t, GuidanceMode.LOITER, 2.0, target_ned_m=(0.0, 0.0),
                               disturbance_ned_N=(300.0, 300.0))

    refs, _events, _sev = _follow(g, None, req, 200.0)
    assert np.all(np.hypot(refs[:, 1], refs[:, 2]) < 1e-9)
    assert float(wrap_pi(refs[-1, 3] - math.radians(-135.0))) == pytest.approx(0.0, abs=0.05)
    assert np.all(np.abs(refs[:, 4]) < 1e-12)


# ---------------------------------------------------------------------------- errors
def test_bad_requests_and_config(setup, tmp_path):
    g = _guidance(setup)
    nav = VesselState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="cruise_speed_m_s"):
        g.update(0.0, nav, GuidanceRequest(0.0, GuidanceMode.AUTO, 0.0), None)
    with pytest.raises(ValueError, match="GUIDED needs"):
        g.update(0.0, nav, GuidanceRequest(0.0, GuidanceMode.GUIDED, 2.0))
    with pytest.raises(ValueError, match="AUTO needs"):
        g.update(0.0, nav, GuidanceRequest(0.0, GuidanceMode.AUTO, 2.0), None)
    g.update(1.0, nav, GuidanceRequest(1.0, GuidanceMode.HOLD, 2.0))
    with pytest.raises(ValueError, match="backwards"):
        g.update(0.5, nav, GuidanceRequest(0.5, GuidanceMode.HOLD, 2.0))
    text = load_guidance_config.__globals__["DEFAULT_GUIDANCE_CONFIG"].read_text()
    bad = tmp_path / "g.yaml"
    bad.write_text(text.replace("yaw_moment_fraction: 0.5", "yaw_moment_fraction: 1.5"))
    with pytest.raises(ConfigError, match=r"g.yaml: key 'turning.yaw_moment_fraction'"):
        load_guidance_config(bad)
    bad.write_text(text.replace("min_radius_m: 10.0", "min_radius_m: 10.0\n  min_radus: 3"))
    with pytest.raises(ConfigError, match="unknown key"):
        load_guidance_config(bad)
    # the hold-heading law is one of the two named; its rate slew must be positive
    bad.write_text(text.replace("heading_law: pendulum", "heading_law: weathervane"))
    with pytest.raises(ConfigError, match=r"key 'station_keeping.heading_law'.*pendulum.*force"):
        load_guidance_config(bad)
    bad.write_text(text.replace("rate_slew_time_s: 1.0", "rate_slew_time_s: 0.0"))
    with pytest.raises(ConfigError, match=r"key 'station_keeping.pendulum.rate_slew_time_s'"):
        load_guidance_config(bad)
    bad.write_text(text.replace("direct_join_distance_m: 3.0", "direct_join_distance_m: -1.0"))
    with pytest.raises(ConfigError, match=r"key 'rejoin.direct_join_distance_m'"):
        load_guidance_config(bad)
    # the direct-entry speed of LOITER: a ground speed in [0, 3] m/s
    for v in ("-0.1", "3.5", ".nan"):
        bad.write_text(text.replace("direct_entry_speed_m_s: 1.0", f"direct_entry_speed_m_s: {v}"))
        with pytest.raises(ConfigError, match=r"key 'station_keeping.direct_entry_speed_m_s'"):
            load_guidance_config(bad)
    # the share of the distance the stopping point may lie off the course: [0, 1]
    for v in ("-0.1", "1.5", ".inf"):
        bad.write_text(text.replace("brake_lateral_share: 0.3", f"brake_lateral_share: {v}"))
        with pytest.raises(ConfigError, match=r"key 'station_keeping.brake_lateral_share'"):
            load_guidance_config(bad)


def test_station_reference_closes_the_lateral_loop_by_heading():
    from autopilot.guidance.guidance import station_reference

    # axis along north through (0, 0); boat 4 m to starboard (east) and 3 m ahead
    x, y, dpsi = station_reference(0.0, 0.0, 0.0, 3.0, 4.0, 10.0, math.radians(30))
    assert (x, y) == pytest.approx((0.0, 4.0))  # abeam: only the along-axis error remains
    assert dpsi == pytest.approx(-math.atan(0.4))  # bow turns to port, towards the axis
    _x, _y, dpsi = station_reference(0.0, 0.0, 0.0, 0.0, -100.0, 10.0, math.radians(30))
    assert dpsi == pytest.approx(math.radians(30))  # clipped
    assert station_reference(5.0, 5.0, 1.0, 5.0, 5.0, 10.0, 0.5) == pytest.approx((5.0, 5.0, 0.0))


# =============================================================================== issue 10, part 2
def test_corners_the_sequencer_cannot_count_passed_are_cut_within_the_acceptance_radius(setup):
    """A 90° turn (the next leg runs along the perpendicular line) and a waypoint without the
    passed rule: the fillet passes within 0.6 × the acceptance radius of the waypoint; a 60°
    turn with the rule keeps R_min at the leg speed."""
    from autopilot.guidance.plan import plan_corners

    gcfg = setup[3]
    g = _guidance(setup)
    share = gcfg.path.corner_acceptance_share
    pts90 = [(0.0, 0.0), (200.0, 0.0), (200.0, 200.0)]
    pts60 = [(0.0, 0.0), (200.0, 0.0), (300.0, 100.0 * math.sqrt(3.0))]
    for pts, passable, turn in ((pts90, True, 90.0), (pts60, False, 60.0)):
        radii, _cs, stop = plan_corners(pts, [2.0, 2.0], g.table, math.radians(90.0),
                                        acceptance=[(8.0, passable)],
                                        acceptance_share=share)
        assert stop is None
        cut = radii[0] * (1.0 / math.cos(math.radians(turn) / 2.0) - 1.0)
        assert cut <= share * 8.0 + 1e-9
        assert cut == pytest.approx(share * 8.0, rel=1e-6)  # no tighter than it must be
    radii, _cs, _stop = plan_corners(pts60, [2.0, 2.0], g.table, math.radians(90.0),
                                     acceptance=[(8.0, True)], acceptance_share=share)
    assert radii[0] == pytest.approx(g.table.min_radius_m(2.0), rel=1e-9)


def _straight(g, nav, t_end=20.0, dt=0.1, speed=3.0):
    """A perfect follower (the boat is where the reference is, with nav's current estimate)
    on a GUIDED run due north."""
    out = None
    t = 0.0
    n = nav
    while t <= t_end + 1e-9:
        out = g.update(t, n, GuidanceRequest(t, GuidanceMode.GUIDED, speed,
                                             target_ned_m=(2000.0, 0.0)))
        r = out.reference.sample(t)
        n = VesselState(t, r.x_m, r.y_m, r.psi_rad, r.u_m_s, 0.0, r.r_rad_s,
                        nav.current_n_m_s, nav.current_e_m_s)
        t += dt
    return out


def test_crab_turns_the_reference_heading_into_the_current(setup):
    """Northbound at 3 m/s, a 0.5 m/s current towards the east (to starboard of the path):
    ψ_d = χ − asin(0.5 / U) at the reference (the navigation state's current estimate)."""
    hull, alloc, limits, gcfg = setup
    nav = VesselState(0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.5)
    g = Guidance(hull, limits, ORIGIN, gcfg, alloc=alloc)
    out = _straight(g, nav)
    r = out.reference.sample(out.status.t_s)
    want = -math.asin(0.5 / r.u_m_s)
    assert out.status.crab_rad == pytest.approx(-want, abs=1e-3)
    assert float(wrap_pi(r.psi_rad)) == pytest.approx(want, abs=2e-3)
    off = gcfg.model_copy(update={"crab": gcfg.crab.model_copy(update={"enabled": False})})
    out = _straight(Guidance(hull, limits, ORIGIN, off, alloc=alloc), nav)
    assert float(wrap_pi(out.reference.sample(out.status.t_s).psi_rad)) == pytest.approx(
        0.0, abs=1e-3)


def test_crab_integral_learns_a_current_from_a_persistent_cross_track_error(setup):
    """A boat held 4 m to starboard of a northbound path for 20 s: the integral current
    estimate grows along the path's starboard normal (east) at gain × 4 m per second, and the
    reference heading turns to port."""
    hull, alloc, limits, gcfg = setup
    g = Guidance(hull, limits, ORIGIN, gcfg, alloc=alloc)
    dt, t = 0.1, 0.0
    out = None
    while t <= 20.0 + 1e-9:
        # the boat rides 4 m east of the reference (which starts at the boat: shift after)
        ref_x = 0.0 if out is None else out.reference.sample(t).x_m
        n = VesselState(t, ref_x, 0.0 if out is None else 4.0, 0.0, 3.0, 0.0, 0.0)
        out = g.update(t, n, GuidanceRequest(t, GuidanceMode.GUIDED, 3.0,
                                             target_ned_m=(2000.0, 0.0)))
        t += dt
    cn, ce = g.current_estimate_ned_m_s
    k = gcfg.crab.integral_gain_per_s2
    assert abs(cn) < 1e-6
    assert ce == pytest.approx(k * 4.0 * 20.0, rel=0.05)
    assert out.status.crab_rad > 0.0 and float(wrap_pi(
        out.reference.sample(out.status.t_s).psi_rad)) < 0.0


def test_a_plan_from_rest_pointing_away_turns_on_the_spot_first(setup):
    """At rest heading north, a GUIDED target due east: the reference stays at the boat and
    turns to 90° at most ``pivot.rate_rad_s``, then a plan goes straight east (no loop)."""
    hull, alloc, limits, gcfg = setup
    g = Guidance(hull, limits, ORIGIN, gcfg, alloc=alloc)
    nav = VesselState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    refs, events = [], []
    t = 0.0
    while t <= 60.0 + 1e-9:
        out = g.update(t, nav, GuidanceRequest(t, GuidanceMode.GUIDED, 2.0,
                                               target_ned_m=(0.0, 200.0)))
        events += out.events
        r = out.reference.sample(t)
        refs.append((t, r.x_m, r.y_m, r.psi_rad, r.r_rad_s, out.status.phase))
        nav = VesselState(t, r.x_m, r.y_m, r.psi_rad, r.u_m_s, r.v_m_s, r.r_rad_s)
        t += 0.1
    pivot = [x for x in refs if x[5] == "pivot"]
    assert pivot and all(abs(x[1]) < 1e-9 and abs(x[2]) < 1e-9 for x in pivot)
    assert max(abs(x[4]) for x in pivot) <= gcfg.pivot.rate_rad_s + 1e-9
    after = [x for x in refs if x[5] == "path"]
    assert after and float(wrap_pi(after[0][3] - math.pi / 2)) == pytest.approx(0.0, abs=1e-3)
    # straight east from the start: never north or south of the line by more than a few cm
    assert max(abs(x[1]) for x in after) < 0.05
    assert "turn on the spot" in events[0].reason


def test_station_reference_integral_shifts_the_heading():
    from autopilot.guidance.guidance import station_reference

    _x, _y, d0 = station_reference(0.0, 0.0, 0.0, 0.0, 2.0, 10.0, math.radians(30))
    _x, _y, d1 = station_reference(0.0, 0.0, 0.0, 0.0, 2.0, 10.0, math.radians(30), 3.0)
    assert d0 == pytest.approx(-math.atan(0.2))
    assert d1 == pytest.approx(-math.atan(0.5))


@pytest.mark.parametrize("old,new,key", [
    ("    heading_gain_per_s: 0.5\n", "    heading_gain_per_s: 0.0\n",
     "station_keeping.pendulum.heading_gain_per_s"),
    ("    max_turn_rate_rad_s: 0.35\n", "    max_turn_rate_rad_s: 2.0\n",
     "station_keeping.pendulum.max_turn_rate_rad_s"),
    ("    lateral_rate_time_s: 10.0", "    lateral_rate_time_s: -1.0",
     "station_keeping.pendulum.lateral_rate_time_s"),
    ("    lateral_rate_time_s: 10.0", "    lateral_rate_time_s: 10.0\n    lateral_rate: 1.0",
     "station_keeping.pendulum.lateral_rate"),
    ("    along_integral_gain_per_s: 0.", "    along_integral_gain_per_s: -0.",
     "station_keeping.pendulum.along_integral_gain_per_s"),
    ("    max_along_shift_m: 5.0", "    max_along_shift_m: -1.0",
     "station_keeping.pendulum.max_along_shift_m"),
    ("    max_along_shift_m: 5.0            # m\n", "",
     "station_keeping.pendulum.max_along_shift_m"),
    ("    along_integral_max_turn_rate_rad_s: 0.1", "    along_integral_max_turn_rate_rad_s: 2",
     "station_keeping.pendulum.along_integral_max_turn_rate_rad_s"),
    ("    along_integral_band_m: 4.0", "    along_integral_band_m: 0.0",
     "station_keeping.pendulum.along_integral_band_m"),
    ("    along_integral_band_m: 4.0\n", "",
     "station_keeping.pendulum.along_integral_band_m"),
    ("    start_distance_m: 4.0", "    start_distance_m: 0.0",
     "station_keeping.return_to_point.start_distance_m"),
    ("    start_distance_m: 4.0", "    start_distance_m: 5.0",  # beyond the band: a dead zone
     "return_to_point.start_distance_m (5.0) must not exceed pendulum.along_integral_band_m"),
    ("    along_integral_band_m: 4.0", "    along_integral_band_m: 3.0",
     "must not exceed pendulum.along_integral_band_m (3.0)"),
    ("    speed_m_s: 0.8\n", "    speed_m_s: -0.8\n",
     "station_keeping.return_to_point.speed_m_s"),
    ("  return_to_point:\n    enabled: true", "  return_to_point:\n    enabled: maybe",
     "station_keeping.return_to_point.enabled"),
    ("    start_distance_m: 4.0\n", "", "station_keeping.return_to_point.start_distance_m"),
    ("direct_join_heading_deg: 20.0", "direct_join_heading_deg: 120.0",
     "rejoin.direct_join_heading_deg"),
    ("  max_corner_offset_m: null\n", "  max_corner_offset_m: 0.0\n",
     "path.max_corner_offset_m"),
    ("  max_corner_offset_m: null\n", "  max_corner_offset_m: -2.0\n",
     "path.max_corner_offset_m"),
    ("  max_corner_offset_m: null\n", "  max_corner_offset_m: three\n",
     "path.max_corner_offset_m"),
    ("  max_corner_offset_m: null\n", "", "path.max_corner_offset_m"),
])
def test_pendulum_and_direct_join_config_errors_name_the_key(tmp_path, old, new, key):
    """Each key of the pendulum law and of the direct join: a value out of range (or an unknown
    key in the block) is an error naming the key."""
    text = load_guidance_config.__globals__["DEFAULT_GUIDANCE_CONFIG"].read_text()
    assert text.count(old) == 1
    bad = tmp_path / "g.yaml"
    bad.write_text(text.replace(old, new))
    with pytest.raises(ConfigError, match=re.escape(key)):
        load_guidance_config(bad)
