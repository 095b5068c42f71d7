"""Control barrier functions of the aircraft: one module per family."""

from rta.barriers.backstep import YawRateReference, backstep
from rta.barriers.base import AircraftKinematics, BarrierRow, RowBlock
from rta.barriers.c3bf import CollisionCone
from rta.barriers.envelope import FlightEnvelope, envelope_rows
from rta.barriers.molnar import MolnarBarrier
from rta.barriers.obstacles import ObstacleEvaluation, ObstacleFamily
from rta.barriers.relative import ObjectSet, ObjectState

__all__ = [
    "AircraftKinematics",
    "BarrierRow",
    "CollisionCone",
    "FlightEnvelope",
    "MolnarBarrier",
    "ObjectSet",
    "ObjectState",
    "ObstacleEvaluation",
    "ObstacleFamily",
    "RowBlock",
    "YawRateReference",
    "backstep",
    "envelope_rows",
]
