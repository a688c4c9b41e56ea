"""``usv-sitl run``: the SITL plant as its own process, standing in for the boat's hardware on CAN.

::

    usv-sitl run [--config FILE] [--can-config FILE] [--bus SPEC] [--gateway-port N] [--speedup K]
                 [--seed N] [--calm | --no-waves] [--candump FILE] [--truth-csv FILE]
                 [--duration-s S]

Every step (``--step-s``, default 0.05 s of simulation time):

1. the frames received since the previous step go to the simulated drives
   (:class:`sitl.can_drives.SimulatedDrives`): counter and CRC of every command frame are
   checked, bad frames dropped and counted; the drives' watchdog zeroes the thrust when no valid
   command arrived for its period (≤ 0.3 s of simulation time), as a real ESC does;
2. the plant (:class:`sitl.plant.Plant`) integrates the drives' setpoints over the step;
3. the simulated sensors (:class:`sitl.sensors.SensorSuite`, positions as latitude/longitude
   about the configured home) are polled with the true state, and their measurements go on
   the bus as NMEA 2000 PGNs after a System Time PGN that carries the simulation time
   (:class:`SensorPublisher`), so the autopilot runs on simulation time;
4. each drive publishes its status (delivered thrust, rudder angle, watchdog flag).

The loop is paced to the wall clock × ``--speedup`` (1 = real time), like ArduPilot's
``sim_vehicle.py --speedup``. If the machine cannot keep up, the plant runs as fast as it can
and the shortfall is reported (``behind_s``); it never skips physics. SIGINT/SIGTERM stop it
cleanly: the candump log is flushed, the bus closed, a summary printed, exit 0.
"""

from __future__ import annotations

import argparse
import csv
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from autopilot.config import DEFAULT_CONFIG_PATH, ConfigError, ExplorerConfig, load_config
from autopilot.messages import ActuatorCommand
from autopilot.vehicle.geo import GeoOrigin
from drivers.can_bus import BusOpenError, CanEndpoint, open_bus
from drivers.can_config import CanConfigError, resolve_dbc, with_bus_overrides
from drivers.can_dbc import CanDatabase, load_database
from drivers.can_log import CandumpLogger
from drivers.measurements import GnssFix, HeadingMeasurement, Measurement, YawRateMeasurement
from drivers.nav_can import SID_MODULO, NavAddresses, NavCanEncoder
from sitl.can_config import DEFAULT_SITL_CAN_CONFIG_PATH, SitlCanConfig, load_sitl_can_config
from sitl.can_drives import SimulatedDrives
from sitl.environment import EnvironmentToggles
from sitl.plant import Plant
from sitl.sensors import SensorSuite

# 20 Hz exchange step (the plant integrates it in RK4 steps of 0.01 s). 0.05 s is the period of
# the command frames and of the fastest sensor (rate of turn, 20 Hz) and divides every sensor
# period, so no sensor epoch is quantised; every step costs frames on the bus, and the local
# gateway's frame rate, not the physics, is what limits --speedup.
DEFAULT_STEP_S = 0.05
MAX_SPEEDUP = 100.0
TRUTH_CSV_PERIOD_S = 0.5  # one truth row per 0.5 s of simulation time
READY_LINE = "usv-sitl: running"  # printed to stderr once the plant is on the bus


@dataclass(frozen=True, slots=True)
class PlantCounters:
    """What the plant process did (printed at exit; for tests and logs)."""

    sim_time_s: float  # simulation time reached, s
    steps: int  # physics steps taken
    wall_s: float  # wall-clock time the loop ran, s
    behind_s: float  # largest lag of simulation time behind the paced schedule, in wall s
    commands_accepted: int  # command frames that passed the E2E check
    commands_rejected: int  # command frames dropped (bad CRC, counter, length)
    watchdog_trips: int  # times the drives' watchdog zeroed the thrust
    sensor_frames: int  # PGN frames published (System Time included)


