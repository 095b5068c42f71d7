"""The mission file: the reference and the shipped configs load, bad files are rejected.

Every rejection is checked for the file, the exact key path and (mostly) what was
expected and found, as DESIGN.md section 7 asks.
"""

import copy
import re
import types
import typing
from pathlib import Path

import pytest
import yaml
from pydantic import BaseModel

from fixedwing.errors import ConfigError
from fixedwing.mission import (
    FILTER_NAMES,
    RTA,
    CylinderObstacle,
    Mission,
    SphereObstacle,
    advisories,
    load_mission,
    parse_mission,
)

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
REFERENCE = TESTS / "data" / "reference_mission.yaml"
REFERENCE_TEXT = REFERENCE.read_text(encoding="utf-8")
CONFIGS = sorted((REPO / "configs").glob("*.yaml"))


# --------------------------------------------------------------------------------------
# The reference file and the shipped configs


def test_reference_mission_loads():
    mission = load_mission(REFERENCE)
    assert mission.name == "oncoming-170"
    assert mission.source == REFERENCE
    assert mission.traffic[0].icao == 0xA1B2C3
    assert [o.kind for o in mission.obstacles] == ["sphere", "cylinder"]
    assert mission.rta.lambda_ == pytest.approx(1.0e-4)
    assert mission.vehicle.initial.position_ned_m == (0.0, 0.0, -1000.0)


# Keys of the reference whose field has no default: nothing to compare them with. A
# section listed here is not walked into (vehicle.initial has defaulted keys, roll_deg
# and so on, but the initial state as a whole is the mission's own data).
REQUIRED_KEYS = {
    "name",
    "origin",
    "vehicle.initial",
    "mission",
    "traffic[].icao",
    "traffic[].position_ned_m",
    "obstacles[].kind",
    "obstacles[].center_ned_m",
    "obstacles[].center_ne_m",
    "obstacles[].radius_m",
    "obstacles[].top_m",
}
# Keys that have a default (taken when the key is left out) but whose reference value
# describes one particular aircraft rather than restating that default.
PER_ITEM_KEYS = {"traffic[].callsign", "traffic[].velocity_ned_mps"}


def _reference_keys() -> list[tuple[str, str, typing.Any, typing.Any]]:
    """(key path, path with indices dropped, pydantic field, loaded value) of each key.

    Mappings are walked into (and lists of mappings item by item) unless listed above;
    every other key is a leaf.
    """
    document = yaml.safe_load(REFERENCE_TEXT)
    mission = load_mission(REFERENCE)
    keys = []

    def walk(node: dict, model: typing.Any, prefix: str) -> None:
        fields = {
            info.alias or name: (name, info) for name, info in type(model).model_fields.items()
        }
        for key, raw in node.items():
            name, info = fields[key]
            value = getattr(model, name)
            path = f"{prefix}.{key}" if prefix else key
            pattern = re.sub(r"\[\d+\]", "[]", path)
            if pattern not in REQUIRED_KEYS | PER_ITEM_KEYS:
                if isinstance(raw, dict):
                    walk(raw, value, path)
                    continue
                if isinstance(raw, list) and raw and all(isinstance(r, dict) for r in raw):
                    for i, (item_raw, item) in enumerate(zip(raw, value, strict=True)):
                        walk(item_raw, item, f"{path}[{i}]")
                    continue
            keys.append((path, pattern, info, value))

    walk(document, mission, "")
    return keys


def test_reference_keys_equal_the_schema_defaults():
    compared, problems = [], []
    for path, pattern, info, value in _reference_keys():
        if pattern in REQUIRED_KEYS or pattern in PER_ITEM_KEYS:
            continue
        if info.is_required():
            problems.append(f"{path}: the schema has no default; list it in REQUIRED_KEYS")
            continue
        default = info.get_default(call_default_factory=True)
        if value != default:
            problems.append(
                f"{path}: the reference says {value!r}, the schema default is {default!r}"
            )
        compared.append(path)
    assert not problems, "\n".join(problems)
    # Guard against a walker that silently compares nothing.
    assert len(compared) >= 30
    assert {"sim.dt_s", "vehicle.limits.speed_mps", "vehicle.thrust.trim", "rta.lambda"} <= set(
        compared
    )
    assert {"traffic[0].radius_m", "mavlink.signing_key_file"} <= set(compared)


def test_reference_skip_lists_are_exact():
    fields = {pattern: info for _, pattern, info, _ in _reference_keys()}
    assert REQUIRED_KEYS <= fields.keys(), "stale entries in REQUIRED_KEYS"
    assert PER_ITEM_KEYS <= fields.keys(), "stale entries in PER_ITEM_KEYS"
    assert [k for k in sorted(REQUIRED_KEYS) if not fields[k].is_required()] == []
    assert [k for k in sorted(PER_ITEM_KEYS) if fields[k].is_required()] == []


def test_the_configs_directory_is_not_empty():
    assert len(CONFIGS) >= 5


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_config_loads(path):
    mission = load_mission(path)
    assert mission.source == path
    assert mission.name


def test_a_file_without_a_name_is_named_after_the_file(tmp_path):
    path = tmp_path / "unnamed-case.yaml"
    path.write_text(REFERENCE_TEXT.replace("name: oncoming-170\n", ""), encoding="utf-8")
    assert load_mission(path).name == "unnamed-case"


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)


# --------------------------------------------------------------------------------------
# Bad mission files: the reference with one mutation each

_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _keys(path: str) -> list[str | int]:
    return [int(index) if index else key for key, index in _TOKEN.findall(path)]


def _on_document(mutate):
    """Turn a mutation of the parsed reference into a mutation of its text."""

    def on_text(text: str) -> str:
        document = yaml.safe_load(text)
        mutate(document)
        return yaml.safe_dump(document, sort_keys=False)

    return on_text


def _parent(document: dict, path: str) -> tuple[typing.Any, str | int]:
    *head, last = _keys(path)
    node = document
    for key in head:
        node = node[key]
    return node, last


def put(path: str, value):
    """Set the key at ``path`` (adding it if needed)."""

    def mutate(document):
        node, last = _parent(document, path)
        node[last] = copy.deepcopy(value)

    return _on_document(mutate)


def drop(path: str):
    """Remove the key at ``path``."""

    def mutate(document):
        node, last = _parent(document, path)
        del node[last]

    return _on_document(mutate)


def rename(path: str, new: str):
    """Rename the key at ``path`` (a typo), keeping its value."""

    def mutate(document):
        node, last = _parent(document, path)
        node[new] = node.pop(last)

    return _on_document(mutate)


def add_key(path: str, key, value):
    """Add a key of any YAML type (not only text) to the mapping at ``path``."""

    def mutate(document):
        node, last = _parent(document, path)
        node[last][key] = value

    return _on_document(mutate)


def repeat_item(path: str, index: int):
    """Append a copy of item ``index`` of the list at ``path``."""

    def mutate(document):
        node, last = _parent(document, path)
        node[last].append(copy.deepcopy(node[last][index]))

    return _on_document(mutate)


def replace_text(old: str, new: str):
    """Replace one exact piece of the reference text (for YAML spellings like ``.nan``)."""

    def on_text(text: str) -> str:
        assert text.count(old) == 1, f"{old!r} must occur exactly once in the reference"
        return text.replace(old, new)

    return on_text


def case(case_id: str, mutation, key: str, detail: str = ""):
    """One bad file: the mutation, the key path its message must name, a regex after it."""
    return pytest.param(mutation, key, detail, id=case_id)


