"""``docs/benchmarks.md`` from the JSON document, the headline numbers, the stdout summary.

Everything in the report is computed from the document, so re-running the harness
regenerates it whole. :func:`headline` flattens the numbers worth comparing between
runs into ``name -> value``; with ``--compare`` the report and the summary show the
previous run's value and the ratio next to each.
"""

import math
import os
from pathlib import Path

from bench.analysis import findings, targets
from bench.solvers import SOLVER_NOTES

__all__ = ["headline", "noisy", "render", "summary", "table"]

_SECTION_TITLES = {
    "filter": "1. Filter step, in process",
    "solvers": "1b. The same QPs, other solvers",
    "latency": "2. Daemon latency over UDP loopback",
    "ingest": "3. Traffic ingestion",
    "sim": "4. Simulation speed",
    "scaling": "5. Scaling",
    "profile": "6. Profiles",
}


def _n(value, digits: int = 0) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if isinstance(value, float):
        return f"{value:,.{digits}f}"
    return f"{value:,}"


def _e(value) -> str:
    return "—" if value is None else f"{value:.1e}"


def table(headers: list[str], rows: list[list], right: set[int] | None = None) -> str:
    """A Markdown table (``|`` in cells escaped); columns in ``right`` are right-aligned.

    By default every column but the first is right-aligned.
    """
    right = set(range(1, len(headers))) if right is None else right
    align = ["---:" if i in right else ":---" for i in range(len(headers))]

    def cells(values) -> str:
        return "| " + " | ".join(str(v).replace("|", "\\|") for v in values) + " |"

    lines = [cells(headers), "| " + " | ".join(align) + " |"]
    lines += [cells(row) for row in rows]
    return "\n".join(lines)


def _data(doc: dict, name: str) -> dict | None:
    entry = doc.get("sections", {}).get(name)
    return None if entry is None else entry["data"]


def headline(doc: dict) -> dict[str, float]:
    """The numbers a before/after comparison needs, flat and with stable names."""
    out: dict[str, float] = {}
    f = _data(doc, "filter")
    if f:
        for key, case in f["cases"].items():
            out[f"filter {key} median_us"] = case["step"]["median_us"]
            out[f"filter {key} p99_us"] = case["step"]["p99_us"]
        for name in ("whole step (K1)", "AircraftKinematics.from_state", "envelope rows (all 8)"):
            if name in f["components"]["parts"]:
                out[f"part {name} median_us"] = f["components"]["parts"][name]["median_us"]
    s = _data(doc, "solvers")
    if s:
        for p, row in s["problems"].items():
            for solver in ("piqp", "quadprog", "cvxpy"):
                if solver in row:
                    out[f"solver {p} {solver} median_us"] = row[solver]["median_us"]
            if "cvxpy" in row:
                out[f"solver {p} cvxpy/piqp"] = row["cvxpy"]["ratio_to_piqp"]
    lat = _data(doc, "latency")
    if lat:
        for name, c in lat["conditions"].items():
            if c["latency_us"].get("n"):
                out[f"latency {name} median_us"] = c["latency_us"]["median_us"]
                out[f"latency {name} p99_us"] = c["latency_us"]["p99_us"]
            out[f"latency {name} dropped"] = c["dropped"]
    ing = _data(doc, "ingest")
    if ing:
        out["ingest max sustained msgs/s"] = ing["max_sustained_rate"] or 0
        out["ingest max lossless msgs/s"] = ing["max_lossless_rate"] or 0
    sim = _data(doc, "sim")
    if sim:
        for name, entry in sim["in_process"].items():
            out[f"sim in-process {name} x realtime"] = entry["realtime_factor"]
        for name, entry in sim["cli"].items():
            out[f"sim cli {name} x realtime"] = entry["realtime_factor"]
        out["loopback x realtime"] = sim["loopback"]["flight"]["realtime_factor"]
        out["loopback startup s"] = sim["loopback"]["startup"]["median_wall_s"]
    sc = _data(doc, "scaling")
    if sc:
        for r in sc["by_barriers"]:
            out[f"scaling K{r['nearby']} median_us"] = r["median_us"]
        for r in sc["by_table"]:
            out[f"scaling N{r['objects']} median_us"] = r["median_us"]
        out["scaling table growth ratio"] = sc["table_growth"]["median_ratio"]
    return out


