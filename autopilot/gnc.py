"""Small pure guidance-navigation-control helpers (after Fossen's ``gnc`` module).

:func:`sat` is the one scalar clamp of the project (arrays: ``numpy.clip``); :func:`wrap_pi`
is :func:`drivers.angles.wrap_pi`, the one angle wrap, re-exported here for the autopilot and
the simulator.
"""

from __future__ import annotations

import math

import numpy as np

from drivers.angles import wrap_2pi, wrap_pi

__all__ = ["rot_z", "sat", "segment_distance_m", "stopping_point_ned_m", "wrap_2pi", "wrap_pi"]


def rot_z(psi_rad: float) -> np.ndarray:
    """R(ψ) of Section 2.1: body → NED rotation about z."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def sat(x: float, lo: float, hi: float) -> float:
    """Clamp ``x`` to [lo, hi] (``lo <= hi``; NaN passes through)."""
    return lo if x < lo else hi if x > hi else x


def segment_distance_m(x_m: float, y_m: float, a: tuple[float, float],
                       b: tuple[float, float]) -> float:
    """Distance (m) from the point (x, y) to the segment a–b (same frame; a == b: to a)."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    den = dx * dx + dy * dy
    t = 0.0 if den < 1e-9 else sat(((x_m - ax) * dx + (y_m - ay) * dy) / den, 0.0, 1.0)
    return math.hypot(x_m - ax - t * dx, y_m - ay - t * dy)


def stopping_point_ned_m(x_m: float, y_m: float, psi_rad: float, u_m_s: float, v_m_s: float,
                         decel_m_s2: float, min_speed_m_s: float = 0.0) -> tuple[float, float]:
    """Where a boat at (x, y) (NED, m) moving at body velocity (u, v) over ground stops when it
    brakes at ``decel_m_s2`` along its course: ``(|V|² − v₀²) / (2 a)`` ahead along the
    velocity over ground, v₀ = ``min_speed_m_s`` (the last v₀ of speed is taken off on the
    spot, by the station keeper; at or below v₀ the point is the boat's own). With v₀ = 0 it
    is ArduPilot Rover's loiter point: "the vehicle's current position, velocity and maximum
    deceleration are used to project a reasonable stopping point"."""
    if not (math.isfinite(decel_m_s2) and decel_m_s2 > 0.0):
        raise ValueError(f"decel_m_s2 must be a finite number > 0, got {decel_m_s2!r}")
    if not (math.isfinite(min_speed_m_s) and min_speed_m_s >= 0.0):
        raise ValueError(f"min_speed_m_s must be a finite number >= 0, got {min_speed_m_s!r}")
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    vn, ve = c * u_m_s - s * v_m_s, s * u_m_s + c * v_m_s
    speed = math.hypot(vn, ve)
    if speed <= min_speed_m_s:
        return x_m, y_m
    k = (speed * speed - min_speed_m_s * min_speed_m_s) / (2.0 * decel_m_s2 * speed)
    return x_m + k * vn, y_m + k * ve
