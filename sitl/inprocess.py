"""The plant and the autopilot in one process: the in-process SITL launcher and a lockstep loop.

::

    python -m sitl.inprocess [usv-autopilot options] [--seed N] [--calm] [--speedup K]
                             [--direct] [--candump FILE]

runs the boat's own real-time loop (:class:`autopilot.main.VehicleRunner`, the same MAVLink
links and the same control tick, :class:`autopilot.autopilot.Autopilot`) with the plant in the
same process as its hardware, on the plant's simulation time, which follows the wall clock ×
``speedup``. By default (:class:`InProcessCanPlant`) the plant's drives and sensors and the
boat's CAN drivers share a python-can ``virtual`` bus, and the autopilot flies on its
navigation filter: every code path of the boat but the transport. ``--direct``
(:class:`InProcessPlant`) hands the plant's ground truth to the tick and its commands to the
plant, for fast tests of the MAVLink side. The plant is the physical boat: a PARAM_SET of a
thruster limit changes the autopilot's allocation, not the plant's actuators.

:func:`run_lockstep` is the deterministic form for tests and studies: plant → autopilot tick →
plant, no clock at all.

The composition lives here, in ``sitl/``: nothing under ``autopilot/`` imports this module.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.autopilot import Autopilot, TickOutput
from autopilot.config import ConfigError, ExplorerConfig
from autopilot.logs import configure_logging, level_from_args
from autopilot.main import VehicleRunner, build_parser, run_until_signal
from autopilot.messages import ActuatorCommand, VesselState
from drivers.mavlink_link import LinkError
from drivers.mavlink_signing import SigningKeyError
from explorer_config import default_path
from sitl.environment import EnvironmentToggles
from sitl.plant import Plant

CAN_SITL_CONFIG_PATH = default_path("can_sitl.yaml")  # shipped as package data
DEFAULT_STEP_S = 0.02  # 50 Hz physics step (2 internal RK4 steps of 0.01 s)
MAX_CATCH_UP_STEPS = 50  # per call: after a stall, catch up over several loop iterations
MAX_SPEEDUP = 50.0

ZERO = ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class TruthEstimate:
    """The plant's ground truth presented as a navigation estimate."""

    t_s: float  # time of the state, s (simulation time)
    state: VesselState  # true pose (NED) and velocity (body)
    xy_valid: bool = True  # ground truth: always usable
    heading_valid: bool = True


class TruthPassthrough:
    """An estimator that returns the newest ground-truth :class:`VesselState` pushed into it."""

    def __init__(self) -> None:
        self._state: VesselState | None = None

    def push(self, m: Any) -> None:
        if not isinstance(m, VesselState):
            raise ValueError(
                f"TruthPassthrough takes the plant's VesselState, got a {type(m).__name__}"
            )
        if self._state is None or m.t_s >= self._state.t_s:
            self._state = m

    def estimate(self, t_s: float) -> TruthEstimate | None:
        return None if self._state is None else TruthEstimate(self._state.t_s, self._state)


