"""PIQP behind one small adapter: the only module that imports piqp.

A PIQP solver has fixed dimensions, while the number of rows that can bind changes
from step to step. The adapter keeps one solver per problem size, each set up once
on first use and afterwards only updated with what changed since its last solve:
the linear cost, the rows and their bounds every time, the Hessian and the input
box only when they differ (the Hessian holds the weights and the rows'
priorities; the box moves only for the kinematic filter's yaw-rate bound). So no
step pays for a setup after warm-up, and none for padding. It also keeps one set of
problem arrays per size (:meth:`PiqpSolver.workspace`), which the filter refills in
place (:func:`rta.filter.qp.fill_qp`), so a step allocates none of the QP's
matrices. PIQP takes no initial guess; ``result.x`` is a live view that the next
solve overwrites, so it is copied.

Interface: a QP of one row goes to PIQP's dense solver, every larger one to its
sparse solver. The rows are ``[L_g h_i / scale_i, e_i]`` (:mod:`rta.filter.qp`): three
dense columns and an identity, with a diagonal Hessian, which the sparse
factorisation keeps sparse while the dense one pays for the whole (3 + m)-square
matrix. Measured through this adapter, both kinds interleaved call by call (same
iterations; scripts/bench.py's captured filter QPs and random rows of this form): 2 rows
39 against 40 µs, 5 rows 57 against 63, 8 rows 63 against 74, 20 rows 113 against 175,
50 rows 229 against 686; with one row the dense solver is 2.5 µs faster. The sparse
solver gets matrices with a fixed pattern made once per size, the three input columns
kept even where an entry is 0, so every step only overwrites their values.

Settings: PIQP's own equilibration is off (``preconditioner_iter = 0``): the rows
arrive scaled (:mod:`rta.filter.qp`), and it cost 30 % of the solve time here for
the same solution to 1e-9.
"""

import time
from typing import NamedTuple

import numpy as np
import piqp
from scipy import sparse

from rta.filter.qp import QPProblem, empty_qp

__all__ = ["QPSolution", "PiqpSolver"]

_MAX_CACHED_SIZES = 128
#: Problems with at least this many rows go to PIQP's sparse solver (see the module docstring).
SPARSE_FROM_ROWS = 2


class QPSolution(NamedTuple):
    """What a solve returned, before any check (a named tuple: one per step).

    Attributes
    ----------
    z : numpy.ndarray, shape (n,)
        ``[u, s]``, a copy of PIQP's result.
    solved : bool
        PIQP reported ``PIQP_SOLVED``.
    status : str
        PIQP's status name.
    iterations : int
        Interior-point iterations.
    solve_time_s : float
        Wall time of update and solve (s).
    """

    z: np.ndarray
    solved: bool
    status: str
    iterations: int
    solve_time_s: float


