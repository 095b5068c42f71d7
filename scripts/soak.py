"""Fly the soak flight of issue 5 and print (or write) its observations as JSON.

Usage::

    python scripts/soak.py                      # 30 simulated minutes, 500 tracks
    python scripts/soak.py --duration-s 300 --out soak.json

Both processes run on 127.0.0.1 in lockstep (see ``tests/support/soak.py``); the
folder with the mission file, the logs and the ``.tlog`` is kept with ``--keep``.
Exit code 0 when the soak held (no collision, no traceback, setpoints finite and
inside the limits, traffic table within its bound, RSS growth within the limits
below), 1 otherwise.
"""

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.support.soak import run_soak  # noqa: E402 - after the path is set

#: Growth after the warm-up that counts as a leak (kB).
DAEMON_GROWTH_LIMIT_KB = 20_000
AUTOPILOT_GROWTH_LIMIT_KB = 50_000


def verdict(report: dict) -> list[str]:
    """What failed, in words (empty when the soak held)."""
    failures = []
    if report["result"]["collision"]:
        failures.append("collision")
    if any(report["tracebacks"].values()):
        failures.append(f"tracebacks in the logs: {report['tracebacks']}")
    if report["setpoint_problems"]:
        failures.append(f"bad setpoints: {report['setpoint_problems'][:3]}")
    if report["daemon"]["tracks_peak"] > report["mission"]["max_tracks"]:
        failures.append(f"traffic table above its bound: {report['daemon']['tracks_peak']}")
    for name, limit in (
        ("daemon", DAEMON_GROWTH_LIMIT_KB),
        ("autopilot", AUTOPILOT_GROWTH_LIMIT_KB),
    ):
        growth = report["rss"][name]["growth_kb"]
        if growth is not None and growth > limit:
            failures.append(f"{name} RSS grew by {growth} kB after the warm-up (limit {limit})")
    return failures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=1800.0, help="simulated seconds")
    parser.add_argument("--tracks", type=int, default=500, help="ADS-B aircraft in all")
    parser.add_argument("--intruders", type=int, default=6, help="of which real intruders")
    parser.add_argument("--max-tracks", type=int, default=256, help="rta.max_tracks")
    parser.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period")
    parser.add_argument("--out", help="write the report JSON here")
    parser.add_argument("--keep", help="keep the run folder here (default: a temporary one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rta-soak-") as tmp:
        work = Path(args.keep) if args.keep else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        report = run_soak(
            work,
            duration_s=args.duration_s,
            tracks=args.tracks,
            intruders=args.intruders,
            max_tracks=args.max_tracks,
            sample_s=args.sample_s,
            progress=lambda line: print(line, file=sys.stderr, flush=True),
        )
    report["failures"] = verdict(report)
    text = json.dumps(report, indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n")
    summary = {k: v for k, v in report.items() if k != "samples"}
    print(json.dumps(summary, indent=2))
    return 1 if report["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