class SensorPublisher:
    """Puts the sensor suite's measurements on the bus, each tied to its time of validity.

    Every physics step sends a System Time PGN with the step's simulation time and a new SID;
    a measurement the suite delivers later (its latency) goes out when it arrives, carrying the
    SID of the step it is valid at, so the receiver recovers its time of validity from the SID
    (NMEA 2000's way of tying data to one instant). SIDs roll over every 253 steps (12.6 s at
    20 Hz), far more than any sensor latency. Frames come from the CAN driver's encoder
    (:class:`drivers.nav_can.NavCanEncoder`); nothing is encoded here.
    """

    def __init__(self, encoder: NavCanEncoder, send: Callable[[can.Message], None],
                 step_s: float) -> None:
        self._enc = encoder
        self._send = send
        self._step_s = step_s
        self._sid = 0
        self._sid_of_step: dict[int, int] = {}
        self.frames_sent = 0
        self.too_late = 0  # measurements older than the SID window (not sent)

    def _out(self, msg: can.Message) -> None:
        self._send(msg)
        self.frames_sent += 1

    def publish(self, t_s: float, measurements: list[Measurement]) -> None:
        """System Time(t_s), then every measurement that arrived by ``t_s``."""
        k = round(t_s / self._step_s)
        sid = self._sid
        self._sid = (sid + 1) % SID_MODULO
        self._sid_of_step[k] = sid
        self._sid_of_step.pop(k - SID_MODULO + 1, None)  # that SID is reused from now on
        self._out(self._enc.system_time(t_s, sid))
        for m in measurements:
            ms = self._sid_of_step.get(round(m.t_s / self._step_s))
            if ms is None:
                self.too_late += 1
                continue
            if isinstance(m, GnssFix):
                self._out(self._enc.cog_sog(m, ms))
                self._out(self._enc.position(m))
            elif isinstance(m, HeadingMeasurement):
                self._out(self._enc.heading(m, ms))
            elif isinstance(m, YawRateMeasurement):
                self._out(self._enc.rate_of_turn(m, ms))
            else:
                raise TypeError(f"cannot publish a {type(m).__name__}")


class PlantNode:
    """One SITL boat on a CAN endpoint, stepped by its caller (no clock here).

    Parameters
    ----------
    cfg
        The vessel configuration (hull, actuators, environment, sensors, home).
    can_cfg
        The plant process's bus, drives and sensors configuration.
    db
        The DBC database.
    endpoint
        The open bus.
    seed
        Seed of the environment and of the sensor noise.
    env_enabled
        False: calm water.
    toggles
        Current, wind and waves switched individually (``--no-waves``), as :class:`Plant` takes
        them.
    step_s
        Physics and sensor step, s of simulation time.
    """

    def __init__(
        self,
        cfg: ExplorerConfig,
        can_cfg: SitlCanConfig,
        db: CanDatabase,
        endpoint: CanEndpoint,
        *,
        seed: int | None = None,
        env_enabled: bool = True,
        toggles: EnvironmentToggles | None = None,
        step_s: float = DEFAULT_STEP_S,
    ) -> None:
        if not (math.isfinite(step_s) and 0.0 < step_s <= 0.1):
            raise ValueError(f"step_s must be in (0, 0.1] s, got {step_s!r}")
        self.step_s = float(step_s)
        seed = cfg.simulation.seed if seed is None else int(seed)
        self.plant = Plant(cfg, seed=seed, env_enabled=env_enabled, toggles=toggles)
        h = cfg.vehicle.home
        self.origin = GeoOrigin(h.latitude_deg, h.longitude_deg, h.altitude_m)
        self.sensors = SensorSuite(cfg, self.origin, seed)
        self.endpoint = endpoint
        self.drives = SimulatedDrives(can_cfg.drives, db, endpoint.send, start_s=0.0)
        s = can_cfg.sensors
        self.can_sensors = SensorPublisher(
            NavCanEncoder(db, s.sim_epoch_utc, NavAddresses(
                gnss=s.gnss_address, compass=s.compass_address, gyro=s.gyro_address)),
            endpoint.send, self.step_s)
        self.steps = 0
        self.watchdog_trips = 0
        self._tripped = True  # before the first valid command the drives hold zero
        self.last_sample = None
        # Simulation time 0 on the bus at once, so a waiting autopilot has a clock.
        self.can_sensors.publish(0.0, [])

    @property
    def t_s(self) -> float:
        return self.plant.t_s

    def step(self) -> None:
        """Frames in → drives → plant → sensors and status out, one physics step."""
        t = self.plant.t_s
        for msg in self.endpoint.poll(0.0):
            self.drives.handle(msg, t)
        sp = self.drives.setpoints(t)
        if sp.watchdog_tripped and not self._tripped:
            self.watchdog_trips += 1
        self._tripped = sp.watchdog_tripped
        cmd = ActuatorCommand(t, sp.thrust_port_N, sp.thrust_stbd_N, sp.rudder_port_rad,
                              sp.rudder_stbd_rad)
        sample = self.plant.step(cmd, self.step_s)
        self.last_sample = sample
        t1 = sample.t_s
        self.can_sensors.publish(t1, self.sensors.poll(t1, sample.state))
        self.drives.publish_status(t1, sample.thrust_port_N, sample.thrust_stbd_N,
                                   sample.rudder_port_rad, sample.rudder_stbd_rad)
        self.steps += 1


