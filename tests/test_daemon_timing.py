"""The daemon's own answer time: the ring's statistics, and the gauges of a real flight.

No test asserts a duration: the loopback check compares the daemon's answer times
with the QP solve times logged for the same steps, which every answer contains.
"""

import json
import math

import numpy as np
import pytest

from fixedwing.mission import load_mission
from rta.daemon.timing import WINDOW, AnswerTimes
from rta.loopback import run_loopback
from tests.support.procs import daemon_stats

CONFIG = "configs/uav-crossing-25.yaml"


def test_no_answer_gives_no_gauges():
    assert AnswerTimes().gauges() == {}


def test_median_and_p99_are_nearest_rank_recorded_times():
    rng = np.random.default_rng(4)
    times = rng.uniform(100e-6, 900e-6, size=333).tolist()
    answers = AnswerTimes(window=1000)
    for t in times:
        answers.add(t)
    gauges = answers.gauges()
    for key, q in (("answer_us_median", 50), ("answer_us_p99", 99)):
        expected = np.percentile(times, q, method="inverted_cdf")
        assert gauges[key] == round(expected * 1e6), key
    assert gauges["answer_us_max"] == round(max(times) * 1e6)
    assert len(answers) == 333


def test_the_window_keeps_the_latest_answers_and_the_max_covers_the_run():
    answers = AnswerTimes(window=10)
    answers.add(5e-3)  # the slowest, then pushed out of the window
    for _ in range(20):
        answers.add(1e-4)
    assert answers.gauges() == {
        "answer_us_median": 100,
        "answer_us_p99": 100,
        "answer_us_max": 5000,
    }
    assert len(answers) == 21


def test_the_filter_gauges_carry_their_own_name():
    steps = AnswerTimes(window=4, name="filter")
    steps.add(2e-4)
    assert steps.gauges() == {"filter_us_median": 200, "filter_us_p99": 200, "filter_us_max": 200}


def test_a_window_needs_room():
    with pytest.raises(ValueError, match="at least 1"):
        AnswerTimes(window=0)


@pytest.mark.loopback
def test_a_flight_reports_answer_times_that_contain_the_solves(tmp_path):
    mission = load_mission(CONFIG).with_filter("c3bf")
    mission = mission.model_copy(
        update={"sim": mission.sim.model_copy(update={"duration_s": 15.0})}
    )
    run = run_loopback(mission, tmp_path)
    assert run.result["rta_missed_steps"] == 0
    core = daemon_stats((run.log_dir / "daemon.log").read_text()).core
    median, p99, largest = (core[f"answer_us_{k}"] for k in ("median", "p99", "max"))
    assert 0 < median <= p99 <= largest

    # Every answer contains its step's QP solve, which the intervention log gives for
    # the k steps that intervened: so the answer of ascending rank r is at least the
    # solve of rank r - (n - k), n answers in all (all within the window here).
    (interventions,) = run.log_dir.glob("interventions-*.jsonl")
    solves = sorted(
        json.loads(line)["solve_time_us"] for line in interventions.read_text().splitlines()
    )
    n, k = core["setpoints_answered"], len(solves)
    assert n <= WINDOW
    assert k >= n // 2, "the crossing intruder makes the filter intervene"
    for rank, answer_us in ((math.ceil(n / 2), median), (math.ceil(0.99 * n), p99)):
        matching = rank - (n - k) - 1  # index of the solve of that rank among the k
        assert matching >= 0, "too few interventions to compare this rank"
        assert answer_us + 1 >= solves[matching]
    assert largest + 1 >= solves[-1]

    # the filter step is part of every answer and contains the solve: so its ranks lie
    # between theirs (one filter step per answered setpoint)
    step_median, step_p99, step_max = (core[f"filter_us_{k}"] for k in ("median", "p99", "max"))
    assert 0 < step_median <= step_p99 <= step_max
    assert step_median <= median + 1 and step_p99 <= p99 + 1 and step_max <= largest + 1
    assert step_max + 1 >= solves[-1]
