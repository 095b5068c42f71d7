"""Which objects enter the QP: only those that could be reached within the horizon.

An object enters when ``(distance - r) <= |v_rel| * horizon_s``: at the current
closing speed in the worst direction it could reach the collision sphere within
``rta.horizon_s``. Objects already inside always enter. When more objects qualify
than ``rta.max_barriers`` allows, the ones soonest in reach are kept and the rest
are counted as dropped. The traffic test is vectorised over the whole table, so
the filter's cost grows with nearby traffic, not with all traffic.
"""

import math
from dataclasses import dataclass

import numpy as np

from rta.barriers.base import AircraftKinematics
from rta.barriers.geometry import object_motion
from rta.barriers.relative import ObjectState

__all__ = ["TrafficSnapshot", "Selection", "select_nearby"]

_MIN_CLOSING_MPS = 1e-6


@dataclass(frozen=True)
class TrafficSnapshot:
    """Traffic predicted to the filter's instant.

    Attributes
    ----------
    icao : numpy.ndarray, shape (N,), int
        24-bit ICAO addresses.
    position_ned_m : numpy.ndarray, shape (N, 3)
    velocity_ned_mps : numpy.ndarray, shape (N, 3)
    """

    icao: np.ndarray
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray

    @classmethod
    def empty(cls) -> "TrafficSnapshot":
        """No traffic."""
        return cls(np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 3)))

    def __len__(self) -> int:
        return len(self.icao)


@dataclass(frozen=True)
class Selection:
    """The objects that enter the QP, soonest in reach first, and how many were cut."""

    objects: list[ObjectState]
    dropped: int


def select_nearby(
    aircraft: AircraftKinematics,
    traffic: TrafficSnapshot,
    traffic_radius_m: float,
    static: list[ObjectState],
    horizon_s: float,
    limit: int,
) -> Selection:
    """Objects within reach of the horizon (see the module docstring).

    Parameters
    ----------
    traffic_radius_m : float
        Collision radius ``r`` used for every traffic aircraft (m).
    static : list of ObjectState
        Static obstacles from the map, with their collision radii.
    """
    candidates: list[tuple[float, ObjectState]] = []
    if len(traffic):
        p = traffic.position_ned_m - aircraft.position_ned_m
        v = traffic.velocity_ned_mps - aircraft.velocity_ned_mps
        distance = np.sqrt(np.einsum("ij,ij->i", p, p))
        closing = np.sqrt(np.einsum("ij,ij->i", v, v))
        gap = distance - traffic_radius_m
        reach = gap / np.maximum(closing, _MIN_CLOSING_MPS)
        for i in np.flatnonzero((gap <= 0.0) | (reach <= horizon_s)):
            candidates.append(
                (
                    float(reach[i]),
                    ObjectState(
                        name=f"icao-{int(traffic.icao[i]):06X}",
                        position_ned_m=traffic.position_ned_m[i],
                        velocity_ned_mps=traffic.velocity_ned_mps[i],
                        radius_m=traffic_radius_m,
                    ),
                )
            )
    for obj in static:
        motion = object_motion(aircraft, obj)
        gap = math.sqrt(float(motion.p @ motion.p)) - obj.radius_m
        reach = gap / max(math.sqrt(float(motion.v @ motion.v)), _MIN_CLOSING_MPS)
        if gap <= 0.0 or reach <= horizon_s:
            candidates.append((reach, obj))
    candidates.sort(key=lambda item: item[0])
    kept = [obj for _, obj in candidates[:limit]]
    return Selection(objects=kept, dropped=max(len(candidates) - limit, 0))
