"""Backstepping through the yaw rate (Taylor et al. 2022, safe backstepping).

The collision cone alone cannot use the roll rate ``P``: it only reaches the yaw
rate ``R`` through the bank angle. Backstepping adds the yaw-rate error to the
barrier,

    h_B = h - (R* - R)^2 / (2 lambda),

so the filter must also keep ``R`` near a reference ``R*`` and ``P`` enters through
``R' = f_R + dR_du . u``. With ``R*`` from a safe *kinematic-level* filter (one that
treats ``[A_T, Q, R]`` as inputs, see :mod:`rta.filter.kinematic`) the aircraft can
turn away from towers and traffic; with ``R* = R_d``, the nominal controller's
desired yaw rate, this is the seed paper's variant. The reference's own rate
``dR*/dt`` enters ``L_f h_B``; the filter supplies it (a one-step backward
difference, clipped to the yaw accelerations the aircraft can produce).
"""

from dataclasses import dataclass

from rta.barriers.base import AircraftKinematics, Barrier, BarrierRow, ObstacleBarrier

__all__ = ["YawRateReference", "Backstepped"]


@dataclass(frozen=True, slots=True)
class YawRateReference:
    """The reference ``R*`` (rad/s) and its time derivative (rad/s^2) at one instant."""

    value_radps: float
    rate_radps2: float = 0.0


class Backstepped(Barrier):
    """``h_B = h - (R* - R)^2 / (2 scale)`` around an obstacle barrier.

    Parameters
    ----------
    inner : ObstacleBarrier
        The barrier being extended (C3BF or Molnar).
    reference : YawRateReference
        ``R*`` and ``dR*/dt`` for this step.
    scale : float
        ``lambda`` of the seed paper (or ``mu_e`` for Molnar), in (m^2/s) / (rad/s)^2
        for the cone (units of ``h`` per squared yaw-rate error).
    """

    def __init__(self, inner: ObstacleBarrier, reference: YawRateReference, scale: float):
        self.inner = inner
        self.reference = reference
        self.scale = scale
        self.name = f"{inner.name}+backstep"

    def row(self, aircraft: AircraftKinematics) -> BarrierRow:
        """CBF row of ``h_B`` in ``u = [A_T, P, Q]``."""
        return self.extend(self.inner.row(aircraft), aircraft)

    def extend(self, base: BarrierRow, aircraft: AircraftKinematics) -> BarrierRow:
        """The backstepped row from the inner barrier's row (already evaluated)."""
        error = self.reference.value_radps - aircraft.yaw_rate_radps
        return BarrierRow(
            name=self.name,
            h=base.h - error * error / (2.0 * self.scale),
            Lf_h=base.Lf_h
            - error * (self.reference.rate_radps2 - aircraft.yaw_rate_drift) / self.scale,
            Lg_h=base.Lg_h + (error / self.scale) * aircraft.yaw_rate_input,
            violated=base.violated,
        )
