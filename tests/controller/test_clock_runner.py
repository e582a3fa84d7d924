"""Clocks and the fixed-rate runner: lockstep determinism, skipped cycles, stop conditions.

No wall-time assertions: the MonotonicClock is only checked for monotonicity and for
sleep_until returning at or after its deadline (a lower bound, never an upper one).
"""

from __future__ import annotations

import gc
import math
import threading

import pytest

from controller.clock import Clock, MonotonicClock, SimClock
from controller.realtime import GcGuard, request_sched_fifo, restore_scheduler
from controller.runner import FixedRateRunner


# ----------------------------------------------------------------------------- clocks
def test_sim_clock_advances_only_when_told() -> None:
    c = SimClock(1.5)
    assert c.now() == 1.5
    c.sleep_until(2.0)
    assert c.now() == 2.0
    c.sleep_until(1.0)  # never backwards
    assert c.now() == 2.0
    c.advance(0.25)
    assert c.now() == 2.25
    with pytest.raises(ValueError, match="dt_s"):
        c.advance(-1.0)
    with pytest.raises(ValueError, match="t0_s"):
        SimClock(math.inf)


def test_monotonic_clock_is_monotonic_and_sleep_until_reaches_deadline() -> None:
    c = MonotonicClock(busy_tail_s=0.0002)
    assert isinstance(c, Clock) and isinstance(SimClock(), Clock)
    t_prev = c.now()
    for _ in range(5):
        deadline = t_prev + 0.001
        c.sleep_until(deadline)
        t = c.now()
        assert t >= deadline
        t_prev = t
    c.sleep_until(c.now() - 1.0)  # past deadline: returns at once
    with pytest.raises(ValueError, match="busy_tail_s"):
        MonotonicClock(busy_tail_s=-0.1)


# ----------------------------------------------------------------------------- runner
class Recorder:
    """tick_fn that records (t_s, dt_s) and optionally burns simulated compute time."""

    def __init__(self, clock: SimClock | None = None, compute: dict[int, float] | None = None):
        self.calls: list[tuple[float, float]] = []
        self.clock = clock
        self.compute = compute or {}

    def __call__(self, t_s: float, dt_s: float) -> None:
        n = len(self.calls)
        self.calls.append((t_s, dt_s))
        if self.clock is not None and n in self.compute:
            self.clock.advance(self.compute[n])


@pytest.mark.parametrize("rate_hz", [0.5, 0.0, 1000.5, math.nan, "100", True])
def test_rate_validated(rate_hz: object) -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        FixedRateRunner(SimClock(), rate_hz, lambda t, dt: None)  # type: ignore[arg-type]


def test_sim_clock_exact_tick_count_and_times() -> None:
    clock = SimClock()
    rec = Recorder()
    stats = FixedRateRunner(clock, 100.0, rec).run(max_ticks=250)
    assert len(rec.calls) == 250
    assert [t for t, _ in rec.calls] == [k * 0.01 for k in range(250)]
    assert all(dt == pytest.approx(0.01, abs=1e-12) for _, dt in rec.calls)
    assert stats.ticks == 250 and stats.overruns == 0 and stats.skipped == 0
    s = stats.summary()
    assert s["lateness_max_us"] == 0.0 and s["tick_compute_max_us"] == 0.0
    assert clock.now() == pytest.approx(2.49)


def test_sim_clock_runs_are_deterministic() -> None:
    def one() -> list[tuple[float, float]]:
        clock = SimClock()
        rec = Recorder(clock, {10: 0.025, 40: 0.013})
        FixedRateRunner(clock, 1000.0, rec).run(duration_s=0.1)
        return rec.calls

    assert one() == one()


def test_overrun_skips_missed_cycles_without_burst() -> None:
    clock = SimClock()
    # tick 3 takes 2.5 periods: deadlines 0.04 and 0.05 pass while it runs
    rec = Recorder(clock, {3: 0.025})
    stats = FixedRateRunner(clock, 100.0, rec).run(max_ticks=8)
    times = [round(t, 9) for t, _ in rec.calls]
    # tick 4 runs late at the wake-up time 0.055 (deadline 0.05), then back on the grid
    assert times == [0.0, 0.01, 0.02, 0.03, 0.055, 0.06, 0.07, 0.08]
    gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
    assert min(gaps) >= 0.005 - 1e-12  # no burst: never two ticks back to back
    assert stats.skipped == 1 and stats.overruns == 1  # deadline 0.04 dropped
    assert rec.calls[4][1] == pytest.approx(0.025)
    assert stats.lateness_max_s == pytest.approx(0.005)
    assert stats.compute_max_s == pytest.approx(0.025)


