"""Flight-envelope barriers: a fixed-wing aircraft must not be slowed into a stall.

One row per limit, each relative degree one in ``u = [A_T, P, Q]``:

- speed: ``h = V - V_min`` and ``h = V_max - V`` (m/s), ``h' = +-A_T``;
- bank: ``h = phi_max -+ phi`` (rad), through ``phi' = f_phi + P + sin(phi) tan(theta) Q``;
- pitch: ``h = theta_max -+ theta`` (rad), through ``theta' = f_theta + cos(phi) Q``;
- altitude floor and ceiling (m): the height above the floor (below the ceiling)
  plus ``T`` seconds of climb rate (minus for the ceiling),
  ``h = (a - a_floor) + T V sin(theta)``, so the aircraft must level off before
  the limit; ``T`` is ``rta.altitude_lookahead_s``.

The envelope is the aircraft's own limit of controlled flight, so its rows carry
:data:`ENVELOPE_PRIORITY`: when the rows cannot all hold, the filter relaxes an
obstacle row before it stalls, over-banks or over-pitches the aircraft.

The bank and pitch rows have their own class-K gain, ``rta.attitude_gamma``
(:meth:`FlightEnvelope.row_gammas`): an autopilot rolls into a turn at its roll-rate
limit and levels the bank off itself, and with the obstacles' ``gamma = 1`` the bank
row held every roll-in from wings level to the bank limit per second (45 deg/s
against 60), so every filter intervened at every waypoint turn with nothing near.
The speed and altitude rows have theirs, ``rta.envelope_gamma``: there a slow approach
to the limit is wanted. They had the obstacles' ``gamma`` once, and an audit's
``gamma: 0.001`` (a cautious obstacle gain, as it reads) held the aircraft to slowing
and descending at a thousandth of its margin per second: it could not get out of an
intruder's way and was hit (1.8 m; 29.8 m with these rows at 1).
"""

import math
from dataclasses import dataclass

import numpy as np

from rta.barriers.base import AircraftKinematics, RowBlock

__all__ = [
    "ENVELOPE_PRIORITY",
    "ENVELOPE_ROW_NAMES",
    "KINEMATIC_ENVELOPE_ROW_NAMES",
    "FlightEnvelope",
    "envelope_rows",
    "kinematic_envelope_rows",
]

ENVELOPE_PRIORITY = 1.0e3


@dataclass(frozen=True)
class FlightEnvelope:
    """Limits the filter keeps, in SI units.

    Attributes
    ----------
    speed_mps : tuple of float
        Minimum and maximum airspeed (m/s).
    bank_rad, pitch_rad : float
        Largest magnitude of roll and pitch (rad).
    altitude_m : tuple of float
        Floor and ceiling, metres above the origin.
    altitude_lookahead_s : float
        ``T`` of the altitude rows (s).
    attitude_gamma : float
        Class-K gain of the bank and pitch rows (1/s).
    limit_gamma : float
        Class-K gain of the speed and altitude rows (1/s).
    """

    speed_mps: tuple[float, float]
    bank_rad: float
    pitch_rad: float
    altitude_m: tuple[float, float]
    altitude_lookahead_s: float
    attitude_gamma: float
    limit_gamma: float

    def row_gammas(self) -> np.ndarray:
        """Class-K gain of each row of :func:`envelope_rows` (1/s), shape (8,).

        :attr:`limit_gamma` for the speed and altitude rows, :attr:`attitude_gamma` for
        the bank and pitch rows.
        """
        a, g = self.attitude_gamma, self.limit_gamma
        return np.array([g, g, a, a, a, a, g, g])

    def kinematic_row_gammas(self) -> np.ndarray:
        """Class-K gain of each row of :func:`kinematic_envelope_rows` (1/s), shape (6,)."""
        return self.row_gammas()[_KINEMATIC_SUBSET]


ENVELOPE_ROW_NAMES = (
    "speed-min",
    "speed-max",
    "bank-max",
    "bank-min",
    "pitch-max",
    "pitch-min",
    "altitude-floor",
    "altitude-ceiling",
)

_PRIORITY = np.full(len(ENVELOPE_ROW_NAMES), ENVELOPE_PRIORITY)
_PRIORITY.setflags(write=False)
_NOT_VIOLATED = np.zeros(len(ENVELOPE_ROW_NAMES), dtype=bool)
_NOT_VIOLATED.setflags(write=False)


