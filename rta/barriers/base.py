"""What every barrier shares: the aircraft's kinematics at one instant and one CBF row.

A barrier turns the aircraft state (and, for obstacles, the objects' states) into
rows of the safety filter's QP, ``L_f h + L_g h u + gamma h >= 0`` with
``u = [A_T, P, Q]``. The filter works on a step's rows stacked as arrays
(:class:`RowBlock`), so that every barrier family is evaluated for all nearby
objects at once (:mod:`rta.barriers.obstacles`); :class:`BarrierRow` is one row of
a block, for logs and tests.
"""

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from itertools import compress
from typing import NamedTuple

import numpy as np

from fixedwing import dubins

__all__ = ["AircraftKinematics", "BarrierRow", "RowBlock", "MAX_INPUT_COEFFICIENT"]

#: Largest usable magnitude of an ``L_g h`` entry; beyond it the row's norm could overflow.
MAX_INPUT_COEFFICIENT = 1e150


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


@dataclass(frozen=True)
class RowBlock:
    """A step's rows as arrays: what the QP, the checks and the logs work on.

    Attributes
    ----------
    names : tuple of str
        One per row, as :attr:`BarrierRow.name`.
    h, Lf : numpy.ndarray, shape (m,)
        Barrier values and drift terms.
    Lg : numpy.ndarray, shape (m, 3)
        Input coefficients.
    priority : numpy.ndarray, shape (m,)
        Slack-weight multipliers.
    violated : numpy.ndarray, shape (m,), bool
        The state is outside the row's safe set (see :class:`BarrierRow`).

    Indexing with an integer and iterating give :class:`BarrierRow` objects.
    """

    names: tuple[str, ...]
    h: np.ndarray
    Lf: np.ndarray
    Lg: np.ndarray
    priority: np.ndarray
    violated: np.ndarray

    @classmethod
    def empty(cls) -> "RowBlock":
        """No rows."""
        return cls((), np.zeros(0), np.zeros(0), np.zeros((0, 3)), np.zeros(0), np.zeros(0, bool))

    @classmethod
    def from_rows(cls, rows: Sequence[BarrierRow]) -> "RowBlock":
        """Stack single rows (tests and tools; the filter builds blocks directly)."""
        m = len(rows)
        if m == 0:
            return cls.empty()
        return cls(
            tuple(r.name for r in rows),
            np.array([r.h for r in rows], dtype=float),
            np.array([r.Lf_h for r in rows], dtype=float),
            np.array([r.Lg_h for r in rows], dtype=float).reshape(m, 3),
            np.array([r.priority for r in rows], dtype=float),
            np.array([r.violated for r in rows], dtype=bool),
        )

    @classmethod
    def concat(cls, blocks: Sequence["RowBlock"]) -> "RowBlock":
        """The rows of ``blocks`` in order."""
        return cls(
            tuple(name for b in blocks for name in b.names),
            np.concatenate([b.h for b in blocks]),
            np.concatenate([b.Lf for b in blocks]),
            np.concatenate([b.Lg for b in blocks]),
            np.concatenate([b.priority for b in blocks]),
            np.concatenate([b.violated for b in blocks]),
        )

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, i: int) -> BarrierRow:
        return BarrierRow(
            self.names[i],
            float(self.h[i]),
            float(self.Lf[i]),
            self.Lg[i],
            bool(self.violated[i]),
            float(self.priority[i]),
        )

    def __iter__(self) -> Iterator[BarrierRow]:
        return (self[i] for i in range(len(self)))

    def finite(self) -> np.ndarray:
        """Rows whose every number is finite and ``|L_g h|`` below :data:`MAX_INPUT_COEFFICIENT`.

        Shape (m,). The bound keeps the row's norm finite (the QP divides by it).
        """
        return (
            np.isfinite(self.h)
            & np.isfinite(self.Lf)
            & np.isfinite(self.priority)
            & (np.abs(self.Lg).max(axis=1, initial=0.0) < MAX_INPUT_COEFFICIENT)
        )

    def subset(self, mask: np.ndarray) -> "RowBlock":
        """The rows where the boolean ``mask`` is true."""
        return RowBlock(
            tuple(compress(self.names, mask.tolist())),
            self.h[mask],
            self.Lf[mask],
            self.Lg[mask],
            self.priority[mask],
            self.violated[mask],
        )


class AircraftKinematics(NamedTuple):
    """Quantities of the Dubins model at one state, computed once per filter step.

    A named tuple: one is built per setpoint, at a third of a frozen dataclass's cost.

    Attributes
    ----------
    x : numpy.ndarray, shape (7,)
        The state ``[n, e, d, phi, theta, psi, V]`` (m, rad, m/s).
    position_ned_m, velocity_ned_mps : numpy.ndarray, shape (3,)
        Position and inertial velocity in NED.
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
    roll_rate_drift, pitch_rate_drift : float
        Entries 3 and 4 of the model's ``f(x)``: the Euler-angle rates ``phi'`` and
        ``theta'`` with zero input (rad/s).
    roll_rate_input, pitch_rate_input : tuple of 3 floats
        Rows 3 and 4 of the model's ``g(x)``: ``phi' = f[3] + g[3] . u`` with
        ``u = [A_T, P, Q]``.
    """

    x: np.ndarray
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    yaw_rate_radps: float
    accel_drift_mps2: np.ndarray
    accel_input: np.ndarray
    accel_map: np.ndarray
    yaw_rate_drift: float
    yaw_rate_input: np.ndarray
    roll_rate_drift: float
    roll_rate_input: tuple[float, float, float]
    pitch_rate_drift: float
    pitch_rate_input: tuple[float, float, float]

    @classmethod
    def from_state(cls, x: np.ndarray) -> "AircraftKinematics":
        """Evaluate the model at state ``x`` (shape (7,))."""
        x = np.array(x, dtype=float)
        state = x.tolist()  # the model on floats: a tenth of the cost on numpy scalars
        phi, theta, psi, V = state[3:7]
        (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = dubins.body_axes_rows(phi, theta, psi)
        R = dubins.coordinated_yaw_rate(state)
        f_R, dR_du = dubins.yaw_rate_dynamics(state)
        (roll_drift, pitch_drift), (roll_input, pitch_input) = dubins.attitude_rate_rows(state)
        VR = V * R
        return cls(
            x,
            x[0:3],
            np.array([V * a11, V * a21, V * a31]),
            R,
            np.array([VR * a12, VR * a22, VR * a32]),
            # columns b1, 0, -V b3 and b1, -V b3, V b2 (body axes b1, b2, b3 in NED)
            np.array([[a11, 0.0, -V * a13], [a21, 0.0, -V * a23], [a31, 0.0, -V * a33]]),
            np.array(
                [[a11, -V * a13, V * a12], [a21, -V * a23, V * a22], [a31, -V * a33, V * a32]]
            ),
            f_R,
            dR_du,
            roll_drift,
            roll_input,
            pitch_drift,
            pitch_input,
        )

    @property
    def altitude_m(self) -> float:
        """Height above the origin (m), ``-d``."""
        return -float(self.x[2])

    def max_yaw_rate_radps(self, bank_max_rad: float) -> float:
        """Largest coordinated yaw rate at the bank limit (rad/s), for the kinematic filter."""
        V = max(float(self.x[6]), dubins.MIN_SPEED_MPS)
        return dubins.GRAVITY_MPS2 * math.sin(bank_max_rad) * abs(math.cos(self.x[4])) / V
