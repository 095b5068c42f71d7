"""The mission file: one YAML document read by both the daemon and the mock autopilot.

DESIGN.md section 7 is the contract; ``examples/mission.yaml`` shows every key. Each
default is stated once, on the field that owns it. Loading rejects unknown keys,
wrong types and impossible values with a :class:`~fixedwing.errors.ConfigError`
that names the file, the key path and what was expected.

Angles are degrees in YAML and radians in the code; the accessors that convert
(``*_rad``) live on the sections that own the degree-valued keys.
"""

import difflib
import math
import re
import reprlib
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
)

from fixedwing.errors import ConfigError
from fixedwing.geodesy import GeodeticOrigin
from fixedwing.plausible import (
    ADSB_ALTITUDE_RANGE_M,
    ADSB_MAX_HORIZONTAL_MPS,
    ADSB_MAX_VERTICAL_MPS,
    MAX_AIRSPEED_MPS,
    MAX_LENGTH_M,
    MAX_NED_COORDINATE_M,
    ORIGIN_MAX_ABS_ALTITUDE_M,
    OWN_MAX_ABS_DOWN_M,
)
from fixedwing.thrust import ThrustMap

__all__ = [
    "FILTER_NAMES",
    "advisories",
    "Mission",
    "Origin",
    "Sim",
    "InitialState",
    "Limits",
    "Thrust",
    "Vehicle",
    "MissionPlan",
    "TrafficAircraft",
    "SphereObstacle",
    "CylinderObstacle",
    "RTA",
    "Mavlink",
    "load_mission",
    "parse_mission",
]

FILTER_NAMES = ("none", "c3bf", "c3bf-backstep", "c3bf-backstep-nominal", "molnar")

_NUMBER_TEXT = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _number(value: Any) -> Any:
    """Accept ints, floats and numeric strings; PyYAML reads ``1e6`` as the string '1e6'."""
    if isinstance(value, bool):
        raise ValueError(f"expected a number, found the boolean {value}")
    if isinstance(value, str):
        if _NUMBER_TEXT.fullmatch(value.strip()):
            return float(value)
        raise ValueError(f"expected a number, found the text {value!r}")
    return value


def _integer(value: Any) -> Any:
    if isinstance(value, bool):
        raise ValueError(f"expected an integer, found the boolean {value}")
    if isinstance(value, str):
        text = value.strip()
        try:
            return int(text, 0)
        except ValueError:
            pass
        if _NUMBER_TEXT.fullmatch(text) and float(text).is_integer():
            return int(float(text))
        raise ValueError(f"expected an integer, found the text {value!r}")
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def increasing(pair: tuple[float, float]) -> tuple[float, float]:
    """``pair`` if it is ``[min, max]`` with ``min < max`` (the rule of every interval key)."""
    if not pair[0] < pair[1]:
        raise ValueError(f"expected [min, max] with min < max, found [{pair[0]}, {pair[1]}]")
    return pair


Number = Annotated[float, BeforeValidator(_number)]
Positive = Annotated[float, BeforeValidator(_number), Field(gt=0)]
NonNegative = Annotated[float, BeforeValidator(_number), Field(ge=0)]
Vector3 = tuple[Number, Number, Number]
Vector2 = tuple[Number, Number]
#: A coordinate of a position in the mission's NED frame (m): the frame is local, and a
#: position beyond it would not fit the MAVLink fields that carry it.
Coordinate = Annotated[
    float, BeforeValidator(_number), Field(ge=-MAX_NED_COORDINATE_M, le=MAX_NED_COORDINATE_M)
]
Position3 = tuple[Coordinate, Coordinate, Coordinate]
#: The down coordinate of a position the own aircraft is to fly (m): the RTA refuses a
#: LOCAL_POSITION_NED beyond it as implausible.
OwnDown = Annotated[
    float, BeforeValidator(_number), Field(ge=-OWN_MAX_ABS_DOWN_M, le=OWN_MAX_ABS_DOWN_M)
]
OwnPosition3 = tuple[Coordinate, Coordinate, OwnDown]
Position2 = tuple[Coordinate, Coordinate]
#: A size (radius; m): positive, and at most 100 km.
Length = Annotated[float, BeforeValidator(_number), Field(gt=0, le=MAX_LENGTH_M)]
#: A size that may be 0 (an own radius, a margin; m), at most 100 km.
Clearance = Annotated[NonNegative, Field(le=MAX_LENGTH_M)]


def _within(low: float, high: float) -> Any:
    """A number in ``[low, high]``: the type of a key whose sensible values are bounded."""
    return Annotated[float, BeforeValidator(_number), Field(ge=low, le=high)]


def _interval_within(low: float, high: float) -> Any:
    """``[min, max]`` with ``min < max``, both in ``[low, high]``."""
    bounded = _within(low, high)
    return Annotated[tuple[bounded, bounded], AfterValidator(increasing)]


#: Largest magnitude of an acceleration limit or of the thrust map's (m/s^2): 100 g.
_MAX_ACCEL_MPS2 = 1000.0
#: Largest magnitude of a body-rate limit (deg/s): ten turns a second.
_MAX_RATE_DPS = 3600.0
#: Slowest stall speed (m/s): the Dubins model flies forward, and its turn rate
#: ``g tan(phi) / V`` grows without bound as ``V`` goes to 0.
_MIN_STALL_SPEED_MPS = 1.0


