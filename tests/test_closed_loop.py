"""Closed loop in one process: every scenario is real, and each filter is as safe as its theory.

- ``none`` collides in every scenario (otherwise the scenario tests nothing);
- the naive ``c3bf``, ``c3bf-backstep`` and ``molnar`` avoid every single object that
  can be flown over, keeping the barrier's collision radius (not only the physical one);
- objects that cannot be flown over (the tower) need the roll rate: ``c3bf-backstep``
  and ``molnar`` (backstepped through a safe kinematic yaw rate) pass it, the naive
  C3BF cannot turn and the seed's backstepping towards the nominal ``R_d`` will not
  turn either; both hit it after flagging infeasible steps;
- several intruders at once: the backstepped filters avoid all of them.
"""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fixedwing.mission import (
    MAX_ALTITUDE_LOOKAHEAD_S,
    MAX_LAMBDA,
    MAX_MOLNAR_MU,
    MIN_ENVELOPE_GAMMA,
    MIN_GAMMA,
    MIN_LAMBDA,
    MIN_MOLNAR_LOOKAHEAD_S,
    Mission,
    load_mission,
)
from rta.filter.policy import policy_for
from rta.sim.closed_loop import simulate
from tests.support.flights import simulated
from tests.support.missions import (
    formation_inside_mission,
    side_by_side_mission,
    tower_slalom_mission,
    wall_sphere_mission,
)

CONFIGS = sorted((Path(__file__).resolve().parent.parent / "configs").glob("*.yaml"))
SINGLE_OBJECT = [p for p in CONFIGS if "tower" not in p.stem and "multi" not in p.stem]
AVOIDING_FILTERS = ["c3bf", "c3bf-backstep", "molnar"]

pytestmark = pytest.mark.slow


def barrier_radius_m(mission: Mission, object_name: str) -> float:
    """The collision radius r the filter keeps for one object (physical + margin)."""
    pad = mission.vehicle.radius_m + mission.rta.margin_m
    if object_name.startswith("icao-"):
        return mission.rta.traffic_radius_m + pad
    index = int(object_name.removeprefix("obstacle-"))
    return mission.obstacles[index].radius_m + pad


def test_there_are_scenarios_of_every_kind():
    stems = {p.stem for p in CONFIGS}
    for kind in ("oncoming", "crossing", "vertical", "static"):
        assert f"seed-{kind}-170" in stems
        assert f"uav-{kind}-25" in stems
    assert "uav-tower-25" in stems and "uav-multi-25" in stems


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_every_scenario_collides_without_a_filter(path):
    result = simulated(path, "none").result
    assert result["collision"] is True
    # the unfiltered command only carries the wire's float32 rounding
    assert result["control_effort"] < 1e-12 and result["intervention_s"] == 0.0


@pytest.mark.parametrize("filter_name", AVOIDING_FILTERS)
@pytest.mark.parametrize("path", SINGLE_OBJECT, ids=lambda p: p.stem)
def test_single_objects_are_avoided_with_the_barrier_radius(path, filter_name):
    outcome = simulated(path, filter_name)
    result = outcome.result
    assert result["collision"] is False
    mission = outcome.flight.mission
    for name, per_object in result["per_object"].items():
        # the barrier keeps r = r_obs + r_uav + margin, up to one setpoint of motion
        assert per_object["min_separation_m"] >= 0.97 * barrier_radius_m(mission, name)
    assert result["first_intervention_s"] is not None


@pytest.mark.parametrize("filter_name", ["c3bf-backstep", "molnar"])
def test_the_tower_is_passed_sideways_by_the_backstepped_filters(filter_name):
    outcome = simulated(CONFIGS[[p.stem for p in CONFIGS].index("uav-tower-25")], filter_name)
    assert outcome.result["collision"] is False
    assert outcome.result["per_object"]["obstacle-0"]["min_separation_m"] >= 0.97 * 25.0
    trace = outcome.flight.trace()
    heading_change = np.max(np.abs(np.degrees(trace["x"][:, 5]) - 90.0))
    assert heading_change > 3.0  # it turned
    ceiling = outcome.flight.mission.vehicle.limits.altitude_m[1]
    assert np.max(-trace["x"][:, 2]) <= ceiling  # and did not climb over


