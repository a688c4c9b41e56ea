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
from autopilot.config import ExplorerConfig
from autopilot.control.base import InputLimits, TrackingController, tracking_error
from autopilot.control.baselines import (
    BASELINE_NAMES,
    ControllerBaselines,
    load_baselines_config,
    make_baseline,
)
from autopilot.control.params import (
    MPC_FAMILY,
    ControllerConfig,
    build_mpc_family,
    catch_up_settings,
    load_controller_config,
)
from autopilot.estimation import NavigationFilter
from autopilot.flight_log import FlightLogWriter, record_from_tick
from autopilot.gnc import wrap_pi
from autopilot.guidance.catch_up import along_track_start, catch_up_reference
from autopilot.messages import AppliedWrench, WrenchDemand
from autopilot.mission_mpc import mission_input_limits
from autopilot.trajectory import (
    Trajectory,
    _integrate_kinematics,
    _test2_r,
    curvature_reference,
    initial_pose_from_error,
    large_manoeuvre_reference,
    sinusoid_reference,
)
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vessel import HullParams, steady_surge_thrust_N
from drivers.measurements import GnssFix
from sitl.environment import EnvironmentToggles
from sitl.plant import Plant
from sitl.sensors import SensorSuite

CONTROLLERS = ("rdo-mpc", "mpc", "mpc-wf", "asmc", "los-pid")
STARTS = ("paper", "on-reference")
ESTIMATORS = ("truth", "ekf")
# Diagnostics (run_scenario only, docs/estimation.md): the controller gets the truth except one
# group of states, taken from the filter's estimate — which estimated states cost what. The
# position alone ("ekf-position") is mostly the GNSS receiver's slowly wandering error, which
# no process model can remove (unobservable without a second position source).
DIAGNOSTIC_GROUPS = {"ekf-position": ("x_m", "y_m"), "ekf-velocity": ("u_m_s", "v_m_s"),
                     "ekf-heading": ("psi_rad", "r_rad_s")}
DIAGNOSTIC_ESTIMATORS = tuple(DIAGNOSTIC_GROUPS)
# With the EKF: sensors are polled every SENSOR_STEP_S (the 20 Hz rate gyro's period), and the
# autopilot is on for WARMUP_S with the boat at rest at its start pose before the run (at the
# quay), so the filter has its first fixes when the clock starts.
SENSOR_STEP_S = 0.05
WARMUP_S = 5.0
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
    environment_schedule: str | None = None  # sitl/observer_scenarios.py (current-turn, ...)
    thrust_loss: bool = False  # port drive at 70 % from 60 s (sitl/observer_scenarios.py)


SCENARIOS: dict[str, Scenario] = {
    "test1": Scenario("test1", 200.0, 0.0, None, "sinusoid"),
    "test1-perturbed": Scenario("test1-perturbed", 200.0, 0.1, None, "sinusoid"),
    "test2": Scenario("test2", 250.0, 0.0, None, "curvature"),
    # Section 4: Test 3 "with parameter variation"; we use the same 10 % as Test 1.
    "test3": Scenario("test3", 150.0, 0.1, 4.0, "large"),
    # Where the observer should earn its place (issue 12; sitl/observer_scenarios.py)
    "obs-current-turn": Scenario("obs-current-turn", 200.0, 0.0, None, "sinusoid",
                                 environment_schedule="current-turn"),
    "obs-gust-front": Scenario("obs-gust-front", 200.0, 0.0, None, "sinusoid",
                               environment_schedule="gust-front"),
    "obs-hull-20": Scenario("obs-hull-20", 200.0, 0.2, None, "sinusoid"),
    "obs-thrust-loss": Scenario("obs-thrust-loss", 200.0, 0.0, None, "sinusoid",
                                thrust_loss=True),
}

# X(0) = [5, 2, 0, 0, 0, 0] (Section 4)
INITIAL_ERROR = (5.0, 2.0, 0.0)


