"""Faults of the MAVLink loop, with real processes on 127.0.0.1 UDP.

Each test starts the processes it needs itself (``python -m sim_autopilot`` and
``python -m rta daemon`` on a copy of a mission file with a free port), waits on
their log lines with deadlines, and stops every child by its own process id in the
fixture's teardown. What is checked:

- the daemon killed mid-flight (lockstep and real time): the autopilot falls back
  to its own setpoints, says so, counts a failsafe event and still ends the flight
  on time (lockstep waits as ``sim_autopilot.autopilot`` documents);
- the daemon killed and started again: the autopilot takes its setpoints again and
  only the steps of the outage go unanswered;
- setpoints from a wrong component or system change nothing;
- SIGINT and SIGTERM stop the daemon at once with exit code 0 and complete logs.

Relay-based faults (loss, delay, silenced telemetry, ADS-B drop-outs) live elsewhere.
"""

import ast
import datetime
import json
import os
import re
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import Mission, load_mission
from mavio import MavEndpoint
from rta.loopback import free_udp_port, write_mission
from sim_autopilot.autopilot import RETRY_WAIT_S, RTA_SILENCE_S
from sim_autopilot.flight import Flight
from tests.support.peers import ScriptedAutopilot

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "uav-oncoming-25.yaml"
ACCEPTED = "RTA setpoints accepted"
FAILSAFE = re.compile(r"WARNING +sim_autopilot: RTA lost for [0-9.]+ s: own setpoints")
START_S = 20.0  # longest wait for a process to come up (imports, PIQP set-up)

pytestmark = pytest.mark.loopback


class Child:
    """One process, its standard error in a file."""

    def __init__(self, name: str, argv: list[str], log_path: Path) -> None:
        self.name = name
        self.log_path = log_path
        self._log = log_path.open("w")
        self.popen = subprocess.Popen(
            argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._log
        )

    def text(self) -> str:
        return self.log_path.read_text(errors="replace")

    def count(self, needle: str) -> int:
        return self.text().count(needle)

    def wait(self, timeout_s: float) -> int:
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{self.name} still running after {timeout_s:.1f} s:\n{self.tail()}")

    def tail(self, lines: int = 25) -> str:
        return f"--- {self.name} stderr ---\n" + "\n".join(self.text().splitlines()[-lines:])

    def stop(self) -> None:
        """SIGTERM by pid, SIGKILL after a grace period; always reaped."""
        if self.popen.poll() is None:
            self.popen.terminate()
            try:
                self.popen.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout=5.0)
        self._log.close()


@pytest.fixture
def children():
    started: list[Child] = []

    def start(name: str, argv: list[str], log_path: Path) -> Child:
        child = Child(name, argv, log_path)
        started.append(child)
        return child

    yield start
    for child in reversed(started):
        child.stop()


def wait_until(condition, timeout_s: float, what: str, watch: list[Child]) -> float:
    """Poll ``condition`` until it holds; fail early if a watched child exits. Returns the time."""
    end = time.monotonic() + timeout_s
    while True:
        if condition():
            return time.monotonic()
        for child in watch:
            if child.popen.poll() is not None:
                logs = "\n".join(c.tail() for c in watch)
                pytest.fail(
                    f"{child.name} exited ({child.popen.returncode}) before {what}:\n{logs}"
                )
        if time.monotonic() > end:
            logs = "\n".join(c.tail() for c in watch)
            pytest.fail(f"no {what} within {timeout_s:.0f} s:\n{logs}")
        time.sleep(0.01)


class StatusWatcher:
    """A ground-station-like peer on the autopilot's link that keeps every STATUSTEXT.

    It runs in its own thread (its endpoint is used by that thread only) and says
    HEARTBEAT once a second, so the autopilot (``udpin``) keeps sending to it.
    """

    def __init__(self, port: int) -> None:
        self._ep = MavEndpoint(f"udpout:127.0.0.1:{port}", 255, 190)
        self.texts: list[tuple[int, str]] = []
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="status-watcher", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        hello_at = -1.0
        while not self._done.is_set():
            if time.monotonic() - hello_at >= 1.0:
                hello_at = time.monotonic()
                self._ep.send(
                    self._ep.mav.heartbeat_encode(
                        mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 4
                    )
                )
            for msg in self._ep.poll(0.02):
                if msg.get_type() == "STATUSTEXT" and msg.get_srcComponent() == 1:
                    self.texts.append((msg.severity, msg.text))

    def close(self) -> None:
        self._done.set()
        self._thread.join(timeout=5.0)
        assert not self._thread.is_alive(), "the status watcher did not stop"
        self._ep.close()


