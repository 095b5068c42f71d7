"""What the daemon does with each message, without a link: the RTA's decision logic.

:class:`RTACore` takes received messages and returns the messages to send; the
service (:mod:`rta.daemon.service`) owns the link, the logs and the clock, and
``rta sim`` drives the same core in one process. So the daemon and the in-process
simulation cannot disagree about what the filter sees.

Whom it listens to: own-state telemetry, the NED origin and ATTITUDE_TARGET only
from the configured autopilot (system and component id); ADSB_VEHICLE from any
component of the vehicle's system (an ADS-B receiver, or the autopilot forwarding
one); every other sender of those messages is counted as ``spoofed_source``.
A message from the autopilot stamped more than 2 s behind its clock, or further
ahead than time can have passed (``rta.stale_after_s`` plus what the wall time since
the last message allows), is refused (``clock_behind``, ``clock_ahead``) until three
in a row confirm the jump (see :mod:`rta.daemon.own_state`); a confirmed jump back is
a reboot, which drops the state and the traffic. :meth:`RTACore.summary` is every counter by reason.

The NED origin comes from GPS_GLOBAL_ORIGIN, or from HOME_POSITION until one comes
(and GPS_GLOBAL_ORIGIN is asked for again while it stands in). Each GLOBAL_POSITION_INT
is compared with the LOCAL_POSITION_NED of the same instant: when the origin places the
one more than 3 m from the other for 2 s (:mod:`rta.daemon.origin_check`), the origin
they imply replaces it (``origin_corrected``; a STATUSTEXT when it moved 10 m or more).
A GPS_GLOBAL_ORIGIN that does not fit the latest pair is then ignored
(``origin_disagrees_with_position``).

For each ATTITUDE_TARGET (DESIGN.md section 6): once the NED origin is known and
the own state is complete and no older than ``rta.stale_after_s`` on the vehicle's
clock, and that clock has moved within ``rta.stale_after_s`` of wall time, the
setpoint is filtered and a SET_ATTITUDE_TARGET for the autopilot is returned,
echoing its ``time_boot_ms``. Otherwise nothing is returned, so the autopilot's
own failsafe acts; the reason is counted, logged and reported once per episode in
a STATUSTEXT. A setpoint stamped earlier than one already received (a reordered
datagram) is not answered: its answer would overtake the newer one's at the
autopilot (``setpoint_out_of_order``). One stamped the same is answered again, as
a retransmission whose first answer may have been lost. NAMED_VALUE_INT
``RTA_INFEAS`` carries the running count of infeasible setpoints (each setpoint
time counted once) whenever it grows.

Inline mode (``inline=True``, ``rta daemon --upstream URL``): the setpoints are the
offboard controller's SET_ATTITUDE_TARGET, handed over by :meth:`RTACore.handle_upstream`,
and the autopilot's ATTITUDE_TARGET only moves the vehicle clock. The controller
stamps its setpoints on its own clock, so that stamp only orders them (one more than
2 s behind the newest is a restarted controller, not a late datagram); each is
filtered at the vehicle time of the newest autopilot message, and the command to the
autopilot carries that time, so the autopilot judges its freshness on its own clock.
"""

import dataclasses
import logging
import math
import time
from collections import Counter
from collections.abc import Callable, Iterable

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing import dubins
from fixedwing.geodesy import GeodeticOrigin
from fixedwing.mission import Mission
from fixedwing.plausible import ORIGIN_MAX_ABS_ALTITUDE_M
from mavio.ratelimit import RateLimitedLog
from rta.daemon.echo_check import ECHOES_TO_REPORT, EchoCheck
from rta.daemon.frame import mission_in_frame
from rta.daemon.origin_check import MAX_PAIR_GAP_S, OriginCheck
from rta.daemon.own_state import CLOCK_JUMP_S, PART_OF, OwnState
from rta.daemon.setpoints import (
    AutopilotSetpoints,
    ControllerSetpoints,
    DesiredSetpoint,
    SetpointSource,
)
from rta.daemon.slow_streams import SlowStreams
from rta.daemon.timing import AnswerTimes
from rta.daemon.traffic import TrafficTable, lacking
from rta.filter.safety_filter import FilterResult, SafetyFilter

__all__ = ["INFEASIBLE_VALUE_NAME", "Answer", "RTACore"]

log = logging.getLogger("rta.daemon")