def reference_for(s: Scenario, speed_m_s: float | None = None) -> Trajectory:
    """The scenario's reference; ``speed_m_s`` replaces the constant u_d = 5 m/s of Tests 2 and
    3 (same r_d(t); the speed frontier of docs/limits.md). Test 1's path fixes its own speed."""
    if speed_m_s is not None:
        if s.reference == "sinusoid":
            raise ValueError("reference_speed_m_s applies to Tests 2 and 3 (constant u_d); "
                             "Test 1's speed follows from its path")
        if not (math.isfinite(speed_m_s) and 0.0 < speed_m_s <= 8.0):
            raise ValueError(f"reference_speed_m_s must be in (0, 8] m/s, got {speed_m_s!r}")
        r_fn = _test2_r if s.reference == "curvature" else (
            lambda t: 0.1 * np.exp(-0.004 * np.asarray(t)) - 0.1)
        return _integrate_kinematics(f"{s.name}-u{speed_m_s:g}", s.duration_s,
                                     lambda t: np.full_like(t, speed_m_s), r_fn, 0.01)
    if s.reference == "sinusoid":
        return sinusoid_reference(s.duration_s)
    if s.reference == "curvature":
        return curvature_reference(s.duration_s)
    return large_manoeuvre_reference(s.duration_s)


def input_limits(cfg: ExplorerConfig, alloc: Allocator | None = None) -> InputLimits:
    """Controller limits: the box inside Table 2 ∩ the thrusters' attainable set (with rudders),
    over the surge range the scenarios use (docs/allocation.md), and Table 2's rates — the same
    limits the autopilot's mission controller uses (:func:`autopilot.mission_mpc.
    mission_input_limits`)."""
    return mission_input_limits(cfg, alloc)


