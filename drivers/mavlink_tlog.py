"""MAVLink telemetry log (``.tlog``) writer in the format MAVProxy writes and pymavlink reads.

A ``.tlog`` is a plain concatenation of records, each an 8-byte big-endian unsigned Unix time in
microseconds followed by one raw MAVLink packet exactly as it went over the wire (signature
included). ``mavlogdump.py``, MAVExplorer and Mission Planner read it with no index or header.

We log both directions, like MAVProxy does, so a log shows the station's requests next to the
vehicle's answers. This module imports nothing else of ours.
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path
from typing import BinaryIO


class TlogWriter:
    """Append-only ``.tlog`` writer.

    Parameters
    ----------
    path
        Log file; created (with parent directories) or appended to.
    flush_interval_s
        Buffered records are flushed at least this often (on the wall clock); ``close()``
        always flushes and fsyncs, so a clean shutdown loses nothing.
    clock
        Unix-time source for the record timestamps; injectable for tests.
    """

    def __init__(self, path: str | Path, *, flush_interval_s: float = 1.0, clock=time.time) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: BinaryIO | None = open(self.path, "ab")  # closed in close()
        self._clock = clock
        self._flush_interval_s = float(flush_interval_s)
        self._last_flush = clock()
        self.records = 0

    def write(self, packet: bytes | bytearray, t_unix_s: float | None = None) -> None:
        """Append one raw MAVLink packet stamped with ``t_unix_s`` (default: now)."""
        if self._fh is None:
            raise ValueError(f"{self.path}: tlog is closed")
        t = self._clock() if t_unix_s is None else t_unix_s
        self._fh.write(struct.pack(">Q", int(t * 1e6)) + bytes(packet))
        self.records += 1
        if t - self._last_flush >= self._flush_interval_s:
            self._fh.flush()
            self._last_flush = t

    def flush(self) -> None:
        if self._fh is not None:
            self._fh.flush()

    @property
    def closed(self) -> bool:
        return self._fh is None

    def close(self) -> None:
        """Flush, fsync and close; safe to call twice."""
        if self._fh is None:
            return
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        self._fh = None
