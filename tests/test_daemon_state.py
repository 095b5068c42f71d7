"""The daemon's view of the world, message by message: traffic table, own state, core holds.

Every message here is built by the mock autopilot's own encoders
(:mod:`sim_autopilot.telemetry`) and crosses a real MAVLink 2 pack and parse, so
the daemon's parts see the integers and float32 values a socket would give them.
"""

import json
import math
import struct
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.geodesy import GeodeticOrigin
from fixedwing.mission import load_mission
from fixedwing.thrust import ThrustMap
from rta.barriers.base import BarrierRow, RowBlock
from rta.daemon.core import STATUSTEXT_BYTES, RTACore, _short_names
from rta.daemon.echo_check import EchoCheck
from rta.daemon.logs import InterventionLog
from rta.daemon.own_state import CLOCK_JUMP_SILENCE_S, OwnState
from rta.daemon.traffic import TrafficTable
from rta.filter.nearby import SECOND_POSITION
from rta.filter.safety_filter import FilterResult
from sim_autopilot import telemetry
from sim_autopilot.offboard import OffboardGate
from tests.support.wire import over_the_wire

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
ENCODER = mavlink2.MAVLink(None, 1, 1)
ICAO = 0xB20001


def adsb(position_ned_m, velocity_ned_mps, origin, icao=ICAO, **fields):
    """An ADSB_VEHICLE from the autopilot's encoder, with ``fields`` overwritten, parsed back."""
    msg = telemetry.adsb_vehicle(
        ENCODER,
        icao,
        "TEST",
        np.asarray(position_ned_m, dtype=float),
        np.asarray(velocity_ned_mps, dtype=float),
        origin,
    )
    for name, value in fields.items():
        setattr(msg, name, value)
    return over_the_wire(msg)


def table_at(origin, max_tracks=8, timeout_s=5.0):
    table = TrafficTable(max_tracks, timeout_s)
    table.set_origin(origin)
    return table


def only_track(table, t_s):
    snapshot = table.snapshot(t_s)
    assert len(snapshot) == 1, f"expected one track, found {len(snapshot)}"
    return snapshot.position_ned_m[0], snapshot.velocity_ned_mps[0]


# --------------------------------------------------------------------------------------
# Traffic table: geodesy, velocity, prediction

ORIGINS = [
    pytest.param(GeodeticOrigin(47.3977, 8.5456, 488.0), id="uav-configs"),
    pytest.param(GeodeticOrigin(13.0213, 77.5670, 900.0), id="reference-mission"),
    pytest.param(GeodeticOrigin(-33.95, 151.18, 6.0), id="southern-hemisphere"),
    pytest.param(GeodeticOrigin(52.0, 179.95, 20.0), id="antimeridian"),
    pytest.param(GeodeticOrigin(69.5, -20.0, 0.0), id="arctic"),
]


@pytest.mark.parametrize("origin", ORIGINS)
def test_adsb_fields_round_trip_to_the_track_within_ten_centimetres_at_10_km(origin):
    for bearing_deg in range(0, 360, 45):
        b = math.radians(bearing_deg)
        for down_m in (150.0, 0.0, -150.0, -3000.0):
            position = np.array([10_000.0 * math.cos(b), 10_000.0 * math.sin(b), down_m])
            table = table_at(origin)
            assert table.offer(adsb(position, [0, 0, 0], origin), 1.0, None) is None
            track, _ = only_track(table, 1.0)
            error = np.linalg.norm(track - position)
            assert error < 0.1, f"bearing {bearing_deg} deg, d {down_m} m: {error:.3f} m off"


@pytest.mark.parametrize(
    "velocity",
    [(20.0, 0.0, 0.0), (0.0, -25.0, 0.0), (-14.7, 3.2, 0.0), (10.0, 10.0, -4.0), (0.0, 30.0, 6.5),
     (-180.0, -20.0, 12.0), (0.0, 0.0, -3.0)],
)  # fmt: skip
def test_velocity_from_heading_and_speeds_with_vertical_speed_positive_up(velocity):
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    msg = adsb([500.0, -200.0, -150.0], velocity, origin)
    vn, ve, vd = velocity
    assert msg.ver_velocity == round(-vd * 100.0), "ADS-B vertical speed is positive up, cm/s"
    assert msg.hor_velocity == round(math.hypot(vn, ve) * 100.0)
    table = table_at(origin)
    assert table.offer(msg, 0.0, None) is None
    _, track_velocity = only_track(table, 0.0)
    # heading in cdeg and speeds in cm/s: a few mm/s of quantisation
    np.testing.assert_allclose(track_velocity, velocity, atol=0.02)
    assert track_velocity[2] == pytest.approx(vd, abs=0.005)


def test_tracks_are_predicted_to_the_present_with_constant_velocity():
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    position = np.array([300.0, 441.0, -150.3])
    velocity = np.array([1.5, -14.7, 2.0])
    table = table_at(origin)
    assert table.offer(adsb(position, velocity, origin), 10.0, None) is None
    for t_s in (10.0, 10.5, 12.0, 14.9):
        track, track_velocity = only_track(table, t_s)
        np.testing.assert_allclose(track, position + (t_s - 10.0) * velocity, atol=0.1)
        np.testing.assert_allclose(track_velocity, velocity, atol=0.02)


def test_time_since_last_contact_dates_the_report_back():
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    position = np.array([0.0, 1000.0, -150.0])
    velocity = np.array([0.0, -20.0, 0.0])
    table = table_at(origin)
    assert table.offer(adsb(position, velocity, origin, tslc=2), 10.0, None) is None
    track, _ = only_track(table, 10.0)  # the report is 2 s old: the aircraft has moved on
    np.testing.assert_allclose(track, position + 2.0 * velocity, atol=0.1)


def test_tracks_expire_after_the_track_timeout():
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    table = table_at(origin, timeout_s=5.0)
    assert table.offer(adsb([0, 500, -150], [0, -10, 0], origin), 2.0, None) is None
    assert table.offer(adsb([0, 900, -150], [0, -10, 0], origin, icao=ICAO + 1), 4.0, None) is None
    assert len(table.snapshot(6.9)) == 2
    assert len(table.snapshot(7.1)) == 1, "a track past its time-out must not be predicted"
    assert table.expire(6.9) == 0 and len(table) == 2
    assert table.expire(7.1) == 1 and len(table) == 1
    assert table.snapshot(7.1).icao.tolist() == [ICAO + 1]
    # the same address heard again is a fresh track in the freed slot
    assert table.offer(adsb([0, 400, -150], [0, -10, 0], origin), 8.0, None) is None
    assert table.expire(9.5) == 1 and table.snapshot(9.5).icao.tolist() == [ICAO]


def test_a_report_refreshes_its_track_instead_of_adding_one():
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    table = table_at(origin)
    for t_s, east in ((0.0, 1000.0), (0.5, 990.0), (1.0, 980.0)):
        assert table.offer(adsb([0, east, -150], [0, -20, 0], origin), t_s, None) is None
    track, _ = only_track(table, 1.0)
    assert track[1] == pytest.approx(980.0, abs=0.1)
    assert table.accepted == 3


# --------------------------------------------------------------------------------------
# Traffic table: the bound on tracks and who gets a slot


def test_the_number_of_tracks_is_bounded_and_far_tracks_cannot_push_out_a_near_one():
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    own = np.array([0.0, 0.0, -150.0])
    table = table_at(origin, max_tracks=3)
    near = {ICAO + i: [0.0, 200.0 + 100.0 * i, -150.0] for i in range(3)}
    for icao, position in near.items():
        assert table.offer(adsb(position, [0, -10, 0], origin, icao=icao), 1.0, own) is None
    flood = [ICAO + 100 + i for i in range(50)]
    for i, icao in enumerate(flood):
        far = [20_000.0 * math.cos(i), 20_000.0 * math.sin(i), -150.0]
        assert table.offer(adsb(far, [0, 0, 0], origin, icao=icao), 1.0, own) == "table_full"
    assert len(table) == 3
    assert sorted(table.snapshot(1.0).icao.tolist()) == sorted(near)
    assert table.rejected["table_full"] == 50

    # a newcomer nearer than the farthest track takes that track's slot
    assert table.offer(adsb([0, 50, -150], [0, 0, 0], origin, icao=ICAO + 9), 1.0, own) is None
    assert sorted(table.snapshot(1.0).icao.tolist()) == [ICAO, ICAO + 1, ICAO + 9]
    assert table.rejected["evicted_far_track"] == 1
    # the evicted address is just another far newcomer now
    reason = table.offer(adsb(near[ICAO + 2], [0, 0, 0], origin, icao=ICAO + 2), 1.0, own)
    assert reason == "table_full"


def test_a_full_table_without_own_position_takes_no_newcomer():
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    table = table_at(origin, max_tracks=2)
    for i in range(2):
        far = adsb([0, 5000, -150], [0, 0, 0], origin, icao=ICAO + i)
        assert table.offer(far, 0.0, None) is None
    near = adsb([0, 10, -150], [0, 0, 0], origin, icao=ICAO + 5)
    assert table.offer(near, 0.0, None) == "table_full"


def test_a_full_table_first_drops_expired_tracks():
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    own = np.array([0.0, 0.0, -150.0])
    table = table_at(origin, max_tracks=2, timeout_s=5.0)
    assert table.offer(adsb([0, 100, -150], [0, 0, 0], origin, icao=ICAO), 0.0, own) is None
    assert table.offer(adsb([0, 200, -150], [0, 0, 0], origin, icao=ICAO + 1), 4.0, own) is None
    far = adsb([0, 9000, -150], [0, 0, 0], origin, icao=ICAO + 2)
    assert table.offer(far, 6.0, own) is None, "the expired near track must make room"
    assert sorted(table.snapshot(6.0).icao.tolist()) == [ICAO + 1, ICAO + 2]
    assert table.rejected["evicted_far_track"] == 0


def test_expiring_tracks_between_live_ones_keeps_the_live_ones():
    # the second and the last of 5 go stale together: every live track survives the compaction
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    table = table_at(origin, max_tracks=5, timeout_s=5.0)
    heard = {ICAO: 4.0, ICAO + 1: 0.0, ICAO + 2: 4.0, ICAO + 3: 4.0, ICAO + 4: 0.0}
    for i, (icao, t_s) in enumerate(heard.items()):
        report = adsb([0, 1000 + 100 * i, -150], [0, -10, 0], origin, icao=icao)
        assert table.offer(report, t_s, None) is None
    assert table.expire(6.0) == 2
    snapshot = table.snapshot(6.0)
    assert sorted(snapshot.icao.tolist()) == [ICAO, ICAO + 2, ICAO + 3]
    for icao, east in zip(snapshot.icao.tolist(), snapshot.position_ned_m[:, 1], strict=True):
        i = icao - ICAO
        assert east == pytest.approx(1000 + 100 * i - 10 * (6.0 - 4.0), abs=0.2)


