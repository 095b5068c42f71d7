"""The command line of ``scripts/bench.py``: sections, budgets, outputs, comparison.

Each section's numbers go into one JSON document, ``{"sections": {name: {"meta":
..., "data": ...}}}``. A run of some sections replaces those and keeps the others
from the existing file (``--fresh`` starts empty), and the Markdown report is
rendered from the whole document, each section saying when and at which commit it
was measured. ``--quick`` runs every section with tiny budgets and, unless an
output is named, writes to a temporary directory so that smoke runs never replace
the real numbers.
"""

import argparse
import json
import logging
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from bench.machine import REPO, busy_processes, machine_info

__all__ = ["SECTIONS", "BUDGETS", "main", "run_sections"]

SECTIONS = ("filter", "solvers", "latency", "ingest", "sim", "scaling", "profile")

#: Sample counts and durations per section: (full, quick).
BUDGETS = {
    "filter": {"samples": (3000, 120), "warmup": (200, 20), "component_samples": (2000, 80)},
    "solvers": {"samples": (1500, 60), "warmup": (50, 5)},
    "latency": {"duration_s": (15.0, 2.0), "warmup_s": (1.5, 1.0)},
    "ingest": {"duration_s": (5.0, 1.5), "warmup_s": (1.5, 1.0)},
    "sim": {"duration_s": (60.0, 10.0), "repeats": (3, 1), "loopback_repeats": (2, 1)},
    "scaling": {"samples": (800, 30), "warmup": (50, 5)},
    "profile": {"seconds": (4.0, 1.5)},
}


def budget(section: str, quick: bool) -> dict:
    """The budget of one section."""
    return {k: v[1 if quick else 0] for k, v in BUDGETS[section].items()}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="scripts/bench.py",
        description="Benchmarks of issue 4; writes docs/benchmarks.{md,json} and "
        "docs/bench_scaling.png and prints a summary.",
    )
    p.add_argument(
        "sections",
        nargs="*",
        metavar="SECTION",
        help=f"what to measure: {', '.join(SECTIONS)} or all",
    )
    p.add_argument(
        "--render-only",
        action="store_true",
        help="measure nothing: rebuild the report from the JSON (e.g. after a harness update)",
    )
    p.add_argument("--quick", action="store_true", help="smoke run: tiny budgets, under a minute")
    p.add_argument("--output", type=Path, help="Markdown report (default docs/benchmarks.md)")
    p.add_argument("--json", type=Path, help="raw numbers (default docs/benchmarks.json)")
    p.add_argument("--plot", type=Path, help="scaling plot (default docs/bench_scaling.png)")
    p.add_argument(
        "--compare", type=Path, help="a previous benchmarks.json: print and add before/after"
    )
    p.add_argument("--fresh", action="store_true", help="do not keep sections of the old JSON")
    p.add_argument(
        "--profile-dir", type=Path, help="where profiles go (default: a temporary directory)"
    )
    p.add_argument(
        "--skip-solver",
        action="append",
        default=[],
        metavar="NAME",
        help="leave an optional solver out (quadprog, osqp, clarabel, qpsolvers_piqp, cvxpy)",
    )
    return p


def _outputs(args: argparse.Namespace) -> tuple[Path, Path, Path]:
    if args.quick and not (args.output or args.json or args.plot):
        base = Path(tempfile.gettempdir()) / "rta-bench-quick"
    else:
        base = REPO / "docs"
    return (
        args.output or base / "benchmarks.md",
        args.json or base / "benchmarks.json",
        args.plot or base / "bench_scaling.png",
    )


