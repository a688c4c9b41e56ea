"""kill -9 at random instants during mission uploads and parameter saves: never a mix.

A worker process (tests/mission_crash_worker.py) forks writers that alternate between two
missions (A: 61 items, B: 91 items) through the full MissionProtocol upload and between two
parameter files through ``atomic_write_bytes``. Each writer is SIGKILLed after a seeded random
delay; then a fresh MissionStore loads what is on disk. It must be exactly A or B (never empty,
never a mix, never reported corrupt) and the parameter file exactly one of the two versions.
"""

from __future__ import annotations

import itertools
import os
import signal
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
MAX_DELAY_S = 0.060  # a write cycle (load, 61/91-item upload, params) takes ~10 ms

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
    seen: list[str] = []
    torn_temps = 0  # kills that landed inside atomic_write_bytes (a temp file was left)
    try:
        for k in range(KILLS):
            worker.stdin.write("go\n")
            worker.stdin.flush()
            lines = sorted(worker.stdout.readline().split() for _ in range(2))
            assert len(lines[0]) == 2 and lines[0][0] == "pid" and lines[1] == ["started"], (
                f"seed {SEED} kill {k}: worker said {lines} (exit code {worker.poll()})"
            )
            pid = int(lines[0][1])
            time.sleep(float(rng.uniform(0.0, MAX_DELAY_S)))
            os.kill(pid, signal.SIGKILL)
            worker.stdin.write(f"reap {pid}\n")
            worker.stdin.flush()
            reaped = worker.stdout.readline().split()
            assert reaped == ["reaped", str(int(signal.SIGKILL))], (
                f"seed {SEED} kill {k}: writer ended by itself: {reaped}"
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
        worker.stdin.write("quit\n")
        worker.stdin.flush()
        worker.wait(timeout=10)
    # The test has teeth only if the kills really interrupted writes and work got done between
    # them: both missions were seen, the state changed often, and kills hit mid-write.
    changes = sum(a != b for a, b in itertools.pairwise(seen))
    print(f"kills={KILLS} state changes={changes} kills mid-write={torn_temps} seen={set(seen)}")
    assert {s[0] for s in seen} == {"A", "B"} and {s[1] for s in seen} == {"a", "b"}
    assert changes >= KILLS // 5, f"seed {SEED}: only {changes} state changes in {KILLS} kills"
    assert torn_temps >= 5, f"seed {SEED}: only {torn_temps} kills landed inside a write"
