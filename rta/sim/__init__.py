"""``rta sim``: the closed loop in one process."""

from rta.sim.closed_loop import SimulationRun, simulate

__all__ = ["SimulationRun", "simulate"]
