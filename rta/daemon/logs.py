"""The daemon's JSON-lines log of interventions: one line per filtered setpoint that changed.

Also one per setpoint filtered inside an object's collision sphere, changed or not
(``violated``: separation is lost, and the rows that say so are listed as ``inside``).
Each line holds the vehicle time, the status, the infeasible and violated flags,
``u_des`` and ``u`` (``[A_T, P, Q]``, m/s^2 and rad/s), the solver time, ``R*`` and
the binding barriers with their ``h``. Lines are buffered and handed to the
operating system at least every ``flush_interval_s`` (0.5 s by default, as the
``.tlog``: by the next line after the interval or by :meth:`InterventionLog.flush_if_due`,
which the daemon calls on every pass of its loop); :meth:`InterventionLog.close`
writes the rest. A daemon stopped by SIGINT, SIGTERM or normally loses no line; a
killed one loses at most the last interval's lines, and every line on disk is whole.
"""

import json
import time
from collections.abc import Callable
from pathlib import Path

from mavio.flush import FLUSH_INTERVAL_S, FlushSchedule
from rta.filter.safety_filter import FilterResult

__all__ = ["InterventionLog"]


class InterventionLog:
    """Append interventions to ``path`` as JSON lines.

    Parameters
    ----------
    path : str or Path
        The file (appended to).
    flush_interval_s : float
        Longest time a line stays in the buffer (s); 0 flushes every line.
    clock : callable, optional
        Monotonic clock (s) for the flush interval; for tests.
    """

    def __init__(
        self,
        path: str | Path,
        flush_interval_s: float = FLUSH_INTERVAL_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._schedule = FlushSchedule(flush_interval_s, clock)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("a", encoding="utf-8")
        self.lines = 0

    def write(self, time_boot_ms: int, result: FilterResult) -> None:
        """One intervention."""
        record = {
            "t_s": time_boot_ms / 1000.0,
            "status": result.status,
            "infeasible": result.infeasible,
            "violated": result.violated,
            "u_des": [round(float(v), 6) for v in result.u_des],
            "u": [round(float(v), 6) for v in result.u],
            "solve_time_us": round(result.solve_time_s * 1e6, 1),
            "yaw_rate_ref_radps": result.yaw_rate_ref_radps,
            "active": [{"name": r.name, "h": float(r.h)} for r in result.active_rows],
            "inside": list(result.inside),
            "dropped_objects": result.dropped,
        }
        self._file.write(json.dumps(record) + "\n")
        self.lines += 1
        self._schedule.wrote()
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Flush if lines have waited ``flush_interval_s`` or more since the last flush."""
        if self._schedule.due:
            self._file.flush()
            self._schedule.flushed()

    def close(self) -> None:
        """Write the buffered lines and close the file."""
        self._file.close()
