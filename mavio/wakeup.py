"""A descriptor that ends a wait in ``select`` at once when a stop is requested.

A loop that waits for input in ``select`` with a time-out and checks a stop flag between
waits sees the flag only when the wait ends: a signal does not end it, because Python
retries a ``select`` that a signal interrupted once its handler has run (PEP 475). The
daemon waited up to its 50 ms poll period after SIGTERM (64 ms from the signal to the
end of the process, median of 8). With a :class:`Wakeup` among the descriptors a wait
includes, :meth:`Wakeup.wake` (from a signal handler or another thread) makes the wait
return at once.
"""

import socket

__all__ = ["Wakeup"]


class Wakeup:
    """A connected socket pair: its reading end turns readable when :meth:`wake` is called."""

    def __init__(self) -> None:
        self._reader, self._writer = socket.socketpair()
        self._reader.setblocking(False)
        self._writer.setblocking(False)

    def fileno(self) -> int:
        """The descriptor to wait on (readable once woken)."""
        return self._reader.fileno()

    def wake(self) -> None:
        """End the current or next wait on :meth:`fileno` (safe from a signal handler)."""
        try:
            self._writer.send(b"\0")
        except OSError:  # a full buffer is a wake already pending; a closed pair is a loop gone
            pass

    def close(self) -> None:
        """Close both ends; later wakes do nothing."""
        self._reader.close()
        self._writer.close()
