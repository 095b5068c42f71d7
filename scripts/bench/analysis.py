"""Targets of issue 4 checked against the measurements, and where the time goes.

:func:`targets` turns the sections into one row per target (measured value, met or
missed). :func:`findings` builds, for each missed target, a time budget from the
component timings (:mod:`bench.filter_step`, :mod:`bench.pipeline`) and a list of
concrete fixes, each with the microseconds it would save estimated *from this run's
numbers* (so a re-run after an optimisation shows the gain shrink), ranked by that
estimate. The estimates are stated with their arithmetic; none is a promise.
"""

import re
from collections.abc import Callable

from rta.filter.piqp_backend import SPARSE_FROM_ROWS

__all__ = ["TARGETS", "targets", "findings", "part"]

#: Issue 4's targets: key, text.
TARGETS = {
    "filter_1": "Filter step p99 <= 200 µs with one barrier",
    "filter_20": "Filter step p99 <= 1 ms with 20 active barriers",
    "cvxpy": "PIQP >= 10x faster than cvxpy on the same QPs",
    "latency": "Daemon p99 <= 2 ms and zero dropped setpoints (UDP loopback, separate probe)",
    "ingest": "ADS-B ingestion >= 2,000 msgs/s with no loss, 100 Hz setpoints within 2 ms",
    "sim": "rta sim >= 200x real time (60 s flight)",
    "loopback": "Lockstep rta loopback >= 20x real time (60 s flight)",
    "scaling": "Cost grows with nearby traffic, not all traffic",
}

_TABLE_GROWTH_LIMIT = 1.5


def _data(doc: dict, section: str) -> dict | None:
    entry = doc.get("sections", {}).get(section)
    return None if entry is None else entry["data"]


def _as_started(condition: dict) -> bool:
    """A latency condition of the daemon as a user starts it (no ``--busy-poll``)."""
    return condition["peer"] == "daemon" and not condition.get("busy_poll_s")


def part(parts: dict | None, prefix: str) -> float | None:
    """Median (µs) of the first component whose name starts with ``prefix``."""
    if not parts:
        return None
    for name, entry in parts.items():
        if name.startswith(prefix):
            return entry["median_us"]
    return None


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("met" if ok else "**missed**")


