"""``rta daemon``: the safety filter between the autopilot's setpoints and the aircraft."""

from rta.daemon.service import DaemonOptions, RTADaemon

__all__ = ["DaemonOptions", "RTADaemon"]
