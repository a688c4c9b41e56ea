"""Controller parameter sets (``config/controller.yaml``): as printed and ours, validated.

Like the vessel config, every key is required, unknown keys are errors naming file and key,
and values are range-checked. :func:`build_controller` turns a set into a controller.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from autopilot.config import ConfigError, format_validation_error, load_yaml_mapping
from autopilot.control.base import InputLimits
from autopilot.control.mpc import MpcSettings
from autopilot.control.observer import ObserverSettings
from autopilot.control.rdo_mpc import CompositeSettings, RdoMpcController
from autopilot.guidance.catch_up import CatchUpSettings
from autopilot.vessel import HullParams
from explorer_config import default_path

DEFAULT_CONTROLLER_CONFIG = default_path("controller.yaml")  # shipped as package data


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


_F = dict(allow_inf_nan=False)


class MpcParams(_S):
    period_s: float = Field(gt=0.0, le=1.0, **_F)
    horizon_np: int = Field(ge=1, le=200)
    move_blocks: list[int] = Field(min_length=1, max_length=50)
    q_x_e: float = Field(ge=0.0, le=1e9, **_F)
    q_y_e: float = Field(ge=0.0, le=1e9, **_F)
    q_psi_e: float = Field(ge=0.0, le=1e9, **_F)
    q_r_error: float = Field(ge=0.0, le=1e12, **_F)
    q_u_error: float = Field(ge=0.0, le=1e12, **_F)
    r_tau_u: float = Field(gt=0.0, le=1e9, **_F)
    r_tau_r: float = Field(gt=0.0, le=1e9, **_F)
    # R on Δτ_r while the reference is a catch-up (autopilot/guidance/catch_up.py); None: r_tau_r
    r_tau_r_catch_up: float | None = Field(gt=0.0, le=1e9, **_F)
    rho_zeta: float = Field(ge=0.0, le=1e12, **_F)
    scale_variables: bool
    linearize_about: Literal["reference", "state"]
    riccati_iterations: int = Field(ge=0, le=100)
    prestabilise: bool
    prestabiliser_r_factor: float = Field(gt=0.0, le=1e12, **_F)
    constrained_steps: int = Field(ge=1, le=50)
    osqp_eps_abs: float = Field(gt=0.0, le=1.0, **_F)
    osqp_eps_rel: float = Field(ge=0.0, le=1.0, **_F)
    osqp_max_iter: int = Field(ge=10, le=100000)
    osqp_polishing: bool
    active_set_refinement: bool
    osqp_retry_eps: float = Field(gt=0.0, le=1.0, **_F)
    # "osqp" or "daqp" (autopilot/control/mpc.py, MpcSettings.qp_solver)
    qp_solver: Literal["osqp", "daqp"]


class ObserverParams(_S):
    enabled: bool
    substeps: int = Field(ge=1, le=100)
    centres: list[float] = Field(min_length=1, max_length=50)
    width_u: float = Field(gt=0.0, le=100.0, **_F)
    width_r: float = Field(gt=0.0, le=100.0, **_F)
    input_scale_u_m_s: float = Field(gt=0.0, le=100.0, **_F)
    input_scale_v_m_s: float = Field(gt=0.0, le=100.0, **_F)
    input_scale_r_rad_s: float = Field(gt=0.0, le=100.0, **_F)
    k_u: float = Field(gt=0.0, le=100.0, **_F)
    k_r: float = Field(gt=0.0, le=100.0, **_F)
    k_s1: float = Field(ge=0.0, le=100.0, **_F)
    k_s2: float = Field(ge=0.0, le=100.0, **_F)
    beta1: float = Field(gt=0.0, le=1000.0, **_F)
    beta2: float = Field(gt=0.0, le=1000.0, **_F)
    gamma_u: float = Field(ge=0.0, le=1000.0, **_F)
    gamma_r: float = Field(ge=0.0, le=1000.0, **_F)
    sigma_u: float = Field(ge=0.0, le=10.0, **_F)
    sigma_r: float = Field(ge=0.0, le=10.0, **_F)
    lowpass_time_constant_s: float = Field(ge=0.0, le=1000.0, **_F)
    estimate: Literal["rbf", "total"]


class CompositeParams(_S):
    compensation: bool
    reconstruction: Literal["none", "symmetric", "shifted"]
    u_safe_N: float = Field(ge=0.0, le=1e5, **_F)
    u_safe_Nm: float = Field(ge=0.0, le=1e6, **_F)
    comp_rate_fraction: float = Field(ge=0.0, le=1.0, **_F)
    comp_max_fraction: float = Field(ge=0.0, le=1.0, **_F)
    rate_aware: bool
    project_total: bool
    residual_filter_time_constant_s: float = Field(ge=0.0, le=100.0, **_F)
    wave_notch_period_s: float = Field(ge=0.0, le=60.0, **_F)
    wave_notch_quality: float = Field(gt=0.0, le=100.0, **_F)
    current_aware: bool


class GovernorParams(_S):
    """The feasible catch-up onto a scenario's reference (autopilot/guidance/catch_up.py)."""

    enabled: bool
    # which controllers get it (sitl/scenarios.py checks the names)
    applies_to: list[str] = Field(max_length=10)
    # engaged only when the reference starts this much faster than the boat (m/s)
    min_speed_deficit_m_s: float = Field(ge=0.0, le=20.0, **_F)
    natural_frequency_rad_s: float = Field(gt=0.0, le=10.0, **_F)
    accel_max_m_s2: float = Field(gt=0.0, le=10.0, **_F)
    decel_max_m_s2: float = Field(gt=0.0, le=10.0, **_F)
    speed_max_m_s: float = Field(gt=0.0, le=20.0, **_F)
    jerk_max_m_s3: float = Field(gt=0.0, le=100.0, **_F)


