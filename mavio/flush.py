"""When a buffered log file is due for a flush: once a record has waited long enough.

The daemon's two logs, the ``.tlog`` (:class:`~mavio.tlog.TlogWriter`) and the
intervention log (:class:`rta.daemon.logs.InterventionLog`), buffer their records and
hand them to the operating system at least every :data:`FLUSH_INTERVAL_S`: a flush
per record cost a system call per message on the daemon's answer path, and a killed
process then loses at most the last interval.
"""

import math
import time
from collections.abc import Callable

__all__ = ["FLUSH_INTERVAL_S", "FlushSchedule"]

#: Longest time records wait in the buffer before they go to the operating system (s).
FLUSH_INTERVAL_S = 0.5


class FlushSchedule:
    """Track whether records wait in a buffer and since when the last flush was.

    Parameters
    ----------
    interval_s : float
        Longest time a record stays in the buffer (s); 0 flushes every record.
    clock : callable, optional
        Monotonic clock (s); for tests.

    Raises
    ------
    ValueError
        If ``interval_s`` is negative or not finite.
    """

    def __init__(
        self, interval_s: float = FLUSH_INTERVAL_S, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if not (math.isfinite(interval_s) and interval_s >= 0):
            raise ValueError(f"flush_interval_s must be >= 0 s, got {interval_s!r}")
        self.interval_s = interval_s
        self._clock = clock
        self._flushed_at = clock()
        self._pending = False

    def wrote(self) -> None:
        """A record went into the buffer."""
        self._pending = True

    @property
    def due(self) -> bool:
        """Records have waited ``interval_s`` or more since the last flush."""
        return self._pending and self._clock() - self._flushed_at >= self.interval_s

    def flushed(self) -> None:
        """The buffer was just handed to the operating system."""
        self._pending = False
        self._flushed_at = self._clock()