def _meta_line(meta: dict, machine: dict) -> str:
    same = (
        meta.get("git_commit") == machine.get("git_commit")
        and meta.get("started_utc", "")[:13] == machine.get("started_utc", "")[:13]
    )
    quick = " **quick (smoke) budgets: not for comparison.**" if meta.get("quick") else ""
    if same and not quick:
        return f"_Measured in this run ({meta['seconds']} s, load average {meta['load_average']})._"
    commit = (meta.get("git_commit") or "?")[:10] + (" (dirty)" if meta.get("git_dirty") else "")
    return (
        f"_Measured {meta.get('started_utc')} at commit `{commit}` in {meta.get('seconds')} s "
        f"with `{meta.get('command')}`._" + quick
    )


def _machine(doc: dict) -> str:
    m = doc["machine"]
    pk = m["packages"]
    commit = (m.get("git_commit") or "?") + (" (uncommitted changes)" if m.get("git_dirty") else "")
    rows = [
        ["CPU", f"{m['cpu_model']}, {m['cpu_count']} cores ({m['cpus_usable']} usable)"],
        ["Load average at the end", ", ".join(str(v) for v in m["load_average"])],
        ["OS", m["platform"]],
        ["Python", f"{m['python']} ({m['python_implementation']})"],
        ["Bytecode cache", _bytecode_cache(m.get("bytecode_cache"))],
        [
            "numpy / piqp / pymavlink",
            f"{pk.get('numpy')} / {pk.get('piqp')} / {pk.get('pymavlink')}",
        ],
        [
            "other packages",
            ", ".join(
                f"{k} {v}" for k, v in pk.items() if v and k not in ("numpy", "piqp", "pymavlink")
            ),
        ],
        ["not installed", ", ".join(k for k, v in pk.items() if not v) or "—"],
        ["other processes using CPU", _busy(m.get("busy_processes"))],
        ["git commit", f"`{commit}`"],
        ["command", f"`{m['command']}`"],
        ["finished (UTC)", m["started_utc"]],
        ["wall time of the run", f"{m.get('wall_s')} s"],
    ]
    return table(["", ""], rows, right=set())


def _bytecode_cache(written: bool | None) -> str:
    """Whether the run's processes could cache compiled modules (start-up times depend on it)."""
    if written is None:
        return "not recorded"
    if written:
        return "written (as after an installation)"
    return "off (`PYTHONDONTWRITEBYTECODE`): each process compiled the project's modules"


def _busy(busy: dict | None) -> str:
    if not busy:
        return "not sampled"
    parts = []
    for when in ("start", "end"):
        procs = busy.get(when) or []
        text = "; ".join(f"{b['cpu'] * 100:.0f}% `{b['command']}`" for b in procs) or "none"
        parts.append(f"at the {when}: {text}")
    return "<br>".join(parts)


def noisy(doc: dict) -> str | None:
    """Why this run's p99 figures are the machine's rather than the code's, if they are."""
    reasons = []
    f = _data(doc, "filter")
    if f is not None and f["noise_gauge"]["p99_over_median"] > 3.0:
        reasons.append(
            f"the noise gauge's p99 is {f['noise_gauge']['p99_over_median']:.0f}x its median"
        )
    m = doc.get("machine", {})
    busy = m.get("busy_processes") or {}
    load = sum(b["cpu"] for b in (busy.get("start") or [])) + sum(
        b["cpu"] for b in (busy.get("end") or [])
    )
    if load / 2 >= 0.5:
        reasons.append(
            f"other processes used ~{50 * load:.0f}% of a core on average while sampled "
            f"({m.get('cpu_count')} cores)"
        )
    if not reasons:
        return None
    return (
        "**The machine was busy during this run** (" + "; ".join(reasons) + "): tails (p99, "
        "max, `> 2 ms`) measure the competition for the CPU as much as the code. Medians and "
        "the interleaved ratios are robust to it; re-run on a quiet machine before judging a "
        "p99 target."
    )


