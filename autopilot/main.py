"""``usv-autopilot``: the vehicle process — the control tick, MAVLink links, the hardware.

::

    usv-autopilot [--config FILE] [--mavlink URL]... [--state-dir DIR] [--tlog FILE]
                  [--signing-key FILE] [--rate-hz HZ] [--can CAN_YAML [--bus SPEC]
                  [--gateway-port N] [--candump FILE]]

Runs until SIGINT/SIGTERM, then commands the drives to zero, closes the links, flushes the tlog
and exits 0. Bad arguments or configuration exit 2 with a message naming what was wrong.

This is the real-time wrapper: :class:`VehicleRunner` reads the clock of its
:class:`~autopilot.hardware.VehicleIO` (the monotonic clock on the boat, the plant's simulation
time in SITL), serves the MAVLink links, and runs the control tick
(:class:`autopilot.autopilot.Autopilot`) whenever it is due. Every component it drives takes the
time as an argument. Nothing here knows the simulator: a SITL launcher in ``sitl/`` builds the
runner with its own ``io`` and ``estimator`` (``python -m sitl.inprocess`` runs the plant in
this same loop).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from autopilot.autopilot import Autopilot, Estimator, MissionController, TickOutput
from autopilot.config import DEFAULT_CONFIG_PATH, ConfigError, ExplorerConfig, load_config
from autopilot.control.mpc_kernels import KernelCacheReport
from autopilot.control.mpc_kernels import cache_report as kernel_cache_report
from autopilot.flight_log import FlightLogError, FlightLogWriter, record_from_tick_output
from autopilot.gnc import sat
from autopilot.hardware import NoEstimate, NoHardware, VehicleIO
from autopilot.logs import add_logging_options, configure_logging, level_from_args
from autopilot.messages import ActuatorCommand
from autopilot.mission_mpc import (
    MISSION_CONTROLLERS,
    load_mission_configs,
    make_mission_controller,
)
from autopilot.startup_beacon import SEVERITY_INFO, StartupBeacon
from autopilot.vehicle import reports
from autopilot.vehicle.interfaces import DriveHealth
from autopilot.vehicle.mission_glue import MissionGlue, make_mission_protocol
from autopilot.vehicle.param_table import ConfigParamSource, ParamTable, explorer_source
from autopilot.vehicle.signing import SigningPolicy
from autopilot.vehicle.vehicle import Vehicle
from drivers.mavlink_link import LinkError, LinkSet
from drivers.mavlink_signing import Signer, SigningKeyError, load_key_file
from mission.params import ParamProtocol, ParamStore
from mission.storage import atomic_write_bytes

DEFAULT_LINK = "udpout:127.0.0.1:14550"  # where QGroundControl and Mission Planner listen
DEFAULT_RATE_HZ = 10.0  # control tick: T_s = 0.1 s (Table 3); command frames repeat at 20 Hz
MAX_WAIT_S = 0.02  # the loop serves the links at least every 20 ms of the clock in use
OVERRUN_LOG_INTERVAL_S = 10.0  # at most one "tick overran" log line per interval
HEALTH_CHECK_PERIOD_S = 0.1  # the drives' health is looked at this often (their status: 20 Hz)
# A drive watchdog trip this soon after the tick overran is the stall's own doing (the command
# frames paused): reported in SYS_STATUS, but not a drive failsafe. 2 s covers the watchdog
# period (0.25 s), the status round trip and the catch-up of a plant process that lagged too.
OWN_STALL_WINDOW_S = 2.0
_LOG = logging.getLogger("autopilot.main")
SIGNING_KEY_FILE = "signing.key"  # in the state dir, written by SETUP_SIGNING (mode 0600)
PARAMS_FILE = "params.json"


def default_state_dir() -> Path:
    """``$XDG_STATE_HOME/explorer-usv``, else ``~/.local/state/explorer-usv``."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "explorer-usv"


