"""Loop statistics: ring buffer window, percentiles, maxima and counters."""

from __future__ import annotations

import numpy as np
import pytest

from controller.loop_stats import LoopStats


def test_loop_stats_ring_and_summary() -> None:
    s = LoopStats(100.0, capacity=4)
    for i in range(10):
        s.record(lateness_s=i * 1e-6, compute_s=2 * i * 1e-6, overrun=(i == 9))
    s.add_skipped(3)
    out = s.summary()
    assert out["ticks"] == 10 and out["overruns"] == 1 and out["skipped"] == 3
    # percentiles over the last 4 ticks (6..9 us), max over the whole run
    assert out["lateness_p50_us"] == pytest.approx(7.5)
    assert out["lateness_max_us"] == pytest.approx(9.0)
    assert out["tick_compute_max_us"] == pytest.approx(18.0)
    assert "10 ticks" in s.format()
    empty = LoopStats(10.0).summary()
    assert empty["lateness_p99_us"] == 0.0
    with pytest.raises(ValueError, match="capacity"):
        LoopStats(10.0, capacity=0)


def test_percentiles_match_numpy_over_full_window() -> None:
    rng = np.random.default_rng(0)
    lat = rng.exponential(20e-6, 5000)
    comp = rng.exponential(50e-6, 5000)
    s = LoopStats(1000.0, capacity=8192)
    for a, b in zip(lat, comp, strict=True):
        s.record(float(a), float(b), overrun=False)
    out = s.summary()
    assert out["lateness_p99_us"] == pytest.approx(np.percentile(lat, 99) * 1e6)
    assert out["tick_compute_p50_us"] == pytest.approx(np.percentile(comp, 50) * 1e6)
    assert out["tick_compute_max_us"] == pytest.approx(comp.max() * 1e6)
    assert out["overruns"] == 0 and out["rate_hz"] == 1000.0


def test_record_does_not_allocate_new_buffers() -> None:
    s = LoopStats(100.0, capacity=16)
    before = (id(s._lateness_s), id(s._compute_s))
    for i in range(100):
        s.record(1e-6 * i, 1e-6, overrun=False)
    assert (id(s._lateness_s), id(s._compute_s)) == before
    with pytest.raises(ValueError, match="rate_hz"):
        LoopStats(0.0)
