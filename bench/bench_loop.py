"""Real-time loop: the full controller against the in-process emulator on the wall clock.

At 100 Hz and 1 kHz, with `--realtime` on (SCHED_FIFO if permitted, GC frozen and collected in
idle time: controller.runner / controller.realtime) and off, a FixedRateRunner on the
MonotonicClock runs the SIL tick (emulator step, CAN read, controller step, CAN write, as
tools.sil does) for `seconds` of wall time. Baseline, in the same run and with the same
scheduling and sleep method: the same runner with an empty tick (a bare absolute-deadline
loop). Figure and baseline alternate in 1 s chunks (a burst of the host's load then hits both
alike); the SIL rig's clock is paused while the baseline runs, so the controller sees one
continuous run.

Rows: lateness p50 / p99 / max [us] and missed deadlines (overruns + skipped) per rate and
mode. Targets: 100 Hz realtime: 0 missed and lateness p99 <= 2x the bare loop's; 1 kHz
realtime: missed <= 0.1 % of the deadlines.
"""

from __future__ import annotations

from typing import Any

from bench.rig import PausableClock, SilRig
from bench.timing import Row, limit_row, ratio_row
from controller.clock import MonotonicClock
from controller.loop_stats import LoopStats
from controller.runner import FixedRateRunner

RATES_HZ = (100.0, 1000.0)
MAX_P99_RATIO_100HZ = 2.0
"""100 Hz realtime: lateness p99 at most this many times the bare loop's."""
MAX_MISSED_PCT_1KHZ = 0.1
"""1 kHz realtime: at most this share of deadlines missed [%]."""


def _missed(stats: LoopStats) -> int:
    return stats.overruns + stats.skipped


def _loop_pair(rate_hz: float, realtime: bool, seconds: float,
               chunks: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """(SIL loop summary, bare loop summary) of `seconds` each, in alternating chunks."""
    clock = PausableClock()
    rig = SilRig(clock, rate_hz)
    sil = FixedRateRunner(rig.clock, rate_hz, rig.tick, realtime=realtime)
    bare = FixedRateRunner(MonotonicClock(), rate_hz, lambda t_s, dt_s: None,
                           realtime=realtime)
    try:
        for _ in range(chunks):
            clock.resume()
            sil.run(duration_s=seconds / chunks)
            clock.pause()
            bare.run(duration_s=seconds / chunks)
    finally:
        rig.close()
    return ({**sil.stats.summary(), "missed": _missed(sil.stats)},
            {**bare.stats.summary(), "missed": _missed(bare.stats)})


def _rows(rate_hz: float, realtime: bool, s: dict[str, Any], b: dict[str, Any]) -> list[Row]:
    label = f"loop {rate_hz:g} Hz realtime {'on' if realtime else 'off'}"
    p99_target = MAX_P99_RATIO_100HZ if realtime and rate_hz == 100.0 else None
    rows = [ratio_row(f"{label}: lateness p50", s["lateness_p50_us"], b["lateness_p50_us"], "us"),
            ratio_row(f"{label}: lateness p99", s["lateness_p99_us"], b["lateness_p99_us"], "us",
                      p99_target),
            ratio_row(f"{label}: lateness max", s["lateness_max_us"], b["lateness_max_us"], "us")]
    deadlines = s["ticks"] + s["skipped"]
    bare_deadlines = b["ticks"] + b["skipped"]
    missed_pct = 100.0 * s["missed"] / max(deadlines, 1)
    bare_pct = 100.0 * b["missed"] / max(bare_deadlines, 1)
    if realtime and rate_hz == 100.0:
        rows.append(limit_row(f"{label}: missed deadlines", s["missed"], b["missed"],
                              "deadlines", 0))
    elif realtime:
        rows.append(limit_row(f"{label}: missed deadlines", missed_pct, bare_pct, "%",
                              MAX_MISSED_PCT_1KHZ))
    else:
        rows.append(ratio_row(f"{label}: missed deadlines", missed_pct, bare_pct, "%"))
    return rows


def results(quick: bool) -> list[Row]:
    """Lateness and missed-deadline rows at 100 Hz and 1 kHz, realtime on and off."""
    seconds, chunks = (1.0, 2) if quick else (30.0, 30)
    rows: list[Row] = []
    for rate_hz in RATES_HZ:
        for realtime in (True, False):
            s, b = _loop_pair(rate_hz, realtime, seconds, chunks)
            rows += _rows(rate_hz, realtime, s, b)
    return rows