@pytest.mark.parametrize("filter_name", ["c3bf", "c3bf-backstep-nominal"])
def test_the_tower_defeats_filters_that_cannot_turn(filter_name):
    """What the naive C3BF does instead: it keeps the wings level, slows to the stall
    limit and climbs as far as the envelope allows, flags the rows infeasible, and hits."""
    outcome = simulated(CONFIGS[[p.stem for p in CONFIGS].index("uav-tower-25")], filter_name)
    result = outcome.result
    assert result["collision"] is True
    assert result["infeasible_steps"] > 100
    trace = outcome.flight.trace()
    limits = outcome.flight.mission.vehicle.limits
    assert np.max(np.abs(np.degrees(trace["x"][:, 5]) - 90.0)) < 3.0  # never turned
    assert np.min(trace["x"][:, 6]) == pytest.approx(limits.speed_mps[0], abs=0.5)
    # the envelope rows outrank the obstacle row: no stall, no over-pitch to "stop"
    assert np.min(trace["x"][:, 6]) >= limits.speed_mps[0] - 0.5
    assert np.max(np.abs(trace["x"][:, 4])) <= math.radians(limits.pitch_deg) + 0.01


@pytest.mark.parametrize("filter_name", ["c3bf-backstep", "molnar"])
def test_several_intruders_at_once(filter_name):
    outcome = simulated(CONFIGS[[p.stem for p in CONFIGS].index("uav-multi-25")], filter_name)
    result = outcome.result
    assert result["collision"] is False
    assert len(result["per_object"]) == 4
    for name, per_object in result["per_object"].items():
        assert per_object["min_separation_m"] >= 0.97 * barrier_radius_m(
            outcome.flight.mission, name
        )


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
@pytest.mark.parametrize("filter_name", AVOIDING_FILTERS)
def test_commands_stay_finite_and_inside_the_actuator_box(path, filter_name):
    """The filter's own output, before the autopilot clips anything."""
    outcome = simulated(path, filter_name)
    u = np.array([step.u for step in outcome.steps])
    assert len(u) == outcome.result["setpoints"]
    u_min, u_max = outcome.flight.mission.vehicle.input_box()
    assert np.all(np.isfinite(u))
    assert np.all(u >= u_min - 1e-12)
    assert np.all(u <= u_max + 1e-12)


def test_the_nominal_controller_tracks_a_path_with_a_corner():
    """With nothing to avoid the velocity tracker follows the path, corners included.

    The reference turns 90 degrees at once; the aircraft cannot turn tighter than
    V^2 / (g tan(bank)) (about 64 m at 25 m/s and 45 deg), overshoots by about that
    and converges back exponentially (K_r = 0.1/s: a 10 s time constant)."""
    mission = load_mission(CONFIGS[[p.stem for p in CONFIGS].index("uav-static-25")])
    mission = mission.model_copy(
        update={
            "obstacles": [],
            "mission": mission.mission.model_copy(
                update={"waypoints_ned_m": [(0, 0, -150), (0, 500, -150), (500, 500, -200)]}
            ),
        }
    )
    outcome = simulate(mission.with_filter("c3bf"))
    turn_radius_m = 25.0**2 / (9.81 * math.tan(math.radians(45)))
    assert outcome.result["max_path_deviation_m"] < 1.3 * turn_radius_m
    trace = outcome.flight.trace()
    deviation = [outcome.flight.path.distance_m(p) for p in trace["x"][:, 0:3]]
    assert max(deviation[:1000]) < 0.5  # straight segment: on the path
    assert deviation[-1] < 10.0 and deviation[-1] < 0.25 * max(deviation)  # converging back


