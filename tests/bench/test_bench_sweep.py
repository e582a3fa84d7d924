"""bench/bench_sweep.py: the sweep-scaling row has the suite's shape and a consistent verdict."""

from __future__ import annotations

from bench import bench_sweep


def test_sweep_scaling_row_shape_and_verdict() -> None:
    row = bench_sweep.measure(rounds=1, runs=2)
    assert set(row) == {"name", "figure", "unit", "baseline", "ratio", "target", "meets"}
    assert row["unit"] == "runs/s" and row["figure"] > 0 and row["baseline"] > 0
    assert row["ratio"] == row["figure"] / row["baseline"]
    assert row["meets"] == (row["ratio"] >= bench_sweep.TARGET_RATIO)
    assert row["target"] == "ratio >= 1.8"
