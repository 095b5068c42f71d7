"""Which objects enter the QP (``rta.filter.nearby``): the horizon test, the cut, the order."""

import numpy as np
import pytest

from rta.barriers.base import AircraftKinematics
from rta.barriers.relative import ObjectSet, ObjectState
from rta.filter.nearby import EXPANDED_SCAN_MIN_ROWS, TrafficSnapshot, select_nearby

# own aircraft at 100 m, east-bound at 20 m/s, wings level
STATE = np.array([0.0, 0.0, -100.0, 0.0, 0.0, np.pi / 2, 20.0])
AIRCRAFT = AircraftKinematics.from_state(STATE)
RADIUS_M = 25.0
HORIZON_S = 30.0
NO_STATIC = ObjectSet.of([])


def _traffic(positions, velocities) -> TrafficSnapshot:
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    velocities = np.asarray(velocities, dtype=float).reshape(-1, 3)
    icao = 0xA00000 + np.arange(len(positions), dtype=np.int64)
    return TrafficSnapshot(icao, positions, velocities)


def _select(traffic, static=NO_STATIC, limit=64):
    return select_nearby(AIRCRAFT, traffic, RADIUS_M, static, HORIZON_S, limit)


def test_an_object_enters_exactly_when_it_can_reach_its_sphere_within_the_horizon():
    # a hovering object straight ahead: closing at the own 20 m/s, so it is in reach
    # when its gap (distance - radius) is at most 20 m/s * 30 s = 600 m
    inside_horizon = [0.0, 600.0 + RADIUS_M - 1.0, -100.0]
    beyond_horizon = [0.0, 600.0 + RADIUS_M + 1.0, -100.0]
    selection = _select(_traffic([beyond_horizon, inside_horizon], np.zeros((2, 3))))
    assert selection.objects.names == ("icao-A00001",)
    assert selection.dropped == 0


def test_an_object_already_inside_enters_whatever_its_speed():
    # flying along with us inside the collision sphere: no closing speed at all
    along = AIRCRAFT.velocity_ned_mps
    selection = _select(_traffic([[0.0, 10.0, -100.0]], [along]))
    assert selection.objects.names == ("icao-A00000",)


def test_beyond_the_limit_the_soonest_in_reach_are_kept_in_that_order():
    # hovering objects ahead at 100, 300 and 500 m gap (reached in 5, 15 and 25 s)
    east = [[0.0, gap + RADIUS_M, -100.0] for gap in (500.0, 100.0, 300.0)]
    selection = _select(_traffic(east, np.zeros((3, 3))), limit=2)
    assert selection.objects.names == ("icao-A00001", "icao-A00002")
    assert selection.dropped == 1
    assert np.allclose(selection.objects.radius_m, RADIUS_M)


def test_static_obstacles_follow_the_same_rule_and_are_ordered_with_the_traffic():
    near_tower = ObjectState(
        "obstacle-0",
        np.array([0.0, 200.0, 0.0]),
        np.zeros(3),
        30.0,
        kind="cylinder",
        top_m=150.0,
    )
    far_sphere = ObjectState("obstacle-1", np.array([0.0, 5_000.0, -100.0]), np.zeros(3), 30.0)
    static = ObjectSet.of([far_sphere, near_tower])
    traffic = _traffic([[0.0, 400.0, -100.0]], [[0.0, 0.0, 0.0]])
    selection = _select(traffic, static)
    assert selection.objects.names == ("obstacle-0", "icao-A00000")
    assert selection.objects.cylinder.tolist() == [True, False]


def test_nothing_in_reach_gives_an_empty_selection():
    selection = _select(_traffic([[0.0, -20_000.0, -100.0]], [[0.0, -10.0, 0.0]]))
    assert len(selection.objects) == 0
    assert selection.dropped == 0


@pytest.mark.parametrize("rows", [EXPANDED_SCAN_MIN_ROWS - 1, EXPANDED_SCAN_MIN_ROWS, 5_000])
def test_large_tables_select_the_same_objects_as_the_direct_formula(rows):
    # the aircraft 40 km from the origin: the expansion's rounding is largest there
    state = STATE.copy()
    state[0:3] = [30_000.0, -25_000.0, -300.0]
    aircraft = AircraftKinematics.from_state(state)
    rng = np.random.default_rng(rows)
    offsets = rng.uniform(-3_000.0, 3_000.0, (rows, 3)) * [1.0, 1.0, 0.05]
    positions = state[0:3] + offsets
    velocities = rng.uniform(-40.0, 40.0, (rows, 3)) * [1.0, 1.0, 0.1]
    traffic = _traffic(positions, velocities)
    selection = select_nearby(aircraft, traffic, RADIUS_M, NO_STATIC, HORIZON_S, rows)

    p = positions - aircraft.position_ned_m
    v = velocities - aircraft.velocity_ned_mps
    gap = np.linalg.norm(p, axis=1) - RADIUS_M
    closing = np.maximum(np.linalg.norm(v, axis=1), 1e-6)
    margin = HORIZON_S * closing - gap
    clear = np.abs(margin) > 1e-6 * (1.0 + gap)  # none sits on the boundary
    assert clear.all()
    near = np.flatnonzero(margin >= 0.0)
    expected = near[np.argsort(gap[near] / closing[near], kind="stable")]
    assert 0 < len(near) < rows
    assert selection.objects.names == tuple(f"icao-{0xA00000 + i:06X}" for i in expected)
    assert np.array_equal(selection.objects.position_ned_m, positions[expected])
