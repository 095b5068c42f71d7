"""Every barrier's L_f h + L_g h u equals a finite-difference dh/dt along the true dynamics.

The aircraft moves along x' = f(x) + g(x) u, every object at its constant velocity;
h is evaluated at t - delta and t + delta and compared with the row's prediction. The
states are seeded random draws plus states near the singular points of DESIGN.md
section 4; the singular points themselves must give finite rows.
"""

import math
from collections.abc import Callable

import numpy as np
import pytest

from fixedwing import dubins
from fixedwing.mission import load_mission
from rta.barriers.backstep import YawRateReference, backstep
from rta.barriers.base import AircraftKinematics, BarrierRow
from rta.barriers.c3bf import EXIT_GAIN_PER_S, SPEED_EPS_MPS, CollisionCone
from rta.barriers.envelope import (
    ENVELOPE_ROW_NAMES,
    KINEMATIC_ENVELOPE_ROW_NAMES,
    FlightEnvelope,
    envelope_rows,
    kinematic_envelope_rows,
)
from rta.barriers.molnar import MolnarBarrier
from rta.barriers.obstacles import ObstacleFamily
from rta.barriers.relative import ObjectSet, ObjectState
from rta.filter.safety_filter import SafetyFilter

SEED = 7
N_RANDOM = 150


def moved_object(obj: ObjectState, t: float) -> ObjectState:
    return ObjectState(
        obj.name,
        obj.position_ned_m + t * obj.velocity_ned_mps,
        obj.velocity_ned_mps,
        obj.radius_m,
        obj.kind,
        obj.top_m,
    )


def finite_difference(
    row_at: Callable[[np.ndarray, float], BarrierRow], x: np.ndarray, u: np.ndarray, delta: float
) -> float:
    """dh/dt along x' = f + g u (central difference of h at x -+ delta x')."""
    xdot = dubins.state_derivative(x, u)
    h_plus = row_at(x + delta * xdot, delta).h
    h_minus = row_at(x - delta * xdot, -delta).h
    return (h_plus - h_minus) / (2 * delta)


def assert_row_matches(
    row_at: Callable[[np.ndarray, float], BarrierRow],
    x: np.ndarray,
    u: np.ndarray,
    delta: float = 1e-6,
    rtol: float = 2e-5,
) -> BarrierRow:
    row = row_at(x, 0.0)
    predicted = row.Lf_h + row.Lg_h @ u
    fd = finite_difference(row_at, x, u, delta)
    scale = abs(row.Lf_h) + float(np.abs(row.Lg_h) @ np.abs(u)) + 1e-9
    assert abs(predicted - fd) <= rtol * scale + 1e-7, (predicted, fd, row)
    return row


def random_aircraft(rng: np.random.Generator) -> np.ndarray:
    return np.array(
        [
            *rng.uniform(-3000, 3000, 3),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-0.8, 0.8),
            rng.uniform(-math.pi, math.pi),
            rng.uniform(20, 250),
        ]
    )


