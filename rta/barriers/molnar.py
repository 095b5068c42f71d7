"""Baseline CBF of Molnar et al. 2024, as the seed authors implemented it.

``h = |p| - r + T (p.v) / |p|``: the range, corrected by ``T`` seconds of the range
rate, must stay above ``r``. ``T`` is ``rta.molnar_lookahead_s`` (10 s). The same
geometries as the collision cone apply (3-D for spheres, horizontal for cylinders);
the filter backsteps it with ``mu_e = rta.molnar_mu`` like the C3BF.

Singular point: at ``p = 0`` the range is floored at 1 mm and the direction taken
as straight down (east in the cylinder geometry). The formula is defined inside
the collision sphere, where it is negative; such rows are flagged ``violated``.
"""

import numpy as np

from rta.barriers.obstacles import BarrierValue, ObstacleFamily
from rta.barriers.relative import row_dot, unit_direction

__all__ = ["closing_value", "MolnarBarrier"]


def closing_value(
    p: np.ndarray,
    v: np.ndarray,
    r: np.ndarray | float,
    lookahead_s: float,
    horizontal: np.ndarray | None = None,
) -> BarrierValue:
    """Molnar's barrier (m) per row and its gradients in ``p`` (per m) and ``v`` (s).

    Shapes and the returned ``h, dh_dp, dh_dv, inside`` as in
    :func:`rta.barriers.c3bf.cone_value`.
    """
    unit, distance = unit_direction(p, horizontal)
    rate = row_dot(unit, v)
    h = distance - r + lookahead_s * rate
    dh_dp = unit + lookahead_s * (v - rate[:, None] * unit) / distance[:, None]
    dh_dv = lookahead_s * unit
    return h, dh_dp, dh_dv, distance <= r


class MolnarBarrier(ObstacleFamily):
    """Molnar et al.'s range-plus-range-rate barrier, ``T = lookahead_s`` seconds."""

    family = "molnar"

    def __init__(self, lookahead_s: float) -> None:
        self.lookahead_s = lookahead_s

    def value(
        self, p: np.ndarray, v: np.ndarray, r: np.ndarray, horizontal: np.ndarray
    ) -> BarrierValue:
        """:func:`closing_value` with this barrier's look-ahead."""
        return closing_value(p, v, r, self.lookahead_s, horizontal)
