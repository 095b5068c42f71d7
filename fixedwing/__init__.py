"""What both sides of the wire share: the aircraft model, the mission file, the frame.

The daemon (``rta``) and the mock autopilot (``sim_autopilot``) each import this
package and never each other (the autopilot meets the daemon only over MAVLink).
"""

from fixedwing.errors import ConfigError, FixedWingError
from fixedwing.geodesy import GeodeticOrigin
from fixedwing.mission import FILTER_NAMES, Mission, load_mission, parse_mission
from fixedwing.path import WaypointPath
from fixedwing.thrust import ThrustMap

__all__ = [
    "ConfigError",
    "FixedWingError",
    "GeodeticOrigin",
    "FILTER_NAMES",
    "Mission",
    "load_mission",
    "parse_mission",
    "WaypointPath",
    "ThrustMap",
]
