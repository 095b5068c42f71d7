"""Relative motion between the aircraft and a set of objects, evaluated for all at once.

Per object ``p = p_obs - p_uav`` and ``v = v_obs - v_uav`` (the object does not
accelerate), so ``p' = v`` and ``v' = -v_uav'``. With the aircraft's acceleration
``v_uav' = a0 + B u`` (``u = [A_T, P, Q]``) or ``v_uav' = M w`` (``w = [A_T, Q, R]``)
any barrier ``h(p, v)`` has

    L_f h = dh/dp . v - dh/dv . a0      L_g h = -dh/dv . B
    kinematic:  L_f h = dh/dp . v       L_g h = -dh/dv . M

Vertical cylinders (towers, pillars) stand from the ground up to ``top_m`` (metres
above the origin). Below its top the object is the infinite vertical cylinder:
``p`` and ``v`` are projected onto the north-east plane by setting their down
components to zero, so the barrier families' formulas (dot products and norms)
become their 2-D forms and every gradient has a zero down component: climbing or
descending does not help, only turning or changing horizontal speed does. Above
its top the object is the hemispherical cap of radius ``r`` on the top's centre, so
the barrier is the 3-D one against that point; this covers the top disc and lets an
aircraft that is already higher than the tower pass over it. A cylinder's top does
not move vertically: only the horizontal part of its velocity counts.
"""

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from rta.barriers.base import AircraftKinematics

__all__ = [
    "ObjectState",
    "ObjectSet",
    "RelativeMotion",
    "relative_motion",
    "row_dot",
    "unit_direction",
]

_MIN_RANGE_M = 1e-3
_ONES = {2: np.ones(2), 3: np.ones(3)}


@dataclass(frozen=True, slots=True)
class ObjectState:
    """An object to avoid, as the filter sees it at one instant.

    Attributes
    ----------
    name : str
        For logs (``"icao-A1B2C3"``, ``"obstacle-0"``).
    position_ned_m : numpy.ndarray, shape (3,)
        Centre (sphere) or a point on the axis (cylinder; its ``d`` is ignored).
    velocity_ned_mps : numpy.ndarray, shape (3,)
        Constant velocity; zero for static obstacles.
    radius_m : float
        Collision radius ``r = r_obs + r_uav + d_s`` (m).
    kind : {"sphere", "cylinder"}
        Geometry of the object.
    top_m : float
        Cylinder top, metres above the origin (unused for spheres).
    """

    name: str
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    radius_m: float
    kind: Literal["sphere", "cylinder"] = "sphere"
    top_m: float = float("inf")


