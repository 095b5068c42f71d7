"""``rta daemon``: filter the autopilot's setpoints through the safety filter, over MAVLink.

Life cycle: :meth:`RTADaemon.run` opens the link, announces itself (HEARTBEAT, type
ONBOARD_CONTROLLER, component 191), then loops: read the link, handle each message,
do the periodic work (heartbeat, watchdog, track expiry) until a stop is requested
(signal handlers only call :meth:`request_stop`); then it closes its logs.

Whom it listens to: own-state telemetry, the NED origin and ATTITUDE_TARGET only
from the configured autopilot (system and component id); ADSB_VEHICLE from any
component of the vehicle's system (an ADS-B receiver, or the autopilot forwarding
one); every other sender of those messages is counted as ``spoofed_source``.

For each ATTITUDE_TARGET (DESIGN.md section 6): once the NED origin is known and
the own state is complete and no older than ``rta.stale_after_s`` on the vehicle's
clock, the setpoint is filtered and SET_ATTITUDE_TARGET is sent to the autopilot,
echoing its ``time_boot_ms``. Otherwise nothing is sent, so the autopilot's own
failsafe acts; the reason is counted, logged and reported once per episode in a
STATUSTEXT. NAMED_VALUE_INT ``RTA_INFEAS`` carries the running count of
infeasible steps whenever it grows.
"""

import logging
import math
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing import dubins
from fixedwing.geodesy import GeodeticOrigin
from fixedwing.mission import Mission
from fixedwing.thrust import ThrustMap
from mavio import MavEndpoint, TlogWriter
from rta.daemon.frame import mission_in_frame
from rta.daemon.logs import InterventionLog
from rta.daemon.own_state import OwnState
from rta.daemon.setpoints import AutopilotSetpoints, DesiredSetpoint, SetpointSource
from rta.daemon.traffic import TrafficTable
from rta.filter.safety_filter import FilterResult, SafetyFilter

__all__ = ["DaemonOptions", "RTADaemon"]

log = logging.getLogger("rta.daemon")