class _SizedSolver:
    """One PIQP solver for problems of exactly ``m`` rows, and their workspace.

    PIQP is set up by the first solve, with whatever problem of this size it gets.
    """

    def __init__(self, m: int, max_iter: int) -> None:
        self.sparse = m >= SPARSE_FROM_ROWS
        self.solver = piqp.SparseSolver() if self.sparse else piqp.DenseSolver()
        self.solver.settings.max_iter = max_iter
        self.solver.settings.preconditioner_iter = 0
        self.workspace = empty_qp(m)
        self.set_up = False
        self.hessian_diagonal = self.box = b""
        if self.sparse:
            self._sparse_H = _diagonal_pattern(3 + m)
            self._sparse_G = _row_pattern(m)
            # the input columns of the sparse rows, as a view shaped like G[:, :3]
            self._sparse_inputs = self._sparse_G.data[: 3 * m].reshape((m, 3), order="F")

    def solve(self, problem: QPProblem) -> piqp.Status:
        """Set up on the first call; afterwards update what changed since the last solve.

        The Hessian is diagonal and the slacks' bounds are always ``[0, inf)``
        (:func:`rta.filter.qp.empty_qp`), so the diagonal and the input box say
        whether they changed; they are compared as bytes (exact, and a tenth of the
        cost of array comparisons; a ``-0.0`` for a ``0.0`` only costs an update).
        """
        diagonal = problem.H.diagonal()
        diagonal_bytes = diagonal.tobytes()
        box = problem.z_min[:3].tobytes() + problem.z_max[:3].tobytes()
        G = self._rows(problem)
        if not self.set_up:
            self.solver.setup(
                self._hessian(problem, diagonal),
                problem.c,
                None,
                None,
                G,
                problem.lower,
                np.full(problem.num_rows, np.inf),
                problem.z_min,
                problem.z_max,
            )
            self.set_up = True
        else:
            H = z_min = z_max = None
            if diagonal_bytes != self.hessian_diagonal:
                H = self._hessian(problem, diagonal)
            if box != self.box:
                z_min, z_max = problem.z_min, problem.z_max
            self.solver.update(P=H, c=problem.c, G=G, h_l=problem.lower, x_l=z_min, x_u=z_max)
        self.hessian_diagonal, self.box = diagonal_bytes, box
        return self.solver.solve()

    def _rows(self, problem: QPProblem) -> np.ndarray | sparse.csc_matrix:
        """``G`` as the solver takes it: the workspace's array, or the sparse pattern refilled."""
        if not self.sparse:
            return np.asfortranarray(problem.G)
        self._sparse_inputs[...] = problem.G[:, :3]
        return self._sparse_G

    def _hessian(self, problem: QPProblem, diagonal: np.ndarray) -> np.ndarray | sparse.csc_matrix:
        """``H`` in the solver's format."""
        if not self.sparse:
            return np.asfortranarray(problem.H)
        self._sparse_H.data[:] = diagonal
        return self._sparse_H


def _diagonal_pattern(n: int) -> sparse.csc_matrix:
    """An ``n``-square diagonal matrix in compressed columns, values to be written."""
    return sparse.csc_matrix((np.zeros(n), np.arange(n), np.arange(n + 1)), shape=(n, n))


def _row_pattern(m: int) -> sparse.csc_matrix:
    """The pattern of ``G = [L_g (m, 3) | I (m)]`` in compressed columns.

    The three input columns are stored whole (their zeros too), so the pattern is the
    same whatever the rows are and PIQP's update accepts it; the identity is written
    once.
    """
    starts = np.concatenate([np.arange(4) * m, 3 * m + np.arange(1, m + 1)])
    rows = np.concatenate([np.tile(np.arange(m), 3), np.arange(m)])
    values = np.zeros(4 * m)
    values[3 * m :] = 1.0
    return sparse.csc_matrix((values, rows, starts), shape=(m, 3 + m))


class PiqpSolver:
    """Solve :class:`~rta.filter.qp.QPProblem` instances with PIQP (dense for one row, else sparse).

    Parameters
    ----------
    max_iter : int
        Interior-point iteration cap per solve.
    """

    def __init__(self, max_iter: int = 100) -> None:
        self.max_iter = max_iter
        self._solvers: dict[int, _SizedSolver] = {}

    def workspace(self, m: int) -> QPProblem:
        """Reusable problem arrays for ``m`` rows, kept with the solver of that size.

        Fill them with :func:`rta.filter.qp.fill_qp` and pass them to :meth:`solve`:
        a step then allocates none of the QP's matrices. They are overwritten by the
        next fill of the same size, so nothing that outlives the step may keep them.
        """
        return self._sized(m).workspace

    def _sized(self, m: int) -> _SizedSolver:
        sized = self._solvers.get(m)
        if sized is None:
            if len(self._solvers) >= _MAX_CACHED_SIZES:
                self._solvers.clear()
            sized = self._solvers[m] = _SizedSolver(m, self.max_iter)
        return sized

    def solve(self, problem: QPProblem) -> QPSolution:
        """Solve one problem; never raises for numerical trouble, reports it instead."""
        start = time.perf_counter()
        sized = self._sized(problem.num_rows)
        status = sized.solve(problem)
        elapsed = time.perf_counter() - start
        result = sized.solver.result
        return QPSolution(
            z=np.array(result.x, dtype=float),
            solved=status == piqp.PIQP_SOLVED,
            status=status.name,
            iterations=int(result.info.iter),
            solve_time_s=elapsed,
        )

    def reset(self) -> None:
        """Forget every solver and workspace (after a failure, the next solve starts fresh)."""
        self._solvers.clear()