@dataclass(frozen=True)
class ObjectSet:
    """Objects to avoid as arrays, one row per object (what the filter evaluates).

    Attributes
    ----------
    names : tuple of str
        As :attr:`ObjectState.name`.
    position_ned_m, velocity_ned_mps : numpy.ndarray, shape (K, 3)
    radius_m : numpy.ndarray, shape (K,)
        Collision radii (m).
    cylinder : numpy.ndarray, shape (K,), bool
        Vertical cylinders (the rest are spheres).
    top_m : numpy.ndarray, shape (K,)
        Cylinder tops, metres above the origin (``inf`` for spheres).
    """

    names: tuple[str, ...]
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    radius_m: np.ndarray
    cylinder: np.ndarray
    top_m: np.ndarray

    @classmethod
    def of(cls, objects: list[ObjectState]) -> "ObjectSet":
        """Stack single objects."""
        if not objects:
            return cls.spheres((), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
        return cls(
            tuple(o.name for o in objects),
            np.array([o.position_ned_m for o in objects], dtype=float).reshape(-1, 3),
            np.array([o.velocity_ned_mps for o in objects], dtype=float).reshape(-1, 3),
            np.array([o.radius_m for o in objects], dtype=float),
            np.array([o.kind == "cylinder" for o in objects]),
            np.array([o.top_m if o.kind == "cylinder" else np.inf for o in objects]),
        )

    @classmethod
    def spheres(
        cls,
        names: tuple[str, ...],
        position_ned_m: np.ndarray,
        velocity_ned_mps: np.ndarray,
        radius_m: np.ndarray,
    ) -> "ObjectSet":
        """Spheres only (ADS-B traffic)."""
        k = len(names)
        return cls(
            names, position_ned_m, velocity_ned_mps, radius_m, np.zeros(k, bool), np.full(k, np.inf)
        )

    @classmethod
    def concat(cls, sets: list["ObjectSet"]) -> "ObjectSet":
        """The objects of ``sets`` in order."""
        return cls(
            tuple(name for s in sets for name in s.names),
            np.concatenate([s.position_ned_m for s in sets]),
            np.concatenate([s.velocity_ned_mps for s in sets]),
            np.concatenate([s.radius_m for s in sets]),
            np.concatenate([s.cylinder for s in sets]),
            np.concatenate([s.top_m for s in sets]),
        )

    def __len__(self) -> int:
        return len(self.names)

    def take(self, index: np.ndarray) -> "ObjectSet":
        """The objects at the integer positions ``index``, in that order."""
        return ObjectSet(
            tuple(self.names[i] for i in index),
            self.position_ned_m[index],
            self.velocity_ned_mps[index],
            self.radius_m[index],
            self.cylinder[index],
            self.top_m[index],
        )


class RelativeMotion(NamedTuple):
    """``p``, ``v`` per object and the input maps of ``v'`` shared by all of them.

    Attributes
    ----------
    p, v : numpy.ndarray, shape (K, 3)
        Relative position (m) and velocity (m/s); down components zero where
        ``horizontal``.
    horizontal : numpy.ndarray, shape (K,), bool
        The object is a cylinder seen from below its top (the 2-D geometry).
    dv_drift : numpy.ndarray, shape (3,)
        ``v'`` with zero input (m/s^2).
    dv_du : numpy.ndarray, shape (3, 3)
        ``dv'/du`` for ``u = [A_T, P, Q]``.
    dv_dw : numpy.ndarray, shape (3, 3)
        ``dv'/dw`` for ``w = [A_T, Q, R]``.
    """

    p: np.ndarray
    v: np.ndarray
    horizontal: np.ndarray
    dv_drift: np.ndarray
    dv_du: np.ndarray
    dv_dw: np.ndarray


def relative_motion(aircraft: AircraftKinematics, objects: ObjectSet) -> RelativeMotion:
    """Relative motion of every object (spheres in 3-D, cylinders as the module says)."""
    p = objects.position_ned_m - aircraft.position_ned_m
    v = objects.velocity_ned_mps - aircraft.velocity_ned_mps
    cylinder = horizontal = objects.cylinder
    if cylinder.any():
        horizontal = cylinder & (aircraft.altitude_m < objects.top_m)
        p[cylinder, 2] = -objects.top_m[cylinder] - aircraft.position_ned_m[2]
        v[cylinder, 2] = -aircraft.velocity_ned_mps[2]
        p[horizontal, 2] = 0.0
        v[horizontal, 2] = 0.0
    return RelativeMotion(
        p, v, horizontal, -aircraft.accel_drift_mps2, -aircraft.accel_input, -aircraft.accel_map
    )


def row_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product of each row of ``a`` with the same row of ``b``, shape (K,).

    As a matrix-vector product with ones: a third of ``np.einsum``'s time on (1000, 3).
    """
    return (a * b) @ _ONES[a.shape[1]]


def unit_direction(
    p: np.ndarray, horizontal: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors along the rows of ``p`` and their lengths (m), shapes (K, k) and (K,).

    A length below 1 mm is floored at 1 mm and its direction taken as the last axis
    (straight down in NED), or east for ``horizontal`` rows, whose down component
    must stay zero.
    """
    distance = np.sqrt(row_dot(p, p))
    degenerate = distance < _MIN_RANGE_M
    if degenerate.any():
        rows = np.flatnonzero(degenerate)
        axis = np.full(len(rows), p.shape[1] - 1)
        if horizontal is not None:
            axis[horizontal[rows]] = 1
        p = p.copy()
        p[rows] = 0.0
        p[rows, axis] = _MIN_RANGE_M
        distance = np.where(degenerate, _MIN_RANGE_M, distance)
    return p / distance[:, None], distance
