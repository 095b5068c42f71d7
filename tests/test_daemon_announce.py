"""The daemon announces itself every 0.1 s until the autopilot is heard, then once a second.

An autopilot on ``udpin`` learns the daemon's address from what it receives; a daemon
that started first lost its first heartbeat and used to wait a whole second for the
next one, which delayed the start of a flight by that second.
"""

import re
import subprocess
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import load_mission
from mavio import MavEndpoint
from rta.loopback import daemon_command
from tests.support.procs import daemon_config

pytestmark = pytest.mark.loopback

CONFIG = "configs/uav-static-25.yaml"
START_S = 20.0  # longest wait for the daemon to come up (imports, set-up)


def _daemon_heartbeats(endpoint: MavEndpoint, seconds: float) -> int:
    """HEARTBEATs from the daemon (component 191) received within ``seconds``."""
    count = 0
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        for msg in endpoint.poll(left):
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 191:
                count += 1
    return count


def test_heartbeats_are_frequent_until_the_autopilot_is_heard_then_once_a_second(tmp_path):
    config, port = daemon_config(load_mission(CONFIG), tmp_path / "m.yaml")
    autopilot = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1)  # plays the autopilot
    daemon = subprocess.Popen(
        daemon_command(config, tmp_path / "logs"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + START_S
        while not _daemon_heartbeats(autopilot, 0.2):
            assert time.monotonic() < deadline, f"no heartbeat within {START_S:.0f} s"
            assert daemon.poll() is None, f"the daemon exited with {daemon.returncode}"
        # nothing from the autopilot yet: about ten a second (it was one)
        assert _daemon_heartbeats(autopilot, 1.0) >= 4

        autopilot.send(
            autopilot.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_FIXED_WING,
                mavlink2.MAV_AUTOPILOT_GENERIC,
                0,
                0,
                mavlink2.MAV_STATE_ACTIVE,
            )
        )
        _daemon_heartbeats(autopilot, 0.3)  # what was already on its way
        assert _daemon_heartbeats(autopilot, 2.0) <= 3  # heard: once a second
    finally:
        autopilot.close()
        daemon.terminate()  # SIGTERM to our own child's pid
        daemon.wait(timeout=10)


def test_a_daemon_that_never_hears_its_autopilot_says_so(tmp_path):
    """Heartbeats from system 7 only (the mission says 1): after 3 s the daemon warns,
    naming the ids it listens for and how many messages came from other senders."""
    config, port = daemon_config(load_mission(CONFIG), tmp_path / "m.yaml")
    stranger = MavEndpoint(f"udpin:127.0.0.1:{port}", 7, 1)
    log_path = tmp_path / "daemon.log"
    with log_path.open("w") as log_file:
        daemon = subprocess.Popen(
            daemon_command(config, tmp_path / "logs"), stdout=subprocess.DEVNULL, stderr=log_file
        )
        try:
            deadline = time.monotonic() + START_S
            while not _daemon_heartbeats(stranger, 0.2):
                assert time.monotonic() < deadline, f"no heartbeat within {START_S:.0f} s"
            end = time.monotonic() + 4.5
            while time.monotonic() < end:
                stranger.send(
                    stranger.mav.heartbeat_encode(
                        mavlink2.MAV_TYPE_FIXED_WING,
                        mavlink2.MAV_AUTOPILOT_GENERIC,
                        0,
                        0,
                        mavlink2.MAV_STATE_ACTIVE,
                    )
                )
                _daemon_heartbeats(stranger, 0.25)
        finally:
            stranger.close()
            daemon.terminate()  # SIGTERM to our own child's pid
            daemon.wait(timeout=10)
    text = log_path.read_text()
    assert "nothing heard from the autopilot 1/1 on udpout:127.0.0.1:" in text, text
    assert re.search(r"for \d+ s \(([1-9]\d*) messages from other senders\)", text), text
    assert "mavlink.system_id" in text