def test_tracks_stay_right_through_a_long_mix_of_reports_expiries_and_evictions():
    # a reference model (the last report per address) against the table's compacted rows
    origin = GeodeticOrigin(47.3977, 8.5456, 488.0)
    own = np.array([0.0, 0.0, -150.0])
    timeout_s = 3.0
    table = table_at(origin, max_tracks=6, timeout_s=timeout_s)
    rng = np.random.default_rng(11)
    last: dict[int, tuple[float, np.ndarray, np.ndarray]] = {}  # icao -> (stamp, p, v)
    starts = [np.array([*rng.uniform(-3_000.0, 3_000.0, 2), -150.0]) for _ in range(12)]
    velocities = [np.array([*rng.uniform(-30.0, 30.0, 2), 0.0]) for _ in range(12)]
    t_s = 0.0
    expiries = 0
    for _ in range(2_000):
        t_s += float(rng.uniform(0.0, 0.4))
        if rng.uniform() < 0.03:
            expired = table.expire(t_s)
            stale = [icao for icao, (stamp, _, _) in last.items() if t_s - stamp > timeout_s]
            assert expired == len(stale)
            for icao in stale:
                del last[icao]
            expiries += len(stale)
            continue
        index = int(rng.integers(0, 12))
        icao = ICAO + index
        # each address is one aircraft, reported with up to 50 m of error
        velocity = velocities[index]
        position = starts[index] + t_s * velocity + np.array([*rng.uniform(-50, 50, 2), 0.0])
        msg = adsb(position, velocity, origin, icao=icao)
        newcomer_to_a_full_table = icao not in last and len(last) == 6
        reason = table.offer(msg, t_s, own)
        if newcomer_to_a_full_table:  # the table first drops what has expired
            for gone in [i for i, (stamp, _, _) in last.items() if t_s - stamp > timeout_s]:
                del last[gone]
                expiries += 1
        if reason is None:
            if len(last) == 6 and icao not in last:  # still full: the farthest made room
                del last[max(last, key=lambda i: np.linalg.norm(last[i][1] - own))]
            last[icao] = (t_s, *only_row(table, icao, t_s))
        else:
            assert reason == "table_full" and icao not in last
        assert len(table) == len(last)
        snapshot = table.snapshot(t_s)
        fresh = {i for i, (stamp, _, _) in last.items() if t_s - stamp <= timeout_s}
        assert set(snapshot.icao.tolist()) == fresh
        for i, p, v in zip(
            snapshot.icao.tolist(), snapshot.position_ned_m, snapshot.velocity_ned_mps, strict=True
        ):
            stamp, p0, v0 = last[i]
            assert np.allclose(p, p0 + (t_s - stamp) * v0, atol=1e-6)
            assert np.allclose(v, v0, atol=1e-9)
    # every path was taken: expiries, evictions of the farthest, refusals of a full table
    assert expiries > 0
    assert table.rejected["evicted_far_track"] > 0 and table.rejected["table_full"] > 0
    assert table.degraded["two_positions"] == 0, "each address flies as one aircraft"


def only_row(table, icao, t_s):
    """The stored position and velocity of ``icao`` right after it was offered at ``t_s``."""
    snapshot = table.snapshot(t_s)
    (row,) = np.flatnonzero(snapshot.icao == icao)
    return snapshot.position_ned_m[row].copy(), snapshot.velocity_ned_mps[row].copy()


# --------------------------------------------------------------------------------------
# Traffic table: rejections, counted by reason

ORIGIN = GeodeticOrigin(47.3977, 8.5456, 488.0)
FLAGS = telemetry.ADSB_FLAGS
NO_COORDS = FLAGS & ~mavlink2.ADSB_FLAGS_VALID_COORDS
NO_ALTITUDE = FLAGS & ~mavlink2.ADSB_FLAGS_VALID_ALTITUDE
BAD_REPORTS = [
    pytest.param({"flags": NO_COORDS}, "invalid_flags", id="no-coords"),
    pytest.param({"flags": NO_ALTITUDE}, "invalid_flags", id="no-alt"),
    pytest.param({"flags": 0}, "invalid_flags", id="no-flags"),
    pytest.param({"lat": 2_000_000_000}, "lat_lon_out_of_range", id="lat-200deg"),
    pytest.param({"lat": -910_000_000}, "lat_lon_out_of_range", id="lat-minus-91deg"),
    pytest.param({"lon": 1_800_000_001}, "lat_lon_out_of_range", id="lon-beyond-180"),
    pytest.param({"altitude": 60_000_000}, "altitude_out_of_range", id="alt-60km"),
    pytest.param({"altitude": -2_000_000}, "altitude_out_of_range", id="alt-minus-2km"),
    pytest.param({"ICAO_address": 0x1000000}, "bad_icao", id="icao-25-bits"),
    pytest.param({"tslc": 6}, "too_old", id="tslc-beyond-timeout"),
    pytest.param({"tslc": 255}, "too_old", id="tslc-max"),
]  # fmt: skip


@pytest.mark.parametrize(("fields", "reason"), BAD_REPORTS)
def test_impossible_reports_are_rejected_and_counted_by_reason(fields, reason):
    table = table_at(ORIGIN, timeout_s=5.0)
    msg = adsb([0, 500, -150], [0, -14.7, 0], ORIGIN, **fields)
    assert table.offer(msg, 10.0, None) == reason
    assert table.rejected == Counter({reason: 1})
    assert len(table) == 0 and table.accepted == 0


def test_reports_before_the_origin_is_known_are_rejected():
    table = TrafficTable(8, 5.0)
    assert table.offer(adsb([0, 500, -150], [0, -14.7, 0], ORIGIN), 1.0, None) == "no_origin"
    assert table.rejected == Counter({"no_origin": 1})


def test_reports_before_the_vehicle_clock_is_known_are_rejected():
    """GPS_GLOBAL_ORIGIN has no time stamp: a report right after it had nothing to be
    stamped with (minus infinity), and the address's next report was refused as a third
    position (a black-box audit)."""
    table = table_at(ORIGIN)
    msg = adsb([0, 500, -150], [0, -14.7, 0], ORIGIN)
    assert table.offer(msg, -math.inf, None) == "no_clock"
    assert table.rejected == Counter({"no_clock": 1}) and len(table) == 0
    assert table.offer(msg, 0.2, None) is None and len(table) == 1


def test_a_bad_report_before_the_vehicle_clock_is_counted_and_not_reported():
    """Refused for its own fields before any time-stamped message: no 2 s report clock yet."""
    core = RTACore(load_mission(MISSION_PATH))
    for msg in origin_messages():
        core.handle(msg)
    assert core.handle(adsb([0, 500, -150], [0, -14.7, 0], ORIGIN, flags=0)) == []
    assert core.counters["adsb_invalid_flags"] == 1


@pytest.mark.parametrize(
    ("flags", "text"),
    [
        (NO_ALTITUDE, "RTA ignoring ADS-B B20001: no altitude"),
        (NO_COORDS, "RTA ignoring ADS-B B20001: no position"),
        (0, "RTA ignoring ADS-B B20001: no position or altitude"),
    ],
)
def test_a_report_refused_for_its_flags_says_what_it_lacks(flags, text, caplog):
    """invalid_flags did not say that an aircraft without altitude is not avoided at all."""
    core = ready_core()
    replies = core.handle(adsb([0, 500, -150], [0, -25.0, 0], ORIGIN, flags=flags))
    assert [m.text for m in replies] == [text]
    assert core.counters["adsb_invalid_flags"] == 1
    assert any("not avoided" in r.getMessage() for r in caplog.records)


def test_a_report_without_velocity_is_kept_still_and_counted():
    table = table_at(ORIGIN)
    flags = FLAGS & ~mavlink2.ADSB_FLAGS_VALID_VELOCITY
    msg = adsb([0, 500, -150], [0, -14.7, 2.0], ORIGIN, flags=flags, heading=40000)
    assert table.offer(msg, 1.0, None) is None, "heading is not checked when it is not valid"
    _, velocity = only_track(table, 1.0)
    np.testing.assert_allclose(velocity, [0.0, 0.0, 2.0], atol=0.005)  # descending
    assert table.degraded == Counter({"no_velocity": 1})


@pytest.mark.parametrize(
    ("second_s", "second_ne", "expected_ne"),
    [
        pytest.param(2.0, [-30.0, 475.0], [-30.0, -25.0], id="1-s-later"),
        pytest.param(3.5, [30.0, 400.0], [12.0, -40.0], id="2.5-s-later"),
        pytest.param(1.2, [0.0, 490.0], [0.0, 0.0], id="too-soon"),
        pytest.param(7.0, [0.0, 400.0], [0.0, 0.0], id="beyond-the-time-out"),
    ],
)
def test_a_track_without_velocity_takes_its_horizontal_velocity_from_its_reports(
    second_s, second_ne, expected_ne
):
    """Positions only (no heading or speed flags): the track moves as its reports do.

    Standing still between reports, such an intruder came within 26.7 m of a 30 m
    radius (a PX4-like client's audit). Two reports less than 0.5 s apart, or further
    apart than the track time-out (5 s), give nothing.
    """
    table = table_at(ORIGIN)
    flags = FLAGS & ~(mavlink2.ADSB_FLAGS_VALID_VELOCITY | mavlink2.ADSB_FLAGS_VALID_HEADING)
    assert table.offer(adsb([0, 500, -150], [0, 0, 0], ORIGIN, flags=flags), 1.0, None) is None
    second = adsb([*second_ne, -150], [0, 0, 3.0], ORIGIN, flags=flags)
    assert table.offer(second, second_s, None) is None
    _, velocity = only_track(table, second_s)
    np.testing.assert_allclose(velocity, [*expected_ne, 3.0], atol=0.01)  # its own climb
    estimated = expected_ne != [0.0, 0.0]
    assert table.degraded["velocity_from_track"] == (1 if estimated else 0)


def test_a_reported_velocity_is_not_replaced_by_the_tracks():
    table = table_at(ORIGIN)
    table.offer(adsb([0, 500, -150], [0, -20.0, 0], ORIGIN), 1.0, None)
    table.offer(adsb([0, 470, -150], [0, -20.0, 0], ORIGIN), 2.0, None)
    _, velocity = only_track(table, 2.0)
    np.testing.assert_allclose(velocity, [0.0, -20.0, 0.0], atol=0.01)
    assert "velocity_from_track" not in table.degraded


@pytest.mark.parametrize(
    ("fields", "kept", "problem"),
    [
        pytest.param({"heading": 36000}, [0.0, 0.0, -2.0], "heading_out_of_range", id="hdg-36000"),
        pytest.param({"heading": 65535}, [0.0, 0.0, -2.0], "heading_out_of_range", id="hdg-max"),
        pytest.param({"hor_velocity": 65535}, [0.0, 0.0, -2.0], "speed_out_of_range", id="655mps"),
        pytest.param(
            {"ver_velocity": 32767}, [0.0, -14.7, 0.0], "vertical_speed_out_of_range", id="up-327"
        ),
        pytest.param(
            {"ver_velocity": -20000}, [0.0, -14.7, 0.0], "vertical_speed_out_of_range", id="dn-200"
        ),
    ],
)  # fmt: skip
def test_a_report_with_an_impossible_velocity_keeps_its_position(fields, kept, problem):
    """A receiver's "unknown" heading or speed must not hide an aircraft whose position is
    good: the track is kept at zero velocity in that plane, like one without velocity."""
    table = table_at(ORIGIN)
    msg = adsb([0, 500, -150], [0, -14.7, -2.0], ORIGIN, **fields)
    assert table.offer(msg, 1.0, None) is None
    position, velocity = only_track(table, 1.0)
    np.testing.assert_allclose(position, [0, 500, -150], atol=0.05)
    np.testing.assert_allclose(velocity, kept, atol=0.005)
    assert table.degraded == Counter({problem: 1})
    assert not table.rejected