def _values(aircraft: AircraftKinematics, envelope: FlightEnvelope) -> tuple[list[float], float]:
    """``h`` of the eight rows (:data:`ENVELOPE_ROW_NAMES` order) and the climb rate (m/s)."""
    x = aircraft.x
    V, phi, theta = float(x[6]), float(x[3]), float(x[4])
    T = envelope.altitude_lookahead_s
    climb = V * math.sin(theta)
    altitude = aircraft.altitude_m
    v_min, v_max = envelope.speed_mps
    floor, ceiling = envelope.altitude_m
    values = [
        V - v_min,
        v_max - V,
        envelope.bank_rad - phi,
        envelope.bank_rad + phi,
        envelope.pitch_rad - theta,
        envelope.pitch_rad + theta,
        altitude - floor + T * climb,
        ceiling - altitude - T * climb,
    ]
    return values, climb


def envelope_rows(aircraft: AircraftKinematics, envelope: FlightEnvelope) -> RowBlock:
    """The eight envelope rows, in the order of :data:`ENVELOPE_ROW_NAMES`.

    With ``f`` and ``g`` the model's drift and input matrix, the Euler-angle rates
    are ``phi' = f[3] + g[3] . u`` and ``theta' = f[4] + g[4] . u``; the climb rate is
    ``a' = V sin(theta)`` and ``(V sin(theta))' = A_T sin(theta) + V cos(theta) theta'``.
    All eight are computed in one pass: this runs at every setpoint.
    """
    x = aircraft.x
    V, theta = float(x[6]), float(x[4])
    f_phi, f_theta = aircraft.roll_rate_drift, aircraft.pitch_rate_drift
    g_phi, g_theta = aircraft.roll_rate_input, aircraft.pitch_rate_input
    T = envelope.altitude_lookahead_s
    st, ct = math.sin(theta), math.cos(theta)
    values, climb = _values(aircraft, envelope)
    floor_Lf = climb + T * V * ct * f_theta
    floor_Lg = [T * (st + V * ct * g_theta[0]), T * V * ct * g_theta[1], T * V * ct * g_theta[2]]
    h = np.array(values)
    Lf = np.array([0.0, 0.0, -f_phi, f_phi, -f_theta, f_theta, floor_Lf, -floor_Lf])
    Lg = np.array(
        [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [-g for g in g_phi],
            g_phi,
            [-g for g in g_theta],
            g_theta,
            floor_Lg,
            [-g for g in floor_Lg],
        ]
    )
    return RowBlock(ENVELOPE_ROW_NAMES, h, Lf, Lg, _PRIORITY, _NOT_VIOLATED)


#: The rows of :func:`kinematic_envelope_rows`: the envelope's without the bank's.
KINEMATIC_ENVELOPE_ROW_NAMES = tuple(n for n in ENVELOPE_ROW_NAMES if not n.startswith("bank"))
_KINEMATIC_SUBSET = [ENVELOPE_ROW_NAMES.index(n) for n in KINEMATIC_ENVELOPE_ROW_NAMES]
_KINEMATIC_ROWS = len(KINEMATIC_ENVELOPE_ROW_NAMES)


def kinematic_envelope_rows(aircraft: AircraftKinematics, envelope: FlightEnvelope) -> RowBlock:
    """The envelope's speed, pitch and altitude rows in ``w = [A_T, Q, R]`` (the kinematic filter).

    The same barriers as :func:`envelope_rows`, for the kinematic-level filter of
    :mod:`rta.filter.kinematic`, whose inputs are ``A_T`` and the body pitch and yaw
    rates: ``V' = A_T``, ``theta' = cos(phi) Q - sin(phi) R`` and the climb rate's
    ``(V sin(theta))' = A_T sin(theta) + V cos(theta) theta'``. The bank rows have no
    counterpart (the bank is not a state of that filter: ``R`` is bounded instead).
    Without them, that filter pitched up out of a cone the aircraft could not climb
    out of (pitch limit, ceiling), asked for no turn, and the backstepped filter
    relaxed the obstacle instead of turning.
    """
    x = aircraft.x
    V, phi, theta = float(x[6]), float(x[3]), float(x[4])
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    T = envelope.altitude_lookahead_s
    floor_Lg = [T * st, T * V * ct * cp, -T * V * ct * sp]
    values, climb = _values(aircraft, envelope)
    h = np.array([values[i] for i in _KINEMATIC_SUBSET])
    Lf = np.array([0.0, 0.0, 0.0, 0.0, climb, -climb])
    Lg = np.array(
        [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, -cp, sp],
            [0.0, cp, -sp],
            floor_Lg,
            [-g for g in floor_Lg],
        ]
    )
    return RowBlock(
        KINEMATIC_ENVELOPE_ROW_NAMES,
        h,
        Lf,
        Lg,
        _PRIORITY[:_KINEMATIC_ROWS],  # read-only views: every row has the same
        _NOT_VIOLATED[:_KINEMATIC_ROWS],
    )
