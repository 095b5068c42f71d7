"""MAVLink messages the mock autopilot sends, built from the flight's true state.

Units and conventions follow the common dialect: lat/lon in degE7, altitudes in mm
above mean sea level, headings in centidegrees in [0, 36000), speeds in cm/s, and
ADS-B vertical speed positive UP (the NED ``d`` rate with its sign flipped).
"""

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing import dubins
from fixedwing.geodesy import GeodeticOrigin
from fixedwing.thrust import ThrustMap
from sim_autopilot.controller import NominalCommand
from sim_autopilot.flight import Flight

__all__ = [
    "ADSB_FLAGS",
    "quaternion_from_euler",
    "euler_on_the_wire",
    "heading_cdeg",
    "heartbeat",
    "state_messages",
    "origin_messages",
    "attitude_target",
    "adsb_vehicle",
    "statustext",
    "step_messages",
]

ADSB_FLAGS = (
    mavlink2.ADSB_FLAGS_VALID_COORDS
    | mavlink2.ADSB_FLAGS_VALID_ALTITUDE
    | mavlink2.ADSB_FLAGS_VALID_HEADING
    | mavlink2.ADSB_FLAGS_VALID_VELOCITY
    | mavlink2.ADSB_FLAGS_VALID_CALLSIGN
    | mavlink2.ADSB_FLAGS_VERTICAL_VELOCITY_VALID
    | mavlink2.ADSB_FLAGS_SIMULATED
)
MODE_OWN = 0
MODE_OFFBOARD = 1
_INT16 = 32767
_INT32 = 2**31 - 1


def quaternion_from_euler(phi: float, theta: float, psi: float) -> list[float]:
    """Body-to-NED attitude quaternion ``[w, x, y, z]`` for 3-2-1 Euler angles (rad)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def euler_on_the_wire(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """The same attitude as 3-2-1 Euler angles in ATTITUDE's ranges (rad).

    Roll and yaw in [-pi, pi], pitch in [-pi/2, pi/2]: the plant integrates the angles
    freely, so a loop or a long turn leaves them outside. A pitch beyond the vertical is
    the same rotation as ``(phi + pi, pi - theta, psi + pi)``. Angles already in range are
    passed on unchanged.
    """
    theta = math.remainder(theta, 2.0 * math.pi)
    if abs(theta) > math.pi / 2:
        phi, theta, psi = phi + math.pi, math.copysign(math.pi, theta) - theta, psi + math.pi
    return math.remainder(phi, 2.0 * math.pi), theta, math.remainder(psi, 2.0 * math.pi)


def heading_cdeg(north: float, east: float) -> int:
    """Course over ground of a NE vector in centidegrees, in [0, 36000)."""
    return round(math.degrees(math.atan2(east, north)) * 100.0) % 36000


def _saturated(value: float, limit: int) -> int:
    """``value`` rounded and held within ``[-limit, limit]``, the range of its integer field.

    For int16 velocities (cm/s) and int32 altitudes (mm): an altitude beyond 2,147 km
    does not fit in mm.
    """
    return int(max(-limit, min(limit, round(value))))


def heartbeat(mav: mavlink2.MAVLink, offboard: bool) -> mavlink2.MAVLink_message:
    """HEARTBEAT of an armed fixed-wing; custom mode 1 while flying the RTA's setpoints."""
    base = (
        mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
        | (mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED if offboard else 0)
    )
    return mav.heartbeat_encode(
        mavlink2.MAV_TYPE_FIXED_WING,
        mavlink2.MAV_AUTOPILOT_GENERIC,
        base,
        MODE_OFFBOARD if offboard else MODE_OWN,
        mavlink2.MAV_STATE_ACTIVE,
    )


def state_messages(
    mav: mavlink2.MAVLink,
    time_boot_ms: int,
    x: np.ndarray,
    rates_body_radps: np.ndarray,
    thrust: float,
    origin: GeodeticOrigin,
    global_position: bool = True,
) -> list[mavlink2.MAVLink_message]:
    """ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT and VFR_HUD for one instant.

    Parameters
    ----------
    x : numpy.ndarray, shape (7,)
        True state ``[n, e, d, phi, theta, psi, V]``.
    rates_body_radps : numpy.ndarray, shape (3,)
        Body rates ``[P, Q, R]`` being flown.
    thrust : float
        Throttle in [0, 1] being flown.
    global_position : bool
        Include GLOBAL_POSITION_INT (its geodetic conversion is the costly part;
        ``rta sim`` leaves it out because the RTA does not use it).
    """
    v = dubins.velocity_ned(x)
    heading = heading_cdeg(v[0], v[1])
    out = [
        mav.attitude_encode(time_boot_ms, *euler_on_the_wire(x[3], x[4], x[5]), *rates_body_radps),
        mav.local_position_ned_encode(time_boot_ms, x[0], x[1], x[2], v[0], v[1], v[2]),
    ]
    if global_position:
        lat, lon, alt = origin.to_geodetic(x[0:3])
        out.append(
            mav.global_position_int_encode(
                time_boot_ms,
                round(lat * 1e7),
                round(lon * 1e7),
                _saturated(alt * 1000.0, _INT32),
                _saturated(-x[2] * 1000.0, _INT32),
                _saturated(v[0] * 100.0, _INT16),
                _saturated(v[1] * 100.0, _INT16),
                _saturated(v[2] * 100.0, _INT16),
                heading,
            )
        )
    else:
        alt = origin.alt_m - float(x[2])
    out.append(
        mav.vfr_hud_encode(
            x[6],
            math.hypot(v[0], v[1]),
            heading // 100,
            round(100.0 * min(max(thrust, 0.0), 1.0)),
            alt,
            -v[2],
        )
    )
    return out


