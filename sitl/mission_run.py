"""``usv-sim mission | loiter``: fly a mission (or hold a point) in lockstep with the plant.

    usv-sim mission MISSION.plan|.waypoints [--controller {rdo-mpc,los-pid,...}] [--cruise U]
                    [--seed N] [--calm] [--json FILE] [--plots DIR]
    usv-sim loiter [--controller ...] [--duration-s 300] [--json FILE] [--plots DIR]

One period (T_s = 0.1 s), in the order data flows on the boat: the mission sequencer gets the
boat's position (MISSION_CURRENT / MISSION_ITEM_REACHED as on the vehicle) → guidance builds the
reference window from the sequencer's view → the controller (RDO-MPC or the LOS + PID fallback,
on the same reference) demands (τ_u, τ_r) → allocation → the plant integrates the period. The
navigation state is the plant's truth (an estimator option may come later).

Metrics (:func:`mission_metrics`), over the time the mission is active:

- ``rms_cross_track_m`` / ``max_cross_track_m``: the boat's distance from the *planned* path
  (the reference the controller is given: fillets, rejoin curves), i.e. tracking;
- ``rms_leg_deviation_m`` / ``max_leg_deviation_m``: its distance from the mission's straight
  legs (origin → target of the sequencer), i.e. tracking plus the planned corner cut;
- ``worst_turn_overshoot_m``: the largest excursion to the outside of a planned turn, from the
  start of the arc until as long again after its end;
- ``waypoints_reached`` (in order) with their arrival times, ``sim_time_s``, ``controller``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.config import ExplorerConfig, ThrusterConfig
from autopilot.control.base import TrackingController
from autopilot.control.params import load_controller_config
from autopilot.gnc import segment_distance_m, stopping_point_ned_m
from autopilot.guidance import Guidance, GuidanceMode, GuidanceRequest
from autopilot.guidance.config import GuidanceConfig
from autopilot.messages import AppliedWrench, VesselState, WrenchDemand
from autopilot.mission_mpc import build_mission_mpc
from autopilot.vehicle.geo import GeoOrigin
from autopilot.vessel import HullParams, steady_surge_thrust_N
from mission.items import NAV_COMMANDS, MissionItem, position_deg
from mission.plan_files import load_plan_file
from mission.sequencer import ItemReached, MissionFinished, MissionSequencer
from sitl.environment import EnvironmentToggles
from sitl.plant import Plant
from sitl.scenarios import CONTROLLERS, NavLoop, RunLog, input_limits, make_controller

MISSION_CONTROLLERS = CONTROLLERS


@dataclass
class MissionLog:
    """Per-period records of one run."""

    t_s: list[float] = field(default_factory=list)
    pose: list[tuple[float, float, float]] = field(default_factory=list)
    speed: list[tuple[float, float, float]] = field(default_factory=list)  # u, v, r
    ref: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    cross_track_m: list[float] = field(default_factory=list)
    leg_dev_m: list[float] = field(default_factory=list)
    kappa_ref: list[float] = field(default_factory=list)
    phase: list[str] = field(default_factory=list)
    active: list[bool] = field(default_factory=list)
    demand: list[tuple[float, float]] = field(default_factory=list)
    reached: list[tuple[int, float]] = field(default_factory=list)
    replans: list[dict] = field(default_factory=list)
    plans: list[np.ndarray] = field(default_factory=list)  # (n, 2) planned paths
    step_ms: list[float] = field(default_factory=list)
    hold_ned_m: tuple[float, float] = (0.0, 0.0)  # LOITER: the held point in truth


def mission_metrics(log: MissionLog, total: int) -> dict:
    """The tracking metrics of one run (see the module docstring)."""
    act = np.asarray(log.active, dtype=bool)
    xt = np.asarray(log.cross_track_m, dtype=float)
    leg = np.asarray(log.leg_dev_m, dtype=float)
    m = act & np.isfinite(xt)
    out: dict = {
        "waypoints_total": total,
        "waypoints_reached": [s for s, _t in log.reached],
        "arrival_times_s": {str(s): round(t, 2) for s, t in log.reached},
        "rms_cross_track_m": float(np.sqrt(np.mean(xt[m] ** 2))) if m.any() else math.nan,
        "max_cross_track_m": float(np.max(np.abs(xt[m]))) if m.any() else math.nan,
        "rms_leg_deviation_m": float(np.sqrt(np.mean(leg[act] ** 2))) if act.any() else math.nan,
        "max_leg_deviation_m": float(np.max(leg[act])) if act.any() else math.nan,
    }
    # turn overshoot: outside excursion from an arc's start to as long again after its end
    kap = np.asarray(log.kappa_ref, dtype=float)
    curved = np.abs(kap) > 1e-6
    overs = []
    i, n = 0, len(kap)
    while i < n:
        if curved[i] and act[i]:
            j = i
            while j + 1 < n and curved[j + 1] and np.sign(kap[j + 1]) == np.sign(kap[i]):
                j += 1
            end = min(n, j + 1 + (j + 1 - i))
            seg = -np.sign(kap[i]) * xt[i:end]
            seg = seg[np.isfinite(seg)]
            if seg.size:
                overs.append(max(0.0, float(np.max(seg))))
            i = j + 1
        else:
            i += 1
    out["turn_overshoots_m"] = [round(o, 3) for o in overs]
    out["worst_turn_overshoot_m"] = float(max(overs)) if overs else 0.0
    return out


def _nav_items(items: tuple[MissionItem, ...]) -> int:
    return sum(1 for it in items[1:] if it.command in NAV_COMMANDS)


def _controller(name: str, hull: HullParams, limits, guid: Guidance,
                drive_lag_s: float,
                thrusters: ThrusterConfig | None = None) -> TrackingController:
    """The controller the harness flies: ``rdo-mpc`` exactly as the product's mission controller
    runs it (:func:`autopilot.mission_mpc.build_mission_mpc`: ``ours`` with guidance.yaml's
    ``mission_mpc`` changes, the drives' lag ``drive_lag_s``), the others as the lockstep
    scenarios build them."""
    if name == "rdo-mpc":
        return build_mission_mpc(load_controller_config(), guid.cfg, hull, limits, drive_lag_s,
                                 thrusters=thrusters)
    return make_controller(name, hull, limits)


def run_mission(
    cfg: ExplorerConfig,
    items: tuple[MissionItem, ...],
    controller: str,
    *,
    cruise_m_s: float,
    seed: int = 1,
    environment: bool = True,
    guidance_cfg: GuidanceConfig | None = None,
    start_heading_rad: float = 0.0,
    time_limit_s: float | None = None,
    settle_s: float = 10.0,
) -> tuple[dict, MissionLog]:
    """Fly ``items`` (seq 0 = home, where the boat starts at rest) and score the run."""
    if controller not in MISSION_CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; choose one of {MISSION_CONTROLLERS}")
    if not (math.isfinite(cruise_m_s) and cruise_m_s > 0):
        raise ValueError(f"cruise speed must be a finite number > 0 m/s, got {cruise_m_s!r}")
    if len(items) < 2:
        raise ValueError("the mission has no item after home (seq 0)")
    lat0, lon0 = position_deg(items[0])
    origin = GeoOrigin(lat0, lon0)
    nominal = HullParams.from_config(cfg.vessel)
    geom = ThrusterGeometry.from_config(cfg.thrusters)
    alloc = Allocator(geom)
    limits = input_limits(cfg, alloc)
    guid = Guidance(nominal, limits, origin, guidance_cfg, alloc=alloc)
    ctrl: TrackingController = _controller(controller, nominal, limits, guid,
                                           cfg.thrusters.time_constant_s, cfg.thrusters)
    seqr = MissionSequencer(
        items, default_acceptance_radius_m=cfg.vehicle.navigation.acceptance_radius_m,
        default_loiter_radius_m=cfg.vehicle.navigation.loiter_radius_m,
    )
    toggles = EnvironmentToggles(current=True, wind=True, waves=True) if environment else (
        EnvironmentToggles.none())
    plant = Plant(cfg, seed=seed, eta0=(0.0, 0.0, start_heading_rad), nu0=(0.0, 0.0, 0.0),
                  toggles=toggles)
    ts = ctrl.period_s
    total = _nav_items(items)
    # a generous limit: the mission's straight-line length at a third of the cruise speed
    pts = [origin.to_ned(*position_deg(it)) for it in items[1:] if it.command in NAV_COMMANDS
           and it.command != mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH]
    length = sum(math.dist(a, b) for a, b in zip([(0.0, 0.0), *pts], pts, strict=False))
    limit = time_limit_s if time_limit_s is not None else 120.0 + 3.0 * length / cruise_m_s
    log = MissionLog()
    state = plant.state
    lat, lon = origin.to_geodetic(state.x_m, state.y_m)
    seqr.update(0.0, lat, lon)
    seqr.start(0.0)
    applied: WrenchDemand | None = None
    prev_cmd = None
    finished_t: float | None = None
    t0 = time.perf_counter()
    k = 0
    while True:
        t = k * ts
        lat, lon = origin.to_geodetic(state.x_m, state.y_m)
        active = seqr.state == mavlink2.MISSION_STATE_ACTIVE
        tgt = seqr.target
        for ev in seqr.update(t, lat, lon):
            if isinstance(ev, ItemReached):
                log.reached.append((ev.seq, t))
            elif isinstance(ev, MissionFinished) and finished_t is None:
                finished_t = t
        req = GuidanceRequest(t, GuidanceMode.AUTO, cruise_m_s)
        c0 = time.perf_counter()
        out = guid.update(t, state, req, seqr)
        for ev in out.events:
            if hasattr(ev, "reason"):
                log.replans.append({"t_s": t, "reason": ev.reason, "start": ev.start,
                                    "length_m": round(ev.plan_length_m, 1)})
                plan = guid.plan
                if plan is not None:
                    log.plans.append(np.column_stack([plan.x_m, plan.y_m])[::4])
        assert out.reference is not None
        res_c = ctrl.step(t, state, out.reference, applied)
        d = res_c.demand
        res = alloc.allocate(t, d.tau_u_N, d.tau_r_Nm, prev_cmd, ts if prev_cmd else None)
        log.step_ms.append((time.perf_counter() - c0) * 1e3)
        # log the state this period started from, against this period's reference
        r0 = out.reference.sample(t)
        st = out.status
        kap = 0.0
        plan = guid.plan
        if plan is not None and st.phase == "path":
            kap = float(np.interp(st.s_m, plan.s_m, plan.kappa_per_m))
        log.t_s.append(t)
        log.pose.append((state.x_m, state.y_m, state.psi_rad))
        log.speed.append((state.u_m_s, state.v_m_s, state.r_rad_s))
        log.ref.append((r0.x_m, r0.y_m, r0.psi_rad, r0.u_m_s, r0.r_rad_s))
        log.cross_track_m.append(st.cross_track_m if st.phase == "path" else math.nan)
        if tgt is not None and tgt.origin_lat_deg is not None:
            a = origin.to_ned(tgt.origin_lat_deg, tgt.origin_lon_deg)
            b = origin.to_ned(tgt.lat_deg, tgt.lon_deg)
            log.leg_dev_m.append(segment_distance_m(state.x_m, state.y_m, a, b))
        else:
            log.leg_dev_m.append(0.0)
        log.kappa_ref.append(kap)
        log.phase.append(st.phase)
        log.active.append(active)
        log.demand.append((d.tau_u_N, d.tau_r_Nm))
        sample = plant.step(res.command, ts)
        prev_cmd = res.command
        applied = WrenchDemand(t_s=t, tau_u_N=res.tau_u_N, tau_r_Nm=res.tau_r_Nm)
        state = sample.state
        k += 1
        if finished_t is not None and t - finished_t >= settle_s:
            break
        if t >= limit or not (math.isfinite(state.x_m) and math.isfinite(state.y_m)):
            break
    wall = time.perf_counter() - t0
    metrics = mission_metrics(log, total)
    step = np.asarray(log.step_ms)
    metrics.update(
        controller=controller,
        cruise_speed_m_s=cruise_m_s,
        seed=seed,
        environment=environment,
        mission_complete=finished_t is not None,
        mission_time_s=finished_t,
        sim_time_s=round(k * ts, 2),
        time_limit_s=round(limit, 1),
        wall_time_s=round(wall, 2),
        realtime_factor=round(k * ts / wall, 1) if wall > 0 else None,
        replans=log.replans,
        corner_radii_m=[round(r, 1) for r in guid.plan.corner_radii_m] if guid.plan else [],
        step_time_ms={"median": float(np.median(step)), "p99": float(np.percentile(step, 99))},
    )
    return metrics, log


def run_loiter(
    cfg: ExplorerConfig,
    controller: str,
    *,
    duration_s: float = 300.0,
    seed: int = 1,
    start_heading_rad: float = 0.0,
    disturbance: str = "truth",
    guidance_cfg: GuidanceConfig | None = None,
    start_speed_m_s: float = 0.0,
    estimator: str = "truth",
) -> tuple[dict, MissionLog]:
    """LOITER at the start point in the configured sea for ``duration_s``; distance statistics.

    ``start_speed_m_s``: the boat switches to LOITER under way at that surge speed (drives at
    its straight-line thrust), as from AUTO; 0 = at rest.

    ``estimator``: "truth" feeds guidance and the controller the plant's true state; "ekf" the
    navigation filter's estimate from the simulated sensors (as the boat; from rest only, the
    filter warming up on a boat at rest). Distances are always true: from where the boat really
    was at the switch, plus the hold point's offset from the estimate there.

    ``disturbance``: "truth" gives guidance the plant's slowly varying environmental load (the
    resultant a perfect observer would estimate), "current" the true current through the hull
    model only (what a navigation filter's current estimate gives), "none" no weathervaning.
    """
    if disturbance not in ("truth", "current", "none"):
        raise ValueError(f"disturbance must be 'truth', 'current' or 'none', got {disturbance!r}")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be a finite number > 0, got {duration_s!r}")
    if not (math.isfinite(start_speed_m_s) and 0.0 <= start_speed_m_s <= 6.0):
        raise ValueError(f"start_speed_m_s must be in [0, 6] m/s, got {start_speed_m_s!r}")
    if estimator not in ("truth", "ekf"):
        raise ValueError(f"estimator must be 'truth' or 'ekf', got {estimator!r}")
    if estimator == "ekf" and start_speed_m_s > 0.0:
        raise ValueError("estimator 'ekf' warms the filter up on a boat at rest: "
                         f"start_speed_m_s must be 0 with it, got {start_speed_m_s!r}")
    nominal = HullParams.from_config(cfg.vessel)
    alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
    limits = input_limits(cfg, alloc)
    origin = GeoOrigin(cfg.vehicle.home.latitude_deg, cfg.vehicle.home.longitude_deg)
    guid = Guidance(nominal, limits, origin, guidance_cfg, alloc=alloc)
    ctrl = _controller(controller, nominal, limits, guid, cfg.thrusters.time_constant_s,
                       cfg.thrusters)
    trim_N = steady_surge_thrust_N(nominal, start_speed_m_s)
    plant = Plant(cfg, seed=seed, eta0=(0.0, 0.0, start_heading_rad),
                  nu0=(start_speed_m_s, 0.0, 0.0), thrust0_N=(0.5 * trim_N, 0.5 * trim_N))
    ts = ctrl.period_s
    n = round(duration_s / ts)
    log = MissionLog()
    nav = NavLoop(cfg, seed, plant, ts) if estimator == "ekf" else None
    nav_log = RunLog()
    state = nav.estimate(0.0, plant.state, nav_log) if nav is not None else plant.state
    truth0 = plant.state
    nc = cfg.vehicle.navigation
    # the vehicle's LOITER point on a mode change: where the boat stops (slow: where it is)
    hold_ned_m = stopping_point_ned_m(state.x_m, state.y_m, state.psi_rad, state.u_m_s,
                                      state.v_m_s, nc.stop_decel_m_s2, nc.stop_min_speed_m_s)
    # the held point in truth: the true start plus its offset from the estimate there
    px_m = truth0.x_m + hold_ned_m[0] - state.x_m
    py_m = truth0.y_m + hold_ned_m[1] - state.y_m
    log.hold_ned_m = (px_m, py_m)
    applied = (WrenchDemand(t_s=-ctrl.period_s, tau_u_N=trim_N, tau_r_Nm=0.0)
               if start_speed_m_s > 0.0 else None)
    prev_cmd = None
    force: tuple[float, float] | None = None
    t0 = time.perf_counter()
    for k in range(n):
        t = k * ts
        truth = plant.state
        if nav is not None and k > 0:
            state = nav.estimate(t, truth, nav_log)
        if disturbance == "none":
            force = (0.0, 0.0)
        elif disturbance == "current":
            force = None
            cn, ce = plant.environment.current_velocity_ned_m_s
            state = VesselState(state.t_s, state.x_m, state.y_m, state.psi_rad, state.u_m_s,
                                state.v_m_s, state.r_rad_s, cn, ce)
        req = GuidanceRequest(t, GuidanceMode.LOITER, cfg.vehicle.navigation.cruise_speed_m_s,
                              target_ned_m=hold_ned_m, disturbance_ned_N=force)
        out = guid.update(t, state, req, None)
        assert out.reference is not None
        d = ctrl.step(t, state, out.reference, applied).demand
        res = alloc.allocate(t, d.tau_u_N, d.tau_r_Nm, prev_cmd, ts if prev_cmd else None)
        r0 = out.reference.sample(t)
        log.t_s.append(t)
        log.pose.append((truth.x_m, truth.y_m, truth.psi_rad))
        log.ref.append((r0.x_m, r0.y_m, r0.psi_rad, r0.u_m_s, r0.r_rad_s))
        log.demand.append((d.tau_u_N, d.tau_r_Nm))
        if nav is not None:  # the filter's model input: what was commanded
            nav.filter.push_wrench(AppliedWrench(t, res.tau_u_N, res.tau_v_N, res.tau_r_Nm))
            sample = nav.step_plant(res.command)
        else:
            sample = plant.step(res.command, ts)
        prev_cmd = res.command
        applied = WrenchDemand(t_s=t, tau_u_N=res.tau_u_N, tau_r_Nm=res.tau_r_Nm)
        state = sample.state if nav is None else state
        if disturbance == "truth":
            fx, fy, _fn = (float(v) for v in sample.tau_env_slow_N)
            c, s = math.cos(sample.state.psi_rad), math.sin(sample.state.psi_rad)
            force = (c * fx - s * fy, s * fx + c * fy)
    wall = time.perf_counter() - t0
    pose = np.asarray(log.pose)
    dist = np.hypot(pose[:, 0] - px_m, pose[:, 1] - py_m)
    settle = min(len(dist) - 1, round(60.0 / ts))
    metrics = {
        "controller": controller,
        "duration_s": duration_s,
        "disturbance": disturbance,
        "start_speed_m_s": start_speed_m_s,
        "estimator": estimator,
        "hold_point_ahead_m": float(math.hypot(px_m - truth0.x_m, py_m - truth0.y_m)),
        "p95_distance_m": float(np.percentile(dist, 95)),
        "max_distance_m": float(np.max(dist)),
        "p95_distance_after_60s_m": float(np.percentile(dist[settle:], 95)),
        "final_heading_deg": float(math.degrees(pose[-1, 2])),
        "current": {"speed_m_s": cfg.environment.current.speed_m_s,
                    "towards_deg": cfg.environment.current.direction_deg},
        "wind": {"speed_m_s": cfg.environment.wind.mean_speed_m_s,
                 "from_deg": cfg.environment.wind.direction_deg},
        "sim_time_s": round(n * ts, 1),
        "wall_time_s": round(wall, 2),
    }
    return metrics, log


# ---------------------------------------------------------------------------- plots and CLI
def _plots(log: MissionLog, items: tuple[MissionItem, ...] | None, directory: str,
           title: str) -> list[str]:
    from sitl.extras import pyplot

    plt = pyplot()

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    pose = np.asarray(log.pose)
    fig, ax = plt.subplots(figsize=(7, 7))
    if items is not None:
        o = GeoOrigin(*position_deg(items[0]))
        pts = np.array([(0.0, 0.0)] + [o.to_ned(*position_deg(it)) for it in items[1:]
                                       if it.command in NAV_COMMANDS])
        ax.plot(pts[:, 1], pts[:, 0], "k--o", lw=1, ms=4, label="mission legs")
    for i, p in enumerate(log.plans):
        ax.plot(p[:, 1], p[:, 0], color="tab:green", lw=1, alpha=0.6,
                label="planned path" if i == 0 else None)
    ax.plot(pose[:, 1], pose[:, 0], color="tab:blue", lw=1.2, label="boat")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.legend(loc="best")
    ax.set_title(title)
    f1 = d / "path.png"
    fig.savefig(f1, dpi=110, bbox_inches="tight")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 3.5))
    t = np.asarray(log.t_s)
    if log.cross_track_m:
        ax.plot(t, log.cross_track_m, lw=0.8, label="cross-track to the planned path")
        ax.plot(t, log.leg_dev_m, lw=0.8, alpha=0.7, label="distance from the mission leg")
        for s, ta in log.reached:
            ax.axvline(ta, color="grey", lw=0.5)
            ax.text(ta, ax.get_ylim()[1] * 0.9, str(s), fontsize=7)
        ax.set_ylabel("m")
    else:
        ax.plot(t, np.hypot(pose[:, 0] - log.hold_ned_m[0], pose[:, 1] - log.hold_ned_m[1]),
                lw=0.8, label="distance from hold point")
        ax.set_ylabel("m")
    ax.set_xlabel("t (s)")
    ax.legend(loc="best")
    f2 = d / "cross_track.png"
    fig.savefig(f2, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return [str(f1), str(f2)]


def _start_speed(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and 0.0 <= v <= 6.0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a speed in [0, 6] m/s")
    return v


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return v


def _write(path: str | None, data: dict) -> None:
    if path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(data, indent=2) + "\n")


def _summary(m: dict) -> str:
    keys = ("controller", "cruise_speed_m_s", "waypoints_total", "waypoints_reached",
            "rms_cross_track_m", "max_cross_track_m", "worst_turn_overshoot_m",
            "rms_leg_deviation_m", "max_leg_deviation_m", "mission_time_s", "sim_time_s",
            "p95_distance_m", "p95_distance_after_60s_m", "max_distance_m", "final_heading_deg",
            "wall_time_s")
    parts = []
    for k in keys:
        if k in m:
            v = m[k]
            parts.append(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}")
    return "\n".join(parts)


def _cmd_mission(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    plan = load_plan_file(args.mission)
    cruise = args.cruise if args.cruise is not None else cfg.vehicle.navigation.cruise_speed_m_s
    metrics, log = run_mission(cfg, plan.mission, args.controller, cruise_m_s=cruise,
                               seed=args.seed, environment=not args.calm)
    metrics["mission_file"] = str(args.mission)
    if args.plots:
        metrics["plots"] = _plots(log, plan.mission, args.plots,
                                  f"{args.controller} at {cruise} m/s")
    _write(args.json, metrics)
    print(_summary(metrics))
    return 0 if metrics["mission_complete"] else 1


def _cmd_loiter(args: argparse.Namespace, cfg: ExplorerConfig) -> int:
    metrics, log = run_loiter(cfg, args.controller, duration_s=args.duration_s, seed=args.seed,
                              start_heading_rad=math.radians(args.start_heading_deg),
                              disturbance=args.disturbance, start_speed_m_s=args.start_speed,
                              estimator=args.estimator)
    if args.plots:
        metrics["plots"] = _plots(log, None, args.plots, f"LOITER, {args.controller}")
    _write(args.json, metrics)
    print(_summary(metrics))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``mission`` and ``loiter`` to ``usv-sim``."""
    p = sub.add_parser("mission", help="fly a mission file in lockstep with the plant")
    p.add_argument("mission", help=".plan (QGC) or .waypoints (QGC WPL 110) file")
    p.add_argument("--controller", default="rdo-mpc", choices=MISSION_CONTROLLERS)
    p.add_argument("--cruise", type=_positive, default=None, metavar="U",
                   help="cruise speed, m/s (default: vehicle.navigation.cruise_speed_m_s)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--calm", action="store_true", help="no current, wind or waves")
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--plots", metavar="DIR")
    p.set_defaults(handler=_cmd_mission)

    p = sub.add_parser("loiter", help="LOITER (station keeping) in the configured sea")
    p.add_argument("--controller", default="rdo-mpc", choices=MISSION_CONTROLLERS)
    p.add_argument("--duration-s", type=_positive, default=300.0)
    p.add_argument("--start-heading-deg", type=float, default=0.0)
    p.add_argument("--start-speed", type=_start_speed, default=0.0, metavar="U",
                   help="switch to LOITER under way at U m/s (default 0: at rest)")
    p.add_argument("--disturbance", choices=("truth", "current", "none"), default="truth",
                   help="what guidance weathervanes on (default: the plant's slow load)")
    p.add_argument("--estimator", choices=("truth", "ekf"), default="truth",
                   help="guidance and controller on the true state (default) or on the "
                        "navigation filter's estimate from the simulated sensors (from rest)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--plots", metavar="DIR")
    p.set_defaults(handler=_cmd_loiter)
