"""How long the mock autopilot waits in lockstep for an RTA that is slow or skips steps.

The RTA here is the test's own: a MavEndpoint on 127.0.0.1 that answers each
ATTITUDE_TARGET with the nominal command after a fixed delay, and leaves out the
steps its policy says. The autopilot is the real ``sim-autopilot`` process.
"""

import json
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fixedwing.mission import load_mission
from mavio import MavEndpoint
from rta.loopback import free_udp_port, write_mission
from tests.support.procs import with_sim

pytestmark = pytest.mark.loopback

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "uav-crossing-25.yaml"
FLIGHT_LIMIT_S = 60.0


def fly_with_scripted_rta(
    tmp_path: Path, duration_s: float, delay_s: float, answers: Callable[[int], bool]
) -> tuple[dict, float]:
    """Fly in lockstep against an RTA that answers stamp ``t_ms`` after ``delay_s`` when
    ``answers(t_ms)``; returns the result and the flight's wall time (s)."""
    port = free_udp_port()
    mission = with_sim(load_mission(CONFIG), duration_s=duration_s, lockstep_timeout_s=0.5)
    link = mission.mavlink.model_copy(update={"autopilot_url": f"udpin:127.0.0.1:{port}"})
    config = write_mission(mission.model_copy(update={"mavlink": link}), tmp_path / "m.yaml")
    result_path = tmp_path / "result.json"
    rta = MavEndpoint(f"udpout:127.0.0.1:{port}", 1, 191)
    autopilot = subprocess.Popen(
        [sys.executable, "-m", "sim_autopilot", "--config", str(config), "--lockstep",
         "--result", str(result_path)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    started = time.monotonic()
    try:
        while autopilot.poll() is None:
            assert time.monotonic() - started < FLIGHT_LIMIT_S, "the flight did not end"
            rta.send(
                rta.mav.heartbeat_encode(
                    mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0
                )
            )
            for msg in rta.poll(0.05):
                if msg.get_type() != "ATTITUDE_TARGET" or not answers(msg.time_boot_ms):
                    continue
                time.sleep(delay_s)
                rta.send(
                    rta.mav.set_attitude_target_encode(
                        msg.time_boot_ms,
                        1,
                        1,
                        128,
                        [1.0, 0.0, 0.0, 0.0],
                        msg.body_roll_rate,
                        msg.body_pitch_rate,
                        msg.body_yaw_rate,
                        msg.thrust,
                    )
                )
        wall_s = time.monotonic() - started
        assert autopilot.returncode == 0
    finally:
        rta.close()
        if autopilot.poll() is None:
            autopilot.kill()  # our own child, by its pid
            autopilot.wait()
    return json.loads(result_path.read_text()), wall_s


def test_a_slow_rta_that_misses_one_step_is_on_time_again_at_the_next(tmp_path):
    """30 ms per answer, one step (t = 1 s) left out. The autopilot used to wait only 20 ms
    after a miss until an answer was on time again, which a 30 ms RTA never is: every
    answer then came during the next step, and the rest of the flight was missed."""
    skipped = []

    def answers(t_ms: int) -> bool:
        if t_ms == 1000 and not skipped:
            skipped.append(t_ms)
            return False
        return True

    result, _ = fly_with_scripted_rta(tmp_path, duration_s=3.0, delay_s=0.03, answers=answers)
    assert skipped == [1000]
    assert result["rta_missed_steps"] == 1
    assert result["failsafe_events"] == 0


def test_an_rta_that_answers_every_other_step_costs_a_short_wait_per_miss(tmp_path):
    """After a miss, one on-time answer used to bring back the full lockstep_timeout_s
    (0.5 s here), so every other step cost it: 50 misses, 25 s for a 2 s flight."""
    result, wall_s = fly_with_scripted_rta(
        tmp_path, duration_s=2.0, delay_s=0.0, answers=lambda t_ms: t_ms % 40 == 0
    )
    assert result["rta_missed_steps"] == 50
    assert wall_s < 10.0, f"a 2 s flight with 50 misses took {wall_s:.1f} s"