def test_a_pressure_altitude_is_used_as_it_is_and_counted():
    table = table_at(ORIGIN)
    qnh = mavlink2.ADSB_ALTITUDE_TYPE_PRESSURE_QNH
    pressure = adsb([0, 500, -150], [0, -14.7, 0], ORIGIN, altitude_type=qnh)
    assert table.offer(pressure, 1.0, None) is None, "kept"
    geometric = adsb([0, 500, -150], [0, -14.7, 0], ORIGIN, icao=ICAO + 1)
    assert table.offer(geometric, 1.0, None) is None
    assert table.degraded == Counter({"pressure_altitude": 1}), "the geometric one is not counted"
    positions = table.snapshot(1.0).position_ned_m
    np.testing.assert_allclose(positions[0], positions[1], atol=1e-9)


def test_the_core_counts_traffic_rejections_by_reason():
    """Every rejection is counted; the first is reported on the link (then one per 2 s)."""
    core = ready_core()
    replies = []
    for fields, count in (
        ({"altitude": -2_000_000}, 2),
        ({"lat": 2_000_000_000}, 1),
        ({"tslc": 50}, 3),
    ):
        for _ in range(count):
            replies += core.handle(adsb([0, 500, -150], [0, -14.7, 0], ORIGIN, **fields))
    assert [(m.severity, m.text) for m in replies] == [
        (mavlink2.MAV_SEVERITY_WARNING, f"RTA ignoring ADS-B {ICAO:06X}: altitude_out_of_range")
    ]
    spoofed = adsb([0, 500, -150], [0, -14.7, 0], ORIGIN)
    assert core.handle(over_the_wire(spoofed, system_id=2, component_id=1)) == []
    assert core.counters["adsb_altitude_out_of_range"] == 2
    assert core.counters["adsb_lat_lon_out_of_range"] == 1
    assert core.counters["adsb_too_old"] == 3
    assert core.counters["spoofed_source"] == 1
    assert len(core.traffic) == 0


# --------------------------------------------------------------------------------------
# Own state


def attitude(t_ms, roll=0.0, pitch=0.0, yaw=1.57):
    return over_the_wire(ENCODER.attitude_encode(t_ms, roll, pitch, yaw, 0.0, 0.0, 0.0))


def position(t_ms, x=0.0, y=0.0, z=-150.0):
    return over_the_wire(ENCODER.local_position_ned_encode(t_ms, x, y, z, 0.0, 25.0, 0.0))


def vfr_hud(airspeed=25.0):
    return over_the_wire(ENCODER.vfr_hud_encode(airspeed, airspeed, 90, 45, 638.0, 0.0))


@pytest.mark.parametrize(
    ("msg", "reason"),
    [
        (attitude(1000, roll=math.nan), "attitude_non_finite"),
        (attitude(1000, yaw=math.inf), "attitude_non_finite"),
        (attitude(1000, pitch=1.6), "attitude_out_of_range"),
        (attitude(1000, roll=-3.2), "attitude_out_of_range"),
        (attitude(1000, yaw=1e30), "attitude_out_of_range"),
        (attitude(1000, yaw=-100.0), "attitude_out_of_range"),
        (position(1000, x=math.nan), "position_non_finite"),
        (position(1000, z=-math.inf), "position_non_finite"),
        (position(1000, y=2.0e7), "position_out_of_range"),
        # 1,000 km below the ground (an audit: the RTA commanded a full climb for it)
        (position(1000, z=1.0e6), "position_out_of_range"),
        (position(1000, z=-7.1e4), "position_out_of_range"),
        (
            over_the_wire(ENCODER.local_position_ned_encode(1000, 0, 0, -150, math.nan, 0, 0)),
            "velocity_non_finite",
        ),
        (
            over_the_wire(ENCODER.local_position_ned_encode(1000, 0, 0, -150, 0, 0, 1500.0)),
            "velocity_out_of_range",
        ),
        (vfr_hud(math.nan), "airspeed_non_finite"),
        (vfr_hud(math.inf), "airspeed_non_finite"),
        (vfr_hud(-1.0), "airspeed_out_of_range"),
        (vfr_hud(5000.0), "airspeed_out_of_range"),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_impossible_own_state_is_rejected_and_counted(msg, reason):
    own = OwnState()
    for good in (attitude(900), position(900), vfr_hud()):
        assert own.offer(good)
    before = own.sample(0.9)
    assert not own.offer(msg)
    assert own.rejected == Counter({reason: 1})
    after = own.sample(0.9)
    np.testing.assert_array_equal(after.x, before.x)  # the last good value is kept
    assert np.all(np.isfinite(after.x))


def test_an_own_position_up_to_70_km_above_or_below_the_origin_is_believed():
    own = OwnState()
    for t_ms, z in ((1000, -6.9e4), (1100, 6.9e4), (1200, -150.0)):
        assert own.offer(position(t_ms, z=z))
    assert not own.rejected


def test_the_sample_is_as_old_as_its_oldest_part():
    own = OwnState()
    assert own.sample(0.0) is None
    own.check_time(1000)
    assert own.offer(position(1000, x=10.0))
    assert own.sample(1.0) is None, "no attitude and no airspeed yet"
    own.check_time(1200)
    assert own.offer(attitude(1200, roll=0.1))
    own.check_time(1300)
    assert own.offer(vfr_hud(24.0))  # VFR_HUD has no time: the latest vehicle time seen
    sample = own.sample(1.5)
    # the position (at 1.0 s, moving east at 25 m/s) is carried to 1.5 s
    np.testing.assert_allclose(sample.x, [10.0, 12.5, -150.0, 0.1, 0.0, 1.57, 24.0], atol=1e-6)
    assert sample.age_s == pytest.approx(0.5)
    own.check_time(1500)
    assert own.offer(position(1500, x=20.0))
    assert own.sample(1.5).age_s == pytest.approx(0.3)  # now the attitude is the oldest


def test_the_position_is_carried_to_the_setpoints_time_along_its_velocity():
    """Position at 2 Hz, attitude and setpoints at 50 Hz (an autopilot whose position
    stream is set to a low rate): the aircraft is where its velocity has taken it."""
    own = OwnState()
    own.check_time(2000)
    velocity = (3.0, 24.0, -1.5)  # NED, climbing
    msg = ENCODER.local_position_ned_encode(2000, 100.0, 200.0, -150.0, *velocity)
    assert own.offer(over_the_wire(msg))
    for t_ms in range(2000, 2500, 20):
        own.check_time(t_ms)
        assert own.offer(attitude(t_ms))
        assert own.offer(vfr_hud(24.2))
        sample = own.sample(t_ms / 1000.0)
        dt = (t_ms - 2000) / 1000.0
        expected = [100.0 + 3.0 * dt, 200.0 + 24.0 * dt, -150.0 - 1.5 * dt]
        np.testing.assert_allclose(sample.x[:3], expected, atol=1e-4)
        assert sample.age_s == pytest.approx(dt)
    np.testing.assert_allclose(own.position_ned_m, [100.0, 200.0, -150.0], atol=1e-4)


def test_an_autopilot_reboot_resets_the_clock_and_drops_the_state():
    """A reboot is believed after CLOCK_JUMP_CONFIRMATIONS messages on the new clock and
    CLOCK_JUMP_SILENCE_S without the old one; a single old-stamped message is refused."""
    wall_s = [0.0]
    own = OwnState(clock=lambda: wall_s[0])
    own.check_time(100_000)
    for msg in (attitude(100_000), position(100_000), vfr_hud()):
        assert own.offer(msg)
    assert own.check_time(98_500) != "reset", "a late message is not a reboot"
    assert own.sample(100.0) is not None
    assert own.check_time(200) != "reset", "one message on a new clock is not yet a reboot"
    assert own.sample(100.0) is not None
    wall_s[0] += CLOCK_JUMP_SILENCE_S
    assert own.check_time(220) != "reset"
    assert own.check_time(240) == "reset"
    assert own.clock_resets == 1
    assert own.latest_vehicle_time_s == pytest.approx(0.24)
    assert own.sample(0.24) is None, "state from before the reboot must not be used"


def test_traffic_is_carried_into_the_frame_of_a_moved_origin():
    """An estimator that resets its origin in flight (here 2 m north) does not move the
    traffic: the track is carried into the new frame and the next setpoint, before any
    new ADS-B report, is still filtered against it. Dropping the tracks left a known
    intruder out of the filter until its next report."""
    core = ready_core(t_ms=1000)
    assert core.handle(adsb([0, 300, -150], [0, -25.0, 0], ORIGIN)) == []
    assert core.last_answer is None
    core.handle(setpoint(1000))
    assert core.last_answer.result.intervened, "the head-on intruder is filtered against"
    before, _ = only_track(core.traffic, 1.0)

    moved = GeodeticOrigin(*ORIGIN.to_geodetic(np.array([2.0, 0.0, 0.0])))
    message = ENCODER.gps_global_origin_encode(
        round(moved.lat_deg * 1e7), round(moved.lon_deg * 1e7), round(moved.alt_m * 1000), 0
    )
    assert core.handle(over_the_wire(message)) == []
    assert core.origin.lat_deg == pytest.approx(moved.lat_deg, abs=1e-7), "the new origin"
    after, _ = only_track(core.traffic, 1.0)
    np.testing.assert_allclose(after - before, [-2.0, 0.0, 0.0], atol=0.02)
    for msg in state(1020):
        core.handle(msg)
    core.handle(setpoint(1020))
    assert core.last_answer.result.intervened, "still filtered before the next report"


@pytest.mark.parametrize("own_icao", [None, 0xC0FFEE])
def test_the_own_aircrafts_adsb_reports_are_ignored(own_icao):
    """An ADS-B receiver hears the aircraft's own transponder: with ``vehicle.icao`` set,
    that report is counted and not kept, and the setpoint passes; without it the filter
    sees an intruder inside the aircraft's own collision sphere."""
    mission = load_mission(MISSION_PATH)
    mission = mission.model_copy(
        update={"vehicle": mission.vehicle.model_copy(update={"icao": own_icao})}
    )
    core = RTACore(mission)
    for msg in [*origin_messages(), *state(1000)]:
        core.handle(msg)
    own_report = adsb([0, 0, -150], [0, 25.0, 0], ORIGIN, icao=0xC0FFEE)
    assert core.handle(own_report) == [], "expected, so not reported on the link"
    replies = core.handle(setpoint(1000))
    if own_icao is None:
        assert len(core.traffic) == 1 and core.last_answer.result.violated
    else:
        assert len(core.traffic) == 0
        assert core.counters["adsb_own_aircraft"] == 1
        assert kinds(replies) == ["SET_ATTITUDE_TARGET"]
        assert not core.last_answer.result.intervened
        assert core.handle(adsb([0, 300, -150], [0, -25.0, 0], ORIGIN)) == []
        assert len(core.traffic) == 1, "other aircraft are kept"


@pytest.mark.parametrize("far_last", [True, False])
def test_one_address_at_two_places_keeps_both(far_last):
    """Two aircraft report one ICAO address, one on a collision course and one 5.8 km
    away, every half second in either order: both positions are kept and the intruder
    is filtered against. Before, the last report won, and with the far one last the
    intruder was never in the filter."""
    core = ready_core(t_ms=1000)
    near = ([0, 400, -150], [0, -25.0, 0])
    far = ([5800, 0, -150], [0, 0, 0])
    reports = []
    for step in range(6):
        t_ms = 1000 + 500 * step
        for msg in state(t_ms):
            core.handle(msg)
        n_t = (near[0][0], near[0][1] - 25.0 * 0.5 * step, near[0][2])
        batch = [adsb(n_t, near[1], ORIGIN), adsb(far[0], far[1], ORIGIN)]
        for msg in batch if far_last else batch[::-1]:
            reports += [m.text for m in core.handle(msg) if m.get_type() == "STATUSTEXT"]
        core.handle(setpoint(t_ms))
        assert core.last_answer.result.intervened, f"the intruder is filtered at {t_ms} ms"
    assert len(core.traffic) == 2
    names = {row.name for row in core.last_answer.result.rows}
    # the address's first report keeps its name; the other place is its second position
    intruder = "c3bf:icao-B20001" if far_last else "c3bf:icao-B20001-2"
    assert intruder in names
    assert core.summary()["adsb_two_positions"] == 1
    assert reports == ["RTA ADS-B B20001 at two places: both kept"]


def test_far_reports_at_two_more_places_do_not_push_out_the_near_one():
    """After each collision-course report, the same address at two far places: the
    third place replaces the farther held position (or is refused), never the near one.
    Before, the true track was dropped as soon as a third place came."""
    core = ready_core(t_ms=1000)
    filtered = 0
    for step in range(6):
        t_ms = 1000 + 500 * step
        for msg in state(t_ms):
            core.handle(msg)
        near = (0, 400 - 25.0 * 0.5 * step, -150)
        for position in (near, (5800, 0, -150), (-4000, 3000, -150)):
            core.handle(adsb(position, [0, -25.0, 0] if position == near else [0, 0, 0], ORIGIN))
        core.handle(setpoint(t_ms))
        filtered += core.last_answer.result.intervened
    assert filtered == 6
    assert len(core.traffic) == 2
    summary = core.summary()
    assert summary["adsb_two_positions"] == 1
    assert summary["adsb_third_position"] >= 5


def test_a_fast_aircraft_reported_without_a_velocity_stays_one_track():
    """600 m/s every 2 s, with no velocity on the report: it may have moved at the
    fastest speed any aircraft flies, so each report still fits its track."""
    table = table_at(ORIGIN)
    flags = mavlink2.ADSB_FLAGS_VALID_COORDS | mavlink2.ADSB_FLAGS_VALID_ALTITUDE
    for k in range(10):
        msg = adsb([0.0, -8000.0 + 1200.0 * k, -3000.0], [0, 600.0, 0], ORIGIN, flags=flags)
        assert table.offer(msg, 2.0 * k, None) is None
    assert len(table) == 1 and table.degraded["two_positions"] == 0


def test_a_second_position_that_is_not_heard_again_expires():
    table = table_at(ORIGIN, timeout_s=5.0)
    assert table.offer(adsb([0, 400, -150], [0, -25.0, 0], ORIGIN), 0.0, None) is None
    for t_s in np.arange(0.5, 8.0, 0.5):  # from now on only the far position is reported
        assert table.offer(adsb([5800, 0, -150], [0, 0, 0], ORIGIN), float(t_s), None) is None
        table.expire(float(t_s))
    snapshot = table.snapshot(7.5)
    assert snapshot.icao.tolist() == [ICAO | SECOND_POSITION], "the far one, as the second"
    np.testing.assert_allclose(snapshot.position_ned_m[0], [5800, 0, -150], atol=0.1)


def test_a_track_that_moves_as_aircraft_do_stays_one_track():
    """Reports that a turning, accelerating aircraft can make stay one track."""
    table = table_at(ORIGIN)
    t_s = 0.0
    position, velocity = np.array([0.0, 2000.0, -300.0]), np.array([0.0, -60.0, 0.0])
    for _ in range(20):
        assert table.offer(adsb(position, velocity, ORIGIN), t_s, None) is None
        velocity = velocity + np.array([15.0, 0.0, 0.0])  # a hard turn: 15 m/s^2
        position = position + velocity
        t_s += 1.0
    assert len(table) == 1 and table.degraded["two_positions"] == 0


def test_the_core_drops_traffic_when_the_autopilot_reboots():
    core = ready_core(t_ms=60_000)
    assert core.handle(adsb([0, 500, -150], [0, -14.7, 0], ORIGIN)) == []
    assert len(core.traffic) == 1
    time.sleep(CLOCK_JUMP_SILENCE_S)
    for msg in state(100)[:3]:  # time_boot_ms went from 60 s back to 0.1 s, three times
        core.handle(msg)
    assert core.own.clock_resets == 1
    assert len(core.traffic) == 0
    # the restarted estimator's origin is not known yet: no reports, no answers, until it is
    assert core.origin is None
    assert core.handle(adsb([0, 500, -150], [0, -14.7, 0], ORIGIN)) == []
    assert core.counters["adsb_no_origin"] == 1
    assert kinds(core.handle(setpoint(100))) == ["STATUSTEXT"]
    assert core.counters["held_no_origin"] == 1
    for msg in [*origin_messages(), *state(120)]:
        core.handle(msg)
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(120)))


