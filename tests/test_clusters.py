"""Threats with no gap between them, seen as one by the safe reference (``rta.filter.clusters``)."""

import numpy as np
import pytest

from rta.barriers.base import AircraftKinematics
from rta.barriers.relative import ObjectSet, ObjectState
from rta.filter.clusters import STICKY_REACH, TurnPerformance, merge_threats

# own aircraft at 300 m, east-bound at 25 m/s, wings level
AIRCRAFT = AircraftKinematics.from_state(np.array([0.0, 0.0, -300.0, 0.0, 0.0, np.pi / 2, 25.0]))
HORIZON_S = 30.0
RADIUS_M = 30.0
HEAD_ON_MPS = (0.0, -20.0, 0.0)
#: 45 deg bank limit, 60 deg/s roll rate (the small UAV of configs/uav-*-25.yaml)
TURN = TurnPerformance(np.radians(45.0), np.radians(60.0))


def _objects(*specs) -> ObjectSet:
    """Objects from ``(name, position, velocity[, radius[, kind, top]])`` tuples."""
    states = []
    for spec in specs:
        name, position, velocity, *rest = spec
        radius = rest[0] if rest else RADIUS_M
        kind, top = (rest[1], rest[2]) if len(rest) > 1 else ("sphere", float("inf"))
        states.append(
            ObjectState(
                name, np.array(position, float), np.array(velocity, float), radius, kind, top
            )
        )
    return ObjectSet.of(states)


def _pair(lateral_m: float, second_velocity=HEAD_ON_MPS, abeam_m: float = 0.0) -> ObjectSet:
    """Two intruders 900 m ahead, ``lateral_m`` either side of a line ``abeam_m`` north."""
    return _objects(
        ("a", (abeam_m + lateral_m, 900.0, -300.0), HEAD_ON_MPS),
        ("b", (abeam_m - lateral_m, 900.0, -300.0), second_velocity),
    )


def _miss(objects: ObjectSet) -> np.ndarray:
    """Each object's position relative to the aircraft at its closest approach (m)."""
    p = objects.position_ned_m - AIRCRAFT.position_ned_m
    v = objects.velocity_ned_mps - AIRCRAFT.velocity_ned_mps
    tau = np.clip(-(p * v).sum(axis=1) / (v * v).sum(axis=1), 0.0, HORIZON_S)
    return p + v * tau[:, None]


def test_a_pair_straddling_the_path_with_no_gap_becomes_one_sphere_holding_both():
    merge = merge_threats(AIRCRAFT, _pair(17.5), HORIZON_S, TURN)
    merged = merge.objects
    assert merged is not None and merged.names == ("a+b",)
    assert merged.radius_m[0] == pytest.approx(17.5 + RADIUS_M)
    np.testing.assert_allclose(_miss(merged), [[0.0, 0.0, 0.0]], atol=1e-9)
    np.testing.assert_allclose(merged.velocity_ned_mps, [HEAD_ON_MPS])
    assert merge.groups == (frozenset({"a", "b"}),)


def test_a_pair_with_a_gap_the_aircraft_can_use_stays_two_objects():
    # the spheres' radii hold the aircraft's radius and margin: 61 m apart leaves a gap
    assert merge_threats(AIRCRAFT, _pair(30.5), HORIZON_S, TURN) == (None, ())


def test_a_formation_that_is_no_threat_is_not_merged():
    """A formation in trail 80 m abeam: merged by a first version into one sphere of the
    whole line, and the aircraft climbed 47 m for nothing (the re-audit)."""
    trail = _objects(*((f"t{i}", (80.0, 600.0 + 55.0 * i, -300.0), HEAD_ON_MPS) for i in range(8)))
    assert merge_threats(AIRCRAFT, trail, HORIZON_S, TURN).objects is None


def test_intruders_abreast_at_different_speeds_are_merged_where_they_meet_the_aircraft():
    """They pass the aircraft 2.5 s apart, 68 m apart in space by then, but one on
    either side of it: the first version, which merged spheres that overlapped in space,
    left them apart, and the aircraft flew into one of them at the ceiling."""
    staggered = _pair(20.0, second_velocity=(0.0, -17.5, 0.0))
    merged = merge_threats(AIRCRAFT, staggered, HORIZON_S, TURN).objects
    assert merged is not None and merged.names == ("a+b",)


def test_a_tower_is_not_merged_with_the_traffic_beside_it():
    tower_and_intruder = _objects(
        ("tower", (20.0, 900.0, 0.0), (0.0, 0.0, 0.0), RADIUS_M, "cylinder", 500.0),
        ("b", (-10.0, 900.0, -300.0), HEAD_ON_MPS),
    )
    assert merge_threats(AIRCRAFT, tower_and_intruder, HORIZON_S, TURN).objects is None


