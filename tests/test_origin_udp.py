"""Over UDP: an ArduPilot-style home away from the EKF origin no longer shifts the traffic.

ArduPilot sends HOME_POSITION with ``x = y = z = 0`` wherever home is, and its
LOCAL_POSITION_NED is relative to its EKF origin. A client playing such an autopilot
puts home 60 m north of that origin and never sends GPS_GLOBAL_ORIGIN; an intruder
comes head-on along the aircraft's track. With home taken for the origin, the daemon
placed the intruder 60 m abeam, outside its 30 m collision radius, and never
intervened (an audit's collision). The real daemon must move its origin to where
GLOBAL_POSITION_INT and LOCAL_POSITION_NED put it, and intervene.
"""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.geodesy import GeodeticOrigin
from fixedwing.mission import load_mission
from mavio import MavEndpoint
from sim_autopilot import telemetry
from tests.support.procs import daemon_config, daemon_heard_by

pytestmark = pytest.mark.loopback

CONFIG = "configs/uav-oncoming-25.yaml"
START_S = 20.0  # longest wait for the daemon to come up (imports, set-up)
STEP_MS = 20
SPEED_MPS = 25.0


@pytest.mark.parametrize(
    ("home_north_m", "start_east_m"),
    [(60.0, 0.0), (35.0, 3000.0)],
    ids=["home-60-m-off", "home-35-m-off-3-km-out"],
)
def test_the_daemon_moves_an_ardupilot_home_origin_to_the_position_and_avoids(
    tmp_path, home_north_m, start_east_m
):
    """The second case is a daemon (re)started 3 km from the EKF origin: a first version
    of the check allowed 10 m + 1 % of that distance and never corrected 35 m."""
    mission = load_mission(CONFIG).with_filter("c3bf")
    origin = GeodeticOrigin(mission.origin.lat_deg, mission.origin.lon_deg, mission.origin.alt_m)
    home = origin.to_geodetic(np.array([home_north_m, 0.0, 0.0]))
    config, port = daemon_config(mission, tmp_path / "m.yaml")
    autopilot = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1)
    mav = autopilot.mav
    daemon = daemon_heard_by(autopilot, config, tmp_path / "logs", START_S)
    texts, answers = [], 0
    try:
        for step in range(250):  # 5 s of flight at 50 Hz, at about real time
            t_ms = 10_000 + step * STEP_MS
            t_s = step * STEP_MS / 1000.0
            east = start_east_m + SPEED_MPS * t_s
            x = np.array([0.0, east, -150.0, 0.0, 0.0, math.pi / 2, SPEED_MPS])
            out = telemetry.state_messages(mav, t_ms, x, np.zeros(3), 0.45, origin)
            if step % 50 == 0:
                out.append(
                    mav.heartbeat_encode(
                        mavlink2.MAV_TYPE_FIXED_WING,
                        mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        0,
                        0,
                        mavlink2.MAV_STATE_ACTIVE,
                    )
                )
                lat, lon, alt = (round(home[0] * 1e7), round(home[1] * 1e7), round(home[2] * 1e3))
                out.append(mav.home_position_encode(lat, lon, alt, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
            if step % 25 == 0:  # the intruder head-on, 1000 m ahead at t = 0, at 2 Hz
                intruder = np.array([0.0, start_east_m + 1000.0 - SPEED_MPS * t_s, -150.0])
                out.append(
                    telemetry.adsb_vehicle(
                        mav, 0xA1B2C3, "HEADON", intruder, np.array([0.0, -SPEED_MPS, 0.0]), origin
                    )
                )
            out.append(mav.attitude_target_encode(t_ms, 128, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.45))
            for msg in out:
                autopilot.send(msg)
            for msg in autopilot.poll(STEP_MS / 1000.0):
                if msg.get_srcComponent() != 191:
                    continue
                if msg.get_type() == "STATUSTEXT":
                    texts.append(msg.text)
                elif msg.get_type() == "SET_ATTITUDE_TARGET":
                    answers += 1
    finally:
        autopilot.close()
        daemon.terminate()  # SIGTERM to our own child's pid
        daemon.wait(timeout=10)
    assert answers > 100, f"only {answers} setpoints answered"
    assert f"RTA origin moved {home_north_m:.0f} m to fit position" in texts
    assert any(t.startswith("RTA intervening") for t in texts), texts
