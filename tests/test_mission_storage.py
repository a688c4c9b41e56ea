"""Durable storage: atomic writes, checksummed plan files, detection of corrupt files."""

from __future__ import annotations

import json
import math
import os

import pytest

import mission.storage as storage
from mission.items import make_item, mission_crc32
from mission.storage import (
    STORE_VERSION,
    MissionStore,
    atomic_write_bytes,
    decode_plan,
    encode_plan,
    remove_stale_temp_files,
)
from tests.mission_helpers import FENCE, MISSION, RALLY, sample_fence, sample_mission, sample_rally

# --- atomic_write_bytes ------------------------------------------------------------------------


def test_atomic_write_creates_and_replaces_leaving_no_temp(tmp_path):
    p = tmp_path / "params.json"
    atomic_write_bytes(p, b"one")
    assert p.read_bytes() == b"one"
    atomic_write_bytes(str(p), bytearray(b"two, longer"))
    assert p.read_bytes() == b"two, longer"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["params.json"]
    assert oct(p.stat().st_mode & 0o777) == oct(0o644)


def test_atomic_write_fsyncs_file_and_directory(tmp_path, monkeypatch):
    synced = []
    real = os.fsync

    def spy(fd):
        synced.append(
            os.path.isdir(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd") else None
        )
        real(fd)

    monkeypatch.setattr(storage.os, "fsync", spy)
    atomic_write_bytes(tmp_path / "a", b"x")
    assert len(synced) == 2
    if synced[0] is not None:
        assert synced == [False, True]  # the file first, then its directory


def test_atomic_write_failure_keeps_old_content_and_removes_temp(tmp_path, monkeypatch):
    p = tmp_path / "mission.json"
    atomic_write_bytes(p, b"old")

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(storage.os, "replace", broken_replace)
    with pytest.raises(OSError, match="No space"):
        atomic_write_bytes(p, b"new")
    assert p.read_bytes() == b"old"
    assert [x.name for x in tmp_path.iterdir()] == ["mission.json"]


def test_atomic_write_rejects_text_and_missing_directory(tmp_path):
    with pytest.raises(TypeError, match="bytes"):
        atomic_write_bytes(tmp_path / "a", "text")  # type: ignore[arg-type]
    with pytest.raises(OSError):
        atomic_write_bytes(tmp_path / "nope" / "a", b"x")


def test_stale_temp_files_are_removed_only_for_that_name(tmp_path):
    (tmp_path / ".mission.json.abc123.tmp").write_bytes(b"half")
    (tmp_path / ".params.json.zz.tmp").write_bytes(b"other")
    removed = remove_stale_temp_files(tmp_path / "mission.json")
    assert [p.name for p in removed] == [".mission.json.abc123.tmp"]
    assert (tmp_path / ".params.json.zz.tmp").exists()


# --- plan encoding -----------------------------------------------------------------------------


def test_encoded_plan_has_format_version_crc_and_nan_as_null():
    items = sample_mission()
    doc = json.loads(encode_plan(MISSION, items))
    assert doc["format"] == "explorer-usv-plan" and doc["version"] == STORE_VERSION
    assert doc["crc32"] == mission_crc32(items) and doc["count"] == len(items)
    assert doc["items"][1]["param4"] is None  # NaN "unused" stored as null (strict JSON)
    back = decode_plan(encode_plan(MISSION, items), MISSION, "x")
    assert back == tuple(items) and math.isnan(back[1].param4)


@pytest.mark.parametrize(
    ("mutate", "phrase"),
    [
        (lambda b: b[: len(b) // 2], "not valid JSON"),
        (lambda b: b"", "not valid JSON"),
        (lambda b: b"\xff\xfe garbage", "not valid JSON"),
        (lambda b: b.replace(b'"seq":1,', b'"seq":1 ,', 1).replace(b'"x":473981', b'"x":473982', 1),
         "crc32"),
        (lambda b: b.replace(b'"version":1', b'"version":2'), "version"),
        (lambda b: b.replace(b'"mission_type":0,"count"', b'"mission_type":1,"count"'),
         "mission_type"),
        (lambda b: b.replace(b'"count":', b'"count":1', 1), "count"),
        (lambda b: b.replace(b'"frame":3', b'"frame":3.0', 1), "integer"),
        (lambda b: b.replace(b'"format":"explorer-usv-plan"', b'"format":"qgc"'), "format"),
    ],
)  # fmt: skip
def test_every_kind_of_corruption_is_detected(mutate, phrase):
    data = encode_plan(MISSION, sample_mission())
    bad = mutate(data)
    assert bad != data
    with pytest.raises(ValueError, match=phrase):
        decode_plan(bad, MISSION, "mission.json")


# --- MissionStore ------------------------------------------------------------------------------


def test_store_round_trips_all_three_types_across_restarts(tmp_path):
    s = MissionStore(tmp_path)
    assert s.items(MISSION) == () and s.problems == [] and s.checksum(MISSION) == 0
    s.replace(MISSION, sample_mission())
    s.replace(FENCE, sample_fence())
    s.replace(RALLY, sample_rally())
    s2 = MissionStore(tmp_path)
    assert s2.problems == []
    assert s2.items(MISSION) == tuple(sample_mission())
    assert s2.items(FENCE) == tuple(sample_fence())
    assert s2.items(RALLY) == tuple(sample_rally())
    assert s2.checksum(MISSION) == mission_crc32(sample_mission()) == s.checksum(MISSION)
    s2.clear(255)  # MAV_MISSION_TYPE_ALL
    s3 = MissionStore(tmp_path)
    assert all(s3.items(t) == () for t in (MISSION, FENCE, RALLY))


def test_invalid_plan_is_refused_and_nothing_changes(tmp_path):
    s = MissionStore(tmp_path)
    s.replace(MISSION, sample_mission())
    before = (tmp_path / "mission.json").read_bytes()
    bad = sample_mission()
    bad[2] = bad[2].replace(param1=-1.0)  # negative hold time
    with pytest.raises(ValueError, match="hold time"):
        s.replace(MISSION, bad)
    wrong_seq = [it.replace(seq=it.seq + 1) for it in sample_mission()]
    with pytest.raises(ValueError, match="seq"):
        s.replace(MISSION, wrong_seq)
    with pytest.raises(ValueError, match="mission_type"):
        s.replace(FENCE, sample_mission())
    with pytest.raises(ValueError, match="allowed: 0 mission"):
        s.replace(9, [])
    assert s.items(MISSION) == tuple(sample_mission())
    assert (tmp_path / "mission.json").read_bytes() == before


def test_write_failure_keeps_memory_and_disk_on_the_old_plan(tmp_path, monkeypatch):
    s = MissionStore(tmp_path)
    s.replace(MISSION, sample_mission(2))

    def full_disk(path, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(storage, "atomic_write_bytes", full_disk)
    with pytest.raises(OSError):
        s.replace(MISSION, sample_mission(5))
    assert s.items(MISSION) == tuple(sample_mission(2))
    monkeypatch.undo()
    assert MissionStore(tmp_path).items(MISSION) == tuple(sample_mission(2))


def test_corrupt_main_file_is_reported_and_previous_good_version_used(tmp_path):
    s = MissionStore(tmp_path)
    s.replace(MISSION, sample_mission(2))
    s.replace(MISSION, sample_mission(4))
    main = tmp_path / "mission.json"
    main.write_bytes(main.read_bytes()[:-40])  # torn by something outside our control
    s2 = MissionStore(tmp_path)
    assert s2.items(MISSION) == tuple(sample_mission(2))  # the previous good version
    assert any("not valid JSON" in p for p in s2.problems)
    assert any("previous good version" in p for p in s2.problems)
    assert main.exists()  # kept for inspection, not silently deleted
    # The next good upload repairs it, and the fallback stays the good one we loaded.
    s2.replace(MISSION, sample_mission(3))
    s3 = MissionStore(tmp_path)
    assert s3.problems == [] and s3.items(MISSION) == tuple(sample_mission(3))


def test_both_files_bad_gives_empty_plan_and_two_problems(tmp_path):
    s = MissionStore(tmp_path)
    s.replace(RALLY, sample_rally())
    s.replace(RALLY, sample_rally()[:1])
    (tmp_path / "rally.json").write_bytes(b"{")
    (tmp_path / "rally.prev.json").write_bytes(b"")
    s2 = MissionStore(tmp_path)
    assert s2.items(RALLY) == ()
    assert len(s2.problems) == 2 and all("rally" in p for p in s2.problems)


def test_missing_prev_is_reported(tmp_path):
    (tmp_path / "fence.json").write_text("nonsense")
    s = MissionStore(tmp_path)
    assert s.items(FENCE) == ()
    assert any("no previous version" in p for p in s.problems)


def test_load_removes_stale_temporaries(tmp_path):
    MissionStore(tmp_path).replace(MISSION, sample_mission())
    (tmp_path / ".mission.json.k1ll3d.tmp").write_bytes(b'{"format":')
    s = MissionStore(tmp_path)
    assert s.problems == [] and s.items(MISSION) == tuple(sample_mission())
    assert not list(tmp_path.glob(".*.tmp"))


def test_nan_params_survive_storage(tmp_path):
    item = make_item(0, 16, lat_deg=1.0, lon_deg=2.0, params=(0.0, math.nan, math.nan, math.nan))
    MissionStore(tmp_path).replace(MISSION, [item])
    got = MissionStore(tmp_path).items(MISSION)[0]
    assert got == item and math.isnan(got.param2)


# --- MissionStore.replace is atomic (direct tests; the slow crash test covers kill -9) ---------


def test_replace_swaps_the_file_whole_a_reader_of_the_old_one_keeps_it(tmp_path):
    """An atomic replace puts a new file in place by rename: a reader that opened the old
    ``mission.json`` before the replace still reads the complete old bytes, and the path now
    names a different file. A store writing in place (truncate + write into the same file)
    would hand that reader new or torn bytes."""
    s = MissionStore(tmp_path)
    s.replace(MISSION, sample_mission(2))
    main = tmp_path / "mission.json"
    old_bytes = main.read_bytes()
    with open(main, "rb") as reader:
        old_inode = os.fstat(reader.fileno()).st_ino
        s.replace(MISSION, sample_mission(6))
        assert reader.read() == old_bytes
    assert main.stat().st_ino != old_inode
    assert decode_plan(main.read_bytes(), MISSION, "x") == tuple(sample_mission(6))
    assert (tmp_path / "mission.prev.json").read_bytes() == old_bytes


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc to name an fd")
def test_replace_failing_mid_write_leaves_the_old_file_untouched(tmp_path, monkeypatch):
    """The disk fails while the new mission is being flushed (fsync of any file whose name is
    mission.json's, temporary or not, raises EIO): replace raises, and mission.json on disk is
    byte for byte the old one, memory keeps the old plan, no temporary is left behind."""
    s = MissionStore(tmp_path)
    s.replace(MISSION, sample_mission(2))
    main = tmp_path / "mission.json"
    before = main.read_bytes()
    real = os.fsync
    failed = []

    def failing_fsync(fd):
        name = os.path.basename(os.readlink(f"/proc/self/fd/{fd}"))
        if "mission.json" in name and "prev" not in name:
            failed.append(name)
            raise OSError(5, "Input/output error")
        real(fd)

    monkeypatch.setattr(storage.os, "fsync", failing_fsync)
    with pytest.raises(OSError, match="Input/output"):
        s.replace(MISSION, sample_mission(6))
    monkeypatch.undo()
    assert failed, "the new mission was never flushed"
    assert main.read_bytes() == before
    assert s.items(MISSION) == tuple(sample_mission(2))
    assert MissionStore(tmp_path).items(MISSION) == tuple(sample_mission(2))
    assert not list(tmp_path.glob(".*.tmp"))
