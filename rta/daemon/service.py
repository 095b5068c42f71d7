"""``rta daemon``: the RTA core on a MAVLink link, with logs and a life cycle.

Life cycle: :meth:`RTADaemon.run` opens the link, announces itself (HEARTBEAT, type
ONBOARD_CONTROLLER, autopilot INVALID, component 191 by default), then loops: read
the link, hand each message to the :class:`~rta.daemon.core.RTACore` and send its
replies, and do the periodic work (heartbeat, autopilot watchdog, track expiry)
until a stop is requested (signal handlers only call :meth:`request_stop`); then it
closes the link and the logs.

The heartbeat goes out once a second, and every 0.1 s until the autopilot is first
heard: an autopilot listening on ``udpin`` learns where the daemon is from what it
receives, so a heartbeat sent before its socket was open is lost, and waiting a
whole second for the next one delayed every start in which the daemon came up first.
Origin requests and the watchdog keep the one-second period.

Logs, when a log directory is given: every message received and sent in a
``.tlog`` (readable by pymavlink's ``mavlogdump.py``) and every intervention as a
JSON line (:mod:`rta.daemon.logs`). Both are buffered; every pass of the loop
flushes whichever has had records waiting for half a second, and stopping closes
them, so a stop by signal loses nothing and a killed daemon at most the last 0.5 s.

On stopping, the daemon logs its counters, with its answer time as gauges
(``answer_us_median``, ``answer_us_p99``, ``answer_us_max``: from its poll seeing
input to the command written, :mod:`rta.daemon.timing`).
"""

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.errors import ConfigError
from fixedwing.mission import Mission
from mavio import MavEndpoint, TlogWriter
from rta.daemon.core import RTACore
from rta.daemon.logs import InterventionLog
from rta.daemon.timing import AnswerTimes

__all__ = ["DaemonOptions", "RTADaemon"]

log = logging.getLogger("rta.daemon")

_HEARTBEAT_PERIOD_S = 1.0
_ANNOUNCE_PERIOD_S = 0.1  # heartbeat period until the autopilot is first heard
_POLL_S = 0.05
_EXPIRE_PERIOD_S = 0.5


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
        MAVLink 2 signing key.
    """

    autopilot_url: str
    log_dir: Path | None = None
    signing_key: bytes | None = None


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
        self.core = RTACore(mission)
        ids = mission.mavlink
        self.link = MavEndpoint(
            options.autopilot_url,
            ids.system_id,
            ids.rta_component_id,
            signing_key=options.signing_key,
        )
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
                raise ConfigError(
                    f"log directory {str(log_dir)!r}: cannot write the daemon's logs: "
                    f"{exc.strerror or exc}"
                ) from exc
        self._stop = False
        self._last_heartbeat = -math.inf
        self._last_check = -math.inf
        self._last_expire = -math.inf
        self._last_autopilot_wall = -math.inf
        self._answer_times = AnswerTimes()

    def request_stop(self) -> None:
        """Ask the loop to end (safe from a signal handler)."""
        self._stop = True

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
        try:
            while not self._stop:
                self._periodic()
                for msg in self.link.poll(_POLL_S):
                    self._receive(msg)
        finally:
            self.close()

    def close(self) -> None:
        """Close the link and the logs."""
        self.link.close()
        if self._tlog is not None:
            self._tlog.close()
        if self._interventions is not None:
            self._interventions.close()
        counters = self.core.summary()
        counters.update(self._answer_times.gauges())
        log.info("RTA daemon stopped: %s; link %s", counters, dict(self.link.counters))

    def _receive(self, msg: mavlink2.MAVLink_message) -> None:
        self._record(msg)
        if (msg.get_srcSystem(), msg.get_srcComponent()) == (
            self.core.system_id,
            self.core.autopilot_component_id,
        ):
            self._last_autopilot_wall = time.monotonic()
        replies = self.core.handle(msg)
        answer = self.core.last_answer
        for i, reply in enumerate(replies):
            # the command comes first (RTACore.answer): its send ends the answer time
            self._send(reply, answers=i == 0 and answer is not None)
        if answer is not None and answer.result.intervened and self._interventions is not None:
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
        if now - self._last_check >= _HEARTBEAT_PERIOD_S:
            self._last_check = now
            if self.core.origin is None:
                for request in self.core.origin_requests():
                    self._send(request)
            silent = now - self._last_autopilot_wall
            if heard and silent > self.core.stale_after_s:
                for reply in self.core.hold(
                    "autopilot_silent", f"no autopilot telemetry for {silent:.1f} s"
                ):
                    self._send(reply)
        if now - self._last_expire >= _EXPIRE_PERIOD_S:
            self._last_expire = now
            expired = self.core.traffic.expire(self.core.own.latest_vehicle_time_s)
            if expired:
                timeout_s = self.core.traffic.timeout_s
                self.core.count(
                    "tracks_expired",
                    f"{expired} ADS-B track(s) not heard for {timeout_s:g} s dropped",
                    n=expired,
                )

    def _send(self, msg: mavlink2.MAVLink_message, answers: bool = False) -> None:
        """Send and log ``msg``; ``answers``: it is a setpoint's command, time the answer."""
        self.link.send(msg)
        if answers:
            self._answer_times.add(time.perf_counter() - self.link.wait_ended_s)
        self._record(msg)

    def _record(self, msg: mavlink2.MAVLink_message) -> None:
        if self._tlog is not None:
            self._tlog.write(msg)