class InProcessPlant:
    """The plant as the autopilot's hardware, on simulation time that follows the wall clock.

    Parameters
    ----------
    cfg
        Validated configuration (the plant's hull, actuators and environment).
    seed
        Environment seed (default ``cfg.simulation.seed``).
    env_enabled
        False: calm water (no current, wind or waves).
    step_s
        Fixed physics step, a whole multiple of the plant's internal step.
    speedup
        Simulation seconds per wall-clock second (1 = real time).
    eta0
        Initial pose (x north m, y east m, ψ rad) in the local NED frame.
    wall
        The wall clock (seconds, monotonic); injectable for tests.
    """

    clock_name = "sim"

    def __init__(
        self,
        cfg: ExplorerConfig,
        *,
        seed: int | None = None,
        env_enabled: bool = True,
        step_s: float = DEFAULT_STEP_S,
        speedup: float = 1.0,
        eta0: tuple[float, float, float] = (0.0, 0.0, 0.0),
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (math.isfinite(step_s) and step_s > 0):
            raise ValueError(f"step_s must be a finite number of seconds > 0, got {step_s!r}")
        if not (math.isfinite(speedup) and 0.0 < speedup <= MAX_SPEEDUP):
            raise ValueError(f"speedup must be in (0, {MAX_SPEEDUP:g}], got {speedup!r}")
        self.step_s = float(step_s)
        self.speedup = float(speedup)
        self.plant = Plant(cfg, seed=seed, eta0=eta0, env_enabled=env_enabled)
        self.command = ZERO
        self.armed = False
        self.lagging_calls = 0
        self._wall = wall
        self._w0 = wall()
        self._out: list[VesselState] = [self.plant.state]

    def _advance(self) -> None:
        target = (self._wall() - self._w0) * self.speedup
        n = 0
        while self.plant.t_s + self.step_s <= target + 1e-9:
            if n >= MAX_CATCH_UP_STEPS:
                # Behind the wall clock (a stall): give the loop back so the links stay
                # served, and catch up over the next calls.
                self.lagging_calls += 1
                break
            self.plant.step(self.command, self.step_s)
            self._out.append(self.plant.state)
            n += 1

    # ---------------------------------------------------------------- VehicleIO
    def now(self) -> float:
        self._advance()
        return self.plant.t_s

    def wall_now(self) -> float:
        return self._wall()

    def poll(self) -> list[Any]:
        out, self._out = self._out, []
        return out

    def send(self, t_s: float, command: ActuatorCommand, armed: bool, overruns: int = 0) -> None:
        self.armed = bool(armed)
        self.command = command if armed else ZERO

    def wait(self, timeout_s: float) -> None:
        if timeout_s > 0:
            time.sleep(timeout_s / self.speedup)

    def health(self) -> dict[str, Any]:
        return {"sim_time_s": self.plant.t_s, "lagging_calls": self.lagging_calls}

    def close(self) -> None:
        self.command = ZERO


class InProcessCanPlant:
    """The SITL plant process's node and the boat's CAN hardware on one virtual bus, here.

    The plant side is :class:`sitl.plant_process.PlantNode` (drives with E2E check and
    watchdog, sensors as NMEA 2000 PGNs, System Time) on one endpoint of a python-can
    ``virtual`` channel; the autopilot side is :class:`autopilot.can_io.CanIO` (the boat's sensor
    and thruster drivers) on another endpoint of the same channel. The plant follows the wall
    clock × ``speedup``; the autopilot's clock is the simulation time it reads off the bus.
    Every frame crosses the same codecs as on the boat.

    Parameters
    ----------
    cfg
        Validated vessel configuration.
    seed, env_enabled, speedup, wall
        As :class:`InProcessPlant`.
    toggles
        Current, wind and waves switched individually (``usv-demo --no-waves``), as
        :class:`~sitl.plant.Plant` takes them.
    candump
        Candump ``.log`` of the autopilot's side of the bus (None: none).
    channel
        The virtual channel name (unique per instance by default).
    """

    clock_name = "sim"
    _instances = 0

    def __init__(
        self,
        cfg: ExplorerConfig,
        *,
        seed: int | None = None,
        env_enabled: bool = True,
        toggles: EnvironmentToggles | None = None,
        speedup: float = 1.0,
        candump: Path | None = None,
        channel: str | None = None,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        # Imported here: the --direct path stays free of the CAN stack.
        from autopilot.can_io import CanIO
        from drivers.can_bus import CanEndpoint, VirtualBusConfig, open_bus
        from drivers.can_config import load_can_config, resolve_dbc
        from drivers.can_dbc import load_database
        from sitl.can_config import DEFAULT_SITL_CAN_CONFIG_PATH, load_sitl_can_config
        from sitl.plant_process import PlantNode

        if not (math.isfinite(speedup) and 0.0 < speedup <= MAX_SPEEDUP):
            raise ValueError(f"speedup must be in (0, {MAX_SPEEDUP:g}], got {speedup!r}")
        InProcessCanPlant._instances += 1
        channel = channel or f"inprocess-sitl-{id(self):x}-{InProcessCanPlant._instances}"
        bus = VirtualBusConfig(interface="virtual", channel=channel)
        sitl_cfg = load_sitl_can_config(DEFAULT_SITL_CAN_CONFIG_PATH)
        sitl_cfg = sitl_cfg.model_copy(update={"bus": bus})
        db = load_database(resolve_dbc(DEFAULT_SITL_CAN_CONFIG_PATH, sitl_cfg.dbc))
        # The autopilot's endpoint first: a virtual bus delivers only to endpoints that exist,
        # and the plant puts its first System Time on the bus as it starts.
        ap_ep = CanEndpoint(open_bus(bus))
        ap_cfg = load_can_config(CAN_SITL_CONFIG_PATH)
        ap_cfg = ap_cfg.model_copy(update={"bus": bus})
        self.io = CanIO(ap_cfg, CAN_SITL_CONFIG_PATH, endpoint=ap_ep, candump=candump)
        self._plant_ep = CanEndpoint(open_bus(bus))
        self.node = PlantNode(cfg, sitl_cfg, db, self._plant_ep, seed=seed,
                              env_enabled=env_enabled, toggles=toggles)
        self.speedup = float(speedup)
        self.lagging_calls = 0
        self._wall = wall
        self._w0 = wall()

    @property
    def plant(self) -> Plant:
        return self.node.plant

    def _advance(self) -> None:
        target = (self._wall() - self._w0) * self.speedup
        n = 0
        while self.node.t_s + self.node.step_s <= target + 1e-9:
            if n >= MAX_CATCH_UP_STEPS:
                self.lagging_calls += 1
                break
            self.node.step()
            n += 1

    # ---------------------------------------------------------------- VehicleIO
    def now(self) -> float | None:
        self._advance()
        return self.io.now()

    def wall_now(self) -> float:
        return self._wall()

    def poll(self) -> list[Any]:
        return self.io.poll()

    def send(self, t_s: float, command: ActuatorCommand, armed: bool, overruns: int = 0) -> None:
        self.io.send(t_s, command, armed, overruns)

    def wait(self, timeout_s: float) -> None:
        if timeout_s > 0:
            time.sleep(timeout_s / self.speedup)

    def health(self) -> dict[str, Any]:
        h = dict(self.io.health())
        h["sim_time_s"] = self.node.t_s
        h["lagging_calls"] = self.lagging_calls
        return h

    def close(self) -> None:
        try:
            self.io.close()
        finally:
            self._plant_ep.close()


def run_lockstep(
    autopilot: Autopilot,
    plant: Plant,
    t_end_s: float,
    *,
    step_s: float | None = None,
    until: Callable[[TickOutput], bool] | None = None,
) -> list[TickOutput]:
    """Plant → autopilot tick → plant in lockstep until ``t_end_s`` (or ``until(out)``).

    The plant advances one control period per tick with the tick's command held (zero while
    the autopilot is disarmed); the autopilot sees the plant's ground truth. Deterministic: no
    clock. Returns every tick's output.
    """
    dt = autopilot.period_s if step_s is None else step_s
    outs: list[TickOutput] = []
    cmd = ZERO
    while plant.t_s < t_end_s - 1e-9:
        t = plant.t_s
        if autopilot.due(t):
            out = autopilot.step(t, [plant.state])
            outs.append(out)
            cmd = out.command if out.armed else ZERO
            if until is not None and until(out):
                break
        plant.step(cmd, dt)
    return outs


def build_launcher_parser() -> argparse.ArgumentParser:
    """``usv-autopilot``'s options plus the plant's."""
    p = build_parser()
    p.prog = "python -m sitl.inprocess"
    p.description = ("The Explorer autopilot with the SITL plant in the same process: the "
                     "autopilot's own loop and tick, on the plant's simulation time.")
    g = p.add_argument_group("plant")
    g.add_argument("--seed", type=int, default=None, help="environment seed of the plant")
    g.add_argument("--calm", action="store_true", help="no current, wind or waves")
    g.add_argument("--speedup", type=float, default=1.0,
                   help=f"simulation seconds per wall-clock second (0 < K <= {MAX_SPEEDUP:g})")
    g.add_argument("--direct", action="store_true",
                   help="no bus and no filter: the plant as a plain object and its ground truth "
                        "as the estimate (fast; for tests of the MAVLink side)")
    return p


def make_runner(
    args: argparse.Namespace, *, log: Callable[[str], None] | None = None
) -> VehicleRunner:
    """A :class:`VehicleRunner` whose hardware is the plant in this process.

    By default the plant and the autopilot share a virtual CAN bus and the autopilot runs its
    navigation filter on the decoded sensors (:class:`InProcessCanPlant`); ``--direct`` gives
    the plant's ground truth straight to the tick (:class:`InProcessPlant`).
    """
    from autopilot.config import load_config
    from autopilot.vehicle.geo import GeoOrigin

    cfg = load_config(args.config)
    if args.direct:
        if args.candump is not None:
            raise ValueError("--candump needs the bus: drop --direct")
        io: Any = InProcessPlant(cfg, seed=args.seed, env_enabled=not args.calm,
                                 speedup=args.speedup)
        return VehicleRunner(args, io=io, estimator=TruthPassthrough(), log=log)
    if args.can is not None or args.gateway_port is not None:
        raise ValueError("--can/--gateway-port: the in-process plant brings its own bus "
                         "(use usv-sitl run + usv-autopilot --can for separate processes)")
    # Imported here: filterpy (and scipy.stats with it) takes seconds to import.
    from autopilot.estimation import NavigationFilter

    io = InProcessCanPlant(cfg, seed=args.seed, env_enabled=not args.calm,
                           speedup=args.speedup, candump=args.candump)
    h = cfg.vehicle.home
    try:
        return VehicleRunner(args, io=io, log=log, estimator=NavigationFilter(
            cfg, GeoOrigin(h.latitude_deg, h.longitude_deg, h.altitude_m)))
    except BaseException:
        io.close()
        raise


def main(argv: list[str] | None = None) -> int:
    args = build_launcher_parser().parse_args(argv)
    configure_logging(level_from_args(args))
    try:
        runner = make_runner(args)
    except (ConfigError, LinkError, SigningKeyError, ValueError, OSError, RuntimeError) as exc:
        print(f"sitl.inprocess: {exc}", file=sys.stderr)
        return 2
    return run_until_signal(runner)


if __name__ == "__main__":
    sys.exit(main())
