"""Control barrier functions of the aircraft: one module per family."""

from rta.barriers.backstep import Backstepped, YawRateReference
from rta.barriers.base import AircraftKinematics, Barrier, BarrierRow, ObstacleBarrier
from rta.barriers.c3bf import CollisionCone
from rta.barriers.envelope import FlightEnvelope, envelope_rows
from rta.barriers.molnar import MolnarBarrier
from rta.barriers.relative import ObjectState

__all__ = [
    "AircraftKinematics",
    "Backstepped",
    "Barrier",
    "BarrierRow",
    "CollisionCone",
    "FlightEnvelope",
    "MolnarBarrier",
    "ObjectState",
    "ObstacleBarrier",
    "YawRateReference",
    "envelope_rows",
]
