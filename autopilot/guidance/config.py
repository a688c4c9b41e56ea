"""Guidance parameters (``config/guidance.yaml``), typed and validated.

Like every config of this project: each key is required, an unknown key is an error, values are
range-checked, and :class:`~autopilot.config.ConfigError` names file, dotted key and the rule.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from autopilot.config import ConfigError, format_validation_error, load_yaml_mapping
from explorer_config import default_path

DEFAULT_GUIDANCE_CONFIG = default_path("guidance.yaml")  # shipped as package data


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _f(lo: float, hi: float, *, open_lo: bool = False):
    if open_lo:
        return Field(gt=lo, le=hi, allow_inf_nan=False)
    return Field(ge=lo, le=hi, allow_inf_nan=False)


class TurningParams(_S):
    yaw_moment_fraction: float = _f(0.0, 1.0, open_lo=True)
    min_radius_m: float = _f(0.0, 1000.0, open_lo=True)
    max_yaw_rate_rad_s: float = _f(0.0, 2.0, open_lo=True)
    max_lateral_accel_m_s2: float = _f(0.0, 10.0, open_lo=True)
    max_sideslip_deg: float = _f(0.0, 45.0, open_lo=True)
    sideslip_feedforward: bool
    sideslip_smoothing_s: float = _f(0.0, 60.0)


class SpeedParams(_S):
    min_speed_m_s: float = _f(0.0, 5.0, open_lo=True)
    max_speed_m_s: float = _f(0.0, 15.0, open_lo=True)
    accel_force_fraction: float = _f(0.0, 1.0, open_lo=True)
    decel_force_fraction: float = _f(0.0, 1.0, open_lo=True)
    emergency_decel_m_s2: float = _f(0.0, 5.0, open_lo=True)

    @model_validator(mode="after")
    def _order(self) -> SpeedParams:
        if self.min_speed_m_s >= self.max_speed_m_s:
            raise ValueError(
                f"min_speed_m_s ({self.min_speed_m_s}) must be below max_speed_m_s "
                f"({self.max_speed_m_s})"
            )
        return self


class PathParams(_S):
    grid_step_m: float = _f(0.01, 5.0)
    max_lookahead_items: int = Field(ge=2, le=1000)
    corner_acceptance_share: float = _f(0.05, 1.0)
    passed_rule_max_turn_deg: float = _f(0.0, 90.0)
    # None: no limit; else the largest distance a corner's fillet may pass from the legs
    max_corner_offset_m: Annotated[float, _f(0.0, 1000.0, open_lo=True)] | None


class ReferenceParams(_S):
    window_s: float = _f(1.0, 120.0)
    step_s: float = _f(0.01, 1.0)
    wait_start_m: float = _f(0.0, 1000.0)
    wait_span_m: float = _f(0.0, 1000.0, open_lo=True)


class RejoinParams(_S):
    replan_distance_m: float = _f(0.0, 1000.0, open_lo=True)
    replan_heading_deg: float = _f(0.0, 180.0, open_lo=True)
    far_distance_m: float = _f(0.0, 10000.0, open_lo=True)
    min_join_distance_m: float = _f(0.0, 1000.0, open_lo=True)
    along_track_weight: float = _f(0.0, 0.99)
    direct_join_distance_m: float = _f(0.0, 100.0)
    direct_join_heading_deg: float = _f(0.0, 90.0)

    @property
    def direct_join_heading_rad(self) -> float:
        return math.radians(self.direct_join_heading_deg)

    @property
    def replan_heading_rad(self) -> float:
        return math.radians(self.replan_heading_deg)

    @model_validator(mode="after")
    def _far(self) -> RejoinParams:
        if self.far_distance_m < self.replan_distance_m:
            raise ValueError(
                f"far_distance_m ({self.far_distance_m}) must be at least replan_distance_m "
                f"({self.replan_distance_m}), or a rejoin would start from the reference"
            )
        return self


class PendulumParams(_S):
    # the hold heading turned by the boat's own offset from the hold axis (station.py)
    heading_gain_per_s: float = _f(0.0, 10.0, open_lo=True)
    max_turn_rate_rad_s: float = _f(0.0, 1.0, open_lo=True)
    rate_slew_time_s: float = _f(0.0, 600.0, open_lo=True)
    lateral_rate_time_s: float = _f(0.0, 600.0)
    along_integral_gain_per_s: float = _f(0.0, 1.0)
    max_along_shift_m: float = _f(0.0, 100.0)
    along_integral_max_turn_rate_rad_s: float = _f(0.0, 1.0)
    along_integral_band_m: float = _f(0.0, 100.0, open_lo=True)


class ReturnToPointParams(_S):
    # station keeping's return to its point from far behind it (guidance.py, _station_return)
    enabled: bool
    start_distance_m: float = _f(0.0, 100.0, open_lo=True)
    speed_m_s: float = _f(0.0, 5.0, open_lo=True)


class StationKeepingParams(_S):
    heading_law: Literal["pendulum", "force"]
    pendulum: PendulumParams
    return_to_point: ReturnToPointParams
    # LOITER entered this slowly (ground speed, m/s) near its point holds it at once
    direct_entry_speed_m_s: float = _f(0.0, 3.0)
    # Under way, a LOITER point ahead within this share of its distance along the course
    # (at least 2 m) off the course: brake straight, keep station at the point
    brake_lateral_share: float = _f(0.0, 1.0)
    heading_gain_per_s: float = _f(0.0, 10.0, open_lo=True)
    max_turn_rate_rad_s: float = _f(0.0, 1.0, open_lo=True)
    force_filter_time_s: float = _f(0.0, 600.0)
    min_force_N: float = _f(0.0, 1e5)
    lookahead_m: float = _f(0.0, 1000.0, open_lo=True)
    max_correction_deg: float = _f(0.0, 90.0)
    integral_gain_per_s: float = _f(0.0, 10.0)
    current_gain_per_s2: float = _f(0.0, 1.0)

    @property
    def max_correction_rad(self) -> float:
        return math.radians(self.max_correction_deg)

    @model_validator(mode="after")
    def _no_dead_zone(self) -> StationKeepingParams:
        rp, band = self.return_to_point, self.pendulum.along_integral_band_m
        if rp.enabled and rp.start_distance_m > band:
            raise ValueError(
                f"return_to_point.start_distance_m ({rp.start_distance_m}) must not exceed "
                f"pendulum.along_integral_band_m ({band}): between the two neither the "
                "along-axis integral nor the return to the point would act")
        return self


class CrabParams(_S):
    enabled: bool
    integral_gain_per_s2: float = _f(0.0, 1.0)
    max_current_m_s: float = _f(0.0, 5.0)
    max_angle_deg: float = _f(0.0, 60.0)
    min_speed_m_s: float = _f(0.0, 10.0, open_lo=True)
    max_cross_track_m: float = _f(0.0, 1000.0, open_lo=True)

    @property
    def max_angle_rad(self) -> float:
        return math.radians(self.max_angle_deg)


class PivotParams(_S):
    enabled: bool
    max_speed_m_s: float = _f(0.0, 5.0)
    min_turn_deg: float = _f(0.0, 180.0)
    rate_rad_s: float = _f(0.0, 2.0, open_lo=True)
    accel_rad_s2: float = _f(0.0, 2.0, open_lo=True)
    on_origin_m: float = _f(0.0, 1000.0)

    @property
    def min_turn_rad(self) -> float:
        return math.radians(self.min_turn_deg)


class MissionMpcParams(_S):
    # the mission controller's RDO-MPC: config/controller.yaml's ``ours`` with these changed
    q_u_error: float = _f(0.0, 1e12)
    residual_filter_time_constant_s: float = _f(0.0, 100.0)
    wave_notch_period_s: float = _f(0.0, 100.0)
    # the drives' lag (thrusters.time_constant_s) inside the MPC's prediction
    model_actuator_lag: bool
    # ΔX_k from the model's own step plus the low-passed residual, not X_k − X_{k−1}
    model_increments: bool
    increment_residual_time_constant_s: float = _f(0.01, 100.0)
    # both options only while the reference moves at least this fast
    tracking_options_min_speed_m_s: float = _f(0.0, 10.0)
    # the MPC's rate limits on τ_u (N/s) and τ_r (N·m/s); null: Table 2's (config/explorer.yaml
    # limits), as the lockstep scenarios keep
    tau_u_rate_N_s: float | None = Field(gt=0.0, le=1e6, allow_inf_nan=False)
    tau_r_rate_Nm_s: float | None = Field(gt=0.0, le=1e7, allow_inf_nan=False)
    # the MPC's moves share the drives' thrust rate: |Δτ_u|/2 + |Δτ_r|/B_d ≤ the thrusters'
    # rate per step (MpcSettings.thrust_rate_coupling); false: the rate box alone
    coupled_thrust_rates: bool = False
    # the MPC's prediction: "incremental" (linearised once per step, the paper's) or "rti"
    # (re-linearised along the shifted last plan, autopilot/control/rti_mpc.py)
    prediction: Literal["incremental", "rti"] = "incremental"


class GuidanceConfig(_S):
    """All guidance parameters (``config/guidance.yaml``)."""

    turning: TurningParams
    speed: SpeedParams
    path: PathParams
    reference: ReferenceParams
    rejoin: RejoinParams
    station_keeping: StationKeepingParams
    crab: CrabParams
    pivot: PivotParams
    mission_mpc: MissionMpcParams


def load_guidance_config(path: str | Path | None = None) -> GuidanceConfig:
    """Load and validate ``path`` (default ``config/guidance.yaml``).

    Raises
    ------
    ConfigError
        Unreadable file, unknown or missing key, or a value out of range (names file and key).
    """
    path = Path(path) if path is not None else DEFAULT_GUIDANCE_CONFIG
    data = load_yaml_mapping(path)
    try:
        return GuidanceConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(path, exc)) from None
