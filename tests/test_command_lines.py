"""The command lines of DESIGN.md section 9 as a harness drives them: options and exit codes."""

import errno
import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fixedwing.mission import load_mission
from rta.cli import main as rta_main
from rta.loopback import autopilot_command, daemon_command, write_mission
from sim_autopilot.cli import main as autopilot_main
from tests.support.procs import with_sim

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
SEED = CONFIGS / "seed-oncoming-170.yaml"


def autopilot_argv(config: Path, result_path: Path, speed: float) -> list[str]:
    """``sim-autopilot`` at ``--speed`` on a free port (no RTA), writing its result."""
    return [
        sys.executable, "-m", "sim_autopilot", "--config", str(config),
        "--listen", "udpin:127.0.0.1:0", "--speed", str(speed), "--result", str(result_path),
    ]  # fmt: skip


def test_speed_alone_flies_a_lockstep_mission_in_real_time_and_counts_every_unanswered_step(
    tmp_path,
):
    """``--speed`` is a real-time factor, whatever ``sim.lockstep`` says (true in the seed
    files, as in DESIGN.md's reference mission). With no RTA on the link no step is answered, and
    every one counts as missed from the first (no failsafe: the RTA never had control)."""
    mission = with_sim(load_mission(SEED), duration_s=1.0)
    assert mission.sim.lockstep is True
    config = write_mission(mission, tmp_path / "mission.yaml")
    result_path = tmp_path / "result.json"
    run = subprocess.run(
        autopilot_argv(config, result_path, speed=10),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    assert "real time x10" in run.stderr
    result = json.loads(result_path.read_text())
    assert result["lockstep"] is False
    assert result["setpoints"] == 50 and result["setpoints_accepted"] == 0
    assert result["rta_missed_steps"] == result["setpoints"]
    assert result["failsafe_events"] == 0
    assert result["completed"] is True


def test_a_flight_stopped_by_sigterm_writes_its_result_marked_incomplete(tmp_path):
    mission = with_sim(load_mission(SEED), duration_s=30.0)
    config = write_mission(mission, tmp_path / "mission.yaml")
    result_path = tmp_path / "result.json"
    autopilot = subprocess.Popen(
        autopilot_argv(config, result_path, speed=1),  # fmt: skip
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 30.0
        line = ""
        while "flying" not in line:  # the flight has started
            line = autopilot.stderr.readline()
            assert line and time.monotonic() < deadline, "the autopilot did not start"
        time.sleep(0.5)
        autopilot.send_signal(signal.SIGTERM)  # our own child, by its pid
        assert autopilot.wait(timeout=30) == 128 + signal.SIGTERM, "stopped early: not success"
    finally:
        if autopilot.poll() is None:
            autopilot.kill()
            autopilot.wait()
        autopilot.stderr.close()
    result = json.loads(result_path.read_text())
    assert result["completed"] is False
    assert 0.0 < result["duration_s"] < 30.0


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--speed", "2", "--lockstep"], "cannot be combined with --lockstep"),
        (["--speed", "0"], "positive, finite factor"),
        (["--speed", "-3"], "positive, finite factor"),
        (["--speed", "nan"], "positive, finite factor"),
        (["--listen", "nonsense"], "--listen: invalid MAVLink URL 'nonsense'"),
        (["--wait-rta", "-1"], "--wait-rta needs a number of seconds >= 0"),
        (["--wait-rta", "nan"], "--wait-rta needs a number of seconds >= 0"),
    ],
)
def test_sim_autopilot_usage_errors_exit_with_2(options, message, capsys, caplog):
    with pytest.raises(SystemExit) as stop:
        code = autopilot_main(["--config", str(SEED), *options])
        raise SystemExit(code)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err + caplog.text


