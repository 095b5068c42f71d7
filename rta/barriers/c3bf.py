"""The collision-cone CBF (C3BF) of the seed paper, against spheres.

``h = p.v + |v| sqrt(|p|^2 - r^2)``: non-negative exactly when the relative velocity
points outside the cone of directions that lead into the collision sphere. Its
``L_g h`` has a zero ``P`` entry (the naive C3BF can only change speed and pitch);
:mod:`rta.barriers.backstep` lifts that.

Singular points (DESIGN.md section 4) have defined behaviour:

- ``|v| -> 0``: ``|v|`` is replaced by ``sqrt(|v|^2 + eps^2) - eps`` with
  :data:`SPEED_EPS_MPS`. It is smooth at ``v = 0`` and never larger than ``|v|``,
  so the regularised ``h`` is never larger than the exact one: the regularisation
  only adds margin.
- ``|p| <= r`` (already inside the collision sphere): the cone is undefined. The row
  becomes the range rate ``h = p.v / |p|`` (m/s), which asks the filter to stop
  closing and open the range, and the row is flagged ``violated``.
- ``p = 0``: the direction to the object is taken as straight down, so the row asks
  to climb away.
"""

import math

import numpy as np

from rta.barriers.base import AircraftKinematics, BarrierRow, ObstacleBarrier
from rta.barriers.geometry import object_motion
from rta.barriers.relative import ObjectState, RelativeMotion, dynamic_row, kinematic_row

__all__ = ["SPEED_EPS_MPS", "cone_value", "range_rate_value", "CollisionCone"]

SPEED_EPS_MPS = 0.1
_MIN_RANGE_M = 1e-3


def cone_value(
    p: np.ndarray, v: np.ndarray, r: float
) -> tuple[float, np.ndarray, np.ndarray, bool]:
    """Collision-cone barrier and its gradients in ``p`` and ``v`` (any dimension).

    Parameters
    ----------
    p : numpy.ndarray, shape (k,)
        Object position relative to the aircraft (m).
    v : numpy.ndarray, shape (k,)
        Object velocity relative to the aircraft (m/s).
    r : float
        Collision radius (m).

    Returns
    -------
    h : float
        ``p.v + |v|_eps s`` (m^2/s), or the range rate (m/s) when inside.
    dh_dp, dh_dv : numpy.ndarray, shape (k,)
        Gradients of ``h`` in ``p`` (per m) and in ``v`` (per m/s).
    inside : bool
        ``|p| <= r``: the range-rate row of :func:`range_rate_value` was used.
    """
    clearance_sq = float(p @ p) - r * r
    if clearance_sq <= (1e-9 * max(r, 1.0)) ** 2:
        h, dh_dp, dh_dv = range_rate_value(p, v)
        return h, dh_dp, dh_dv, True
    s = math.sqrt(clearance_sq)
    speed_reg = math.sqrt(float(v @ v) + SPEED_EPS_MPS**2)
    speed = speed_reg - SPEED_EPS_MPS
    h = float(p @ v) + speed * s
    dh_dp = v + (speed / s) * p
    dh_dv = p + (s / speed_reg) * v
    return h, dh_dp, dh_dv, False


def range_rate_value(p: np.ndarray, v: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Range rate ``p.v / |p|`` (m/s) and its gradients; used once inside an object."""
    distance = math.sqrt(float(p @ p))
    if distance < _MIN_RANGE_M:
        p = np.zeros_like(p)
        p[-1] = _MIN_RANGE_M  # straight down (3-D) or north-east fallback (2-D)
        distance = _MIN_RANGE_M
    unit = p / distance
    rate = float(unit @ v)
    dh_dp = (v - rate * unit) / distance
    return rate, dh_dp, unit


class CollisionCone(ObstacleBarrier):
    """Naive C3BF against one object: 3-D for spheres, the horizontal cone for cylinders.

    Parameters
    ----------
    obj : ObjectState
        The object, with its collision radius ``r`` already including the
        aircraft's radius and the margin.
    """

    family = "c3bf"

    def __init__(self, obj: ObjectState) -> None:
        self.obj = obj
        self.name = f"{self.family}:{obj.name}"

    def motion(self, aircraft: AircraftKinematics) -> tuple[RelativeMotion, float]:
        """Relative motion and collision radius this barrier is built on."""
        return object_motion(aircraft, self.obj), self.obj.radius_m

    def value(
        self, p: np.ndarray, v: np.ndarray, r: float
    ) -> tuple[float, np.ndarray, np.ndarray, bool]:
        """The barrier function of ``p`` and ``v`` (the family's formula)."""
        return cone_value(p, v, r)

    def row(self, aircraft: AircraftKinematics) -> BarrierRow:
        """CBF row in ``u = [A_T, P, Q]``."""
        motion, r = self.motion(aircraft)
        h, dh_dp, dh_dv, inside = self.value(motion.p, motion.v, r)
        return dynamic_row(self.name, h, dh_dp, dh_dv, motion, inside)

    def kinematic_row(self, aircraft: AircraftKinematics) -> BarrierRow:
        """CBF row in ``w = [A_T, Q, R]``."""
        motion, r = self.motion(aircraft)
        h, dh_dp, dh_dv, inside = self.value(motion.p, motion.v, r)
        return kinematic_row(self.name, h, dh_dp, dh_dv, motion, inside)

    def both_rows(self, aircraft: AircraftKinematics) -> tuple[BarrierRow, BarrierRow]:
        """Both rows from one evaluation of the relative motion and the barrier."""
        motion, r = self.motion(aircraft)
        h, dh_dp, dh_dv, inside = self.value(motion.p, motion.v, r)
        return (
            dynamic_row(self.name, h, dh_dp, dh_dv, motion, inside),
            kinematic_row(self.name, h, dh_dp, dh_dv, motion, inside),
        )
