"""Fly every scenario under every filter and write the results table (``docs/results.md``).

Each run goes through the documented command line (DESIGN.md section 9)::

    python -m rta sim --config configs/NAME.yaml --filter FILTER --result OUT.json

and the result files (section 8) are collected into one Markdown document: a table per
scenario and filter, the seed paper's claims about the C3BF against the Molnar et al.
CBF checked scenario by scenario, and short notes on the tower and multi-intruder
scenarios. Every number and verdict in the document is computed here from the results.

Runs go in parallel, ``--jobs`` at a time (default 2, one per core). The pool's workers
are threads that each wait on one ``rta sim`` child process: the simulations run in
separate processes, and the waiting needs no process of its own.

Usage::

    python scripts/results_table.py [--configs DIR] [--output PATH] [--jobs N]
"""

import argparse
import datetime
import json
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
FILTERS = ("none", "c3bf", "c3bf-backstep", "c3bf-backstep-nominal", "molnar")
BASELINE = "molnar"
CHALLENGERS = ("c3bf", "c3bf-backstep")
SEED_ONCOMING = "seed-oncoming-170"
SEED_FIGURE_DEVIATION_M = {"c3bf": 150.0, "molnar": 550.0}
TOWER = "uav-tower-25"
MULTI = "uav-multi-25"
RUN_TIMEOUT_S = 600.0
MARGIN_TOL_M = 0.05
_REL_TOL = 1e-6
_ABS_TOL = 1e-9

Result = dict
ResultIndex = dict[tuple[str, str], Result]


def _number(value: float | None, digits: int) -> str:
    """A number with ``digits`` decimals, or an em dash for a missing value."""
    return "—" if value is None else f"{value:.{digits}f}"


def _collision(value: bool | None) -> str:
    return "—" if value is None else ("**yes**" if value else "no")


# (header, result key, formatter) of the results table.
COLUMNS: tuple[tuple[str, str, Callable[[object], str]], ...] = (
    ("collision", "collision", _collision),
    ("min separation (m)", "min_separation_m", lambda v: _number(v, 1)),
    ("min clearance (m)", "min_clearance_m", lambda v: _number(v, 1)),
    ("max path dev. (m)", "max_path_deviation_m", lambda v: _number(v, 1)),
    ("RMS path dev. (m)", "rms_path_deviation_m", lambda v: _number(v, 1)),
    ("control effort", "control_effort", lambda v: _number(v, 3)),
    ("first intervention (s)", "first_intervention_s", lambda v: _number(v, 2)),
    ("intervention (s)", "intervention_s", lambda v: _number(v, 2)),
    ("infeasible steps", "infeasible_steps", lambda v: "—" if v is None else str(v)),
)


# ---------------------------------------------------------------------------- running


def run_scenario(config: Path, filter_name: str, out_dir: Path) -> Result:
    """Fly one scenario with one filter through ``rta sim``; returns its result document.

    A run that fails is returned as ``{"scenario", "filter", "error"}`` so that the
    table shows it instead of silently leaving it out.
    """
    out = out_dir / f"{config.stem}--{filter_name}.json"
    command = [sys.executable, "-m", "rta", "sim", "--config", str(config)]
    command += ["--filter", filter_name, "--result", str(out)]
    try:
        done = subprocess.run(
            command, capture_output=True, text=True, timeout=RUN_TIMEOUT_S, check=False
        )
    except subprocess.TimeoutExpired:
        return _failed(config, filter_name, f"timed out after {RUN_TIMEOUT_S:.0f} s")
    if done.returncode != 0 or not out.exists():
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return _failed(config, filter_name, f"exit code {done.returncode}: {last}")
    return json.loads(out.read_text(encoding="utf-8"))


def _failed(config: Path, filter_name: str, error: str) -> Result:
    return {"scenario": config.stem, "filter": filter_name, "error": error}


def run_all(configs: Sequence[Path], filters: Sequence[str], jobs: int) -> list[Result]:
    """Every scenario under every filter, ``jobs`` runs at a time, in (config, filter) order."""
    with tempfile.TemporaryDirectory(prefix="results-table-") as tmp:
        pairs = [(config, name) for config in configs for name in filters]
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(run_scenario, c, f, Path(tmp)) for c, f in pairs]
            return [future.result() for future in futures]


# ---------------------------------------------------------------------------- the table


def index_results(results: Iterable[Result]) -> ResultIndex:
    """Results keyed by ``(scenario, filter)``."""
    return {(r["scenario"], r["filter"]): r for r in results}


