"""Ground truth about the objects around the aircraft: traffic and map obstacles.

Traffic flies at constant velocity from its position at t = 0. Distances use the
objects' true radii (``traffic[].radius_m``, ``obstacles[].radius_m``), not the
radius the RTA assumes for ADS-B traffic.
"""

from dataclasses import dataclass

import numpy as np

from fixedwing.mission import Mission

__all__ = ["TrafficTruth", "World"]


@dataclass(frozen=True)
class TrafficTruth:
    """One traffic aircraft."""

    icao: int
    callsign: str
    position0_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    radius_m: float


class World:
    """Traffic and obstacles of a mission, and the own aircraft's distance to each.

    Parameters
    ----------
    mission : Mission
        Its ``traffic`` and ``obstacles`` sections; ``vehicle.radius_m`` is the
        own radius.
    """

    def __init__(self, mission: Mission) -> None:
        self.own_radius_m = mission.vehicle.radius_m
        self.traffic = [
            TrafficTruth(
                a.icao,
                a.callsign or f"T{a.icao:06X}"[:8],
                np.array(a.position_ned_m, dtype=float),
                np.array(a.velocity_ned_mps, dtype=float),
                a.radius_m,
            )
            for a in mission.traffic
        ]
        self.obstacles = list(mission.obstacles)
        self.names = [f"icao-{a.icao:06X}" for a in self.traffic] + [
            f"obstacle-{i}" for i in range(len(self.obstacles))
        ]
        self.radii_m = np.array(
            [a.radius_m for a in self.traffic] + [o.radius_m for o in self.obstacles]
        )
        self._icao = np.array([a.icao for a in self.traffic], dtype=np.int64)
        self._position0 = np.array([a.position0_ned_m for a in self.traffic]).reshape(-1, 3)
        self._velocity = np.array([a.velocity_ned_mps for a in self.traffic]).reshape(-1, 3)
        self._traffic_radii = np.array([a.radius_m for a in self.traffic])
        for shared in (self._icao, self._velocity):
            shared.flags.writeable = False  # handed out by traffic_state

    def traffic_state(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ICAO addresses (N,), positions (N, 3) and velocities (N, 3) at ``t_s``."""
        return self._icao, self._position0 + t_s * self._velocity, self._velocity

    def clearances_m(self, t_s: float, position_ned_m: np.ndarray) -> np.ndarray:
        """Distance from the own aircraft's sphere to each object's surface (m).

        Negative means overlap: a collision. Order: traffic, then obstacles.
        """
        offsets = self._position0 + t_s * self._velocity - position_ned_m
        values = list(np.sqrt((offsets * offsets).sum(axis=1)) - self._traffic_radii)
        position = position_ned_m.tolist()
        values += [o.surface_distance_m(position) for o in self.obstacles]
        return np.array(values, dtype=float) - self.own_radius_m