UNKNOWN_KEYS = [
    case(
        "typo-top-level-section",
        rename("sim", "sims"),
        "sims",
        r"unknown key 'sims' \(did you mean 'sim'\?\); valid keys here: "
        r"name, origin, sim, vehicle, mission, traffic, obstacles, rta, mavlink$",
    ),
    case(
        "typo-origin",
        rename("origin.lat_deg", "lat"),
        "origin.lat",
        r"did you mean 'lat_deg'\?\); valid keys here: lat_deg, lon_deg, alt_m$",
    ),
    case(
        "typo-sim",
        rename("sim.dt_s", "dt"),
        "sim.dt",
        r"did you mean 'dt_s'\?\); valid keys here: dt_s, duration_s, telemetry_hz",
    ),
    case(
        "typo-sim-rate",
        rename("sim.telemetry_hz", "telemetry_rate"),
        "sim.telemetry_rate",
        r"did you mean 'telemetry_hz'",
    ),
    case("typo-vehicle", rename("vehicle.radius_m", "radius"), "vehicle.radius", "'radius_m'"),
    case(
        "typo-initial",
        rename("vehicle.initial.yaw_deg", "yaw"),
        "vehicle.initial.yaw",
        r"did you mean 'yaw_deg'\?\); valid keys here: position_ned_m, roll_deg",
    ),
    case(
        "typo-limits",
        rename("vehicle.limits.speed_mps", "speed_mp"),
        "vehicle.limits.speed_mp",
        r"did you mean 'speed_mps'\?\); valid keys here: accel_mps2, roll_rate_dps",
    ),
    case(
        "typo-limits-unit",
        rename("vehicle.limits.bank_deg", "bank_rad"),
        "vehicle.limits.bank_rad",
        "did you mean 'bank_deg'",
    ),
    case(
        "typo-thrust",
        rename("vehicle.thrust.trim", "trimm"),
        "vehicle.thrust.trimm",
        r"did you mean 'trim'\?\); valid keys here: trim, accel_at_zero_mps2, accel_at_full_mps2$",
    ),
    case(
        "typo-mission",
        rename("mission.speed_mps", "speed"),
        "mission.speed",
        r"did you mean 'speed_mps'\?\); valid keys here: speed_mps, waypoints_ned_m$",
    ),
    case(
        "typo-traffic",
        rename("traffic[0].icao", "icoa"),
        "traffic[0].icoa",
        r"did you mean 'icao'\?\); valid keys here: icao, callsign, position_ned_m",
    ),
    case(
        "sphere-with-a-cylinder-key",
        rename("obstacles[0].center_ned_m", "center_ne_m"),
        "obstacles[0].center_ne_m",
        r"did you mean 'center_ned_m'\?\); valid keys here: kind, center_ned_m, radius_m$",
    ),
    case(
        "typo-cylinder",
        rename("obstacles[1].top_m", "top"),
        "obstacles[1].top",
        r"did you mean 'top_m'\?\); valid keys here: kind, center_ne_m, radius_m, top_m$",
    ),
    case(
        "typo-rta-alias",
        rename("rta.lambda", "lamda"),
        "rta.lamda",
        r"did you mean 'lambda'\?\); valid keys here: filter, gamma, lambda, margin_m",
    ),
    case("typo-rta", rename("rta.horizon_s", "horizon"), "rta.horizon", "'horizon_s'"),
    case(
        "typo-mavlink",
        rename("mavlink.system_id", "system"),
        "mavlink.system",
        r"did you mean 'system_id'\?\); valid keys here: autopilot_url, rta_url, system_id",
    ),
    case(
        "unknown-key-without-a-near-match",
        put("rta.colour", "red"),
        "rta.colour",
        r"unknown key 'colour'; valid keys here: filter, gamma, lambda, ",
    ),
    case(
        "number-as-a-key",
        add_key("sim", 1, 2),
        "sim",
        "expected text keys, found the key 1",
    ),
]

WRONG_TYPES = [
    case(
        "string-where-number",
        put("sim.dt_s", "fast"),
        "sim.dt_s",
        "expected a number, found the text 'fast'$",
    ),
    case(
        "string-where-number-vehicle",
        put("vehicle.radius_m", "ten"),
        "vehicle.radius_m",
        "expected a number, found the text 'ten'",
    ),
    case(
        "bool-where-number",
        put("sim.dt_s", True),
        "sim.dt_s",
        "expected a number, found the boolean True$",
    ),
    case(
        "bool-where-number-limits",
        put("vehicle.limits.bank_deg", False),
        "vehicle.limits.bank_deg",
        "found the boolean False",
    ),
    case(
        "bool-where-integer",
        put("mavlink.system_id", True),
        "mavlink.system_id",
        "expected an integer, found the boolean True",
    ),
    case(
        "number-where-bool",
        put("sim.lockstep", 2),
        "sim.lockstep",
        "expected true or false; found 2$",
    ),
    case(
        "fraction-where-bool",
        put("sim.lockstep", 0.5),
        "sim.lockstep",
        "expected true or false; found 0.5$",
    ),
    case(
        "word-where-bool",
        put("sim.lockstep", "maybe"),
        "sim.lockstep",
        "expected true or false; found 'maybe'$",
    ),
    case(
        "quoted-yes-where-bool",
        put("sim.lockstep", "yes"),
        "sim.lockstep",
        "expected true or false; found 'yes'$",
    ),
    case(
        "one-where-bool",
        put("sim.lockstep", 1),
        "sim.lockstep",
        "expected true or false; found 1$",
    ),
    case(
        "list-where-mapping",
        put("vehicle.limits", [1, 2]),
        "vehicle.limits",
        r"expected a mapping of keys \(accel_mps2, .*, altitude_m\); found \[1, 2\]$",
    ),
    case(
        "list-where-section",
        put("origin", [13.0, 77.5, 900.0]),
        "origin",
        r"expected a mapping of keys \(lat_deg, lon_deg, alt_m\); found \[13.0, 77.5, 900.0\]$",
    ),
    case("empty-section", put("sim", None), "sim", r"expected a mapping of keys \(dt_s,"),
    case(
        "scalar-where-section",
        put("rta", "c3bf"),
        "rta",
        r"expected a mapping of keys \(filter, .*\); found 'c3bf'$",
    ),
    case("number-where-mapping", put("vehicle.thrust", 0.5), "vehicle.thrust", "found 0.5$"),
    case(
        "number-where-pair",
        put("vehicle.limits.speed_mps", 90),
        "vehicle.limits.speed_mps",
        "expected a list of 2 values; found 90$",
    ),
    case(
        "mapping-where-pair",
        put("vehicle.limits.speed_mps", {"min": 90, "max": 250}),
        "vehicle.limits.speed_mps",
        r"expected a list of 2 values; found \{'min': 90, 'max': 250\}$",
    ),
    case(
        "pair-with-one-value",
        put("vehicle.limits.speed_mps", [90]),
        "vehicle.limits.speed_mps[1]",
        "item is missing",
    ),
    case(
        "string-in-a-pair",
        put("vehicle.limits.accel_mps2", ["a", 2]),
        "vehicle.limits.accel_mps2[0]",
        "expected a number, found the text 'a'",
    ),
    case(
        "vector-with-four-values",
        put("vehicle.initial.position_ned_m", [0, 0, -1000, 3]),
        "vehicle.initial.position_ned_m",
        "expected at most 3 items, found 4$",
    ),
    case(
        "mapping-where-vector",
        put("traffic[0].position_ned_m", {"n": 0, "e": 3000, "d": -1001}),
        "traffic[0].position_ned_m",
        "expected a list of 3 values; found",
    ),
    case(
        "number-where-list",
        put("mission.waypoints_ned_m", 5),
        "mission.waypoints_ned_m",
        "expected a list; found 5$",
    ),
    case(
        "string-where-waypoint",
        put("mission.waypoints_ned_m[1]", "x"),
        "mission.waypoints_ned_m[1]",
        "expected a list of 3 values; found 'x'$",
    ),
    case(
        "waypoint-with-two-values",
        put("mission.waypoints_ned_m[0]", [0, 0]),
        "mission.waypoints_ned_m[0][2]",
        "item is missing",
    ),
    case(
        "mapping-where-list",
        put("traffic", {"icao": 1}),
        "traffic",
        r"expected a list; found \{'icao': 1\}$",
    ),
    case(
        "string-where-list-item",
        put("traffic[0]", "TRF001"),
        "traffic[0]",
        r"expected a mapping of keys \(icao, callsign, position_ned_m, .*\); found 'TRF001'$",
    ),
    case(
        "fractional-integer",
        put("traffic[0].icao", 1.5),
        "traffic[0].icao",
        "fractional part; found 1.5$",
    ),
    case(
        "bad-hex-integer",
        put("traffic[0].icao", "0xZZ"),
        "traffic[0].icao",
        "expected an integer, found the text '0xZZ'$",
    ),
    case(
        "number-where-text",
        put("traffic[0].callsign", 5),
        "traffic[0].callsign",
        "expected a valid string; found 5$",
    ),
    case(
        "callsign-too-long",
        put("traffic[0].callsign", "TOO-LONG-CALL"),
        "traffic[0].callsign",
        "expected text of at most 8 characters, found 'TOO-LONG-CALL'$",
    ),
    case(
        "callsign-with-punctuation",
        put("traffic[0].callsign", "TRF-01"),
        "traffic[0].callsign",
        "expected text matching .*, found 'TRF-01'$",
    ),
    case(
        "string-where-velocity",
        put("traffic[0].velocity_ned_mps", "fast"),
        "traffic[0].velocity_ned_mps",
        "expected a list of 3 values; found 'fast'$",
    ),
    case(
        "string-where-obstacle",
        put("obstacles[0]", "sphere"),
        "obstacles[0]",
        "expected a mapping of keys; found 'sphere'$",
    ),
    case("two-weights", put("rta.weights", [1, 1]), "rta.weights[2]", "item is missing"),
    case(
        "number-where-weights",
        put("rta.weights", 1),
        "rta.weights",
        "expected a list of 3 values; found 1$",
    ),
    case(
        "fractional-count",
        put("rta.max_tracks", 2.5),
        "rta.max_tracks",
        "fractional part; found 2.5$",
    ),
    case(
        "word-where-integer",
        put("mavlink.system_id", "one"),
        "mavlink.system_id",
        "expected an integer, found the text 'one'$",
    ),
    case(
        "number-where-url",
        put("mavlink.autopilot_url", 14560),
        "mavlink.autopilot_url",
        "expected a valid string; found 14560$",
    ),
    case(
        "list-where-path",
        put("mavlink.signing_key_file", ["key"]),
        "mavlink.signing_key_file",
        r"found \['key'\]$",
    ),
    case("number-as-name", put("name", 5), "name", "expected a valid string; found 5$"),
    case("empty-name", put("name", ""), "name", "expected text of at least 1 character, found ''$"),
]

