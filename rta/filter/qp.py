"""The CBF-QP of DESIGN.md section 5, built as plain arrays that tests can inspect.

    min (u - u_des)^T W (u - u_des) + rho |s|^2
    s.t. L_f h_i + L_g h_i u + gamma h_i + s_i >= 0,  u_min <= u <= u_max,  s >= 0

The decision vector is ``z = [u (3), s (m)]``. Each barrier row is divided by a
positive scale before it enters the QP, which leaves its feasible set unchanged
but makes rows of very different units (m^2/s for the cone, rad for the bank
limit) comparable, so ``rho`` means the same for all of them and the slack stays
bounded: the scale is ``max(|L_g h|, |b| / S)`` with ``b = -(L_f h + gamma h)`` and
``S`` the diagonal of the input box, so a row that no input in the box can
satisfy still has a slack of the order of the box, not of ``b``.

:func:`closed_form` is the seed paper's explicit solution for one barrier without
active bounds (eq. CBF-QP); the filter uses it nowhere but tests check PIQP
against it.
"""

import math
from typing import NamedTuple

import numpy as np

from rta.barriers.base import BarrierRow, RowBlock

__all__ = [
    "QPProblem",
    "build_qp",
    "empty_qp",
    "fill_qp",
    "clip_to_box",
    "row_residuals",
    "closed_form",
]

_TINY_SCALE = 1e-12


class QPProblem(NamedTuple):
    """``min 1/2 z'Hz + c'z  s.t.  G z >= lower,  z_min <= z <= z_max``.

    Attributes
    ----------
    H : numpy.ndarray, shape (n, n)
        Hessian, ``2 diag(W, rho p_1, ..., rho p_m)`` with ``n = 3 + m`` and ``p_i``
        the rows' priorities.
    c : numpy.ndarray, shape (n,)
        Linear cost, ``[-2 W u_des, 0]``.
    G : numpy.ndarray, shape (m, n)
        Scaled rows ``[L_g h_i / scale_i, e_i]``.
    lower : numpy.ndarray, shape (m,)
        ``-(L_f h_i + gamma h_i) / scale_i``.
    z_min, z_max : numpy.ndarray, shape (n,)
        Input box, then ``[0, inf)`` for each slack.
    scale : numpy.ndarray, shape (m,)
        The positive row scales (for reporting slacks in row units).
    """

    H: np.ndarray
    c: np.ndarray
    G: np.ndarray
    lower: np.ndarray
    z_min: np.ndarray
    z_max: np.ndarray
    scale: np.ndarray

    @property
    def num_rows(self) -> int:
        """Number of barrier rows ``m``."""
        return self.G.shape[0]


def build_qp(
    block: RowBlock,
    u_des: np.ndarray,
    u_min: np.ndarray,
    u_max: np.ndarray,
    weights: np.ndarray,
    slack_weight: float,
    gamma: float | np.ndarray,
) -> QPProblem:
    """Assemble the CBF-QP for the given rows (see the module docstring).

    Parameters
    ----------
    block : RowBlock
        One row per active barrier, inputs in the same order as ``u_des``.
    u_des : numpy.ndarray, shape (3,)
        Desired input.
    u_min, u_max : numpy.ndarray, shape (3,)
        Input box.
    weights : numpy.ndarray, shape (3,)
        Diagonal of ``W``.
    slack_weight : float
        ``rho``, multiplied by each row's priority.
    gamma : float or numpy.ndarray, shape (m,)
        Class-K gain, ``alpha(h) = gamma h`` (1/s), for every row or per row.
    """
    problem = empty_qp(len(block))
    fill_qp(
        problem,
        block.Lg,
        -(block.Lf + gamma * block.h),
        block.priority,
        u_des,
        u_min,
        u_max,
        weights,
        slack_weight,
    )
    return problem


def empty_qp(m: int) -> QPProblem:
    """The arrays of a QP with ``m`` rows, with the parts that never change filled in.

    The slack block of ``G`` (the identity) and the slacks' bounds ``[0, inf)`` are
    the same for every QP of this size; :func:`fill_qp` writes the rest, so a solver
    can keep one problem per size and refill it every step instead of allocating.
    """
    n = 3 + m
    G = np.zeros((m, n), order="F")  # as PIQP's dense interface takes it
    G[:, 3:].flat[:: m + 1] = 1.0
    z_max = np.empty(n)
    z_max[3:] = np.inf
    return QPProblem(np.zeros((n, n)), np.zeros(n), G, np.empty(m), np.zeros(n), z_max, np.empty(m))


def fill_qp(
    problem: QPProblem,
    Lg: np.ndarray,
    b: np.ndarray,
    priority: np.ndarray,
    u_des: np.ndarray,
    u_min: np.ndarray,
    u_max: np.ndarray,
    weights: np.ndarray,
    slack_weight: float,
) -> None:
    """Write the rows ``Lg u >= b`` (shapes (m, 3) and (m,)) and the cost into ``problem``.

    ``problem`` comes from :func:`empty_qp` with the same ``m``; ``b`` is
    ``-(L_f h + gamma h)``. Everything that depends on the step is overwritten:
    the scaled rows, their bounds and scales, the cost and the input box.
    """
    box = math.dist(u_max.tolist(), u_min.tolist())
    scale = problem.scale
    np.sqrt((Lg * Lg).sum(axis=1), out=scale)
    np.maximum(scale, np.abs(b) * (1.0 / box), out=scale)
    np.maximum(scale, _TINY_SCALE, out=scale)
    n = 3 + len(b)
    diagonal = problem.H.reshape(-1)[:: n + 1]  # a view of H's diagonal
    diagonal[0:3] = 2.0 * weights
    np.multiply(priority, 2.0 * slack_weight, out=diagonal[3:])
    np.divide(Lg, scale[:, None], out=problem.G[:, 0:3])
    np.divide(b, scale, out=problem.lower)
    np.multiply(weights, -2.0 * u_des, out=problem.c[0:3])
    problem.z_min[0:3] = u_min
    problem.z_max[0:3] = u_max


def clip_to_box(u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``u`` clipped to ``[lo, hi]`` elementwise (``np.clip`` without its dispatch cost)."""
    return np.minimum(np.maximum(u, lo), hi)


def row_residuals(block: RowBlock, u: np.ndarray, gamma: float | np.ndarray) -> np.ndarray:
    """``L_f h + L_g h u + gamma h`` for each row (units of each ``h`` per second).

    ``gamma`` (1/s): one for every row, or one per row (shape (m,)).
    """
    return block.Lf + block.Lg @ u + gamma * block.h


def closed_form(
    row: BarrierRow, u_des: np.ndarray, weights: np.ndarray, gamma: float
) -> np.ndarray:
    """Seed paper eq. CBF-QP: the single-barrier solution without input bounds.

    ``u = u_des`` when ``psi = L_f h + L_g h u_des + gamma h >= 0``; otherwise
    ``u = u_des - W^-1 L_g h^T psi / (L_g h W^-1 L_g h^T)`` (the seed's form is
    ``W = I``).
    """
    psi = row.Lf_h + float(row.Lg_h @ u_des) + gamma * row.h
    if psi >= 0.0:
        return np.array(u_des, dtype=float)
    w_inv_lg = row.Lg_h / weights
    denominator = float(row.Lg_h @ w_inv_lg)
    if not denominator > 0.0 or not math.isfinite(denominator):
        return np.array(u_des, dtype=float)
    return u_des - w_inv_lg * (psi / denominator)
