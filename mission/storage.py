"""Durable, atomic storage for missions, fences and rally points (and any file: parameters).

Public API (stable)
-------------------
``atomic_write_bytes(path, data) -> None``
    Crash-safe replacement of a whole file: write a temporary file in the same directory, flush,
    fsync, ``os.replace`` over ``path``, fsync the directory. After a ``kill -9`` or power loss at
    any instant, ``path`` holds either the complete old bytes or the complete new bytes — never a
    mix, never a truncated or empty file (on POSIX filesystems with atomic rename: ext4, xfs,
    btrfs, tmpfs). A killed writer can leave a stray ``.<name>.*.tmp`` file beside ``path``;
    :func:`remove_stale_temp_files` deletes those. The vehicle's parameter store uses this too.
``MissionStore(directory)``
    One JSON file per plan type (``mission.json``, ``fence.json``, ``rally.json``) holding a
    format tag, a version, the items and a CRC32 of the items. ``items(t)``, ``replace(t, items)``,
    ``clear(t)``, ``checksum(t)``, ``problems``.

Guarantees of :class:`MissionStore`
-----------------------------------
- ``replace`` validates the plan (``validate_mission``) *before* writing; an invalid plan raises
  ``ValueError`` and nothing changes. Memory is updated only after the file is durably on disk;
  if the write fails (disk full, read-only) ``OSError`` propagates and memory and disk still
  hold the old plan.
- Before the new ``mission.json`` is written, the current good file is copied to
  ``mission.prev.json`` (atomically as well). On load, a main file that is unreadable, truncated,
  fails its CRC or its schema is reported in :attr:`MissionStore.problems` and the previous good
  version is loaded from ``mission.prev.json``; if that is bad too the plan is empty and both
  problems are reported. No file is ever deleted or repaired silently: the bad file stays for
  inspection until the next successful ``replace`` overwrites it.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from mission.items import (
    MISSION_TYPE_NAMES,
    MISSION_TYPES,
    MissionItem,
    mission_crc32,
    result_name,
    validate_mission,
)

STORE_FORMAT = "explorer-usv-plan"
STORE_VERSION = 1


def _fsync_dir(directory: Path) -> None:
    # The rename is only durable once the directory entry is on disk.
    fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Replace the file at ``path`` with ``data`` atomically and durably.

    Parameters
    ----------
    path : str or PathLike
        Destination; its directory must exist.
    data : bytes
        The complete new content.

    Raises
    ------
    OSError
        If the directory is missing or not writable, or the disk is full; ``path`` is unchanged
        and the temporary file is removed.
    TypeError
        If ``data`` is not bytes-like.
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise TypeError(f"atomic_write_bytes needs bytes, got {type(data).__name__}")
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
            # mkstemp makes 0600 files; stored plans/params are ordinary readable files.
            os.fchmod(f.fileno(), 0o644)
        os.replace(tmp_name, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp_name)
        raise
    _fsync_dir(directory)


def remove_stale_temp_files(path: str | os.PathLike[str]) -> list[Path]:
    """Delete temporaries a killed :func:`atomic_write_bytes` left for ``path``; return them."""
    target = Path(path)
    removed = []
    for p in target.parent.glob(f".{target.name}.*.tmp"):
        with contextlib.suppress(OSError):
            p.unlink()
            removed.append(p)
    return removed


# --- Plan files --------------------------------------------------------------------------------


def _enc_float(v: float) -> float | None:
    # JSON has no NaN; NaN (= "unused" in MAVLink) is stored as null. ±inf never passes validation.
    return None if math.isnan(v) else v


def _dec_float(v: object, where: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"{where}: expected a number or null, got {v!r}")
    return float(v)


_INT_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type")
_FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")


def item_to_json(item: MissionItem) -> dict[str, object]:
    """The stored JSON form of one item."""
    d: dict[str, object] = {k: getattr(item, k) for k in _INT_FIELDS}
    d.update({k: _enc_float(getattr(item, k)) for k in _FLOAT_FIELDS})
    return d


def item_from_json(d: object, where: str) -> MissionItem:
    """Parse the stored JSON form (strict: exact key set, exact types)."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected an object, got {type(d).__name__}")
    expected = set(_INT_FIELDS) | set(_FLOAT_FIELDS)
    if set(d) != expected:
        raise ValueError(f"{where}: keys {sorted(d)} differ from the required {sorted(expected)}")
    kw: dict[str, object] = {}
    for k in _INT_FIELDS:
        v = d[k]
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{where}.{k}: expected an integer, got {v!r}")
        kw[k] = v
    for k in _FLOAT_FIELDS:
        kw[k] = _dec_float(d[k], f"{where}.{k}")
    try:
        return MissionItem(**kw)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: {e}") from e


def encode_plan(mission_type: int, items: Sequence[MissionItem]) -> bytes:
    """The bytes :class:`MissionStore` writes for a plan."""
    doc = {
        "format": STORE_FORMAT,
        "version": STORE_VERSION,
        "mission_type": mission_type,
        "count": len(items),
        "crc32": mission_crc32(items),
        "items": [item_to_json(it) for it in items],
    }
    # allow_nan=False: a stray inf/NaN would make non-standard JSON; fail loudly instead.
    return (json.dumps(doc, allow_nan=False, separators=(",", ":")) + "\n").encode()


