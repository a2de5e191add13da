"""Local gravity from latitude and height, for m/s^2 outputs that must read the site's real g."""

from __future__ import annotations

import math

# WGS84 normal gravity (Somigliana's closed form) and the free-air gradient.
_GE = 9.7803253359
_K = 0.00193185265241
_E2 = 0.00669437999013
_FREE_AIR = 3.086e-6  # m/s^2 per metre


def normal_gravity(latitude_deg: float, height_m: float = 0.0) -> float:
    """Gravity in m/s^2 at a geodetic latitude and height above the ellipsoid (about 1e-4 accurate)."""
    if not -90.0 <= latitude_deg <= 90.0:
        raise ValueError(f"latitude must be within -90..90 degrees, got {latitude_deg}")
    s2 = math.sin(math.radians(latitude_deg)) ** 2
    return _GE * (1 + _K * s2) / math.sqrt(1 - _E2 * s2) - _FREE_AIR * height_m