def run_sections(
    sections: Sequence[str],
    quick: bool,
    plot_path: Path | None = None,
    profile_dir: Path | None = None,
    skip_solvers: Sequence[str] = (),
    progress=print,
) -> dict:
    """Measure ``sections``; returns ``{name: {"meta": ..., "data": ...}}``."""
    from bench import daemon, filter_step, pipeline, scaling, simspeed, solvers
    from bench.profile_runs import run_profiles

    out = {}
    for name in sections:
        b = budget(name, quick)
        started = time.monotonic()
        progress(f"[bench] {name} ({'quick' if quick else 'full'}) ...")
        if name == "filter":
            cases = filter_step.QUICK_CASES if quick else filter_step.DEFAULT_CASES
            data = filter_step.measure_steps(cases, b["samples"], b["warmup"])
            data["components"] = filter_step.measure_components(b["component_samples"], b["warmup"])
            data["pipeline"] = pipeline.measure_pipeline(b["component_samples"], b["warmup"])
        elif name == "solvers":
            data = solvers.measure_solvers(b["samples"], b["warmup"], frozenset(skip_solvers))
        elif name == "latency":
            conditions = daemon.QUICK_LATENCY_CONDITIONS if quick else daemon.LATENCY_CONDITIONS
            data = daemon.measure_latency(conditions, b["duration_s"], b["warmup_s"])
        elif name == "ingest":
            rates = daemon.QUICK_INGEST_RATES if quick else daemon.INGEST_RATES
            data = daemon.measure_ingestion(rates, b["duration_s"], b["warmup_s"])
        elif name == "sim":
            data = simspeed.measure_sim(b["duration_s"], b["repeats"], b["loopback_repeats"])
        elif name == "scaling":
            data = scaling.measure_scaling(
                scaling.QUICK_BARRIERS if quick else scaling.BARRIERS,
                scaling.QUICK_TABLE_SIZES if quick else scaling.TABLE_SIZES,
                b["samples"],
                b["warmup"],
            )
            if plot_path is not None:
                written = scaling.plot_scaling(data, plot_path)
                data["plot"] = None if written is None else str(written)
        elif name == "profile":
            directory = profile_dir or Path(tempfile.mkdtemp(prefix="rta-bench-profiles-"))
            data = run_profiles(directory, b["seconds"], quick)
        else:  # pragma: no cover - argparse restricts the names
            raise ValueError(name)
        info = machine_info()
        out[name] = {
            "meta": {
                "started_utc": info["started_utc"],
                "git_commit": info["git_commit"],
                "git_dirty": info["git_dirty"],
                "command": info["command"],
                "quick": quick,
                "seconds": round(time.monotonic() - started, 1),
                "load_average": info["load_average"],
            },
            "data": data,
        }
        progress(f"[bench] {name} done in {out[name]['meta']['seconds']} s")
    return out


def _hidden(argv: Sequence[str]) -> int | None:
    if not argv:
        return None
    if argv[0] == "_probe":
        from bench.probe import probe_main

        return probe_main(argv[1:])
    if argv[0] == "_echo":
        from bench.probe import echo_main

        return echo_main(argv[1:])
    if argv[0] == "_target":
        from bench.profile_runs import target_main

        return target_main(argv[1:])
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark command line; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    hidden = _hidden(argv)
    if hidden is not None:
        return hidden
    parser = _parser()
    args = parser.parse_args(argv)
    unknown = [s for s in args.sections if s not in (*SECTIONS, "all")]
    if unknown:
        parser.error(f"unknown section {unknown[0]!r}; choose from {', '.join(SECTIONS)} or all")
    if not args.sections and not args.render_only:
        parser.error("name at least one section (or all), or give --render-only")
    logging.basicConfig(level=logging.WARNING)
    from bench import report

    sections = list(SECTIONS) if "all" in args.sections else list(dict.fromkeys(args.sections))
    if args.render_only:
        sections = []
    md_path, json_path, plot_path = _outputs(args)
    document = {"schema": 1, "sections": {}}
    if json_path.exists() and not args.fresh:
        try:
            document = json.loads(json_path.read_text())
        except (OSError, json.JSONDecodeError):
            print(f"[bench] {json_path} unreadable: starting a fresh document", file=sys.stderr)
    if args.render_only:
        if not document.get("sections"):
            parser.error(f"--render-only needs an existing {json_path}")
    else:
        started = time.monotonic()
        busy_before = busy_processes()
        measured = run_sections(
            sections,
            args.quick,
            plot_path=plot_path,
            profile_dir=args.profile_dir,
            skip_solvers=args.skip_solver,
            progress=lambda text: print(text, file=sys.stderr, flush=True),
        )
        document.setdefault("sections", {}).update(measured)
        document["machine"] = machine_info()
        document["machine"]["wall_s"] = round(time.monotonic() - started, 1)
        document["machine"]["busy_processes"] = {"start": busy_before, "end": busy_processes()}
    document["headline"] = report.headline(document)
    previous = None
    if args.compare is not None:
        previous = json.loads(args.compare.read_text())
        document["compared_with"] = {
            "file": str(args.compare),
            "git_commit": previous.get("machine", {}).get("git_commit"),
        }
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(document, indent=1, sort_keys=False) + "\n")
    md_path.parent.mkdir(parents=True, exist_ok=True)
    md_path.write_text(report.render(document, plot_path, md_path, previous))
    print(report.summary(document, previous))
    print(f"[bench] wrote {md_path}, {json_path}" + (f", {plot_path}" if plot_path else ""))
    return 0
