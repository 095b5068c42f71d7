"""The mock autopilot process: the flight, on a MAVLink link, in real time or lockstep.

Life cycle: :meth:`MockAutopilot.run` connects, waits (bounded) for the RTA before
take-off, flies one control step at a time and writes the result when the flight
ends or a stop is requested (signal handlers only call :meth:`request_stop`).

One control step at simulated time ``t_k`` (every ``1 / sim.telemetry_hz``):

1. send ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT and VFR_HUD for ``t_k``,
   then the due ADSB_VEHICLE messages (traffic at ``t_k``), then ATTITUDE_TARGET
   with ``time_boot_ms`` the boot clock at ``t_k`` (``t_k`` itself unless the RTA kept
   the autopilot waiting before take-off): the nominal setpoint the RTA answers;
2. read the link until the step's deadline, offering every SET_ATTITUDE_TARGET to
   the :class:`~sim_autopilot.offboard.OffboardGate`;
3. fly the control period with the RTA's setpoint if it is fresh, else with the
   nominal one (and count a failsafe event when control is lost).

The deadline (DESIGN.md section 6): in real time, the wall-clock instant of
``t_{k+1}`` (divided by ``--speed``); when the autopilot has fallen behind that
schedule, it still gives a live RTA :data:`MIN_ANSWER_WINDOW_S` and moves on as soon
as the answer arrives, so its own lateness is not counted as the RTA's miss. In
lockstep, the step ends as soon as the RTA's answer to this ATTITUDE_TARGET
arrives, or after ``sim.lockstep_timeout_s`` (a missed step). After a miss the wait
is cut to :data:`RECOVERY_FACTOR` times the slowest of the RTA's recent answer times
(at least :data:`RETRY_WAIT_S`; a late answer to the step before counts with its own
delay), until :data:`RECOVERY_STEPS` answers in a row are on time: an RTA that skips
steps costs a short wait per miss, and a slow one that missed once is still waited
for long enough to be on time again. While no message from the RTA has been heard for
:data:`RTA_SILENCE_S` the autopilot does not wait at all, so a dead RTA costs
seconds, not minutes; a restarted one is waited for again.

Busy polling (``busy_poll_s``; the command line's default in lockstep on a machine
with two CPUs or more): after sending a step, the autopilot reads the link without
blocking for that long before it waits in the kernel, so an answer that comes within
it is handled on a warm CPU (:mod:`mavio.busypoll`).
"""

import collections
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import Mission
from mavio import MavEndpoint
from mavio.busypoll import BusyWindow
from mavio.ratelimit import RateLimitedLog
from sim_autopilot import telemetry
from sim_autopilot.controller import NominalCommand
from sim_autopilot.flight import Flight
from sim_autopilot.metrics import write_result
from sim_autopilot.offboard import OffboardGate

__all__ = [
    "AutopilotOptions",
    "MockAutopilot",
    "MIN_ANSWER_WINDOW_S",
    "RETRY_WAIT_S",
    "RTA_SILENCE_S",
]

log = logging.getLogger("sim_autopilot")

RETRY_WAIT_S = 0.02
RECOVERY_FACTOR = 2.0
RECOVERY_STEPS = 50
MIN_ANSWER_WINDOW_S = 0.005
RTA_SILENCE_S = 2.0
_PREFLIGHT_REPEAT_S = 0.2
#: After the last step, how long (s) the autopilot still reads what the RTA sent with its
#: last answer: the reports (RTA_INFEAS) follow the command, and in lockstep the step
#: ends at the command, so the last step's count was lost (one infeasible step short of
#: ``rta sim``).
_LAST_REPORTS_S = 0.02
_HEARTBEAT_PERIOD_S = 1.0
_ORIGIN_PERIOD_S = 1.0
_INFEASIBLE_NAME = "RTA_INFEAS"


