"""Busy polling (mavio.busypoll): the window, its options, and what it may change in a flight.

It may change how fast a lockstep flight runs, nothing else: the same flight with and
without it gives the same result. A daemon polls without blocking only for the window
after input, and waits in the kernel again when the input stops.
"""

import os
import subprocess
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

import mavio.busypoll as busypoll
import rta.loopback as loopback
from fixedwing.mission import load_mission
from mavio import MavEndpoint
from mavio.busypoll import BusyWindow, check_busy_poll, lockstep_window_s
from rta.cli import main as rta_main
from rta.loopback import daemon_command, free_udp_port, run_loopback
from sim_autopilot.cli import main as autopilot_main
from tests.support.procs import daemon_config, with_sim

CONFIG = "configs/uav-static-25.yaml"
START_S = 20.0  # longest wait for the daemon to come up (imports, set-up)
#: The flight's own figures (``setpoints_accepted`` is left out: it counts the answers to
#: the pre-flight repeats too, and how many go out depends on how fast the daemon starts).
FLIGHT_KEYS = (
    "collision", "min_separation_m", "min_clearance_m", "per_object", "max_path_deviation_m",
    "rms_path_deviation_m", "control_effort", "intervention_s", "infeasible_steps",
    "rta_missed_steps", "failsafe_events", "setpoints",
)  # fmt: skip


def test_the_window_is_open_only_for_its_length_after_open():
    window = BusyWindow(1.0)  # long enough that no stall of a loaded machine closes it
    assert window.timeout(0.3) == 0.3  # never opened: the loop's own time-out
    window.open()
    assert window.timeout(0.3) == 0.0
    short = BusyWindow(0.02)
    short.open()
    time.sleep(0.05)
    assert short.timeout(0.3) == 0.3
    short.window_s = 1.0
    short.open()  # opened again by the next input
    assert short.timeout(0.3) == 0.0


def test_a_zero_window_never_opens():
    window = BusyWindow(0.0)
    window.open()
    assert window.timeout(0.05) == 0.05


@pytest.mark.parametrize("seconds", [0.0, 0.002, busypoll.MAX_BUSY_POLL_S])
def test_usable_windows_are_accepted(seconds):
    assert check_busy_poll(seconds, "--busy-poll") == seconds


@pytest.mark.parametrize("seconds", [-0.001, float("nan"), float("inf"), 0.5])
def test_unusable_windows_are_refused_naming_the_option(seconds):
    with pytest.raises(ValueError, match="--busy-poll needs seconds from 0 to 0.1"):
        check_busy_poll(seconds, "--busy-poll")


@pytest.mark.parametrize(("cpus", "expected"), [(1, 0.0), (2, busypoll.LOCKSTEP_WINDOW_S)])
def test_lockstep_busy_polls_only_with_a_cpu_for_each_process(monkeypatch, cpus, expected):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(cpus)))
    assert lockstep_window_s() == expected


@pytest.mark.parametrize("value", ["-1", "nan", "0.5"])
def test_bad_busy_poll_options_exit_with_2(value, tmp_path, capsys, caplog):
    argv = ["daemon", "--config", CONFIG, "--log-dir", str(tmp_path), "--busy-poll", value]
    assert rta_main(argv) == 2
    assert "--busy-poll needs seconds from 0 to 0.1" in caplog.text
    with pytest.raises(SystemExit) as stop:
        autopilot_main(["--config", CONFIG, "--busy-poll", value])
    assert stop.value.code == 2
    assert "--busy-poll needs seconds from 0 to 0.1" in capsys.readouterr().err


def _cpu_s(pid: int) -> float:
    """User and system CPU time of process ``pid`` so far (s)."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _heartbeats_for(autopilot: MavEndpoint, seconds: float, period_s: float) -> None:
    """Send the autopilot's HEARTBEAT every ``period_s`` for ``seconds``, reading what comes."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        autopilot.send(
            autopilot.mav.heartbeat_encode(
                mavlink2.MAV_TYPE_FIXED_WING, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 0
            )
        )
        autopilot.poll(period_s)


@pytest.mark.loopback
@pytest.mark.parametrize("inline", [False, True], ids=["autopilot link", "inline"])
def test_the_daemon_polls_without_blocking_only_while_input_keeps_coming(tmp_path, inline):
    config, port = daemon_config(load_mission(CONFIG), tmp_path / "m.yaml")
    autopilot = MavEndpoint(f"udpin:127.0.0.1:{port}", 1, 1)
    argv = daemon_command(config, tmp_path / "logs", 0.05)
    if inline:  # both links polled at once (nothing comes from the controller's)
        argv += ["--upstream", f"udpin:127.0.0.1:{free_udp_port()}"]
    log_path = tmp_path / "daemon.log"
    with log_path.open("w") as log_file:
        daemon = subprocess.Popen(argv, stderr=log_file)
    try:
        deadline = time.monotonic() + START_S
        while not autopilot.peers and time.monotonic() < deadline:
            autopilot.poll(0.1)
        assert autopilot.peers, "the daemon never announced itself"
        # input every 20 ms, inside the 50 ms window: the daemon never waits in the kernel
        before = _cpu_s(daemon.pid)
        _heartbeats_for(autopilot, 1.0, 0.02)
        busy = _cpu_s(daemon.pid) - before
        # no input: after the window it waits in the kernel again
        time.sleep(0.2)
        before = _cpu_s(daemon.pid)
        time.sleep(1.0)
        idle = _cpu_s(daemon.pid) - before
    finally:
        daemon.terminate()
        daemon.wait(timeout=10)
        autopilot.close()
    assert busy > 0.3, f"{busy:.2f} s of CPU in 1 s of input: not polling"
    assert idle < 0.15, f"{idle:.2f} s of CPU in 1 s without input: still polling"
    assert "busy polling for 50 ms after input" in log_path.read_text()


@pytest.mark.loopback
def test_busy_polling_changes_nothing_in_a_lockstep_flight(tmp_path, monkeypatch):
    mission = with_sim(load_mission(CONFIG), duration_s=3.0)
    (tmp_path / "busy").mkdir()
    (tmp_path / "waiting").mkdir()
    busy = run_loopback(mission, tmp_path / "busy")
    busy_log = (busy.log_dir / "daemon.log").read_text()
    if busypoll.usable_cpus() >= 2:
        assert "busy polling for 2 ms after input" in busy_log
        assert (
            "busy polling for 2 ms after each step" in (busy.log_dir / "autopilot.log").read_text()
        )
    monkeypatch.setattr(loopback, "lockstep_window_s", lambda: 0.0)
    autopilot_command = loopback.autopilot_command
    monkeypatch.setattr(
        loopback, "autopilot_command", lambda *a: [*autopilot_command(*a), "--busy-poll", "0"]
    )
    waiting = run_loopback(mission, tmp_path / "waiting")
    assert "busy polling" not in (waiting.log_dir / "daemon.log").read_text()
    assert "busy polling" not in (waiting.log_dir / "autopilot.log").read_text()
    assert busy.result["rta_missed_steps"] == 0
    assert {k: busy.result[k] for k in FLIGHT_KEYS} == {k: waiting.result[k] for k in FLIGHT_KEYS}
