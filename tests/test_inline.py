"""Inline mode (``rta daemon --upstream URL``) with real processes on 127.0.0.1 UDP.

The daemon sits between an offboard controller and the autopilot: it passes the
autopilot's messages on to the controller unchanged, filters the controller's
SET_ATTITUDE_TARGET into commands of its own for the autopilot, passes the
controller's other messages on, and refuses the offboard setpoints it cannot filter.
What is checked:

- routing, on a scripted autopilot and a scripted controller: what each side gets,
  from whom, stamped how; what is refused and counted;
- a lockstep flight of the mock autopilot with a controller (stock pymavlink) that
  flies the autopilot's own nominal setpoints through the daemon: it avoids the
  intruder and is the flight ``rta sim`` flies, to 1e-9;
- with signing: only the keyed controller steers, or hears anything;
- a hostile controller: only finite commands inside the limits reach the autopilot.
"""

import ast
import os
import random
import re
import socket
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import load_mission
from rta.loopback import free_udp_port
from tests.support.flights import simulated
from tests.support.fuzz import HOSTILE_SETPOINTS
from tests.support.inject import flip_bytes, packer, truncate
from tests.support.peers import ScriptedAutopilot, ScriptedController
from tests.support.procs import LoopbackPair, check_setpoints, read_tlog, with_sim

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
START_S = 30.0

pytestmark = pytest.mark.loopback


def _sources(messages):
    return {(m.get_srcSystem(), m.get_srcComponent()) for m in messages}


