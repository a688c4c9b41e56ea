"""Mission protocol state machine: every exchange and every bad input, store checked after each."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as R

from mission.items import item_to_message, make_item, mission_crc32
from mission.protocol import UINT16_MAX, MissionProtocol
from mission.storage import MissionStore
from tests.mission_helpers import (
    FENCE,
    GCS,
    MISSION,
    OTHER,
    RALLY,
    acks,
    download,
    of_type,
    sample_fence,
    sample_mission,
    sample_rally,
    upload,
    wire,
)

NAN = math.nan


@pytest.fixture()
def store(tmp_path):
    return MissionStore(tmp_path / "plans")


@pytest.fixture()
def proto(store):
    return MissionProtocol(store, item_timeout_s=1.0, retries=3, overall_timeout_s=30.0)


@pytest.fixture()
def loaded(proto):
    """A protocol whose store already holds sample_mission(2) (the 'old' mission)."""
    result, _ = upload(proto, sample_mission(2))
    assert result == R.MAV_MISSION_ACCEPTED
    return proto


OLD = tuple(sample_mission(2))
NEW = sample_mission(4)


def count(n, mtype=MISSION):
    return R.MAVLink_mission_count_message(1, 1, n, mtype)


def item(it, legacy=False):
    return wire(item_to_message(it, 1, 1, legacy=legacy))


def assert_unchanged(proto, tmp_store_dir=None):
    assert proto.store.items(MISSION) == OLD
    assert MissionStore(proto.store.directory).items(MISSION) == OLD


# --- upload and download -----------------------------------------------------------------------


def test_upload_then_download_round_trips_exactly(proto, store):
    result, replies = upload(proto, NEW)
    assert result == R.MAV_MISSION_ACCEPTED
    assert store.items(MISSION) == tuple(NEW)
    assert MissionStore(store.directory).items(MISSION) == tuple(NEW)  # durable
    for m in replies:
        if hasattr(m, "target_system"):
            assert (m.target_system, m.target_component) == GCS
    got, _ = download(proto)
    assert got == NEW  # incl. home at seq 0, NaN params and the frames as uploaded
    assert not proto.busy


def test_upload_requests_each_item_once_in_order(proto):
    _, replies = upload(proto, NEW)
    assert [m.seq for m in of_type(replies, "MISSION_REQUEST_INT")] == list(range(len(NEW)))


def test_legacy_mission_item_upload_and_mission_request_download(proto, store):
    result, _ = upload(proto, NEW, legacy=True)
    assert result == R.MAV_MISSION_ACCEPTED
    got, replies = download(proto, legacy=True)
    # Float32 degrees on the legacy wire (ULP at 47° = 3.8e-6°): two roundings ≤ 1 ULP, ~0.4 m.
    for a, b in zip(got, NEW, strict=True):
        assert abs(a.x - b.x) <= 39 and abs(a.y - b.y) <= 39
        assert a.replace(x=b.x, y=b.y) == b
    assert of_type(replies, "MISSION_ITEM")


def test_mavsdk_and_older_station_frames_are_accepted(proto, store):
    plan = [make_item(0, 16, lat_deg=1, lon_deg=2, frame=0)] + [
        make_item(i + 1, 16, lat_deg=1 + 0.001 * i, lon_deg=2, frame=f)
        for i, f in enumerate((3, 6, 5, 0))
    ]
    assert upload(proto, plan)[0] == R.MAV_MISSION_ACCEPTED
    assert [it.frame for it in store.items(MISSION)] == [0, 3, 6, 5, 0]


def test_fence_and_rally_upload_download_separately(loaded, store):
    for plan, t in ((sample_fence(), FENCE), (sample_rally(), RALLY)):
        result, replies = upload(loaded, plan)
        assert result == R.MAV_MISSION_ACCEPTED
        assert all(a.mission_type == t for a in of_type(replies, "MISSION_ACK"))
        assert download(loaded, t)[0] == plan
    assert store.items(MISSION) == OLD


def test_count_zero_clears(loaded, store):
    out = loaded.handle(1.0, count(0), *GCS)
    assert acks(out) == [R.MAV_MISSION_ACCEPTED]
    assert store.items(MISSION) == () and not loaded.busy
    assert of_type(out, "MISSION_CURRENT")[0].total == UINT16_MAX


def test_empty_download_is_just_a_count(proto):
    out = proto.handle(0, R.MAVLink_mission_request_list_message(1, 1, MISSION), *GCS)
    assert [(m.get_type(), m.count) for m in out] == [("MISSION_COUNT", 0)]
    assert not proto.busy


# --- bad input during upload -------------------------------------------------------------------


def test_out_of_order_item_gets_invalid_sequence_and_the_expected_request(loaded):
    loaded.handle(1.0, count(len(NEW)), *GCS)
    loaded.handle(1.1, item(NEW[0]), *GCS)
    out = loaded.handle(1.2, item(NEW[3]), *GCS)
    assert acks(out) == [R.MAV_MISSION_INVALID_SEQUENCE]
    assert [m.seq for m in of_type(out, "MISSION_REQUEST_INT")] == [1]
    assert loaded.busy  # the transfer goes on
    for k in range(1, len(NEW)):
        out = loaded.handle(1.3 + k, item(NEW[k]), *GCS)
    assert acks(out) == [R.MAV_MISSION_ACCEPTED]
    assert loaded.store.items(MISSION) == tuple(NEW)


def test_duplicate_items_are_harmless(loaded):
    loaded.handle(1.0, count(len(NEW)), *GCS)
    for k in range(len(NEW)):
        out = loaded.handle(1.0 + k, item(NEW[k]), *GCS)
        if k < len(NEW) - 1:
            dup = loaded.handle(1.0 + k, item(NEW[k]), *GCS)  # the same item again
            assert acks(dup) == []
            assert [m.seq for m in of_type(dup, "MISSION_REQUEST_INT")] == [k + 1]
    assert acks(out) == [R.MAV_MISSION_ACCEPTED]
    assert loaded.store.items(MISSION) == tuple(NEW)
    # The station missed our ACK and sends the last item again: ACK again, nothing changes.
    again = loaded.handle(20.0, item(NEW[-1]), *GCS)
    assert acks(again) == [R.MAV_MISSION_ACCEPTED]
    assert loaded.store.items(MISSION) == tuple(NEW)


def test_over_capacity_is_no_space(store):
    p = MissionProtocol(store, capacity={MISSION: 5, FENCE: 10})
    out = p.handle(0, count(6), *GCS)
    assert acks(out) == [R.MAV_MISSION_NO_SPACE] and not p.busy
    assert acks(p.handle(0, count(1, RALLY), *GCS)) == [R.MAV_MISSION_NO_SPACE]  # capacity 0
    assert store.items(MISSION) == ()


def test_unknown_mission_type_is_unsupported(proto):
    assert acks(proto.handle(0, count(3, 7), *GCS)) == [R.MAV_MISSION_UNSUPPORTED]
    assert acks(proto.handle(0, count(3, 255), *GCS)) == [R.MAV_MISSION_UNSUPPORTED]
    out = proto.handle(0, R.MAVLink_mission_request_list_message(1, 1, 9), *GCS)
    assert acks(out) == [R.MAV_MISSION_UNSUPPORTED]


def test_second_station_is_denied_while_the_first_continues(loaded):
    loaded.handle(1.0, count(len(NEW)), *GCS)
    loaded.handle(1.1, item(NEW[0]), *GCS)
    intruders = [
        count(3),
        R.MAVLink_mission_request_list_message(1, 1, MISSION),
        R.MAVLink_mission_clear_all_message(1, 1, MISSION),
        R.MAVLink_mission_request_int_message(1, 1, 0, MISSION),
        item_to_message(NEW[1], 1, 1),
    ]
    for msg in intruders:
        out = loaded.handle(1.2, wire(msg), *OTHER)
        a = of_type(out, "MISSION_ACK")
        assert [x.type for x in a] == [R.MAV_MISSION_DENIED], msg.get_type()
        assert (a[0].target_system, a[0].target_component) == OTHER
    # Same sysid, other component is another station too.
    assert acks(loaded.handle(1.3, count(3), GCS[0], 1)) == [R.MAV_MISSION_DENIED]
    assert loaded.store.items(MISSION) == OLD
    for k in range(1, len(NEW)):
        out = loaded.handle(1.5 + k, item(NEW[k]), *GCS)
    assert acks(out) == [R.MAV_MISSION_ACCEPTED]
    assert loaded.store.items(MISSION) == tuple(NEW)


BAD = [
    ("unsupported command", make_item(2, R.MAV_CMD_NAV_TAKEOFF, lat_deg=1, lon_deg=1),
     R.MAV_MISSION_UNSUPPORTED),
    ("unsupported frame", make_item(2, 16, lat_deg=1, lon_deg=1, frame=R.MAV_FRAME_LOCAL_NED),
     R.MAV_MISSION_UNSUPPORTED_FRAME),
    ("latitude 91", make_item(2, 16, lat_deg=91, lon_deg=1), R.MAV_MISSION_INVALID_PARAM5_X),
    ("longitude -200", make_item(2, 16, lat_deg=1, lon_deg=-200), R.MAV_MISSION_INVALID_PARAM6_Y),
    ("NaN hold time", make_item(2, 16, lat_deg=1, lon_deg=1, params=(NAN,)),
     R.MAV_MISSION_INVALID_PARAM1),
    ("inf in param3", make_item(2, 16, lat_deg=1, lon_deg=1, params=(0, 0, math.inf)),
     R.MAV_MISSION_INVALID_PARAM3),
    ("negative speed", make_item(2, R.MAV_CMD_DO_CHANGE_SPEED, params=(1, -5)),
     R.MAV_MISSION_INVALID_PARAM2),
    ("jump to missing item", make_item(2, R.MAV_CMD_DO_JUMP, params=(99, 1)),
     R.MAV_MISSION_INVALID_PARAM1),
    ("fence vertex in a mission", make_item(2, 5001, lat_deg=1, lon_deg=1, params=(3,)),
     R.MAV_MISSION_UNSUPPORTED),
]  # fmt: skip


@pytest.mark.parametrize(("label", "bad", "result"), BAD, ids=[b[0] for b in BAD])
def test_invalid_item_ends_the_upload_with_its_result_and_keeps_the_old_mission(
    loaded, label, bad, result
):
    loaded.handle(1.0, count(len(NEW)), *GCS)
    loaded.handle(1.1, item(NEW[0]), *GCS)
    loaded.handle(1.2, item(NEW[1]), *GCS)
    out = loaded.handle(1.3, item(bad), *GCS)
    a = of_type(out, "MISSION_ACK")
    assert [x.type for x in a] == [result]
    assert (a[0].target_system, a[0].target_component) == GCS
    assert of_type(out, "STATUSTEXT")  # the reason, for the operator
    assert not loaded.busy
    assert_unchanged(loaded)
    assert loaded.sequencer.items == OLD


def test_legacy_item_with_nan_latitude_is_invalid_param5(loaded):
    loaded.handle(1.0, count(3), *GCS)
    msg = R.MAVLink_mission_item_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, NAN, 8.0, 0)
    assert acks(loaded.handle(1.1, wire(msg), *GCS)) == [R.MAV_MISSION_INVALID_PARAM5_X]
    assert_unchanged(loaded)


def test_whole_mission_check_runs_after_the_last_item(loaded):
    # Each item is fine alone, but 3 ↔ 4 jump forever without navigating.
    plan = [
        *sample_mission(1)[:2],
        make_item(2, R.MAV_CMD_DO_CHANGE_SPEED, params=(1, 2)),
        make_item(3, R.MAV_CMD_DO_JUMP, params=(2, -1)),
    ]
    result, replies = upload(loaded, plan)
    assert result == R.MAV_MISSION_INVALID_PARAM1
    text = "".join(m.text for m in of_type(replies, "STATUSTEXT"))
    assert "forever" in text
    assert_unchanged(loaded)


def test_item_of_another_mission_type_is_not_part_of_the_upload(loaded):
    loaded.handle(1.0, count(len(NEW)), *GCS)
    out = loaded.handle(1.1, item(sample_fence()[0]), *GCS)
    assert acks(out) == [] and [m.seq for m in of_type(out, "MISSION_REQUEST_INT")] == [0]
    assert loaded.busy


def test_store_failure_acks_error_and_keeps_old(loaded, monkeypatch):
    def broken(mission_type, items):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(loaded.store, "replace", broken)
    result, _ = upload(loaded, NEW)
    assert result == R.MAV_MISSION_ERROR
    monkeypatch.undo()
    assert_unchanged(loaded)


def test_gcs_cancel_ends_upload_and_keeps_old(loaded):
    loaded.handle(1.0, count(len(NEW)), *GCS)
    loaded.handle(1.1, item(NEW[0]), *GCS)
    cancel = R.MAVLink_mission_ack_message(1, 1, R.MAV_MISSION_OPERATION_CANCELLED, MISSION)
    assert loaded.handle(1.2, wire(cancel), *GCS) == []
    assert not loaded.busy
    assert_unchanged(loaded)
    assert upload(loaded, NEW, src=OTHER, t_s=2.0)[0] == R.MAV_MISSION_ACCEPTED


def test_same_station_restarting_the_upload_starts_over(loaded):
    loaded.handle(1.0, count(len(NEW)), *GCS)
    loaded.handle(1.1, item(NEW[0]), *GCS)
    result, _ = upload(loaded, sample_mission(1), t_s=1.2)
    assert result == R.MAV_MISSION_ACCEPTED
    assert loaded.store.items(MISSION) == tuple(sample_mission(1))


def test_stray_items_without_upload(proto):
    assert acks(proto.handle(0, item(NEW[1]), *GCS)) == [R.MAV_MISSION_ERROR]
    guided = make_item(0, 16, lat_deg=1, lon_deg=1, current=2)
    assert proto.handle(0, item(guided), *GCS) == []  # ArduPilot guided request: not ours


# --- timeouts ----------------------------------------------------------------------------------


def test_item_timeout_rerequests_then_cancels(loaded):
    loaded.handle(10.0, count(len(NEW)), *GCS)
    loaded.handle(10.1, item(NEW[0]), *GCS)
    assert loaded.tick(10.5) == []  # not yet
    rerequests = []
    t = 10.1
    for _ in range(3):
        t += 1.0
        out = loaded.tick(t)
        rerequests += [m.seq for m in of_type(out, "MISSION_REQUEST_INT")]
        assert acks(out) == []
    assert rerequests == [1, 1, 1]  # retries=3, always the expected item
    out = loaded.tick(t + 1.0)
    assert acks(out) == [R.MAV_MISSION_OPERATION_CANCELLED]
    assert not loaded.busy
    assert_unchanged(loaded)


def test_progress_resets_the_retry_budget(loaded):
    loaded.handle(0.0, count(len(NEW)), *GCS)
    t = 0.0
    for k in range(len(NEW)):
        for _ in range(3):  # use up all retries on every item, then deliver it
            t += 1.0
            assert acks(loaded.tick(t)) == []
        out = loaded.handle(t, item(NEW[k]), *GCS)
    assert acks(out) == [R.MAV_MISSION_ACCEPTED]


def test_overall_timeout_cancels_even_a_trickling_upload(loaded):
    loaded.handle(1.0, count(len(NEW)), *GCS)
    loaded.handle(1.5, item(NEW[0]), *GCS)
    t = 1.5
    while t < 30.0:  # duplicates keep the item timer alive but never finish
        t += 0.8
        assert acks(loaded.handle(t, item(NEW[0]), *GCS) + loaded.tick(t)) == []
    out = loaded.tick(31.01)  # overall_timeout_s = 30 after the COUNT at t = 1
    assert acks(out) == [R.MAV_MISSION_OPERATION_CANCELLED]
    assert_unchanged(loaded)


def test_download_timeout_frees_the_protocol(loaded):
    loaded.handle(0.0, R.MAVLink_mission_request_list_message(1, 1, MISSION), *GCS)
    assert loaded.busy
    assert acks(loaded.handle(1.0, count(2), *OTHER)) == [R.MAV_MISSION_DENIED]
    out = loaded.tick(0.0 + 1.0 * 4 + 0.1)  # item_timeout × (retries + 1)
    assert of_type(out, "STATUSTEXT") and not loaded.busy
    assert upload(loaded, NEW, src=OTHER, t_s=5.0)[0] == R.MAV_MISSION_ACCEPTED


def test_download_request_beyond_count_is_invalid_sequence(loaded):
    loaded.handle(0.0, R.MAVLink_mission_request_list_message(1, 1, MISSION), *GCS)
    out = loaded.handle(0.1, R.MAVLink_mission_request_int_message(1, 1, len(OLD), MISSION), *GCS)
    assert acks(out) == [R.MAV_MISSION_INVALID_SEQUENCE]
    assert loaded.busy


def test_final_ack_ends_the_download(loaded):
    _, _replies = download(loaded)
    assert not loaded.busy
    assert upload(loaded, NEW, src=OTHER)[0] == R.MAV_MISSION_ACCEPTED


# --- clear, current, addressing ----------------------------------------------------------------


def test_clear_all_per_type_and_all(loaded, store):
    upload(loaded, sample_fence())
    upload(loaded, sample_rally())
    out = loaded.handle(1, R.MAVLink_mission_clear_all_message(1, 1, FENCE), *GCS)
    assert (
        acks(out) == [R.MAV_MISSION_ACCEPTED]
        and of_type(out, "MISSION_ACK")[0].mission_type == FENCE
    )
    assert store.items(FENCE) == () and store.items(MISSION) == OLD
    out = loaded.handle(2, R.MAVLink_mission_clear_all_message(1, 1, 255), *GCS)
    assert acks(out) == [R.MAV_MISSION_ACCEPTED]
    assert all(MissionStore(store.directory).items(t) == () for t in (MISSION, FENCE, RALLY))
    out = loaded.handle(3, R.MAVLink_mission_clear_all_message(1, 1, 42), *GCS)
    assert acks(out) == [R.MAV_MISSION_UNSUPPORTED]


def test_clear_all_from_the_uploading_station_aborts_and_clears(loaded, store):
    loaded.handle(1.0, count(len(NEW)), *GCS)
    out = loaded.handle(1.1, R.MAVLink_mission_clear_all_message(1, 1, MISSION), *GCS)
    assert acks(out) == [R.MAV_MISSION_ACCEPTED] and not loaded.busy
    assert store.items(MISSION) == ()


def test_mission_current_reports_total_and_state(proto):
    mc = proto.mission_current_message()
    assert (mc.total, mc.mission_state) == (UINT16_MAX, R.MISSION_STATE_NO_MISSION)
    upload(proto, NEW)
    mc = wire(proto.mission_current_message())
    assert (mc.seq, mc.total, mc.mission_state) == (1, len(NEW) - 1, R.MISSION_STATE_NOT_STARTED)
    proto.mission_mode = 1
    proto.sequencer.start(0.0)
    mc = proto.mission_current_message()
    assert mc.mission_state == R.MISSION_STATE_ACTIVE and mc.mission_mode == 1


def test_mission_set_current(loaded):
    out = loaded.handle(1, R.MAVLink_mission_set_current_message(1, 1, 2), *GCS)
    assert [m.seq for m in of_type(out, "MISSION_CURRENT")] == [2]
    out = loaded.handle(1, R.MAVLink_mission_set_current_message(1, 1, 50), *GCS)
    assert [m.seq for m in of_type(out, "MISSION_CURRENT")] == [2]  # unchanged
    texts = of_type(out, "STATUSTEXT")
    assert texts and texts[0].severity == R.MAV_SEVERITY_ERROR and "out of range" in texts[0].text


def test_set_current_command(loaded):
    assert loaded.set_current(3, False, t_s=1.0) == R.MAV_RESULT_ACCEPTED
    out = loaded.tick(1.1)
    assert [m.seq for m in of_type(out, "MISSION_CURRENT")] == [3]
    assert loaded.set_current(len(OLD), False) == R.MAV_RESULT_FAILED
    assert loaded.set_current(-1, True) == R.MAV_RESULT_ACCEPTED  # reset counters only
    assert loaded.set_current(NAN, False) == R.MAV_RESULT_FAILED
    assert loaded.set_current(1.5, False) == R.MAV_RESULT_FAILED
    assert loaded.sequencer.current_seq == 3
    out = loaded.tick(1.2)
    assert of_type(out, "STATUSTEXT") and of_type(out, "MISSION_CURRENT")


def test_set_current_without_mission_fails(proto):
    assert proto.set_current(1, False) == R.MAV_RESULT_FAILED
    assert "no mission" in of_type(proto.tick(0), "STATUSTEXT")[0].text


def test_messages_for_another_vehicle_are_ignored(proto):
    assert proto.handle(0, R.MAVLink_mission_count_message(2, 1, 3, 0), *GCS) == []
    assert proto.handle(0, R.MAVLink_mission_count_message(1, 5, 3, 0), *GCS) == []
    assert not proto.busy
    # Broadcast (0) is accepted.
    assert of_type(proto.handle(0, R.MAVLink_mission_count_message(0, 0, 3, 0), *GCS),
                   "MISSION_REQUEST_INT")  # fmt: skip


def test_non_mission_messages_give_nothing(proto):
    assert proto.handle(0, R.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), *GCS) == []


def test_opaque_id_is_the_crc_of_the_stored_plan(loaded):
    assert loaded.opaque_id(MISSION) == mission_crc32(OLD) != 0
    upload(loaded, NEW)
    assert loaded.opaque_id(MISSION) == mission_crc32(NEW)
    assert loaded.opaque_id(FENCE) == 0


def test_item_reached_and_current_from_the_sequencer(loaded):
    loaded.sequencer.start(0.0)
    lat, lon = OLD[1].x / 1e7, OLD[1].y / 1e7
    _events, msgs = loaded.update_mission(1.0, lat, lon)
    assert [m.seq for m in of_type(msgs, "MISSION_ITEM_REACHED")] == [1]
    assert [m.seq for m in of_type(msgs, "MISSION_CURRENT")] == [2]


def test_new_mission_reloads_the_sequencer_and_calls_on_change(store):
    changed = []
    p = MissionProtocol(store, on_change=changed.append)
    upload(p, NEW)
    upload(p, sample_fence())
    p.handle(1, R.MAVLink_mission_clear_all_message(1, 1, 255), *GCS)
    assert changed == [MISSION, FENCE, MISSION, FENCE, RALLY]
    assert p.sequencer.state == R.MISSION_STATE_NO_MISSION


def test_long_reasons_are_chunked_statustext(loaded):
    bad = make_item(2, R.MAV_CMD_NAV_TAKEOFF, lat_deg=1, lon_deg=1)
    loaded.handle(1.0, count(len(NEW)), *GCS)
    loaded.handle(1.1, item(NEW[0]), *GCS)
    loaded.handle(1.2, item(NEW[1]), *GCS)
    texts = [wire(m) for m in of_type(loaded.handle(1.3, item(bad), *GCS), "STATUSTEXT")]
    assert len(texts) > 1 and len({m.id for m in texts}) == 1 and texts[0].id != 0
    assert [m.chunk_seq for m in texts] == list(range(len(texts)))
    joined = "".join(m.text for m in texts)
    assert "NAV_TAKEOFF" in joined and "16 (NAV_WAYPOINT)" in joined


@pytest.mark.parametrize(
    ("kw", "phrase"),
    [({"item_timeout_s": 0.0}, "item_timeout_s"), ({"overall_timeout_s": NAN}, "overall"),
     ({"retries": -1}, "retries"), ({"capacity": {5: 3}}, "capacity"),
     ({"capacity": {0: -3}}, "capacity"), ({"our_sysid": 0}, "our_sysid")],
)  # fmt: skip
def test_bad_constructor_arguments_are_named(store, kw, phrase):
    with pytest.raises(ValueError, match=phrase):
        MissionProtocol(store, **kw)


# --- seq 0: home, or MAVSDK's first waypoint ---------------------------------------------------


def mavsdk_mission(n: int = 3, lat0: float = 47.3977, lon0: float = 8.5456, frame: int = 3):
    """What MAVSDK's Mission plugin uploads (mission_impl.cpp): its first waypoint at seq 0 in
    a relative-altitude frame (GLOBAL_RELATIVE_ALT from MAVSDK 4, GLOBAL_RELATIVE_ALT_INT
    before) with current = 1, each followed by its DO_CHANGE_SPEED; no home."""
    items = []
    for k in range(n):
        items.append(make_item(len(items), R.MAV_CMD_NAV_WAYPOINT, lat_deg=lat0 + 0.00045 * (k + 1),
                               lon_deg=lon0, params=(0.0, 5.0, 0.0, NAN), frame=frame,
                               current=int(k == 0)))
        items.append(make_item(len(items), R.MAV_CMD_DO_CHANGE_SPEED, params=(1.0, 2.0, -1.0, 0.0)))
    return items


@pytest.mark.parametrize("frame", [3, 6])
def test_mavsdks_first_waypoint_at_seq0_is_sailed_and_said_so(proto, store, frame):
    plan = mavsdk_mission(3, frame=frame)
    result, replies = upload(proto, plan)
    assert result == R.MAV_MISSION_ACCEPTED
    assert download(proto)[0] == plan  # stored as sent
    text = "".join(m.text for m in of_type(replies, "STATUSTEXT"))  # chunks
    assert "seq 0 is a waypoint" in text and "sailed as item 0" in text, text
    mc = wire(proto.mission_current_message())
    assert (mc.seq, mc.total) == (0, len(plan))  # nothing is home: all six items count
    assert proto.sequencer.first_seq == 0 and proto.sequencer.home is None
    proto.sequencer.start(0.0)
    _events, msgs = proto.update_mission(1.0, plan[0].x / 1e7, plan[0].y / 1e7)
    assert [m.seq for m in of_type(msgs, "MISSION_ITEM_REACHED")] == [0]
    # ...and the DO_JUMP to it, which a plan with a home could not have, is accepted
    jump = make_item(len(plan), R.MAV_CMD_DO_JUMP, params=(0.0, 1.0))
    assert upload(proto, [*plan, jump])[0] == R.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("frame", [0, 5])  # QGC's, Mission Planner's, MAVSDK MissionRaw's home
def test_a_home_in_an_absolute_frame_stays_home(proto, frame):
    plan = [make_item(0, R.MAV_CMD_NAV_WAYPOINT, lat_deg=47.3977, lon_deg=8.5456, frame=frame,
                      current=1), *mavsdk_mission(2)[1:]]
    plan = [it.replace(seq=i) for i, it in enumerate(plan)]
    result, replies = upload(proto, plan)
    assert result == R.MAV_MISSION_ACCEPTED
    assert not of_type(replies, "STATUSTEXT")
    assert proto.sequencer.first_seq == 1 and proto.sequencer.total == len(plan) - 1
    assert proto.sequencer.home == (47.3977, 8.5456)
    jump_home = make_item(len(plan), R.MAV_CMD_DO_JUMP, params=(0.0, 1.0))
    assert upload(proto, [*plan, jump_home])[0] == R.MAV_MISSION_INVALID_PARAM1


def test_px4_convention_needs_no_announcement(tmp_path):
    p = MissionProtocol(MissionStore(tmp_path / "px4", home_seq0=False))
    result, replies = upload(p, mavsdk_mission(2))
    assert result == R.MAV_MISSION_ACCEPTED and not of_type(replies, "STATUSTEXT")
    assert p.sequencer.first_seq == 0
