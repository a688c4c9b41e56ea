"""Mission item model: conversion, equality, validation results for every bad input."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mission.items import (
    MissionItem,
    MissionItemError,
    check_item,
    f32,
    item_from_message,
    item_to_message,
    make_item,
    mission_crc32,
    validate_item,
    validate_mission,
)
from tests.mission_helpers import FENCE, RALLY, sample_fence, sample_mission, sample_rally, wire

NAN = math.nan
INF = math.inf
R = mavlink2
WP = R.MAV_CMD_NAV_WAYPOINT


def wp(seq=1, lat=47.0, lon=8.0, params=(0.0, 0.0, 0.0, 0.0), frame=3, z=0.0, **kw):
    return make_item(seq, WP, lat_deg=lat, lon_deg=lon, params=params, frame=frame, z_m=z, **kw)


# --- conversion --------------------------------------------------------------------------------


def test_legacy_float_degrees_become_int_1e7_and_frame_is_kept():
    msg = R.MAVLink_mission_item_message(1, 1, 2, R.MAV_FRAME_GLOBAL, WP, 0, 1, 5, 2, 0, NAN,
                                         47.3977419, 8.5455938, 12.5)  # fmt: skip
    item = item_from_message(wire(msg))
    # MISSION_ITEM carries float32 degrees (~1 m resolution): exactly what the wire delivered.
    assert (item.x, item.y) == (round(f32(47.3977419) * 1e7), round(f32(8.5455938) * 1e7))
    assert abs(item.x - 473977419) < 30 and abs(item.y - 85455938) < 30
    assert item.frame == R.MAV_FRAME_GLOBAL and item.seq == 2 and item.param1 == 5.0
    assert math.isnan(item.param4) and item.z == 12.5


@pytest.mark.parametrize("frame", [0, 3, 5, 6])
def test_int_items_round_trip_exactly_in_every_global_frame(frame):
    msg = R.MAVLink_mission_item_int_message(1, 1, 1, frame, WP, 1, 1, 0.1, 2.5, 0, NAN,
                                             -337654321, -1701234567, 3.3, 0)  # fmt: skip
    item = item_from_message(wire(msg))
    assert (item.x, item.y, item.frame, item.current) == (-337654321, -1701234567, frame, 1)
    assert item.param1 == f32(0.1)  # float32 on the wire, stored as such
    assert item_from_message(wire(item_to_message(item, 1, 1))) == item
    # Through the legacy message and back: positions agree to < 1e-7 deg (float32 rounding).
    back = item_from_message(wire(item_to_message(item, 1, 1, legacy=True)))
    assert abs(back.x - item.x) <= 20 and abs(back.y - item.y) <= 200
    assert back.params[:3] == item.params[:3]


def test_commands_without_position_keep_raw_x_y_like_mavproxy():
    msg = R.MAVLink_mission_item_message(
        1, 1, 3, 2, R.MAV_CMD_DO_JUMP, 0, 1, 1, 2, 0, 0, 7.0, 9.0, 0
    )
    item = item_from_message(msg)
    assert (item.x, item.y) == (7, 9)  # not scaled by 1e7
    assert item_to_message(item, 1, 1, legacy=True).x == 7.0
    # NaN in the unused x of a legacy item is "unused": accepted, stored as 0.
    msg = R.MAVLink_mission_item_message(
        1, 1, 3, 2, R.MAV_CMD_DO_JUMP, 0, 1, 1, 2, 0, 0, NAN, NAN, 0
    )
    assert item_from_message(msg).x == 0


@pytest.mark.parametrize(
    ("x", "y", "result"),
    [
        (NAN, 8.0, R.MAV_MISSION_INVALID_PARAM5_X),
        (INF, 8.0, R.MAV_MISSION_INVALID_PARAM5_X),
        (90.5, 8.0, R.MAV_MISSION_INVALID_PARAM5_X),
        (47.0, NAN, R.MAV_MISSION_INVALID_PARAM6_Y),
        (47.0, -180.5, R.MAV_MISSION_INVALID_PARAM6_Y),
    ],
)
def test_legacy_item_with_impossible_position_is_rejected_at_conversion(x, y, result):
    msg = R.MAVLink_mission_item_message(1, 1, 1, 0, WP, 0, 1, 0, 0, 0, 0, x, y, 0)
    with pytest.raises(MissionItemError) as e:
        item_from_message(msg)
    assert e.value.result == result
    assert "deg" in e.value.reason


def test_nan_equality_hash_and_float32_canonical_form():
    a = wp(params=(0.0, NAN, NAN, NAN))
    b = wp(params=(0.0, float("nan"), -NAN, NAN))
    assert a == b and hash(a) == hash(b)
    assert a != wp(params=(0.0, 1.0, NAN, NAN))
    assert wp(params=(0.1,)).param1 == f32(0.1) != 0.1
    assert a.replace(seq=4).seq == 4 and a.replace(seq=4) != a


@pytest.mark.parametrize(
    ("field", "value", "exc"),
    [("seq", -1, ValueError), ("seq", 70000, ValueError), ("x", 2**31, ValueError),
     ("x", 1.5, TypeError), ("frame", True, TypeError), ("param1", "1", TypeError)],
)  # fmt: skip
def test_item_rejects_values_that_do_not_fit_the_wire(field, value, exc):
    kw = dict(seq=1, frame=3, command=WP)
    kw[field] = value
    with pytest.raises(exc, match=field):
        MissionItem(**kw)


# --- validation --------------------------------------------------------------------------------

_N = 10  # plan size for the item checks


def _cmd(command, params=(0.0, 0.0, 0.0, 0.0), frame=2, seq=1, **kw):
    return make_item(seq, command, params=params, frame=frame, **kw)


BAD_ITEMS = [
    ("takeoff unsupported", _cmd(R.MAV_CMD_NAV_TAKEOFF, frame=3), R.MAV_MISSION_UNSUPPORTED),
    ("unknown command", _cmd(60000), R.MAV_MISSION_UNSUPPORTED),
    ("fence vertex in mission", make_item(1, 5001, lat_deg=1, lon_deg=1, params=(3,)),
     R.MAV_MISSION_UNSUPPORTED),
    ("waypoint in rally plan", wp(mission_type=RALLY), R.MAV_MISSION_UNSUPPORTED),
    ("mission_type 7", wp(mission_type=7), R.MAV_MISSION_UNSUPPORTED),
    ("local frame", wp(frame=R.MAV_FRAME_LOCAL_NED), R.MAV_MISSION_UNSUPPORTED_FRAME),
    ("terrain frame", wp(frame=R.MAV_FRAME_GLOBAL_TERRAIN_ALT), R.MAV_MISSION_UNSUPPORTED_FRAME),
    ("waypoint in MISSION frame", wp(frame=R.MAV_FRAME_MISSION), R.MAV_MISSION_UNSUPPORTED_FRAME),
    ("lat 90.1", wp(lat=90.1), R.MAV_MISSION_INVALID_PARAM5_X),
    ("lat -91", wp(lat=-91.0), R.MAV_MISSION_INVALID_PARAM5_X),
    ("lon 180.01", wp(lon=180.01), R.MAV_MISSION_INVALID_PARAM6_Y),
    ("negative hold", wp(params=(-1.0,)), R.MAV_MISSION_INVALID_PARAM1),
    ("NaN hold", wp(params=(NAN,)), R.MAV_MISSION_INVALID_PARAM1),
    ("inf hold", wp(params=(INF,)), R.MAV_MISSION_INVALID_PARAM1),
    ("negative acceptance radius", wp(params=(0.0, -2.0)), R.MAV_MISSION_INVALID_PARAM2),
    ("inf in unused param3", wp(params=(0.0, 0.0, INF)), R.MAV_MISSION_INVALID_PARAM3),
    ("-inf in unused param4", wp(params=(0.0, 0.0, 0.0, -INF)), R.MAV_MISSION_INVALID_PARAM4),
    ("inf altitude", wp(z=INF), R.MAV_MISSION_INVALID_PARAM7),
    ("loiter time negative", make_item(1, R.MAV_CMD_NAV_LOITER_TIME, lat_deg=1, lon_deg=1,
                                       params=(-5,)), R.MAV_MISSION_INVALID_PARAM1),
    ("loiter radius inf", make_item(1, R.MAV_CMD_NAV_LOITER_UNLIM, lat_deg=1, lon_deg=1,
                                    params=(0, 0, INF)), R.MAV_MISSION_INVALID_PARAM3),
    ("speed -3", _cmd(R.MAV_CMD_DO_CHANGE_SPEED, (1.0, -3.0)), R.MAV_MISSION_INVALID_PARAM2),
    ("speed NaN", _cmd(R.MAV_CMD_DO_CHANGE_SPEED, (1.0, NAN)), R.MAV_MISSION_INVALID_PARAM2),
    ("speed type climb", _cmd(R.MAV_CMD_DO_CHANGE_SPEED, (2.0, 1.0)), R.MAV_MISSION_INVALID_PARAM1),
    ("jump to home", _cmd(R.MAV_CMD_DO_JUMP, (0.0, 1.0)), R.MAV_MISSION_INVALID_PARAM1),
    ("jump past end", _cmd(R.MAV_CMD_DO_JUMP, (_N, 1.0)), R.MAV_MISSION_INVALID_PARAM1),
    ("jump to itself", _cmd(R.MAV_CMD_DO_JUMP, (1.0, 1.0)), R.MAV_MISSION_INVALID_PARAM1),
    ("jump fractional target", _cmd(R.MAV_CMD_DO_JUMP, (2.5, 1.0)), R.MAV_MISSION_INVALID_PARAM1),
    ("jump repeat -2", _cmd(R.MAV_CMD_DO_JUMP, (2.0, -2.0)), R.MAV_MISSION_INVALID_PARAM2),
    ("jump repeat NaN", _cmd(R.MAV_CMD_DO_JUMP, (2.0, NAN)), R.MAV_MISSION_INVALID_PARAM2),
    ("set home param1 2", _cmd(R.MAV_CMD_DO_SET_HOME, (2.0,)), R.MAV_MISSION_INVALID_PARAM1),
    ("set home at position in MISSION frame", _cmd(R.MAV_CMD_DO_SET_HOME, (0.0,)),
     R.MAV_MISSION_UNSUPPORTED_FRAME),
    ("delay negative", _cmd(R.MAV_CMD_CONDITION_DELAY, (-1.0,)), R.MAV_MISSION_INVALID_PARAM1),
    ("delay NaN", _cmd(R.MAV_CMD_CONDITION_DELAY, (NAN,)), R.MAV_MISSION_INVALID_PARAM1),
    ("current 2", wp(current=2), R.MAV_MISSION_INVALID),
    ("autocontinue 5", wp(autocontinue=5), R.MAV_MISSION_INVALID),
    ("seq beyond count", wp(seq=_N), R.MAV_MISSION_INVALID_SEQUENCE),
    ("fence circle radius 0", make_item(0, 5003, lat_deg=1, lon_deg=1, mission_type=FENCE,
                                        frame=0), R.MAV_MISSION_INVALID_PARAM1),
    ("fence polygon of 2", make_item(0, 5001, lat_deg=1, lon_deg=1, params=(2,),
                                     mission_type=FENCE, frame=0), R.MAV_MISSION_INVALID_PARAM1),
    ("rally lat 95", make_item(0, 5100, lat_deg=95, lon_deg=1, mission_type=RALLY),
     R.MAV_MISSION_INVALID_PARAM5_X),
]  # fmt: skip


@pytest.mark.parametrize(("label", "item", "result"), BAD_ITEMS, ids=[b[0] for b in BAD_ITEMS])
def test_each_bad_item_gets_its_result_and_a_reason(label, item, result):
    assert validate_item(item, _N) == result
    problem = check_item(item, _N)
    assert problem is not None and problem.result == result and problem.seq == item.seq
    assert len(problem.reason) > 10


GOOD_ITEMS = [
    ("plain waypoint", wp()),
    ("NaN in unused params 3/4 and altitude", wp(params=(0.0, 0.0, NAN, NAN), z=NAN)),
    ("NaN acceptance radius = default", wp(params=(5.0, NAN))),
    ("lat/lon at the limits", wp(lat=-90.0, lon=180.0)),
    ("GLOBAL_INT frame", wp(frame=5)),
    ("RTL in MISSION frame", _cmd(R.MAV_CMD_NAV_RETURN_TO_LAUNCH)),
    ("RTL with NaN params", _cmd(R.MAV_CMD_NAV_RETURN_TO_LAUNCH, (NAN, NAN, NAN, NAN))),
    ("speed -1 no change", _cmd(R.MAV_CMD_DO_CHANGE_SPEED, (1.0, -1.0))),
    ("speed -2 default", _cmd(R.MAV_CMD_DO_CHANGE_SPEED, (0.0, -2.0, NAN))),
    ("jump forever", _cmd(R.MAV_CMD_DO_JUMP, (2.0, -1.0))),
    ("set home here", _cmd(R.MAV_CMD_DO_SET_HOME, (1.0,))),
    ("set home there", make_item(1, R.MAV_CMD_DO_SET_HOME, lat_deg=1, lon_deg=2, params=(0.0,))),
    ("delay", _cmd(R.MAV_CMD_CONDITION_DELAY, (3.0, NAN, NAN, NAN))),
    ("loiter unlimited ccw", make_item(1, 17, lat_deg=1, lon_deg=1, params=(NAN, NAN, -20.0))),
]


@pytest.mark.parametrize(("label", "item"), GOOD_ITEMS, ids=[g[0] for g in GOOD_ITEMS])
def test_good_items_pass(label, item):
    assert validate_item(item, _N) is None


def test_px4_convention_allows_jump_to_seq0():
    item = _cmd(R.MAV_CMD_DO_JUMP, (0.0, 1.0))
    assert validate_item(item, _N) == R.MAV_MISSION_INVALID_PARAM1
    assert validate_item(item, _N, home_seq0=False) is None


def test_unsupported_reason_lists_what_is_allowed():
    problem = check_item(_cmd(R.MAV_CMD_NAV_TAKEOFF, frame=3), _N)
    assert "NAV_TAKEOFF" in problem.reason and "16 (NAV_WAYPOINT)" in problem.reason


# --- whole-plan validation ---------------------------------------------------------------------


def _plan(*cmds):
    """Home + items from (command, params) tuples; nav commands get a position."""
    items = [wp(seq=0, frame=0)]
    for command, params in cmds:
        if command in (WP, R.MAV_CMD_NAV_LOITER_TIME):
            items.append(make_item(len(items), command, lat_deg=1, lon_deg=1, params=params))
        else:
            items.append(make_item(len(items), command, params=params))
    return items


J = R.MAV_CMD_DO_JUMP
SPD = R.MAV_CMD_DO_CHANGE_SPEED


def test_sample_plans_are_valid():
    assert validate_mission(sample_mission()) is None
    assert validate_mission(sample_fence()) is None
    assert validate_mission(sample_rally()) is None
    assert validate_mission([]) is None


def test_forever_jump_over_do_items_only_is_rejected_at_the_jump():
    items = _plan((WP, ()), (SPD, (1, 2)), (J, (2, -1)))
    p = validate_mission(items)
    assert p is not None and p.result == R.MAV_MISSION_INVALID_PARAM1 and p.seq == 3


def test_two_forever_jumps_bouncing_between_each_other_are_rejected():
    # 1 jumps to 3, 3 jumps to 1: the waypoint at 2 is never reached.
    items = _plan((J, (3, -1)), (WP, ()), (J, (1, -1)))
    p = validate_mission(items)
    assert p is not None and p.result == R.MAV_MISSION_INVALID_PARAM1


def test_finite_and_navigating_loops_are_fine():
    assert validate_mission(_plan((WP, ()), (SPD, (1, 2)), (J, (2, 5)))) is None  # finite
    assert validate_mission(_plan((WP, ()), (SPD, (1, 2)), (J, (1, -1)))) is None  # has a WP


def test_whole_plan_checks_seq_order_and_missing_jump_target():
    items = _plan((WP, ()), (J, (9, 1)))
    p = validate_mission(items)
    assert p.result == R.MAV_MISSION_INVALID_PARAM1 and p.seq == 2
    items = _plan((WP, ()), (WP, ()))
    items[2] = items[2].replace(seq=5)
    assert validate_mission(items).result == R.MAV_MISSION_INVALID_SEQUENCE


def test_fence_polygon_runs_must_match_their_vertex_count_and_group():
    fence = sample_fence()
    short = fence[:3] + fence[4:]  # 3 vertices claiming 4
    short = [it.replace(seq=i) for i, it in enumerate(short)]
    assert validate_mission(short).result == R.MAV_MISSION_INVALID_PARAM1
    truncated = fence[:3]
    assert validate_mission(truncated).result == R.MAV_MISSION_INVALID_PARAM1
    regrouped = list(fence)
    regrouped[2] = regrouped[2].replace(param2=1.0)
    assert validate_mission(regrouped).result == R.MAV_MISSION_INVALID_PARAM2


# --- checksum ----------------------------------------------------------------------------------


def test_crc32_is_stable_and_sensitive_to_every_field():
    items = sample_mission()
    base = mission_crc32(items)
    assert base == mission_crc32([it.replace() for it in items]) != 0
    assert mission_crc32([]) == 0
    for field, value in [("param1", 3.0), ("x", items[2].x + 1), ("frame", 0), ("current", 1),
                         ("z", 1.0), ("command", 17)]:  # fmt: skip
        changed = list(items)
        changed[2] = changed[2].replace(**{field: value})
        assert mission_crc32(changed) != base, field
