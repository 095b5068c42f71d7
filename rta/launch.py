"""The ``rta`` console script and ``python -m rta``: quiet when interrupted while starting.

Importing the command line (numpy, pydantic, pymavlink, PIQP) takes about half a second,
and with Python's default handler a Ctrl-C in that time printed a ``KeyboardInterrupt``
traceback. Here SIGINT ends the process with 130 and no traceback from the first line
on, as it does once a command runs (:func:`rta.cli.main` returns 130 for a
``KeyboardInterrupt``); the commands that fly or serve install their own handlers
(:mod:`rta.stop_signals`, the daemon's stop).
"""

import signal
import sys

__all__ = ["main"]


def _interrupted(signum: int, frame: object) -> None:
    sys.exit(128 + signum)


def main() -> int:
    """Run :func:`rta.cli.main`, its imports included, with SIGINT exiting quietly."""
    signal.signal(signal.SIGINT, _interrupted)
    from rta.cli import main as run_command_line

    return run_command_line()