def _targets(doc: dict) -> str:
    rows = [[r["target"], r["measured"], r["verdict"]] for r in targets(doc)]
    out = table(["target (issue 4)", "measured in this document", "verdict"], rows, right=set())
    warning = noisy(doc)
    return out if warning is None else warning + "\n\n" + out


def _filter(d: dict) -> str:
    rows = []
    for c in d["cases"].values():
        st, so = c["step"], c["solver"]
        rows.append(
            [
                f"`{c['filter']}`",
                _n(c["objects"]),
                _n(c["nearby"]),
                _n(c["qp_rows"]),
                c["status"] + (" (infeasible)" if c["infeasible"] else ""),
                _n(st["median_us"]),
                _n(st["p90_us"]),
                _n(st["p99_us"]),
                _n(st["max_us"]),
                _n(so["median_us"]),
            ]
        )
    g = d["noise_gauge"]
    text = [
        f"`SafetyFilter.step` on the state of `bench/scenario.py` (east-bound at 25 m/s, 200 m, "
        f"3 deg bank) with a `TrafficSnapshot` of *objects* aircraft of which *nearby* are on "
        f"collision courses within the 30 s horizon (the rest 20-80 km away). "
        f"{d['samples']} samples per variant after {d['warmup']} warm-up rounds, all variants "
        "interleaved round-robin, `time.perf_counter_ns`, GC on (as in the daemon). *QP rows*: "
        "rows of the QP the filter actually handed to PIQP (it drops rows that cannot bind); "
        "*PIQP*: the filter's own `solve_time_s` (both QPs for backstepping).",
        "",
        table(
            [
                "filter",
                "objects",
                "nearby",
                "QP rows",
                "status",
                "median µs",
                "p90 µs",
                "p99 µs",
                "max µs",
                "PIQP median µs",
            ],
            rows,
        ),
        "",
        f"Noise gauge (a fixed `sum(range(3000))` timed in the same rounds): median "
        f"{g['median_us']:.1f} µs, p99 {g['p99_us']:.1f} µs, p99/median {g['p99_over_median']:.2f}"
        " — a p99/median well above 1 here is the machine, not the code.",
    ]
    comps = d["components"]
    rows = [
        [name, _n(e["median_us"], 1), _n(e["p99_us"], 1), e["calls_per_step"] or "—"]
        for name, e in comps["parts"].items()
    ]
    text += [
        "",
        "**What one `c3bf` step is made of** (each piece called on the step's own data, "
        f"{comps['samples']} interleaved samples; *K1*/*K20*: 1 or 20 of {comps['objects']} "
        "objects nearby; *per step* 0 marks a reference, not a part of the sum):",
        "",
        table(["piece", "median µs", "p99 µs", "per step"], rows),
    ]
    if comps.get("errors"):
        text += [
            "",
            "Pieces not measured (the library changed): "
            + "; ".join(f"{k}: {v}" for k, v in comps["errors"].items()),
        ]
    pipe = d.get("pipeline")
    if pipe:
        rows = [
            [
                name,
                _n(e["median_us"], 1),
                _n(e["p99_us"], 1),
                e["calls_per_unit"] or "—",
                e["group"],
            ]
            for name, e in pipe["parts"].items()
        ]
        text += [
            "",
            "**Around the filter: one daemon setpoint, one ADS-B report, one `rta sim` step** "
            f"({pipe['samples']} interleaved samples; *per unit*: calls per setpoint, report or "
            "step):",
            "",
            table(["piece", "median µs", "p99 µs", "per unit", "unit"], rows),
        ]
    return "\n".join(text)


