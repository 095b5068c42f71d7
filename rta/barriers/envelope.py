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
"""

import math
from dataclasses import dataclass

import numpy as np

from rta.barriers.base import AircraftKinematics, Barrier, BarrierRow

__all__ = [
    "ENVELOPE_PRIORITY",
    "FlightEnvelope",
    "SpeedLimit",
    "AngleLimit",
    "AltitudeLimit",
    "envelope_barriers",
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
    """

    speed_mps: tuple[float, float]
    bank_rad: float
    pitch_rad: float
    altitude_m: tuple[float, float]
    altitude_lookahead_s: float


class SpeedLimit(Barrier):
    """``h = sign (V - bound)``: sign +1 for the minimum, -1 for the maximum (m/s)."""

    def __init__(self, bound_mps: float, sign: float) -> None:
        self.bound_mps = bound_mps
        self.sign = sign
        self.name = "speed-min" if sign > 0 else "speed-max"

    def row(self, aircraft: AircraftKinematics) -> BarrierRow:
        """``h' = sign A_T``."""
        return BarrierRow(
            self.name,
            self.sign * (aircraft.x[6] - self.bound_mps),
            0.0,
            np.array([self.sign, 0.0, 0.0]),
            priority=ENVELOPE_PRIORITY,
        )


class AngleLimit(Barrier):
    """``h = limit - sign angle`` (rad) for roll (state index 3) or pitch (index 4)."""

    def __init__(self, index: int, limit_rad: float, sign: float) -> None:
        self.index = index
        self.limit_rad = limit_rad
        self.sign = sign
        side = "max" if sign > 0 else "min"
        self.name = f"{'bank' if index == 3 else 'pitch'}-{side}"

    def row(self, aircraft: AircraftKinematics) -> BarrierRow:
        """Euler-angle rate from the model's ``f`` and ``g`` rows."""
        x = aircraft.x
        return BarrierRow(
            self.name,
            self.limit_rad - self.sign * x[self.index],
            -self.sign * aircraft.drift[self.index],
            -self.sign * aircraft.input_matrix[self.index],
            priority=ENVELOPE_PRIORITY,
        )


class AltitudeLimit(Barrier):
    """``h = sign (a - bound) + sign T V sin(theta)`` (m); sign +1 floor, -1 ceiling."""

    def __init__(self, bound_m: float, sign: float, lookahead_s: float) -> None:
        self.bound_m = bound_m
        self.sign = sign
        self.lookahead_s = lookahead_s
        self.name = "altitude-floor" if sign > 0 else "altitude-ceiling"

    def row(self, aircraft: AircraftKinematics) -> BarrierRow:
        """``a' = V sin(theta)``; ``(V sin(theta))' = A_T sin(theta) + V cos(theta) theta'``."""
        x = aircraft.x
        theta, V, T = x[4], x[6], self.lookahead_s
        st, ct = math.sin(theta), math.cos(theta)
        climb_rate = V * st
        theta_drift = aircraft.drift[4]
        theta_input = aircraft.input_matrix[4]
        Lf = climb_rate + T * V * ct * theta_drift
        Lg = T * (st * np.array([1.0, 0.0, 0.0]) + V * ct * theta_input)
        return BarrierRow(
            self.name,
            self.sign * (aircraft.altitude_m - self.bound_m + T * climb_rate),
            self.sign * Lf,
            self.sign * Lg,
            priority=ENVELOPE_PRIORITY,
        )


def envelope_barriers(envelope: FlightEnvelope) -> list[Barrier]:
    """The eight envelope rows: speed, bank, pitch and altitude, each on both sides."""
    return [
        SpeedLimit(envelope.speed_mps[0], +1.0),
        SpeedLimit(envelope.speed_mps[1], -1.0),
        AngleLimit(3, envelope.bank_rad, +1.0),
        AngleLimit(3, envelope.bank_rad, -1.0),
        AngleLimit(4, envelope.pitch_rad, +1.0),
        AngleLimit(4, envelope.pitch_rad, -1.0),
        AltitudeLimit(envelope.altitude_m[0], +1.0, envelope.altitude_lookahead_s),
        AltitudeLimit(envelope.altitude_m[1], -1.0, envelope.altitude_lookahead_s),
    ]
