"""Baseline CBF of Molnar et al. 2024, as the seed authors implemented it.

``h = |p| - r + T (p.v) / |p|``: the range, corrected by ``T`` seconds of the range
rate, must stay above ``r``. ``T`` is ``rta.molnar_lookahead_s`` (10 s). The same
geometries as the collision cone apply (3-D for spheres, horizontal for cylinders);
the filter backsteps it with ``mu_e = rta.molnar_mu`` like the C3BF.

Singular point: at ``p = 0`` the range is floored at 1 mm and the direction taken
as straight down. The formula is defined inside the collision sphere, where it is
negative; such rows are flagged ``violated``.
"""

import math

import numpy as np

from rta.barriers.c3bf import CollisionCone
from rta.barriers.relative import ObjectState

__all__ = ["closing_value", "MolnarBarrier"]

_MIN_RANGE_M = 1e-3


def closing_value(
    p: np.ndarray, v: np.ndarray, r: float, lookahead_s: float
) -> tuple[float, np.ndarray, np.ndarray, bool]:
    """Molnar's barrier (m) and its gradients in ``p`` (per m) and ``v`` (s).

    Returns ``h, dh_dp, dh_dv, inside`` like :func:`rta.barriers.c3bf.cone_value`.
    """
    distance = math.sqrt(float(p @ p))
    if distance < _MIN_RANGE_M:
        p = np.zeros_like(p)
        p[-1] = _MIN_RANGE_M
        distance = _MIN_RANGE_M
    unit = p / distance
    rate = float(unit @ v)
    h = distance - r + lookahead_s * rate
    dh_dp = unit + lookahead_s * (v - rate * unit) / distance
    dh_dv = lookahead_s * unit
    return h, dh_dp, dh_dv, distance <= r


class MolnarBarrier(CollisionCone):
    """Molnar et al.'s range-plus-range-rate barrier against one object."""

    family = "molnar"

    def __init__(self, obj: ObjectState, lookahead_s: float) -> None:
        super().__init__(obj)
        self.lookahead_s = lookahead_s

    def value(
        self, p: np.ndarray, v: np.ndarray, r: float
    ) -> tuple[float, np.ndarray, np.ndarray, bool]:
        """Molnar's formula in place of the collision cone."""
        return closing_value(p, v, r, self.lookahead_s)