def make_controller(
    name: str,
    hull: HullParams,
    limits: InputLimits,
    *,
    as_printed: bool = False,
    rho_zeta: float | None = None,
    observer_k: float | None = None,
    controller_cfg: ControllerConfig | None = None,
    baselines_cfg: ControllerBaselines | None = None,
) -> TrackingController:
    if name in MPC_FAMILY:
        cc = controller_cfg or load_controller_config()
        cset = cc.as_printed if as_printed else cc.ours
        return build_mpc_family(
            name, cset, hull, limits, rho_zeta=rho_zeta, observer_k=observer_k
        )
    if name in BASELINE_NAMES:
        return make_baseline(name, hull, limits, baselines_cfg or load_baselines_config())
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
    # with --estimator ekf, at each control instant (before the step): the truth and the
    # estimate the controller used [x, y, ψ, u, v, r], the filter's 1σ [x, y, ψ, u, v, r] and
    # its offset [x, y] (output − filter), the time the filter took (ms) and its health
    truth_state: list[tuple[float, ...]] = field(default_factory=list)
    est_state: list[tuple[float, ...]] = field(default_factory=list)
    est_sigma: list[tuple[float, ...]] = field(default_factory=list)
    est_cov_xy: list[float] = field(default_factory=list)
    est_offset: list[tuple[float, float]] = field(default_factory=list)
    est_ms: list[float] = field(default_factory=list)
    est_health: list = field(default_factory=list)
    gnss_raw_err: list[tuple[float, float]] = field(default_factory=list)  # fix − truth, m
    # the water current (north, east) m/s: the plant's and the filter's, at the control instants
    current_truth: list[tuple[float, float]] = field(default_factory=list)
    current_est: list[tuple[float, float]] = field(default_factory=list)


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
    estimator: str = "truth",
    reference_speed_m_s: float | None = None,
    flight_log: FlightLogWriter | None = None,
    baselines_cfg: ControllerBaselines | None = None,
    load_body_N: tuple[float, float, float] = (0.0, 0.0, 0.0),
    governor: bool | None = None,
    start: str = "paper",
) -> RunResult:
    """Run one scenario closed loop and score it. Never raises on divergence: a run that
    leaves the reference by more than 50 m or goes non-finite stops and is ``lost_track``.

    ``estimator`` = "truth" feeds the controller the plant's true state (the paper's tables);
    "ekf" feeds it the navigation filter's estimate from the simulated sensors of
    ``cfg.sensors`` (seeded with ``seed``), and adds ``metrics["estimator"]``.

    ``flight_log``: a :class:`~autopilot.flight_log.FlightLogWriter` that gets one record per
    control period (estimate, reference, demand, allocation, QP status, d̂); the caller
    closes it.

    ``baselines_cfg``: the ASMC / LOS-PID parameters (default ``config/baselines.yaml``);
    ``load_body_N``: a constant body-frame load (X N, Y N, N N·m) on the plant, on top of the
    environment (``usv-sim tune-baselines``).

    ``start``: "paper" = X(0) of Section 4 (at rest, 5 m ahead of and 2 m beside the reference);
    "on-reference" = on the reference's pose, moving with the water at the reference's speed
    through it (u_d forward, no sideslip through the water, r_d), the drives at the straight-line
    thrust for u_d through the water (:func:`autopilot.vessel.steady_surge_thrust_N`, rudders
    amidships) and the controller told that this was applied over the last period — a
    diagnostic that separates the catch-up from the tracking (docs/controller.md).

    ``governor``: give the controller the feasible catch-up onto the reference
    (autopilot/guidance/catch_up.py) instead of the reference itself; None = as the controller
    set says (``governor.enabled``, ``applies_to`` and ``min_speed_deficit_m_s``: for ours,
    Tests 2 and 3 but not Test 1; never as printed); True / False force it on / off. The run is
    scored against the paper's reference either way."""
    if current_feed not in ("none", "truth"):
        raise ValueError(f"current_feed must be 'none' or 'truth', got {current_feed!r}")
    if estimator not in ESTIMATORS + DIAGNOSTIC_ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS} (or a diagnostic, one of "
                         f"{DIAGNOSTIC_ESTIMATORS}), got {estimator!r}")
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {tuple(SCENARIOS)}")
    sc = SCENARIOS[scenario]
    if duration_s is not None:
        sc = replace(sc, duration_s=duration_s)
    ref = reference_for(sc, reference_speed_m_s)
    nominal = HullParams.from_config(cfg.vessel)
    plant_hull = nominal.perturbed(sc.parameter_perturbation)
    geom = ThrusterGeometry.from_config(cfg.thrusters)
    alloc = alloc or Allocator(geom)
    limits = limits or input_limits(cfg, alloc)
    cc_all = controller_cfg or load_controller_config()  # the MPC sets and the governor
    gov_params = (cc_all.as_printed if as_printed else cc_all.ours).governor
    bad = [c for c in gov_params.applies_to if c not in CONTROLLERS]
    if bad:
        raise ValueError(f"controller config governor.applies_to: unknown controller(s) {bad}; "
                         f"allowed: {list(CONTROLLERS)}")
    ctrl = make_controller(
        controller,
        nominal,
        limits,
        as_printed=as_printed,
        rho_zeta=rho_zeta,
        observer_k=sc.observer_k,
        controller_cfg=cc_all,
        baselines_cfg=baselines_cfg,
    )
    toggles = (
        EnvironmentToggles(current=True, wind=True, waves=waves)
        if environment
        else EnvironmentToggles.none()
    )
    if start not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    r0 = ref.sample(0.0)
    if start == "paper":
        eta0 = initial_pose_from_error(r0, *INITIAL_ERROR)
    else:
        eta0 = (r0.x_m, r0.y_m, r0.psi_rad)
    plant = Plant(cfg, seed=seed, hull=plant_hull, eta0=eta0, nu0=(0.0, 0.0, 0.0), toggles=toggles,
                  load_body_N=load_body_N)
    applied: WrenchDemand | None = None  # what the drives delivered last period
    if start == "on-reference":
        # the water's velocity at the start, in body axes, plus the reference's through it;
        # the drives already at the thrust that holds u_d through the water (rudders amidships)
        # and the controller told so, as on a boat that has been sailing the reference
        cn, ce = plant.environment.current_velocity_ned_m_s
        c, sn = math.cos(r0.psi_rad), math.sin(r0.psi_rad)
        trim_N = steady_surge_thrust_N(plant.hull, r0.u_m_s)
        plant = Plant(cfg, seed=seed, hull=plant_hull, eta0=eta0, toggles=toggles,
                      load_body_N=load_body_N, thrust0_N=(0.5 * trim_N, 0.5 * trim_N),
                      nu0=(r0.u_m_s + c * cn + sn * ce, r0.v_m_s - sn * cn + c * ce, r0.r_rad_s))
        applied = WrenchDemand(t_s=-ctrl.period_s, tau_u_N=trim_N, tau_r_Nm=0.0)
    s0_m, u0_m_s = along_track_start(ref, plant.state)
    if governor is None:
        governor = (gov_params.enabled and controller in gov_params.applies_to
                    and ref.sample(0.0).u_m_s - u0_m_s >= gov_params.min_speed_deficit_m_s)
    # what the controller is asked to track; the run is scored against ``ref``
    ctrl_ref = ref
    if governor:
        gs = catch_up_settings(gov_params.model_copy(update={"enabled": True}))
        ctrl_ref = catch_up_reference(ref, s0_m, u0_m_s, gs)
    if sc.environment_schedule or sc.thrust_loss:
        from sitl import observer_scenarios as obs

        if sc.environment_schedule:
            obs.install_schedule(plant, sc.environment_schedule, sc.duration_s)
    ts = ctrl.period_s
    n = round(sc.duration_s / ts)
    log = RunLog()
    state = plant.state
    nav = (NavLoop(cfg, seed, plant, ts, only=DIAGNOSTIC_GROUPS.get(estimator))
           if estimator != "truth" else None)
    prev_cmd = None
    t0 = time.perf_counter()
    diverged = False
    for k in range(n):
        t = k * ts
        if nav is not None:
            state = nav.estimate(t, plant.state, log)
        c0 = time.perf_counter()
        if current_feed == "truth":
            # diagnostic: the plant's true current, as a perfect navigation filter would give
            cn, ce = plant.environment.current_velocity_ned_m_s
            state = replace(state, current_n_m_s=cn, current_e_m_s=ce)
        out = ctrl.step(t, state, ctrl_ref, applied)
        d = out.demand
        res = alloc.allocate(t, d.tau_u_N, d.tau_r_Nm, prev_cmd, ts if prev_cmd else None)
        log.step_ms.append((time.perf_counter() - c0) * 1e3)
        if flight_log is not None:  # the estimate the controller ran on, as on the boat
            flight_log.write(record_from_tick(t, state, ctrl_ref.sample(t), d, res, out.status))
        if nav is not None:
            # the autopilot knows what it commanded (not what a degraded drive delivers)
            nav.filter.push_wrench(AppliedWrench(t, res.tau_u_N, res.tau_v_N, res.tau_r_Nm))
        applied_cmd = obs.degrade_command(res.command, t) if sc.thrust_loss else res.command
        sample = nav.step_plant(applied_cmd) if nav is not None else plant.step(applied_cmd, ts)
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
    metrics["estimator_kind"] = estimator
    metrics["governor"] = bool(governor)
    metrics["start"] = start
    if nav is not None:
        log.gnss_raw_err = nav.gnss_raw_err
        metrics["estimator"] = estimator_scores(log)
        metrics["estimator"]["sensor_faults_delivered"] = dict(nav.sensors.faulted)
    if reference_speed_m_s is not None:
        metrics["reference_speed_m_s"] = reference_speed_m_s
    return RunResult(scenario, controller, seed, as_printed, metrics, log)


