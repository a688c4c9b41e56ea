"""Local NED (x north, y east) ↔ WGS-84 latitude/longitude around an origin.

An equirectangular projection on the WGS-84 ellipsoid: north distance uses the meridional
radius of curvature M(φ₀) at the origin, east distance the prime-vertical radius N(φ₀) times
cos φ at the *mean* latitude of origin and point. Within the few kilometres a harbour boat
works in, this agrees with the ellipsoidal geodesic to better than 1 part in 10⁴ (tests), far
below GNSS noise; the transform is exactly invertible, so a waypoint round-trips to < 1 mm.
Not for ocean passages (error grows with distance²/R), nor within a degree of the poles (the
config limits the origin to |lat| ≤ 89°).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

WGS84_A_M = 6378137.0  # semi-major axis
WGS84_F = 1.0 / 298.257223563  # flattening
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared


def meridional_radius_m(lat_rad: float) -> float:
    """M(φ): radius of curvature in the meridian."""
    s2 = math.sin(lat_rad) ** 2
    return WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2) ** 1.5


def prime_vertical_radius_m(lat_rad: float) -> float:
    """N(φ): radius of curvature in the prime vertical."""
    return WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * math.sin(lat_rad) ** 2)


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """The origin of the local NED frame."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0  # AMSL; the water surface

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and -89.0 <= self.lat_deg <= 89.0):
            raise ValueError(f"origin latitude {self.lat_deg} outside [-89, 89] deg")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"origin longitude {self.lon_deg} outside [-180, 180] deg")

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(x north, y east) in metres of a point given in degrees."""
        lat0 = math.radians(self.lat_deg)
        lat = math.radians(lat_deg)
        dlon = math.radians(_wrap180(lon_deg - self.lon_deg))
        x = (lat - lat0) * meridional_radius_m(lat0)
        y = dlon * prime_vertical_radius_m(lat0) * math.cos(0.5 * (lat0 + lat))
        return x, y

    def to_geodetic(self, x_m: float, y_m: float) -> tuple[float, float]:
        """(latitude, longitude) in degrees of a local NED point."""
        lat0 = math.radians(self.lat_deg)
        lat = lat0 + x_m / meridional_radius_m(lat0)
        dlon = y_m / (prime_vertical_radius_m(lat0) * math.cos(0.5 * (lat0 + lat)))
        return math.degrees(lat), _wrap180(self.lon_deg + math.degrees(dlon))


def _wrap180(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


def geodesic_distance_m(
    lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float
) -> float:
    """Ellipsoidal distance by Vincenty's inverse formula (reference for tests and docs)."""
    a, f = WGS84_A_M, WGS84_F
    b = a * (1 - f)
    phi1, phi2 = math.radians(lat1_deg), math.radians(lat2_deg)
    big_l = math.radians(_wrap180(lon2_deg - lon1_deg))
    u1 = math.atan((1 - f) * math.tan(phi1))
    u2 = math.atan((1 - f) * math.tan(phi2))
    su1, cu1, su2, cu2 = math.sin(u1), math.cos(u1), math.sin(u2), math.cos(u2)
    lam = big_l
    for _ in range(200):
        sl, cl = math.sin(lam), math.cos(lam)
        sin_sigma = math.hypot(cu2 * sl, cu1 * su2 - su1 * cu2 * cl)
        if sin_sigma == 0.0:
            return 0.0
        cos_sigma = su1 * su2 + cu1 * cu2 * cl
        sigma = math.atan2(sin_sigma, cos_sigma)
        sin_alpha = cu1 * cu2 * sl / sin_sigma
        cos2_alpha = 1 - sin_alpha**2
        cos_2sm = cos_sigma - 2 * su1 * su2 / cos2_alpha if cos2_alpha else 0.0
        c = f / 16 * cos2_alpha * (4 + f * (4 - 3 * cos2_alpha))
        lam_prev = lam
        lam = big_l + (1 - c) * f * sin_alpha * (
            sigma + c * sin_sigma * (cos_2sm + c * cos_sigma * (-1 + 2 * cos_2sm**2))
        )
        if abs(lam - lam_prev) < 1e-13:
            break
    u_sq = cos2_alpha * (a**2 - b**2) / b**2
    big_a = 1 + u_sq / 16384 * (4096 + u_sq * (-768 + u_sq * (320 - 175 * u_sq)))
    big_b = u_sq / 1024 * (256 + u_sq * (-128 + u_sq * (74 - 47 * u_sq)))
    d_sigma = big_b * sin_sigma * (
        cos_2sm
        + big_b
        / 4
        * (
            cos_sigma * (-1 + 2 * cos_2sm**2)
            - big_b / 6 * cos_2sm * (-3 + 4 * sin_sigma**2) * (-3 + 4 * cos_2sm**2)
        )
    )
    return b * big_a * (sigma - d_sigma)
