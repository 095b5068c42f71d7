"""The shared maps both processes use: geodetic <-> NED, thrust <-> A_T, the waypoint path."""

import math

import numpy as np
import pymap3d
import pytest

from fixedwing.geodesy import GeodeticOrigin
from fixedwing.path import WaypointPath
from fixedwing.thrust import ThrustMap

# --------------------------------------------------------------------------------------
# Geodesy

ORIGINS = [
    pytest.param(GeodeticOrigin(0.0, 0.0, 0.0), id="equator"),
    pytest.param(GeodeticOrigin(13.0213, 77.5670, 900.0), id="reference-mission"),
    pytest.param(GeodeticOrigin(60.0, 25.0, 100.0), id="60N"),
    pytest.param(GeodeticOrigin(52.0, 179.95, 20.0), id="antimeridian-east"),
    pytest.param(GeodeticOrigin(-16.5, -179.98, 0.0), id="antimeridian-west-south"),
    pytest.param(GeodeticOrigin(-33.95, 151.18, 6.0), id="southern-hemisphere"),
]


def _points_ned_m() -> np.ndarray:
    """NED points up to 20 km away horizontally and 5 km up, shape (k, 3), metres."""
    grid = [
        (n, e, d)
        for n in (-20_000.0, -7_000.0, 0.0, 7_000.0, 20_000.0)
        for e in (-20_000.0, 0.0, 20_000.0)
        for d in (0.0, -2_500.0, -5_000.0)
    ]
    rng = np.random.default_rng(20240601)
    bearing = rng.uniform(0.0, 2.0 * np.pi, 60)
    distance = 20_000.0 * np.sqrt(rng.uniform(0.0, 1.0, 60))
    random = np.column_stack(
        (distance * np.cos(bearing), distance * np.sin(bearing), rng.uniform(-5_000.0, 100.0, 60))
    )
    return np.vstack((np.array(grid), random))


POINTS = _points_ned_m()


@pytest.mark.parametrize("origin", ORIGINS)
def test_ned_to_geodetic_and_back_within_a_millimetre(origin):
    for point in POINTS:
        lat, lon, alt = origin.to_geodetic(point)
        assert -90.0 <= lat <= 90.0
        assert -180.0 <= lon <= 180.0
        back = origin.to_ned(lat, lon, alt)
        assert back.shape == (3,)
        assert np.linalg.norm(back - point) < 1e-3, (point, back)


@pytest.mark.parametrize("origin", ORIGINS)
def test_ned_to_geodetic_is_pymap3d_to_the_last_places_and_the_same_on_the_wire(origin):
    for point in POINTS:
        ours = origin.to_geodetic(point)
        theirs = pymap3d.ned2geodetic(*point, origin.lat_deg, origin.lon_deg, origin.alt_m)
        assert ours == pytest.approx([float(v) for v in theirs], rel=0, abs=1e-8), point
        wire = (round(ours[0] * 1e7), round(ours[1] * 1e7), round(ours[2] * 1000.0))
        expected = (round(theirs[0] * 1e7), round(theirs[1] * 1e7), round(theirs[2] * 1000.0))
        assert wire == expected, point


def test_ned_to_geodetic_near_the_pole_and_on_the_axis():
    near_pole = GeodeticOrigin(89.9999, 10.0, 0.0)
    lat, _, alt = near_pole.to_geodetic(np.array([0.0, 0.0, -50.0]))
    assert lat == pytest.approx(89.9999, abs=1e-9) and alt == pytest.approx(50.0, abs=1e-6)
    pole = GeodeticOrigin(90.0, 0.0, 0.0)
    lat, _, alt = pole.to_geodetic(np.zeros(3))
    assert lat == pytest.approx(90.0, abs=1e-9) and alt == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("origin", ORIGINS)
def test_geodetic_to_ned_is_pymap3d_to_the_last_places(origin):
    for point in POINTS:
        lat, lon, alt = pymap3d.ned2geodetic(*point, origin.lat_deg, origin.lon_deg, origin.alt_m)
        ours = origin.to_ned(float(lat), float(lon), float(alt))
        theirs = pymap3d.geodetic2ned(lat, lon, alt, origin.lat_deg, origin.lon_deg, origin.alt_m)
        assert ours.shape == (3,)
        assert ours.tolist() == pytest.approx([float(v) for v in theirs], rel=0, abs=1e-6), point


