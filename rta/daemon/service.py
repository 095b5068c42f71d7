"""``rta daemon``: the RTA core on a MAVLink link, with logs and a life cycle.

Life cycle: :meth:`RTADaemon.run` opens the link, announces itself (HEARTBEAT, type
ONBOARD_CONTROLLER, autopilot INVALID, component 191 by default), then loops: read
the link, hand each message to the :class:`~rta.daemon.core.RTACore` and send its
replies, and do the periodic work (heartbeat, autopilot watchdog, track expiry)
until a stop is requested (signal handlers only call :meth:`request_stop`, which also
ends a wait for input at once: :mod:`mavio.wakeup`); then it closes the link and the
logs.

The heartbeat goes out once a second, and every 0.1 s until the autopilot is first
heard: an autopilot listening on ``udpin`` learns where the daemon is from what it
receives, so a heartbeat sent before its socket was open is lost, and waiting a
whole second for the next one delayed every start in which the daemon came up first.
While the NED origin is unknown it is requested once a second, and at once when it is
lost (an autopilot reboot drops it), so a rebooted autopilot is served again without
waiting out the period. The watchdog runs once a second; while nothing at all has come
from the autopilot it warns after 3 s and every 10 s (a wrong port, URL or ids would
otherwise only show as silence).

Logs, when a log directory is given: every message received and sent in a
``.tlog`` (readable by pymavlink's ``mavlogdump.py``) and every intervention as a
JSON line (:mod:`rta.daemon.logs`). Both are buffered; every pass of the loop
flushes whichever has had records waiting for half a second, and stopping closes
them, so a stop by signal loses nothing and a killed daemon at most the last 0.5 s.

Busy polling (``busy_poll_s``, off by default): after input, the daemon reads without
blocking for that long before it waits in the kernel again (:mod:`mavio.busypoll`).
For a lockstep simulation, whose next message comes within a millisecond, and for a
companion computer with a CPU to spare; ``rta loopback`` turns it on in lockstep.

On stopping, the daemon logs its counters, with its answer time as gauges
(``answer_us_median``, ``answer_us_p99``, ``answer_us_max``: from its poll seeing
input to the command written, :mod:`rta.daemon.timing`) and the filter step's share
of it (``filter_us_median``, ``filter_us_p99``, ``filter_us_max``).

Inline mode (``upstream_url``): the daemon sits between an offboard controller and
the autopilot, as a router that filters. Everything from the autopilot's link is
also passed on to the controller unchanged (its telemetry, heartbeats, status), so
the controller sees the vehicle as if it were connected to it. From the controller,
SET_ATTITUDE_TARGET is filtered (:meth:`RTACore.handle_upstream`) and the command
goes to the autopilot from the daemon's own ids; the other offboard setpoint and
control messages (:data:`UNFILTERED_SETPOINTS`) are not passed on, since they would
steer the aircraft around the filter: they are counted
(``upstream_unfiltered_setpoint``), logged and reported to the controller in a
STATUSTEXT at most every 2 s. Everything else (heartbeats, commands, parameters,
missions) is passed on to the autopilot unchanged. The daemon's heartbeats and
reports go to both links. Both links use the mission's signing key, if any.
"""

import logging
import math
import select
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.errors import ConfigError
from fixedwing.mission import Mission
from mavio import MavEndpoint, TlogWriter
from mavio.busypoll import BusyWindow
from mavio.wakeup import Wakeup
from rta.daemon.core import RTACore
from rta.daemon.logs import InterventionLog
from rta.daemon.timing import AnswerTimes

__all__ = ["DaemonOptions", "RTADaemon", "UNFILTERED_SETPOINTS"]

log = logging.getLogger("rta.daemon")

