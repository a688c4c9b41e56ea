"""Section 4 scenarios run in deterministic lockstep: plant → controller → allocation → plant.

One period (T_s = 0.1 s) of the loop, in the order data flows on the boat:

1. the controller reads the plant's ground-truth state (no estimator in this loop) and the
   reference, and demands a total wrench (τ_u, τ_r);
2. the allocation turns it into thrusts and rudder angles, honouring the thrusters' limits;
3. the plant integrates the actuators, hull and environment over the period.

Metrics are computed the same way for every controller (:func:`score_run`):
``cumulative_cost`` is the realised Eq. 33 stage cost Σ_k (e_kᵀ Q e_k + ΔU_kᵀ R ΔU_k) with Q,
R of Table 3, e = [x_e, y_e, ψ_e] the actual errors at the end of each period, ΔU the step
change of the wrench the allocation commanded from the thrusters (compensation included).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.attainable_set import controller_limits
from autopilot.config import ExplorerConfig
from autopilot.control.base import InputLimits, TrackingController, tracking_error
from autopilot.control.baselines import BASELINE_NAMES, load_baselines_config, make_baseline
from autopilot.control.params import (
    MPC_FAMILY,
    ControllerConfig,
    build_mpc_family,
    load_controller_config,
)
from autopilot.flight_log import FlightLogWriter, record_from_tick
from autopilot.messages import WrenchDemand
from autopilot.trajectory import (
    Trajectory,
    curvature_reference,
    initial_pose_from_error,
    large_manoeuvre_reference,
    sinusoid_reference,
)
from autopilot.vessel import HullParams
from sitl.environment import EnvironmentToggles
from sitl.plant import Plant

CONTROLLERS = ("rdo-mpc", "mpc", "mpc-wf", "asmc", "los-pid")
Q_COST = np.array([1e3, 1e3, 5e3])  # Table 3
R_COST = np.array([0.1, 0.1])  # Table 3
LOST_TRACK_M = 50.0


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    duration_s: float
    parameter_perturbation: float  # plant vs the controllers' nominal model
    observer_k: float | None  # Test 3 sets k_u = k_r = 4
    reference: str  # which reference generator


SCENARIOS: dict[str, Scenario] = {
    "test1": Scenario("test1", 200.0, 0.0, None, "sinusoid"),
    "test1-perturbed": Scenario("test1-perturbed", 200.0, 0.1, None, "sinusoid"),
    "test2": Scenario("test2", 250.0, 0.0, None, "curvature"),
    # Section 4: Test 3 "with parameter variation"; we use the same 10 % as Test 1.
    "test3": Scenario("test3", 150.0, 0.1, 4.0, "large"),
}

# X(0) = [5, 2, 0, 0, 0, 0] (Section 4)
INITIAL_ERROR = (5.0, 2.0, 0.0)


def reference_for(s: Scenario) -> Trajectory:
    if s.reference == "sinusoid":
        return sinusoid_reference(s.duration_s)
    if s.reference == "curvature":
        return curvature_reference(s.duration_s)
    return large_manoeuvre_reference(s.duration_s)


def input_limits(cfg: ExplorerConfig, alloc: Allocator | None = None) -> InputLimits:
    """Controller limits: the box inside Table 2 ∩ the thrusters' attainable set (with rudders),
    over the surge range the scenarios use (docs/allocation.md), and Table 2's rates."""
    cl = controller_limits(cfg, mode="rudder", alloc=alloc, tau_u_range_N=(-2000.0, 12000.0))
    return InputLimits(
        tau_u_min_N=cl.tau_u_min_N,
        tau_u_max_N=cl.tau_u_max_N,
        tau_r_max_Nm=cl.tau_r_max_Nm,
        tau_u_rate_N_s=cfg.limits.tau_u_rate_N_s,
        tau_r_rate_Nm_s=cfg.limits.tau_r_rate_Nm_s,
    )


def make_controller(
    name: str,
    hull: HullParams,
    limits: InputLimits,
    *,
    as_printed: bool = False,
    rho_zeta: float | None = None,
    observer_k: float | None = None,
    controller_cfg: ControllerConfig | None = None,
) -> TrackingController:
    if name in MPC_FAMILY:
        cc = controller_cfg or load_controller_config()
        cset = cc.as_printed if as_printed else cc.ours
        return build_mpc_family(
            name, cset, hull, limits, rho_zeta=rho_zeta, observer_k=observer_k
        )
    if name in BASELINE_NAMES:
        return make_baseline(name, hull, limits, load_baselines_config())
    raise ValueError(f"unknown controller {name!r}; choose one of {CONTROLLERS}")


