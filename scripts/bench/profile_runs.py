"""Which workloads are profiled, and the ``_target`` processes that run them.

Profiles (py-spy when installed, else cProfile where it can be used):

- ``filter c3bf/N1000/K1`` and ``K20``, ``filter c3bf-backstep/N1000/K20``: a process
  doing nothing but filter steps (``bench.py _target filter KEY SECONDS``);
- ``rta sim``: the command line on the 60 s flight;
- ``daemon``: a fresh daemon attached by pid, under the heaviest latency condition
  (100 Hz setpoints, 200 far tracks) and under ingestion load (2,000 ADS-B msgs/s);
- ``loopback``: both processes of a lockstep ``rta loopback`` (py-spy only).

Collapsed stacks are kept in the profile directory (speedscope.app opens them).
"""

import argparse
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from bench import daemon
from bench.filter_step import StepCase, stepper
from bench.machine import SCRIPT
from bench.profiling import pyspy_path, record_command, record_pid, reduce_cprofile
from bench.scenario import bench_mission
from fixedwing.mission import load_mission
from rta.loopback import run_loopback, write_mission

__all__ = ["FILTER_PROFILES", "run_profiles", "target_main"]

FILTER_PROFILES = ("c3bf/N1000/K1", "c3bf/N1000/K20", "c3bf-backstep/N1000/K20")
INGEST_PROFILE_RATE = 2000.0


def _case(key: str) -> StepCase:
    name, total, nearby = key.split("/")
    return StepCase(name, int(total[1:]), int(nearby[1:]))


def target_main(argv: Sequence[str]) -> int:
    """What a profile runs.

    ``bench.py _target filter KEY SECONDS``: filter steps in a loop, nothing else;
    ``bench.py _target loopback CONFIG WORK_DIR``: one lockstep loopback flight.
    """
    p = argparse.ArgumentParser(prog="bench.py _target")
    p.add_argument("kind", choices=("filter", "loopback"))
    p.add_argument("key", help="case key, or the mission file for loopback")
    p.add_argument("seconds", help="seconds, or the work directory for loopback")
    args = p.parse_args(argv)
    if args.kind == "loopback":
        run_loopback(load_mission(args.key), Path(args.seconds))
        return 0
    step, _ = stepper(_case(args.key))
    for _ in range(50):
        step()
    end = time.monotonic() + float(args.seconds)
    while time.monotonic() < end:
        for _ in range(20):
            step()
    return 0


def _filter_profile(key: str, seconds: float, directory: Path) -> dict:
    cmd = [sys.executable, str(SCRIPT), "_target", "filter", key, str(seconds)]
    if pyspy_path() is not None:
        return record_command(cmd, directory / f"filter-{key.replace('/', '_')}.txt")
    out = directory / f"filter-{key.replace('/', '_')}.prof"
    subprocess.run(
        [sys.executable, "-m", "cProfile", "-o", str(out), *cmd[1:]], check=True, timeout=600
    )
    return reduce_cprofile(out)


def _sim_profile(directory: Path, work: Path, duration_s: float) -> dict:
    config = write_mission(bench_mission("c3bf", duration_s=duration_s), work / "sim.yaml")
    args = ["-m", "rta", "sim", "--config", str(config), "--result", str(work / "r.json")]
    if pyspy_path() is not None:
        return record_command([sys.executable, *args], directory / "rta-sim.txt")
    out = directory / "rta-sim.prof"
    subprocess.run(
        [sys.executable, "-m", "cProfile", "-o", str(out), *args],
        check=True,
        capture_output=True,
        timeout=600,
    )
    return reduce_cprofile(out)


def _daemon_profile(
    directory: Path, name: str, seconds: float, tracks: int, adsb_rate: float | None
) -> dict:
    if pyspy_path() is None:
        return {"error": "py-spy not installed (cProfile cannot attach to a running daemon)"}
    recordings = []

    def profiler(pid: int, duration: float):
        recording = record_pid(pid, duration, directory / f"{name}.txt")
        recordings.append(recording)
        return recording

    run = daemon.run_condition(
        "daemon",
        100.0,
        tracks,
        seconds,
        1.0,
        adsb_rate=adsb_rate,
        max_tracks=daemon.INGEST_MAX_TRACKS,
        profiler=profiler,
    )
    profile = recordings[0].result()
    profile["latency_us_while_profiled"] = run["latency_us"]
    profile["daemon_cpu_fraction"] = run.get("peer_cpu_fraction")
    return profile


def _loopback_profile(directory: Path, duration_s: float) -> dict:
    if pyspy_path() is None:
        return {"error": "py-spy not installed"}
    config = write_mission(bench_mission("c3bf", duration_s=duration_s), directory / "lb.yaml")
    work = directory / "work"
    work.mkdir(exist_ok=True)
    cmd = [sys.executable, str(SCRIPT), "_target", "loopback", str(config), str(work)]
    return record_command(cmd, directory / "loopback.txt", subprocesses=True)


def run_profiles(directory: Path, seconds: float, quick: bool) -> dict:
    """Every profile of the module docstring (only the first filter one when quick)."""
    directory.mkdir(parents=True, exist_ok=True)
    out: dict = {
        "directory": str(directory),
        "profiler": "py-spy" if pyspy_path() else "cProfile",
        "rate_hz": 250,
        "profiles": {},
    }
    profiles = out["profiles"]
    keys = FILTER_PROFILES[:1] if quick else FILTER_PROFILES
    for key in keys:
        profiles[f"filter {key}"] = _filter_profile(key, seconds, directory)
    if quick:
        return out
    with tempfile.TemporaryDirectory(dir=directory) as work:
        profiles["rta sim (60 s flight, c3bf)"] = _sim_profile(directory, Path(work), 60.0)
    profiles["daemon, 100 Hz setpoints + 200 tracks"] = _daemon_profile(
        directory, "daemon-latency", 2 * seconds, 200, None
    )
    profiles[f"daemon, 100 Hz + {INGEST_PROFILE_RATE:.0f} ADS-B msgs/s"] = _daemon_profile(
        directory, "daemon-ingest", 2 * seconds, daemon.INGEST_TRACKS, INGEST_PROFILE_RATE
    )
    loop_dir = directory / "loopback"
    loop_dir.mkdir(exist_ok=True)
    profiles["loopback (60 s flight, lockstep)"] = _loopback_profile(loop_dir, 60.0)
    return out
