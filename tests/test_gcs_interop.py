"""A ground station nobody here wrote sees the mock autopilot as a vehicle.

MAVProxy (ArduPilot's ground station, from PyPI, run headless) connects to a real-time
``sim-autopilot`` and routes its traffic to a plain pymavlink client, as a user's
script behind a GCS would get it. The client checks what arrives against the mission:
the vehicle's identity, attitude, position in both frames (the geodetic one with an
independent tangent-plane formula, not the project's geodesy) and the ADS-B traffic.

MAVProxy needs ``pip install pyserial`` and ``pip install --no-deps mavproxy``: its
other declared dependencies (wxPython-era GUI, OpenCV, VTK, matplotlib) serve modules
that headless routing (``--daemon --non-interactive``) does not load.
"""

import json
import math
import os
import re
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import Mission, load_mission
from rta.loopback import free_udp_port, write_mission

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "uav-oncoming-25.yaml"
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
DURATION_S = 15.0
SPEED = 2.0
WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3

pytestmark = [pytest.mark.loopback, pytest.mark.slow]


def tangent_plane_m(lat_e7: int, lon_e7: int, origin) -> np.ndarray:
    """North and east (m) of ``origin`` for degE7 lat/lon, on the WGS-84 tangent plane.

    Good to millimetres within a few kilometres; written here from the ellipsoid's
    radii of curvature so that the check does not lean on the project's geodesy.
    """
    phi = math.radians(origin.lat_deg)
    w = 1.0 - WGS84_E2 * math.sin(phi) ** 2
    meridian_m = WGS84_A_M * (1.0 - WGS84_E2) / w**1.5
    prime_vertical_m = WGS84_A_M / math.sqrt(w)
    north = math.radians(lat_e7 / 1e7 - origin.lat_deg) * meridian_m
    east = math.radians(lon_e7 / 1e7 - origin.lon_deg) * prime_vertical_m * math.cos(phi)
    return np.array([north, east])