# --------------------------------------------------------------------------------------
# Thrust map through the wire


@pytest.mark.parametrize(
    "thrust_map",
    [ThrustMap(0.45, -3.0, 3.0), ThrustMap(0.5, -10.0, 10.0), ThrustMap(0.3, -4.0, 6.0)],
    ids=["small-uav", "reference", "asymmetric"],
)
def test_the_thrust_map_round_trips_through_the_float32_thrust_field(thrust_map):
    lo, hi = thrust_map.accel_at_zero_mps2, thrust_map.accel_at_full_mps2
    for accel in [*np.linspace(lo, hi, 41), 0.0, 1e-4, -1e-4]:
        thrust = thrust_map.thrust_from_accel(accel)
        msg = ENCODER.set_attitude_target_encode(
            40, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, thrust
        )
        received = over_the_wire(msg, component_id=191).thrust
        assert received == np.float32(thrust)
        back = thrust_map.accel_from_thrust(received)
        assert back == pytest.approx(accel, abs=1e-6 * (hi - lo)), f"A_T {accel} came back {back}"


def test_the_daemons_command_is_what_the_autopilot_flies():
    """RTACore's SET_ATTITUDE_TARGET, across the wire, read by the autopilot's OffboardGate."""
    mission = load_mission(CONFIGS / "uav-oncoming-25.yaml")
    core = ready_core()
    ids = mission.mavlink
    thrust = mission.vehicle.thrust
    gate = OffboardGate(
        ids.system_id,
        ids.autopilot_component_id,
        ids.rta_component_id,
        mission.sim.offboard_timeout_s,
        ThrustMap(thrust.trim, thrust.accel_at_zero_mps2, thrust.accel_at_full_mps2),
    )
    for t_ms, u_des in ((1000, [1.2, 0.1, -0.05]), (1020, [-2.5, -0.3, 0.2]), (1040, [0, 0, 0])):
        replies = core.handle(setpoint(t_ms, u_des))
        (command,) = [m for m in replies if m.get_type() == "SET_ATTITUDE_TARGET"]
        assert gate.offer(over_the_wire(command, component_id=191), t_ms / 1000.0)
        np.testing.assert_allclose(
            gate.command(t_ms / 1000.0), core.last_answer.result.u, atol=1e-5
        )


# --------------------------------------------------------------------------------------
# The core holds instead of answering

MISSION_PATH = CONFIGS / "uav-oncoming-25.yaml"
THRUST_MAP = ThrustMap(0.45, -3.0, 3.0)


def state(t_ms, roll_rad=0.0):
    """The autopilot's state telemetry for the initial state of the mission, parsed back."""
    x = np.array([0.0, 0.0, -150.0, roll_rad, 0.0, math.pi / 2, 25.0])
    return [
        over_the_wire(m)
        for m in telemetry.state_messages(ENCODER, t_ms, x, np.zeros(3), 0.45, ORIGIN)
    ]


def setpoint(t_ms, u_des=(0.0, 0.0, 0.0), component_id=1, system_id=1):
    x = np.array([0.0, 0.0, -150.0, 0.0, 0.0, math.pi / 2, 25.0])
    msg = telemetry.attitude_target(ENCODER, t_ms, x, np.asarray(u_des), 0.0, THRUST_MAP)
    return over_the_wire(msg, system_id=system_id, component_id=component_id)


def origin_messages():
    return [over_the_wire(m) for m in telemetry.origin_messages(ENCODER, ORIGIN, 0)]


def ready_core(t_ms=1000):
    """A core that knows the origin and has fresh state at ``t_ms``."""
    core = RTACore(load_mission(MISSION_PATH))
    for msg in [*origin_messages(), *state(t_ms)]:
        assert core.handle(msg) == []
    return core


def kinds(messages):
    return [m.get_type() for m in messages]


def test_the_core_answers_a_fresh_setpoint_with_its_time():
    core = ready_core()
    replies = core.handle(setpoint(1000))
    assert "SET_ATTITUDE_TARGET" in kinds(replies)
    (command,) = [m for m in replies if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert command.time_boot_ms == 1000
    assert (command.target_system, command.target_component) == (1, 1)
    assert command.type_mask == 128
    assert core.counters["setpoints_answered"] == 1


def test_the_core_holds_before_the_origin_is_known():
    core = RTACore(load_mission(MISSION_PATH))
    for msg in state(1000):
        assert core.handle(msg) == []
    first = core.handle(setpoint(1000))
    assert kinds(first) == ["STATUSTEXT"], "one report, no setpoint"
    assert first[0].severity == mavlink2.MAV_SEVERITY_CRITICAL
    assert "origin" in first[0].text
    for t_ms in (1020, 1040, 1060):
        assert core.handle(setpoint(t_ms)) == [], "the episode is reported once"
    assert core.counters["held_no_origin"] == 4
    assert core.counters["setpoints_answered"] == 0
    for msg in origin_messages():
        core.handle(msg)
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(1080)))


def test_the_core_holds_when_the_setpoint_is_far_ahead_of_the_state():
    core = ready_core(t_ms=1000)
    stale_after_ms = round(core.stale_after_s * 1000)
    assert stale_after_ms == 500
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(1000 + stale_after_ms - 20)))

    first = core.handle(setpoint(1000 + stale_after_ms + 20))
    assert kinds(first) == ["STATUSTEXT"], "a stale state gets a report and no setpoint"
    assert "holding" in first[0].text and "old" in first[0].text
    assert core.handle(setpoint(1000 + stale_after_ms + 40)) == []
    assert core.handle(setpoint(1000 + stale_after_ms + 60)) == []
    assert core.counters["held_stale_state"] == 3

    for t_ms in range(1600, 3601, 20):  # fresh telemetry again: answers again
        for msg in state(t_ms):
            core.handle(msg)
        assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(t_ms)))
    # the state stops again while the setpoints go on: a new episode, 2 s after the
    # first report, is reported again
    replies = {t_ms: kinds(core.handle(setpoint(t_ms))) for t_ms in range(3620, 4201, 20)}
    assert all(replies[t_ms] == ["SET_ATTITUDE_TARGET"] for t_ms in range(3620, 4101, 20))
    assert replies[4120] == ["STATUSTEXT"]
    assert all(replies[t_ms] == [] for t_ms in range(4140, 4201, 20))
    assert core.counters["held_stale_state"] == 3 + 5
    assert core.counters["setpoints_answered"] == 1 + 101 + 25


