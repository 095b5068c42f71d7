"""The mission's desired path: a polyline of NED waypoints flown at constant speed.

The reference point starts at the first waypoint at t = 0 and moves along the
polyline at the mission speed; past the last waypoint it continues along the last
segment's direction. The same polyline (its last segment extended as a ray) is the
path that the result file's path deviation is measured against.
"""

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["WaypointPath"]


@dataclass(frozen=True)
class WaypointPath:
    """Constant-speed reference along NED waypoints.

    Parameters
    ----------
    waypoints_ned_m : numpy.ndarray, shape (k, 3)
        At least two waypoints (m, NED), consecutive ones distinct.
    speed_mps : float
        Speed of the reference along the path (m/s), positive.
    """

    waypoints_ned_m: np.ndarray
    speed_mps: float
    _directions: np.ndarray = field(init=False, repr=False)
    _lengths_m: np.ndarray = field(init=False, repr=False)
    _starts_m: np.ndarray = field(init=False, repr=False)
    _segments: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        points = np.array(self.waypoints_ned_m, dtype=float)
        points.flags.writeable = False
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
            raise ValueError("a path needs at least two NED waypoints")
        deltas = np.diff(points, axis=0)
        lengths = np.linalg.norm(deltas, axis=1)
        if np.any(lengths <= 0.0):
            raise ValueError("consecutive waypoints must be distinct")
        if not self.speed_mps > 0.0:
            raise ValueError("path speed must be positive")
        object.__setattr__(self, "waypoints_ned_m", points)
        object.__setattr__(self, "_directions", deltas / lengths[:, None])
        object.__setattr__(self, "_lengths_m", lengths)
        object.__setattr__(self, "_starts_m", np.concatenate(([0.0], np.cumsum(lengths)[:-1])))
        segments = tuple(
            (*(float(c) for c in start), *(float(c) for c in direction), float(length))
            for start, direction, length in zip(
                points[:-1], deltas / lengths[:, None], lengths, strict=True
            )
        )
        object.__setattr__(self, "_segments", segments)

    def reference(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position (m), velocity (m/s) and acceleration (m/s^2) at time ``t_s``.

        Each is a NED vector of shape (3,). The acceleration is zero: corners are
        taken as steps in the reference velocity.
        """
        s = max(t_s, 0.0) * self.speed_mps
        i = int(np.searchsorted(self._starts_m, s, side="right")) - 1
        direction = self._directions[i]
        position = self.waypoints_ned_m[i] + (s - self._starts_m[i]) * direction
        return position, self.speed_mps * direction, np.zeros(3)

    def distance_m(self, position_ned_m: np.ndarray) -> float:
        """Shortest distance (m) from a NED point to the path, last segment extended."""
        n, e, d = (float(c) for c in position_ned_m)
        best = math.inf
        last = len(self._segments) - 1
        for i, (sn, se, sd, un, ue, ud, length) in enumerate(self._segments):
            rn, re, rd = n - sn, e - se, d - sd
            along = max(rn * un + re * ue + rd * ud, 0.0)
            if i < last:
                along = min(along, length)
            best = min(best, math.dist((rn, re, rd), (along * un, along * ue, along * ud)))
        return best