IMPOSSIBLE_VALUES = [
    case(
        "zero-stall-speed",
        put("vehicle.limits.speed_mps", [0, 250]),
        "vehicle.limits.speed_mps[0]",
        r"expected a value >= 1.0, found 0$",
    ),
    case(
        "origin-beyond-what-the-rta-accepts",
        put("origin.alt_m", 1e9),
        "origin.alt_m",
        r"expected a value < 20000.0, found 1000000000.0$",
    ),
    case(
        "traffic-faster-than-ads-b-may-say",
        put("traffic[0].velocity_ned_mps", [0, -650, 0]),
        "traffic[0].velocity_ned_mps",
        "expected a ground speed up to 600 m/s .*, found 650 and 0$",
    ),
    case(
        "traffic-climbing-faster-than-ads-b-may-say",
        put("traffic[0].velocity_ned_mps", [0, -100, -160]),
        "traffic[0].velocity_ned_mps",
        "found 100 and 160$",
    ),
    case(
        "traffic-below-what-ads-b-may-say",
        put("traffic[0].position_ned_m", [0, 5000, 60000]),
        "traffic[0].position_ned_m",
        r"expected an altitude within \[-1000, 50000\] m .*, found -5909\d m at t = 0",
    ),
    case(
        "traffic-descending-out-of-ads-b-range",
        put("traffic[0].velocity_ned_mps", [0, -100, 100]),
        "traffic[0].position_ned_m",
        "found .* m at the end and -3098.69 m at the lowest$",
    ),
    case(
        "flight-shorter-than-one-setpoint",
        put("sim.duration_s", 0.001),
        "sim.duration_s",
        r"expected at least one setpoint period \(0.02 s\), found 0.001$",
    ),
    case(
        "ads-b-faster-than-the-setpoints",
        put("sim.adsb_hz", 500),
        "sim.adsb_hz",
        "expected at most sim.telemetry_hz = 50.0 .*, found 500",
    ),
    # values that pass as numbers but would leave the aircraft unprotected or the run endless
    case(
        "speed-limit-above-what-the-rta-believes",
        put("vehicle.limits.speed_mps", [90, 1500]),
        "vehicle.limits.speed_mps[1]",
        "expected a value <= 1000.0, found 1500$",
    ),
    case("tiny-lambda", put("rta.lambda", 1e-200), "rta.lambda", ">= 0.0001, found 1e-200$"),
    case("tiny-gamma", put("rta.gamma", 1e-300), "rta.gamma", ">= 0.3, found 1e-300$"),
    case("tiny-molnar-mu", put("rta.molnar_mu", 1e-300), "rta.molnar_mu", ">= 1e-08"),
    # scales and look-aheads that switched protection off (an audit of 2026-12-25)
    case("huge-lambda", put("rta.lambda", 1e6), "rta.lambda", "<= 0.1, found 1000000.0$"),
    case("huge-molnar-mu", put("rta.molnar_mu", 1e6), "rta.molnar_mu", "<= 1.0"),
    case(
        "short-molnar-lookahead",
        put("rta.molnar_lookahead_s", 1.0),
        "rta.molnar_lookahead_s",
        ">= 5.0, found 1.0$",
    ),
    case(
        "long-altitude-lookahead",
        put("rta.altitude_lookahead_s", 120.0),
        "rta.altitude_lookahead_s",
        "<= 15.0, found 120.0$",
    ),
    case("tiny-dt", put("sim.dt_s", 1e-300), "sim.dt_s", ">= 0.0001, found 1e-300$"),
    case("tiny-horizon", put("rta.horizon_s", 1e-300), "rta.horizon_s", ">= 5.0"),
    # an object entered the QP too late to avoid: every filter hit a head-on intruder
    case("short-horizon", put("rta.horizon_s", 2.0), "rta.horizon_s", ">= 5.0, found 2.0$"),
    # the QP relaxed rows it could keep and let a head-on intruder through
    case(
        "soft-rows",
        put("rta.slack_weight", 1.0e-3),
        "rta.slack_weight",
        "at least 10000 times the largest of rta.weights",
    ),
    case(
        "soft-rows-for-the-weights",
        put("rta.weights", [1.0, 1.0e6, 1.0e6]),
        "rta.slack_weight",
        r"\(1e\+10\).*found 1e\+06$",
    ),
    case("endless-stale-age", put("rta.stale_after_s", 1e300), "rta.stale_after_s", "<= 10.0"),
    case("endless-track", put("rta.track_timeout_s", 1e300), "rta.track_timeout_s", "<= 600.0"),
    case("tiny-weight", put("rta.weights", [1e-300, 1, 1]), "rta.weights[0]", ">= 1e-06"),
    case("huge-weight", put("rta.weights", [1e300, 1, 1]), "rta.weights[0]", "<= 1000000.0"),
    case("huge-yaw", put("vehicle.initial.yaw_deg", 1e300), "vehicle.initial.yaw_deg", "<= 360"),
    case(
        "huge-roll-rate",
        put("vehicle.limits.roll_rate_dps", [-1e300, 1e300]),
        "vehicle.limits.roll_rate_dps[0]",
        ">= -3600.0",
    ),
    case(
        "huge-ceiling",
        put("vehicle.limits.altitude_m", [100, 1e300]),
        "vehicle.limits.altitude_m[1]",
        "<= 1000000.0",
    ),
    case(
        "lockstep-wait-shorter-than-any-answer",
        put("sim.lockstep_timeout_s", 1e-9),
        "sim.lockstep_timeout_s",
        ">= 0.01",
    ),
    case(
        "offboard-timeout-shorter-than-a-setpoint-period",
        put("sim.offboard_timeout_s", 0.001),
        "sim.offboard_timeout_s",
        r"expected at least the setpoint period .* = 0.02 s .*, found 0.001$",
    ),
    case(
        "duration-not-whole-steps",
        put("sim.duration_s", 1.005),
        "sim.duration_s",
        r"expected a whole number of physics steps of sim.dt_s = 0.01 s .*, found 1.005 s$",
    ),
    case(
        "huge-origin-altitude-with-traffic",
        put("origin.alt_m", 1e300),
        "origin.alt_m",
        "expected a value < 20000.0",
    ),
    case(
        "negative-vehicle-radius",
        put("vehicle.radius_m", -1),
        "vehicle.radius_m",
        "expected a value >= 0, found -1$",
    ),
    case(
        "negative-sphere-radius",
        put("obstacles[0].radius_m", -1),
        "obstacles[0].radius_m",
        "expected a value > 0, found -1$",
    ),
    case(
        "zero-cylinder-radius",
        put("obstacles[1].radius_m", 0),
        "obstacles[1].radius_m",
        "expected a value > 0, found 0$",
    ),
    case(
        "negative-traffic-radius",
        put("traffic[0].radius_m", -60),
        "traffic[0].radius_m",
        "expected a value > 0",
    ),
    case("negative-margin", put("rta.margin_m", -1), "rta.margin_m", "expected a value >= 0"),
    case(
        "negative-traffic-radius-assumed",
        put("rta.traffic_radius_m", -1),
        "rta.traffic_radius_m",
        ">= 0",
    ),
    case("zero-dt", put("sim.dt_s", 0), "sim.dt_s", "expected a value >= 0.0001, found 0$"),
    case(
        "negative-dt",
        put("sim.dt_s", -0.01),
        "sim.dt_s",
        "expected a value >= 0.0001, found -0.01$",
    ),
    case("dt-above-one-second", put("sim.dt_s", 2), "sim.dt_s", "expected a value <= 1.0, found 2"),
    case("zero-duration", put("sim.duration_s", 0), "sim.duration_s", "> 0"),
    case("zero-adsb-rate", put("sim.adsb_hz", 0), "sim.adsb_hz", "> 0"),
    case("zero-gamma", put("rta.gamma", 0), "rta.gamma", ">= 0.3, found 0$"),
    case("negative-horizon", put("rta.horizon_s", -5), "rta.horizon_s", ">= 5.0"),
    case("zero-max-tracks", put("rta.max_tracks", 0), "rta.max_tracks", ">= 1, found 0$"),
    case("too-many-barriers", put("rta.max_barriers", 2000), "rta.max_barriers", "<= 1024"),
    *[
        case(
            f"min-above-max-{name}",
            put(f"vehicle.limits.{name}", [hi, lo]),
            f"vehicle.limits.{name}",
            rf"expected \[min, max\] with min < max, found \[{float(hi)}, {float(lo)}\]$",
        )
        for name, lo, hi in (
            ("accel_mps2", -10, 10),
            ("roll_rate_dps", -90, 90),
            ("pitch_rate_dps", -30, 30),
            ("speed_mps", 90, 250),
            ("altitude_m", 100, 6000),
        )
    ],
    case(
        "min-equal-max",
        put("vehicle.limits.speed_mps", [170, 170]),
        "vehicle.limits.speed_mps",
        r"min < max, found \[170.0, 170.0\]",
    ),
    case(
        "accel-range-without-zero",
        put("vehicle.limits.accel_mps2", [1, 2]),
        "vehicle.limits.accel_mps2",
        r"expected a range that contains 0, found \[1.0, 2.0\]$",
    ),
    case(
        "roll-rate-range-without-zero",
        put("vehicle.limits.roll_rate_dps", [-90, -10]),
        "vehicle.limits.roll_rate_dps",
        "contains 0",
    ),
    case("latitude-200", put("origin.lat_deg", 200), "origin.lat_deg", "<= 90, found 200$"),
    case("latitude-minus-91", put("origin.lat_deg", -91), "origin.lat_deg", ">= -90, found -91$"),
    case("longitude-181", put("origin.lon_deg", 181), "origin.lon_deg", "<= 180, found 181$"),
    case(
        "no-waypoints",
        put("mission.waypoints_ned_m", []),
        "mission.waypoints_ned_m",
        "expected at least 2 items, found 0$",
    ),
    case(
        "one-waypoint",
        put("mission.waypoints_ned_m", [[0, 0, -1000]]),
        "mission.waypoints_ned_m",
        "expected at least 2 items, found 1$",
    ),
    case(
        "repeated-first-waypoint",
        put("mission.waypoints_ned_m", [[0, 0, -1000], [0, 0, -1000], [0, 12000, -1000]]),
        "mission.waypoints_ned_m[1]",
        r"distinct from the one before, found \[0.0, 0.0, -1000.0\] twice$",
    ),
    case(
        "repeated-last-waypoint",
        put("mission.waypoints_ned_m", [[0, 0, -1000], [0, 6000, -1000], [0, 6000, -1000]]),
        "mission.waypoints_ned_m[2]",
        "distinct from the one before",
    ),
    case(
        "duplicate-icao",
        repeat_item("traffic", 0),
        "traffic[1].icao",
        r"duplicate ICAO address 0xA1B2C3 \(also traffic\[0\]\)$",
    ),
    case(
        "icao-above-24-bits",
        put("traffic[0].icao", 0x1000000),
        "traffic[0].icao",
        "<= 16777215, found 16777216$",
    ),
    case("negative-icao", put("traffic[0].icao", -1), "traffic[0].icao", ">= 0, found -1$"),
    case("trim-0", put("vehicle.thrust.trim", 0), "vehicle.thrust.trim", "> 0, found 0$"),
    case("trim-1", put("vehicle.thrust.trim", 1), "vehicle.thrust.trim", "< 1, found 1$"),
    case(
        "positive-accel-at-zero-thrust",
        put("vehicle.thrust.accel_at_zero_mps2", 5),
        "vehicle.thrust.accel_at_zero_mps2",
        "expected a value < 0, found 5$",
    ),
    case(
        "zero-accel-at-zero-thrust",
        put("vehicle.thrust.accel_at_zero_mps2", 0),
        "vehicle.thrust.accel_at_zero_mps2",
        "< 0",
    ),
    case(
        "negative-accel-at-full-thrust",
        put("vehicle.thrust.accel_at_full_mps2", -5),
        "vehicle.thrust.accel_at_full_mps2",
        "expected a value > 0, found -5$",
    ),
    case(
        "bank-95-deg",
        put("vehicle.limits.bank_deg", 95),
        "vehicle.limits.bank_deg",
        "expected a value < 90, found 95$",
    ),
    case("bank-0-deg", put("vehicle.limits.bank_deg", 0), "vehicle.limits.bank_deg", "> 0"),
    case(
        "pitch-limit-90-deg",
        put("vehicle.limits.pitch_deg", 90),
        "vehicle.limits.pitch_deg",
        "< 90",
    ),
    case(
        "initial-roll-95-deg",
        put("vehicle.initial.roll_deg", 95),
        "vehicle.initial.roll_deg",
        "expected a value < 90, found 95$",
    ),
    case(
        "initial-roll-beyond-bank-limit",
        put("vehicle.initial.roll_deg", 70),
        "vehicle.initial.roll_deg",
        r"expected \|roll\| <= vehicle\.limits\.bank_deg = 60\.0, found 70\.0$",
    ),
    case(
        "initial-pitch-beyond-pitch-limit",
        put("vehicle.initial.pitch_deg", -40),
        "vehicle.initial.pitch_deg",
        r"expected \|pitch\| <= vehicle\.limits\.pitch_deg = 30\.0, found -40\.0$",
    ),
    *[
        case(
            f"{key}-{value}",
            put(f"mavlink.{key}", value),
            f"mavlink.{key}",
            f"expected a value {bound}, found {value}$",
        )
        for key in ("rta_component_id", "autopilot_component_id", "system_id")
        for value, bound in ((0, ">= 1"), (256, "<= 255"))
    ],
    case(
        "rta-and-autopilot-component-ids-equal",
        put("mavlink.rta_component_id", 1),
        "mavlink.rta_component_id",
        "different from mavlink.autopilot_component_id, found 1 for both$",
    ),
    case(
        "telemetry-period-not-whole-steps",
        put("sim.telemetry_hz", 30),
        "sim.telemetry_hz",
        r"whole number of sim\.dt_s = 0\.01 s, found 30\.0 Hz$",
    ),
    case(
        "telemetry-faster-than-physics",
        put("sim.telemetry_hz", 200),
        "sim.telemetry_hz",
        "found 200.0 Hz$",
    ),
    case(
        "initial-speed-above-limit",
        put("vehicle.initial.speed_mps", 300),
        "vehicle.initial.speed_mps",
        r"expected a speed within vehicle\.limits\.speed_mps \[90\.0, 250\.0\], found 300\.0$",
    ),
    case(
        "initial-speed-below-limit",
        put("vehicle.initial.speed_mps", 50),
        "vehicle.initial.speed_mps",
        "found 50.0$",
    ),
    case(
        "zero-initial-speed",
        put("vehicle.initial.speed_mps", 0),
        "vehicle.initial.speed_mps",
        "expected a value > 0",
    ),
    case(
        "mission-speed-below-limit",
        put("mission.speed_mps", 80),
        "mission.speed_mps",
        r"within vehicle\.limits\.speed_mps \[90\.0, 250\.0\], found 80\.0$",
    ),
    case(
        "initial-altitude-below-floor",
        put("vehicle.initial.position_ned_m", [0, 0, -50]),
        "vehicle.initial.position_ned_m",
        r"altitude \(-d\) within vehicle\.limits\.altitude_m \[100\.0, 6000\.0\], found 50\.0$",
    ),
    case(
        "initial-altitude-above-ceiling",
        put("vehicle.initial.position_ned_m", [0, 0, -7000]),
        "vehicle.initial.position_ned_m",
        "found 7000.0$",
    ),
    case(
        "unknown-filter",
        put("rta.filter", "c4bf"),
        "rta.filter",
        "expected 'none', 'c3bf', .* or 'molnar'; found 'c4bf'$",
    ),
    case("filter-in-capitals", put("rta.filter", "C3BF"), "rta.filter", "found 'C3BF'$"),
    case(
        "unknown-obstacle-kind",
        put("obstacles[1].kind", "cone"),
        "obstacles[1].kind",
        "expected one of 'sphere', 'cylinder', found 'cone'$",
    ),
    case(
        "missing-obstacle-kind",
        drop("obstacles[0].kind"),
        "obstacles[0].kind",
        "required key is missing",
    ),
    case(
        "own-start-beyond-the-mission-frame",
        put("vehicle.initial.position_ned_m", [9e6, 0, -1000]),
        "vehicle.initial.position_ned_m[0]",
        r"expected a value <= 1000000.0, found 9000000.0$",
    ),
    case(
        "waypoint-higher-than-the-rta-believes",
        put("mission.waypoints_ned_m", [[0, 0, -1000], [0, 5000, -80000]]),
        "mission.waypoints_ned_m[1][2]",
        r"expected a value >= -70000.0, found -80000$",
    ),
    case(
        "waypoint-overflowing-a-float",
        put("mission.waypoints_ned_m", [[0, 0, -1000], [1e300, 0, -1000]]),
        "mission.waypoints_ned_m[1][0]",
        r"expected a value <= 1000000.0, found 1e\+300$",
    ),
    case(
        "traffic-out-where-the-earth-curves-away",
        put("traffic[0].position_ned_m", [9e5, 0, -1000]),
        "traffic[0].position_ned_m",
        r"expected an altitude within \[-1000, 50000\] m .*, found 654\d\d m at t = 0",
    ),
    case(
        "stale-after-below-the-setpoint-period",
        put("rta.stale_after_s", 0.01),
        "rta.stale_after_s",
        r"expected at least the setpoint period 1 / sim.telemetry_hz = 0.02 s .*, found 0.01$",
    ),
    case(
        "tracks-expiring-between-reports",
        put("rta.track_timeout_s", 0.3),
        "rta.track_timeout_s",
        r"expected more than the simulated ADS-B period \(0.5 s, from sim.adsb_hz\).*found 0.3$",
    ),
    case(
        "a-flight-longer-than-a-day",
        put("sim.duration_s", 1e300),
        "sim.duration_s",
        r"expected a value <= 86400.0, found 1e\+300$",
    ),
    case(
        "accelerations-the-thrust-cannot-give",
        put("vehicle.limits.accel_mps2", [-20, 20]),
        "vehicle.limits.accel_mps2",
        r"expected a range within what the thrust map can give, \[-10, 10\] .*found \[-20, 20\]$",
    ),
    case(
        "traffic-velocity-overflowing-a-float",
        put("traffic[0].velocity_ned_mps", [0, 0, 1e300]),
        "traffic[0].velocity_ned_mps",
        "found 0 and 1e.300$",
    ),
    case(
        "a-gain-that-overflows",
        put("rta.gamma", 1e300),
        "rta.gamma",
        r"expected a value <= 1000.0, found 1e\+300$",
    ),
]