class NavLoop:
    """Sensors → navigation filter around the plant: the plant is stepped in SENSOR_STEP_S
    pieces within a control period and the sensors polled after each."""

    def __init__(self, cfg: ExplorerConfig, seed: int, plant: Plant, period_s: float,
                 only: tuple[str, ...] | None = None) -> None:
        self.only = only  # diagnostic: the estimate of these fields, the truth of the rest
        h = cfg.vehicle.home
        origin = GeoOrigin(h.latitude_deg, h.longitude_deg, h.altitude_m)
        self.origin = origin
        self.sensors = SensorSuite(cfg, origin, seed)
        self.filter = NavigationFilter(cfg, origin)
        self._truth: dict[int, object] = {}  # poll index → truth, for the raw GNSS errors
        self.gnss_raw_err: list[tuple[float, float]] = []
        self.plant = plant
        self.period_s = period_s
        self._sub = max(1, round(period_s / SENSOR_STEP_S))
        self._push_ms = 0.0
        at_rest = plant.state
        n_warm = round(WARMUP_S / SENSOR_STEP_S)
        for k in range(-n_warm, 0):
            t = k * SENSOR_STEP_S
            self._poll(t, replace(at_rest, t_s=t))

    def _poll(self, t: float, truth) -> None:
        self._truth[round(t / SENSOR_STEP_S)] = truth
        c0 = time.perf_counter()
        ms = self.sensors.poll(t, truth)
        for m in ms:
            self.filter.push(m)
        self._push_ms += (time.perf_counter() - c0) * 1e3
        for m in ms:  # the raw receiver error, for comparison with the filter's
            if isinstance(m, GnssFix) and m.has_position:
                tr = self._truth.get(round(m.t_s / SENSOR_STEP_S))
                if tr is not None:
                    n_m, e_m = self.origin.to_ned(m.lat_deg, m.lon_deg)
                    self.gnss_raw_err.append((n_m - tr.x_m, e_m - tr.y_m))
        if len(self._truth) > 200:
            for k in sorted(self._truth)[:100]:
                del self._truth[k]

    def estimate(self, t: float, truth, log: RunLog):
        self._poll(t, truth)
        c0 = time.perf_counter()
        est = self.filter.estimate(t)
        log.est_ms.append((time.perf_counter() - c0) * 1e3 + self._push_ms)
        self._push_ms = 0.0
        s = est.state
        if self.only is not None:
            s = replace(truth, t_s=t, **{k: getattr(s, k) for k in self.only})
        log.truth_state.append((truth.x_m, truth.y_m, truth.psi_rad, truth.u_m_s, truth.v_m_s,
                                truth.r_rad_s))
        log.est_state.append((s.x_m, s.y_m, s.psi_rad, s.u_m_s, s.v_m_s, s.r_rad_s))
        log.est_sigma.append(tuple(math.sqrt(max(v, 0.0)) for v in (
            est.var_x_m2, est.var_y_m2, est.var_psi_rad2, est.var_u_m2_s2, est.var_v_m2_s2,
            est.var_r_rad2_s2)))
        log.est_cov_xy.append(est.cov_xy_m2)
        log.est_offset.append((est.output_offset_x_m, est.output_offset_y_m))
        log.est_health.append(est.health)
        log.current_truth.append(self.plant.environment.current_velocity_ned_m_s)
        log.current_est.append((est.state.current_n_m_s, est.state.current_e_m_s))
        return s

    def step_plant(self, command):
        sample = None
        for i in range(self._sub):
            sample = self.plant.step(command, self.period_s / self._sub)
            if i < self._sub - 1:
                self._poll(sample.t_s, sample.state)
        return sample


