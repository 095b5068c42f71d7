"""The ``rta`` console script and ``python -m rta``: quiet when interrupted while starting.

A SIGINT while the command line is still importing ends the process with 130 and no
traceback (:func:`sim_autopilot.launch.launch`); :func:`rta.cli.main` returns 130 for a
``KeyboardInterrupt`` once it runs, and the commands that fly or serve install their
own handlers (:mod:`rta.stop_signals`, the daemon's stop).
"""

from sim_autopilot.launch import launch

__all__ = ["main"]


def main() -> int:
    """The ``rta`` command (:func:`rta.cli.main`)."""
    return launch("rta.cli")
