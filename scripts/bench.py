"""Benchmarks of issue 4: filter step, daemon latency and ingestion, simulation speed, scaling.

Writes ``docs/benchmarks.md`` (tables, targets, profiles), ``docs/benchmarks.json`` (raw
numbers) and ``docs/bench_scaling.png``, and prints a compact summary. Every comparison is
measured side by side in the same run; no number here is asserted anywhere.

Usage::

    python scripts/bench.py all                  # everything, about 8 minutes
    python scripts/bench.py filter solvers       # some sections; the others are kept
    python scripts/bench.py all --quick          # smoke run, under a minute, to a temp dir
    python scripts/bench.py all --compare old.json   # before/after table of the headlines

Sections: filter, solvers, latency, ingest, sim, scaling, profile (``all`` = every one).
The implementation lives in ``scripts/bench/`` (one module per measurement).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