def _solvers(d: dict) -> str:
    text = [
        "Exactly the QPs the filter hands to PIQP (captured from `c3bf` steps), solved by each "
        f"solver in its own input format, {d['samples']} samples each, in blocks of "
        f"{d.get('block', 1)} consecutive solves per solver, the solvers rotated each round "
        "(as the filter calls PIQP: once per step, with its own work in between). *×PIQP*: "
        "median over PIQP-as-used's median; *max |Δu|*, *max |Δz|*: largest difference to "
        "PIQP's solution in the input (`[A_T, P, Q]`) and in all variables (slacks in scaled "
        "units); *cold median*: the same solves alternated call by call "
        f"({d.get('cold_samples', '?')} each), so that every call follows the other solvers' "
        "calls and finds the caches they left (cvxpy's millisecond of Python in particular).",
        "",
    ]
    for p, row in d["problems"].items():
        info = d["problem_info"][p]
        rows = []
        for solver, e in row.items():
            status = ""
            if solver == "cvxpy" and d.get("cvxpy_status", {}).get(p):
                status = f" ({d['cvxpy_status'][p]})"
            rows.append(
                [
                    f"`{solver}`{status}",
                    _n(e["median_us"], 1),
                    _n(e["p99_us"], 1),
                    _n(e["ratio_to_piqp"], 2),
                    _n(e.get("cold_median_us"), 1),
                    _e(e["max_abs_du"]),
                    _e(e["max_abs_dz"]),
                ]
            )
        header = ["solver", "median µs", "p99 µs", "×PIQP", "cold median µs"]
        text += [
            f"**`{p}`: {info['label']}**",
            "",
            table([*header, "max |Δu|", "max |Δz|"], rows),
            "",
        ]
    text.append("What one timed call contains:")
    text.append("")
    for name in d["solvers"]:
        text.append(f"- `{name}`: {SOLVER_NOTES.get(name, '')}")
    if d.get("cvxpy_backend"):
        text.append(f"- cvxpy picked **{d['cvxpy_backend']}** as its QP solver.")
    if d.get("skipped"):
        text.append(
            "- **Skipped (not installed or left out):** "
            + ", ".join(f"`{s}`" for s in d["skipped"])
            + ". Install the `bench` extra to include them."
        )
    for key, err in d.get("errors", {}).items():
        text.append(f"- `{key}` failed: {err}")
    return "\n".join(text)


def _latency(d: dict) -> str:
    rows = []
    for name, c in d["conditions"].items():
        lat = c["latency_us"]
        iv = c.get("interventions") or {}
        statuses = ", ".join(f"{k} {v}" for k, v in iv.get("statuses", {}).items()) or "—"
        own = ((c.get("daemon") or {}).get("core") or {}) if c["peer"] == "daemon" else {}
        rows.append(
            [
                name,
                _n(c["setpoints_sent"]),
                _n(c["dropped"]),
                _n(lat.get("median_us")),
                _n(lat.get("p90_us")),
                _n(lat.get("p99_us")),
                _n(lat.get("p99_9_us")),
                _n(lat.get("max_us")),
                _n(lat.get("over_2ms")),
                _n(own.get("answer_us_median")),
                _n(own.get("answer_us_p99")),
                _n(own.get("filter_us_median")),
                _n(own.get("filter_us_p99")),
                _n(None if c["peer_cpu_fraction"] is None else 100 * c["peer_cpu_fraction"], 1),
                statuses if c["peer"] == "daemon" else "—",
                "met" if c["meets_target"] else ("**missed**" if c["peer"] == "daemon" else "—"),
            ]
        )
    return "\n".join(
        [
            "A fresh `python -m rta daemon --config MISSION --log-dir TMP` per condition (mission "
            "written with `rta.loopback.write_mission`, link on a free loopback port) and a "
            "separate probe process (`bench.py _probe`) playing the autopilot: per setpoint "
            "ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, VFR_HUD, then ATTITUDE_TARGET; "
            "HEARTBEAT and GPS_GLOBAL_ORIGIN every second; "
            f"{d['threats']} intruders on collision courses at 2 Hz (so the QP is solved) and "
            "*tracks* far aircraft at 1 Hz each, spread evenly in time. Latency: probe clock, "
            "ATTITUDE_TARGET sent -> matching SET_ATTITUDE_TARGET (echoed `time_boot_ms`) "
            f"received; {d['warmup_s']} s warm-up, then {d['duration_s']} s measured. "
            "*Dropped*: no answer within 0.5 s after the end. The echo rows are the baseline "
            "measured in the same run: `echo-raw` sends each ATTITUDE_TARGET datagram straight "
            "back (loopback, wake-ups, the probe's own MAVLink work); `echo-mavlink` decodes "
            "everything with a `MavEndpoint` and answers with a SET_ATTITUDE_TARGET, no filter, "
            "no logs. *Own*: the daemon's own answer time from its final log line "
            "(`answer_us_median`, `answer_us_p99`): its clock, from its poll seeing input to "
            "the command written, so decoding the setpoint's batch, the messages ahead of it, "
            "the snapshot, the filter and the encode; the rest of the probe's figure is the "
            "wire, the wake-ups and any wait for a CPU. *Filter*: the filter step's part of "
            "it, on the same clock (`filter_us_median`, `filter_us_p99`); section 1 has the "
            "same step in a hot loop. The `--busy-poll 0.025` rows run "
            "the daemon with that option (`mavio.busypoll`): it never waits in the kernel, so "
            "it keeps a CPU busy (*peer CPU %*), as a companion computer with a core to spare "
            "could; they are shown beside the target, which is judged on the daemon as a user "
            "starts it.",
            "",
            table(
                [
                    "condition",
                    "setpoints",
                    "dropped",
                    "median µs",
                    "p90 µs",
                    "p99 µs",
                    "p99.9 µs",
                    "max µs",
                    "> 2 ms",
                    "own median µs",
                    "own p99 µs",
                    "filter median µs",
                    "filter p99 µs",
                    "peer CPU %",
                    "daemon's interventions",
                    "p99 <= 2 ms, 0 dropped",
                ],
                rows,
            ),
            "",
            "Median minus the MAVLink echo's median (what the daemon adds): "
            + ", ".join(
                f"{k} {c['median_minus_mavlink_echo_us']:.0f} µs"
                for k, c in d["conditions"].items()
                if c["peer"] == "daemon" and c.get("median_minus_mavlink_echo_us") is not None
            )
            + ".",
        ]
    )


