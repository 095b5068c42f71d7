"""The ``sim-autopilot`` console script and ``python -m sim_autopilot``: quiet if interrupted early.

As :mod:`rta.launch` for the ``rta`` command (the autopilot never imports ``rta``): a
SIGINT while the command line is still importing ends the process with 130 and no
traceback; a flight installs its own stop handlers (:func:`sim_autopilot.cli.main`).
"""

import signal
import sys

__all__ = ["main"]


def _interrupted(signum: int, frame: object) -> None:
    sys.exit(128 + signum)


def main() -> int:
    """Run :func:`sim_autopilot.cli.main`, its imports included, with SIGINT exiting quietly."""
    signal.signal(signal.SIGINT, _interrupted)
    from sim_autopilot.cli import main as run_command_line

    return run_command_line()
