"""The plant and the autopilot in one process: the in-process SITL launcher and a lockstep loop.

::

    python -m sitl.inprocess [usv-autopilot options] [--seed N] [--calm] [--speedup K]

runs the boat's own real-time loop (:class:`autopilot.main.VehicleRunner`, the same MAVLink
links and the same control tick, :class:`autopilot.autopilot.Autopilot`) with the plant as its
hardware: :class:`InProcessPlant` is a :class:`autopilot.hardware.VehicleIO` whose clock is the
plant's simulation time, advanced in fixed steps to follow the wall clock × ``speedup``; each
step holds the latest command the tick sent. The plant is the physical boat: a PARAM_SET of a
thruster limit changes the autopilot's allocation, not the plant's actuators.

The autopilot's estimator here is :class:`TruthPassthrough` (the plant's ground truth) until
the navigation filter and the simulated sensors are composed in.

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
from typing import Any

from autopilot.autopilot import Autopilot, TickOutput
from autopilot.config import ConfigError, ExplorerConfig
from autopilot.logs import configure_logging, level_from_args
from autopilot.main import VehicleRunner, build_parser, run_until_signal
from autopilot.messages import ActuatorCommand, VesselState
from drivers.mavlink_link import LinkError
from drivers.mavlink_signing import SigningKeyError
from sitl.plant import Plant

DEFAULT_STEP_S = 0.02  # 50 Hz physics step (2 internal RK4 steps of 0.01 s)
MAX_CATCH_UP_STEPS = 50  # per call: after a stall, catch up over several loop iterations
MAX_SPEEDUP = 50.0

ZERO = ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class TruthEstimate:
    """The plant's ground truth presented as a navigation estimate."""

    t_s: float  # time of the state, s (simulation time)
    state: VesselState  # true pose (NED) and velocity (body)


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

    def poll(self) -> list[Any]:
        out, self._out = self._out, []
        return out

    def send(self, t_s: float, command: ActuatorCommand, armed: bool) -> None:
        self.armed = bool(armed)
        self.command = command if armed else ZERO

    def wait(self, timeout_s: float) -> None:
        if timeout_s > 0:
            time.sleep(timeout_s / self.speedup)

    def health(self) -> dict[str, Any]:
        return {"sim_time_s": self.plant.t_s, "lagging_calls": self.lagging_calls}

    def close(self) -> None:
        self.command = ZERO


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
    return p


def make_runner(
    args: argparse.Namespace, *, log: Callable[[str], None] | None = None
) -> VehicleRunner:
    """A :class:`VehicleRunner` whose hardware is the plant in this process."""
    from autopilot.config import load_config

    cfg = load_config(args.config)
    io = InProcessPlant(cfg, seed=args.seed, env_enabled=not args.calm, speedup=args.speedup)
    return VehicleRunner(args, io=io, estimator=TruthPassthrough(), log=log)


def main(argv: list[str] | None = None) -> int:
    args = build_launcher_parser().parse_args(argv)
    configure_logging(level_from_args(args))
    try:
        runner = make_runner(args)
    except (ConfigError, LinkError, SigningKeyError, ValueError, OSError) as exc:
        print(f"sitl.inprocess: {exc}", file=sys.stderr)
        return 2
    return run_until_signal(runner)


if __name__ == "__main__":
    sys.exit(main())