NON_FINITE = [
    case(
        "nan-dt",
        replace_text("dt_s: 0.01", "dt_s: .nan"),
        "sim.dt_s",
        "expected a finite number; found nan$",
    ),
    case(
        "inf-gamma",
        replace_text("gamma: 1.0", "gamma: .inf"),
        "rta.gamma",
        "expected a finite number; found inf$",
    ),
    case(
        "inf-ceiling",
        replace_text("altitude_m: [100, 6000]", "altitude_m: [100, .inf]"),
        "vehicle.limits.altitude_m[1]",
        "finite number; found inf$",
    ),
    case(
        "nan-latitude",
        replace_text("lat_deg: 13.0213", "lat_deg: .NaN"),
        "origin.lat_deg",
        "finite number; found nan$",
    ),
    case(
        "minus-inf-velocity",
        replace_text("velocity_ned_mps: [0, -100, 0]", "velocity_ned_mps: [0, -.inf, 0]"),
        "traffic[0].velocity_ned_mps[1]",
        "finite number; found -inf$",
    ),
    case(
        "nan-trim",
        replace_text("trim: 0.5", "trim: .nan"),
        "vehicle.thrust.trim",
        "finite number",
    ),
    case(
        "inf-waypoint",
        replace_text("[0, 12000, -1000]]", "[0, .inf, -1000]]"),
        "mission.waypoints_ned_m[1][1]",
        "finite number",
    ),
    case(
        "inf-cylinder-top",
        replace_text("top_m: 400", "top_m: .inf"),
        "obstacles[1].top_m",
        "finite number",
    ),
]

