"""The vehicle's thrust map: MAVLink thrust in [0, 1] to longitudinal acceleration.

DESIGN.md section 6: the trim thrust ``t0`` gives ``A_T = 0``; the map is linear from
``accel_at_zero_mps2`` at thrust 0 to 0 at ``t0`` and from 0 to ``accel_at_full_mps2``
at thrust 1. Both sides of the wire use this one module so the daemon's command and
the autopilot's reading of it agree exactly.
"""

from dataclasses import dataclass

__all__ = ["ThrustMap"]


@dataclass(frozen=True)
class ThrustMap:
    """Piecewise-linear map between normalised thrust and ``A_T`` (m/s^2).

    Parameters
    ----------
    trim : float
        Thrust in (0, 1) that holds speed (``A_T = 0``).
    accel_at_zero_mps2 : float
        ``A_T`` at thrust 0 (negative, m/s^2).
    accel_at_full_mps2 : float
        ``A_T`` at thrust 1 (positive, m/s^2).
    """

    trim: float
    accel_at_zero_mps2: float
    accel_at_full_mps2: float

    def __post_init__(self) -> None:
        if not 0.0 < self.trim < 1.0:
            raise ValueError(f"thrust trim must lie in (0, 1), found {self.trim}")
        if not self.accel_at_zero_mps2 < 0.0 < self.accel_at_full_mps2:
            raise ValueError(
                "thrust map needs accel_at_zero_mps2 < 0 < accel_at_full_mps2, found "
                f"{self.accel_at_zero_mps2} and {self.accel_at_full_mps2}"
            )

    def accel_from_thrust(self, thrust: float) -> float:
        """``A_T`` (m/s^2) for a thrust setpoint; thrust is clipped to [0, 1] first."""
        t = min(max(thrust, 0.0), 1.0)
        if t >= self.trim:
            return self.accel_at_full_mps2 * (t - self.trim) / (1.0 - self.trim)
        return self.accel_at_zero_mps2 * (self.trim - t) / self.trim

    def thrust_from_accel(self, accel_mps2: float) -> float:
        """Thrust in [0, 1] for a wanted ``A_T``; beyond the map's range it saturates."""
        if accel_mps2 >= 0.0:
            t = self.trim + (1.0 - self.trim) * accel_mps2 / self.accel_at_full_mps2
        else:
            t = self.trim - self.trim * accel_mps2 / self.accel_at_zero_mps2
        return min(max(t, 0.0), 1.0)
