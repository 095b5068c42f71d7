"""Vertical cylinders (towers, pillars): the collision cone in the horizontal plane.

A cylinder stands from the ground up to ``top_m`` (metres above the origin). Below
its top the object is the infinite vertical cylinder, so ``p`` and ``v`` are
projected onto the north-east plane and the barrier family (C3BF or Molnar) is
applied in 2-D: climbing or descending does not help, only turning or changing
horizontal speed does. Above the top the object is the hemispherical cap of
radius ``r`` on the top's centre, so the barrier is the 3-D one against that
point; this covers the top disc and lets an aircraft that is already higher than
the tower pass over it. A cylinder's top does not move vertically: only the
horizontal part of its velocity counts.
"""

import numpy as np

from rta.barriers.base import AircraftKinematics
from rta.barriers.relative import ObjectState, RelativeMotion, relative_motion

__all__ = ["cylinder_motion"]


def cylinder_motion(aircraft: AircraftKinematics, obj: ObjectState) -> RelativeMotion:
    """Relative motion to a vertical cylinder: 2-D below its top, to its cap above it."""
    top_point = np.array([obj.position_ned_m[0], obj.position_ned_m[1], -obj.top_m])
    velocity = np.array([obj.velocity_ned_mps[0], obj.velocity_ned_mps[1], 0.0])
    if aircraft.altitude_m < obj.top_m:
        return relative_motion(aircraft, top_point, velocity, horizontal=True)
    return relative_motion(aircraft, top_point, velocity)