class _Section(BaseModel):
    """Base of every section: unknown keys and non-finite numbers are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Origin(_Section):
    """Geodetic origin of the local NED frame."""

    lat_deg: Annotated[float, BeforeValidator(_number), Field(ge=-90, le=90)] = Field(
        description="latitude of the NED origin, degrees"
    )
    lon_deg: Annotated[float, BeforeValidator(_number), Field(ge=-180, le=180)] = Field(
        description="longitude of the NED origin, degrees"
    )
    alt_m: Annotated[
        float,
        BeforeValidator(_number),
        Field(gt=-ORIGIN_MAX_ABS_ALTITUDE_M, lt=ORIGIN_MAX_ABS_ALTITUDE_M),
    ] = Field(
        description="altitude of the NED origin, metres above mean sea level (the RTA refuses "
        "an origin beyond +-20,000 m)"
    )

    def geodetic(self) -> GeodeticOrigin:
        """The origin as a :class:`~fixedwing.geodesy.GeodeticOrigin` (NED conversions)."""
        return GeodeticOrigin(self.lat_deg, self.lon_deg, self.alt_m)


class Sim(_Section):
    """Mock-autopilot settings: physics step, duration, message rates, lockstep."""

    dt_s: _within(1.0e-4, 1.0) = Field(0.01, description="physics (RK4) step")
    duration_s: Annotated[Positive, Field(le=86_400.0)] = Field(
        50.0,
        description="length of the flight: a whole number of dt_s, at least one setpoint "
        "period, at most a day",
    )
    telemetry_hz: Positive = Field(
        50.0,
        description="rate of ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD and "
        "ATTITUDE_TARGET; the setpoint rate (its period must be a whole number of dt_s)",
    )
    adsb_hz: Positive = Field(
        2.0,
        description="ADSB_VEHICLE rate per traffic aircraft, at most telemetry_hz (each report "
        "goes out with a setpoint step: the period is rounded to whole setpoint periods)",
    )
    lockstep: Annotated[bool, Field(strict=True)] = Field(
        True, description="advance a step only after the RTA answered it (or timed out)"
    )
    offboard_timeout_s: Annotated[Positive, Field(le=60.0)] = Field(
        1.0,
        description="no fresh RTA setpoint for this long (simulated time): fly own setpoints; "
        "each change from the RTA's setpoints to the own ones counts a failsafe event (a "
        "flight on which the RTA never had control has none: see rta_missed_steps)",
    )
    lockstep_timeout_s: _within(0.01, 60.0) = Field(
        1.0, description="wall-clock wait for the RTA's answer to one lockstep step"
    )

    @property
    def control_period_steps(self) -> int:
        """Physics steps per telemetry and setpoint period."""
        return max(1, round(1.0 / (self.telemetry_hz * self.dt_s)))

    @property
    def control_period_s(self) -> float:
        """Seconds between two setpoints (a whole number of physics steps)."""
        return self.control_period_steps * self.dt_s

    @property
    def adsb_period_steps(self) -> int:
        """Setpoint periods between two ADS-B reports of each aircraft (at least 1)."""
        return max(1, round(1.0 / (self.adsb_hz * self.control_period_s)))


class InitialState(_Section):
    """Own aircraft at t = 0."""

    position_ned_m: OwnPosition3 = Field(description="position in the NED frame")
    roll_deg: Annotated[float, BeforeValidator(_number), Field(gt=-90, lt=90)] = Field(
        0.0, description="roll angle"
    )
    pitch_deg: Annotated[float, BeforeValidator(_number), Field(gt=-90, lt=90)] = Field(
        0.0, description="pitch angle"
    )
    yaw_deg: _within(-360.0, 360.0) = Field(
        0.0, description="yaw (heading) angle, 0 = north, 90 = east"
    )
    speed_mps: Positive = Field(description="true airspeed")


class Limits(_Section):
    """Actuator limits (applied by the autopilot) and the flight envelope (kept by the RTA)."""

    accel_mps2: _interval_within(-_MAX_ACCEL_MPS2, _MAX_ACCEL_MPS2) = Field(
        (-10.0, 10.0), description="[min, max] longitudinal acceleration A_T"
    )
    roll_rate_dps: _interval_within(-_MAX_RATE_DPS, _MAX_RATE_DPS) = Field(
        (-90.0, 90.0), description="[min, max] body roll rate P"
    )
    pitch_rate_dps: _interval_within(-_MAX_RATE_DPS, _MAX_RATE_DPS) = Field(
        (-30.0, 30.0), description="[min, max] body pitch rate Q"
    )
    speed_mps: _interval_within(_MIN_STALL_SPEED_MPS, MAX_AIRSPEED_MPS) = Field(
        (90.0, 250.0),
        description="[min, max] airspeed kept by the RTA (stall and limit speed; the RTA "
        "refuses an airspeed above 1,000 m/s)",
    )
    bank_deg: Annotated[float, BeforeValidator(_number), Field(gt=0, lt=90)] = Field(
        60.0, description="largest bank angle kept by the RTA"
    )
    pitch_deg: Annotated[float, BeforeValidator(_number), Field(gt=0, lt=90)] = Field(
        30.0, description="largest pitch angle kept by the RTA"
    )
    altitude_m: _interval_within(-MAX_NED_COORDINATE_M, MAX_NED_COORDINATE_M) = Field(
        (100.0, 6000.0), description="[floor, ceiling] kept by the RTA, metres above the origin"
    )

    @property
    def input_min(self) -> tuple[float, float, float]:
        """Lower bounds of ``u = [A_T, P, Q]`` (m/s^2, rad/s, rad/s)."""
        return (
            self.accel_mps2[0],
            math.radians(self.roll_rate_dps[0]),
            math.radians(self.pitch_rate_dps[0]),
        )

    @property
    def input_max(self) -> tuple[float, float, float]:
        """Upper bounds of ``u = [A_T, P, Q]`` (m/s^2, rad/s, rad/s)."""
        return (
            self.accel_mps2[1],
            math.radians(self.roll_rate_dps[1]),
            math.radians(self.pitch_rate_dps[1]),
        )


class Thrust(_Section):
    """Thrust map of DESIGN.md section 6."""

    trim: Annotated[float, BeforeValidator(_number), Field(gt=0, lt=1)] = Field(
        0.5, description="thrust in (0, 1) that gives A_T = 0"
    )
    accel_at_zero_mps2: Annotated[
        float, BeforeValidator(_number), Field(ge=-_MAX_ACCEL_MPS2, lt=0)
    ] = Field(-10.0, description="A_T at thrust 0")
    accel_at_full_mps2: Annotated[
        float, BeforeValidator(_number), Field(gt=0, le=_MAX_ACCEL_MPS2)
    ] = Field(10.0, description="A_T at thrust 1")

    def thrust_map(self) -> ThrustMap:
        """The map itself (:class:`~fixedwing.thrust.ThrustMap`)."""
        return ThrustMap(self.trim, self.accel_at_zero_mps2, self.accel_at_full_mps2)


class Vehicle(_Section):
    """The own aircraft."""

    initial: InitialState = Field(description="state at t = 0")
    radius_m: Clearance = Field(10.0, description="radius of the sphere around the aircraft")
    icao: Annotated[int | None, BeforeValidator(_integer)] = Field(
        None,
        ge=0,
        le=0xFFFFFF,
        description="the aircraft's own 24-bit ICAO address: the RTA ignores ADS-B reports of "
        "it (an ADS-B receiver hearing the aircraft's own transponder); null: none",
    )
    limits: Limits = Field(Limits(), description="actuator limits and flight envelope")
    thrust: Thrust = Field(Thrust(), description="thrust map")

    def input_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of ``u = [A_T, P, Q]`` (m/s^2, rad/s, rad/s) the aircraft can fly.

        The rate limits, and ``A_T`` within both its limits and the thrust map's
        range. The autopilot clips to this box and the safety filter solves inside
        it, so both use this one definition.
        """
        limits = self.limits
        u_min = np.array(limits.input_min)
        u_max = np.array(limits.input_max)
        u_min[0] = max(u_min[0], self.thrust.accel_at_zero_mps2)
        u_max[0] = min(u_max[0], self.thrust.accel_at_full_mps2)
        return u_min, u_max


