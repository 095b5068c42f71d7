"""Timing primitives: interleaved (round-robin) sampling and distribution summaries.

The machines these benchmarks run on are shared and noisy, so variants that are
compared with each other are timed *interleaved*: one sample (or one block of
consecutive samples) of every variant per round, the order rotated each round, so
that a burst of machine noise hits all variants alike. Every sample is one call
timed with :func:`time.perf_counter_ns`.
"""

import gc
import time
from collections.abc import Callable, Mapping, Sequence

import numpy as np

__all__ = ["summarize", "round_robin", "timer_floor_ns", "ratio"]


def summarize(samples_ns: Sequence[int] | np.ndarray) -> dict:
    """p10, median, p90, p99, max, mean and min of samples in nanoseconds, in microseconds."""
    a = np.asarray(samples_ns, dtype=float) / 1e3
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "p10_us": float(np.percentile(a, 10)),
        "median_us": float(np.median(a)),
        "p90_us": float(np.percentile(a, 90)),
        "p99_us": float(np.percentile(a, 99)),
        "max_us": float(a.max()),
        "mean_us": float(a.mean()),
        "min_us": float(a.min()),
    }


def round_robin(
    variants: Mapping[str, Callable[[], object]], samples: int, warmup: int, block: int = 1
) -> dict[str, np.ndarray]:
    """Time each variant ``samples`` times, interleaved; returns nanoseconds per variant.

    Parameters
    ----------
    variants : mapping of str to callable
        Zero-argument callables; each call is one sample.
    samples : int
        Timed calls per variant.
    warmup : int
        Untimed rounds first (solver set-up, caches, lazy imports).
    block : int
        Consecutive calls of one variant per round (each timed): 1 alternates call by
        call, so every call runs after the other variants' calls (cold caches); more
        lets a variant run as it would in a loop of its own.
    """
    names = list(variants)
    calls = [variants[n] for n in names]
    for _ in range(warmup):
        for call in calls:
            call()
    gc.collect()
    out = np.zeros((len(calls), samples), dtype=np.int64)
    clock = time.perf_counter_ns
    count = len(calls)
    for r, first in enumerate(range(0, samples, block)):
        last = min(first + block, samples)
        for k in range(count):
            j = (r + k) % count
            call = calls[j]
            for i in range(first, last):
                t0 = clock()
                call()
                out[j, i] = clock() - t0
    return {n: out[j] for j, n in enumerate(names)}


def timer_floor_ns(samples: int = 2000) -> float:
    """Median cost of timing an empty call (ns): the resolution floor of these numbers."""
    return float(np.median(round_robin({"noop": lambda: None}, samples, 10)["noop"]))


def ratio(numerator: float | None, denominator: float | None) -> float | None:
    """``numerator / denominator``, or None when either is missing or the denominator is 0."""
    if numerator is None or denominator is None or denominator == 0:
        return None
    return float(numerator) / float(denominator)