def targets(doc: dict) -> list[dict]:
    """One row per target: ``key, target, measured, verdict``."""
    rows = []

    def add(key: str, measured: str, ok: bool | None) -> None:
        rows.append(
            {
                "key": key,
                "target": TARGETS[key],
                "measured": measured,
                "ok": ok,
                "verdict": _verdict(ok),
            }
        )

    f = _data(doc, "filter")
    for key, nearby, limit in (("filter_1", 1, 200.0), ("filter_20", 20, 1000.0)):
        if f is None:
            add(key, "not measured", None)
            continue
        found = [
            (k, c) for k, c in f["cases"].items() if c["nearby"] == nearby and c["objects"] >= 1000
        ] or [(k, c) for k, c in f["cases"].items() if c["nearby"] == nearby]
        if not found:
            add(key, "not measured", None)
            continue
        text = "; ".join(
            f"`{k}`: p99 {c['step']['p99_us']:.0f} µs (median {c['step']['median_us']:.0f}, "
            f"{c['qp_rows']}-row QP)"
            for k, c in found
        )
        add(key, text, all(c["step"]["p99_us"] <= limit for _, c in found))
    s = _data(doc, "solvers")
    if s is None or "cvxpy" in s.get("skipped", []):
        add("cvxpy", "not measured" if s is None else "cvxpy not installed", None)
    else:
        ratios = {
            p: row["cvxpy"]["ratio_to_piqp"] for p, row in s["problems"].items() if "cvxpy" in row
        }
        cold = {
            p: row["cvxpy"]["cold_median_us"] / row["piqp"]["cold_median_us"]
            for p, row in s["problems"].items()
            if "cvxpy" in row and row["cvxpy"].get("cold_median_us")
        }
        text = ", ".join(f"{p}: {r:.1f}x" for p, r in ratios.items())
        if cold:
            text += " (alternated call by call: " + ", ".join(
                f"{p}: {r:.1f}x" for p, r in cold.items()
            )
            text += ")"
        add("cvxpy", f"cvxpy median / PIQP median: {text}", min(ratios.values()) >= 10.0)
    lat = _data(doc, "latency")
    if lat is None:
        add("latency", "not measured", None)
    else:
        daemon = {k: v for k, v in lat["conditions"].items() if _as_started(v)}
        spinning = {
            k: v
            for k, v in lat["conditions"].items()
            if v["peer"] == "daemon" and not _as_started(v)
        }
        text = "; ".join(
            f"{k}: p99 {v['latency_us'].get('p99_us', float('nan')):.0f} µs, {v['dropped']} dropped"
            for k, v in daemon.items()
        )
        if spinning:  # shown, not judged: the target is the daemon as a user starts it
            text += (
                " (with a CPU kept busy: "
                + "; ".join(
                    f"{k}: p99 {v['latency_us'].get('p99_us', float('nan')):.0f} µs"
                    for k, v in spinning.items()
                )
                + ")"
            )
        add("latency", text, all(v["meets_target"] for v in daemon.values()) if daemon else None)
    ing = _data(doc, "ingest")
    if ing is None:
        add("ingest", "not measured", None)
    else:
        best = ing["max_sustained_rate"]
        lossless = ing["max_lossless_rate"]
        tried = max(int(k) for k in ing["steps"])
        in_time = [int(k) for k, v in ing["steps"].items() if v["meets_latency"]]
        add(
            "ingest",
            f"no loss up to {lossless or 'none'} msgs/s (the ramp went to {tried}); setpoint "
            f"p99 within 2 ms at {', '.join(map(str, in_time)) or 'no rate'} msgs/s; largest "
            f"rate meeting both at every step up to it: {best or 'none'}",
            (best or 0) >= 2000,
        )
    sim = _data(doc, "sim")
    if sim is None:
        add("sim", "not measured", None)
        add("loopback", "not measured", None)
    else:
        ip = sim["in_process"]["c3bf"]["realtime_factor"]
        cli = sim["cli"]["c3bf"]["realtime_factor"]
        flight = sim["flight_s"]
        add(
            "sim",
            f"{ip:.1f}x in process, {cli:.1f}x via the command line ({flight:.0f} s flight)",
            ip >= 200.0 if flight >= 60 else None,
        )
        lb = sim["loopback"]["flight"]["realtime_factor"]
        net = sim["loopback"].get("flight_without_startup_realtime_factor")
        add(
            "loopback",
            f"{lb:.1f}x including the start of both processes"
            + (f", {net:.1f}x without it" if net else ""),
            lb >= 20.0 if flight >= 60 else None,
        )
    sc = _data(doc, "scaling")
    if sc is None:
        add("scaling", "not measured", None)
    else:
        g = sc["table_growth"]
        ratio = sc.get("near_to_far_cost_ratio")
        add(
            "scaling",
            f"{g['from_objects']} -> {g['to_objects']} objects in the table with "
            f"{sc['fixed_nearby']} nearby: median x{g['median_ratio']:.2f}; one nearby object "
            f"costs {sc['fit_barriers']['slope_us_per_object']:.1f} µs, one far object "
            f"{sc['fit_table']['slope_us_per_object'] * 1000:.1f} µs per 1,000"
            + (f" (ratio {ratio:,.0f})" if ratio else "")
            + f"; criterion here: x{_TABLE_GROWTH_LIMIT} at most",
            g["median_ratio"] <= _TABLE_GROWTH_LIMIT,
        )
    return rows


def _fix(
    items: list,
    title: str,
    gain: float | None,
    unit: str,
    evidence: str,
    fix: str,
    aside: bool = False,
    lead: bool = False,
):
    """Add one estimated saving; ``title (K1)`` and ``title (K20)`` are merged later.

    ``lead`` entries (what the target hinges on) come first, ``aside`` entries (real,
    but not what the target measures) last.
    """
    if gain is None:
        return
    items.append(
        {
            "title": title,
            "gain_us": max(gain, 0.0),
            "unit": unit,
            "evidence": evidence,
            "fix": fix,
            "aside": aside,
            "lead": lead,
        }
    )


_VARIANT = re.compile(r"^(?P<base>.*?) \((?P<variant>K\d+)(?P<rest>[^)]*)\)$")