@pytest.fixture
def status_watcher():
    watchers: list[StatusWatcher] = []

    def watch(mission: Mission) -> StatusWatcher:
        watchers.append(StatusWatcher(int(mission.mavlink.autopilot_url.rsplit(":", 1)[1])))
        return watchers[-1]

    yield watch
    for watcher in watchers:
        watcher.close()


def mission_file(tmp_path: Path, duration_s: float) -> tuple[Path, Mission]:
    """The test mission on a free loopback port, flying ``duration_s``."""
    mission = load_mission(CONFIG)
    port = free_udp_port()
    link = mission.mavlink.model_copy(
        update={"autopilot_url": f"udpin:127.0.0.1:{port}", "rta_url": f"udpout:127.0.0.1:{port}"}
    )
    sim = mission.sim.model_copy(update={"duration_s": duration_s})
    mission = mission.model_copy(update={"mavlink": link, "sim": sim})
    return write_mission(mission, tmp_path / "mission.yaml"), mission


def start_autopilot(start, tmp_path: Path, config: Path, *options: str) -> Child:
    argv = [sys.executable, "-m", "sim_autopilot", "--config", str(config)]
    argv += ["--result", str(tmp_path / "result.json"), *options]
    autopilot = start("sim-autopilot", argv, tmp_path / "autopilot.log")
    # its socket is bound once it says where it flies: the daemon's first datagram is heard
    wait_until(lambda: "flying" in autopilot.text(), START_S, "start-up line", [autopilot])
    return autopilot


def start_daemon(start, tmp_path: Path, config: Path, name: str = "rta-daemon") -> Child:
    log_dir = tmp_path / name
    log_dir.mkdir()
    argv = [sys.executable, "-m", "rta", "daemon", "--config", str(config)]
    argv += ["--log-dir", str(log_dir)]
    return start(name, argv, tmp_path / f"{name}.log")


def read_result(tmp_path: Path) -> dict:
    path = tmp_path / "result.json"
    assert path.exists(), "the autopilot wrote no result file"
    return json.loads(path.read_text())


def kill(child: Child) -> float:
    """SIGKILL by pid; returns the instant it was dead."""
    child.popen.kill()
    assert child.wait(5.0) == -signal.SIGKILL
    return time.monotonic()


def log_time(text: str, needle: str) -> float:
    """Wall-clock time (s since the epoch) of the first log line containing ``needle``."""
    for line in text.splitlines():
        if needle in line:
            stamp = datetime.datetime.strptime(line[:23], "%Y-%m-%d %H:%M:%S,%f")
            return stamp.timestamp()
    pytest.fail(f"no log line with {needle!r}:\n{text[-2000:]}")


def assert_own_setpoints_after_the_failsafe(trace: Path, mission: Mission, unanswered: int):
    """After the offboard time-out the autopilot flies its own setpoints: ``u == u_des``."""
    with np.load(trace) as data:
        own = np.all(data["u"] == data["u_des"], axis=1)
    timeout_steps = round(mission.sim.offboard_timeout_s / mission.sim.control_period_s)
    own_tail = len(own) - int(np.flatnonzero(~own)[-1]) - 1 if not own.all() else len(own)
    assert own_tail >= unanswered - timeout_steps - 2, (
        f"only the last {own_tail} setpoints were the autopilot's own; {unanswered} were "
        "never answered"
    )


def nominal_result(mission: Mission) -> dict:
    """The flight with no RTA at all: the nominal controller every step."""
    flight = Flight(mission)
    while not flight.done:
        nominal = flight.nominal()
        flight.fly(nominal.u, nominal)
    return flight.result(mission.rta.filter)


# --------------------------------------------------------------------------------------
# The daemon killed mid-flight


