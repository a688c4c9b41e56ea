"""Shared helpers for the mission tests: sample plans and a scripted ground station."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from mission.items import MissionItem, item_to_message, make_item

GCS = (255, 190)  # QGroundControl's usual sysid/compid
OTHER = (254, 1)  # a second station
MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
RALLY = mavlink2.MAV_MISSION_TYPE_RALLY

_MAV = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
_MAV.robust_parsing = False


def wire(msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    """Pack ``msg`` as MAVLink 2 and decode it again (what a real link does to it)."""
    buf = msg.pack(_MAV)
    out = _MAV.decode(bytearray(buf))
    assert out is not None
    return out


def sample_mission(n_wp: int = 3, lat0: float = 47.3977, lon0: float = 8.5456) -> list[MissionItem]:
    """Home + ``n_wp`` waypoints ~50 m apart + DO_CHANGE_SPEED + DO_JUMP + RTL."""
    items = [make_item(0, mavlink2.MAV_CMD_NAV_WAYPOINT, lat_deg=lat0, lon_deg=lon0, frame=0)]
    for k in range(n_wp):
        items.append(
            make_item(
                len(items),
                mavlink2.MAV_CMD_NAV_WAYPOINT,
                lat_deg=lat0 + 0.00045 * (k + 1),
                lon_deg=lon0 + 0.0001 * k,
                params=(0.0, 2.0, 0.0, float("nan")),
            )
        )
    items.append(make_item(len(items), mavlink2.MAV_CMD_DO_CHANGE_SPEED, params=(1.0, 1.5, -1.0)))
    items.append(make_item(len(items), mavlink2.MAV_CMD_DO_JUMP, params=(1.0, 1.0)))
    items.append(make_item(len(items), mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    return items


def sample_fence() -> list[MissionItem]:
    """A 4-vertex inclusion polygon and an exclusion circle."""
    corners = [(47.39, 8.54), (47.40, 8.54), (47.40, 8.55), (47.39, 8.55)]
    items = [
        make_item(
            i,
            mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            lat_deg=la,
            lon_deg=lo,
            params=(4.0, 0.0),
            frame=mavlink2.MAV_FRAME_GLOBAL,
            mission_type=FENCE,
        )
        for i, (la, lo) in enumerate(corners)
    ]
    items.append(
        make_item(
            4,
            mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            lat_deg=47.395,
            lon_deg=8.545,
            params=(25.0,),
            frame=mavlink2.MAV_FRAME_GLOBAL,
            mission_type=FENCE,
        )
    )
    return items


def sample_rally() -> list[MissionItem]:
    return [
        make_item(
            i,
            mavlink2.MAV_CMD_NAV_RALLY_POINT,
            lat_deg=47.39 + 0.001 * i,
            lon_deg=8.54,
            z_m=10.0,
            mission_type=RALLY,
        )
        for i in range(2)
    ]


def of_type(msgs, mtype: str) -> list:
    return [m for m in msgs if m.get_type() == mtype]


def acks(msgs) -> list[int]:
    return [m.type for m in of_type(msgs, "MISSION_ACK")]


def upload(proto, items, src=GCS, t_s: float = 0.0, *, legacy: bool = False, mission_type=None):
    """Upload ``items`` like a well-behaved ground station; return (final ack type, all replies).

    Every reply passes through :func:`wire` (so malformed messages fail here)."""
    mtype = items[0].mission_type if items else (mission_type or MISSION)
    out = [
        wire(m)
        for m in proto.handle(
            t_s, mavlink2.MAVLink_mission_count_message(1, 1, len(items), mtype), *src
        )
    ]
    replies = list(out)
    for _ in range(10 * len(items) + 10):
        a = acks(out)
        if a:
            return a[-1], replies
        reqs = of_type(out, "MISSION_REQUEST_INT")
        assert reqs, f"no request and no ack in {out}"
        req = reqs[-1]
        assert (req.target_system, req.target_component) == src
        t_s += 0.01
        msg = item_to_message(items[req.seq], 1, 1, legacy=legacy)
        out = [wire(m) for m in proto.handle(t_s, wire(msg), *src)]
        replies += out
    raise AssertionError("upload did not finish")


def download(proto, mission_type=MISSION, src=GCS, t_s: float = 0.0, *, legacy: bool = False):
    """Download a plan like a ground station; return the items (as MissionItem) and replies."""
    from mission.items import item_from_message

    out = [
        wire(m)
        for m in proto.handle(
            t_s, mavlink2.MAVLink_mission_request_list_message(1, 1, mission_type), *src
        )
    ]
    counts = of_type(out, "MISSION_COUNT")
    assert len(counts) == 1, out
    c = counts[0]
    assert (c.target_system, c.target_component) == src and c.mission_type == mission_type
    items = []
    replies = list(out)
    for seq in range(c.count):
        req_cls = (
            mavlink2.MAVLink_mission_request_message
            if legacy
            else mavlink2.MAVLink_mission_request_int_message
        )
        out = [wire(m) for m in proto.handle(t_s, req_cls(1, 1, seq, mission_type), *src)]
        replies += out
        got = of_type(out, "MISSION_ITEM" if legacy else "MISSION_ITEM_INT")
        assert len(got) == 1, out
        assert (got[0].target_system, got[0].target_component) == src
        items.append(item_from_message(got[0]))
    if c.count:
        replies += proto.handle(
            t_s, mavlink2.MAVLink_mission_ack_message(1, 1, 0, mission_type), *src
        )
    return items, replies
