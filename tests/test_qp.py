"""The CBF-QP solved by PIQP: closed form, KKT conditions, infeasibility, hostile numbers."""

import numpy as np
import pytest

from rta.barriers.base import BarrierRow, RowBlock
from rta.filter.piqp_backend import SPARSE_FROM_ROWS, PiqpSolver
from rta.filter.qp import build_qp, closed_form, fill_qp, row_residuals
from rta.filter.solve import solve_cbf_qp

U_MIN = np.array([-10.0, -1.5, -0.5])
U_MAX = np.array([10.0, 1.5, 0.5])
RHO = 1e6
GAMMA = 1.0


def feasible_rows(rng: np.random.Generator, m: int, u_feasible: np.ndarray) -> list[BarrierRow]:
    """Random rows that all hold at ``u_feasible`` (so the QP is feasible)."""
    rows = []
    for i in range(m):
        Lg = rng.normal(size=3) * rng.choice([1.0, 1e3, 1e5])
        h = abs(rng.normal()) * rng.choice([1.0, 1e4])
        margin = abs(rng.normal()) * 0.1 * np.linalg.norm(Lg)
        Lf = -float(Lg @ u_feasible) - GAMMA * h + margin
        rows.append(BarrierRow(f"r{i}", h, Lf, Lg))
    return rows


def kkt_residual(rows, u, u_des, weights, tol=1e-6):
    """Stationarity and dual feasibility of the u-problem at u (feasible case).

    2 W (u - u_des) = sum_i lambda_i a_i + sum_j (mu_lo_j - mu_hi_j) e_j over the active
    set, with all multipliers >= 0. Returns (stationarity residual, min multiplier).
    """
    problem = build_qp(RowBlock.from_rows(rows), u_des, U_MIN, U_MAX, weights, RHO, GAMMA)
    A = problem.G[:, :3]
    slack = A @ u - problem.lower
    columns = [A[i] for i in range(len(rows)) if slack[i] <= tol]
    span = U_MAX - U_MIN
    for j in range(3):
        if u[j] <= U_MIN[j] + tol * span[j]:
            columns.append(np.eye(3)[j])
        if u[j] >= U_MAX[j] - tol * span[j]:
            columns.append(-np.eye(3)[j])
    gradient = 2.0 * weights * (u - u_des)
    if not columns:
        return float(np.linalg.norm(gradient)), 0.0
    C = np.column_stack(columns)
    multipliers, *_ = np.linalg.lstsq(C, gradient, rcond=None)
    return float(np.linalg.norm(C @ multipliers - gradient)), float(np.min(multipliers))


@pytest.mark.parametrize("weights", [np.ones(3), np.array([0.5, 2.0, 4.0])], ids=["W=I", "W"])
def test_one_barrier_matches_the_seed_closed_form(weights):
    rng = np.random.default_rng(1)
    solver = PiqpSolver()
    checked = 0
    for _ in range(300):
        u_des = rng.uniform(U_MIN, U_MAX) * 0.3
        Lg = rng.normal(size=3)
        h = abs(rng.normal())
        Lf = -float(Lg @ u_des) - GAMMA * h - abs(rng.normal()) * 0.5  # u_des violates
        row = BarrierRow("one", h, Lf, Lg)
        expected = closed_form(row, u_des, weights, GAMMA)
        if np.any(expected < U_MIN) or np.any(expected > U_MAX):
            continue  # bounds would be active: not the closed form's case
        step = solve_cbf_qp(
            solver, RowBlock.from_rows([row]), u_des, U_MIN, U_MAX, weights, RHO, GAMMA
        )
        assert step.status == "solved"
        np.testing.assert_allclose(step.u, expected, atol=2e-5)
        assert not step.infeasible
        checked += 1
    assert checked > 100