@pytest.mark.parametrize("yaw_deg", [270.0, 180.0])
def test_the_nominal_controller_turns_back_to_a_path_behind_without_stalling(yaw_deg):
    """Heading away from the path (west, or south of an east-bound path that starts there).

    Straight behind, velocity tracking alone only brakes: the aircraft slowed through the
    stall to a negative airspeed, and the RTA refused its VFR_HUD (a black-box audit).
    Now it turns (right, when no side is nearer) and never flies below the envelope."""
    mission = load_mission(CONFIGS[[p.stem for p in CONFIGS].index("uav-static-25")])
    vehicle = mission.vehicle
    initial = vehicle.initial.model_copy(update={"yaw_deg": yaw_deg})
    mission = mission.model_copy(
        update={
            "obstacles": [],
            "vehicle": vehicle.model_copy(update={"initial": initial}),
        }
    )
    outcome = simulate(mission.with_filter("none"))
    x = outcome.flight.trace()["x"]
    assert x[:, 6].min() >= vehicle.limits.speed_mps[0]
    heading_error = math.remainder(x[-1, 5] - math.pi / 2, 2 * math.pi)
    assert abs(heading_error) < math.radians(10.0)  # back on the east-bound path
    assert outcome.result["rta_missed_steps"] == 0


@pytest.mark.parametrize("filter_name", ["c3bf", "c3bf-backstep", "c3bf-backstep-nominal"])
def test_an_aircraft_inside_a_collision_sphere_leaves_it(filter_name):
    """A wingman 10 m abeam holding the range (a black-box audit: no filter acted).

    Inside, the row asks for a range opening at half the depth per second: out of the
    objects' true spheres (16.5 m) within 6 s, at the filter's radius (30 m) by the end."""
    outcome = simulate(formation_inside_mission().with_filter(filter_name))
    trace = outcome.flight.trace()
    separation = np.linalg.norm(trace["traffic_ned_m"][:, 0, :] - trace["x"][:, 0:3], axis=1)
    t_s = np.asarray(trace["t_s"])
    assert separation[0] == pytest.approx(10.0)
    assert separation[t_s.searchsorted(6.0)] > 16.5
    assert separation[-1] > 28.0
    assert outcome.result["intervention_s"] > 5.0


@pytest.mark.parametrize(
    ("filter_name", "offset_m"),
    [("c3bf-backstep", 5.0), ("molnar", 5.0), ("molnar", 10.0)],
)
def test_towers_that_ask_for_opposite_turns_are_passed_one_after_the_other(filter_name, offset_m):
    """Two towers 250 m apart, one north and one south of the path: the sooner one's row
    is relaxed least, so the filter commits to a side. With equal priorities,
    ``c3bf-backstep`` turned one way and the other at almost every step (about 1100
    infeasible steps) and flew into the first tower. (At 10 m offsets it stays clear of
    the towers but not of the margin: its roll rate chatters, docs/design-notes.md.)"""
    mission = tower_slalom_mission(offset_m).with_filter(filter_name)
    result = simulate(mission).result
    margin = mission.rta.margin_m
    assert result["collision"] is False
    assert result["min_clearance_m"] > margin - 0.1
    assert result["infeasible_steps"] < 100
    assert result["control_effort"] < 30.0


@pytest.mark.parametrize("filter_name", ["c3bf-backstep", "molnar"])
@pytest.mark.parametrize(
    ("count", "altitude_m", "below_m"),
    [(2, 390.0, 1.0), (2, 390.0, 0.0), (3, 390.0, 1.0), (5, 390.0, 0.0), (2, 200.0, 1.0)],
    ids=["pair-ceiling", "pair-ceiling-level", "three-ceiling", "five-ceiling", "pair-mid-air"],
)
def test_intruders_abreast_with_no_gap_between_them_are_passed_around(
    filter_name, count, altitude_m, below_m
):
    """Intruders abreast, 35 m apart, head-on: no gap to fly through (the encounter audit
    of 2026-12-25). Each one's nearest way out of its cone points at its neighbour, so the
    safe reference found no yaw rate for both, did not turn, and, with the way up blocked
    10 m below the ceiling, ``c3bf-backstep`` flew into one of them (clearance -4.0 m of a
    pair, 445 infeasible steps; of five -4.0 m). The reference now sees them as one
    sphere (``rta.filter.clusters``) when their own rows cannot all hold, and turns
    around all of them. ``molnar``, whose
    reference sees each object on its own, clears them by more than 100 m."""
    mission = side_by_side_mission(count, altitude_m=altitude_m, below_m=below_m)
    result = simulate(mission.with_filter(filter_name), keep_trace=False).result
    assert result["collision"] is False
    for name, figures in result["per_object"].items():
        assert figures["min_clearance_m"] >= 0.9 * mission.rta.margin_m, name
    if filter_name == "c3bf-backstep":
        assert result["infeasible_steps"] < 30
        assert result["control_effort"] < 10.0