class MissionPlan(_Section):
    """The desired path: waypoints flown at a constant speed."""

    speed_mps: Positive = Field(
        description="speed of the reference along the path (within vehicle.limits.speed_mps)"
    )
    waypoints_ned_m: Annotated[list[OwnPosition3], Field(min_length=2)] = Field(
        description="at least two NED points; past the last one the path goes straight on"
    )


class TrafficAircraft(_Section):
    """An aircraft flying at constant velocity, broadcast by the autopilot as ADS-B."""

    icao: Annotated[int, BeforeValidator(_integer), Field(ge=0, le=0xFFFFFF)] = Field(
        description="24-bit ICAO address (unique)"
    )
    callsign: Annotated[str, Field(max_length=8, pattern=r"^[A-Za-z0-9 ]*$")] = Field(
        "", description="up to 8 letters, digits or spaces; default derived from the address"
    )
    position_ned_m: Position3 = Field(
        description="position at t = 0; its altitude above mean sea level (geodetic, as the "
        "RTA reads it from the report) must stay within [-1,000, 50,000] m for the whole "
        "flight (what an ADS-B report may say)"
    )
    velocity_ned_mps: Vector3 = Field(
        (0.0, 0.0, 0.0),
        description="constant velocity; ground speed up to 600 m/s, vertical speed up to 150 "
        "m/s (what an ADS-B report may say)",
    )
    radius_m: Length = Field(60.0, description="true size, for the autopilot's collision check")


class SphereObstacle(_Section):
    """A static sphere known from the map."""

    kind: Literal["sphere"] = Field(description="sphere")
    center_ned_m: Position3 = Field(description="centre in the NED frame")
    radius_m: Length = Field(description="radius")

    def surface_distance_m(self, position_ned_m: Sequence[float]) -> float:
        """Distance from ``position_ned_m`` to the surface (m); negative inside."""
        return math.dist(position_ned_m, self.center_ned_m) - self.radius_m


class CylinderObstacle(_Section):
    """A static vertical cylinder (tower, pillar) from the ground up to ``top_m``."""

    kind: Literal["cylinder"] = Field(description="cylinder")
    center_ne_m: Position2 = Field(description="axis position, north and east")
    radius_m: Length = Field(description="radius")
    top_m: Coordinate = Field(description="height of the top, metres above the origin")

    def surface_distance_m(self, position_ned_m: Sequence[float]) -> float:
        """Distance from ``position_ned_m`` to the surface (m); negative inside.

        Inside, the depth below the nearer of the side and the top; outside, the distance
        to the side, the top's disc or its rim.
        """
        north, east, down = position_ned_m
        outside = math.hypot(north - self.center_ne_m[0], east - self.center_ne_m[1])
        outside -= self.radius_m
        above = -down - self.top_m
        if outside <= 0.0 and above <= 0.0:
            return max(outside, above)
        return math.hypot(max(outside, 0.0), max(above, 0.0))


Obstacle = Annotated[SphereObstacle | CylinderObstacle, Field(discriminator="kind")]