def estimator_scores(log: RunLog) -> dict:
    """Estimate against truth at the control instants: RMS horizontal position error, RMS
    heading and surge errors, the peak position error, and the filter's counters."""
    tr = np.asarray(log.truth_state, dtype=float).reshape(-1, 6)
    es = np.asarray(log.est_state, dtype=float).reshape(-1, 6)
    d = es - tr
    d[:, 2] = np.asarray(wrap_pi(d[:, 2]))
    pos = np.hypot(d[:, 0], d[:, 1])
    h = log.est_health[-1] if log.est_health else None
    ms = np.asarray(log.est_ms) if log.est_ms else np.zeros(1)
    rejected = {} if h is None else {
        "gnss_position": h.rejected_gnss_position, "gnss_velocity": h.rejected_gnss_velocity,
        "heading": h.rejected_heading, "yaw_rate": h.rejected_yaw_rate,
        "total": h.rejected_total}
    raw = np.asarray(log.gnss_raw_err, dtype=float).reshape(-1, 2)
    dc = (np.asarray(log.current_est, dtype=float).reshape(-1, 2)
          - np.asarray(log.current_truth, dtype=float).reshape(-1, 2))
    half = len(dc) // 2  # the second half: after the current has had time to converge
    return {
        "rms_position_m": float(np.sqrt(np.mean(pos**2))),
        "rms_raw_gnss_position_m": float(np.sqrt(np.mean(np.sum(raw**2, axis=1))))
        if len(raw) else None,
        "rms_heading_rad": float(np.sqrt(np.mean(d[:, 2] ** 2))),
        "rms_surge_m_s": float(np.sqrt(np.mean(d[:, 3] ** 2))),
        "rms_sway_m_s": float(np.sqrt(np.mean(d[:, 4] ** 2))),
        "rms_yaw_rate_rad_s": float(np.sqrt(np.mean(d[:, 5] ** 2))),
        "peak_position_error_m": float(np.max(pos)),
        # the current estimate's error over the run's second half (kinetic model only)
        "rms_current_error_m_s": float(np.sqrt(np.mean(np.sum(dc[half:] ** 2, axis=1))))
        if len(dc) > 1 else None,
        "rejected_measurements": rejected,
        "late_dropped": 0 if h is None else h.late_dropped,
        "gnss_resets": 0 if h is None else h.gnss_resets,
        "state_resets": {} if h is None else {
            "gnss_velocity": h.gnss_velocity_resets, "heading": h.heading_resets,
            "yaw_rate": h.yaw_rate_resets},
        "unhealthy_fraction": float(np.mean([not x.healthy for x in log.est_health]))
        if log.est_health else 0.0,
        "filter_step_ms": {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
                           "max": float(np.max(ms))},
    }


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
