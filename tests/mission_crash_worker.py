"""Crash-test worker: forks writers that upload missions and save parameters until killed.

Run by ``tests/test_mission_crash.py`` as ``python tests/mission_crash_worker.py DIR``. It
imports everything once, then reads commands on stdin:

``go``
    fork a writer and print ``pid N``. The writer prints ``started`` once it runs, ``write``
    as each file write begins and ``done SECONDS`` after each whole write cycle (its lines and
    the worker's may come in either order). The test SIGKILLs that pid at a moment it chooses.
``reap N``
    reap writer N and print ``reaped SIGNAL`` (after every line of the dead writer, which
    wrote them before it died).
``calibrate N``
    fork a writer that runs N whole write cycles and print ``cycle CYCLE_S WINDOW_S`` (the
    median cycle, and the median time a write's temporary file exists), so the test scales its
    kill delays to this machine's speed instead of assuming one.
``quit``
    kill (by pid) any writer still alive, and exit.

Forking keeps ≥ 100 kills within seconds (a fresh interpreter per kill would mostly be
importing).

Every line goes out as ONE ``os.write`` of at most a few dozen bytes: a pipe write below
``PIPE_BUF`` is atomic, so the worker's and the writer's lines never interleave. (``print``
does not promise that: with ``PYTHONUNBUFFERED=1`` it writes the text and the newline
separately, and a writer's ``started`` landed between them.)

The writer loops forever: load the store, upload the *other* mission (A ↔ B) through the full
MissionProtocol exchange (so the commit path under test is the one the vehicle uses), then
replace the parameter file with the other parameter set through ``atomic_write_bytes``.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import common as mavlink2

import mission.storage as storage_module
from mission.items import MissionItem, item_to_message, make_item
from mission.protocol import MissionProtocol
from mission.storage import MissionStore

GCS = (255, 190)


def mission(n: int, lat0: float) -> tuple[MissionItem, ...]:
    """Home + n waypoints (distinct per mission, so a mix would be visible)."""
    items = [make_item(0, 16, lat_deg=lat0, lon_deg=120.2, frame=0)]
    for k in range(1, n + 1):
        items.append(
            make_item(k, 16, lat_deg=lat0 + 1e-4 * k, lon_deg=120.2 + 1e-4 * (k % 7),
                      params=(float(k % 3), 2.0 + k % 5, 0.0, float("nan")))
        )  # fmt: skip
    return tuple(items)


MISSION_A = mission(60, 31.20)
MISSION_B = mission(90, 31.30)


def params(tag: str) -> bytes:
    """A parameter file of ~20 kB; the real one (mission/params.py) uses the same writer."""
    doc = {"tag": tag, "params": {f"P{tag}_{i:04d}": i * 0.5 for i in range(600)}}
    return json.dumps(doc, indent=1).encode()


PARAMS_A = params("A")
PARAMS_B = params("B")


def say(line: str) -> None:
    """Write one line to stdout in a single ``os.write`` (atomic on a pipe, never interleaved)."""
    data = (line + "\n").encode()
    assert len(data) <= 512, "stay far below PIPE_BUF (4096 on Linux, 512 by POSIX)"
    os.write(1, data)


def upload(proto: MissionProtocol, items: tuple[MissionItem, ...], t_s: float) -> int:
    out = proto.handle(t_s, mavlink2.MAVLink_mission_count_message(1, 1, len(items), 0), *GCS)
    while True:
        acks = [m for m in out if m.get_type() == "MISSION_ACK"]
        if acks:
            return acks[-1].type
        req = [m for m in out if m.get_type() == "MISSION_REQUEST_INT"][-1]
        out = proto.handle(t_s, item_to_message(items[req.seq], 1, 1), *GCS)


def write_cycle(directory: Path, t_s: float) -> None:
    """One cycle: load the store, upload the other mission, replace the parameter file."""
    store = MissionStore(directory)
    proto = MissionProtocol(store)
    nxt = MISSION_B if store.items(0) == MISSION_A else MISSION_A
    if upload(proto, nxt, t_s) != mavlink2.MAV_MISSION_ACCEPTED:
        os._exit(3)
    param_path = directory / "params.json"
    cur = param_path.read_bytes() if param_path.exists() else b""
    storage_module.atomic_write_bytes(param_path, PARAMS_B if cur == PARAMS_A else PARAMS_A)


def writer(directory: Path) -> None:
    """Write cycles until SIGKILLed (or until the worker is gone).

    Says ``write`` as each ``atomic_write_bytes`` begins (three per cycle: the outgoing mission
    to ``mission.prev.json``, the new ``mission.json``, the parameter file) and ``done SECONDS``
    after each whole cycle, so the test can aim kills at writes and pace them to this machine.
    """
    parent = os.getppid()
    real_write = storage_module.atomic_write_bytes

    def announced_write(path: Path, data: bytes) -> None:
        say("write")
        real_write(path, data)

    storage_module.atomic_write_bytes = announced_write  # in this forked child only
    say("started")
    t = 0.0
    while True:
        if os.getppid() != parent:
            os._exit(5)  # the worker is gone: never write on as an orphan
        t += 1.0
        t0 = time.perf_counter()
        write_cycle(directory, t)
        say(f"done {time.perf_counter() - t0:.6f}")


def calibrate(directory: Path, cycles: int) -> None:
    """Run ``cycles`` write cycles; say ``cycle MEDIAN_CYCLE_S MEDIAN_WINDOW_S``.

    A write's window is the time its temporary file exists: from the start of
    ``atomic_write_bytes`` to the rename (its final directory fsync runs after the rename).
    """
    real_write = storage_module.atomic_write_bytes
    real_fsync_dir = storage_module._fsync_dir
    windows: list[float] = []
    fsync_dir_s = [0.0]

    def timed_write(path: Path, data: bytes) -> None:
        fsync_dir_s[0] = 0.0
        t0 = time.perf_counter()
        real_write(path, data)
        windows.append(time.perf_counter() - t0 - fsync_dir_s[0])

    def timed_fsync_dir(directory: Path) -> None:
        t0 = time.perf_counter()
        real_fsync_dir(directory)
        fsync_dir_s[0] = time.perf_counter() - t0

    storage_module.atomic_write_bytes = timed_write  # in this forked child only
    storage_module._fsync_dir = timed_fsync_dir
    durations = []
    for k in range(cycles):
        t0 = time.perf_counter()
        write_cycle(directory, float(k + 1))
        durations.append(time.perf_counter() - t0)
    say(f"cycle {statistics.median(durations):.6f} {statistics.median(windows):.6f}")


def main() -> None:
    directory = Path(sys.argv[1])
    live: set[int] = set()
    for line in sys.stdin:
        cmd = line.strip()
        if cmd == "go":
            pid = os.fork()
            if pid == 0:
                try:
                    writer(directory)
                finally:
                    os._exit(4)  # never return into the worker's loop
            live.add(pid)
            say(f"pid {pid}")
        elif cmd.startswith("calibrate "):
            pid = os.fork()
            if pid == 0:
                try:
                    calibrate(directory, int(cmd.split()[1]))
                    os._exit(0)
                finally:
                    os._exit(4)
            _, status = os.waitpid(pid, 0)
            if status != 0:
                say(f"calibration failed {status}")
        elif cmd.startswith("reap "):
            pid = int(cmd.split()[1])
            _, status = os.waitpid(pid, 0)
            live.discard(pid)
            sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) else -os.WEXITSTATUS(status)
            say(f"reaped {sig}")
        elif cmd == "quit":
            break
    for pid in live:  # only our own writers, by pid
        os.kill(pid, 9)
        os.waitpid(pid, 0)


if __name__ == "__main__":
    main()