def test_daemon_killed_in_lockstep_the_autopilot_falls_back_and_finishes_in_time(
    tmp_path, children
):
    config, mission = mission_file(tmp_path, duration_s=50.0)
    trace = tmp_path / "trace.npz"
    autopilot = start_autopilot(children, tmp_path, config, "--lockstep", "--trace", str(trace))
    daemon = start_daemon(children, tmp_path, config)
    wait_until(lambda: autopilot.count(ACCEPTED), START_S, ACCEPTED, [autopilot, daemon])
    time.sleep(0.5)  # 150 to 350 of the flight's 2500 lockstep steps, by the machine's load
    assert autopilot.popen.poll() is None, "the flight ended before the kill"
    kill(daemon)
    killed_wall = time.time()  # the autopilot's log lines carry the wall clock

    assert autopilot.wait(60.0) == 0, autopilot.tail()
    result = read_result(tmp_path)
    assert result["lockstep"] is True
    assert result["duration_s"] == pytest.approx(50.0)
    assert result["failsafe_events"] == 1
    assert len(FAILSAFE.findall(autopilot.text())) == 1, autopilot.tail()
    assert autopilot.count(ACCEPTED) == 1
    remaining = result["setpoints"] - result["setpoints_accepted"]
    assert 1000 < remaining < result["setpoints"]
    assert result["rta_missed_steps"] >= remaining

    # The wait rules: the first miss waits sim.lockstep_timeout_s, the next ones
    # RETRY_WAIT_S until the RTA has been silent for RTA_SILENCE_S, the rest not at all.
    # The failsafe comes offboard_timeout_s of simulated time after the last answer: after
    # the first miss and one retry per step of that time-out. Once the silence rule holds
    # the steps run at the autopilot's own pace, far below a retry wait each (waiting out
    # every step's time-out instead would take half an hour, every retry wait 45 s).
    sim = mission.sim
    timeout_steps = round(sim.offboard_timeout_s / sim.control_period_s)
    expected_stall_s = sim.lockstep_timeout_s + (timeout_steps - 1) * RETRY_WAIT_S
    stall_s = log_time(autopilot.text(), "RTA lost") - killed_wall
    assert expected_stall_s - 0.3 < stall_s < expected_stall_s + 1.0, (
        f"failsafe {stall_s:.2f} s after the kill; the wait rules say {expected_stall_s:.2f} s"
    )
    rest_s = log_time(autopilot.text(), "flight ended") - log_time(autopilot.text(), "RTA lost")
    rest_steps = remaining - timeout_steps
    retrying_s = max(0.0, RTA_SILENCE_S - stall_s)  # retry waits until the silence rule
    assert rest_s < retrying_s + 0.5 * RETRY_WAIT_S * rest_steps, (
        f"{rest_steps} steps after the failsafe took {rest_s:.1f} s: the autopilot still waits"
    )

    assert_own_setpoints_after_the_failsafe(trace, mission, remaining)
    assert result["intervention_s"] > 0, "the RTA had intervened before it was killed"


def test_daemon_killed_in_real_time_the_autopilot_falls_back_on_its_clock(tmp_path, children):
    speed = 5.0
    config, mission = mission_file(tmp_path, duration_s=20.0)
    trace = tmp_path / "trace.npz"
    autopilot = start_autopilot(
        children, tmp_path, config, "--no-lockstep", "--speed", str(speed), "--wait-rta", "20",
        "--trace", str(trace),
    )  # fmt: skip
    daemon = start_daemon(children, tmp_path, config)
    took_off = wait_until(lambda: autopilot.count(ACCEPTED), START_S, ACCEPTED, [autopilot, daemon])
    time.sleep(1.0)  # 5 s of the 20 s flight
    assert autopilot.popen.poll() is None, "the flight ended before the kill"
    kill(daemon)

    assert autopilot.wait(30.0) == 0, autopilot.tail()
    flight_s = time.monotonic() - took_off
    result = read_result(tmp_path)
    assert result["lockstep"] is False
    assert result["duration_s"] == pytest.approx(20.0)
    assert result["failsafe_events"] == 1
    assert len(FAILSAFE.findall(autopilot.text())) == 1, autopilot.tail()
    # the real-time flight keeps its clock whether the RTA answers or not
    expected_s = mission.sim.duration_s / speed
    assert flight_s < expected_s + 1.5, f"a {expected_s:.0f} s flight took {flight_s:.1f} s"
    unanswered = result["setpoints"] + 1 - result["setpoints_accepted"]  # +1: the preflight
    assert result["rta_missed_steps"] >= unanswered - 2 > 0
    assert_own_setpoints_after_the_failsafe(trace, mission, unanswered)


