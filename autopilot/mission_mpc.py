"""The RDO-MPC as the autopilot's mission controller: guidance → RDO-MPC → (τ_u, τ_r).

A :class:`~autopilot.autopilot.MissionController` (the tick's step 3), like the LOS + PID of
:mod:`autopilot.waypoint_nav`, which stays as the selectable fallback (``los-pid``; ArduPilot
keeps its simple modes the same way). Each tick::

    vehicle mode + NavRequest → GuidanceRequest
        → Guidance.update(t, estimate, request, mission)   reference window (x_d, y_d, ψ_d,
                                                            u_d, r_d) over the MPC horizon
        → RdoMpcController.step(t, estimate, window, applied)   observer, compensation,
              constraint reconstruction, incremental MPC ("ours", config/controller.yaml)
        → (τ_u, τ_r) demand → allocation

The vehicle's flight mode (``NavRequest.mode``, filled in by the tick) chooses the guidance
mode: AUTO → the mission (read through the sequencer, a
:class:`~autopilot.guidance.MissionView`: DO_JUMP, DO_CHANGE_SPEED, hold times, loiter items and
RTL items are planned ahead from it), GUIDED → go to the target and hold it, RTL → go home and
hold, LOITER → hold the point (station keeping with the weathervane heading in all holds),
HOLD → no reference and a zero demand, as the LOS + PID and ArduPilot Rover do (docs/mavlink.md:
"HOLD is a zero thrust demand"; every failsafe's default action relies on it). MANUAL passes
the sticks through (the LOS + PID's mapping). Disarmed, or without a usable estimate, the
demand is zero and guidance forgets its plan: the next start rejoins from the boat. Progress
(MISSION_CURRENT, MISSION_ITEM_REACHED) stays with the sequencer, which the vehicle feeds;
guidance only reads it.

The MPC runs on its own period (``period_s`` of the controller set, Table 3's T_s = 0.1 s);
when the tick is faster, the demand is held between MPC steps. Time is passed in.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from autopilot.allocation import Allocator, ThrusterGeometry
from autopilot.attainable_set import controller_limits
from autopilot.config import ConfigError, ExplorerConfig, ThrusterConfig
from autopilot.control.base import InputLimits
from autopilot.control.params import (
    ControllerConfig,
    ControllerSet,
    build_mpc_family,
    load_controller_config,
)
from autopilot.control.rdo_mpc import DisturbanceForecast, RdoMpcController
from autopilot.guidance import Guidance, GuidanceMode, GuidanceRequest, LocalFrame, MissionView
from autopilot.guidance.config import GuidanceConfig, load_guidance_config
from autopilot.messages import VesselState, WrenchDemand
from autopilot.vessel import HullParams
from autopilot.waypoint_nav import NavKind, NavRequest, NavStatus, WaypointNav

MISSION_CONTROLLERS = ("rdo-mpc", "los-pid")  # the default: vehicle.navigation.controller
# Surge range the controller box must span (the lockstep scenarios use the same: astern
# braking to full ahead, docs/allocation.md).
TAU_U_RANGE_N = (-2000.0, 12000.0)
_TIME_TOL_S = 1e-6
EVENTS_KEPT = 200  # guidance events kept for logs


def mission_controller_set(ccfg: ControllerConfig, gcfg: GuidanceConfig) -> ControllerSet:
    """The mission controller's RDO-MPC set: ``ours`` of config/controller.yaml with the changes
    of config/guidance.yaml's ``mission_mpc`` (the surge-error weight, the residual and notch
    filters). The lockstep guidance harness (``usv-sim mission|loiter``) uses the same."""
    cs = ccfg.ours
    mm = gcfg.mission_mpc
    return cs.model_copy(update={
        "mpc": cs.mpc.model_copy(update={"q_u_error": mm.q_u_error}),
        "composite": cs.composite.model_copy(
            update={"residual_filter_time_constant_s": mm.residual_filter_time_constant_s,
                    "wave_notch_period_s": mm.wave_notch_period_s}),
    })


def thrust_rate_coupling(thrusters: ThrusterConfig, period_s: float) -> tuple[float, float]:
    """(a 1/N, b 1/(N·m)) of the drives' shared rate per MPC step, a |Δτ_u| + b |Δτ_r| ≤ 1
    (:class:`~autopilot.control.mpc.MpcSettings`): two thrusters ``spacing_m`` apart whose
    thrust moves by at most ΔT = ``thrust_rate_limit_N_s`` × ``period_s`` per step,
    T = τ_u/2 ± τ_r/B_d, so a = 1/(2 ΔT), b = 1/(B_d ΔT). The rudders are left out: the
    allocation makes yaw by differential thrust first."""
    dt_n = thrusters.thrust_rate_limit_N_s * period_s
    return (1.0 / (2.0 * dt_n), 1.0 / (thrusters.spacing_m * dt_n))


def build_mission_mpc(
    ccfg: ControllerConfig, gcfg: GuidanceConfig, hull: HullParams, limits: InputLimits,
    drive_lag_s: float, *, thrusters: ThrusterConfig | None = None,
) -> RdoMpcController:
    """The mission controller's RDO-MPC: :func:`mission_controller_set` with guidance.yaml's
    ``mission_mpc`` options on the controller itself — the drives' lag ``drive_lag_s``
    (``thrusters.time_constant_s``) in the prediction when ``model_actuator_lag``, and
    model-based increments when ``model_increments``, and while tracking (u_d ≥
    ``tracking_options_min_speed_m_s``) ``mission_mpc``'s rate limits in place of ``limits``'
    (Table 2's) where it sets them (:func:`mission_tracking_rates`), and with
    ``coupled_thrust_rates`` the drives' shared rate (:func:`thrust_rate_coupling`, from
    ``thrusters``, then required). The lockstep guidance harness (``usv-sim mission|loiter``)
    builds the same."""
    mm = gcfg.mission_mpc
    coupling = None
    if mm.coupled_thrust_rates:
        if thrusters is None:
            raise ValueError("mission_mpc.coupled_thrust_rates needs the thrusters' rate and "
                             "spacing: pass thrusters=cfg.thrusters")
        coupling = thrust_rate_coupling(thrusters, ccfg.ours.mpc.period_s)
    return build_mpc_family(
        "rdo-mpc", mission_controller_set(ccfg, gcfg), hull, limits,
        tracking_rate_limits=mission_tracking_rates(limits, gcfg),
        actuator_lag_s=drive_lag_s if mm.model_actuator_lag else 0.0,
        model_increments=mm.model_increments,
        increment_residual_time_constant_s=mm.increment_residual_time_constant_s,
        tracking_options_min_speed_m_s=mm.tracking_options_min_speed_m_s,
        thrust_rate_coupling=coupling,
        prediction=mm.prediction,
    )


def mission_tracking_rates(limits: InputLimits, gcfg: GuidanceConfig) -> tuple[float, float]:
    """(τ_u N/s, τ_r N·m/s): the rates the mission controller's MPC plans with while tracking,
    guidance.yaml's ``mission_mpc.tau_u_rate_N_s`` / ``tau_r_rate_Nm_s`` where set, else
    ``limits``' own (Table 2's). The box, the rates while holding a point, and everything
    guidance plans from the limits stay ``limits``'."""
    mm = gcfg.mission_mpc
    return (limits.tau_u_rate_N_s if mm.tau_u_rate_N_s is None else mm.tau_u_rate_N_s,
            limits.tau_r_rate_Nm_s if mm.tau_r_rate_Nm_s is None else mm.tau_r_rate_Nm_s)


