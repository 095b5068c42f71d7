"""SIGINT and SIGTERM as a request to end a run early, keeping what was flown.

``rta sim`` and ``rta loopback`` check the request between steps (or while they wait
for the autopilot) instead of being unwound by an exception wherever the signal
lands: the flight so far is then a complete result document with ``completed`` false
(DESIGN.md section 8: every simulation and loopback run writes one), and the command
exits with ``128 + signal number`` (130 for SIGINT, 143 for SIGTERM), as a shell reports
a process stopped by that signal.
"""

import signal
import threading
import types

from mavio.wakeup import Wakeup

__all__ = ["StopSignals"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopSignals:
    """Record the first SIGINT or SIGTERM while the ``with`` block runs.

    Inside the block the two signals only set :attr:`signum` and wake :attr:`wakeup`
    (so a ``select`` that includes it returns at once); the handlers that were there
    before come back when the block ends. Signals reach the main thread only: in any
    other the block installs nothing, and no stop is ever requested.

    Attributes
    ----------
    signum : int or None
        The first signal that arrived, None while none has.
    wakeup : Wakeup
        Readable once a signal has arrived.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.wakeup = Wakeup()
        self._previous: dict[int, object] = {}

    def __enter__(self) -> "StopSignals":
        if threading.current_thread() is threading.main_thread():
            for signum in _SIGNALS:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self.wakeup.close()

    def requested(self) -> bool:
        """Whether a stop signal has arrived."""
        return self.signum is not None

    @property
    def name(self) -> str:
        """The signal's name, e.g. ``"SIGINT"`` (empty while none has arrived)."""
        return signal.Signals(self.signum).name if self.signum is not None else ""

    @property
    def exit_code(self) -> int:
        """``128 + signum``: the shell's code for a process stopped by that signal."""
        return 128 + (self.signum or 0)

    def _handle(self, signum: int, frame: types.FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
        self.wakeup.wake()