@pytest.mark.parametrize(("key", "url"), [("autopilot_url", "bogus:1"), ("rta_url", "udp::x")])
def test_a_bad_url_in_the_mission_file_is_a_configuration_error_for_every_command(
    tmp_path, caplog, key, url
):
    """The file is shared: each command refuses it whichever link it opens, if any (rta sim
    none, rta loopback replaces both)."""
    mission = load_mission(SEED)
    link = mission.mavlink.model_copy(update={key: url})
    config = write_mission(mission.model_copy(update={"mavlink": link}), tmp_path / "m.yaml")
    for run in (
        lambda: autopilot_main(["--config", str(config)]),
        lambda: rta_main(["daemon", "--config", str(config), "--log-dir", str(tmp_path)]),
        lambda: rta_main(["sim", "--config", str(config)]),
        lambda: rta_main(["loopback", "--config", str(config)]),
    ):
        caplog.clear()
        assert run() == 2
        assert f"{config}: mavlink.{key}: invalid MAVLink URL {url!r}" in caplog.text


@pytest.mark.parametrize("option", ["--autopilot", "--upstream"])
def test_rta_daemon_refuses_a_bad_url_option_with_2(option, tmp_path, caplog):
    argv = ["daemon", "--config", str(SEED), "--log-dir", str(tmp_path), option, "tcp:nohost"]
    assert rta_main(argv) == 2
    assert f"{option}: invalid MAVLink URL 'tcp:nohost'" in caplog.text


@pytest.mark.parametrize("command", ["sim-autopilot", "rta sim", "rta loopback"])
@pytest.mark.parametrize("case", ["a directory", "under a file"])
def test_an_output_path_that_cannot_be_written_is_refused_before_the_flight(
    command, case, tmp_path, caplog
):
    (tmp_path / "a-file").write_text("")
    path = tmp_path if case == "a directory" else tmp_path / "a-file" / "result.json"
    options = ["--config", str(SEED), "--result", str(path)]
    if command == "sim-autopilot":
        code = autopilot_main(options)
    else:
        code = rta_main([command.split()[1], *options])
    assert code == 2
    expected = "is a directory" if case == "a directory" else "a-file is a file, not a folder"
    assert f"--result {path}: " in caplog.text and expected in caplog.text
    half_written = path.with_suffix(path.suffix + ".tmp")  # where write_result writes first
    assert not half_written.exists(), "nothing flown, nothing half-written"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name: " + "[" * 5000 + "]" * 5000 + "\n", "not a mission file: nested too deeply"),
        ("name: x\nmavlink: {system_id: " + "9" * 5000 + "}\n", "not a mission file: Exceeds"),
    ],
    ids=["nested-5000-deep", "an-integer-of-5000-digits"],
)
def test_yaml_that_breaks_the_parser_is_a_configuration_error(text, message, tmp_path, caplog):
    config = tmp_path / "odd.yaml"
    config.write_text(text, encoding="utf-8")
    assert rta_main(["sim", "--config", str(config)]) == 2
    assert f"{config}: {message}" in caplog.text


def test_a_result_in_a_folder_that_takes_no_files_is_refused_before_the_flight(caplog):
    path = "/proc/rta-result.json"  # /proc exists, and no file can be made in it
    assert autopilot_main(["--config", str(SEED), "--result", path]) == 2
    assert f"--result {path}: cannot write there" in caplog.text
    caplog.clear()
    assert rta_main(["sim", "--config", str(SEED), "--result", path]) == 2
    assert f"--result {path}: cannot write there" in caplog.text


def test_a_plot_type_matplotlib_cannot_write_is_refused_before_the_flight(tmp_path, caplog):
    pytest.importorskip("matplotlib")
    plot = tmp_path / "flight.xyz"
    assert rta_main(["sim", "--config", str(SEED), "--plot", str(plot)]) == 2
    assert f"--plot {plot}: matplotlib cannot write .xyz files; use one of" in caplog.text
    assert ".png" in caplog.text and not plot.exists()


def test_loopback_refuses_a_log_folder_that_is_a_file(tmp_path, caplog):
    log_dir = tmp_path / "a-file"
    log_dir.write_text("")
    assert rta_main(["loopback", "--config", str(SEED), "--log-dir", str(log_dir)]) == 2
    assert f"--log-dir {log_dir}: cannot make the folder" in caplog.text


def test_an_empty_link_option_is_a_bad_url_not_the_default(tmp_path, caplog):
    argv = ["daemon", "--config", str(SEED), "--log-dir", str(tmp_path), "--autopilot", ""]
    assert rta_main(argv) == 2
    assert "--autopilot: invalid MAVLink URL ''" in caplog.text
    with pytest.raises(SystemExit) as stop:
        raise SystemExit(autopilot_main(["--config", str(SEED), "--listen", ""]))
    assert stop.value.code == 2
    assert "--listen: invalid MAVLink URL ''" in caplog.text