def add_mission_config_arguments(p: argparse.ArgumentParser) -> None:
    """``--controller-config FILE`` and ``--guidance-config FILE``: the mission controller's own
    files, as usv-autopilot and the tools that start it take them (read with
    :func:`~autopilot.mission_mpc.load_mission_configs`)."""
    p.add_argument("--controller-config", type=Path, default=None, metavar="FILE",
                   help="the RDO-MPC's controller sets (default: the shipped "
                        "config/controller.yaml; `usv-sim show-config controller` prints it to "
                        "start from)")
    p.add_argument("--guidance-config", type=Path, default=None, metavar="FILE",
                   help="guidance and the mission controller's MPC options (default: the "
                        "shipped config/guidance.yaml; `usv-sim show-config guidance`)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="usv-autopilot",
        description="Explorer USV vehicle: MAVLink 2 links, missions, parameters, telemetry.",
    )
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG_PATH,
                   help="vessel/vehicle YAML (default: config/explorer.yaml)")
    p.add_argument("--mavlink", action="append", metavar="URL", default=None,
                   help="add a link: udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT, "
                        f"tcpin:HOST:PORT, serial:DEV[:BAUD] (repeatable; default {DEFAULT_LINK})")
    p.add_argument("--state-dir", type=Path, default=None,
                   help=f"missions, parameters, signing key (default {default_state_dir()})")
    p.add_argument("--tlog", type=Path, default=None, help="write a MAVLink telemetry log")
    p.add_argument("--flight-log", type=Path, default=None, metavar="FILE",
                   help="write the onboard flight log, one row per control tick (a new file; "
                        "`usv-sim plot-log FILE` plots it)")
    p.add_argument("--signing-key", type=Path, default=None,
                   help="MAVLink 2 signing key file: 32 raw bytes, 64 hex digits or a passphrase")
    p.add_argument("--controller", choices=MISSION_CONTROLLERS, default=None,
                   help="mission controller: rdo-mpc (guidance + RDO-MPC) or los-pid (the LOS + "
                        "PID fallback); default vehicle.navigation.controller of the config")
    add_mission_config_arguments(p)
    p.add_argument("--rate-hz", type=float, default=DEFAULT_RATE_HZ,
                   help=f"control tick rate (default {DEFAULT_RATE_HZ:g} Hz)")
    p.add_argument("--can", type=Path, default=None, metavar="CAN_YAML",
                   help="the CAN bus of the drives and sensors (config/can.yaml on the boat, "
                        "config/can_sitl.yaml against usv-sitl); default: no hardware")
    p.add_argument("--bus", default=None, metavar="SPEC",
                   help="replace the CAN_YAML's bus: socketcan:CHANNEL (socketcan:vcan0) or "
                        "remote:[HOST:]PORT (the local gateway)")
    p.add_argument("--gateway-port", type=int, default=None, metavar="PORT",
                   help="override the local gateway's port (bus interface 'remote' only)")
    p.add_argument("--candump", type=Path, default=None, metavar="FILE",
                   help="write every CAN frame sent and received to a candump .log")
    add_logging_options(p, "info")  # a service: its start-up lines are the operator's record
    return p


