"""The 3D Dubins fixed-wing model of the seed paper (eq. kinematic_model).

State ``x = [n, e, d, phi, theta, psi, V]``: position in the local NED frame (m),
3-2-1 Euler angles roll, pitch, yaw (rad) and true airspeed along body x (m/s).
Input ``u = [A_T, P, Q]``: longitudinal acceleration (m/s^2) and body roll and
pitch rates (rad/s). The body yaw rate is not an input: the aircraft flies
coordinated turns, ``R = g sin(phi) cos(theta) / V``.

Two regularisations keep the model defined everywhere (DESIGN.md section 4):
``V`` is floored at :data:`MIN_SPEED_MPS` wherever it divides, and ``cos(theta)`` is
kept at least :data:`MIN_COS_PITCH` in magnitude where the Euler kinematics divide
by it. Both floors lie far outside any flight envelope, so inside the envelope the
model is exact.
"""

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "GRAVITY_MPS2",
    "MIN_SPEED_MPS",
    "MIN_COS_PITCH",
    "STATE_SIZE",
    "StateLike",
    "INPUT_SIZE",
    "body_axes_ned",
    "body_axes_rows",
    "coordinated_yaw_rate",
    "drift",
    "input_matrix",
    "attitude_rate_rows",
    "state_derivative",
    "rk4_step",
    "velocity_ned",
    "acceleration_map",
    "yaw_rate_dynamics",
]

GRAVITY_MPS2 = 9.81
MIN_SPEED_MPS = 1.0
MIN_COS_PITCH = 1e-3
STATE_SIZE = 7
INPUT_SIZE = 3

#: A state as an array or, for scalar code, a list of its seven floats.
StateLike = np.ndarray | Sequence[float]


def _speed_for_division(V: float) -> float:
    return max(V, MIN_SPEED_MPS)


def _cos_pitch_for_division(theta: float) -> float:
    c = math.cos(theta)
    return c if abs(c) >= MIN_COS_PITCH else math.copysign(MIN_COS_PITCH, c)


def body_axes_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """Rotation from body to NED axes for 3-2-1 Euler angles.

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw (rad).

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        ``R_nb``; its columns are the body x, y, z axes expressed in NED.
    """
    return np.array(body_axes_rows(phi, theta, psi))


def body_axes_rows(phi: float, theta: float, psi: float) -> list[list[float]]:
    """:func:`body_axes_ned` as nested lists of floats (rows of ``R_nb``), for scalar code."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    return [
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ]


def coordinated_yaw_rate(x: StateLike) -> float:
    """Body yaw rate of a coordinated turn, ``R = g sin(phi) cos(theta) / V`` (rad/s)."""
    return GRAVITY_MPS2 * math.sin(x[3]) * math.cos(x[4]) / _speed_for_division(x[6])


def drift(x: StateLike) -> np.ndarray:
    """Drift vector field ``f(x)``, shape (7,), units of the state per second."""
    phi, theta, psi, V = x[3], x[4], x[5], x[6]
    st, ct = math.sin(theta), math.cos(theta)
    (roll_rate, pitch_rate), _ = attitude_rate_rows(x)
    yaw_rate = GRAVITY_MPS2 / _speed_for_division(V) * math.sin(phi) * math.cos(phi)
    return np.array(
        [
            V * ct * math.cos(psi),
            V * ct * math.sin(psi),
            -V * st,
            roll_rate,
            pitch_rate,
            yaw_rate,
            0.0,
        ]
    )


def input_matrix(x: StateLike) -> np.ndarray:
    """Input matrix ``g(x)``, shape (7, 3), columns for ``A_T``, ``P``, ``Q``."""
    _, (roll_row, pitch_row) = attitude_rate_rows(x)
    g = np.zeros((7, 3))
    g[3] = roll_row
    g[4] = pitch_row
    g[5, 2] = math.sin(x[3]) / _cos_pitch_for_division(x[4])
    g[6, 0] = 1.0
    return g


def attitude_rate_rows(
    x: StateLike,
) -> tuple[tuple[float, float], tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """Entries 3 and 4 of :func:`drift` and rows 3 and 4 of :func:`input_matrix`, as floats.

    ``phi' = f[3] + g[3] . u`` and ``theta' = f[4] + g[4] . u``: what the flight
    envelope's bank and pitch rows need, without building the whole model.
    """
    phi, theta = x[3], x[4]
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    k = GRAVITY_MPS2 / _speed_for_division(x[6])
    ct_div = _cos_pitch_for_division(theta)
    return (k * sf * cf * st, -k * sf * sf * ct), ((0.0, 1.0, sf * st / ct_div), (0.0, 0.0, cf))


def state_derivative(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Full dynamics ``x' = f(x) + g(x) u``, shape (7,) (the integrator's own arithmetic)."""
    return np.array(_derivative([float(v) for v in x], float(u[0]), float(u[1]), float(u[2])))


