"""Measurement 1: ``SafetyFilter.step`` in process, and what one step is made of.

:func:`measure_steps` times whole steps (``AircraftKinematics``, nearby selection,
barrier rows, the kinematic-level QP for backstepping filters, the envelope rows, the
CBF-QP, the result) for every (filter, objects in the table, objects nearby) variant,
all interleaved. :func:`measure_components` times the pieces of a step one by one,
also interleaved, so that the "where the time goes" section can put a number on
each suggestion.
"""

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from bench.capture import captured_problems
from bench.scenario import STATE, U_DES, YAW_RATE_DES, bench_mission, snapshot
from bench.stats import round_robin, summarize
from rta.barriers.backstep import YawRateReference, backstep
from rta.barriers.base import AircraftKinematics, BarrierRow
from rta.barriers.envelope import ENVELOPE_ROW_NAMES, envelope_rows
from rta.filter.nearby import select_nearby
from rta.filter.piqp_backend import PiqpSolver
from rta.filter.qp import build_qp
from rta.filter.safety_filter import FilterResult, SafetyFilter
from rta.filter.solution import check_solution
from rta.filter.solve import solve_cbf_qp

__all__ = [
    "StepCase",
    "DEFAULT_CASES",
    "QUICK_CASES",
    "stepper",
    "measure_steps",
    "measure_components",
    "NOISE_GAUGE",
]

_DT_S = 0.02


@dataclass(frozen=True)
class _FrozenPair:
    """The idiom row's frozen dataclass: what the hot path's named tuples replaced."""

    a: float
    b: float


class StepCase:
    """One variant: a filter on a traffic table of ``total`` objects, ``nearby`` close."""

    __slots__ = ("filter_name", "total", "nearby")

    def __init__(self, filter_name: str, total: int, nearby: int) -> None:
        self.filter_name = filter_name
        self.total = total
        self.nearby = nearby

    @property
    def key(self) -> str:
        """A stable name, e.g. ``c3bf/N1000/K20``."""
        return f"{self.filter_name}/N{self.total}/K{self.nearby}"


def _grid(filters: Sequence[str], totals: Sequence[int], nearbys: Sequence[int]) -> list:
    return [StepCase(f, n, k) for f in filters for n in totals for k in nearbys if k <= n]


DEFAULT_CASES = _grid(("c3bf",), (1, 5, 20, 100, 1000), (1, 5, 20)) + _grid(
    ("c3bf-backstep",), (1, 20, 1000), (1, 20)
)
QUICK_CASES = _grid(("c3bf",), (1, 20, 1000), (1, 20)) + _grid(("c3bf-backstep",), (1000,), (1, 20))


def stepper(
    case: StepCase, seed: int = 0, max_barriers: int | None = None
) -> tuple[Callable[[], FilterResult], SafetyFilter]:
    """A zero-argument call doing one filter step of ``case`` (time advances 20 ms a call).

    ``rta.max_barriers`` is the mission's (64) unless ``max_barriers`` or the case's
    nearby count asks for more.
    """
    limit = max(max_barriers or 0, 64, case.nearby)
    mission = bench_mission(case.filter_name, max_barriers=limit)
    filt = SafetyFilter.from_mission(mission)
    traffic = snapshot(case.total, case.nearby, seed)
    clock = [0.0]

    def step() -> FilterResult:
        clock[0] += _DT_S
        return filt.step(clock[0], STATE, U_DES, YAW_RATE_DES, traffic)

    return step, filt


def _describe(result: FilterResult, case: StepCase, problems: list) -> dict:
    obstacle_rows = sum(1 for r in result.rows if not _is_envelope(r.name))
    return {
        "filter": case.filter_name,
        "objects": case.total,
        "nearby": case.nearby,
        "rows": len(result.rows),
        "qp_rows": problems[-1].num_rows if problems else 0,
        "qps_per_step": len(problems),
        "obstacle_rows": obstacle_rows,
        "binding_rows": int(np.count_nonzero(result.binding)),
        "status": result.status,
        "infeasible": bool(result.infeasible),
        "dropped": result.dropped,
    }


def _is_envelope(name: str) -> bool:
    return name.split(":")[0] in {
        "speed-min",
        "speed-max",
        "bank-min",
        "bank-max",
        "pitch-min",
        "pitch-max",
        "altitude-floor",
        "altitude-ceiling",
    }