@pytest.mark.slow
def test_a_restarted_daemon_takes_over_again_with_a_bounded_number_of_missed_steps(
    tmp_path, children, status_watcher
):
    speed = 2.0
    config, mission = mission_file(tmp_path, duration_s=14.0)
    autopilot = start_autopilot(
        children, tmp_path, config, "--no-lockstep", "--speed", str(speed), "--wait-rta", "20"
    )
    watcher = status_watcher(mission)
    first = start_daemon(children, tmp_path, config, "first-daemon")
    wait_until(lambda: autopilot.count(ACCEPTED), START_S, ACCEPTED, [autopilot, first])
    time.sleep(0.5)
    killed = kill(first)
    wait_until(lambda: FAILSAFE.search(autopilot.text()), 5.0, "failsafe message", [autopilot])
    second = start_daemon(children, tmp_path, config, "second-daemon")
    back = wait_until(
        lambda: autopilot.count(ACCEPTED) == 2, START_S, "second " + ACCEPTED, [autopilot, second]
    )
    assert autopilot.wait(30.0) == 0, autopilot.tail()
    second.popen.terminate()
    assert second.wait(5.0) == 0, second.tail()

    result = read_result(tmp_path)
    assert result["failsafe_events"] == 1
    assert autopilot.count(ACCEPTED) == 2
    assert len(FAILSAFE.findall(autopilot.text())) == 1
    # ... and on the link: STATUSTEXT in the order it happened, loss as CRITICAL
    texts = [(severity, text) for severity, text in watcher.texts if text.startswith("RTA")]
    assert [text[:8] for _, text in texts] == ["RTA setp", "RTA lost", "RTA setp"], texts
    assert texts[0][1].startswith(ACCEPTED) and texts[2][1].startswith(ACCEPTED)
    assert texts[1][0] == mavlink2.MAV_SEVERITY_CRITICAL
    # The steps never answered are those of the outage (measured here on the wall clock,
    # late by the polling of the log). Missed steps are those plus answers too late for
    # their step, not the rest of the flight: a few on an idle machine, more on a busy
    # one, where the autopilot falls behind its clock and catches up with steps (10 ms
    # each at this speed) too short for any answer.
    per_s = speed / mission.sim.control_period_s
    outage_steps = (back - killed) * per_s
    timeout_steps = mission.sim.offboard_timeout_s / mission.sim.control_period_s
    unanswered = result["setpoints"] + 1 - result["setpoints_accepted"]  # +1: the preflight
    assert timeout_steps <= unanswered <= outage_steps + 10, (
        f"{unanswered} steps unanswered for an outage of {outage_steps:.0f} steps"
    )
    missed = result["rta_missed_steps"]
    assert unanswered - 2 <= missed <= outage_steps + 0.25 * result["setpoints"] + 10, (
        f"{missed} missed steps for an outage of {outage_steps:.0f} steps"
    )
    assert not result["setpoints_rejected"]


# --------------------------------------------------------------------------------------
# Setpoints from someone else


class FakeRTA:
    """A MAVLink peer that answers every ATTITUDE_TARGET with a hard-over setpoint."""

    def __init__(self, port: int, system_id: int, component_id: int) -> None:
        self.ep = MavEndpoint(f"udpout:127.0.0.1:{port}", system_id, component_id)
        self.sent = 0
        self.heard = 0

    def hello(self) -> None:
        self.ep.send(
            self.ep.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 4
            )
        )

    def serve(self, timeout_s: float) -> None:
        for msg in self.ep.poll(timeout_s):
            self.heard += 1
            if msg.get_type() != "ATTITUDE_TARGET":
                continue
            mav = self.ep.mav
            # valid in every field but the sender: full thrust, hard roll and pitch up
            self.ep.send(
                mav.set_attitude_target_encode(
                    msg.time_boot_ms, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], 0.8, 0.3, 0.0, 1.0
                )
            )
            self.ep.send(mav.named_value_int_encode(msg.time_boot_ms, b"RTA_INFEAS", 99))
            self.sent += 1


