"""The own aircraft's state as the daemon knows it: the latest telemetry and its age.

The state ``[n, e, d, phi, theta, psi, V]`` is assembled from LOCAL_POSITION_NED
(position), ATTITUDE (Euler angles) and VFR_HUD (airspeed). Each message's vehicle
time (``time_boot_ms``; VFR_HUD has none and takes the latest vehicle time seen)
is kept, so the age of every part can be judged against the setpoint it is used
for, on the autopilot's clock: in lockstep or faster-than-real-time runs the wall
clock says nothing about how old a sample is. Values that no aircraft can have
(NaN, infinite, pitch beyond 90 deg, negative airspeed, speeds beyond 1000 m/s, a
position 70 km or more above or below the origin, or 10,000 km from it) are rejected
and counted, and so is a sample older than the one already held (a
reordered datagram).

The position is carried to the setpoint's time along LOCAL_POSITION_NED's own
velocity (the estimator's, over the ground), so that the own aircraft and the
traffic, which is predicted to the same time, are compared at one instant: an
autopilot that sends its position less often than its setpoints (a low stream rate
for the position) would otherwise put the aircraft up to ``V * rta.stale_after_s``
behind where it is. The angles and the airspeed are used as they came.

The vehicle clock believes a jump, back by more than 2 s (the autopilot rebooted)
or ahead by more than time can have passed (telemetry coming back after a gap),
only when :data:`CLOCK_JUMP_CONFIRMATIONS` messages in a row agree on it, and, for a
jump of more than 2 s either way, no message on the old clock has arrived for
:data:`CLOCK_JUMP_SILENCE_S` of wall time (a rebooted autopilot, or one whose link
was down, has been silent that long); until then those messages are refused
(``"behind"``, ``"ahead"``). A shorter step ahead needs no silence: it is what a
sped-up mock autopilot sends after losing a few messages, and there a quarter of a
second of wall time is several seconds of flight without answers. One message
stamped far in the past or the future, or a burst of them (misrouted, replayed or
forged, or another vehicle with the same ids) would otherwise wipe the state and
the traffic as a "reboot", or move the clock so far that every genuine message
after it looked late and was refused. "Ahead by more than time can have passed"
is more than ``ahead_tolerance_s`` (the daemon's ``rta.stale_after_s``) plus
:data:`MAX_CLOCK_RATE` times the wall time since the last message on the clock,
and at most 2 s: between two messages the clock of an autopilot in real time moves
by at most the wall time between them, and the mock autopilot's, in lockstep or at
any ``--speed``, by at most one telemetry period unless messages were lost.

The wall clock is used for this silence and for one more check: a vehicle clock
that has stopped (an autopilot, or a link relay, repeating the same stamped
messages) would make every sample look fresh. :meth:`OwnState.clock_stopped_s`
is the wall time since the vehicle clock last moved forward, for the core to hold
on. A setpoint's own stamp moves the clock, so a live autopilot's next setpoint
always finds it just moved, whatever the speed of the run (lockstep included):
only a setpoint stamped no later than what arrived long ago, in wall time, is
held.
"""

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.plausible import MAX_AIRSPEED_MPS, OWN_MAX_ABS_DOWN_M

__all__ = [
    "LOCAL_JUMP_M",
    "LOCAL_JUMP_WINDOW_S",
    "PART_OF",
    "CLOCK_JUMP_S",
    "CLOCK_JUMP_CONFIRMATIONS",
    "CLOCK_JUMP_SILENCE_S",
    "MAX_CLOCK_RATE",
    "OwnState",
    "StateSample",
]

_MAX_POSITION_M = 1.0e7
#: A clock that moves further than this (s), either way, has jumped: a restart or a gap.
CLOCK_JUMP_S = 2.0
#: Messages in a row, each within 2 s of the one before, that make the clock jump.
CLOCK_JUMP_CONFIRMATIONS = 3
#: Wall time without a message on the old clock before a jump is believed (s).
CLOCK_JUMP_SILENCE_S = 0.25
#: A LOCAL_POSITION_NED this far (m) from where the last one's velocity led has jumped.
LOCAL_JUMP_M = 10.0
#: Longest gap (s) between two LOCAL_POSITION_NED over which a jump is judged.
LOCAL_JUMP_WINDOW_S = 1.0
#: Fastest the vehicle clock is believed to run, in vehicle seconds per wall second,
#: beyond ``ahead_tolerance_s``: a message further ahead is a jump to be confirmed. Real
#: time is 1; the rest leaves room for a sped-up mock autopilot that lost messages.
MAX_CLOCK_RATE = 5.0


#: What each own-state message gives, for the daemon's reports.
PART_OF = {"ATTITUDE": "attitude", "LOCAL_POSITION_NED": "position", "VFR_HUD": "airspeed"}