@pytest.mark.parametrize("origin", ORIGINS)
def test_geodetic_to_ned_and_back_within_a_millimetre(origin):
    # Geodetic points about 0.15 deg (~17 km north-south) and up to 5 km up.
    rng = np.random.default_rng(7)
    for _ in range(40):
        lat = origin.lat_deg + rng.uniform(-0.15, 0.15)
        lon = origin.lon_deg + rng.uniform(-0.15, 0.15)
        lon = (lon + 180.0) % 360.0 - 180.0
        alt = origin.alt_m + rng.uniform(0.0, 5_000.0)
        point = origin.to_ned(lat, lon, alt)
        assert np.linalg.norm(point[:2]) < 30_000.0
        # Compare through the NED frame, where a millimetre is a millimetre.
        again = origin.to_ned(*origin.to_geodetic(point))
        assert np.linalg.norm(again - point) < 1e-3
        lat2, lon2, alt2 = origin.to_geodetic(point)
        assert lat2 == pytest.approx(lat, abs=1e-10)
        assert (lon2 - lon + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-10)
        assert alt2 == pytest.approx(alt, abs=1e-3)


@pytest.mark.parametrize("origin", ORIGINS)
def test_the_origin_maps_to_zero(origin):
    assert origin.to_geodetic(np.zeros(3)) == pytest.approx(
        (origin.lat_deg, origin.lon_deg, origin.alt_m), abs=1e-9
    )
    assert np.allclose(origin.to_ned(origin.lat_deg, origin.lon_deg, origin.alt_m), 0.0, atol=1e-6)


@pytest.mark.parametrize("origin", ORIGINS)
def test_ned_axes_point_north_east_and_down(origin):
    lat, lon, alt = origin.lat_deg, origin.lon_deg, origin.alt_m
    north = origin.to_geodetic(np.array([1_000.0, 0.0, 0.0]))
    east = origin.to_geodetic(np.array([0.0, 1_000.0, 0.0]))
    up = origin.to_geodetic(np.array([0.0, 0.0, -1_000.0]))
    assert north[0] > lat
    assert north[1] == pytest.approx(lon, abs=1e-9)
    assert (east[1] - lon + 180.0) % 360.0 - 180.0 > 0.0  # east, across the antimeridian too
    assert up[2] == pytest.approx(alt + 1_000.0, abs=1e-6)
    assert up[:2] == pytest.approx((lat, lon), abs=1e-9)
    # A degree of latitude is 110.6 km at the equator and 111.4 km at 60 deg.
    metres_per_degree = 1_000.0 / (north[0] - lat)
    assert 110_500.0 < metres_per_degree < 111_800.0


def test_east_of_the_antimeridian_wraps_to_negative_longitude():
    origin = GeodeticOrigin(52.0, 179.95, 20.0)
    _, lon, _ = origin.to_geodetic(np.array([0.0, 20_000.0, 0.0]))
    assert -180.0 < lon < -179.6