MISSING_KEYS = [
    *[
        case(f"missing-{section}", drop(section), section, "required key is missing$")
        for section in ("origin", "vehicle", "mission")
    ],
    *[
        case(f"missing-{key}", drop(key), key, "required key is missing$")
        for key in (
            "vehicle.initial",
            "vehicle.initial.speed_mps",
            "vehicle.initial.position_ned_m",
            "origin.alt_m",
            "mission.waypoints_ned_m",
            "traffic[0].icao",
            "traffic[0].position_ned_m",
            "obstacles[0].radius_m",
            "obstacles[1].top_m",
        )
    ],
]

BAD_FILES = UNKNOWN_KEYS + WRONG_TYPES + IMPOSSIBLE_VALUES + NON_FINITE + MISSING_KEYS


@pytest.mark.parametrize(("mutation", "key", "detail"), BAD_FILES)
def test_a_bad_mission_file_is_rejected_naming_the_file_and_key(tmp_path, mutation, key, detail):
    path = tmp_path / "bad-mission.yaml"
    path.write_text(mutation(REFERENCE_TEXT), encoding="utf-8")
    # The file heads the message; one of the indented lines starts with exactly this key.
    pattern = (
        rf"(?m)\A{re.escape(str(path))}: invalid mission file:\n"
        rf"(?:  .*\n)*?  {re.escape(key)}: .*{detail}"
    )
    with pytest.raises(ConfigError, match=pattern):
        load_mission(path)


def test_the_bad_file_table_is_large_and_its_ids_are_unique():
    ids = [param.id for param in BAD_FILES]
    assert len(ids) >= 50
    assert len(set(ids)) == len(ids)


def test_every_problem_of_a_file_is_listed(tmp_path):
    path = tmp_path / "three-problems.yaml"
    document = yaml.safe_load(REFERENCE_TEXT)
    document["sim"]["dt_s"] = 0
    document["vehicle"]["limits"]["speed_mp"] = document["vehicle"]["limits"].pop("speed_mps")
    document["rta"]["filter"] = "c4bf"
    path.write_text(yaml.safe_dump(document), encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    lines = str(info.value).splitlines()
    assert lines[0] == f"{path}: invalid mission file:"
    assert sorted(line.split(":")[0].strip() for line in lines[1:]) == [
        "rta.filter",
        "sim.dt_s",
        "vehicle.limits.speed_mp",
    ]


@pytest.mark.parametrize(
    ("text", "found"),
    [
        pytest.param("- sim\n- vehicle\n", "list", id="list"),
        pytest.param("42\n", "int", id="number"),
        pytest.param("just some text\n", "str", id="text"),
        pytest.param("", "an empty document", id="empty-file"),
        pytest.param("# only a comment\n", "an empty document", id="comment-only"),
    ],
)
def test_a_top_level_document_that_is_not_a_mapping_is_rejected(tmp_path, text, found):
    path = tmp_path / "not-a-mapping.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(
        ConfigError,
        match=rf"\A{re.escape(str(path))}: expected a mapping of sections at the top level, "
        rf"found {found}$",
    ):
        load_mission(path)


