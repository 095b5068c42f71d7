"""Express the mission's map in the autopilot's local frame.

The mission file's obstacles and altitude limits are in the NED frame of
``origin`` (the file's). The autopilot's LOCAL_POSITION_NED and the ADS-B tracks
are in the frame of the autopilot's own origin (GPS_GLOBAL_ORIGIN), which on a
real aircraft is wherever its estimator started. Before the filter uses the map
it is moved into that frame through geodetic coordinates.
"""

from fixedwing.geodesy import GeodeticOrigin
from fixedwing.mission import CylinderObstacle, Mission, SphereObstacle

__all__ = ["mission_in_frame"]


def mission_in_frame(mission: Mission, origin: GeodeticOrigin) -> Mission:
    """The same mission with obstacles and altitude limits relative to ``origin``."""
    source = mission.origin.geodetic()
    if source == origin:
        return mission
    lift_m = source.alt_m - origin.alt_m
    obstacles = []
    for ob in mission.obstacles:
        if isinstance(ob, SphereObstacle):
            center = origin.to_ned(*source.to_geodetic(ob.center_ned_m))
            obstacles.append(ob.model_copy(update={"center_ned_m": tuple(center)}))
        else:
            assert isinstance(ob, CylinderObstacle)
            axis = origin.to_ned(*source.to_geodetic((*ob.center_ne_m, 0.0)))
            obstacles.append(
                ob.model_copy(update={"center_ne_m": tuple(axis[:2]), "top_m": ob.top_m + lift_m})
            )
    limits = mission.vehicle.limits
    floor, ceiling = limits.altitude_m
    vehicle = mission.vehicle.model_copy(
        update={
            "limits": limits.model_copy(update={"altitude_m": (floor + lift_m, ceiling + lift_m)})
        }
    )
    return mission.model_copy(
        update={
            "obstacles": obstacles,
            "vehicle": vehicle,
            "origin": mission.origin.model_copy(
                update={"lat_deg": origin.lat_deg, "lon_deg": origin.lon_deg, "alt_m": origin.alt_m}
            ),
        }
    )
