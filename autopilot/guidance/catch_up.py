"""A feasible catch-up onto a time-parametrised reference (a reference governor).

The paper's Tests 1–3 start the boat at rest, 5 m ahead of and 2 m beside a reference vessel that
already runs at u_d (5 m/s in Tests 2 and 3). Given that reference as it stands, a tracking
controller sees the boat fall 20 m behind within seconds and catches up as hard as it can: the
RDO-MPC reached 8.3 m/s, where the hull's sway–yaw mode (open-loop unstable above ≈ 1 m/s) grows
far faster than at 5 m/s, and lost the heading at the end of the catch-up on most seeds
(docs/controller.md, "Why the earlier design lost Tests 2 and 3").

This module gives the controller a reference it can follow instead: a *virtual* vessel on the
same path, started where the boat is along the path and at the boat's speed, that accelerates
within the hull's means and merges with the paper's reference vessel. Only the timing changes —
the virtual vessel sails the reference's own path, so its pose at every instant is a pose of
the reference at another time τ(t), with

    s̈_v = clip(u̇_d + ω² (S(t) − s_v) + 2ω (u_d(t) − ṡ_v), −a_dec, a_acc),  ṡ_v ≤ u_max,
    |d s̈_v / dt| ≤ j_max,          τ(t) = S⁻¹(s_v(t)),

S(t) the reference's arc length, s_v the virtual vessel's (a critically damped second-order
approach with ω = ``natural_frequency_rad_s``, limited in speed, acceleration and jerk). Its
speed is u = ṡ_v, its yaw rate r = σ r_d(τ) with σ = ṡ_v / u_d(τ) (the same path at another
pace), its heading ψ_d(τ). Once the virtual vessel has merged (position within 10 µm, speed within
10 µm/s, acceleration within 10 µm/s² of the reference's: a jump the controller cannot see) it
*is* the reference from then on (about 60 s after a start from rest in Tests 2 and 3).

The governor is open loop: computed once, from the boat's state when the run (or the tracking
task) starts, and a pure function of time afterwards — deterministic, cheap, and it never reacts
to the boat. What a scenario scores is still the error against the paper's reference (Eq. 33):
the governor decides what the controller is asked to do, not what it is judged against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.gnc import sat
from autopilot.messages import VesselState
from autopilot.trajectory import _FIELDS, Trajectory

_MERGE_POS_M = 1e-5
_MERGE_SPEED_M_S = 1e-5
_MERGE_ACCEL_M_S2 = 1e-5


@dataclass(frozen=True, slots=True)
class CatchUpSettings:
    """The virtual vessel's limits (config/controller.yaml, ``governor``)."""

    natural_frequency_rad_s: float
    accel_max_m_s2: float
    decel_max_m_s2: float
    speed_max_m_s: float
    jerk_max_m_s3: float

    def __post_init__(self) -> None:
        for name in ("natural_frequency_rad_s", "accel_max_m_s2", "decel_max_m_s2",
                     "speed_max_m_s", "jerk_max_m_s3"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"catch-up {name} must be a finite number > 0, got {v!r}")


def along_track_start(reference: Trajectory, state: VesselState) -> tuple[float, float]:
    """Where the boat is along the reference's path at its start, and how fast it goes along it:
    (s0 m, u0 m/s), the boat's offset from the reference's start point and its velocity over
    ground, both projected on the start tangent ψ_d(0); each clamped at ≥ 0 (a boat behind the
    start, or backing, starts the virtual vessel at the reference's start, at rest)."""
    r0 = reference.sample(reference.t_grid_s[0])
    c, s = math.cos(r0.psi_rad), math.sin(r0.psi_rad)
    dx, dy = state.x_m - r0.x_m, state.y_m - r0.y_m
    s0 = c * dx + s * dy
    # the boat's velocity over ground in NED, then along the tangent
    cp, sp = math.cos(state.psi_rad), math.sin(state.psi_rad)
    vn = cp * state.u_m_s - sp * state.v_m_s
    ve = sp * state.u_m_s + cp * state.v_m_s
    u0 = c * vn + s * ve
    if not (math.isfinite(s0) and math.isfinite(u0)):
        raise ValueError(f"the boat's state must be finite to start a catch-up, got {state!r}")
    return max(0.0, s0), max(0.0, u0)


