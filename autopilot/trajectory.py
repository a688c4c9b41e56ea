"""Reference trajectories: the virtual reference vessel of Section 2.2.

A :class:`Trajectory` gives, for any time, the reference pose η_d = [x_d, y_d, ψ_d] (NED) and
velocity ν_d = [u_d, v_d, r_d] (body of the reference vessel), plus u̇_d, ṙ_d for feedforward.
The paper's test references (Section 4) are built here; a mission-to-trajectory planner is to
produce the same type.

All references are precomputed on a fine grid (``grid_step_s``) by integrating the kinematics
with RK4 and interpolated linearly, so sampling is cheap and vectorised.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class ReferencePoint:
    t_s: float
    x_m: float  # NED north
    y_m: float  # NED east
    psi_rad: float  # reference heading (unwrapped is fine; errors are wrapped)
    u_m_s: float  # reference surge speed
    v_m_s: float  # reference sway speed (0 for these references)
    r_rad_s: float  # reference yaw rate
    u_dot_m_s2: float
    r_dot_rad_s2: float


_FIELDS = ("x_m", "y_m", "psi_rad", "u_m_s", "v_m_s", "r_rad_s", "u_dot_m_s2", "r_dot_rad_s2")


class Trajectory:
    """A sampled reference trajectory on a uniform time grid, linearly interpolated.

    Parameters
    ----------
    t_s : (n,) uniform grid starting at ``t_s[0]``.
    arrays : mapping of the :data:`_FIELDS` names to (n,) arrays.
    name : human-readable label.
    catch_up_end_s : when the trajectory is a catch-up onto another reference
        (autopilot/guidance/catch_up.py), the time from which it is that reference; before it,
        a controller may act as in a catch-up (``mpc.r_tau_r_catch_up``). None: not a catch-up.
    """

    def __init__(self, t_s: np.ndarray, arrays: dict[str, np.ndarray], name: str = "",
                 *, catch_up_end_s: float | None = None) -> None:
        t_s = np.asarray(t_s, dtype=float)
        if t_s.ndim != 1 or t_s.size < 2 or not np.all(np.diff(t_s) > 0):
            raise ValueError("trajectory time grid must be 1-D, increasing, with >= 2 points")
        missing = [f for f in _FIELDS if f not in arrays]
        if missing:
            raise ValueError(f"trajectory is missing fields {missing}; required: {list(_FIELDS)}")
        self.name = name
        if catch_up_end_s is not None and not (
            isinstance(catch_up_end_s, int | float) and math.isfinite(catch_up_end_s)
        ):
            raise ValueError(f"catch_up_end_s must be a finite time in s or None, "
                             f"got {catch_up_end_s!r}")
        self.catch_up_end_s = None if catch_up_end_s is None else float(catch_up_end_s)
        self._t0 = float(t_s[0])
        self._dt = float(t_s[1] - t_s[0])
        self._n = t_s.size
        self._t = t_s
        # rows: fields, columns: time; one contiguous block for vectorised interpolation
        self._data = np.vstack([np.asarray(arrays[f], dtype=float) for f in _FIELDS])
        if self._data.shape[1] != self._n or not np.all(np.isfinite(self._data)):
            raise ValueError("trajectory arrays must match the time grid and be finite")

    @property
    def t_grid_s(self) -> np.ndarray:
        """The reference's own time grid (a copy)."""
        return self._t.copy()

    def grid_values(self) -> np.ndarray:
        """(8, n) every field on :attr:`t_grid_s`, in :data:`_FIELDS` order (a copy; exact,
        where :meth:`sample_many` at the last grid time blends the last two points)."""
        return self._data.copy()

    @property
    def t_end_s(self) -> float:
        return float(self._t[-1])

    def sample_many(self, t_s: np.ndarray) -> np.ndarray:
        """Interpolate all fields at times ``t_s``: returns (8, len(t_s)) in :data:`_FIELDS` order.

        Times beyond the grid hold the end value (the reference stops changing).
        """
        s = (np.asarray(t_s, dtype=float) - self._t0) / self._dt
        s = np.clip(s, 0.0, self._n - 1.000001)
        i = s.astype(np.intp)
        w = s - i
        d = self._data
        return d[:, i] * (1.0 - w) + d[:, i + 1] * w

    def sample(self, t_s: float) -> ReferencePoint:
        v = self.sample_many(np.array([t_s]))[:, 0]
        return ReferencePoint(float(t_s), *(float(x) for x in v))


