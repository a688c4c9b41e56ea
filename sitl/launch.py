"""Start the SITL system as separate processes: CAN gateway, ``usv-sitl run``, ``usv-autopilot``.

::

    with SitlSystem(Path("runs/x"), speedup=2.0, seed=3) as system:
        port = system.mavlink_port          # the autopilot's udpin port on 127.0.0.1
        ...                                 # a ground station talks to it

Each process's stderr goes to a file in the run directory (``gateway``'s to a temporary file,
``sitl.err``, ``autopilot.err``): a chatty process never blocks on a full pipe, and the logs
stay for the report. :meth:`SitlSystem.stop` stops them in the order a boat would be shut down:
the autopilot first (it commands zero thrust with the drives disabled and flushes its logs),
then the plant, then the gateway; each gets SIGINT and a deadline before SIGKILL.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from drivers.can_gateway import GatewayProcess
from explorer_config import default_path

ROOT = Path(__file__).resolve().parent.parent
CAN_SITL_CONFIG = default_path("can_sitl.yaml")  # shipped as package data
SITL_READY = r"usv-sitl: running"
AUTOPILOT_PORT = r"bound to 127\.0\.0\.1:(\d+)"
# Start-up imports filterpy (and with it scipy.stats): tens of seconds on a loaded machine.
START_TIMEOUT_S = 120.0


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def wait_for_line(proc: subprocess.Popen, log: Path, pattern: str,
                  timeout_s: float) -> re.Match[str]:
    """Poll ``log`` until ``pattern`` appears; RuntimeError (with the log) if the process ends
    or ``timeout_s`` passes first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = re.search(pattern, log.read_text(errors="replace"))
        if m:
            return m
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    raise RuntimeError(f"{log.name}: {pattern!r} did not appear within {timeout_s:g} s "
                       f"(exit status {proc.poll()}):\n{log.read_text(errors='replace')[-3000:]}")


def stop_process(proc: subprocess.Popen, timeout_s: float = 20.0) -> int:
    """SIGINT, then SIGKILL after ``timeout_s``; the exit status (−9 when killed)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)
        return -9


@dataclass
class ExitCodes:
    autopilot: int | None
    sitl: int | None
    gateway: int | None


class SitlSystem:
    """The gateway, the plant process and the autopilot process, started and stopped together.

    Parameters
    ----------
    run_dir
        Where the logs go (created).
    speedup
        The plant's ``--speedup``.
    seed
        The plant's seed (None: the config's).
    calm
        Calm water.
    no_waves
        Current and wind only (the plant's ``--no-waves``).
    rate_hz
        The autopilot's control tick rate.
    candump
        Both processes write ``sitl.log`` / ``autopilot.log`` (candump format).
    truth_csv
        The plant writes ``truth.csv`` (ground truth every 0.5 s of simulation time).
    mavlink
        The autopilot's MAVLink links (default a ``udpin`` on a free port of 127.0.0.1,
        reported as :attr:`mavlink_port`).
    autopilot_args
        More ``usv-autopilot`` arguments.
    bus
        A ``--bus`` spec for both processes instead of the local gateway, e.g.
        ``"socketcan:vcan0"`` (then no gateway is started).
    """

    def __init__(
        self,
        run_dir: Path,
        *,
        speedup: float = 1.0,
        seed: int | None = None,
        calm: bool = False,
        no_waves: bool = False,
        rate_hz: float | None = None,
        candump: bool = True,
        truth_csv: bool = True,
        mavlink: tuple[str, ...] = ("udpin:127.0.0.1:0",),
        autopilot_args: tuple[str, ...] = (),
        bus: str | None = None,
        start_timeout_s: float = START_TIMEOUT_S,
    ) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.speedup = speedup
        self.seed = seed
        self.calm = calm
        self.no_waves = no_waves
        self.rate_hz = rate_hz
        self.candump = candump
        self.truth_csv = truth_csv
        self.mavlink = mavlink
        self.autopilot_args = autopilot_args
        self.bus = bus
        self.start_timeout_s = start_timeout_s
        self.gateway = GatewayProcess() if bus is None else None
        self.sitl: subprocess.Popen | None = None
        self.autopilot: subprocess.Popen | None = None
        self.mavlink_port: int | None = None
        self.sitl_log = self.run_dir / "sitl.err"
        self.autopilot_log = self.run_dir / "autopilot.err"

    def _spawn(self, cmd: list[str], log: Path) -> subprocess.Popen:
        with log.open("w") as f:
            return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=f, env=_env(),
                                    cwd=ROOT)

    def sitl_command(self, bus_args: list[str]) -> list[str]:
        """The plant process's command line (``usv-sitl run`` on ``bus_args``)."""
        d = self.run_dir
        sitl = [sys.executable, "-m", "sitl.sitl_cli", "run", *bus_args,
                "--speedup", f"{self.speedup:g}"]
        if self.seed is not None:
            sitl += ["--seed", str(self.seed)]
        if self.calm:
            sitl.append("--calm")
        if self.no_waves:
            sitl.append("--no-waves")
        if self.candump:
            sitl += ["--candump", str(d / "sitl.log")]
        if self.truth_csv:
            sitl += ["--truth-csv", str(d / "truth.csv")]
        return sitl

    def start(self) -> SitlSystem:
        """Start all three; returns when the autopilot's MAVLink port is known."""
        try:
            d = self.run_dir
            if self.gateway is not None:
                self.gateway.start()
                bus_args = ["--gateway-port", str(self.gateway.port)]
            else:
                bus_args = ["--bus", str(self.bus)]
            sitl = self.sitl_command(bus_args)
            self.sitl = self._spawn(sitl, self.sitl_log)
            wait_for_line(self.sitl, self.sitl_log, SITL_READY, self.start_timeout_s)
            ap = [sys.executable, "-m", "autopilot.main", "--can", str(CAN_SITL_CONFIG),
                  *bus_args, "--state-dir", str(d / "state")]
            for url in self.mavlink:
                ap += ["--mavlink", url]
            if self.rate_hz is not None:
                ap += ["--rate-hz", f"{self.rate_hz:g}"]
            if self.candump:
                ap += ["--candump", str(d / "autopilot.log")]
            ap += list(self.autopilot_args)
            self.autopilot = self._spawn(ap, self.autopilot_log)
            if any(u.startswith(("udpin:", "udp:", "tcpin:")) for u in self.mavlink):
                m = wait_for_line(self.autopilot, self.autopilot_log, AUTOPILOT_PORT,
                                  self.start_timeout_s)
                self.mavlink_port = int(m.group(1))
            else:
                wait_for_line(self.autopilot, self.autopilot_log, r"usv-autopilot: running",
                              self.start_timeout_s)
        except BaseException:
            self.stop()
            raise
        return self

    def clock_start_s(self) -> float | None:
        """The simulation time at which the autopilot's clock (and its boot time) started."""
        m = re.search(r"clock started at sim time ([0-9.]+) s", self.autopilot_log.read_text())
        return float(m.group(1)) if m else None

    def stop(self) -> ExitCodes:
        """Autopilot, plant, gateway: SIGINT each, in that order."""
        rc_ap = stop_process(self.autopilot) if self.autopilot is not None else None
        rc_sitl = stop_process(self.sitl) if self.sitl is not None else None
        rc_gw = self.gateway.stop() if self.gateway is not None else None
        self.autopilot = self.sitl = None
        return ExitCodes(rc_ap, rc_sitl, rc_gw)

    def __enter__(self) -> SitlSystem:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
