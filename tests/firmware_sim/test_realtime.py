"""The real-time loop on a fake clock: absolute deadlines, missed cycles counted, status lines."""

from __future__ import annotations

import math

import pytest

from firmware_sim.realtime import loop_period_s, run_realtime
from firmware_sim.scenario import Scenario
from tests.firmware_sim.harness import Harness


class FakeClock:
    """A clock that only moves when the loop sleeps (or a test says a step was slow)."""

    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


def test_loop_keeps_sim_time_equal_to_wall_time_and_counts_missed_cycles() -> None:
    """A 60 ms stall at 200 Hz: 11 missed periods, sim time still follows the clock."""
    h = Harness(Scenario())
    try:
        clock = FakeClock()
        lines: list[str] = []
        real_step = h.sim.step

        def slow_step(dt: float) -> None:
            real_step(dt)
            if 1.0 <= h.sim.t_s < 1.0 + dt:
                clock.t += 0.060  # one iteration took 60 ms

        h.sim.step = slow_step  # type: ignore[method-assign]
        stats = run_realtime(h.sim, 200.0, lambda: False, duration_s=3.0, emit=lines.append,
                             clock=clock.now, sleep=clock.sleep)
        assert stats.period_s == pytest.approx(0.005)
        assert stats.missed == 11
        assert h.sim.t_s == pytest.approx(3.0)
        assert clock.t - 100.0 == pytest.approx(3.0, abs=0.0051)
        assert len(lines) == 3 and lines[0].startswith("t=    1.0s state=OK")
    finally:
        h.close()


def test_loop_period_is_whole_microseconds_and_bad_rates_are_refused() -> None:
    """300 Hz -> 3333 us, 1 kHz -> 1 ms; 2 kHz and sub-microsecond steps are refused."""
    h = Harness(Scenario())
    try:
        assert loop_period_s(h.sim, 300.0) == pytest.approx(0.003333)
        assert loop_period_s(h.sim, 1000.0) == pytest.approx(0.001)
        assert loop_period_s(h.sim, 100.0) == pytest.approx(h.sim.h_s)  # one 10 ms tick
        with pytest.raises(ValueError, match="rate = 2000.0 Hz"):
            loop_period_s(h.sim, 2000.0)
        with pytest.raises(ValueError, match=r"dt_s = 1\.5e-07"):
            h.sim.step(1.5e-7)
        with pytest.raises(ValueError, match=r"dt_s = -0\.01"):
            h.sim.step(-0.01)
        h.sim.step(0.0015)  # inside a substep: allowed (the plant piece is split)
        assert h.sim.t_s == pytest.approx(0.0015)
    finally:
        h.close()


def test_stop_request_ends_the_loop() -> None:
    """should_stop() is polled every iteration."""
    h = Harness(Scenario())
    try:
        clock = FakeClock()
        stats = run_realtime(h.sim, 100.0, lambda: h.sim.t_s >= 0.5, emit=lambda _: None,
                             clock=clock.now, sleep=clock.sleep)
        assert h.sim.t_s == pytest.approx(0.5)
        assert stats.cycles == 50
    finally:
        h.close()


def test_step_checks_every_new_dt_also_after_a_good_one() -> None:
    """step() checks a dt once and reuses it; a different (bad) dt later is still refused."""
    h = Harness(Scenario())
    try:
        h.sim.step(0.01)
        h.sim.step(0.01)
        with pytest.raises(ValueError, match=r"dt_s = 0\.0"):
            h.sim.step(0.0)
        with pytest.raises(ValueError, match=r"dt_s = nan"):
            h.sim.step(math.nan)
        h.sim.step(0.005)
        h.sim.step(0.01)
        assert h.sim.t_s == pytest.approx(0.035)
    finally:
        h.close()