def test_a_stream_that_comes_just_too_slowly_is_reported_once_every_2_s():
    """LOCAL_POSITION_NED at 2 Hz stamped 20 ms before it is sent: every other second
    one setpoint finds it 0.52 s old. Each such hold is counted; one in 2 s is reported."""
    core = ready_core(t_ms=1000)
    reports, held_before = [], core.counters["held_stale_state"]
    for t_ms in range(1020, 7001, 20):
        attitude, local, _, vfr = state(t_ms)
        messages = [attitude, vfr]
        if t_ms % 500 == 480:  # the position of 20 ms before, twice a second
            messages.append(state(t_ms - 20)[1])
        for msg in messages:
            core.handle(msg)
        reports += statustexts(core.handle(setpoint(t_ms + 20)))
    held = core.counters["held_stale_state"] - held_before
    assert held >= 6, "the position is 0.52 s old once per period"
    assert reports and all(text.startswith("RTA holding: own state 0.5") for text in reports)
    assert reports[0].endswith("s old (position)")
    assert len(reports) <= 3 + 1, f"{len(reports)} reports in 6 s of vehicle time"


def test_the_yaw_rate_sent_is_never_that_of_a_speed_below_the_stall_speed():
    """A failed pitot says 0 m/s: the coordinated yaw rate at the model's 1 m/s floor was
    sent (97 deg/s at a 10 deg bank); the command uses the stall speed instead."""
    core = RTACore(load_mission(MISSION_PATH))
    bank = math.radians(10.0)
    attitude, local, global_position, vfr = state(1000, roll_rad=bank)
    vfr.airspeed = 0.0
    for msg in [*origin_messages(), attitude, local, global_position, vfr]:
        core.handle(msg)
    (command, *_) = core.handle(setpoint(1000))
    assert command.get_type() == "SET_ATTITUDE_TARGET"
    stall_mps = core.mission.vehicle.limits.speed_mps[0]
    assert command.body_yaw_rate == pytest.approx(9.81 * math.sin(bank) / stall_mps, rel=1e-6)
    # at a real airspeed, the coordinated yaw rate of that airspeed
    for msg in state(1020, roll_rad=bank):
        core.handle(msg)
    (command, *_) = core.handle(setpoint(1020))
    assert command.body_yaw_rate == pytest.approx(9.81 * math.sin(bank) / 25.0, rel=1e-6)


def test_a_hold_names_what_is_missing():
    core = RTACore(load_mission(MISSION_PATH))
    for msg in [*origin_messages(), *state(1000)[:3]]:  # no VFR_HUD
        core.handle(msg)
    (report,) = core.handle(setpoint(1000))
    assert report.text == "RTA holding: no airspeed yet"


def test_the_core_holds_when_part_of_the_state_is_stale():
    core = ready_core(t_ms=1000)
    for t_ms in range(1020, 1601, 20):  # only ATTITUDE goes on; the position ends 0.6 s old
        core.handle(state(t_ms)[0])
    assert kinds(core.handle(setpoint(1600))) == ["STATUSTEXT"]
    assert core.counters["held_stale_state"] == 1


@pytest.mark.parametrize(("system_id", "component_id"), [(1, 190), (1, 191), (2, 1)])
def test_the_core_ignores_a_setpoint_from_a_wrong_source(system_id, component_id, caplog):
    core = ready_core()
    spoofed = setpoint(1000, [3.0, 1.0, 0.3], system_id=system_id, component_id=component_id)
    assert core.handle(spoofed) == [], "no reply, not even a report, to a spoofed setpoint"
    assert core.counters["spoofed_source"] == 1
    # a mission with the wrong ids looks like this too: the log says which ids are expected
    assert (
        f"ATTITUDE_TARGET from {system_id}/{component_id} ignored: the autopilot is 1/1 "
        "(mavlink.system_id, mavlink.autopilot_component_id)" in caplog.text
    )
    assert core.counters["setpoints_answered"] == 0
    assert core.last_answer is None
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(1000)))  # the real one is answered


class _Clock:
    """A monotonic clock the test moves by hand (s)."""

    def __init__(self) -> None:
        self.now_s = 10.0

    def __call__(self) -> float:
        return self.now_s


def test_intervention_lines_reach_the_disk_within_the_flush_interval(tmp_path):
    result = FilterResult(
        u=np.zeros(3),
        u_des=np.ones(3),
        rows=RowBlock.empty(),
        slack=np.zeros(0),
        infeasible=False,
        violated=False,
        intervened=True,
        status="solved",
        solve_time_s=1e-4,
        yaw_rate_ref_radps=None,
        dropped=0,
        binding=np.zeros(0, dtype=bool),
    )
    path = tmp_path / "interventions.jsonl"
    clock = _Clock()
    log = InterventionLog(path, flush_interval_s=0.5, clock=clock)
    log.write(20, result)
    log.flush_if_due()
    assert path.read_text() == "", "within the interval the line waits in the buffer"
    clock.now_s += 0.5
    log.flush_if_due()
    assert path.read_text().count("\n") == 1
    log.write(40, result)
    log.close()
    lines = path.read_text().splitlines()
    assert [json.loads(line)["t_s"] for line in lines] == [0.02, 0.04], "closing writes the rest"


def home_position(home_ned_m, origin=ORIGIN):
    """HOME_POSITION as ArduPilot and PX4 send it: home geodetic and at ``home_ned_m`` locally."""
    lat, lon, alt = origin.to_geodetic(np.array(home_ned_m, dtype=float))
    msg = ENCODER.home_position_encode(
        round(lat * 1e7), round(lon * 1e7), round(alt * 1000), *home_ned_m, [1, 0, 0, 0], 0, 0, 0
    )
    return over_the_wire(msg)


def test_home_position_gives_the_local_frame_origin_not_home():
    core = RTACore(load_mission(MISSION_PATH))
    assert core.handle(home_position([500.0, -300.0, 12.0])) == []
    # the degE7 and millimetre quantisation of home, nothing more
    assert np.abs(core.origin.to_ned(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)).max() < 0.02
    # the estimator's own origin then agrees with it: the origin does not move
    first = core.origin
    for msg in origin_messages():
        core.handle(msg)
    assert core.origin is first


def ardupilot_home(home_ned_m, origin=ORIGIN):
    """HOME_POSITION as ArduPilot sends it: home geodetic, x = y = z = 0 wherever it is."""
    lat, lon, alt = origin.to_geodetic(np.array(home_ned_m, dtype=float))
    msg = ENCODER.home_position_encode(
        round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0
    )
    return over_the_wire(msg)


def state_placed_by(t_ms, origin, x=None):
    """The state telemetry with GLOBAL_POSITION_INT placed by ``origin`` (not ORIGIN)."""
    x = np.array([0.0, 0.0, -150.0, 0.0, 0.0, math.pi / 2, 25.0]) if x is None else x
    return [
        over_the_wire(m)
        for m in telemetry.state_messages(ENCODER, t_ms, x, np.zeros(3), 0.45, origin)
    ]


def origin_error_m(core):
    """How far the core's origin puts the true origin from (0, 0, 0) (m)."""
    return float(np.linalg.norm(core.origin.to_ned(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)))


def statustexts(messages):
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]


def test_an_ardupilot_home_away_from_its_ekf_origin_is_replaced_by_the_position_pair():
    core = RTACore(load_mission(MISSION_PATH))
    core.handle(ardupilot_home([60.0, 0.0, 0.0]))
    assert core.origin_source == "HOME_POSITION"
    assert 59.9 < origin_error_m(core) < 60.1, "home taken for the origin: the frame is shifted"
    requests = core.origin_requests()
    assert [round(r.param1) for r in requests] == [mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN]
    replies = []
    for t_ms in range(1000, 2981, 20):  # not yet: the pairs must disagree for 2 s
        for msg in state(t_ms):
            replies += core.handle(msg)
    assert core.origin_source == "HOME_POSITION"
    for msg in state(3000):
        replies += core.handle(msg)
    assert core.origin_source == "position"
    assert origin_error_m(core) < 0.05
    assert core.counters["origin_corrected"] == 1
    assert statustexts(replies) == ["RTA origin moved 60 m to fit position"]
    assert core.origin_requests() == []
    # an intruder is placed where it flies, not 60 m off
    core.handle(adsb([800.0, 0.0, -150.0], [-25.0, 0.0, 0.0], ORIGIN))
    np.testing.assert_allclose(
        core.traffic.snapshot(3.0).position_ned_m[0], [800.0, 0.0, -150.0], atol=0.5
    )
    # home and a GPS_GLOBAL_ORIGIN that disagree with the position do not move it back
    wrong = GeodeticOrigin(*ORIGIN.to_geodetic(np.array([60.0, 0.0, 0.0])))
    for msg in [ardupilot_home([60.0, 0.0, 0.0]), *origin_messages_at(wrong)]:
        core.handle(msg)
    assert core.origin_source == "position" and origin_error_m(core) < 0.05
    assert core.counters["origin_disagrees_with_position"] == 1


def origin_messages_at(origin):
    return [over_the_wire(m) for m in telemetry.origin_messages(ENCODER, origin, 0)]


def test_a_position_pair_that_agrees_with_the_origin_changes_nothing():
    core = ready_core()
    first = core.origin
    for t_ms in range(1020, 1400, 20):
        for msg in state(t_ms):
            assert core.handle(msg) == []
    assert core.origin is first and core.origin_source == "GPS_GLOBAL_ORIGIN"
    assert core.counters["origin_corrected"] == 0


@pytest.mark.parametrize(
    "glitch", [[0.0, 200.0, 0.0], [0.0, 50.0, 0.0], [0.0, 0.0, -18_850.0]], ids=str
)
def test_a_glitch_of_global_position_alone_does_not_move_the_frame(glitch):
    """A receiver's GLOBAL_POSITION_INT off for up to 1.9 s while the local position is
    right (an altitude of 19 km once moved the frame and the ceiling row dived)."""
    core = ready_core()
    first = core.origin
    shifted = GeodeticOrigin(*ORIGIN.to_geodetic(np.array(glitch)))
    replies = []
    for t_ms in range(1020, 2921, 20):
        for msg in state_placed_by(t_ms, shifted):
            replies += core.handle(msg)
    for t_ms in range(2940, 3200, 20):  # back, and off again: the candidate starts afresh
        for msg in state_placed_by(t_ms, ORIGIN if t_ms < 3000 else shifted):
            replies += core.handle(msg)
    assert core.origin is first and statustexts(replies) == []


