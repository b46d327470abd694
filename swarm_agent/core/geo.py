"""Geodesy: the mission origin and conversions between geodetic coordinates and the
local NED frame (SPEC §1). Pure maths; imports pymap3d and the standard library only.

More in docs/modules.md."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d

from swarm_agent.core.neighbours import Vec3


@dataclass(frozen=True, slots=True)
class Origin:
    """The mission origin: NED positions are metres from here."""

    lat_deg: float
    """Latitude, degrees north, −90…90."""
    lon_deg: float
    """Longitude, degrees east, −180…180."""
    alt_amsl_m: float
    """Altitude of the origin, metres above mean sea level."""

    def __post_init__(self) -> None:
        _check_geodetic("origin", self.lat_deg, self.lon_deg, self.alt_amsl_m)

    def to_ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> Vec3:
        """Geodetic point → (north, east, down) metres from this origin."""
        _check_geodetic("point", lat_deg, lon_deg, alt_amsl_m)
        n, e, d = pymap3d.geodetic2ned(
            lat_deg, lon_deg, alt_amsl_m, self.lat_deg, self.lon_deg, self.alt_amsl_m
        )
        return (float(n), float(e), float(d))

    def to_geodetic(
        self, north_m: float, east_m: float, down_m: float
    ) -> tuple[float, float, float]:
        """(north, east, down) metres from this origin → (lat_deg, lon_deg, alt_amsl_m)."""
        if not all(math.isfinite(v) for v in (north_m, east_m, down_m)):
            raise ValueError(f"NED position must be finite, got ({north_m}, {east_m}, {down_m})")
        lat, lon, alt = pymap3d.ned2geodetic(
            north_m, east_m, down_m, self.lat_deg, self.lon_deg, self.alt_amsl_m
        )
        return (float(lat), _wrap_lon(float(lon)), float(alt))


def _wrap_lon(lon_deg: float) -> float:
    # pymap3d may return longitudes just outside ±180 near the antimeridian.
    if -180.0 <= lon_deg <= 180.0:
        return lon_deg
    return (lon_deg + 180.0) % 360.0 - 180.0


def _check_geodetic(what: str, lat_deg: float, lon_deg: float, alt_m: float) -> None:
    if not (math.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0):
        raise ValueError(f"{what}: latitude must be within −90…90 degrees, got {lat_deg}")
    if not (math.isfinite(lon_deg) and -180.0 <= lon_deg <= 180.0):
        raise ValueError(f"{what}: longitude must be within −180…180 degrees, got {lon_deg}")
    if not math.isfinite(alt_m):
        raise ValueError(f"{what}: altitude must be finite, got {alt_m}")
