"""The oracle bound on the demonstration mission: how close to its plan any controller could sail.

Issue 10 asks the RDO-MPC for RMS ≤ 1.5 m and max ≤ 5 m of cross-track error on the
demonstration mission at 3 m/s in the default sea. :mod:`sitl.oracle` answers "what is the best
any controller could do?" for the paper's Tests; this module asks it of the mission:

* the **reference** is the plan guidance makes for the mission, the (x_d, y_d, ψ_d) of every
  control tick of a flight log (:func:`reference_from_flight_log`; the bound's own figures use
  the calm-water plan at the cruise speed, ``usv-demo --inprocess --calm --nav truth
  --flight-log F``: the mission at its planned speed, not the slower reference a lagging boat
  is given in the sea);
* the **plant** is :mod:`sitl.oracle`'s model of it: the plant's hull, the drives' 0.3 s lag,
  the allocation's side force, and the seed's whole current, wind and wave realisation known
  in advance, on the plant's clock from the reference's first tick (so the same sea as the
  closed-loop run of that seed);
* the **inputs** are a box of surge force and yaw moment with per-period rate limits, by
  default the RDO-MPC's own while it tracks (:func:`autopilot.mission_mpc.mission_input_limits`
  and ``mission_mpc.tau_u_rate_N_s`` / ``tau_r_rate_Nm_s`` of config/guidance.yaml); a wider box
  asks what faster drives would give;
* the **objective** is the lateral error from the plan, e_lat = −sin ψ_d (x − x_d) + cos ψ_d
  (y − y_d). ``objective="rms"`` minimises Σ e_lat² (with a lighter weight on the along-track
  error and a small regulariser on the input steps); ``objective="max"`` minimises max |e_lat|
  (an epigraph variable z ≥ |e_lat,k|, with the "rms" objective as a small tie-breaker). The
  along-track error is held within ``along_max_m`` (the boat keeps the plan's pace; heading
  is free).

The bound is a local optimum of a non-convex problem (IPOPT, as :mod:`sitl.oracle`): a
trajectory no controller of that box can beat near it, not a proof about every other one.
Its states are scored as ``usv-demo`` scores a run (:func:`score_mission`): the distance from
the mission's legs (the nearest leg of the polyline home → waypoint 1 → …), which has the
plan's own floor at each turn (the plan rounds the corner on a radius), and the lateral error
from the plan.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.config import ExplorerConfig
from autopilot.control.base import InputLimits
from autopilot.vessel import HullParams
from sitl.environment import EnvironmentToggles
from sitl.oracle import (
    _KN,
    PERIOD_S,
    _model_functions,
    _require_casadi,
    _steady_thrust_N,
    record_disturbance,
    side_force_table,
    solve_with_ipopt,
    wave_load_function,
)

OBJECTIVES = ("rms", "max")
FORECAST_ALONG = ("prediction", "present-motion")  # where a forecast's waves are evaluated
ALONG_WEIGHT = 0.1  # weight of e_al² against e_lat² in the "rms" objective
STEP_REGULARISER = 1e-6  # weight of (ΔU in N or N·m)² against e_lat² in m²
MAX_TIE_BREAK = 1e-2  # weight of the mean "rms" objective (m²) beside z (m) in "max"
# The receding-horizon controller's weight (m² per rad²) on 2 (1 − cos ψ_e), ≈ ψ_e²: small
# beside the position (a 17° swing costs 0.09 m²), but a short horizon without it finds that
# turning round and sailing astern to the plan's point costs nothing more (measured: seed 1
# reversed within 10 s and lost the track, 34 m RMS).
RECEDING_HEADING_WEIGHT = 1.0


@dataclass(frozen=True)
class MissionReference:
    """The plan on the 0.1 s control grid: t_s (n + 1,) on the plant's clock and ref (3, n + 1)
    rows x_d (m, north), y_d (m, east), ψ_d (rad); ``motion`` (2, n + 1) rows u_d (m/s), r_d
    (rad/s) where known (a flight log's; :func:`rdo_mpc_run` needs it), else None."""

    t_s: np.ndarray
    ref: np.ndarray
    motion: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.t_s) - 1


def reference_from_flight_log(path: str | Path, *, duration_s: float | None = None
                              ) -> MissionReference:
    """The reference of every tick of a flight log (``usv-autopilot --flight-log``) that has one,
    from the first such tick for ``duration_s`` (default all), on the 0.1 s grid.

    Raises ``ValueError`` when the log has no reference (the LOS + PID fallback logs none), its
    ticks are not 0.1 s apart, or ``duration_s`` is not a positive number of seconds within it.
    """
    from autopilot.flight_log import read_flight_log

    c = read_flight_log(path).columns
    ok = np.isfinite(c["x_ref_m"])
    if not ok.any():
        raise ValueError(f"flight log {path} has no reference (x_ref_m is NaN on every tick): "
                         "log a run of the RDO-MPC (the LOS + PID fallback makes none)")
    i0 = int(np.argmax(ok))
    i1 = len(ok) - int(np.argmax(ok[::-1]))
    t = c["t_s"][i0:i1]
    if not ok[i0:i1].all() or np.max(np.abs(np.diff(t) - PERIOD_S)) > 1e-6:
        raise ValueError(f"flight log {path}: the reference must be on every tick, "
                         f"{PERIOD_S} s apart, from its first to its last")
    if duration_s is not None:
        if not (isinstance(duration_s, float | int) and math.isfinite(duration_s)
                and PERIOD_S <= duration_s <= t[-1] - t[0]):
            raise ValueError(f"duration_s must be a number of seconds in [{PERIOD_S}, "
                             f"{t[-1] - t[0]:.1f}] (the log's reference), got {duration_s!r}")
        m = round(duration_s / PERIOD_S) + 1
        t = t[:m]
        i1 = i0 + m
    ref = np.vstack([c["x_ref_m"][i0:i1], c["y_ref_m"][i0:i1],
                     np.unwrap(c["psi_ref_rad"][i0:i1])])
    motion = np.vstack([c["u_ref_m_s"][i0:i1], c["r_ref_rad_s"][i0:i1]])
    if not np.isfinite(motion).all():
        raise ValueError(f"flight log {path}: u_ref_m_s and r_ref_rad_s must be on every tick "
                         "that has a reference")
    return MissionReference(t_s=np.array(t, dtype=float), ref=ref, motion=motion)