@pytest.mark.parametrize("gpi_lag_ms", [0, 100])
def test_an_estimator_origin_reset_without_a_new_origin_message_is_followed_at_once(gpi_lag_ms):
    """The local frame jumps 360 m (an EKF origin reset) and no GPS_GLOBAL_ORIGIN comes:
    LOCAL_POSITION_NED jumped, so 0.2 s of pairs are enough (2 s let an intruder in);
    also when GLOBAL_POSITION_INT is stamped 100 ms before the local position."""
    core = ready_core()
    x = np.array([0.0, 0.0, -150.0, 0.0, 0.0, math.pi / 2, 25.0])
    new_origin = GeodeticOrigin(*ORIGIN.to_geodetic(np.array([0.0, 360.0, 0.0])))
    moved = x.copy()
    moved[0:3] = new_origin.to_ned(*ORIGIN.to_geodetic(x[0:3]))
    replies, moved_at = [], None
    for t_ms in range(1020, 1601, 20):
        attitude, local, _, vfr = state_placed_by(t_ms, new_origin, moved)
        earlier = moved.copy()  # where the aircraft was when GLOBAL_POSITION_INT was taken
        earlier[1] -= 25.0 * gpi_lag_ms / 1000.0
        global_position = state_placed_by(t_ms - gpi_lag_ms, new_origin, earlier)[2]
        for msg in (attitude, local, global_position, vfr):
            replies += core.handle(msg)
        if moved_at is None and core.origin_source == "position":
            moved_at = t_ms
    assert moved_at is not None and moved_at <= 1020 + 300, moved_at
    assert statustexts(replies) == ["RTA origin moved 360 m to fit position"]
    assert core.origin.to_ned(
        new_origin.lat_deg, new_origin.lon_deg, new_origin.alt_m
    ) == pytest.approx(np.zeros(3), abs=0.05)


def test_a_long_altitude_glitch_of_the_global_position_never_moves_the_frame():
    """GLOBAL_POSITION_INT at 19 km for 5 s while the local position is right: a
    candidate 18 km above the origin is not believable (it moved the frame, and the
    ceiling row pitched the aircraft down at its rate limit)."""
    core = ready_core()
    first = core.origin
    shifted = GeodeticOrigin(*ORIGIN.to_geodetic(np.array([0.0, 0.0, -18_850.0])))
    for t_ms in range(1020, 6021, 20):
        for msg in state_placed_by(t_ms, shifted):
            core.handle(msg)
    assert core.origin is first


def test_a_small_move_of_the_frame_is_followed_while_an_intruder_is_avoided():
    """A flat-earth frame 8 m off is followed after 2 s, quietly, even while the filter
    avoids an intruder: a version that held such moves until the filter let go kept a
    30 m error through a whole encounter (12 km out), and the intruder came to 13 m."""
    core = ready_core()
    off = GeodeticOrigin(*ORIGIN.to_geodetic(np.array([8.0, 0.0, 0.0])))
    intervened, replies = 0, []
    for t_ms in range(1020, 3521, 20):
        for msg in state_placed_by(t_ms, off):
            replies += core.handle(msg)
        if t_ms % 500 == 20:  # an intruder head-on, 400 m ahead (east), every 0.5 s
            core.handle(adsb([0.0, 400.0, -150.0], [0.0, -25.0, 0.0], ORIGIN))
        core.handle(setpoint(t_ms))
        intervened += core.last_answer is not None and core.last_answer.result.intervened
    assert intervened > 100, "the intruder is avoided throughout"
    assert core.origin_source == "position"
    assert not any("origin" in text for text in statustexts(replies)), "a quiet move"


def test_a_frame_that_stays_moved_for_2_s_is_followed():
    """An estimator whose local frame moved (its origin reset in flight) with no
    GPS_GLOBAL_ORIGIN: after 2 s the pairs give the frame."""
    core = ready_core()
    shifted = GeodeticOrigin(*ORIGIN.to_geodetic(np.array([0.0, 200.0, 0.0])))
    replies = []
    for t_ms in range(1020, 3041, 20):
        for msg in state_placed_by(t_ms, shifted):
            replies += core.handle(msg)
    assert core.origin_source == "position"
    assert statustexts(replies) == ["RTA origin moved 200 m to fit position"]
    assert core.origin.to_ned(shifted.lat_deg, shifted.lon_deg, shifted.alt_m) == pytest.approx(
        np.zeros(3), abs=0.05
    )
    # the autopilot's new origin, when it comes, is the same frame: nothing to say
    for msg in origin_messages_at(shifted):
        assert core.handle(msg) == []
    assert core.counters["origin_disagrees_with_position"] == 0


def test_pairs_without_a_fix_or_without_a_local_position_at_their_time_are_not_compared():
    core = ready_core()
    first = core.origin
    for t_ms in (1020, 1040, 1060):
        (attitude, local, global_position, vfr) = state_placed_by(
            t_ms, GeodeticOrigin(*ORIGIN.to_geodetic(np.array([0.0, 200.0, 0.0])))
        )
        no_fix = over_the_wire(ENCODER.global_position_int_encode(t_ms, 0, 0, 0, 0, 0, 0, 0, 0))
        late = global_position
        late.time_boot_ms = t_ms + 300  # 0.3 s after the local position it would pair with
        for msg in (attitude, local, no_fix, vfr):
            core.handle(msg)
        core.handle(late)
    assert core.origin is first and core.counters["origin_corrected"] == 0


def test_a_flat_earth_local_frame_far_from_the_origin_is_followed_quietly():
    """ArduPilot's local frame is 0.1-0.2 % off the WGS-84 tangent plane: 20 m at 10 km.
    Near the aircraft the frame is made to fit it, without a STATUSTEXT for such moves."""
    core = ready_core()
    x = np.array([10_000.0, 0.0, -150.0, 0.0, 0.0, 0.0, 25.0])
    flat_earth = ORIGIN.to_geodetic(np.array([10_008.0, 0.0, -150.0]))
    replies = []
    for t_ms in range(1020, 3041, 20):
        messages = state_placed_by(t_ms, ORIGIN, x)
        messages[2] = over_the_wire(
            ENCODER.global_position_int_encode(
                t_ms,
                round(flat_earth[0] * 1e7),
                round(flat_earth[1] * 1e7),
                round(flat_earth[2] * 1000),
                150_000,
                2500,
                0,
                0,
                0,
            )
        )
        for msg in messages:
            replies += core.handle(msg)
    assert core.origin_source == "position" and core.counters["origin_corrected"] == 1
    assert statustexts(replies) == []
    # the ADS-B report of an aircraft 500 m north of the own one lands 500 m north of it
    intruder = ORIGIN.to_geodetic(np.array([10_508.0, 0.0, -150.0]))
    report = adsb([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], ORIGIN)
    report.lat, report.lon = round(intruder[0] * 1e7), round(intruder[1] * 1e7)
    core.handle(report)
    placed = core.traffic.snapshot(3.04).position_ned_m[0]
    assert placed[0] == pytest.approx(10_500.0, abs=0.5)
    # the stated origin does not fit this frame here: kept out, counted
    for msg in origin_messages():
        core.handle(msg)
    assert core.origin_source == "position"
    assert core.counters["origin_disagrees_with_position"] == 1


@pytest.mark.parametrize("bad", [[math.nan, 0.0, 0.0], [0.0, math.inf, 0.0], [2e5, 0.0, 0.0]])
def test_home_position_with_an_impossible_local_position_is_refused(bad):
    core = RTACore(load_mission(MISSION_PATH))
    msg = over_the_wire(
        ENCODER.home_position_encode(
            round(ORIGIN.lat_deg * 1e7),
            round(ORIGIN.lon_deg * 1e7),
            488_000,
            *bad,
            [1, 0, 0, 0],
            0,
            0,
            0,
        )
    )
    assert core.handle(msg) == []
    assert core.origin is None
    assert core.counters["bad_origin"] == 1


def test_an_eviction_from_a_full_table_is_counted_and_reported():
    mission = load_mission(MISSION_PATH)
    mission = mission.model_copy(update={"rta": mission.rta.model_copy(update={"max_tracks": 2})})
    core = RTACore(mission)
    for msg in [*origin_messages(), *state(1000)]:
        core.handle(msg)
    for i, east_m in enumerate([3000.0, 4000.0, 1000.0]):  # the last one is the nearest
        core.handle(adsb([0.0, east_m, -150.0], [0, 0, 0], ORIGIN, icao=ICAO + i))
    assert core.counters["tracks_evicted"] == 1
    summary = core.summary()
    assert summary["tracks_evicted"] == 1 and summary["tracks"] == 2
    assert "adsb_table_full" not in summary, "the newcomer was taken, not refused"


def test_an_intervention_that_toggles_every_setpoint_is_reported_once_per_two_seconds():
    core = ready_core()
    statustexts = 0
    for k in range(200):  # 4 s at 50 Hz; banked 40 of 45 deg, the bank row cuts P = 1 rad/s
        t_ms = 1000 + 20 * k
        for msg in state(t_ms, roll_rad=math.radians(40.0)):
            core.handle(msg)
        replies = core.handle(setpoint(t_ms, (0.0, 1.0 if k % 2 else 0.0, 0.0)))
        statustexts += sum(m.get_type() == "STATUSTEXT" for m in replies)
    assert core.counters["interventions"] == 100
    assert statustexts == 2, "one at the first intervention, one 2 s later"


def test_inside_a_collision_sphere_every_setpoint_says_separation_is_lost():
    """Already inside, the range-rate row may pass the desired command (here the range
    opens fast enough by itself: the object is 10 m to the side, the collision radius 30
    m). Separation is lost all the same: each such setpoint is counted, the first of
    every 2 s reported CRITICAL on the link, and the step names the objects it is inside."""
    core = ready_core()
    core.handle(adsb([10.0, 0.0, -150.0], [0, 0, 0], ORIGIN))
    name = f"c3bf:icao-{ICAO:06X}"
    statustexts, commands = [], 0
    for k in range(150):  # 3 s at 50 Hz
        t_ms = 1000 + 20 * k
        for msg in state(t_ms):
            core.handle(msg)
        replies = core.handle(setpoint(t_ms))
        commands += kinds(replies).count("SET_ATTITUDE_TARGET")
        statustexts += [m for m in replies if m.get_type() == "STATUSTEXT"]
    assert commands == 150
    result = core.last_answer.result
    assert result.status == "pass" and not result.intervened
    assert result.violated and result.inside == (name,)
    assert core.counters["inside_collision_sphere"] == 150
    assert core.summary()["inside_collision_sphere"] == 150
    short = f"icao-{ICAO:06X}"  # the object, without the filter's name: it fits 50 bytes
    assert [m.text for m in statustexts] == [f"RTA separation lost: inside {short}"] * 2
    assert {m.severity for m in statustexts} == {mavlink2.MAV_SEVERITY_CRITICAL}