INFEASIBLE_VALUE_NAME = b"RTA_INFEAS"
_REPORT_PERIOD_S = 2.0
#: Length of a STATUSTEXT's text (MAVLink).
STATUSTEXT_BYTES = 50
#: Relative rounding of a 32-bit float (MAVLink's fields), with room.
_FLOAT32_ROUNDING = 1e-6
#: The inputs ``[A_T, P, Q]`` as a log line names them.
_INPUT_NAMES = ("A_T (m/s^2)", "roll rate P (rad/s)", "pitch rate Q (rad/s)")
#: MAVLink ids of the own-state streams the filter needs.
_STREAM_IDS = {kind: getattr(mavlink2, f"MAVLINK_MSG_ID_{kind}") for kind in PART_OF}
#: What a refused ATTITUDE_TARGET's reason means, for the STATUSTEXT (at most 32 bytes).
_SETPOINT_PROBLEMS = {
    "setpoint_without_rates": "rates or thrust flagged ignored",
    "setpoint_non_finite": "not finite",
    "setpoint_thrust_out_of_range": "thrust outside 0..1",
}
#: A move of the origin to fit the position this large (m), plus :data:`_FLAT_EARTH_FRACTION`
#: of the aircraft's distance from the origin, or more is reported in a STATUSTEXT; smaller
#: ones follow a flat-earth local frame (ArduPilot's: 0.1-0.2 % of the distance off
#: WGS-84) as the aircraft flies, and are only logged. Both are applied at once: holding
#: the small ones while the filter intervened kept a 30 m error (12 km out) through an
#: encounter, and the intruder came to 13 m.
_LOUD_ORIGIN_MOVE_M = 10.0
_FLAT_EARTH_FRACTION = 0.003
#: Largest believable distance (m) of HOME_POSITION from the autopilot's local origin.
_MAX_HOME_OFFSET_M = 100_000.0
_OWN_STATE_TYPES = frozenset({"ATTITUDE", "LOCAL_POSITION_NED", "VFR_HUD"})
# HEARTBEAT is not here: every participant of a MAVLink network sends one (a ground
# station, another vehicle), and counting them as spoofed drowned real spoofing.
_AUTOPILOT_ONLY = _OWN_STATE_TYPES | {
    "ATTITUDE_TARGET",
    "GPS_GLOBAL_ORIGIN",
    "HOME_POSITION",
    "GLOBAL_POSITION_INT",
}
_TYPE_MASK = mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
#: A setpoint stamped further behind the newest one (ms) comes from a restarted sender.
_RESTART_BEHIND_MS = round(CLOCK_JUMP_S * 1000.0)
#: Setpoints refused in a row for their time stamps before the RTA says so.
_STAMP_REFUSALS_REPORTED = 3


class Answer:
    """One filtered setpoint: what was asked, what the filter did."""

    __slots__ = ("setpoint", "result")

    def __init__(self, setpoint: DesiredSetpoint, result: FilterResult) -> None:
        self.setpoint = setpoint
        self.result = result


def _short_names(row_names: Iterable[str], room: int) -> str:
    """The objects of barrier rows in at most ``room`` characters, for a STATUSTEXT.

    ``c3bf:icao-A1B2C3+backstep`` is ``icao-A1B2C3``: the filter's name and the
    backstep cut the object's own name off ("...inside c3bf:icao-ABC123+backs"). Rows
    that are not an object's (``bank-max``) keep their names. Only whole names are
    given, and ``+N`` says how many did not fit: a name cut by the 50 bytes of the
    message read as another address ("icao-C00003, icao-C00002, icao-C0").
    """
    names = [name.split(":", 1)[-1].split("+", 1)[0] for name in row_names]
    for shown in range(len(names), 0, -1):
        text = ", ".join(names[:shown])
        if shown < len(names):
            text += f" +{len(names) - shown}"
        if len(text) <= room:
            return text
    return f"+{len(names)}" if names else ""


def _with_wire_rounding(low: float, high: float) -> tuple[float, float, float, float]:
    """An input's bounds widened by the wire's float32 rounding, then the bounds themselves."""
    slack = _FLOAT32_ROUNDING * max(abs(low), abs(high))
    return low - slack, high + slack, low, high


