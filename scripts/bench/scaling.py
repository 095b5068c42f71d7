"""Measurement 5: filter-step time against active barriers and against table size.

Two sweeps of ``c3bf`` steps, each interleaved: (a) ``K`` objects nearby out of a
table of ``K`` (``rta.max_barriers`` raised to 128 so all enter the QP), and (b) a
fixed 5 nearby out of tables of 5 to 5,000. Straight-line fits of the median against
``K`` (up to 20, and from 20 on: the dense QP grows faster than linearly) and against
the table size give the cost per nearby object and per far object; their ratio is the
evidence that cost grows with nearby traffic, not all traffic.
"""

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bench.filter_step import StepCase, measure_steps

__all__ = [
    "BARRIERS",
    "TABLE_SIZES",
    "QUICK_BARRIERS",
    "QUICK_TABLE_SIZES",
    "FIXED_NEARBY",
    "measure_scaling",
    "plot_scaling",
]

BARRIERS = (1, 2, 5, 10, 20, 35, 50, 75, 100)
TABLE_SIZES = (5, 10, 100, 500, 1000, 2000, 5000)
QUICK_BARRIERS = (1, 20, 100)
QUICK_TABLE_SIZES = (5, 1000, 5000)
FIXED_NEARBY = 5
MAX_BARRIERS = 128
#: The nearby-object fit is split here: the dense QP's cost grows faster than linearly.
SMALL_K = 20


def _fit(xs: Sequence[float], ys: Sequence[float]) -> dict:
    slope, intercept = np.polyfit(np.asarray(xs, float), np.asarray(ys, float), 1)
    return {"slope_us_per_object": float(slope), "intercept_us": float(intercept)}


def measure_scaling(
    barriers: Sequence[int], tables: Sequence[int], samples: int, warmup: int
) -> dict:
    """Both sweeps; medians, p99 and the PIQP share per point, and the two fits."""
    a = measure_steps([StepCase("c3bf", k, k) for k in barriers], samples, warmup, MAX_BARRIERS)
    b = measure_steps(
        [StepCase("c3bf", n, FIXED_NEARBY) for n in tables], samples, warmup, MAX_BARRIERS
    )

    def rows(result: dict, key: str) -> list[dict]:
        out = []
        for case in result["cases"].values():
            out.append(
                {
                    key: case["nearby"] if key == "nearby" else case["objects"],
                    "qp_rows": case["qp_rows"],
                    "status": case["status"] + (" (infeasible)" if case["infeasible"] else ""),
                    "median_us": case["step"]["median_us"],
                    "p10_us": case["step"].get("p10_us"),
                    "p90_us": case["step"]["p90_us"],
                    "p99_us": case["step"]["p99_us"],
                    "solver_median_us": case["solver"]["median_us"],
                }
            )
        return out

    by_barriers = rows(a, "nearby")
    by_table = rows(b, "objects")
    small = [r for r in by_barriers if r["nearby"] <= SMALL_K] or by_barriers
    large = [r for r in by_barriers if r["nearby"] >= SMALL_K]
    fit_k = _fit([r["nearby"] for r in small], [r["median_us"] for r in small])
    fit_large = (
        _fit([r["nearby"] for r in large], [r["median_us"] for r in large])
        if len(large) >= 2
        else None
    )
    fit_n = _fit([r["objects"] for r in by_table], [r["median_us"] for r in by_table])
    per_far = fit_n["slope_us_per_object"]
    per_near = fit_k["slope_us_per_object"]
    smallest, largest = by_table[0], by_table[-1]
    return {
        "samples": samples,
        "max_barriers": MAX_BARRIERS,
        "fixed_nearby": FIXED_NEARBY,
        "by_barriers": by_barriers,
        "by_table": by_table,
        "fit_barriers": fit_k,
        "fit_barriers_large": fit_large,
        "small_k": SMALL_K,
        "fit_table": fit_n,
        "near_to_far_cost_ratio": per_near / per_far if per_far > 0 else None,
        "table_growth": {
            "from_objects": smallest["objects"],
            "to_objects": largest["objects"],
            "median_ratio": largest["median_us"] / smallest["median_us"],
        },
    }


def plot_scaling(scaling: dict, path: Path) -> Path | None:
    """Two panels: time against nearby objects, and against table size; None without mpl.

    Lines are medians with a p10-p90 band (p99 is in the tables: on a shared machine it
    is mostly the machine).
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    panels = (
        (ax1, scaling["by_barriers"], "nearby", "objects nearby (obstacle rows in the QP)"),
        (
            ax2,
            scaling["by_table"],
            "objects",
            f"objects in the traffic table ({scaling['fixed_nearby']} of them nearby)",
        ),
    )
    for ax, rows, key, label in panels:
        x = [r[key] for r in rows]
        median = [r["median_us"] for r in rows]
        ax.plot(x, median, "o-", label="filter step, median")
        if all(r.get("p10_us") is not None for r in rows):
            ax.fill_between(
                x,
                [r["p10_us"] for r in rows],
                [r["p90_us"] for r in rows],
                alpha=0.2,
                label="filter step, p10-p90",
            )
        ax.plot(x, [r["solver_median_us"] for r in rows], "s--", label="PIQP share, median")
        ax.set_xlabel(label)
        ax.set_ylabel("time per filter step (µs)")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3, which="both")
        ax.legend()
    ax1.axhline(1000.0, color="grey", lw=0.8, ls=":")
    ax1.set_title("c3bf: cost against active barriers")
    ax2.set_xscale("log")
    ax2.set_title("c3bf: cost against traffic-table size")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
