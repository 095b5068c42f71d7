"""The daemon asks for the NED origin with MAV_CMD_REQUEST_MESSAGE; the autopilot answers it."""

import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import load_mission
from mavio import MavEndpoint
from rta.daemon.core import RTACore
from rta.loopback import free_udp_port, write_mission

pytestmark = pytest.mark.loopback

CONFIG = "configs/uav-static-25.yaml"


def test_core_requests_both_origin_messages():
    core = RTACore(load_mission(CONFIG))
    requests = core.origin_requests()
    assert [r.command for r in requests] == [mavlink2.MAV_CMD_REQUEST_MESSAGE] * 2
    assert {round(r.param1) for r in requests} == {
        mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
        mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
    }
    assert all((r.target_system, r.target_component) == (1, 1) for r in requests)


def _request(client: MavEndpoint, kind: str) -> mavlink2.MAVLink_message:
    """MAV_CMD_REQUEST_MESSAGE for GPS_GLOBAL_ORIGIN as a COMMAND_LONG or a COMMAND_INT."""
    origin_id = mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
    if kind == "COMMAND_INT":
        return client.mav.command_int_encode(
            1, 1, 0, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 0, origin_id, 0, 0, 0, 0, 0, 0
        )
    return client.mav.command_long_encode(
        1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, origin_id, 0, 0, 0, 0, 0, 0
    )


@pytest.mark.parametrize("kind", ["COMMAND_LONG", "COMMAND_INT"])
def test_autopilot_answers_an_origin_request(tmp_path, kind):
    mission = load_mission(CONFIG)
    port = free_udp_port()
    config = write_mission(mission, tmp_path / "m.yaml")
    autopilot = subprocess.Popen(
        [sys.executable, "-m", "sim_autopilot", "--config", str(config), "--no-lockstep",
         "--listen", f"udpin:127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    client = MavEndpoint(f"udpout:127.0.0.1:{port}", 1, 191)
    try:
        acks, origins = [], []
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not (acks and origins):
            client.send(_request(client, kind))
            for msg in client.poll(0.2):
                if msg.get_type() == "COMMAND_ACK":
                    acks.append(msg)
                elif msg.get_type() == "GPS_GLOBAL_ORIGIN":
                    origins.append(msg)
        assert acks, "no COMMAND_ACK within 10 s"
        assert acks[0].command == mavlink2.MAV_CMD_REQUEST_MESSAGE
        assert acks[0].result == mavlink2.MAV_RESULT_ACCEPTED
        assert origins[0].latitude == round(mission.origin.lat_deg * 1e7)
        assert origins[0].altitude == round(mission.origin.alt_m * 1000)
    finally:
        client.close()
        autopilot.terminate()
        autopilot.wait(timeout=10)
