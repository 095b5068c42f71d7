"""See exactly which QPs the filter hands to its solver, without changing the filter.

:func:`captured_problems` wraps :meth:`rta.filter.piqp_backend.PiqpSolver.solve` for
the duration of a ``with`` block, in this process only, and records a copy of every
:class:`~rta.filter.qp.QPProblem` it is given. The benchmarks then solve those very
problems with other solvers, and report the QP's real size (the filter leaves out
rows that cannot bind, so it is not simply ``nearby + 8``). Copies, because the
filter refills one set of arrays per size every step (``PiqpSolver.workspace``).
"""

from collections.abc import Iterator
from contextlib import contextmanager

from rta.filter.piqp_backend import PiqpSolver
from rta.filter.qp import QPProblem

__all__ = ["captured_problems"]


@contextmanager
def captured_problems() -> Iterator[list]:
    """Yield a list that fills with copies of the problems passed to any ``PiqpSolver.solve``."""
    seen: list = []
    original = PiqpSolver.solve

    def spy(self, problem):
        seen.append(QPProblem(*(array.copy() for array in problem)))
        return original(self, problem)

    PiqpSolver.solve = spy
    try:
        yield seen
    finally:
        PiqpSolver.solve = original
