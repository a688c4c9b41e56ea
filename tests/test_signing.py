"""MAVLink 2 signing: unsigned, wrong-key and replayed commands are refused and counted on every
link; the right key works; reads stay open; SETUP_SIGNING sets (and persists) the key."""

from __future__ import annotations

import hashlib
import struct
import time

import pytest
import yaml

from autopilot.config import DEFAULT_CONFIG_PATH
from drivers.mavlink_signing import (
    SignatureStatus,
    Signer,
    SigningKeyError,
    key_from_passphrase,
    load_key_file,
    parse_key,
)
from tests.test_vehicle_udp import (
    M,
    Station,
    VehicleThread,
    square_mission,
    texts_of,
    upload,
)

KEY = bytes(range(32))
WRONG = bytes(reversed(range(32)))
BARRIER_PARAM = b"FS_GCS_TIMEOUT"  # read by barrier(); nothing else in these tests touches it


def signed_station(port: int, key: bytes, sysid: int = 255) -> Station:
    st = Station(port, sysid=sysid)
    assert st.c.WIRE_PROTOCOL_VERSION == "2.0"
    # Accept whatever comes back (the wrong-key station could not verify the vehicle's packets).
    st.c.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda mav, mid: True)
    return st


def barrier(st: Station) -> list:
    """Every message from the vehicle up to the answer of a PARAM_REQUEST_READ sent now.

    The positive sign that the vehicle has processed whatever ``st`` sent before: the link
    handles one station's packets in order and replies in order, and reads are answered
    whatever their signature. So an answer that "must not come" to an earlier packet is
    absent from this list only if the vehicle really refused it (not merely not yet read it).
    """
    st.mav.param_request_read_send(1, 1, BARRIER_PARAM, -1)
    seen = []
    end = time.monotonic() + 10.0
    while time.monotonic() < end:
        m = st.c.recv_match(blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != 1:
            continue
        seen.append(m)
        if m.get_type() == "PARAM_VALUE" and m.param_id == BARRIER_PARAM.decode():
            return seen
    raise AssertionError("the vehicle did not answer the barrier PARAM_REQUEST_READ")


def answered(msgs: list, kind: str, st: Station, cond=lambda m: True) -> bool:
    """Did ``msgs`` hold a ``kind`` addressed to ``st`` (or to everyone) satisfying ``cond``?"""
    return any(
        m.get_type() == kind and getattr(m, "target_system", 0) in (0, st.sysid) and cond(m)
        for m in msgs
    )


def no_ack(st: Station, cmd: int, *params: float) -> bool:
    """Send COMMAND_LONG ``cmd``; True if the vehicle processed it without acknowledging."""
    p = list(params) + [0.0] * (7 - len(params))
    st.mav.command_long_send(1, 1, cmd, 0, *p)
    return not answered(barrier(st), "COMMAND_ACK", st, lambda m: m.command == cmd)


@pytest.fixture()
def keyfile(tmp_path):
    p = tmp_path / "key.hex"
    p.write_text(KEY.hex() + "\n")
    return p


@pytest.fixture()
def sveh(tmp_path, keyfile):
    v = VehicleThread(tmp_path, "--signing-key", str(keyfile), "--mavlink", "udp:127.0.0.1:0")
    yield v
    v.close()


def ports(v: VehicleThread) -> list[int]:
    return [lk.local_address[1] for lk in v.runner.links.links.values()]


def rejected(v: VehicleThread, reason: str) -> int:
    return v.vehicle.signing.rejected_by_reason().get(reason, 0)


# ------------------------------------------------------------------------------ over UDP
@pytest.mark.slow
def test_unsigned_commands_refused_on_every_link_reads_allowed(sveh):
    for port in ports(sveh):
        st = Station(port)
        try:
            n0 = rejected(sveh, "unsigned")
            assert no_ack(st, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert not sveh.vehicle.armed
            st.mav.param_set_send(1, 1, b"WP_SPEED", 2.5, M.MAV_PARAM_TYPE_REAL32)
            st.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
            st.mav.mission_count_send(1, 1, 3, 0)
            after = barrier(st)
            assert not answered(after, "MISSION_REQUEST_INT", st)
            assert not answered(after, "PARAM_VALUE", st, lambda m: m.param_id == "WP_SPEED")
            assert not answered(after, "HEARTBEAT", st, lambda m: m.custom_mode == 15)
            assert rejected(sveh, "unsigned") == n0 + 4  # ARM, PARAM_SET, SET_MODE, COUNT
            assert sveh.runner.cfg.vehicle.navigation.cruise_speed_m_s == 2.0
            assert sveh.vehicle.mode == 4
            assert sveh.stored() == ()
            # Reads are answered unsigned.
            st.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
            pv = st.wait("PARAM_VALUE", lambda m: m.param_id == "WP_SPEED")
            assert pv is not None and pv.param_value == 2.0
            assert st.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        finally:
            st.close()
    per_link = sveh.vehicle.signing.rejected
    assert len(per_link) == 2 and all(d["unsigned"] >= 4 for d in per_link.values())


def test_wrong_key_refused_right_key_works_replay_refused(sveh):
    bad = signed_station(sveh.port, WRONG, sysid=254)
    good = signed_station(sveh.port, KEY, sysid=255)
    try:
        n_bad = rejected(sveh, "bad")
        assert no_ack(bad, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert not sveh.vehicle.armed and rejected(sveh, "bad") == n_bad + 1

        # Right key: accepted; the vehicle's answers are signed too.
        arm = good.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                           1, 0, 0, 0, 0, 0, 0)
        raw = arm.pack(good.mav)  # keep the exact signed bytes for the replay
        good.c.write(raw)
        ack = good.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM
                        and m.target_system == 255)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert ack.get_signed()
        assert sveh.vehicle.armed
        assert good.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
        assert not sveh.vehicle.armed

        # Replay of the captured ARM: refused, counted, the boat stays disarmed.
        n0 = rejected(sveh, "replay")
        good.c.write(raw)
        assert not answered(barrier(good), "COMMAND_ACK", good)
        assert rejected(sveh, "replay") == n0 + 1
        assert not sveh.vehicle.armed

        # A badly signed packet does not poison the stream: the right key still works after it.
        assert no_ack(bad, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert good.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        # Mission upload and PARAM_SET work signed.
        assert upload(good, square_mission(2)).type == M.MAV_MISSION_ACCEPTED
        good.mav.param_set_send(1, 1, b"WP_SPEED", 2.5, M.MAV_PARAM_TYPE_REAL32)
        assert good.wait("PARAM_VALUE", lambda m: m.param_id == "WP_SPEED").param_value == 2.5
    finally:
        bad.close()
        good.close()


def test_loopback_exemption_is_a_setting(tmp_path, keyfile):
    data = yaml.safe_load(DEFAULT_CONFIG_PATH.read_text())
    data["vehicle"]["signing"]["loopback_exempt"] = True
    cfgp = tmp_path / "cfg.yaml"
    cfgp.write_text(yaml.safe_dump(data))
    v = VehicleThread(tmp_path, "--signing-key", str(keyfile), "--config", str(cfgp))
    st = Station(v.port)
    bad = signed_station(v.port, WRONG, sysid=254)
    try:
        assert st.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        assert st.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
        # Exempt means "unsigned is fine", not "any signature is fine".
        n_bad = v.vehicle.signing.rejected_by_reason().get("bad", 0)
        assert no_ack(bad, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert not v.vehicle.armed
        assert v.vehicle.signing.rejected_by_reason().get("bad", 0) == n_bad + 1
    finally:
        st.close()
        bad.close()
        v.close()


def test_setup_signing_sets_and_persists_the_key(tmp_path):
    v = VehicleThread(tmp_path)
    st = Station(v.port)
    try:
        assert not v.runner.signer.enabled
        st.mav.setup_signing_send(1, 1, list(KEY), 0)
        assert st.wait("STATUSTEXT", lambda m: "Signing key set" in m.text) is not None
        assert v.runner.signer.key == KEY
        assert (v.runner.state_dir / "signing.key").read_bytes() == KEY
        assert no_ack(st, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # now unsigned is refused
        assert not v.vehicle.armed
        st.c.setup_signing(KEY, sign_outgoing=True)
        assert st.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        # An unsigned SETUP_SIGNING cannot take the key away or replace it.
        st.c.disable_signing()
        n0 = v.vehicle.signing.rejected_by_reason().get("unsigned", 0)
        st.mav.setup_signing_send(1, 1, [0] * 32, 0)
        assert not any("Signing key" in t for t in texts_of(barrier(st)))
        assert v.vehicle.signing.rejected_by_reason().get("unsigned", 0) == n0 + 1
        assert v.runner.signer.key == KEY
    finally:
        st.close()
        v.close()
    # A restart with the same state directory signs with the stored key.
    v2 = VehicleThread(tmp_path)
    try:
        assert v2.runner.signer.key == KEY and v2.vehicle.signing.enabled
    finally:
        v2.close()


# ------------------------------------------------------------------------------ units
def _frame(key: bytes, ts: int, link_id: int = 1, payload: bytes = b"\x01\x02") -> bytes:
    hdr = bytes([0xFD, len(payload), 0x01, 0, 7, 255, 190, 76, 0, 0])
    body = hdr + payload + b"\x00\x00"  # CRC is not the signer's concern
    tail = bytes([link_id]) + struct.pack("<Q", ts)[:6]
    sig = hashlib.sha256(key + body + tail).digest()[:6]
    return body + tail + sig


def test_signer_classifies_and_is_not_poisoned_by_bad_packets():
    s = Signer(KEY, clock=lambda: 1.7e9)
    now = s.timestamp
    assert s.check(_frame(KEY, now + 10)) is SignatureStatus.GOOD
    assert s.check(_frame(KEY, now + 10)) is SignatureStatus.REPLAY
    assert s.check(_frame(KEY, now + 5)) is SignatureStatus.REPLAY
    # A far-future timestamp with a wrong key is BAD and must not move the stream's clock.
    assert s.check(_frame(WRONG, now + 10**9)) is SignatureStatus.BAD
    assert s.check(_frame(KEY, now + 11)) is SignatureStatus.GOOD
    # A new stream more than a minute behind our clock is a replay.
    assert s.check(_frame(KEY, now - 70 * 100_000, link_id=9)) is SignatureStatus.REPLAY
    assert s.check(_frame(KEY, now, link_id=8)) is SignatureStatus.GOOD
    unsigned = bytes([0xFD, 2, 0, 0, 7, 255, 190, 76, 0, 0, 1, 2, 0, 0])
    assert s.check(unsigned) is SignatureStatus.UNSIGNED
    assert Signer(None).check(_frame(KEY, 1)) is SignatureStatus.BAD
    # Outgoing timestamps strictly increase.
    a, b = s.next_timestamp(), s.next_timestamp()
    assert b > a >= now
    # All-zero key disables signing (the spec's convention).
    s.set_key(bytes(32))
    assert not s.enabled


def test_key_file_formats(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexf = tmp_path / "hex.key"
    hexf.write_text("  " + KEY.hex().upper() + "\n")
    phrase = tmp_path / "phrase.key"
    phrase.write_text("correct horse battery staple\n")
    assert load_key_file(raw) == KEY
    assert load_key_file(hexf) == KEY
    assert load_key_file(phrase) == key_from_passphrase("correct horse battery staple")
    assert key_from_passphrase("x") == hashlib.sha256(b"x").digest()  # MAVProxy's convention
    with pytest.raises(SigningKeyError, match="empty"):
        parse_key(b"  \n", "k")
    with pytest.raises(SigningKeyError, match="binary"):
        parse_key(b"\xff\xfe\x00", "k")
    with pytest.raises(SigningKeyError, match="cannot read"):
        load_key_file(tmp_path / "missing.key")