def test_a_setpoint_beyond_the_vehicle_limits_is_clipped_counted_and_logged(caplog):
    """A nominal roll rate of 1.5 rad/s (the box: 60 deg/s) went out as 1.047 with no
    count and no line (a black-box audit of 2026-12-25)."""
    core = ready_core()
    with caplog.at_level("WARNING", logger="rta"):
        replies = core.handle(setpoint(1000, (0.0, 1.5, 0.0)))
    (command,) = [m for m in replies if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert command.body_roll_rate == pytest.approx(math.radians(60.0))
    assert core.counters["setpoint_clipped"] == 1
    assert "roll rate P (rad/s) 1.5 outside [-1.047, 1.047]" in caplog.text
    core.handle(setpoint(1020, (0.0, 0.5, 0.0)))
    assert core.counters["setpoint_clipped"] == 1, "one inside the limits is not counted"
    # at the limit, which the wire's float32 rounds to 1.0471976 > 1.04719755
    core.handle(setpoint(1040, (0.0, math.radians(60.0), 0.0)))
    assert core.counters["setpoint_clipped"] == 1, "one at the limit is not counted"


def test_a_statustext_names_only_whole_objects_and_counts_the_rest():
    """Three names did not fit the 50 bytes of "RTA intervening: ...": the third went out
    as "icao-C0", another address (a black-box audit of 2026-12-25)."""
    rows = [f"c3bf:icao-C0000{i}+backstep" for i in (3, 2, 1)]
    room = STATUSTEXT_BYTES - len("RTA intervening: ")
    assert _short_names(rows, room) == "icao-C00003, icao-C00002 +1"
    assert _short_names(rows[:2], room) == "icao-C00003, icao-C00002"
    assert _short_names(["altitude-floor"], room) == "altitude-floor"
    assert _short_names(rows, 5) == "+3"
    assert _short_names([], room) == ""


def test_an_intervention_log_line_names_the_objects_the_aircraft_is_inside(tmp_path):
    rows = RowBlock.from_rows(
        [BarrierRow("c3bf:icao-B20001", -3.0, 5.0, np.zeros(3), violated=True),
         BarrierRow("speed_min", 1.0, 0.0, np.zeros(3))]
    )  # fmt: skip
    result = FilterResult(
        u=np.zeros(3),
        u_des=np.zeros(3),
        rows=rows,
        slack=np.zeros(2),
        infeasible=False,
        violated=True,
        intervened=False,
        status="pass",
        solve_time_s=0.0,
        yaw_rate_ref_radps=None,
        dropped=0,
        binding=np.zeros(2, dtype=bool),
    )
    path = tmp_path / "interventions.jsonl"
    log = InterventionLog(path)
    log.write(20, result)
    log.close()
    line = json.loads(path.read_text())
    assert line["violated"] is True and line["inside"] == ["c3bf:icao-B20001"]


def test_an_unusable_setpoint_is_reported_on_the_link_at_most_once_per_two_seconds(caplog):
    core = ready_core()
    texts = []
    for k in range(200):  # 4 s at 50 Hz, every other setpoint with thrust 1.2
        t_ms = 1000 + 20 * k
        for msg in state(t_ms):
            core.handle(msg)
        msg = telemetry.attitude_target(ENCODER, t_ms, np.zeros(7), np.zeros(3), 0.0, THRUST_MAP)
        if k % 2:
            msg.thrust = 1.2
        replies = core.handle(over_the_wire(msg))
        texts += [m.text for m in replies if m.get_type() == "STATUSTEXT"]
    assert core.counters["bad_setpoint"] == 100
    assert core.summary()["setpoint_thrust_out_of_range"] == 100
    assert core.counters["setpoints_answered"] == 100
    assert texts == ["RTA bad setpoint: thrust outside 0..1"] * 2
    assert any("thrust_out_of_range" in r.getMessage() for r in caplog.records)


def test_a_setpoint_older_than_the_state_is_held_and_said_so():
    core = ready_core(t_ms=3000)
    (report,) = core.handle(setpoint(2000))
    assert report.get_type() == "STATUSTEXT"
    assert report.text == "RTA holding: setpoint 1.00 s behind the state"
    assert core.counters["held_stale_state"] == 1


def test_reports_kept_without_a_velocity_reach_the_daemons_counters():
    core = ready_core()
    no_rates = FLAGS & ~(
        mavlink2.ADSB_FLAGS_VERTICAL_VELOCITY_VALID
        | mavlink2.ADSB_FLAGS_VALID_VELOCITY
        | mavlink2.ADSB_FLAGS_VALID_HEADING
    )
    no_horizontal = FLAGS & ~mavlink2.ADSB_FLAGS_VALID_VELOCITY
    for icao, flags in ((ICAO, no_rates), (ICAO + 1, no_rates), (ICAO + 2, no_horizontal)):
        core.handle(adsb([0, 500, -150], [0, -14.7, 2.0], ORIGIN, icao=icao, flags=flags))
    snapshot = core.traffic.snapshot(core.own.latest_vehicle_time_s)
    first = snapshot.velocity_ned_mps[snapshot.icao.tolist().index(ICAO)]
    assert first.tolist() == [0.0, 0.0, 0.0], "a speed without any flag is not used"
    third = snapshot.velocity_ned_mps[snapshot.icao.tolist().index(ICAO + 2)]
    assert third.tolist() == [0.0, 0.0, 2.0], "a flagged vertical speed is used alone"
    core.handle(adsb([0, 500, -150], [0, -14.7, 0], ORIGIN, icao=ICAO + 3, altitude_type=0))
    summary = core.summary()
    assert summary["adsb_no_vertical_velocity"] == 2
    assert summary["adsb_no_velocity"] == 3
    assert summary["adsb_pressure_altitude"] == 1


def test_a_px4_report_gives_its_vertical_speed_under_the_one_velocity_flag():
    """PX4 sets VALID_VELOCITY for both planes and never VERTICAL_VELOCITY_VALID.

    Its climb is used (and counted as unflagged): taken as 0, an intruder climbing
    through the aircraft's altitude was predicted level and passed at 0.09 m.
    """
    core = ready_core()
    px4 = FLAGS & ~mavlink2.ADSB_FLAGS_VERTICAL_VELOCITY_VALID
    core.handle(adsb([0, 500, -150], [0, -14.7, -6.0], ORIGIN, flags=px4))
    snapshot = core.traffic.snapshot(core.own.latest_vehicle_time_s)
    np.testing.assert_allclose(snapshot.velocity_ned_mps[0], [0.0, -14.7, -6.0], atol=0.01)
    summary = core.summary()
    assert summary["adsb_vertical_velocity_unflagged"] == 1
    assert "adsb_no_vertical_velocity" not in summary


@pytest.mark.parametrize(
    ("field", "value", "text"),
    [
        ("type_mask", 64, "RTA bad setpoint: rates or thrust flagged ignored"),
        ("body_roll_rate", math.nan, "RTA bad setpoint: not finite"),
        ("thrust", -0.1, "RTA bad setpoint: thrust outside 0..1"),
    ],
)
def test_each_unusable_setpoint_says_why_in_full(field, value, text):
    core = ready_core()
    msg = telemetry.attitude_target(ENCODER, 1000, np.zeros(7), np.zeros(3), 0.0, THRUST_MAP)
    setattr(msg, field, value)
    (report,) = core.handle(over_the_wire(msg))
    assert report.text == text, "whole: a STATUSTEXT holds 50 bytes"


@pytest.mark.parametrize(
    ("type_mask", "yaw_rate", "expected_reference"),
    [
        (0, 0.2, 0.2),
        (4, 0.2, 0.0),
        (4, math.nan, 0.0),
        (4 | 128, 3.0, 0.0),
        # more than a coordinated turn at the 45 deg bank limit gives, at 25 m/s
        (0, 1e30, 9.81 * math.sin(math.radians(45.0)) / 25.0),
        (0, -3.0, -9.81 * math.sin(math.radians(45.0)) / 25.0),
    ],
)
def test_a_yaw_rate_flagged_ignored_is_not_taken_as_the_desired_yaw_rate(
    type_mask, yaw_rate, expected_reference
):
    """With ``ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE`` (4) the message carries no
    ``R_d``: the seed's backstepping then tracks the aircraft's present coordinated yaw
    rate (wings level here: 0), and a NaN in the ignored field is not a fault."""
    mission = load_mission(MISSION_PATH)
    mission = mission.model_copy(
        update={"rta": mission.rta.model_copy(update={"filter": "c3bf-backstep-nominal"})}
    )
    core = RTACore(mission)
    for msg in [*origin_messages(), *state(1000)]:
        core.handle(msg)
    core.handle(adsb([0, 300, -150], [0, -25.0, 0], ORIGIN))  # something to backstep from
    msg = telemetry.attitude_target(ENCODER, 1000, np.zeros(7), np.zeros(3), 0.0, THRUST_MAP)
    msg.type_mask, msg.body_yaw_rate = type_mask, yaw_rate
    assert kinds(core.handle(over_the_wire(msg)))[0] == "SET_ATTITUDE_TARGET"
    result = core.last_answer.result
    assert result.yaw_rate_ref_radps == pytest.approx(expected_reference, rel=1e-6)
    assert np.abs(result.u - result.u_des).max() > 0.1, "the intruder ahead is filtered"


def test_a_setpoint_overtaken_by_a_newer_one_is_not_answered():
    """A reordered older ATTITUDE_TARGET would reach the autopilot after the newer one's
    answer and replace it; one stamped the same is a retransmission and is answered."""
    core = ready_core(t_ms=1000)
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(1040)))
    assert core.handle(setpoint(1020)) == [], "late: no answer, and one is no alarm"
    assert core.counters["setpoint_out_of_order"] == 1
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(1040))), "a retransmission"
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(1060)))
    assert core.counters["setpoints_answered"] == 3


def test_setpoints_refused_for_their_stamps_are_reported_once_three_in_a_row():
    """Refused for their time stamps, they went unanswered without a word (a black-box
    audit: 100 setpoints refused, no STATUSTEXT, until the autopilot's failsafe acted).
    One refusal between answered setpoints (a reordered copy) is no alarm."""
    core = ready_core(t_ms=1000)
    replies = [core.handle(setpoint(4000 + 20 * k)) for k in range(4)]  # 3 s ahead
    assert core.counters["clock_ahead"] == 4
    assert [kinds(r) for r in replies] == [[], [], ["STATUSTEXT"], []]
    assert replies[2][0].text == "RTA ignoring setpoint: stamp 3.04 s ahead"


def test_a_late_copy_now_and_then_is_counted_but_never_reported():
    """A 50 Hz autopilot whose link delivers every 25th setpoint again, late (a black-box
    audit: a CRITICAL "ignoring setpoint" every 2 s, while every setpoint was answered)."""
    core = ready_core(t_ms=1000)
    reports = []
    for k in range(1, 301):
        t_ms = 1000 + 20 * k
        for msg in state(t_ms):
            core.handle(msg)
        assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(t_ms)))
        if k % 25 == 0:
            reports += core.handle(setpoint(t_ms - 20))
    assert core.counters["setpoint_out_of_order"] == 12
    assert reports == []


def test_after_a_reboot_the_new_clocks_setpoints_are_answered():
    wall = _Clock()
    core = RTACore(load_mission(MISSION_PATH), clock=wall)
    for msg in [*origin_messages(), *state(60_000)]:
        core.handle(msg)
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(60_000)))
    wall.now_s += CLOCK_JUMP_SILENCE_S
    for t_ms in (200, 220, 240):  # the rebooted autopilot's first messages
        core.handle(state(t_ms)[0])
    assert core.own.clock_resets == 1
    for msg in [*origin_messages(), *state(260)]:
        core.handle(msg)
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(260)))
    assert core.counters["setpoint_out_of_order"] == 0


def test_a_stopped_autopilot_clock_holds_the_setpoints_until_it_moves_again():
    """Telemetry and setpoints repeated with the same stamp look fresh on the vehicle's
    clock for ever: after ``stale_after_s`` of wall time without it moving, hold."""
    wall = _Clock()
    core = RTACore(load_mission(MISSION_PATH), clock=wall)
    for msg in [*origin_messages(), *state(1000)]:
        core.handle(msg)
    stale_after_s = core.stale_after_s
    answered_for_s = []
    reports = []
    for _ in range(40):  # 1.6 s of a frozen autopilot at 25 Hz
        for msg in state(1000):
            assert core.handle(msg) == []
        replies = core.handle(setpoint(1000))
        if "SET_ATTITUDE_TARGET" in kinds(replies):
            answered_for_s.append(wall.now_s - 10.0)
        reports += [m.text for m in replies if m.get_type() == "STATUSTEXT"]
        wall.now_s += 0.04
    assert stale_after_s == 0.5
    assert len(answered_for_s) == 13 and max(answered_for_s) <= stale_after_s
    assert reports == ["RTA holding: autopilot clock stopped 0.52 s"]
    assert core.counters["held_clock_stopped"] == 40 - 13

    for msg in state(1020):  # the clock moves again: answered again at once
        core.handle(msg)
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(1020)))
    assert core.holding is None