def _ingest(d: dict) -> str:
    rows = []
    for rate, s in d["steps"].items():
        lat = s["latency_us"]
        core = (s.get("daemon") or {}).get("core", {})
        rejected = sum(v for k, v in core.items() if k.startswith("adsb_"))
        rows.append(
            [
                _n(int(rate)),
                _n(s["far_adsb_sent"]),
                _n(s.get("datagrams_lost")),
                _n(rejected),
                _n(s["dropped"]),
                _n(lat.get("median_us")),
                _n(s.get("median_vs_lowest_rate"), 2),
                _n(lat.get("p99_us")),
                _n(lat.get("max_us")),
                _n(None if s["peer_cpu_fraction"] is None else 100 * s["peer_cpu_fraction"], 1),
                _n(s["schedule_slips"]),
                "met" if s["no_loss"] and s["meets_latency"] else "**missed**",
            ]
        )
    return "\n".join(
        [
            f"Same set-up as section 2 at 100 Hz setpoints, with ADSB_VEHICLE reports of "
            f"{d['tracks']:,} distinct far-away addresses sent round-robin at the rate of the "
            f"row, spread evenly (`rta.max_tracks` raised to {d['max_tracks']:,} so that none is "
            f"refused for a full table); {d['warmup_s']} s warm-up, {d['duration_s']} s "
            "measured, a fresh daemon per rate. *Lost*: datagrams the probe sent minus the "
            "daemon's `rx_datagrams` (its link counters, read from its last log line on "
            "SIGTERM); *refused*: its `adsb_*` counters; *slips*: setpoints the probe itself sent "
            "more than 1 ms late (probe overloaded or descheduled). The ramp stops after the "
            "first rate with a loss.",
            "",
            table(
                [
                    "ADS-B msgs/s",
                    "reports sent",
                    "lost",
                    "refused",
                    "dropped setpoints",
                    "median µs",
                    "median / first row's",
                    "p99 µs",
                    "max µs",
                    "daemon CPU %",
                    "slips",
                    "no loss, p99 <= 2 ms",
                ],
                rows,
            ),
            "",
            f"Largest rate of the ramp meeting both at every step up to it: "
            f"**{_n(d['max_sustained_rate'])} msgs/s**; largest without loss: "
            f"{_n(d['max_lossless_rate'])} msgs/s.",
        ]
    )