_HEARTBEAT_PERIOD_S = 1.0
_ANNOUNCE_PERIOD_S = 0.1  # heartbeat period until the autopilot is first heard
#: How often GPS_GLOBAL_ORIGIN is asked for while HOME_POSITION stands in for it (s).
_ORIGIN_AGAIN_PERIOD_S = 5.0
#: Wall time between requests for own-state streams that come too slowly (s).
_STREAM_REQUEST_PERIOD_S = 2.0
_POLL_S = 0.05
#: Vehicle time between expiries of the traffic table (s): on the vehicle's clock, as the
#: tracks age. With a wall-clock period, a lockstep flight at 30x real time counted an
#: expired track up to 15 s of flight late, or not at all if the flight ended first
#: (the filter never used it: a snapshot leaves stale tracks out).
_EXPIRE_PERIOD_S = 0.5
_UNFILTERED_REPORT_PERIOD_S = 2.0
#: Never heard from the autopilot: warn after this long (s), then every period.
_UNHEARD_WARN_AFTER_S = 3.0
_UNHEARD_WARN_PERIOD_S = 10.0
#: What the daemon says that the controller also hears in inline mode.
_TO_CONTROLLER = frozenset({"HEARTBEAT", "STATUSTEXT", "NAMED_VALUE_INT"})
#: Offboard setpoint and control messages that inline mode does not pass on: the
#: autopilot would fly them around the filter. SET_GPS_GLOBAL_ORIGIN would move the
#: frame the filter's map and traffic are in, and every HIL_ message (simulated
#: sensors and actuators, :data:`_SIMULATION_PREFIX`) is refused too.
UNFILTERED_SETPOINTS = frozenset(
    {
        "SET_POSITION_TARGET_LOCAL_NED",
        "SET_POSITION_TARGET_GLOBAL_INT",
        "SET_ACTUATOR_CONTROL_TARGET",
        "MANUAL_CONTROL",
        "MANUAL_SETPOINT",
        "RC_CHANNELS_OVERRIDE",
        "SET_GPS_GLOBAL_ORIGIN",
    }
)
_SIMULATION_PREFIX = "HIL_"
#: Commands (COMMAND_LONG, COMMAND_INT) that inline mode does not pass on: position,
#: altitude and heading targets and actuator outputs the autopilot would fly without
#: the filter. Mode changes, return-to-launch and landing pass: the operator must keep
#: them. A MISSION_ITEM or MISSION_ITEM_INT with ``current = 2`` (ArduPilot's guided
#: "fly to") is refused too (:data:`_GUIDED_GO_TO`); mission uploads pass.
UNFILTERED_COMMANDS = frozenset(
    {
        mavlink2.MAV_CMD_DO_REPOSITION,
        mavlink2.MAV_CMD_DO_ORBIT,
        mavlink2.MAV_CMD_DO_CHANGE_ALTITUDE,
        mavlink2.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
        mavlink2.MAV_CMD_GUIDED_CHANGE_HEADING,
        mavlink2.MAV_CMD_DO_SET_SERVO,
        mavlink2.MAV_CMD_DO_REPEAT_SERVO,
        mavlink2.MAV_CMD_DO_SET_ACTUATOR,
        mavlink2.MAV_CMD_DO_MOTOR_TEST,
    }
)
_GUIDED_GO_TO = 2


@dataclass(frozen=True)
class DaemonOptions:
    """How to run the daemon (the ``rta daemon`` command line).

    Attributes
    ----------
    autopilot_url : str
        Link to the autopilot (default ``mavlink.rta_url``).
    log_dir : Path or None
        Where the ``.tlog`` and the intervention log go; None: no file logs.
    signing_key : bytes or None
        MAVLink 2 signing key (both links).
    upstream_url : str or None
        Inline mode: the offboard controller's link; None: answer the autopilot's
        ATTITUDE_TARGET.
    busy_poll_s : float
        After input, read without blocking for this long (s) before waiting again
        (:mod:`mavio.busypoll`); 0 always waits in the kernel.
    """

    autopilot_url: str
    log_dir: Path | None = None
    signing_key: bytes | None = None
    upstream_url: str | None = None
    busy_poll_s: float = 0.0