def oracle_limits(cfg: ExplorerConfig, *, tau_u_rate_N_s: float | None = None,
                  tau_r_rate_Nm_s: float | None = None) -> InputLimits:
    """The RDO-MPC's box while it tracks (magnitudes of ``mission_input_limits``, rates of
    ``mission_tracking_rates``), with either rate replaced where given (N/s, N·m/s, > 0)."""
    from autopilot.guidance.config import load_guidance_config
    from autopilot.mission_mpc import mission_input_limits, mission_tracking_rates

    lim = mission_input_limits(cfg)
    du, dr = mission_tracking_rates(lim, load_guidance_config())
    for name, v in (("tau_u_rate_N_s", tau_u_rate_N_s), ("tau_r_rate_Nm_s", tau_r_rate_Nm_s)):
        if v is not None and not (isinstance(v, float | int) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite rate > 0, got {v!r}")
    return InputLimits(tau_u_min_N=lim.tau_u_min_N, tau_u_max_N=lim.tau_u_max_N,
                       tau_r_max_Nm=lim.tau_r_max_Nm,
                       tau_u_rate_N_s=float(tau_u_rate_N_s or du),
                       tau_r_rate_Nm_s=float(tau_r_rate_Nm_s or dr))


def plan_errors(x, y, ref):
    """(e_along, e_lat) of positions against the plan's points and headings (m; e_lat > 0 to
    the right of the plan, NED). Works on numpy arrays and CasADi expressions alike."""
    lib = np if isinstance(x, np.ndarray | float | int) else _require_casadi()
    dx, dy = x - ref[0], y - ref[1]
    c, s = lib.cos(ref[2]), lib.sin(ref[2])
    return c * dx + s * dy, -s * dx + c * dy


def solve_mission_oracle(cfg: ExplorerConfig, reference: MissionReference, *, seed: int = 1,
                         waves: bool = True, calm: bool = False,
                         limits: InputLimits | None = None,
                         objective: str = "rms", along_max_m: float = 15.0,
                         drive_rates: bool = False,
                         max_iter: int = 1000, init: tuple[np.ndarray, np.ndarray] | None = None,
                         verbose: bool = False) -> dict:
    """Solve the mission oracle (module docstring). Returns the metrics of
    :func:`score_mission` plus ``ipopt_status``, ``converged``, ``iterations``, ``solve_s``,
    ``max_defect``, ``mean_square_m2`` (the "rms" objective's value), the limits used, and
    ``states`` (n + 1, 8; forces in N) and ``U_N`` (n, 2).
    ``init`` = (states, U_N) of an earlier solution of the same reference (e.g. the "rms"
    solution for the "max" objective): where IPOPT starts, not the problem. ``waves=False``:
    the seed's current and wind alone; ``calm=True``: no disturbance at all.
    ``drive_rates=True`` adds the drives' shared thrust rate to the box: two thrusters B_d
    apart, each moving at most ``thrusters.thrust_rate_limit_N_s`` × 0.1 s per period, give
    |Δτ_u| / 2 + |Δτ_r| / B_d ≤ that step (``mission_mpc.thrust_rate_coupling``'s diamond;
    the rudders' share of the yaw moment, above ≈ 9 kN·m, is left out as there)."""
    ca = _require_casadi()
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if not (isinstance(along_max_m, float | int) and math.isfinite(along_max_m)
            and along_max_m > 0):
        raise ValueError(f"along_max_m must be a finite distance > 0 m, got {along_max_m!r}")
    if not isinstance(max_iter, int) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    lim = limits or oracle_limits(cfg)
    n = reference.n
    hull = HullParams.from_config(cfg.vessel)
    alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
    if not isinstance(calm, bool) or not isinstance(waves, bool):
        raise ValueError(f"waves and calm must be True or False, got {waves!r}, {calm!r}")
    toggles = (EnvironmentToggles.none() if calm
               else EnvironmentToggles(current=True, wind=True, waves=waves))
    dist = record_disturbance(cfg, seed, toggles, n, float(reference.t_s[0]))
    step, _ = _model_functions(hull, dist, cfg.thrusters.time_constant_s,
                               side_force_table(alloc, lim), 1)
    F = step.map(n, "serial")
    opti = ca.Opti()
    X = opti.variable(8, n + 1)
    U = opti.variable(2, n)  # kN, kN·m
    tk = ca.DM(reference.t_s[:-1]).T
    flow = ca.DM(dist.flow.T)
    opti.subject_to(X[:, 1:] == F(X[:, :-1], U, tk, flow)[0])
    ref = reference.ref
    s0 = np.array([ref[0, 0], ref[1, 0], ref[2, 0], 0, 0, 0, 0, 0], dtype=float)
    opti.subject_to(X[:, 0] == ca.DM(s0))
    opti.subject_to(opti.bounded(lim.tau_u_min_N / _KN, U[0, :], lim.tau_u_max_N / _KN))
    opti.subject_to(opti.bounded(-lim.tau_r_max_Nm / _KN, U[1, :], lim.tau_r_max_Nm / _KN))
    dU = ca.horzcat(U[:, :1], U[:, 1:] - U[:, :-1])
    opti.subject_to(opti.bounded(-lim.tau_u_rate_N_s * PERIOD_S / _KN, dU[0, :],
                                 lim.tau_u_rate_N_s * PERIOD_S / _KN))
    opti.subject_to(opti.bounded(-lim.tau_r_rate_Nm_s * PERIOD_S / _KN, dU[1, :],
                                 lim.tau_r_rate_Nm_s * PERIOD_S / _KN))
    if not isinstance(drive_rates, bool):
        raise ValueError(f"drive_rates must be True or False, got {drive_rates!r}")
    if drive_rates:
        step_N = cfg.thrusters.thrust_rate_limit_N_s * PERIOD_S / _KN
        for su in (1.0, -1.0):
            for sr in (1.0, -1.0):
                opti.subject_to(su * dU[0, :] / 2 + sr * dU[1, :] / cfg.thrusters.spacing_m
                                <= step_N)
    rdm = ca.DM(ref[:, 1:])
    e_al, e_lat = plan_errors(X[0, 1:], X[1, 1:], [rdm[0, :], rdm[1, :], rdm[2, :]])
    opti.subject_to(opti.bounded(-along_max_m, e_al, along_max_m))
    mean_sq = (ca.sumsqr(e_lat) + ALONG_WEIGHT * ca.sumsqr(e_al)
               + STEP_REGULARISER * _KN**2 * ca.sumsqr(dU)) / n
    if objective == "rms":
        opti.minimize(mean_sq)
    else:
        z = opti.variable()
        opti.subject_to(opti.bounded(-z, e_lat, z))
        opti.minimize(z + MAX_TIE_BREAK * mean_sq)
    # start: on the plan at the pace of its points, drag-balancing thrust (or ``init``)
    speed = np.r_[0.0, np.hypot(np.diff(ref[0]), np.diff(ref[1])) / PERIOD_S]
    thr = np.clip(_steady_thrust_N(hull, speed), lim.tau_u_min_N, lim.tau_u_max_N)
    guess = np.vstack([ref, speed, np.zeros(n + 1), np.r_[0.0, np.diff(ref[2]) / PERIOD_S],
                       thr / _KN, np.zeros(n + 1)])
    uguess = np.vstack([thr[1:] / _KN, np.zeros(n)])
    if init is not None:
        xs, us = np.asarray(init[0], dtype=float), np.asarray(init[1], dtype=float)
        if xs.shape != (n + 1, 8) or us.shape != (n, 2):
            raise ValueError(f"init must be (states ({n + 1}, 8), U_N ({n}, 2)) of a solution "
                             f"of this reference, got shapes {xs.shape}, {us.shape}")
        guess = (xs / np.r_[np.ones(6), _KN, _KN]).T
        uguess = (us / _KN).T
    guess[:, 0] = s0
    opti.set_initial(X, guess)
    opti.set_initial(U, uguess)
    if objective == "max":
        _, e0 = plan_errors(guess[0, 1:], guess[1, 1:], ref[:, 1:])
        opti.set_initial(z, float(np.max(np.abs(e0))))
    status, Xv, Uv, solve_s, iters = solve_with_ipopt(opti, X, U, max_iter, verbose)
    xnext = np.array(F(Xv[:, :-1], Uv, tk, flow)[0])
    out = score_mission(Xv[0], Xv[1], ref)
    ea, el = plan_errors(Xv[0, 1:], Xv[1, 1:], ref[:, 1:])
    dUv = np.diff(np.hstack([np.zeros((2, 1)), Uv]), axis=1) * _KN
    out["mean_square_m2"] = float((np.sum(el**2) + ALONG_WEIGHT * np.sum(ea**2)
                                   + STEP_REGULARISER * np.sum(dUv**2)) / n)
    out.update(objective=objective, seed=seed, waves=waves and not calm, calm=calm,
               ipopt_status=status,
               converged=status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"),
               iterations=iters, solve_s=solve_s,
               max_defect=float(np.max(np.abs(xnext - Xv[:, 1:]))), along_max_m=along_max_m,
               t0_s=float(reference.t_s[0]), duration_s=n * PERIOD_S, drive_rates=drive_rates,
               tau_u_rate_N_s=lim.tau_u_rate_N_s, tau_r_rate_Nm_s=lim.tau_r_rate_Nm_s,
               max_abs_tau_r_Nm=float(np.max(np.abs(Uv[1]))) * _KN,
               max_abs_tau_u_N=float(np.max(np.abs(Uv[0]))) * _KN)
    st = Xv.T.copy()
    st[:, 6:] *= _KN
    out["states"] = st
    out["U_N"] = (Uv * _KN).T
    return out


def legs_of(mission_ne_m, home_ne_m=(0.0, 0.0)) -> list[tuple[tuple[float, float],
                                                              tuple[float, float]]]:
    """The mission's legs: home → waypoint 1 → … (north, east m)."""
    return list(itertools.pairwise([tuple(home_ne_m), *(tuple(p) for p in mission_ne_m)]))


def score_mission(x: np.ndarray, y: np.ndarray, ref: np.ndarray, mission_ne_m=None) -> dict:
    """RMS and max of the lateral error from the plan (``rms_lateral_to_plan_m``,
    ``max_lateral_to_plan_m``, along-track likewise) and of the distance from the mission's
    legs (``rms_path_error_m``, ``max_path_error_m``: the nearest leg segment, as ``usv-demo``'s
    path error far from a crossing), over the samples after the first; and the same distance
    for the plan itself (``plan_max_path_error_m``: the floor a boat exactly on the plan has)."""
    from sitl.usv_demo import MISSION_NE_M
    from sitl.usv_demo import segment_distance_m as seg

    legs = legs_of(MISSION_NE_M if mission_ne_m is None else mission_ne_m)
    e_al, e_lat = plan_errors(np.asarray(x), np.asarray(y), ref)

    def dist(px, py):
        return np.array([min(seg(a, b, *leg) for leg in legs) for a, b in zip(px, py, strict=True)])

    d = dist(x[1:], y[1:])
    dp = dist(ref[0, 1:], ref[1, 1:])
    return {"rms_lateral_to_plan_m": float(np.sqrt(np.mean(e_lat[1:] ** 2))),
            "max_lateral_to_plan_m": float(np.max(np.abs(e_lat[1:]))),
            "max_along_to_plan_m": float(np.max(np.abs(e_al[1:]))),
            "rms_path_error_m": float(np.sqrt(np.mean(d**2))),
            "max_path_error_m": float(np.max(d)),
            "plan_rms_path_error_m": float(np.sqrt(np.mean(dp**2))),
            "plan_max_path_error_m": float(np.max(dp))}


def receding_horizon_run(cfg: ExplorerConfig, reference: MissionReference, *, seed: int = 1,
                         knows_waves: bool = False, holds_wave_load: bool = False,
                         preview_steps: int | None = None, forecast_along: str = "prediction",
                         horizon_steps: int = 60,
                         limits: InputLimits | None = None, max_iter: int = 100,
                         progress=None) -> dict:
    """A causal nonlinear MPC on the oracle's own model, in closed loop with that model: what
    the bound loses when the sea is not known in advance.

    The "plant" is :func:`solve_mission_oracle`'s model with the seed's whole sea (so the
    controller's model is exact but for what it is not told). Every 0.1 s the controller solves
    the same objective over ``horizon_steps`` periods from the plant's true state (IPOPT, warm
    started from its previous plan), applies its first move, and the plant takes one period.
    Its model has the current and wind of the present period held over the horizon (a
    causal controller estimates the slowly varying flow) and, with ``knows_waves=False``, no
    waves; with ``knows_waves=True`` the true waves over its horizon (a perfect wave predictor
    of that reach), or with ``preview_steps`` = P < ``horizon_steps`` over its first P periods
    only, the waves' load of the last of them then held in the body frame (a perfect predictor
    of P periods' reach). ``forecast_along`` says where the told waves are evaluated:
    ``"prediction"``, on the model's own predicted path and heading (the forecast knows how the
    hull's turning changes the load); ``"present-motion"``, once per step at the places the
    hull would reach holding its present heading and velocity over ground, at the present
    heading, then entered as a body-frame load that depends on time only — what
    :class:`sitl.wave_forecast.WaveLoadForecast` gives the RDO-MPC (``usv-demo --wave-preview``).
    With ``holds_wave_load=True`` (and ``knows_waves=False``) its model
    has, in place of the waves, the waves' mean load of the last period in the body frame,
    held over the horizon: what a perfect disturbance observer gives a controller that assumes
    today's disturbance lasts, as the RDO-MPC's incremental model does. The along-track bound
    of the oracle is a penalty here (a hard bound could leave a step infeasible), and a small
    heading term (:data:`RECEDING_HEADING_WEIGHT`) keeps a short horizon from sailing astern.
    Returns the metrics of :func:`score_mission`, ``solver_failures`` (steps whose solve did
    not converge; their plan is applied as IPOPT left it), ``states`` / ``U_N`` as
    :func:`solve_mission_oracle`'s and, with ``holds_wave_load``, ``wave_load_held`` (n, 3):
    the load (X N, Y N, N N·m; body frame) its model held at each step.
    """
    ca = _require_casadi()
    if not isinstance(knows_waves, bool):
        raise ValueError(f"knows_waves must be True or False, got {knows_waves!r}")
    if not isinstance(holds_wave_load, bool):
        raise ValueError(f"holds_wave_load must be True or False, got {holds_wave_load!r}")
    if knows_waves and holds_wave_load:
        raise ValueError("knows_waves and holds_wave_load exclude each other: a controller told "
                         "the waves over its horizon has no need to hold the last period's load")
    if forecast_along not in FORECAST_ALONG:
        raise ValueError(f"forecast_along must be one of {', '.join(FORECAST_ALONG)}, got "
                         f"{forecast_along!r}")
    if forecast_along != "prediction" and not knows_waves:
        raise ValueError("forecast_along says where the forecast's waves are evaluated: it "
                         "needs knows_waves=True")
    if not (isinstance(horizon_steps, int) and 5 <= horizon_steps <= 600):
        raise ValueError(f"horizon_steps must be an integer in [5, 600], got {horizon_steps!r}")
    if preview_steps is not None:
        if not knows_waves:
            raise ValueError("preview_steps is the reach of the wave forecast: it needs "
                             "knows_waves=True")
        if not (isinstance(preview_steps, int) and not isinstance(preview_steps, bool)
                and 1 <= preview_steps <= horizon_steps):
            raise ValueError(f"preview_steps must be an integer in [1, horizon_steps = "
                             f"{horizon_steps}], got {preview_steps!r}")
    lim = limits or oracle_limits(cfg)
    n, H = reference.n, horizon_steps
    hull = HullParams.from_config(cfg.vessel)
    alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
    table = side_force_table(alloc, lim)
    toggles = EnvironmentToggles(current=True, wind=True, waves=True)
    dist = record_disturbance(cfg, seed, toggles, n, float(reference.t_s[0]))
    lag = cfg.thrusters.time_constant_s
    plant, _ = _model_functions(hull, dist, lag, table, 1)
    calm_dist = dataclasses.replace(dist, waves_on=False)
    # the forecast along the present motion enters as a body-frame load (3, H), a parameter
    present = forecast_along == "present-motion"
    model, _ = _model_functions(hull, dist if knows_waves and not present else calm_dist, lag,
                                table, 1, body_load=holds_wave_load or present)
    wave_fn = wave_load_function(dist).map(H) if present else None
    P = H if preview_steps is None else preview_steps
    # the wave-free model: with it the waves' load is the plant's (or the forecast's) mean env
    # load over a period less this model's, from the same state and move (N, N, N·m; body
    # frame); past the forecast's reach, the same with the last forecast load held
    calm_model = _model_functions(hull, calm_dist, lag, table, 1)[0] \
        if holds_wave_load or (P < H and not present) else None
    beyond = _model_functions(hull, calm_dist, lag, table, 1, body_load=True)[0] \
        if P < H and not present else None
    # the reference padded past its end (the plan's last point held) for the last horizons
    ref = np.hstack([reference.ref, np.repeat(reference.ref[:, -1:], H, axis=1)])
    t_all = reference.t_s[0] + np.arange(n + H + 1) * PERIOD_S
    opti = ca.Opti()
    X = opti.variable(8, H + 1)
    U = opti.variable(2, H)
    p_x0 = opti.parameter(8)
    p_ref = opti.parameter(3, H)
    p_t = opti.parameter(1, H)
    p_flow = opti.parameter(4)
    p_u0 = opti.parameter(2)
    p_load = opti.parameter(3) if holds_wave_load else None
    p_forecast = opti.parameter(3, H) if present else None
    # the forecast's times: each period's middle, from the present state's time
    mid_s = (np.arange(H) + 0.5) * PERIOD_S
    if present:
        F = model.map(H, "serial")
        opti.subject_to(X[:, 1:] == F(X[:, :-1], U, p_t, ca.repmat(p_flow, 1, H),
                                      p_forecast)[0])
    else:
        F = model.map(P, "serial")
        args = [X[:, :P], U[:, :P], p_t[:, :P], ca.repmat(p_flow, 1, P)]
        if holds_wave_load:
            args.append(ca.repmat(p_load, 1, P))
        opti.subject_to(X[:, 1:P + 1] == F(*args)[0])
    if P < H and not present:
        xl, ul, tl = X[:, P - 1], U[:, P - 1], p_t[:, P - 1]
        last = (model(xl, ul, tl, p_flow)[1] - calm_model(xl, ul, tl, p_flow)[1])
        G = beyond.map(H - P, "serial")
        opti.subject_to(X[:, P + 1:] == G(X[:, P:-1], U[:, P:], p_t[:, P:],
                                          ca.repmat(p_flow, 1, H - P),
                                          ca.repmat(last, 1, H - P))[0])
    opti.subject_to(X[:, 0] == p_x0)
    opti.subject_to(opti.bounded(lim.tau_u_min_N / _KN, U[0, :], lim.tau_u_max_N / _KN))
    opti.subject_to(opti.bounded(-lim.tau_r_max_Nm / _KN, U[1, :], lim.tau_r_max_Nm / _KN))
    dU = ca.horzcat(U[:, :1] - p_u0, U[:, 1:] - U[:, :-1])
    opti.subject_to(opti.bounded(-lim.tau_u_rate_N_s * PERIOD_S / _KN, dU[0, :],
                                 lim.tau_u_rate_N_s * PERIOD_S / _KN))
    opti.subject_to(opti.bounded(-lim.tau_r_rate_Nm_s * PERIOD_S / _KN, dU[1, :],
                                 lim.tau_r_rate_Nm_s * PERIOD_S / _KN))
    e_al, e_lat = plan_errors(X[0, 1:], X[1, 1:], [p_ref[0, :], p_ref[1, :], p_ref[2, :]])
    over = ca.fmax(ca.fabs(e_al) - 15.0, 0)
    heading = 2.0 * ca.sum2(1.0 - ca.cos(X[2, 1:] - p_ref[2, :]))
    opti.minimize((ca.sumsqr(e_lat) + ALONG_WEIGHT * ca.sumsqr(e_al) + 100.0 * ca.sumsqr(over)
                   + RECEDING_HEADING_WEIGHT * heading
                   + STEP_REGULARISER * _KN**2 * ca.sumsqr(dU)) / H)
    opti.solver("ipopt", {"print_time": False, "ipopt.max_iter": max_iter, "ipopt.tol": 1e-6,
                          "ipopt.print_level": 0, "ipopt.sb": "yes",
                          "ipopt.mu_strategy": "adaptive", "ipopt.warm_start_init_point": "yes"})
    s = np.array([ref[0, 0], ref[1, 0], ref[2, 0], 0, 0, 0, 0, 0], dtype=float)
    u_prev = np.zeros(2)
    xs, us = [s.copy()], []
    Xw = np.tile(s[:, None], (1, H + 1))
    Uw = np.zeros((2, H))
    failures = 0
    wave_load = np.zeros(3)
    held_loads, forecasts = [], []
    t_start = time.perf_counter()
    for k in range(n):
        opti.set_value(p_x0, s)
        if holds_wave_load:
            opti.set_value(p_load, wave_load)
            held_loads.append(wave_load.copy())
        if present:
            fc = present_motion_forecast(wave_fn, s, t_all[k], mid_s, P)
            opti.set_value(p_forecast, fc)
            forecasts.append(fc[:, 0])
        opti.set_value(p_ref, ref[:, k + 1:k + 1 + H])
        opti.set_value(p_t, t_all[k:k + H].reshape(1, -1))
        opti.set_value(p_flow, dist.flow[k])
        opti.set_value(p_u0, u_prev)
        opti.set_initial(X, Xw)
        opti.set_initial(U, Uw)
        try:
            sol = opti.solve()
            Xv, Uv = np.array(sol.value(X)), np.array(sol.value(U)).reshape(2, H)
        except RuntimeError:
            failures += 1
            Xv, Uv = np.array(opti.debug.value(X)), np.array(opti.debug.value(U)).reshape(2, H)
        u = Uv[:, 0]
        s_next, load_true = plant(s, u, t_all[k], dist.flow[k])
        if holds_wave_load:
            wave_load = np.array(load_true - calm_model(s, u, t_all[k], dist.flow[k])[1]).ravel()
        s = np.array(s_next).ravel()
        xs.append(s.copy())
        us.append(u.copy())
        u_prev = u
        Xw = np.hstack([Xv[:, 1:], Xv[:, -1:]])
        Xw[:, 0] = s
        Uw = np.hstack([Uv[:, 1:], Uv[:, -1:]])
        if progress is not None:
            progress(k + 1, n)
    out = _closed_loop_result(
        xs, np.array(us) * _KN, reference, seed=seed, knows_waves=knows_waves,
        holds_wave_load=holds_wave_load, preview_steps=P if knows_waves else 0,
        forecast_along=forecast_along if knows_waves else None, horizon_steps=H,
        solver_failures=failures, run_s=time.perf_counter() - t_start,
        t0_s=float(reference.t_s[0]), duration_s=n * PERIOD_S,
        tau_u_rate_N_s=lim.tau_u_rate_N_s, tau_r_rate_Nm_s=lim.tau_r_rate_Nm_s)
    if holds_wave_load:
        out["wave_load_held"] = np.array(held_loads)
    if present:
        out["wave_forecast_first"] = np.array(forecasts)
    return out


def _closed_loop_result(xs: list, u_N: np.ndarray, reference: MissionReference,
                        **fields) -> dict:
    """A closed-loop run's output: :func:`score_mission` of the states ``xs`` (the model's,
    forces in kN) against ``reference``, the ``fields`` given, ``states`` (n + 1, 8; forces
    in N) and ``U_N`` (n, 2)."""
    states = np.array(xs)
    out = score_mission(states[:, 0], states[:, 1], reference.ref)
    out.update(fields)
    states[:, 6:] *= _KN
    out["states"] = states
    out["U_N"] = np.asarray(u_N, dtype=float)
    return out


def present_motion_forecast(wave_fn, s: np.ndarray, t0_s: float, ahead_s: np.ndarray,
                            reach: int | None = None) -> np.ndarray:
    """(3, H) the waves' body-frame load (N, N, N·m) at t0_s + ``ahead_s`` (H,) on a hull
    that leaves the state ``s``'s position at ``t0_s`` holding its heading and velocity over
    ground (the rule of :class:`sitl.wave_forecast.WaveLoadForecast`); past ``reach`` of them
    the last load is held (None: all known). ``wave_fn``: :func:`sitl.oracle.wave_load_function`
    mapped over H."""
    x, y, psi, u, v = (float(q) for q in s[:5])
    c, sn = math.cos(psi), math.sin(psi)
    dt = np.asarray(ahead_s, dtype=float)
    xs, ys = x + (u * c - v * sn) * dt, y + (u * sn + v * c) * dt
    load = np.array(wave_fn((t0_s + dt)[None], xs[None], ys[None], np.full((1, dt.size), psi)))
    if reach is not None:
        load[:, reach:] = load[:, reach - 1:reach]
    return load


def rdo_mpc_run(cfg: ExplorerConfig, reference: MissionReference, *, seed: int = 1,
                knows_waves: bool = False, waves: bool = True, flow: bool = True,
                check_prediction: bool = False, controller_cfg=None, guidance_cfg=None,
                progress=None) -> dict:
    """The product's RDO-MPC in the loop of :func:`receding_horizon_run`: the same plant (the
    oracle's model with the seed's sea), the same plan, the same information, so its figures
    compare with the nonlinear MPC's like for like, and a whole plan takes seconds.

    The controller is the mission controller's (:func:`autopilot.mission_mpc.build_mission_mpc`
    with config/controller.yaml's ``ours`` and config/guidance.yaml's ``mission_mpc``, or the
    ``controller_cfg`` / ``guidance_cfg`` given). Every 0.1 s it gets the plant's true state
    (with the present current as a perfect filter's estimate), the plan as a fixed
    time-parametrised reference (x_d, y_d, ψ_d, u_d, r_d, v_d = 0; u̇_d, ṙ_d by differences)
    and the wrench it asked for the period before as the allocation's realised wrench (the
    plant takes the wrench; its allocation side force comes from the table, as the bound's).
    Guidance is not in the loop: a boat that falls behind or loses its heading is not given a
    new reference, as the nonlinear MPC is not. With ``knows_waves`` it is given the seed's
    true wave loads over its horizon along its present motion (``forecast_along=
    "present-motion"``: what ``usv-demo --wave-preview`` gives it, from the same wave
    function as the plant), as its disturbance forecast. ``waves`` / ``flow`` = False take the
    waves / the current and wind out of the plant (calm-water ladders). With
    ``check_prediction`` every step also runs the plant over the horizon under the wrench the
    MPC planned (:meth:`~autopilot.control.rdo_mpc.RdoMpcController.planned_wrench`) and
    compares the tracking errors it reaches with those the MPC predicted: what its linear
    prediction gets wrong about its own moves. Returns :func:`score_mission`'s metrics,
    ``qp_unsolved`` (steps whose QP fell back), ``states`` and ``U_N`` as
    :func:`receding_horizon_run`'s and, with ``check_prediction``,
    ``prediction_heading_error_deg`` and ``prediction_cross_error_m`` (n, N_p): predicted less
    reached ψ_e and y_e at t_k + i T_s, i = 1 … N_p, and ``prediction_summary``: their median
    and 95th-percentile magnitudes at 1, 2, 3 and N_p T_s ahead.
    """
    from autopilot.control.params import load_controller_config
    from autopilot.gnc import wrap_pi
    from autopilot.guidance.config import load_guidance_config
    from autopilot.messages import VesselState, WrenchDemand
    from autopilot.mission_mpc import build_mission_mpc, mission_input_limits
    from autopilot.trajectory import Trajectory

    for name, v in (("knows_waves", knows_waves), ("waves", waves), ("flow", flow),
                    ("check_prediction", check_prediction)):
        if not isinstance(v, bool):
            raise ValueError(f"{name} must be True or False, got {v!r}")
    if knows_waves and not waves:
        raise ValueError("knows_waves tells the controller the plant's waves: it needs "
                         "waves=True")
    if reference.motion is None:
        raise ValueError("the RDO-MPC needs the plan's speed and yaw rate (u_d, r_d): give a "
                         "reference read from a flight log (reference_from_flight_log)")
    n = reference.n
    hull = HullParams.from_config(cfg.vessel)
    alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
    limits = mission_input_limits(cfg, alloc)
    ctl = build_mission_mpc(controller_cfg or load_controller_config(),
                            guidance_cfg or load_guidance_config(), hull, limits,
                            cfg.thrusters.time_constant_s, thrusters=cfg.thrusters)
    table = side_force_table(alloc, oracle_limits(cfg))
    toggles = EnvironmentToggles(current=flow, wind=flow, waves=waves)
    dist = record_disturbance(cfg, seed, toggles, n, float(reference.t_s[0]))
    plant, _ = _model_functions(hull, dist, cfg.thrusters.time_constant_s, table, 1)
    t = reference.t_s
    u_d, r_d = reference.motion
    traj = Trajectory(t, {"x_m": reference.ref[0], "y_m": reference.ref[1],
                          "psi_rad": reference.ref[2], "u_m_s": u_d, "v_m_s": 0.0 * u_d,
                          "r_rad_s": r_d, "u_dot_m_s2": np.gradient(u_d, PERIOD_S),
                          "r_dot_rad_s2": np.gradient(r_d, PERIOD_S)}, "plan")
    s = np.array([reference.ref[0, 0], reference.ref[1, 0], reference.ref[2, 0], 0, 0, 0, 0, 0],
                 dtype=float)
    if knows_waves:
        wave_fn = wave_load_function(dist).map(ctl.horizon_np + 1)
        inv_m = np.array([1.0 / hull.m11, 1.0 / hull.m22, 1.0 / hull.m33])

        def forecast(t_s: float, times_s: np.ndarray) -> np.ndarray:
            # at the horizon's sample times, from the loop's present state ``s``
            ahead = np.asarray(times_s, dtype=float) - t_s
            return present_motion_forecast(wave_fn, s, t_s, ahead).T * inv_m

        ctl.disturbance_forecast = forecast
    H = ctl.horizon_np
    if check_prediction:
        ahead = plant.mapaccum(H)
        t_pad = t[0] + np.arange(n + H) * PERIOD_S
        flow_pad = np.vstack([dist.flow, np.repeat(dist.flow[-1:], H, axis=0)])
        ref_pad = traj.sample_many(t_pad + PERIOD_S)  # the reference at t_k + i T_s, i ≥ 1
        err_psi, err_y = np.full((n, H), np.nan), np.full((n, H), np.nan)
    applied = None
    xs, us = [s.copy()], []
    unsolved = 0
    t_start = time.perf_counter()
    for k in range(n):
        tk = float(t[k])
        cur = (float(dist.flow[k][0]), float(dist.flow[k][1]))
        state = VesselState(tk, float(s[0]), float(s[1]), float(wrap_pi(s[2])), float(s[3]),
                            float(s[4]), float(s[5]), *cur)
        out = ctl.step(tk, state, traj, applied)
        unsolved += not bool(out.status.get("qp_solved", True))
        plan = ctl.planned_wrench() if check_prediction else None
        if plan is not None:
            reach = np.array(ahead(s, plan.T / _KN, t_pad[k:k + H].reshape(1, -1),
                                   flow_pad[k:k + H].T)[0])
            rf = ref_pad[:, k:k + H]
            dx, dy = reach[0] - rf[0], reach[1] - rf[1]
            y_e = -np.sin(reach[2]) * dx + np.cos(reach[2]) * dy
            pred = ctl.predicted_errors()
            err_psi[k] = np.degrees(wrap_pi(pred[:, 2] - (reach[2] - rf[2])))
            err_y[k] = pred[:, 1] - y_e
        u = np.array([out.demand.tau_u_N, out.demand.tau_r_Nm])
        applied = WrenchDemand(tk, float(u[0]), float(u[1]))
        s = np.array(plant(s, u / _KN, t[k], dist.flow[k])[0]).ravel()
        xs.append(s.copy())
        us.append(u)
        if progress is not None:
            progress(k + 1, n)
    out = _closed_loop_result(
        xs, np.array(us), reference, seed=seed, controller="rdo-mpc", knows_waves=knows_waves,
        forecast_along="present-motion" if knows_waves else None, waves=waves, flow=flow,
        qp_unsolved=unsolved, run_s=time.perf_counter() - t_start, t0_s=float(t[0]),
        duration_s=n * PERIOD_S)
    if check_prediction:
        out["prediction_heading_error_deg"] = err_psi
        out["prediction_cross_error_m"] = err_y
        summary = {}
        for ahead_s in sorted({1.0, 2.0, 3.0, H * PERIOD_S}):
            i = min(round(ahead_s / PERIOD_S), H) - 1
            for key, e in (("heading_deg", err_psi), ("cross_m", err_y)):
                a = np.abs(e[:, i][np.isfinite(e[:, i])])
                summary[f"{key}_{ahead_s:g}s"] = (
                    [float(np.median(a)), float(np.percentile(a, 95))] if a.size else None)
        out["prediction_summary"] = summary
    return out


def rti_mpc_run(cfg: ExplorerConfig, reference: MissionReference, *, seed: int = 1,
                knows_waves: bool = False, horizon_steps: int = 60,
                limits: InputLimits | None = None, progress=None) -> dict:
    """A linear MPC that re-linearises along its own plan (a real-time iteration: one QP per
    step), in the loop of :func:`receding_horizon_run`, on the same model, objective, box and
    information: what a QP-based controller gives when its prediction follows the trajectory
    it plans, where the RDO-MPC's is linearised once about the reference.

    Every 0.1 s the last plan's moves, shifted by one period, are run through the model from
    the plant's true state (the nominal trajectory); the model is linearised about that
    trajectory period by period (A_i, B_i, CasADi's exact Jacobians), and one QP in the moves'
    corrections (OSQP) minimises the Gauss–Newton form of :func:`receding_horizon_run`'s
    objective: the lateral error, :data:`ALONG_WEIGHT` × the along-track error, the 15 m
    along-track penalty, :data:`RECEDING_HEADING_WEIGHT` × 2 (1 − cos ψ_e) and the step
    regulariser, with the box and its rates hard. Its first move is applied. The model has the
    present current and wind held, no waves, and with ``knows_waves`` the waves' load along the
    present motion (:func:`present_motion_forecast`, as ``forecast_along="present-motion"``).
    Returns :func:`score_mission`'s metrics, ``qp_failures`` (steps whose QP was not solved;
    the shifted plan is used), ``states`` and ``U_N`` as :func:`receding_horizon_run`'s.
    """
    import osqp
    import scipy.sparse as sps

    ca = _require_casadi()
    if not isinstance(knows_waves, bool):
        raise ValueError(f"knows_waves must be True or False, got {knows_waves!r}")
    if not (isinstance(horizon_steps, int) and not isinstance(horizon_steps, bool)
            and 5 <= horizon_steps <= 600):
        raise ValueError(f"horizon_steps must be an integer in [5, 600], got {horizon_steps!r}")
    lim = limits or oracle_limits(cfg)
    n, H = reference.n, horizon_steps
    hull = HullParams.from_config(cfg.vessel)
    table = side_force_table(Allocator(ThrusterGeometry.from_config(cfg.thrusters)), lim)
    dist = record_disturbance(cfg, seed, EnvironmentToggles(current=True, wind=True,
                                                            waves=True),
                              n, float(reference.t_s[0]))
    lag = cfg.thrusters.time_constant_s
    plant, _ = _model_functions(hull, dist, lag, table, 1)
    model, _ = _model_functions(hull, dataclasses.replace(dist, waves_on=False), lag, table, 1,
                                body_load=True)
    sym = [ca.SX.sym(name, dim) for name, dim in (("s", 8), ("u", 2), ("t", 1), ("flow", 4),
                                                  ("load", 3))]
    nxt = model(*sym)[0]
    lin = ca.Function("rti_linearisation", sym,
                      [ca.jacobian(nxt, sym[0]), ca.jacobian(nxt, sym[1])]).map(H)
    rollout = model.mapaccum(H)
    wave_fn = wave_load_function(dist).map(H) if knows_waves else None
    mid_s = (np.arange(H) + 0.5) * PERIOD_S  # each period's middle, from the present state
    ref = np.hstack([reference.ref, np.repeat(reference.ref[:, -1:], H, axis=1)])
    t_all = reference.t_s[0] + np.arange(n + H + 1) * PERIOD_S
    u_lo = np.array([lim.tau_u_min_N, -lim.tau_r_max_Nm]) / _KN
    u_hi = np.array([lim.tau_u_max_N, lim.tau_r_max_Nm]) / _KN
    du_hi = np.array([lim.tau_u_rate_N_s, lim.tau_r_rate_Nm_s]) * PERIOD_S / _KN
    nu = 2 * H
    diff = np.eye(nu) - np.eye(nu, k=-2)  # ΔU_j = U_j − U_{j−1} (U_{−1} the last move)
    a_con = sps.csc_matrix(np.vstack([np.eye(nu), diff]))
    reg = STEP_REGULARISER * _KN**2
    p_reg = reg * diff.T @ diff
    # P's upper triangle, dense, in CSC order (by column, then row): the same pattern every step
    rows, cols = np.triu_indices(nu)
    order = np.lexsort((rows, cols))
    rows, cols = rows[order], cols[order]
    qp = osqp.OSQP()
    qp_ready = False
    s = np.array([ref[0, 0], ref[1, 0], ref[2, 0], 0, 0, 0, 0, 0], dtype=float)
    u_prev = np.zeros(2)
    u_bar = np.zeros((H, 2))
    xs, us = [s.copy()], []
    failures = 0
    t_start = time.perf_counter()
    for k in range(n):
        times = t_all[k:k + H].reshape(1, -1)
        flow = np.repeat(dist.flow[k][:, None], H, axis=1)
        load = (present_motion_forecast(wave_fn, s, t_all[k], mid_s)
                if knows_waves else np.zeros((3, H)))
        x_bar = np.array(rollout(s, u_bar.T, times, flow, load)[0])  # states 1 … H
        x_from = np.hstack([s[:, None], x_bar[:, :-1]])
        a_i, b_i = lin(x_from, u_bar.T, times, flow, load)
        a_i = np.array(a_i).reshape(8, H, 8).transpose(1, 0, 2)
        b_i = np.array(b_i).reshape(8, H, 2).transpose(1, 0, 2)
        sens = np.zeros((H, 8, nu))  # ∂ state i + 1 / ∂ corrections
        cur = np.zeros((8, nu))
        for i in range(H):
            cur = a_i[i] @ cur
            cur[:, 2 * i:2 * i + 2] += b_i[i]
            sens[i] = cur
        rf = ref[:, k + 1:k + 1 + H]
        c, sn = np.cos(rf[2]), np.sin(rf[2])
        dx, dy = x_bar[0] - rf[0], x_bar[1] - rf[1]
        e_al, e_lat = c * dx + sn * dy, -sn * dx + c * dy
        g_al = c[:, None] * sens[:, 0] + sn[:, None] * sens[:, 1]
        g_lat = -sn[:, None] * sens[:, 0] + c[:, None] * sens[:, 1]
        e_psi = np.angle(np.exp(1j * (x_bar[2] - rf[2])))
        r_psi = 2.0 * np.sin(e_psi / 2.0)  # r² = 2 (1 − cos ψ_e)
        g_psi = np.cos(e_psi / 2.0)[:, None] * sens[:, 2]
        over = np.abs(e_al) > 15.0
        r_over = 10.0 * (e_al - 15.0 * np.sign(e_al)) * over
        g_over = 10.0 * g_al * over[:, None]
        p = (g_lat.T @ g_lat + ALONG_WEIGHT * g_al.T @ g_al + g_over.T @ g_over
             + RECEDING_HEADING_WEIGHT * g_psi.T @ g_psi + p_reg) / H
        ub = u_bar.ravel()
        du_bar = diff @ ub - np.concatenate([u_prev, np.zeros(nu - 2)])
        q = (g_lat.T @ e_lat + ALONG_WEIGHT * g_al.T @ e_al + g_over.T @ r_over
             + RECEDING_HEADING_WEIGHT * g_psi.T @ r_psi + reg * diff.T @ du_bar) / H
        lo = np.concatenate([np.tile(u_lo, H) - ub, -np.tile(du_hi, H) - du_bar])
        hi = np.concatenate([np.tile(u_hi, H) - ub, np.tile(du_hi, H) - du_bar])
        if not qp_ready:
            p_csc = sps.csc_matrix((p[rows, cols], (rows, cols)), shape=(nu, nu))
            qp.setup(p_csc, q, a_con, lo, hi, verbose=False, eps_abs=1e-6, eps_rel=1e-6,
                     max_iter=20000, polishing=False)
            qp_ready = True
        else:
            qp.update(Px=p[rows, cols], q=q, l=lo, u=hi)
        res = qp.solve(raise_error=False)
        if res.info.status == "solved" and np.isfinite(res.x).all():
            u_bar = u_bar + res.x.reshape(H, 2)
        else:
            failures += 1
        u = np.clip(u_bar[0], np.maximum(u_lo, u_prev - du_hi), np.minimum(u_hi, u_prev + du_hi))
        s = np.array(plant(s, u, t_all[k], dist.flow[k])[0]).ravel()
        xs.append(s.copy())
        us.append(u.copy())
        u_prev = u
        u_bar = np.vstack([u_bar[1:], u_bar[-1:]])
        if progress is not None:
            progress(k + 1, n)
    return _closed_loop_result(
        xs, np.array(us) * _KN, reference, seed=seed, controller="rti-mpc",
        knows_waves=knows_waves, forecast_along="present-motion" if knows_waves else None,
        horizon_steps=H, qp_failures=failures, run_s=time.perf_counter() - t_start,
        t0_s=float(reference.t_s[0]), duration_s=n * PERIOD_S,
        tau_u_rate_N_s=lim.tau_u_rate_N_s, tau_r_rate_Nm_s=lim.tau_r_rate_Nm_s)
