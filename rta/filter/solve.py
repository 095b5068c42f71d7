"""One CBF-QP step: pass, solve, check, and a bounded fallback that is never silent.

Shared by the safety filter (inputs ``[A_T, P, Q]``) and the kinematic-level filter
(inputs ``[A_T, Q, R]``):

0. non-finite entries of the desired input are replaced by 0, and rows with
   non-finite numbers cannot be used: they are left out of the QP and the step
   is reported ``"fallback"`` and infeasible (a barrier could not be evaluated);
1. the desired input, clipped to the box, is kept exactly when it already
   satisfies every row (the seed's ``u_safe = 0`` branch, and no solve needed);
2. otherwise the QP of :mod:`rta.filter.qp` is solved over the rows that can
   bind: a row that holds for every input in the box (``L_f h + gamma h`` plus the
   smallest ``L_g h u`` over the box is non-negative) cannot change the solution
   and is left out, which keeps the QP as small as the situation;
3. the solution is checked; if the solver fails or its solution does not pass
   the checks, the solver is reset and the step falls back to alternating
   projections onto the rows and the box. That command is finite and inside the
   box; the step is reported as ``"fallback"`` and infeasible.
"""

from typing import NamedTuple

import numpy as np

from rta.barriers.base import RowBlock
from rta.filter.piqp_backend import PiqpSolver
from rta.filter.qp import QPProblem, clip_to_box, fill_qp
from rta.filter.solution import check_solution

__all__ = ["StackedGains", "StepSolution", "solve_cbf_qp"]

_FALLBACK_SWEEPS = 50
_BINDING_TOL = 1e-6


class StackedGains:
    """Class-K gain (1/s) of each row of a QP that stacks obstacle rows on fixed rows.

    Made once: ``gamma`` for as many obstacle rows as a QP can have, then one gain per
    fixed row (``tail``, e.g. the envelope's). :meth:`of` is a read-only view of its
    end, so a step allocates nothing for its gains.

    Parameters
    ----------
    gamma : float
        The obstacle rows' gain.
    max_obstacle_rows : int
        Most obstacle rows in one QP (``rta.max_barriers``).
    tail : numpy.ndarray, shape (k,)
        Gains of the fixed rows that follow the obstacle rows.
    """

    def __init__(self, gamma: float, max_obstacle_rows: int, tail: np.ndarray) -> None:
        self._max = max_obstacle_rows
        self._gains = np.concatenate([np.full(max_obstacle_rows, gamma), tail])
        self._gains.setflags(write=False)

    def of(self, obstacle_rows: int) -> np.ndarray:
        """Gains of a QP with ``obstacle_rows`` (at most ``max_obstacle_rows``) obstacle rows."""
        return self._gains[self._max - obstacle_rows :]


class StepSolution(NamedTuple):
    """The command of one step and how it was obtained.

    Attributes
    ----------
    u : numpy.ndarray, shape (3,)
        Finite command inside the box.
    slack : numpy.ndarray, shape (m,)
        Relaxation of each row (units of its ``h`` per second); zeros when feasible.
    infeasible : bool
        Not every row could hold.
    status : {"pass", "solved", "fallback"}
        Which branch produced ``u``.
    solve_time_s : float
        Time spent in PIQP (s), 0 for ``"pass"``.
    binding : numpy.ndarray, shape (m,), bool
        Rows that hold with equality at ``u`` (within a small tolerance) or are
        relaxed.
    intervened : bool
        ``u`` differs from the desired input clipped to the box.
    """

    u: np.ndarray
    slack: np.ndarray
    infeasible: bool
    status: str
    solve_time_s: float
    binding: np.ndarray
    intervened: bool


