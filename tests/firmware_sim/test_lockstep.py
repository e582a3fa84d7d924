"""firmware_sim.lockstep: the due times of a sensor stream."""

from __future__ import annotations

import itertools

import pytest

from firmware_sim.lockstep import due_times_us


@pytest.mark.parametrize("rate_hz", [100.0, 50.0, 15.0, 7.0, 3.3])
def test_due_times_are_k_periods_rounded_without_drift(rate_hz: float) -> None:
    period_us = 1e6 / rate_hz
    got = list(itertools.islice(due_times_us(rate_hz), 20000))
    assert got == [round(k * period_us) for k in range(1, 20001)]
    assert all(type(t) is int for t in got[:5])


def test_whole_microsecond_period_steps_by_the_period() -> None:
    assert list(itertools.islice(due_times_us(100.0), 4)) == [10000, 20000, 30000, 40000]
    assert list(itertools.islice(due_times_us(15.0), 3)) == [66667, 133333, 200000]
