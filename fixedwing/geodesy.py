"""Local NED frame about a geodetic origin (WGS-84), with pymap3d's formulas on floats.

Altitudes are metres above mean sea level as MAVLink carries them; like most
autopilots we treat the WGS-84 ellipsoid height and AMSL as the same number (the
geoid offset cancels because both sides of the wire use this module and the same
origin).

Both directions are pymap3d's exact formulas written out term for term on floats,
with the origin's terms computed once: :meth:`GeodeticOrigin.to_geodetic` is
``ned2geodetic`` (the ECEF step of You 2000) and :meth:`GeodeticOrigin.to_ned` is
``geodetic2ned``. The mock autopilot converts its position at every setpoint and the
daemon every ADS-B report: pymap3d's array code took about 90 us and 10 us a point
there, against about 6.6 us and 2.2 us here (``docs/benchmarks.md``, the pipeline
table). Tests pin both to pymap3d (a few units in the last
place, the same degE7 and millimetre values on the wire), so pymap3d is a test
dependency only and not imported at run time.
"""

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["GeodeticOrigin"]

_A = 6378137.0  # WGS-84 semi-major axis (m)
_B = 6356752.31424518  # WGS-84 semi-minor axis (m), as pymap3d's ellipsoid has it
_E = math.sqrt(_A**2 - _B**2)  # linear eccentricity (m)


def _geodetic_to_ecef(lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
    """ECEF point (m) of a geodetic one: pymap3d's ``geodetic2ecef``."""
    sin_lat, cos_lat = math.sin(lat_rad), math.cos(lat_rad)
    N = _A**2 / math.hypot(_A * cos_lat, _B * sin_lat)  # prime-vertical radius of curvature
    return (
        (N + alt_m) * cos_lat * math.cos(lon_rad),
        (N + alt_m) * cos_lat * math.sin(lon_rad),
        (N * (_B / _A) ** 2 + alt_m) * sin_lat,
    )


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

    @cached_property
    def _ecef_frame(self) -> tuple[float, float, float, float, float, float, float]:
        """The origin in ECEF (m) and the sines and cosines of its latitude and longitude."""
        lat, lon = math.radians(self.lat_deg), math.radians(self.lon_deg)
        x0, y0, z0 = _geodetic_to_ecef(lat, lon, self.alt_m)
        return x0, y0, z0, math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)

    def to_geodetic(self, position_ned_m: np.ndarray) -> tuple[float, float, float]:
        """Latitude (deg), longitude (deg) and altitude (m AMSL) of a NED point (m)."""
        n, e, d = (float(c) for c in position_ned_m)
        x0, y0, z0, sin_lat, cos_lat, sin_lon, cos_lon = self._ecef_frame
        # pymap3d's enu2ecef and ecef2geodetic, term for term (east = e, north = n, up = -d)
        t = cos_lat * -d - sin_lat * n
        x = x0 + (cos_lon * t - sin_lon * e)
        y = y0 + (sin_lon * t + cos_lon * e)
        z = z0 + (sin_lat * -d + cos_lat * n)
        r = math.sqrt(x**2 + y**2 + z**2)
        u = math.sqrt(0.5 * (r**2 - _E**2) + 0.5 * math.hypot(r**2 - _E**2, 2 * _E * z))
        hxy = math.hypot(x, y)
        hu_e = math.hypot(u, _E)
        try:
            beta = math.atan(hu_e / u * z / hxy)
            beta += ((_B * u - _A * hu_e + _E**2) * math.sin(beta)) / (
                _A * hu_e * 1 / math.cos(beta) - _E**2 * math.cos(beta)
            )
        except ArithmeticError:  # on the polar axis or at the centre
            beta = 0.0 if math.isclose(z, 0.0, abs_tol=1e-9) else math.copysign(math.pi / 2, z)
        lat = math.atan(_A / _B * math.tan(beta))
        lon = math.atan2(y, x)
        alt = math.hypot(z - _B * math.sin(beta), hxy - _A * math.cos(beta))
        if x**2 / _A**2 + y**2 / _A**2 + z**2 / _B**2 < 1:  # inside the ellipsoid
            alt = -alt
        return math.degrees(lat), math.degrees(lon), alt

    @classmethod
    def placing(
        cls, lat_deg: float, lon_deg: float, alt_m: float, position_ned_m: np.ndarray
    ) -> "GeodeticOrigin":
        """The origin of the frame in which the geodetic point lies at ``position_ned_m`` (m).

        For a HOME_POSITION: autopilots give home both as latitude, longitude and
        altitude and as its position ``(x, y, z)`` in their local frame, whose origin is
        then this. The point's own tangent frame is stepped back by ``-position``, then
        corrected twice by what is left: the two frames' axes differ by about the offset
        over the earth's radius, so an offset of 5 km is off by metres before the
        corrections and by micrometres after them.
        """
        target = np.asarray(position_ned_m, dtype=float)
        origin = cls(*cls(lat_deg, lon_deg, alt_m).to_geodetic(-target))
        for _ in range(2):
            residual = target - origin.to_ned(lat_deg, lon_deg, alt_m)
            origin = cls(*origin.to_geodetic(-residual))
        return origin

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        """NED position (m), shape (3,), of a geodetic point (deg, deg, m AMSL)."""
        x0, y0, z0, sin_lat0, cos_lat0, sin_lon0, cos_lon0 = self._ecef_frame
        x, y, z = _geodetic_to_ecef(math.radians(lat_deg), math.radians(lon_deg), alt_m)
        # pymap3d's uvw2enu, term for term (north, east, -up)
        u, v, w = x - x0, y - y0, z - z0
        t = cos_lon0 * u + sin_lon0 * v
        east = -sin_lon0 * u + cos_lon0 * v
        up = cos_lat0 * t + sin_lat0 * w
        north = -sin_lat0 * t + cos_lat0 * w
        return np.array([north, east, -up])
