"""An own-state stream that comes too slowly is asked for faster (MAV_CMD_SET_MESSAGE_INTERVAL).

PX4's default telemetry streams LOCAL_POSITION_NED at 1 Hz: the daemon, which needs it
at least every ``rta.stale_after_s`` (0.5 s), held every other second and the autopilot
left offboard mode (a PX4-like client's audit). The daemon now asks for the stream a hold
named, four times per ``rta.stale_after_s``, for as long as holds keep naming it.
"""

import math
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

import rta.daemon.service as service
from fixedwing.geodesy import GeodeticOrigin
from fixedwing.mission import load_mission
from mavio import MavEndpoint
from rta.daemon import DaemonOptions, RTADaemon
from rta.daemon.core import RTACore
from rta.daemon.own_state import CLOCK_JUMP_SILENCE_S
from rta.daemon.slow_streams import WINDOW_S
from rta.loopback import free_udp_port
from sim_autopilot import telemetry
from tests.support.procs import daemon_config, daemon_heard_by
from tests.support.wire import over_the_wire

CONFIG = "configs/uav-oncoming-25.yaml"
START_S = 20.0  # longest wait for the daemon to come up (imports, set-up)
STEP_MS = 20
X = np.array([0.0, 0.0, -150.0, 0.0, 0.0, math.pi / 2, 25.0])


def core_with_origin(mission):
    core = RTACore(mission)
    origin = GeodeticOrigin(mission.origin.lat_deg, mission.origin.lon_deg, mission.origin.alt_m)
    for msg in telemetry.origin_messages(core.encoder, origin, 0):
        core.handle(over_the_wire(msg))
    return core, origin


def step(core, origin, t_ms, without=()):
    """The own-state messages of ``t_ms`` but those of types ``without``, then a setpoint."""
    for msg in telemetry.state_messages(core.encoder, t_ms, X, np.zeros(3), 0.45, origin):
        if msg.get_type() not in without:
            core.handle(over_the_wire(msg))
    target = telemetry.attitude_target(core.encoder, t_ms, X, np.zeros(3), 0.0, core.thrust_map)
    core.handle(over_the_wire(target))


NO_POSITION = ("LOCAL_POSITION_NED",)
ATTITUDE_ONLY = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD")


def test_a_stale_position_asks_for_local_position_at_four_per_stale_period():
    mission = load_mission(CONFIG)
    core, origin = core_with_origin(mission)
    assert core.stream_requests() == []
    step(core, origin, 1000)
    assert core.stream_requests() == [], "nothing is asked while the state is fresh"
    for t_ms in range(1020, 1700, STEP_MS):  # position held at 1.0 s: stale from 1.5 s
        step(core, origin, t_ms, without=NO_POSITION)
    assert core.stream_requests() == [], "holds named it for less than rta.stale_after_s"
    for t_ms in range(1700, 2100, STEP_MS):
        step(core, origin, t_ms, without=NO_POSITION)
    (request,) = core.stream_requests()
    assert request.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    assert (request.target_system, request.target_component) == (1, 1)
    assert round(request.param1) == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert request.param2 == pytest.approx(mission.rta.stale_after_s / 4.0 * 1e6)
    assert core.counters["stream_requested"] == 1
    step(core, origin, 2100)
    assert core.stream_requests() == [], "fresh now: the stream came at last"
    for t_ms in range(2120, 2120 + round(WINDOW_S * 1000) + 200, STEP_MS):
        step(core, origin, t_ms)
    assert core.stream_requests() == []


def test_streams_missing_for_a_stale_period_are_asked_for():
    core, origin = core_with_origin(load_mission(CONFIG))
    for t_ms in range(1000, 1600, STEP_MS):
        step(core, origin, t_ms, without=ATTITUDE_ONLY)
    asked = {round(r.param1) for r in core.stream_requests()}
    assert asked == {mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink2.MAVLINK_MSG_ID_VFR_HUD}


def test_a_stream_late_only_at_start_up_is_not_slowed_down():
    """A setpoint before the first VFR_HUD held the daemon "not received" for a moment,
    and it asked a 10 Hz VFR_HUD down to 8 Hz (a re-audit with a PX4-like client)."""
    core, origin = core_with_origin(load_mission(CONFIG))
    step(core, origin, 1000, without=ATTITUDE_ONLY)
    assert core.counters["held_no_state"] == 1
    for t_ms in range(1020, 3000, STEP_MS):
        step(core, origin, t_ms)
    assert core.stream_requests() == []


def test_an_autopilot_that_refuses_the_command_is_not_asked_again(caplog):
    core, origin = core_with_origin(load_mission(CONFIG))
    for t_ms in range(1000, 1620, STEP_MS):  # setpoints held "no position, airspeed" 0.6 s
        step(core, origin, t_ms, without=ATTITUDE_ONLY)

    def refusal(target_component):
        return over_the_wire(
            core.encoder.command_ack_encode(
                mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                mavlink2.MAV_RESULT_UNSUPPORTED,
                0,
                0,
                1,
                target_component,
            )
        )

    core.handle(refusal(191))
    assert core.counters["stream_request_refused"] == 0, "refused before it was asked"
    assert core.stream_requests()
    core.handle(refusal(190))  # another component's request, answered on the same link
    assert core.counters["stream_request_refused"] == 0
    assert core.stream_requests()
    core.handle(refusal(191))
    assert core.stream_requests() == []
    assert core.counters["stream_request_refused"] == 1
    assert any("refused MAV_CMD_SET_MESSAGE_INTERVAL" in r.getMessage() for r in caplog.records)


