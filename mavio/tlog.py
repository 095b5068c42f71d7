"""Telemetry logs in pymavlink's ``.tlog`` format.

Each record is an 8-byte big-endian timestamp (microseconds since the Unix epoch)
followed by the message's frame exactly as sent or received (``msg.get_msgbuf()``,
signature included). ``pymavlink.mavutil.mavlink_connection(path)``, MAVProxy and
``mavlogdump.py`` read it.

Records are buffered and handed to the operating system at least every
``flush_interval_s`` (:data:`~mavio.flush.FLUSH_INTERVAL_S`, 0.5 s, by default, see
:mod:`mavio.flush`): by the next :meth:`TlogWriter.write` after the interval, or by
:meth:`TlogWriter.flush_if_due`, which a writer's owner calls periodically so that the
last records of a quiet link do not wait in the buffer. :meth:`TlogWriter.close` (and
leaving a ``with`` block) writes everything, so a process that stops on SIGINT,
SIGTERM or normally loses nothing; one that is killed (SIGKILL, power loss) loses at
most the records of the last interval, and the file stays readable up to its last
complete record.
"""

import math
import os
import struct
import time
from collections.abc import Callable
from typing import IO

from pymavlink.dialects.v20 import common as mavlink2

from mavio.flush import FLUSH_INTERVAL_S, FlushSchedule

__all__ = ["TlogWriter"]

_TIMESTAMP = struct.Struct(">Q")
_BUFFER_BYTES = 64 * 1024


class TlogWriter:
    """Append MAVLink messages with their time to a ``.tlog`` file.

    Parameters
    ----------
    path : str or os.PathLike
        The file; created or truncated (``append=False``) or extended.
    append : bool
        Add to an existing file instead of starting a new one.
    flush_interval_s : float
        Longest time a record stays in the buffer (s); 0 flushes every record.
    clock : callable, optional
        Monotonic clock (s) for the flush interval; for tests.

    Examples
    --------
    >>> with TlogWriter("flight.tlog") as log:  # doctest: +SKIP
    ...     for msg in endpoint.poll(0.1):
    ...         log.write(msg)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        append: bool = False,
        flush_interval_s: float = FLUSH_INTERVAL_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._schedule = FlushSchedule(flush_interval_s, clock)
        self.path = os.fspath(path)
        self._file: IO[bytes] | None = open(
            self.path, "ab" if append else "wb", buffering=_BUFFER_BYTES
        )
        self.records = 0

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._file is None

    def write(self, msg: mavlink2.MAVLink_message, t_unix_s: float | None = None) -> None:
        """Write one record (flushed with the buffer once ``flush_interval_s`` has passed).

        Parameters
        ----------
        msg : MAVLink_message
            A message that was received or packed (sent), so it has its frame bytes.
        t_unix_s : float, optional
            Time of the message (s since the Unix epoch); now if omitted.

        Raises
        ------
        ValueError
            If the writer is closed, the message was never packed or received, or the
            time is negative or not finite.
        """
        if self._file is None:
            raise ValueError(f"write to closed tlog {self.path!r}")
        frame = msg.get_msgbuf()
        if not frame:
            raise ValueError(
                f"{msg.get_type()} has no frame bytes: log it after sending or receiving it"
            )
        t = time.time() if t_unix_s is None else float(t_unix_s)
        if not (math.isfinite(t) and t >= 0):
            raise ValueError(f"t_unix_s must be a finite time after 1970, got {t_unix_s!r}")
        self._file.write(_TIMESTAMP.pack(int(t * 1e6)) + bytes(frame))
        self.records += 1
        self._schedule.wrote()
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Flush if records have waited ``flush_interval_s`` or more since the last flush."""
        if self._schedule.due:
            self.flush()

    def flush(self) -> None:
        """Hand every buffered record to the operating system now."""
        if self._file is not None:
            self._file.flush()
        self._schedule.flushed()

    def close(self) -> None:
        """Flush and close the file; idempotent."""
        if self._file is not None:
            self._file.close()
            self._file = None