class ControllerSet(_S):
    mpc: MpcParams
    observer: ObserverParams
    composite: CompositeParams
    governor: GovernorParams


class ControllerConfig(_S):
    as_printed: ControllerSet
    ours: ControllerSet


def load_controller_config(path: str | Path | None = None) -> ControllerConfig:
    path = Path(path) if path is not None else DEFAULT_CONTROLLER_CONFIG
    data = load_yaml_mapping(path)
    try:
        return ControllerConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(path, exc)) from None


def catch_up_settings(p: GovernorParams) -> CatchUpSettings | None:
    """The set's catch-up settings, or None when its governor is off."""
    if not p.enabled:
        return None
    return CatchUpSettings(
        natural_frequency_rad_s=p.natural_frequency_rad_s,
        accel_max_m_s2=p.accel_max_m_s2,
        decel_max_m_s2=p.decel_max_m_s2,
        speed_max_m_s=p.speed_max_m_s,
        jerk_max_m_s3=p.jerk_max_m_s3,
    )


def mpc_settings(p: MpcParams, rho_zeta: float | None = None) -> MpcSettings:
    return MpcSettings(
        period_s=p.period_s,
        horizon_np=p.horizon_np,
        horizon_nc=len(p.move_blocks),
        move_blocks=tuple(p.move_blocks),
        q_diag=(p.q_x_e, p.q_y_e, p.q_psi_e),
        r_diag=(p.r_tau_u, p.r_tau_r),
        rho_zeta=p.rho_zeta if rho_zeta is None else rho_zeta,
        q_r_error=p.q_r_error,
        q_u_error=p.q_u_error,
        scale_variables=p.scale_variables,
        linearize_about=p.linearize_about,
        riccati_iterations=p.riccati_iterations,
        prestabilise=p.prestabilise,
        prestabiliser_r_factor=p.prestabiliser_r_factor,
        constrained_steps=p.constrained_steps,
        eps_abs=p.osqp_eps_abs,
        eps_rel=p.osqp_eps_rel,
        max_iter=p.osqp_max_iter,
        polishing=p.osqp_polishing,
        refine_active_set=p.active_set_refinement,
        retry_eps=p.osqp_retry_eps,
        qp_solver=p.qp_solver,
        r_tau_r_catch_up=p.r_tau_r_catch_up,
    )