def _merge(items: list[dict]) -> list[dict]:
    """One entry per fix: the variants' savings side by side, the largest one's evidence."""
    merged: dict[str, dict] = {}
    for item in items:
        m = _VARIANT.match(item["title"])
        if m is None:
            base = item["title"]
        else:
            base = m["base"] + (f" ({m['rest'][2:]})" if m["rest"] else "")
        entry = merged.setdefault(base, {**item, "title": base, "savings": []})
        entry["savings"].append({"gain_us": item["gain_us"], "unit": item["unit"]})
        if item["gain_us"] > entry["gain_us"]:
            entry.update(gain_us=item["gain_us"], unit=item["unit"], evidence=item["evidence"])
    return sorted(
        merged.values(),
        key=lambda e: (e.get("lead", False), not e.get("aside"), e["gain_us"]),
        reverse=True,
    )


def _tagged(parts: dict, prefix: str, tag: str) -> float | None:
    """Median of the component starting with ``prefix`` and ending with ``(tag)``."""
    for name, entry in parts.items():
        if name.startswith(prefix) and name.endswith(f"({tag})"):
            return entry["median_us"]
    return None


def _filter_findings(doc: dict) -> list[dict]:
    f = _data(doc, "filter")
    if f is None:
        return []
    parts = f["components"]["parts"]
    s = _data(doc, "solvers")
    items: list[dict] = []
    for tag in ("K1", "K20"):
        glue_total = part(parts, f"solve_cbf_qp: pass test, build, solve, check ({tag})")
        piqp = _tagged(parts, "PiqpSolver.solve", tag)
        check = part(parts, f"check_solution ({tag})")
        if glue_total is not None and piqp is not None:
            glue = glue_total - piqp
            _fix(
                items,
                f"QP glue around PIQP ({tag})",
                glue - 20.0,
                f"filter step, {tag}",
                f"`solve_cbf_qp` takes {glue_total:.0f} µs, PIQP {piqp:.0f} of it: "
                f"{glue:.0f} µs go to the finite, pass and can-bind tests on the step's "
                f"`RowBlock`, the rows that can bind, refilling the solver's arrays for "
                f"their size (`fill_qp`), `check_solution` ({check or 0:.0f} µs) and the "
                "binding mask: some 60 small numpy calls (counted in the code) at 1-4 µs "
                "each (see the idiom rows). Estimate: a lean pass needs ~20 µs.",
                "Move the glue to compiled code: a numba prototype of it took the glue from "
                "about 109 to 27 µs with one barrier, but `import numba` adds about 0.3 s to "
                "every daemon start. Within Python, refilling preallocated QP arrays instead "
                "of allocating them saved 3 % (docs/optimisation.md, fifth round).",
            )
        if s is not None and tag in s["problems"]:
            row = s["problems"][tag]
            used = row["piqp"]["median_us"]
            dense = row.get("piqp_dense", {}).get("median_us")
            rows_n = s["problem_info"][tag]["rows"]
            if dense is not None and rows_n < SPARSE_FROM_ROWS:
                _fix(
                    items,
                    f"PIQP adapter ({tag})",
                    used - dense,
                    f"filter step, {tag}",
                    f"On the step's own {rows_n}-row QP, `PiqpSolver.solve` takes {used:.0f} µs "
                    f"and a bare `piqp.DenseSolver`, set up once and updated with every matrix, "
                    f"{dense:.0f} µs: the adapter's change checks and the copy of the result.",
                    "Little is left here: one solver per exact size, set up once, updated with "
                    "what changed.",
                )
            qp = row.get("quadprog", {}).get("median_us")
            if qp is not None:
                _fix(
                    items,
                    f"quadprog instead of PIQP ({tag}; needs a DESIGN.md change)",
                    used - qp,
                    f"filter step, {tag}",
                    f"quadprog solves the same QP in {qp:.0f} µs vs {used:.0f} µs (largest "
                    f"difference in u {row['quadprog']['max_abs_du']:.1e}).",
                    "DESIGN.md section 5 prescribes PIQP, so this is only for the record: a "
                    "dense active-set solver wins on QPs this small.",
                    aside=True,
                )
    rows20 = part(parts, "obstacle rows: evaluate + dynamic (K20)")
    rows1 = part(parts, "obstacle rows: evaluate + dynamic (K1)")
    if rows20 is not None and rows1 is not None:
        _fix(
            items,
            "Obstacle rows (K20)",
            rows20 - rows1,
            "filter step, K20",
            f"20 obstacle rows cost {rows20:.0f} µs and one {rows1:.0f} µs: the barrier "
            "families are evaluated on (K, 3) arrays, so what is left is numpy's per-call "
            "overhead (about 30 calls per evaluation), not work per object.",
            "Fuse the cone formula into fewer array expressions, or compile it; the "
            "per-object Python loop is gone.",
        )
    sel = _tagged(parts, "select_nearby", "K1")
    if sel is not None:
        snap = part(_pipeline(doc), "TrafficTable.snapshot")
        _fix(
            items,
            "Nearby selection and the traffic snapshot",
            sel * 0.3 + (snap or 0.0) * 0.5,
            "filter step / setpoint",
            f"`select_nearby` on 1,000 tracks takes {sel:.0f} µs; the daemon's "
            f"`TrafficTable.snapshot` (the live rows predicted into fresh arrays) "
            f"{snap or 0:.0f} µs more per setpoint. The scan over the table is two squared "
            "distances (expanded into matrix-vector products from 600 tracks on), two square "
            "roots and one comparison; objects are built for the kept rows only.",
            "Let the snapshot predict into a buffer owned by the table instead of fresh "
            "arrays; the scan itself is a handful of array operations over the table.",
        )
    kin = part(parts, "AircraftKinematics.from_state")
    if kin is not None:
        _fix(
            items,
            "AircraftKinematics.from_state",
            kin - 8.0,
            "filter step",
            f"{kin:.0f} µs per step: the model is evaluated on floats, then four arrays are "
            "built (the velocity, the drift acceleration and the two acceleration maps) and "
            "the envelope's rows of `f` and `g` kept as floats. Estimate: ~8 µs with only "
            "the arrays the policy uses.",
            "Build the yaw-rate dynamics and `M` only for backstepping filters.",
        )
    env = part(parts, "envelope rows")
    frozen = part(parts, "idiom: frozen dataclass")
    tup = part(parts, "idiom: a plain tuple of 6")
    if frozen is not None and tup is not None:
        objects = 4  # per step, whatever the number of objects (listed below)
        _fix(
            items,
            "Frozen dataclasses on the hot path",
            objects * (frozen - tup),
            "filter step",
            f"A small frozen dataclass costs about {frozen:.1f} µs to build (one "
            f"`object.__setattr__` per field) against {tup:.2f} µs for a tuple; a step still "
            f"builds ~{objects} (`ObjectSet` and two or three `RowBlock`s, which have a "
            "length and items of their own); the kinematics, relative motion, barrier "
            "evaluation, filter result and the QP's problem, solution and step results are "
            "named tuples.",
            "Plain slotted classes for `RowBlock` and `ObjectSet`.",
        )
    whole = part(parts, "whole step (K1)")
    if whole is not None:
        known = sum(
            v or 0.0
            for v in (
                kin,
                env,
                sel,
                rows1,
                part(parts, "solve_cbf_qp: pass test, build, solve, check (K1)"),
            )
        )
        _fix(
            items,
            "Result objects and step glue (K1)",
            (whole - known) * 0.6,
            "filter step, K1",
            f"The K1 step takes {whole:.0f} µs; the pieces above add up to {known:.0f}: "
            f"{whole - known:.0f} µs are the concatenation of the obstacle and envelope "
            "blocks, the result objects and the calls between the pieces. Estimate: ~60 % "
            "of it can go.",
            "Write obstacle and envelope rows into one preallocated block; fewer, plainer "
            "result objects.",
        )
    cases = f["cases"]
    for nearby in (1, 20):
        back = cases.get(f"c3bf-backstep/N1000/K{nearby}")
        plain = cases.get(f"c3bf/N1000/K{nearby}")
        kin_row = part(parts, "one object: kinematic row of the evaluation")
        if back and plain and kin_row is not None:
            extra = back["step"]["median_us"] - plain["step"]["median_us"]
            _fix(
                items,
                f"Backstepping's kinematic-level QP (K{nearby})",
                extra - kin_row,
                f"c3bf-backstep step, K{nearby}",
                f"`c3bf-backstep` costs {extra:.0f} µs more than `c3bf` at K{nearby}: the "
                f"kinematic rows come from the same evaluation ({kin_row:.1f} µs), the rest "
                "is the second QP (`SafeYawRate`): its PIQP solve and the same glue as the "
                "main QP.",
                "The glue savings of the main QP apply twice; the second solve itself stays.",
            )
    return items