def decode_plan(data: bytes, mission_type: int, source: str) -> tuple[MissionItem, ...]:
    """Parse and verify stored bytes; raise ``ValueError`` naming ``source`` and the fault."""
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{source}: not valid JSON (truncated or corrupt): {e}") from e
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: top level must be an object")
    if doc.get("format") != STORE_FORMAT:
        raise ValueError(f"{source}: format {doc.get('format')!r}, expected {STORE_FORMAT!r}")
    if doc.get("version") != STORE_VERSION:
        raise ValueError(f"{source}: version {doc.get('version')!r}, supported: {STORE_VERSION}")
    if doc.get("mission_type") != mission_type:
        raise ValueError(
            f"{source}: mission_type {doc.get('mission_type')!r}, expected {mission_type}"
        )
    raw = doc.get("items")
    if not isinstance(raw, list) or doc.get("count") != len(raw):
        raise ValueError(f"{source}: items list missing or its length differs from count")
    items = tuple(item_from_json(d, f"{source}: items[{i}]") for i, d in enumerate(raw))
    crc = mission_crc32(items)
    if doc.get("crc32") != crc:
        raise ValueError(f"{source}: crc32 {doc.get('crc32')!r} does not match the items ({crc})")
    for i, it in enumerate(items):
        if it.seq != i or it.mission_type != mission_type:
            raise ValueError(f"{source}: items[{i}] has seq {it.seq} type {it.mission_type}")
    return items


class MissionStore:
    """Durable store of the three plan types in ``directory`` (created if missing).

    Parameters
    ----------
    directory : str or PathLike
        Where ``mission.json``, ``fence.json``, ``rally.json`` (and ``*.prev.json``) live.
    home_seq0 : bool
        Plan convention passed to :func:`mission.items.validate_mission` (ArduPilot: True).

    Attributes
    ----------
    problems : list[str]
        What went wrong while loading (empty when every file was good or absent).
    """

    def __init__(self, directory: str | os.PathLike[str], *, home_seq0: bool = True) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.home_seq0 = home_seq0
        self.problems: list[str] = []
        self._plans: dict[int, tuple[MissionItem, ...]] = {}
        self._crc: dict[int, int] = {}
        for t in MISSION_TYPES:
            self._plans[t] = self._load(t)
            self._crc[t] = mission_crc32(self._plans[t])

    def path(self, mission_type: int) -> Path:
        """File of a plan type (``mission.json`` ...)."""
        return self.directory / f"{MISSION_TYPE_NAMES[self._check_type(mission_type)]}.json"

    def prev_path(self, mission_type: int) -> Path:
        """Previous good version of a plan type (``mission.prev.json`` ...)."""
        return self.directory / f"{MISSION_TYPE_NAMES[self._check_type(mission_type)]}.prev.json"

    @staticmethod
    def _check_type(mission_type: int) -> int:
        if mission_type not in MISSION_TYPES:
            raise ValueError(
                f"mission_type {mission_type!r} not supported; allowed: 0 mission, 1 fence, 2 rally"
            )
        return mission_type

    def _load(self, t: int) -> tuple[MissionItem, ...]:
        main, prev = self.path(t), self.prev_path(t)
        remove_stale_temp_files(main)
        remove_stale_temp_files(prev)
        if not main.exists():
            return ()
        try:
            return decode_plan(main.read_bytes(), t, str(main))
        except (OSError, ValueError) as e:
            self.problems.append(f"{e}")
        if not prev.exists():
            self.problems.append(f"{prev}: no previous version; {MISSION_TYPE_NAMES[t]} is empty")
            return ()
        try:
            items = decode_plan(prev.read_bytes(), t, str(prev))
        except (OSError, ValueError) as e:
            self.problems.append(f"{e}; {MISSION_TYPE_NAMES[t]} is empty")
            return ()
        self.problems.append(f"{main}: using the previous good version from {prev}")
        return items

    def items(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The stored plan of ``mission_type``."""
        return self._plans[self._check_type(mission_type)]

    def count(self, mission_type: int) -> int:
        """Number of stored items of ``mission_type``."""
        return len(self.items(mission_type))

    def checksum(self, mission_type: int) -> int:
        """CRC32 of the stored plan (PX4-style opaque id; 0 when empty)."""
        return self._crc[self._check_type(mission_type)]

    def replace(self, mission_type: int, items: Iterable[MissionItem]) -> None:
        """Durably replace the plan of ``mission_type`` with ``items`` (all or nothing).

        Raises
        ------
        ValueError
            If the plan is invalid (see :func:`mission.items.validate_mission`); nothing changes.
        OSError
            If writing fails; memory and the files keep the old plan.
        """
        t = self._check_type(mission_type)
        new = tuple(items)
        for i, it in enumerate(new):
            if it.mission_type != t or it.seq != i:
                raise ValueError(
                    f"item {i}: seq {it.seq}, mission_type {it.mission_type}; a "
                    f"{MISSION_TYPE_NAMES[t]} plan needs seq {i} and mission_type {t}"
                )
        problem = validate_mission(new, home_seq0=self.home_seq0)
        if problem is not None:
            raise ValueError(
                f"item {problem.seq}: {problem.reason} ({result_name(problem.result)})"
            )
        data = encode_plan(t, new)
        main = self.path(t)
        if main.exists():
            # Keep the outgoing version (if it is good) as the fallback for a later corruption.
            try:
                old = main.read_bytes()
                decode_plan(old, t, str(main))
            except (OSError, ValueError):
                old = None
            if old is not None:
                atomic_write_bytes(self.prev_path(t), old)
        atomic_write_bytes(main, data)
        self._plans[t] = new
        self._crc[t] = mission_crc32(new)

    def clear(self, mission_type: int) -> None:
        """Durably store an empty plan (``MAV_MISSION_TYPE_ALL`` clears all three)."""
        if mission_type == mavlink2.MAV_MISSION_TYPE_ALL:
            for t in MISSION_TYPES:
                self.replace(t, ())
        else:
            self.replace(mission_type, ())
