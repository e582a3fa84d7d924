"""The one set of timing helpers of the suite: interleaved repeats, medians, percentiles, rows.

Every figure is compared with a baseline measured in the same run, and figure and baseline are
measured in alternating rounds (`interleaved`), so a change of the machine's load hits both;
the reported value is the median over the rounds. Compute figures are CPU time of this thread
(`cpu_s`, CLOCK_THREAD_CPUTIME_ID): on a shared machine the time other processes hold the core
does not count, which wall time would add at random (the real-time loop rows are wall time, as
lateness must be). A result row is the dict that bench/results.json stores: name, figure, unit,
baseline, ratio, target, meets.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

Row = dict[str, Any]
"""One result row: {"name", "figure", "unit", "baseline", "ratio", "target", "meets"}."""


cpu_s = time.thread_time
"""CPU time of the calling thread [s] (a syscall of ~1-3 us on a VM: time blocks, not calls)."""


def clock_overhead_s(samples: int = 201) -> float:
    """Median cost of one cpu_s() reading [s] (subtracted from per-call timings)."""
    d = []
    for _ in range(samples):
        t0 = cpu_s()
        d.append(cpu_s() - t0)
    return statistics.median(d)


def mean_call_us(fn: Callable[[], object], calls: int) -> float:
    """Mean CPU time of one fn() [us] over `calls` back-to-back calls."""
    t0 = cpu_s()
    for _ in range(calls):
        fn()
    return (cpu_s() - t0) / calls * 1e6


def interleaved(fns: dict[str, Callable[[], object]], rounds: int,
                calls: int) -> dict[str, float]:
    """Median over `rounds` of each fn's mean call time [us]; the fns alternate every round."""
    for fn in fns.values():  # warm-up (first-call caches, lazy imports)
        fn()
    samples: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            samples[name].append(mean_call_us(fn, calls))
    return {name: statistics.median(s) for name, s in samples.items()}


def percentile(samples: Sequence[float], q: float) -> float:
    """Percentile q (0..100) of samples, nearest rank on the sorted values (no interpolation)."""
    if not samples:
        raise ValueError("samples = []: expected at least one sample")
    s = sorted(samples)
    k = min(len(s) - 1, max(0, round(q / 100.0 * (len(s) - 1))))
    return s[k]


def median_of(values: Sequence[float]) -> float:
    """Median of per-repeat values (the figure a suite row reports)."""
    return statistics.median(values)


def ratio_row(name: str, figure: float, baseline: float, unit: str,
              max_ratio: float | None = None) -> Row:
    """Row whose verdict is figure / baseline <= max_ratio (None: informative, no target)."""
    ratio = figure / baseline if baseline > 0 else None
    meets = None if max_ratio is None or ratio is None else ratio <= max_ratio
    return {"name": name, "figure": figure, "unit": unit, "baseline": baseline, "ratio": ratio,
            "target": None if max_ratio is None else f"ratio <= {max_ratio:g}", "meets": meets}


def limit_row(name: str, figure: float, baseline: float, unit: str, max_figure: float) -> Row:
    """Row whose verdict is the figure itself <= max_figure (e.g. missed deadlines)."""
    ratio = figure / baseline if baseline > 0 else None
    return {"name": name, "figure": figure, "unit": unit, "baseline": baseline, "ratio": ratio,
            "target": f"figure <= {max_figure:g} {unit}", "meets": figure <= max_figure}