class VehicleRunner:
    """Everything the process runs, built from parsed arguments; :meth:`run` is the loop.

    Parameters
    ----------
    args
        Parsed :func:`build_parser` arguments.
    io
        The hardware (clock, sensors, drives); default :class:`~autopilot.hardware.NoHardware`.
    estimator
        Sensor messages → estimate; default: none (no sensors, no estimate).
    controller
        The mission controller; default the one ``--controller`` (else the config's
        ``vehicle.navigation.controller``) names: ``rdo-mpc`` or ``los-pid``.
    log
        Where log lines go (default: the ``autopilot.main`` logger, info; problems at warning).

    Tests run it in a thread (``run(stop_event.is_set)``) with a ``udpin:127.0.0.1:0`` link and
    read the bound port from :attr:`links`.
    """

    def __init__(
        self,
        args: argparse.Namespace,
        *,
        io: VehicleIO | None = None,
        estimator: Estimator | None = None,
        controller: MissionController | None = None,
        log: Callable[[str], None] | None = None,
    ):
        self.log = log or _LOG.info
        self.log_problem = log or _LOG.warning
        if not (math.isfinite(args.rate_hz) and 1.0 <= args.rate_hz <= 500.0):
            raise ValueError(f"--rate-hz {args.rate_hz}: allowed 1 … 500 Hz")
        self.period_s = 1.0 / args.rate_hz
        self.io: VehicleIO = io if io is not None else NoHardware()
        self.state_dir = Path(args.state_dir) if args.state_dir else default_state_dir()
        self.state_dir.mkdir(parents=True, exist_ok=True)
        cfg = load_config(args.config)
        # the mission controller's own files, read (and checked) before anything starts
        self.controller_cfg, self.guidance_cfg = load_mission_configs(
            getattr(args, "controller_config", None), getattr(args, "guidance_config", None))

        # Parameters: YAML, then the stored overrides on top.
        self.param_table = ParamTable([explorer_source(cfg)])
        self.param_store = ParamStore(self.state_dir / PARAMS_FILE)
        loaded = self.param_store.load()
        notices = list(loaded.problems)
        applied, problems = self.param_table.load_overrides(loaded.values)
        notices += problems
        self.cfg: ExplorerConfig = self.param_table.sources[0].model  # type: ignore[assignment]
        if applied:
            self.log(f"usv-autopilot: {len(applied)} stored parameter(s) applied from "
                     f"{self.param_store.path}")

        # Signing: --signing-key wins over a key stored by SETUP_SIGNING.
        key = None
        if args.signing_key is not None:
            key = load_key_file(args.signing_key)
        elif (self.state_dir / SIGNING_KEY_FILE).exists():
            key = load_key_file(self.state_dir / SIGNING_KEY_FILE)
        self.signer = Signer(key)
        urls = args.mavlink or [DEFAULT_LINK]
        v = self.cfg.vehicle
        self.links = LinkSet(urls, source_system=v.system_id, source_component=v.component_id,
                             signer=self.signer, tlog_path=args.tlog)
        for url, link in self.links.links.items():
            addr = link.local_address
            self.log(f"usv-autopilot: link {url} open" + (f", bound to {addr[0]}:{addr[1]}"
                                                          if addr else ""))

        protocol = make_mission_protocol(self.state_dir, v)
        for p in protocol.store.problems:
            notices.append(p)
        vehicle_box: list[Vehicle] = []
        self.mission = MissionGlue(protocol, home_origin(self.cfg),
                                   lambda: vehicle_box[0].speed_m_s)
        self.params = ParamProtocol(
            self.param_table.registry, self.param_table.get, self.param_table.apply,
            store=self.param_store, overrides=applied, system_id=v.system_id,
            component_id=v.component_id,
        )
        self.vehicle = Vehicle(
            self.cfg, mission=self.mission, params=self.params,
            signing=SigningPolicy(enabled=self.signer.enabled,
                                  loopback_exempt=v.signing.loopback_exempt),
            on_setup_signing=self._setup_signing,
        )
        vehicle_box.append(self.vehicle)
        self.param_table.on_change.append(self._config_changed)
        build_note = None
        if controller is None:
            name = getattr(args, "controller", None) or v.navigation.controller
            before, t_build = kernel_cache_report(), time.monotonic()
            # a first start without a kernel cache compiles for 20-60 s: keep the stations
            # informed meanwhile (MAV_STATE_BOOT heartbeats, a STATUSTEXT), as ArduPilot does
            beacon = StartupBeacon(self.links.send, lambda: reports.boot_heartbeat(self.vehicle),
                                   self.vehicle.text, f"Initialising: building the {name}")
            with beacon:
                controller = make_mission_controller(
                    name, self.cfg, self.mission.sequencer, home_origin(self.cfg),
                    controller_cfg=self.controller_cfg, guidance_cfg=self.guidance_cfg)
            if name == "rdo-mpc":
                build_note = kernel_build_note(time.monotonic() - t_build, before,
                                               kernel_cache_report())
            if beacon.heartbeats_sent:
                self.log(f"usv-autopilot: {beacon.heartbeats_sent} boot heartbeat(s) and "
                         f"{beacon.texts_sent} STATUSTEXT(s) sent while the {name} was built")
                # the station heard "Initialising": say when it is over, as "ArduPilot Ready"
                self.vehicle.notify(SEVERITY_INFO, f"Ready: the {name} built in "
                                                   f"{time.monotonic() - t_build:.0f} s")
            if beacon.error is not None:
                self.log_problem(f"usv-autopilot: the start-up beacon stopped: {beacon.error}")
        self.autopilot = Autopilot(
            self.cfg, vehicle=self.vehicle,
            estimator=estimator if estimator is not None else NoEstimate(),
            controller=controller, period_s=self.period_s,
        )
        if build_note:
            self.log(f"usv-autopilot: {build_note}")
        for n in notices:
            self.log(f"usv-autopilot: {n}")
            self.vehicle.notify(4, n)  # MAV_SEVERITY_WARNING
        self.handle_errors = 0
        self._pending: list[Any] = []  # measurements received since the last tick
        self._overruns_logged = 0
        self._last_overrun_log = -math.inf
        self.last_output: TickOutput | None = None
        self._t_last = 0.0
        self._t_first: float | None = None
        self._drives: DriveHealth | None = None
        self._last_overrun_s = -math.inf  # the last tick that started a period or more late
        self._next_health_s = -math.inf
        self.flight_log: FlightLogWriter | None = None
        if getattr(args, "flight_log", None) is not None:  # last: nothing after it can fail
            try:
                self.flight_log = FlightLogWriter(args.flight_log, meta={
                    "source": "usv-autopilot", "controller": self.autopilot.controller.name,
                    "rate_hz": args.rate_hz})
            except FlightLogError:
                self.links.close()
                raise
            self.log(f"usv-autopilot: flight log {args.flight_log}")

    # ------------------------------------------------------------------ callbacks
    def _config_changed(self, source: ConfigParamSource, model: BaseModel) -> None:
        if not isinstance(model, ExplorerConfig):
            return
        self.cfg = model
        self.autopilot.configure(model)  # vehicle, controller and allocation

    def _setup_signing(self, key: bytes, initial_timestamp: int) -> None:
        self.signer.set_key(key, initial_timestamp)
        path = self.state_dir / SIGNING_KEY_FILE
        if self.signer.enabled:
            atomic_write_bytes(path, key)
            os.chmod(path, 0o600)
        elif path.exists():
            path.unlink()
        self.log("usv-autopilot: signing " + ("key set by SETUP_SIGNING" if self.signer.enabled
                                              else "disabled by SETUP_SIGNING"))

    # ------------------------------------------------------------------ loop
    def now(self) -> float | None:
        """The clock the autopilot runs on (the io's)."""
        return self.io.now()

    def step_once(self) -> None:
        """Serve the links, collect sensor messages, and run the tick if it is due."""
        t = self.io.now()
        self._pending.extend(self.io.poll())
        if t is None:
            # No time yet (simulation time before the plant's first System Time): the links
            # wait in their sockets; the vehicle starts with the clock.
            return
        if self._t_first is None:
            self._t_first = t
            self.log(f"usv-autopilot: clock started at {self.io.clock_name} time {t:.3f} s")
        self._t_last = t
        link_t = self._link_now()
        self._serve_links(t, link_t)
        if not self.autopilot.due(t):
            return
        pending, self._pending = self._pending, []
        out = self.autopilot.step(t, pending, self._drive_health(t), link_t_s=link_t)
        st = out.status
        if st.missed_periods:
            self._last_overrun_s = t
        self.io.send(out.t_s, out.command, out.armed, st.overruns)
        for m in out.mavlink:
            self.links.send(m)
        self.last_output = out
        if self.flight_log is not None:
            self.flight_log.write(record_from_tick_output(out, self.autopilot.controller))
        if (st.overruns > self._overruns_logged
                and t - self._last_overrun_log >= OVERRUN_LOG_INTERVAL_S):
            self.log_problem(
                f"usv-autopilot: control tick overran its deadline {st.overruns} time(s) "
                f"({st.missed_periods_total} period(s) missed of {st.tick} ticks)")
            self._overruns_logged, self._last_overrun_log = st.overruns, t
        for ev in self.vehicle.failsafes.take_unlogged():
            what = ("mission finished" if ev.name == "mission" else
                    f"failsafe {ev.name} {'triggered' if ev.active else 'cleared'}")
            log = self.log_problem if ev.active and ev.name != "mission" else self.log
            log(f"usv-autopilot: t={ev.t_s:.2f} s {what}: {ev.reason} → {ev.action}, "
                f"mode {ev.mode}")

    def _drive_health(self, t: float) -> DriveHealth | None:
        """The drives' health from the hardware (None: no drives on a bus); the vehicle's drive
        failsafe announces and logs every change of it."""
        if t >= self._next_health_s:
            self._next_health_s = t + HEALTH_CHECK_PERIOD_S
            h = self.io.health()
            if "thrusters_ok" not in h:
                self._drives = None
            else:
                ok = bool(h["thrusters_ok"])
                # "starting": before the drives' first status is due (not a fault, not OK)
                starting = bool(h.get("thrusters_starting")) or h.get("thrusters") in (
                    "no time yet", "starting")
                own_stall = (bool(h.get("thrusters_watchdog_only"))
                             and t - self._last_overrun_s <= OWN_STALL_WINDOW_S)
                self._drives = DriveHealth(t, ok, starting,
                                           "ok" if ok else str(h.get("thrusters", "")), own_stall)
        return self._drives

    def _link_now(self) -> float | None:
        """Now on the links' clock: the wall clock when the autopilot runs on simulation time.
        A station (QGroundControl, MAVSDK, MAVProxy) beats once a second of *its* time; on a
        plant K times faster than real time its heartbeats are K s apart in simulation time,
        so the GCS failsafe (FS_GCS_TIMEOUT, 5 s) and the MANUAL_CONTROL timeout count the
        station's silence on the wall clock. On the boat's wall clock: the same clock (None)."""
        return self.io.wall_now() if self.io.clock_name == "sim" else None

    def _serve_links(self, t: float, link_t: float | None = None) -> None:
        for inb in self.links.poll():
            try:
                replies = self.autopilot.handle(t, inb.msg, signature=inb.signature,
                                                loopback=inb.loopback, link=inb.link,
                                                link_t_s=link_t)
            except Exception as exc:  # one bad message must not stop the boat: log, go on
                self.handle_errors += 1
                self.log_problem(f"usv-autopilot: error handling {inb.msg.get_type()} from "
                                 f"{inb.link}: {exc!r}")
                continue
            for m in replies:
                self.links.send(m, inb.link)

    def run(self, should_stop: Callable[[], bool]) -> None:
        """The loop until ``should_stop()``; then :meth:`close`."""
        try:
            while not should_stop():
                self.step_once()
                now = self.io.now()
                delay = MAX_WAIT_S if now is None else self.autopilot.schedule.next_due_s - now
                self.io.wait(sat(delay, 0.0, MAX_WAIT_S))
        finally:
            self.close()

    def tick_report(self) -> str:
        s = self.autopilot.schedule
        return (f"{s.ticks} control ticks at {1.0 / s.period_s:g} Hz on the {self.io.clock_name} "
                f"clock, {s.overruns} overrun(s), {s.missed_periods_total} period(s) missed")

    def close(self) -> None:
        """Drives to zero and disabled, hardware released, links closed (tlog flushed)."""
        try:
            zero = ActuatorCommand(self._t_last, 0.0, 0.0, 0.0, 0.0)
            self.io.send(zero.t_s, zero, False, self.autopilot.schedule.overruns)
        finally:
            try:
                self.io.close()
            finally:
                try:
                    if self.flight_log is not None:
                        self.flight_log.close()
                finally:
                    self.links.close()


