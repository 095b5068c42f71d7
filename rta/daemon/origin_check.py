"""Is the NED origin the autopilot's? A check against its own position in both frames.

GLOBAL_POSITION_INT and LOCAL_POSITION_NED are the estimator's position at one
instant, geodetically and in its local frame; the local frame's origin is the point
that places the first at the second (:meth:`GeodeticOrigin.placing`). The daemon needs
exactly that frame: it puts ADS-B traffic (geodetic) and the map into it, next to the
own position it reads from LOCAL_POSITION_NED.

An origin stated by a message can be wrong. ArduPilot sends HOME_POSITION with
``x = y = z = 0`` whatever its EKF origin (``GCS_MAVLINK::send_home_position``), and
home is set again at arming, so an origin taken from that home shifted the frame by
the distance from the EKF origin to home: every intruder was placed that far from
where it flew, and in an audit a head-on intruder 60 m off in this way was not
avoided (0.25 m separation). :class:`OriginCheck` compares the origin in use with
each position pair and, when they disagree by more than the tolerance on
:data:`CONFIRMATIONS` pairs in a row, gives the origin the pair implies.

The tolerance is :data:`TOLERANCE_M` plus :data:`TOLERANCE_FRACTION` of the
aircraft's distance from the origin. Autopilots' local frames are flat-earth
approximations: ArduPilot scales latitude and longitude by a spherical earth, 0.1 to
0.2 % of the distance off the WGS-84 tangent plane used here, and its ``z`` is the
altitude difference, which leaves the tangent plane by ``d^2 / 2R`` (8 m at 10 km).
Pairs whose two stamps are more than :data:`MAX_PAIR_GAP_S` apart are not compared.
"""

import math

import numpy as np

from fixedwing.geodesy import GeodeticOrigin

__all__ = [
    "CONFIRMATIONS",
    "MAX_PAIR_GAP_S",
    "TOLERANCE_FRACTION",
    "TOLERANCE_M",
    "OriginCheck",
    "tolerance_m",
]

#: Disagreement always allowed between the origin and a position pair (m).
TOLERANCE_M = 10.0
#: Disagreement allowed per metre of the aircraft's distance from the origin.
TOLERANCE_FRACTION = 0.01
#: Pairs in a row that must disagree before the origin is replaced (one can be a glitch).
CONFIRMATIONS = 3
#: Largest gap (s) between the stamps of GLOBAL_POSITION_INT and LOCAL_POSITION_NED.
MAX_PAIR_GAP_S = 0.25


def tolerance_m(local_ned_m: np.ndarray) -> float:
    """Largest believable disagreement (m) for an aircraft at ``local_ned_m`` (m)."""
    return TOLERANCE_M + TOLERANCE_FRACTION * float(np.linalg.norm(local_ned_m))


class OriginCheck:
    """Counts position pairs in a row that disagree with the origin in use."""

    def __init__(self) -> None:
        self._streak = 0
        self.last_offset_m = 0.0

    def reset(self) -> None:
        """Forget the streak (a new origin, or the autopilot restarted)."""
        self._streak = 0
        self.last_offset_m = 0.0

    def observe(
        self,
        origin: GeodeticOrigin,
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        local_ned_m: np.ndarray,
    ) -> GeodeticOrigin | None:
        """Compare one pair with ``origin``; the origin the pairs imply once confirmed.

        ``lat_deg``, ``lon_deg``, ``alt_m`` (AMSL) is GLOBAL_POSITION_INT's position and
        ``local_ned_m`` LOCAL_POSITION_NED's at the same instant. Returns None while the
        pairs agree with ``origin`` (or have disagreed fewer than :data:`CONFIRMATIONS`
        times in a row); :attr:`last_offset_m` is the latest disagreement (m).
        """
        offset = origin.to_ned(lat_deg, lon_deg, alt_m) - local_ned_m
        self.last_offset_m = float(math.sqrt(float(offset @ offset)))
        if not self.last_offset_m > tolerance_m(local_ned_m):
            self._streak = 0
            return None
        self._streak += 1
        if self._streak < CONFIRMATIONS:
            return None
        self._streak = 0
        return GeodeticOrigin.placing(lat_deg, lon_deg, alt_m, local_ned_m)