def measure_steps(
    cases: Sequence[StepCase], samples: int, warmup: int, max_barriers: int | None = None
) -> dict:
    """Time whole filter steps for every case, interleaved.

    Returns
    -------
    dict
        ``{"cases": {key: {...case, "step": summary, "solver": summary}}, "samples": n}``
        where ``solver`` is the PIQP share reported by the filter itself
        (``FilterResult.solve_time_s``, both QPs for backstepping filters).
    """
    calls = {}
    solver_ns: dict[str, list[int]] = {}
    info = {}
    for case in cases:
        step, _ = stepper(case, max_barriers=max_barriers)
        step()
        with captured_problems() as problems:
            result = step()
        info[case.key] = _describe(result, case, problems)
        if info[case.key]["obstacle_rows"] != case.nearby:
            raise RuntimeError(
                f"{case.key}: {info[case.key]['obstacle_rows']} obstacle rows entered the QP, "
                f"expected {case.nearby}; the traffic geometry no longer fits the horizon"
            )
        solver_ns[case.key] = []
        calls[case.key] = _recording(step, solver_ns[case.key])
    calls[NOISE_GAUGE] = _noise_work
    times = round_robin(calls, samples, warmup)
    out = {}
    for case in cases:
        k = case.key
        solver = solver_ns[k][-samples:]
        out[k] = {**info[k], "step": summarize(times[k]), "solver": summarize(solver)}
    gauge = summarize(times[NOISE_GAUGE])
    gauge["p99_over_median"] = gauge["p99_us"] / gauge["median_us"]
    return {"samples": samples, "warmup": warmup, "cases": out, "noise_gauge": gauge}


#: A fixed pure-Python workload timed with the steps: its p99 / median shows how much
#: of any p99 is the machine's noise rather than the code's.
NOISE_GAUGE = "noise gauge: sum(range(3000))"


def _noise_work() -> None:
    sum(range(3000))


def _recording(step: Callable[[], FilterResult], sink: list[int]) -> Callable[[], None]:
    def call() -> None:
        sink.append(int(step().solve_time_s * 1e9))

    return call


