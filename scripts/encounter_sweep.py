"""Fly seeded random encounters with every filter and count what each one hits.

Usage::

    python scripts/encounter_sweep.py --count 60 --jobs 2
    python scripts/encounter_sweep.py --count 20 --stress --require-safe c3bf-backstep,molnar

The encounters are those of :func:`tests.support.encounters.random_encounter` (1 to 4
intruders on collision courses with the small UAV, sometimes a sphere or an over-flyable
tower; ``--stress``: 4 intruders converging at once and always an obstacle). Each is
flown with ``rta sim``'s closed loop (:func:`rta.sim.closed_loop.simulate`) once per
filter. ``none`` is flown too: an encounter it does not collide in is not a threat and is
reported as such. One JSON line per run goes to ``--out``; the summary gives, per filter,
the collisions (with their seeds), the smallest clearance and the infeasible steps, and
``--write-missions DIR`` keeps every mission file so a failure can be re-run with
``python -m rta sim --config DIR/enc-SEED.yaml --filter NAME``.

Exit status: 1 if a filter named by ``--require-safe`` collided in a genuine encounter,
or if a run failed; 0 otherwise.
"""

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rta.loopback import write_mission  # noqa: E402 - after the path is set
from rta.sim.closed_loop import simulate  # noqa: E402
from tests.support.encounters import random_encounter  # noqa: E402

FILTERS = ("none", "c3bf", "c3bf-backstep", "molnar")
_KEPT = ("collision", "min_separation_m", "min_clearance_m", "infeasible_steps")


def fly(seed: int, stress: bool, filter_name: str) -> dict:
    """One run: the result's main figures, or the error it raised."""
    record = {"seed": seed, "stress": stress, "filter": filter_name}
    try:
        result = simulate(random_encounter(seed, stress).with_filter(filter_name)).result
    except Exception as exc:  # a sweep reports every failure instead of stopping at the first
        return {**record, "error": f"{type(exc).__name__}: {exc}"}
    record.update({key: result[key] for key in _KEPT})
    numbers = [v for v in result.values() if isinstance(v, float)]
    record["finite"] = all(math.isfinite(v) for v in numbers)
    return record


def summarize(records: list[dict], filters: list[str]) -> tuple[list[str], dict]:
    """Summary lines and, per filter, the seeds of collisions in genuine encounters."""
    threats = {r["seed"] for r in records if r["filter"] == "none" and r.get("collision")}
    checked = "none" in filters
    lines = []
    failures: dict[str, list[int]] = {}
    for name in filters:
        runs = [r for r in records if r["filter"] == name]
        errors = [r for r in runs if "error" in r]
        hit = sorted(r["seed"] for r in runs if r.get("collision"))
        genuine = [s for s in hit if s in threats or not checked]
        failures[name] = genuine if name != "none" else []
        clearances = [r["min_clearance_m"] for r in runs if "error" not in r]
        lines.append(
            f"{name:>14}: {len(hit)} of {len(runs)} collided"
            + (f" (seeds {', '.join(map(str, hit))})" if hit and name != "none" else "")
            + (f", smallest clearance {min(clearances):.1f} m" if clearances else "")
            + f", infeasible steps {sum(r.get('infeasible_steps', 0) for r in runs)}"
            + (f", {len(errors)} runs failed" if errors else "")
            + ("" if all(r.get("finite", True) for r in runs) else ", non-finite results")
        )
    if checked:
        tame = sorted({r["seed"] for r in records} - threats)
        lines.append(
            "not a threat without a filter: " + (", ".join(map(str, tame)) if tame else "none")
        )
    return lines, failures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20, help="encounters (default 20)")
    parser.add_argument("--first", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--stress", action="store_true", help="the stress variant")
    parser.add_argument(
        "--filters", default=",".join(FILTERS), help=f"comma-separated (default {FILTERS})"
    )
    parser.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--out", type=Path, help="one JSON line per run")
    parser.add_argument("--write-missions", type=Path, metavar="DIR", help="keep the missions")
    parser.add_argument(
        "--require-safe", default="", metavar="NAMES", help="exit 1 if one of these collides"
    )
    args = parser.parse_args(argv)
    filters = [f for f in args.filters.split(",") if f]
    unknown = sorted(set(filters) - set(FILTERS))
    if unknown or args.count < 1 or args.jobs < 1:
        parser.error(f"unknown filter {unknown}" if unknown else "--count and --jobs must be >= 1")
    seeds = range(args.first, args.first + args.count)
    if args.write_missions:
        args.write_missions.mkdir(parents=True, exist_ok=True)
        for seed in seeds:
            mission = random_encounter(seed, args.stress)
            write_mission(mission, args.write_missions / f"{mission.name}.yaml")
    jobs = [(seed, args.stress, name) for seed in seeds for name in filters]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        records = list(pool.map(fly, *zip(*jobs, strict=True)))
    if args.out:
        args.out.write_text("".join(json.dumps(r) + "\n" for r in records))
    lines, failures = summarize(records, filters)
    print("\n".join(lines))
    required = [f for f in args.require_safe.split(",") if f]
    failed = any(failures.get(name) for name in required) or any("error" in r for r in records)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
