"""Filter step of two source trees, interleaved call by call in one process.

On a shared machine two runs a minute apart can differ by more than a 10 % change in
the code: the noise moves between runs. Here both trees are imported into the same
process (each under its own module objects) and their steps alternate, so every
variant sees the same noise and the ratio of medians is the change::

    git worktree add /tmp/before HEAD~3
    python scripts/bench_trees.py /tmp/before .

Each case is ``SafetyFilter.step`` on the benchmark aircraft with ``total`` objects in
the table of which ``nearby`` are on collision courses (``scripts/bench/scenario.py``,
as in ``docs/benchmarks.md`` section 1). Only that API is used, so any two versions
that have it can be compared. Prints median and p99 per tree and the ratio of medians.
"""

import argparse
import importlib
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

#: Top-level packages loaded afresh for each tree.
_PACKAGES = ("rta", "fixedwing", "mavio", "sim_autopilot", "bench")
#: (filter, objects in the table, nearby) as in the report's filter section.
CASES = (
    ("c3bf", 1, 1),
    ("c3bf", 1000, 1),
    ("c3bf", 1000, 5),
    ("c3bf", 1000, 20),
    ("c3bf-backstep", 1000, 1),
    ("c3bf-backstep", 1000, 20),
)
_WARMUP_ROUNDS = 200


def load_tree(root: Path) -> tuple[ModuleType, ModuleType]:
    """Import ``bench.scenario`` and ``rta.filter.safety_filter`` from ``root``.

    The project's modules already imported (from another tree) are dropped from
    ``sys.modules`` first; the objects built from them keep their own modules alive.
    """
    for name in list(sys.modules):
        if name.split(".")[0] in _PACKAGES:
            del sys.modules[name]
    paths = [str(root), str(root / "scripts")]
    sys.path[:0] = paths
    try:
        scenario = importlib.import_module("bench.scenario")
        safety_filter = importlib.import_module("rta.filter.safety_filter")
    finally:
        del sys.path[: len(paths)]
    loaded_from = Path(safety_filter.__file__).resolve()
    if not loaded_from.is_relative_to(root.resolve()):
        raise SystemExit(f"{root}: rta was imported from {loaded_from} instead")
    return scenario, safety_filter


def measure(trees: dict[str, Path], rounds: int) -> dict[tuple, np.ndarray]:
    """Step times (µs) per (tree, filter, total, nearby), all steps interleaved."""
    steppers = {}
    for label, root in trees.items():
        scenario, safety_filter = load_tree(root)
        for filter_name, total, nearby in CASES:
            filt = safety_filter.SafetyFilter.from_mission(scenario.bench_mission(filter_name))
            inputs = (scenario.STATE, scenario.U_DES, scenario.YAW_RATE_DES)
            steppers[(label, filter_name, total, nearby)] = (
                filt,
                inputs,
                scenario.snapshot(total, nearby),
            )
    samples: dict[tuple, list[int]] = {key: [] for key in steppers}
    for r in range(_WARMUP_ROUNDS + rounds):
        t_s = 0.02 * r
        for key, (filt, (x, u_des, yaw_rate), traffic) in steppers.items():
            start = time.perf_counter_ns()
            filt.step(t_s, x, u_des, yaw_rate, traffic)
            elapsed = time.perf_counter_ns() - start
            if r >= _WARMUP_ROUNDS:
                samples[key].append(elapsed)
    return {key: np.array(values) / 1e3 for key, values in samples.items()}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path, help="source tree of the baseline")
    parser.add_argument("after", type=Path, nargs="?", default=Path("."), help="default: .")
    parser.add_argument("--rounds", type=int, default=3000, help="steps per case and tree")
    args = parser.parse_args(argv)
    trees = {"before": args.before, "after": args.after}
    times = measure(trees, args.rounds)
    print(f"{args.rounds} interleaved steps per case and tree; times in µs")
    for filter_name, total, nearby in CASES:
        cells = []
        medians = []
        for label in trees:
            t = times[(label, filter_name, total, nearby)]
            medians.append(float(np.median(t)))
            cells.append(f"{label} median {medians[-1]:6.1f} p99 {np.percentile(t, 99):6.1f}")
        case = f"{filter_name:14s} objects {total:<5d} nearby {nearby:<3d}"
        print(case, " | ".join(cells), f"| after/before {medians[1] / medians[0]:.2f}")


if __name__ == "__main__":
    main()