def _sim(d: dict) -> str:
    rows = []
    for name, e in d["in_process"].items():
        rows.append(
            [
                "in process, `simulate()`",
                f"`{name}`",
                _n(e["median_wall_s"], 2),
                _n(e["realtime_factor"], 1),
                _n(e["ratio_to_none"], 2),
                e["runs"],
            ]
        )
    for name, e in d["cli"].items():
        rows.append(
            [
                "`python -m rta sim`",
                f"`{name}`",
                _n(e["median_wall_s"], 2),
                _n(e["realtime_factor"], 1),
                "—",
                e["runs"],
            ]
        )
    lb = d["loopback"]
    rows.append(
        [
            "lockstep `run_loopback()`",
            "`c3bf`",
            _n(lb["flight"]["median_wall_s"], 2),
            _n(lb["flight"]["realtime_factor"], 1),
            "—",
            lb["flight"]["runs"],
        ]
    )
    rows.append(
        [
            "lockstep, 1 s flight (start-up)",
            "`c3bf`",
            _n(lb["startup"]["median_wall_s"], 2),
            "—",
            "—",
            lb["startup"]["runs"],
        ]
    )
    net = lb.get("flight_without_startup_realtime_factor")
    return "\n".join(
        [
            f"`{d['config']}` with `sim.duration_s: {d['flight_s']:g}` (four intruders, 50 Hz "
            "setpoints). Median wall time of the runs; *× real time* = flight seconds / wall "
            "seconds; *×none*: against the `none` filter in the same rounds (the loop without "
            "filtering).",
            "",
            table(["way", "filter", "wall s", "× real time", "×none", "runs"], rows),
            "",
            f"Loopback without the start-up (flight minus the 1 s flight): "
            f"{_n(net, 1)}× real time. Loopback result: {lb.get('result')}.",
            "",
            _loopback_cpu(lb, d["flight_s"]),
        ]
    )


def _loopback_cpu(lb: dict, flight_s: float) -> str:
    """What the lockstep loopback flight cost in CPU, and whether it busy-polled."""
    if "median_cpu_s" not in lb:
        return "CPU time of the two processes: not recorded by this run."
    window = lb.get("busy_poll_s") or 0.0
    cores = lb["median_cpu_s"] / lb["flight"]["median_wall_s"]
    poll = (
        f"both busy-polling for {window * 1000:g} ms after each message (`mavio.busypoll`)"
        if window
        else "neither busy-polling (fewer than two CPUs)"
    )
    return (
        f"The {flight_s:g} s loopback flight used {_n(lb['median_cpu_s'], 2)} s of CPU in its two "
        f"processes (median; {cores:.2f} CPUs on average over its wall time), {poll}."
    )


def _scaling(d: dict, plot_rel: str | None) -> str:
    a = [
        [
            _n(r["nearby"]),
            _n(r["qp_rows"]),
            r["status"],
            _n(r["median_us"]),
            _n(r["p99_us"]),
            _n(r["solver_median_us"]),
        ]
        for r in d["by_barriers"]
    ]
    b = [
        [
            _n(r["objects"]),
            _n(r["qp_rows"]),
            _n(r["median_us"]),
            _n(r["p99_us"]),
            _n(r["solver_median_us"]),
        ]
        for r in d["by_table"]
    ]
    fk, fn, fl = d["fit_barriers"], d["fit_table"], d.get("fit_barriers_large")
    text = [
        f"`c3bf` steps, {d['samples']} interleaved samples per point, `rta.max_barriers` = "
        f"{d['max_barriers']}.",
        "",
        "**(a) Against objects nearby** (table = nearby objects):",
        "",
        table(["nearby", "QP rows", "status", "median µs", "p99 µs", "PIQP median µs"], a),
        "",
        f"**(b) Against the traffic table** ({d['fixed_nearby']} nearby):",
        "",
        table(["objects in table", "QP rows", "median µs", "p99 µs", "PIQP median µs"], b),
        "",
        f"Straight-line fits of the medians: **{fk['slope_us_per_object']:.1f} µs per nearby "
        f"object** up to {d.get('small_k', 20)} (intercept {fk['intercept_us']:.0f} µs)"
        + (
            f", {fl['slope_us_per_object']:.1f} µs per nearby object beyond (the dense QP "
            "grows faster than linearly)"
            if fl
            else ""
        )
        + f", against **{fn['slope_us_per_object'] * 1000:.2f} µs per 1,000 far objects** "
        f"(intercept {fn['intercept_us']:.0f} µs).",
    ]
    if plot_rel:
        text += ["", f"![filter-step scaling]({plot_rel})"]
    return "\n".join(text)