def _fly_real_time(core, wall, start_ms, end_ms, extra=None):
    """Telemetry and a setpoint every 20 ms of vehicle and wall time; ``extra`` maps a
    time (ms) to one more message sent just before that burst. Returns the roll angle
    (rad) each answered setpoint was filtered with, by time."""
    rolls = {}
    for t_ms in range(start_ms, end_ms, 20):
        wall.now_s += 0.02
        if extra and t_ms in extra:
            core.handle(extra[t_ms])
        for msg in state(t_ms):
            core.handle(msg)
        if "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(t_ms))):
            rolls[t_ms] = float(core.last_answer.result.rows.h[2])  # bank-max: limit - roll
    return rolls


@pytest.mark.parametrize("ahead_ms", [700, 1000, 1900])
@pytest.mark.parametrize("forged", ["attitude", "position", "setpoint"])
def test_one_message_stamped_ahead_of_the_clock_is_refused(forged, ahead_ms):
    """A single ATTITUDE, LOCAL_POSITION_NED or ATTITUDE_TARGET stamped up to 2 s in the
    future, 20 ms after the last message: refused as ``clock_ahead``. Before, it moved the
    clock, its state was used, and every genuine message after it was refused as late
    until the clock caught up (about 2 s without answers, and the autopilot's failsafe)."""
    wall = _Clock()
    core = RTACore(load_mission(MISSION_PATH), clock=wall)
    for msg in origin_messages():
        core.handle(msg)
    at_ms = 1500
    bad = {
        "attitude": attitude(at_ms + ahead_ms, roll=0.3),
        "position": position(at_ms + ahead_ms, x=3000.0),
        "setpoint": setpoint(at_ms + ahead_ms),
    }[forged]
    rolls = _fly_real_time(core, wall, 1000, 3000, extra={at_ms: bad})
    assert core.counters["clock_ahead"] == 1
    assert len(rolls) == 100, "every genuine setpoint answered"
    bank_max = core.filter.settings.envelope.bank_rad
    assert all(h == pytest.approx(bank_max, abs=1e-6) for h in rolls.values()), "wings level"
    assert core.own.rejected["out_of_order"] == 0
    assert core.counters["setpoint_out_of_order"] == 0


def test_telemetry_that_comes_back_after_a_gap_is_believed():
    """The autopilot's link is down for 1.5 s of wall time: its first messages after the
    gap are as far ahead as the time that passed, and are taken at once."""
    wall = _Clock()
    core = RTACore(load_mission(MISSION_PATH), clock=wall)
    for msg in origin_messages():
        core.handle(msg)
    before = _fly_real_time(core, wall, 1000, 1500)
    wall.now_s += 1.5
    after = _fly_real_time(core, wall, 3000, 3500)
    assert len(before) == len(after) == 25
    assert core.counters["clock_ahead"] == 0


@pytest.mark.parametrize("rate", [10, 40])
def test_a_fast_clock_that_lost_a_second_of_messages_is_followed_at_once(rate):
    """At ``rate`` times wall time, one second of vehicle time is lost: the first messages
    after it are 1 s ahead after 1/rate s of wall time. Three in a row confirm the step;
    waiting for a quarter second of wall silence (as for a jump of more than 2 s) left
    the autopilot without answers for 1.5-9 s of vehicle time."""
    wall = _Clock()
    core = RTACore(load_mission(MISSION_PATH), clock=wall)
    for msg in origin_messages():
        core.handle(msg)
    unanswered = []
    for t_ms in [*range(1000, 3000, 20), *range(4000, 6000, 20)]:
        wall.now_s += 0.02 / rate if t_ms != 4000 else 1.0 / rate
        for msg in state(t_ms):
            core.handle(msg)
        if "SET_ATTITUDE_TARGET" not in kinds(core.handle(setpoint(t_ms))):
            unanswered.append(t_ms)
    assert unanswered in ([], [4000]), "at most the first setpoint after the loss"
    assert core.own.clock_jumps_ahead <= 1


def test_a_clock_faster_than_wall_time_is_followed_in_steps():
    """In lockstep the vehicle clock runs tens of times faster than wall time, one
    telemetry period per exchange: every step is taken."""
    wall = _Clock()
    core = RTACore(load_mission(MISSION_PATH), clock=wall)
    for msg in origin_messages():
        core.handle(msg)
    answered = 0
    for t_ms in range(1000, 5000, 20):
        wall.now_s += 0.0005
        for msg in state(t_ms):
            core.handle(msg)
        answered += "SET_ATTITUDE_TARGET" in kinds(core.handle(setpoint(t_ms)))
    assert answered == 200
    assert core.counters["clock_ahead"] == 0


def controller_setpoint(t_ms, u_des=(0.0, 0.0, 0.0), target=(1, 1)):
    """An offboard controller's SET_ATTITUDE_TARGET (its own clock), as a socket delivers it."""
    encoder = mavlink2.MAVLink(None, 1, 196)
    msg = encoder.set_attitude_target_encode(
        t_ms, *target, 128, [1.0, 0.0, 0.0, 0.0], u_des[1], u_des[2], 0.0, 0.45
    )
    return over_the_wire(msg, component_id=196)


def inline_core(t_ms=1000):
    core = RTACore(load_mission(MISSION_PATH), inline=True)
    for msg in [*origin_messages(), *state(t_ms)]:
        assert core.handle(msg) == []
    return core


def test_inline_a_controller_setpoint_is_answered_at_the_vehicles_time():
    """The controller's stamp is on its own clock: the command carries the vehicle time of
    the newest telemetry, so the autopilot can judge its freshness."""
    core = inline_core(t_ms=1000)
    replies = core.handle_upstream(controller_setpoint(7_200_000, (0.5, 0.1, 0.05)))
    (command,) = [m for m in replies if m.get_type() == "SET_ATTITUDE_TARGET"]
    assert command.time_boot_ms == 1000
    assert (command.target_system, command.target_component) == (1, 1)
    assert command.body_roll_rate == pytest.approx(
        0.1
    ) and command.body_pitch_rate == pytest.approx(0.05)
    np.testing.assert_allclose(core.last_answer.setpoint.u_des[1:], [0.1, 0.05], rtol=1e-6)
    for msg in state(1020):
        core.handle(msg)
    (command,) = [
        m
        for m in core.handle_upstream(controller_setpoint(7_200_010))
        if m.get_type() == "SET_ATTITUDE_TARGET"
    ]
    assert command.time_boot_ms == 1020
    assert core.counters["setpoints_answered"] == 2


def test_inline_the_autopilots_own_setpoint_is_not_answered():
    core = inline_core()
    assert core.handle(setpoint(1000)) == []
    assert core.counters["setpoints_answered"] == 0


def test_inline_setpoints_for_another_vehicle_are_dropped():
    core = inline_core()
    for target in ((2, 1), (1, 191)):
        assert core.handle_upstream(controller_setpoint(5000, target=target)) == []
    assert core.counters["upstream_wrong_target"] == 2
    assert "SET_ATTITUDE_TARGET" in kinds(
        core.handle_upstream(controller_setpoint(5000, target=(1, 0)))
    )


def test_inline_late_controller_setpoints_are_refused_but_a_restarted_controller_is_served():
    core = inline_core()
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle_upstream(controller_setpoint(50_000)))
    assert core.handle_upstream(controller_setpoint(49_990)) == []
    assert core.counters["setpoint_out_of_order"] == 1
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle_upstream(controller_setpoint(50_000)))
    assert "SET_ATTITUDE_TARGET" in kinds(core.handle_upstream(controller_setpoint(120))), (
        "a stamp far behind the newest is a restarted controller"
    )
    assert core.counters["setpoint_out_of_order"] == 1


def test_inline_without_telemetry_the_setpoint_is_held():
    core = RTACore(load_mission(MISSION_PATH), inline=True)
    (report,) = core.handle_upstream(controller_setpoint(5000))
    assert report.get_type() == "STATUSTEXT"
    assert report.text == "RTA holding: no autopilot telemetry yet"
    assert core.counters["held_no_state"] == 1


def test_inline_a_bad_controller_setpoint_is_refused_and_said_so():
    core = inline_core()
    msg = controller_setpoint(5000)
    msg.thrust = 1.5
    (report,) = core.handle_upstream(msg)
    assert report.text == "RTA bad setpoint: thrust outside 0..1"
    assert core.summary()["setpoint_thrust_out_of_range"] == 1


def fly_head_on(core, echo, steps=40):
    """50 Hz setpoints with an intruder head-on; ``echo``: each repeats the last command."""
    core.handle(adsb([0, 900, -140], [0, -20.0, 0], ORIGIN))  # rates inside the box
    texts, command = [], None
    for k in range(steps):
        t_ms = 1000 + 20 * k
        for msg in state(t_ms):
            core.handle(msg)
        msg = telemetry.attitude_target(ENCODER, t_ms, np.zeros(7), np.zeros(3), 0.0, THRUST_MAP)
        if echo and command is not None:
            msg.body_roll_rate, msg.body_pitch_rate = (
                command.body_roll_rate,
                command.body_pitch_rate,
            )
        replies = core.handle(over_the_wire(msg))
        texts += [m.text for m in replies if m.get_type() == "STATUSTEXT"]
        command = next(m for m in replies if m.get_type() == "SET_ATTITUDE_TARGET")
    return texts


def test_an_autopilot_that_reports_back_the_rtas_command_is_told_to_run_inline():
    """PX4 in offboard mode reports the setpoint it was sent: the RTA would filter itself."""
    core = ready_core()
    texts = fly_head_on(core, echo=True)
    assert core.counters["interventions"] > 30
    assert core.counters["setpoint_repeats_command"] >= 30
    assert texts.count("RTA setpoint repeats its command: use --upstream") == 1


def test_a_command_that_only_rounded_the_rates_is_not_taken_for_an_echo():
    """In ``rta sim`` a desired roll rate of -3.8e-33 rad/s went out as 0, and the next
    setpoint's exact 0 (a nominal controller flying straight) counted as an echo: the
    daemon told the mock autopilot to run it inline (the encounter audit of 2026-12-25)."""
    check = EchoCheck(np.array([-3.0, -1.0, -0.3]), np.array([3.0, 1.0, 0.3]))
    check.commanded(np.array([0.3, -3.8e-33, 0.0]), np.array([-0.25, 0.0, 0.0]))
    assert not check.repeats_command(0.0, -0.0)
    check.commanded(np.array([0.3, 0.1, 0.0]), np.array([-0.25, 0.2, 0.0]))
    assert check.repeats_command(*struct.unpack("<2f", struct.pack("<2f", 0.2, 0.0)))


def test_a_nominal_setpoint_is_not_taken_for_an_echo():
    core = ready_core()
    texts = fly_head_on(core, echo=False)
    assert core.counters["interventions"] > 30
    assert "setpoint_repeats_command" not in core.counters
    assert not any("repeats" in text for text in texts)
