"""MAVLink peers played by a test: an autopilot that sends scripted steps, a controller.

Both are plain :class:`~mavio.MavEndpoint` users on 127.0.0.1, driven from the test's
own loop (one thread), so a test says exactly what goes on the wire and when, and
keeps everything that comes back with its arrival time.
"""

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import Mission
from mavio import MavEndpoint
from sim_autopilot import telemetry

__all__ = ["Heard", "ScriptedAutopilot", "ScriptedController"]


@dataclass
class Heard:
    """Everything a scripted peer received: ``(arrival wall time, message)`` in order."""

    messages: list[tuple[float, mavlink2.MAVLink_message]] = field(default_factory=list)

    def of_type(self, kind: str) -> list[mavlink2.MAVLink_message]:
        return [m for _, m in self.messages if m.get_type() == kind]

    def times_of(self, kind: str) -> list[float]:
        return [t for t, m in self.messages if m.get_type() == kind]

    def texts(self) -> list[str]:
        return [m.text for m in self.of_type("STATUSTEXT")]


class ScriptedAutopilot:
    """The autopilot's side of the daemon's link: origin, state and ATTITUDE_TARGET.

    Listens (``udpin``) on the mission's autopilot port, as sysid 1 / compid 1, and
    holds the mission's initial state; with ``signing_key`` it signs and verifies.
    :meth:`send_step` sends one control step stamped ``t_ms``; the clock advances by
    the period before each step while :attr:`clock_moves` is set, so a test can stop it.
    """

    def __init__(
        self, mission: Mission, period_s: float = 0.02, signing_key: bytes | None = None
    ) -> None:
        port = int(mission.mavlink.autopilot_url.rsplit(":", 1)[1])
        self.ep = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1, signing_key=signing_key)
        self.period_s = period_s
        self.origin = mission.origin.geodetic()
        self.thrust_map = mission.vehicle.thrust.thrust_map()
        initial = mission.vehicle.initial
        yaw = math.radians(initial.yaw_deg)
        self.x = np.array([*initial.position_ned_m, 0.0, 0.0, yaw, initial.speed_mps])
        self.t_ms = 1000
        self.clock_moves = True
        self.sent_stamps: list[int] = []
        self.heard = Heard()

    def send_step(self) -> None:
        """One control step: the NED origin, the state telemetry, ATTITUDE_TARGET."""
        if self.clock_moves:
            self.t_ms += round(self.period_s * 1000)
        mav = self.ep.mav
        messages = telemetry.origin_messages(mav, self.origin, self.t_ms * 1000)
        messages += telemetry.state_messages(
            mav, self.t_ms, self.x, np.zeros(3), self.thrust_map.trim, self.origin
        )
        messages.append(
            telemetry.attitude_target(mav, self.t_ms, self.x, np.zeros(3), 0.0, self.thrust_map)
        )
        for msg in messages:
            self.ep.send(msg)
        self.sent_stamps.append(self.t_ms)

    def read(self, duration_s: float) -> None:
        """Keep what arrives for ``duration_s``."""
        _read(self.ep, self.heard, duration_s)

    def fly(self, duration_s: float, between=None) -> None:
        """A step every period for ``duration_s``; ``between()`` runs after each step."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            step_end = time.monotonic() + self.period_s
            self.send_step()
            if between is not None:
                between()
            self.read(max(step_end - time.monotonic(), 0.0))

    def close(self) -> None:
        self.ep.close()


class ScriptedController:
    """An offboard controller on the daemon's upstream link (``udpout`` to ``port``).

    System 1, component 196 (ONBOARD_COMPUTER2); its clock for ``time_boot_ms`` is
    its own (here the monotonic clock plus an offset, far from the vehicle's). With
    ``signing_key`` it signs what it sends and accepts only validly signed frames.
    """

    CLOCK_OFFSET_MS = 5_000_000

    def __init__(self, port: int, signing_key: bytes | None = None) -> None:
        self.ep = MavEndpoint(f"udpout:127.0.0.1:{port}", 1, 196, signing_key=signing_key)
        self.heard = Heard()

    def now_ms(self) -> int:
        return round(time.monotonic() * 1000) + self.CLOCK_OFFSET_MS

    def hello(self) -> None:
        self.ep.send(
            self.ep.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 4
            )
        )

    def setpoint(self, rates=(0.0, 0.0, 0.0), thrust=0.5, target=(1, 1)) -> None:
        """SET_ATTITUDE_TARGET: body roll, pitch and yaw rates (rad/s), thrust in [0, 1]."""
        self.ep.send(
            self.ep.mav.set_attitude_target_encode(
                self.now_ms(), *target, 128, [1.0, 0.0, 0.0, 0.0], *rates, thrust
            )
        )

    def read(self, duration_s: float) -> None:
        """Keep what arrives for ``duration_s``."""
        _read(self.ep, self.heard, duration_s)

    def close(self) -> None:
        self.ep.close()


def _read(ep: MavEndpoint, heard: Heard, duration_s: float) -> None:
    end = time.monotonic() + duration_s
    while True:
        for msg in ep.poll(max(end - time.monotonic(), 0.0)):
            heard.messages.append((time.monotonic(), msg))
        if time.monotonic() >= end:
            return
