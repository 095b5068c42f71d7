"""Filter step and rta sim speed of whatever ``rta`` is on the path: for before/after runs.

Run it alternately against two checkouts in the same time window, e.g.::

    git worktree add /tmp/before 1cf058e
    for i in 1 2; do
        (cd /tmp/before && PYTHONPATH=/tmp/before python /path/to/scripts/bench_before_after.py)
        PYTHONPATH=. python scripts/bench_before_after.py
    done

It only uses the public API that both versions share (``SafetyFilter.from_mission``,
``SafetyFilter.step``, ``simulate``), so it runs on old and new code alike.
"""

import time
from pathlib import Path

import numpy as np

import rta
from fixedwing.mission import load_mission
from rta.filter.nearby import TrafficSnapshot
from rta.filter.safety_filter import SafetyFilter
from rta.sim.closed_loop import simulate

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "seed-oncoming-170.yaml"
STATE = np.array([0, 0, -999, 0.01, 0.02, np.pi / 2, 170.0])
TRAFFIC = {
    "far": TrafficSnapshot(
        np.array([1]), np.array([[0, 30000, -1001.0]]), np.array([[0, -100, 0.0]])
    ),
    "near": TrafficSnapshot(
        np.array([1]), np.array([[0, 3000, -1001.0]]), np.array([[0, -100, 0.0]])
    ),
    # twenty aircraft head-on, 2.5-4.4 km ahead, spread over +-95 m laterally and vertically
    "near20": TrafficSnapshot(
        np.arange(1, 21),
        np.array([[10.0 * (i - 10), 2500.0 + 100 * i, -1001.0 + 10 * (i % 5)] for i in range(20)]),
        np.tile([0.0, -100.0, 0.0], (20, 1)),
    ),
}


def filter_step(mission, name: str, label: str, samples: int = 4000) -> np.ndarray:
    """Wall times (us) of SafetyFilter.step with the traffic of ``label``, warm-up dropped."""
    safety = SafetyFilter.from_mission(mission.with_filter(name))
    times = []
    for i in range(samples):
        start = time.perf_counter_ns()
        safety.step(i * 0.02, STATE, np.zeros(3), 0.0, TRAFFIC[label])
        times.append(time.perf_counter_ns() - start)
    return np.array(times[500:]) / 1e3


def sim_cpu_s(mission, name: str) -> float:
    """Best of three process-CPU times of a 60 s rta sim flight."""
    mission = mission.model_copy(
        update={"sim": mission.sim.model_copy(update={"duration_s": 60.0})}
    )
    best = float("inf")
    for _ in range(3):
        start = time.process_time()
        simulate(mission.with_filter(name))
        best = min(best, time.process_time() - start)
    return best


def main() -> None:
    print("code:", rta.__file__)
    mission = load_mission(CONFIG)
    for name in ("c3bf", "c3bf-backstep"):
        for label in TRAFFIC:
            t = filter_step(mission, name, label)
            print(
                f"filter {name:14s} {label:6s} median {np.median(t):6.1f} us "
                f"p99 {np.percentile(t, 99):6.1f} us"
            )
    for name in ("none", "c3bf", "c3bf-backstep"):
        cpu = sim_cpu_s(mission, name)
        print(f"rta sim 60 s {name:14s} {cpu:5.2f} s cpu -> {60 / cpu:5.1f}x real time")


if __name__ == "__main__":
    main()
