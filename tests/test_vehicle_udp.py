"""The vehicle over a real UDP socket on 127.0.0.1, driven by pymavlink as a ground station.

The vehicle (``autopilot.main.VehicleRunner`` with the in-process SITL plant as its hardware,
``sitl.inprocess.make_runner --direct``: ground truth, no bus; calm water) runs in a
thread on a ``udpin:127.0.0.1:0`` link; each test talks to it with ``mavutil`` from station
255/190 and checks the replies and the vehicle's state (stored mission, mode, arming, params).
Timeouts only bound how long a test waits; no wall-clock figure is asserted.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mav_all

from autopilot.main import VehicleRunner, build_parser
from mission.geo import GeoOrigin
from sitl.inprocess import build_launcher_parser, make_runner

M = mav_all
GCS_SYS, GCS_COMP = 255, 190
LAT0, LON0 = 31.2, 120.2  # the config's home
WAIT_S = 5.0  # upper bound on any single wait (the shared CI machine can be slow)


# =============================================================================== harness
class VehicleThread:
    """A VehicleRunner in a background thread; ``port`` is its udpin port."""

    def __init__(self, tmp: Path, *extra: str, sitl: bool = True) -> None:
        args = ["--mavlink", "udpin:127.0.0.1:0", "--state-dir", str(tmp / "state")]
        self.logs: list[str] = []
        if sitl:
            self.args = build_launcher_parser().parse_args([*args, "--calm", "--direct",
                                                            *extra])
            self.runner = make_runner(self.args, log=self.logs.append)
        else:
            self.args = build_parser().parse_args(args + list(extra))
            self.runner = VehicleRunner(self.args, log=self.logs.append)
        link = next(iter(self.runner.links.links.values()))
        self.port = link.local_address[1]
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.runner.run, args=(self.stop.is_set,),
                                       daemon=True)
        self.thread.start()

    @property
    def vehicle(self):
        return self.runner.vehicle

    def wait_param(self, name: str, value: float, timeout: float = 10.0) -> bool:
        return wait_for(lambda: self.runner.param_table.get(name) == pytest.approx(value),
                        timeout)

    def wait_armed(self, armed: bool = True, timeout: float = 10.0) -> bool:
        return wait_for(lambda: self.vehicle.armed == armed, timeout)

    def wait_mode(self, mode: int, timeout: float = 10.0) -> bool:
        return wait_for(lambda: int(self.vehicle.mode) == mode, timeout)

    def stored(self, mission_type: int = 0):
        return self.runner.mission.store.items(mission_type)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        assert not self.thread.is_alive(), "vehicle thread did not stop"


class Station:
    """A pymavlink ground station on udpout to the vehicle."""

    def __init__(self, port: int, sysid: int = GCS_SYS, compid: int = GCS_COMP) -> None:
        self.c = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid
        )
        # MAVLink 2 for this connection only. (Setting MAVLINK20 in the environment, or letting
        # mavutil auto-switch on our first v2 packet, would switch pymavlink's global dialect for
        # every other test in the process.)
        self.c.mav = mav_all.MAVLink(self.c, srcSystem=sysid, srcComponent=compid)
        self.c.mav.robust_parsing = True
        self.c.WIRE_PROTOCOL_VERSION = "2.0"
        self.sysid, self.compid = sysid, compid
        self.heartbeat()
        # Any packet from the vehicle proves the link (the 10 Hz ATTITUDE comes first; without
        # a position only the 1 Hz HEARTBEAT/SYS_STATUS do).
        assert self.wait_any() is not None, "nothing from the vehicle"

    @property
    def mav(self):
        return self.c.mav

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def wait(self, kind: str | list[str], cond=None, timeout: float = WAIT_S):
        """Next message of ``kind`` (satisfying ``cond``) from the vehicle, or None."""
        kinds = [kind] if isinstance(kind, str) else kind
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.c.recv_match(type=kinds, blocking=True, timeout=0.2)
            if m is None or m.get_srcSystem() != 1:
                continue
            if cond is None or cond(m):
                return m
        return None

    def wait_any(self, timeout: float = WAIT_S):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.c.recv_match(blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == 1:
                return m
        return None

    def drain(self, seconds: float = 0.05) -> list:
        out = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m = self.c.recv_match(blocking=True, timeout=0.02)
            if m is not None:
                out.append(m)
        return out

    def command(self, cmd: int, *params: float, timeout: float = WAIT_S):
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd and self._mine(m), timeout)

    def _mine(self, m) -> bool:
        # Replies go to every peer of the link; keep the ones addressed to this station.
        return m.target_system in (0, self.sysid)

    def command_int(self, cmd: int, frame: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0):
        self.mav.command_int_send(1, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z)
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd and self._mine(m))

    def statustexts(self, seconds: float = 0.3) -> list[str]:
        return texts_of(self.drain(seconds))

    def close(self) -> None:
        self.c.close()


def texts_of(msgs: list) -> list[str]:
    """STATUSTEXT texts, MAVLink 2 chunks (same non-zero id) joined in chunk order."""
    out: list[str] = []
    chunks: dict[int, list] = {}
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id == 0:
            out.append(m.text)
        else:
            chunks.setdefault(m.id, []).append(m)
    for parts in chunks.values():
        out.append("".join(p.text for p in sorted(parts, key=lambda p: p.chunk_seq)))
    return out


def item(seq: int, lat: float, lon: float, cmd: int = M.MAV_CMD_NAV_WAYPOINT, frame: int = 6,
         p1=0.0, p2=0.0, p3=0.0, p4=0.0, current: int = 0, mission_type: int = 0):
    return M.MAVLink_mission_item_int_message(
        1, 1, seq, frame, cmd, current, 1, p1, p2, p3, p4, round(lat * 1e7),
        round(lon * 1e7), 0.0, mission_type,
    )


def square_mission(n: int = 4, size_m: float = 60.0) -> list:
    """Home at seq 0, then ``n`` waypoints on a square north-east of home (the one local frame).
    Home in GLOBAL_INT, an absolute frame, as stations write it (in a relative-altitude frame
    seq 0 would be a first waypoint: mission.items.plan_home_seq0)."""
    frame = GeoOrigin(LAT0, LON0)
    corners = [(size_m, 0.0), (size_m, size_m), (0.0, size_m), (0.0, 0.0)]
    items = [item(0, LAT0, LON0, frame=M.MAV_FRAME_GLOBAL_INT, current=1)]
    for i in range(n):
        items.append(item(i + 1, *frame.to_geodetic(*corners[i % 4])))
    return items


def upload(st: Station, items: list, mission_type: int = 0, timeout: float = WAIT_S):
    """Full upload; returns the final MISSION_ACK (or None)."""
    st.mav.mission_count_send(1, 1, len(items), mission_type)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = st.wait(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], timeout=1.0)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return m
        it = items[m.seq]
        st.mav.send(it)
    return None


def download(st: Station, mission_type: int = 0) -> list | None:
    st.mav.mission_request_list_send(1, 1, mission_type)
    cnt = st.wait("MISSION_COUNT")
    if cnt is None:
        return None
    out = []
    for seq in range(cnt.count):
        st.mav.mission_request_int_send(1, 1, seq, mission_type)
        m = st.wait("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s)
        if m is None:
            return None
        out.append(m)
    st.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, mission_type)
    return out


@pytest.fixture()
def veh(tmp_path):
    v = VehicleThread(tmp_path)
    yield v
    v.close()


@pytest.fixture()
def gcs(veh):
    st = Station(veh.port)
    yield st
    st.close()


def read_tlog(path: Path) -> list:
    """Decode a .tlog record by record (8-byte big-endian µs + one MAVLink 2 packet) without
    mavutil, whose auto-detection would switch pymavlink's global dialect."""
    data = path.read_bytes()
    dec = mav_all.MAVLink(None)
    out, i = [], 0
    while i < len(data):
        assert i + 8 + 10 <= len(data), f"truncated record at byte {i}"
        t_us = int.from_bytes(data[i : i + 8], "big")
        pkt_start = i + 8
        assert data[pkt_start] == 0xFD, f"record at byte {i} is not MAVLink 2"
        n = 12 + data[pkt_start + 1] + (13 if data[pkt_start + 2] & 1 else 0)
        out.append((t_us, dec.decode(bytearray(data[pkt_start : pkt_start + n]))))
        i = pkt_start + n
    return out