class TruthCsv:
    """Ground truth every ``period_s`` of simulation time: t, x, y, ψ, u, v, r, lat, lon."""

    COLUMNS = ("t_s", "x_m", "y_m", "psi_rad", "u_m_s", "v_m_s", "r_rad_s", "lat_deg",
               "lon_deg", "thrust_port_N", "thrust_stbd_N")

    def __init__(self, path: Path, origin: GeoOrigin, period_s: float = TRUTH_CSV_PERIOD_S):
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = path.open("w", newline="", encoding="utf-8")
        self._w = csv.writer(self._f)
        self._w.writerow(self.COLUMNS)
        self._origin = origin
        self._period = period_s
        self._next = 0.0

    def write(self, node: PlantNode) -> None:
        s = node.plant.state
        if s.t_s < self._next - 1e-9:
            return
        self._next += self._period
        lat, lon = self._origin.to_geodetic(s.x_m, s.y_m)
        smp = node.last_sample
        tp, ts = (smp.thrust_port_N, smp.thrust_stbd_N) if smp is not None else (0.0, 0.0)
        self._w.writerow([f"{s.t_s:.3f}", f"{s.x_m:.3f}", f"{s.y_m:.3f}", f"{s.psi_rad:.5f}",
                          f"{s.u_m_s:.4f}", f"{s.v_m_s:.4f}", f"{s.r_rad_s:.5f}",
                          f"{lat:.8f}", f"{lon:.8f}", f"{tp:.1f}", f"{ts:.1f}"])

    def close(self) -> None:
        self._f.close()


