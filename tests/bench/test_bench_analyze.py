"""bench/bench_analyze.py: its rows have the suite's shape and a consistent verdict."""

from __future__ import annotations

from bench import bench_analyze


def test_analyze_rows_shape_and_verdict() -> None:
    rows = bench_analyze.measure(ticks=2000, write_ticks=300, verbose=False)
    keys = {"name", "figure", "unit", "baseline", "ratio", "target", "meets"}
    assert [set(r) for r in rows] == [keys, keys]
    for r in rows:
        assert r["figure"] > 0 and r["baseline"] > 0
        assert r["ratio"] == r["figure"] / r["baseline"]
    analyse, write = rows
    assert analyse["unit"] == "msg/s" and write["unit"] == "ticks/s"
    assert analyse["meets"] == (analyse["ratio"] >= bench_analyze.TARGET_RATIO)
    assert write["meets"] == (write["ratio"] >= 1.0)