def test_where_each_intruders_own_row_can_hold_the_merge_changes_nothing(monkeypatch):
    """A pair abreast mid-air, cleared by climbing over it: the reference's own rows hold,
    so it flies as a filter that never merges. A first version merged whenever the
    spheres overlapped and turned 60 m where a 7 m climb had cleared a pair 58 m apart."""
    mission = side_by_side_mission(2, spacing_m=58.0, altitude_m=200.0, below_m=0.0)
    mission = mission.with_filter("c3bf-backstep")
    merged = simulate(mission, keep_trace=False).result
    plain = replace(policy_for(mission.rta), merges_threats=False)
    monkeypatch.setattr("rta.filter.safety_filter.policy_for", lambda rta: plain)
    assert simulate(mission, keep_trace=False).result == merged


def test_an_obstacle_too_tall_to_climb_over_is_turned_around():
    """A 500 m sphere across the path, from below the floor to above the ceiling. The
    yaw-rate reference's kinematic filter did not know the pitch and altitude limits: it
    pitched up out of the cone, asked for no turn, and the main filter, which keeps those
    limits, relaxed the obstacle row instead (a black-box audit: 2816 infeasible steps,
    clearance 12.0 m against the 13.5 m margin). Now the reference turns."""
    mission = wall_sphere_mission().with_filter("c3bf-backstep")
    result = simulate(mission).result
    assert result["collision"] is False
    assert result["min_clearance_m"] > mission.rta.margin_m - 0.5
    assert result["infeasible_steps"] < 300
    assert result["control_effort"] < 200.0


@pytest.mark.parametrize("turn", ["left", "right"])
@pytest.mark.parametrize("filter_name", AVOIDING_FILTERS)
def test_a_waypoint_turn_with_nothing_near_is_not_filtered(filter_name, turn):
    """A 90 degree turn with no object: the nominal rolls in at its 60 deg/s limit and
    levels off below the 45 deg bank limit. With the bank row at the obstacles'
    ``gamma = 1`` every filter held the roll-in to 45 deg/s, 1.88 s of intervention at
    every turn (``rta.attitude_gamma`` lets the row act only near the limit)."""
    mission = load_mission(CONFIGS[[p.stem for p in CONFIGS].index("uav-static-25")])
    north = -2000.0 if turn == "left" else 2000.0
    plan = mission.mission.model_copy(
        update={"waypoints_ned_m": [(0, 0, -150), (0, 500, -150), (north, 500, -150)]}
    )
    mission = mission.model_copy(update={"obstacles": [], "mission": plan})
    result = simulate(mission.with_filter(filter_name))
    bank = np.degrees(np.abs(result.flight.trace()["x"][:, 3]))
    assert bank.max() > 30.0, "the turn is flown banked"
    assert bank.max() <= mission.vehicle.limits.bank_deg + 1e-6
    assert result.result["intervention_s"] == 0.0
    assert result.result["control_effort"] < 1e-9


