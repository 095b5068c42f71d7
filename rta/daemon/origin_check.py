"""The NED origin that fits the autopilot's own position in both of its frames.

GLOBAL_POSITION_INT and LOCAL_POSITION_NED are the estimator's position at one
instant, geodetically and in its local frame; the local frame's origin is then the
point that places the first at the second (:meth:`GeodeticOrigin.placing`). That is
the frame the daemon needs: it puts ADS-B traffic (geodetic) and the map into it, next
to the own position it reads from LOCAL_POSITION_NED.

An origin stated by a message can be wrong. ArduPilot sends HOME_POSITION with
``x = y = z = 0`` whatever its EKF origin (``GCS_MAVLINK::send_home_position``), and
home is set again at arming, so an origin taken from that home shifted the frame by
the distance from the EKF origin to home: every intruder was placed that far from where
it flew, and in an audit a head-on intruder 60 m off in this way was not avoided
(0.25 m separation). Nor is any single origin right everywhere for an autopilot whose
local frame is a flat-earth approximation: ArduPilot scales latitude and longitude by a
spherical earth, 0.1 to 0.2 % of the distance off the WGS-84 tangent plane used here,
and its ``z`` is the altitude difference, ``d^2 / 2R`` off that plane (8 m at 10 km).

So :class:`OriginCheck` compares the origin in use with each position pair. When a
pair is placed more than :data:`REANCHOR_M` away, the origin the pairs imply becomes a
candidate; it replaces the origin once the pairs have agreed with it (within
:data:`CANDIDATE_TOLERANCE_M`) for :data:`CONFIRM_S` of vehicle time and at least
:data:`CONFIRMATIONS` pairs. A few wrong GLOBAL_POSITION_INT (a glitch of one receiver
while the estimator's local position is right) do not last that long, and one that
moves back starts the candidate again. When the candidate began within
:data:`JUMP_WINDOW_S` after LOCAL_POSITION_NED itself jumped (the estimator moved its
local frame: an origin reset, whose new GPS_GLOBAL_ORIGIN may come late or never),
:data:`FAST_CONFIRM_S` is enough: a second audit's intruder passed at 20.6 m when such a
reset waited the full 2 s. A candidate whose origin is more than
:data:`MAX_VERTICAL_MOVE_M` above or below the one in use is never taken (a
GLOBAL_POSITION_INT altitude of 19 km moved the frame, and the ceiling row dived).
Near the aircraft the frame is then the autopilot's own to within :data:`REANCHOR_M`,
wherever the origin came from and however far from it the aircraft flies. Pairs whose
stamps are more than :data:`MAX_PAIR_GAP_S` apart are not compared.
"""

import math

import numpy as np

from fixedwing.geodesy import GeodeticOrigin
from fixedwing.plausible import ORIGIN_MAX_ABS_ALTITUDE_M

__all__ = [
    "CANDIDATE_TOLERANCE_M",
    "CONFIRMATIONS",
    "CONFIRM_S",
    "FAST_CONFIRM_S",
    "JUMP_WINDOW_S",
    "MAX_PAIR_GAP_S",
    "MAX_VERTICAL_MOVE_M",
    "REANCHOR_M",
    "OriginCheck",
]

#: A pair placed further than this (m) from where the origin in use puts it starts a candidate.
REANCHOR_M = 3.0
#: How closely (m) the pairs must keep agreeing with a candidate.
CANDIDATE_TOLERANCE_M = 2.0
#: How long (s, vehicle time) the pairs must agree with a candidate before it is taken.
CONFIRM_S = 2.0
#: Fewest pairs that must agree with a candidate.
CONFIRMATIONS = 3
#: Largest gap (s) between the stamps of GLOBAL_POSITION_INT and LOCAL_POSITION_NED.
MAX_PAIR_GAP_S = 0.25
#: A candidate that began this soon (s) after LOCAL_POSITION_NED jumped is a frame reset.
JUMP_WINDOW_S = 1.0
#: How long (s) the pairs must agree with the candidate of a frame reset.
FAST_CONFIRM_S = 0.2
#: Largest believable vertical move (m) of the origin to fit the position.
MAX_VERTICAL_MOVE_M = 1000.0


def _miss_m(origin: GeodeticOrigin, lat: float, lon: float, alt: float, local: np.ndarray) -> float:
    """How far (m) ``origin`` places the geodetic point from ``local`` (m, NED)."""
    offset = origin.to_ned(lat, lon, alt) - local
    return math.sqrt(float(offset @ offset))


class OriginCheck:
    """The latest position pair, and a candidate origin while the pairs disagree."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the pairs and the candidate (a new origin, or the autopilot restarted)."""
        self._candidate: GeodeticOrigin | None = None
        self._since_s = 0.0
        self._pairs = 0
        self._confirm_s = CONFIRM_S
        self._latest: tuple[float, float, float, np.ndarray] | None = None
        #: How far (m) the origin in use placed the latest pair from its local position.
        self.last_miss_m = 0.0

    def agrees(self, origin: GeodeticOrigin) -> bool | None:
        """Whether ``origin`` places the latest pair within :data:`REANCHOR_M`; None without one."""
        if self._latest is None:
            return None
        return _miss_m(origin, *self._latest) <= REANCHOR_M

    def observe(
        self,
        origin: GeodeticOrigin,
        t_s: float,
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        local_ned_m: np.ndarray,
        local_jump_s: float = -math.inf,
    ) -> GeodeticOrigin | None:
        """Compare one pair with ``origin``; the origin the pairs imply once confirmed.

        ``lat_deg``, ``lon_deg``, ``alt_m`` (AMSL) is GLOBAL_POSITION_INT's position and
        ``local_ned_m`` LOCAL_POSITION_NED's at the same vehicle time ``t_s`` (s);
        ``local_jump_s`` is when LOCAL_POSITION_NED last jumped (vehicle time, s).
        Returns None while the pairs fit ``origin`` or the candidate is not confirmed.
        """
        self._latest = (lat_deg, lon_deg, alt_m, local_ned_m)
        self.last_miss_m = _miss_m(origin, lat_deg, lon_deg, alt_m, local_ned_m)
        if not self.last_miss_m > REANCHOR_M:  # NaN fits: the inputs were checked before
            self._candidate = None
            return None
        candidate = self._candidate
        if candidate is None or not (
            0.0 <= t_s - self._since_s
            and _miss_m(candidate, lat_deg, lon_deg, alt_m, local_ned_m) <= CANDIDATE_TOLERANCE_M
        ):
            implied = GeodeticOrigin.placing(lat_deg, lon_deg, alt_m, local_ned_m)
            plausible = (
                abs(implied.alt_m) < ORIGIN_MAX_ABS_ALTITUDE_M
                and abs(implied.alt_m - origin.alt_m) <= MAX_VERTICAL_MOVE_M
            )
            self._candidate = implied if plausible else None
            self._since_s, self._pairs = t_s, 1
            # the first pair off may carry a GLOBAL_POSITION_INT stamped a little before
            # the jumped LOCAL_POSITION_NED it is paired with
            reset = -MAX_PAIR_GAP_S <= t_s - local_jump_s <= JUMP_WINDOW_S
            self._confirm_s = FAST_CONFIRM_S if reset else CONFIRM_S
            return None
        self._pairs += 1
        if self._pairs < CONFIRMATIONS or t_s - self._since_s < self._confirm_s:
            return None
        self._candidate = None
        return GeodeticOrigin.placing(lat_deg, lon_deg, alt_m, local_ned_m)
