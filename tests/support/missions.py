"""Missions generated for the reliability tests: long flights with many encounters and tracks.

Both start from the seed's own aircraft (``configs/seed-crossing-170.yaml``: east-bound
at 170 m/s, 999 m up, 100 m collision radius) on a straight path long enough for the
whole flight.

- :func:`fuzz_mission`: intruders from the south crossing the path every
  ``every_s`` seconds, so encounters keep happening while the fuzzer runs.
- :func:`soak_mission`: ``tracks`` ADS-B aircraft of which a few are real intruders
  (crossing from the south or north, oncoming) spread over the flight, and the rest
  fly parallel to the path 20-80 km to either side: always far away, always
  reported. ``rta.max_tracks`` below the number of tracks keeps the table at its bound.
- :func:`formation_inside_mission`: the UAV with a wingman inside its collision sphere.
- :func:`tower_slalom_mission`: two towers 250 m apart, one just north of the path and
  the next just south, so they ask for opposite turns.
- :func:`side_by_side_mission`: intruders abreast met head-on with no gap between them,
  optionally just below the ceiling.
"""

import random
from pathlib import Path

from fixedwing.mission import (
    CylinderObstacle,
    Mission,
    SphereObstacle,
    TrafficAircraft,
    load_mission,
    parse_mission,
)

__all__ = [
    "SEED_CROSSING",
    "formation_inside_mission",
    "fuzz_mission",
    "side_by_side_mission",
    "soak_mission",
    "tower_slalom_mission",
    "wall_sphere_mission",
]

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SEED_CROSSING = CONFIGS / "seed-crossing-170.yaml"
_SPEED_MPS = 170.0
_ALTITUDE_D_M = -999.0


def _long_flight(base: Mission, name: str, duration_s: float) -> dict:
    data = base.model_dump(mode="json", by_alias=True)
    data["name"] = name
    data["sim"]["duration_s"] = duration_s
    end_e = _SPEED_MPS * (duration_s + 60.0)
    data["mission"]["waypoints_ned_m"] = [[0, 0, _ALTITUDE_D_M], [0, end_e, _ALTITUDE_D_M]]
    data["traffic"] = []
    data["obstacles"] = []
    return data


def _crossing(icao: int, t_s: float, from_north: bool = False) -> dict:
    """An intruder that crosses the path where the nominal aircraft is at ``t_s``."""
    vn = -130.0 if from_north else 130.0
    return {
        "icao": icao,
        "callsign": f"X{icao & 0xFFFF:04X}",
        "position_ned_m": [-vn * t_s, 0.0, _ALTITUDE_D_M - 1.0],
        "velocity_ned_mps": [vn, _SPEED_MPS, 0.0],
        "radius_m": 60.0,
    }


def _oncoming(icao: int, t_s: float) -> dict:
    """An intruder flying west along the path, meeting the nominal aircraft at ``t_s``."""
    return {
        "icao": icao,
        "callsign": f"O{icao & 0xFFFF:04X}",
        "position_ned_m": [0.0, (_SPEED_MPS + 100.0) * t_s, _ALTITUDE_D_M - 1.0],
        "velocity_ned_mps": [0.0, -100.0, 0.0],
        "radius_m": 60.0,
    }