def scenarios_of(results: Iterable[Result]) -> list[str]:
    """Scenario names in the order they first appear."""
    return list(dict.fromkeys(r["scenario"] for r in results))


def render_table(index: ResultIndex, scenarios: Sequence[str], filters: Sequence[str]) -> str:
    """The Markdown table: one row per scenario and filter."""
    headers = ["scenario", "filter", *(c[0] for c in COLUMNS)]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for scenario in scenarios:
        for i, name in enumerate(filters):
            result = index.get((scenario, name))
            label = f"`{scenario}`" if i == 0 else ""
            if result is None:
                cells = ["not run"] + [""] * (len(COLUMNS) - 1)
            elif "error" in result:
                cells = [f"run failed: {result['error']}"] + [""] * (len(COLUMNS) - 1)
            else:
                cells = [fmt(result.get(key)) for _, key, fmt in COLUMNS]
            lines.append("| " + " | ".join([label, f"`{name}`", *cells]) + " |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- the claims


@dataclass(frozen=True)
class Verdict:
    """One of the seed's claims, in one scenario, for one C3BF variant against Molnar.

    Attributes
    ----------
    scenario, challenger, claim : str
        Where, which C3BF filter, and ``"earlier"``, ``"deviation"`` or ``"effort"``.
    evidence : str
        The numbers compared, challenger first.
    outcome : str
        ``"holds"``, ``"does not hold"``, ``"tie"``, ``"mixed"`` (deviation: max and
        RMS disagree) or ``"n/a"`` (a number is missing).
    """

    scenario: str
    challenger: str
    claim: str
    evidence: str
    outcome: str


def lower_verdict(challenger: float | None, baseline: float | None) -> str:
    """``holds`` when the challenger's value is lower than the baseline's."""
    if challenger is None or baseline is None:
        return "n/a"
    if abs(challenger - baseline) <= _ABS_TOL + _REL_TOL * max(abs(challenger), abs(baseline)):
        return "tie"
    return "holds" if challenger < baseline else "does not hold"


def earlier_verdict(challenger: float | None, baseline: float | None) -> str:
    """``holds`` when the challenger first intervenes earlier; ``None`` means never."""
    if challenger is None and baseline is None:
        return "n/a"
    if challenger is None:
        return "does not hold"
    if baseline is None:
        return "holds"
    return lower_verdict(challenger, baseline)


def deviation_verdict(max_verdict: str, rms_verdict: str) -> str:
    """Combine the max and RMS deviation verdicts into one."""
    if max_verdict == rms_verdict:
        return max_verdict
    if "n/a" in (max_verdict, rms_verdict):
        return "n/a"
    if "tie" in (max_verdict, rms_verdict):
        return max_verdict if rms_verdict == "tie" else rms_verdict
    return "mixed"


def _time(value: float | None) -> str:
    return "never" if value is None else f"{value:.2f} s"


def claim_verdicts(a: Result, b: Result, scenario: str, challenger: str) -> list[Verdict]:
    """The three claims for result ``a`` (a C3BF filter) against ``b`` (Molnar)."""
    first_a, first_b = a.get("first_intervention_s"), b.get("first_intervention_s")
    max_a, max_b = a.get("max_path_deviation_m"), b.get("max_path_deviation_m")
    rms_a, rms_b = a.get("rms_path_deviation_m"), b.get("rms_path_deviation_m")
    effort_a, effort_b = a.get("control_effort"), b.get("control_effort")
    return [
        Verdict(
            scenario,
            challenger,
            "earlier",
            f"{_time(first_a)} vs {_time(first_b)}",
            earlier_verdict(first_a, first_b),
        ),
        Verdict(
            scenario,
            challenger,
            "deviation",
            f"{_number(max_a, 1)} / {_number(rms_a, 1)} m vs {_number(max_b, 1)} / "
            f"{_number(rms_b, 1)} m",
            deviation_verdict(lower_verdict(max_a, max_b), lower_verdict(rms_a, rms_b)),
        ),
        Verdict(
            scenario,
            challenger,
            "effort",
            f"{_number(effort_a, 3)} vs {_number(effort_b, 3)}",
            lower_verdict(effort_a, effort_b),
        ),
    ]


def all_verdicts(index: ResultIndex, scenarios: Sequence[str]) -> list[Verdict]:
    """Every claim, scenario and challenger for which both results exist."""
    verdicts = []
    for challenger in CHALLENGERS:
        for scenario in scenarios:
            a, b = index.get((scenario, challenger)), index.get((scenario, BASELINE))
            if a is None or b is None or "error" in a or "error" in b:
                continue
            verdicts += claim_verdicts(a, b, scenario, challenger)
    return verdicts


def _safety_note(index: ResultIndex, scenario: str, challenger: str) -> str:
    """Which of the two compared filters collided (the claims are moot for a collision)."""
    collided = [name for name in (challenger, BASELINE) if index[(scenario, name)].get("collision")]
    return ", ".join(f"`{name}` collides" for name in collided)


def render_claims(index: ResultIndex, verdicts: Sequence[Verdict]) -> str:
    """Per challenger: a table of the three claims per scenario, then a count."""
    claims = (
        ("earlier", "acts earlier (first intervention)"),
        ("deviation", "deviates less (max / RMS path deviation)"),
        ("effort", "needs less effort (control effort)"),
    )
    parts = []
    for challenger in CHALLENGERS:
        mine = [v for v in verdicts if v.challenger == challenger]
        if not mine:
            continue
        rows = {}
        for v in mine:
            rows.setdefault(v.scenario, {})[v.claim] = v
        parts.append(f"### `{challenger}` vs `{BASELINE}`\n")
        header = ["scenario", *(title for _, title in claims), "safety"]
        parts.append("| " + " | ".join(header) + " |")
        parts.append("|" + "---|" * len(header))
        for scenario, row in rows.items():
            cells = [f"{row[c].evidence}: **{row[c].outcome}**" for c, _ in claims]
            note = _safety_note(index, scenario, challenger) or "neither collides"
            parts.append("| " + " | ".join([f"`{scenario}`", *cells, note]) + " |")
        parts.append("")
        for claim, title in claims:
            parts.append(f"- {title}: " + _count(v for v in mine if v.claim == claim))
        parts.append("- " + _first_setpoint_note(index, list(rows), challenger))
        parts.append("")
    return "\n".join(parts)


def _first_setpoint_note(index: ResultIndex, scenarios: Sequence[str], challenger: str) -> str:
    """How often each filter already intervenes at t = 0, where "earlier" says little."""
    counts = []
    for name in (challenger, BASELINE):
        at_start = [s for s in scenarios if index[(s, name)].get("first_intervention_s") == 0.0]
        counts.append(f"`{name}` in {len(at_start)}")
    return (
        f"intervening at the first setpoint (t = 0): {counts[0]} of {len(scenarios)} "
        f"scenarios, {counts[1]}. Where a filter acts from the very first setpoint, "
        '"earlier" only measures how long the other one waits.'
    )


def _count(verdicts: Iterable[Verdict]) -> str:
    """``holds in k of n scenarios; does not hold in: ...``."""
    verdicts = list(verdicts)
    holds = [v.scenario for v in verdicts if v.outcome == "holds"]
    text = f"holds in {len(holds)} of {len(verdicts)} scenarios"
    for outcome in ("does not hold", "mixed", "tie", "n/a"):
        where = [f"`{v.scenario}`" for v in verdicts if v.outcome == outcome]
        if where:
            text += f"; {outcome} in {', '.join(where)}"
    return text + "."


# ---------------------------------------------------------------------------- notes


def render_seed_deviation(index: ResultIndex, scenarios: Sequence[str]) -> str:
    """Our max path deviation next to the seed figure's climb (about 150 m and 550 m)."""
    seed = [s for s in scenarios if s.startswith("seed-")]
    if not seed:
        return "No seed scenario was run."
    names = ("c3bf", "c3bf-backstep", BASELINE)
    lines = [
        "The seed's figure shows the Molnar-style filter climbing about "
        f"{SEED_FIGURE_DEVIATION_M['molnar']:.0f} m and the C3BF about "
        f"{SEED_FIGURE_DEVIATION_M['c3bf']:.0f} m (ratio "
        f"{SEED_FIGURE_DEVIATION_M['molnar'] / SEED_FIGURE_DEVIATION_M['c3bf']:.1f}). "
        "Our max path deviation (m; the result file does not say whether it is a climb, a "
        "descent or a turn):",
        "",
        "| scenario | " + " | ".join(f"`{n}`" for n in names) + " | molnar / c3bf |",
        "|" + "---|" * (len(names) + 2),
    ]
    for scenario in seed:
        values = [_value(index, scenario, n, "max_path_deviation_m") for n in names]
        ratio = "—"
        if values[0] and values[2] is not None:
            ratio = f"{values[2] / values[0]:.1f}"
        cells = [_number(v, 1) for v in values]
        lines.append(f"| `{scenario}` | " + " | ".join(cells) + f" | {ratio} |")
    oncoming = [_value(index, SEED_ONCOMING, n, "max_path_deviation_m") for n in names]
    if None not in oncoming:
        lines += [
            "",
            f"On `{SEED_ONCOMING}` (the oncoming case) the C3BF deviates at most "
            f"{oncoming[0]:.1f} m (`c3bf`) and {oncoming[1]:.1f} m (`c3bf-backstep`), "
            f"the Molnar CBF {oncoming[2]:.1f} m, against about 150 m and 550 m in the seed.",
        ]
    return "\n".join(lines)


def _value(index: ResultIndex, scenario: str, name: str, key: str) -> float | None:
    result = index.get((scenario, name))
    return None if result is None or "error" in result else result.get(key)


def _or_inf(value: float | None) -> float:
    """A result file's ``null`` distance is an infinite one."""
    return float("inf") if value is None else value


def describe_run(result: Result, margin_m: float | None = None) -> str:
    """One clause of facts about a run: collision, clearance, deviation, infeasibility.

    With the scenario's ``rta.margin_m``, a clearance below it is called out: the
    aircraft entered the filter's collision radius without touching the object.
    """
    if "error" in result:
        return f"`{result['filter']}` failed to run ({result['error']})"
    per_object = result.get("per_object") or {}
    closest = min(
        per_object, key=lambda name: _or_inf(per_object[name]["min_clearance_m"]), default=None
    )
    collision = "collides" if result.get("collision") else "does not collide"
    clearance = result.get("min_clearance_m")
    inside = (
        margin_m is not None
        and clearance is not None
        and not result.get("collision")
        and clearance < margin_m - MARGIN_TOL_M
    )
    return (
        f"`{result['filter']}` {collision} (min clearance {_number(clearance, 1)} m"
        + (f", inside the {margin_m:.1f} m margin" if inside else "")
        + (f", closest to `{closest}`" if closest and len(per_object) > 1 else "")
        + f", max deviation {_number(result.get('max_path_deviation_m'), 1)} m, "
        f"{result.get('infeasible_steps')} infeasible steps)"
    )


def render_scenario_note(
    index: ResultIndex, scenario: str, filters: Sequence[str], margin_m: float | None = None
) -> str:
    """A paragraph of facts about one scenario under every filter."""
    runs = [index[(scenario, name)] for name in filters if (scenario, name) in index]
    if not runs:
        return f"`{scenario}` was not run."
    return f"In `{scenario}`: " + "; ".join(describe_run(r, margin_m) for r in runs) + "."


def render_tower(index: ResultIndex, filters: Sequence[str], margin_m: float | None = None) -> str:
    """The tower: whether the naive C3BF, which cannot roll, fails where backstepping passes."""
    text = render_scenario_note(index, TOWER, filters, margin_m)
    naive, backstep = index.get((TOWER, "c3bf")), index.get((TOWER, "c3bf-backstep"))
    if not naive or not backstep or "error" in naive or "error" in backstep:
        return text
    if naive.get("collision") and not backstep.get("collision"):
        text += (
            " This is the expected split: the naive C3BF's `L_g h` has no roll-rate entry, so "
            "it cannot turn away from a tower taller than the ceiling; it can only change speed "
            "and pitch, which does not help against a vertical cylinder. The backstepped C3BF "
            "steers the yaw rate and passes it."
        )
    elif not naive.get("collision"):
        text += " The naive C3BF, although it cannot roll, does not collide here."
    else:
        text += " Both the naive and the backstepped C3BF collide with the tower."
    seed_variant = index.get((TOWER, "c3bf-backstep-nominal"))
    if seed_variant and "error" not in seed_variant and seed_variant.get("collision"):
        text += (
            " The seed's backstepping (`c3bf-backstep-nominal`, R* = the nominal R_d) collides "
            "as well: steering R toward the nominal yaw rate gives it no reason to turn."
        )
    return text


def render_multi(index: ResultIndex, filters: Sequence[str], margin_m: float | None = None) -> str:
    """Four intruders at once: which filters avoid all of them, and which keep the margin."""
    text = render_scenario_note(index, MULTI, filters, margin_m)
    runs = {n: index[(MULTI, n)] for n in filters if n != "none" and (MULTI, n) in index}
    safe = [n for n, r in runs.items() if "error" not in r and not r.get("collision")]
    text += f" {len(safe)} of {len(runs)} filters avoid all four intruders" + (
        f" ({', '.join(f'`{n}`' for n in safe)})" if safe else ""
    )
    if margin_m is not None and safe:
        kept = [n for n in safe if runs[n]["min_clearance_m"] >= margin_m - MARGIN_TOL_M]
        text += f"; {len(kept)} of them keep the {margin_m:.1f} m margin" + (
            f" ({', '.join(f'`{n}`' for n in kept)})" if kept else ""
        )
    return text + "."


# ---------------------------------------------------------------------------- the document


def render_document(
    results: Sequence[Result],
    filters: Sequence[str],
    command: str,
    date: str,
    revision: str,
    margins_m: dict[str, float] | None = None,
) -> str:
    """The whole Markdown document; ``margins_m`` maps scenarios to their ``rta.margin_m``."""
    margins_m = margins_m or {}
    index = index_results(results)
    scenarios = scenarios_of(results)
    verdicts = all_verdicts(index, scenarios)
    return "\n".join(
        [
            "# Results: every scenario under every filter",
            "",
            f"Generated by `{command}` on {date} ({revision}). Each run is "
            "`python -m rta sim --config configs/SCENARIO.yaml --filter FILTER --result "
            "OUT.json`; the numbers are the result files' (DESIGN.md section 8), produced by "
            "the in-process simulation (the mock autopilot's ground truth). Do not edit by "
            "hand: run the script again.",
            "",
            "Control effort is the integral of |u - u_des|^2 dt; first intervention is the "
            "first setpoint at which u differs from u_des; intervention is the total time "
            "it does.",
            "",
            "## Table",
            "",
            render_table(index, scenarios, filters),
            "",
            "## Do the seed paper's claims hold here?",
            "",
            'The seed paper claims that "the C3BF acts earlier, deviates less and needs less '
            'effort than the Molnar CBF". Each cell reads "C3BF value vs Molnar value: '
            'verdict"; deviation cells show max / RMS path deviation, and "mixed" means max '
            "and RMS disagree. A claim that holds for a filter that collides is no win.",
            "",
            render_claims(index, verdicts),
            "### The seed figure's climb",
            "",
            render_seed_deviation(index, scenarios),
            "",
            "## The tower and the four intruders",
            "",
            render_tower(index, filters, margins_m.get(TOWER)),
            "",
            render_multi(index, filters, margins_m.get(MULTI)),
            "",
        ]
    )


def read_margins(configs: Iterable[Path]) -> dict[str, float]:
    """``rta.margin_m`` of every scenario, by mission name (the result's ``scenario``)."""
    from fixedwing.mission import load_mission

    margins = {}
    for config in configs:
        mission = load_mission(config)
        margins[mission.name] = mission.rta.margin_m
    return margins


def git_revision() -> str:
    """``commit abc1234`` (plus a note when the tree has changes), or ``unknown revision``."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
        )
        status = subprocess.run(
            ["git", "status", "--porcelain"], cwd=REPO, capture_output=True, text=True
        )
    except OSError:
        return "unknown revision"
    if head.returncode != 0:
        return "unknown revision"
    dirty = " with uncommitted changes" if status.stdout.strip() else ""
    return f"commit {head.stdout.strip()}{dirty}"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=Path, default=REPO / "configs", help="scenario folder")
    parser.add_argument(
        "--output", type=Path, default=REPO / "docs" / "results.md", help="Markdown file"
    )
    parser.add_argument("--jobs", type=int, default=2, help="simulations at a time")
    parser.add_argument(
        "--filter", action="append", choices=FILTERS, help="only these filters (repeatable)"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the table; returns 0, or 1 when some run failed (its row says why)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    configs = sorted(args.configs.glob("*.yaml"))
    if not configs:
        print(f"no *.yaml scenario in {args.configs}", file=sys.stderr)
        return 2
    filters = tuple(args.filter) if args.filter else FILTERS
    results = run_all(configs, filters, max(1, args.jobs))
    command = shlex.join(["python", "scripts/results_table.py", *argv])
    document = render_document(
        results,
        filters,
        command,
        datetime.date.today().isoformat(),
        git_revision(),
        read_margins(configs),
    )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(document, encoding="utf-8")
    failed = [r for r in results if "error" in r]
    for r in failed:
        print(f"{r['scenario']} / {r['filter']}: {r['error']}", file=sys.stderr)
    print(f"{len(results) - len(failed)} of {len(results)} runs; wrote {args.output}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
