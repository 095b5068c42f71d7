"""PIQP's dense solver behind one small adapter: the only module that imports piqp.

A PIQP solver has fixed dimensions, while the number of active barriers changes
from step to step. The adapter keeps one solver per capacity (1, 2, 4, ... rows),
each set up once on first use and afterwards only updated (the Hessian only when
it changed, which is rare: it holds the weights): a step with ``m`` rows
uses the smallest capacity ``>= m`` and pads the rest with rows ``0 >= -1`` whose
slacks stay at zero. So the cost follows the number of nearby objects, and no step
pays for a setup after warm-up. PIQP takes no initial guess; ``result.x`` is a live
view that the next solve overwrites, so it is copied.
"""

import time
from dataclasses import dataclass

import numpy as np
import piqp

from rta.filter.qp import QPProblem

__all__ = ["QPSolution", "PiqpDense"]


@dataclass(frozen=True)
class QPSolution:
    """What a solve returned, before any check.

    Attributes
    ----------
    z : numpy.ndarray, shape (n,)
        ``[u, s]``, a copy of PIQP's result (unpadded).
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


class _Bucket:
    """One PIQP dense solver for problems with up to ``capacity`` rows."""

    def __init__(self, capacity: int, max_iter: int) -> None:
        self.capacity = capacity
        n = 3 + capacity
        self.H = np.zeros((n, n), order="F")
        self.c = np.zeros(n)
        self.G = np.zeros((capacity, n), order="F")
        self.lower = np.full(capacity, -1.0)
        self.upper = np.full(capacity, np.inf)
        self.z_min = np.zeros(n)
        self.z_max = np.full(n, np.inf)
        self.solver = piqp.DenseSolver()
        self.solver.settings.max_iter = max_iter
        # rows arrive scaled (rta.filter.qp), so PIQP's own equilibration only costs
        # time: measured 30 % fewer microseconds and iterations, same solution to 1e-9
        self.solver.settings.preconditioner_iter = 0
        self.ready = False
        self._hessian_changed = True

    def load(self, problem: QPProblem) -> None:
        m = problem.num_rows
        diagonal = np.diagonal(self.H).copy()
        diagonal[: 3 + m] = np.diagonal(problem.H)
        diagonal[3 + m :] = problem.H[3, 3] if m else 1.0
        if self._hessian_changed or not np.array_equal(diagonal, np.diagonal(self.H)):
            self._hessian_changed = True
            self.H[:] = np.diag(diagonal)
        self.c[:] = 0.0
        self.c[: 3 + m] = problem.c
        self.G[:] = 0.0
        self.G[:m, : 3 + m] = problem.G
        self.lower[:] = -1.0
        self.lower[:m] = problem.lower
        self.z_min[:3] = problem.z_min[:3]
        self.z_max[:3] = problem.z_max[:3]

    def solve(self) -> piqp.Status:
        if self.ready:
            hessian = self.H if self._hessian_changed else None
            self.solver.update(
                P=hessian, c=self.c, G=self.G, h_l=self.lower, x_l=self.z_min, x_u=self.z_max
            )
            self._hessian_changed = False
        else:
            self.solver.setup(
                self.H, self.c, None, None, self.G, self.lower, self.upper, self.z_min, self.z_max
            )
            self.ready = True
            self._hessian_changed = False
        return self.solver.solve()


class PiqpDense:
    """Solve :class:`~rta.filter.qp.QPProblem` instances with PIQP's dense interface.

    Parameters
    ----------
    max_iter : int
        Interior-point iteration cap per solve.
    """

    def __init__(self, max_iter: int = 100) -> None:
        self.max_iter = max_iter
        self._buckets: dict[int, _Bucket] = {}

    def solve(self, problem: QPProblem) -> QPSolution:
        """Solve one problem; never raises for numerical trouble, reports it instead."""
        m = problem.num_rows
        capacity = 1 << max(m - 1, 0).bit_length()
        bucket = self._buckets.get(capacity)
        if bucket is None:
            bucket = self._buckets[capacity] = _Bucket(capacity, self.max_iter)
        start = time.perf_counter()
        bucket.load(problem)
        status = bucket.solve()
        elapsed = time.perf_counter() - start
        result = bucket.solver.result
        z = np.array(result.x[: 3 + m], dtype=float)
        return QPSolution(
            z=z,
            solved=status == piqp.PIQP_SOLVED,
            status=status.name,
            iterations=int(result.info.iter),
            solve_time_s=elapsed,
        )

    def reset(self) -> None:
        """Forget every set-up solver (after a failure, the next solve starts fresh)."""
        self._buckets.clear()