def run_paced(
    node: PlantNode,
    speedup: float,
    should_stop: Callable[[], bool],
    *,
    duration_s: float | None = None,
    on_step: Callable[[PlantNode], None] | None = None,
    wall: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> tuple[float, float]:
    """Step ``node`` with simulation time paced to ``wall()`` × ``speedup``.

    Returns (wall seconds run, largest lag behind the schedule in wall seconds). A lag is
    reported, never made up by skipping physics.
    """
    w0 = wall()
    t0 = node.t_s
    behind = 0.0
    while not should_stop() and (duration_s is None or node.t_s < duration_s - 1e-9):
        node.step()
        if on_step is not None:
            on_step(node)
        delay = w0 + (node.t_s - t0) / speedup - wall()
        if delay > 0.0:
            sleep(delay)
        else:
            behind = max(behind, -delay)
    return wall() - w0, behind


# =============================================================================== command line
def add_run_subcommand(sub: argparse._SubParsersAction) -> None:
    """Register ``usv-sitl run`` (see the module docstring)."""
    p = sub.add_parser("run", help="run the SITL plant on the CAN bus (real time or --speedup)",
                       description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG_PATH,
                   help="vessel YAML (default config/explorer.yaml)")
    p.add_argument("--can-config", type=Path, default=DEFAULT_SITL_CAN_CONFIG_PATH,
                   help="the plant's bus, drives and sensors (default config/sitl_can.yaml)")
    p.add_argument("--bus", default=None, metavar="SPEC",
                   help="replace the config's bus: socketcan:CHANNEL (socketcan:vcan0) or "
                        "remote:[HOST:]PORT (the local gateway)")
    p.add_argument("--gateway-port", type=int, default=None, metavar="PORT",
                   help="override the remote gateway's port (bus interface 'remote' only)")
    p.add_argument("--speedup", type=float, default=1.0,
                   help=f"simulation seconds per wall second, 0 < K <= {MAX_SPEEDUP:g} "
                        "(default 1: real time)")
    p.add_argument("--seed", type=int, default=None, help="environment and sensor seed")
    p.add_argument("--calm", action="store_true", help="no current, wind or waves")
    p.add_argument("--no-waves", action="store_true", help="current and wind only")
    p.add_argument("--step-s", type=float, default=DEFAULT_STEP_S,
                   help="exchange step in s of simulation time (default 0.05)")
    p.add_argument("--candump", type=Path, default=None, metavar="FILE",
                   help="write every frame sent and received to a candump .log")
    p.add_argument("--truth-csv", type=Path, default=None, metavar="FILE",
                   help=f"write the ground truth every {TRUTH_CSV_PERIOD_S:g} s of sim time")
    p.add_argument("--duration-s", type=float, default=None,
                   help="stop after this much simulation time (default: until SIGINT)")
    p.set_defaults(func=run_command)


def _check_args(a: argparse.Namespace) -> str | None:
    if not (math.isfinite(a.speedup) and 0.0 < a.speedup <= MAX_SPEEDUP):
        return f"--speedup must be in (0, {MAX_SPEEDUP:g}], got {a.speedup}"
    if not (math.isfinite(a.step_s) and 0.0 < a.step_s <= 0.1):
        return f"--step-s must be in (0, 0.1] s, got {a.step_s}"
    if a.duration_s is not None and not (math.isfinite(a.duration_s) and a.duration_s > 0):
        return f"--duration-s must be a positive number of seconds, got {a.duration_s}"
    if a.gateway_port is not None and not 1024 <= a.gateway_port <= 65535:
        return f"--gateway-port must be in 1024 … 65535, got {a.gateway_port}"
    if a.seed is not None and a.seed < 0:
        return f"--seed must be >= 0, got {a.seed}"
    if a.calm and a.no_waves:
        return "--calm and --no-waves exclude each other (--calm has no waves either)"
    return None


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def run_command(a: argparse.Namespace) -> int:
    """``usv-sitl run``: exit 0 after a clean stop, 2 on bad arguments/config/bus."""
    why = _check_args(a)
    if why is not None:
        _log(f"usv-sitl run: {why}")
        return 2
    try:
        cfg = load_config(a.config)
        can_cfg = load_sitl_can_config(a.can_config)
        can_cfg = with_bus_overrides(can_cfg, a.can_config, a.bus, a.gateway_port)
        db = load_database(resolve_dbc(a.can_config, can_cfg.dbc))
        endpoint = CanEndpoint(open_bus(can_cfg.bus))
    except (ConfigError, CanConfigError, BusOpenError, ValueError, OSError) as exc:
        _log(f"usv-sitl run: {exc}")
        return 2
    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    logger = CandumpLogger(a.candump).attach(endpoint) if a.candump else None
    truth = None
    try:
        node = PlantNode(cfg, can_cfg, db, endpoint, seed=a.seed, env_enabled=not a.calm,
                         toggles=EnvironmentToggles(waves=False) if a.no_waves else None,
                         step_s=a.step_s)
        truth = TruthCsv(a.truth_csv, node.origin) if a.truth_csv else None
        _log(f"{READY_LINE} on {can_cfg.bus.interface} at {a.speedup:g}x real time, step "
             f"{a.step_s:g} s, watchdog {can_cfg.drives.watchdog_period_s:g} s"
             + (", calm water" if a.calm else "")
             + (", no waves" if not (a.calm or node.plant.environment.waves_on) else ""))
        wall_s, behind = run_paced(node, a.speedup, stop.is_set, duration_s=a.duration_s,
                                   on_step=truth.write if truth else None)
        e2e = node.drives.e2e_counts
        c = PlantCounters(
            sim_time_s=node.t_s, steps=node.steps, wall_s=wall_s, behind_s=behind,
            commands_accepted=e2e.accepted, commands_rejected=e2e.rejected,
            watchdog_trips=node.watchdog_trips, sensor_frames=node.can_sensors.frames_sent,
        )
        _log(f"usv-sitl: {c.sim_time_s:.1f} s simulated in {c.wall_s:.1f} s "
             f"({c.sim_time_s / max(c.wall_s, 1e-9):.1f}x), {c.steps} steps, "
             f"commands {c.commands_accepted} accepted / {c.commands_rejected} rejected, "
             f"{c.watchdog_trips} watchdog trip(s), {c.sensor_frames} sensor frames, "
             f"at most {c.behind_s:.2f} s behind")
    finally:
        if truth is not None:
            truth.close()
        if logger is not None:
            logger.close()
        endpoint.close()
    _log("usv-sitl: stopped cleanly")
    return 0