def test_jumping_clock_counts_skips_exactly() -> None:
    class JumpClock(SimClock):
        """A clock that jumps forward 0.1 s on its 5th wake-up (e.g. a process stall)."""

        def __init__(self) -> None:
            super().__init__()
            self.sleeps = 0

        def sleep_until(self, t_s: float) -> None:
            super().sleep_until(t_s)
            self.sleeps += 1
            if self.sleeps == 5:
                self.advance(0.1)

    clock = JumpClock()
    rec = Recorder()
    stats = FixedRateRunner(clock, 100.0, rec).run(duration_s=0.3)
    assert stats.skipped == 10
    assert len(rec.calls) == 31 - 10
    assert stats.overruns == 0  # the stall happened while sleeping, not inside a tick
    late = [t for t, _ in rec.calls if t > 0.0395 and t < 0.15]
    assert late[0] == pytest.approx(0.14)


def test_stop_predicate_and_stop_call() -> None:
    clock = SimClock()
    rec = Recorder()
    runner = FixedRateRunner(clock, 50.0, rec)
    runner.run(stop_when=lambda: len(rec.calls) >= 7)
    assert len(rec.calls) == 7

    rec2 = Recorder()
    runner2 = FixedRateRunner(SimClock(), 50.0, lambda t, dt: (rec2(t, dt), t >= 0.1 and
                                                               runner2.stop()))
    stats = runner2.run()
    assert len(rec2.calls) == 6 and stats.ticks == 6


def test_duration_includes_both_ends() -> None:
    rec = Recorder()
    FixedRateRunner(SimClock(), 10.0, rec).run(duration_s=1.0)
    assert len(rec.calls) == 11


def test_run_arguments_validated() -> None:
    runner = FixedRateRunner(SimClock(), 10.0, lambda t, dt: None)
    with pytest.raises(ValueError, match="max_ticks"):
        runner.run(max_ticks=-1)
    with pytest.raises(ValueError, match="duration_s"):
        runner.run(duration_s=math.nan)


def test_realtime_on_sim_clock_reports_and_restores_gc() -> None:
    was_enabled = gc.isenabled()
    seen: list[bool] = []
    runner = FixedRateRunner(SimClock(), 100.0, lambda t, dt: seen.append(gc.isenabled()),
                             realtime=True)
    stats = runner.run(max_ticks=20)
    assert seen == [False] * 20  # no automatic GC inside the ticks
    assert gc.isenabled() == was_enabled
    assert "SCHED_FIFO" in stats.realtime_message and "GC frozen" in stats.realtime_message


def test_runner_on_monotonic_clock_from_another_thread_stop() -> None:
    clock = MonotonicClock()
    rec = Recorder()
    runner = FixedRateRunner(clock, 1000.0, rec)
    timer = threading.Timer(0.05, runner.stop)
    timer.start()
    stats = runner.run(max_ticks=100_000)
    timer.join()
    assert 1 <= stats.ticks < 100_000
    ts = [t for t, _ in rec.calls]
    assert ts == sorted(ts)
    assert stats.skipped + stats.ticks >= 1


# ----------------------------------------------------------------------------- realtime
def test_sched_fifo_request_never_raises() -> None:
    res = request_sched_fifo(10)
    assert isinstance(res.message, str) and res.message
    if res.ok:
        assert "granted" in res.message
        restore_scheduler(res)
    else:
        assert "normal scheduling" in res.message
    with pytest.raises(ValueError, match="priority"):
        request_sched_fifo(0)


def test_gc_guard_freezes_and_collects_only_with_slack() -> None:
    was_enabled = gc.isenabled()
    guard = GcGuard(min_slack_s=0.001, young_threshold=1)
    with guard:
        assert not gc.isenabled()
        junk = [[i] for i in range(100)]  # noqa: F841 - allocations to raise the gen-0 count
        assert guard.collect_if_idle(0.0001) is False
        assert guard.collect_if_idle(0.01) is True
    assert gc.isenabled() == was_enabled
    assert guard.collections == 1


def test_sched_fifo_not_permitted_gives_clear_message(monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    def refuse(*_args: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    res = request_sched_fifo(50)
    assert not res.ok
    assert "not permitted" in res.message and "normal scheduling" in res.message
    stats = FixedRateRunner(SimClock(), 100.0, lambda t, dt: None, realtime=True).run(max_ticks=3)
    assert "not permitted" in stats.realtime_message and stats.ticks == 3