def _mavlink_quantised(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[int, int, int]:
    """GLOBAL_POSITION_INT fields: lat and lon as int32 degE7, altitude as int32 mm."""
    fields = (round(lat_deg * 1e7), round(lon_deg * 1e7), round(alt_m * 1e3))
    assert all(-(2**31) <= f < 2**31 for f in fields)
    return fields


@pytest.mark.parametrize("origin", ORIGINS)
def test_round_trip_through_mavlink_quantisation_within_ten_centimetres(origin):
    for bearing_deg in range(0, 360, 30):
        b = math.radians(bearing_deg)
        for d in (0.0, -5_000.0):
            point = np.array([10_000.0 * math.cos(b), 10_000.0 * math.sin(b), d])
            lat_e7, lon_e7, alt_mm = _mavlink_quantised(*origin.to_geodetic(point))
            back = origin.to_ned(lat_e7 / 1e7, lon_e7 / 1e7, alt_mm / 1e3)
            assert np.linalg.norm(back - point) < 0.1, (point, back)


# --------------------------------------------------------------------------------------
# Thrust map

THRUST_MAPS = [
    pytest.param(ThrustMap(0.5, -10.0, 10.0), id="reference"),
    pytest.param(ThrustMap(0.45, -3.0, 3.0), id="small-uav"),
    pytest.param(ThrustMap(0.3, -4.0, 6.0), id="asymmetric"),
    pytest.param(ThrustMap(0.9, -20.0, 1.0), id="trim-near-full"),
]


@pytest.mark.parametrize("thrust_map", THRUST_MAPS)
def test_trim_gives_zero_acceleration_and_zero_gives_trim(thrust_map):
    assert thrust_map.accel_from_thrust(thrust_map.trim) == 0.0
    assert thrust_map.thrust_from_accel(0.0) == thrust_map.trim


@pytest.mark.parametrize("thrust_map", THRUST_MAPS)
def test_zero_and_full_thrust_give_the_end_accelerations(thrust_map):
    assert thrust_map.accel_from_thrust(0.0) == pytest.approx(thrust_map.accel_at_zero_mps2)
    assert thrust_map.accel_from_thrust(1.0) == pytest.approx(thrust_map.accel_at_full_mps2)
    assert thrust_map.thrust_from_accel(thrust_map.accel_at_zero_mps2) == pytest.approx(0.0)
    assert thrust_map.thrust_from_accel(thrust_map.accel_at_full_mps2) == pytest.approx(1.0)


@pytest.mark.parametrize("thrust_map", THRUST_MAPS)
def test_each_half_is_linear(thrust_map):
    t0 = thrust_map.trim
    assert thrust_map.accel_from_thrust(t0 / 2) == pytest.approx(thrust_map.accel_at_zero_mps2 / 2)
    assert thrust_map.accel_from_thrust((t0 + 1) / 2) == pytest.approx(
        thrust_map.accel_at_full_mps2 / 2
    )


@pytest.mark.parametrize("thrust_map", THRUST_MAPS)
def test_the_two_directions_are_inverse(thrust_map):
    for thrust in np.linspace(0.0, 1.0, 101):
        accel = thrust_map.accel_from_thrust(thrust)
        assert thrust_map.thrust_from_accel(accel) == pytest.approx(thrust, abs=1e-12)
    lo, hi = thrust_map.accel_at_zero_mps2, thrust_map.accel_at_full_mps2
    accels = np.linspace(lo, hi, 101)
    for accel in accels:
        thrust = thrust_map.thrust_from_accel(accel)
        assert 0.0 <= thrust <= 1.0
        assert thrust_map.accel_from_thrust(thrust) == pytest.approx(accel, abs=1e-12)
    thrusts = [thrust_map.thrust_from_accel(a) for a in accels]
    assert all(np.diff(thrusts) > 0.0)


@pytest.mark.parametrize("thrust_map", THRUST_MAPS)
def test_outside_the_range_it_saturates(thrust_map):
    lo, hi = thrust_map.accel_at_zero_mps2, thrust_map.accel_at_full_mps2
    assert thrust_map.thrust_from_accel(hi + 5.0) == 1.0
    assert thrust_map.thrust_from_accel(1e9) == 1.0
    assert thrust_map.thrust_from_accel(lo - 5.0) == 0.0
    assert thrust_map.thrust_from_accel(-1e9) == 0.0
    assert thrust_map.accel_from_thrust(1.5) == pytest.approx(hi)
    assert thrust_map.accel_from_thrust(-0.2) == pytest.approx(lo)


@pytest.mark.parametrize(
    ("trim", "at_zero", "at_full", "match"),
    [
        pytest.param(0.0, -10.0, 10.0, r"trim must lie in \(0, 1\), found 0\.0", id="trim-0"),
        pytest.param(1.0, -10.0, 10.0, r"trim must lie in \(0, 1\), found 1\.0", id="trim-1"),
        pytest.param(-0.1, -10.0, 10.0, "trim", id="trim-negative"),
        pytest.param(1.5, -10.0, 10.0, "trim", id="trim-above-1"),
        pytest.param(math.nan, -10.0, 10.0, "trim", id="trim-nan"),
        pytest.param(0.5, 0.0, 10.0, "accel_at_zero_mps2 < 0 < accel_at_full_mps2", id="zero-at-0"),
        pytest.param(0.5, 5.0, 10.0, "found 5.0 and 10.0", id="positive-at-0"),
        pytest.param(
            0.5, -10.0, 0.0, "accel_at_zero_mps2 < 0 < accel_at_full_mps2", id="zero-at-1"
        ),
        pytest.param(0.5, -10.0, -5.0, "found -10.0 and -5.0", id="negative-at-1"),
        pytest.param(0.5, 10.0, -10.0, "accel_at_zero_mps2 < 0", id="signs-swapped"),
        pytest.param(0.5, math.nan, 10.0, "accel_at_zero_mps2", id="nan-at-0"),
        pytest.param(0.5, -10.0, math.nan, "accel_at_full_mps2", id="nan-at-1"),
    ],
)
def test_invalid_thrust_maps_are_rejected(trim, at_zero, at_full, match):
    with pytest.raises(ValueError, match=match):
        ThrustMap(trim, at_zero, at_full)


def test_a_thrust_map_can_be_built_from_the_mission_section():
    from fixedwing.mission import Thrust

    section = Thrust()
    thrust_map = ThrustMap(**section.model_dump())
    assert thrust_map.accel_from_thrust(section.trim) == 0.0


# --------------------------------------------------------------------------------------
# Waypoint path

# North 100 m, east 200 m, up 50 m: three segments of 100, 200 and 50 m, at 10 m/s.
CORNERS = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 200.0, 0.0], [100.0, 200.0, -50.0]])


