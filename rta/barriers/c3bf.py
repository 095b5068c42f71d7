"""The collision-cone CBF (C3BF) of the seed paper, against spheres and cylinders.

``h = p.v + |v| sqrt(|p|^2 - r^2)``: non-negative exactly when the relative velocity
points outside the cone of directions that lead into the collision sphere. Its
``L_g h`` has a zero ``P`` entry (the naive C3BF can only change speed and pitch);
:mod:`rta.barriers.backstep` lifts that.

Singular points (DESIGN.md section 4) have defined behaviour:

- ``|v| -> 0``: ``|v|`` is replaced by ``|v|^2 / sqrt(|v|^2 + eps^2)`` with
  :data:`SPEED_EPS_MPS`. It is smooth at ``v = 0`` and never larger than ``|v|``,
  so the regularised ``h`` is never larger than the exact one: the regularisation
  only adds margin. It is within ``eps^2 / (2 |v|)`` of ``|v|``, so the margin is
  felt only at small relative speeds. The former ``sqrt(|v|^2 + eps^2) - eps`` was
  about ``eps`` short at every speed and lowered ``h`` by ``eps s``, which grows
  with the range: at 1.4 km it widened the cone by 3.8 deg at a 45 m/s closing
  speed, and the filter turned away from traffic that would pass at twice the
  collision radius.
- ``|p| <= r`` (already inside the collision sphere): the cone is undefined. The row
  becomes ``h = p.v / |p| + k (|p| - r)`` (m/s; ``k`` = :data:`EXIT_GAIN_PER_S`): the
  range rate, less ``k`` times the depth inside. It is negative until the range opens
  at ``k`` times the depth, so the CBF condition asks the filter to open the range and
  leave the sphere (DESIGN.md section 4: "steer to increase range"), and the row is
  flagged ``violated``. On the sphere it is the range rate; the bare range rate let an
  aircraft that holds its range inside (a wingman 10 m abeam) stay there unfiltered.
- ``p = 0``: the direction to the object is taken as straight down (east in the
  cylinder's horizontal geometry), so the row asks to move away.
"""

import numpy as np

from rta.barriers.obstacles import BarrierValue, ObstacleFamily
from rta.barriers.relative import row_dot, unit_direction

__all__ = ["EXIT_GAIN_PER_S", "SPEED_EPS_MPS", "cone_value", "range_rate_value", "CollisionCone"]

SPEED_EPS_MPS = 0.1
#: Inside a collision sphere, the opening range rate asked for per metre of depth (1/s).
EXIT_GAIN_PER_S = 0.5


def cone_value(
    p: np.ndarray, v: np.ndarray, r: np.ndarray | float, horizontal: np.ndarray | None = None
) -> BarrierValue:
    """Collision-cone barrier and its gradients for each row of ``p`` and ``v``.

    Parameters
    ----------
    p : numpy.ndarray, shape (K, k)
        Object positions relative to the aircraft (m), ``k`` = 3 or 2.
    v : numpy.ndarray, shape (K, k)
        Object velocities relative to the aircraft (m/s).
    r : numpy.ndarray, shape (K,), or float
        Collision radii (m).
    horizontal : numpy.ndarray, shape (K,), bool, optional
        Rows in the cylinder geometry (down components zero).

    Returns
    -------
    h : numpy.ndarray, shape (K,)
        ``p.v + |v|_eps s`` (m^2/s), or :func:`range_rate_value` (m/s) where inside.
    dh_dp, dh_dv : numpy.ndarray, shape (K, k)
        Gradients of ``h`` in ``p`` (per m) and in ``v`` (per m/s).
    inside : numpy.ndarray, shape (K,), bool
        ``|p| <= r``: the range-rate row of :func:`range_rate_value` was used.
    """
    clearance_sq = row_dot(p, p) - r * r
    inside = clearance_sq <= (1e-9 * np.maximum(r, 1.0)) ** 2
    s = np.sqrt(np.where(inside, 1.0, clearance_sq))
    speed_sq = row_dot(v, v)
    eps_sq = SPEED_EPS_MPS**2
    root = np.sqrt(speed_sq + eps_sq)
    speed = speed_sq / root
    h = row_dot(p, v) + speed * s
    dh_dp = v + (speed / s)[:, None] * p
    # d(speed)/dv = v (|v|^2 + 2 eps^2) / root^3
    dh_dv = p + (s * (speed_sq + 2.0 * eps_sq) / root**3)[:, None] * v
    if inside.any():
        flat = None if horizontal is None else horizontal[inside]
        radius = np.broadcast_to(r, inside.shape)[inside]
        h[inside], dh_dp[inside], dh_dv[inside] = range_rate_value(
            p[inside], v[inside], radius, flat
        )
    return h, dh_dp, dh_dv, inside


def range_rate_value(
    p: np.ndarray, v: np.ndarray, r: np.ndarray, horizontal: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``p.v / |p| + k (|p| - r)`` (m/s) per row and its gradients; used inside an object.

    ``r`` (K,) are the collision radii (m) and ``k`` is :data:`EXIT_GAIN_PER_S`.
    """
    unit, distance = unit_direction(p, horizontal)
    rate = row_dot(unit, v)
    h = rate + EXIT_GAIN_PER_S * (distance - r)
    dh_dp = (v - rate[:, None] * unit) / distance[:, None] + EXIT_GAIN_PER_S * unit
    return h, dh_dp, unit


class CollisionCone(ObstacleFamily):
    """Naive C3BF: 3-D for spheres, the horizontal cone for cylinders below their top.

    The objects' collision radii already include the aircraft's radius and the margin.
    """

    family = "c3bf"

    def value(
        self, p: np.ndarray, v: np.ndarray, r: np.ndarray, horizontal: np.ndarray
    ) -> BarrierValue:
        """:func:`cone_value`."""
        return cone_value(p, v, r, horizontal)
