"""Write docs/configuration.md: every mission-file key, its default and meaning, from the schema.

The schema in ``fixedwing/mission.py`` is the single source of truth; this script
renders it so the documentation cannot drift from the code (a test compares the
committed file with a fresh rendering).

    python scripts/config_reference.py [--output docs/configuration.md]
"""

import argparse
import json
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import AfterValidator, BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from fixedwing.mission import CROSS_CHECKS, CylinderObstacle, Mission, SphereObstacle, increasing

ROOT = Path(__file__).resolve().parent.parent
OUTPUT = ROOT / "docs" / "configuration.md"

HEADER = """# Mission file reference

One YAML file describes a mission and is read by both `rta` and `sim-autopilot`
(DESIGN.md section 7). Units are in the key names; angles are degrees. Unknown keys,
wrong types and impossible values are rejected with the file, the key path and what
was expected. Numbers may be written as `1e6` (PyYAML reads that as text; the loader
accepts it). Integers may be hexadecimal (`0xA1B2C3`).

This page is generated from the schema in `fixedwing/mission.py` by
`python scripts/config_reference.py`; a test fails when it is out of date.
Keys marked *required* have no default.
"""


def _unwrap(annotation: Any) -> Any:
    while typing.get_origin(annotation) is Annotated:
        annotation = typing.get_args(annotation)[0]
    return annotation


def _type_name(annotation: Any) -> str:
    annotation = _unwrap(annotation)
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return " \\| ".join(f"`{a}`" for a in typing.get_args(annotation))
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(annotation))
    if origin is tuple:
        return f"list of {len(typing.get_args(annotation))} numbers"
    if origin is list:
        item = _type_name(typing.get_args(annotation)[0])
        return "list of mappings" if "mapping" in item else f"list of {item}"
    if annotation is type(None):
        return "null"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "mapping"
    return {float: "number", int: "integer", str: "text", bool: "true/false"}.get(
        annotation, str(annotation)
    )


_BOUND_WORDS = {
    "gt": ">",
    "ge": ">=",
    "lt": "<",
    "le": "<=",
    "min_length": "at least",
    "max_length": "at most",
}


def _words(items: Any) -> list[str]:
    """``>= 1``-style words for the constraints among ``items`` (pydantic metadata)."""
    parts = []
    for item in items:
        if isinstance(item, FieldInfo):
            parts += _words(item.metadata)
            continue
        if isinstance(item, AfterValidator) and item.func is increasing:
            parts.append("min < max")
            continue
        for attr, word in _BOUND_WORDS.items():
            value = getattr(item, attr, None)
            if value is not None:
                parts.append(f"{word} {value}")
    return parts


def _item_words(annotation: Any) -> list[str]:
    """The bounds on each number of a list key, as words: once if all share them."""
    inner = _unwrap(annotation)
    origin = typing.get_origin(inner)
    if origin is list:
        return _item_words(typing.get_args(inner)[0])
    if origin is not tuple:
        return []
    per_item = [
        ", ".join(_words(typing.get_args(arg)[1:])) if typing.get_origin(arg) is Annotated else ""
        for arg in typing.get_args(inner)
    ]
    if len(set(per_item)) == 1:
        return [f"each {per_item[0]}"] if per_item[0] else []
    return ["; ".join(f"[{i}] {words or 'any'}" for i, words in enumerate(per_item))]


def _constraints(info: Any) -> str:
    parts = _words(info.metadata) + _words(typing.get_args(info.annotation)[1:])
    return ", ".join(dict.fromkeys(parts + _item_words(info.annotation)))


def _default(info: Any) -> str:
    extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
    if "default_text" in extra:  # a default that is not a constant
        return str(extra["default_text"])
    if info.default is PydanticUndefined:
        return "*required*"
    value = info.default
    if isinstance(value, BaseModel):
        return "(section defaults)"
    return f"`{json.dumps(value)}`"


def _rows(model: type[BaseModel], prefix: str) -> list[str]:
    rows = []
    for name, info in model.model_fields.items():
        key = f"{prefix}{info.alias or name}"
        inner = _unwrap(info.annotation)
        rows.append(
            f"| `{key}` | {_type_name(info.annotation)} | {_default(info)} | "
            f"{_constraints(info)} | {info.description or ''} |"
        )
        if isinstance(inner, type) and issubclass(inner, BaseModel):
            rows += _rows(inner, f"{key}.")
        elif typing.get_origin(inner) is list:
            item = _unwrap(typing.get_args(inner)[0])
            if isinstance(item, type) and issubclass(item, BaseModel):
                rows += _rows(item, f"{key}[].")
    return rows


def render() -> str:
    """The whole reference page."""
    table = ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"]
    table += _rows(Mission, "")
    obstacles = []
    for model in (SphereObstacle, CylinderObstacle):
        kind = model.model_fields["kind"].description
        obstacles += [f"\n### `obstacles[]` with `kind: {kind}`\n"]
        obstacles += ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|"]
        obstacles += _rows(model, "obstacles[].")
    rules = [
        "\n## Rules across keys\n",
        "Checked after every key is valid on its own; a file that breaks one is refused "
        "naming the key to change:\n",
        *[f"- {rule}" for rule in CROSS_CHECKS],
    ]
    return (
        HEADER
        + "\n## Keys\n\n"
        + "\n".join(table)
        + "\n"
        + "\n".join(obstacles)
        + "\n"
        + "\n".join(rules)
        + "\n"
    )


def main() -> None:
    """Command line: write the page."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=OUTPUT)
    args = parser.parse_args()
    args.output.write_text(render(), encoding="utf-8")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