class RTACore:
    """The RTA's message handling for one aircraft.

    Parameters
    ----------
    mission : Mission
        The mission file (filter, vehicle, map, identities).
    clock : callable, optional
        Monotonic wall clock (s), for the vehicle clock's checks; for tests.
    inline : bool
        Inline mode: filter the offboard controller's SET_ATTITUDE_TARGET
        (:meth:`handle_upstream`) instead of the autopilot's ATTITUDE_TARGET.
    """

    def __init__(
        self,
        mission: Mission,
        clock: Callable[[], float] = time.monotonic,
        inline: bool = False,
    ) -> None:
        self.mission = mission
        ids = mission.mavlink
        self.system_id = ids.system_id
        self.autopilot_component_id = ids.autopilot_component_id
        self.thrust_map = mission.vehicle.thrust.thrust_map()
        self.encoder = mavlink2.MAVLink(None, ids.system_id, ids.rta_component_id)
        self.source: SetpointSource = (
            ControllerSetpoints(self.thrust_map) if inline else AutopilotSetpoints(self.thrust_map)
        )
        self.own = OwnState(clock, ahead_tolerance_s=mission.rta.stale_after_s)
        self.traffic = TrafficTable(
            mission.rta.max_tracks, mission.rta.track_timeout_s, mission.vehicle.icao
        )
        self.stale_after_s = mission.rta.stale_after_s
        self._stall_speed_mps = mission.vehicle.limits.speed_mps[0]
        self.origin: GeodeticOrigin | None = None
        #: What the origin was taken from: "GPS_GLOBAL_ORIGIN", "HOME_POSITION" or
        #: "position" (GLOBAL_POSITION_INT at LOCAL_POSITION_NED); None while unknown.
        self.origin_source: str | None = None
        self._origin_check = OriginCheck()
        self._origin_refusal_logged = False
        self.filter: SafetyFilter | None = None
        self.counters: Counter[str] = Counter()
        #: Wall time of each filter step (``filter_us_*`` gauges of the daemon's last line).
        self.filter_times = AnswerTimes(name="filter")
        self.infeasible_steps = 0
        self.last_answer: Answer | None = None
        self.holding: str | None = None
        self._hold_reported_s: dict[str, float] = {}  # vehicle time of each reason's last report
        self._hold_announced = False
        self._newest_setpoint_ms: int | None = None
        self._stamp_refusals = 0  # setpoints refused for their stamps since one was taken
        self._echo = EchoCheck(*mission.vehicle.input_box())
        self._input_box = tuple(
            _with_wire_rounding(low, high)
            for low, high in zip(*(b.tolist() for b in mission.vehicle.input_box()), strict=True)
        )
        self._slow_streams = SlowStreams(mission.rta.stale_after_s)
        self._last_infeasible_ms: int | None = None
        self._intervening = False
        self._reported_ms: dict[str, int] = {}
        self._rate_limited = RateLimitedLog(log, interval_s=_REPORT_PERIOD_S)

    def handle(self, msg: mavlink2.MAVLink_message) -> list[mavlink2.MAVLink_message]:
        """Act on one received message; returns what to send in reply (often nothing)."""
        self.last_answer = None
        kind = msg.get_type()
        if kind == "ADSB_VEHICLE":
            return self._traffic(msg)
        from_autopilot = (msg.get_srcSystem(), msg.get_srcComponent()) == (
            self.system_id,
            self.autopilot_component_id,
        )
        if kind == "COMMAND_ACK" and from_autopilot:
            self._command_ack(msg)
        if kind not in _AUTOPILOT_ONLY:
            return []
        if not from_autopilot:
            self.count(
                "spoofed_source",
                f"{kind} from {msg.get_srcSystem()}/{msg.get_srcComponent()} ignored: the "
                f"autopilot is {self.system_id}/{self.autopilot_component_id} "
                "(mavlink.system_id, mavlink.autopilot_component_id)",
            )
            return []
        time_boot_ms = getattr(msg, "time_boot_ms", None)
        if time_boot_ms is not None:
            clock = self.own.check_time(time_boot_ms)
            if clock in ("ahead", "behind"):
                self.count(
                    f"clock_{clock}",
                    f"{kind} at {time_boot_ms / 1000:.3f} s ignored: the autopilot's clock "
                    f"is at {self.own.latest_vehicle_time_s:.3f} s",
                )
                if kind == self.source.message_type:
                    return self._stamp_refused(time_boot_ms)
                return []
            if clock == "reset":
                # a restarted estimator sets its origin again, wherever the aircraft is now
                log.warning(
                    "autopilot clock went back: it restarted; state, traffic and origin dropped"
                )
                self.traffic.set_origin(None)
                self.origin = self.filter = self.origin_source = None
                self._origin_check.reset()
                self._newest_setpoint_ms = None
                # the refusal, and the holds that named streams, were the old boot's
                self._slow_streams = SlowStreams(self.mission.rta.stale_after_s)
        if kind in _OWN_STATE_TYPES:
            if not self.own.offer(msg):
                self.count("bad_own_state", f"{kind} rejected: {dict(self.own.rejected)}")
        elif kind in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
            self._set_origin(msg)
        elif kind == "GLOBAL_POSITION_INT":
            return self._check_origin(msg)
        elif kind == self.source.message_type:
            return self._setpoint(msg, msg.time_boot_ms)
        return []

    def handle_upstream(self, msg: mavlink2.MAVLink_message) -> list[mavlink2.MAVLink_message]:
        """Act on one SET_ATTITUDE_TARGET from the offboard controller (``inline`` only).

        Returns what to send: the filtered command for the autopilot first, then any
        reports; or nothing (or a report) when the setpoint is held or refused. A
        setpoint addressed to another vehicle or component is counted
        (``upstream_wrong_target``) and dropped.
        """
        self.last_answer = None
        if msg.target_system != self.system_id or msg.target_component not in (
            0,
            self.autopilot_component_id,
        ):
            self.count(
                "upstream_wrong_target",
                f"SET_ATTITUDE_TARGET for {msg.target_system}/{msg.target_component} dropped",
            )
            return []
        latest_s = self.own.latest_vehicle_time_s
        return self._setpoint(msg, round(latest_s * 1000.0) if math.isfinite(latest_s) else None)

    def _setpoint(
        self, msg: mavlink2.MAVLink_message, vehicle_ms: int | None
    ) -> list[mavlink2.MAVLink_message]:
        """Check, order and answer one setpoint message of :attr:`source`.

        ``vehicle_ms`` is the vehicle time to filter it at and stamp the answer with:
        the setpoint's own for ATTITUDE_TARGET, the newest autopilot message's for an
        inline SET_ATTITUDE_TARGET (None before any).
        """
        kind = msg.get_type()
        setpoint = self.source.offer(msg)
        if setpoint is None:
            why = self.source.last_rejection or "unusable"
            self.count("bad_setpoint", f"{kind} rejected: {why}")
            report_ms = msg.time_boot_ms if vehicle_ms is None else vehicle_ms
            if not self._report_due("bad_setpoint", report_ms):
                return []
            text = _SETPOINT_PROBLEMS.get(why, why)
            return [self.status(mavlink2.MAV_SEVERITY_CRITICAL, f"RTA bad setpoint: {text}")]
        newest_ms = self._newest_setpoint_ms
        if (
            newest_ms is not None
            and newest_ms - _RESTART_BEHIND_MS <= setpoint.time_boot_ms < newest_ms
        ):
            self.count(
                "setpoint_out_of_order",
                f"{kind} at {setpoint.time_boot_ms / 1000:.3f} s ignored: "
                f"one at {newest_ms / 1000:.3f} s came first",
            )
            return self._stamp_refused(setpoint.time_boot_ms, newest_ms)
        self._newest_setpoint_ms = setpoint.time_boot_ms
        self._stamp_refusals = 0
        if vehicle_ms is None:
            return self.hold("no_state", "no autopilot telemetry yet")
        if vehicle_ms != setpoint.time_boot_ms:
            setpoint = dataclasses.replace(setpoint, time_boot_ms=vehicle_ms)
        echo = kind == "ATTITUDE_TARGET" and self._echo.repeats_command(
            msg.body_roll_rate, msg.body_pitch_rate
        )
        replies = self.answer(setpoint)
        if echo:
            self.count(
                "setpoint_repeats_command",
                "ATTITUDE_TARGET repeats the RTA's last command: the autopilot reports the "
                "offboard setpoint it was sent (PX4 in offboard mode), not its nominal one, "
                "so the RTA filters its own output; run it inline (--upstream) instead",
            )
            if self._echo.in_a_row >= ECHOES_TO_REPORT and self._report_due(
                "setpoint_repeats_command", setpoint.time_boot_ms
            ):
                text = "RTA setpoint repeats its command: use --upstream"
                replies.append(self.status(mavlink2.MAV_SEVERITY_WARNING, text))
        return replies

    def _stamp_refused(
        self, stamp_ms: int, newest_ms: int | None = None
    ) -> list[mavlink2.MAVLink_message]:
        """Say (at most every 2 s) that setpoints go unanswered for their time stamps.

        ``stamp_ms`` against ``newest_ms``, or the vehicle clock when not given. Without
        it, a clock that jumps, or a reboot less than 2 s back, left the autopilot with
        no answer and the operator with no reason until its own failsafe acted. Said
        once :data:`_STAMP_REFUSALS_REPORTED` setpoints in a row were refused: one late
        copy of a setpoint already answered (a reordered datagram) costs nothing, and
        a CRITICAL report for each would be an alarm that means nothing.
        """
        self._stamp_refusals += 1
        if self._stamp_refusals < _STAMP_REFUSALS_REPORTED:
            return []
        latest_s = self.own.latest_vehicle_time_s
        if newest_ms is None:
            if not math.isfinite(latest_s):
                return []
            newest_ms = round(latest_s * 1000.0)
        if not self._report_due("setpoint_stamp", newest_ms):
            return []
        offset_s = (stamp_ms - newest_ms) / 1000.0
        side = "ahead" if offset_s > 0 else "behind"
        return [
            self.status(
                mavlink2.MAV_SEVERITY_CRITICAL,
                f"RTA ignoring setpoint: stamp {abs(offset_s):.2f} s {side}",
            )
        ]

    def _traffic(self, msg: mavlink2.MAVLink_message) -> list[mavlink2.MAVLink_message]:
        """Offer an ADS-B report to the table; a rejected aircraft is reported on the link.

        The operator hears of traffic the RTA cannot protect against (at most one
        STATUSTEXT every 2 s of vehicle time); reports before the NED origin or the
        vehicle clock is known are only counted, since the hold already says the RTA is
        waiting for them, and so are the own aircraft's (``vehicle.icao``), which are
        expected.
        """
        if msg.get_srcSystem() != self.system_id:
            self.count("spoofed_source", f"ADSB_VEHICLE from system {msg.get_srcSystem()}")
            return []
        now = self.own.latest_vehicle_time_s
        evicted = self.traffic.rejected["evicted_far_track"]
        doubled = self.traffic.degraded["two_positions"]
        reason = self.traffic.offer(msg, now, self.own.position_ned_m)
        if reason is not None:
            why = lacking(msg.flags) if reason == "invalid_flags" else reason
            self.count(
                f"adsb_{reason}",
                f"ADSB_VEHICLE {msg.ICAO_address:06X} rejected: {reason}"
                + (f" ({why}: this aircraft is not avoided)" if why != reason else ""),
            )
            expected = reason in ("no_origin", "no_clock", "own_aircraft")
            if (
                not expected
                and math.isfinite(now)  # no vehicle time yet: nothing to rate-limit it by
                and self._report_due("adsb_rejected", round(now * 1000.0))
            ):
                text = f"RTA ignoring ADS-B {msg.ICAO_address:06X}: {why}"
                return [self.status(mavlink2.MAV_SEVERITY_WARNING, text)]
        elif self.traffic.rejected["evicted_far_track"] > evicted:
            self.count(
                "tracks_evicted",
                f"traffic table full: its farthest track made room for {msg.ICAO_address:06X}",
            )
        if self.traffic.degraded["two_positions"] > doubled and math.isfinite(now):
            text = f"RTA ADS-B {msg.ICAO_address:06X} at two places: both kept"
            self._rate_limited.warning("adsb_two_positions", "%s", text)
            if self._report_due("adsb_two_positions", round(now * 1000.0)):
                return [self.status(mavlink2.MAV_SEVERITY_WARNING, text)]
        return []

    def _set_origin(self, msg: mavlink2.MAVLink_message) -> None:
        """Take the NED origin from GPS_GLOBAL_ORIGIN, or from HOME_POSITION until one comes.

        HOME_POSITION gives home both geodetically and as ``(x, y, z)`` in the
        autopilot's local frame, so the origin is where that places the frame's origin,
        not home itself. PX4 fills ``(x, y, z)``; ArduPilot sends zeros, which is right
        only while home is its EKF origin: :meth:`_check_origin` catches the rest. Once
        the origin comes from the position pairs, a GPS_GLOBAL_ORIGIN is taken only if it
        fits the latest pair (within 3 m); others are counted and ignored, and HOME_POSITION
        never replaces an origin.
        """
        lat, lon, alt = msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0
        home = msg.get_type() == "HOME_POSITION"
        offset = (float(msg.x), float(msg.y), float(msg.z)) if home else (0.0, 0.0, 0.0)
        if not (
            abs(lat) <= 90.0
            and abs(lon) <= 180.0
            and abs(alt) < ORIGIN_MAX_ABS_ALTITUDE_M
            and all(abs(c) <= _MAX_HOME_OFFSET_M for c in offset)  # False for NaN
        ):
            self.count("bad_origin", f"{msg.get_type()} with an impossible origin ignored")
            return
        if self.origin is not None:
            if home or np.allclose(self.origin.to_ned(lat, lon, alt), 0.0, atol=0.05):
                return
            if self.origin_source == "position" and not self._origin_check.agrees(
                GeodeticOrigin(lat, lon, alt)
            ):
                # an autopilot's flat-earth frame far from its origin: every one, every
                # second, and by design; said once per origin
                self.counters["origin_disagrees_with_position"] += 1
                if not self._origin_refusal_logged:
                    self._origin_refusal_logged = True
                    log.info(
                        "GPS_GLOBAL_ORIGIN %.7f %.7f ignored (and further ones until the "
                        "origin changes): it does not place GLOBAL_POSITION_INT at "
                        "LOCAL_POSITION_NED, the origin they give is kept",
                        lat,
                        lon,
                    )
                return
            log.warning(
                "NED origin moved to %.7f %.7f %.1f m: map and traffic carried into the new frame",
                lat,
                lon,
                alt,
            )
        if any(offset):
            origin = GeodeticOrigin.placing(lat, lon, alt, np.array(offset))
        else:
            origin = GeodeticOrigin(lat, lon, alt)
        where = (
            f" (home at {offset[0]:.1f} {offset[1]:.1f} {offset[2]:.1f} m)" if any(offset) else ""
        )
        self._use_origin(origin, msg.get_type(), where)

    def _use_origin(self, origin: GeodeticOrigin, source: str, note: str = "") -> None:
        """Put traffic and map into the frame of ``origin`` (taken from ``source``)."""
        self.origin, self.origin_source = origin, source
        self._origin_check.reset()
        self._origin_refusal_logged = False
        self.traffic.set_origin(origin)
        self.filter = SafetyFilter.from_mission(mission_in_frame(self.mission, origin))
        log.info(
            "NED origin %.7f %.7f %.1f m from %s%s",
            origin.lat_deg,
            origin.lon_deg,
            origin.alt_m,
            source,
            note,
        )

    def _check_origin(self, msg: mavlink2.MAVLink_message) -> list[mavlink2.MAVLink_message]:
        """Compare the origin with GLOBAL_POSITION_INT at LOCAL_POSITION_NED (module docstring).

        A position of exactly 0, 0 (no fix: autopilots fill zeros) or out of range is
        not compared.
        """
        if self.origin is None or (msg.lat == 0 and msg.lon == 0):
            return []
        lat, lon, alt = msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and abs(alt) < ORIGIN_MAX_ABS_ALTITUDE_M):
            self.count("bad_global_position", "GLOBAL_POSITION_INT with an impossible position")
            return []
        local = self.own.position_at(msg.time_boot_ms / 1000.0, MAX_PAIR_GAP_S)
        if local is None:
            return []
        corrected = self._origin_check.observe(
            self.origin, msg.time_boot_ms / 1000.0, lat, lon, alt, local, self.own.local_jump_s
        )
        if corrected is None:
            return []
        miss_m = self._origin_check.last_miss_m
        # beyond what a flat-earth local frame departs from WGS-84 at this distance: the
        # origin was wrong (a home that is not the EKF origin, a reset), not approximate
        loud = miss_m >= _LOUD_ORIGIN_MOVE_M + _FLAT_EARTH_FRACTION * float(np.linalg.norm(local))
        (log.warning if loud else log.info)(
            "the NED origin from %s placed GLOBAL_POSITION_INT %.1f m from LOCAL_POSITION_NED: "
            "the origin they give is used (map and traffic carried into its frame)",
            self.origin_source,
            miss_m,
        )
        self.counters["origin_corrected"] += 1
        self._use_origin(corrected, "position")
        if not loud:
            return []
        text = f"RTA origin moved {miss_m:.0f} m to fit position"
        return [self.status(mavlink2.MAV_SEVERITY_WARNING, text)]

    def answer(self, setpoint: DesiredSetpoint) -> list[mavlink2.MAVLink_message]:
        """Filter one setpoint: the command, then any reports; or hold (no command) and say why."""
        t_s = setpoint.time_boot_ms / 1000.0
        sample = self.own.sample(t_s)
        if self.filter is None:
            return self.hold("no_origin", "waiting for the NED origin")
        if sample is None:
            missing = self.own.missing()
            self._slow_streams.named(missing, t_s)
            return self.hold(
                "no_state",
                f"no {', '.join(PART_OF[kind] for kind in missing)} yet",
                f" ({', '.join(missing)} not received)",
            )
        if abs(sample.age_s) > self.stale_after_s:
            if sample.age_s >= 0.0:
                self._slow_streams.named([sample.oldest], t_s)
                return self.hold(
                    "stale_state",
                    f"own state {sample.age_s:.2f} s old ({PART_OF[sample.oldest]})",
                    f" (the newest {sample.oldest}: it must come at least every "
                    f"rta.stale_after_s = {self.stale_after_s:g} s)",
                )
            return self.hold("stale_state", f"setpoint {-sample.age_s:.2f} s behind the state")
        stopped_s = self.own.clock_stopped_s()
        if stopped_s > self.stale_after_s:
            return self.hold("clock_stopped", f"autopilot clock stopped {stopped_s:.2f} s")
        if self.holding is not None:
            if self._hold_announced:
                log.info("filtering again (was holding: %s)", self.holding)
            self.holding = None
        snapshot = self.traffic.snapshot(t_s)
        started = time.perf_counter()
        result = self.filter.step(t_s, sample.x, setpoint.u_des, setpoint.yaw_rate_radps, snapshot)
        filter_s = time.perf_counter() - started
        self.filter_times.add(filter_s)
        self.counters["setpoints_answered"] += 1
        beyond = self._beyond_limits(setpoint.u_des)
        if beyond:
            self.count("setpoint_clipped", f"setpoint beyond vehicle.limits, clipped: {beyond}")
        if result.dropped:
            self.count(
                "setpoints_objects_left_out",
                f"{result.dropped} object(s) within rta.horizon_s left out of the QP at "
                f"{t_s:.2f} s: it holds the {self.mission.rta.max_barriers} soonest in reach "
                "(rta.max_barriers)",
            )
        if log.isEnabledFor(logging.DEBUG):  # -v: every answer (off, this test costs 0.1 us)
            _log_answer(t_s, result, len(snapshot), filter_s)
        self.last_answer = Answer(setpoint, result)
        self._echo.commanded(setpoint.u_des, result.u)
        return [self._command(setpoint, sample.x, result), *self._reports(setpoint, result)]

    def _beyond_limits(self, u_des: np.ndarray) -> str:
        """What of ``u_des`` lies outside the vehicle's input box, or "" (on floats).

        The filter clips it to the box, as the autopilot would; counted and logged so that
        a nominal controller asking for more than the mission file allows is not silent.
        A value at a bound that the wire's 32-bit float rounded outwards (1.0472 for 60
        deg/s) is not beyond it.
        """
        parts = []
        for name, value, (lowest, highest, low, high) in zip(
            _INPUT_NAMES, u_des.tolist(), self._input_box, strict=True
        ):
            if not lowest <= value <= highest:
                parts.append(f"{name} {value:.4g} outside [{low:.4g}, {high:.4g}]")
        return ", ".join(parts)

    def _command(
        self, setpoint: DesiredSetpoint, x: np.ndarray, result: FilterResult
    ) -> mavlink2.MAVLink_message:
        return self.encoder.set_attitude_target_encode(
            setpoint.time_boot_ms,
            self.system_id,
            self.autopilot_component_id,
            _TYPE_MASK,
            [1.0, 0.0, 0.0, 0.0],
            float(result.u[1]),
            float(result.u[2]),
            self._commanded_yaw_rate(x),
            self.thrust_map.thrust_from_accel(float(result.u[0])),
        )

    def _commanded_yaw_rate(self, x: np.ndarray) -> float:
        """The coordinated yaw rate (rad/s) sent with a command, at the stall speed or faster.

        No fixed-wing holds a coordinated turn below its stall speed
        (``vehicle.limits.speed_mps``), and a failed pitot (an airspeed of 0, which is
        believed: docs/reliability.md) made the yaw rate sent that of the model's 1 m/s
        floor, 97 deg/s at a 10 deg bank, for the autopilot to fly.
        """
        state = x.tolist()
        state[6] = max(state[6], self._stall_speed_mps)
        return dubins.coordinated_yaw_rate(state)

    def _reports(
        self, setpoint: DesiredSetpoint, result: FilterResult
    ) -> list[mavlink2.MAVLink_message]:
        out = []
        if result.infeasible and setpoint.time_boot_ms != self._last_infeasible_ms:
            self._last_infeasible_ms = setpoint.time_boot_ms
            self.infeasible_steps += 1
            out.append(
                self.encoder.named_value_int_encode(
                    setpoint.time_boot_ms, INFEASIBLE_VALUE_NAME, self.infeasible_steps
                )
            )
        if result.intervened:
            self.counters["interventions"] += 1
            # a filter that toggles at every setpoint would otherwise report every other one
            if not self._intervening and self._report_due("intervening", setpoint.time_boot_ms):
                prefix = "RTA intervening: "
                names = _short_names(
                    (r.name for r in result.active_rows[:3]), STATUSTEXT_BYTES - len(prefix)
                )
                out.append(
                    self.status(mavlink2.MAV_SEVERITY_WARNING, prefix + (names or result.status))
                )
        self._intervening = result.intervened
        if result.violated:
            self.count(
                "inside_collision_sphere", f"RTA separation lost: inside {', '.join(result.inside)}"
            )
            if self._report_due("inside_collision_sphere", setpoint.time_boot_ms):
                prefix = "RTA separation lost: inside "
                text = prefix + _short_names(result.inside, STATUSTEXT_BYTES - len(prefix))
                out.append(self.status(mavlink2.MAV_SEVERITY_CRITICAL, text))
        return out

    def _report_due(self, report: str, t_ms: int) -> bool:
        """Whether ``report`` may go out at ``t_ms``; if so, ``t_ms`` becomes its last time.

        Due unless it went out less than 2 s of vehicle time before; a clock that went
        back (an autopilot reboot) makes it due.
        """
        last_ms = self._reported_ms.get(report)
        if last_ms is not None and 0 <= t_ms - last_ms < _REPORT_PERIOD_S * 1000.0:
            return False
        self._reported_ms[report] = t_ms
        return True

    def origin_requests(self) -> list[mavlink2.MAVLink_message]:
        """MAV_CMD_REQUEST_MESSAGE for what the origin still needs.

        GPS_GLOBAL_ORIGIN and HOME_POSITION while the origin is unknown; GPS_GLOBAL_ORIGIN
        while HOME_POSITION stands in for it (ArduPilot's home need not be its EKF
        origin); nothing once the origin is the estimator's.
        """
        if self.origin is None:
            wanted = (
                mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
                mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
            )
        elif self.origin_source == "HOME_POSITION":
            wanted = (mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,)
        else:
            wanted = ()
        return [
            self.encoder.command_long_encode(
                self.system_id,
                self.autopilot_component_id,
                mavlink2.MAV_CMD_REQUEST_MESSAGE,
                0,
                message_id,
                0,
                0,
                0,
                0,
                0,
                0,
            )
            for message_id in wanted
        ]

    def stream_requests(self) -> list[mavlink2.MAVLink_message]:
        """MAV_CMD_SET_MESSAGE_INTERVAL for each own-state stream that comes too slowly.

        At four per ``rta.stale_after_s`` (every 125 ms at the default 0.5 s); which
        streams, and when, is :class:`~rta.daemon.slow_streams.SlowStreams`'s rule.
        """
        wanted = self._slow_streams.due(self.own.latest_vehicle_time_s, self.own.received_s)
        interval_us = round(self._slow_streams.interval_s * 1e6)
        for kind in wanted:
            self.count(
                "stream_requested",
                f"asked the autopilot for {kind} every {interval_us / 1000:g} ms "
                "(MAV_CMD_SET_MESSAGE_INTERVAL): holds named it for rta.stale_after_s",
            )
        return [
            self.encoder.command_long_encode(
                self.system_id,
                self.autopilot_component_id,
                mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                _STREAM_IDS[kind],
                interval_us,
                0,
                0,
                0,
                0,
                0,
            )
            for kind in wanted
        ]

    def _command_ack(self, msg: mavlink2.MAVLink_message) -> None:
        """An autopilot refusing MAV_CMD_SET_MESSAGE_INTERVAL is not asked again till it reboots.

        Only an answer to the daemon's own request counts: after one was sent, and
        addressed to the daemon or to nobody in particular (inline, the controller's own
        commands are answered on the same link).
        """
        if (
            msg.command != mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
            or msg.result in (mavlink2.MAV_RESULT_ACCEPTED, mavlink2.MAV_RESULT_IN_PROGRESS)
            or not self.counters["stream_requested"]
            or msg.target_system not in (0, self.system_id)
            or msg.target_component not in (0, self.encoder.srcComponent)
        ):
            return
        if not self._slow_streams.refused:
            log.warning(
                "the autopilot refused MAV_CMD_SET_MESSAGE_INTERVAL (%s): not asked again until "
                "it restarts; "
                "stream ATTITUDE, LOCAL_POSITION_NED and VFR_HUD at four per "
                "rta.stale_after_s from its own settings",
                mavlink2.enums["MAV_RESULT"][msg.result].name
                if msg.result in mavlink2.enums["MAV_RESULT"]
                else msg.result,
            )
        self._slow_streams.refused = True
        self.counters["stream_request_refused"] += 1

    def hold(self, reason: str, text: str, detail: str = "") -> list[mavlink2.MAVLink_message]:
        """Count a setpoint not answered; report the first of each episode.

        An episode that begins less than 2 s of vehicle time after the last reported one
        of the same reason is only counted (as the other reports are limited): a stream
        that comes just too slowly flaps between holding and answering, and a CRITICAL
        report every second drowned the ground station. ``detail`` goes to the log line
        only (the STATUSTEXT has 50 bytes).
        """
        self.counters[f"held_{reason}"] += 1
        if self.holding == reason:
            return []
        self.holding = reason
        now_s = self.own.latest_vehicle_time_s
        last_s = self._hold_reported_s.get(reason)
        self._hold_announced = (
            last_s is None
            or not math.isfinite(now_s)
            or not 0.0 <= now_s - last_s < _REPORT_PERIOD_S
        )
        if not self._hold_announced:
            return []
        self._hold_reported_s[reason] = now_s
        log.warning("%s%s: not answering setpoints", text, detail)
        return [self.status(mavlink2.MAV_SEVERITY_CRITICAL, f"RTA holding: {text}")]

    def status(self, severity: int, text: str) -> mavlink2.MAVLink_message:
        """A STATUSTEXT (cut to MAVLink's :data:`STATUSTEXT_BYTES`)."""
        return self.encoder.statustext_encode(
            severity, text.encode("ascii", "replace")[:STATUSTEXT_BYTES]
        )

    def count(self, reason: str, text: str, n: int = 1) -> None:
        """Count every event (``n`` at once); log at most one line per reason every few seconds."""
        self.counters[reason] += n
        self._rate_limited.warning(reason, "%s (%d so far)", text, self.counters[reason])

    def summary(self) -> dict[str, int]:
        """Every counter, with own-state and setpoint rejections by reason, and the gauges.

        ADS-B reports kept without a horizontal or a vertical velocity are counted as
        ``adsb_no_velocity`` and ``adsb_no_vertical_velocity``, or, when the one they
        gave was impossible, ``adsb_heading_out_of_range``, ``adsb_speed_out_of_range``
        and ``adsb_vertical_speed_out_of_range``; those whose climb was taken without its
        own flag (PX4's) as ``adsb_vertical_velocity_unflagged``; those whose horizontal
        velocity came from the track's previous report as ``adsb_velocity_from_track``;
        those with a barometric altitude as ``adsb_pressure_altitude``.

        For the daemon's final log line. Gauges: ``tracks`` and ``tracks_peak`` (the
        traffic table now and at its fullest), ``clock_resets`` (autopilot reboots seen)
        and ``clock_jumps_ahead`` (confirmed jumps of the vehicle clock).
        """
        out = dict(self.counters)
        out.update({f"own_{reason}": n for reason, n in self.own.rejected.items()})
        out.update(getattr(self.source, "rejected", {}))
        out.update({f"adsb_{kind}": n for kind, n in self.traffic.degraded.items()})
        out["tracks"] = len(self.traffic)
        out["tracks_peak"] = self.traffic.peak
        out["clock_resets"] = self.own.clock_resets
        out["clock_jumps_ahead"] = self.own.clock_jumps_ahead
        return out


def _log_answer(t_s: float, result: FilterResult, tracks: int, filter_s: float) -> None:
    """One DEBUG line per answered setpoint: what the filter did, and why (``-v``)."""
    binding = [name for name, b in zip(result.rows.names, result.binding, strict=True) if b]
    log.debug(
        "setpoint at %.3f s: %s, u [%.4g %.4g %.4g] for u_des [%.4g %.4g %.4g], binding %s, "
        "%d tracks, filter %.0f us",
        t_s,
        f"{result.status} (infeasible)" if result.infeasible else result.status,
        *result.u,
        *result.u_des,
        ", ".join(binding) or "none",
        tracks,
        filter_s * 1e6,
    )