def wait_for(pred, timeout: float = WAIT_S) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


# =============================================================================== heartbeat
def test_heartbeat_identity_and_mode(gcs):
    hb = gcs.wait("HEARTBEAT")
    assert hb.type == M.MAV_TYPE_SURFACE_BOAT
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.custom_mode == 4  # HOLD
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_STANDBY
    # The MAVLink 2 packet really is v2 (pymavlink's parser sees the 0xFD magic).
    assert hb.get_msgbuf()[0] == 0xFD
    # pymavlink names our custom mode like it names ArduPilot Rover's.
    assert mavutil.mode_string_v10(hb) == "HOLD"


def test_telemetry_streams_arrive(gcs):
    want = {"SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE",
            "VFR_HUD", "NAV_CONTROLLER_OUTPUT", "SERVO_OUTPUT_RAW", "MISSION_CURRENT"}
    seen: dict[str, object] = {}
    end = time.monotonic() + WAIT_S
    while time.monotonic() < end and not want <= set(seen):
        m = gcs.c.recv_match(blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1:
            seen[m.get_type()] = m
    assert want <= set(seen), f"missing {want - set(seen)}"
    gp = seen["GLOBAL_POSITION_INT"]
    assert gp.lat == pytest.approx(LAT0 * 1e7, abs=20) and gp.lon == pytest.approx(LON0 * 1e7,
                                                                                    abs=20)
    ss = seen["SYS_STATUS"]
    gps = M.MAV_SYS_STATUS_SENSOR_GPS
    assert ss.onboard_control_sensors_present & gps and ss.onboard_control_sensors_health & gps
    assert seen["GPS_RAW_INT"].fix_type == M.GPS_FIX_TYPE_3D_FIX
    assert seen["SERVO_OUTPUT_RAW"].servo1_raw == 1500  # disarmed: zero thrust


# =============================================================================== missions
def test_upload_download_clear_roundtrip(veh, gcs):
    items = square_mission(4)
    ack = upload(gcs, items)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    stored = veh.stored()
    assert len(stored) == 5
    assert [(s.x, s.y) for s in stored] == [(i.x, i.y) for i in items]
    down = download(gcs)
    assert down is not None and [(d.seq, d.x, d.y, d.command) for d in down] == [
        (i.seq, i.x, i.y, i.command) for i in items
    ]
    gcs.mav.mission_clear_all_send(1, 1, 0)
    ack = gcs.wait("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert veh.stored() == ()


def test_set_current_by_message_and_command(veh, gcs):
    assert upload(gcs, square_mission(4)).type == M.MAV_MISSION_ACCEPTED
    gcs.mav.mission_set_current_send(1, 1, 3)
    mc = gcs.wait("MISSION_CURRENT", lambda m: m.seq == 3)
    assert mc is not None and mc.total == 4
    ack = gcs.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 2, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait("MISSION_CURRENT", lambda m: m.seq == 2) is not None
    ack = gcs.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 9, 0)
    assert ack.result == M.MAV_RESULT_FAILED
    assert veh.runner.mission.sequencer.current_seq == 2


def _expect_rejected_upload(veh, gcs, items, result, *, stored_before):
    gcs.mav.mission_count_send(1, 1, len(items), 0)
    end = time.monotonic() + WAIT_S
    ack = None
    while time.monotonic() < end:
        m = gcs.wait(["MISSION_REQUEST_INT", "MISSION_ACK"], timeout=1.0)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            ack = m
            break
        gcs.mav.send(items[m.seq])
    assert ack is not None and ack.type == result, (
        f"expected {M.enums['MAV_MISSION_RESULT'][result].name}, got "
        f"{None if ack is None else M.enums['MAV_MISSION_RESULT'][ack.type].name}"
    )
    assert veh.stored() == stored_before


@pytest.mark.parametrize(
    ("name", "bad", "result"),
    [
        ("unsupported command", lambda: item(2, LAT0, LON0, cmd=M.MAV_CMD_NAV_TAKEOFF),
         M.MAV_MISSION_UNSUPPORTED),
        ("bad frame", lambda: item(2, LAT0, LON0, frame=M.MAV_FRAME_LOCAL_NED),
         M.MAV_MISSION_UNSUPPORTED_FRAME),
        ("bad latitude", lambda: item(2, 91.0, LON0), M.MAV_MISSION_INVALID_PARAM5_X),
        ("bad longitude", lambda: item(2, LAT0, 181.0), M.MAV_MISSION_INVALID_PARAM6_Y),
        ("NaN hold time", lambda: item(2, LAT0, LON0, p1=float("nan")),
         M.MAV_MISSION_INVALID_PARAM1),
        ("infinite radius", lambda: item(2, LAT0, LON0, p2=float("inf")),
         M.MAV_MISSION_INVALID_PARAM2),
        ("DO_JUMP to missing item", lambda: item(2, 0, 0, cmd=M.MAV_CMD_DO_JUMP, frame=2,
                                                 p1=40, p2=1), M.MAV_MISSION_INVALID_PARAM1),
    ],
)
def test_bad_items_rejected_and_mission_kept(veh, gcs, name, bad, result):
    assert upload(gcs, square_mission(2)).type == M.MAV_MISSION_ACCEPTED
    before = veh.stored()
    items = square_mission(3)
    items[2] = bad()
    _expect_rejected_upload(veh, gcs, items, result, stored_before=before)
    texts = gcs.statustexts()
    assert texts, f"{name}: no STATUSTEXT explaining the rejection"


def test_out_of_order_item_rerequested_then_completes(veh, gcs):
    items = square_mission(3)
    gcs.mav.mission_count_send(1, 1, len(items), 0)
    req = gcs.wait("MISSION_REQUEST_INT")
    assert req.seq == 0
    gcs.mav.send(items[2])  # skip ahead
    ack = gcs.wait("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    again = gcs.wait("MISSION_REQUEST_INT")
    assert again.seq == 0
    assert veh.stored() == ()
    # The transfer is still open: finish it in order.
    gcs.mav.send(items[0])
    for _ in range(len(items) - 1):
        r = gcs.wait("MISSION_REQUEST_INT")
        gcs.mav.send(items[r.seq])
    assert gcs.wait("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert len(veh.stored()) == 4


def test_over_capacity_no_space(veh, gcs):
    assert upload(gcs, square_mission(2)).type == M.MAV_MISSION_ACCEPTED
    before = veh.stored()
    cap = veh.runner.cfg.vehicle.mission_capacity
    gcs.mav.mission_count_send(1, 1, cap + 2, 0)
    ack = gcs.wait("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_NO_SPACE
    assert veh.stored() == before


def test_second_station_mid_transfer_denied(veh, gcs):
    assert upload(gcs, square_mission(2)).type == M.MAV_MISSION_ACCEPTED
    before = veh.stored()
    other = Station(veh.port, sysid=254, compid=190)
    try:
        items = square_mission(3)
        gcs.mav.mission_count_send(1, 1, len(items), 0)
        assert gcs.wait("MISSION_REQUEST_INT").seq == 0
        other.mav.mission_count_send(1, 1, 2, 0)
        ack = other.wait("MISSION_ACK", lambda m: m.target_system == 254)
        assert ack is not None and ack.type == M.MAV_MISSION_DENIED
        assert veh.stored() == before
        # The first station's upload carries on and succeeds.
        gcs.mav.send(items[0])
        for _ in range(len(items) - 1):
            r = gcs.wait("MISSION_REQUEST_INT")
            gcs.mav.send(items[r.seq])
        assert gcs.wait("MISSION_ACK", lambda m: m.target_system == GCS_SYS).type == 0
        assert len(veh.stored()) == 4
    finally:
        other.close()


# =============================================================================== parameters
def test_param_list_read_set(veh, gcs):
    gcs.mav.param_request_list_send(1, 1)
    got = {}
    end = time.monotonic() + WAIT_S
    count = None
    while time.monotonic() < end and (count is None or len(got) < count):
        m = gcs.wait("PARAM_VALUE", timeout=1.0)
        if m is None:
            continue
        count = m.param_count
        got[m.param_index] = m
    reg = veh.runner.param_table.registry
    assert count == len(reg) and sorted(got) == list(range(count))
    assert {m.param_id for m in got.values()} == {s.name for s in reg}
    wp = next(m for m in got.values() if m.param_id == "WP_SPEED")
    assert wp.param_type == M.MAV_PARAM_TYPE_REAL32 and wp.param_value == pytest.approx(2.0)
    fs = next(m for m in got.values() if m.param_id == "FS_GCS_ENABLE")
    assert fs.param_type == M.MAV_PARAM_TYPE_INT32 and fs.param_value == 1.0

    gcs.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
    m = gcs.wait("PARAM_VALUE", lambda m: m.param_id == "WP_RADIUS")
    assert m.param_value == pytest.approx(5.0)
    gcs.mav.param_request_read_send(1, 1, b"", reg.index_of("HDG_KP"))
    m = gcs.wait("PARAM_VALUE", lambda m: m.param_id == "HDG_KP")
    assert m.param_index == reg.index_of("HDG_KP")

    gcs.mav.param_set_send(1, 1, b"WP_SPEED", 2.5, M.MAV_PARAM_TYPE_REAL32)
    m = gcs.wait("PARAM_VALUE", lambda m: m.param_id == "WP_SPEED")
    assert m.param_value == pytest.approx(2.5)
    assert veh.runner.cfg.vehicle.navigation.cruise_speed_m_s == pytest.approx(2.5)
    assert "WP_SPEED" in (veh.runner.state_dir / "params.json").read_text()


@pytest.mark.parametrize(
    ("name", "value", "ptype", "phrase"),
    [
        ("WP_SPEED", 99.0, M.MAV_PARAM_TYPE_REAL32, "outside"),
        ("WP_SPEED", float("nan"), M.MAV_PARAM_TYPE_REAL32, "finite"),
        ("WP_SPEED", 2.0, M.MAV_PARAM_TYPE_INT32, "REAL32"),
        ("FS_GCS_ACTION", 0.5, M.MAV_PARAM_TYPE_INT32, "integer"),
        ("WP_SPEED", 5.5, M.MAV_PARAM_TYPE_REAL32, "max_speed"),  # > WP_SPEED_MAX? no: ≤ 6
        ("NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32, "unknown"),
    ],
)
def test_param_set_rejected(veh, gcs, name, value, ptype, phrase):
    if phrase == "max_speed":
        # Cross-field rule: cruise may not exceed max; lower the max first, then try.
        gcs.mav.param_set_send(1, 1, b"WP_SPEED_MAX", 4.0, M.MAV_PARAM_TYPE_REAL32)
        assert gcs.wait("PARAM_VALUE", lambda m: m.param_id == "WP_SPEED_MAX").param_value == 4.0
    before = veh.runner.cfg
    gcs.mav.param_set_send(1, 1, name.encode(), value, ptype)
    msgs = gcs.drain(0.6)
    texts = texts_of(msgs)
    assert any("PARAM_SET refused" in t and phrase in t for t in texts), texts
    values = [m for m in msgs if m.get_type() == "PARAM_VALUE"]
    if name != "NO_SUCH_PARAM":
        assert values and values[-1].param_value == pytest.approx(
            veh.runner.param_table.get(name)
        )
    assert veh.runner.cfg == before


# =============================================================================== arming, modes
def test_arm_disarm_and_mode_changes(veh, gcs):
    ack = gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert veh.vehicle.armed
    hb = gcs.wait("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None and hb.system_status == M.MAV_STATE_ACTIVE
    for mode, num in (("GUIDED", 15), ("LOITER", 5), ("RTL", 11), ("MANUAL", 0), ("HOLD", 4)):
        gcs.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, num)
        assert gcs.wait("HEARTBEAT", lambda m, n=num: m.custom_mode == n) is not None, mode
    ack = gcs.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5)
    assert ack.result == M.MAV_RESULT_ACCEPTED and veh.vehicle.mode == 5
    ack = gcs.command(M.MAV_CMD_DO_SET_STANDARD_MODE, M.MAV_STANDARD_MODE_SAFE_RECOVERY)
    assert ack.result == M.MAV_RESULT_ACCEPTED and veh.vehicle.mode == 11
    ack = gcs.command(M.MAV_CMD_DO_SET_STANDARD_MODE, M.MAV_STANDARD_MODE_TAKEOFF)
    assert ack.result == M.MAV_RESULT_DENIED and veh.vehicle.mode == 11
    ack = gcs.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99)
    assert ack.result == M.MAV_RESULT_DENIED and veh.vehicle.mode == 11
    ack = gcs.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    ack = gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED and not veh.vehicle.armed


def test_auto_refused_without_mission(veh, gcs):
    ack = gcs.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
    assert ack.result == M.MAV_RESULT_DENIED
    assert any("AUTO" in t and "mission" in t for t in gcs.statustexts())
    assert veh.vehicle.mode == 4
    ack = gcs.command(M.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == M.MAV_RESULT_DENIED


def test_arm_refused_in_auto_when_mission_cleared(veh, gcs):
    assert upload(gcs, square_mission(2)).type == M.MAV_MISSION_ACCEPTED
    ack = gcs.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    gcs.mav.mission_clear_all_send(1, 1, 0)
    assert gcs.wait("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    gcs.drain(0.2)
    ack = gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_FAILED
    assert any("Arm" in t and "mission" in t for t in gcs.statustexts())
    assert not veh.vehicle.armed


def test_arm_refused_without_position(tmp_path):
    v = VehicleThread(tmp_path, sitl=False)
    st = Station(v.port)
    try:
        ack = st.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_FAILED
        assert any("position" in t for t in st.statustexts())
        assert not v.vehicle.armed
        ack = st.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)  # forced
        assert ack.result == M.MAV_RESULT_ACCEPTED and v.vehicle.armed
        ack = st.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 3)
        assert ack.result == M.MAV_RESULT_DENIED
    finally:
        st.close()
        v.close()


def test_mission_start_drives_the_boat(veh, gcs):
    assert upload(gcs, square_mission(4, size_m=80.0)).type == M.MAV_MISSION_ACCEPTED
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    ack = gcs.command(M.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert veh.vehicle.mode == 10
    mc = gcs.wait("MISSION_CURRENT", lambda m: m.mission_state == M.MISSION_STATE_ACTIVE)
    assert mc is not None and mc.seq == 1
    # The boat gets under way towards waypoint 1 (north): thrust ahead, then northward speed.
    servo = gcs.wait("SERVO_OUTPUT_RAW", lambda m: m.servo1_raw > 1520 and m.servo2_raw > 1520)
    assert servo is not None
    lp = gcs.wait("LOCAL_POSITION_NED", lambda m: m.vx > 0.2, timeout=10)
    assert lp is not None
    nco = gcs.wait("NAV_CONTROLLER_OUTPUT")
    assert 40 < nco.wp_dist <= 81


# =============================================================================== commands
def test_message_interval_and_request_message(veh, gcs):
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 50_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert veh.vehicle.streams.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) == pytest.approx(0.05)
    ack = gcs.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    mi = gcs.wait("MESSAGE_INTERVAL", lambda m: m.message_id == M.MAVLINK_MSG_ID_ATTITUDE)
    assert mi.interval_us == 50_000
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert veh.vehicle.streams.interval_s(M.MAVLINK_MSG_ID_ATTITUDE) is None
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HIL_STATE, 100_000)
    assert ack.result == M.MAV_RESULT_DENIED

    ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    av = gcs.wait("AUTOPILOT_VERSION")
    for bit in ("MISSION_INT", "COMMAND_INT", "MAVLINK2", "PARAM_FLOAT", "MISSION_FENCE",
                "MISSION_RALLY"):
        assert av.capabilities & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    for bit in ("SET_ATTITUDE_TARGET", "FTP", "TERRAIN", "PARAM_ENCODE_BYTEWISE"):
        assert not av.capabilities & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hp = gcs.wait("HOME_POSITION")
    assert hp.latitude == pytest.approx(LAT0 * 1e7, abs=20)
    ack = gcs.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)  # legacy request
    assert ack.result == M.MAV_RESULT_ACCEPTED and gcs.wait("AUTOPILOT_VERSION") is not None
    # AVAILABLE_MODES (development.xml): decode with the all dialect.
    ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    dec = mav_all.MAVLink(None)
    modes = {}
    for m in gcs.drain(0.5):
        buf = m.get_msgbuf()
        if buf is not None and len(buf) > 9 and buf[7] | buf[8] << 8 | buf[9] << 16 == 435:
            am = dec.decode(bytearray(buf))
            modes[am.mode_name] = (am.custom_mode, am.standard_mode)
    assert modes == {"MANUAL": (0, 0), "HOLD": (4, 0), "LOITER": (5, 1), "AUTO": (10, 6),
                     "RTL": (11, 5), "GUIDED": (15, 0)}
    ack = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HIL_STATE)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED


