"""Bus benchmark: frame latency and sustained rate between two processes on the gateway.

The sender (this process) and a receiver subprocess connect to one local gateway
(:mod:`drivers.can_gateway`). The sender stamps ``time.monotonic_ns()`` just before
``bus.send``; the receiver stamps the same clock (CLOCK_MONOTONIC is system-wide on Linux)
when ``bus.recv`` hands it the frame, so the latency is one-way, as an application sees it.

Phases:

1. **latency**: ``frames`` frames paced at ``rate_hz`` (default 20 Hz, the command rate).
2. **throughput**: steps of rising rate, ``step_s`` each. A step is *sustained* when every
   frame arrived and its p99 latency stayed under ``backlog_ms`` (a growing queue shows as
   rising latency long before anything is dropped: the gateway buffers without bound).
   ``frames_per_s`` is the highest achieved send rate of a sustained step.

Timing depends on the machine and its load: the numbers are reported, never asserted.
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import can
import numpy as np

from drivers.can_bus import RemoteBusConfig, open_bus
from drivers.can_gateway import GatewayProcess

BENCH_ID = 0x1CFF7020  # priority 7, proprietary-B PGN 0xFF70, source 0x20: lowest priority
READY_ID = 0x1CFF7121
STOP_ID = 0x1CFF7220
_PAYLOAD = struct.Struct("<IBxxx")  # sequence number, phase


def _stats_ms(lat_ns: np.ndarray) -> dict[str, float | int]:
    if lat_ns.size == 0:
        return {"n": 0}
    ms = lat_ns / 1e6
    return {"n": int(ms.size), "median": float(np.median(ms)),
            "p99": float(np.percentile(ms, 99)), "max": float(ms.max()),
            "min": float(ms.min())}


def receiver_main(url: str, out_path: str) -> int:
    """Receiver subprocess: record (phase, seq, t_ns) of every bench frame until STOP."""
    host, port = url.removeprefix("ws://").rstrip("/").rsplit(":", 1)
    bus = open_bus(RemoteBusConfig(interface="remote", host=host, port=int(port)))
    recv = bus.recv
    records: list[tuple[int, int, int]] = []
    try:
        bus.send(can.Message(arbitration_id=READY_ID, is_extended_id=True, data=b""))
        while True:
            msg = recv(1.0)
            now = time.monotonic_ns()
            if msg is None:
                continue
            if msg.arbitration_id == BENCH_ID:
                seq, phase = _PAYLOAD.unpack(msg.data)
                records.append((phase, seq, now))
            elif msg.arbitration_id == STOP_ID:
                break
            elif msg.arbitration_id == READY_ID + 0x100:  # ping: answer READY again
                bus.send(can.Message(arbitration_id=READY_ID, is_extended_id=True, data=b""))
    finally:
        np.save(out_path, np.array(records, dtype=np.int64).reshape(-1, 3))
        bus.shutdown()
    return 0


def _pace(bus: can.BusABC, phase: int, n: int, rate_hz: float | None,
          sent: list[tuple[int, int, int]], seq0: int) -> float:
    """Send ``n`` frames at ``rate_hz`` (None: as fast as possible); returns the duration."""
    period_ns = None if rate_hz is None else int(1e9 / rate_hz)
    t_start = time.monotonic_ns()
    for i in range(n):
        if period_ns is not None:
            # Sleep, never spin: a spinning sender steals the CPU the gateway and the receiver
            # need on a small machine and shows up as their latency. Late wake-ups only shift
            # the send time, which is what is stamped.
            delay_ns = t_start + i * period_ns - time.monotonic_ns()
            if delay_ns > 0:
                time.sleep(delay_ns / 1e9)
        seq = seq0 + i
        msg = can.Message(arbitration_id=BENCH_ID, is_extended_id=True,
                          data=_PAYLOAD.pack(seq, phase))
        t = time.monotonic_ns()
        bus.send(msg)
        sent.append((phase, seq, t))
    return (time.monotonic_ns() - t_start) / 1e9


def run_bench(frames: int = 600, rate_hz: float = 20.0,
              steps_hz: Sequence[float] = (250.0, 500.0, 1000.0, 2000.0, 4000.0),
              step_s: float = 1.0, backlog_ms: float = 10.0,
              drain_s: float = 1.0) -> dict:
    """Run both phases on a fresh gateway; return the results as a JSON-able dict.

    Parameters
    ----------
    frames : int
        Frames in the latency phase (≥ 10).
    rate_hz : float
        Rate of the latency phase (> 0, ≤ 1000).
    steps_hz : sequence of float
        Throughput-phase target rates, rising.
    step_s : float
        Duration of each throughput step.
    backlog_ms : float
        p99 latency above which a step is not "sustained".
    drain_s : float
        Pause after each phase so the receiver catches up before the next.
    """
    if frames < 10:
        raise ValueError(f"frames must be >= 10, got {frames}")
    if not 0.0 < rate_hz <= 1000.0:
        raise ValueError(f"rate_hz must be in (0, 1000], got {rate_hz}")
    if any(r <= 0 for r in steps_hz) or list(steps_hz) != sorted(steps_hz):
        raise ValueError(f"steps_hz must be positive and rising, got {list(steps_hz)}")
    if step_s <= 0:
        raise ValueError(f"step_s must be > 0, got {step_s}")
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH")) if p)
    with GatewayProcess() as gw, tempfile.TemporaryDirectory(prefix="bench-bus-") as tmp:
        out_path = os.path.join(tmp, "recv.npy")
        child = subprocess.Popen([sys.executable, "-m", "sitl.bus_bench", "--receiver",
                                  gw.url or "", out_path], env=env)
        bus = open_bus(gw.bus_config)
        try:
            deadline = time.monotonic() + 20.0
            ready = False
            while time.monotonic() < deadline and not ready:
                msg = bus.recv(0.2)
                ready = msg is not None and msg.arbitration_id == READY_ID
                if not ready:  # the receiver may have said READY before we connected
                    bus.send(can.Message(arbitration_id=READY_ID + 0x100, is_extended_id=True,
                                         data=b""))
            if not ready:
                raise RuntimeError("bench receiver did not come up within 20 s")
            while bus.recv(0.05) is not None:  # swallow duplicate READYs
                pass
            sent: list[tuple[int, int, int]] = []
            durations: dict[int, float] = {}
            durations[0] = _pace(bus, 0, frames, rate_hz, sent, 0)
            time.sleep(drain_s)
            seq = frames
            for k, hz in enumerate(steps_hz, start=1):
                n = max(1, round(hz * step_s))
                durations[k] = _pace(bus, k, n, hz, sent, seq)
                seq += n
                time.sleep(drain_s)
            bus.send(can.Message(arbitration_id=STOP_ID, is_extended_id=True, data=b""))
            child.wait(30)
        finally:
            bus.shutdown()
            if child.poll() is None:
                child.kill()
                child.wait()
        recv = np.load(out_path)
    sent_arr = np.array(sent, dtype=np.int64)
    recv_t = {int(s): int(t) for _, s, t in recv}

    def phase_result(phase: int) -> dict:
        rows = sent_arr[sent_arr[:, 0] == phase]
        lat = np.array([recv_t[int(s)] - int(t) for _, s, t in rows if int(s) in recv_t],
                       dtype=np.int64)
        return {"sent": int(rows.shape[0]), "received": int(lat.size),
                "lost": int(rows.shape[0] - lat.size), "latency_ms": _stats_ms(lat),
                "achieved_hz": float(rows.shape[0] / durations[phase])
                if durations[phase] > 0 else None}

    lat_phase = phase_result(0)
    steps = []
    best = None
    for k, hz in enumerate(steps_hz, start=1):
        r = phase_result(k)
        r["target_hz"] = float(hz)
        p99 = r["latency_ms"].get("p99")
        r["sustained"] = bool(r["lost"] == 0 and p99 is not None and p99 <= backlog_ms)
        if r["sustained"]:
            best = r["achieved_hz"] if best is None else max(best, r["achieved_hz"])
        steps.append(r)
    return {
        "transport": "python-can-remote gateway on 127.0.0.1 (virtual bus), two processes",
        "latency_ms": {**lat_phase["latency_ms"], "rate_hz": rate_hz},
        "latency_lost": lat_phase["lost"],
        "frames_per_s": best,
        "backlog_ms": backlog_ms,
        "steps": steps,
        "target_p99_ms": 1.0,
        "python": sys.version.split()[0],
        "python_can": can.__version__,
        "cpu_count": os.cpu_count(),
        "loadavg_1min": os.getloadavg()[0],
    }


def main(argv: list[str] | None = None) -> int:
    """Entry for the receiver subprocess (``python -m sitl.bus_bench --receiver URL OUT``)."""
    parser = argparse.ArgumentParser(prog="python -m sitl.bus_bench")
    parser.add_argument("--receiver", nargs=2, metavar=("URL", "OUT"), required=True)
    args = parser.parse_args(argv)
    return receiver_main(*args.receiver)


if __name__ == "__main__":
    sys.exit(main())