#: Shortest ``rta.horizon_s`` (s): an object enters the QP only when it could reach its
#: sphere this soon, and with 1 s a head-on intruder at 25 m/s entered too late to avoid
#: (every filter collided), with 2 s the margin was lost.
MIN_HORIZON_S = 5.0
#: Smallest ``rta.gamma`` (1/s) and ``rta.lambda``: two audits flew head-on, crossing and
#: overtaking encounters with the gains at their bounds. ``c3bf-backstep`` gives way as
#: both shrink: with gamma 0.1 and lambda 1e-5 it was hit (14.7 m of a 16.5 m sphere), at
#: gamma 0.001 with lambda 1e-6 too (1.1 m). Below lambda 1e-6 the backstepped cone
#: ``h - (R* - R)^2 / (2 lambda)`` is the yaw-rate error alone (0.005 / lambda for 0.1
#: rad/s against cone values of some 1e4 m^2/s), and ``c3bf-backstep-nominal`` flew into
#: an intruder (1.7 m at 1e-8). With every gain at the bounds here, 7 encounters and 3
#: filters kept at least 27.7 m of the 30 m radius. The corner grid of 2026-12-25 (33
#: encounters) then found lambda 1e-5 and 3e-5 too small: ``c3bf-backstep-nominal`` hit a
#: low tower and a crossing intruder near the floor that it clears at the seed's 1e-4,
#: and ``c3bf-backstep`` kept 0.82 of its margin with lambda 1e-5 and gamma 0.3. So the
#: seed's value is the smallest.
MIN_GAMMA = 0.3
MIN_LAMBDA = 1.0e-4
#: Largest ``rta.lambda`` and ``rta.molnar_mu``, largest ``rta.altitude_lookahead_s``
#: (s) and shortest ``rta.molnar_lookahead_s`` (s). Inside the older bounds each could
#: switch protection off (a configuration audit of 2026-12-25):
#:
#: - a large backstepping scale makes ``(R* - R)^2 / (2 lambda)`` vanish, which leaves
#:   the naive barrier, and that cannot turn: ``c3bf-backstep`` hit ``uav-tower-25``'s
#:   tower at lambda 1e6 (11.2 m of 25), ``molnar`` at mu 1e6;
#: - the altitude rows cap the climb or descent rate at the distance to the limit over
#:   ``T``, and the naive cone's way out of a head-on may be down: at 120 s ``c3bf`` hit
#:   ``uav-oncoming-25``'s intruder 120 m above the floor (12.9 m of 30);
#: - at a 1 s look-ahead ``molnar`` met one of ``uav-multi-25``'s intruders.
#:
#: A first set of bounds (lambda 1, mu 100, 30 s, 3 s), found one key at a time on the 8
#: shipped encounters, failed a re-audit on 25 new ones when combined with the lower
#: bounds of the gains: ``c3bf-backstep`` hit a tower with lambda 1 and
#: ``rta.attitude_gamma`` 0.1, ``molnar`` jets lost 79-98 % of the margin at 3 s. These
#: are the values at which each of the 33 encounters kept at least 90 % of its margin, or
#: no less than at the defaults (``c3bf``'s known tower collisions aside), alone, together
#: and with the other bounds (design-notes.md).
MAX_LAMBDA = 0.1
MAX_MOLNAR_MU = 1.0
MAX_ALTITUDE_LOOKAHEAD_S = 15.0
MIN_MOLNAR_LOOKAHEAD_S = 5.0
#: Smallest ``rta.envelope_gamma`` and ``rta.attitude_gamma`` (1/s): the envelope's rows
#: let the aircraft approach a limit at this times its margin per second, and below it the
#: filter had no way out of a head-on (an audit): with the speed and altitude rows at 0.001
#: (when they had ``rta.gamma``) it could not slow down or descend (1.8 m), with the bank
#: and pitch rows at 0.01 or 0.001 not turn or pitch (4.4-10.4 m); at 0.1, the other gains
#: at their defaults, every filter kept the 30 m. The re-audit's encounters then showed
#: ``c3bf`` losing 42-58 % of the margin with the speed and altitude rows at 0.1 (four
#: intruders; a waypoint turn onto traffic), and none at 0.3.
MIN_ENVELOPE_GAMMA = 0.3

#: A weight of ``W`` (no unit): within twelve orders of magnitude of each other.
_Weight = _within(1.0e-6, 1.0e6)


class RTA(_Section):
    """Safety-filter and daemon settings."""

    filter: Literal[FILTER_NAMES] = Field(
        "c3bf", description="none | c3bf | c3bf-backstep | c3bf-backstep-nominal | molnar"
    )
    gamma: _within(MIN_GAMMA, 1000.0) = Field(
        1.0, description="class-K gain, alpha(h) = gamma h (1/s)"
    )
    lambda_: _within(MIN_LAMBDA, MAX_LAMBDA) = Field(
        1.0e-4, alias="lambda", description="backstepping scale of the collision cone"
    )
    margin_m: Clearance = Field(
        30.0,
        description="d_s: r = r_obs + r_uav + d_s (at 0 the filter holds the aircraft on the "
        "collision sphere itself, and a sampling overshoot of a fraction of a millimetre "
        "counts as a collision)",
    )
    traffic_radius_m: Clearance = Field(60.0, description="radius assumed for ADS-B traffic")
    weights: tuple[_Weight, _Weight, _Weight] = Field(
        (1.0, 1.0, 1.0), description="diagonal of W, on (A_T, P, Q)"
    )
    slack_weight: Annotated[float, BeforeValidator(_number), Field(ge=1.0e-3, le=1.0e12)] = Field(
        1.0e6, description="rho, weight of the squared slack of each barrier row"
    )
    horizon_s: _within(MIN_HORIZON_S, 3600.0) = Field(
        60.0, description="an object enters the QP when it could be reached this soon"
    )
    stale_after_s: Annotated[Positive, Field(le=10.0)] = Field(
        0.5,
        description="own state older than this (vehicle clock), or a vehicle clock stopped"
        " this long (wall clock): answer nothing, report",
    )
    track_timeout_s: Annotated[Positive, Field(le=600.0)] = Field(
        5.0, description="drop an ADS-B track not heard for this long"
    )
    molnar_lookahead_s: _within(MIN_MOLNAR_LOOKAHEAD_S, 3600.0) = Field(
        10.0, description="T of the Molnar et al. barrier"
    )
    molnar_mu: _within(1.0e-8, MAX_MOLNAR_MU) = Field(
        1.0e-3, description="backstepping scale mu_e of Molnar"
    )
    altitude_lookahead_s: Annotated[
        float, BeforeValidator(_number), Field(gt=0, le=MAX_ALTITUDE_LOOKAHEAD_S)
    ] = Field(10.0, description="T of the altitude rows h = distance to limit + T * climb rate")
    attitude_gamma: _within(MIN_ENVELOPE_GAMMA, 1000.0) = Field(
        5.0,
        description="class-K gain of the bank and pitch limit rows (1/s): the aircraft may "
        "roll or pitch towards a limit at up to this times the angle left per second (at 1, "
        "a roll-in from wings level is held to the bank limit per second)",
    )
    envelope_gamma: _within(MIN_ENVELOPE_GAMMA, 1000.0) = Field(
        1.0,
        description="class-K gain of the speed and altitude limit rows (1/s): the aircraft "
        "may approach a speed or altitude limit at up to this times the distance left per "
        "second (for the altitude rows, the distance plus T times the climb rate)",
    )
    max_tracks: Annotated[int, BeforeValidator(_integer), Field(ge=1, le=100_000)] = Field(
        1000, description="capacity of the traffic table"
    )
    max_barriers: Annotated[int, BeforeValidator(_integer), Field(ge=1, le=1024)] = Field(
        64, description="most obstacle rows in one QP (the soonest in reach are kept)"
    )