def random_input(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform([-10, -1.5, -0.5], [10, 1.5, 0.5])


def random_object(
    rng: np.random.Generator, x: np.ndarray, kind: str = "sphere", radius: float = 100.0
) -> ObjectState:
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    distance = radius * rng.uniform(1.2, 30.0)
    position = x[0:3] + distance * direction
    velocity = rng.normal(size=3) * rng.uniform(0, 150)
    top = -x[2] + rng.choice([-500.0, 500.0])  # aircraft above or below the top
    return ObjectState("obj", position, velocity, radius, kind, top)


def obstacle_row(family: ObstacleFamily, obj: ObjectState, aircraft: AircraftKinematics):
    """The filter's row in u = [A_T, P, Q] for one object."""
    return family.evaluate(aircraft, ObjectSet.of([obj])).dynamic()[0]


def obstacle_row_at(family: ObstacleFamily, obj: ObjectState):
    def row_at(x: np.ndarray, t: float) -> BarrierRow:
        return obstacle_row(family, moved_object(obj, t), AircraftKinematics.from_state(x))

    return row_at


FAMILIES: dict[str, ObstacleFamily] = {
    "c3bf": CollisionCone(),
    "molnar": MolnarBarrier(lookahead_s=10.0),
}


def random_cases(kind: str, count: int = N_RANDOM):
    rng = np.random.default_rng(SEED + (kind == "cylinder"))
    for _ in range(count):
        x = random_aircraft(rng)
        yield x, random_input(rng), random_object(rng, x, kind)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("kind", ["sphere", "cylinder"])
def test_obstacle_rows_match_finite_differences(family, kind):
    for x, u, obj in random_cases(kind):
        assert_row_matches(obstacle_row_at(FAMILIES[family], obj), x, u)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("reference", ["static", "moving"])
def test_backstepped_rows_match_finite_differences(family, reference):
    """h_B = h - (R* - R)^2 / (2 lambda) with R*(t) = R*_0 + t dR*/dt."""
    rng = np.random.default_rng(SEED + 11)
    for x, u, obj in random_cases("sphere", 80):
        r0 = rng.uniform(-0.3, 0.3)
        rate = rng.uniform(-0.2, 0.2) if reference == "moving" else 0.0
        scale = 1e-4 if family == "c3bf" else 1e-3

        def row_at(xs, t, obj=obj, r0=r0, rate=rate, scale=scale):
            aircraft = AircraftKinematics.from_state(xs)
            rows = FAMILIES[family].evaluate(aircraft, ObjectSet.of([moved_object(obj, t)]))
            ref = YawRateReference(r0 + t * rate, rate)
            return backstep(rows.dynamic(), ref, scale, aircraft)[0]

        assert_row_matches(row_at, x, u)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("kind", ["sphere", "cylinder"])
def test_kinematic_rows_match_finite_differences(family, kind):
    """With w = [A_T, Q, R] as inputs: p' = v, v' = -M(x) w (projected for cylinders)."""
    barrier = FAMILIES[family]
    rng = np.random.default_rng(SEED + 5)
    for x, _, obj in random_cases(kind, 80):
        w = rng.uniform([-10, -0.5, -0.3], [10, 0.5, 0.3])
        aircraft = AircraftKinematics.from_state(x)
        evaluation = barrier.evaluate(aircraft, ObjectSet.of([obj]))
        row = evaluation.kinematic()[0]
        motion = evaluation.motion
        vdot = motion.dv_dw @ w
        if motion.horizontal[0]:
            vdot[2] = 0.0
        delta = 1e-6
        r, flat = np.array([obj.radius_m]), motion.horizontal

        def h(p, v, r=r, flat=flat):
            return barrier.value(p, v, r, flat)[0][0]

        h_plus = h(motion.p + delta * motion.v, motion.v + delta * vdot)
        h_minus = h(motion.p - delta * motion.v, motion.v - delta * vdot)
        fd = (h_plus - h_minus) / (2 * delta)
        predicted = row.Lf_h + row.Lg_h @ w
        scale = abs(row.Lf_h) + float(np.abs(row.Lg_h) @ np.abs(w)) + 1e-9
        assert abs(predicted - fd) <= 2e-5 * scale + 1e-7


def test_naive_cone_cannot_use_the_roll_rate():
    for x, _, obj in random_cases("sphere", 30):
        row = obstacle_row(CollisionCone(), obj, AircraftKinematics.from_state(x))
        assert row.Lg_h[1] == 0.0


def test_backstepping_gives_the_roll_rate_authority():
    for x, _, obj in random_cases("sphere", 30):
        aircraft = AircraftKinematics.from_state(x)
        ref = YawRateReference(aircraft.yaw_rate_radps + 0.1)
        rows = CollisionCone().evaluate(aircraft, ObjectSet.of([obj])).dynamic()
        row = backstep(rows, ref, 1e-4, aircraft)[0]
        assert row.Lg_h[1] != 0.0


def mixed_objects(x: np.ndarray) -> list[ObjectState]:
    """Spheres and cylinders (below and above their top), inside, on the axis, far."""
    rng = np.random.default_rng(SEED + 81)
    objects = [random_object(rng, x, kind) for kind in ("sphere", "cylinder") * 6]
    objects += [
        ObjectState("inside", x[0:3] + np.array([30.0, 0, 0]), np.zeros(3), 100.0),
        ObjectState("at the aircraft", x[0:3].copy(), np.array([0, -50.0, 0]), 100.0),
        ObjectState("axis", x[0:3].copy(), np.zeros(3), 80.0, "cylinder", -x[2] + 300.0),
        ObjectState("tower inside", x[0:3] + 20.0, np.zeros(3), 80.0, "cylinder", -x[2] + 50),
    ]
    return objects


@pytest.mark.parametrize("family", FAMILIES)
def test_a_set_of_objects_gives_each_object_its_own_row(family):
    """Evaluated together (as the filter does) or one by one, the rows are the same."""
    barrier = FAMILIES[family]
    rng = np.random.default_rng(SEED + 91)
    for _ in range(10):
        x = random_aircraft(rng)
        aircraft = AircraftKinematics.from_state(x)
        objects = mixed_objects(x)
        together = barrier.evaluate(aircraft, ObjectSet.of(objects))
        dynamic, kinematic = together.dynamic(), together.kinematic()
        for i, obj in enumerate(objects):
            alone = barrier.evaluate(aircraft, ObjectSet.of([obj]))
            for joint, single in (
                (dynamic[i], alone.dynamic()[0]),
                (kinematic[i], alone.kinematic()[0]),
            ):
                assert joint.name == single.name == f"{barrier.family}:{obj.name}"
                assert joint.violated == single.violated
                assert joint.h == pytest.approx(single.h, rel=1e-12, abs=1e-9)
                assert joint.Lf_h == pytest.approx(single.Lf_h, rel=1e-12, abs=1e-9)
                np.testing.assert_allclose(joint.Lg_h, single.Lg_h, rtol=1e-12, atol=1e-9)
        assert dynamic[len(objects) - 4].violated and dynamic[len(objects) - 1].violated
        # the objects come soonest in reach first: the first is relaxed least
        expected = [1.0] + [0.1] * (len(objects) - 1)
        np.testing.assert_array_equal(dynamic.priority, expected)
        np.testing.assert_array_equal(kinematic.priority, expected)


@pytest.mark.parametrize("family", FAMILIES)
def test_below_a_cylinders_top_climbing_does_not_help(family):
    """Horizontal geometry: no gradient in the down direction, even on the tower's axis."""
    rng = np.random.default_rng(SEED + 101)
    for _ in range(20):
        x = random_aircraft(rng)
        objects = [o for o in mixed_objects(x) if o.kind == "cylinder" and o.top_m > -x[2]]
        evaluation = FAMILIES[family].evaluate(
            AircraftKinematics.from_state(x), ObjectSet.of(objects)
        )
        assert evaluation.motion.horizontal.all()
        assert np.all(evaluation.dh_dp[:, 2] == 0.0) and np.all(evaluation.dh_dv[:, 2] == 0.0)
        assert np.all(np.isfinite(evaluation.dynamic().Lg))


# --- near the singular points -------------------------------------------------------------


def near_surface_cases():
    """|p| barely above r: s = sqrt(|p|^2 - r^2) is small and dh/dp is large."""
    rng = np.random.default_rng(SEED + 21)
    for gap in (1e-2, 1e-3, 1e-4):
        for _ in range(10):
            x = random_aircraft(rng)
            x[0:3] = 0.0  # small coordinates: p = p_obs - p_uav without cancellation error
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            obj = ObjectState(
                "near", x[0:3] + 100.0 * (1 + gap) * direction, rng.normal(size=3) * 50, 100.0
            )
            yield gap, x, random_input(rng), obj


def test_c3bf_near_the_collision_sphere():
    for gap, x, u, obj in near_surface_cases():
        # the surface (100 * gap metres away) is approached at up to ~500 m/s: keep the
        # difference step a small fraction of the time to reach it
        delta = 1e-3 * 100.0 * gap / 500.0
        row = assert_row_matches(
            obstacle_row_at(FAMILIES["c3bf"], obj), x, u, delta=delta, rtol=1e-4
        )
        assert not row.violated


@pytest.mark.parametrize("speed", [0.0, 1e-3, SPEED_EPS_MPS, 1.0])
def test_c3bf_at_small_relative_speed(speed):
    """|v| -> 0 is regularised: smooth, finite, and never larger than the exact h."""
    rng = np.random.default_rng(SEED + 31)
    for _ in range(20):
        x = random_aircraft(rng)
        v_uav = dubins.velocity_ned(x)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        obj = ObjectState("slow", x[0:3] + 800 * rng.normal(size=3), v_uav + speed * direction, 100)
        u = random_input(rng) * 1e-3  # keep |v| small over the difference step
        row = assert_row_matches(
            obstacle_row_at(FAMILIES["c3bf"], obj), x, u, delta=1e-5, rtol=1e-4
        )
        p = obj.position_ned_m - x[0:3]
        v = obj.velocity_ned_mps - v_uav
        exact = p @ v + np.linalg.norm(v) * math.sqrt(p @ p - 100.0**2)
        assert row.h <= exact + 1e-9
        assert np.all(np.isfinite(row.Lg_h))


def test_c3bf_regularisation_does_not_widen_the_cone_at_long_range():
    """Head-on traffic on a track 60 m aside, 1.4 km out, closing at 45 m/s, r = 30 m: it
    passes outside the cone (exact h = +43 m^2/s). The regularisation once lowered h by
    eps * sqrt(|p|^2 - r^2) = 140 at any speed, and the filter turned away from it."""
    p = np.array([[-60.0, 1400.0, 0.0]])
    v = np.array([[0.0, -45.0, 0.0]])
    r = 30.0
    exact = float(p[0] @ v[0] + np.linalg.norm(v[0]) * math.sqrt(p[0] @ p[0] - r * r))
    h = CollisionCone().value(p, v, np.array([r]), np.array([False]))[0][0]
    assert exact == pytest.approx(43.38, abs=0.01)
    s = math.sqrt(p[0] @ p[0] - r * r)
    assert exact - 1.01 * SPEED_EPS_MPS**2 / (2 * 45.0) * s <= h <= exact  # 0.16 below


@pytest.mark.parametrize("speed_mps", [2.0, 1.5])
def test_rows_at_low_airspeed(speed_mps):
    rng = np.random.default_rng(SEED + 41)
    for _ in range(20):
        x = random_aircraft(rng)
        x[6] = speed_mps
        obj = random_object(rng, x)
        u = random_input(rng) * 0.1
        for barrier in FAMILIES.values():
            assert_row_matches(obstacle_row_at(barrier, obj), x, u, delta=1e-7)


@pytest.mark.parametrize("pitch_deg", [85.0, 89.0, -89.0])
def test_rows_at_steep_pitch(pitch_deg):
    rng = np.random.default_rng(SEED + 51)
    for _ in range(20):
        x = random_aircraft(rng)
        x[4] = math.radians(pitch_deg)
        obj = random_object(rng, x)
        u = random_input(rng)
        for barrier in FAMILIES.values():
            assert_row_matches(obstacle_row_at(barrier, obj), x, u, delta=1e-8)


def test_inside_the_sphere_the_row_asks_to_open_the_range_and_is_flagged():
    """``h`` = range rate + k (range - r): negative while the range is held, or opens slower
    than k times the depth, so the CBF condition asks the filter to leave the sphere."""
    rng = np.random.default_rng(SEED + 61)
    for _ in range(30):
        x = random_aircraft(rng)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        obj = ObjectState("in", x[0:3] + 50.0 * direction, rng.normal(size=3) * 30, 100.0)
        row = assert_row_matches(obstacle_row_at(FAMILIES["c3bf"], obj), x, random_input(rng))
        assert row.violated
        p = obj.position_ned_m - x[0:3]
        v = obj.velocity_ned_mps - dubins.velocity_ned(x)
        range_rate = p @ v / np.linalg.norm(p)
        assert row.h == pytest.approx(range_rate + EXIT_GAIN_PER_S * (50.0 - 100.0))
    # a wingman 50 m inside, holding the range: the row is violated, not merely held
    x = np.array([0.0, 0.0, -1000.0, 0.0, 0.0, 0.0, 60.0])
    wingman = ObjectState("wingman", x[0:3] + [0.0, 50.0, 0.0], dubins.velocity_ned(x), 100.0)
    assert obstacle_row_at(FAMILIES["c3bf"], wingman)(x, 0.0).h == pytest.approx(-25.0)


SINGULAR_STATES = {
    "object at the aircraft": dict(offset=np.zeros(3)),
    "on the surface": dict(offset=np.array([0.0, 100.0, 0.0])),
    "zero relative velocity": dict(offset=np.array([0.0, 500.0, 0.0]), same_velocity=True),
    "zero airspeed": dict(offset=np.array([0.0, 500.0, 0.0]), V=0.0),
    "pitch 90 deg": dict(offset=np.array([0.0, 500.0, 0.0]), theta=math.pi / 2),
}


@pytest.mark.parametrize("case", SINGULAR_STATES, ids=list(SINGULAR_STATES))
@pytest.mark.parametrize("kind", ["sphere", "cylinder"])
def test_singular_points_give_finite_rows(case, kind):
    spec = SINGULAR_STATES[case]
    x = np.array([0, 0, -1000, 0.2, spec.get("theta", 0.1), 0.5, spec.get("V", 60.0)])
    velocity = dubins.velocity_ned(x) if spec.get("same_velocity") else np.array([0, -50.0, 0])
    obj = ObjectState("s", x[0:3] + spec["offset"], velocity, 100.0, kind, top_m=2000.0)
    aircraft = AircraftKinematics.from_state(x)
    rows = []
    for barrier in FAMILIES.values():
        evaluation = barrier.evaluate(aircraft, ObjectSet.of([obj]))
        rows += [evaluation.dynamic()[0], evaluation.kinematic()[0]]
        ref = YawRateReference(0.1, 0.01)
        rows.append(backstep(evaluation.dynamic(), ref, 1e-4, aircraft)[0])
    for row in rows:
        assert math.isfinite(row.h) and math.isfinite(row.Lf_h)
        assert np.all(np.isfinite(row.Lg_h))


# --- flight envelope ----------------------------------------------------------------------

ENVELOPE = FlightEnvelope(
    speed_mps=(90.0, 250.0),
    bank_rad=math.radians(60),
    pitch_rad=math.radians(30),
    altitude_m=(100.0, 6000.0),
    altitude_lookahead_s=10.0,
    attitude_gamma=5.0,
    limit_gamma=1.0,
)


@pytest.mark.parametrize("index", range(8), ids=ENVELOPE_ROW_NAMES)
def test_envelope_rows_match_finite_differences(index):
    rng = np.random.default_rng(SEED + 71 + index)
    for _ in range(100):
        x = random_aircraft(rng)

        def row_at(xs, t, index=index):
            return envelope_rows(AircraftKinematics.from_state(xs), ENVELOPE)[index]

        row = assert_row_matches(row_at, x, random_input(rng))
        assert row.name == ENVELOPE_ROW_NAMES[index]


@pytest.mark.parametrize("index", range(6), ids=KINEMATIC_ENVELOPE_ROW_NAMES)
def test_kinematic_envelope_rows_match_finite_differences(index):
    """With w = [A_T, Q, R] as inputs (the kinematic filter's model): V' = A_T, the Euler
    rates of body rates (0, Q, R), position' = the velocity; the bank is held."""
    rng = np.random.default_rng(SEED + 91 + index)
    for _ in range(100):
        x = random_aircraft(rng)
        w = rng.uniform([-10, -0.5, -0.3], [10, 0.5, 0.3])
        phi, theta = x[3], x[4]
        xdot = np.zeros(7)
        xdot[0:3] = dubins.velocity_ned(x)
        xdot[4] = w[1] * math.cos(phi) - w[2] * math.sin(phi)
        xdot[5] = (w[1] * math.sin(phi) + w[2] * math.cos(phi)) / math.cos(theta)
        xdot[6] = w[0]

        def h(xs, index=index):
            return kinematic_envelope_rows(AircraftKinematics.from_state(xs), ENVELOPE)[index].h

        delta = 1e-6
        fd = (h(x + delta * xdot) - h(x - delta * xdot)) / (2 * delta)
        row = kinematic_envelope_rows(AircraftKinematics.from_state(x), ENVELOPE)[index]
        predicted = row.Lf_h + row.Lg_h @ w
        scale = abs(row.Lf_h) + float(np.abs(row.Lg_h) @ np.abs(w)) + 1e-9
        assert abs(predicted - fd) <= 2e-5 * scale + 1e-7, (predicted, fd, row)
        assert row.name == KINEMATIC_ENVELOPE_ROW_NAMES[index]


def test_envelope_rows_are_zero_on_their_limits():
    x = np.array([0, 0, -100.0, math.radians(60), math.radians(-30), 0.0, 90.0])
    rows = {r.name: r for r in envelope_rows(AircraftKinematics.from_state(x), ENVELOPE)}
    assert rows["speed-min"].h == pytest.approx(0.0)
    assert rows["bank-max"].h == pytest.approx(0.0)
    assert rows["pitch-min"].h == pytest.approx(0.0)
    floor = rows["altitude-floor"].h
    assert floor == pytest.approx(10.0 * 90.0 * math.sin(math.radians(-30)))


def test_each_row_of_a_step_has_its_own_class_k_gain():
    """Obstacle rows ``rta.gamma``, bank and pitch ``rta.attitude_gamma``, speed and altitude
    ``rta.envelope_gamma``: the last two once shared the first, and a small obstacle gain
    froze the aircraft's speed and altitude (an audit)."""
    mission = load_mission("configs/uav-oncoming-25.yaml")
    gains = {"gamma": 0.5, "attitude_gamma": 4.0, "envelope_gamma": 2.0}
    mission = mission.model_copy(update={"rta": mission.rta.model_copy(update=gains)})
    gammas = SafetyFilter.from_mission(mission).row_gammas(obstacle_rows=2)
    by_row = dict(zip(("obstacle-1", "obstacle-2", *ENVELOPE_ROW_NAMES), gammas, strict=True))
    assert by_row == {
        "obstacle-1": 0.5,
        "obstacle-2": 0.5,
        "speed-min": 2.0,
        "speed-max": 2.0,
        "bank-max": 4.0,
        "bank-min": 4.0,
        "pitch-max": 4.0,
        "pitch-min": 4.0,
        "altitude-floor": 2.0,
        "altitude-ceiling": 2.0,
    }
