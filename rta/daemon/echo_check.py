"""Whether the autopilot's ATTITUDE_TARGET repeats the daemon's own commands.

The daemon filters the nominal controller's setpoint that ATTITUDE_TARGET carries. PX4
in offboard mode reports there the setpoint it was given instead, that is the daemon's
last command: the daemon then filters its own output, and every intervention is kept
and compounded (a PX4-like client's audit: the speed fell to the stall limit and the
altitude from 150 m to 56 m with nothing near). With PX4 the daemon belongs inline,
between the offboard controller and the autopilot (``--upstream``).

An echo is recognised when a setpoint's roll and pitch rates are exactly, as the 32-bit
floats of the wire, those of the last command that changed them. A command that passed
the rates on unchanged is not compared: a nominal controller that holds its setpoint
would repeat it too; nor one that changed them by less than :data:`MIN_CHANGE_RADPS`
(the QP's rounding: a desired roll rate of -3.8e-33 rad/s answered with 0, and the next
setpoint's exact 0 was taken for an echo in `rta sim`); nor one with a rate at a bound of
the input box, where a nominal controller's own saturation can give the same number.
"""

import struct

import numpy as np

__all__ = ["ECHOES_TO_REPORT", "MIN_CHANGE_RADPS", "EchoCheck"]

#: Echoes in a row before they are reported on the link.
ECHOES_TO_REPORT = 3
#: Smallest change of a rate (rad/s) that makes a command worth comparing.
MIN_CHANGE_RADPS = 1e-6
_FLOAT32_PAIR = struct.Struct("<2f")


class EchoCheck:
    """Compares each ATTITUDE_TARGET's rates with the last command that changed them.

    Parameters
    ----------
    u_min, u_max : numpy.ndarray, shape (3,)
        The input box ``[A_T, P, Q]`` (the vehicle's), whose rate bounds are not compared.
    """

    def __init__(self, u_min: np.ndarray, u_max: np.ndarray) -> None:
        _, self._p_lo, self._q_lo = u_min.tolist()
        _, self._p_hi, self._q_hi = u_max.tolist()
        self._changed: tuple[float, float] | None = None
        #: Setpoints in a row that repeated a command.
        self.in_a_row = 0

    def commanded(self, u_des: np.ndarray, u: np.ndarray) -> None:
        """Note a command ``u`` for ``u_des`` (``[A_T, P, Q]``, inside the box).

        Its rates are kept if it changed them by :data:`MIN_CHANGE_RADPS` or more and
        neither is at a bound. On floats: this runs for every setpoint answered.
        """
        _, p, q = u.tolist()
        _, p_des, q_des = u_des.tolist()
        inside = self._p_lo < p < self._p_hi and self._q_lo < q < self._q_hi
        changed = max(abs(p - p_des), abs(q - q_des)) >= MIN_CHANGE_RADPS
        self._changed = _on_the_wire(p, q) if inside and changed else None

    def repeats_command(self, roll_rate_radps: float, pitch_rate_radps: float) -> bool:
        """Whether a setpoint with these rates (rad/s, as received) repeats the last change."""
        echo = self._changed is not None and (roll_rate_radps, pitch_rate_radps) == self._changed
        self.in_a_row = self.in_a_row + 1 if echo else 0
        return echo


def _on_the_wire(roll_rate_radps: float, pitch_rate_radps: float) -> tuple[float, float]:
    """The two rates as a 32-bit MAVLink field gives them back."""
    return _FLOAT32_PAIR.unpack(_FLOAT32_PAIR.pack(roll_rate_radps, pitch_rate_radps))
