"""The console scripts' entry: quiet when interrupted while the command line is importing.

Importing a command line (numpy, pydantic, pymavlink, PIQP) takes about half a second,
and with Python's default handler a Ctrl-C in that time printed a ``KeyboardInterrupt``
traceback. :func:`launch` makes SIGINT end the process with 130 and no traceback from
the first line on, as it does once a command runs; the commands that fly or serve
install their own handlers. It lives in the mock autopilot's package, which imports
nothing on load and which ``rta`` may import (the reverse is not allowed):
``sim-autopilot`` and ``python -m sim_autopilot`` run :func:`main`, ``rta`` runs
:func:`rta.launch.main`.
"""

import importlib
import os
import signal
import sys

__all__ = ["launch", "main"]


def _interrupted_while_importing(signum: int, frame: object) -> None:
    # os._exit, not sys.exit: a SystemExit raised while an extension module initialises
    # (numpy's, importing datetime) came out as an ImportError with its traceback, exit 1
    os._exit(128 + signum)


def _interrupted(signum: int, frame: object) -> None:
    sys.exit(128 + signum)


def launch(module: str) -> int:
    """Import ``module`` and return its ``main()``, with SIGINT exiting quietly meanwhile.

    While importing, nothing has been written that an exit could lose, so SIGINT ends
    the process at once; from ``main()`` on it raises ``SystemExit(130)``, so that the
    commands' clean-up runs.
    """
    signal.signal(signal.SIGINT, _interrupted_while_importing)
    entry = importlib.import_module(module).main
    signal.signal(signal.SIGINT, _interrupted)
    return entry()


def main() -> int:
    """The ``sim-autopilot`` command (:func:`sim_autopilot.cli.main`)."""
    return launch("sim_autopilot.cli")