def test_inline_daemon_forwards_filters_and_refuses(tmp_path):
    """A scripted autopilot and a scripted controller on either side of a real daemon:
    what each side receives, from whom and stamped how, and what the daemon counts."""
    mission = with_sim(load_mission(CONFIGS / "uav-oncoming-25.yaml"), duration_s=10.0)
    upstream_port = free_udp_port()
    with LoopbackPair(mission, tmp_path) as pair:
        autopilot = ScriptedAutopilot(pair.mission)
        controller = ScriptedController(upstream_port)
        try:
            daemon = pair.start_daemon(options=("--upstream", f"udpin:127.0.0.1:{upstream_port}"))
            end = time.monotonic() + START_S
            while not controller.heard.of_type("ATTITUDE") and time.monotonic() < end:
                controller.hello()  # the daemon's udpin learns the controller from it
                autopilot.fly(0.1, between=lambda: controller.read(0.0))
                assert daemon.alive, daemon.log_text()[-2000:]
            assert controller.heard.of_type("ATTITUDE"), "no telemetry reached the controller"

            def control() -> None:
                controller.setpoint(rates=(0.05, 0.02, 0.0), thrust=0.5)
                controller.setpoint(target=(2, 1))  # another vehicle's
                controller.ep.send(
                    controller.ep.mav.set_position_target_local_ned_encode(
                        0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, 0xFF8, 0, 0, -500, *[0.0] * 8
                    )
                )
                controller.ep.send(
                    controller.ep.mav.command_long_encode(
                        1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 148, *[0.0] * 6
                    )
                )
                mav = controller.ep.mav
                for bypass in (  # each would steer the aircraft around the filter
                    mav.command_int_encode(
                        1, 1, 6, mavlink2.MAV_CMD_DO_REPOSITION, 0, 0, *[0.0] * 4, 0, 0, 500.0
                    ),
                    mav.manual_setpoint_encode(0, 1.0, 1.0, 0.0, 1.0, 0, 0),
                    mav.hil_actuator_controls_encode(0, [1.0] * 16, 0, 0),
                    mav.set_gps_global_origin_encode(1, 0, 0, 0),
                    mav.command_long_encode(
                        1, 1, mavlink2.MAV_CMD_GUIDED_CHANGE_HEADING, 0, 0, 180.0, 0, 0, 0, 0, 0
                    ),
                    mav.mission_item_int_encode(  # ArduPilot's guided "fly to"
                        1, 1, 0, 6, mavlink2.MAV_CMD_NAV_WAYPOINT, 2, 1, 0, 0, 0, 0, 0, 0, 100.0
                    ),
                ):
                    controller.ep.send(bypass)
                controller.ep.send(
                    mav.command_long_encode(
                        1, 1, mavlink2.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 20.0, -1, 0, 0, 0, 0
                    )
                )
                controller.read(0.002)

            answers_before = len(autopilot.heard.of_type("SET_ATTITUDE_TARGET"))
            autopilot.fly(1.0, between=control)
            autopilot.read(0.2)
            controller.read(0.2)
        finally:
            autopilot.close()
            controller.close()
        stats = pair.stop_daemon()

    to_autopilot = autopilot.heard
    commands = to_autopilot.of_type("SET_ATTITUDE_TARGET")
    assert answers_before == 0, "no command before the controller sent a setpoint"
    assert len(commands) >= 20, f"only {len(commands)} commands for 50 steps"
    assert _sources(commands) == {(1, 191)}, "commands come from the daemon's own ids"
    assert {m.time_boot_ms for m in commands} <= set(autopilot.sent_stamps), "vehicle time"
    for m in commands:
        assert (m.target_system, m.target_component, m.type_mask) == (1, 1, 128)
        assert m.body_roll_rate == pytest.approx(0.05) and m.body_pitch_rate == pytest.approx(0.02)
    assert not to_autopilot.of_type("SET_POSITION_TARGET_LOCAL_NED"), "an unfiltered setpoint"
    for kind in ("MANUAL_SETPOINT", "HIL_ACTUATOR_CONTROLS", "SET_GPS_GLOBAL_ORIGIN"):
        assert not to_autopilot.of_type(kind), kind
    assert not to_autopilot.of_type("COMMAND_INT"), "a position target by command"
    assert not to_autopilot.of_type("MISSION_ITEM_INT"), "a guided fly-to"
    assert not [m for m in to_autopilot.of_type("COMMAND_LONG") if m.command == 43002]
    speed = [m for m in to_autopilot.of_type("COMMAND_LONG") if m.command == 178]
    assert speed and _sources(speed) == {(1, 196)}, "other commands pass"
    forwarded = [m for m in to_autopilot.of_type("COMMAND_LONG") if m.param1 == 148]
    assert forwarded and _sources(forwarded) == {(1, 196)}, "passed on with the sender's ids"
    assert (1, 196) in _sources(to_autopilot.of_type("HEARTBEAT"))

    to_controller = controller.heard
    for kind in ("ATTITUDE", "LOCAL_POSITION_NED", "VFR_HUD", "ATTITUDE_TARGET"):
        assert _sources(to_controller.of_type(kind)) == {(1, 1)}, kind
    assert (1, 191) in _sources(to_controller.of_type("HEARTBEAT"))
    assert "RTA refused SET_POSITION_TARGET_LOCAL_NED" in to_controller.texts()
    assert not to_controller.of_type("SET_ATTITUDE_TARGET"), "commands go to the autopilot only"
    assert not to_controller.of_type("COMMAND_LONG"), "the daemon's origin requests too"
    denied = to_controller.of_type("COMMAND_ACK")
    assert denied and _sources(denied) == {(1, 191)}
    assert {(m.command, m.result) for m in denied} == {
        (192, mavlink2.MAV_RESULT_DENIED),
        (43002, mavlink2.MAV_RESULT_DENIED),
    }

    assert stats.core["upstream_unfiltered_setpoint"] >= 7 * 40
    assert stats.core["upstream_wrong_target"] >= 40
    assert stats.core["setpoints_answered"] == len(commands)
    assert "inline: filtering SET_ATTITUDE_TARGET from udpin:127.0.0.1" in daemon.log_text()
    assert "upstream link {" in daemon.log_text()


