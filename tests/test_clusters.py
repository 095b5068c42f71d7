"""Overlapping spheres seen as one by the safe kinematic reference (``rta.filter.clusters``)."""

import numpy as np
import pytest

from rta.barriers.base import AircraftKinematics
from rta.barriers.relative import ObjectSet, ObjectState
from rta.filter.clusters import merge_overlapping

# own aircraft at 300 m, east-bound at 25 m/s, wings level
AIRCRAFT = AircraftKinematics.from_state(np.array([0.0, 0.0, -300.0, 0.0, 0.0, np.pi / 2, 25.0]))
HORIZON_S = 30.0
RADIUS_M = 30.0
HEAD_ON_MPS = (0.0, -20.0, 0.0)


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


def _pair(lateral_m: float, second_velocity=HEAD_ON_MPS) -> ObjectSet:
    """Two intruders 900 m ahead, ``lateral_m`` north and south of the path."""
    return _objects(
        ("a", (lateral_m, 900.0, -300.0), HEAD_ON_MPS),
        ("b", (-lateral_m, 900.0, -300.0), second_velocity),
    )


def test_a_pair_with_no_gap_between_them_becomes_one_sphere_holding_both():
    merged = merge_overlapping(AIRCRAFT, _pair(17.5), HORIZON_S)
    assert merged is not None and merged.names == ("a+b",)
    np.testing.assert_allclose(merged.position_ned_m, [[0.0, 900.0, -300.0]])
    np.testing.assert_allclose(merged.velocity_ned_mps, [HEAD_ON_MPS])
    assert merged.radius_m[0] == pytest.approx(17.5 + RADIUS_M)
    assert not merged.cylinder[0]


def test_a_pair_with_a_gap_the_aircraft_can_use_stays_two_objects():
    # the spheres' radii hold the aircraft's radius and margin: 61 m apart leaves a gap
    assert merge_overlapping(AIRCRAFT, _pair(30.5), HORIZON_S) is None


def test_a_pair_that_parts_before_the_aircraft_passes_stays_two_objects():
    # overlapping now, but the second one turns away at 5 m/s south: 45 s to pass
    parting = _pair(17.5, second_velocity=(-5.0, -20.0, 0.0))
    assert merge_overlapping(AIRCRAFT, parting, HORIZON_S) is None


def test_a_pair_that_overlaps_only_later_stays_two_objects():
    # 100 m apart now, converging to overlap: a gap is there while the aircraft is far
    converging = _objects(
        ("a", (50.0, 900.0, -300.0), (-2.0, -20.0, 0.0)),
        ("b", (-50.0, 900.0, -300.0), (2.0, -20.0, 0.0)),
    )
    assert merge_overlapping(AIRCRAFT, converging, HORIZON_S) is None


def test_a_tower_is_not_merged_with_the_traffic_beside_it():
    tower_and_intruder = _objects(
        ("tower", (20.0, 900.0, 0.0), (0.0, 0.0, 0.0), RADIUS_M, "cylinder", 500.0),
        ("b", (-10.0, 900.0, -300.0), HEAD_ON_MPS),
    )
    assert merge_overlapping(AIRCRAFT, tower_and_intruder, HORIZON_S) is None


def test_a_group_the_aircraft_is_already_inside_is_left_as_its_members():
    # a wingman 10 m abeam and an intruder beyond it: the enclosure holds the aircraft
    around = _objects(
        ("wingman", (10.0, 0.0, -300.0), (0.0, 25.0, 0.0), 10.0),
        ("beyond", (40.0, 0.0, -300.0), (0.0, 25.0, 0.0)),
    )
    assert merge_overlapping(AIRCRAFT, around, HORIZON_S) is None


def test_a_chain_is_one_group_placed_at_its_soonest_member_and_the_rest_stay_as_they_are():
    # a-b and b-c overlap, a-c do not: one group; d is alone and keeps its place
    objects = _objects(
        ("d", (400.0, 600.0, -300.0), HEAD_ON_MPS),
        ("a", (35.0, 900.0, -300.0), HEAD_ON_MPS),
        ("b", (0.0, 900.0, -300.0), HEAD_ON_MPS),
        ("c", (-35.0, 900.0, -300.0), HEAD_ON_MPS),
    )
    merged = merge_overlapping(AIRCRAFT, objects, HORIZON_S)
    assert merged is not None and merged.names == ("d", "a+b+c")
    np.testing.assert_array_equal(merged.position_ned_m[0], objects.position_ned_m[0])
    assert merged.radius_m[0] == RADIUS_M
    assert merged.radius_m[1] == pytest.approx(35.0 + RADIUS_M)


@pytest.mark.parametrize("seed", range(40))
def test_the_enclosing_sphere_holds_every_member_until_the_aircraft_passes(seed):
    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, 6))
    centre = np.array([0.0, 900.0, -300.0])
    # within 21 m of each other now and 14 m more by the time they are passed: radii of
    # 20 m and more overlap throughout, and the members move apart
    specs = [
        (
            f"o{i}",
            centre + rng.uniform(-6.0, 6.0, 3),
            np.array(HEAD_ON_MPS) + rng.uniform(-0.2, 0.2, 3),
            float(rng.uniform(20.0, 40.0)),
        )
        for i in range(count)
    ]
    objects = _objects(*specs)
    merged = merge_overlapping(AIRCRAFT, objects, HORIZON_S)
    assert merged is not None and len(merged) == 1, "all of them overlap throughout"
    p = objects.position_ned_m - AIRCRAFT.position_ned_m
    v = objects.velocity_ned_mps - AIRCRAFT.velocity_ned_mps
    passed_s = float((-(p * v).sum(axis=1) / (v * v).sum(axis=1)).max())  # about 20 s
    for t_s in np.linspace(0.0, passed_s, 50):
        c = merged.position_ned_m[0] + merged.velocity_ned_mps[0] * t_s
        members = objects.position_ned_m + objects.velocity_ned_mps * t_s
        reach = np.linalg.norm(members - c, axis=1) + objects.radius_m
        assert (reach <= merged.radius_m[0] + 1e-9).all()


def test_one_object_or_none_is_nothing_to_merge():
    assert (
        merge_overlapping(AIRCRAFT, _objects(("a", (0.0, 900.0, -300.0), HEAD_ON_MPS)), 30.0)
        is None
    )
    assert merge_overlapping(AIRCRAFT, ObjectSet.of([]), HORIZON_S) is None