_HEARTBEAT_PERIOD_S = 1.0
_POLL_S = 0.05
_EXPIRE_PERIOD_S = 0.5
_REPORT_PERIOD_S = 2.0
_INFEASIBLE_NAME = b"RTA_INFEAS"
_OWN_STATE_TYPES = frozenset({"ATTITUDE", "LOCAL_POSITION_NED", "VFR_HUD"})
_AUTOPILOT_ONLY = _OWN_STATE_TYPES | {
    "ATTITUDE_TARGET",
    "GPS_GLOBAL_ORIGIN",
    "HOME_POSITION",
    "GLOBAL_POSITION_INT",
    "HEARTBEAT",
}
_TYPE_MASK = mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE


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
        ids = mission.mavlink
        self.system_id = ids.system_id
        self.autopilot_component_id = ids.autopilot_component_id
        thrust = mission.vehicle.thrust
        self.thrust_map = ThrustMap(
            thrust.trim, thrust.accel_at_zero_mps2, thrust.accel_at_full_mps2
        )
        self.source: SetpointSource = AutopilotSetpoints(self.thrust_map)
        self.own = OwnState()
        self.traffic = TrafficTable(mission.rta.max_tracks, mission.rta.track_timeout_s)
        self.stale_after_s = mission.rta.stale_after_s
        self.origin: GeodeticOrigin | None = None
        self.filter: SafetyFilter | None = None
        self.counters: Counter[str] = Counter()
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
            self._tlog = TlogWriter(Path(options.log_dir) / f"rta-{stamp}.tlog")
            self._interventions = InterventionLog(
                Path(options.log_dir) / f"interventions-{stamp}.jsonl"
            )
        self._stop = False
        self._last_heartbeat = -math.inf
        self._last_expire = -math.inf
        self._last_autopilot_wall = -math.inf
        self._reported: dict[str, float] = {}
        self._holding: str | None = None
        self._intervening = False
        self.infeasible_steps = 0

    # -- life cycle --------------------------------------------------------------------------

    def request_stop(self) -> None:
        """Ask the loop to end (safe from a signal handler)."""
        self._stop = True

    def run(self) -> None:
        """Serve until :meth:`request_stop`."""
        log.info(
            "RTA daemon (%s filter) on %s, system %d component %d",
            self.mission.rta.filter,
            self.options.autopilot_url,
            self.system_id,
            self.mission.mavlink.rta_component_id,
        )
        try:
            while not self._stop:
                self._periodic()
                for msg in self.link.poll(_POLL_S):
                    self._record(msg)
                    self.handle(msg)
        finally:
            self.close()

    def close(self) -> None:
        """Close the link and the logs."""
        self.link.close()
        if self._tlog is not None:
            self._tlog.close()
        if self._interventions is not None:
            self._interventions.close()
        log.info("RTA daemon stopped: %s", dict(self.counters))

    # -- input -------------------------------------------------------------------------------

    def handle(self, msg: mavlink2.MAVLink_message) -> None:
        """Dispatch one received message."""
        kind = msg.get_type()
        from_autopilot = (
            msg.get_srcSystem() == self.system_id
            and msg.get_srcComponent() == self.autopilot_component_id
        )
        if kind == "ADSB_VEHICLE":
            if msg.get_srcSystem() != self.system_id:
                self._count("spoofed_source", f"ADSB_VEHICLE from system {msg.get_srcSystem()}")
                return
            own = self.own.sample(self.own.latest_vehicle_time_s)
            reason = self.traffic.offer(
                msg, self.own.latest_vehicle_time_s, None if own is None else own.x[0:3]
            )
            if reason is not None:
                self._count(
                    f"adsb_{reason}", f"ADSB_VEHICLE {msg.ICAO_address:06X} rejected: {reason}"
                )
            return
        if kind not in _AUTOPILOT_ONLY:
            return
        if not from_autopilot:
            self._count(
                "spoofed_source",
                f"{kind} from {msg.get_srcSystem()}/{msg.get_srcComponent()} ignored",
            )
            return
        self._last_autopilot_wall = time.monotonic()
        time_boot_ms = getattr(msg, "time_boot_ms", None)
        if time_boot_ms is not None and self.own.observe_time(time_boot_ms):
            log.warning("autopilot clock went back: it restarted; state and traffic dropped")
            self.traffic.clear()
        if kind in _OWN_STATE_TYPES:
            if not self.own.offer(msg):
                self._count("bad_own_state", f"{kind} rejected: {dict(self.own.rejected)}")
        elif kind in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
            self._set_origin(msg)
        elif kind == self.source.message_type:
            setpoint = self.source.offer(msg)
            if setpoint is None:
                self._count("bad_setpoint", f"{kind} rejected")
            else:
                self.answer(setpoint)

    def _set_origin(self, msg: mavlink2.MAVLink_message) -> None:
        lat, lon, alt = msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and abs(alt) < 20_000.0):
            self._count("bad_origin", f"{msg.get_type()} with impossible origin ignored")
            return
        origin = GeodeticOrigin(lat, lon, alt)
        if self.origin is not None:
            if msg.get_type() == "HOME_POSITION" or np.allclose(
                self.origin.to_ned(lat, lon, alt), 0.0, atol=0.05
            ):
                return
            log.warning("NED origin moved to %.7f %.7f %.1f m: traffic dropped", lat, lon, alt)
        self.origin = origin
        self.traffic.set_origin(origin)
        self.filter = SafetyFilter.from_mission(mission_in_frame(self.mission, origin))
        log.info("NED origin %.7f %.7f %.1f m", lat, lon, alt)

    # -- output ------------------------------------------------------------------------------

    def answer(self, setpoint: DesiredSetpoint) -> None:
        """Filter one setpoint and send the result, or hold (send nothing) and say why."""
        t_s = setpoint.time_boot_ms / 1000.0
        sample = self.own.sample(t_s)
        if self.filter is None:
            return self._hold("no_origin", "waiting for the NED origin")
        if sample is None:
            return self._hold("no_state", "own state incomplete")
        if abs(sample.age_s) > self.stale_after_s:
            return self._hold("stale_state", f"own state {sample.age_s:.2f} s old: holding")
        if self._holding is not None:
            log.info("own state fresh again: filtering")
            self._holding = None
        result = self.filter.step(
            t_s, sample.x, setpoint.u_des, setpoint.yaw_rate_radps, self.traffic.snapshot(t_s)
        )
        self._send(self._command(setpoint, sample.x, result))
        self.counters["setpoints_answered"] += 1
        self._report_intervention(setpoint, result)

    def _command(
        self, setpoint: DesiredSetpoint, x: np.ndarray, result: FilterResult
    ) -> mavlink2.MAVLink_message:
        return self.link.mav.set_attitude_target_encode(
            setpoint.time_boot_ms,
            self.system_id,
            self.autopilot_component_id,
            _TYPE_MASK,
            [1.0, 0.0, 0.0, 0.0],
            float(result.u[1]),
            float(result.u[2]),
            dubins.coordinated_yaw_rate(x),
            self.thrust_map.thrust_from_accel(float(result.u[0])),
        )

    def _report_intervention(self, setpoint: DesiredSetpoint, result: FilterResult) -> None:
        if result.infeasible:
            self.infeasible_steps += 1
            self._send(
                self.link.mav.named_value_int_encode(
                    setpoint.time_boot_ms, _INFEASIBLE_NAME, self.infeasible_steps
                )
            )
        if result.intervened:
            self.counters["interventions"] += 1
            if self._interventions is not None:
                self._interventions.write(setpoint.time_boot_ms, result)
            if not self._intervening:
                names = ", ".join(r.name for r in result.active_rows[:3]) or result.status
                self._status(mavlink2.MAV_SEVERITY_WARNING, f"RTA intervening: {names}")
        self._intervening = result.intervened

    def _hold(self, reason: str, text: str) -> None:
        self.counters[f"held_{reason}"] += 1
        if self._holding != reason:
            self._holding = reason
            log.warning("%s: not answering setpoints", text)
            self._status(mavlink2.MAV_SEVERITY_CRITICAL, f"RTA holding: {text}")

    # -- periodic work -----------------------------------------------------------------------

    def _periodic(self) -> None:
        now = time.monotonic()
        if now - self._last_heartbeat >= _HEARTBEAT_PERIOD_S:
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
            silent = now - self._last_autopilot_wall
            if math.isfinite(self._last_autopilot_wall) and silent > self.stale_after_s:
                self._hold(
                    "autopilot_silent", f"no telemetry from the autopilot for {silent:.1f} s"
                )
        if now - self._last_expire >= _EXPIRE_PERIOD_S:
            self._last_expire = now
            self.traffic.expire(self.own.latest_vehicle_time_s)

    def _status(self, severity: int, text: str) -> None:
        self._send(self.link.mav.statustext_encode(severity, text.encode("ascii", "replace")[:50]))

    def _count(self, reason: str, text: str) -> None:
        """Count every event; log at most one line per reason every few seconds."""
        self.counters[reason] += 1
        now = time.monotonic()
        if now - self._reported.get(reason, -math.inf) >= _REPORT_PERIOD_S:
            self._reported[reason] = now
            log.warning("%s (%d so far)", text, self.counters[reason])

    def _send(self, msg: mavlink2.MAVLink_message) -> None:
        self.link.send(msg)
        self._record(msg)

    def _record(self, msg: mavlink2.MAVLink_message) -> None:
        if self._tlog is not None:
            self._tlog.write(msg)