class Mavlink(_Section):
    """Endpoints, identities and signing."""

    autopilot_url: str = Field(
        "udpin:127.0.0.1:14560", description="where the mock autopilot listens"
    )
    rta_url: str = Field("udpout:127.0.0.1:14560", description="how the daemon reaches it")
    system_id: Annotated[int, BeforeValidator(_integer), Field(ge=1, le=255)] = Field(
        1, description="the vehicle's system id (autopilot and RTA)"
    )
    autopilot_component_id: Annotated[int, BeforeValidator(_integer), Field(ge=1, le=255)] = Field(
        1, description="the autopilot's component id"
    )
    rta_component_id: Annotated[int, BeforeValidator(_integer), Field(ge=1, le=255)] = Field(
        191, description="the RTA's component id (ONBOARD_COMPUTER)"
    )
    signing_key_file: str | None = Field(
        None,
        min_length=1,
        description="32-byte MAVLink 2 signing key, mode 0600 (relative to the mission file); "
        "null: signing off",
    )


class Mission(_Section):
    """A whole mission file."""

    name: Annotated[str, Field(min_length=1)] = Field(
        description="scenario name (default: the file name)",
        json_schema_extra={"default_text": "the file name"},  # set by parse_mission
    )
    origin: Origin = Field(description="geodetic origin of the NED frame")
    sim: Sim = Field(Sim(), description="mock autopilot: steps, rates, lockstep")
    vehicle: Vehicle = Field(description="own aircraft")
    mission: MissionPlan = Field(description="desired path")
    traffic: list[TrafficAircraft] = Field([], description="aircraft broadcast as ADS-B")
    obstacles: list[Obstacle] = Field([], description="static objects from the map")
    rta: RTA = Field(RTA(), description="safety filter and daemon")
    mavlink: Mavlink = Field(Mavlink(), description="endpoints, ids, signing")
    _source: Path | None = PrivateAttr(None)

    @property
    def source(self) -> Path | None:
        """The file the mission was read from (relative paths in it are taken from there)."""
        return self._source

    def with_filter(self, name: str) -> "Mission":
        """The same mission with ``rta.filter`` replaced (the ``--filter`` option)."""
        if name not in FILTER_NAMES:
            raise ConfigError(f"unknown filter {name!r}; expected one of {', '.join(FILTER_NAMES)}")
        return self.model_copy(update={"rta": self.rta.model_copy(update={"filter": name})})


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys instead of keeping the last one silently."""


def _mapping_without_duplicates(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict:
    """The mapping, refusing a key written twice; merge keys (``<<: *anchor``) are YAML's.

    Keys a merge brings in may be overridden by the mapping's own, as YAML intends.
    """
    seen: dict[Any, Any] = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue
        key = loader.construct_object(key_node)
        try:
            duplicate = key in seen
        except TypeError:  # a list or mapping as a key: construct_mapping reports it
            continue
        if duplicate:
            mark = key_node.start_mark
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (line {mark.line + 1})", mark
            )
        seen[key] = True
    return loader.construct_mapping(node)


_UniqueKeyLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates
)


#: Largest mission file read (bytes): far above any real one, and a bound for a device or
#: a pipe given as the file (``/dev/zero``).
_MAX_FILE_BYTES = 16 * 2**20


def load_mission(path: str | Path) -> Mission:
    """Read, validate and cross-check a mission file.

    Raises
    ------
    ConfigError
        The file cannot be read, is not YAML, or breaks the contract; the message
        lists every problem with its key path.
    """
    if not str(path):  # Path("") is ".", which names the working folder
        raise ConfigError("the mission file name is empty")
    path = Path(path)
    try:
        with path.open("rb") as file:
            raw = file.read(_MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the mission file: {exc.strerror}") from exc
    if len(raw) > _MAX_FILE_BYTES:
        raise ConfigError(f"{path}: not a mission file: larger than {_MAX_FILE_BYTES // 2**20} MiB")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: cannot read the mission file: not UTF-8 text (byte {exc.start})"
        ) from exc
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    except RecursionError as exc:
        raise ConfigError(f"{path}: not a mission file: nested too deeply") from exc
    except ValueError as exc:  # e.g. an integer of thousands of digits
        raise ConfigError(f"{path}: not a mission file: {exc}") from exc
    return parse_mission(data, source=path)


def parse_mission(data: Any, source: str | Path = "<mission>") -> Mission:
    """Validate an already-parsed mission document (see :func:`load_mission`)."""
    if not isinstance(data, dict):
        found = "an empty document" if data is None else type(data).__name__
        raise ConfigError(
            f"{source}: expected a mapping of sections at the top level, found {found}"
        )
    data = dict(data)
    data.setdefault("name", Path(str(source)).stem)
    try:
        mission = Mission.model_validate(data)
    except ValidationError as exc:
        lines = [_describe(error) for error in exc.errors()]
        raise ConfigError(f"{source}: invalid mission file:\n  " + "\n  ".join(lines)) from exc
    problems = _cross_check(mission)
    if problems:
        lines = [f"{key}: {message}" for key, message in problems]
        raise ConfigError(f"{source}: invalid mission file:\n  " + "\n  ".join(lines))
    mission._source = Path(str(source))
    return mission


#: The rules of :func:`_cross_check` in words, for ``docs/configuration.md``.
CROSS_CHECKS = (
    "`vehicle.initial.speed_mps` and `mission.speed_mps` within `vehicle.limits.speed_mps`",
    "the initial altitude (-d) within `vehicle.limits.altitude_m` (waypoints may lie "
    "outside it: keeping the aircraft inside is the filter's job); "
    "`|roll_deg|` and `|pitch_deg|` of `vehicle.initial` within the bank and pitch limits",
    "`vehicle.limits.accel_mps2`, `roll_rate_dps` and `pitch_rate_dps` contain 0; the "
    "acceleration range is within what `vehicle.thrust` gives at thrust 0 and 1",
    "no waypoint repeats the one before it",
    "traffic: ground speed up to 600 m/s, vertical speed up to 150 m/s, and an altitude "
    "above mean sea level (geodetic, as the RTA reads the report) within [-1,000, 50,000] m "
    "for the whole flight; ICAO addresses unique, and none is `vehicle.icao`",
    "`sim.duration_s` at least one setpoint period and a whole number of `sim.dt_s`; "
    "`sim.adsb_hz` at most `sim.telemetry_hz`; the setpoint period a whole number of "
    "`sim.dt_s`",
    "`rta.stale_after_s` and `sim.offboard_timeout_s` at least the setpoint period, and, "
    "with traffic, "
    "`rta.track_timeout_s` longer than the simulated ADS-B period",
    "`mavlink.rta_component_id` differs from `mavlink.autopilot_component_id`",
    "`rta.slack_weight` at least 10,000 times the largest of `rta.weights`",
)

#: Smallest ``rta.slack_weight`` per unit of the largest ``rta.weights`` entry. A binding
#: row gives way by about ``W / (rho p)`` of the correction it asks for (``p`` its
#: priority, 0.1 for every object but the soonest), so below this the QP relaxes rows it
#: could keep and reports them infeasible: at ``rho / W`` = 100 a crossing intruder cost
#: 545 "infeasible" steps instead of 2, at 1e-3 the filter let a head-on intruder through.
MIN_SLACK_TO_WEIGHT = 1.0e4


def _cross_check(m: Mission) -> list[tuple[str, str]]:
    """Consistency rules that span several keys; each names the key that must change."""
    problems: list[tuple[str, str]] = []
    limits = m.vehicle.limits
    v_lo, v_hi = limits.speed_mps
    if not v_lo <= m.vehicle.initial.speed_mps <= v_hi:
        problems.append(
            (
                "vehicle.initial.speed_mps",
                f"expected a speed within vehicle.limits.speed_mps [{v_lo}, {v_hi}], "
                f"found {m.vehicle.initial.speed_mps}",
            )
        )
    if not v_lo <= m.mission.speed_mps <= v_hi:
        problems.append(
            (
                "mission.speed_mps",
                f"expected a speed within vehicle.limits.speed_mps [{v_lo}, {v_hi}], "
                f"found {m.mission.speed_mps}",
            )
        )
    floor, ceiling = limits.altitude_m
    altitude = -m.vehicle.initial.position_ned_m[2]
    if not floor <= altitude <= ceiling:
        problems.append(
            (
                "vehicle.initial.position_ned_m",
                f"expected an altitude (-d) within vehicle.limits.altitude_m "
                f"[{floor}, {ceiling}], found {altitude}",
            )
        )
    if abs(m.vehicle.initial.roll_deg) > limits.bank_deg:
        problems.append(
            (
                "vehicle.initial.roll_deg",
                f"expected |roll| <= vehicle.limits.bank_deg = {limits.bank_deg}, "
                f"found {m.vehicle.initial.roll_deg}",
            )
        )
    if abs(m.vehicle.initial.pitch_deg) > limits.pitch_deg:
        problems.append(
            (
                "vehicle.initial.pitch_deg",
                f"expected |pitch| <= vehicle.limits.pitch_deg = {limits.pitch_deg}, "
                f"found {m.vehicle.initial.pitch_deg}",
            )
        )
    for name, (lo, hi) in (
        ("accel_mps2", limits.accel_mps2),
        ("roll_rate_dps", limits.roll_rate_dps),
        ("pitch_rate_dps", limits.pitch_rate_dps),
    ):
        if not lo <= 0.0 <= hi:
            problems.append(
                (f"vehicle.limits.{name}", f"expected a range that contains 0, found [{lo}, {hi}]")
            )
    thrust = m.vehicle.thrust
    a_lo, a_hi = limits.accel_mps2
    if a_lo < thrust.accel_at_zero_mps2 or a_hi > thrust.accel_at_full_mps2:
        problems.append(
            (
                "vehicle.limits.accel_mps2",
                f"expected a range within what the thrust map can give, "
                f"[{thrust.accel_at_zero_mps2:g}, {thrust.accel_at_full_mps2:g}] (vehicle.thrust "
                f"at 0 and 1), found [{a_lo:g}, {a_hi:g}]",
            )
        )
    waypoints = m.mission.waypoints_ned_m
    for i, (a, b) in enumerate(zip(waypoints, waypoints[1:], strict=False)):
        if a == b:
            problems.append(
                (
                    f"mission.waypoints_ned_m[{i + 1}]",
                    f"expected a waypoint distinct from the one before, found {list(b)} twice",
                )
            )
    problems.extend(_traffic_problems(m))
    if m.sim.duration_s < m.sim.control_period_s:
        problems.append(
            (
                "sim.duration_s",
                f"expected at least one setpoint period ({m.sim.control_period_s:g} s), "
                f"found {m.sim.duration_s}",
            )
        )
    steps = m.sim.duration_s / m.sim.dt_s
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        problems.append(
            (
                "sim.duration_s",
                f"expected a whole number of physics steps of sim.dt_s = {m.sim.dt_s:g} s "
                f"(a flight is made of whole steps), found {m.sim.duration_s:g} s",
            )
        )
    period_s = m.sim.control_period_s
    if not m.sim.offboard_timeout_s >= period_s:
        problems.append(
            (
                "sim.offboard_timeout_s",
                f"expected at least the setpoint period 1 / sim.telemetry_hz = {period_s:g} s "
                "(each RTA setpoint is meant to last a period: the autopilot would fall back "
                f"between any two), found {m.sim.offboard_timeout_s:g}",
            )
        )
    if not m.rta.stale_after_s >= period_s:
        problems.append(
            (
                "rta.stale_after_s",
                f"expected at least the setpoint period 1 / sim.telemetry_hz = {period_s:g} s "
                "(the vehicle's clock and state move once a period: the RTA would hold "
                f"between any two), found {m.rta.stale_after_s:g}",
            )
        )
    adsb_period_s = m.sim.adsb_period_steps * period_s
    if m.traffic and not m.rta.track_timeout_s > adsb_period_s:
        problems.append(
            (
                "rta.track_timeout_s",
                f"expected more than the simulated ADS-B period ({adsb_period_s:g} s, from "
                "sim.adsb_hz): every track would expire before its next report, found "
                f"{m.rta.track_timeout_s:g}",
            )
        )
    if m.sim.adsb_hz > m.sim.telemetry_hz:
        problems.append(
            (
                "sim.adsb_hz",
                f"expected at most sim.telemetry_hz = {m.sim.telemetry_hz} (ADS-B goes out "
                f"with a setpoint step), found {m.sim.adsb_hz}",
            )
        )
    seen: dict[int, int] = {}
    for i, aircraft in enumerate(m.traffic):
        if aircraft.icao in seen:
            first = seen[aircraft.icao]
            problems.append(
                (
                    f"traffic[{i}].icao",
                    f"duplicate ICAO address 0x{aircraft.icao:06X} (also traffic[{first}])",
                )
            )
        seen.setdefault(aircraft.icao, i)
        if aircraft.icao == m.vehicle.icao:
            problems.append(
                (
                    f"traffic[{i}].icao",
                    f"the own aircraft's address 0x{aircraft.icao:06X} (vehicle.icao): the RTA "
                    "ignores its reports",
                )
            )
    steps = 1.0 / (m.sim.telemetry_hz * m.sim.dt_s)
    if steps < 1.0 - 1e-9 or abs(steps - round(steps)) > 1e-6:
        problems.append(
            (
                "sim.telemetry_hz",
                f"expected a rate whose period is a whole number of sim.dt_s = {m.sim.dt_s} s, "
                f"found {m.sim.telemetry_hz} Hz",
            )
        )
    largest_weight = max(m.rta.weights)
    if not m.rta.slack_weight >= MIN_SLACK_TO_WEIGHT * largest_weight:
        problems.append(
            (
                "rta.slack_weight",
                f"expected at least {MIN_SLACK_TO_WEIGHT:g} times the largest of rta.weights "
                f"({MIN_SLACK_TO_WEIGHT * largest_weight:g}): a smaller one lets the QP relax "
                f"barrier rows it could keep, found {m.rta.slack_weight:g}",
            )
        )
    ids = m.mavlink
    if ids.rta_component_id == ids.autopilot_component_id:
        problems.append(
            (
                "mavlink.rta_component_id",
                "expected a component id different from mavlink.autopilot_component_id, "
                f"found {ids.rta_component_id} for both",
            )
        )
    return problems


def advisories(m: Mission) -> list[str]:
    """What a valid mission may not mean: it is flown as written, with a warning at start.

    - a traffic aircraft larger than ``rta.traffic_radius_m``: the RTA assumes that size
      for every ADS-B report, so it keeps less than ``rta.margin_m`` from this one (an
      audit set the assumed radius to 0: the filter kept exactly the 15 m of its own
      radius and margin from a 15 m intruder, a collision by the autopilot's truth);
    - the aircraft starting inside an obstacle or a traffic aircraft (centre distance
      below the two radii): the flight begins in a collision.
    """
    notes = []
    assumed = m.rta.traffic_radius_m
    for i, aircraft in enumerate(m.traffic):
        if aircraft.radius_m > assumed:
            notes.append(
                f"traffic[{i}] (ICAO {aircraft.icao:06X}) has radius_m {aircraft.radius_m:g}, "
                f"more than rta.traffic_radius_m {assumed:g} that the RTA assumes for every "
                f"ADS-B aircraft: it keeps {aircraft.radius_m - assumed:g} m less than "
                "rta.margin_m from this one"
            )
    start = m.vehicle.initial.position_ned_m
    own = m.vehicle.radius_m
    for i, ob in enumerate(m.obstacles):
        if ob.surface_distance_m(start) < own:
            notes.append(
                f"the aircraft starts inside obstacles[{i}]: the flight begins in a collision"
            )
    for i, aircraft in enumerate(m.traffic):
        if math.dist(start, aircraft.position_ned_m) < aircraft.radius_m + own:
            notes.append(
                f"the aircraft starts inside traffic[{i}] (ICAO {aircraft.icao:06X}): the "
                "flight begins in a collision"
            )
    return notes


#: Only to find when a straight track is lowest; the altitudes themselves are exact.
_MEAN_EARTH_RADIUS_M = 6_371_000.0


def _traffic_altitudes_m(m: Mission, aircraft: TrafficAircraft) -> tuple[float, float, float]:
    """Geodetic altitudes (m) of ``aircraft`` at t = 0, at the end, and the lowest between.

    A straight line in the NED tangent plane rises above the Earth as it goes out:
    altitude ~ origin.alt_m - down + horizontal distance^2 / (2 R). That is convex in
    time, so the highest point is at an end, and the lowest at an end or where its
    derivative is 0; each is converted exactly, as the RTA converts the report.
    """
    origin = m.origin.geodetic()
    p0 = np.asarray(aircraft.position_ned_m, dtype=float)
    v = np.asarray(aircraft.velocity_ned_mps, dtype=float)
    duration = m.sim.duration_s
    horizontal_sq = float(v[0] ** 2 + v[1] ** 2)
    lowest_t = 0.0
    if horizontal_sq > 0.0:
        lowest_t = (
            _MEAN_EARTH_RADIUS_M * v[2] - float(p0[0] * v[0] + p0[1] * v[1])
        ) / horizontal_sq
        lowest_t = min(max(lowest_t, 0.0), duration)

    def altitude(t_s: float) -> float:
        return origin.to_geodetic(p0 + t_s * v)[2]

    start, end = altitude(0.0), altitude(duration)
    return start, end, min(start, end, altitude(lowest_t))


def _traffic_problems(m: Mission) -> list[tuple[str, str]]:
    """Traffic whose ADS-B reports the RTA would refuse as implausible, over the flight.

    Speeds must be within what a report may say, and so must the altitude above mean
    sea level for the whole flight (:func:`_traffic_altitudes_m`).
    """
    problems: list[tuple[str, str]] = []
    low, high = ADSB_ALTITUDE_RANGE_M
    for i, aircraft in enumerate(m.traffic):
        vn, ve, vd = aircraft.velocity_ned_mps
        ground_speed = math.hypot(vn, ve)
        if ground_speed > ADSB_MAX_HORIZONTAL_MPS or abs(vd) > ADSB_MAX_VERTICAL_MPS:
            problems.append(
                (
                    f"traffic[{i}].velocity_ned_mps",
                    f"expected a ground speed up to {ADSB_MAX_HORIZONTAL_MPS:g} m/s and a "
                    f"vertical speed up to {ADSB_MAX_VERTICAL_MPS:g} m/s (an ADS-B report "
                    f"beyond them is refused by the RTA), found {ground_speed:g} and {abs(vd):g}",
                )
            )
            continue  # where it would go is meaningless (and may not be a finite number)
        start, end, lowest = _traffic_altitudes_m(m, aircraft)
        if not (low <= lowest and max(start, end) <= high):
            problems.append(
                (
                    f"traffic[{i}].position_ned_m",
                    f"expected an altitude within [{low:g}, {high:g}] m above mean sea level "
                    f"for the whole flight (an ADS-B report beyond it is refused by the RTA), "
                    f"found {start:.6g} m at t = 0, {end:.6g} m at the end and {lowest:.6g} m "
                    "at the lowest",
                )
            )
    return problems


_BOUND_WORDS = {
    "greater_than": ">",
    "greater_than_equal": ">=",
    "less_than": "<",
    "less_than_equal": "<=",
}


class _ShortRepr(reprlib.Repr):
    """``repr`` with a few items per level and two levels, mappings in the file's order."""

    def __init__(self) -> None:
        super().__init__()  # Python 3.11 takes no limits as arguments
        self.maxlevel = 2
        self.maxlist = self.maxtuple = self.maxdict = 4
        self.maxstring = self.maxother = 60

    def repr_dict(self, x: dict, level: int) -> str:
        if not x:
            return "{}"
        if level <= 0:
            return "{...}"
        items = [
            f"{self.repr1(k, level - 1)}: {self.repr1(v, level - 1)}"
            for k, v in list(x.items())[: self.maxdict]
        ]
        return "{" + ", ".join(items + (["..."] if len(x) > self.maxdict else [])) + "}"


_SHOWN = _ShortRepr()


def _shown(value: Any) -> str:
    """``repr`` of a bad value, cut short: a YAML alias can nest millions of items."""
    return _SHOWN.repr(value)


def _describe(error: dict) -> str:
    """One line for one pydantic error: key path, what was expected, what was found."""
    loc = tuple(error["loc"])
    kind = error["type"]
    path, annotation = _walk(loc)
    found = error.get("input")
    if kind == "invalid_key":
        parent, _ = _walk(loc[:-1])
        return f"{parent}: expected text keys, found the key {_shown(found)}"
    if kind == "extra_forbidden":
        _, parent = _walk(loc[:-1])
        valid = _keys_of(parent)
        key = str(loc[-1])
        hint = difflib.get_close_matches(key, valid, n=1)
        text = f"unknown key {key!r}"
        if hint:
            text += f" (did you mean {hint[0]!r}?)"
        return f"{path}: {text}; valid keys here: {', '.join(valid)}"
    if kind == "missing":
        if loc and isinstance(loc[-1], int):
            return f"{path}: item is missing (too few values in this list)"
        return f"{path}: required key is missing"
    ctx = error.get("ctx") or {}
    if kind in _BOUND_WORDS:
        bound = next(iter(ctx.values()), "?")
        return f"{path}: expected a value {_BOUND_WORDS[kind]} {bound}, found {_shown(found)}"
    if kind in ("too_short", "too_long"):
        bound = ctx.get("min_length", ctx.get("max_length"))
        word = "at least" if kind == "too_short" else "at most"
        return f"{path}: expected {word} {bound} items, found {ctx.get('actual_length')}"
    if kind == "union_tag_invalid":
        return f"{path}.kind: expected one of {ctx['expected_tags']}, found {ctx['tag']!r}"
    if kind == "union_tag_not_found":
        return f"{path}.kind: required key is missing (it selects the kind of object)"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        keys = _keys_of(annotation)
        expected = "a mapping of keys" + (f" ({', '.join(keys)})" if keys else "")
        return f"{path}: expected {expected}; found {_shown(found)}"
    if kind in ("list_type", "tuple_type"):
        args = typing.get_args(annotation)
        fixed = typing.get_origin(annotation) is tuple and Ellipsis not in args
        size = f" of {len(args)} values" if fixed else ""
        return f"{path}: expected a list{size}; found {_shown(found)}"
    if kind in ("bool_type", "bool_parsing"):
        return f"{path}: expected true or false; found {_shown(found)}"
    if kind in ("string_too_short", "string_too_long"):
        bound = ctx.get("min_length", ctx.get("max_length"))
        word = "at least" if kind == "string_too_short" else "at most"
        plural = "" if bound == 1 else "s"
        return f"{path}: expected text of {word} {bound} character{plural}, found {_shown(found)}"
    if kind == "string_pattern_mismatch":
        return f"{path}: expected text matching {ctx.get('pattern')!r}, found {_shown(found)}"
    message = error["msg"].removeprefix("Value error, ")
    if kind == "value_error":
        return f"{path}: {message}"
    message = message.replace("Input should be", "expected", 1)
    return f"{path}: {message}; found {_shown(found)}"


def _walk(loc: tuple) -> tuple[str, Any]:
    """Render a pydantic location as ``a.b[2].c`` and find the schema type it points at.

    Pydantic puts the tag of a discriminated union (``'sphere'``) into the location;
    it is not a key of the file, so it is dropped from the path.
    """
    annotation: Any = Mission
    text = ""
    for part in loc:
        annotation = _unwrap(annotation)
        if _is_union(annotation):
            members = [_unwrap(a) for a in typing.get_args(annotation)]
            tagged = [m for m in members if isinstance(m, type) and _tag(m) == part]
            if tagged:
                annotation = tagged[0]
                continue
        if isinstance(part, int):
            text += f"[{part}]"
            args = typing.get_args(annotation)
            annotation = args[0] if typing.get_origin(annotation) is list and args else Any
        else:
            text += f".{part}" if text else str(part)
            annotation = _field_annotation(annotation, str(part))
    return text or "<top level>", _unwrap(annotation)


def _keys_of(annotation: Any) -> list[str]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [f.alias or name for name, f in annotation.model_fields.items()]
    return []


def _field_annotation(model: Any, key: str) -> Any:
    model = _unwrap(model)
    if isinstance(model, type) and issubclass(model, BaseModel):
        for name, info in model.model_fields.items():
            if key in (name, info.alias):
                return info.annotation
    return Any


def _unwrap(annotation: Any) -> Any:
    while typing.get_origin(annotation) is Annotated:
        annotation = typing.get_args(annotation)[0]
    return annotation


def _is_union(annotation: Any) -> bool:
    return typing.get_origin(annotation) in (Union, types.UnionType)


def _tag(model: type) -> Any:
    field = model.model_fields.get("kind")
    if field is None:
        return None
    args = typing.get_args(field.annotation)
    return args[0] if args else None
