"""The mock autopilot's nominal controller: velocity tracking of the waypoint path.

After Molnar et al. 2024, App. B (DESIGN.md section 3).

With the reference ``r_g, v_g, a_g`` from the waypoint path::

    e_r = r_g - r;   v_c = v_g + K_r e_r;   a_c = a_g + K_r (v_g - v);   e_v = v_c - v
    a_d = a_c + K_v e_v / 2;   [A_T, Q, R_d] = M(x)^-1 a_d

and the roll rate from a Lyapunov backstep on ``V_B = |e_v|^2/2 + (R_d - R)^2/(2 mu)``:
with ``R' = f_R + dR_du . u`` the choice

    P = (k_R (R_d - R) + mu V (e_v . b2) - f_R - dR_dA A_T) / dR_dP

makes ``V_B' = e_v.(v_c' - a_d) - k_R (R_d - R)^2 / mu``: the cross term that a yaw-rate
error puts into the velocity error is cancelled, and ``R`` converges to ``R_d`` at
rate ``k_R`` (``R_d'`` is neglected; it is small on straight and piecewise-straight
paths). Like a real autopilot it keeps to its own envelope: the commanded velocity
``v_c`` is limited to the speed range and to climb angles within the pitch limit,
and ``R_d`` to a coordinated turn at the bank limit. It brakes less and less towards
the slow end of its speed range and not at all below it (``A_T >= K_v (v_min - V)``,
continuous in ``V``), and with the commanded velocity straight
behind, where ``M^-1`` gives no side to turn to, it turns right: tracking alone would
brake the aircraft through the stall to a negative airspeed. Defaults ``K_r = 0.1 I``,
``K_v = 0.6 I`` (1/s), ``mu = 1e-4``, ``k_R = 2`` (1/s).
"""

import math
from dataclasses import dataclass

import numpy as np

from fixedwing import dubins
from fixedwing.mission import Limits
from fixedwing.path import WaypointPath

__all__ = ["NominalCommand", "VelocityTracker"]

_ENVELOPE_USE = 0.9


@dataclass(frozen=True)
class NominalCommand:
    """The autopilot's own setpoint for one step.

    Attributes
    ----------
    u : numpy.ndarray, shape (3,)
        ``[A_T, P, Q]`` (m/s^2, rad/s, rad/s), not yet limited.
    yaw_rate_radps : float
        The desired coordinated yaw rate ``R_d``.
    """

    u: np.ndarray
    yaw_rate_radps: float


class VelocityTracker:
    """Exponentially stable velocity tracking of a waypoint path.

    Parameters
    ----------
    path : WaypointPath
        The reference.
    limits : Limits
        Envelope the controller keeps to (speed, bank and pitch, 90 % of each).
    """

    def __init__(
        self,
        path: WaypointPath,
        limits: Limits,
        K_r: float = 0.1,
        K_v: float = 0.6,
        mu: float = 1e-4,
        k_R: float = 2.0,
    ) -> None:
        self.path = path
        self.K_r = K_r
        self.K_v = K_v
        self.mu = mu
        self.k_R = k_R
        lo, hi = limits.speed_mps
        margin = (1.0 - _ENVELOPE_USE) * (hi - lo) / 2.0
        self.speed_range_mps = (lo + margin, hi - margin)
        self.max_climb_angle_rad = _ENVELOPE_USE * math.radians(limits.pitch_deg)
        self.bank_max_rad = _ENVELOPE_USE * math.radians(limits.bank_deg)

    def command(self, t_s: float, x: np.ndarray) -> NominalCommand:
        """The nominal setpoint at time ``t_s`` and state ``x`` (shape (7,)).

        The arithmetic is on plain floats (3-vectors as tuples): this runs at every
        setpoint of every simulated flight, where small NumPy arrays cost more in
        call overhead than the arithmetic itself.
        """
        r_g, v_g, a_g = self.path.reference(t_s)
        K_r, K_v = self.K_r, self.K_v
        n, e, d, phi, theta, psi, V = (float(c) for c in x)
        ct = math.cos(theta)
        v = (V * ct * math.cos(psi), V * ct * math.sin(psi), -V * math.sin(theta))
        v_c = self._within_envelope(
            tuple(
                float(vg) + K_r * (float(rg) - c)
                for vg, rg, c in zip(v_g, r_g, (n, e, d), strict=True)
            )
        )
        e_v = tuple(vc - vi for vc, vi in zip(v_c, v, strict=True))
        a_d = tuple(
            float(ag) + K_r * (float(vg) - vi) + 0.5 * K_v * ev
            for ag, vg, vi, ev in zip(a_g, v_g, v, e_v, strict=True)
        )
        axes = dubins.body_axes_ned(phi, theta, psi).T.tolist()
        forward, right, down = axes
        V_div = max(V, dubins.MIN_SPEED_MPS)
        A_T = _dot(forward, a_d)
        # a desired velocity behind asks to brake: less and less towards the envelope's
        # slow end, none below it (continuous in V: a switch at the slow end made A_T
        # jump between full braking and none from one setpoint to the next)
        A_T = max(A_T, K_v * (self.speed_range_mps[0] - V))
        Q = -_dot(down, a_d) / V_div
        r_max = dubins.GRAVITY_MPS2 * math.sin(self.bank_max_rad) * abs(ct) / V_div
        lateral = _dot(right, a_d)
        if _dot(forward, v_c) < 0.0 and abs(_dot(right, v_c)) <= 1e-6 * math.sqrt(_dot(v_c, v_c)):
            # the desired velocity straight behind gives no side to turn to: take the right
            lateral = r_max * V_div
        R_d = min(max(lateral / V_div, -r_max), r_max)
        R = dubins.coordinated_yaw_rate(x)
        f_R, dR_du = dubins.yaw_rate_dynamics(x)
        numerator = self.k_R * (R_d - R) + self.mu * V_div * _dot(e_v, right) - f_R
        P = (numerator - float(dR_du[0]) * A_T) / max(float(dR_du[1]), 1e-6)
        return NominalCommand(np.array([A_T, P, Q]), R_d)

    def _within_envelope(self, v_c: tuple[float, float, float]) -> tuple[float, float, float]:
        """Limit the commanded velocity's magnitude and climb angle."""
        speed = math.sqrt(_dot(v_c, v_c))
        if speed < 1e-9:
            return v_c
        horizontal = math.hypot(v_c[0], v_c[1])
        climb = math.atan2(-v_c[2], horizontal)
        climb = max(-self.max_climb_angle_rad, min(self.max_climb_angle_rad, climb))
        speed = min(max(speed, self.speed_range_mps[0]), self.speed_range_mps[1])
        if horizontal > 1e-9:
            hn, he = v_c[0] / horizontal, v_c[1] / horizontal
        else:
            hn, he = 1.0, 0.0
        level = speed * math.cos(climb)
        return (level * hn, level * he, -speed * math.sin(climb))


def _dot(a: tuple[float, ...] | list[float], b: tuple[float, ...] | list[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