def test_closed_form_keeps_a_command_that_already_satisfies_the_row():
    row = BarrierRow("ok", 1.0, 5.0, np.array([1.0, 0.0, 0.0]))
    u_des = np.array([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(closed_form(row, u_des, np.ones(3), GAMMA), u_des)
    step = solve_cbf_qp(
        PiqpSolver(), RowBlock.from_rows([row]), u_des, U_MIN, U_MAX, np.ones(3), RHO, GAMMA
    )
    assert step.status == "pass"
    np.testing.assert_array_equal(step.u, u_des)


@pytest.mark.parametrize("m", [1, 2, 3, 5, 9, 20])
def test_several_barriers_and_bounds_satisfy_kkt(m):
    rng = np.random.default_rng(100 + m)
    solver = PiqpSolver()
    weights = np.array([1.0, 2.0, 0.5])
    solved = 0
    for _ in range(60):
        u_feasible = rng.uniform(U_MIN, U_MAX) * 0.9
        rows = feasible_rows(rng, m, u_feasible)
        u_des = rng.uniform(U_MIN, U_MAX) * 1.5  # sometimes outside the box
        step = solve_cbf_qp(
            solver, RowBlock.from_rows(rows), u_des, U_MIN, U_MAX, weights, RHO, GAMMA
        )
        assert np.all(np.isfinite(step.u))
        assert np.all(step.u >= U_MIN) and np.all(step.u <= U_MAX)
        assert not step.infeasible
        residuals = row_residuals(RowBlock.from_rows(rows), step.u, GAMMA)
        scales = np.array([np.linalg.norm(r.Lg_h) for r in rows])
        # a binding row gives by about its multiplier / (2 rho): 1e-3 of an input unit
        assert np.all(residuals >= -1e-3 * scales)
        if step.status == "solved":
            stationarity, min_multiplier = kkt_residual(
                rows, step.u, np.clip(u_des, U_MIN, U_MAX), weights
            )
            assert stationarity <= 1e-3
            assert min_multiplier >= -1e-3
            solved += 1
    assert solved > 10


def test_infeasible_rows_give_a_bounded_command_and_a_flag():
    # u must satisfy A_T >= 20 and A_T <= -20: impossible, and outside the box anyway
    rows = [
        BarrierRow("up", 0.0, -20.0, np.array([1.0, 0.0, 0.0])),
        BarrierRow("down", 0.0, -20.0, np.array([-1.0, 0.0, 0.0])),
    ]
    step = solve_cbf_qp(
        PiqpSolver(), RowBlock.from_rows(rows), np.zeros(3), U_MIN, U_MAX, np.ones(3), RHO, GAMMA
    )
    assert step.infeasible
    assert np.all(np.isfinite(step.u))
    assert np.all(step.u >= U_MIN) and np.all(step.u <= U_MAX)
    assert np.all(step.slack >= 0) and np.max(step.slack) > 1.0


def test_infeasible_row_is_relaxed_minimally_against_the_box():
    """A_T >= 15 cannot hold with A_T <= 10: the command saturates at the bound."""
    rows = [BarrierRow("push", 0.0, -15.0, np.array([1.0, 0.0, 0.0]))]
    step = solve_cbf_qp(
        PiqpSolver(), RowBlock.from_rows(rows), np.zeros(3), U_MIN, U_MAX, np.ones(3), RHO, GAMMA
    )
    assert step.infeasible
    assert step.u[0] == pytest.approx(U_MAX[0], abs=1e-5)
    assert step.slack[0] == pytest.approx(5.0, rel=1e-3)


def test_higher_priority_rows_are_relaxed_less():
    rows = [
        BarrierRow("obstacle", 0.0, -5.0, np.array([1.0, 0.0, 0.0])),
        BarrierRow("envelope", 0.0, -5.0, np.array([-1.0, 0.0, 0.0]), priority=1e3),
    ]
    step = solve_cbf_qp(
        PiqpSolver(), RowBlock.from_rows(rows), np.zeros(3), U_MIN, U_MAX, np.ones(3), RHO, GAMMA
    )
    assert step.infeasible
    assert step.slack[1] < 1e-2 * step.slack[0]


@pytest.mark.parametrize(
    "bad",
    [
        dict(u_des=np.array([np.nan, 0.0, 0.0])),
        dict(u_des=np.array([np.inf, -np.inf, 0.0])),
        dict(Lg=np.array([np.nan, 1.0, 0.0])),
        dict(Lf=np.inf),
        dict(Lf=-np.inf),
        dict(h=np.nan),
        dict(Lg=np.array([1e300, 1e300, 1e300]), Lf=-1e308),
    ],
    ids=["nan-u_des", "inf-u_des", "nan-Lg", "inf-Lf", "-inf-Lf", "nan-h", "huge"],
)
def test_hostile_numbers_never_leave_the_box(bad):
    row = BarrierRow(
        "bad", bad.get("h", 1.0), bad.get("Lf", -10.0), bad.get("Lg", np.array([1.0, 0, 0]))
    )
    u_des = bad.get("u_des", np.zeros(3))
    step = solve_cbf_qp(
        PiqpSolver(), RowBlock.from_rows([row]), u_des, U_MIN, U_MAX, np.ones(3), RHO, GAMMA
    )
    assert np.all(np.isfinite(step.u))
    assert np.all(step.u >= U_MIN) and np.all(step.u <= U_MAX)
    if "u_des" not in bad:  # a barrier that cannot be evaluated is never silently ignored
        assert step.infeasible and step.status == "fallback"
    else:  # a desired input that had to be replaced is reported as changed
        assert step.intervened


def test_a_class_k_gain_per_row_is_each_rows_own():
    """``gamma`` per row: each row holds with its own gain, and one gain for all rows
    is the scalar case. A row that cannot be evaluated drops out with its gain."""
    # A_T >= -gamma_i * h_i for two rows: h = 1 and 2, gains 4 and 1 -> A_T >= -2 binds
    rows = RowBlock.from_rows(
        [BarrierRow("fast", 1.0, 0.0, np.array([1.0, 0, 0])),
         BarrierRow("slow", 2.0, 0.0, np.array([1.0, 0, 0]))]
    )  # fmt: skip
    u_des = np.array([-5.0, 0.0, 0.0])
    args = (U_MIN, U_MAX, np.ones(3), RHO)
    step = solve_cbf_qp(PiqpSolver(), rows, u_des, *args, np.array([4.0, 1.0]))
    assert step.u[0] == pytest.approx(-2.0, abs=1e-4)
    assert step.binding.tolist() == [False, True]
    same = solve_cbf_qp(PiqpSolver(), rows, u_des, *args, np.array([3.0, 3.0]))
    scalar = solve_cbf_qp(PiqpSolver(), rows, u_des, *args, 3.0)
    np.testing.assert_allclose(same.u, scalar.u, atol=1e-9)
    assert same.u[0] == pytest.approx(-3.0, abs=1e-4)
    broken = RowBlock.from_rows(
        [BarrierRow("nan", float("nan"), 0.0, np.array([1.0, 0, 0])), rows[1]]
    )
    step = solve_cbf_qp(PiqpSolver(), broken, u_des, *args, np.array([100.0, 1.0]))
    assert step.status == "fallback" and step.u[0] == pytest.approx(-2.0, abs=1e-3)


def test_a_non_finite_desired_input_counts_as_an_intervention_even_when_the_rows_pass():
    row = BarrierRow("far", 1e3, 0.0, np.array([1.0, 0.0, 0.0]))
    u_des = np.array([np.nan, 0.0, 0.0])
    step = solve_cbf_qp(
        PiqpSolver(), RowBlock.from_rows([row]), u_des, U_MIN, U_MAX, np.ones(3), RHO, GAMMA
    )
    assert step.status == "pass" and np.all(step.u == 0.0)
    assert step.intervened


def test_solver_result_is_copied_not_a_live_view():
    solver = PiqpSolver()
    row = BarrierRow("a", 0.0, -1.0, np.array([1.0, 0.0, 0.0]))
    first = solve_cbf_qp(
        solver, RowBlock.from_rows([row]), np.zeros(3), U_MIN, U_MAX, np.ones(3), RHO, GAMMA
    )
    kept = first.u.copy()
    other = BarrierRow("b", 0.0, -3.0, np.array([0.0, 0.0, 1.0]))
    solve_cbf_qp(
        solver, RowBlock.from_rows([other]), np.zeros(3), U_MIN, U_MAX, np.ones(3), RHO, GAMMA
    )
    np.testing.assert_array_equal(first.u, kept)


def expected_qp(rows: RowBlock, u_des, u_min, u_max, weights) -> dict[str, np.ndarray]:
    """The QP of rta.filter.qp's docstring, written out independently of the module."""
    m = len(rows)
    b = -(rows.Lf + GAMMA * rows.h)
    scale = np.maximum(
        np.maximum(np.linalg.norm(rows.Lg, axis=1), np.abs(b) / np.linalg.norm(u_max - u_min)),
        1e-12,
    )
    return {
        "H": np.diag(np.concatenate([2.0 * weights, 2.0 * RHO * rows.priority])),
        "c": np.concatenate([-2.0 * weights * u_des, np.zeros(m)]),
        "G": np.hstack([rows.Lg / scale[:, None], np.eye(m)]),
        "lower": b / scale,
        "z_min": np.concatenate([u_min, np.zeros(m)]),
        "z_max": np.concatenate([u_max, np.full(m, np.inf)]),
        "scale": scale,
    }


def test_a_refilled_workspace_holds_only_the_new_problem():
    """Every step-dependent part of a reused workspace is overwritten, nothing carries over."""
    rng = np.random.default_rng(7)
    solver = PiqpSolver()
    for trial in range(20):
        m = 1 + trial % 3  # the same sizes come back with other rows, box and weights
        rows = RowBlock.from_rows(
            [
                BarrierRow(
                    f"r{i}",
                    float(rng.normal() * 1e3),
                    float(rng.normal() * 1e2),
                    rng.normal(size=3) * rng.choice([1e-3, 1.0, 1e4]),
                    priority=float(rng.choice([1.0, 1000.0])),
                )
                for i in range(m)
            ]
        )
        u_des = rng.uniform(U_MIN, U_MAX)
        u_min, u_max = U_MIN * rng.uniform(0.5, 1.0), U_MAX * rng.uniform(0.5, 1.0)
        weights = rng.uniform(0.5, 2.0, size=3)
        reused = solver.workspace(m)
        b = -(rows.Lf + GAMMA * rows.h)
        fill_qp(reused, rows.Lg, b, rows.priority, u_des, u_min, u_max, weights, RHO)
        assert reused is solver.workspace(m)
        fresh = build_qp(rows, u_des, u_min, u_max, weights, RHO, GAMMA)
        for name, array in expected_qp(rows, u_des, u_min, u_max, weights).items():
            np.testing.assert_allclose(getattr(reused, name), array, rtol=1e-12, err_msg=name)
            np.testing.assert_array_equal(getattr(fresh, name), getattr(reused, name), name)


def fresh_dense_solution(problem) -> np.ndarray:
    """The QP solved by a new ``piqp.DenseSolver`` with every matrix given (the reference)."""
    import piqp

    solver = piqp.DenseSolver()
    solver.settings.preconditioner_iter = 0
    solver.setup(
        np.asfortranarray(problem.H),
        problem.c,
        None,
        None,
        np.asfortranarray(problem.G),
        problem.lower,
        np.full(problem.num_rows, np.inf),
        problem.z_min,
        problem.z_max,
    )
    assert solver.solve() == piqp.PIQP_SOLVED
    return np.array(solver.result.x)


def test_every_size_and_every_update_solves_as_a_fresh_dense_solver():
    """Reused solvers, dense for one row and sparse for more, give a fresh solver's answer.

    The same sizes come back with other rows (zeros where there were none, as the
    envelope rows have, and back), priorities, weights and boxes, so each of the
    sparse pattern's refill, the Hessian update and the box update is exercised; an
    update that kept anything of the previous problem would show here.
    """
    rng = np.random.default_rng(11)
    solver = PiqpSolver()
    sizes = [1, 2, 5, 20, 2, 5, 1, 20, 40, 5, 2, 40] * 3
    for trial, m in enumerate(sizes):
        Lg = rng.normal(size=(m, 3)) * rng.choice([1e-2, 1.0, 1e3], size=(m, 1))
        Lg[rng.random(size=(m, 3)) < 0.3] = 0.0  # entries of the pattern that are 0 this time
        Lg[np.all(Lg == 0.0, axis=1), 1] = 1.0
        b = rng.normal(size=m) * np.linalg.norm(Lg, axis=1) * 2.0
        priority = rng.choice([1.0, 1000.0], size=m) if trial % 4 == 0 else np.ones(m)
        weights = rng.uniform(0.5, 2.0, size=3) if trial % 5 == 0 else np.ones(3)
        shrink = rng.uniform(0.5, 1.0) if trial % 3 == 0 else 1.0
        u_des = rng.uniform(U_MIN, U_MAX)
        problem = solver.workspace(m)
        fill_qp(problem, Lg, b, priority, u_des, U_MIN * shrink, U_MAX * shrink, weights, RHO)
        solution = solver.solve(problem)
        assert solution.solved, (trial, m, solution.status)
        np.testing.assert_allclose(
            solution.z, fresh_dense_solution(problem), rtol=1e-6, atol=1e-7, err_msg=f"{trial}"
        )


def test_one_row_goes_to_the_dense_solver_and_more_rows_to_the_sparse_one():
    """The interface split the module documents: the one-row QP is dense, larger ones sparse."""
    import piqp

    solver = PiqpSolver()
    kinds = {}
    for m in (1, SPARSE_FROM_ROWS, 30):
        problem = solver.workspace(m)
        fill_qp(
            problem,
            np.ones((m, 3)),
            np.ones(m),
            np.ones(m),
            np.zeros(3),
            U_MIN,
            U_MAX,
            np.ones(3),
            RHO,
        )
        assert solver.solve(problem).solved
        kinds[m] = type(solver._sized(m).solver)
    assert kinds == {
        1: piqp.DenseSolver,
        SPARSE_FROM_ROWS: piqp.SparseSolver,
        30: piqp.SparseSolver,
    }