def test_with_signing_only_the_keyed_controller_steers_and_hears_the_vehicle(tmp_path):
    """Both links take the mission's key: a controller without it is neither obeyed nor
    told anything, and the autopilot's frames passed on verify at the keyed controller."""
    key = bytes(range(100, 132))
    (tmp_path / "rta.key").write_bytes(key)
    (tmp_path / "rta.key").chmod(0o600)
    mission = with_sim(load_mission(CONFIGS / "uav-oncoming-25.yaml"), duration_s=10.0)
    upstream_port = free_udp_port()
    with LoopbackPair(mission, tmp_path, signing_key_file="rta.key") as pair:
        autopilot = ScriptedAutopilot(pair.mission, signing_key=key)
        keyed = ScriptedController(upstream_port, signing_key=key)
        stranger = ScriptedController(upstream_port)
        try:
            daemon = pair.start_daemon(options=("--upstream", f"udpin:127.0.0.1:{upstream_port}"))

            def control() -> None:
                for controller in (keyed, stranger):
                    controller.hello()
                keyed.setpoint(rates=(0.05, 0.02, 0.0), thrust=0.5)
                stranger.setpoint(rates=(0.8, 0.3, 0.0), thrust=1.0)  # hard over
                keyed.read(0.0)
                stranger.read(0.0)

            autopilot.fly(2.0, between=control)
            autopilot.read(0.2)
            keyed.read(0.2)
            stranger.read(0.2)
            assert daemon.alive, daemon.log_text()[-2000:]
        finally:
            for peer in (autopilot, keyed, stranger):
                peer.close()
        pair.stop_daemon()

    commands = autopilot.heard.of_type("SET_ATTITUDE_TARGET")
    assert len(commands) >= 40
    assert all(m.body_roll_rate == pytest.approx(0.05) for m in commands), "only the keyed one"
    assert _sources(keyed.heard.of_type("ATTITUDE")) == {(1, 1)}, "forwarded frames verify"
    assert keyed.ep.counters["rx_bad_signature"] == 0 and keyed.ep.counters["rx_unsigned"] == 0
    assert not stranger.heard.messages, "an unauthenticated peer is told nothing"
    upstream = ast.literal_eval(re.search(r"upstream link (\{.*\})", daemon.log_text())[1])
    assert upstream["rx_unsigned"] >= 2 * 50, "its heartbeats and setpoints, refused"


def _hostile_frames(rng: random.Random, now_ms: int) -> list[bytes]:
    """One round of a hostile controller: setpoints to refuse or to bound, garbage."""
    mav = packer(1, 196)
    q = [1.0, 0.0, 0.0, 0.0]
    frames = [
        mav.encode_frame(mav.set_attitude_target_encode(now_ms, 1, 1, mask, q, p, r, y, t))
        for mask, p, r, y, t in HOSTILE_SETPOINTS
    ]
    frames.append(mav.encode_frame(mav.manual_control_encode(1, 1000, 1000, 1000, 1000, 0)))
    good = mav.encode_frame(mav.set_attitude_target_encode(now_ms, 1, 1, 128, q, 0, 0, 0, 0.5))
    frames += [truncate(good, rng), flip_bytes(good, rng, 2), rng.randbytes(rng.randrange(1, 300))]
    return frames


def test_a_hostile_controller_gets_only_bounded_commands_through(tmp_path):
    """Non-finite, out-of-range, attitude-only and absurd setpoints (the fuzzer's table),
    manual control and garbage on the upstream link: the daemon stays up, refuses and
    counts what it cannot use, and every command the autopilot gets is finite and inside
    the limits."""
    mission = with_sim(load_mission(CONFIGS / "uav-oncoming-25.yaml"), duration_s=10.0)
    upstream_port = free_udp_port()
    rng = random.Random(7)
    with LoopbackPair(mission, tmp_path) as pair:
        autopilot = ScriptedAutopilot(pair.mission)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            daemon = pair.start_daemon(options=("--upstream", f"udpin:127.0.0.1:{upstream_port}"))

            def attack() -> None:
                for frame in _hostile_frames(rng, round(time.monotonic() * 1000)):
                    sock.sendto(frame, ("127.0.0.1", upstream_port))

            autopilot.fly(2.0, between=attack)
            autopilot.read(0.2)
            assert daemon.alive, daemon.log_text()[-2000:]
        finally:
            autopilot.close()
            sock.close()
        stats = pair.stop_daemon()

    commands = autopilot.heard.of_type("SET_ATTITUDE_TARGET")
    assert len(commands) >= 40, "the absurd but finite setpoint is answered, within limits"
    assert not check_setpoints(commands, pair.mission)
    assert not autopilot.heard.of_type("MANUAL_CONTROL")
    core = stats.core
    assert core["setpoint_non_finite"] >= 4 * 40 and core["setpoint_thrust_out_of_range"] >= 40
    assert core["setpoint_without_rates"] >= 40 and core["upstream_unfiltered_setpoint"] >= 40
    assert "Traceback" not in daemon.log_text()


