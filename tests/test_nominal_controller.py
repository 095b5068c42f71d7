"""The mock autopilot's nominal controller, on its own: its commands are continuous."""

import math

import numpy as np

from fixedwing.mission import Limits
from fixedwing.path import WaypointPath
from sim_autopilot.controller import VelocityTracker


def test_braking_fades_out_continuously_towards_the_slow_end_of_the_speed_range():
    """A reference far behind asks to brake. Braking stopped at a switch at the slow end of
    the speed range, so A_T jumped between full braking and none from one setpoint to the
    next while the speed hovered there (a black-box audit: A_T total variation 949 m/s^2
    in one encounter). Now it fades to none at the slow end and is continuous in V."""
    limits = Limits(speed_mps=(15.0, 35.0), accel_mps2=(-3.0, 3.0))
    path = WaypointPath(np.array([[0.0, 0.0, -150.0], [0.0, 5000.0, -150.0]]), 25.0)
    tracker = VelocityTracker(path, limits)
    slowest = tracker.speed_range_mps[0]
    ahead_of_the_reference_m = 800.0  # the reference is behind: tracking asks to brake

    def thrust(speed_mps: float) -> float:
        x = np.array([0.0, ahead_of_the_reference_m, -150.0, 0.0, 0.0, math.pi / 2, speed_mps])
        return float(tracker.command(0.0, x).u[0])

    speeds = np.linspace(slowest - 1.0, slowest + 3.0, 401)
    commands = np.array([thrust(v) for v in speeds])
    assert commands[-1] < -1.0, "well above the slow end it brakes"
    assert np.all(commands[speeds <= slowest] >= 0.0), "below it, never"
    steps = np.abs(np.diff(commands))
    assert steps.max() <= tracker.K_v * (speeds[1] - speeds[0]) * 1.0001, "no jump"
