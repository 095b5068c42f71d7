"""Measurement 1b: the same CBF-QPs solved by PIQP (as the filter uses it) and by others.

The problems are exactly the filter's: the QPs a ``c3bf`` step hands to PIQP with 1, 5
and 20 objects nearby (the envelope rows that can bind included; the single object is
head-on, so input bounds bind), and a one-row problem (a crossing intruder's barrier,
fixable inside the box) on which the seed paper's closed form
(:func:`rta.filter.qp.closed_form`) applies. Every solver gets the same ``H, c, G``,
row bounds and box, in its own input format; what each timed call contains is in
:data:`SOLVER_NOTES`. Optional solvers that are not installed are skipped and named
in the report. Agreement is the largest difference to PIQP's solution.

Timing: every solver runs :data:`BLOCK` consecutive solves per round, the solvers
rotated each round (:func:`bench.stats.round_robin`), as the filter calls PIQP once
per step with only its own work in between. Alternating solver by solver, call by
call, puts a cvxpy call (a millisecond of Python touching megabytes) before every
other solver's call and measures the caches it leaves cold: PIQP's median on the
same QP then more than doubles, against what the filter's own timing of the solve
shows in a real step (section 1). Those call-by-call medians are kept as
``cold_median_us`` and reported next to the tables.
"""

import importlib.util
import math
import warnings
from collections.abc import Callable

import numpy as np

from bench.capture import captured_problems
from bench.scenario import STATE, U_DES, YAW_RATE_DES, bench_mission, mild_threat, snapshot
from bench.stats import ratio, round_robin, summarize
from rta.barriers.base import RowBlock
from rta.filter.nearby import TrafficSnapshot
from rta.filter.piqp_backend import PiqpSolver
from rta.filter.qp import QPProblem, build_qp, closed_form, row_residuals
from rta.filter.safety_filter import SafetyFilter

__all__ = ["BLOCK", "SOLVER_NOTES", "OPTIONAL", "problems", "measure_solvers"]

_DT_S = 0.02
#: Consecutive solves of one solver per round.
BLOCK = 25

#: What one timed call of each solver contains.
SOLVER_NOTES = {
    "closed_form": "seed paper eq. CBF-QP, one row, no bounds (the floor)",
    "piqp": "PiqpSolver.solve as the filter uses it: the solver of this exact size (dense "
    "for one row, sparse for more), set up once, updated with what changed (c, G, h_l), "
    "solve, copy x",
    "piqp_dense": "piqp.DenseSolver (DESIGN.md's interface) set up once; update(P, c, G, h_l, "
    "x_l, x_u) + solve: for one row what the adapter costs on top, for more rows what "
    "the sparse solver gains",
    "quadprog": "stack G and the box into C, quadprog.solve_qp (dense Goldfarb-Idnani)",
    "osqp": "set up once; update(q, l, u) + solve, warm start off, eps 1e-6, polish",
    "clarabel": "sparse matrices built once; DefaultSolver(...) + solve each call",
    "qpsolvers_piqp": "qpsolvers.solve_qp(..., solver='piqp'): a new PIQP set-up per call",
    "cvxpy": "DPP problem with parameters built once; set parameters + solve "
    "(cvxpy's default QP solver)",
}
#: Optional solvers: distribution name to import name.
OPTIONAL = {
    "quadprog": "quadprog",
    "osqp": "osqp",
    "clarabel": "clarabel",
    "qpsolvers_piqp": "qpsolvers",
    "cvxpy": "cvxpy",
}


def problems() -> dict[str, tuple[str, QPProblem, object]]:
    """The benchmark QPs by key: a label, the problem, its single obstacle row (or None).

    Each is the very problem a ``c3bf`` filter step hands to PIQP (captured, see
    :mod:`bench.capture`); for the single crossing intruder, if the filter's QP has
    more than the obstacle row, the one-row QP is built with
    :func:`rta.filter.qp.build_qp` so that the closed form applies to it.
    """
    out: dict[str, tuple[str, QPProblem, object]] = {}
    position, velocity = mild_threat()
    crossing = TrafficSnapshot(np.array([0xC0FFEE]), position[None, :], velocity[None, :])
    filt = SafetyFilter.from_mission(bench_mission("c3bf"))
    s = filt.settings
    with captured_problems() as seen:
        result = filt.step(_DT_S, STATE, U_DES, YAW_RATE_DES, crossing)
    single = result.rows[0]
    psi = float(row_residuals(RowBlock.from_rows([single]), U_DES, s.gamma)[0])
    u = closed_form(single, U_DES, s.weights, s.gamma)
    if psi >= 0.0 or np.any(u < s.u_min) or np.any(u > s.u_max):
        raise RuntimeError("the single-barrier geometry no longer gives a bound-free closed form")
    if seen and seen[-1].num_rows == 1:
        out["single"] = ("1 row: crossing intruder (the filter's QP)", seen[-1], single)
    else:
        one = build_qp(
            RowBlock.from_rows([single]),
            U_DES,
            s.u_min,
            s.u_max,
            s.weights,
            s.slack_weight,
            s.gamma,
        )
        out["single"] = ("1 row: crossing intruder's row alone", one, single)
    for nearby in (1, 5, 20):
        filt = SafetyFilter.from_mission(bench_mission("c3bf"))
        with captured_problems() as seen:
            filt.step(_DT_S, STATE, U_DES, YAW_RATE_DES, snapshot(nearby, nearby))
        if not seen:
            raise RuntimeError(f"the filter solved no QP with {nearby} objects nearby")
        problem = seen[-1]
        label = f"{problem.num_rows} rows: {nearby} nearby + envelope rows that can bind"
        out[f"K{nearby}"] = (label, problem, None)
    return out


