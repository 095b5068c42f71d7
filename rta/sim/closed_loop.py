"""``rta sim``: the closed loop in one process, no sockets.

The same pieces as ``rta loopback``, with messages handed over in memory: the mock
autopilot's flight (plant, nominal controller, ground truth) produces each control
step's messages (:func:`sim_autopilot.telemetry.step_messages`), the daemon's
:class:`~rta.daemon.core.RTACore` answers them, and the autopilot's
:class:`~sim_autopilot.offboard.OffboardGate` decides what is flown. Every message
is rounded as the wire rounds it (:func:`rta.sim.wire.across_the_wire`), so the
filter sees exactly what the daemon would see in a lockstep loopback run: float32
telemetry, degE7/mm/cm ADS-B reports at ``sim.adsb_hz`` predicted with constant
velocity, and the radius the RTA assumes for traffic. (GLOBAL_POSITION_INT, which
the RTA does not read, is left out: its geodetic conversion would cost a fifth of
the run.)
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import Mission
from rta.daemon.core import RTACore
from rta.filter.safety_filter import FilterResult
from rta.sim.wire import across_the_wire
from sim_autopilot import telemetry
from sim_autopilot.flight import Flight
from sim_autopilot.offboard import OffboardGate

__all__ = ["SimulationRun", "simulate"]


@dataclass
class SimulationRun:
    """A finished in-process flight: the result document and what produced it."""

    result: dict
    flight: Flight
    steps: list[FilterResult]


def simulate(
    mission: Mission,
    keep_steps: bool = False,
    keep_trace: bool = True,
    stop: Callable[[], bool] | None = None,
) -> SimulationRun:
    """Fly ``mission`` with the filter named by ``mission.rta.filter``.

    Parameters
    ----------
    keep_steps : bool
        Keep every :class:`FilterResult` (for plots of ``h(t)``); off by default.
    keep_trace : bool
        Record the flight for :meth:`Flight.trace` (plots, analysis).
    stop : callable, optional
        Asked before each control step; True ends the flight there (the result says
        ``completed`` false, with ``duration_s`` the time flown).
    """
    flight = Flight(mission, keep_trace=keep_trace)
    core = RTACore(mission)
    ids = mission.mavlink
    mav = mavlink2.MAVLink(None, ids.system_id, ids.autopilot_component_id)
    gate = OffboardGate.from_mission(mission)
    thrust_map = gate.thrust_map
    origin = mission.origin.geodetic()
    for msg in telemetry.origin_messages(mav, origin, 0):
        _deliver(core, msg, gate, flight.boot_time_s, flight.time_boot_ms)
    steps: list[FilterResult] = []
    applied = np.zeros(3)
    step = 0
    while not flight.done and not (stop is not None and stop()):
        nominal = flight.nominal()
        messages = telemetry.step_messages(
            mav, flight, nominal, applied, step, origin, thrust_map, global_position=False
        )
        answered = False
        for msg in messages:
            answered |= _deliver(core, msg, gate, flight.boot_time_s, flight.time_boot_ms)
            if keep_steps and core.last_answer is not None:
                steps.append(core.last_answer.result)
        if not answered:  # the core held: counted as the autopilot counts it
            flight.recorder.rta_missed_steps += 1
        command = gate.command(flight.boot_time_s)
        gate.update(flight.boot_time_s)
        applied = flight.fly(nominal.u if command is None else command, nominal)
        step += 1
    flight.recorder.infeasible_steps = core.infeasible_steps
    flight.recorder.failsafe_events = gate.failsafe_events
    return SimulationRun(flight.result(mission.rta.filter), flight, steps)


def _deliver(
    core: RTACore, msg: mavlink2.MAVLink_message, gate: OffboardGate, t_s: float, answer_ms: int
) -> bool:
    """Autopilot to RTA and the RTA's setpoint back, as the wire would carry them.

    True when the gate accepted a setpoint echoing ``answer_ms``: the step's answer.
    """
    ids = core.mission.mavlink
    answered = False
    for reply in core.handle(across_the_wire(msg, ids.system_id, ids.autopilot_component_id)):
        if reply.get_type() == "SET_ATTITUDE_TARGET":
            setpoint = across_the_wire(reply, ids.system_id, ids.rta_component_id)
            answered |= gate.offer(setpoint, t_s) and setpoint.time_boot_ms == answer_ms
    return answered
