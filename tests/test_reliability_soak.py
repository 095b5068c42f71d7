"""The soak of issue 5 (item 5): 30 simulated minutes, 500 ADS-B tracks, lockstep.

Deselected from the default run (the ``soak`` marker; it takes about ten minutes):
run it with ``python -m pytest -m soak``. ``RTA_SOAK_S`` shortens the simulated
duration (default 1800 s). ``scripts/soak.py`` runs the same flight from the command
line.
"""

import os

import pytest

from tests.support.report import record
from tests.support.soak import run_soak

pytestmark = [pytest.mark.loopback, pytest.mark.slow, pytest.mark.soak]

DURATION_S = float(os.environ.get("RTA_SOAK_S", "1800"))
DAEMON_GROWTH_LIMIT_KB = 20_000
AUTOPILOT_GROWTH_LIMIT_KB = 50_000


def test_soak_500_tracks_no_collision_no_growth_no_exception(tmp_path):
    report = run_soak(tmp_path, duration_s=DURATION_S, timeout_s=max(600.0, 3.0 * DURATION_S))
    record("soak", report)
    assert report["result"]["collision"] is False, report["intruders_min_separation_m"]
    assert report["result"]["duration_s"] == pytest.approx(DURATION_S)
    assert report["tracebacks"] == {"daemon": 0, "autopilot": 0}
    assert not report["setpoint_problems"], report["setpoint_problems"]
    assert report["setpoints_checked"] >= report["result"]["setpoints"]
    assert report["daemon"]["tracks_peak"] <= report["mission"]["max_tracks"]
    assert report["daemon"]["tracks_peak"] == report["mission"]["max_tracks"], "bound not reached"
    assert report["result"]["failsafe_events"] == 0
    growth = report["rss"]["daemon"]["growth_kb"]
    assert growth is not None and growth < DAEMON_GROWTH_LIMIT_KB, report["rss"]
    growth = report["rss"]["autopilot"]["growth_kb"]
    assert growth is not None and growth < AUTOPILOT_GROWTH_LIMIT_KB, report["rss"]
