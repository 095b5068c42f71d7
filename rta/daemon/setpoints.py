"""Where the daemon's ``u_des`` comes from: one small interface, two sources.

By default the autopilot publishes its own nominal setpoint as ATTITUDE_TARGET and
the daemon answers it (:class:`AutopilotSetpoints`). In inline mode (the daemon
between an offboard controller and the autopilot, ``rta daemon --upstream URL``)
the controller's SET_ATTITUDE_TARGET is the setpoint (:class:`ControllerSetpoints`).
Both messages carry the same fields with the same type-mask bits, so both are
checked alike. A setpoint without roll or pitch rate or thrust (their ignore bits) is
refused: the filter needs all three. One whose yaw rate is flagged ignored
(``ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE``) carries no desired yaw rate
``R_d``; the filter then takes the aircraft's present coordinated yaw rate (no wish
to change the turn), and a non-finite ignored yaw rate is not a fault.
"""

import math
from collections import Counter
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.thrust import ThrustMap

__all__ = ["DesiredSetpoint", "SetpointSource", "AutopilotSetpoints", "ControllerSetpoints"]

_RATES_AND_THRUST = (
    mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink2.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
)
_YAW_RATE = mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE


@dataclass(frozen=True)
class DesiredSetpoint:
    """One desired command to filter.

    Attributes
    ----------
    time_boot_ms : int
        Time of the setpoint on its sender's clock (the vehicle's for ATTITUDE_TARGET,
        the controller's own for an inline SET_ATTITUDE_TARGET).
    u_des : numpy.ndarray, shape (3,)
        ``[A_T, P, Q]`` (m/s^2, rad/s, rad/s).
    yaw_rate_radps : float or None
        The nominal controller's desired yaw rate ``R_d`` (rad/s); None when the
        message flags it ignored.
    """

    time_boot_ms: int
    u_des: np.ndarray
    yaw_rate_radps: float | None


class SetpointSource(Protocol):
    """Turns the messages it owns into desired setpoints."""

    message_type: str
    #: Why the last refused message was refused (a ``rejected`` key); None before any.
    last_rejection: str | None

    def offer(self, msg: mavlink2.MAVLink_message) -> DesiredSetpoint | None:
        """A setpoint from ``msg``, or None when it is unusable (counted in ``rejected``)."""


class AutopilotSetpoints:
    """``u_des`` from the autopilot's ATTITUDE_TARGET (DESIGN.md section 6).

    Parameters
    ----------
    thrust_map : ThrustMap
        The vehicle's thrust map (thrust in [0, 1] to ``A_T``).
    """

    message_type = "ATTITUDE_TARGET"

    def __init__(self, thrust_map: ThrustMap) -> None:
        self.thrust_map = thrust_map
        self.rejected: Counter[str] = Counter()
        self.last_rejection: str | None = None

    def offer(self, msg: mavlink2.MAVLink_message) -> DesiredSetpoint | None:
        """Rates and thrust of one ATTITUDE_TARGET, checked."""
        reason = _refusal(msg)
        if reason is not None:
            self.rejected[reason] += 1
            self.last_rejection = reason
            return None
        u_des = np.array(
            [self.thrust_map.accel_from_thrust(msg.thrust), msg.body_roll_rate, msg.body_pitch_rate]
        )
        yaw_rate = None if msg.type_mask & _YAW_RATE else float(msg.body_yaw_rate)
        return DesiredSetpoint(msg.time_boot_ms, u_des, yaw_rate)


class ControllerSetpoints(AutopilotSetpoints):
    """``u_des`` from an offboard controller's SET_ATTITUDE_TARGET (inline mode)."""

    message_type = "SET_ATTITUDE_TARGET"


def _refusal(msg: mavlink2.MAVLink_message) -> str | None:
    """Why an ATTITUDE_TARGET or SET_ATTITUDE_TARGET cannot be filtered, or None."""
    if msg.type_mask & _RATES_AND_THRUST:
        return "setpoint_without_rates"
    values = (msg.body_roll_rate, msg.body_pitch_rate, msg.thrust)
    yaw_rate_used = not msg.type_mask & _YAW_RATE
    if not all(math.isfinite(v) for v in values) or (
        yaw_rate_used and not math.isfinite(msg.body_yaw_rate)
    ):
        return "setpoint_non_finite"
    if not 0.0 <= msg.thrust <= 1.0:
        return "setpoint_thrust_out_of_range"
    return None
