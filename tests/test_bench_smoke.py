"""Smoke test of the benchmark harness (``scripts/bench.py``): structure only, tiny budgets.

No timing is asserted anywhere: every number the harness produces is only checked
for being there and having the right shape. The optional solvers (quadprog, OSQP,
Clarabel, qpsolvers, cvxpy) are left out, as if not installed, so the test needs
nothing beyond the ``dev`` extra.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rta.filter.safety_filter import SafetyFilter

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


@pytest.fixture(scope="module")
def bench():
    """The harness package ``scripts/bench/``, importable for this module only."""
    sys.path.insert(0, str(SCRIPTS))
    try:
        import bench.analysis
        import bench.capture
        import bench.cli
        import bench.daemon
        import bench.filter_step
        import bench.machine
        import bench.pipeline
        import bench.report
        import bench.scaling
        import bench.scenario
        import bench.solvers
        import bench.stats

        yield bench
    finally:
        sys.path.remove(str(SCRIPTS))
        for name in [n for n in sys.modules if n == "bench" or n.startswith("bench.")]:
            del sys.modules[name]


def _summary_ok(summary: dict, n: int) -> None:
    assert summary["n"] == n
    for key in ("median_us", "p90_us", "p99_us", "max_us", "mean_us", "min_us"):
        assert math.isfinite(summary[key]) and summary[key] >= 0.0


def _section(data: dict) -> dict:
    meta = {
        "started_utc": "2026-01-01T00:00:00+00:00",
        "git_commit": None,
        "git_dirty": None,
        "command": "test",
        "quick": True,
        "seconds": 0.0,
        "load_average": [0.0, 0.0, 0.0],
    }
    return {"meta": meta, "data": data}


@pytest.fixture(scope="module")
def measured(bench):
    """The in-process sections with tiny budgets (shared by the tests below)."""
    fs = bench.filter_step
    cases = [fs.StepCase("c3bf", 5, 1), fs.StepCase("c3bf-backstep", 20, 5)]
    filter_data = fs.measure_steps(cases, samples=4, warmup=1)
    filter_data["components"] = fs.measure_components(samples=3, warmup=1, total=50)
    filter_data["pipeline"] = bench.pipeline.measure_pipeline(3, 1, gc_setpoints=20)
    solvers = bench.solvers.measure_solvers(3, 1, skip=frozenset(bench.solvers.OPTIONAL))
    scaling = bench.scaling.measure_scaling((1, 3), (5, 50), samples=3, warmup=1)
    return {"filter": filter_data, "solvers": solvers, "scaling": scaling}


def test_round_robin_times_every_variant(bench):
    times = bench.stats.round_robin({"a": lambda: None, "b": lambda: sum(range(10))}, 7, 2)
    assert set(times) == {"a", "b"}
    for ns in times.values():
        assert len(ns) == 7
        _summary_ok(bench.stats.summarize(ns), 7)
    assert bench.stats.summarize([]) == {"n": 0}
    assert bench.stats.ratio(1.0, 0.0) is None


def test_filter_steps_report_each_case(measured):
    data = measured["filter"]
    assert set(data["cases"]) == {"c3bf/N5/K1", "c3bf-backstep/N20/K5"}
    for case in data["cases"].values():
        _summary_ok(case["step"], 4)
        assert case["obstacle_rows"] == case["nearby"]
        assert case["qp_rows"] >= 1
        assert case["status"] in ("pass", "solved", "fallback")
    assert data["noise_gauge"]["p99_over_median"] > 0.0
    parts = data["components"]["parts"]
    assert "AircraftKinematics.from_state" in parts
    assert any(name.startswith("whole step") for name in parts)
    assert all(p["median_us"] >= 0.0 for p in parts.values())
    pipe = data["pipeline"]
    assert {p["group"] for p in pipe["parts"].values()} >= {"setpoint", "adsb", "sim"}
    assert pipe["gc"]["answered"] == 20
    assert set(pipe["gc"]) >= {"gen0", "gen1", "gen2", "full_collect_us"}


def test_solvers_skip_optional_ones_cleanly(bench, measured):
    data = measured["solvers"]
    assert data["skipped"] == sorted(bench.solvers.OPTIONAL)
    assert data["solvers"] == ["closed_form", "piqp", "piqp_dense"]
    assert set(data["problems"]) == {"single", "K1", "K5", "K20"}
    single = data["problems"]["single"]
    assert set(single) == {"closed_form", "piqp", "piqp_dense"}
    assert single["piqp"]["ratio_to_piqp"] == 1.0
    assert single["closed_form"]["max_abs_du"] < 1e-3  # the closed form applies to it
    for key, info in data["problem_info"].items():
        assert info["rows"] >= 1, key


def test_scaling_fits_and_plot(bench, measured, tmp_path):
    data = measured["scaling"]
    assert [r["nearby"] for r in data["by_barriers"]] == [1, 3]
    assert [r["objects"] for r in data["by_table"]] == [5, 50]
    assert math.isfinite(data["fit_barriers"]["slope_us_per_object"])
    assert data["table_growth"]["from_objects"] == 5
    pytest.importorskip("matplotlib")
    path = bench.scaling.plot_scaling(data, tmp_path / "scaling.png")
    assert path is not None and path.stat().st_size > 0


def test_report_renders_every_section(bench, measured, tmp_path):
    doc = {
        "schema": 1,
        "sections": {name: _section(data) for name, data in measured.items()},
        "machine": {**bench.machine.machine_info(), "wall_s": 0.0},
    }
    doc["headline"] = bench.report.headline(doc)
    assert doc["headline"] and all(isinstance(v, int | float) for v in doc["headline"].values())
    rows = bench.analysis.targets(doc)
    assert [r["key"] for r in rows] == list(bench.analysis.TARGETS)
    assert {r["verdict"] for r in rows} <= {"met", "**missed**", "n/a"}
    text = bench.report.render(doc, None, tmp_path / "b.md", None)
    for title in ("## Targets", "## 1. Filter step", "## 1b. The same QPs", "## 5. Scaling"):
        assert title in text
    assert "Skipped (not installed or left out)" in text
    json.dumps(doc)  # the raw numbers are plain JSON
    assert "== targets ==" in bench.report.summary(doc, previous=doc)


def test_daemon_stop_line_is_parsed(bench):
    line = (
        "2026-01-01 00:00:00,000 INFO    rta.daemon: RTA daemon stopped: "
        "{'setpoints_answered': 3}; link {'rx_datagrams': 12, 'tx_messages': 4}"
    )
    parsed = bench.daemon.parse_stop_line("other line\n" + line + "\n")
    assert parsed == {
        "core": {"setpoints_answered": 3},
        "link": {"rx_datagrams": 12, "tx_messages": 4},
    }
    assert bench.daemon.parse_stop_line("nothing here") is None


@pytest.mark.loopback
def test_probe_measures_the_daemon_over_loopback(bench):
    results = {
        busy_poll_s: bench.daemon.run_condition(
            "daemon", 100.0, 5, duration_s=0.4, warmup_s=0.6, busy_poll_s=busy_poll_s
        )
        for busy_poll_s in (0.0, 0.025)
    }
    for busy_poll_s, result in results.items():
        assert result["busy_poll_s"] == busy_poll_s
        assert result["setpoints_sent"] > 0
        assert result["answered"] + result["dropped"] == result["setpoints_sent"]
        assert result["daemon"] is not None, "the daemon's final log line was not found"
        assert "rx_datagrams" in result["daemon"]["link"]
        own = result["daemon"]["core"]
        assert 0 < own["answer_us_median"] <= own["answer_us_p99"] <= own["answer_us_max"]
        assert 0 < own["filter_us_median"] <= own["filter_us_p99"] <= own["filter_us_max"]
        assert own["filter_us_median"] <= own["answer_us_median"]
        assert result["datagrams_lost"] is not None
        assert result["latency_us"]["n"] == result["answered"]
    # input every 10 ms inside a 25 ms window: the daemon never waits, and takes what CPU
    # it is given (a ratio: on a loaded machine it is given less than a whole one)
    spinning, waiting = (results[s]["peer_cpu_fraction"] for s in (0.025, 0.0))
    assert spinning > 2.0 * waiting, (spinning, waiting)


def test_cli_writes_report_json_and_plot(bench, tmp_path):
    md, js, png = tmp_path / "b.md", tmp_path / "b.json", tmp_path / "b.png"
    code = bench.cli.main(
        ["scaling", "--quick", "--output", str(md), "--json", str(js), "--plot", str(png)]
    )
    assert code == 0
    doc = json.loads(js.read_text())
    assert set(doc["sections"]) == {"scaling"}
    assert doc["sections"]["scaling"]["meta"]["quick"] is True
    assert "## 5. Scaling" in md.read_text()


def test_two_trees_are_interleaved_in_one_process():
    # the repository against itself: every case has both trees' numbers and a ratio
    repo = SCRIPTS.parent
    run = subprocess.run(
        [sys.executable, str(SCRIPTS / "bench_trees.py"), str(repo), str(repo), "--rounds", "3"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    rows = [line for line in run.stdout.splitlines() if "after/before" in line]
    assert len(rows) == 6, run.stdout
    for row in rows:
        assert "before median" in row and "after median" in row
        assert math.isfinite(float(row.rsplit(" ", 1)[1]))


def test_trees_loaded_from_elsewhere_are_refused(tmp_path):
    # an empty directory has no rta: the script must not silently time the installed one
    run = subprocess.run(
        [sys.executable, str(SCRIPTS / "bench_trees.py"), str(tmp_path), "--rounds", "1"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=SCRIPTS.parent,
    )
    assert run.returncode != 0
    assert "rta was imported from" in run.stderr, run.stderr


def test_captured_problems_are_copies_that_later_steps_leave_alone(bench):
    """The filter refills its QP arrays every step; what was captured must not change."""
    scenario = bench.scenario
    filt = SafetyFilter.from_mission(scenario.bench_mission("c3bf"))
    with bench.capture.captured_problems() as seen:
        filt.step(
            0.0, scenario.STATE, scenario.U_DES, scenario.YAW_RATE_DES, scenario.snapshot(1, 1)
        )
        first = [array.copy() for array in seen[-1]]
        other_command = scenario.U_DES + np.array([0.5, 0.05, -0.05])
        filt.step(
            0.02, scenario.STATE, other_command, scenario.YAW_RATE_DES, scenario.snapshot(1, 1)
        )
    assert len(seen) == 2 and seen[0].num_rows == seen[1].num_rows
    assert not np.array_equal(seen[0].c, seen[1].c)  # the same size, refilled
    for kept, array in zip(first, seen[0], strict=True):
        np.testing.assert_array_equal(array, kept)