def origin_messages(
    mav: mavlink2.MAVLink, origin: GeodeticOrigin, time_usec: int
) -> list[mavlink2.MAVLink_message]:
    """GPS_GLOBAL_ORIGIN and HOME_POSITION, both at the NED origin."""
    lat, lon, alt = (
        round(origin.lat_deg * 1e7),
        round(origin.lon_deg * 1e7),
        round(origin.alt_m * 1000.0),
    )
    return [
        mav.gps_global_origin_encode(lat, lon, alt, time_usec),
        mav.home_position_encode(lat, lon, alt, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0, time_usec),
    ]


def attitude_target(
    mav: mavlink2.MAVLink,
    time_boot_ms: int,
    x: np.ndarray,
    u_des: np.ndarray,
    yaw_rate_des_radps: float,
    thrust_map: ThrustMap,
) -> mavlink2.MAVLink_message:
    """The autopilot's own setpoint for this step: the RTA's ``u_des`` and ``R_d``.

    ``type_mask = 128``: the attitude is ignored, rates and thrust are the setpoint.
    """
    return mav.attitude_target_encode(
        time_boot_ms,
        mavlink2.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
        quaternion_from_euler(x[3], x[4], x[5]),
        u_des[1],
        u_des[2],
        yaw_rate_des_radps,
        thrust_map.thrust_from_accel(u_des[0]),
    )


def adsb_vehicle(
    mav: mavlink2.MAVLink,
    icao: int,
    callsign: str,
    position_ned_m: np.ndarray,
    velocity_ned_mps: np.ndarray,
    origin: GeodeticOrigin,
) -> mavlink2.MAVLink_message:
    """ADSB_VEHICLE for one traffic aircraft (geometric altitude, simulated flag set)."""
    lat, lon, alt = origin.to_geodetic(position_ned_m)
    vn, ve, vd = (float(c) for c in velocity_ned_mps)
    return mav.adsb_vehicle_encode(
        icao,
        round(lat * 1e7),
        round(lon * 1e7),
        mavlink2.ADSB_ALTITUDE_TYPE_GEOMETRIC,
        round(alt * 1000.0),
        heading_cdeg(vn, ve),
        min(round(math.hypot(vn, ve) * 100.0), 65535),
        _saturated(-vd * 100.0, _INT16),
        callsign.encode("ascii")[:8],
        mavlink2.ADSB_EMITTER_TYPE_LIGHT,
        0,
        ADSB_FLAGS,
        1200,
    )


def statustext(mav: mavlink2.MAVLink, severity: int, text: str) -> mavlink2.MAVLink_message:
    """STATUSTEXT with the text cut to MAVLink's 50 bytes."""
    return mav.statustext_encode(severity, text.encode("ascii", "replace")[:50])


def step_messages(
    mav: mavlink2.MAVLink,
    flight: Flight,
    nominal: NominalCommand,
    applied: np.ndarray,
    step: int,
    origin: GeodeticOrigin,
    thrust_map: ThrustMap,
    global_position: bool = True,
) -> list[mavlink2.MAVLink_message]:
    """Everything the autopilot sends at one control step, in order.

    State telemetry first (so a receiver knows the step's time), then the ADS-B
    reports due at this step (traffic at the same instant; aircraft ``k`` reports
    when ``(step + k)`` is a multiple of the ADS-B period, so hundreds of aircraft
    do not arrive in one burst), then ATTITUDE_TARGET,
    the setpoint the RTA answers. ``applied`` is the input being flown, for the
    reported rates and throttle; ``global_position`` as in :func:`state_messages`.
    """
    t_ms = flight.time_boot_ms
    x = flight.x
    rates = np.array([applied[1], applied[2], dubins.coordinated_yaw_rate(x)])
    thrust = thrust_map.thrust_from_accel(applied[0])
    out = state_messages(mav, t_ms, x, rates, thrust, origin, global_position)
    period = flight.mission.sim.adsb_period_steps
    due = [k for k in range(len(flight.world.traffic)) if (step + k) % period == 0]
    if due:
        _, positions, velocities = flight.world.traffic_state(flight.t_s)
        for k in due:
            aircraft = flight.world.traffic[k]
            out.append(
                adsb_vehicle(
                    mav, aircraft.icao, aircraft.callsign, positions[k], velocities[k], origin
                )
            )
    limited = flight.plant.limit(nominal.u)
    out.append(attitude_target(mav, t_ms, x, limited, nominal.yaw_rate_radps, thrust_map))
    return out
