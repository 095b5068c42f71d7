"""``rta sim``: the closed loop in one process, no sockets.

The mock autopilot's flight (plant, nominal controller, ground truth) and the
safety filter run in one loop at the setpoint rate. The filter sees traffic as it
would over ADS-B: positions and velocities at the setpoint's instant, with the
radius the RTA assumes (``rta.traffic_radius_m``), not the true one.
"""

from dataclasses import dataclass

from fixedwing.mission import Mission
from rta.filter.nearby import TrafficSnapshot
from rta.filter.safety_filter import FilterResult, SafetyFilter
from sim_autopilot.flight import Flight

__all__ = ["SimulationRun", "simulate"]


@dataclass
class SimulationRun:
    """A finished in-process flight: the result document and what produced it."""

    result: dict
    flight: Flight
    steps: list[FilterResult]


def simulate(mission: Mission, keep_steps: bool = False) -> SimulationRun:
    """Fly ``mission`` with the filter named by ``mission.rta.filter``.

    Parameters
    ----------
    keep_steps : bool
        Keep every :class:`FilterResult` (for plots of ``h(t)``); off by default.
    """
    flight = Flight(mission)
    safety = SafetyFilter.from_mission(mission)
    steps: list[FilterResult] = []
    while not flight.done:
        nominal = flight.nominal()
        icao, positions, velocities = flight.world.traffic_state(flight.t_s)
        outcome = safety.step(
            flight.t_s,
            flight.x,
            nominal.u,
            nominal.yaw_rate_radps,
            TrafficSnapshot(icao, positions, velocities),
        )
        if outcome.infeasible:
            flight.recorder.infeasible_steps += 1
        if keep_steps:
            steps.append(outcome)
        flight.fly(outcome.u, nominal)
    return SimulationRun(flight.result(mission.rta.filter), flight, steps)