def test_a_group_the_aircraft_is_already_inside_is_left_as_its_members():
    # a wingman 10 m abeam and an intruder beyond it, both flying with the aircraft
    around = _objects(
        ("wingman", (10.0, 0.0, -300.0), (0.0, 25.0, 0.0), 10.0),
        ("beyond", (40.0, 0.0, -300.0), (0.0, 25.0, 0.0)),
    )
    assert merge_threats(AIRCRAFT, around, HORIZON_S, TURN).objects is None


def test_a_group_takes_its_linked_neighbours_and_the_place_of_its_soonest_member():
    # a is the only threat; b and c join it through overlapping disks; d is alone
    objects = _objects(
        ("d", (400.0, 600.0, -300.0), HEAD_ON_MPS),
        ("a", (20.0, 900.0, -300.0), HEAD_ON_MPS),
        ("b", (70.0, 900.0, -300.0), HEAD_ON_MPS),
        ("c", (120.0, 900.0, -300.0), HEAD_ON_MPS),
    )
    merged = merge_threats(AIRCRAFT, objects, HORIZON_S, TURN).objects
    assert merged is not None and merged.names == ("d", "a+b+c")
    np.testing.assert_array_equal(merged.position_ned_m[0], objects.position_ned_m[0])
    assert merged.radius_m[1] == pytest.approx(50.0 + RADIUS_M)


def test_a_group_too_close_to_be_turned_around_is_not_merged_for_the_first_time():
    """A pair parting ahead, merged 4 s before the aircraft met it: the late turn around
    the group's 58 m sphere passed one at 1.7 m where its own rows had kept 13.4 m."""
    # 47.5 m to move: 0.75 s of roll-in and 3.1 s at 9.8 m/s^2 sideways, 3.9 s in all
    assert TURN.time_to_move_s(17.5 + RADIUS_M) == pytest.approx(0.75 + (95 / 9.81) ** 0.5)
    soon = _objects(
        ("a", (17.5, 160.0, -300.0), HEAD_ON_MPS), ("b", (-17.5, 160.0, -300.0), HEAD_ON_MPS)
    )  # 3.6 s away
    assert merge_threats(AIRCRAFT, soon, HORIZON_S, TURN).objects is None
    assert merge_threats(AIRCRAFT, soon, HORIZON_S, TURN, (frozenset({"a", "b"}),)).objects
    later = _objects(
        ("a", (17.5, 200.0, -300.0), HEAD_ON_MPS), ("b", (-17.5, 200.0, -300.0), HEAD_ON_MPS)
    )  # 4.4 s away
    assert merge_threats(AIRCRAFT, later, HORIZON_S, TURN).objects is not None


def test_a_pair_merged_at_the_last_step_stays_linked_up_to_the_sticky_reach():
    """Miss points move with the aircraft's own turn: a group that formed and parted at
    alternate steps made the roll rate bang-bang, and the aircraft collided."""
    near_threshold = _pair(31.0, abeam_m=10.0)  # 62 m apart, reach 60: a is a threat
    assert merge_threats(AIRCRAFT, near_threshold, HORIZON_S, TURN).objects is None
    before = (frozenset({"a", "b"}),)
    assert merge_threats(AIRCRAFT, near_threshold, HORIZON_S, TURN, before).objects is not None
    beyond = _pair(STICKY_REACH * RADIUS_M + 0.5, abeam_m=10.0)
    assert merge_threats(AIRCRAFT, beyond, HORIZON_S, TURN, before).objects is None


@pytest.mark.parametrize("seed", range(40))
def test_clearing_the_merged_disk_clears_every_member(seed):
    """A miss point on the merged sphere's disk is outside every member's disk.

    Members within 10 m of each other and 0.25 m/s of the same velocity: at most 35 m
    apart where they pass, less than any two radii of 20-40 m, all of them threats."""
    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, 6))
    specs = [
        (
            f"o{i}",
            np.array([0.0, 900.0, -300.0]) + rng.uniform(-5.0, 5.0, 3),
            np.array(HEAD_ON_MPS) + rng.uniform(-0.25, 0.25, 3),
            float(rng.uniform(20.0, 40.0)),
        )
        for i in range(count)
    ]
    objects = _objects(*specs)
    merged = merge_threats(AIRCRAFT, objects, HORIZON_S, TURN).objects
    assert merged is not None and len(merged) == 1, "all of them threats, no gap between"
    centre, radius = _miss(merged)[0], merged.radius_m[0]
    miss = _miss(objects)
    for angle in np.linspace(0.0, 2.0 * np.pi, 36):
        for normal in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])):
            point = centre + radius * (
                np.cos(angle) * normal + np.sin(angle) * np.cross(normal, [0, 1, 0])
            )
            assert (np.linalg.norm(miss - point, axis=1) >= objects.radius_m - 1e-9).all()


def test_one_object_or_none_is_nothing_to_merge():
    one = _objects(("a", (0.0, 900.0, -300.0), HEAD_ON_MPS))
    assert merge_threats(AIRCRAFT, one, HORIZON_S, TURN).objects is None
    assert merge_threats(AIRCRAFT, ObjectSet.of([]), HORIZON_S, TURN).objects is None
