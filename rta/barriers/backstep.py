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

from typing import NamedTuple

from rta.barriers.base import AircraftKinematics, RowBlock

__all__ = ["YawRateReference", "backstep"]


class YawRateReference(NamedTuple):
    """The reference ``R*`` (rad/s) and its time derivative (rad/s^2) at one instant."""

    value_radps: float
    rate_radps2: float = 0.0


def backstep(
    rows: RowBlock, reference: YawRateReference, scale: float, aircraft: AircraftKinematics
) -> RowBlock:
    """The rows of ``h_B = h - (R* - R)^2 / (2 scale)`` from the obstacle rows of ``h``.

    ``rows`` are in ``u = [A_T, P, Q]``. ``scale`` is ``lambda`` of the seed paper
    (or ``mu_e`` for Molnar), in units of ``h`` per squared yaw-rate error
    ((m^2/s) / (rad/s)^2 for the cone).
    """
    error = reference.value_radps - aircraft.yaw_rate_radps
    return RowBlock(
        tuple(f"{name}+backstep" for name in rows.names),
        rows.h - error * error / (2.0 * scale),
        rows.Lf - error * (reference.rate_radps2 - aircraft.yaw_rate_drift) / scale,
        rows.Lg + (error / scale) * aircraft.yaw_rate_input,
        rows.priority,
        rows.violated,
    )