def solve_cbf_qp(
    solver: PiqpSolver,
    block: RowBlock,
    u_des: np.ndarray,
    u_min: np.ndarray,
    u_max: np.ndarray,
    weights: np.ndarray,
    slack_weight: float,
    gamma: float | np.ndarray,
) -> StepSolution:
    """Filter ``u_des`` through the rows of ``block`` (see the module docstring).

    ``gamma`` is the class-K gain (1/s), ``alpha(h) = gamma h``: one for every row, or
    one per row (shape (m,)).
    """
    m = len(block)
    u_des = np.asarray(u_des, dtype=float)
    replaced = not np.isfinite(u_des).all()
    if replaced:
        u_des = np.nan_to_num(u_des, nan=0.0, posinf=0.0, neginf=0.0)
    u_clipped = clip_to_box(u_des, u_min, u_max)
    usable = block.finite()
    if usable.all():
        step = _solve_finite(solver, block, u_clipped, u_min, u_max, weights, slack_weight, gamma)
        # a desired input with non-finite entries was changed, whatever the QP did
        return step._replace(intervened=True) if replaced else step
    if np.ndim(gamma):
        gamma = gamma[usable]
    step = _solve_finite(
        solver, block.subset(usable), u_clipped, u_min, u_max, weights, slack_weight, gamma
    )
    slack = np.full(m, np.inf)
    slack[usable] = step.slack
    binding = np.ones(m, dtype=bool)
    binding[usable] = step.binding
    return StepSolution(
        step.u, slack, True, "fallback", step.solve_time_s, binding, step.intervened or replaced
    )


def _solve_finite(
    solver: PiqpSolver,
    block: RowBlock,
    u_clipped: np.ndarray,
    u_min: np.ndarray,
    u_max: np.ndarray,
    weights: np.ndarray,
    slack_weight: float,
    gamma: float | np.ndarray,
) -> StepSolution:
    """Steps 1-3 of the module docstring, for rows that are all finite."""
    m = len(block)
    Lg = block.Lg
    margin = block.Lf + gamma * block.h
    if m == 0 or (margin + Lg @ u_clipped).min() >= 0.0:
        return StepSolution(
            u_clipped, np.zeros(m), False, "pass", 0.0, np.zeros(m, dtype=bool), False
        )
    # the smallest L_g h u over the box: each input at the bound that lowers the row
    worst = margin + np.minimum(Lg * u_min, Lg * u_max).sum(axis=1)
    can_bind = worst < 0.0
    binds = np.flatnonzero(can_bind)
    problem = solver.workspace(len(binds))
    fill_qp(
        problem,
        Lg[binds],
        -margin[binds],
        block.priority[binds],
        u_clipped,
        u_min,
        u_max,
        weights,
        slack_weight,
    )
    solution = solver.solve(problem)
    checked = check_solution(problem, solution.z)
    if checked is not None:
        u, slack_bound, infeasible, status = checked.u, checked.slack, checked.infeasible, "solved"
        row_values = checked.row_values
    else:
        solver.reset()
        u, slack_bound = _alternating_projections(problem, u_clipped)
        infeasible, status = True, "fallback"
        row_values = problem.G[:, :3] @ u - problem.lower
    slack = np.zeros(m)
    slack[can_bind] = slack_bound
    binding = np.zeros(m, dtype=bool)
    binding[can_bind] = row_values <= _BINDING_TOL
    intervened = bool((u != u_clipped).any())
    return StepSolution(u, slack, infeasible, status, solution.solve_time_s, binding, intervened)


def _alternating_projections(problem: QPProblem, u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project cyclically onto each violated scaled row and the box; finite by construction."""
    A = problem.G[:, :3]
    b = problem.lower
    lo, hi = problem.z_min[:3], problem.z_max[:3]
    norms = np.einsum("ij,ij->i", A, A)
    u = clip_to_box(np.nan_to_num(u0), lo, hi)
    for _ in range(_FALLBACK_SWEEPS):
        for i in range(len(b)):
            gap = b[i] - float(A[i] @ u)
            if gap > 0.0 and norms[i] > 0.0 and np.isfinite(gap):
                u = clip_to_box(u + A[i] * (gap / norms[i]), lo, hi)
    slack = np.maximum(b - A @ u, 0.0) * problem.scale
    return u, np.nan_to_num(slack, nan=np.inf)