def observer_settings(p: ObserverParams, period_s: float, k_override: float | None = None):
    return ObserverSettings(
        period_s=period_s,
        substeps=p.substeps,
        centres=tuple(p.centres),
        width_u=p.width_u,
        width_r=p.width_r,
        input_scale=(p.input_scale_u_m_s, p.input_scale_v_m_s, p.input_scale_r_rad_s),
        k_u=p.k_u if k_override is None else k_override,
        k_r=p.k_r if k_override is None else k_override,
        k_s1=p.k_s1,
        k_s2=p.k_s2,
        beta1=p.beta1,
        beta2=p.beta2,
        gamma_u=p.gamma_u,
        gamma_r=p.gamma_r,
        sigma_u=p.sigma_u,
        sigma_r=p.sigma_r,
        lowpass_time_constant_s=p.lowpass_time_constant_s,
        estimate=p.estimate,
    )


MPC_FAMILY = ("rdo-mpc", "mpc", "mpc-wf")


def build_mpc_family(
    name: str,
    cset: ControllerSet,
    hull: HullParams,
    limits: InputLimits,
    *,
    rho_zeta: float | None = None,
    observer_k: float | None = None,
    actuator_lag_s: float = 0.0,
    model_increments: bool = False,
    increment_residual_time_constant_s: float = 2.0,
    tracking_options_min_speed_m_s: float = 0.0,
    tracking_rate_limits: tuple[float, float] | None = None,
    thrust_rate_coupling: tuple[float, float] | None = None,
    prediction: str = "incremental",
) -> RdoMpcController:
    """``rdo-mpc`` uses the whole set; ``mpc`` drops observer, compensation, reconstruction and
    the wave filter; ``mpc-wf`` is ``mpc`` with the observer's low-pass applied to its model
    residual instead of an observer (and the feedback notch, when ours enables it).

    ``actuator_lag_s`` (the drives' lag inside the prediction, :func:`~autopilot.control.mpc.
    lag_augment`) and ``model_increments`` (ΔX_k from the model's step, :class:`~autopilot.
    control.rdo_mpc.CompositeSettings`) are the mission controller's options
    (config/guidance.yaml ``mission_mpc``), like ``tracking_rate_limits`` (the rates the MPC
    plans with while tracking), ``thrust_rate_coupling`` (the drives' shared thrust rate,
    :class:`~autopilot.control.mpc.MpcSettings`) and ``prediction`` ("rti": re-linearised
    along the plan, :mod:`autopilot.control.rti_mpc`); the lockstep scenarios' sets leave
    them off."""
    if name not in MPC_FAMILY:
        raise ValueError(f"unknown MPC-family controller {name!r}; allowed: {MPC_FAMILY}")
    c = cset.composite
    obs = None
    if name == "rdo-mpc" and cset.observer.enabled:
        obs = observer_settings(cset.observer, cset.mpc.period_s, observer_k)
    full = name == "rdo-mpc"
    comp = CompositeSettings(
        compensation=full and c.compensation,
        reconstruction=c.reconstruction if full else "none",
        u_safe=(c.u_safe_N, c.u_safe_Nm),
        comp_rate_fraction=c.comp_rate_fraction,
        comp_max_fraction=c.comp_max_fraction,
        rate_aware=full and c.rate_aware,
        project_total=c.project_total,
        # mpc-wf: plain MPC with the same low-pass as the observer's d̂ filter, on its model
        # residual (Notes, second probe), so the observer's own share is visible
        residual_filter_time_constant_s=(
            c.residual_filter_time_constant_s
            if name == "rdo-mpc"
            else cset.observer.lowpass_time_constant_s
            if name == "mpc-wf"
            else 0.0
        ),
        # the notch wave filter on the feedback is part of "the wave filter of ours": rdo-mpc
        # and mpc-wf have it, plain mpc does not
        wave_notch_period_s=c.wave_notch_period_s if name in ("rdo-mpc", "mpc-wf") else 0.0,
        wave_notch_quality=c.wave_notch_quality,
        # the current-aware model is part of the MPC (all three use it when enabled)
        current_aware=c.current_aware,
        model_increments=model_increments,
        increment_residual_time_constant_s=increment_residual_time_constant_s,
        tracking_options_min_speed_m_s=tracking_options_min_speed_m_s,
        tracking_rate_limits=tracking_rate_limits,
    )
    ms = dataclasses.replace(mpc_settings(cset.mpc, rho_zeta), actuator_lag_s=actuator_lag_s,
                             thrust_rate_coupling=thrust_rate_coupling, prediction=prediction)
    return RdoMpcController(name, hull, limits, ms, comp, obs)