@pytest.mark.parametrize("filter_name", ["c3bf", "c3bf-backstep", "molnar"])
def test_a_path_through_the_floor_is_flown_above_it(filter_name):
    """The plan descends to 5 m over a 30 m floor: the nominal flight goes through the
    ground, the filtered one holds the floor (the envelope's altitude rows)."""
    mission = load_mission(CONFIGS[[p.stem for p in CONFIGS].index("uav-static-25")])
    plan = mission.mission.model_copy(
        update={"waypoints_ned_m": [(0, 0, -150), (0, 800, -5), (0, 5000, -5)]}
    )
    mission = mission.model_copy(update={"obstacles": [], "mission": plan})
    floor = mission.vehicle.limits.altitude_m[0]
    nominal = simulate(mission.with_filter("none")).flight.trace()["x"]
    assert -nominal[:, 2].max() < floor
    filtered = simulate(mission.with_filter(filter_name)).flight.trace()["x"]
    assert -filtered[:, 2].max() >= floor


def test_the_smallest_distance_counts_the_start_of_the_flight():
    """An aircraft that starts on a sphere's centre and flies away has separation 0."""
    mission = load_mission(CONFIGS[0].parent / "seed-static-170.yaml").with_filter("none")
    start = list(mission.vehicle.initial.position_ned_m)
    sphere = mission.obstacles[0].model_copy(update={"center_ned_m": start, "radius_m": 5.0})
    sim = mission.sim.model_copy(update={"duration_s": 0.2})
    run = simulate(mission.model_copy(update={"obstacles": [sphere], "sim": sim}))
    assert run.result["min_separation_m"] == 0.0
    assert run.result["collision"] is True


AT_THE_BOUNDS = {
    "gamma": MIN_GAMMA,
    "lambda_": MIN_LAMBDA,
    "attitude_gamma": MIN_ENVELOPE_GAMMA,
    "envelope_gamma": MIN_ENVELOPE_GAMMA,
}


@pytest.mark.parametrize("filter_name", ["c3bf", "c3bf-backstep", "c3bf-backstep-nominal"])
@pytest.mark.parametrize(
    "gains",
    [{key: value} for key, value in AT_THE_BOUNDS.items()] + [AT_THE_BOUNDS],
    ids=[*AT_THE_BOUNDS, "all"],
)
def test_the_smallest_gains_allowed_still_avoid_a_head_on_intruder(filter_name, gains):
    """Two audits flew the documented bounds into encounters: below these the filter could
    not get out of the way (``rta.gamma`` at 0.001 froze the speed and altitude rows, which
    had it too: 1.8 m; ``rta.lambda`` at 1e-8 made the backstepped cone the yaw-rate error
    alone: 1.7 m; the envelope's own gains at 0.01 froze the aircraft: 4.4-10.4 m; gamma
    0.1 with lambda 1e-5 let ``c3bf-backstep`` be hit on a crossing). At the bounds it may
    give up some of the margin, not the sphere."""
    mission = load_mission(CONFIGS[[p.stem for p in CONFIGS].index("uav-oncoming-25")])
    mission = mission.model_copy(update={"rta": mission.rta.model_copy(update=gains)})
    result = simulate(mission.with_filter(filter_name), keep_trace=False).result
    assert result["collision"] is False
    (name,) = result["per_object"]
    assert result["min_separation_m"] >= barrier_radius_m(mission, name) - 3.0


ENCOUNTERS = Path(__file__).resolve().parent / "data" / "encounters"
#: The lower bounds of the gains, for the corners below.
LOWEST_GAINS = {
    "gamma": MIN_GAMMA,
    "attitude_gamma": MIN_ENVELOPE_GAMMA,
    "envelope_gamma": MIN_ENVELOPE_GAMMA,
}


