"""The whole loop over real UDP on 127.0.0.1: sim-autopilot and rta daemon as two processes.

For each seed scenario and avoiding filter, a lockstep loopback flight must end
without collision, the daemon must have answered every lockstep step, and the
autopilot's ground truth must agree with ``rta sim`` on the same file (min
separation within 1 m, path deviation within 5 %). The README's main command runs
once end to end, and a real-time flight checks the non-lockstep path.
"""

import json
from pathlib import Path

import pytest

from fixedwing.mission import load_mission
from rta.cli import main
from rta.loopback import run_loopback
from rta.sim.closed_loop import simulate
from tests.support.flights import simulated
from tests.support.missions import (
    formation_inside_mission,
    side_by_side_mission,
    tower_slalom_mission,
    wall_sphere_mission,
)

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
SEED = sorted(CONFIGS.glob("seed-*-170.yaml"))
FILTERS = ["c3bf", "c3bf-backstep", "molnar"]

pytestmark = [pytest.mark.loopback, pytest.mark.slow]


@pytest.mark.parametrize("filter_name", FILTERS)
@pytest.mark.parametrize("path", SEED, ids=lambda p: p.stem)
def test_lockstep_loopback_agrees_with_rta_sim(path, filter_name, tmp_path):
    mission = load_mission(path).with_filter(filter_name)
    result = run_loopback(mission, tmp_path).result
    assert result["collision"] is False
    assert result["lockstep"] is True
    assert result["rta_missed_steps"] == 0
    assert result["failsafe_events"] == 0
    assert result["setpoints_accepted"] >= result["setpoints"]
    assert not result["setpoints_rejected"]
    expected = simulated(path, filter_name).result
    assert result["min_separation_m"] == pytest.approx(expected["min_separation_m"], abs=1.0)
    for key in ("max_path_deviation_m", "rms_path_deviation_m"):
        assert result[key] == pytest.approx(expected[key], rel=0.05, abs=0.5)
    assert result["infeasible_steps"] == expected["infeasible_steps"]


def test_the_readme_main_command(tmp_path, capsys):
    """``rta loopback --config ... --result ... --plot ...`` as a newcomer runs it."""
    result_path = tmp_path / "result.json"
    plot_path = tmp_path / "loopback.png"
    config = CONFIGS / "seed-oncoming-170.yaml"
    args = ["--config", str(config), "--result", str(result_path), "--plot", str(plot_path)]
    code = main(["loopback", *args])
    assert code == 0
    result = json.loads(result_path.read_text())
    for key in (
        "scenario", "filter", "duration_s", "collision", "min_separation_m", "min_clearance_m",
        "per_object", "max_path_deviation_m", "rms_path_deviation_m", "control_effort",
        "intervention_s", "infeasible_steps", "rta_missed_steps", "failsafe_events",
    ):  # fmt: skip
        assert key in result, key
    assert result["scenario"] == "seed-oncoming-170" and result["collision"] is False
    assert result["duration_s"] == pytest.approx(50.0)
    assert plot_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads(capsys.readouterr().out)
    assert summary["collision"] is False


def test_real_time_loopback(tmp_path):
    """Without lockstep the autopilot flies on its clock (here 2x: 100 setpoints a second of
    wall time) and still avoids; the daemon learns the NED origin at once even though the
    autopilot's first origin message went out before the daemon was heard."""
    mission = load_mission(CONFIGS / "uav-oncoming-25.yaml").with_filter("c3bf-backstep")
    mission = mission.model_copy(
        update={"sim": mission.sim.model_copy(update={"duration_s": 20.0})}
    )
    run = run_loopback(mission, tmp_path, lockstep=False, speed=2.0)
    result = run.result
    assert result["lockstep"] is False
    assert result["collision"] is False
    assert result["failsafe_events"] == 0
    # a few answers may miss their 10 ms window on a loaded machine, never many
    assert result["rta_missed_steps"] <= 0.05 * result["setpoints"]
    logs = sorted(run.log_dir.glob("interventions-*.jsonl"))
    assert logs and logs[0].read_text().strip()
    for line in logs[0].read_text().splitlines():
        record = json.loads(line)
        assert {"t_s", "active", "u_des", "u", "solve_time_us", "infeasible"} <= set(record)


def test_loopback_pacing_follows_the_mission_unless_told(tmp_path):
    """``sim.lockstep: false`` in the file means real time; the options override it."""
    from rta.cli import _loopback_lockstep, _parser

    mission = load_mission(CONFIGS / "uav-static-25.yaml")
    realtime_mission = mission.model_copy(
        update={"sim": mission.sim.model_copy(update={"lockstep": False})}
    )

    def pacing(*options, m=mission):
        args = _parser().parse_args(["loopback", "--config", "x.yaml", *options])
        return _loopback_lockstep(args, m)

    assert pacing() is True
    assert pacing(m=realtime_mission) is False
    assert pacing("--lockstep", m=realtime_mission) is True
    assert pacing("--realtime") is False
    assert pacing("--speed", "4") is False
    config = str(CONFIGS / "uav-static-25.yaml")
    assert main(["loopback", "--config", config, "--lockstep", "--realtime"]) == 2
    for speed in ("0", "-1", "nan", "inf"):
        assert main(["loopback", "--config", config, "--speed", speed]) == 2, speed


