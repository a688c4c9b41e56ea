"""The MAVLink parameter table: ≤16-character names bound to fields of the validated config.

Each :class:`ParamBinding` names a field by its path inside a pydantic model; the range comes from
that field's ``Field(ge=…, lt=…)`` constraints and the type from its annotation (``float`` →
REAL32, ``int``/``bool`` → INT32), so the limits a station sees are exactly those the YAML
loader enforces. A :class:`ConfigParamSource` owns one model (the whole :class:`ExplorerConfig`
today); a set re-validates the *whole* model with the new value, so cross-field rules (cruise ≤
max speed, thruster spacing < beam …) hold for MAVLink exactly as for the YAML.

Extending: a new section defines its bindings (a tuple like :data:`LIMIT_BINDINGS`) and either
adds them to :data:`EXPLORER_BINDINGS` (fields of ``ExplorerConfig``) or, for a model of its own
(the controller's ``config/controller.yaml``), passes another :class:`ConfigParamSource` to
:class:`ParamTable`. ``scripts/gen_param_table.py`` writes the docs table from the registry.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import annotated_types as at
from pydantic import BaseModel

from autopilot.config import ConfigError, ExplorerConfig, parse_config
from mission.params import (
    PARAM_TYPE_INT32,
    PARAM_TYPE_REAL32,
    ParamRegistry,
    ParamSpec,
    to_float32,
)

INT32_PARAM_BOUND = 2**24  # integers stay exact through the float32 wire encoding


@dataclass(frozen=True, slots=True)
class ParamBinding:
    """A parameter name bound to a field path of a config model."""

    name: str  # wire name, ≤ 16 characters
    path: tuple[str, ...]  # attribute path inside the source model
    units: str
    description: str


LIMIT_BINDINGS: tuple[ParamBinding, ...] = (
    ParamBinding("LIM_TAU_U_MIN", ("limits", "tau_u_min_N"), "N", "most negative surge force τ_u"),
    ParamBinding("LIM_TAU_U_MAX", ("limits", "tau_u_max_N"), "N", "largest surge force τ_u"),
    ParamBinding("LIM_TAU_R_MAX", ("limits", "tau_r_max_Nm"), "N·m", "largest yaw moment ±τ_r"),
    ParamBinding("LIM_TAU_U_RATE", ("limits", "tau_u_rate_N_s"), "N/s", "τ_u rate limit"),
    ParamBinding("LIM_TAU_R_RATE", ("limits", "tau_r_rate_Nm_s"), "N·m/s", "τ_r rate limit"),
)

THRUSTER_BINDINGS: tuple[ParamBinding, ...] = (
    ParamBinding(
        "THR_FWD_MAX", ("thrusters", "max_forward_thrust_N"), "N", "forward thrust of one drive"
    ),
    ParamBinding(
        "THR_REV_MAX", ("thrusters", "max_reverse_thrust_N"), "N", "reverse thrust of one drive"
    ),
    ParamBinding(
        "THR_SLEW_MAX", ("thrusters", "thrust_rate_limit_N_s"), "N/s", "thrust slew of one drive"
    ),
    ParamBinding(
        "RUD_ANGLE_MAX", ("thrusters", "rudder_max_angle_deg"), "deg", "vector-rudder stop"
    ),
    ParamBinding(
        "RUD_RATE_MAX", ("thrusters", "rudder_max_rate_deg_s"), "deg/s", "vector-rudder slew rate"
    ),
)

_NAV = ("vehicle", "navigation")
NAVIGATION_BINDINGS: tuple[ParamBinding, ...] = (
    ParamBinding("WP_SPEED", (*_NAV, "cruise_speed_m_s"), "m/s", "cruise speed in AUTO/GUIDED/RTL"),
    ParamBinding("WP_SPEED_MAX", (*_NAV, "max_speed_m_s"), "m/s", "cap on DO_CHANGE_SPEED"),
    ParamBinding("WP_RADIUS", (*_NAV, "acceptance_radius_m"), "m", "default acceptance radius"),
    ParamBinding("LOIT_RADIUS", (*_NAV, "loiter_radius_m"), "m", "loiter / hold-point radius"),
    ParamBinding("NAV_LOS_DIST", (*_NAV, "los_lookahead_m"), "m", "LOS look-ahead distance"),
    ParamBinding("NAV_LOS_KI", (*_NAV, "los_integral_gain"), "", "integral LOS gain κ"),
    ParamBinding("SPD_KP", (*_NAV, "speed_kp_N_s_m"), "N·s/m", "speed loop proportional gain"),
    ParamBinding("SPD_KI", (*_NAV, "speed_ki_N_m"), "N/m", "speed loop integral gain"),
    ParamBinding("HDG_KP", (*_NAV, "heading_kp_Nm_rad"), "N·m/rad", "heading loop P gain"),
    ParamBinding("HDG_KD", (*_NAV, "heading_kd_Nm_s_rad"), "N·m·s/rad", "heading loop D gain"),
    ParamBinding("HDG_KI", (*_NAV, "heading_ki_Nm_rad_s"), "N·m/(rad·s)", "heading loop I gain"),
    ParamBinding("NAV_TURN_SLOW", (*_NAV, "turn_slowdown_deg"), "deg", "slow down beyond this"),
    ParamBinding("ATC_DECEL_MAX", (*_NAV, "stop_decel_m_s2"), "m/s²",
                 "LOITER/GUIDED entry: hold where braking at this stops"),
    ParamBinding("NAV_STOP_MIN_SPD", (*_NAV, "stop_min_speed_m_s"), "m/s",
                 "LOITER/GUIDED entry: slower than this, hold here"),
)

_FS = ("vehicle", "failsafe")
FAILSAFE_BINDINGS: tuple[ParamBinding, ...] = (
    ParamBinding("FS_GCS_ENABLE", (*_FS, "gcs_enabled"), "", "GCS heartbeat-loss failsafe 0/1"),
    ParamBinding("FS_GCS_TIMEOUT", (*_FS, "gcs_timeout_s"), "s", "GCS heartbeat timeout"),
    ParamBinding("FS_GCS_ACTION", (*_FS, "gcs_action"), "", "GCS loss: 1 RTL, 2 HOLD, 6 LOITER"),
    ParamBinding("FS_DRV_TIMEOUT", (*_FS, "drive_timeout_s"), "s", "drive fault/status-loss delay"),
    ParamBinding("FS_DRV_ACTION", (*_FS, "drive_action"), "", "drive fault: 2 HOLD, 5 +disarm"),
    ParamBinding("FS_EKF_TIMEOUT", (*_FS, "estimator_timeout_s"), "s", "estimator unhealthy delay"),
    ParamBinding("FS_EKF_ACTION", (*_FS, "estimator_action"), "",
                 "estimator unhealthy: 0 report, 2 HOLD, 5 +disarm"),
    ParamBinding("FENCE_ENABLE", (*_FS, "fence_enabled"), "", "enforce the uploaded geofence 0/1"),
    ParamBinding("FENCE_ACTION", (*_FS, "fence_action"), "",
                 "breach: 0 report, 1 RTL, 2 HOLD, 5 +disarm, 6 LOITER"),
    ParamBinding("MIS_DONE_ACTION", (*_FS, "mission_done_action"), "",
                 "mission done: 1 RTL, 2 HOLD, 5 +disarm, 6 LOITER"),
    ParamBinding("FS_XTRACK_M", (*_FS, "track_limit_m"), "m",
                 "off-track alarm: farther from the planned track (0 = off)"),
    ParamBinding("FS_XTRACK_TIME", (*_FS, "track_delay_s"), "s", "off-track alarm delay"),
    ParamBinding("FS_XTRACK_ACT", (*_FS, "track_action"), "",
                 "off track: 0 report, 2 HOLD, 6 LOITER"),
)

_TEL = ("vehicle", "telemetry")
TELEMETRY_BINDINGS: tuple[ParamBinding, ...] = tuple(
    ParamBinding(name, (*_TEL, f"{field}_hz"), "Hz", f"{field.upper()} stream rate (0 = off)")
    for name, field in (
        ("SR_SYS_STATUS", "sys_status"),
        ("SR_GPS_RAW", "gps_raw_int"),
        ("SR_GLOBAL_POS", "global_position_int"),
        ("SR_LOCAL_POS", "local_position_ned"),
        ("SR_ATTITUDE", "attitude"),
        ("SR_VFR_HUD", "vfr_hud"),
        ("SR_NAV_CTRL", "nav_controller_output"),
        ("SR_SERVO_OUT", "servo_output_raw"),
        ("SR_MISSION_CUR", "mission_current"),
        ("SR_HOME_POS", "home_position"),
    )
)

EXPLORER_BINDINGS: tuple[ParamBinding, ...] = (
    LIMIT_BINDINGS + THRUSTER_BINDINGS + NAVIGATION_BINDINGS + FAILSAFE_BINDINGS
    + TELEMETRY_BINDINGS
)


# --------------------------------------------------------------------------- field → spec
def _field_info(model_cls: type[BaseModel], path: tuple[str, ...]) -> tuple[Any, Any]:
    cls: Any = model_cls
    info = None
    for i, part in enumerate(path):
        fields = getattr(cls, "model_fields", None)
        if fields is None or part not in fields:
            raise ConfigError(
                f"parameter binding: {'.'.join(path[: i + 1])} is not a field of "
                f"{getattr(cls, '__name__', cls)}"
            )
        info = fields[part]
        cls = info.annotation
    return info, cls


def spec_for(binding: ParamBinding, model_cls: type[BaseModel]) -> ParamSpec:
    """Build the :class:`ParamSpec` of ``binding`` from the pydantic field it names."""
    info, ann = _field_info(model_cls, binding.path)
    if ann is bool:
        return ParamSpec(binding.name, PARAM_TYPE_INT32, 0, 1, binding.units, binding.description)
    if ann not in (int, float):
        raise ConfigError(f"parameter {binding.name}: field type {ann} is not int/float/bool")
    lo, hi = (-INT32_PARAM_BOUND, INT32_PARAM_BOUND) if ann is int else (-3.0e38, 3.0e38)
    lo_x = hi_x = False
    for m in info.metadata:
        if isinstance(m, at.Ge):
            lo, lo_x = float(m.ge), False
        elif isinstance(m, at.Gt):
            lo, lo_x = float(m.gt), True
        elif isinstance(m, at.Le):
            hi, hi_x = float(m.le), False
        elif isinstance(m, at.Lt):
            hi, hi_x = float(m.lt), True
    ptype = PARAM_TYPE_INT32 if ann is int else PARAM_TYPE_REAL32
    return ParamSpec(binding.name, ptype, lo, hi, binding.units, binding.description, lo_x, hi_x)


class ConfigParamSource:
    """Parameters over one immutable pydantic model, changed by re-validating a copy.

    Parameters
    ----------
    model
        The current model (e.g. the loaded :class:`ExplorerConfig`).
    bindings
        Its parameters.
    validate
        ``validate(data: dict) -> model``; raises :class:`ConfigError` naming what is wrong.
    """

    def __init__(
        self,
        model: BaseModel,
        bindings: Iterable[ParamBinding],
        validate: Callable[[dict], BaseModel],
    ) -> None:
        self.model = model
        self.bindings = {b.name: b for b in bindings}
        self._validate = validate
        self.specs = [spec_for(b, type(model)) for b in self.bindings.values()]
        self._types = {b.name: _field_info(type(model), b.path)[1] for b in self.bindings.values()}

    def get(self, name: str) -> float:
        obj: Any = self.model
        for part in self.bindings[name].path:
            obj = getattr(obj, part)
        return float(obj)

    def candidate(self, name: str, value: float) -> BaseModel:
        """The model with ``name`` set to ``value``; raises :class:`ConfigError`."""
        data = self.model.model_dump()
        node = data
        path = self.bindings[name].path
        for part in path[:-1]:
            node = node[part]
        typ = self._types[name]
        node[path[-1]] = bool(value) if typ is bool else int(value) if typ is int else value
        return self._validate(data)

    def apply(self, name: str, value: float) -> str | None:
        try:
            self.model = self.candidate(name, value)
        except ConfigError as exc:
            # The loader's message names '<MAVLink>: key ...: rule'; keep the rule.
            text = str(exc).splitlines()[0]
            return f"{name}: {text.split(': ', 2)[-1]}"
        return None


def explorer_source(cfg: ExplorerConfig) -> ConfigParamSource:
    return ConfigParamSource(
        cfg, EXPLORER_BINDINGS, lambda data: parse_config(data, "<MAVLink PARAM_SET>")
    )


class ParamTable:
    """All parameter sources behind one :class:`ParamRegistry` (names unique across sources).

    ``on_change(source, model)`` callbacks run after every accepted set, so the process can
    rebuild what depends on the config (guidance gains, allocation limits, stream rates).
    """

    def __init__(self, sources: Iterable[ConfigParamSource]) -> None:
        self.sources = list(sources)
        self.registry = ParamRegistry()
        self._owner: dict[str, ConfigParamSource] = {}
        for src in self.sources:
            for spec in src.specs:
                self.registry.add(spec)
                self._owner[spec.name] = src
        self.on_change: list[Callable[[ConfigParamSource, BaseModel], None]] = []

    def get(self, name: str) -> float:
        return self._owner[name].get(name)

    def apply(self, name: str, value: float) -> str | None:
        src = self._owner[name]
        why = src.apply(name, value)
        if why is None:
            for cb in self.on_change:
                cb(src, src.model)
        return why

    def load_overrides(self, values: dict[str, float]) -> tuple[dict[str, float], list[str]]:
        """Apply stored overrides on top of the YAML; returns (applied, problems).

        An override that no longer fits (name removed, range tightened in the YAML schema) is
        skipped and reported rather than stopping the boat from starting.
        """
        applied: dict[str, float] = {}
        problems: list[str] = []
        for name in sorted(values):
            spec = self.registry.get(name)
            value = values[name]
            if spec is None:
                problems.append(f"stored parameter {name} is unknown; ignored")
                continue
            why = spec.check(to_float32(value)) or self._owner[name].apply(name, value)
            if why is not None:
                problems.append(f"stored parameter ignored: {why}")
                continue
            applied[name] = value
        for src in self.sources:
            for cb in self.on_change:
                cb(src, src.model)
        return applied, problems