def test_unknown_command_and_nan_params(veh, gcs):
    ack = gcs.command(M.MAV_CMD_DO_SET_SERVO, 1, 1500)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED
    ack = gcs.command(31999)  # not a MAV_CMD at all
    assert ack.result == M.MAV_RESULT_UNSUPPORTED
    nan = float("nan")
    ack = gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, nan, 2.5, nan, nan, nan, nan, nan)
    assert ack.result == M.MAV_RESULT_ACCEPTED and veh.vehicle.speed_m_s == 2.5
    ack = gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 50.0)
    assert ack.result == M.MAV_RESULT_DENIED and veh.vehicle.speed_m_s == 2.5
    ack = gcs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, -2.0)  # back to the cruise speed
    assert ack.result == M.MAV_RESULT_ACCEPTED and veh.vehicle.speed_m_s == 2.0


def test_set_home_long_and_int(veh, gcs):
    ack = gcs.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, LAT0 + 0.001, LON0 + 0.002, 3.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hp = gcs.wait("HOME_POSITION", lambda m: m.latitude != int(LAT0 * 1e7))
    assert hp.latitude == pytest.approx((LAT0 + 0.001) * 1e7, abs=2)
    x, y = hp.x, hp.y
    assert x == pytest.approx(110.9, abs=0.5) and y == pytest.approx(190.6, abs=0.5)
    ack = gcs.command_int(M.MAV_CMD_DO_SET_HOME, M.MAV_FRAME_GLOBAL_INT, 0, x=int(31.25e7),
                          y=int(120.25e7))
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert veh.vehicle.home.lat_deg == pytest.approx(31.25)
    ack = gcs.command(M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 95.0, LON0, 0)
    assert ack.result == M.MAV_RESULT_DENIED
    assert veh.vehicle.home.lat_deg == pytest.approx(31.25)
    ack = gcs.command(M.MAV_CMD_DO_SET_HOME, 1)  # use the current position
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert veh.vehicle.home.lat_deg == pytest.approx(LAT0, abs=1e-6)


# =============================================================================== tlog
def test_tlog_readable_by_mavlogdump(tmp_path):
    tlog = tmp_path / "flight.tlog"
    v = VehicleThread(tmp_path, "--tlog", str(tlog))
    st = Station(v.port)
    try:
        st.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        st.drain(0.3)
    finally:
        st.close()
        v.close()
    assert v.runner.links.tlog.closed
    dump = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run(
        [sys.executable, str(dump), "--types", "HEARTBEAT,COMMAND_ACK,COMMAND_LONG", str(tlog)],
        capture_output=True, text=True, timeout=60, check=True,
    ).stdout
    assert "HEARTBEAT" in out and "type : 11" in out
    assert "COMMAND_LONG" in out and "COMMAND_ACK" in out  # both directions are logged