@pytest.fixture
def path() -> WaypointPath:
    return WaypointPath(CORNERS, 10.0)


@pytest.mark.parametrize(
    ("t_s", "position", "velocity"),
    [
        pytest.param(0.0, (0, 0, 0), (10, 0, 0), id="start"),
        pytest.param(-5.0, (0, 0, 0), (10, 0, 0), id="before-start-holds-the-start"),
        pytest.param(5.0, (50, 0, 0), (10, 0, 0), id="first-segment"),
        pytest.param(10.0, (100, 0, 0), (0, 10, 0), id="first-corner-takes-the-next-direction"),
        pytest.param(20.0, (100, 100, 0), (0, 10, 0), id="second-segment"),
        pytest.param(29.9, (100, 199, 0), (0, 10, 0), id="just-before-second-corner"),
        pytest.param(30.0, (100, 200, 0), (0, 0, -10), id="second-corner"),
        pytest.param(35.0, (100, 200, -50), (0, 0, -10), id="last-waypoint"),
        pytest.param(40.0, (100, 200, -100), (0, 0, -10), id="beyond-the-last-waypoint"),
        pytest.param(1000.0, (100, 200, -9700), (0, 0, -10), id="far-beyond"),
    ],
)
def test_reference_along_a_multi_segment_path(path, t_s, position, velocity):
    p, v, a = path.reference(t_s)
    assert p.shape == v.shape == a.shape == (3,)
    assert p == pytest.approx(np.array(position, dtype=float), abs=1e-9)
    assert v == pytest.approx(np.array(velocity, dtype=float), abs=1e-12)
    assert np.all(a == 0.0)


def test_the_reference_position_is_continuous_across_corners(path):
    for corner_t_s in (10.0, 30.0, 35.0):
        before, _, _ = path.reference(corner_t_s - 1e-6)
        after, _, _ = path.reference(corner_t_s + 1e-6)
        assert np.linalg.norm(after - before) < 1e-4


def test_the_reference_moves_at_the_path_speed(path):
    for t_s in np.linspace(0.0, 50.0, 37):
        _, v, _ = path.reference(t_s)
        assert np.linalg.norm(v) == pytest.approx(10.0)


def test_a_two_waypoint_path_in_any_direction():
    path = WaypointPath(np.array([[10.0, -20.0, -100.0], [13.0, -16.0, -100.0]]), 5.0)
    p, v, _ = path.reference(2.0)
    assert v == pytest.approx([3.0, 4.0, 0.0])
    assert p == pytest.approx([16.0, -12.0, -100.0])  # 10 m along, past the end


