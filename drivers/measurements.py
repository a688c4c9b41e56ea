"""Navigation-sensor measurements: the immutable messages a sensor reports.

These live in ``drivers/`` because it is the lowest layer every other package may import:
the simulated sensors in ``sitl/`` produce them, the CAN sensor driver decodes them from
NMEA 2000 frames, and the estimator in ``autopilot/`` fuses them, without ``autopilot/``
importing ``sitl/`` and without ``drivers/`` importing anything else of ours.

Every message carries ``t_s``: the time the value *refers to* (its time of validity, for a
GNSS fix the measurement epoch), in seconds of the caller's clock (simulation time in SITL and
lockstep runs, the boat's monotonic clock on board) — not the time it arrived. A late
measurement is therefore recognisable by ``t_s`` older than the receiver's current time.
Each message states the 1σ noise its source claims, so the estimator need not guess it.
Angles are radians in NED conventions (clockwise from true north, wrapped to [-π, π));
degrees only at the wire boundary (NMEA 2000, MAVLink).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class GnssFixType(IntEnum):
    """Fix quality, numbered as MAVLink's GPS_FIX_TYPE so GPS_RAW_INT can pass it through."""

    NO_GPS = 0
    NO_FIX = 1
    FIX_2D = 2
    FIX_3D = 3
    DGPS = 4
    RTK_FLOAT = 5
    RTK_FIXED = 6


def _check_finite(name: str, **values: float) -> None:
    for key, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{name}.{key} must be finite, got {value!r}")


def _check_sigma(name: str, **values: float) -> None:
    for key, value in values.items():
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name}.{key} must be a finite 1-sigma > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class GnssFix:
    """One GNSS receiver solution: position, course and speed over ground, and its quality."""

    t_s: float  # time of validity of the fix (measurement epoch), s
    lat_deg: float  # WGS-84 latitude
    lon_deg: float  # WGS-84 longitude
    sog_m_s: float  # speed over ground, ≥ 0
    cog_rad: float  # course over ground, clockwise from true north, [-π, π)
    fix_type: GnssFixType  # receiver's fix quality
    satellites_used: int  # satellites in the solution
    hdop: float  # horizontal dilution of precision (dimensionless)
    eph_m: float  # receiver's horizontal position accuracy, 1σ per axis, m
    sigma_sog_m_s: float  # 1σ speed-over-ground noise, m/s
    sigma_cog_rad: float  # 1σ course noise at 1 m/s; scales as 1/SOG (receiver convention)

    def __post_init__(self) -> None:
        _check_finite("GnssFix", t_s=self.t_s, cog_rad=self.cog_rad, hdop=self.hdop)
        if not (math.isfinite(self.lat_deg) and -90.0 <= self.lat_deg <= 90.0):
            raise ValueError(f"GnssFix.lat_deg must be in [-90, 90], got {self.lat_deg!r}")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"GnssFix.lon_deg must be in [-180, 180], got {self.lon_deg!r}")
        if not (math.isfinite(self.sog_m_s) and self.sog_m_s >= 0.0):
            raise ValueError(f"GnssFix.sog_m_s must be finite and >= 0, got {self.sog_m_s!r}")
        if self.satellites_used < 0:
            raise ValueError(
                f"GnssFix.satellites_used must be >= 0, got {self.satellites_used!r}"
            )
        _check_sigma(
            "GnssFix", eph_m=self.eph_m, sigma_sog_m_s=self.sigma_sog_m_s,
            sigma_cog_rad=self.sigma_cog_rad,
        )

    @property
    def has_position(self) -> bool:
        """True for a 2-D fix or better (a NO_FIX report carries no usable position)."""
        return self.fix_type >= GnssFixType.FIX_2D


@dataclass(frozen=True, slots=True)
class HeadingMeasurement:
    """True heading from a compass or a dual-antenna GNSS heading sensor."""

    t_s: float  # time of validity, s
    heading_rad: float  # true heading, clockwise from north, [-π, π)
    sigma_rad: float  # 1σ noise, rad

    def __post_init__(self) -> None:
        _check_finite("HeadingMeasurement", t_s=self.t_s, heading_rad=self.heading_rad)
        _check_sigma("HeadingMeasurement", sigma_rad=self.sigma_rad)


@dataclass(frozen=True, slots=True)
class YawRateMeasurement:
    """Rate of turn from a gyro (NMEA 2000 PGN 127251)."""

    t_s: float  # time of validity, s
    yaw_rate_rad_s: float  # body yaw rate, positive clockwise seen from above
    sigma_rad_s: float  # 1σ white noise, rad/s (the slowly wandering bias is not in it)

    def __post_init__(self) -> None:
        _check_finite("YawRateMeasurement", t_s=self.t_s, yaw_rate_rad_s=self.yaw_rate_rad_s)
        _check_sigma("YawRateMeasurement", sigma_rad_s=self.sigma_rad_s)


Measurement = GnssFix | HeadingMeasurement | YawRateMeasurement
"""Any navigation measurement; dispatch on the type."""