@dataclass(frozen=True)
class StateSample:
    """The assembled state, the age of its oldest part (s, vehicle clock) and that part.

    ``oldest`` is the message type of the oldest part (a key of :data:`PART_OF`).
    """

    x: np.ndarray
    age_s: float
    oldest: str


class OwnState:
    """Latest own-state telemetry, with vehicle times.

    Parameters
    ----------
    clock : callable, optional
        Monotonic wall clock (s) for the silence before a clock jump; for tests.
    ahead_tolerance_s : float
        How far ahead of the clock (s) a message may be stamped however soon it comes
        after the last one (the daemon passes ``rta.stale_after_s``).
    """

    def __init__(
        self, clock: Callable[[], float] = time.monotonic, ahead_tolerance_s: float = 0.5
    ) -> None:
        self.ahead_tolerance_s = ahead_tolerance_s
        self.rejected: Counter[str] = Counter()
        self.clock_resets = 0
        self.clock_jumps_ahead = 0
        self._clock = clock
        self._reset()

    def _reset(self) -> None:
        self.latest_vehicle_time_s = -math.inf
        # (vehicle time in s, values): NED position (m) and velocity (m/s), Euler angles (rad)
        self._position: (
            tuple[float, tuple[float, float, float], tuple[float, float, float]] | None
        ) = None
        #: Vehicle time (s) of the last LOCAL_POSITION_NED that jumped (:meth:`_jumped`).
        self.local_jump_s = -math.inf
        self._attitude: tuple[float, tuple[float, float, float]] | None = None
        self._airspeed: tuple[float, float] | None = None
        self._jump: tuple[float, int] | None = None
        self._last_on_clock = -math.inf  # wall time of the last message on the clock
        self._last_advance = -math.inf  # wall time the vehicle clock last moved forward

    def check_time(self, time_boot_ms: int) -> str:
        """Judge one message's vehicle time against the clock and advance it.

        Returns
        -------
        str
            ``"ok"``: the clock advanced (or the message is a little late);
            ``"behind"``, ``"ahead"``: more than 2 s behind, or further ahead than
            time can have passed (module docstring), and not yet confirmed (by
            :data:`CLOCK_JUMP_CONFIRMATIONS` messages in a row, after
            :data:`CLOCK_JUMP_SILENCE_S` without the old clock for a jump of more
            than 2 s): refuse the message;
            ``"reset"``: a confirmed jump back, a reboot: everything known was dropped.
        """
        t = time_boot_ms / 1000.0
        now = self._clock()
        latest = self.latest_vehicle_time_s
        ahead_limit_s = min(
            CLOCK_JUMP_S, self.ahead_tolerance_s + MAX_CLOCK_RATE * (now - self._last_on_clock)
        )
        if not math.isfinite(latest) or -CLOCK_JUMP_S <= t - latest <= ahead_limit_s:
            self._jump = None
            self._last_on_clock = now
            if t > latest:
                self.latest_vehicle_time_s = t
                self._last_advance = now
            return "ok"
        seen = self._jump
        count = seen[1] + 1 if seen is not None and abs(t - seen[0]) <= CLOCK_JUMP_S else 1
        self._jump = (t, count)
        silent = now - self._last_on_clock >= CLOCK_JUMP_SILENCE_S
        if count < CLOCK_JUMP_CONFIRMATIONS or (abs(t - latest) > CLOCK_JUMP_S and not silent):
            return "behind" if t < latest else "ahead"
        if t < latest:
            self._reset()
            self.clock_resets += 1
            self._last_on_clock = self._last_advance = now
            self.latest_vehicle_time_s = t
            return "reset"
        self._jump = None
        self.clock_jumps_ahead += 1
        self._last_on_clock = self._last_advance = now
        self.latest_vehicle_time_s = t
        return "ok"

    def clock_stopped_s(self) -> float:
        """Wall time (s) since the vehicle clock last moved forward; 0 before any message.

        A message stamped with the time already held does not move the clock: a
        vehicle repeating the same stamp is not getting any younger.
        """
        if not math.isfinite(self._last_advance):
            return 0.0
        return self._clock() - self._last_advance

    def offer(self, msg: mavlink2.MAVLink_message) -> bool:
        """Take an ATTITUDE, LOCAL_POSITION_NED or VFR_HUD from the autopilot.

        The checks are on plain floats: this runs for every telemetry message, where
        NumPy's per-call overhead on three numbers cost more than the checks.
        """
        kind = msg.get_type()
        if kind == "ATTITUDE":
            angles = (float(msg.roll), float(msg.pitch), float(msg.yaw))
            if not all(math.isfinite(v) for v in angles):
                return self._reject("attitude_non_finite")
            # MAVLink gives each angle in [-pi, pi] (pitch in [-pi/2, pi/2]); a yaw beyond
            # two turns is no heading at all (a yaw of 1e30 was believed)
            if (
                abs(angles[0]) > math.pi + 1e-6
                or abs(angles[1]) > math.pi / 2 + 1e-6
                or abs(angles[2]) > 2.0 * math.tau
            ):
                return self._reject("attitude_out_of_range")
            t = msg.time_boot_ms / 1000.0
            if self._attitude is not None and t < self._attitude[0]:
                return self._reject("out_of_order")
            self._attitude = (t, angles)
            return True
        if kind == "LOCAL_POSITION_NED":
            position = (float(msg.x), float(msg.y), float(msg.z))
            velocity = (float(msg.vx), float(msg.vy), float(msg.vz))
            if not all(math.isfinite(v) for v in position):
                return self._reject("position_non_finite")
            if (
                max(abs(position[0]), abs(position[1])) > _MAX_POSITION_M
                or abs(position[2]) > OWN_MAX_ABS_DOWN_M
            ):
                return self._reject("position_out_of_range")
            if not all(math.isfinite(v) for v in velocity):
                return self._reject("velocity_non_finite")
            if math.hypot(*velocity) > MAX_AIRSPEED_MPS:
                return self._reject("velocity_out_of_range")
            t = msg.time_boot_ms / 1000.0
            if self._position is not None and t < self._position[0]:
                return self._reject("out_of_order")
            if self._position is not None and self._jumped(t, position):
                self.local_jump_s = t
            self._position = (t, position, velocity)
            return True
        if kind == "VFR_HUD":
            airspeed = float(msg.airspeed)
            if not math.isfinite(airspeed):
                return self._reject("airspeed_non_finite")
            if not 0.0 <= airspeed <= MAX_AIRSPEED_MPS:
                return self._reject("airspeed_out_of_range")
            self._airspeed = (self.latest_vehicle_time_s, airspeed)
            return True
        return False

    def _reject(self, reason: str) -> bool:
        self.rejected[reason] += 1
        return False

    @property
    def position_ned_m(self) -> np.ndarray | None:
        """The held position (m, NED) once the state is complete, else None (cheap)."""
        if self._position is None or self._attitude is None or self._airspeed is None:
            return None
        return np.array(self._position[1])

    def _jumped(self, t_s: float, position: tuple[float, float, float]) -> bool:
        """The local position is :data:`LOCAL_JUMP_M` off where the last one's velocity led.

        Within :data:`LOCAL_JUMP_WINDOW_S` of the last sample only: an estimator that
        moved its local frame (a reset of its origin), not an aircraft that flew.
        """
        if not 0.0 <= t_s - self._position[0] <= LOCAL_JUMP_WINDOW_S:
            return False
        led = self._carried(t_s)
        return math.dist(position, led) > LOCAL_JUMP_M

    def _carried(self, t_s: float) -> tuple[float, float, float]:
        """The held LOCAL_POSITION_NED position (m) carried to ``t_s`` along its velocity."""
        tp, (n, e, d), (vn, ve, vd) = self._position
        dt = t_s - tp
        return (n + vn * dt, e + ve * dt, d + vd * dt)

    def position_at(self, t_s: float, max_gap_s: float) -> np.ndarray | None:
        """LOCAL_POSITION_NED's position (m) carried to vehicle time ``t_s`` along its velocity.

        None without a position, or when its stamp is more than ``max_gap_s`` from ``t_s``.
        """
        if self._position is None or not abs(t_s - self._position[0]) <= max_gap_s:
            return None
        return np.array(self._carried(t_s))

    def sample(self, t_s: float) -> StateSample | None:
        """The state for a setpoint at vehicle time ``t_s``, or None if a part is missing.

        The position is carried from its own time to ``t_s`` along its velocity; the
        age is that of the oldest part, as received.
        """
        if self._position is None or self._attitude is None or self._airspeed is None:
            return None
        tp, (ta, angles), (tv, airspeed) = self._position[0], self._attitude, self._airspeed
        x = np.array((*self._carried(t_s), *angles, airspeed))
        oldest_s, oldest = min((tp, "LOCAL_POSITION_NED"), (ta, "ATTITUDE"), (tv, "VFR_HUD"))
        return StateSample(x=x, age_s=t_s - oldest_s, oldest=oldest)

    def received_s(self, kind: str) -> float:
        """Vehicle time (s) of the newest accepted message of type ``kind``.

        ``kind`` is a key of :data:`PART_OF`; minus infinity if none came since the start
        or the last reboot.
        """
        part = self._parts()[kind]
        return -math.inf if part is None else part[0]

    def missing(self) -> list[str]:
        """The own-state messages not received since the start (or the last reboot)."""
        return [kind for kind, part in self._parts().items() if part is None]

    def _parts(self) -> dict[str, tuple | None]:
        """Each own-state message type's newest content, vehicle time first, or None."""
        return {
            "ATTITUDE": self._attitude,
            "LOCAL_POSITION_NED": self._position,
            "VFR_HUD": self._airspeed,
        }