@pytest.mark.parametrize(
    ("point", "distance"),
    [
        pytest.param((50, 0, 0), 0.0, id="on-the-first-segment"),
        pytest.param((100, 0, 0), 0.0, id="on-a-corner"),
        pytest.param((100, 150, 0), 0.0, id="on-the-second-segment"),
        pytest.param((50, 30, 0), 30.0, id="beside-the-first-segment"),
        pytest.param((50, 0, -40), 40.0, id="above-the-first-segment"),
        pytest.param((130, 120, 0), 30.0, id="beside-the-second-segment"),
        pytest.param((90, 10, 0), 10.0, id="inside-a-corner"),
        pytest.param((110, -10, 0), math.hypot(10, 10), id="outside-a-corner"),
        pytest.param((-30, 0, 40), 50.0, id="before-the-start-is-not-extended"),
        pytest.param((100, 200, -1000), 0.0, id="on-the-extended-last-segment"),
        pytest.param((103, 204, -1000), 5.0, id="beside-the-extended-last-segment"),
        pytest.param((100, 200, 20), 20.0, id="behind-the-last-segment"),
    ],
)
def test_distance_to_the_path(path, point, distance):
    assert path.distance_m(np.array(point, dtype=float)) == pytest.approx(distance, abs=1e-9)


def test_distance_to_a_path_that_returns_on_itself():
    loop = WaypointPath(np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), 10.0)
    assert loop.distance_m(np.array([50.0, 7.0, 0.0])) == pytest.approx(7.0)
    assert loop.distance_m(np.array([-20.0, 0.0, 0.0])) == pytest.approx(0.0)  # extended ray


def test_the_path_copies_its_waypoints():
    corners = CORNERS.copy()
    path = WaypointPath(corners, 10.0)
    corners[1] = [500.0, 500.0, 500.0]
    assert path.reference(10.0)[0] == pytest.approx([100.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("waypoints", "speed_mps", "match"),
    [
        pytest.param([[0, 0, 0]], 10.0, "at least two NED waypoints", id="one-waypoint"),
        pytest.param(np.zeros((0, 3)), 10.0, "at least two NED waypoints", id="no-waypoints"),
        pytest.param([[0, 0], [1, 1]], 10.0, "at least two NED waypoints", id="two-dimensional"),
        pytest.param([0, 0, 0, 1, 1, 1], 10.0, "at least two NED waypoints", id="flat-list"),
        pytest.param(
            [[0, 0, 0], [1, 0, 0], [1, 0, 0]], 10.0, "consecutive waypoints", id="repeated"
        ),
        pytest.param([[5, 5, 5], [5, 5, 5]], 10.0, "consecutive waypoints", id="both-equal"),
        pytest.param([[0, 0, 0], [1, 0, 0]], 0.0, "speed must be positive", id="zero-speed"),
        pytest.param([[0, 0, 0], [1, 0, 0]], -1.0, "speed must be positive", id="negative-speed"),
        pytest.param([[0, 0, 0], [1, 0, 0]], math.nan, "speed must be positive", id="nan-speed"),
    ],
)
def test_invalid_paths_are_rejected(waypoints, speed_mps, match):
    with pytest.raises(ValueError, match=match):
        WaypointPath(np.asarray(waypoints, dtype=float), speed_mps)


@pytest.mark.parametrize("origin", ORIGINS)
def test_the_origin_placing_a_point_is_found_again(origin):
    """``placing`` inverts ``to_geodetic``: home at (x, y, z) gives back the frame's origin."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        offset = rng.uniform(-5000.0, 5000.0, size=3) * np.array([1.0, 1.0, 0.05])
        home = origin.to_geodetic(offset)
        found = GeodeticOrigin.placing(*home, offset)
        assert np.abs(found.to_ned(origin.lat_deg, origin.lon_deg, origin.alt_m)).max() < 1e-4
        assert np.abs(found.to_ned(*home) - offset).max() < 1e-4
    assert GeodeticOrigin.placing(origin.lat_deg, origin.lon_deg, origin.alt_m, np.zeros(3)).to_ned(
        origin.lat_deg, origin.lon_deg, origin.alt_m
    ) == pytest.approx(np.zeros(3), abs=1e-6)
