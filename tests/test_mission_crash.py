"""kill -9 at random instants during mission uploads and parameter saves: never a mix.

A worker process (tests/mission_crash_worker.py) forks writers that alternate between two
missions (A: 61 items, B: 91 items) through the full MissionProtocol upload and between two
parameter files through ``atomic_write_bytes``. Each writer is SIGKILLed at a seeded random
moment; then a fresh MissionStore loads what is on disk. It must be exactly A or B (never empty,
never a mix, never reported corrupt) and the parameter file exactly one of the two versions.

When to kill is drawn in units of this machine's write cycle, not in milliseconds: a cycle took
~10 ms on an idle machine and 20-80 ms on the loaded 2-core CI machine, so fixed delays killed
mostly inside the first cycle there (few state changes) and the "kills really interrupted
writes" checks failed at random. Each kill waits for a seeded number (0 or 1) of whole cycles
that the writer reports as done. Then half of the kills wait a seeded phase of one cycle (whose
length is measured before the run by the worker's ``calibrate`` and then tracked from the
writer's reports), the other half wait for the writer to announce a seeded one of the cycle's
three file writes and then a seeded fraction of a write's measured length. The number of state
changes follows from the seed alone (an odd cycle count always changes the state), and the
aimed kills land inside a write however fast or slow the machine is, or becomes during the run.
"""

from __future__ import annotations

import collections
import itertools
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mission.storage import MissionStore, atomic_write_bytes, remove_stale_temp_files
from tests import mission_crash_worker as W

SEED = 20240611
KILLS = 120
CALIBRATION_CYCLES = 15
MAX_WHOLE_CYCLES = 1  # a kill first waits for 0 or 1 reported cycles
WRITES_PER_CYCLE = 3  # mission.prev.json, mission.json, params.json
AIM_FRACTION = 0.8  # an aimed kill waits U(0, 0.8) of a write's window after its start
MIN_TORN = KILLS // 8  # ≥ 15 kills must tear a write (~30 aimed + ~10 unaimed are expected)

pytestmark = pytest.mark.slow


def test_sigkill_during_uploads_and_param_saves_never_leaves_a_mix(tmp_path):
    rng = np.random.default_rng(SEED)
    store = MissionStore(tmp_path)
    store.replace(0, W.MISSION_A)  # start from a complete "old" version
    atomic_write_bytes(tmp_path / "params.json", W.PARAMS_A)
    worker = subprocess.Popen(
        [sys.executable, str(Path(W.__file__)), str(tmp_path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        bufsize=1,
    )

    def send(line: str) -> None:
        worker.stdin.write(line + "\n")
        worker.stdin.flush()

    def read(k: int) -> list[str]:
        words = worker.stdout.readline().split()
        assert words, f"seed {SEED} kill {k}: worker closed its output (exit {worker.poll()})"
        return words

    seen: list[str] = []
    torn_temps = 0  # kills that landed inside atomic_write_bytes (a temp file was left)
    try:
        send(f"calibrate {CALIBRATION_CYCLES}")
        calib = read(-1)
        assert len(calib) == 3 and calib[0] == "cycle", f"calibration said {calib}"
        window_s = float(calib[2])
        recent_cycles_s = collections.deque([float(calib[1])] * 5, maxlen=5)
        print(f"write cycle {recent_cycles_s[0] * 1e3:.1f} ms, a write {window_s * 1e3:.1f} ms")
        for k in range(KILLS):
            whole = int(rng.integers(0, MAX_WHOLE_CYCLES + 1))
            aim_write = int(rng.integers(-WRITES_PER_CYCLE, WRITES_PER_CYCLE))  # < 0: unaimed
            fraction = float(rng.uniform(0.0, 1.0))
            send("go")
            pid, started, done, writes = None, False, 0, 0
            while pid is None or not started or done < whole or writes <= aim_write:
                words = read(k)
                if words[0] == "pid" and len(words) == 2:
                    pid = int(words[1])
                elif words == ["started"]:
                    started = True
                elif words == ["write"]:
                    writes += 1
                elif words[0] == "done" and len(words) == 2:
                    done += 1
                    writes = 0  # count the writes of the cycle now running
                    recent_cycles_s.append(float(words[1]))
                    assert done <= whole + 3, (
                        f"seed {SEED} kill {k}: the writer finished {done} cycles without "
                        f"announcing write {aim_write + 1} of a cycle (not every write goes "
                        "through atomic_write_bytes?)"
                    )
                else:
                    pytest.fail(f"seed {SEED} kill {k}: worker said {words!r}")
            if aim_write < 0:
                time.sleep(fraction * statistics.median(recent_cycles_s))
            else:
                time.sleep(fraction * AIM_FRACTION * window_s)
            os.kill(pid, signal.SIGKILL)
            send(f"reap {pid}")
            while (words := read(k))[0] in ("done", "write"):  # said before the kill landed
                if words[0] == "done":
                    recent_cycles_s.append(float(words[1]))
            assert words == ["reaped", str(int(signal.SIGKILL))], (
                f"seed {SEED} kill {k}: writer ended by itself: {words}"
            )
            torn_temps += bool(list(tmp_path.glob(".*.tmp")))
            remove_stale_temp_files(tmp_path / "params.json")  # what a param store does at start
            loaded = MissionStore(tmp_path)  # removes the stale plan temporaries
            items = loaded.items(0)
            assert loaded.problems == [], f"seed {SEED} kill {k}: {loaded.problems}"
            assert items in (W.MISSION_A, W.MISSION_B), (
                f"seed {SEED} kill {k}: stored mission is neither A nor B ({len(items)} items)"
            )
            params = (tmp_path / "params.json").read_bytes()
            assert params in (W.PARAMS_A, W.PARAMS_B), f"seed {SEED} kill {k}: params torn"
            seen.append(
                ("A" if items == W.MISSION_A else "B") + ("a" if params == W.PARAMS_A else "b")
            )
    finally:
        send("quit")
        worker.wait(timeout=10)
    # The test has teeth only if the kills really interrupted writes and work got done between
    # them: both missions were seen, the state changed often, and kills hit mid-write.
    changes = sum(a != b for a, b in itertools.pairwise(seen))
    print(f"kills={KILLS} state changes={changes} kills mid-write={torn_temps} seen={set(seen)}")
    assert {s[0] for s in seen} == {"A", "B"} and {s[1] for s in seen} == {"a", "b"}
    assert changes >= KILLS // 5, f"seed {SEED}: only {changes} state changes in {KILLS} kills"
    assert torn_temps >= MIN_TORN, f"seed {SEED}: only {torn_temps} kills landed inside a write"
