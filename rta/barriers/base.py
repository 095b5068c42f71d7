"""What every barrier shares: the aircraft's kinematics at one instant and one CBF row.

A barrier turns the aircraft state (and, for obstacles, the object's state) into a
row of the safety filter's QP, ``L_f h + L_g h u + gamma h >= 0`` with
``u = [A_T, P, Q]``. Every barrier implements :meth:`Barrier.row`; obstacle barriers
also implement :meth:`ObstacleBarrier.kinematic_row`, the same barrier with
``w = [A_T, Q, R]`` as inputs through ``v' = M(x) w``, which the backstepping
barriers use to find a safe yaw rate.
"""

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fixedwing import dubins

__all__ = ["AircraftKinematics", "BarrierRow", "Barrier", "ObstacleBarrier"]


class BarrierRow(NamedTuple):
    """One CBF constraint ``Lf_h + Lg_h . u + gamma h >= 0``.

    A named tuple: immutable, and cheap to build (many are built per setpoint).

    Attributes
    ----------
    name : str
        Barrier family and object, for logs (``"c3bf:icao-A1B2C3"``).
    h : float
        Barrier value; its unit depends on the family (m^2/s for the collision
        cone, m for Molnar's, m/s for speed, rad for angles).
    Lf_h : float
        Drift part of ``dh/dt`` (unit of ``h`` per second).
    Lg_h : numpy.ndarray, shape (3,)
        Coefficients of the input in ``dh/dt``; the input is ``[A_T, P, Q]`` for
        :meth:`Barrier.row` and ``[A_T, Q, R]`` for kinematic rows.
    violated : bool
        The state is already outside the safe set (inside the object's collision
        sphere): the row then asks to increase the range and the step is flagged.
    priority : float
        Multiplies the slack weight ``rho`` of this row: when not every row can
        hold, rows of higher priority are relaxed less.
    """

    name: str
    h: float
    Lf_h: float
    Lg_h: np.ndarray
    violated: bool = False
    priority: float = 1.0


@dataclass(frozen=True, slots=True)
class AircraftKinematics:
    """Quantities of the Dubins model at one state, computed once per filter step.

    Attributes
    ----------
    x : numpy.ndarray, shape (7,)
        The state ``[n, e, d, phi, theta, psi, V]`` (m, rad, m/s).
    position_ned_m, velocity_ned_mps : numpy.ndarray, shape (3,)
        Position and inertial velocity in NED.
    axes_ned : numpy.ndarray, shape (3, 3)
        Body axes in NED as columns (``R_nb``).
    yaw_rate_radps : float
        Coordinated-turn body yaw rate ``R``.
    accel_drift_mps2 : numpy.ndarray, shape (3,)
        Inertial acceleration with zero input, ``g sin(phi) cos(theta) b2``.
    accel_input : numpy.ndarray, shape (3, 3)
        ``d(v')/du`` for ``u = [A_T, P, Q]``: columns ``b1``, 0, ``-V b3``.
    accel_map : numpy.ndarray, shape (3, 3)
        ``M(x)`` with ``v' = M [A_T, Q, R]``.
    yaw_rate_drift : float
        ``f_R`` of ``R' = f_R + dR_du . u`` (rad/s^2).
    yaw_rate_input : numpy.ndarray, shape (3,)
        ``dR_du`` of the same.
    drift : numpy.ndarray, shape (7,)
        ``f(x)`` of the model.
    input_matrix : numpy.ndarray, shape (7, 3)
        ``g(x)`` of the model.
    """

    x: np.ndarray
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    axes_ned: np.ndarray
    yaw_rate_radps: float
    accel_drift_mps2: np.ndarray
    accel_input: np.ndarray
    accel_map: np.ndarray
    yaw_rate_drift: float
    yaw_rate_input: np.ndarray
    drift: np.ndarray
    input_matrix: np.ndarray

    @classmethod
    def from_state(cls, x: np.ndarray) -> "AircraftKinematics":
        """Evaluate the model at state ``x`` (shape (7,))."""
        x = np.array(x, dtype=float)
        axes = dubins.body_axes_ned(x[3], x[4], x[5])
        V = float(x[6])
        R = dubins.coordinated_yaw_rate(x)
        forward, right, down = axes[:, 0], axes[:, 1], axes[:, 2]
        accel_input = np.zeros((3, 3))
        accel_input[:, 0] = forward
        accel_input[:, 2] = -V * down
        accel_map = np.empty((3, 3))
        accel_map[:, 0] = forward
        accel_map[:, 1] = -V * down
        accel_map[:, 2] = V * right
        f_R, dR_du = dubins.yaw_rate_dynamics(x)
        return cls(
            x=x,
            position_ned_m=x[0:3],
            velocity_ned_mps=V * forward,
            axes_ned=axes,
            yaw_rate_radps=R,
            accel_drift_mps2=(V * R) * right,
            accel_input=accel_input,
            accel_map=accel_map,
            yaw_rate_drift=f_R,
            yaw_rate_input=dR_du,
            drift=dubins.drift(x),
            input_matrix=dubins.input_matrix(x),
        )

    @property
    def altitude_m(self) -> float:
        """Height above the origin (m), ``-d``."""
        return -float(self.x[2])

    def max_yaw_rate_radps(self, bank_max_rad: float) -> float:
        """Largest coordinated yaw rate at the bank limit (rad/s), for the kinematic filter."""
        V = max(float(self.x[6]), dubins.MIN_SPEED_MPS)
        return dubins.GRAVITY_MPS2 * math.sin(bank_max_rad) * abs(math.cos(self.x[4])) / V


class Barrier(ABC):
    """A control barrier function of the aircraft state."""

    name: str

    @abstractmethod
    def row(self, aircraft: AircraftKinematics) -> BarrierRow:
        """The CBF row in the inputs ``u = [A_T, P, Q]``."""


class ObstacleBarrier(Barrier):
    """A barrier against one object; also has a kinematic-level row for backstepping."""

    @abstractmethod
    def kinematic_row(self, aircraft: AircraftKinematics) -> BarrierRow:
        """The same barrier's row in ``w = [A_T, Q, R]`` through ``v' = M(x) w``."""

    def both_rows(self, aircraft: AircraftKinematics) -> tuple[BarrierRow, BarrierRow]:
        """:meth:`row` and :meth:`kinematic_row` together (subclasses share the work)."""
        return self.row(aircraft), self.kinematic_row(aircraft)