def test_a_rebooted_autopilot_is_asked_again_after_a_refusal():
    """A reboot can bring other firmware or settings: the refusal was the old one's."""
    core, origin = core_with_origin(load_mission(CONFIG))
    for t_ms in range(1000, 1620, STEP_MS):
        step(core, origin, t_ms, without=ATTITUDE_ONLY)
    assert core.stream_requests()
    core.handle(
        over_the_wire(
            core.encoder.command_ack_encode(
                mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAV_RESULT_UNSUPPORTED, 0, 0, 1, 191
            )
        )
    )
    assert core.stream_requests() == []
    for t_ms in range(1620, 8000, STEP_MS):
        step(core, origin, t_ms)
    time.sleep(CLOCK_JUMP_SILENCE_S)  # a rebooting autopilot is silent for a moment
    for t_ms in range(200, 1000, STEP_MS):  # the clock went back: a reboot
        step(core, origin, t_ms, without=ATTITUDE_ONLY)
    assert core.own.clock_resets == 1
    for msg in telemetry.origin_messages(core.encoder, origin, 1000):  # the new boot's origin
        core.handle(over_the_wire(msg))
    for t_ms in range(1000, 1620, STEP_MS):
        step(core, origin, t_ms, without=ATTITUDE_ONLY)
    asked = {round(r.param1) for r in core.stream_requests()}
    assert asked == {mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink2.MAVLINK_MSG_ID_VFR_HUD}


@pytest.mark.loopback
def test_the_daemon_gets_a_one_hertz_position_stream_raised_and_stops_holding(tmp_path):
    """A client streaming LOCAL_POSITION_NED at 1 Hz that honours SET_MESSAGE_INTERVAL."""
    mission = load_mission(CONFIG).with_filter("c3bf")
    origin = GeodeticOrigin(mission.origin.lat_deg, mission.origin.lon_deg, mission.origin.alt_m)
    config, port = daemon_config(mission, tmp_path / "m.yaml")
    autopilot = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1)
    mav = autopilot.mav
    daemon = daemon_heard_by(autopilot, config, tmp_path / "logs", START_S)
    position_every_ms, requests, answered = 1000, [], []
    try:
        for msg in telemetry.origin_messages(mav, origin, 0):
            autopilot.send(msg)
        for k in range(400):  # 8 s at 50 Hz, at about real time
            t_ms = 10_000 + k * STEP_MS
            for msg in telemetry.state_messages(mav, t_ms, X, np.zeros(3), 0.45, origin):
                if msg.get_type() != "LOCAL_POSITION_NED" or t_ms % position_every_ms == 0:
                    autopilot.send(msg)
            autopilot.send(
                telemetry.attitude_target(
                    mav, t_ms, X, np.zeros(3), 0.0, mission.vehicle.thrust.thrust_map()
                )
            )
            end = time.monotonic() + STEP_MS / 1000.0
            while (left := end - time.monotonic()) > 0:
                for msg in autopilot.poll(left):
                    kind = msg.get_type()
                    if kind == "SET_ATTITUDE_TARGET":
                        answered.append(msg.time_boot_ms)
                    elif (
                        kind == "COMMAND_LONG"
                        and msg.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
                    ):
                        requests.append((t_ms, round(msg.param1), msg.param2))
                        if round(msg.param1) == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                            position_every_ms = max(
                                STEP_MS, round(msg.param2 / 1000 / STEP_MS) * STEP_MS
                            )
    finally:
        autopilot.close()
        daemon.terminate()
        daemon.wait(timeout=10)
    assert requests, "the daemon never asked for the slow stream"
    first_ms, message_id, interval_us = requests[0]
    assert message_id == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert interval_us == pytest.approx(125_000)
    assert first_ms < 10_000 + 4000, "asked within 4 s of the first hold"
    late = [t for t in range(first_ms + 1000, 10_000 + 400 * STEP_MS, STEP_MS)]
    missing = sorted(set(late) - set(answered))
    assert len(missing) <= 3, f"setpoints still held after the request: {missing[:10]}"


def test_the_daemon_sends_stream_requests_at_most_every_two_seconds(monkeypatch):
    """The README's "every 2 s while so": the core would ask at every pass of the loop."""
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    daemon = RTADaemon(load_mission(CONFIG), DaemonOptions(autopilot_url=url))
    request = daemon.core.encoder.command_long_encode(
        1, 1, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 32, 125000, 0, 0, 0, 0, 0
    )
    monkeypatch.setattr(daemon.core, "stream_requests", lambda: [request])
    sent = []
    monkeypatch.setattr(daemon, "_send", lambda msg, answer_started_s=None: sent.append(msg))
    wall_s = [1000.0]
    monkeypatch.setattr(service.time, "monotonic", lambda: wall_s[0])
    try:
        for _ in range(41):  # 0 to 10 s of wall time, a pass every 0.25 s
            daemon._periodic()
            wall_s[0] += 0.25
    finally:
        daemon.close()
    assert sum(msg is request for msg in sent) == 6  # at 0, 2, 4, 6, 8 and 10 s
