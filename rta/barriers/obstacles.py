"""Obstacle barriers evaluated for every nearby object at once.

A barrier family (the collision cone, Molnar's) is a formula ``h(p, v)`` with its
gradients, vectorised over objects. :meth:`ObstacleFamily.evaluate` applies it to
the relative motion of a whole :class:`~rta.barriers.relative.ObjectSet` and gives
both rows per object: :meth:`ObstacleEvaluation.dynamic` in ``u = [A_T, P, Q]``
and :meth:`ObstacleEvaluation.kinematic` in ``w = [A_T, Q, R]`` through
``v' = M(x) w``, which the backstepping filters use to find a safe yaw rate
(formulas in :mod:`rta.barriers.relative`). One evaluation serves both, so the
relative motion and the barrier are computed once per step.

The objects come soonest in reach first (:func:`rta.filter.nearby.select_nearby`).
The first object's rows have priority 1 (the multiplier of their slack weight), the
others' :data:`LATER_OBJECT_PRIORITY`: when the rows cannot all hold, the object
soonest in reach is relaxed least. With equal priorities, two objects that ask for
opposite turns (towers on either side of the path, 250 m apart) had equal say: the
compromise flipped side at almost every step, and ``c3bf-backstep`` flew between
them into the first. With the soonest object first, the filter commits to clearing
it, then deals with the next. Feasible rows hold whatever their priority; a lower
one (0.01 was tried) lets a binding row give way by more than the infeasibility
threshold, and ``molnar`` then reported many more infeasible steps.
"""

import functools
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from rta.barriers.base import AircraftKinematics, RowBlock
from rta.barriers.relative import ObjectSet, RelativeMotion, relative_motion, row_dot

__all__ = [
    "BarrierValue",
    "LATER_OBJECT_PRIORITY",
    "ObstacleFamily",
    "ObstacleEvaluation",
    "imminence_priority",
]

#: ``h`` (K,), ``dh/dp`` (K, k), ``dh/dv`` (K, k) and ``inside`` (K,) of a family's formula.
BarrierValue = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
#: Priority of every object's rows but the first's (module docstring).
LATER_OBJECT_PRIORITY = 0.1


@functools.cache
def imminence_priority(count: int) -> np.ndarray:
    """Row priorities of ``count`` objects ordered soonest in reach first, shape (count,).

    Read-only and made once per count (at most ``rta.max_barriers`` of them): both row
    blocks of every step take one.
    """
    priority = np.full(count, LATER_OBJECT_PRIORITY)
    priority[:1] = 1.0
    priority.setflags(write=False)
    return priority


class ObstacleEvaluation(NamedTuple):
    """One family's barrier on each object of a set, at one aircraft state.

    Attributes
    ----------
    names : tuple of str
        ``"<family>:<object>"`` per object.
    h : numpy.ndarray, shape (K,)
        Barrier values.
    dh_dp, dh_dv : numpy.ndarray, shape (K, 3)
        Gradients in the relative position and velocity.
    inside : numpy.ndarray, shape (K,), bool
        The aircraft is inside the object's collision sphere (rows flagged violated).
    motion : RelativeMotion
        The relative motion the barrier was evaluated on.
    """

    names: tuple[str, ...]
    h: np.ndarray
    dh_dp: np.ndarray
    dh_dv: np.ndarray
    inside: np.ndarray
    motion: RelativeMotion

    def dynamic(self) -> RowBlock:
        """Rows in ``u = [A_T, P, Q]``: ``L_f h = dh/dp.v - dh/dv.a0``, ``L_g h = -dh/dv B``."""
        m = self.motion
        return RowBlock(
            self.names,
            self.h,
            row_dot(self.dh_dp, m.v) + self.dh_dv @ m.dv_drift,
            self.dh_dv @ m.dv_du,
            imminence_priority(len(self.h)),
            self.inside,
        )

    def kinematic(self) -> RowBlock:
        """Rows in ``w = [A_T, Q, R]``: ``L_f h = dh/dp.v``, ``L_g h = -dh/dv M``."""
        m = self.motion
        return RowBlock(
            self.names,
            self.h,
            row_dot(self.dh_dp, m.v),
            self.dh_dv @ m.dv_dw,
            imminence_priority(len(self.h)),
            self.inside,
        )


class ObstacleFamily(ABC):
    """A barrier ``h(p, v)`` against objects, named for logs."""

    family: str

    @abstractmethod
    def value(
        self, p: np.ndarray, v: np.ndarray, r: np.ndarray, horizontal: np.ndarray
    ) -> BarrierValue:
        """The formula and its gradients for each row of ``p`` (m) and ``v`` (m/s).

        ``r`` (m) is each object's collision radius; ``horizontal`` marks rows in
        the 2-D cylinder geometry, whose down components are zero.
        """

    def evaluate(self, aircraft: AircraftKinematics, objects: ObjectSet) -> ObstacleEvaluation:
        """The barrier on every object of ``objects``, given soonest in reach first."""
        motion = relative_motion(aircraft, objects)
        h, dh_dp, dh_dv, inside = self.value(
            motion.p, motion.v, objects.radius_m, motion.horizontal
        )
        prefix = f"{self.family}:"
        return ObstacleEvaluation(
            tuple(prefix + name for name in objects.names), h, dh_dp, dh_dv, inside, motion
        )