def test_parse_mission_names_its_source():
    with pytest.raises(ConfigError, match=r"\Aseed\.yaml: expected a mapping .*, found list$"):
        parse_mission([1, 2], source="seed.yaml")
    with pytest.raises(ConfigError, match=r"\A<mission>: invalid mission file:\n  origin: "):
        parse_mission({"name": "x"})


# --------------------------------------------------------------------------------------
# YAML-level problems


def _line_of(text: str, fragment: str) -> int:
    """1-based number of the one line of ``text`` that contains ``fragment``."""
    numbers = [i for i, line in enumerate(text.splitlines(), start=1) if fragment in line]
    assert len(numbers) == 1
    return numbers[0]


@pytest.mark.parametrize(
    ("old", "new"),
    [
        pytest.param("  lockstep: true\n", "  lockstep: true: false\n", id="mapping-in-a-value"),
        pytest.param("  radius_m: 10\n", "\tradius_m: 10\n", id="tab-indent"),
        pytest.param("  dt_s: 0.01 ", "  dt_s: @0.01 ", id="reserved-character"),
        pytest.param("  dt_s: 0.01 ", "  dt_s: *step ", id="undefined-alias"),
    ],
)
def test_invalid_yaml_is_reported_with_the_file_and_line(tmp_path, old, new):
    text = REFERENCE_TEXT.replace(old, new, 1)
    assert text != REFERENCE_TEXT
    line = _line_of(text, new.strip())
    path = tmp_path / "broken.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(
        ConfigError, match=rf"(?s)\A{re.escape(str(path))}: not valid YAML: .*\bline {line}\b"
    ):
        load_mission(path)


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        pytest.param("  dt_s: 0.01 ", "  dt_s: 0.01\n  dt_s: 0.02 ", "dt_s", id="in-a-section"),
        pytest.param("mavlink:\n", "rta:\n  gamma: 2.0\nmavlink:\n", "rta", id="section-twice"),
        pytest.param(
            "{lat_deg: 13.0213, ",
            "{lat_deg: 13.0213, lat_deg: 14.0, ",
            "lat_deg",
            id="flow-mapping",
        ),
        pytest.param(
            "    callsign: TRF001\n",
            "    callsign: TRF001\n    callsign: TRF002\n",
            "callsign",
            id="in-a-list-item",
        ),
    ],
)
def test_a_duplicate_key_is_rejected(tmp_path, old, new, key):
    assert REFERENCE_TEXT.count(old) == 1
    text = REFERENCE_TEXT.replace(old, new)
    # The duplicate is the second line that starts with the key (or the flow mapping's line).
    lines = [i for i, t in enumerate(text.splitlines(), 1) if re.match(rf"\s*{key}:", t)]
    line = lines[1] if len(lines) > 1 else _line_of(text, "lat_deg: 14.0")
    path = tmp_path / "duplicate.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(
        ConfigError,
        match=rf"\A{re.escape(str(path))}: not valid YAML: duplicate key '{key}' \(line {line}\)",
    ):
        load_mission(path)


def test_a_list_as_a_key_is_rejected_as_yaml(tmp_path):
    path = tmp_path / "list-key.yaml"
    path.write_text(REFERENCE_TEXT.replace("  lockstep: true\n", "  [1, 2]: true\n"), "utf-8")
    with pytest.raises(
        ConfigError, match=rf"(?s)\A{re.escape(str(path))}: not valid YAML: .*unhashable key"
    ):
        load_mission(path)


def test_a_missing_file_is_reported(tmp_path):
    path = tmp_path / "nowhere.yaml"
    with pytest.raises(
        ConfigError,
        match=rf"\A{re.escape(str(path))}: cannot read the mission file: No such file",
    ):
        load_mission(path)


def test_an_empty_file_name_is_reported_as_such():
    """``Path("")`` is ".": the message named the working folder, not the empty option."""
    with pytest.raises(ConfigError, match=r"\Athe mission file name is empty$"):
        load_mission("")


def test_a_directory_is_reported(tmp_path):
    with pytest.raises(
        ConfigError, match=rf"\A{re.escape(str(tmp_path))}: cannot read the mission file: "
    ):
        load_mission(tmp_path)


def test_an_endless_device_as_the_file_is_refused_without_reading_it_all():
    with pytest.raises(ConfigError, match=r"\A/dev/zero: not a mission file: larger than 16 MiB$"):
        load_mission("/dev/zero")


def test_a_value_that_nests_millions_of_aliases_is_shown_cut_short(tmp_path):
    # each level lists the one below 9 times: 9**8 (43 million) numbers once expanded
    levels = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    levels += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 8)]
    text = REFERENCE_TEXT.replace("speed_mps: 170", "speed_mps: *a7", 1)
    assert text != REFERENCE_TEXT
    path = tmp_path / "aliases.yaml"
    path.write_text("x-anchors:\n" + "".join(f"  {line}\n" for line in levels) + text)
    with pytest.raises(ConfigError) as error:
        load_mission(path)
    message = str(error.value)
    assert "vehicle.initial.speed_mps: expected a valid number; found [[[...], [...]," in message
    assert len(message) < 1000