def _pipeline(doc: dict) -> dict | None:
    f = _data(doc, "filter")
    return None if f is None or "pipeline" not in f else f["pipeline"]["parts"]


def _daemon_findings(doc: dict) -> list[dict]:
    pipe = _pipeline(doc)
    if pipe is None:
        return []
    items: list[dict] = []
    decode = part(pipe, "decode one datagram (mavio Decoder, ATTITUDE)")
    scan = part(pipe, "of which: mavio scan_datagram")
    unpack = part(pipe, "of which: pymavlink MAVLink.decode")
    answer = part(pipe, "RTACore.handle(ATTITUDE_TARGET)")
    if decode is not None and scan is not None and unpack is not None:
        overhead = decode - scan - unpack
        _fix(
            items,
            "Decoding every datagram, twice-checked",
            5 * overhead + decode,
            "setpoint (5 datagrams)",
            f"One datagram costs {decode:.0f} µs to decode: framing and CRC {scan:.0f}, "
            f"pymavlink's decode (which checks the CRC again) {unpack:.0f}, and {overhead:.0f} µs "
            "of Python around them (the `bytearray` copy, the frame and chunk tuples, the "
            "checks). Each setpoint brings 5 datagrams; GLOBAL_POSITION_INT is decoded and "
            "logged but never read.",
            "Decode by `msgid` with the message class's unpacker once the frame's CRC is "
            "checked (skip the second CRC); drop message ids the daemon does not read right "
            "after framing (log the raw frame). Both touch the hostile-input guarantees: "
            "re-run the fuzz and signing tests.",
        )
    adsb = sum(
        v or 0.0
        for v in (
            part(pipe, "decode one datagram (ADSB_VEHICLE)"),
            part(pipe, "RTACore.handle(ADSB_VEHICLE)"),
            part(pipe, "TlogWriter.write (ADS-B record)"),
        )
    )
    lat = _data(doc, "latency")
    if adsb and lat is not None:
        per_period = 200 / 100.0
        _fix(
            items,
            "ADS-B reports handled before the setpoint in the same batch",
            per_period * adsb,
            "setpoint latency (200 tracks, 100 Hz)",
            f"One ADS-B report costs {adsb:.0f} µs end to end; at 200 tracks and 100 Hz, "
            f"{per_period:.0f} arrive per setpoint period on average and are handled in arrival "
            "order, ahead of an ATTITUDE_TARGET that came after them (at 2,000 msgs/s: 20 per "
            "period).",
            "In each poll batch, handle own-state and ATTITUDE_TARGET first and answer, then "
            "the ADS-B reports; or read the socket again right after each ADS-B report.",
        )
    if lat is not None:
        echo = lat["conditions"].get("echo-mavlink")
        worst = max(
            (c for c in lat["conditions"].values() if _as_started(c)),
            key=lambda c: c["latency_us"].get("p99_us", 0.0),
            default=None,
        )
        gcs = (_data(doc, "filter") or {}).get("pipeline", {}).get("gc")
        if worst is not None and echo is not None and worst["latency_us"].get("n"):
            w, e = worst["latency_us"], echo["latency_us"]
            tail = (w["p99_us"] - w["median_us"]) - (e["p99_us"] - e["median_us"])
            gc_text = ""
            if gcs:
                gc_text = (
                    f" The garbage collector is not it: {gcs['gen2']['per_1000_setpoints']:.1f} "
                    f"full collections per 1,000 setpoints in process (but one costs "
                    f"{gcs['full_collect_us'] / 1000:.0f} ms with {gcs['tracked_objects']:,} "
                    "objects tracked)."
                )
            _fix(
                items,
                "Tail latency: waiting for a CPU",
                tail,
                "p99 latency",
                f"The worst condition's p99 is {w['p99_us']:.0f} µs for a median of "
                f"{w['median_us']:.0f}; the MAVLink echo's, in the same run, {e['p99_us']:.0f} "
                f"for {e['median_us']:.0f}. The daemon's burst per setpoint is long enough to be "
                "preempted by whatever else runs (see the machine table)." + gc_text,
                "On the vehicle: give the daemon a core and a real-time priority (cpuset or "
                "`os.sched_setaffinity`, `SCHED_FIFO`/`chrt`). (`rta daemon` already calls "
                "`gc.freeze()` after start-up, so a full collection there does not walk the "
                "import-time objects.) Shorter bursts (the fixes here) shrink the exposure. On the "
                "shared 2-core VM this project was measured on, pinning alone did not help: "
                "waking a process on the other virtual CPU cost as much as it saved "
                "(docs/optimisation.md, fourth round).",
            )
    own = _own_answer(lat)
    if answer is not None and decode is not None and own is not None:
        name, own_median, probe_median, filter_median = own
        hot = answer + 5 * decode
        filter_text = (
            ""
            if filter_median is None
            else f" Of the daemon's median, {filter_median:.0f} µs are the filter step "
            "(`filter_us_median`), the rest the decoding, the own-state messages, the "
            "snapshot and the encode."
        )
        _fix(
            items,
            "The answer's work runs cold in the daemon",
            own_median - hot,
            "setpoint latency",
            f"In the daemon the answer takes {own_median:.0f} µs median ({name}, its own "
            f"clock: `answer_us_median`), against {hot:.0f} µs for the same work in a hot "
            f"in-process loop (5 datagrams decoded at {decode:.0f} µs, "
            f"`RTACore.handle(ATTITUDE_TARGET)` {answer:.0f} µs with 3 nearby, 203 tracks): "
            f"{own_median / hot:.1f} times as long. Between setpoints the daemon sleeps and "
            "the probe and the machine run, so each answer starts with cold caches and every "
            f"one of its numpy calls pays for that.{filter_text} The other "
            f"{probe_median - own_median:.0f} µs of the probe's median are outside the daemon: "
            "the wire and the wake-ups.",
            "The filter fixes above, which save more here than in the hot loop where they "
            "were measured; fewer, larger array operations per step.",
            lead=True,
        )
    elif answer is not None:
        _fix(
            items,
            "The filter step inside the answer",
            answer * 0.5,
            "setpoint latency",
            f"`RTACore.handle(ATTITUDE_TARGET)` takes {answer:.0f} µs (3 nearby, 203 tracks): "
            "the filter step, the traffic snapshot and the encode. See the filter findings; "
            "their sum is roughly half of this.",
            "The filter fixes above.",
        )
    return items