class RTADaemon:
    """The run-time assurance service for one aircraft.

    Parameters
    ----------
    mission : Mission
        The mission file (filter, vehicle, map, identities).
    options : DaemonOptions
        Link and logs.
    """

    def __init__(self, mission: Mission, options: DaemonOptions) -> None:
        self.mission = mission
        self.options = options
        self.core = RTACore(mission, inline=options.upstream_url is not None)
        ids = mission.mavlink
        self.link = MavEndpoint(
            options.autopilot_url,
            ids.system_id,
            ids.rta_component_id,
            signing_key=options.signing_key,
        )
        self.upstream: MavEndpoint | None = None
        if options.upstream_url is not None:
            try:
                self.upstream = MavEndpoint(
                    options.upstream_url,
                    ids.system_id,
                    ids.rta_component_id,
                    signing_key=options.signing_key,
                )
            except Exception:
                self.link.close()
                raise
        self._last_unfiltered_report = -math.inf
        self._tlog: TlogWriter | None = None
        self._interventions: InterventionLog | None = None
        if options.log_dir is not None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            log_dir = Path(options.log_dir)
            try:
                log_dir.mkdir(parents=True, exist_ok=True)
                # append: a daemon restarted within the same second keeps the last one's log
                self._tlog = TlogWriter(log_dir / f"rta-{stamp}.tlog", append=True)
                self._interventions = InterventionLog(log_dir / f"interventions-{stamp}.jsonl")
            except OSError as exc:
                self.link.close()
                if self.upstream is not None:
                    self.upstream.close()
                raise ConfigError(
                    f"log directory {str(log_dir)!r}: cannot write the daemon's logs: "
                    f"{exc.strerror or exc}"
                ) from exc
        self._stop = False
        self._wakeup = Wakeup()
        # an endpoint's descriptor is fixed for its life (MavEndpoint.fileno): one list
        self._waits = [self.link.fileno(), self._wakeup.fileno()]
        if self.upstream is not None:
            self._waits.append(self.upstream.fileno())
        self._last_heartbeat = -math.inf
        self._last_check = -math.inf
        self._last_origin_request = -math.inf
        self._last_stream_request = -math.inf
        self._last_expire_vehicle_s = -math.inf
        self._last_autopilot_wall = -math.inf
        self._started = time.monotonic()
        self._last_unheard_warning = -math.inf
        self._answer_times = AnswerTimes()

    def request_stop(self) -> None:
        """Ask the loop to end, at once if it is waiting (safe from a signal handler)."""
        self._stop = True
        self._wakeup.wake()

    def run(self) -> None:
        """Serve until :meth:`request_stop`."""
        ids = self.mission.mavlink
        log.info(
            "RTA daemon (%s filter) on %s, system %d component %d",
            self.mission.rta.filter,
            self.options.autopilot_url,
            ids.system_id,
            ids.rta_component_id,
        )
        if self.upstream is not None:
            log.info("inline: filtering SET_ATTITUDE_TARGET from %s", self.options.upstream_url)
        if self.options.busy_poll_s > 0.0:
            log.info("busy polling for %g ms after input", self.options.busy_poll_s * 1000.0)
        busy = BusyWindow(self.options.busy_poll_s)
        try:
            while not self._stop:
                self._periodic()
                if self._poll(busy.timeout(_POLL_S)):
                    busy.open()
        finally:
            self.close()

    def _poll(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for input on either link or a stop, then read both.

        True if any message came. A stop request ends the wait at once (:mod:`mavio.wakeup`).
        """
        try:
            select.select(self._waits, [], [], timeout_s)
        except (OSError, ValueError):
            time.sleep(timeout_s)  # each endpoint's own poll counts the failure
        messages = self.link.poll(0.0)
        for msg in messages:
            self._receive(msg)
        if self.upstream is None:
            return bool(messages)
        upstream_messages = self.upstream.poll(0.0)
        for msg in upstream_messages:
            self._receive_upstream(msg, self.upstream)
        return bool(messages or upstream_messages)

    def close(self) -> None:
        """Close the links and the logs."""
        self.link.close()
        if self.upstream is not None:
            self.upstream.close()
        self._wakeup.close()
        if self._tlog is not None:
            self._tlog.close()
        if self._interventions is not None:
            self._interventions.close()
        counters = self.core.summary()
        counters.update(self._answer_times.gauges())
        counters.update(self.core.filter_times.gauges())
        log.info("RTA daemon stopped: %s; link %s", counters, dict(self.link.counters))
        if self.upstream is not None:
            log.info("upstream link %s", dict(self.upstream.counters))

    def _receive(self, msg: mavlink2.MAVLink_message) -> None:
        self._record(msg)
        if self.upstream is not None:
            self.upstream.forward(msg)
        if (msg.get_srcSystem(), msg.get_srcComponent()) == (
            self.core.system_id,
            self.core.autopilot_component_id,
        ):
            self._last_autopilot_wall = time.monotonic()
        self._reply(self.core.handle(msg), self.link.wait_ended_s)

    def _receive_upstream(self, msg: mavlink2.MAVLink_message, upstream: MavEndpoint) -> None:
        """One message from the offboard controller (inline mode)."""
        self._record(msg)
        kind = msg.get_type()
        command = msg.command if kind in ("COMMAND_LONG", "COMMAND_INT") else None
        if kind == "SET_ATTITUDE_TARGET":
            self._reply(self.core.handle_upstream(msg), upstream.wait_ended_s)
        elif command in UNFILTERED_COMMANDS:
            name = mavlink2.enums["MAV_CMD"][command].name.removeprefix("MAV_CMD_")
            self._refuse_upstream(f"{kind} {name}")
            # denied, so that the controller does not wait for an answer or resend
            upstream.send(
                self.link.mav.command_ack_encode(
                    command,
                    mavlink2.MAV_RESULT_DENIED,
                    0,
                    0,
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                )
            )
        elif (
            kind in UNFILTERED_SETPOINTS
            or kind.startswith(_SIMULATION_PREFIX)
            or (kind in ("MISSION_ITEM", "MISSION_ITEM_INT") and msg.current == _GUIDED_GO_TO)
        ):
            self._refuse_upstream(kind)
        else:
            self.link.forward(msg)

    def _refuse_upstream(self, what: str) -> None:
        """Count a controller message not passed on; report it at most every 2 s."""
        self.core.count(
            "upstream_unfiltered_setpoint",
            f"{what} from the controller not passed on: only SET_ATTITUDE_TARGET is filtered",
        )
        now = time.monotonic()
        if now - self._last_unfiltered_report >= _UNFILTERED_REPORT_PERIOD_S:
            self._last_unfiltered_report = now
            self._send(self.core.status(mavlink2.MAV_SEVERITY_WARNING, f"RTA refused {what}"))

    def _reply(self, replies: list[mavlink2.MAVLink_message], started_s: float) -> None:
        """Send the core's replies; a command ends the answer time begun at ``started_s``."""
        answer = self.core.last_answer
        for i, reply in enumerate(replies):
            # the command comes first (RTACore.answer): its send ends the answer time
            self._send(reply, answer_started_s=started_s if i == 0 and answer is not None else None)
        if (
            answer is not None
            and (answer.result.intervened or answer.result.violated)
            and self._interventions is not None
        ):
            self._interventions.write(answer.setpoint.time_boot_ms, answer.result)

    def _periodic(self) -> None:
        if self._tlog is not None:
            self._tlog.flush_if_due()
        if self._interventions is not None:
            self._interventions.flush_if_due()
        now = time.monotonic()
        heard = math.isfinite(self._last_autopilot_wall)
        if now - self._last_heartbeat >= (_HEARTBEAT_PERIOD_S if heard else _ANNOUNCE_PERIOD_S):
            self._last_heartbeat = now
            self._send(
                self.link.mav.heartbeat_encode(
                    mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink2.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink2.MAV_STATE_ACTIVE,
                )
            )
        # once a second while the origin is unknown (at once after a reboot); while
        # HOME_POSITION stands in, GPS_GLOBAL_ORIGIN every few seconds
        period = _HEARTBEAT_PERIOD_S if self.core.origin is None else _ORIGIN_AGAIN_PERIOD_S
        self._last_origin_request = self._request_if_due(
            now, self._last_origin_request, period, self.core.origin_requests
        )
        self._last_stream_request = self._request_if_due(
            now, self._last_stream_request, _STREAM_REQUEST_PERIOD_S, self.core.stream_requests
        )
        if now - self._last_check >= _HEARTBEAT_PERIOD_S:
            self._last_check = now
            if not heard:
                self._warn_if_unheard(now)
            silent = now - self._last_autopilot_wall
            if heard and silent > self.core.stale_after_s:
                for reply in self.core.hold(
                    "autopilot_silent",
                    f"no autopilot telemetry for {silent:.1f} s",
                    f" (rta.stale_after_s = {self.core.stale_after_s:g} s)",
                ):
                    self._send(reply)
        vehicle_s = self.core.own.latest_vehicle_time_s
        # due after a period of vehicle time, and at once when the clock went back (reboot)
        if math.isfinite(vehicle_s) and not (
            0.0 <= vehicle_s - self._last_expire_vehicle_s < _EXPIRE_PERIOD_S
        ):
            self._last_expire_vehicle_s = vehicle_s
            expired = self.core.traffic.expire(vehicle_s)
            if expired:
                timeout_s = self.core.traffic.timeout_s
                self.core.count(
                    "tracks_expired",
                    f"{expired} ADS-B track(s) not heard for {timeout_s:g} s "
                    "(rta.track_timeout_s) dropped",
                    n=expired,
                )

    def _request_if_due(
        self,
        now: float,
        last_s: float,
        period_s: float,
        requests: Callable[[], list[mavlink2.MAVLink_message]],
    ) -> float:
        """Send what ``requests()`` gives once ``period_s`` has passed since ``last_s``.

        Returns the wall time (s) of the last sending: ``now`` if anything went out.
        """
        if now - last_s < period_s:
            return last_s
        out = requests()
        for request in out:
            self._send(request)
        return now if out else last_s

    def _warn_if_unheard(self, now: float) -> None:
        """Say so while nothing has come from the autopilot: a wrong link, URL or ids."""
        if now - self._started < _UNHEARD_WARN_AFTER_S:
            return
        if now - self._last_unheard_warning < _UNHEARD_WARN_PERIOD_S:
            return
        self._last_unheard_warning = now
        log.warning(
            "nothing heard from the autopilot %d/%d on %s for %.0f s (%d messages from other "
            "senders): check the link URL and mavlink.system_id, mavlink.autopilot_component_id",
            self.core.system_id,
            self.core.autopilot_component_id,
            self.options.autopilot_url,
            now - self._started,
            self.link.counters.get("rx_messages", 0),
        )

    def _send(self, msg: mavlink2.MAVLink_message, answer_started_s: float | None = None) -> None:
        """Send and log ``msg``; ``answer_started_s``: it is a setpoint's command, time it.

        Everything goes to the autopilot; in inline mode heartbeats and reports
        (:data:`_TO_CONTROLLER`) go to the controller too.
        """
        self.link.send(msg)
        if answer_started_s is not None:
            self._answer_times.add(time.perf_counter() - answer_started_s)
        if self.upstream is not None and msg.get_type() in _TO_CONTROLLER:
            self.upstream.send(msg)
        self._record(msg)

    def _record(self, msg: mavlink2.MAVLink_message) -> None:
        if self._tlog is not None:
            self._tlog.write(msg)