def _profile_table(proc: dict) -> str:
    inc = proc["inclusive"][:10]
    own = proc["self"][:10]
    files = proc["self_by_file"][:8]
    n = max(len(inc), len(own), len(files))
    rows = []
    for i in range(n):
        rows.append(
            [
                f"{100 * inc[i]['share']:.1f}% `{inc[i]['function']}`" if i < len(inc) else "",
                f"{100 * own[i]['share']:.1f}% `{own[i]['function']}`" if i < len(own) else "",
                f"{100 * files[i]['share']:.1f}% {files[i]['file']}" if i < len(files) else "",
            ]
        )
    return table(
        ["on the stack (inclusive)", "innermost Python frame (self)", "self, by file"],
        rows,
        right=set(),
    )


def _profiles(d: dict) -> str:
    text = [
        f"Profiler: **{d['profiler']}** at {d['rate_hz']} Hz, idle time excluded; collapsed "
        f"stacks in `{d['directory']}` (speedscope.app opens them). Shares are of the samples "
        "of each process; time inside C extensions counts to the Python function calling them. "
        "py-spy counts a thread that is runnable but waiting for a CPU as busy: on a loaded "
        "machine, system-call lines (`sendto` in `UdpSocket.write`, `select` in "
        "`MavEndpoint.poll`) absorb that wait.",
    ]
    for name, p in d["profiles"].items():
        text += ["", f"**{name}**", ""]
        if p.get("error"):
            text.append(f"Not profiled: {p['error']}")
            continue
        for proc, t in p["processes"].items():
            start = t.get("start_up_share")
            note = "" if start is None else f"; {100 * start:.0f}% more while importing, left out"
            if len(p["processes"]) > 1:
                text += [f"_process `{proc}`, {t['samples']} samples{note}_", ""]
            else:
                text += [f"_{t['samples']} samples{note}_", ""]
            text += [_profile_table(t), ""]
        if p.get("latency_us_while_profiled"):
            lat = p["latency_us_while_profiled"]
            text.append(
                f"(latency while profiled: median {_n(lat.get('median_us'))} µs, p99 "
                f"{_n(lat.get('p99_us'))} µs; daemon CPU "
                f"{_n(100 * (p.get('daemon_cpu_fraction') or 0), 1)} %)"
            )
    return "\n".join(text)


_GROUP_TITLES = {
    "filter": "Filter step (targets 1, 2 and 3)",
    "latency": "Daemon latency (target 4)",
    "ingest": "Ingestion (target 5)",
    "sim": "rta sim (target 6)",
    "loopback": "Lockstep loopback (target 7)",
}

_GROUP_PROFILES = {
    "filter": "filter ",
    "latency": "daemon, 100 Hz setpoints",
    "ingest": "daemon, 100 Hz +",
    "sim": "rta sim",
    "loopback": "loopback",
}


def _where(doc: dict) -> str:
    groups = findings(doc)
    if not groups:
        return "Every measured target is met."
    prof = _data(doc, "profile")
    text = [
        "For each missed target: the top of its profile (section 6 has the full tables), then "
        "fixes ranked by the time they would save, estimated from the component timings of "
        "this run (sections 1 and the pipeline table) — the arithmetic is in each line. "
        "The estimates overlap (vectorising the rows, say, also removes most of the object "
        "churn), so they do not add up. What has been done already is in "
        "`docs/optimisation.md`; what is listed here is open.",
    ]
    for group, items in groups.items():
        text += ["", f"### {_GROUP_TITLES[group]}", ""]
        if prof:
            for name, p in prof["profiles"].items():
                if not name.startswith(_GROUP_PROFILES[group]) or p.get("error"):
                    continue
                for proc, t in p["processes"].items():
                    top = ", ".join(
                        f"`{r['function'].split(' (')[0]}` {100 * r['share']:.0f}%"
                        for r in t["self"][:5]
                    )
                    text.append(f"- Profile *{name}* (`{proc}`), top self time: {top}.")
            text.append("")
        rows = [
            [
                i + 1,
                item["title"],
                "—"
                if item.get("lead")
                else "<br>".join(f"~{g['gain_us']:.0f} µs / {g['unit']}" for g in item["savings"]),
                item["evidence"],
                item["fix"],
            ]
            for i, item in enumerate(items)
        ]
        text.append(table(["#", "where", "saves (est.)", "evidence", "fix"], rows, right={0}))
    return "\n".join(text)