def test_a_file_that_is_not_utf8_is_reported(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(REFERENCE_TEXT.replace("TRF001", "TRF\xe9").encode("latin-1"))
    with pytest.raises(
        ConfigError,
        match=rf"\A{re.escape(str(path))}: cannot read the mission file: not UTF-8 text",
    ):
        load_mission(path)


# --------------------------------------------------------------------------------------
# How numbers may be written

NUMBER_SPELLINGS = [
    # PyYAML (YAML 1.1) reads an exponent without a decimal point as a string.
    ("slack_weight: 1.0e+6", "slack_weight: 1e6", lambda m: m.rta.slack_weight, 1.0e6),
    ("dt_s: 0.01", "dt_s: 1e-2", lambda m: m.sim.dt_s, 0.01),
    ("lambda: 1.0e-4", "lambda: 1E-4", lambda m: m.rta.lambda_, 1.0e-4),
    ("gamma: 1.0", "gamma: +2e0", lambda m: m.rta.gamma, 2.0),
    ("gamma: 1.0", "gamma: '2.5'", lambda m: m.rta.gamma, 2.5),
    ("duration_s: 50.0", "duration_s: 5e1", lambda m: m.sim.duration_s, 50.0),
    ("telemetry_hz: 50", "telemetry_hz: 5e1", lambda m: m.sim.telemetry_hz, 50.0),
    (
        "accel_at_zero_mps2: -10",
        "accel_at_zero_mps2: -1e1",
        lambda m: m.vehicle.thrust.accel_at_zero_mps2,
        -10.0,
    ),
    (
        "altitude_m: [100, 6000]",
        "altitude_m: [1e2, 6e3]",
        lambda m: m.vehicle.limits.altitude_m,
        (100.0, 6000.0),
    ),
    ("weights: [1, 1, 1]", "weights: [1e0, 2e0, 3e0]", lambda m: m.rta.weights, (1.0, 2.0, 3.0)),
    (
        "[0, 12000, -1000]]",
        "[0, 1.2e4, -1e3]]",
        lambda m: m.mission.waypoints_ned_m[1],
        (0.0, 12000.0, -1000.0),
    ),
]


@pytest.mark.parametrize(
    ("old", "new", "read", "expected"),
    NUMBER_SPELLINGS,
    ids=[
        new.split(":")[0].strip("[]").strip() + "=" + new.split()[-1]
        for _, new, _, _ in NUMBER_SPELLINGS
    ],
)
def test_numbers_with_an_exponent_are_read_as_floats(tmp_path, old, new, read, expected):
    path = tmp_path / "numbers.yaml"
    path.write_text(replace_text(old, new)(REFERENCE_TEXT), encoding="utf-8")
    value = read(load_mission(path))
    assert value == pytest.approx(expected)
    values = value if isinstance(value, tuple) else (value,)
    assert all(type(v) is float for v in values)


@pytest.mark.parametrize(
    ("old", "new", "read", "expected"),
    [
        pytest.param(
            "icao: 0xA1B2C3", "icao: 0xA1B2C3", lambda m: m.traffic[0].icao, 0xA1B2C3, id="hex"
        ),
        pytest.param(
            "icao: 0xA1B2C3",
            "icao: '0xA1B2C3'",
            lambda m: m.traffic[0].icao,
            0xA1B2C3,
            id="quoted-hex",
        ),
        pytest.param(
            "icao: 0xA1B2C3",
            "icao: 0xa1b2c3",
            lambda m: m.traffic[0].icao,
            0xA1B2C3,
            id="lowercase-hex",
        ),
        pytest.param(
            "icao: 0xA1B2C3", "icao: 10597059", lambda m: m.traffic[0].icao, 0xA1B2C3, id="decimal"
        ),
        pytest.param(
            "rta_component_id: 191",
            "rta_component_id: '0xBF'",
            lambda m: m.mavlink.rta_component_id,
            191,
            id="quoted-hex-component-id",
        ),
        pytest.param(
            "system_id: 1",
            "system_id: '1e0'",
            lambda m: m.mavlink.system_id,
            1,
            id="exponent-integer",
        ),
    ],
)
def test_integers_may_be_written_in_hex_or_as_text(tmp_path, old, new, read, expected):
    path = tmp_path / "integers.yaml"
    path.write_text(replace_text(old, new)(REFERENCE_TEXT), encoding="utf-8")
    value = read(load_mission(path))
    assert value == expected
    assert type(value) is int


@pytest.mark.parametrize(
    ("old", "new", "key", "found"),
    [
        pytest.param(
            "slack_weight: 1.0e+6", "slack_weight: 1e6x", "rta.slack_weight", "'1e6x'", id="1e6x"
        ),
        pytest.param("gamma: 1.0", "gamma: one", "rta.gamma", "'one'", id="word"),
        pytest.param("dt_s: 0.01", "dt_s: '0,01'", "sim.dt_s", "'0,01'", id="decimal-comma"),
        pytest.param("dt_s: 0.01", "dt_s: 1e-2s", "sim.dt_s", "'1e-2s'", id="unit-suffix"),
        pytest.param("dt_s: 0.01", "dt_s: nan", "sim.dt_s", "'nan'", id="bare-nan"),
        pytest.param("gamma: 1.0", "gamma: ''", "rta.gamma", "''", id="empty-text"),
        pytest.param(
            "icao: 0xA1B2C3", "icao: A1B2C3", "traffic[0].icao", "'A1B2C3'", id="hex-without-0x"
        ),
        pytest.param(
            "system_id: 1", "system_id: '1.5'", "mavlink.system_id", "'1.5'", id="fractional-text"
        ),
    ],
)
def test_non_numeric_text_is_rejected(tmp_path, old, new, key, found):
    path = tmp_path / "text.yaml"
    path.write_text(replace_text(old, new)(REFERENCE_TEXT), encoding="utf-8")
    kind = "an integer" if key in ("traffic[0].icao", "mavlink.system_id") else "a number"
    with pytest.raises(
        ConfigError,
        match=rf"(?m)\A{re.escape(str(path))}: .*\n  {re.escape(key)}: "
        rf"expected {kind}, found the text {re.escape(found)}$",
    ):
        load_mission(path)


# --------------------------------------------------------------------------------------
# Mission.with_filter (the --filter option)


def test_the_filter_names_are_those_of_the_schema():
    assert typing.get_args(RTA.model_fields["filter"].annotation) == FILTER_NAMES


@pytest.mark.parametrize("name", FILTER_NAMES)
def test_with_filter_accepts_every_filter_name(name):
    mission = load_mission(REFERENCE)
    changed = mission.with_filter(name)
    assert changed.rta.filter == name
    assert mission.rta.filter == "c3bf"  # the original is left alone
    assert changed.rta.model_copy(update={"filter": "c3bf"}) == mission.rta
    assert changed.vehicle == mission.vehicle
    assert changed.source == mission.source


@pytest.mark.parametrize("name", ["c4bf", "C3BF", "", "c3bf "])
def test_with_filter_rejects_an_unknown_name(name):
    mission = load_mission(REFERENCE)
    with pytest.raises(
        ConfigError,
        match=rf"unknown filter {re.escape(repr(name))}; expected one of none, c3bf, c3bf-backstep",
    ):
        mission.with_filter(name)


@pytest.mark.parametrize(
    ("section", "key"), [(None, "source"), ("rta", "lambda_")], ids=["source", "lambda_"]
)
def test_internal_names_are_not_keys_of_the_file(section, key, tmp_path):
    data = yaml.safe_load(REFERENCE.read_text())
    (data if section is None else data[section])[key] = 1.0
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=rf"unknown key '{key}'"):
        load_mission(path)


# --------------------------------------------------------------------------------------
# Every key of the schema, generated: an unknown key in every section, a wrong type
# for every key, each bound of every bounded key crossed, every required key left out.
# The hand-written tables above check the wording case by case; these make sure that
# no key (one added later included) goes without a case. Lists of sections take their
# cases on the reference's items (obstacles[0] is the sphere, obstacles[1] the cylinder).

_OBSTACLE_ITEM = {"sphere": "obstacles[0]", "cylinder": "obstacles[1]"}


def _unwrap(annotation: typing.Any) -> typing.Any:
    while typing.get_origin(annotation) is typing.Annotated:
        annotation = typing.get_args(annotation)[0]
    return annotation


def _item_constraints(annotation: typing.Any) -> list:
    """Bounds carried inside an ``Annotated`` item type (``Positive`` and the like)."""
    found = []
    while typing.get_origin(annotation) is typing.Annotated:
        annotation, *metadata = typing.get_args(annotation)
        for meta in metadata:
            found.extend(getattr(meta, "metadata", None) or [meta])
    return found