def _own_answer(lat: dict | None) -> tuple[str, float, float, float | None] | None:
    """The 200-track daemon condition with the slowest own median.

    Its name, the own and the probe's median and the daemon's filter-step median. The
    own median is the daemon's ``answer_us_median`` gauge from its final log line, the
    filter's its ``filter_us_median`` (None for a run before the daemon had it); None
    for a report measured before the daemon had the answer gauge.
    """
    if lat is None:
        return None
    found = []
    for name, c in lat["conditions"].items():
        core = (c.get("daemon") or {}).get("core") or {}
        if _as_started(c) and c["tracks"] and core.get("answer_us_median") is not None:
            found.append(
                (
                    core["answer_us_median"],
                    c["latency_us"].get("median_us"),
                    name,
                    core.get("filter_us_median"),
                )
            )
    if not found:
        return None
    own_median, probe_median, name, filter_median = max(found)
    return (
        name,
        float(own_median),
        float(probe_median),
        None if filter_median is None else float(filter_median),
    )


def _ingest_findings(doc: dict) -> list[dict]:
    pipe = _pipeline(doc)
    if pipe is None:
        return []
    items: list[dict] = []
    ing = _data(doc, "ingest")
    per_report = sum(
        v or 0.0
        for v in (
            part(pipe, "decode one datagram (ADSB_VEHICLE)"),
            part(pipe, "RTACore.handle(ADSB_VEHICLE)"),
            part(pipe, "TlogWriter.write (ADS-B record)"),
        )
    )
    if ing is not None and per_report:
        top = max(ing["steps"], key=int)
        step = ing["steps"][top]
        _fix(
            items,
            "What blocks this target: the setpoint latency, not the ingestion",
            0.0,
            "—",
            f"No datagram was lost up to {ing['max_lossless_rate'] or 0:,} msgs/s "
            f"(daemon CPU {100 * (step['peer_cpu_fraction'] or 0):.0f} % at {int(top):,}/s); "
            f"one report costs ~{per_report:.0f} µs end to end (decode, checks and geodesy, "
            f"buffered tlog), so one core could take ~{1e6 / per_report:,.0f}/s. The setpoint "
            f"median grew x{step.get('median_vs_lowest_rate') or 1:.2f} from the lowest rate; the "
            "p99 criterion fails at every rate because it fails without ADS-B load too "
            "(section 2).",
            "Fix the latency tail (daemon findings); then the reports below and handling "
            "the setpoint ahead of queued reports keep the median flat at high rates.",
            lead=True,
        )
    buffer = (_data(doc, "filter") or {}).get("pipeline", {}).get("udp_buffer")
    if ing is not None and buffer:
        lossy = [int(k) for k, v in ing["steps"].items() if not v["no_loss"]]
        held = buffer["datagrams_held"]
        rate = min(lossy) if lossy else max(int(k) for k in ing["steps"])
        worst = max(v["latency_us"].get("max_us", 0.0) for v in ing["steps"].values())
        _fix(
            items,
            "The socket's receive buffer",
            0.0,
            "—",
            f"The daemon's UDP socket holds {held:,} ADS-B-sized datagrams "
            f"({buffer['rcvbuf_bytes']:,} bytes of SO_RCVBUF granted for the 4 MiB asked): "
            f"at {rate:,} msgs/s that is {1000 * held / rate:.0f} ms of stall before the "
            "kernel drops reports"
            + (f" (the first losses came at {min(lossy):,} msgs/s" if lossy else " (")
            + f"; the slowest setpoint answer of the ramp took {worst / 1000:.1f} ms).",
            "On the vehicle, raise `net.core.rmem_max` to at least 4 MiB so that the "
            "daemon gets the buffer it asks for, and count `SO_RXQ_OVFL` drops.",
            lead=True,
        )
    decode = part(pipe, "decode one datagram (ADSB_VEHICLE)")
    if decode is not None:
        _fix(
            items,
            "Decoding overhead per report",
            decode * 0.4,
            "ADS-B report",
            f"{decode:.0f} µs to decode one ADSB_VEHICLE (see the decoding finding).",
            "As for the setpoint datagrams.",
        )
    return items