def _derivative(state: list[float], A_T: float, P: float, Q: float) -> list[float]:
    """:func:`state_derivative` on plain floats (the integrator's inner loop)."""
    _, _, _, phi, theta, psi, V = state
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ct_div = ct if abs(ct) >= MIN_COS_PITCH else math.copysign(MIN_COS_PITCH, ct)
    k = GRAVITY_MPS2 / max(V, MIN_SPEED_MPS)
    return [
        V * ct * math.cos(psi),
        V * ct * math.sin(psi),
        -V * st,
        k * sf * cf * st + P + sf * st / ct_div * Q,
        -k * sf * sf * ct + cf * Q,
        k * sf * cf + sf / ct_div * Q,
        A_T,
    ]


def rk4_step(x: np.ndarray, u: np.ndarray, dt_s: float) -> np.ndarray:
    """Advance the state by ``dt_s`` seconds with classical RK4, input held constant."""
    A_T, P, Q = float(u[0]), float(u[1]), float(u[2])
    x0 = [float(v) for v in x]
    h = 0.5 * dt_s
    k1 = _derivative(x0, A_T, P, Q)
    k2 = _derivative([a + h * b for a, b in zip(x0, k1, strict=True)], A_T, P, Q)
    k3 = _derivative([a + h * b for a, b in zip(x0, k2, strict=True)], A_T, P, Q)
    k4 = _derivative([a + dt_s * b for a, b in zip(x0, k3, strict=True)], A_T, P, Q)
    w = dt_s / 6.0
    return np.array(
        [
            a + w * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(x0, k1, k2, k3, k4, strict=True)
        ]
    )


def velocity_ned(x: np.ndarray) -> np.ndarray:
    """Inertial velocity ``V R_nb e1`` in NED (m/s), shape (3,)."""
    V, theta, psi = x[6], x[4], x[5]
    ct = math.cos(theta)
    return np.array([V * ct * math.cos(psi), V * ct * math.sin(psi), -V * math.sin(theta)])


def acceleration_map(x: np.ndarray) -> np.ndarray:
    """Matrix ``M(x)`` with ``v' = M(x) [A_T, Q, R]`` (NED, m/s^2), shape (3, 3).

    ``M = [R_nb e1, -V R_nb e3, V R_nb e2]`` and ``det M = V^2``, so a wanted
    acceleration ``a`` is produced by ``A_T = b1.a``, ``Q = -b3.a / V``,
    ``R = b2.a / V`` with ``b_i`` the body axes in NED.
    """
    axes = body_axes_ned(x[3], x[4], x[5])
    V = x[6]
    return np.column_stack((axes[:, 0], -V * axes[:, 2], V * axes[:, 1]))


def yaw_rate_dynamics(x: StateLike) -> tuple[float, np.ndarray]:
    """Time derivative of the coordinated yaw rate, ``R' = f_R + dR_du . u``.

    Differentiating ``R = g sin(phi) cos(theta) / V`` along the model, the pitch-rate
    terms cancel and ``P`` enters only through ``phi'``::

        f_R   = g^2 sin(phi) cos(theta) sin(theta) / V^2
        dR_du = [-g sin(phi) cos(theta) / V^2,  g cos(phi) cos(theta) / V,  0]

    (DESIGN.md writes the same with ``A_T`` folded into ``f_R``.) Below
    :data:`MIN_SPEED_MPS` the floored speed no longer changes with ``A_T``, so the
    ``A_T`` coefficient is zero there.

    Returns
    -------
    f_R : float
        Drift part of ``R'`` (rad/s^2).
    dR_du : numpy.ndarray, shape (3,)
        Coefficients of ``[A_T, P, Q]`` in ``R'``.
    """
    phi, theta = x[3], x[4]
    V = _speed_for_division(x[6])
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    g = GRAVITY_MPS2
    f_R = g * g * sf * ct * st / (V * V)
    dR_dA = -g * sf * ct / (V * V) if x[6] > MIN_SPEED_MPS else 0.0
    dR_du = np.array([dR_dA, g * cf * ct / V, 0.0])
    return f_R, dR_du