def kernel_build_note(build_s: float, before: KernelCacheReport,
                      after: KernelCacheReport) -> str:
    """The start-up line on the RDO-MPC's compiled kernels: built in ``build_s``, and whether
    they were compiled now or loaded from numba's cache (the counts between ``before`` and
    ``after``). A first start compiles for tens of seconds (minutes on a slow computer), with
    the drives held at zero by their watchdog meanwhile; a cache folder that does not persist
    makes every start do so."""
    compiled = after.compiled - before.compiled
    loaded = after.loaded - before.loaded
    where = f" in {after.cache_dir}" if after.cache_dir else ""
    head = f"mission controller rdo-mpc built in {build_s:.1f} s"
    if compiled:
        return (f"{head}: {compiled} kernel(s) compiled now, {loaded} loaded from numba's cache; "
                f"kept{where} for the next start (if that folder does not persist, every start "
                "compiles: set NUMBA_CACHE_DIR, docs/deployment.md)")
    if loaded:
        return f"{head}: its {loaded} kernel(s) loaded from numba's cache{where}"
    return f"{head}: its kernels were already compiled in this process"


def home_origin(cfg: ExplorerConfig):
    """The local NED frame's origin: the config's home (``vehicle.home``)."""
    from autopilot.vehicle.geo import GeoOrigin

    h = cfg.vehicle.home
    return GeoOrigin(h.latitude_deg, h.longitude_deg, h.altitude_m)


