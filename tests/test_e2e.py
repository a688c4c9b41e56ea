"""AUTOSAR E2E profile 2: CRC against an independent implementation, and a randomised run of
corrupted / repeated / skipped / wrong-length frames through the real receivers."""

from __future__ import annotations

import random
import re

import can
import pytest

from drivers.can_dbc import DEFAULT_DBC_PATH, load_database
from drivers.e2e import E2EChecker, E2EResult, protect
from drivers.thruster_can import encode_command
from sitl.can_drives import SimDrivesConfig, SimulatedDrives

SEED = 20261215


def crc8_h2f_reference(data: bytes) -> int:
    """Bitwise CRC-8H2F written from the AUTOSAR CRC spec (poly 0x2F, init/xor-out 0xFF)."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x2F) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def data_id_list_from_dbc_text(message_name: str) -> list[int]:
    """Read the E2EDataIDList straight from the DBC text (not through our loader)."""
    text = DEFAULT_DBC_PATH.read_text()
    frame_id = re.search(rf"BO_ (\d+) {message_name}:", text).group(1)
    ids = re.search(rf'BA_ "E2EDataIDList" BO_ {frame_id} "([^"]+)"', text).group(1)
    return [int(t, 0) for t in ids.split()]


def model_verdict(data: bytes, ids: list[int], ref: int | None, max_delta: int = 1):
    """Independent model of the documented acceptance rule → (verdict, new reference)."""
    if len(data) != 8:
        return "wrong_length", ref
    if crc8_h2f_reference(bytes(data[1:8]) + bytes([ids[data[1] & 0xF]])) != data[0]:
        return "crc", ref
    c = data[1] & 0xF
    if ref is None:
        return "initial", c
    delta = (c - ref) % 16
    if delta == 0:
        return "repeated", ref
    return ("ok" if delta <= max_delta else "skipped"), c


@pytest.fixture(scope="module")
def db():
    return load_database()


def test_e2e_crc8_h2f_check_values():
    # CRC-8/AUTOSAR catalogue check value and the AUTOSAR SWS Crc example for 00 00 00 00.
    assert crc8_h2f_reference(b"123456789") == 0xDF
    assert crc8_h2f_reference(b"\x00\x00\x00\x00") == 0x12


def test_e2e_protect_matches_independent_crc(db):
    msg = db.message("ThrusterCommand")
    ids = data_id_list_from_dbc_text("ThrusterCommand")
    assert ids == list(msg.autosar.e2e.data_ids)
    rng = random.Random(SEED)
    for _ in range(500):
        payload = bytes(rng.getrandbits(8) for _ in range(8))
        counter = rng.randrange(16)
        out = protect(msg, payload, counter)
        assert out[1] & 0xF == counter
        assert out[1] & 0xF0 == payload[1] & 0xF0
        assert out[2:] == payload[2:]
        assert out[0] == crc8_h2f_reference(out[1:8] + bytes([ids[counter]]))


def test_e2e_data_id_separates_messages(db):
    # The same bytes protected for the command cannot pass as a status frame.
    cmd = db.message("ThrusterCommand")
    status = db.message("ThrusterStatusPort")
    data = protect(cmd, bytes(8), 3)
    assert E2EChecker(cmd).check(data) is E2EResult.INITIAL
    assert E2EChecker(status).check(data) is E2EResult.CRC


def _random_command(db, rng, counter):
    return encode_command(
        db, counter,
        thrust_port_N=rng.uniform(-5000, 6500), thrust_stbd_N=rng.uniform(-5000, 6500),
        rudder_port_rad=rng.uniform(-0.6, 0.6), rudder_stbd_rad=rng.uniform(-0.6, 0.6),
        enable=rng.random() < 0.9,
    )


@pytest.mark.slow
def test_e2e_randomised_rejection_run(db):
    """≥ 10 000 frames through E2EChecker and SimulatedDrives: every bad frame rejected and
    counted, every good frame accepted, verdicts equal an independent model."""
    rng = random.Random(SEED)
    msg = db.message("ThrusterCommand")
    ids = data_id_list_from_dbc_text("ThrusterCommand")
    checker = E2EChecker(msg)
    drives = SimulatedDrives(SimDrivesConfig(), db, send=lambda m: None, start_s=0.0)
    expected = dict.fromkeys(["initial", "ok", "crc", "repeated", "skipped",
                              "wrong_length"], 0)
    ref: int | None = None
    n_frames = 12_000
    bad_injected = 0
    t_s = 0.0
    for _ in range(n_frames):
        kind = "good" if ref is None else rng.choice(
            ["good", "good", "good", "crc", "repeated", "skipped", "length"])
        nxt = 0 if ref is None else (ref + 1) % 16
        if kind == "good":
            data = _random_command(db, rng, nxt)
        elif kind == "crc":
            base = int.from_bytes(_random_command(db, rng, nxt), "little")
            for bit in rng.sample(range(64), rng.randint(1, 3)):
                base ^= 1 << bit
            data = base.to_bytes(8, "little")
        elif kind == "repeated":
            data = _random_command(db, rng, ref)
        elif kind == "skipped":
            data = _random_command(db, rng, (ref + rng.randint(2, 15)) % 16)
        else:
            good = _random_command(db, rng, nxt)
            n = rng.choice([0, 1, 2, 3, 4, 5, 6, 7, 12, 16, 64])
            data = good[:n] if n < 8 else good + bytes(rng.getrandbits(8) for _ in range(n - 8))
        verdict, ref = model_verdict(data, ids, ref)
        expected[verdict] += 1
        if kind != "good":
            bad_injected += 1
            # A corrupted frame must never be accepted: either the CRC catches it or, when a
            # flip in the counter nibble picked a data ID that matches (P02 folds the
            # counter-selected ID into the CRC), the counter check does.
            assert verdict not in ("ok", "initial"), (kind, data.hex(), SEED)
        result = checker.check(data)
        assert result.value == verdict, (kind, data.hex(), SEED)
        t_s += 0.05
        frame = can.Message(arbitration_id=msg.frame_id, is_extended_id=True, data=data,
                            is_fd=len(data) > 8)
        before = drives.setpoints(t_s)
        assert drives.handle(frame, t_s)
        after = drives.setpoints(t_s)
        if not result.accepted:
            assert after == before  # a dropped frame changes nothing the plant sees
    counts = checker.counts
    assert n_frames >= 10_000
    assert counts.accepted + counts.rejected == n_frames
    assert counts.rejected == bad_injected
    for key, value in expected.items():
        assert getattr(counts, key) == value, (key, SEED)
    # The drives' checker saw the same stream and agrees frame for frame.
    dc = drives.e2e_counts
    assert (dc.ok, dc.initial, dc.crc, dc.repeated, dc.skipped, dc.wrong_length) == (
        counts.ok, counts.initial, counts.crc, counts.repeated, counts.skipped,
        counts.wrong_length)
    assert min(counts.crc, counts.repeated, counts.skipped, counts.wrong_length) > 1000


def test_e2e_crc_flip_outside_counter_is_counted_as_crc(db):
    msg = db.message("ThrusterCommand")
    rng = random.Random(SEED + 1)
    checker = E2EChecker(msg)
    assert checker.check(_random_command(db, rng, 0)) is E2EResult.INITIAL
    counter_bits = set(range(8, 12))
    for _ in range(2000):
        base = int.from_bytes(_random_command(db, rng, 1), "little")
        for bit in rng.sample(sorted(set(range(64)) - counter_bits), rng.randint(1, 3)):
            base ^= 1 << bit
        assert checker.check(base.to_bytes(8, "little")) is E2EResult.CRC
    assert checker.counts.crc == 2000


def test_e2e_skip_resynchronises_and_counts_lost(db):
    msg = db.message("ThrusterCommand")
    checker = E2EChecker(msg)
    rng = random.Random(SEED + 2)
    seq = [0, 1, 2, 5, 6, 6, 7, 15, 0]
    got = [checker.check(_random_command(db, rng, c)).value for c in seq]
    assert got == ["initial", "ok", "ok", "skipped", "ok", "repeated", "ok", "skipped", "ok"]
    assert checker.counts.lost == 2 + 7


def test_e2e_max_delta_counter_accepts_small_gaps(db):
    msg = db.message("ThrusterCommand")
    checker = E2EChecker(msg, max_delta_counter=3)
    rng = random.Random(SEED + 3)
    got = [checker.check(_random_command(db, rng, c)).value for c in [0, 3, 7, 8]]
    assert got == ["initial", "ok", "skipped", "ok"]
    with pytest.raises(ValueError, match=r"max_delta_counter must be an integer 1..14"):
        E2EChecker(msg, max_delta_counter=15)
    with pytest.raises(ValueError, match=r"not E2E profile 2 protected"):
        E2EChecker(load_database().message("RateOfTurn"))


def test_e2e_protect_rejects_bad_input(db):
    msg = db.message("ThrusterCommand")
    with pytest.raises(ValueError, match=r"counter must be 0..15"):
        protect(msg, bytes(8), 16)
    with pytest.raises(ValueError, match=r"payload must be 8 bytes"):
        protect(msg, bytes(7), 1)