@dataclass
class RunLog:
    """Per-period arrays of one run (columns documented in :meth:`as_columns`)."""

    t_s: list[float] = field(default_factory=list)
    err: list[tuple[float, float, float]] = field(default_factory=list)
    pose: list[tuple[float, float, float]] = field(default_factory=list)
    ref_pose: list[tuple[float, float]] = field(default_factory=list)
    demand: list[tuple[float, float]] = field(default_factory=list)
    applied: list[tuple[float, float, float]] = field(default_factory=list)
    # what the thrusters really delivered (lag included), mean over the step: [τ_u, τ_v, τ_r]
    tau_actuator: list[np.ndarray] = field(default_factory=list)
    tau_env: list[np.ndarray] = field(default_factory=list)
    tau_env_slow: list[np.ndarray] = field(default_factory=list)
    status: list[dict] = field(default_factory=list)
    step_ms: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class RunResult:
    scenario: str
    controller: str
    seed: int
    as_printed: bool
    metrics: dict
    log: RunLog


def run_scenario(
    cfg: ExplorerConfig,
    scenario: str,
    controller: str,
    *,
    seed: int = 1,
    as_printed: bool = False,
    rho_zeta: float | None = None,
    waves: bool = True,
    environment: bool = True,
    controller_cfg: ControllerConfig | None = None,
    duration_s: float | None = None,
    alloc: Allocator | None = None,
    limits: InputLimits | None = None,
    current_feed: str = "none",
    flight_log: FlightLogWriter | None = None,
) -> RunResult:
    """Run one scenario closed loop and score it. Never raises on divergence: a run that
    leaves the reference by more than 50 m or goes non-finite stops and is ``lost_track``.

    ``flight_log``: a :class:`~autopilot.flight_log.FlightLogWriter` that gets one record per
    control period (estimate, reference, demand, allocation, QP status, d̂); the caller
    closes it."""
    if current_feed not in ("none", "truth"):
        raise ValueError(f"current_feed must be 'none' or 'truth', got {current_feed!r}")
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {tuple(SCENARIOS)}")
    sc = SCENARIOS[scenario]
    if duration_s is not None:
        sc = replace(sc, duration_s=duration_s)
    ref = reference_for(sc)
    nominal = HullParams.from_config(cfg.vessel)
    plant_hull = nominal.perturbed(sc.parameter_perturbation)
    geom = ThrusterGeometry.from_config(cfg.thrusters)
    alloc = alloc or Allocator(geom)
    limits = limits or input_limits(cfg, alloc)
    ctrl = make_controller(
        controller,
        nominal,
        limits,
        as_printed=as_printed,
        rho_zeta=rho_zeta,
        observer_k=sc.observer_k,
        controller_cfg=controller_cfg,
    )
    toggles = (
        EnvironmentToggles(current=True, wind=True, waves=waves)
        if environment
        else EnvironmentToggles.none()
    )
    eta0 = initial_pose_from_error(ref.sample(0.0), *INITIAL_ERROR)
    plant = Plant(cfg, seed=seed, hull=plant_hull, eta0=eta0, nu0=(0.0, 0.0, 0.0), toggles=toggles)
    ts = ctrl.period_s
    n = round(sc.duration_s / ts)
    log = RunLog()
    state = plant.state
    prev_cmd = None
    applied: WrenchDemand | None = None
    t0 = time.perf_counter()
    diverged = False
    for k in range(n):
        t = k * ts
        c0 = time.perf_counter()
        if current_feed == "truth":
            # diagnostic: the plant's true current, as a perfect navigation filter would give
            cn, ce = plant.environment.current_velocity_ned_m_s
            state = replace(state, current_n_m_s=cn, current_e_m_s=ce)
        out = ctrl.step(t, state, ref, applied)
        d = out.demand
        res = alloc.allocate(t, d.tau_u_N, d.tau_r_Nm, prev_cmd, ts if prev_cmd else None)
        log.step_ms.append((time.perf_counter() - c0) * 1e3)
        if flight_log is not None:
            flight_log.write(record_from_tick(t, state, ref.sample(t), d, res, out.status))
        sample = plant.step(res.command, ts)
        prev_cmd = res.command
        applied = WrenchDemand(t_s=t, tau_u_N=res.tau_u_N, tau_r_Nm=res.tau_r_Nm)
        state = sample.state
        r = ref.sample(sample.t_s)
        e = tracking_error(state, r)
        log.t_s.append(sample.t_s)
        log.err.append(e)
        log.pose.append((state.x_m, state.y_m, state.psi_rad))
        log.ref_pose.append((r.x_m, r.y_m))
        log.demand.append((d.tau_u_N, d.tau_r_Nm))
        log.applied.append((res.tau_u_N, res.tau_v_N, res.tau_r_Nm))
        log.tau_env.append(sample.tau_env_N)
        log.tau_actuator.append(sample.tau_actuator_N)
        log.tau_env_slow.append(sample.tau_env_slow_N)
        log.status.append(dict(out.status))
        if not (math.isfinite(e[0]) and math.isfinite(e[1])) or math.hypot(e[0], e[1]) > 200.0:
            diverged = True
            break
    wall = time.perf_counter() - t0
    metrics = score_run(log, limits, ts, diverged)
    metrics.update(
        scenario=scenario,
        controller=controller,
        seed=seed,
        as_printed=as_printed,
        waves=waves,
        environment=environment,
        sim_time_s=len(log.t_s) * ts,
        wall_time_s=wall,
        realtime_factor=(len(log.t_s) * ts / wall) if wall > 0 else float("inf"),
    )
    if rho_zeta is not None:
        metrics["rho_zeta"] = rho_zeta
    return RunResult(scenario, controller, seed, as_printed, metrics, log)


