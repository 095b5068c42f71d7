"""Documentation that is generated from the code must match the code."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_configuration_reference_is_current():
    reference = _script("config_reference")
    committed = (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8")
    assert committed == reference.render(), "run: python scripts/config_reference.py"


def test_configuration_reference_lists_every_key_of_the_reference_file():
    import yaml

    text = (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8")
    reference = yaml.safe_load((ROOT / "tests" / "data" / "reference_mission.yaml").read_text())

    def keys(node, prefix=""):
        if isinstance(node, dict):
            for key, value in node.items():
                yield f"{prefix}{key}"
                yield from keys(value, f"{prefix}{key}.")
        elif isinstance(node, list) and node and isinstance(node[0], dict):
            for item in node:
                yield from keys(item, prefix[:-1] + "[].")

    for key in set(keys(reference)):
        assert f"`{key}`" in text, key
