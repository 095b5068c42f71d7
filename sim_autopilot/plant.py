"""The simulated aircraft: the Dubins model integrated with RK4.

Inputs are limited as an autopilot would limit them.
"""

import math

import numpy as np

from fixedwing import dubins
from fixedwing.mission import Vehicle

__all__ = ["Plant"]


class Plant:
    """Own aircraft state and its integration.

    Parameters
    ----------
    vehicle : Vehicle
        Initial state, actuator limits and thrust map of the mission file.
    """

    def __init__(self, vehicle: Vehicle) -> None:
        init = vehicle.initial
        self.x = np.array(
            [
                *init.position_ned_m,
                math.radians(init.roll_deg),
                math.radians(init.pitch_deg),
                math.radians(init.yaw_deg),
                init.speed_mps,
            ],
            dtype=float,
        )
        self.u_min, self.u_max = vehicle.input_box()

    def limit(self, u: np.ndarray) -> np.ndarray:
        """Clip ``[A_T, P, Q]`` to the actuator limits; non-finite entries become 0."""
        u = np.asarray(u, dtype=float)
        if not np.isfinite(u).all():
            u = np.nan_to_num(u, nan=0.0, posinf=0.0, neginf=0.0)
        return np.minimum(np.maximum(u, self.u_min), self.u_max)  # np.clip without its dispatch

    def step(self, u: np.ndarray, dt_s: float) -> None:
        """Advance by ``dt_s`` with the (already limited) input held; yaw kept in (-pi, pi]."""
        x = dubins.rk4_step(self.x, u, dt_s)
        x[5] = math.remainder(x[5], 2.0 * math.pi)
        self.x = x