def catch_up_reference(
    reference: Trajectory, s0_m: float, u0_m_s: float, settings: CatchUpSettings
) -> Trajectory:
    """The re-timed reference of the module docstring, on the reference's own time grid.

    ``s0_m``: the virtual vessel's start, as arc length along the path from the reference's
    start (≥ 0); ``u0_m_s``: its start speed (≥ 0). The reference must move forward
    (u_d > 0 along its whole grid: its arc length must be invertible)."""
    if not isinstance(settings, CatchUpSettings):
        raise TypeError(f"settings must be CatchUpSettings, got {type(settings).__name__}")
    for name, v in (("s0_m", s0_m), ("u0_m_s", u0_m_s)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
            raise ValueError(f"catch-up {name} must be a finite number >= 0, got {v!r}")
    t = reference.t_grid_s
    d = reference.grid_values()
    ud, vd, udot = d[3], d[4], d[6]
    speed = np.hypot(ud, vd)
    if not np.all(ud > 0.0):
        k = int(np.argmin(ud))
        raise ValueError(
            f"catch-up needs a reference that moves forward (u_d > 0 everywhere); "
            f"{reference.name!r} has u_d = {ud[k]:.3g} m/s at t = {t[k]:.2f} s")
    dt = np.diff(t)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])
    w, g = settings.natural_frequency_rad_s, settings
    n = t.size
    sv, uv, av = np.empty(n), np.empty(n), np.empty(n)
    s, u, a = min(float(s0_m), float(arc[-1])), float(u0_m_s), 0.0
    merged_at = n
    for i in range(n):
        sv[i], uv[i], av[i] = s, u, a
        if (abs(arc[i] - s) < _MERGE_POS_M and abs(speed[i] - u) < _MERGE_SPEED_M_S
                and abs(udot[i] - a) < _MERGE_ACCEL_M_S2):
            merged_at = i
            break
        if i == n - 1:
            break
        h = float(dt[i])
        a_cmd = udot[i] + w * w * (arc[i] - s) + 2.0 * w * (speed[i] - u)
        a_cmd = sat(a_cmd, -g.decel_max_m_s2, g.accel_max_m_s2)
        # ease off before the speed limit: ramping a > 0 down to 0 at the jerk limit adds
        # a² / (2 j) to the speed, so the acceleration may be at most √(2 j (u_max − u))
        a_cmd = min(a_cmd, math.sqrt(2.0 * g.jerk_max_m_s3 * max(g.speed_max_m_s - u, 0.0)))
        a += sat(a_cmd - a, -g.jerk_max_m_s3 * h, g.jerk_max_m_s3 * h)
        u_next = max(u + a * h, 0.0)
        s += 0.5 * (u + u_next) * h
        u = u_next
    # from the merge on, the virtual vessel is the reference itself
    sv[merged_at:], uv[merged_at:], av[merged_at:] = arc[merged_at:], speed[merged_at:], \
        udot[merged_at:]
    tau = np.interp(np.minimum(sv, arc[-1]), arc, t)
    rs = reference.sample_many(tau)
    sigma = uv / np.maximum(np.hypot(rs[3], rs[4]), 1e-9)
    out = rs.copy()
    out[3], out[4], out[5] = sigma * rs[3], sigma * rs[4], sigma * rs[5]
    out[6] = av
    out[7] = np.gradient(out[5], t)
    out[:, merged_at:] = d[:, merged_at:]  # exactly the reference from the merge on
    # the catch-up ends at the merge (at the reference's end if it never merges)
    end_s = float(t[merged_at]) if merged_at < n else float(t[-1])
    return Trajectory(t, {f: out[k] for k, f in enumerate(_FIELDS)},
                      f"{reference.name}+catch-up", catch_up_end_s=end_s)