def test_setpoints_from_a_wrong_component_or_system_are_ignored(tmp_path, children):
    config, mission = mission_file(tmp_path, duration_s=10.0)
    port = int(mission.mavlink.autopilot_url.rsplit(":", 1)[1])
    autopilot = start_autopilot(children, tmp_path, config, "--no-lockstep", "--speed", "5")
    fakes = [FakeRTA(port, 1, 190), FakeRTA(port, 2, 191)]
    try:
        end = time.monotonic() + 30.0
        hello_at = 0.0
        while autopilot.popen.poll() is None and time.monotonic() < end:
            if time.monotonic() - hello_at > 0.5:
                hello_at = time.monotonic()
                for fake in fakes:
                    fake.hello()  # udpin answers only peers it has heard
            for fake in fakes:
                fake.serve(0.002)
    finally:
        for fake in fakes:
            fake.ep.close()
    assert autopilot.wait(5.0) == 0, autopilot.tail()

    result = read_result(tmp_path)
    sent = sum(f.sent for f in fakes)
    for fake in fakes:
        assert fake.sent > 0.8 * result["setpoints"], "each fake answered most steps"
    assert result["setpoints_accepted"] == 0
    rejected = result["setpoints_rejected"]
    assert set(rejected) == {"wrong_source"}
    assert 0.95 * sent <= rejected["wrong_source"] <= sent
    assert result["failsafe_events"] == 0 and result["infeasible_steps"] == 0
    assert autopilot.count(ACCEPTED) == 0

    expected = nominal_result(mission)
    for key in (
        "collision", "min_separation_m", "min_clearance_m", "max_path_deviation_m",
        "rms_path_deviation_m", "control_effort", "intervention_s", "setpoints",
    ):  # fmt: skip
        assert result[key] == pytest.approx(expected[key], rel=1e-9), key
    assert result["control_effort"] == 0.0


# --------------------------------------------------------------------------------------
# An autopilot whose clock stops


def test_a_stopped_autopilot_clock_stops_the_answers_until_it_moves_again(tmp_path, children):
    """Messages that repeat one stamp look fresh on the vehicle's clock for ever: the
    daemon stops answering ``stale_after_s`` of wall time after the clock last moved,
    says why, and answers again as soon as it moves."""
    config, mission = mission_file(tmp_path, duration_s=10.0)
    stale_after_s = mission.rta.stale_after_s
    autopilot = ScriptedAutopilot(mission)
    answers = autopilot.heard
    try:
        daemon = start_daemon(children, tmp_path, config)
        end = time.monotonic() + START_S
        while len(answers.of_type("SET_ATTITUDE_TARGET")) < 10 and time.monotonic() < end:
            autopilot.fly(0.1)
            assert daemon.popen.poll() is None, daemon.tail()
        assert len(answers.of_type("SET_ATTITUDE_TARGET")) >= 10, daemon.tail()

        autopilot.clock_moves = False
        stopped = time.monotonic()
        autopilot.fly(3 * stale_after_s)
        autopilot.clock_moves = True
        moving_again = time.monotonic()
        autopilot.fly(0.5)
    finally:
        autopilot.close()

    def answered(t0, t1):
        return sum(t0 <= t < t1 for t in answers.times_of("SET_ATTITUDE_TARGET"))

    assert answered(stopped, stopped + 0.5 * stale_after_s) > 0
    held = answered(stopped + 2 * stale_after_s, moving_again)
    assert held == 0, f"{held} setpoints answered on a clock stopped for over {stale_after_s} s"
    assert answered(moving_again, time.monotonic()) > 0, "answering again"
    texts = [m.text for t, m in answers.messages if m.get_type() == "STATUSTEXT" and t >= stopped]
    assert any(text.startswith("RTA holding: autopilot clock stopped") for text in texts), texts
    assert daemon.count("autopilot clock stopped") == 1, daemon.tail()
    assert daemon.count("filtering again (was holding: clock_stopped)") == 1


