"""What a report can plausibly say: bounds shared by the daemon's checks and the mission file.

The last two bounds are the mission file's own: how far its local frame reaches and how
large its sizes may be.

The daemon refuses ADS-B reports and NED origins outside these bounds (each refusal
counted and logged), so the mission file refuses traffic and an origin that would
produce them: a scenario could otherwise fly an aircraft that the RTA is never told
about, and a result would report its collision as the filter's.
"""

__all__ = [
    "MAX_LENGTH_M",
    "MAX_NED_COORDINATE_M",
    "ADSB_MAX_HORIZONTAL_MPS",
    "ADSB_MAX_VERTICAL_MPS",
    "ADSB_ALTITUDE_RANGE_M",
    "ORIGIN_MAX_ABS_ALTITUDE_M",
    "MAX_AIRSPEED_MPS",
    "OWN_MAX_ABS_DOWN_M",
]

#: Largest ground speed an ADS-B report may give (m/s).
ADSB_MAX_HORIZONTAL_MPS = 600.0
#: Largest vertical speed, up or down, an ADS-B report may give (m/s).
ADSB_MAX_VERTICAL_MPS = 150.0
#: Altitudes an ADS-B report may give (m above mean sea level).
ADSB_ALTITUDE_RANGE_M = (-1000.0, 50_000.0)
#: Largest airspeed or own velocity the daemon believes (m/s): the mission file's speed
#: limits stay within it, or the RTA would refuse the aircraft's own state all flight.
MAX_AIRSPEED_MPS = 1000.0
#: Largest |altitude| of a NED origin (GPS_GLOBAL_ORIGIN, HOME_POSITION; m).
ORIGIN_MAX_ABS_ALTITUDE_M = 20_000.0
#: Largest |down| of the own aircraft's local position the daemon believes (m): an
#: altitude within ``ADSB_ALTITUDE_RANGE_M`` above an origin within
#: ``ORIGIN_MAX_ABS_ALTITUDE_M``. Beyond it a LOCAL_POSITION_NED is an estimator's garbage
#: (one that put the aircraft 1,000 km below ground made the RTA command a full climb).
OWN_MAX_ABS_DOWN_M = ADSB_ALTITUDE_RANGE_M[1] + ORIGIN_MAX_ABS_ALTITUDE_M
#: Largest |north|, |east| or |down| of a position written in a mission file (m). The
#: NED frame of a mission is a local tangent plane; 1,000 km out it is 78 km above the
#: Earth, and far beyond, GLOBAL_POSITION_INT's altitude (mm, int32) cannot carry it.
MAX_NED_COORDINATE_M = 1.0e6
#: Largest radius or margin in a mission file (m).
MAX_LENGTH_M = 1.0e5