def _is_model(annotation: typing.Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _schema_fields() -> list[tuple[str, typing.Any]]:
    """(key path on the reference document, pydantic field) of every key of the schema."""
    fields = []

    def walk(model: type, prefix: str) -> None:
        for name, info in model.model_fields.items():
            path = f"{prefix}.{info.alias or name}" if prefix else info.alias or name
            fields.append((path, info))
            annotation = _unwrap(info.annotation)
            if _is_model(annotation):
                walk(annotation, path)
            elif typing.get_origin(annotation) is list:
                item = _unwrap(typing.get_args(annotation)[0])
                if _is_model(item):
                    walk(item, f"{path}[0]")
                elif typing.get_origin(item) in (typing.Union, types.UnionType):
                    for member in typing.get_args(item):
                        member = _unwrap(member)
                        tag = typing.get_args(member.model_fields["kind"].annotation)[0]
                        walk(member, _OBSTACLE_ITEM[tag])

    walk(Mission, "")
    return fields


def _sections() -> list[str]:
    """Key paths of every mapping in the file ("" for the top level)."""
    out = [""]
    for path, info in _schema_fields():
        annotation = _unwrap(info.annotation)
        if _is_model(annotation):
            out.append(path)
        elif typing.get_origin(annotation) is list and path in ("traffic", "obstacles"):
            out += [f"{path}[0]"] + (["obstacles[1]"] if path == "obstacles" else [])
    return out


def _reference_value(path: str, info) -> typing.Any:
    node: typing.Any = yaml.safe_load(REFERENCE_TEXT)
    for key in _keys(path):
        try:
            node = node[key]
        except (KeyError, IndexError):
            return info.get_default(call_default_factory=True)
    return node


def _wrong_type(path: str, info) -> list:
    annotation = _unwrap(info.annotation)
    origin = typing.get_origin(annotation)
    if _is_model(annotation):
        value, detail = 5, "expected a mapping of keys"
    elif annotation is bool:
        value, detail = "sometimes", "expected true or false"
    elif annotation in (int, int | None):
        value, detail = "fast", "expected an integer, found the text 'fast'"
    elif annotation is float:
        value, detail = "fast", "expected a number, found the text 'fast'"
    elif origin is typing.Literal:
        value, detail = 5, "expected"
    elif origin is tuple:
        value, detail = 5, rf"expected a list of {len(typing.get_args(annotation))} values"
    elif origin is list:
        value, detail = 5, "expected a list"
    else:  # text, or text or null
        assert str in (annotation, *typing.get_args(annotation)), (path, annotation)
        value, detail = [1, 2], "valid string"
    return [case(f"gen-type-{path}", put(path, value), path, detail)]


def _crossing(bound) -> tuple[typing.Any, str]:
    """A value just past one bound, and the words the message uses for it."""
    for attr, word, past in (("gt", ">", 0), ("ge", ">=", -1), ("lt", "<", 0), ("le", "<=", 1)):
        limit = getattr(bound, attr, None)
        if limit is not None:
            return limit + past, f"expected a value {word} {re.escape(str(limit))}"
    raise AssertionError(f"not a numeric bound: {bound!r}")


def _out_of_range(path: str, info) -> list:
    cases = []
    annotation = _unwrap(info.annotation)
    reference = _reference_value(path, info)
    for meta in info.metadata:
        kind = type(meta).__name__
        if kind in ("Gt", "Ge", "Lt", "Le"):
            value, detail = _crossing(meta)
            cases.append(case(f"gen-range-{path}-{kind.lower()}", put(path, value), path, detail))
        elif kind == "MinLen":
            text = reference if reference is not None else "x" * meta.min_length
            short = text[: meta.min_length - 1]
            detail = "expected (text of )?at least"
            cases.append(case(f"gen-range-{path}-minlen", put(path, short), path, detail))
        elif kind == "MaxLen":
            long = "A" * (meta.max_length + 1)
            cases.append(case(f"gen-range-{path}-maxlen", put(path, long), path, "at most"))
        elif getattr(meta, "pattern", None):
            cases.append(case(f"gen-range-{path}-pattern", put(path, "A-B"), path, "matching"))
        elif kind == "AfterValidator":  # an interval: [min, max] with min < max
            swapped = list(reversed(reference))
            cases.append(case(f"gen-range-{path}-order", put(path, swapped), path, "min < max"))
    if typing.get_origin(annotation) is tuple:
        for i, item in enumerate(typing.get_args(annotation)):
            for bound in _item_constraints(item):
                if type(bound).__name__ in ("Gt", "Ge", "Lt", "Le"):
                    value, detail = _crossing(bound)
                    crossed = list(reference)
                    crossed[i] = value
                    item_path = f"{path}[{i}]"
                    name = f"gen-range-{item_path}-{type(bound).__name__.lower()}"
                    cases.append(case(name, put(path, crossed), item_path, detail))
    return cases


def _missing(path: str, info) -> list:
    if not info.is_required() or path == "name":  # the name defaults to the file's
        return []
    return [case(f"gen-missing-{path}", drop(path), path, "required key is missing")]


GENERATED = [
    *[
        case(f"gen-unknown-{s or 'top'}", add_key(s, "no_such_key", 1) if s else put("x", 1),
             f"{s}.no_such_key" if s else "x", r"unknown key '(no_such_key|x)'")
        for s in _sections()
    ],
    *[c for path, info in _schema_fields() for c in _wrong_type(path, info)],
    *[c for path, info in _schema_fields() for c in _out_of_range(path, info)],
    *[c for path, info in _schema_fields() for c in _missing(path, info)],
]  # fmt: skip


@pytest.mark.parametrize(("mutation", "key", "detail"), GENERATED)
def test_every_key_of_the_schema_is_checked(tmp_path, mutation, key, detail):
    test_a_bad_mission_file_is_rejected_naming_the_file_and_key(tmp_path, mutation, key, detail)


def test_the_generated_table_reaches_every_key_and_bound():
    ids = {param.id for param in GENERATED}
    assert len(ids) == len(GENERATED)
    for path, info in _schema_fields():
        assert f"gen-type-{path}" in ids, path
        bounds = [m for m in info.metadata if type(m).__name__ in ("Gt", "Ge", "Lt", "Le")]
        for bound in bounds:
            assert f"gen-range-{path}-{type(bound).__name__.lower()}" in ids, (path, bound)
        if info.is_required() and path != "name":
            assert f"gen-missing-{path}" in ids, path
    for section in _sections():
        assert f"gen-unknown-{section or 'top'}" in ids
    # every section of DESIGN.md section 7 is reached
    assert {"origin", "sim", "vehicle", "mission", "traffic[0]", "obstacles[0]", "obstacles[1]",
            "rta", "mavlink"} <= set(_sections())  # fmt: skip


def test_yaml_merge_keys_share_fields_and_may_be_overridden(tmp_path):
    """``<<: *anchor`` is YAML; a key the merge brings may be set again, not one written twice."""
    text = REFERENCE_TEXT.replace(
        "  - icao: 0xA1B2C3\n",
        "  - &intruder\n    icao: 0xA1B2C3\n",
        1,
    )
    text = text.replace(
        "\nobstacles:",
        "\n  - {<<: *intruder, icao: 0xA1B2C4, callsign: TRF002}\nobstacles:",
        1,
    )
    path = tmp_path / "merged.yaml"
    path.write_text(text, encoding="utf-8")
    first, second = load_mission(path).traffic
    assert (second.icao, second.callsign) == (0xA1B2C4, "TRF002")
    assert second.position_ned_m == first.position_ned_m
    assert second.velocity_ned_mps == first.velocity_ned_mps


def test_a_path_that_leaves_the_envelope_is_a_mission_for_the_filter(tmp_path):
    """Waypoints above the ceiling or below the floor are accepted: holding the envelope
    against a bad plan is what the RTA is for, and a test scenario may ask for it."""
    document = yaml.safe_load(REFERENCE_TEXT)
    document["mission"]["waypoints_ned_m"] = [[0, 0, -1000], [0, 6000, -20], [0, 12000, -7000]]
    path = tmp_path / "through-the-floor.yaml"
    path.write_text(yaml.safe_dump(document), encoding="utf-8")
    assert load_mission(path).mission.waypoints_ned_m[1] == (0.0, 6000.0, -20.0)


# --------------------------------------------------------------------------------------
# Advisories: valid files that may not mean what they say


def _with(mission: Mission, **sections) -> Mission:
    return mission.model_copy(update=sections)


def test_the_shipped_configs_and_the_reference_have_no_advisories():
    for path in [REFERENCE, *CONFIGS]:
        assert advisories(load_mission(path)) == [], path.name


def test_traffic_larger_than_the_rta_assumes_is_named():
    mission = load_mission(REPO / "configs" / "uav-oncoming-25.yaml")
    small = _with(mission, rta=mission.rta.model_copy(update={"traffic_radius_m": 0.0}))
    (note,) = advisories(small)
    radius = mission.traffic[0].radius_m
    assert note.startswith(f"traffic[0] (ICAO {mission.traffic[0].icao:06X}) has radius_m")
    assert f"keeps {radius:g} m less than rta.margin_m from this one" in note


@pytest.mark.parametrize(
    ("offset_ned_m", "inside"),
    [([0.0, 0.0, 0.0], True), ([0.0, 0.0, -1.0], True), ([0.0, 0.0, -60.0], False)],
    ids=["at-the-top", "over-the-top-by-less-than-its-own-radius", "well-above-it"],
)
def test_a_start_inside_a_tower_is_named(offset_ned_m, inside):
    mission = load_mission(REPO / "configs" / "uav-tower-25.yaml")
    index, tower = next((i, o) for i, o in enumerate(mission.obstacles) if o.kind == "cylinder")
    start = [tower.center_ne_m[0], tower.center_ne_m[1], -tower.top_m]
    start = [a + b for a, b in zip(start, offset_ned_m, strict=True)]
    initial = mission.vehicle.initial.model_copy(update={"position_ned_m": tuple(start)})
    vehicle = mission.vehicle.model_copy(update={"initial": initial})
    notes = advisories(_with(mission, vehicle=vehicle))
    expected = f"the aircraft starts inside obstacles[{index}]: the flight begins in a collision"
    assert (expected in notes) is inside, notes


def test_a_cylinders_surface_distance_inside_above_and_beside_it():
    tower = CylinderObstacle(kind="cylinder", center_ne_m=(0.0, 0.0), radius_m=10.0, top_m=100.0)
    assert tower.surface_distance_m([0.0, 0.0, -50.0]) == -10.0  # nearer the side
    assert tower.surface_distance_m([0.0, 5.0, -98.0]) == -2.0  # nearer the top
    assert tower.surface_distance_m([0.0, 20.0, -50.0]) == 10.0  # beside it
    assert tower.surface_distance_m([0.0, 0.0, -130.0]) == 30.0  # over the top's disc
    assert tower.surface_distance_m([0.0, 13.0, -104.0]) == 5.0  # over the rim: 3-4-5
    sphere = SphereObstacle(kind="sphere", center_ned_m=(0.0, 0.0, -100.0), radius_m=10.0)
    assert sphere.surface_distance_m([0.0, 0.0, -100.0]) == -10.0
    assert sphere.surface_distance_m([3.0, 4.0, -100.0]) == -5.0