class NominalController(threading.Thread):
    """A controller that flies the autopilot's own nominal setpoint, written with stock
    pymavlink (``mavutil``) rather than this project's endpoint: each ATTITUDE_TARGET
    from 1/1 it sees through the daemon is sent back as a SET_ATTITUDE_TARGET stamped
    on its own clock. It starts in MAVLink 1, as mavutil does without ``MAVLINK20`` in
    the environment, and switches itself to MAVLink 2 when it hears the daemon (which
    sets ``MAVLINK20`` process-wide: :meth:`stop` puts the environment back)."""

    def __init__(self, port: int) -> None:
        super().__init__(name="nominal-controller", daemon=True)
        self._mavlink20 = os.environ.pop("MAVLINK20", None)
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=196
        )
        self.sent = 0
        self.heard_daemon = threading.Event()
        self._done = threading.Event()
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            mav = self.conn.mav
            hello_at = -1.0
            while not self._done.is_set():
                if not self.heard_daemon.is_set() and time.monotonic() - hello_at > 0.2:
                    hello_at = time.monotonic()
                    mav.heartbeat_send(
                        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
                        mavlink2.MAV_AUTOPILOT_INVALID,
                        0,
                        0,
                        4,
                    )
                msg = self.conn.recv_match(blocking=True, timeout=0.01)
                if msg is None:
                    continue
                source = (msg.get_srcSystem(), msg.get_srcComponent())
                if msg.get_type() == "HEARTBEAT" and source == (1, 191):
                    self.heard_daemon.set()
                if msg.get_type() == "ATTITUDE_TARGET" and source == (1, 1):
                    mav.set_attitude_target_send(
                        round(time.monotonic() * 1000) % 2**32,
                        1,
                        1,
                        msg.type_mask,
                        msg.q,
                        msg.body_roll_rate,
                        msg.body_pitch_rate,
                        msg.body_yaw_rate,
                        msg.thrust,
                    )
                    self.sent += 1
        except BaseException as exc:  # reported by stop()
            self.error = exc

    def stop(self) -> None:
        self._done.set()
        self.join(timeout=5.0)
        self.conn.close()
        os.environ.pop("MAVLINK20", None)
        if self._mavlink20 is not None:
            os.environ["MAVLINK20"] = self._mavlink20
        assert not self.is_alive(), "the controller thread did not stop"
        if self.error is not None:
            raise AssertionError("the controller thread failed") from self.error


def test_a_lockstep_flight_through_an_inline_daemon_avoids_the_intruder_as_rta_sim_does(tmp_path):
    path = CONFIGS / "seed-oncoming-170.yaml"
    mission = load_mission(path).with_filter("c3bf")
    upstream_port = free_udp_port()
    controller = NominalController(upstream_port)
    with LoopbackPair(mission, tmp_path, lockstep=True) as pair:
        controller.start()
        try:
            pair.start_daemon(options=("--upstream", f"udpin:127.0.0.1:{upstream_port}"))
            assert controller.heard_daemon.wait(START_S), "the daemon never answered the controller"
            pair.start_autopilot()
            result = pair.wait_flight(120.0)
        finally:
            controller.stop()
        stats = pair.stop_daemon()
        problems = check_setpoints(read_tlog(pair.tlog(), {"SET_ATTITUDE_TARGET"}), pair.mission)

    assert not problems, problems[:5]
    assert result["collision"] is False
    assert result["rta_missed_steps"] == 0 and result["failsafe_events"] == 0
    assert result["setpoints_accepted"] >= result["setpoints"]
    assert controller.sent >= result["setpoints"]
    assert controller.conn.WIRE_PROTOCOL_VERSION == "2.0", "mavutil switched to MAVLink 2"
    assert stats.core["setpoints_answered"] >= result["setpoints"]
    assert stats.core.get("setpoint_out_of_order", 0) == 0
    expected = simulated(path, "c3bf").result
    assert expected["intervention_s"] > 1.0, "the filter has work to do in this encounter"
    # lockstep is deterministic and the filter sees the same wire-rounded inputs as in
    # rta sim (the controller copies the autopilot's float32 fields): the same flight
    for key in (
        "min_separation_m", "max_path_deviation_m", "rms_path_deviation_m", "control_effort",
        "intervention_s",
    ):  # fmt: skip
        assert result[key] == pytest.approx(expected[key], rel=1e-9), key
    assert result["infeasible_steps"] == expected["infeasible_steps"]
