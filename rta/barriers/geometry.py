"""Which relative motion a barrier sees for each kind of object."""

from rta.barriers.base import AircraftKinematics
from rta.barriers.cylinder import cylinder_motion
from rta.barriers.relative import ObjectState, RelativeMotion, relative_motion

__all__ = ["object_motion"]


def object_motion(aircraft: AircraftKinematics, obj: ObjectState) -> RelativeMotion:
    """3-D relative motion for spheres; the vertical-cylinder geometry for cylinders."""
    if obj.kind == "cylinder":
        return cylinder_motion(aircraft, obj)
    return relative_motion(aircraft, obj.position_ned_m, obj.velocity_ned_mps)