def test_a_bad_signing_key_is_reported_with_the_mission_key_that_names_it(tmp_path, caplog):
    key = tmp_path / "short.key"
    key.write_bytes(b"x" * 16)
    key.chmod(0o600)
    mission = load_mission(SEED)
    link = mission.mavlink.model_copy(update={"signing_key_file": str(key)})
    config = write_mission(mission.model_copy(update={"mavlink": link}), tmp_path / "m.yaml")
    assert rta_main(["daemon", "--config", str(config), "--log-dir", str(tmp_path)]) == 2
    assert f"{config}: mavlink.signing_key_file: signing key file" in caplog.text
    assert "holds 16 bytes" in caplog.text


def short_seed(tmp_path: Path, seconds: float = 0.2) -> Path:
    """The seed's oncoming encounter cut to ``seconds``, written in ``tmp_path``."""
    return write_mission(with_sim(load_mission(SEED), duration_s=seconds), tmp_path / "m.yaml")


def test_verbose_logs_every_answer_and_every_new_track(tmp_path):
    config = short_seed(tmp_path)
    quiet, verbose = (
        subprocess.run(
            [sys.executable, "-m", "rta", *flag, "sim", "--config", str(config)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        for flag in ([], ["-v"])
    )
    assert quiet.returncode == verbose.returncode == 0, verbose.stderr
    assert "DEBUG" not in quiet.stderr
    answers = [
        line for line in verbose.stderr.splitlines() if "DEBUG" in line and "setpoint at" in line
    ]
    assert len(answers) == json.loads(verbose.stdout)["setpoints"]  # 0.2 s at 50 Hz
    assert "binding c3bf:icao-A10001" in verbose.stderr, "the intruder binds in this encounter"
    assert "DEBUG   rta.daemon: new ADS-B track icao-A10001 (1 tracks)" in verbose.stderr


def test_verbose_loopback_starts_both_processes_verbose(tmp_path):
    config = short_seed(tmp_path)
    run = subprocess.run(
        [sys.executable, "-m", "rta", "-v", "loopback", "--config", str(config)]
        + ["--log-dir", str(tmp_path / "logs")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    daemon_log = (tmp_path / "logs" / "daemon.log").read_text()
    answers = [
        line for line in daemon_log.splitlines() if "DEBUG" in line and "setpoint at" in line
    ]
    # every step's answer, and the pre-flight step's (the autopilot counts it accepted)
    assert len(answers) == json.loads(run.stdout)["setpoints_accepted"]


def test_verbose_children_get_the_option_where_their_parsers_take_it(tmp_path):
    config, log_dir, result = tmp_path / "m.yaml", tmp_path / "logs", tmp_path / "r.json"
    daemon = daemon_command(config, log_dir, verbose=True)
    assert daemon[daemon.index("rta") + 1 :][:2] == ["-v", "daemon"], "before the command"
    assert "-v" in autopilot_command(config, result, lockstep=True, verbose=True)
    assert "-v" not in daemon_command(config, log_dir) + autopilot_command(config, result, True)


def test_a_result_path_that_is_not_a_regular_file_is_refused_and_left_alone(tmp_path, caplog):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert rta_main(["sim", "--config", str(short_seed(tmp_path)), "--result", str(fifo)]) == 2
    assert f"--result {fifo}: not a regular file" in caplog.text
    assert stat.S_ISFIFO(fifo.lstat().st_mode), "the pipe is still a pipe"


def test_a_result_through_a_symbolic_link_is_written_to_the_file_it_points_to(tmp_path):
    target = tmp_path / "results" / "flight.json"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "latest.json"
    link.symlink_to(target)
    assert rta_main(["sim", "--config", str(short_seed(tmp_path)), "--result", str(link)]) == 0
    assert link.is_symlink(), "the link is still a link"
    assert json.loads(target.read_text())["duration_s"] == pytest.approx(0.2)


def test_a_result_on_a_loop_of_symbolic_links_is_refused(tmp_path, caplog):
    loop = tmp_path / "loop.json"
    loop.symlink_to(loop)
    assert rta_main(["sim", "--config", str(short_seed(tmp_path)), "--result", str(loop)]) == 2
    assert f"--result {loop}: a loop of symbolic links" in caplog.text
    assert loop.is_symlink()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--result", "{config}"], "--result {config}: the same file as --config"),
        (["--result", "{tmp}/f.png", "--plot", "{tmp}/f.png"], "the same file as --result"),
    ],
    ids=["result-over-the-mission", "plot-over-the-result"],
)
def test_outputs_that_would_overwrite_the_mission_or_each_other_are_refused(
    options, message, tmp_path, caplog
):
    config = short_seed(tmp_path)
    text = config.read_text()
    fill = {"config": config, "tmp": tmp_path}
    argv = ["sim", "--config", str(config), *(o.format(**fill) for o in options)]
    assert rta_main(argv) == 2
    assert message.format(**fill) in caplog.text
    assert config.read_text() == text


def test_sim_autopilot_refuses_a_result_over_its_trace(tmp_path, caplog):
    config = short_seed(tmp_path)
    same = tmp_path / "out"
    assert autopilot_main(["--config", str(config), "--result", str(same), "--trace", str(same)])
    assert f"--trace {same}: the same file as --result" in caplog.text


@pytest.mark.parametrize(
    "argv",
    [
        ["rta", "sim", "--result", ""],
        ["rta", "sim", "--plot", ""],
        ["rta", "daemon", "--log-dir", ""],
        ["rta", "loopback", "--log-dir", ""],
        ["sim-autopilot", "--result", ""],
        ["sim-autopilot", "--trace", ""],
    ],
    ids=lambda argv: " ".join(argv[:3]),
)
def test_an_empty_output_name_is_a_usage_error_not_no_output(argv, caplog):
    """An unset shell variable (``--log-dir "$LOGS"``) must not turn the logs off."""
    if argv[0] == "rta":
        code = rta_main([argv[1], "--config", str(SEED), *argv[2:]])
    else:
        code = autopilot_main(["--config", str(SEED), *argv[1:]])
    assert code == 2
    assert f"{argv[-2]}: expected a" in caplog.text and "found an empty" in caplog.text


def test_a_result_in_a_folder_that_cannot_be_made_is_refused_before_the_flight(caplog):
    path = "/proc/rta-missing/result.json"  # no folder can be made in /proc, even by root
    assert rta_main(["sim", "--config", str(SEED), "--result", path]) == 2
    assert f"--result {path}: cannot make the folder /proc/rta-missing" in caplog.text


def test_a_result_that_cannot_be_printed_fails_the_run_without_a_traceback(
    tmp_path, monkeypatch, caplog
):
    class FullDisk:
        def write(self, text: str) -> int:
            raise OSError(errno.ENOSPC, "No space left on device")

        def flush(self) -> None:
            pass

    result = tmp_path / "result.json"
    monkeypatch.setattr(sys, "stdout", FullDisk())
    assert rta_main(["sim", "--config", str(short_seed(tmp_path)), "--result", str(result)]) == 1
    assert "cannot print the result on standard output: No space left on device" in caplog.text
    assert json.loads(result.read_text())["scenario"], "the result file was written first"


def _text(path: Path) -> str:
    """The file's text, empty while it does not exist."""
    try:
        return path.read_text()
    except OSError:
        return ""


def _children(pid: int) -> list[int]:
    """Process ids of the children of ``pid`` (Linux /proc)."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(word) for word in text.split()]


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_to_loopback_stops_both_of_its_processes_and_keeps_the_flight(tmp_path, signum):
    """DESIGN.md section 8: every loopback run writes its result, one stopped early too."""
    config = short_seed(tmp_path, seconds=60.0)
    result_path = tmp_path / "result.json"
    autopilot_log = tmp_path / "logs" / "autopilot.log"
    loopback = subprocess.Popen(
        [sys.executable, "-m", "rta", "loopback", "--config", str(config), "--realtime"]
        + ["--result", str(result_path), "--log-dir", str(autopilot_log.parent)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    children: list[int] = []
    try:
        deadline = time.monotonic() + 30.0
        while len(children) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
            children = _children(loopback.pid)
        assert len(children) == 2, "the daemon and the autopilot did not start"
        # both are flying once the RTA has answered (a loaded machine imports slowly)
        while "taking off" not in _text(autopilot_log) and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        loopback.send_signal(signum)  # our own child, by its pid
        out, err = loopback.communicate(timeout=30)
        assert loopback.returncode == 128 + signum, err
        name = signal.Signals(signum).name
        assert f"stopped by {name} after" in err and "completed: false" in err, err
        assert not [pid for pid in children if _alive(pid)], "a child outlived the loopback"
    finally:
        if loopback.poll() is None:
            loopback.kill()
            loopback.wait()
    result = json.loads(result_path.read_text())
    assert json.loads(out) == result, "the partial result is printed as well"
    assert result["completed"] is False
    assert 0.0 < result["duration_s"] < 60.0
    assert result["setpoints_accepted"] > 0, "the RTA was answering when the signal came"


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_to_rta_sim_ends_the_flight_and_keeps_what_was_flown(tmp_path, signum):
    config = short_seed(tmp_path, seconds=3600.0)  # minutes of computing: the signal comes first
    result_path = tmp_path / "result.json"
    sim = subprocess.Popen(
        [sys.executable, "-m", "rta", "sim", "--config", str(config)]
        + ["--result", str(result_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(3.0)  # imports, then some of the flight
        sim.send_signal(signum)  # our own child, by its pid
        out, err = sim.communicate(timeout=60)
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    assert sim.returncode == 128 + signum, err
    assert f"stopped by {signal.Signals(signum).name} after" in err, err
    result = json.loads(result_path.read_text())
    assert json.loads(out) == result
    assert result["completed"] is False
    assert 0.0 < result["duration_s"] < 3600.0
    assert result["setpoints"] == round(result["duration_s"] * 50.0)


def _has_mapped(pid: int, library: str) -> bool:
    """Whether process ``pid`` has loaded a shared object whose path contains ``library``."""
    try:
        return library in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


@pytest.mark.parametrize("package", ["rta", "sim_autopilot"])
def test_a_ctrl_c_while_the_command_is_still_importing_exits_130_without_a_traceback(
    tmp_path, package
):
    """Before, Python's default handler printed a KeyboardInterrupt traceback for it."""
    config = short_seed(tmp_path, seconds=3600.0)
    command = ["sim", "--config", str(config)] if package == "rta" else ["--config", str(config)]
    process = subprocess.Popen(
        [sys.executable, "-m", package, *command],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 30.0
        # numpy's core is loaded early in the command line's imports, which then go on for
        # a few hundred milliseconds (pydantic, pymavlink, PIQP)
        while not _has_mapped(process.pid, "_multiarray_umath") and time.monotonic() < deadline:
            assert process.poll() is None, process.communicate()
            time.sleep(0.001)
        process.send_signal(signal.SIGINT)  # our own child, by its pid
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


def test_a_result_that_cannot_be_written_after_the_flight_fails_the_run_cleanly(
    tmp_path, monkeypatch, caplog
):
    """Checked writable before the flight, the disk can still fill up during it."""

    def full_disk(result: dict, path) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr("sim_autopilot.metrics.write_result", full_disk)
    result = tmp_path / "result.json"
    assert rta_main(["sim", "--config", str(short_seed(tmp_path)), "--result", str(result)]) == 1
    assert "No space left on device" in caplog.text


def test_the_commands_warn_of_what_a_valid_mission_may_not_mean(tmp_path, caplog):
    """An audit set ``rta.traffic_radius_m`` below the intruder's size: flown, collided, silent."""
    mission = with_sim(load_mission(SEED), duration_s=0.2)
    mission = mission.model_copy(
        update={"rta": mission.rta.model_copy(update={"traffic_radius_m": 1.0})}
    )
    config = write_mission(mission, tmp_path / "m.yaml")
    with caplog.at_level("WARNING", logger="rta"):
        assert rta_main(["sim", "--config", str(config)]) == 0
    assert f"{config}: traffic[0] (ICAO {mission.traffic[0].icao:06X}) has radius_m" in caplog.text
