"""Relative motion between the aircraft and one object, and rows built from it.

Per object ``p = p_obs - p_uav`` and ``v = v_obs - v_uav`` (the object does not
accelerate), so ``p' = v`` and ``v' = -v_uav'``. With the aircraft's acceleration
``v_uav' = a0 + B u`` (``u = [A_T, P, Q]``) or ``v_uav' = M w`` (``w = [A_T, Q, R]``)
any barrier ``h(p, v)`` has

    L_f h = dh/dp . v - dh/dv . a0      L_g h = -dh/dv . B
    kinematic:  L_f h = dh/dp . v       L_g h = -dh/dv . M

For vertical cylinders the same holds with every vector projected onto the
horizontal (north, east) plane.
"""

from dataclasses import dataclass
from typing import Literal

import numpy as np

from rta.barriers.base import AircraftKinematics, BarrierRow

__all__ = ["ObjectState", "RelativeMotion", "relative_motion", "dynamic_row", "kinematic_row"]


@dataclass(frozen=True, slots=True)
class ObjectState:
    """An object to avoid, as the filter sees it at one instant.

    Attributes
    ----------
    name : str
        For logs (``"icao-A1B2C3"``, ``"obstacle-0"``).
    position_ned_m : numpy.ndarray, shape (3,)
        Centre (sphere) or a point on the axis (cylinder; its ``d`` is ignored).
    velocity_ned_mps : numpy.ndarray, shape (3,)
        Constant velocity; zero for static obstacles.
    radius_m : float
        Collision radius ``r = r_obs + r_uav + d_s`` (m).
    kind : {"sphere", "cylinder"}
        Geometry of the object.
    top_m : float
        Cylinder top, metres above the origin (unused for spheres).
    """

    name: str
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    radius_m: float
    kind: Literal["sphere", "cylinder"] = "sphere"
    top_m: float = float("inf")


@dataclass(frozen=True, slots=True)
class RelativeMotion:
    """``p``, ``v`` and the input maps of ``v'``, in 3-D or in the horizontal plane.

    Attributes
    ----------
    p, v : numpy.ndarray, shape (k,)
        Relative position (m) and velocity (m/s), ``k`` = 3 or 2.
    dv_drift : numpy.ndarray, shape (k,)
        ``v'`` with zero input (m/s^2).
    dv_du : numpy.ndarray, shape (k, 3)
        ``dv'/du`` for ``u = [A_T, P, Q]``.
    dv_dw : numpy.ndarray, shape (k, 3)
        ``dv'/dw`` for ``w = [A_T, Q, R]``.
    """

    p: np.ndarray
    v: np.ndarray
    dv_drift: np.ndarray
    dv_du: np.ndarray
    dv_dw: np.ndarray


def relative_motion(
    aircraft: AircraftKinematics,
    position_ned_m: np.ndarray,
    velocity_ned_mps: np.ndarray,
    horizontal: bool = False,
) -> RelativeMotion:
    """Relative motion of a point moving at constant velocity, optionally projected to NE."""
    p = position_ned_m - aircraft.position_ned_m
    v = velocity_ned_mps - aircraft.velocity_ned_mps
    drift = -aircraft.accel_drift_mps2
    du = -aircraft.accel_input
    dw = -aircraft.accel_map
    if horizontal:
        return RelativeMotion(p[:2], v[:2], drift[:2], du[:2], dw[:2])
    return RelativeMotion(p, v, drift, du, dw)


def dynamic_row(
    name: str,
    h: float,
    dh_dp: np.ndarray,
    dh_dv: np.ndarray,
    motion: RelativeMotion,
    violated: bool = False,
) -> BarrierRow:
    """Row in ``u = [A_T, P, Q]`` of a barrier ``h(p, v)`` with the given gradients."""
    return BarrierRow(
        name=name,
        h=float(h),
        Lf_h=float(dh_dp @ motion.v + dh_dv @ motion.dv_drift),
        Lg_h=dh_dv @ motion.dv_du,
        violated=violated,
    )


def kinematic_row(
    name: str,
    h: float,
    dh_dp: np.ndarray,
    dh_dv: np.ndarray,
    motion: RelativeMotion,
    violated: bool = False,
) -> BarrierRow:
    """Row in ``w = [A_T, Q, R]`` of a barrier ``h(p, v)`` with the given gradients."""
    return BarrierRow(
        name=name,
        h=float(h),
        Lf_h=float(dh_dp @ motion.v),
        Lg_h=dh_dv @ motion.dv_dw,
        violated=violated,
    )
