"""The own aircraft's state as the daemon knows it: the latest telemetry and its age.

The state ``[n, e, d, phi, theta, psi, V]`` is assembled from LOCAL_POSITION_NED
(position), ATTITUDE (Euler angles) and VFR_HUD (airspeed). Each message's vehicle
time (``time_boot_ms``; VFR_HUD has none and takes the latest vehicle time seen)
is kept, so the age of every part can be judged against the setpoint it is used
for, on the autopilot's clock: in lockstep or faster-than-real-time runs the wall
clock says nothing about how old a sample is. Values that no aircraft can have
(NaN, infinite, pitch beyond 90 deg, negative airspeed) are rejected and counted.
"""

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["OwnState", "StateSample"]

_MAX_POSITION_M = 1.0e7
_MAX_AIRSPEED_MPS = 1000.0
_CLOCK_RESET_S = 2.0


@dataclass(frozen=True)
class StateSample:
    """The assembled state and the age of its oldest part (s, vehicle clock)."""

    x: np.ndarray
    age_s: float


class OwnState:
    """Latest own-state telemetry, with vehicle times."""

    def __init__(self) -> None:
        self.rejected: Counter[str] = Counter()
        self.clock_resets = 0
        self._reset()

    def _reset(self) -> None:
        self.latest_vehicle_time_s = -math.inf
        self._position: tuple[float, np.ndarray] | None = None
        self._attitude: tuple[float, np.ndarray] | None = None
        self._airspeed: tuple[float, float] | None = None

    def observe_time(self, time_boot_ms: int) -> bool:
        """Advance the vehicle clock; True when it jumped back (the autopilot rebooted).

        A jump back of more than 2 s drops everything known so far.
        """
        t = time_boot_ms / 1000.0
        if t < self.latest_vehicle_time_s - _CLOCK_RESET_S:
            self._reset()
            self.clock_resets += 1
            self.latest_vehicle_time_s = t
            return True
        self.latest_vehicle_time_s = max(self.latest_vehicle_time_s, t)
        return False

    def offer(self, msg: mavlink2.MAVLink_message) -> bool:
        """Take an ATTITUDE, LOCAL_POSITION_NED or VFR_HUD from the autopilot."""
        kind = msg.get_type()
        if kind == "ATTITUDE":
            angles = np.array([msg.roll, msg.pitch, msg.yaw], dtype=float)
            if not np.all(np.isfinite(angles)):
                return self._reject("attitude_non_finite")
            if abs(angles[0]) > math.pi + 1e-6 or abs(angles[1]) > math.pi / 2 + 1e-6:
                return self._reject("attitude_out_of_range")
            self._attitude = (msg.time_boot_ms / 1000.0, angles)
            return True
        if kind == "LOCAL_POSITION_NED":
            position = np.array([msg.x, msg.y, msg.z], dtype=float)
            if not np.all(np.isfinite(position)):
                return self._reject("position_non_finite")
            if np.max(np.abs(position)) > _MAX_POSITION_M:
                return self._reject("position_out_of_range")
            self._position = (msg.time_boot_ms / 1000.0, position)
            return True
        if kind == "VFR_HUD":
            airspeed = float(msg.airspeed)
            if not math.isfinite(airspeed):
                return self._reject("airspeed_non_finite")
            if not 0.0 <= airspeed <= _MAX_AIRSPEED_MPS:
                return self._reject("airspeed_out_of_range")
            self._airspeed = (self.latest_vehicle_time_s, airspeed)
            return True
        return False

    def _reject(self, reason: str) -> bool:
        self.rejected[reason] += 1
        return False

    def sample(self, t_s: float) -> StateSample | None:
        """The state for a setpoint at vehicle time ``t_s``, or None if a part is missing."""
        if self._position is None or self._attitude is None or self._airspeed is None:
            return None
        (tp, position), (ta, angles), (tv, airspeed) = (
            self._position,
            self._attitude,
            self._airspeed,
        )
        x = np.concatenate((position, angles, [airspeed]))
        return StateSample(x=x, age_s=t_s - min(tp, ta, tv))
