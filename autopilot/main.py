"""``usv-autopilot``: the vehicle process — MAVLink links, vehicle logic, optional in-process SITL.

::

    usv-autopilot [--config FILE] [--mavlink URL]... [--inprocess-sitl] [--state-dir DIR]
                  [--tlog FILE] [--signing-key FILE] [--rate-hz HZ] [--sitl-seed N]
                  [--sitl-calm]

Runs until SIGINT/SIGTERM, then closes the links, flushes the tlog and exits 0. Bad arguments
or configuration exit 2 with a message naming what was wrong.

This is the real-time wrapper, the one place under ``autopilot/`` that reads the clock
(``time.monotonic`` for the loop, the drivers' Unix time for signing and the tlog); every
component it drives takes the time as an argument. ``sitl.inprocess`` is imported lazily, by
module name, only with ``--inprocess-sitl``: the boat runs without ``sitl/``.
"""

from __future__ import annotations

import argparse
import importlib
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

from autopilot.config import DEFAULT_CONFIG_PATH, ConfigError, ExplorerConfig, load_config
from autopilot.messages import VesselState
from autopilot.vehicle.mission_glue import MissionGlue, make_mission_protocol
from autopilot.vehicle.param_table import ConfigParamSource, ParamTable, explorer_source
from autopilot.vehicle.signing import SigningPolicy
from autopilot.vehicle.vehicle import Vehicle
from autopilot.waypoint_nav import NavStatus, WaypointNav
from drivers.mavlink_link import LinkError, LinkSet
from drivers.mavlink_signing import Signer, SigningKeyError, load_key_file
from mission.params import ParamProtocol, ParamStore
from mission.storage import atomic_write_bytes

DEFAULT_LINK = "udpout:127.0.0.1:14550"  # where QGroundControl and Mission Planner listen
DEFAULT_RATE_HZ = 50.0
SIGNING_KEY_FILE = "signing.key"  # in the state dir, written by SETUP_SIGNING (mode 0600)
PARAMS_FILE = "params.json"


def default_state_dir() -> Path:
    """``$XDG_STATE_HOME/explorer-usv``, else ``~/.local/state/explorer-usv``."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "explorer-usv"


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
    p.add_argument("--inprocess-sitl", action="store_true",
                   help="simulate the boat in this process in real time")
    p.add_argument("--state-dir", type=Path, default=None,
                   help=f"missions, parameters, signing key (default {default_state_dir()})")
    p.add_argument("--tlog", type=Path, default=None, help="write a MAVLink telemetry log")
    p.add_argument("--signing-key", type=Path, default=None,
                   help="MAVLink 2 signing key file: 32 raw bytes, 64 hex digits or a passphrase")
    p.add_argument("--rate-hz", type=float, default=DEFAULT_RATE_HZ,
                   help="main loop rate (default 50 Hz)")
    p.add_argument("--sitl-seed", type=int, default=None, help="environment seed of the SITL")
    p.add_argument("--sitl-calm", action="store_true", help="SITL without current/wind/waves")
    return p


class VehicleRunner:
    """Everything the process runs, built from parsed arguments; :meth:`run` is the loop.

    Tests run it in a thread (``run(stop_event.is_set)``) with a ``udpin:127.0.0.1:0`` link and
    read the bound port from :attr:`links`.
    """

    def __init__(self, args: argparse.Namespace, *, log: Callable[[str], None] | None = None):
        self.log = log or (lambda s: print(s, file=sys.stderr, flush=True))
        if not (math.isfinite(args.rate_hz) and 1.0 <= args.rate_hz <= 500.0):
            raise ValueError(f"--rate-hz {args.rate_hz}: allowed 1 … 500 Hz")
        self.period_s = 1.0 / args.rate_hz
        self.state_dir = Path(args.state_dir) if args.state_dir else default_state_dir()
        self.state_dir.mkdir(parents=True, exist_ok=True)
        cfg = load_config(args.config)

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
        self.mission = MissionGlue(protocol, _origin(self.cfg),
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
        self.nav = WaypointNav(self.cfg)
        self.nav_status: NavStatus | None = None
        self.sitl: Any = None
        if args.inprocess_sitl:
            inprocess = importlib.import_module("sitl.inprocess")
            self.sitl = inprocess.InProcessSitl(
                self.cfg, seed=args.sitl_seed, env_enabled=not args.sitl_calm,
                step_s=inprocess.DEFAULT_STEP_S,
            )
        for n in notices:
            self.log(f"usv-autopilot: {n}")
            self.vehicle.notify(4, n)  # MAV_SEVERITY_WARNING
        self.handle_errors = 0
        self._t0 = time.monotonic()

    # ------------------------------------------------------------------ callbacks
    def _config_changed(self, source: ConfigParamSource, model: BaseModel) -> None:
        if not isinstance(model, ExplorerConfig):
            return
        self.cfg = model
        self.vehicle.configure(model)
        self.nav.configure(model)
        if self.sitl is not None:
            self.sitl.reconfigure(model)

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
    def now(self) -> float:
        return time.monotonic() - self._t0

    def _demand(self, t_s: float, state: VesselState, dt_s: float) -> tuple[float, float]:
        req = self.vehicle.nav_request(t_s)
        w, self.nav_status = self.nav.update(t_s, state, req, dt_s)
        return w.tau_u_N, w.tau_r_Nm

    def step_once(self) -> None:
        t = self.now()
        for inb in self.links.poll():
            try:
                replies = self.vehicle.handle(t, inb.msg, signature=inb.signature,
                                              loopback=inb.loopback, link=inb.link)
            except Exception as exc:  # one bad message must not stop the boat: log, go on
                self.handle_errors += 1
                self.log(f"usv-autopilot: error handling {inb.msg.get_type()} from "
                         f"{inb.link}: {exc!r}")
                continue
            for m in replies:
                self.links.send(m, inb.link)
        nav_state = None
        actuators = None
        if self.sitl is not None:
            nav_state = self.sitl.run_until(t, self._demand)
            actuators = self.sitl.command
        for m in self.vehicle.step(t, nav_state, actuators, self.nav_status):
            self.links.send(m)

    def run(self, should_stop: Callable[[], bool]) -> None:
        next_t = time.monotonic()
        try:
            while not should_stop():
                self.step_once()
                next_t += self.period_s
                delay = next_t - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_t = time.monotonic()  # overran: do not try to make up the lost ticks
        finally:
            self.close()

    def close(self) -> None:
        self.links.close()


def _origin(cfg: ExplorerConfig):
    from autopilot.vehicle.geo import GeoOrigin

    h = cfg.vehicle.home
    return GeoOrigin(h.latitude_deg, h.longitude_deg, h.altitude_m)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        runner = VehicleRunner(args)
    except (ConfigError, LinkError, SigningKeyError, ValueError, OSError) as exc:
        print(f"usv-autopilot: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    runner.log("usv-autopilot: running" + (" with in-process SITL" if runner.sitl else ""))
    runner.run(stop.is_set)
    runner.log("usv-autopilot: stopped cleanly")
    return 0


if __name__ == "__main__":
    sys.exit(main())
