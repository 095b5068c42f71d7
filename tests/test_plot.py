import math
from pathlib import Path

import numpy as np
import pytest

from fixedwing import dubins
from fixedwing.mission import load_mission
from rta.barriers.c3bf import cone_value
from rta.cli import main
from rta.plot import barrier_traces, plot_flight
from tests.support.flights import simulated

pytest.importorskip("matplotlib")

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_rta_sim_plot_writes_a_png(tmp_path):
    figure = tmp_path / "flight.png"
    config = str(CONFIGS / "uav-static-25.yaml")
    assert main(["sim", "--config", config, "--plot", str(figure)]) == 0
    data = figure.read_bytes()
    assert data.startswith(PNG_MAGIC)
    assert len(data) > 10_000


def _run(name: str, filter_name: str = "c3bf"):
    path = CONFIGS / f"{name}.yaml"
    return load_mission(path).with_filter(filter_name), simulated(path, filter_name)


def test_barrier_of_traffic_matches_cone_value_at_one_sample():
    mission, run = _run("uav-multi-25")
    trace = run.flight.trace()
    objects = barrier_traces(mission, trace)
    assert [o.name for o in objects] == list(run.result["per_object"])
    i, k = 400, 1
    aircraft = mission.traffic[k]
    p = trace["traffic_ned_m"][i, k] - trace["x"][i, 0:3]
    v = np.array(aircraft.velocity_ned_mps) - dubins.velocity_ned(trace["x"][i])
    r = aircraft.radius_m + mission.vehicle.radius_m + mission.rta.margin_m
    assert objects[k].h[i] == pytest.approx(cone_value(p[None], v[None], r)[0][0], rel=1e-12)
    assert objects[k].collision_radius_m == pytest.approx(r)
    assert objects[k].separation_m[i] == pytest.approx(np.linalg.norm(p))


def test_barrier_of_a_sphere_matches_cone_value_and_the_result():
    mission, run = _run("uav-static-25")
    trace = run.flight.trace()
    (sphere,) = barrier_traces(mission, trace)
    obstacle = mission.obstacles[0]
    i = 100
    p = np.array(obstacle.center_ned_m) - trace["x"][i, 0:3]
    v = -dubins.velocity_ned(trace["x"][i])
    r = obstacle.radius_m + mission.vehicle.radius_m + mission.rta.margin_m
    assert sphere.h[i] == pytest.approx(cone_value(p[None], v[None], r)[0][0], rel=1e-12)
    # The trace samples setpoints, the result every physics step: close, never below.
    assert sphere.separation_m.min() >= run.result["min_separation_m"] - 1e-9
    assert sphere.separation_m.min() == pytest.approx(run.result["min_separation_m"], abs=0.5)


def test_barrier_of_a_cylinder_is_the_horizontal_cone_below_its_top():
    mission, run = _run("uav-tower-25", "c3bf-backstep")
    trace = run.flight.trace()
    (tower,) = barrier_traces(mission, trace)
    obstacle = mission.obstacles[0]
    i = 200
    x = trace["x"][i]
    assert -x[2] < obstacle.top_m
    p = np.array(obstacle.center_ne_m) - x[0:2]
    v = -dubins.velocity_ned(x)[0:2]
    r = obstacle.radius_m + mission.vehicle.radius_m + mission.rta.margin_m
    assert tower.h[i] == pytest.approx(cone_value(p[None], v[None], r)[0][0], rel=1e-12)
    assert tower.separation_m[i] == pytest.approx(math.hypot(*p))


def test_plot_flight_marks_infeasible_steps_and_checks_their_count(tmp_path):
    mission, run = _run("uav-tower-25")
    figure = tmp_path / "tower.svg"
    plot_flight(mission, run.flight.trace(), run.result, figure, steps=run.steps)
    assert figure.read_text(encoding="utf-8").lstrip().startswith("<?xml")
    with pytest.raises(ValueError, match="one per trace sample"):
        plot_flight(mission, run.flight.trace(), run.result, figure, steps=run.steps[:-1])


def test_plot_flight_without_matplotlib_says_how_to_install_it(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    mission, run = _run("uav-static-25")
    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    with pytest.raises(RuntimeError, match=r"pip install 'c3bf-rta\[plot\]'"):
        plot_flight(mission, run.flight.trace(), run.result, tmp_path / "x.png")


def test_a_flight_stopped_before_its_first_setpoint_is_not_plotted(tmp_path, caplog):
    """A signal before the first step leaves an empty trace: nothing to draw, and no crash."""
    path = tmp_path / "empty.png"
    trace = {"t_s": np.zeros(0), "x": np.zeros((0, 7))}
    assert plot_flight(load_mission(CONFIGS / "uav-static-25.yaml"), trace, {}, path) is False
    assert not path.exists()
    assert "stopped before its first setpoint" in caplog.text