@pytest.mark.parametrize(
    ("encounter", "filter_name", "gains"),
    [
        ("uav-tower-25", "c3bf-backstep", {"lambda_": MAX_LAMBDA}),
        ("j05-tower-150", "c3bf-backstep", {"lambda_": MAX_LAMBDA, **LOWEST_GAINS}),
        ("uav-tower-25", "molnar", {"molnar_mu": MAX_MOLNAR_MU, **LOWEST_GAINS}),
        ("uav-multi-25", "molnar", {"molnar_lookahead_s": MIN_MOLNAR_LOOKAHEAD_S}),
        # one gain at its bound is the harder corner here: at 3 s with the bank and pitch
        # rows' gain at 0.1 or 0.3 molnar collided, with all three gains there it kept 0.97
        (
            "j10-overtaken-250",
            "molnar",
            {"molnar_lookahead_s": MIN_MOLNAR_LOOKAHEAD_S, "attitude_gamma": MIN_ENVELOPE_GAMMA},
        ),
        ("uav-oncoming-25", "c3bf", {"altitude_lookahead_s": MAX_ALTITUDE_LOOKAHEAD_S}),
        (
            "s02-above-desc-30",
            "c3bf",
            {"altitude_lookahead_s": MAX_ALTITUDE_LOOKAHEAD_S, **LOWEST_GAINS},
        ),
        (
            "s06-multi5-35",
            "c3bf-backstep",
            {"altitude_lookahead_s": MAX_ALTITUDE_LOOKAHEAD_S, "lambda_": MIN_LAMBDA}
            | LOWEST_GAINS,
        ),
        ("s13-turn-traffic-25", "c3bf", LOWEST_GAINS),
        ("uav-multi-25", "c3bf", LOWEST_GAINS),
    ],
    ids=lambda value: "-".join(value) if isinstance(value, dict) else value,
)
def test_the_bounds_of_the_gains_scales_and_look_aheads_together_keep_the_margin(
    encounter, filter_name, gains
):
    """Two audits of 2026-12-25 found settings inside the bounds that let the aircraft
    collide: ``rta.lambda`` 1e6 (``c3bf-backstep`` stops turning: a tower at 11.2 m of 25),
    ``rta.molnar_mu`` 1e6, a 1 s ``rta.molnar_lookahead_s``, a 120 s
    ``rta.altitude_lookahead_s`` (``c3bf`` could not descend out of a head-on), and then,
    on new encounters, the first tighter bounds together with the lower bounds of the
    gains (lambda 1 with ``rta.attitude_gamma`` 0.1: a tower at 64.7 m of 140;
    ``rta.envelope_gamma`` 0.1: ``c3bf`` kept 42 % of its margin among four intruders).
    At today's bounds, alone and at the corners, every object keeps 90 % of its margin
    (``tests/data/encounters`` holds five of the re-audit's 25 encounters)."""
    path = ENCOUNTERS / f"{encounter}.yaml"
    mission = load_mission(path if path.exists() else CONFIGS[0].parent / f"{encounter}.yaml")
    mission = mission.model_copy(update={"rta": mission.rta.model_copy(update=gains)})
    result = simulate(mission.with_filter(filter_name), keep_trace=False).result
    assert result["collision"] is False
    for name, figures in result["per_object"].items():
        assert figures["min_clearance_m"] >= 0.9 * mission.rta.margin_m, name


def test_objects_left_out_of_the_qp_by_max_barriers_are_counted_and_logged(caplog):
    """``rta.max_barriers`` caps the obstacle rows; the objects it leaves out were silent."""
    mission = load_mission(CONFIGS[[p.stem for p in CONFIGS].index("uav-multi-25")])
    mission = mission.model_copy(
        update={
            "rta": mission.rta.model_copy(update={"max_barriers": 1}),
            "sim": mission.sim.model_copy(update={"duration_s": 30.0}),
        }
    )
    with caplog.at_level("WARNING", logger="rta"):
        run = simulate(mission, keep_steps=True, keep_trace=False)
    left_out = [step.dropped for step in run.steps if step.dropped]
    assert left_out, "several intruders were within the horizon at once"
    lines = [r.getMessage() for r in caplog.records if "left out of the QP" in r.getMessage()]
    assert lines, caplog.text
    assert "it holds the 1 soonest in reach (rta.max_barriers)" in lines[0]
    # rate-limited lines, each with the count of such setpoints so far
    counts = [int(line.rsplit("(", 1)[1].split()[0]) for line in lines]
    assert counts[0] == 1 and counts == sorted(counts) and counts[-1] <= len(left_out)