def _available(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def _piqp(problem: QPProblem) -> Callable[[], np.ndarray]:
    solver = PiqpSolver()
    return lambda: solver.solve(problem).z


def _piqp_dense(problem: QPProblem) -> Callable[[], np.ndarray]:
    import piqp

    H, G = np.asfortranarray(problem.H), np.asfortranarray(problem.G)
    upper = np.full(problem.num_rows, np.inf)
    solver = piqp.DenseSolver()
    solver.setup(H, problem.c, None, None, G, problem.lower, upper, problem.z_min, problem.z_max)

    def solve() -> np.ndarray:
        solver.update(
            P=H, c=problem.c, G=G, h_l=problem.lower, x_l=problem.z_min, x_u=problem.z_max
        )
        solver.solve()
        return np.array(solver.result.x)

    return solve


def _quadprog(problem: QPProblem) -> Callable[[], np.ndarray]:
    import quadprog

    n = problem.H.shape[0]
    finite_hi = np.flatnonzero(np.isfinite(problem.z_max))

    def solve() -> np.ndarray:
        C = np.vstack((problem.G, np.eye(n), -np.eye(n)[finite_hi])).T
        b = np.concatenate((problem.lower, problem.z_min, -problem.z_max[finite_hi]))
        return quadprog.solve_qp(problem.H, -problem.c, C, b, 0)[0]

    return solve


def _osqp(problem: QPProblem) -> Callable[[], np.ndarray]:
    import osqp
    from scipy import sparse

    n = problem.H.shape[0]
    A = sparse.csc_matrix(np.vstack((problem.G, np.eye(n))))
    lo = np.concatenate((problem.lower, problem.z_min))
    hi = np.concatenate((np.full(problem.num_rows, np.inf), problem.z_max))
    solver = osqp.OSQP()
    solver.setup(
        sparse.triu(sparse.csc_matrix(problem.H), format="csc"),
        problem.c,
        A,
        lo,
        hi,
        verbose=False,
        warm_starting=False,
        eps_abs=1e-6,
        eps_rel=1e-6,
        polish=True,
        max_iter=20_000,
    )

    def solve() -> np.ndarray:
        solver.update(q=problem.c, l=lo, u=hi)
        return solver.solve().x

    return solve


def _clarabel(problem: QPProblem) -> Callable[[], np.ndarray]:
    import clarabel
    from scipy import sparse

    n = problem.H.shape[0]
    finite_hi = np.flatnonzero(np.isfinite(problem.z_max))
    P = sparse.triu(sparse.csc_matrix(problem.H), format="csc")
    A = sparse.csc_matrix(np.vstack((-problem.G, -np.eye(n), np.eye(n)[finite_hi])))
    b = np.concatenate((-problem.lower, -problem.z_min, problem.z_max[finite_hi]))
    cones = [clarabel.NonnegativeConeT(A.shape[0])]
    settings = clarabel.DefaultSettings()
    settings.verbose = False

    def solve() -> np.ndarray:
        return np.asarray(clarabel.DefaultSolver(P, problem.c, A, b, cones, settings).solve().x)

    return solve


def _qpsolvers(problem: QPProblem) -> Callable[[], np.ndarray]:
    import qpsolvers

    def solve() -> np.ndarray:
        return qpsolvers.solve_qp(
            problem.H,
            problem.c,
            -problem.G,
            -problem.lower,
            lb=problem.z_min,
            ub=problem.z_max,
            solver="piqp",
        )

    return solve


def _cvxpy(problem: QPProblem) -> Callable[[], np.ndarray]:
    import cvxpy as cp

    n = problem.H.shape[0]
    z = cp.Variable(n)
    c = cp.Parameter(n)
    G = cp.Parameter(problem.G.shape)
    lower = cp.Parameter(problem.num_rows)
    root_h = np.sqrt(np.diag(problem.H))
    if not np.allclose(problem.H, np.diag(np.diag(problem.H))):
        raise RuntimeError("build_qp's Hessian is no longer diagonal; update the cvxpy model")
    finite_hi = np.flatnonzero(np.isfinite(problem.z_max))
    constraints = [G @ z >= lower, z >= problem.z_min, z[finite_hi] <= problem.z_max[finite_hi]]
    objective = cp.Minimize(0.5 * cp.sum_squares(cp.multiply(root_h, z)) + c @ z)
    qp = cp.Problem(objective, constraints)

    def solve() -> np.ndarray:
        c.value, G.value, lower.value = problem.c, problem.G, problem.lower
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "may be inaccurate": recorded as its status
            qp.solve()
        return np.asarray(z.value)

    solve.problem = qp  # type: ignore[attr-defined]
    return solve


_FACTORIES: dict[str, Callable[[QPProblem], Callable[[], np.ndarray]]] = {
    "piqp": _piqp,
    "piqp_dense": _piqp_dense,
    "quadprog": _quadprog,
    "osqp": _osqp,
    "clarabel": _clarabel,
    "qpsolvers_piqp": _qpsolvers,
    "cvxpy": _cvxpy,
}


def measure_solvers(samples: int, warmup: int, skip: frozenset[str] = frozenset()) -> dict:
    """Time every available solver on every benchmark QP, all interleaved.

    Parameters
    ----------
    skip : set of str
        Solver names to leave out (as if not installed), e.g. for a smoke test.
    """
    missing = sorted(
        name for name, module in OPTIONAL.items() if name in skip or not _available(module)
    )
    solvers = [name for name in _FACTORIES if name not in missing]
    s = SafetyFilter.from_mission(bench_mission("c3bf")).settings
    calls: dict[str, Callable[[], object]] = {}
    solutions: dict[str, np.ndarray] = {}
    backends: dict[str, str] = {}
    statuses: dict[str, str] = {}
    errors: dict[str, str] = {}
    labels = {}
    for pname, (label, problem, single) in problems().items():
        labels[pname] = {"label": label, "rows": problem.num_rows}
        if single is not None:
            key = f"{pname}|closed_form"
            calls[key] = _bind_closed_form(single, s.weights, s.gamma)
            solutions[key] = np.asarray(calls[key]())
        for solver in solvers:
            key = f"{pname}|{solver}"
            try:
                call = _FACTORIES[solver](problem)
                solutions[key] = np.asarray(call(), dtype=float)
            except Exception as exc:  # an optional solver failing is a finding, not a crash
                errors[key] = f"{type(exc).__name__}: {exc}"
                continue
            calls[key] = call
            qp = getattr(call, "problem", None)
            if qp is not None and qp.solver_stats is not None:
                backends[solver] = qp.solver_stats.solver_name
                statuses[pname] = qp.status
    times = round_robin(calls, samples, warmup, block=BLOCK)
    cold = round_robin(calls, max(samples // 5, 1), 0)
    table: dict[str, dict] = {}
    for key, ns in times.items():
        pname, solver = key.split("|")
        reference = solutions[f"{pname}|piqp"]
        z = solutions[key]
        du = float(np.max(np.abs(z[:3] - reference[:3]))) if z.size >= 3 else math.nan
        dz = float(np.max(np.abs(z - reference))) if z.shape == reference.shape else None
        table.setdefault(pname, {})[solver] = {
            **summarize(ns),
            "cold_median_us": summarize(cold[key])["median_us"],
            "max_abs_du": du,
            "max_abs_dz": dz,
        }
    for row in table.values():
        base = row["piqp"]["median_us"]
        for entry in row.values():
            entry["ratio_to_piqp"] = ratio(entry["median_us"], base)
    return {
        "samples": samples,
        "block": BLOCK,
        "cold_samples": max(samples // 5, 1),
        "warmup": warmup,
        "solvers": ["closed_form", *solvers],
        "skipped": missing,
        "errors": errors,
        "notes": SOLVER_NOTES,
        "cvxpy_backend": backends.get("cvxpy"),
        "cvxpy_status": statuses,
        "problems": table,
        "problem_info": labels,
    }


def _bind_closed_form(row, weights, gamma) -> Callable[[], np.ndarray]:
    return lambda: closed_form(row, U_DES, weights, gamma)