def stop(process: subprocess.Popen) -> None:
    """SIGTERM by pid, SIGKILL after a grace period."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=5.0)


def short_mission(tmp_path: Path) -> tuple[Mission, Path, int]:
    mission = load_mission(CONFIG)
    port = free_udp_port()
    link = mission.mavlink.model_copy(
        update={"autopilot_url": f"udpin:127.0.0.1:{port}", "rta_url": f"udpout:127.0.0.1:{port}"}
    )
    sim = mission.sim.model_copy(update={"duration_s": DURATION_S})
    mission = mission.model_copy(update={"mavlink": link, "sim": sim})
    return mission, write_mission(mission, tmp_path / "mission.yaml"), port


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """Fly once behind MAVProxy; every message the client got, in arrival order."""
    assert MAVPROXY.exists(), (
        f"MAVProxy is not installed next to {sys.executable}: "
        "pip install pyserial && pip install --no-deps mavproxy"
    )
    tmp_path = tmp_path_factory.mktemp("gcs")
    mission, config, ap_port = short_mission(tmp_path)
    client_port = free_udp_port()
    autopilot_argv = [
        sys.executable, "-m", "sim_autopilot", "--config", str(config), "--no-lockstep",
        "--speed", str(SPEED), "--result", str(tmp_path / "result.json"),
    ]  # fmt: skip
    # The autopilot listens (udpin): MAVProxy must speak first, and does, with its GCS
    # heartbeat. HOME points at the test folder so no user's MAVProxy start-up script runs.
    mavproxy_argv = [
        sys.executable, str(MAVPROXY), f"--master=udpout:127.0.0.1:{ap_port}",
        f"--out=udpout:127.0.0.1:{client_port}", "--daemon", "--non-interactive", "--no-state",
    ]  # fmt: skip
    previous = os.environ.get("MAVLINK20")
    os.environ["MAVLINK20"] = "1"  # pymavlink picks MAVLink 2 from the environment
    client = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{client_port}", source_system=254, source_component=190
    )
    started: list[subprocess.Popen] = []
    arrivals = []
    try:
        with (tmp_path / "autopilot.log").open("w") as autopilot_log:
            started.append(
                subprocess.Popen(
                    autopilot_argv,
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=autopilot_log,
                )
            )
        with (tmp_path / "mavproxy.log").open("w") as mavproxy_log:
            started.append(
                subprocess.Popen(
                    mavproxy_argv,
                    stdin=subprocess.DEVNULL,
                    stdout=mavproxy_log,
                    stderr=subprocess.STDOUT,
                    cwd=tmp_path,
                    env={**os.environ, "HOME": str(tmp_path)},
                )
            )
        autopilot = started[0]
        deadline = time.monotonic() + DURATION_S / SPEED + 30.0
        ended_at = None
        while time.monotonic() < deadline:
            msg = client.recv_match(blocking=True, timeout=0.1)
            if msg is not None and msg.get_type() != "BAD_DATA":
                arrivals.append(msg)
                if msg.get_type() == "STATUSTEXT" and msg.text == "flight complete":
                    break  # the autopilot's last word, through MAVProxy
            if ended_at is None and autopilot.poll() is not None:
                ended_at = time.monotonic()
            if ended_at is not None and time.monotonic() > ended_at + 2.0:
                break
        code = autopilot.wait(timeout=10.0)
    finally:
        client.close()
        for process in reversed(started):
            stop(process)
        if previous is None:
            os.environ.pop("MAVLINK20", None)
        else:
            os.environ["MAVLINK20"] = previous
    log = (tmp_path / "autopilot.log").read_text(errors="replace")
    assert code == 0, f"the flight did not end cleanly in time (code {code})\n{log[-2000:]}"
    by_type = defaultdict(list)
    for msg in arrivals:
        by_type[msg.get_type()].append(msg)
    return {
        "mission": mission,
        "arrivals": arrivals,
        "by_type": by_type,
        "mavproxy_log": (tmp_path / "mavproxy.log").read_text(errors="replace"),
        "result": json.loads((tmp_path / "result.json").read_text()),
    }


def test_mavproxy_detects_the_vehicle_and_is_heard_by_it(flight):
    log = flight["mavproxy_log"]
    for line in ("Detected vehicle 1:1", "online system 1", "ARMED"):
        assert re.search(f"^{line}", log, re.M), f"MAVProxy did not say {line!r}\n{log[-2000:]}"
    assert flight["result"]["link"]["rx_messages"] > 0, "the autopilot heard MAVProxy"
    setpoints = round(DURATION_S / flight["mission"].sim.control_period_s)
    for kind in ("ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "VFR_HUD"):
        count = len(flight["by_type"][kind])
        assert count > setpoints / 2, f"only {count} {kind} of {setpoints} came through"
    texts = [m.text for m in flight["by_type"]["STATUSTEXT"]]
    assert texts and texts[-1] == "flight complete", texts


def test_the_heartbeat_is_an_armed_fixed_wing(flight):
    heartbeats = [
        m
        for m in flight["by_type"]["HEARTBEAT"]
        if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
    ]
    assert len(heartbeats) >= 2, "the vehicle's HEARTBEAT came through about once a second"
    for hb in heartbeats:
        assert hb.type == mavlink2.MAV_TYPE_FIXED_WING
        assert hb.autopilot == mavlink2.MAV_AUTOPILOT_GENERIC
        assert hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mavlink2.MAV_STATE_ACTIVE


def test_attitude_and_airspeed_are_sane(flight):
    mission = flight["mission"]
    limits = mission.vehicle.limits
    attitudes = flight["by_type"]["ATTITUDE"]
    for att in attitudes:
        assert all(math.isfinite(v) for v in (att.roll, att.pitch, att.yaw))
        assert abs(att.roll) <= math.radians(limits.bank_deg) + 1e-3
        assert abs(att.pitch) <= math.radians(limits.pitch_deg) + 1e-3
    initial_yaw = math.radians(mission.vehicle.initial.yaw_deg)
    assert attitudes[0].yaw == pytest.approx(initial_yaw, abs=0.2), "east-bound at first"
    for hud in flight["by_type"]["VFR_HUD"]:
        assert hud.airspeed == pytest.approx(mission.mission.speed_mps, abs=5.0)


def test_global_position_agrees_with_the_origin_and_the_local_position(flight):
    mission = flight["mission"]
    origin = mission.origin
    (gps_origin, *_) = flight["by_type"]["GPS_GLOBAL_ORIGIN"]
    assert (gps_origin.latitude, gps_origin.longitude, gps_origin.altitude) == (
        round(origin.lat_deg * 1e7),
        round(origin.lon_deg * 1e7),
        round(origin.alt_m * 1000),
    )
    local = {m.time_boot_ms: m for m in flight["by_type"]["LOCAL_POSITION_NED"]}
    matched = 0
    for gpi in flight["by_type"]["GLOBAL_POSITION_INT"]:
        ned = local.get(gpi.time_boot_ms)
        if ned is None:
            continue
        matched += 1
        ne = tangent_plane_m(gpi.lat, gpi.lon, origin)
        assert ne == pytest.approx([ned.x, ned.y], abs=0.5), f"at {gpi.time_boot_ms} ms"
        assert gpi.alt / 1000.0 == pytest.approx(origin.alt_m - ned.z, abs=0.5)  # mm AMSL
        assert gpi.relative_alt == pytest.approx(-ned.z * 1000.0, abs=1.0)  # mm over origin
        assert [gpi.vx, gpi.vy, gpi.vz] == pytest.approx(
            [ned.vx * 100.0, ned.vy * 100.0, ned.vz * 100.0], abs=1.0
        )  # cm/s
        assert 0 <= gpi.hdg < 36000
    assert matched > len(local) / 2

    initial = mission.vehicle.initial
    first = flight["by_type"]["LOCAL_POSITION_NED"][0]
    t_s = first.time_boot_ms / 1000.0
    expected = np.array(initial.position_ned_m) + [0.0, initial.speed_mps * t_s, 0.0]
    assert [first.x, first.y, first.z] == pytest.approx(expected, abs=2.0)
    last = flight["by_type"]["LOCAL_POSITION_NED"][-1]
    assert last.y > first.y + 0.5 * initial.speed_mps * DURATION_S, "flying east"


def test_adsb_reports_follow_the_traffic(flight):
    mission = flight["mission"]
    origin = mission.origin
    (traffic,) = mission.traffic
    velocity = np.array(traffic.velocity_ned_mps)
    needed = mavlink2.ADSB_FLAGS_VALID_COORDS | mavlink2.ADSB_FLAGS_VALID_ALTITUDE
    reports = 0
    step_s = None
    # ADSB_VEHICLE has no time field: each report follows the state of its step on the wire
    for msg in flight["arrivals"]:
        if msg.get_type() == "LOCAL_POSITION_NED":
            step_s = msg.time_boot_ms / 1000.0
        if msg.get_type() != "ADSB_VEHICLE" or step_s is None:
            continue
        reports += 1
        assert (msg.ICAO_address, msg.callsign) == (traffic.icao, traffic.callsign)
        assert msg.flags & needed == needed
        assert msg.altitude_type == mavlink2.ADSB_ALTITUDE_TYPE_GEOMETRIC
        heading_cdeg = round(math.degrees(math.atan2(velocity[1], velocity[0])) * 100) % 36000
        assert msg.heading == heading_cdeg
        assert msg.hor_velocity == round(math.hypot(velocity[0], velocity[1]) * 100)  # cm/s
        assert msg.ver_velocity == round(-velocity[2] * 100)  # cm/s, positive up
        position = np.array(traffic.position_ned_m) + step_s * velocity
        ne = tangent_plane_m(msg.lat, msg.lon, origin)
        assert ne == pytest.approx(position[:2], abs=0.5), f"traffic at {step_s} s"
        assert msg.altitude / 1000.0 == pytest.approx(origin.alt_m - position[2], abs=0.5)
    expected = DURATION_S * mission.sim.adsb_hz
    assert reports >= 0.5 * expected, f"only {reports} ADSB_VEHICLE of {expected:.0f}"
