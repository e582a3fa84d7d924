"""Loop statistics of the fixed-rate runner: wake-up lateness and tick compute time [us].

Samples go into preallocated numpy ring buffers (no allocation per tick); percentiles are
computed over the newest `capacity` ticks when asked, maxima and counters over the whole run.
"""

from __future__ import annotations

import math

import numpy as np

_US = 1e6


class LoopStats:
    """Ring-buffered per-tick timing of a fixed-rate loop plus overrun / skip counters.

    lateness = wake-up time - deadline [s]; compute = tick_fn duration [s]; an overrun is a tick
    that ended after the next deadline; skipped counts deadlines dropped without a tick.
    """

    def __init__(self, rate_hz: float, capacity: int = 65536) -> None:
        if not (isinstance(capacity, int) and capacity >= 1):
            raise ValueError(f"capacity={capacity!r}: expected an integer >= 1")
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz={rate_hz!r}: expected a rate > 0 Hz")
        self.rate_hz = float(rate_hz)
        self.capacity = capacity
        self._lateness_s = np.zeros(capacity)
        self._compute_s = np.zeros(capacity)
        self._i = 0
        self.ticks = 0
        self.overruns = 0
        self.skipped = 0
        self.lateness_max_s = 0.0
        self.compute_max_s = 0.0
        self.realtime_message = ""

    def record(self, lateness_s: float, compute_s: float, overrun: bool) -> None:
        """Store one tick's wake-up lateness [s] and compute time [s]; count an overrun."""
        i = self._i
        self._lateness_s[i] = lateness_s
        self._compute_s[i] = compute_s
        self._i = 0 if i + 1 == self.capacity else i + 1
        self.ticks += 1
        if lateness_s > self.lateness_max_s:
            self.lateness_max_s = lateness_s
        if compute_s > self.compute_max_s:
            self.compute_max_s = compute_s
        if overrun:
            self.overruns += 1

    def add_skipped(self, n: int) -> None:
        """Count n deadlines that were skipped (missed cycles, never caught up)."""
        self.skipped += n

    def _window(self, buf: np.ndarray) -> np.ndarray:
        n = min(self.ticks, self.capacity)
        return buf[:n]

    def summary(self) -> dict[str, float | int | str]:
        """Summary dict: ticks, overruns, skipped, lateness_/tick_compute_ p50/p99/max [us]."""
        out: dict[str, float | int | str] = {
            "rate_hz": self.rate_hz,
            "ticks": self.ticks,
            "overruns": self.overruns,
            "skipped": self.skipped,
        }
        for name, buf, mx in (
            ("lateness", self._lateness_s, self.lateness_max_s),
            ("tick_compute", self._compute_s, self.compute_max_s),
        ):
            w = self._window(buf)
            if w.size:
                p50, p99 = np.percentile(w, (50.0, 99.0))
                out[f"{name}_p50_us"] = float(p50) * _US
                out[f"{name}_p99_us"] = float(p99) * _US
                out[f"{name}_max_us"] = mx * _US
            else:
                out[f"{name}_p50_us"] = 0.0
                out[f"{name}_p99_us"] = 0.0
                out[f"{name}_max_us"] = 0.0
        out["realtime"] = self.realtime_message
        return out

    def format(self) -> str:
        """Human-readable one-paragraph summary of the loop timing."""
        s = self.summary()
        text = (
            f"loop {s['rate_hz']:.0f} Hz: {s['ticks']} ticks, {s['overruns']} overruns, "
            f"{s['skipped']} skipped | lateness p50/p99/max "
            f"{s['lateness_p50_us']:.1f}/{s['lateness_p99_us']:.1f}/{s['lateness_max_us']:.1f} us"
            f" | tick compute p50/p99/max {s['tick_compute_p50_us']:.1f}/"
            f"{s['tick_compute_p99_us']:.1f}/{s['tick_compute_max_us']:.1f} us"
        )
        if self.realtime_message:
            text += f" | {self.realtime_message}"
        return text
