"""Fixed-rate runner: read -> step -> write as `tick_fn(t_s, dt_s)` on a Clock.

Timeline (period T = 1/rate_hz, absolute deadlines d_k = t_start + k*T):

    d0        d1        d2        d3        d4
    |--tick-->|--tick------------------>|   |--tick-->
                        ^ overrun: ends after d2 -> d2 is skipped (counted), no catch-up burst;
                          the next tick runs at d3, with dt_s = d3 - d1 = 2T.

- Deadlines are absolute (`next += period`), so timing errors never accumulate.
- A wake-up later than one whole period skips every missed deadline (counted in `skipped`) and
  runs one tick at the newest deadline that has passed: never a burst of catch-up ticks.
- t_s passed to tick_fn is the wake-up time on the clock (== the deadline on a SimClock, so a
  lockstep run is exactly deterministic); dt_s is the time since the previous tick's t_s (one
  period for the first tick).
- `realtime=True`: request SCHED_FIFO (the result is reported in LoopStats.realtime_message,
  never an exception), freeze the GC after start-up and collect only in idle time.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

from controller.clock import Clock
from controller.loop_stats import LoopStats
from controller.realtime import GcGuard, request_sched_fifo, restore_scheduler

TickFn = Callable[[float, float], object]

MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 1000.0


class FixedRateRunner:
    """Runs tick_fn(t_s, dt_s) at rate_hz [Hz, 1..1000] on clock with absolute deadlines."""

    def __init__(
        self,
        clock: Clock,
        rate_hz: float,
        tick_fn: TickFn,
        *,
        realtime: bool = False,
        sched_priority: int = 50,
        stats_capacity: int = 65536,
    ) -> None:
        if isinstance(rate_hz, bool) or not isinstance(rate_hz, int | float):
            raise ValueError(f"rate_hz={rate_hz!r}: expected a number in "
                             f"[{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz")
        if not (math.isfinite(rate_hz) and MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ):
            raise ValueError(f"rate_hz={rate_hz!r}: expected a rate in "
                             f"[{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz")
        if not callable(tick_fn):
            raise ValueError(f"tick_fn={tick_fn!r}: expected a callable tick_fn(t_s, dt_s)")
        self.clock = clock
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.tick_fn = tick_fn
        self.realtime = bool(realtime)
        self.sched_priority = sched_priority
        self.stats = LoopStats(self.rate_hz, capacity=stats_capacity)
        self._stop = threading.Event()
        self.gc_guard: GcGuard | None = None

    def stop(self) -> None:
        """Ask the loop to stop after the current tick (thread-safe)."""
        self._stop.set()

    def run(
        self,
        *,
        max_ticks: int | None = None,
        duration_s: float | None = None,
        stop_when: Callable[[], bool] | None = None,
    ) -> LoopStats:
        """Run until stop(), max_ticks ticks, duration_s [s] of clock time or stop_when() is True.

        stop_when is evaluated after every tick. Returns the LoopStats of this run.
        """
        if max_ticks is not None and not (isinstance(max_ticks, int) and max_ticks >= 0):
            raise ValueError(f"max_ticks={max_ticks!r}: expected an integer >= 0 or None")
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f"duration_s={duration_s!r}: expected a finite time >= 0 s or None")
        self._stop.clear()
        stats = self.stats
        rt_result = None
        if self.realtime:
            rt_result = request_sched_fifo(self.sched_priority)
            self.gc_guard = GcGuard(min_slack_s=min(0.0005, 0.5 * self.period_s))
            stats.realtime_message = rt_result.message + "; GC frozen, collected in idle time"
        try:
            self._loop(stats, max_ticks, duration_s, stop_when)
        finally:
            if self.gc_guard is not None:
                self.gc_guard.exit()
            if rt_result is not None:
                restore_scheduler(rt_result)
        return stats

    def _loop(
        self,
        stats: LoopStats,
        max_ticks: int | None,
        duration_s: float | None,
        stop_when: Callable[[], bool] | None,
    ) -> None:
        clock = self.clock
        period = self.period_s
        tick_fn = self.tick_fn
        stop_event = self._stop
        guard = self.gc_guard
        if guard is not None:
            guard.enter()  # start-up is over: freeze what exists, no automatic GC from here
        t_start = clock.now()  # after the (slow) full collection, so it costs no deadline
        # the loop's limits, infinite when not given (one comparison per tick each)
        t_stop = math.inf if duration_s is None else t_start + duration_s + 1e-12
        tick_limit = math.inf if max_ticks is None else max_ticks
        k = 0  # index of the next deadline: deadline = t_start + k * period
        ticks = 0
        prev_t = t_start
        first = True
        while not stop_event.is_set():
            if ticks >= tick_limit:
                break
            deadline = t_start + k * period
            if deadline > t_stop:
                break
            if guard is not None:
                guard.collect_if_idle(deadline - clock.now())
            clock.sleep_until(deadline)
            t_wake = clock.now()
            lateness = t_wake - deadline
            if lateness >= period:
                missed = int((lateness + 1e-9) // period)
                k += missed
                stats.add_skipped(missed)
                deadline = t_start + k * period
                lateness = t_wake - deadline
                if deadline > t_stop:
                    break
            dt = period if first else t_wake - prev_t
            first = False
            tick_fn(t_wake, dt)
            t_done = clock.now()
            prev_t = t_wake
            stats.record(lateness, t_done - t_wake, t_done > deadline + period)
            ticks += 1
            k += 1
            if stop_when is not None and stop_when():
                break