def measure_components(samples: int, warmup: int, total: int = 1000) -> dict:
    """Time the pieces of one ``c3bf`` step (1 and 20 nearby) and a few numpy idioms.

    Every entry is the median of interleaved samples, in microseconds, with the
    number of calls it stands for per step. The pieces are the library's own
    functions called on the step's own data; a piece whose function no longer
    exists (the library is being optimised) is reported as an error, not a crash.
    """
    filt = SafetyFilter.from_mission(bench_mission("c3bf"))
    s = filt.settings
    aircraft = AircraftKinematics.from_state(STATE)
    factories: dict[str, tuple[Callable[[], Callable[[], object]], int, str]] = {}
    for nearby in (1, 20):
        tag = f"K{nearby}"
        traffic = snapshot(total, nearby)
        step, own = stepper(StepCase("c3bf", total, nearby))
        with captured_problems() as seen:
            result = step()
        rows = result.rows
        gammas = own.row_gammas(len(rows) - len(ENVELOPE_ROW_NAMES))
        problem = seen[-1] if seen else None
        objects = select_nearby(
            aircraft, traffic, s.traffic_radius_m, s.static_objects, s.horizon_s, s.max_barriers
        ).objects
        factories[f"whole step ({tag})"] = (lambda step=step: step, 0, tag)
        factories[f"select_nearby, N={total} ({tag})"] = (
            lambda traffic=traffic: _bind(
                select_nearby,
                aircraft,
                traffic,
                s.traffic_radius_m,
                s.static_objects,
                s.horizon_s,
                s.max_barriers,
            ),
            1,
            tag,
        )
        factories[f"obstacle rows: evaluate + dynamic ({tag})"] = (
            lambda objects=objects: _obstacle_rows(s.policy.barrier, objects, aircraft),
            1,
            tag,
        )
        factories[f"solve_cbf_qp: pass test, build, solve, check ({tag})"] = (
            lambda rows=rows, gammas=gammas: _bind(
                solve_cbf_qp,
                PiqpSolver(),
                rows,
                U_DES,
                s.u_min,
                s.u_max,
                s.weights,
                s.slack_weight,
                gammas,
            ),
            1,
            tag,
        )
        factories[f"build_qp on all {len(rows)} rows ({tag})"] = (
            lambda rows=rows, gammas=gammas: _bind(
                build_qp, rows, U_DES, s.u_min, s.u_max, s.weights, s.slack_weight, gammas
            ),
            0,
            tag,
        )
        if problem is not None:
            z = PiqpSolver().solve(problem).z
            factories[f"PiqpSolver.solve, the step's {problem.num_rows}-row QP ({tag})"] = (
                lambda problem=problem: _bind(PiqpSolver().solve, problem),
                0,
                tag,
            )
            factories[f"check_solution ({tag})"] = (
                lambda problem=problem, z=z: _bind(check_solution, problem, z),
                0,
                tag,
            )
    one = select_nearby(
        aircraft, snapshot(1, 1), s.traffic_radius_m, s.static_objects, s.horizon_s, 64
    ).objects
    evaluation = s.policy.barrier.evaluate(aircraft, one)
    reference = YawRateReference(0.01, 0.0)
    factories["AircraftKinematics.from_state"] = (
        lambda: _bind(AircraftKinematics.from_state, STATE),
        1,
        "",
    )
    factories["envelope rows (all 8)"] = (lambda: _envelope(filt, aircraft), 1, "")
    factories["one object: evaluate + dynamic row"] = (
        lambda: _obstacle_rows(s.policy.barrier, one, aircraft),
        0,
        "",
    )
    factories["one object: backstep the row"] = (
        lambda: _bind(backstep, evaluation.dynamic(), reference, 1.0, aircraft),
        0,
        "",
    )
    factories["one object: kinematic row of the evaluation"] = (
        lambda: evaluation.kinematic,
        0,
        "",
    )
    v = np.array([3.0, 4.0, 12.0])
    vx, vy, vz = 3.0, 4.0, 12.0
    idioms = {
        "idiom: np.linalg.norm(3-vector)": lambda: np.linalg.norm(v),
        "idiom: math.sqrt(float(v @ v))": lambda: math.sqrt(float(v @ v)),
        "idiom: math.sqrt on 3 floats": lambda: math.sqrt(vx * vx + vy * vy + vz * vz),
        "idiom: np.array([a, b, c])": lambda: np.array([vx, vy, vz]),
        "idiom: 3-vector a + b": lambda: v + v,
        "idiom: np.clip(3-vector, lo, hi)": lambda: np.clip(v, -v, v),
        "idiom: frozen dataclass, 2 fields": lambda: _FrozenPair(0.01, 0.0),
        "idiom: BarrierRow(...) (named tuple, 6 fields)": lambda: BarrierRow("x", 1.0, 2.0, v),
        "idiom: a plain tuple of 6": lambda: ("x", 1.0, 2.0, v, False, 1.0),
    }
    for name, call in idioms.items():
        factories[name] = (lambda call=call: call, 0, "idiom")
    calls, errors = {}, {}
    for name, (factory, _, _) in factories.items():
        try:
            call = factory()
            call()
        except Exception as exc:  # the library moved: report the piece as missing
            errors[name] = f"{type(exc).__name__}: {exc}"
            continue
        calls[name] = call
    times = round_robin(calls, samples, warmup)
    out = {}
    for name, (_, per_step, tag) in factories.items():
        if name not in calls:
            continue
        summary = summarize(times[name])
        out[name] = {
            "median_us": summary["median_us"],
            "p99_us": summary["p99_us"],
            "calls_per_step": per_step,
            "group": tag,
        }
    return {"samples": samples, "objects": total, "parts": out, "errors": errors}


def _envelope(filt: SafetyFilter, aircraft: AircraftKinematics) -> Callable[[], object]:
    """The envelope rows as the filter makes them."""
    envelope = filt.settings.envelope
    return lambda: envelope_rows(aircraft, envelope)


def _bind(fn: Callable, *args: object) -> Callable[[], object]:
    return lambda: fn(*args)


def _obstacle_rows(family, objects, aircraft) -> Callable[[], object]:
    return lambda: family.evaluate(aircraft, objects).dynamic()
