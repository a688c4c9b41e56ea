"""Small pure guidance-navigation-control helpers (after Fossen's ``gnc`` module)."""

from __future__ import annotations

import math

import numpy as np


def wrap_pi(angle_rad: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle (or array of angles) to [-π, π). The one place this is done."""
    return (np.asarray(angle_rad) + math.pi) % (2.0 * math.pi) - math.pi if isinstance(
        angle_rad, np.ndarray
    ) else (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def rot_z(psi_rad: float) -> np.ndarray:
    """R(ψ) of Section 2.1: body → NED rotation about z."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def sat(x: float, lo: float, hi: float) -> float:
    """Clamp ``x`` to [lo, hi]."""
    return lo if x < lo else hi if x > hi else x
