"""Check a QP solution before a command leaves: finiteness, bounds, residuals.

The solver's status flag is not trusted on its own (qpsolvers' ``Solution``): a
command is accepted only if it is finite, inside the input box and satisfies every
scaled barrier row with its slack. The slack then tells whether the barrier rows
could all hold (feasible) or were relaxed (infeasible).
"""

from dataclasses import dataclass

import numpy as np

from rta.filter.qp import QPProblem, clip_to_box

__all__ = ["CheckedSolution", "check_solution"]

BOUND_TOL = 1e-6
ROW_TOL = 1e-5
SLACK_TOL = 1e-3


@dataclass(frozen=True)
class CheckedSolution:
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
    """

    u: np.ndarray
    slack: np.ndarray
    infeasible: bool


def check_solution(problem: QPProblem, z: np.ndarray) -> CheckedSolution | None:
    """Verify ``z`` for ``problem``; ``None`` when it must not be used."""
    m = problem.num_rows
    if z.shape != (3 + m,) or not np.isfinite(z).all():
        return None
    lo, hi = problem.z_min[:3], problem.z_max[:3]
    u = z[:3]
    clipped = clip_to_box(u, lo, hi)
    if (np.abs(u - clipped) > BOUND_TOL * np.maximum(hi - lo, 1.0)).any():
        return None
    slack = np.maximum(z[3:], 0.0)
    if m and (problem.G[:, :3] @ clipped + slack - problem.lower).min() < -ROW_TOL:
        return None
    infeasible = bool(m and slack.max() > SLACK_TOL)
    return CheckedSolution(u=clipped, slack=slack * problem.scale, infeasible=infeasible)