def mission_input_limits(cfg: ExplorerConfig, alloc: Allocator | None = None) -> InputLimits:
    """The controller's box (Table 2 ∩ the thrusters' attainable set with rudders, over
    :data:`TAU_U_RANGE_N`) and Table 2's rates — the limits the lockstep scenarios use."""
    cl = controller_limits(cfg, mode="rudder", alloc=alloc, tau_u_range_N=TAU_U_RANGE_N)
    return InputLimits(
        tau_u_min_N=cl.tau_u_min_N,
        tau_u_max_N=cl.tau_u_max_N,
        tau_r_max_Nm=cl.tau_r_max_Nm,
        tau_u_rate_N_s=cfg.limits.tau_u_rate_N_s,
        tau_r_rate_Nm_s=cfg.limits.tau_r_rate_Nm_s,
    )


def guidance_request(
    req: NavRequest, cruise_speed_m_s: float, mission: MissionView | None
) -> GuidanceRequest | None:
    """The guidance request for the vehicle's request (``None``: no reference, zero demand).

    The vehicle's mode decides (``req.mode``); without one (a caller that does not set it)
    the request's kind does: GOTO → GUIDED to the target, LOITER → LOITER, STOP → none.
    """
    t = req.t_s
    mode = (req.mode or "").upper()
    target = (req.x_m, req.y_m)
    speed = req.speed_m_s if (math.isfinite(req.speed_m_s) and req.speed_m_s > 0) else None
    if mode == "AUTO" and mission is not None:
        # The sequencer's speed for the current leg (a DO_CHANGE_SPEED item) is the mission's
        # own; a different speed in the request is a DO_CHANGE_SPEED command: an override.
        tgt = mission.target
        leg_speed = tgt.speed_m_s if tgt is not None else None
        if leg_speed is None:
            return GuidanceRequest(t, GuidanceMode.AUTO, speed or cruise_speed_m_s)
        override = speed if speed is not None and abs(speed - leg_speed) > 1e-6 else None
        return GuidanceRequest(t, GuidanceMode.AUTO, cruise_speed_m_s, speed_override_m_s=override)
    cruise = speed or cruise_speed_m_s
    if mode == "AUTO" and req.kind is NavKind.STOP:
        return GuidanceRequest(t, GuidanceMode.HOLD, cruise)
    if mode == "HOLD" or req.kind is NavKind.STOP:  # HOLD: zero thrust, the boat drifts
        return None
    if mode == "RTL":
        return GuidanceRequest(t, GuidanceMode.RTL, cruise, home_ned_m=target)
    if mode == "LOITER" or (mode != "GUIDED" and req.kind is NavKind.LOITER):
        return GuidanceRequest(t, GuidanceMode.LOITER, cruise, target_ned_m=target)
    # GUIDED (its goto and, once there, its hold at the same point), or a GOTO without a mode
    return GuidanceRequest(t, GuidanceMode.GUIDED, cruise, target_ned_m=target)