def _sim_findings(doc: dict) -> list[dict]:
    pipe = _pipeline(doc)
    sim = _data(doc, "sim")
    if pipe is None or sim is None:
        return []
    items: list[dict] = []
    steps = sim["flight_s"] * 50.0
    none = sim["in_process"]["none"]["median_wall_s"] / steps * 1e6
    c3bf = sim["in_process"]["c3bf"]["median_wall_s"] / steps * 1e6
    wire = part(pipe, "across_the_wire")
    msgs = part(pipe, "telemetry.step_messages")
    fly = part(pipe, "flight.fly")
    nominal = part(pipe, "flight.nominal")
    _fix(
        items,
        "Filter share of an rta sim step",
        (c3bf - none) * 0.6,
        "sim step (20 ms of flight)",
        f"A step costs {c3bf:.0f} µs with `c3bf` and {none:.0f} µs with `none`: the filter is "
        f"{c3bf - none:.0f} µs of it. 200x real time needs <= 100 µs per 20 ms step for "
        "everything, so even the loop without a filter is over budget: the target needs both "
        "a much cheaper filter step and a loop without message objects (next rows).",
        "The filter fixes above (estimate ~60 % of the filter's share).",
    )
    if msgs is not None and wire is not None:
        _fix(
            items,
            "MAVLink message objects inside rta sim",
            msgs + 6 * wire - 15.0,
            "sim step",
            f"`telemetry.step_messages` builds the step's messages ({msgs:.0f} µs) and "
            f"`across_the_wire` rounds each ({wire:.1f} µs x ~6), then the core re-reads "
            "their fields; none of that is needed without a wire.",
            "Give `RTACore` an entry that takes the own state, the setpoint and the traffic "
            "as arrays (rounded to float32 with one `astype` each) and use it from `rta sim`; "
            "keep the message path for the daemon (and one test that both agree).",
        )
    if fly is not None and nominal is not None:
        _fix(
            items,
            "Plant, metrics and controller",
            (fly + nominal) * 0.5,
            "sim step",
            f"`flight.fly` (two RK4 steps, clearances and path distance per physics step) "
            f"takes {fly:.0f} µs, `flight.nominal()` {nominal:.0f} µs.",
            "Compute clearances for all objects in one array operation; record the trace in "
            "preallocated arrays; keep the controller in scalar math.",
        )
    cli = sim["cli"]["c3bf"]["median_wall_s"] - sim["in_process"]["c3bf"]["median_wall_s"]
    _fix(
        items,
        "Interpreter start and imports (command line)",
        cli * 1e6 / steps,
        f"sim step ({cli:.2f} s per run, spread over the flight's steps)",
        f"`python -m rta sim` takes {cli:.2f} s longer than the in-process run: interpreter "
        "start and imports (pydantic, pymavlink's generated dialect, numpy, piqp). Not part "
        "of the in-process figure the target is judged on.",
        "Import pymavlink's dialect, plotting and pydantic-heavy modules lazily in the CLI.",
        aside=True,
    )
    return items


