"""The daemon's own answer time: from its poll seeing input to the command written.

For every answered setpoint the daemon measures, on its own monotonic clock, the time
from the moment its wait for input ended to the moment the SET_ATTITUDE_TARGET went
into the socket: decoding the datagrams that came with the setpoint, handling the
messages ahead of it, the traffic snapshot, the filter step and the encode. Not
included: the time a datagram waited in the socket while the daemon was busy, and the
wire and the wake-ups at both ends, which only a peer can see (``scripts/bench.py
latency`` measures the round trip from a separate probe and puts both side by side).

The same kind of gauge times the filter step alone (``filter_us_*``: the C3BF rows,
the QP and its checks, :meth:`rta.filter.safety_filter.SafetyFilter.step`), so the
final log line says how much of the answer the filter was, on the machine it ran on.

The last :data:`WINDOW` answers are kept in a fixed ring, so the memory is bounded on
a daemon that runs for days and the median and p99 describe the recent past; the
maximum covers the whole run. They are reported as gauges in the daemon's final log
line (:meth:`AnswerTimes.gauges`).
"""

import math

__all__ = ["WINDOW", "AnswerTimes"]

#: Answers kept for the median and the p99 (about 41 s of 100 Hz setpoints).
WINDOW = 4096


class AnswerTimes:
    """Answer times (s) of the last ``window`` setpoints and the largest of the run.

    Parameters
    ----------
    window : int
        Ring size, at least 1.
    name : str
        Prefix of the gauges' names: ``answer`` (``answer_us_median``, ...) or
        ``filter`` for the filter step's own time.
    """

    def __init__(self, window: int = WINDOW, name: str = "answer") -> None:
        if window < 1:
            raise ValueError(f"window must be at least 1, got {window}")
        self.name = name
        self._ring = [0.0] * window
        self._count = 0
        self._max_s = 0.0

    def __len__(self) -> int:
        """Answers recorded in the whole run."""
        return self._count

    def add(self, seconds: float) -> None:
        """Record one answer time (s)."""
        self._ring[self._count % len(self._ring)] = seconds
        self._count += 1
        if seconds > self._max_s:
            self._max_s = seconds

    def gauges(self) -> dict[str, int]:
        """``<name>_us_median`` and ``<name>_us_p99`` of the window, ``<name>_us_max``.

        Whole microseconds. Percentiles are nearest-rank (each is a recorded time).
        Empty before the first answer, so a daemon that never answered reports no
        made-up zero.
        """
        if not self._count:
            return {}
        recent = sorted(self._ring[: min(self._count, len(self._ring))])
        return {
            f"{self.name}_us_median": _microseconds(_nearest_rank(recent, 0.50)),
            f"{self.name}_us_p99": _microseconds(_nearest_rank(recent, 0.99)),
            f"{self.name}_us_max": _microseconds(self._max_s),
        }


def _nearest_rank(ordered: list[float], fraction: float) -> float:
    """The smallest recorded value with at least ``fraction`` of the values at or below it."""
    return ordered[max(math.ceil(fraction * len(ordered)) - 1, 0)]


def _microseconds(seconds: float) -> int:
    return round(seconds * 1e6)
