"""Measurement 4: ``rta sim`` and lockstep ``rta loopback`` as multiples of real time.

The flight is ``configs/uav-multi-25.yaml`` with ``sim.duration_s`` set (60 s by
default): four intruders, 50 Hz setpoints, 2 Hz ADS-B. Three ways are timed, each
repeated:

- in process, :func:`rta.sim.closed_loop.simulate`, for the ``none`` filter (the
  loop's own cost: plant, controller, telemetry, wire rounding, daemon core) and for
  ``c3bf`` and ``c3bf-backstep``;
- the command line, ``python -m rta sim --config FILE --result FILE`` (adds the
  interpreter start and imports);
- lockstep loopback, :func:`rta.loopback.run_loopback` (two processes over UDP,
  including their start-up), and, to separate that start-up out, the same with a
  1 s flight. Both processes busy-poll in lockstep on a machine with two CPUs or more
  (:mod:`mavio.busypoll`), so the CPU time they used is recorded beside the wall time.

Every way runs once per round, so that the machine's noise is spread over all of them.
"""

import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.scenario import bench_mission
from mavio.busypoll import lockstep_window_s
from rta.loopback import run_loopback, write_mission
from rta.sim.closed_loop import simulate

__all__ = ["measure_sim"]

SIM_FILTERS = ("none", "c3bf", "c3bf-backstep")


def _timed(call) -> float:
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def _children_cpu_s() -> float:
    """User and system CPU time of this process's finished children so far (s)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _summary(walls: list[float], flight_s: float) -> dict:
    median = statistics.median(walls)
    return {
        "runs": len(walls),
        "wall_s": walls,
        "median_wall_s": median,
        "realtime_factor": flight_s / median,
        "min_wall_s": min(walls),
        "best_realtime_factor": flight_s / min(walls),
    }


def measure_sim(duration_s: float, repeats: int, loopback_repeats: int) -> dict:
    """Wall time and real-time factor of each way of flying the same ``duration_s`` flight."""
    in_process: dict[str, list[float]] = {f: [] for f in SIM_FILTERS}
    missions = {f: bench_mission(f, duration_s=duration_s) for f in SIM_FILTERS}
    simulate(bench_mission("c3bf", duration_s=1.0))  # imports and first-call caches
    cli: dict[str, list[float]] = {f: [] for f in ("none", "c3bf")}
    loopback: dict[str, list[float]] = {"flight": [], "1 s flight (start-up)": []}
    loopback_cpu: dict[str, list[float]] = {"flight": [], "1 s flight (start-up)": []}
    results = {}
    short = bench_mission("c3bf", duration_s=1.0)
    with tempfile.TemporaryDirectory(prefix="rta-bench-sim-") as tmp_name:
        tmp = Path(tmp_name)
        config = write_mission(missions["c3bf"], tmp / "mission.yaml")
        for i in range(max(repeats, loopback_repeats)):  # every way once per round
            if i < repeats:
                for name in SIM_FILTERS:
                    in_process[name].append(_timed(lambda m=missions[name]: simulate(m)))
                for name in cli:
                    cmd = [
                        sys.executable,
                        "-m",
                        "rta",
                        "sim",
                        "--config",
                        str(config),
                        "--filter",
                        name,
                        "--result",
                        str(tmp / f"sim-{name}.json"),
                    ]
                    cli[name].append(
                        _timed(lambda c=cmd: subprocess.run(c, check=True, capture_output=True))
                    )
            if i < loopback_repeats:
                for name, mission in (
                    ("flight", missions["c3bf"]),
                    ("1 s flight (start-up)", short),
                ):
                    work = tmp / f"loopback-{i}-{'short' if mission is short else 'flight'}"
                    work.mkdir()
                    cpu = _children_cpu_s()
                    start = time.perf_counter()
                    run = run_loopback(mission, work)
                    loopback[name].append(time.perf_counter() - start)
                    loopback_cpu[name].append(_children_cpu_s() - cpu)
                    results[name] = {
                        k: run.result.get(k)
                        for k in ("rta_missed_steps", "failsafe_events", "setpoints_accepted")
                    }
    out = {
        "flight_s": duration_s,
        "config": "configs/uav-multi-25.yaml",
        "in_process": {name: _summary(w, duration_s) for name, w in in_process.items()},
        "cli": {name: _summary(w, duration_s) for name, w in cli.items()},
        "loopback": {
            "flight": _summary(loopback["flight"], duration_s),
            "startup": _summary(loopback["1 s flight (start-up)"], 1.0),
            "result": results.get("flight"),
            "busy_poll_s": lockstep_window_s(),
            "cpu_s": loopback_cpu["flight"],
            "median_cpu_s": statistics.median(loopback_cpu["flight"]),
        },
    }
    start_s = out["loopback"]["startup"]["median_wall_s"]
    flight_wall = out["loopback"]["flight"]["median_wall_s"] - start_s
    out["loopback"]["flight_without_startup_realtime_factor"] = (
        (duration_s - 1.0) / flight_wall if flight_wall > 0 else None
    )
    none = out["in_process"]["none"]["median_wall_s"]
    for entry in out["in_process"].values():
        entry["ratio_to_none"] = entry["median_wall_s"] / none
    return out
