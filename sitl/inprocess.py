"""In-process SITL backend: the plant and the thrust allocation stepped by the autopilot's loop.

``usv-autopilot --inprocess-sitl`` uses this to try the vehicle before the CAN and end-to-end
issues land: each loop iteration calls :meth:`InProcessSitl.run_until` with the elapsed
(monotonic) time, and the plant advances in fixed steps of ``step_s`` up to it. At every step
the caller's ``demand(t_s, state, dt_s) -> (τ_u, τ_r)`` (waypoint navigation) is evaluated on
the plant's ground truth, allocated to thrusts and rudder angles with the drive rate limits, and
applied for that step. Time is passed in; this module reads no clock.

The plant is the physical boat: a PARAM_SET of a thruster limit changes the allocation
(:meth:`reconfigure`), not the plant's actuators.
"""

from __future__ import annotations

from collections.abc import Callable

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.config import ExplorerConfig
from autopilot.messages import ActuatorCommand, VesselState
from sitl.plant import Plant

DEFAULT_STEP_S = 0.02  # 50 Hz control/physics step (2 internal RK4 steps of 0.01 s)
MAX_CATCH_UP_STEPS = 50  # per call: after a stall, catch up over several loop iterations

Demand = Callable[[float, VesselState, float], tuple[float, float]]


class InProcessSitl:
    """Plant + allocator, advanced to a target time in fixed steps.

    Parameters
    ----------
    cfg
        Validated configuration.
    seed
        Environment seed (default ``cfg.simulation.seed``).
    eta0
        Initial pose (x north m, y east m, ψ rad) in the local NED frame.
    step_s
        Fixed step, a whole multiple of the plant's internal step.
    env_enabled
        False: calm water (no current, wind or waves).
    """

    def __init__(
        self,
        cfg: ExplorerConfig,
        *,
        seed: int | None = None,
        eta0: tuple[float, float, float] = (0.0, 0.0, 0.0),
        step_s: float = DEFAULT_STEP_S,
        env_enabled: bool = True,
    ) -> None:
        if not step_s > 0:
            raise ValueError(f"step_s must be > 0, got {step_s!r}")
        self.step_s = float(step_s)
        self.plant = Plant(cfg, seed=seed, eta0=eta0, env_enabled=env_enabled)
        self.allocator = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
        self.command: ActuatorCommand = ActuatorCommand(0.0, 0.0, 0.0, 0.0, 0.0)
        self.lagging_calls = 0

    def reconfigure(self, cfg: ExplorerConfig) -> None:
        """New thruster limits for the allocation (the plant's hardware stays)."""
        self.allocator = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
        c = self.command
        # Keep the previous command inside the new limits, or the rate-limited allocation
        # would reject it.
        fwd, rev = cfg.thrusters.max_forward_thrust_N, cfg.thrusters.max_reverse_thrust_N
        a = cfg.thrusters.rudder_max_angle_rad

        def clip(x: float, lo: float, hi: float) -> float:
            return max(lo, min(hi, x))

        self.command = ActuatorCommand(
            c.t_s, clip(c.thrust_port_N, -rev, fwd), clip(c.thrust_stbd_N, -rev, fwd),
            clip(c.rudder_port_rad, -a, a), clip(c.rudder_stbd_rad, -a, a),
        )

    @property
    def t_s(self) -> float:
        return self.plant.t_s

    @property
    def state(self) -> VesselState:
        return self.plant.state

    def step(self, tau_u_N: float, tau_r_Nm: float) -> VesselState:
        """One fixed step with the demand (τ_u, τ_r) held."""
        res = self.allocator.allocate(
            self.plant.t_s, tau_u_N, tau_r_Nm, self.command, self.step_s
        )
        self.command = res.command
        return self.plant.step(res.command, self.step_s).state

    def run_until(self, t_target_s: float, demand: Demand) -> VesselState:
        """Advance in fixed steps while a whole step still fits before ``t_target_s``."""
        n = 0
        while self.plant.t_s + self.step_s <= t_target_s + 1e-9:
            if n >= MAX_CATCH_UP_STEPS:
                # Behind real time (a stall): give the loop back so links stay served, and catch
                # up over the next iterations.
                self.lagging_calls += 1
                break
            s = self.plant.state
            tau_u, tau_r = demand(s.t_s, s, self.step_s)
            self.step(tau_u, tau_r)
            n += 1
        return self.plant.state
