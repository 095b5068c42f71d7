"""Seeded random encounters: real threats by construction, avoided by the turning filters.

The generator's guarantees are checked on many seeds; a handful of encounters is flown
closed loop: each must collide without a filter (so it is a real threat) and must not
with ``c3bf-backstep`` or ``molnar``, which can turn. The naive ``c3bf`` is left out on
purpose: it cannot turn, and against a tower it may pitch down instead of climbing over
(the design notes have the sweep's counts). Two of them are flown over UDP loopback too,
and must end as they do in process. ``scripts/encounter_sweep.py`` flies many more.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from rta.loopback import run_loopback
from rta.sim.closed_loop import simulate
from tests.support.encounters import random_encounter

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"
#: Flown closed loop: a mix of 1-4 intruders, both obstacle kinds, and the stress variant.
FLOWN = [(seed, False) for seed in (3, 9, 17, 42, 51)] + [(seed, True) for seed in (0, 5)]


def _closest_in_window_m(mission, traffic, window_s: tuple[float, float]) -> float:
    """Closest distance (m) between the intruder and the own straight path within ``window_s``."""
    yaw = math.radians(mission.vehicle.initial.yaw_deg)
    own_v = mission.mission.speed_mps * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    p = np.array(traffic.position_ned_m) - np.array(mission.vehicle.initial.position_ned_m)
    v = np.array(traffic.velocity_ned_mps) - own_v
    t = min(max(-float(p @ v) / float(v @ v), window_s[0]), window_s[1])
    return float(np.linalg.norm(p + t * v))


@pytest.mark.parametrize("stress", [False, True], ids=["standard", "stress"])
def test_every_encounter_is_a_collision_course_inside_the_envelope(stress):
    for seed in range(40):
        mission = random_encounter(seed, stress)
        assert mission == random_encounter(seed, stress), "the same seed, the same encounter"
        assert 1 <= len(mission.traffic) <= 4
        for traffic in mission.traffic:
            r = traffic.radius_m + mission.vehicle.radius_m
            window = (8.0, 12.0 if stress else 25.0)
            assert _closest_in_window_m(mission, traffic, window) <= 0.6 * r + 0.01, seed
            start = np.array(traffic.position_ned_m) - mission.vehicle.initial.position_ned_m
            assert np.linalg.norm(start) >= r + 60.0, "60 m outside the radius at the start"
            for at in (0.0, mission.sim.duration_s):
                height = -(traffic.position_ned_m[2] + at * traffic.velocity_ned_mps[2])
                assert 45.0 - 0.01 <= height <= 385.0 + 0.01
        if stress:
            assert len(mission.traffic) == 4 and len(mission.obstacles) == 1
        for obstacle in mission.obstacles:
            if obstacle.kind == "cylinder":
                assert obstacle.top_m <= 330.0, "a tower can be flown over"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("seed", "stress"), FLOWN, ids=[f"{'stress' if s else 'enc'}-{n}" for n, s in FLOWN]
)
def test_the_turning_filters_avoid_what_no_filter_hits(seed, stress):
    mission = random_encounter(seed, stress)
    assert simulate(mission.with_filter("none")).result["collision"], "a real threat"
    for name in ("c3bf-backstep", "molnar"):
        result = simulate(mission.with_filter(name)).result
        assert result["collision"] is False, f"{name}: min clearance {result['min_clearance_m']}"
        assert result["rta_missed_steps"] == 0


def test_the_sweep_script_counts_and_gates(tmp_path, capsys, monkeypatch, request):
    monkeypatch.syspath_prepend(str(SCRIPTS))
    import encounter_sweep

    request.addfinalizer(lambda: sys.modules.pop("encounter_sweep", None))

    out = tmp_path / "runs.jsonl"
    code = encounter_sweep.main(
        [
            "--count",
            "1",
            "--first",
            "3",
            "--filters",
            "none,molnar",
            "--out",
            str(out),
            "--write-missions",
            str(tmp_path / "missions"),
            "--require-safe",
            "molnar",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "none: 1 of 1 collided" in printed
    assert "molnar: 0 of 1 collided" in printed
    assert len(out.read_text().splitlines()) == 2
    assert (tmp_path / "missions" / "enc-3.yaml").exists()

    # a filter's collision counts only where 'none' collided too (a genuine threat)
    records = [
        {"seed": 3, "filter": "none", "collision": True, "min_clearance_m": -5.0},
        {"seed": 3, "filter": "c3bf", "collision": True, "min_clearance_m": -1.0},
        {"seed": 4, "filter": "none", "collision": False, "min_clearance_m": 9.0},
        {"seed": 4, "filter": "c3bf", "collision": True, "min_clearance_m": -2.0},
    ]
    lines, failures = encounter_sweep.summarize(records, ["none", "c3bf"])
    assert failures == {"none": [], "c3bf": [3]}
    assert lines[-1] == "not a threat without a filter: 4"


@pytest.mark.slow
@pytest.mark.loopback
@pytest.mark.parametrize(("seed", "stress"), [(42, False), (5, True)], ids=["enc-42", "stress-5"])
def test_over_udp_loopback_the_backstepped_filter_avoids_them_as_in_process(seed, stress, tmp_path):
    """The same encounters through both processes on 127.0.0.1: the same outcome as rta sim."""
    mission = random_encounter(seed, stress).with_filter("c3bf-backstep")
    result = run_loopback(mission, tmp_path).result
    assert result["collision"] is False
    assert result["rta_missed_steps"] == 0 and result["failsafe_events"] == 0
    expected = simulate(mission).result
    assert result["min_separation_m"] == pytest.approx(expected["min_separation_m"], abs=1.0)