def fuzz_mission(
    duration_s: float = 400.0, every_s: float = 25.0, first_s: float = 20.0
) -> Mission:
    """The seed's aircraft with a crossing intruder every ``every_s`` seconds."""
    base = load_mission(SEED_CROSSING)
    data = _long_flight(base, "fuzz-crossings", duration_s)
    times = [first_s + k * every_s for k in range(int((duration_s - first_s) // every_s) + 1)]
    data["traffic"] = [
        _crossing(0xA20000 + k, t, from_north=bool(k % 2)) for k, t in enumerate(times)
    ]
    return parse_mission(data, source="<fuzz mission>")


def soak_mission(
    duration_s: float = 1800.0,
    tracks: int = 500,
    intruders: int = 6,
    max_tracks: int = 256,
    adsb_hz: float = 1.0,
    seed: int = 5,
) -> Mission:
    """``tracks`` ADS-B aircraft, ``intruders`` of them real, over ``duration_s``.

    ADS-B at ``adsb_hz`` per aircraft (1 Hz, a common receiver rate: the mock
    autopilot's cost grows with traffic reports, see docs/reliability.md).
    """
    rng = random.Random(seed)
    base = load_mission(SEED_CROSSING)
    data = _long_flight(base, f"soak-{tracks}-tracks", duration_s)
    data["rta"]["max_tracks"] = max_tracks
    data["sim"]["adsb_hz"] = adsb_hz
    traffic = []
    spacing = duration_s / intruders
    for k in range(intruders):
        t = spacing * (k + 0.5)
        if k % 3 == 2:
            traffic.append(_oncoming(0xB00000 + k, t))
        else:
            traffic.append(_crossing(0xB00000 + k, t, from_north=bool(k % 2)))
    path_length_m = _SPEED_MPS * duration_s
    for k in range(tracks - intruders):
        side = rng.choice((-1.0, 1.0))
        traffic.append(
            {
                "icao": 0xC00000 + k,
                "callsign": f"F{k:04d}",
                "position_ned_m": [
                    side * rng.uniform(20_000.0, 80_000.0),
                    rng.uniform(-50_000.0, path_length_m),
                    rng.uniform(-6000.0, -500.0),
                ],
                "velocity_ned_mps": [0.0, rng.uniform(60.0, 250.0), 0.0],
                "radius_m": 30.0,
            }
        )
    data["traffic"] = traffic
    return parse_mission(data, source="<soak mission>")


def formation_inside_mission(abeam_m: float = 10.0, duration_s: float = 20.0) -> Mission:
    """``uav-static-25`` without its sphere, and a wingman ``abeam_m`` north, same velocity.

    The wingman starts inside the filter's collision sphere (15 + 1.5 + 13.5 = 30 m) and
    holds the range: only a barrier that asks to open the range moves the aircraft away.
    """
    base = load_mission(CONFIGS / "uav-static-25.yaml")
    wingman = TrafficAircraft(
        icao=0xC20002,
        callsign="WINGMAN",
        position_ned_m=(abeam_m, 0.0, -150.0),
        velocity_ned_mps=(0.0, 25.0, 0.0),
        radius_m=15.0,
    )
    return base.model_copy(
        update={
            "name": "formation-inside",
            "obstacles": [],
            "traffic": [wingman],
            "sim": base.sim.model_copy(update={"duration_s": duration_s}),
        }
    )


def tower_slalom_mission(offset_m: float = 5.0, duration_s: float = 45.0) -> Mission:
    """``uav-tower-25`` with two towers instead of one: ``offset_m`` north of the path at
    500 m east, ``offset_m`` south at 750 m east (above the ceiling: passed sideways only).

    Each is closest to the path on its own side, so their cones ask for opposite turns
    while both are in reach.
    """
    base = load_mission(CONFIGS / "uav-tower-25.yaml")
    towers = [
        CylinderObstacle(kind="cylinder", center_ne_m=(north, east), radius_m=10.0, top_m=500.0)
        for north, east in ((offset_m, 500.0), (-offset_m, 750.0))
    ]
    return base.model_copy(
        update={
            "name": "tower-slalom",
            "obstacles": towers,
            "sim": base.sim.model_copy(update={"duration_s": duration_s}),
        }
    )


def side_by_side_mission(
    count: int = 2, spacing_m: float = 35.0, altitude_m: float = 390.0, below_m: float = 1.0
) -> Mission:
    """``uav-oncoming-25`` with ``count`` intruders abreast instead of one.

    The aircraft flies east at ``altitude_m`` (the ceiling is 400 m); the intruders come
    head-on at 20 m/s from 990 m ahead, ``spacing_m`` apart and centred on the path,
    ``below_m`` lower. At 35 m their 30 m collision spheres overlap: there is no gap to fly
    through, and each one's nearest way out of its cone points at its neighbour.
    """
    base = load_mission(CONFIGS / "uav-oncoming-25.yaml")
    down = -altitude_m
    intruders = [
        TrafficAircraft(
            icao=0xC30001 + i,
            callsign=f"ABREAST{i}",
            position_ned_m=((i - (count - 1) / 2) * spacing_m, 990.0, down + below_m),
            velocity_ned_mps=(0.0, -20.0, 0.0),
            radius_m=15.0,
        )
        for i in range(count)
    ]
    initial = base.vehicle.initial.model_copy(update={"position_ned_m": (0.0, 0.0, down)})
    plan = base.mission.model_copy(update={"waypoints_ned_m": [(0, 0, down), (0, 5000, down)]})
    return base.model_copy(
        update={
            "name": f"abreast-{count}",
            "traffic": intruders,
            "mission": plan,
            "vehicle": base.vehicle.model_copy(update={"initial": initial}),
        }
    )


def wall_sphere_mission(duration_s: float = 90.0) -> Mission:
    """``uav-tower-25`` with a 500 m sphere on its path instead of the tower, 1.2 km east.

    The sphere reaches from below the floor to above the ceiling: the aircraft cannot
    climb over it within its envelope and must turn.
    """
    base = load_mission(CONFIGS / "uav-tower-25.yaml")
    down = base.vehicle.initial.position_ned_m[2]
    sphere = SphereObstacle(kind="sphere", center_ned_m=(0.0, 1200.0, down), radius_m=500.0)
    return base.model_copy(
        update={
            "name": "wall-sphere",
            "obstacles": [sphere],
            "sim": base.sim.model_copy(update={"duration_s": duration_s}),
        }
    )