def _loopback_findings(doc: dict) -> list[dict]:
    pipe = _pipeline(doc)
    sim = _data(doc, "sim")
    if pipe is None or sim is None:
        return []
    items: list[dict] = []
    lb = sim["loopback"]
    steps = sim["flight_s"] * 50.0
    per_step = (lb["flight"]["median_wall_s"] - lb["startup"]["median_wall_s"]) / (steps - 50)
    _fix(
        items,
        "Process start-up",
        lb["startup"]["median_wall_s"] * 1e6 / steps,
        f"loopback step ({lb['startup']['median_wall_s']:.2f} s per run, spread over the steps)",
        f"A 1 s lockstep flight takes {lb['startup']['median_wall_s']:.2f} s: two interpreters "
        "importing numpy, piqp, pydantic and pymavlink, and the autopilot's pre-flight wait.",
        "Lazy imports (the autopilot already sends its first step as soon as it has a peer).",
    )
    prof = _data(doc, "profile")
    loop = None if prof is None else prof["profiles"].get("loopback (60 s flight, lockstep)")
    if loop and not loop.get("error"):
        rate = prof.get("rate_hz", 250)
        busy = {}
        for name, t in loop["processes"].items():
            who = "daemon" if "rta daemon" in name else "autopilot" if "autopilot" in name else None
            if who is None:
                continue
            busy_us = t["samples"] / rate / steps * 1e6
            write = sum(
                r["share"] for r in t["self"] if r["function"].startswith("UdpSocket.write")
            )
            busy[who] = (busy_us, write * busy_us)
        if busy:
            text = ", ".join(
                f"{who} busy ~{b:.0f} µs of it, {w:.0f} µs in `UdpSocket.write`"
                for who, (b, w) in busy.items()
            )
            _fix(
                items,
                "Wake-ups: one datagram per message",
                0.8 * sum(w for _, w in busy.values()),
                "loopback step",
                f"A lockstep step takes ~{per_step * 1e6:.0f} µs: {text} (profile, steady "
                "state; py-spy counts a process that is runnable but waiting for a CPU as "
                "busy, so on a loaded machine these are upper bounds). The autopilot sends "
                "5-6 datagrams per step; each `sendto` that wakes the peer is a system call "
                "and a wake-up, and the woken peer can take the CPU from the sender.",
                "Tried: sending each message as soon as it is built (no gain), and one "
                "datagram per step (several frames per datagram are legal and "
                "`scan_datagram` reads them): about 5 % faster in docs/optimisation.md's "
                "sixth round, not adopted because the fault relay of the tests drops, delays "
                "and thins datagrams one message each. What the wake-ups cost is mostly "
                "the cold CPU they wake: in lockstep both processes now busy-poll for a "
                "moment after each message on a machine with two CPUs (`mavio.busypoll`, "
                "2026-12-18), which keeps it warm.",
                aside=True,
            )
    _fix(
        items,
        "The daemon's answer on the critical path",
        (part(pipe, "RTACore.handle(ATTITUDE_TARGET)") or 0.0) * 0.5,
        "loopback step",
        "In lockstep the two processes take turns: every microsecond of the daemon's answer "
        "(see the daemon findings) is a microsecond of each step.",
        "The daemon and filter fixes above.",
    )
    return items


_BY_TARGET: dict[str, Callable[[dict], list[dict]]] = {
    "filter_1": _filter_findings,
    "filter_20": _filter_findings,
    "cvxpy": _filter_findings,
    "latency": _daemon_findings,
    "ingest": _ingest_findings,
    "sim": _sim_findings,
    "loopback": _loopback_findings,
}


def findings(doc: dict) -> dict[str, list[dict]]:
    """Ranked fixes per group of missed targets (filter, daemon, ingest, sim, loopback)."""
    missed = {row["key"] for row in targets(doc) if row["ok"] is False}
    groups = {
        "filter": ("filter_1", "filter_20", "cvxpy"),
        "latency": ("latency",),
        "ingest": ("ingest",),
        "sim": ("sim",),
        "loopback": ("loopback",),
    }
    out = {}
    for group, keys in groups.items():
        if not missed.intersection(keys):
            continue
        out[group] = _merge(_BY_TARGET[keys[0]](doc))
    return out