class MpcMissionController:
    """Guidance → RDO-MPC on the navigation estimate (see the module docstring).

    Parameters
    ----------
    cfg
        Validated configuration (hull, thrusters, limits, cruise speed).
    mission
        The mission as guidance reads it (the vehicle's
        :class:`~mission.sequencer.MissionSequencer`); ``None``: AUTO holds station.
    frame
        lat/lon → local NED (the vehicle's origin).
    controller_cfg
        Controller sets (default ``config/controller.yaml``; the ``ours`` set is used).
    guidance_cfg
        Guidance parameters (default ``config/guidance.yaml``).
    """

    name = "rdo-mpc"

    def __init__(
        self,
        cfg: ExplorerConfig,
        mission: MissionView | None,
        frame: LocalFrame,
        *,
        controller_cfg: ControllerConfig | None = None,
        guidance_cfg: GuidanceConfig | None = None,
    ) -> None:
        self.mission = mission
        self.frame = frame
        self._ccfg = controller_cfg or load_controller_config()
        self._gcfg = guidance_cfg
        self._limits_key: tuple | None = None
        # a diagnostic forecast of the disturbance (RdoMpcController.disturbance_forecast),
        # handed to every MPC this controller builds; None in the product
        self._forecast: DisturbanceForecast | None = None
        self.manual = WaypointNav(cfg)
        self.configure(cfg)
        self.last_reference = None
        self.last_guidance = None
        self.last_mpc_status: dict[str, Any] = {}
        self.events: list[Any] = []  # guidance's latest events (replans, holds), for logs

    # ------------------------------------------------------------------ configuration
    def configure(self, cfg: ExplorerConfig) -> None:
        """New parameters. A change of the hull, thrusters or limits rebuilds the MPC and the
        guidance (their tables depend on them); the cruise speed is read every tick."""
        self.cfg = cfg
        self.manual.configure(cfg)
        key = (cfg.vessel, cfg.thrusters, cfg.limits)
        if key == self._limits_key:
            return
        self._limits_key = key
        self.hull = HullParams.from_config(cfg.vessel)
        alloc = Allocator(ThrusterGeometry.from_config(cfg.thrusters))
        self.limits = mission_input_limits(cfg, alloc)
        self.guidance = Guidance(self.hull, self.limits, self.frame, self._gcfg, alloc=alloc)
        self.mpc = self._new_mpc()
        self.period_s = self.mpc.period_s
        self._reset_loop()

    def _new_mpc(self) -> RdoMpcController:
        mpc = build_mission_mpc(self._ccfg, self.guidance.cfg, self.hull, self.limits,
                                self.cfg.thrusters.time_constant_s, thrusters=self.cfg.thrusters)
        mpc.disturbance_forecast = self._forecast
        return mpc

    @property
    def disturbance_forecast(self) -> DisturbanceForecast | None:
        """The forecast every MPC of this controller is given (a diagnostic: the SITL's
        wave-load oracle, ``usv-demo --inprocess --wave-preview``); ``None`` in the product."""
        return self._forecast

    @disturbance_forecast.setter
    def disturbance_forecast(self, forecast: DisturbanceForecast | None) -> None:
        if forecast is not None and not callable(forecast):
            raise TypeError("disturbance_forecast must be callable (t_s, times_s) -> "
                            f"(N, 3) array, or None; got {type(forecast).__name__}")
        self._forecast = forecast
        self.mpc.disturbance_forecast = forecast

    def _reset_loop(self) -> None:
        self._active = False
        self._next_mpc_s: float | None = None
        self._demand = (0.0, 0.0)
        self._applied: WrenchDemand | None = None

    # ------------------------------------------------------------------ the tick's hooks
    def trace(self, t_s: float) -> tuple[Any, dict[str, Any]]:
        """What the flight log records of this controller at tick ``t_s``: the reference point
        guidance gave for ``t_s`` and the status of the last MPC step (QP, slack, the observer's
        d̂); ``(None, {})`` while idle (disarmed, HOLD, no usable estimate)."""
        if not self._active or self.last_reference is None:
            return None, {}
        return self.last_reference.sample(t_s), dict(self.last_mpc_status)

    def applied(self, t_s: float, tau_u_N: float, tau_r_Nm: float) -> None:
        """What the allocation realised of this tick's demand (the MPC starts from it)."""
        self._applied = WrenchDemand(t_s, float(tau_u_N), float(tau_r_Nm))

    def update(
        self, t_s: float, state: VesselState, req: NavRequest, dt_s: float
    ) -> tuple[WrenchDemand, NavStatus]:
        """The demand for this tick (see the module docstring)."""
        if req.kind is NavKind.MANUAL:
            self._idle(t_s, state)
            return self.manual.update(t_s, state, req, dt_s)
        greq = guidance_request(req, self.cfg.vehicle.navigation.cruise_speed_m_s,
                                self.mission)
        if greq is None:
            self._idle(t_s, state)
            return WrenchDemand(t_s, 0.0, 0.0), NavStatus(
                t_s, state.psi_rad, state.psi_rad, 0.0, 0.0, 0.0, -state.u_m_s)
        self.manual.reset()
        if not self._active:
            # (re)start: a fresh MPC and observer; guidance plans from the boat
            self.mpc = self._new_mpc()
            self._active = True
            self._next_mpc_s = None
        out = self.guidance.update(t_s, state, greq, self.mission)
        self.last_guidance = out.status
        if out.events:
            self.events.extend(out.events)
            del self.events[:-EVENTS_KEPT]
        ref = out.reference
        if ref is None:  # guidance idle (cannot happen in the modes above): no demand
            return WrenchDemand(t_s, 0.0, 0.0), NavStatus(
                t_s, state.psi_rad, state.psi_rad, 0.0, 0.0, 0.0, -state.u_m_s)
        self.last_reference = ref
        if self._next_mpc_s is None or t_s >= self._next_mpc_s - _TIME_TOL_S:
            res = self.mpc.step(t_s, state, ref, self._applied)
            self._demand = (res.demand.tau_u_N, res.demand.tau_r_Nm)
            self.last_mpc_status = dict(res.status)
            p = self.period_s
            if self._next_mpc_s is None:
                self._next_mpc_s = t_s + p
            else:  # keep the MPC's grid; a late tick skips the periods it missed
                k = max(1, math.floor((t_s - self._next_mpc_s + _TIME_TOL_S) / p) + 1)
                self._next_mpc_s += k * p
        r0 = ref.sample(t_s)
        bearing = math.atan2(req.y_m - state.y_m, req.x_m - state.x_m)
        dist = math.hypot(req.x_m - state.x_m, req.y_m - state.y_m)
        xt = out.status.cross_track_m
        on_path = out.status.phase == "path" and math.isfinite(xt)
        return WrenchDemand(t_s, *self._demand), NavStatus(
            t_s, r0.psi_rad, bearing, dist, xt if math.isfinite(xt) else 0.0, r0.u_m_s,
            r0.u_m_s - state.u_m_s, xt if on_path else None,
        )

    def _idle(self, t_s: float, state: VesselState) -> None:
        if self._active:
            self.guidance.reset()
        self._reset_loop()


