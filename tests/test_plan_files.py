"""Plan files: QGC .plan and QGC WPL 110 import/export, round trips, strict errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from pymavlink import mavwp
from pymavlink.dialects.v20 import common as R

from mission.items import MissionItem, make_item, validate_mission
from mission.plan_files import (
    MissionPlan,
    PlanFileError,
    dump_plan,
    dump_waypoints,
    load_plan,
    load_plan_file,
    load_waypoints,
    parse_plan,
    parse_waypoints,
    save_plan,
    save_waypoints,
)
from tests.mission_helpers import FENCE, MISSION, RALLY, sample_fence, sample_mission, sample_rally

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"
PLAN = EXAMPLES / "taihu_survey.plan"
WPL = EXAMPLES / "taihu_survey.waypoints"


def e7(deg: float) -> int:
    return round(deg * 1e7)


# --- the hand-written example shaped like the QGC docs -----------------------------------------


def test_example_plan_imports_as_qgc_means_it():
    plan = load_plan(PLAN)
    m = plan.mission
    assert len(m) == 8 and plan.cruise_speed_m_s == 3.0
    home = m[0]
    assert (home.command, home.frame, home.x, home.y, home.z) == (16, 0, e7(31.2), e7(120.2), 3.0)
    assert [it.command for it in m[1:]] == [178, 16, 16, 16, 177, 19, 20]
    assert [it.seq for it in m] == list(range(8))
    wp1 = m[2]
    assert (wp1.frame, wp1.param2, wp1.x, wp1.y) == (3, 5.0, e7(31.2018), e7(120.2))
    assert math.isnan(wp1.param4)  # QGC's null = NaN = "unused"
    assert m[4].param1 == 10.0  # hold time
    jump = m[5]
    assert (jump.param1, jump.param2) == (2.0, 1.0)  # doJumpId 2 → seq 2
    assert m[1].param2 == 2.5 and m[6].param3 == 15.0
    # Fence: 4-vertex inclusion polygon (param1 = 4) then an exclusion circle of 20 m.
    f = plan.fence
    assert [it.command for it in f] == [5001] * 4 + [5004]
    assert all(it.param1 == 4.0 and it.frame == R.MAV_FRAME_GLOBAL for it in f[:4])
    assert f[4].param1 == 20.0 and all(it.mission_type == FENCE for it in f)
    assert [(r.x, r.y) for r in plan.rally] == [
        (e7(31.1995), e7(120.1995)),
        (e7(31.2025), e7(120.2025)),
    ]
    assert all(r.mission_type == RALLY and r.command == 5100 for r in plan.rally)
    for items in (plan.mission, plan.fence, plan.rally):
        assert validate_mission(items) is None


def test_example_waypoints_is_the_same_mission():
    wpl = load_waypoints(WPL)
    plan = load_plan(PLAN)
    assert wpl[0].current == 1  # MAVProxy/ArduPilot files mark home current
    assert (wpl[0].replace(current=0), *wpl[1:]) == plan.mission


def test_plan_round_trip_is_exact(tmp_path):
    plan = load_plan(PLAN)
    assert parse_plan(dump_plan(plan)) == plan
    mine = MissionPlan(tuple(sample_mission()), tuple(sample_fence()), tuple(sample_rally()))
    p = tmp_path / "mine.plan"
    save_plan(p, mine)
    back = load_plan(p)
    assert (back.mission, back.fence, back.rally) == (mine.mission, mine.fence, mine.rally)
    doc = json.loads(p.read_text())
    assert doc["fileType"] == "Plan" and doc["mission"]["items"][0]["type"] == "SimpleItem"
    assert doc["mission"]["items"][0]["params"][3] is None  # NaN → null, as QGC writes it
    jump = next(d for d in doc["mission"]["items"] if d["command"] == 177)
    target = next(d for d in doc["mission"]["items"] if d["doJumpId"] == jump["params"][0])
    assert target["command"] == 16


def test_floats_are_written_short_but_exact():
    it = make_item(1, 16, lat_deg=31.2018, lon_deg=120.2, params=(0.1, 2.5))
    home = make_item(0, 16, lat_deg=31.2, lon_deg=120.2, frame=0)
    text = dump_plan(MissionPlan(mission=(home, it)))
    assert "0.1," in text and "31.2018" in text
    assert parse_plan(text).mission[1] == it
    assert "\t0.1\t" in dump_waypoints([home, it])


def test_empty_plan_round_trip():
    text = dump_plan(MissionPlan(), home=(31.2, 120.2, 3.0))
    assert json.loads(text)["mission"]["plannedHomePosition"] == [31.2, 120.2, 3.0]
    assert parse_plan(text) == MissionPlan(cruise_speed_m_s=3.0, hover_speed_m_s=1.0)


def test_a_plan_whose_seq0_is_its_first_waypoint_exports_without_losing_it():
    """MAVSDK's layout: seq 0 a NAV_WAYPOINT in a relative-altitude frame is a waypoint, not a
    home. Exported, it becomes the first SimpleItem (not the planned home, which would drop
    it), and the plan imports in the ArduPilot layout: home, then the same items one seq on."""
    rel = R.MAV_FRAME_GLOBAL_RELATIVE_ALT
    wps = [make_item(i, 16, lat_deg=31.2 + 0.001 * i, lon_deg=120.2, frame=rel,
                     params=(0.0, 5.0, 0.0, math.nan)) for i in range(3)]
    jump = make_item(3, R.MAV_CMD_DO_JUMP, params=(0.0, 1.0, 0.0, 0.0))  # back to seq 0, once
    mission = (*wps, jump)
    assert validate_mission(mission) is None
    back = parse_plan(dump_plan(MissionPlan(mission=mission))).mission
    assert len(back) == 5
    assert (back[0].command, back[0].frame, back[0].x, back[0].y) == (16, 0, e7(31.2), e7(120.2))
    assert back[1:4] == tuple(w.replace(seq=w.seq + 1) for w in wps)
    assert back[4] == jump.replace(seq=4, param1=1.0)  # still the first waypoint
    assert validate_mission(back) is None
    # a home given is the planned home; the waypoints are unchanged
    doc = json.loads(dump_plan(MissionPlan(mission=mission), home=(31.1, 120.1, 2.0)))
    assert doc["mission"]["plannedHomePosition"] == [31.1, 120.1, 2.0]
    assert [d["doJumpId"] for d in doc["mission"]["items"]] == [1, 2, 3, 4]
    # seq 0 in an absolute frame is a home, as before: written as the planned home alone
    homed = (wps[0].replace(frame=0), *wps[1:], jump.replace(param1=1.0))
    out = parse_plan(dump_plan(MissionPlan(mission=homed))).mission
    assert out[1:] == homed[1:] and (out[0].x, out[0].y) == (homed[0].x, homed[0].y)


# --- QGC WPL 110 -------------------------------------------------------------------------------


def test_waypoints_round_trip_is_exact(tmp_path):
    items = tuple(sample_mission(5))
    p = tmp_path / "m.waypoints"
    save_waypoints(p, items)
    assert load_waypoints(p) == items
    assert load_plan_file(p).mission == items
    assert load_plan_file(PLAN) == load_plan(PLAN)


def test_mavproxy_loader_reads_our_file_and_we_read_its_file(tmp_path):
    items = load_waypoints(WPL)
    ours = tmp_path / "ours.waypoints"
    save_waypoints(ours, items)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(ours)) == len(items)
    for it in items:
        w = loader.wp(it.seq)
        assert (w.seq, w.frame, w.command, w.current, w.autocontinue) == (
            it.seq,
            it.frame,
            it.command,
            it.current,
            it.autocontinue,
        )
        if it.command in (16, 19):
            assert abs(w.x - it.x / 1e7) < 1e-6 and abs(w.y - it.y / 1e7) < 1e-6
    theirs = tmp_path / "theirs.waypoints"
    loader.save(str(theirs))  # MAVProxy writes %f: 6 decimals, ~0.1 m
    back = load_waypoints(theirs)
    assert len(back) == len(items)
    for a, b in zip(back, items, strict=True):
        assert abs(a.x - b.x) <= 5 and abs(a.y - b.y) <= 5
        assert a.replace(x=b.x, y=b.y) == b


def test_waypoints_skip_comments_and_blank_lines():
    text = "QGC WPL 110\n# home\n0\t1\t0\t16\t0\t0\t0\t0\t1.0\t2.0\t0\t1\n\n   \n"
    assert parse_waypoints(text) == (MissionItem(0, 0, 16, current=1, x=e7(1.0), y=e7(2.0)),)


# --- strict errors -----------------------------------------------------------------------------


def _plan_doc() -> dict:
    return json.loads(PLAN.read_text())


def _with(mutate) -> str:
    d = _plan_doc()
    mutate(d)
    return json.dumps(d)


PLAN_ERRORS = [
    ("fileType", lambda d: d.update(fileType="Mission"), "fileType: 'Mission'"),
    ("version", lambda d: d.update(version=2), "(top level).version: 2 not supported; allowed: 1"),
    ("mission version", lambda d: d["mission"].update(version=1), "mission.version"),
    ("unknown top key", lambda d: d.update(extra=1), "unknown key(s) ['extra']"),
    (
        "missing params",
        lambda d: d["mission"]["items"][1].pop("params"),
        "mission.items[1]: missing",
    ),
    (
        "six params",
        lambda d: d["mission"]["items"][1]["params"].pop(),
        "mission.items[1].params: expected 7",
    ),
    (
        "string param",
        lambda d: d["mission"]["items"][1]["params"].__setitem__(0, "5"),
        "mission.items[1].params[0]: expected a number",
    ),
    (
        "latitude 95",
        lambda d: d["mission"]["items"][2]["params"].__setitem__(4, 95.0),
        "mission.items[2].params[4:6][0]: latitude 95.0 outside [-90, 90]",
    ),
    (
        "home longitude",
        lambda d: d["mission"]["plannedHomePosition"].__setitem__(1, 200),
        "mission.plannedHomePosition[1]: longitude",
    ),
    (
        "takeoff",
        lambda d: d["mission"]["items"][1].update(command=22),
        "mission.items[1]: command 22 (NAV_TAKEOFF) is not supported",
    ),
    (
        "frame 1",
        lambda d: d["mission"]["items"][1].update(frame=1),
        "mission.items[1]: NAV_WAYPOINT frame 1",
    ),
    (
        "negative hold",
        lambda d: d["mission"]["items"][3]["params"].__setitem__(0, -4),
        "mission.items[3]: NAV_WAYPOINT param1 (hold time (s)) = -4",
    ),
    (
        "jump to missing id",
        lambda d: d["mission"]["items"][4]["params"].__setitem__(0, 42),
        "mission.items[4].params[0]: DO_JUMP target doJumpId 42 matches no item",
    ),
    (
        "duplicate doJumpId",
        lambda d: d["mission"]["items"][2].update(doJumpId=2),
        "doJumpId: 2 is used twice",
    ),
    (
        "complex item",
        lambda d: d["mission"]["items"].append(
            {"type": "ComplexItem", "complexItemType": "survey"}
        ),
        "ComplexItem 'survey' is not supported",
    ),
    (
        "autoContinue 1",
        lambda d: d["mission"]["items"][0].update(autoContinue=1),
        "mission.items[0].autoContinue: expected true/false",
    ),
    (
        "polygon of two",
        lambda d: d["geoFence"]["polygons"][0]["polygon"].__delitem__(slice(2)),
        "geoFence.polygons[0].polygon: 2 vertices",
    ),
    (
        "circle radius 0",
        lambda d: d["geoFence"]["circles"][0]["circle"].update(radius=0),
        "geoFence.circles[0].circle.radius: 0.0; must be > 0",
    ),
    (
        "breach return",
        lambda d: d["geoFence"].update(breachReturn=[31.2, 120.2, 0]),
        "fence return point is not supported",
    ),
    (
        "rally pair",
        lambda d: d["rallyPoints"]["points"][0].pop(),
        "rallyPoints.points[0]: expected 3",
    ),
    ("rally version", lambda d: d["rallyPoints"].update(version=1), "rallyPoints.version"),
]


@pytest.mark.parametrize(
    ("label", "mutate", "phrase"), PLAN_ERRORS, ids=[e[0] for e in PLAN_ERRORS]
)
def test_plan_errors_name_file_field_and_what_is_allowed(label, mutate, phrase):
    with pytest.raises(PlanFileError) as e:
        parse_plan(_with(mutate), "survey.plan")
    assert str(e.value).startswith("survey.plan: ")
    assert phrase in str(e.value), str(e.value)


def test_breach_return_of_zeros_is_accepted():
    assert parse_plan(_with(lambda d: d["geoFence"].update(breachReturn=[0, 0, 0]))).fence


def test_bad_json_names_line_and_column():
    text = PLAN.read_text().replace(
        '"version": 2\n    },\n    "groundStation"', '"version": 2\n    }\n    "groundStation"'
    )
    with pytest.raises(PlanFileError, match=r"survey.plan: line \d+ column \d+: not valid JSON"):
        parse_plan(text, "survey.plan")


H = "QGC WPL 110\n"
HOME = "0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t0\t1\n"

WPL_ERRORS = [
    ("header", "QGC WPL 100\n", "line 1: header 'QGC WPL 100'; expected 'QGC WPL 110'"),
    ("empty", "", "line 1: header ''"),
    (
        "11 fields",
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t0\n",
        "line 2: 11 fields; a QGC WPL 110 line has 12",
    ),
    (
        "index gap",
        H + HOME + "2\t0\t3\t16\t0\t0\t0\t0\t1\t2\t0\t1\n",
        "line 3: INDEX 2; expected 1",
    ),
    (
        "float index",
        "QGC WPL 110\n0.0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t0\t1\n",
        "line 2: INDEX, CURRENT",
    ),
    (
        "text param",
        "QGC WPL 110\n0\t1\t0\t16\tx\t0\t0\t0\t1\t2\t0\t1\n",
        "line 2: P1..P4, X, Y, Z must be numbers",
    ),
    (
        "lat 95",
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95\t2\t0\t1\n",
        "line 2: NAV_WAYPOINT latitude 95.0",
    ),
    (
        "takeoff",
        H + HOME + "\n1\t0\t3\t22\t0\t0\t0\t0\t1\t2\t5\t1\n",
        "line 4: command 22 (NAV_TAKEOFF) is not supported",
    ),
    (
        "jump",
        H + HOME + "1\t0\t2\t177\t9\t1\t0\t0\t0\t0\t0\t1\n",
        "line 3: DO_JUMP target 9 does not exist",
    ),
    (
        "frame 300",
        "QGC WPL 110\n0\t1\t300\t16\t0\t0\t0\t0\t1\t2\t0\t1\n",
        "line 2: FRAME 300 outside [0, 255]",
    ),
]


@pytest.mark.parametrize(("label", "text", "phrase"), WPL_ERRORS, ids=[e[0] for e in WPL_ERRORS])
def test_waypoint_errors_name_file_line_and_what_is_allowed(label, text, phrase):
    with pytest.raises(PlanFileError) as e:
        parse_waypoints(text, "m.waypoints")
    assert str(e.value).startswith("m.waypoints: ") and phrase in str(e.value), str(e.value)


def test_unreadable_files(tmp_path):
    with pytest.raises(PlanFileError, match="cannot read"):
        load_plan(tmp_path / "missing.plan")
    bad = tmp_path / "bin.plan"
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(PlanFileError, match="not UTF-8"):
        load_plan_file(bad)


def test_export_refuses_what_the_format_cannot_hold():
    fence = list(sample_fence())
    fence = [it.replace(param2=1.0) if it.seq < 4 else it for it in fence]
    with pytest.raises(PlanFileError, match="inclusion group 1"):
        dump_plan(MissionPlan(fence=tuple(fence)))
    with pytest.raises(PlanFileError, match="mission_type"):
        dump_waypoints(sample_fence())
    with pytest.raises(PlanFileError, match="seq"):
        dump_plan(MissionPlan(mission=tuple(sample_mission()[1:])))
    assert MissionPlan(rally=tuple(sample_rally())).by_type(RALLY) == tuple(sample_rally())
    assert MissionPlan().by_type(MISSION) == ()
