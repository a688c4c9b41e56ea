"""Crash-test worker: forks writers that upload missions and save parameters until killed.

Run by ``tests/test_mission_crash.py`` as ``python tests/mission_crash_worker.py DIR``. It
imports everything once, then for every ``go`` line on stdin forks a writer and prints
``pid N`` (the writer prints ``started`` once it runs; the two lines may come in either
order); the test SIGKILLs that pid at a random moment and sends ``reap N``; the worker reaps it
and prints ``reaped SIGNAL``. On ``quit`` it kills (by pid) any writer still alive. Forking
keeps ≥ 100 kills within seconds (a fresh interpreter per kill would mostly be importing).

The writer loops forever: load the store, upload the *other* mission (A ↔ B) through the full
MissionProtocol exchange (so the commit path under test is the one the vehicle uses), then
replace the parameter file with the other parameter set through ``atomic_write_bytes``.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import common as mavlink2

from mission.items import MissionItem, item_to_message, make_item
from mission.protocol import MissionProtocol
from mission.storage import MissionStore, atomic_write_bytes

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


def upload(proto: MissionProtocol, items: tuple[MissionItem, ...], t_s: float) -> int:
    out = proto.handle(t_s, mavlink2.MAVLink_mission_count_message(1, 1, len(items), 0), *GCS)
    while True:
        acks = [m for m in out if m.get_type() == "MISSION_ACK"]
        if acks:
            return acks[-1].type
        req = [m for m in out if m.get_type() == "MISSION_REQUEST_INT"][-1]
        out = proto.handle(t_s, item_to_message(items[req.seq], 1, 1), *GCS)


def writer(directory: Path) -> None:
    t = 0.0
    param_path = directory / "params.json"
    first = True
    parent = os.getppid()
    while True:
        if os.getppid() != parent:
            os._exit(5)  # the worker is gone: never write on as an orphan
        store = MissionStore(directory)
        if first:
            # Tell the test the writer runs (after fork's copy-on-write warm-up), so its random
            # delay spans write cycles rather than process start-up. One small os.write to a
            # pipe is atomic: it cannot interleave with the worker's own lines.
            os.write(1, b"started\n")
            first = False
        proto = MissionProtocol(store)
        nxt = MISSION_B if store.items(0) == MISSION_A else MISSION_A
        t += 1.0
        if upload(proto, nxt, t) != mavlink2.MAV_MISSION_ACCEPTED:
            os._exit(3)
        cur = param_path.read_bytes() if param_path.exists() else b""
        atomic_write_bytes(param_path, PARAMS_B if cur == PARAMS_A else PARAMS_A)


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
            print(f"pid {pid}", flush=True)
        elif cmd.startswith("reap "):
            pid = int(cmd.split()[1])
            _, status = os.waitpid(pid, 0)
            live.discard(pid)
            sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) else -os.WEXITSTATUS(status)
            print(f"reaped {sig}", flush=True)
        elif cmd == "quit":
            break
    for pid in live:  # only our own writers, by pid
        os.kill(pid, 9)
        os.waitpid(pid, 0)


if __name__ == "__main__":
    main()
