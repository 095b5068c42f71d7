"""The benchmark's aircraft, mission and traffic: realistic, seeded, nearby count controlled.

Every measurement starts from ``configs/uav-multi-25.yaml`` (small fixed-wing UAV at
25 m/s, four intruders, 60 s, ``rta.horizon_s = 30``): the own aircraft flies east
at 200 m in a gentle climbing bank, and the traffic table holds ``nearby`` objects on
collision courses within the horizon (so the QP really is solved, not passed) plus
``total - nearby`` aircraft 20 to 80 km away that the look-ahead test must skip.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.machine import REPO
from fixedwing import dubins
from fixedwing.mission import Mission, load_mission
from rta.filter.nearby import TrafficSnapshot

__all__ = [
    "BASE_CONFIG",
    "STATE",
    "U_DES",
    "YAW_RATE_DES",
    "Traffic",
    "bench_mission",
    "make_traffic",
    "mild_threat",
    "snapshot",
]

BASE_CONFIG = REPO / "configs" / "uav-multi-25.yaml"

#: Own state ``[n, e, d, phi, theta, psi, V]``: 200 m up, east-bound, 3 deg bank, 1 deg climb.
STATE = np.array([0.0, 0.0, -200.0, math.radians(3.0), math.radians(1.0), math.pi / 2, 25.0])
#: Desired ``[A_T, P, Q]`` of a tracking controller near trim.
U_DES = np.array([0.2, 0.02, 0.01])
#: Nominal desired yaw rate: the coordinated turn of :data:`STATE`.
YAW_RATE_DES = dubins.coordinated_yaw_rate(STATE)

_FAR_RANGE_M = (20_000.0, 80_000.0)
_NEAR_RANGE_M = (250.0, 900.0)
_ICAO_BASE = 0xC00000


@dataclass(frozen=True)
class Traffic:
    """Traffic aircraft in NED, nearby ones first.

    Attributes
    ----------
    icao : numpy.ndarray, shape (N,), int
    position_ned_m, velocity_ned_mps : numpy.ndarray, shape (N, 3)
    nearby : int
        The first ``nearby`` rows are on collision courses within the horizon.
    """

    icao: np.ndarray
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    nearby: int


def bench_mission(
    filter_name: str = "c3bf",
    max_barriers: int | None = None,
    max_tracks: int | None = None,
    duration_s: float | None = None,
    config: Path = BASE_CONFIG,
) -> Mission:
    """The base mission with the filter, the table limits and the duration replaced."""
    mission = load_mission(config).with_filter(filter_name)
    rta = {}
    if max_barriers is not None:
        rta["max_barriers"] = max_barriers
    if max_tracks is not None:
        rta["max_tracks"] = max_tracks
    update: dict = {}
    if rta:
        update["rta"] = mission.rta.model_copy(update=rta)
    if duration_s is not None:
        update["sim"] = mission.sim.model_copy(update={"duration_s": float(duration_s)})
    return mission.model_copy(update=update) if update else mission


def make_traffic(total: int, nearby: int, seed: int = 0, state: np.ndarray = STATE) -> Traffic:
    """``total`` aircraft of which the first ``nearby`` head for the own aircraft.

    Intruder 0 is the crossing intruder of :func:`mild_threat` (its row binds but can
    be met inside the input box); intruder 1 is head-on 400 m ahead (more than the
    naive cone can fix in time: the QP is relaxed); the others come from within 70 deg
    of the nose, 250 to 900 m away, aimed at where the own aircraft will be in 10 to
    20 s. The far ones are 20 to 80 km away at 10 to 40 m/s: outside any 30 s horizon.
    """
    if not 0 <= nearby <= total:
        raise ValueError(f"need 0 <= nearby <= total, got nearby={nearby}, total={total}")
    rng = np.random.default_rng(seed)
    own = state[0:3]
    own_velocity = dubins.velocity_ned(state)
    heading = math.atan2(own_velocity[1], own_velocity[0])
    positions = np.zeros((total, 3))
    velocities = np.zeros((total, 3))
    for i in range(nearby):
        if i == 0:
            positions[i], velocities[i] = mild_threat(state)
            continue
        if i == 1:
            bearing, distance, lead_s = heading, 400.0, 8.0
        else:
            bearing = heading + rng.uniform(-1.2, 1.2)
            distance = rng.uniform(*_NEAR_RANGE_M)
            lead_s = rng.uniform(10.0, 20.0)
        p = own + np.array(
            [distance * math.cos(bearing), distance * math.sin(bearing), rng.uniform(-3.0, 3.0)]
        )
        target = own + lead_s * own_velocity
        positions[i] = p
        velocities[i] = (target - p) / lead_s
    for i in range(nearby, total):
        bearing = rng.uniform(-math.pi, math.pi)
        distance = rng.uniform(*_FAR_RANGE_M)
        positions[i] = own + np.array(
            [distance * math.cos(bearing), distance * math.sin(bearing), rng.uniform(-300, 300)]
        )
        course = rng.uniform(-math.pi, math.pi)
        speed = rng.uniform(10.0, 40.0)
        velocities[i] = [speed * math.cos(course), speed * math.sin(course), 0.0]
    icao = _ICAO_BASE + np.arange(total, dtype=np.int64)
    return Traffic(icao, positions, velocities, nearby)


def snapshot(total: int, nearby: int, seed: int = 0) -> TrafficSnapshot:
    """A :class:`TrafficSnapshot` of :func:`make_traffic`, rows shuffled."""
    traffic = make_traffic(total, nearby, seed)
    order = np.random.default_rng(seed + 1).permutation(total)
    return TrafficSnapshot(
        traffic.icao[order], traffic.position_ned_m[order], traffic.velocity_ned_mps[order]
    )


def mild_threat(state: np.ndarray = STATE) -> tuple[np.ndarray, np.ndarray]:
    """One crossing intruder whose cone row is violated but fixable inside the input box.

    It starts 600 m south and 180 m east of the own aircraft and is aimed 100 m north
    of where the own aircraft will be in 30 s. The seed paper's closed form then needs
    no bound, so it can be compared with the QP solvers. Returns
    ``(position_ned_m, velocity_ned_mps)``.
    """
    own = state[0:3]
    lead_s = 30.0
    # 250 m until the cone's regularisation stopped widening it at range (2026-12-18)
    target = own + lead_s * dubins.velocity_ned(state) + np.array([100.0, 0.0, 0.0])
    position = own + np.array([-600.0, 180.0, 0.0])
    return position, (target - position) / lead_s
