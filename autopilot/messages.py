"""Immutable messages passed between components each tick.

Data flows one way: sensors → estimator (:class:`VesselState`) → guidance (a
:class:`~autopilot.trajectory.Trajectory`) → controller (:class:`WrenchDemand`) → allocation
(:class:`ActuatorCommand`) → CAN. Ground truth and estimate share :class:`VesselState`.
Every field states its unit and frame; ``t_s`` is the time the value refers to, in seconds of
the caller's clock (simulation time in lockstep, monotonic time on the boat).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class VesselState:
    """Pose in NED and velocity in body axes."""

    t_s: float
    x_m: float  # north, NED
    y_m: float  # east, NED
    psi_rad: float  # heading, clockwise from north, wrapped to [-π, π)
    u_m_s: float  # surge, body
    v_m_s: float  # sway, body (positive to starboard)
    r_rad_s: float  # yaw rate, body (positive clockwise seen from above)
    # Water current estimate (NED, the velocity the water moves with), from the navigation
    # filter; 0 when it estimates none. u, v above are over ground.
    current_n_m_s: float = 0.0
    current_e_m_s: float = 0.0

    @property
    def eta(self) -> np.ndarray:
        """η = [x, y, ψ] (NED)."""
        return np.array([self.x_m, self.y_m, self.psi_rad])

    @property
    def nu(self) -> np.ndarray:
        """ν = [u, v, r] (body)."""
        return np.array([self.u_m_s, self.v_m_s, self.r_rad_s])

    @classmethod
    def from_arrays(cls, t_s: float, eta: np.ndarray, nu: np.ndarray) -> VesselState:
        return cls(
            t_s=float(t_s),
            x_m=float(eta[0]),
            y_m=float(eta[1]),
            psi_rad=float(eta[2]),
            u_m_s=float(nu[0]),
            v_m_s=float(nu[1]),
            r_rad_s=float(nu[2]),
        )


@dataclass(frozen=True, slots=True)
class WrenchDemand:
    """Generalised force demanded by a controller (τ_v = 0: the hull is underactuated)."""

    t_s: float
    tau_u_N: float  # surge force, body
    tau_r_Nm: float  # yaw moment, body


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """Setpoints for the two drives and their vector rudders — what goes on the CAN bus.

    Rudder angles are the direction of the thrust vector in body axes, positive towards
    starboard (the stern is pushed to starboard, the bow turns to port for forward thrust).
    """

    t_s: float
    thrust_port_N: float  # positive forward, negative reverse
    thrust_stbd_N: float
    rudder_port_rad: float
    rudder_stbd_rad: float

    def as_array(self) -> np.ndarray:
        return np.array(
            [self.thrust_port_N, self.thrust_stbd_N, self.rudder_port_rad, self.rudder_stbd_rad]
        )
