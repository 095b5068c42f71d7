import json
from pathlib import Path

from rta.cli import main

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def test_rta_sim_writes_a_result_and_prints_it(tmp_path, capsys):
    result = tmp_path / "r.json"
    assert (
        main(["sim", "--config", str(CONFIGS / "uav-static-25.yaml"), "--result", str(result)]) == 0
    )
    data = json.loads(result.read_text())
    assert data["scenario"] == "uav-static-25"
    assert data["filter"] == "c3bf"
    assert data["collision"] is False
    assert data["rta_missed_steps"] == 0  # the core answered every step
    assert json.loads(capsys.readouterr().out) == data, "stdout carries the whole document"


def test_rta_sim_reports_a_bad_config_with_exit_code_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\norigin: {lat_deg: 0, lon_deg: 0, alt_m: 0}\n")
    assert main(["sim", "--config", str(bad)]) == 2
