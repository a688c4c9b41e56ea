"""The SITL plant process's CAN configuration (``config/sitl_can.yaml``).

The plant stands in for the drives and the navigation sensors on the bus; this file says
which bus, the drives' watchdog and status rate, and the System Time epoch (which must equal
the autopilot's ``nav_driver.sim_epoch_utc``). Unknown keys and bad values are errors naming
file, dotted key and what is allowed.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, field_validator

from drivers.can_bus import BusConfig
from drivers.can_config import CONFIG_DIR, load_yaml_model
from drivers.nav_can import parse_epoch
from sitl.can_drives import SimDrivesConfig

DEFAULT_SITL_CAN_CONFIG_PATH = CONFIG_DIR / "sitl_can.yaml"


class SimSensorsBusConfig(BaseModel):
    """Where the simulated sensors appear on the bus."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    sim_epoch_utc: str = "2026-01-01T00:00:00Z"
    gnss_address: int = Field(default=0x40, ge=0, le=253)
    compass_address: int = Field(default=0x41, ge=0, le=253)
    gyro_address: int = Field(default=0x42, ge=0, le=253)

    @field_validator("sim_epoch_utc")
    @classmethod
    def _epoch_ok(cls, v: str) -> str:
        parse_epoch(v)
        return v


class SitlCanConfig(BaseModel):
    """The plant process's bus, drives and sensors."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    bus: BusConfig
    dbc: str = "explorer.dbc"  # relative to the config file's directory
    drives: SimDrivesConfig = SimDrivesConfig()
    sensors: SimSensorsBusConfig = SimSensorsBusConfig()


def load_sitl_can_config(path: str | Path = DEFAULT_SITL_CAN_CONFIG_PATH) -> SitlCanConfig:
    """Load ``config/sitl_can.yaml`` (or ``path``)."""
    return load_yaml_model(path, SitlCanConfig)