def _integrate_kinematics(
    name: str,
    duration_s: float,
    u_fn: Callable[[np.ndarray], np.ndarray],
    r_fn: Callable[[np.ndarray], np.ndarray],
    grid_step_s: float,
    eta0: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Trajectory:
    """Reference from speed and turn-rate profiles: ẋ = u cos ψ, ẏ = u sin ψ, ψ̇ = r."""
    n = round(duration_s / grid_step_s) + 1
    t = np.arange(n) * grid_step_s
    u = u_fn(t)
    r = r_fn(t)
    # ψ by the trapezoid rule on the fine grid (r is smooth), then x, y by RK4-equivalent
    # Simpson integration of u cos ψ, u sin ψ at midpoints.
    psi = eta0[2] + np.concatenate([[0.0], np.cumsum(0.5 * (r[1:] + r[:-1]) * grid_step_s)])
    tm = t[:-1] + 0.5 * grid_step_s
    um, rm = u_fn(tm), r_fn(tm)
    psim = psi[:-1] + 0.5 * grid_step_s * (r[:-1] + rm) * 0.5
    vx = u * np.cos(psi)
    vy = u * np.sin(psi)
    vxm, vym = um * np.cos(psim), um * np.sin(psim)
    dx = grid_step_s / 6.0 * (vx[:-1] + 4.0 * vxm + vx[1:])
    dy = grid_step_s / 6.0 * (vy[:-1] + 4.0 * vym + vy[1:])
    x = eta0[0] + np.concatenate([[0.0], np.cumsum(dx)])
    y = eta0[1] + np.concatenate([[0.0], np.cumsum(dy)])
    arrays = {
        "x_m": x,
        "y_m": y,
        "psi_rad": psi,
        "u_m_s": u,
        "v_m_s": np.zeros(n),
        "r_rad_s": r,
        "u_dot_m_s2": np.gradient(u, grid_step_s),
        "r_dot_rad_s2": np.gradient(r, grid_step_s),
    }
    return Trajectory(t, arrays, name)


def sinusoid_reference(duration_s: float = 200.0, grid_step_s: float = 0.01) -> Trajectory:
    """Test 1 (Section 4): x_d = t, y_d = 20 sin(0.04 t).

    The reference vessel moves along the curve with its heading on the tangent, so
    u_d = |ṗ_d| (≈ 1.0–1.28 m/s — the paper's "surge ≈ 5 m/s" contradicts its own path;
    Notes, Scenarios), v_d = 0 and r_d = (ẋÿ − ẏẍ)/|ṗ|².
    """
    n = round(duration_s / grid_step_s) + 1
    t = np.arange(n) * grid_step_s
    xd = t.copy()
    yd = 20.0 * np.sin(0.04 * t)
    xdot = np.ones(n)
    ydot = 0.8 * np.cos(0.04 * t)
    xddot = np.zeros(n)
    yddot = -0.032 * np.sin(0.04 * t)
    sp2 = xdot**2 + ydot**2
    u = np.sqrt(sp2)
    r = (xdot * yddot - ydot * xddot) / sp2
    arrays = {
        "x_m": xd,
        "y_m": yd,
        "psi_rad": np.arctan2(ydot, xdot),
        "u_m_s": u,
        "v_m_s": np.zeros(n),
        "r_rad_s": r,
        "u_dot_m_s2": (xdot * xddot + ydot * yddot) / u,
        "r_dot_rad_s2": np.gradient(r, grid_step_s),
    }
    return Trajectory(t, arrays, "test1-sinusoid")


def _test2_r(t: np.ndarray) -> np.ndarray:
    # Signs restored (Notes, Scenarios) so both pieces are turning the same way; they meet at
    # t = 100 s within 0.0030 rad/s (−0.0330 vs −0.0300), a step the paper's formula implies.
    t = np.asarray(t, dtype=float)
    first = 0.1 * np.exp(-0.004 * t) - 0.1
    second = 0.03 * np.tanh(0.01 * (t - 100.0)) - 0.03
    return np.where(t < 100.0, first, second)


def curvature_reference(duration_s: float = 250.0, grid_step_s: float = 0.01) -> Trajectory:
    """Test 2 (Section 4): u_d = 5 m/s, time-varying curvature r_d(t) of :func:`_test2_r`."""
    return _integrate_kinematics(
        "test2-curvature", duration_s, lambda t: np.full_like(t, 5.0), _test2_r, grid_step_s
    )


def large_manoeuvre_reference(duration_s: float = 150.0, grid_step_s: float = 0.01) -> Trajectory:
    """Test 3 (Section 4): u_d = 5 m/s, r_d = 0.1 e^(−0.004 t) − 0.1 rad/s, 150 s."""
    return _integrate_kinematics(
        "test3-large-manoeuvre",
        duration_s,
        lambda t: np.full_like(t, 5.0),
        lambda t: 0.1 * np.exp(-0.004 * np.asarray(t)) - 0.1,
        grid_step_s,
    )


def initial_pose_from_error(
    ref: ReferencePoint, x_e_m: float, y_e_m: float, psi_e_rad: float
) -> tuple[float, float, float]:
    """NED pose whose tracking error (Eq. 18) to ``ref`` is (x_e, y_e, ψ_e).

    ε = Rᵀ(ψ)(η − η_d) with ψ = ψ_d + ψ_e, so η − η_d = R(ψ) [x_e, y_e].
    """
    psi = ref.psi_rad + psi_e_rad
    c, s = math.cos(psi), math.sin(psi)
    return (ref.x_m + c * x_e_m - s * y_e_m, ref.y_m + s * x_e_m + c * y_e_m, psi)
