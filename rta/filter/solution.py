"""Check a QP solution before a command leaves: finiteness, bounds, residuals.

The solver's status flag is not trusted on its own (qpsolvers' ``Solution``): a
command is accepted only if it is finite, inside the input box and satisfies every
scaled barrier row with its slack. The slack then tells whether the barrier rows
could all hold (feasible) or were relaxed (infeasible).
"""

from typing import NamedTuple

import numpy as np

from rta.filter.qp import QPProblem, clip_to_box

__all__ = ["CheckedSolution", "check_solution"]

BOUND_TOL = 1e-6
ROW_TOL = 1e-5
SLACK_TOL = 1e-3


class CheckedSolution(NamedTuple):
    """A verified QP solution.

    Attributes
    ----------
    u : numpy.ndarray, shape (3,)
        Input, clipped onto the box (it was within :data:`BOUND_TOL` of it).
    slack : numpy.ndarray, shape (m,)
        Slack per row in the row's own units (``h`` per second).
    infeasible : bool
        Some slack exceeds :data:`SLACK_TOL` (in scaled units, i.e. about 1e-3 of
        an input unit): not every barrier row could hold inside the input box.
        Smaller slacks are the finite slack weight's give on binding rows, not
        infeasibility.
    row_values : numpy.ndarray, shape (m,)
        ``G_u u - lower`` per scaled row at ``u``, without the slack: zero or negative
        where a row binds or is relaxed.
    """

    u: np.ndarray
    slack: np.ndarray
    infeasible: bool
    row_values: np.ndarray


def check_solution(problem: QPProblem, z: np.ndarray) -> CheckedSolution | None:
    """Verify ``z`` for ``problem``; ``None`` when it must not be used."""
    m = problem.num_rows
    if z.shape != (3 + m,) or not np.isfinite(z).all():
        return None
    lo, hi = problem.z_min[:3], problem.z_max[:3]
    u = z[:3]
    # three entries: plain floats cost less than four array operations
    for value, low, high in zip(u.tolist(), lo.tolist(), hi.tolist(), strict=True):
        tolerance = BOUND_TOL * max(high - low, 1.0)
        if value < low - tolerance or value > high + tolerance:
            return None
    clipped = clip_to_box(u, lo, hi)
    slack = np.maximum(z[3:], 0.0)
    row_values = problem.G[:, :3] @ clipped - problem.lower
    if m and (row_values + slack).min() < -ROW_TOL:
        return None
    infeasible = bool(m and slack.max() > SLACK_TOL)
    return CheckedSolution(clipped, slack * problem.scale, infeasible, row_values)