def _compare(doc: dict, previous: dict) -> str:
    now = doc.get("headline", {})
    before = previous.get("headline") or headline(previous)
    rows = []
    for key, value in now.items():
        old = before.get(key)
        if old is None:
            continue
        r = value / old if old else None
        rows.append([key, _n(float(old), 2), _n(float(value), 2), _n(r, 2)])
    commit = (previous.get("machine", {}).get("git_commit") or "?")[:10]
    return "\n".join(
        [
            f"Against `{doc['compared_with']['file']}` (commit `{commit}`); times: lower is "
            "better, rates and × real time: higher is better. Different runs: expect a few "
            "per cent of noise.",
            "",
            table(["metric", "before", "now", "now / before"], rows),
        ]
    )


def _notes() -> str:
    return "\n".join(
        [
            "- No number in this document is asserted by a test; `tests/test_bench_smoke.py` "
            "only checks the harness's output structure with tiny budgets.",
            "- Optional solvers missing from the environment are skipped and named in "
            "section 1b; the `bench` optional-dependency group installs them.",
            "- The UDP loss counts are exact for the daemon's socket (sent minus received); "
            "`/proc/net/snmp` RcvbufErrors is machine-wide and kept in the JSON only.",
        ]
    )


def render(doc: dict, plot_path: Path | None, md_path: Path, previous: dict | None) -> str:
    """The whole Markdown report."""
    sections = doc.get("sections", {})
    plot_rel = None
    if plot_path is not None and plot_path.exists():
        plot_rel = os.path.relpath(plot_path, md_path.parent)
    out = [
        "# Benchmarks (issue 4)",
        "",
        "Generated by `scripts/bench.py` from `benchmarks.json`; do not edit by hand. "
        "Re-run with `python scripts/bench.py all` (about 8 minutes), one section with e.g. "
        "`python scripts/bench.py filter` (the other sections are kept), and compare with a "
        "saved JSON with `--compare OLD.json`.",
        "",
        "## Machine and run",
        "",
        _machine(doc),
        "",
        "## Targets",
        "",
        _targets(doc),
        "",
    ]
    if previous is not None and doc.get("compared_with"):
        out += ["## Before / after", "", _compare(doc, previous), ""]
    renderers = {
        "filter": _filter,
        "solvers": _solvers,
        "latency": _latency,
        "ingest": _ingest,
        "sim": _sim,
        "scaling": lambda d: _scaling(d, plot_rel),
        "profile": _profiles,
    }
    for name, title in _SECTION_TITLES.items():
        if name not in sections:
            continue
        out += [f"## {title}", "", _meta_line(sections[name]["meta"], doc["machine"]), ""]
        out += [renderers[name](sections[name]["data"]), ""]
    out += ["## Where the time goes", "", _where(doc), "", "## Notes", "", _notes(), ""]
    return "\n".join(out)


def summary(doc: dict, previous: dict | None = None) -> str:
    """A compact text summary: the targets, and the headline ratios against ``previous``."""
    lines = ["", "== targets =="]
    for r in targets(doc):
        lines.append(f"[{r['verdict'].strip('*'):>6}] {r['target']}: {r['measured']}")
    groups = findings(doc)
    if groups:
        lines.append("== biggest estimated savings ==")
        items = [
            (g, i) for g, items in groups.items() for i in [e for e in items if not e["lead"]][:3]
        ]
        for group, item in items:
            gain = f"~{item['gain_us']:6.0f} us / {item['unit']}"
            lines.append(f"  {group:8s} {gain}: {item['title']}")
    if previous is not None:
        lines.append("== before -> now ==")
        before = previous.get("headline") or headline(previous)
        for key, value in doc.get("headline", {}).items():
            if key in before and before[key]:
                change = value / before[key]
                lines.append(f"  {key}: {before[key]:.4g} -> {value:.4g} (x{change:.2f})")
    return "\n".join(lines)
