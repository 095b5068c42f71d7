"""Which own-state streams to ask the autopilot for faster (MAV_CMD_SET_MESSAGE_INTERVAL).

The filter needs ATTITUDE, LOCAL_POSITION_NED and VFR_HUD at least once per
``rta.stale_after_s``; PX4's default telemetry streams LOCAL_POSITION_NED at 1 Hz, and a
PX4-like client's audit had the daemon hold every other second. A stream is asked for, at
four per ``rta.stale_after_s``, when all of these hold:

- a hold named it (missing, or the oldest part of a stale state) within the last
  :data:`WINDOW_S` of vehicle time;
- holds have named it for at least ``rta.stale_after_s``: a stream that is only late at
  start-up (a setpoint came before the first VFR_HUD) is not asked for, which would slow
  down a stream already faster than the request (the re-audit's finding);
- its newest message is older than the interval asked for, now;
- the autopilot has not refused the command (it answers UNSUPPORTED or DENIED) since
  it last rebooted: then the holds alone say what is missing.
"""

import math
from collections.abc import Callable, Iterable

__all__ = ["WINDOW_S", "SlowStreams"]

#: Vehicle time (s) for which a hold that named a stream keeps it wanted.
WINDOW_S = 5.0


class SlowStreams:
    """The own-state streams that came too slowly, on the vehicle clock.

    Parameters
    ----------
    stale_after_s : float
        ``rta.stale_after_s``: the streams are asked for at a quarter of it.
    """

    def __init__(self, stale_after_s: float) -> None:
        self.stale_after_s = stale_after_s
        self.interval_s = stale_after_s / 4.0
        self.refused = False
        # message type -> (vehicle time of the first and of the last hold naming it, s)
        self._named: dict[str, tuple[float, float]] = {}

    def named(self, kinds: Iterable[str], t_s: float) -> None:
        """Holds at vehicle time ``t_s`` named these message types."""
        for kind in kinds:
            first_s, last_s = self._named.get(kind, (t_s, -math.inf))
            if not 0.0 <= t_s - last_s <= WINDOW_S:
                first_s = t_s  # a new run of holds (or the clock went back)
            self._named[kind] = (first_s, t_s)

    def due(self, now_s: float, received_s: Callable[[str], float]) -> list[str]:
        """The message types to ask for at vehicle time ``now_s`` (see the module docstring).

        ``received_s(kind)`` is the vehicle time of the newest message of that type
        (minus infinity if none came).
        """
        if self.refused:
            return []
        return [
            kind
            for kind, (first_s, last_s) in self._named.items()
            if 0.0 <= now_s - last_s <= WINDOW_S
            and last_s - first_s >= self.stale_after_s
            and now_s - received_s(kind) > self.interval_s
        ]