# --------------------------------------------------------------------------------------
# Clean shutdown


def tlog_records(path: Path) -> int:
    """Count the records of a ``.tlog`` by its layout; fails on a cut or garbled record."""
    data = path.read_bytes()
    offset = records = 0
    while offset < len(data):
        assert len(data) - offset >= 8 + 12, f"{path.name}: cut record at byte {offset}"
        frame = offset + 8
        assert data[frame] == mavlink2.PROTOCOL_MARKER_V2, f"no MAVLink 2 frame at byte {frame}"
        payload_len, incompat = data[frame + 1], data[frame + 2]
        signed = incompat & mavlink2.MAVLINK_IFLAG_SIGNED
        offset = frame + 10 + payload_len + 2 + (13 if signed else 0)
        records += 1
    assert offset == len(data), f"{path.name}: last record cut short"
    assert struct.unpack(">Q", data[:8])[0] > 1.5e15, "records carry Unix microseconds"
    return records


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_the_daemon_stops_cleanly_on_a_signal_with_complete_logs(
    tmp_path, children, monkeypatch, signum
):
    config, _ = mission_file(tmp_path, duration_s=50.0)
    autopilot = start_autopilot(children, tmp_path, config, "--lockstep")
    daemon = start_daemon(children, tmp_path, config)
    log_dir = tmp_path / "rta-daemon"

    def mid_flight() -> bool:  # the filter intervenes from t = 0 to about 10 s
        logs = list(log_dir.glob("interventions-*.jsonl"))
        return bool(logs) and logs[0].read_bytes().count(b"\n") >= 200

    wait_until(mid_flight, START_S, "200 interventions", [autopilot, daemon])
    daemon.popen.send_signal(signum)
    signalled = time.monotonic()
    code = daemon.wait(5.0)
    stop_s = time.monotonic() - signalled
    assert code == 0, daemon.tail()
    assert stop_s < 1.5, f"the daemon took {stop_s:.2f} s to stop"
    assert "Traceback" not in daemon.text(), daemon.tail()

    (tlog,) = log_dir.glob("rta-*.tlog")
    records = tlog_records(tlog)
    match = re.search(r"RTA daemon stopped: .*; link (\{.*\})", daemon.text())
    assert match, "the daemon logs its counters when it stops\n" + daemon.tail()
    link = ast.literal_eval(match.group(1))
    sent = link.get("tx_messages", 0) + link.get("tx_error", 0) + link.get("tx_no_peer", 0)
    assert records == link["rx_messages"] + sent, "every message received and sent is logged"

    monkeypatch.setenv("MAVLINK20", "1")
    log = mavutil.mavlink_connection(str(tlog))
    try:
        read = []
        while (msg := log.recv_match()) is not None:
            read.append(msg)
    finally:
        log.close()
    assert len(read) == records
    assert not [m for m in read if m.get_type() == "BAD_DATA"]
    sources = {(m.get_srcSystem(), m.get_srcComponent(), m.get_type()) for m in read}
    for needed in (
        (1, 1, "ATTITUDE_TARGET"),
        (1, 191, "SET_ATTITUDE_TARGET"),
        (1, 191, "HEARTBEAT"),
    ):
        assert needed in sources, f"{needed} missing from the tlog"

    script = Path(sys.executable).with_name("mavlogdump.py")
    dump = subprocess.run(
        [sys.executable, str(script), str(tlog)],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "MAVLINK20": "1"},
    )
    assert dump.returncode == 0, dump.stderr[-2000:]
    lines = dump.stdout.splitlines()
    assert len(lines) == records
    assert sum(": SET_ATTITUDE_TARGET {" in line for line in lines) >= 1

    (jsonl,) = log_dir.glob("interventions-*.jsonl")
    text = jsonl.read_text()
    assert text.endswith("\n"), "the last intervention line is complete"
    times = []
    for number, line in enumerate(text.splitlines(), 1):
        record = json.loads(line)
        assert {"t_s", "active", "u_des", "u", "solve_time_us", "infeasible"} <= set(record), number
        times.append(record["t_s"])
    assert times == sorted(times) and len(times) >= 1