def can_hardware(args: argparse.Namespace, cfg: ExplorerConfig) -> tuple[VehicleIO, Estimator]:
    """The CAN bus of ``--can`` and the navigation filter on its sensors."""
    from autopilot.can_io import CanIO
    from autopilot.estimation import NavigationFilter
    from drivers.can_config import load_can_config, with_bus_overrides

    can_cfg = with_bus_overrides(load_can_config(args.can), args.can, args.bus,
                                 args.gateway_port)
    io = CanIO(can_cfg, args.can, candump=args.candump)
    return io, NavigationFilter(cfg, home_origin(cfg))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    configure_logging(level_from_args(args))
    io = None
    try:
        if args.can is None and (args.gateway_port is not None or args.candump is not None
                                 or args.bus is not None):
            raise ValueError("--bus, --gateway-port and --candump need --can CAN_YAML")
        io, estimator = (can_hardware(args, load_config(args.config)) if args.can is not None
                         else (None, None))
        runner = VehicleRunner(args, io=io, estimator=estimator)
    except (ConfigError, LinkError, SigningKeyError, ValueError, OSError, RuntimeError) as exc:
        if io is not None:
            io.close()
        print(f"usv-autopilot: {exc}", file=sys.stderr)
        return 2
    return run_until_signal(runner)


def run_until_signal(runner: VehicleRunner) -> int:
    """Run ``runner`` until SIGINT/SIGTERM; exit status 0 after a clean stop."""
    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    runner.log(f"usv-autopilot: running on the {runner.io.clock_name} clock, control tick "
               f"{1.0 / runner.period_s:g} Hz, controller {runner.autopilot.controller.name}")
    runner.run(stop.is_set)
    runner.log(f"usv-autopilot: {runner.tick_report()}")
    runner.log("usv-autopilot: stopped cleanly")
    return 0


if __name__ == "__main__":
    sys.exit(main())