def score_run(log: RunLog, limits: InputLimits, ts: float, diverged: bool) -> dict:
    """The tracking metrics (docs/controller.md), the same for every controller."""
    err = np.asarray(log.err, dtype=float).reshape(-1, 3)
    app = np.asarray(log.applied, dtype=float).reshape(-1, 3)[:, [0, 2]]
    dem = np.asarray(log.demand, dtype=float).reshape(-1, 2)
    du = np.diff(np.vstack([np.zeros((1, 2)), app]), axis=0)
    err_term = float(np.sum(err**2 @ Q_COST))
    du_term = float(np.sum(du**2 @ R_COST))
    # violations: the demanded total input against the controller's limits (magnitude) and
    # Table 2's rates (what the thrusters are asked for, before the allocation clips it)
    tol_mag, tol_rate = 1.0, 1e-6
    mag = (
        (dem[:, 0] < limits.tau_u_min_N - tol_mag)
        | (dem[:, 0] > limits.tau_u_max_N + tol_mag)
        | (np.abs(dem[:, 1]) > limits.tau_r_max_Nm + tol_mag)
    )
    # rate: the demand against what the thrusters were commanded the period before
    ddem = dem - np.vstack([np.zeros((1, 2)), app[:-1]])
    rate = (np.abs(ddem[:, 0]) > limits.tau_u_rate_N_s * ts * (1 + tol_rate) + 1e-6) | (
        np.abs(ddem[:, 1]) > limits.tau_r_rate_Nm_s * ts * (1 + tol_rate) + 1e-6
    )
    final_dist = float(np.hypot(err[-1, 0], err[-1, 1])) if len(err) else float("nan")
    lost = bool(diverged or not math.isfinite(final_dist) or final_dist > LOST_TRACK_M)
    st = log.status
    solved = [s.get("qp_solved") for s in st if "qp_solved" in s]
    slack = [float(s.get("slack", 0.0)) for s in st if "slack" in s]
    step = np.asarray(log.step_ms) if log.step_ms else np.zeros(1)
    return {
        "cumulative_cost": err_term + du_term,
        "error_cost": err_term,
        "input_change_cost": du_term,
        "rms_cross_track_m": float(np.sqrt(np.mean(err[:, 1] ** 2))),
        "max_abs_cross_track_m": float(np.max(np.abs(err[:, 1]))),
        "rms_along_track_m": float(np.sqrt(np.mean(err[:, 0] ** 2))),
        "rms_heading_error_rad": float(np.sqrt(np.mean(err[:, 2] ** 2))),
        "final_position_error_m": final_dist,
        "actuator_violations": {"magnitude": int(mag.sum()), "rate": int(rate.sum())},
        "qp": {
            "solves": len(solved),
            "not_solved": int(sum(1 for s in solved if not s)),
            "max_slack": float(max(slack)) if slack else 0.0,
            "mean_slack": float(np.mean(slack)) if slack else 0.0,
        },
        "step_time_ms": {
            "median": float(np.median(step)),
            "p99": float(np.percentile(step, 99)),
            "max": float(np.max(step)),
        },
        "lost_track": lost,
    }


def observer_scores(log: RunLog, hull: HullParams) -> dict:
    """d̂ against the plant's true slowly varying disturbance, per channel, as a relative RMS
    error ‖d̂ − d‖ / ‖d‖ in acceleration units (τ_env,slow / m11 and / m33)."""
    st = log.status
    if not st or "d_slow_u_m_s2" not in st[0]:
        return {}
    d_hat = np.array([[s["d_slow_u_m_s2"], s["d_slow_r_rad_s2"]] for s in st])
    slow = np.asarray(log.tau_env_slow)
    # the estimate at step k refers to the last interval, i.e. the load of step k−1
    true = np.column_stack([slow[:, 0] / hull.m11, slow[:, 2] / hull.m33])
    true = np.vstack([true[:1], true[:-1]])
    half = len(true) // 4  # skip the first quarter (convergence)
    out = {}
    for i, ch in enumerate(("u", "r")):
        e = d_hat[half:, i] - true[half:, i]
        denom = float(np.sqrt(np.mean(true[half:, i] ** 2)))
        out[f"rel_rms_error_{ch}"] = float(np.sqrt(np.mean(e**2)) / denom) if denom > 0 else None
    tilde = np.array([[s["u_tilde_m_s"], s["r_tilde_rad_s"]] for s in st])
    out["max_abs_u_tilde_m_s"] = float(np.max(np.abs(tilde[:, 0])))
    out["max_abs_r_tilde_rad_s"] = float(np.max(np.abs(tilde[:, 1])))
    return out
