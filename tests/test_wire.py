"""rta sim's in-memory wire rounds a message exactly as packing and parsing it would."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.dubins import body_axes_rows
from fixedwing.geodesy import GeodeticOrigin
from rta.sim.wire import across_the_wire
from sim_autopilot import telemetry
from sim_autopilot.telemetry import euler_on_the_wire

ENCODER = mavlink2.MAVLink(None, 1, 1)
DECODER = mavlink2.MAVLink(None)

MESSAGES = {
    "ATTITUDE_TARGET": lambda: ENCODER.attitude_target_encode(
        1234, 128, [0.9, 0.1 / 3, math.pi / 7, 1e-9], 0.1, -0.2 / 3, math.e, 0.123456789
    ),
    "ATTITUDE": lambda: ENCODER.attitude_encode(20, 0.3, -0.1 / 7, math.pi, 1 / 3, 2 / 3, 0.0),
    "LOCAL_POSITION_NED": lambda: ENCODER.local_position_ned_encode(
        20, 12345.678901, -9876.54321, -1000.000001, 169.99999, -0.3, 1e-7
    ),
    "VFR_HUD": lambda: ENCODER.vfr_hud_encode(170.000001, 169.9, 90, 50, 1900.123456, -0.5),
    "ADSB_VEHICLE": lambda: ENCODER.adsb_vehicle_encode(
        0xA1B2C3, 130213000, 775670000, 1, 1901000, 27000, 10000, -500, b"TRF001", 1, 0, 255, 1200
    ),
}


@pytest.mark.parametrize("name", MESSAGES)
def test_rounding_equals_pack_and_decode(name):
    packed = MESSAGES[name]()
    decoded = DECODER.decode(bytearray(packed.pack(ENCODER)))
    rounded = across_the_wire(MESSAGES[name](), 1, 1)
    for field in packed.fieldnames:
        assert getattr(rounded, field) == getattr(decoded, field), field
    assert (rounded.get_srcSystem(), rounded.get_srcComponent()) == (1, 1)


def test_the_sender_is_stamped_in_the_header():
    msg = across_the_wire(MESSAGES["ATTITUDE"](), 7, 191)
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (7, 191)


@pytest.mark.parametrize(
    "angles",
    [
        (0.1, 0.2, 0.3),  # in range: unchanged
        (9.8, 0.1, -0.4),  # rolled over three times
        (0.2, 2.0, 1.0),  # past the vertical: the same attitude flipped
        (-0.3, -3.79, 7.5),  # pitched over backwards, yaw after a long turn
        (math.pi, -math.pi / 2, -math.pi),
    ],
)
def test_attitude_angles_go_out_in_range_as_the_same_rotation(angles):
    phi, theta, psi = euler_on_the_wire(*angles)
    assert abs(phi) <= math.pi and abs(theta) <= math.pi / 2 and abs(psi) <= math.pi
    expected, got = body_axes_rows(*angles), body_axes_rows(phi, theta, psi)
    for row_e, row_g in zip(expected, got, strict=True):
        assert row_g == pytest.approx(row_e, abs=1e-12)
    if angles == (0.1, 0.2, 0.3):
        assert (phi, theta, psi) == angles


def test_global_position_saturates_where_its_altitude_no_longer_fits():
    """Far out on the tangent plane the altitude in mm exceeds int32: saturate, do not crash."""
    origin = GeodeticOrigin(47.0, 8.0, 500.0)
    mav = mavlink2.MAVLink(None, 1, 1)
    x = np.array([9.0e6, 0.0, -1000.0, 0.0, 0.0, 0.0, 25.0])
    messages = telemetry.state_messages(mav, 0, x, np.zeros(3), 0.5, origin)
    (position,) = [m for m in messages if m.get_type() == "GLOBAL_POSITION_INT"]
    assert position.alt == 2**31 - 1 and position.relative_alt == 1_000_000
    assert len(position.pack(mav)) > 0
