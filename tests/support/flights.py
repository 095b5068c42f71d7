"""In-process flights shared by test modules: each (mission file, filter) flown once.

Several modules compare against, or check, the same ``rta sim`` flights (the closed
loop's own checks, the loopback and inline agreement tests); a flight is
deterministic, so the first module to ask flies it and the others read it. Readers
must not change what they get.
"""

from functools import cache
from pathlib import Path

from fixedwing.mission import load_mission
from rta.sim.closed_loop import SimulationRun, simulate

__all__ = ["simulated"]


@cache
def simulated(path: Path, filter_name: str) -> SimulationRun:
    """``rta sim`` of the mission file ``path`` with ``filter_name``, every step kept."""
    return simulate(load_mission(path).with_filter(filter_name), keep_steps=True)