@dataclass(frozen=True)
class AutopilotOptions:
    """How to run the mock autopilot (the ``sim-autopilot`` command line).

    Attributes
    ----------
    listen_url : str
        pymavlink-style URL of the link (``udpin:127.0.0.1:14560``).
    lockstep : bool
        Advance only when the RTA has answered (or timed out).
    speed : float
        Real-time factor when not in lockstep.
    wait_rta_s : float
        Longest wall-clock wait for the RTA's first answer before take-off.
    result_path, trace_path : Path or None
        Where to write the result JSON and the ``.npz`` trace.
    signing_key : bytes or None
        MAVLink 2 signing key; unsigned or wrongly signed input is then dropped.
    busy_poll_s : float
        After sending a step, read without blocking for this long (s) before waiting
        for the answer in the kernel (:mod:`mavio.busypoll`); 0 always waits there.
    """

    listen_url: str
    lockstep: bool
    speed: float = 1.0
    wait_rta_s: float = 0.0
    result_path: Path | None = None
    trace_path: Path | None = None
    signing_key: bytes | None = None
    busy_poll_s: float = 0.0


class MockAutopilot:
    """A simulated fixed-wing autopilot on a MAVLink link.

    Parameters
    ----------
    mission : Mission
        The mission file (both processes read the same one).
    options : AutopilotOptions
        Link and pacing.
    """

    def __init__(self, mission: Mission, options: AutopilotOptions) -> None:
        self.mission = mission
        self.options = options
        self.flight = Flight(mission, keep_trace=options.trace_path is not None)
        ids = mission.mavlink
        self.origin = mission.origin.geodetic()
        self.gate = OffboardGate.from_mission(mission)
        self.thrust_map = self.gate.thrust_map
        self.link = MavEndpoint(
            options.listen_url,
            ids.system_id,
            ids.autopilot_component_id,
            signing_key=options.signing_key,
        )
        self.rta_infeasible_steps = 0
        self._rejections = RateLimitedLog(log)
        self._stop = False
        self._last_rta_heard = -math.inf
        # lockstep: on-time answers in a row, and the latest answer times (wall, s)
        self._on_time_run = RECOVERY_STEPS
        self._answer_delays: collections.deque[float] = collections.deque(maxlen=RECOVERY_STEPS)
        self._previous_step: tuple[int, float] | None = None  # a missed step: (stamp, sent at)
        self._last_heartbeat = -math.inf
        self._last_origin_s = -math.inf
        self._step = 0
        self._applied = np.zeros(3)
        self._busy = BusyWindow(options.busy_poll_s)

    def request_stop(self) -> None:
        """Ask the loop to end after the current step (safe from a signal handler)."""
        self._stop = True

    def run(self) -> dict:
        """Fly the mission; returns the result document (also written if asked)."""
        try:
            self._preflight()
            wall_start = time.monotonic()
            while not self.flight.done and not self._stop:
                self._control_step(wall_start)
            self._read_until(time.monotonic() + _LAST_REPORTS_S, answer_ms=-1, stop_at_answer=False)
            result = self.result()
            if self.options.result_path is not None:
                write_result(result, self.options.result_path)
            if self.options.trace_path is not None:
                self.flight.save_trace(self.options.trace_path)
            self._send(
                telemetry.statustext(self.link.mav, mavlink2.MAV_SEVERITY_INFO, "flight complete")
            )
            return result
        finally:
            self.link.close()

    def result(self) -> dict:
        """The ground-truth result, with the link's and the gate's counters."""
        recorder = self.flight.recorder
        recorder.failsafe_events = self.gate.failsafe_events
        recorder.infeasible_steps = self.rta_infeasible_steps
        result = self.flight.result(self.mission.rta.filter)
        result["setpoints_accepted"] = self.gate.accepted
        result["setpoints_rejected"] = dict(self.gate.rejected)
        result["link"] = dict(self.link.counters)
        result["lockstep"] = self.options.lockstep
        return result

    # -- steps -------------------------------------------------------------------------------

    def _preflight(self) -> None:
        """Before t = 0, repeat the first step's messages until the RTA answers (bounded).

        They are sent as soon as there is a peer to send them to: a ``udpin`` link
        learns its peers from what it hears, so until the RTA's first message they
        would go nowhere, and waiting out the repeat period after it cost start-up time.
        The boot clock runs meanwhile, :data:`_PREFLIGHT_REPEAT_S` a repeat, and the
        flight starts where it stands (``Flight.boot_offset_ms``): a clock that stood
        still would make the RTA hold ("autopilot clock stopped") and never answer
        once its first answers were lost. Answered at once, the flight starts at 0.
        """
        deadline = time.monotonic() + self.options.wait_rta_s
        nominal = self.flight.nominal()
        repeat_ms = round(_PREFLIGHT_REPEAT_S * 1000.0)
        repeats = 0
        while not self._stop and time.monotonic() < deadline:
            if not self.link.peers:
                self._wait_for_peer(min(deadline, time.monotonic() + _PREFLIGHT_REPEAT_S))
                continue
            self.flight.boot_offset_ms = repeats * repeat_ms
            repeats += 1
            self._send_step(nominal, heartbeat_due=True)
            if self._read_until(
                time.monotonic() + _PREFLIGHT_REPEAT_S,
                answer_ms=self.flight.time_boot_ms,
                stop_at_answer=True,
            ):
                log.info("RTA answered: taking off")
                return
        if self.options.wait_rta_s > 0:
            log.warning(
                "no answer from the RTA after %.1f s: flying own setpoints", self.options.wait_rta_s
            )

    def _wait_for_peer(self, deadline: float) -> None:
        """Handle input until the link has a peer, or until ``deadline`` (wall clock)."""
        while not self._stop and not self.link.peers and time.monotonic() < deadline:
            for msg in self.link.poll(max(deadline - time.monotonic(), 0.0)):
                self._handle(msg, answer_ms=self.flight.time_boot_ms)

    def _control_step(self, wall_start: float) -> None:
        flight = self.flight
        nominal = flight.nominal()
        t_ms = flight.time_boot_ms
        heartbeat_due = time.monotonic() - self._last_heartbeat >= _HEARTBEAT_PERIOD_S
        self._send_step(nominal, heartbeat_due)
        if self.options.lockstep:
            sent = time.monotonic()
            answered = self._read_until(
                sent + self._lockstep_wait(), answer_ms=t_ms, stop_at_answer=True
            )
            if answered:
                self._answer_delays.append(time.monotonic() - sent)
                self._on_time_run += 1
            else:
                self._on_time_run = 0
            self._previous_step = None if answered else (t_ms, sent)
        else:
            next_t = (self._step + 1) * flight.period_steps * flight.dt_s
            scheduled = wall_start + next_t / self.options.speed
            earliest = time.monotonic() + MIN_ANSWER_WINDOW_S
            # behind its own clock, the autopilot still gives a live RTA a short window and
            # moves on as soon as the answer is in; on schedule it keeps the schedule
            late = earliest > scheduled and self._rta_alive()
            answered = self._read_until(
                earliest if late else scheduled, answer_ms=t_ms, stop_at_answer=late
            )
        if not answered:
            flight.recorder.rta_missed_steps += 1
        command = self.gate.command(flight.boot_time_s)
        transition = self.gate.update(flight.boot_time_s)
        if transition is not None:
            severity = (
                mavlink2.MAV_SEVERITY_INFO
                if transition.offboard
                else mavlink2.MAV_SEVERITY_CRITICAL
            )
            log.log(logging.INFO if transition.offboard else logging.WARNING, "%s", transition.text)
            self._send(telemetry.statustext(self.link.mav, severity, transition.text))
        self._applied = flight.fly(nominal.u if command is None else command, nominal)
        self._step += 1

    def _rta_alive(self) -> bool:
        return time.monotonic() - self._last_rta_heard <= RTA_SILENCE_S

    def _lockstep_wait(self) -> float:
        """How long this lockstep step waits for its answer (s); see the module docstring."""
        if not self._rta_alive():
            return 0.0
        timeout = self.mission.sim.lockstep_timeout_s
        if self._on_time_run >= RECOVERY_STEPS:
            return timeout
        slowest = max(self._answer_delays, default=0.0)
        return min(timeout, max(RETRY_WAIT_S, RECOVERY_FACTOR * slowest))

    def _send_step(self, nominal: NominalCommand, heartbeat_due: bool) -> None:
        mav = self.link.mav
        if heartbeat_due:
            self._last_heartbeat = time.monotonic()
            self._send(telemetry.heartbeat(mav, self.gate.offboard))
        if heartbeat_due or self.flight.t_s - self._last_origin_s >= _ORIGIN_PERIOD_S:
            self._send_origin()
        for msg in telemetry.step_messages(
            mav, self.flight, nominal, self._applied, self._step, self.origin, self.thrust_map
        ):
            self._send(msg)
        self._busy.open()

    def _send_origin(self) -> None:
        self._last_origin_s = self.flight.t_s
        for msg in telemetry.origin_messages(
            self.link.mav, self.origin, self.flight.time_boot_ms * 1000
        ):
            self._send(msg)

    def _read_until(self, deadline: float, answer_ms: int, stop_at_answer: bool) -> bool:
        """Handle input until ``deadline`` (wall clock), or until the answer if asked to."""
        answered = False
        while True:
            remaining = max(deadline - time.monotonic(), 0.0)
            for msg in self.link.poll(self._busy.timeout(remaining)):
                answered |= self._handle(msg, answer_ms)
            if self._stop or time.monotonic() >= deadline or (answered and stop_at_answer):
                return answered

    def _handle(self, msg: mavlink2.MAVLink_message, answer_ms: int) -> bool:
        """Dispatch one message; True when it is the accepted answer to ``answer_ms``."""
        kind = msg.get_type()
        if self.gate.is_rta(msg):
            self._last_rta_heard = time.monotonic()
        if kind == "SET_ATTITUDE_TARGET":
            if self.gate.offer(msg, self.flight.boot_time_s):
                previous = self._previous_step
                if previous is not None and msg.time_boot_ms == previous[0]:
                    # the step before's answer, late: how slow the RTA is now
                    self._answer_delays.append(time.monotonic() - previous[1])
                    self._previous_step = None
                return msg.time_boot_ms == answer_ms
            reason = self.gate.last_rejection
            self._rejections.warning(
                reason,
                "SET_ATTITUDE_TARGET from %d/%d refused: %s (%d so far)",
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                reason,
                self.gate.rejected[reason],
            )
            return False
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(msg)
        elif kind == "NAMED_VALUE_INT" and self.gate.is_rta(msg):
            name = msg.name.decode("ascii", "replace") if isinstance(msg.name, bytes) else msg.name
            if name.rstrip("\x00") == _INFEASIBLE_NAME:
                self.rta_infeasible_steps = max(self.rta_infeasible_steps, int(msg.value))
        return False

    def _command(self, msg: mavlink2.MAVLink_message) -> None:
        """Answer MAV_CMD_REQUEST_MESSAGE for the NED origin; refuse other commands.

        COMMAND_LONG and COMMAND_INT alike: both carry the requested id in ``param1``.
        """
        if msg.target_system not in (
            0,
            self.mission.mavlink.system_id,
        ) or msg.target_component not in (
            0,
            self.mission.mavlink.autopilot_component_id,
        ):
            return
        requested = round(msg.param1) if math.isfinite(msg.param1) else -1
        origin_ids = (
            mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
            mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
        )
        accepted = msg.command == mavlink2.MAV_CMD_REQUEST_MESSAGE and requested in origin_ids
        result = mavlink2.MAV_RESULT_ACCEPTED if accepted else mavlink2.MAV_RESULT_UNSUPPORTED
        self._send(
            self.link.mav.command_ack_encode(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )
        if accepted:
            self._send_origin()

    def _send(self, msg: mavlink2.MAVLink_message) -> None:
        self.link.send(msg)
