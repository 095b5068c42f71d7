"""Busy polling: after input, read without blocking for a short window before waiting again.

In a lockstep simulation two processes hand each step to each other: the mock
autopilot's telemetry and setpoint, the RTA's answer, the next step. Each message
comes within about a millisecond of the last, and a process that waits for it in the
kernel (``select`` with a time-out) lets its CPU idle and wakes it cold: measured on
the 2-CPU machine of ``docs/benchmarks.md``, a 60 s lockstep loopback flight took
1.3-1.6 times as long as with both processes polling without blocking for 2 ms after
their last message (``docs/optimisation.md``, seventh round).

The price is a CPU kept busy while the window is open, so the window is short and
opened only by input (or, for the autopilot, by the setpoint it has just sent), and
busy polling only pays where each process has a CPU of its own:
:func:`usable_cpus` says how many this process may run on.
"""

import math
import os
import time

__all__ = [
    "BusyWindow",
    "check_busy_poll",
    "lockstep_window_s",
    "usable_cpus",
    "LOCKSTEP_WINDOW_S",
    "MAX_BUSY_POLL_S",
]

#: Longest window accepted (s): a longer one is a CPU spent, not a wake-up saved.
MAX_BUSY_POLL_S = 0.1
#: The window of a lockstep simulation (s): longer than a step's answer usually takes.
LOCKSTEP_WINDOW_S = 0.002


def usable_cpus() -> int:
    """How many CPUs this process may run on (its affinity where the OS tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def lockstep_window_s() -> float:
    """:data:`LOCKSTEP_WINDOW_S` if this process may use two CPUs or more, else 0 (off).

    On one CPU, a process polling without blocking would only keep its peer from
    running.
    """
    return LOCKSTEP_WINDOW_S if usable_cpus() >= 2 else 0.0


def check_busy_poll(window_s: float, option: str) -> float:
    """``window_s`` if it is a usable window (0 to :data:`MAX_BUSY_POLL_S` s), else ValueError."""
    if not (math.isfinite(window_s) and 0.0 <= window_s <= MAX_BUSY_POLL_S):
        raise ValueError(f"{option} needs seconds from 0 to {MAX_BUSY_POLL_S:g}, not {window_s:g}")
    return window_s


class BusyWindow:
    """The time-out of each poll of a loop: 0 while the window is open, else the loop's own.

    Parameters
    ----------
    window_s : float
        How long (s, wall clock) the window stays open after :meth:`open`; 0 never
        opens it, and the loop waits as it would without busy polling.
    """

    __slots__ = ("window_s", "_until")

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self._until = -math.inf

    def open(self) -> None:
        """Input came (or an answer is expected): poll without blocking for the window."""
        if self.window_s > 0.0:
            self._until = time.perf_counter() + self.window_s

    def timeout(self, wait_s: float) -> float:
        """The time-out for the next poll (s): 0 inside the window, ``wait_s`` after it."""
        if self._until > -math.inf and time.perf_counter() < self._until:
            return 0.0
        return wait_s