def load_mission_configs(
    controller_config: str | Path | None = None, guidance_config: str | Path | None = None,
) -> tuple[ControllerConfig | None, GuidanceConfig | None]:
    """Read and check the mission controller's own files, the ``--controller-config`` and
    ``--guidance-config`` of usv-autopilot and of the tools that start it; ``None`` for a file
    not given (the shipped default, not read here). Raises :class:`ConfigError` that starts
    with the flag and names the file and the key (a file that cannot be read included)."""
    out: list = []
    for flag, path, loader in (("--controller-config", controller_config,
                                load_controller_config),
                               ("--guidance-config", guidance_config, load_guidance_config)):
        try:
            out.append(None if path is None else loader(path))
        except (ConfigError, OSError) as exc:
            raise ConfigError(f"{flag}: {exc}") from None
    return out[0], out[1]


def make_mission_controller(
    name: str, cfg: ExplorerConfig, mission: MissionView | None, frame: LocalFrame, *,
    controller_cfg: ControllerConfig | None = None, guidance_cfg: GuidanceConfig | None = None,
) -> MpcMissionController | WaypointNav:
    """``rdo-mpc`` (guidance + RDO-MPC, on ``controller_cfg`` / ``guidance_cfg``, default the
    shipped config/controller.yaml and config/guidance.yaml) or ``los-pid`` (the LOS + PID
    fallback, which uses neither)."""
    if name == "rdo-mpc":
        return MpcMissionController(cfg, mission, frame, controller_cfg=controller_cfg,
                                    guidance_cfg=guidance_cfg)
    if name == "los-pid":
        return WaypointNav(cfg)
    raise ValueError(
        f"unknown mission controller {name!r}; allowed: {', '.join(MISSION_CONTROLLERS)}")
