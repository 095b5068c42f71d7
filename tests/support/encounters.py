"""Random encounters for the small UAV: seeded, each one a collision course without a filter.

Every encounter starts from ``configs/uav-multi-25.yaml``: its vehicle, limits, ``rta``
and ``sim`` sections, and its east-bound straight path at 200 m. What changes is the
traffic and the map:

- 1 to 4 intruders at 10-40 m/s with radii of 5-20 m. Each one is placed so that,
  flying straight at constant speed, it passes within 0.6 of the collision radius
  (intruder plus own radius) of where the own aircraft will be 8-25 s after the start.
  The geometries are head-on (within 20 deg), crossing from either side at 30-150 deg,
  a slower aircraft ahead, a faster one from behind, and climbing or descending
  through the own altitude.
- In 30 % of them, a sphere or a tower (vertical cylinder) of radius 10-40 m stands on
  the path, at where the aircraft will be 8-25 s after the start. A tower's top is
  10 m or more above the own altitude, up to 330 m: it can be flown over within the
  ceiling (400 m).

The ``stress`` variant has 4 intruders converging within 8-12 s, head-on ones at
30-40 m/s, and always an obstacle.

Guarantees, so that a failure means the filter failed: every object stays between
45 and 385 m up (inside the envelope's floor and ceiling), and at the start every
intruder is at least 60 m outside its collision radius. That an encounter can be avoided
within the vehicle's limits is not guaranteed by construction: in the design notes' sweep
every one collided without a filter and was avoided by ``c3bf-backstep`` and ``molnar``.
"""

import math
from pathlib import Path

import numpy as np

from fixedwing.mission import Mission, load_mission, parse_mission

__all__ = ["TEMPLATE", "GEOMETRIES", "random_encounter"]

TEMPLATE = Path(__file__).resolve().parents[2] / "configs" / "uav-multi-25.yaml"
GEOMETRIES = ("head-on", "crossing", "overtake-slow", "overtaken-fast", "vertical")
_CALLSIGN = dict(zip(GEOMETRIES, ("HEAD", "CROSS", "SLOW", "FAST", "VERT"), strict=True))
_ALTITUDE_BAND_M = (45.0, 385.0)
_START_CLEARANCE_M = 60.0
_MISS_FRACTION = 0.6


def random_encounter(seed: int, stress: bool = False, template: Path = TEMPLATE) -> Mission:
    """The encounter of ``seed`` (deterministic), named ``enc-<seed>`` or ``stress-<seed>``."""
    rng = np.random.default_rng([seed, int(stress)])
    base = load_mission(template)
    data = base.model_dump(mode="json", by_alias=True)
    duration_s = round(float(rng.uniform(40.0, 60.0)), 1)
    start = np.array(base.vehicle.initial.position_ned_m, dtype=float)
    yaw = math.radians(base.vehicle.initial.yaw_deg)
    velocity = base.mission.speed_mps * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    own_radius = base.vehicle.radius_m

    def own_at(t_s: float) -> np.ndarray:
        return start + t_s * velocity

    count = 4 if stress else int(rng.integers(1, 5))
    data["traffic"] = [
        _intruder(rng, i, seed, own_at, yaw, own_radius, duration_s, stress) for i in range(count)
    ]
    data["obstacles"] = []
    if stress or rng.random() < 0.3:
        data["obstacles"] = [_obstacle(rng, own_at)]
    data["name"] = f"{'stress' if stress else 'enc'}-{seed}"
    data["sim"]["duration_s"] = duration_s
    return parse_mission(data, source=f"<{data['name']}>")


def _intruder(rng, index, seed, own_at, yaw, own_radius, duration_s, stress) -> dict:
    """One intruder on a collision course (see the module docstring); redrawn until valid."""
    for _ in range(200):
        geometry = GEOMETRIES[rng.integers(len(GEOMETRIES))]
        radius = float(rng.uniform(5.0, 20.0))
        meet_s = float(rng.uniform(8.0, 12.0) if stress else rng.uniform(8.0, 25.0))
        climb = 0.0
        if geometry == "head-on":
            bearing = math.pi + math.radians(rng.uniform(-20.0, 20.0))
            speed = rng.uniform(30.0, 40.0) if stress else rng.uniform(10.0, 40.0)
        elif geometry == "crossing":
            bearing = math.radians(rng.uniform(30.0, 150.0)) * rng.choice([-1.0, 1.0])
            speed = rng.uniform(10.0, 40.0)
        elif geometry == "overtake-slow":
            bearing = math.radians(rng.uniform(-10.0, 10.0))
            speed = rng.uniform(10.0, 18.0)
        elif geometry == "overtaken-fast":
            bearing = math.radians(rng.uniform(-10.0, 10.0))
            speed = rng.uniform(31.0, 40.0)
        else:  # vertical: any bearing, climbing or descending through the own altitude
            bearing = math.radians(rng.uniform(-180.0, 180.0))
            speed = rng.uniform(10.0, 40.0)
            climb = rng.uniform(2.0, min(10.0, 0.5 * speed)) * rng.choice([-1.0, 1.0])
        level = math.sqrt(max(speed**2 - climb**2, 0.0))
        v = np.array([level * math.cos(yaw + bearing), level * math.sin(yaw + bearing), -climb])
        miss = rng.normal(size=3)
        miss *= rng.uniform(0.0, _MISS_FRACTION) * (radius + own_radius) / np.linalg.norm(miss)
        p0 = own_at(meet_s) + miss - v * meet_s
        heights = (-p0[2], -(p0[2] + v[2] * duration_s))
        if not _ALTITUDE_BAND_M[0] <= min(heights) <= max(heights) <= _ALTITUDE_BAND_M[1]:
            continue
        if np.linalg.norm(p0 - own_at(0.0)) < radius + own_radius + _START_CLEARANCE_M:
            continue
        return {
            "icao": 0xC00000 + (seed * 8 + index) % 0x3FFFFF,
            "callsign": f"{_CALLSIGN[geometry]}{index}",
            "position_ned_m": [round(float(x), 2) for x in p0],
            "velocity_ned_mps": [round(float(x), 3) for x in v],
            "radius_m": round(radius, 2),
        }
    raise RuntimeError(f"seed {seed}: no valid intruder in 200 draws")


def _obstacle(rng, own_at) -> dict:
    """A sphere or an over-flyable tower on the path (see the module docstring)."""
    on_path = own_at(float(rng.uniform(8.0, 25.0)))
    radius = float(rng.uniform(10.0, 40.0))
    if rng.random() < 0.5:
        offset = rng.normal(size=3)
        offset *= rng.uniform(0.0, 0.5) * radius / np.linalg.norm(offset)
        return {
            "kind": "sphere",
            "center_ned_m": [round(float(x), 2) for x in on_path + offset],
            "radius_m": round(radius, 2),
        }
    offset = rng.normal(size=2)
    offset *= rng.uniform(0.0, 0.5) * radius / np.linalg.norm(offset)
    return {
        "kind": "cylinder",
        "center_ne_m": [
            round(float(on_path[0] + offset[0]), 2),
            round(float(on_path[1] + offset[1]), 2),
        ],
        "radius_m": round(radius, 2),
        "top_m": round(float(rng.uniform(-on_path[2] + 10.0, 330.0)), 1),
    }
