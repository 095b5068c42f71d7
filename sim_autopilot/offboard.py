"""Which SET_ATTITUDE_TARGET the autopilot obeys, and when it falls back to its own setpoints.

A setpoint is accepted only if it comes from the configured RTA (system and
component id; the link has already checked the signature when signing is on),
is addressed to this autopilot, asks for body rates and thrust with the attitude
ignored (``type_mask`` bit 128, rate bits clear), carries finite numbers with a
thrust in [0, 1], and echoes a ``time_boot_ms`` that is neither in the future nor
older than ``offboard_timeout_s``. Every rejection is counted by reason.

The RTA is in control while its last accepted setpoint is younger than
``offboard_timeout_s`` (simulated time, like PX4's COM_OF_LOSS_T); after that the
autopilot flies its own setpoints and counts one failsafe event.
"""

import logging
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import Mission
from fixedwing.thrust import ThrustMap

__all__ = ["OffboardGate", "Transition"]

log = logging.getLogger("sim_autopilot")

_RATE_IGNORE_BITS = (
    mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink2.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
)


@dataclass(frozen=True)
class Transition:
    """A change of who flies the aircraft, for STATUSTEXT and logs."""

    offboard: bool
    text: str


class OffboardGate:
    """Accepts or rejects the RTA's setpoints and tracks offboard control.

    Parameters
    ----------
    system_id, autopilot_component_id, rta_component_id : int
        MAVLink identities from the mission's ``mavlink`` section.
    timeout_s : float
        ``sim.offboard_timeout_s``.
    thrust_map : ThrustMap
        Maps the setpoint's thrust to ``A_T``.
    """

    def __init__(
        self,
        system_id: int,
        autopilot_component_id: int,
        rta_component_id: int,
        timeout_s: float,
        thrust_map: ThrustMap,
    ) -> None:
        self.system_id = system_id
        self.autopilot_component_id = autopilot_component_id
        self.rta_component_id = rta_component_id
        self.timeout_s = timeout_s
        self.thrust_map = thrust_map
        self.rejected: Counter[str] = Counter()
        self.last_rejection: str | None = None
        self.accepted = 0
        self.failsafe_events = 0
        self.offboard = False
        self.last_echo_ms: int | None = None
        self._command: np.ndarray | None = None
        self._accepted_at_s = -math.inf

    @classmethod
    def from_mission(cls, mission: Mission) -> "OffboardGate":
        """The gate of ``mission``: its identities, time-out and thrust map."""
        ids = mission.mavlink
        return cls(
            ids.system_id,
            ids.autopilot_component_id,
            ids.rta_component_id,
            mission.sim.offboard_timeout_s,
            mission.vehicle.thrust.thrust_map(),
        )

    def is_rta(self, msg: mavlink2.MAVLink_message) -> bool:
        """The message comes from the configured RTA's system and component."""
        return (
            msg.get_srcSystem() == self.system_id
            and msg.get_srcComponent() == self.rta_component_id
        )

    def offer(self, msg: mavlink2.MAVLink_message, now_s: float) -> bool:
        """Consider one SET_ATTITUDE_TARGET received at simulated time ``now_s``."""
        reason = self._rejection(msg, now_s)
        self.last_rejection = reason
        if reason is not None:
            self.rejected[reason] += 1
            log.debug(
                "SET_ATTITUDE_TARGET from %d/%d at %.3f s refused: %s",
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                now_s,
                reason,
            )
            return False
        self._command = np.array(
            [self.thrust_map.accel_from_thrust(msg.thrust), msg.body_roll_rate, msg.body_pitch_rate]
        )
        self._accepted_at_s = now_s
        self.last_echo_ms = msg.time_boot_ms
        self.accepted += 1
        return True

    def _rejection(self, msg: mavlink2.MAVLink_message, now_s: float) -> str | None:
        if not self.is_rta(msg):
            return "wrong_source"
        if msg.target_system not in (0, self.system_id) or msg.target_component not in (
            0,
            self.autopilot_component_id,
        ):
            return "wrong_target"
        if not msg.type_mask & mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE or (
            msg.type_mask & _RATE_IGNORE_BITS
        ):
            return "unsupported_type_mask"
        values = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust)
        if not all(math.isfinite(v) for v in values):
            return "non_finite"
        if not 0.0 <= msg.thrust <= 1.0:
            return "thrust_out_of_range"
        echo_s = msg.time_boot_ms / 1000.0
        if echo_s > now_s + 1e-9:
            return "from_the_future"
        if echo_s < now_s - self.timeout_s:
            return "stale"
        return None

    def command(self, now_s: float) -> np.ndarray | None:
        """The RTA's ``[A_T, P, Q]`` if its last setpoint is still fresh, else ``None``."""
        if now_s - self._accepted_at_s <= self.timeout_s:
            return self._command
        return None

    def update(self, now_s: float) -> Transition | None:
        """Switch between offboard and own control; one failsafe event per loss."""
        fresh = self.command(now_s) is not None
        if fresh and not self.offboard:
            self.offboard = True
            return Transition(True, "RTA setpoints accepted: offboard")
        if not fresh and self.offboard:
            self.offboard = False
            self.failsafe_events += 1
            return Transition(False, f"RTA lost for {self.timeout_s:g} s: own setpoints")
        return None
