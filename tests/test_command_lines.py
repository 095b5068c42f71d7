"""The command lines of DESIGN.md section 9 as a harness drives them: options and exit codes."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fixedwing.mission import load_mission
from rta.cli import main as rta_main
from rta.loopback import write_mission
from sim_autopilot.cli import main as autopilot_main
from tests.support.procs import with_sim

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
SEED = CONFIGS / "seed-oncoming-170.yaml"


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
        [
            sys.executable,
            "-m",
            "sim_autopilot",
            "--config",
            str(config),
            "--listen",
            "udpin:127.0.0.1:0",
            "--speed",
            "10",
            "--result",
            str(result_path),
        ],  # fmt: skip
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


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--speed", "2", "--lockstep"], "cannot be combined with --lockstep"),
        (["--speed", "0"], "positive, finite factor"),
        (["--speed", "-3"], "positive, finite factor"),
        (["--speed", "nan"], "positive, finite factor"),
        (["--listen", "nonsense"], "--listen: invalid MAVLink URL 'nonsense'"),
    ],
)
def test_sim_autopilot_usage_errors_exit_with_2(options, message, capsys, caplog):
    with pytest.raises(SystemExit) as stop:
        code = autopilot_main(["--config", str(SEED), *options])
        raise SystemExit(code)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err + caplog.text


def test_a_bad_url_in_the_mission_file_is_a_configuration_error(tmp_path, caplog):
    mission = load_mission(SEED)
    link = mission.mavlink.model_copy(update={"autopilot_url": "bogus:1", "rta_url": "udp::x"})
    config = write_mission(mission.model_copy(update={"mavlink": link}), tmp_path / "m.yaml")
    assert autopilot_main(["--config", str(config)]) == 2
    assert f"{config}: mavlink.autopilot_url: invalid MAVLink URL 'bogus:1'" in caplog.text
    caplog.clear()
    assert rta_main(["daemon", "--config", str(config), "--log-dir", str(tmp_path)]) == 2
    assert f"{config}: mavlink.rta_url: invalid MAVLink URL 'udp::x'" in caplog.text


@pytest.mark.parametrize("option", ["--autopilot", "--upstream"])
def test_rta_daemon_refuses_a_bad_url_option_with_2(option, tmp_path, caplog):
    argv = ["daemon", "--config", str(SEED), "--log-dir", str(tmp_path), option, "tcp:nohost"]
    assert rta_main(argv) == 2
    assert f"{option}: invalid MAVLink URL 'tcp:nohost'" in caplog.text
