"""Which objects enter the QP: only those that could be reached within the horizon.

An object enters when ``(distance - r) <= |v_rel| * horizon_s``: at the current
closing speed in the worst direction it could reach the collision sphere within
``rta.horizon_s``. Objects already inside always enter. When more objects qualify
than ``rta.max_barriers`` allows, the ones soonest in reach are kept and the rest
are counted as dropped. The traffic test is vectorised over the whole table, so
the filter's cost grows with nearby traffic, not with all traffic.

For large tables the squared distances are expanded, ``|q - o|^2 = |q|^2 - 2 q.o +
|o|^2`` with ``o`` the aircraft's position (or velocity): NumPy subtracts a 3-vector
from every row of an (N, 3) array at a few times the cost of the products, so from
:data:`EXPANDED_SCAN_MIN_ROWS` rows on the expansion is faster (5,000 tracks: 97 -> 57
us for the whole test in one measurement), below it slower. Its rounding error in the
squared distance is about ``1e-16 (|q|^2 + |o|^2)``: for positions within 100 km of the
origin, micrometres of distance for an object a metre or more away (an object closer
than that is inside its sphere and enters anyway). It only decides which objects are
evaluated: their barriers are computed from the exact relative motion.
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rta.barriers.base import AircraftKinematics
from rta.barriers.relative import ObjectSet, relative_motion, row_dot

__all__ = [
    "EXPANDED_SCAN_MIN_ROWS",
    "SECOND_POSITION",
    "TrafficSnapshot",
    "Selection",
    "select_nearby",
    "track_name",
]

_MIN_CLOSING_MPS = 1e-6
#: Table size from which :func:`select_nearby` expands the squared distances.
EXPANDED_SCAN_MIN_ROWS = 600
#: Bit of a track key above the 24-bit address: the address's second position.
SECOND_POSITION = 1 << 24
_NOTHING = ObjectSet.of([])


@dataclass(frozen=True)
class TrafficSnapshot:
    """Traffic predicted to the filter's instant.

    Attributes
    ----------
    icao : numpy.ndarray, shape (N,), int
        24-bit ICAO addresses; with bit 24 (:data:`SECOND_POSITION`) set, the second
        position held for that address (two aircraft reporting one address).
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


class Selection(NamedTuple):
    """The objects that enter the QP, soonest in reach first, and how many were cut."""

    objects: ObjectSet
    dropped: int


def select_nearby(
    aircraft: AircraftKinematics,
    traffic: TrafficSnapshot,
    traffic_radius_m: float,
    static: ObjectSet,
    horizon_s: float,
    limit: int,
) -> Selection:
    """Objects within reach of the horizon (see the module docstring).

    Parameters
    ----------
    traffic_radius_m : float
        Collision radius ``r`` used for every traffic aircraft (m).
    static : ObjectSet
        Static obstacles from the map, with their collision radii.
    """
    sets: list[ObjectSet] = []
    reaches: list[np.ndarray] = []
    if len(traffic):
        near, reach = _within_reach(
            _squared_distances(traffic.position_ned_m, aircraft.position_ned_m),
            _squared_distances(traffic.velocity_ned_mps, aircraft.velocity_ned_mps),
            traffic_radius_m,
            horizon_s,
        )
        if len(near):
            reaches.append(reach)
            sets.append(
                ObjectSet.spheres(
                    tuple(track_name(icao) for icao in traffic.icao[near].tolist()),
                    traffic.position_ned_m[near],
                    traffic.velocity_ned_mps[near],
                    np.full(len(near), traffic_radius_m),
                )
            )
    if len(static):
        motion = relative_motion(aircraft, static)
        near, reach = _within_reach(
            row_dot(motion.p, motion.p), row_dot(motion.v, motion.v), static.radius_m, horizon_s
        )
        if len(near):
            reaches.append(reach)
            sets.append(static.take(near))
    if not sets:
        return Selection(_NOTHING, 0)
    candidates = sets[0] if len(sets) == 1 else ObjectSet.concat(sets)
    reach = reaches[0] if len(reaches) == 1 else np.concatenate(reaches)
    if len(reach) == 1 and limit >= 1:  # nothing to order or cut
        return Selection(objects=candidates, dropped=0)
    order = np.argsort(reach, kind="stable")[:limit]
    return Selection(objects=candidates.take(order), dropped=max(len(reach) - limit, 0))


def track_name(key: int) -> str:
    """``icao-A1B2C3`` for a track, ``icao-A1B2C3-2`` for the address's second position."""
    if key & SECOND_POSITION:
        return f"icao-{key & (SECOND_POSITION - 1):06X}-2"
    return f"icao-{key:06X}"


def _squared_distances(rows: np.ndarray, point: np.ndarray) -> np.ndarray:
    """``|row - point|^2`` for each row of ``rows`` (N, 3), expanded for large N."""
    if len(rows) >= EXPANDED_SCAN_MIN_ROWS:
        squared = row_dot(rows, rows)
        squared -= 2.0 * (rows @ point)
        squared += float(point @ point)
        return np.maximum(squared, 0.0, out=squared)
    difference = rows - point
    return row_dot(difference, difference)


def _within_reach(
    p_squared: np.ndarray, v_squared: np.ndarray, radius_m: np.ndarray | float, horizon_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Rows that can reach their collision sphere within the horizon, and when (s).

    ``p_squared`` and ``v_squared`` are the squared relative distances (m^2) and
    speeds (m^2/s^2). ``gap <= horizon * closing`` is tested without a division over
    the whole table; the time to reach is computed for the rows that pass only.
    """
    gap = np.sqrt(p_squared) - radius_m
    closing = np.maximum(np.sqrt(v_squared), _MIN_CLOSING_MPS)
    near = np.flatnonzero(gap <= horizon_s * closing)
    return near, gap[near] / closing[near]