def test_loopback_refuses_a_bad_signing_key_before_starting(tmp_path, caplog):
    key = tmp_path / "bad.key"
    key.write_bytes(b"x" * 31)
    key.chmod(0o600)
    mission = load_mission(CONFIGS / "uav-static-25.yaml")
    mission = mission.model_copy(
        update={"mavlink": mission.mavlink.model_copy(update={"signing_key_file": str(key)})}
    )
    from rta.loopback import write_mission

    config = write_mission(mission, tmp_path / "m.yaml")
    assert main(["loopback", "--config", str(config)]) == 2
    assert "bad.key" in caplog.text and "32" in caplog.text


def test_over_udp_an_aircraft_inside_a_collision_sphere_leaves_it(tmp_path):
    """The wingman case of tests/test_closed_loop.py, flown by the two processes."""
    mission = formation_inside_mission().with_filter("c3bf-backstep")
    result = run_loopback(mission, tmp_path).result
    expected = simulate(mission).result
    assert result["rta_missed_steps"] == 0 and result["failsafe_events"] == 0
    assert result["intervention_s"] > 5.0
    assert result["max_path_deviation_m"] == pytest.approx(
        expected["max_path_deviation_m"], rel=0.05, abs=0.5
    )
    assert result["max_path_deviation_m"] > 10.0  # it moved away from the wingman


@pytest.mark.parametrize(
    ("make_mission", "below_margin_m"),
    [(tower_slalom_mission, 0.1), (wall_sphere_mission, 0.5), (side_by_side_mission, 1.35)],
    ids=[
        "towers-asking-for-opposite-turns",
        "sphere-too-tall-to-climb-over",
        "intruders-abreast-below-the-ceiling",
    ],
)
def test_backstepped_avoidance_over_udp_flies_as_in_process(make_mission, below_margin_m, tmp_path):
    """The in-process slalom, wall-sphere and abreast flights (``test_closed_loop``) as
    two processes: cleared, as ``rta sim`` flies them."""
    mission = make_mission().with_filter("c3bf-backstep")
    result = run_loopback(mission, tmp_path).result
    expected = simulate(mission).result
    assert result["collision"] is False
    assert result["min_clearance_m"] > mission.rta.margin_m - below_margin_m
    assert result["rta_missed_steps"] == 0 and result["failsafe_events"] == 0
    assert result["infeasible_steps"] == expected["infeasible_steps"]
    assert result["max_path_deviation_m"] == pytest.approx(
        expected["max_path_deviation_m"], rel=0.05, abs=0.5
    )


def test_a_waypoint_turn_with_nothing_near_is_not_filtered_over_udp(tmp_path):
    """The in-process turn test's flight as two processes: no intervention at the turn."""
    mission = load_mission(CONFIGS / "uav-static-25.yaml")
    plan = mission.mission.model_copy(
        update={"waypoints_ned_m": [(0, 0, -150), (0, 500, -150), (-2000, 500, -150)]}
    )
    mission = mission.model_copy(
        update={
            "obstacles": [],
            "mission": plan,
            "sim": mission.sim.model_copy(update={"duration_s": 35.0}),
        }
    ).with_filter("c3bf-backstep")
    result = run_loopback(mission, tmp_path).result
    assert result["rta_missed_steps"] == 0 and result["failsafe_events"] == 0
    assert result["intervention_s"] == 0.0
    assert result["max_path_deviation_m"] == pytest.approx(
        simulate(mission).result["max_path_deviation_m"], rel=0.05, abs=0.5
    )


def test_the_last_steps_infeasible_count_reaches_the_result_over_udp(tmp_path):
    """The autopilot counts infeasible steps from the RTA's RTA_INFEAS reports, which
    follow the command. In lockstep a step ends at the command, so the last step's
    report was lost and the result was one short of ``rta sim`` (an audit's finding)."""
    mission = load_mission(CONFIGS / "uav-tower-25.yaml").with_filter("c3bf")
    mission = mission.model_copy(
        update={"sim": mission.sim.model_copy(update={"duration_s": 10.0})}
    )
    expected = simulate(mission, keep_steps=True, keep_trace=False)
    assert expected.steps[-1].infeasible, "the flight must end on an infeasible step"
    result = run_loopback(mission, tmp_path).result
    assert result["infeasible_steps"] == expected.result["infeasible_steps"]
