"""Local NED frame about a geodetic origin (WGS-84), via pymap3d.

Altitudes are metres above mean sea level as MAVLink carries them; like most
autopilots we treat the WGS-84 ellipsoid height and AMSL as the same number (the
geoid offset cancels because both sides of the wire use this module and the same
origin).
"""

from dataclasses import dataclass

import numpy as np
import pymap3d

__all__ = ["GeodeticOrigin"]


@dataclass(frozen=True)
class GeodeticOrigin:
    """The geodetic origin of the local NED frame.

    Parameters
    ----------
    lat_deg, lon_deg : float
        Latitude and longitude of the origin (degrees).
    alt_m : float
        Altitude of the origin (m above mean sea level).
    """

    lat_deg: float
    lon_deg: float
    alt_m: float

    def to_geodetic(self, position_ned_m: np.ndarray) -> tuple[float, float, float]:
        """Latitude (deg), longitude (deg) and altitude (m AMSL) of a NED point (m)."""
        n, e, d = (float(c) for c in position_ned_m)
        lat, lon, alt = pymap3d.ned2geodetic(n, e, d, self.lat_deg, self.lon_deg, self.alt_m)
        return float(lat), float(lon), float(alt)

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        """NED position (m), shape (3,), of a geodetic point (deg, deg, m AMSL)."""
        n, e, d = pymap3d.geodetic2ned(
            lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m
        )
        return np.array([float(n), float(e), float(d)])
