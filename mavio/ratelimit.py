"""Rate-limited logging: at most one line per reason per interval; counters count every event."""

import logging
import time
from collections.abc import Callable

__all__ = ["RateLimitedLog"]


class RateLimitedLog:
    """Log at most one line per reason every ``interval_s``; say how many were held back.

    Parameters
    ----------
    logger : logging.Logger
        Where the lines go.
    interval_s : float
        Shortest time between two lines of the same reason (s).
    clock : callable, optional
        Monotonic clock (s); for tests.
    """

    def __init__(
        self,
        logger: logging.Logger,
        interval_s: float = 5.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.logger = logger
        self.interval_s = interval_s
        self._clock = clock
        self._last_s: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def log(self, level: int, reason: str, message: str, *args: object) -> bool:
        """Log ``message % args`` under ``reason`` unless one was logged recently.

        Returns
        -------
        bool
            Whether the line was written.
        """
        now = self._clock()
        last = self._last_s.get(reason)
        if last is not None and now - last < self.interval_s:
            self._held[reason] = self._held.get(reason, 0) + 1
            return False
        held = self._held.pop(reason, 0)
        self._last_s[reason] = now
        if held:
            message += " (%d more %s in the last %.0f s)"
            args = (*args, held, reason, now - last)
        self.logger.log(level, message, *args)
        return True

    def warning(self, reason: str, message: str, *args: object) -> bool:
        """:meth:`log` at WARNING level."""
        return self.log(logging.WARNING, reason, message, *args)
