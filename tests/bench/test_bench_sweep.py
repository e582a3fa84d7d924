"""bench/bench_sweep.py: the sweep-scaling row has the suite's shape and a consistent verdict."""

from __future__ import annotations

from bench import bench_sweep


def test_sweep_scaling_row_shape_and_verdict() -> None:
    row, cpu = bench_sweep.measure(rounds=1, runs=2)
    keys = {"name", "figure", "unit", "baseline", "ratio", "target", "meets"}
    assert set(row) == keys and set(cpu) == keys
    assert cpu["meets"] is None and cpu["target"] is None  # informative row
    assert cpu["figure"] > 0 and cpu["ratio"] == cpu["figure"] / cpu["baseline"]
    assert row["unit"] == "runs/s" and row["figure"] > 0 and row["baseline"] > 0
    assert row["ratio"] == row["figure"] / row["baseline"]
    assert row["meets"] == (row["ratio"] >= bench_sweep.TARGET_RATIO)
    assert row["target"] == "ratio >= 1.8"
