"""The benchmark suite's report: structure of bench/results.json and of its rows (no timings).

A quick run of the fast `can` module through `python -m bench` checks the command end to end;
the verdict logic of the row builders and of the real-time loop rows is checked on given
figures, so no test depends on how fast this machine is.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bench import bench_loop, suite
from bench.timing import limit_row, percentile, ratio_row

ROOT = Path(__file__).resolve().parents[2]
ROW_KEYS = {"name", "figure", "unit", "baseline", "ratio", "target", "meets"}


def test_quick_can_run_writes_the_documented_report(tmp_path: Path) -> None:
    out = tmp_path / "results.json"
    proc = subprocess.run([sys.executable, "-m", "bench", "--quick", "--only", "can",
                           "--json", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert {"machine", "versions", "results"} <= set(doc)
    assert {"cpu", "cores", "os"} <= set(doc["machine"])
    assert {"python", "numpy", "filterpy", "cantools", "python-can", "pymavlink"} <= set(
        doc["versions"])
    rows = doc["results"]
    assert rows and all(set(r) == ROW_KEYS for r in rows)
    names = [r["name"] for r in rows]
    assert any(n.startswith("can encode+E2E") for n in names)
    assert any(n.startswith("can decode+E2E") for n in names)
    for r in rows:
        assert r["figure"] > 0 and r["baseline"] > 0
        assert r["ratio"] == pytest.approx(r["figure"] / r["baseline"], rel=1e-3)
        assert (r["target"] is None) == (r["meets"] is None)
    table = proc.stdout.splitlines()
    assert table[0] == "| figure | value | baseline | ratio | target | verdict |"
    assert len([line for line in table if line.startswith("| can ")]) == len(
        [n for n in names if n.startswith("can ")])


def test_unknown_module_is_a_one_line_error_with_exit_code_2(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "bench", "--only", "nosuch", "--json",
                           str(tmp_path / "r.json")], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "nosuch" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_every_suite_module_exposes_results() -> None:
    import importlib

    names = suite.available()
    assert {"can", "tick", "loop"} <= set(names)
    for name in names:
        module = importlib.import_module(f"bench.bench_{name}")
        assert callable(module.results)


def test_row_builders_compute_ratio_and_verdict() -> None:
    assert ratio_row("a", 3.0, 2.0, "us", 1.5) == {
        "name": "a", "figure": 3.0, "unit": "us", "baseline": 2.0, "ratio": 1.5,
        "target": "ratio <= 1.5", "meets": True}
    assert ratio_row("b", 3.1, 2.0, "us", 1.5)["meets"] is False
    assert ratio_row("c", 3.0, 2.0, "us")["meets"] is None
    assert limit_row("d", 0, 3, "deadlines", 0)["meets"] is True
    assert limit_row("e", 0.2, 0.0, "%", 0.1) == {
        "name": "e", "figure": 0.2, "unit": "%", "baseline": 0.0, "ratio": None,
        "target": "figure <= 0.1 %", "meets": False}
    assert percentile([5.0, 1.0, 3.0, 2.0, 4.0], 50) == 3.0
    assert percentile([1.0, 2.0], 100) == 2.0


def _summary(p50: float, p99: float, mx: float, ticks: int, missed: int,
             skipped: int = 0) -> dict[str, float | int]:
    return {"lateness_p50_us": p50, "lateness_p99_us": p99, "lateness_max_us": mx,
            "ticks": ticks, "skipped": skipped, "missed": missed}


def test_loop_rows_apply_the_targets_of_the_issue() -> None:
    rows = bench_loop._rows(100.0, True, _summary(8, 30, 90, 3000, 0),
                            _summary(6, 20, 80, 3000, 0))
    by = {r["name"].split(": ")[1]: r for r in rows}
    assert set(by) == {"lateness p50", "lateness p99", "lateness max", "missed deadlines"}
    assert all(set(r) == ROW_KEYS for r in rows)
    assert by["lateness p99"]["target"] == "ratio <= 2" and by["lateness p99"]["meets"] is True
    assert by["missed deadlines"]["meets"] is True
    late = bench_loop._rows(100.0, True, _summary(8, 50, 90, 3000, 1), _summary(6, 20, 80, 3000, 0))
    assert [r["meets"] for r in late if r["target"]] == [False, False]
    khz = bench_loop._rows(1000.0, True, _summary(2, 4, 200, 29990, 20, 10),
                           _summary(1, 3, 100, 30000, 0))
    missed = khz[-1]
    assert missed["unit"] == "%" and missed["figure"] == pytest.approx(100 * 20 / 30000)
    assert missed["meets"] is True
    off = bench_loop._rows(1000.0, False, _summary(2, 4, 200, 3000, 300),
                           _summary(1, 3, 100, 3000, 0))
    assert all(r["meets"] is None for r in off)


def test_recorded_rig_run_replays_into_a_fresh_controller() -> None:
    """bench_tick.record_run (used to replay a run into parts of the controller) is faithful."""
    from bench.bench_tick import record_run
    from bench.rig import fresh_controller

    records, cfg, prior, phases, rig = record_run("diffdrive")
    assert rig.docked_at_s is not None and phases[-1] == "DOCKED"
    assert len(records) == len(phases)
    ctrl = fresh_controller(cfg, prior)
    assert [ctrl.step(m, t_s, dt_s).telemetry.phase.name for m, t_s, dt_s in records] == phases


def test_readme_section_is_rewritten_from_the_report_only() -> None:
    from bench import readme

    doc = {"machine": {"cpu": "CPU X", "cores": 2, "os": "OS Y", "load_average_before": [3.0],
                       "load_average_after": [0.5], "sched_fifo": "granted"},
           "versions": {"python": "3.11"}, "run": {"utc": "2026-01-01T00:00:00Z"},
           "results": [ratio_row("SIL tick x", 4.0, 1.0, "us", 3.5),
                       ratio_row("can y", 1.0, 1.0, "us", 1.5)]}
    text = "# t\n\n## Performance\n\nold table\n\n## Design\n\nkept\n"
    out = readme.update(text, doc)
    assert out.startswith("# t\n\n## Performance\n") and out.endswith("## Design\n\nkept\n")
    assert "old table" not in out
    assert "| SIL tick x | 4 us | 1 us | 4 | ratio <= 3.5 | MISSES |" in out
    assert "CPU X" in out and "load average 3.0" in out
    assert "do not meet their target yet: SIL tick x." in out.replace("\n", " ")
    assert readme.update(out, doc) == out  # idempotent


def test_the_tick_row_times_its_baseline_inside_the_run() -> None:
    """bench_tick._interleaved_run: a baseline block (warm-up + timed calls) after every
    BASELINE_EVERY_TICKS ticks, timed apart from the ticks."""
    from bench import bench_tick

    calls = []
    tick_us, base_us = bench_tick._interleaved_run("diffdrive", 2.5, lambda: calls.append(1))
    blocks = 251 // bench_tick.BASELINE_EVERY_TICKS  # ticks at 0 .. 2.5 s, 100 Hz
    assert len(calls) == blocks * (bench_tick.BASELINE_WARMUP_CALLS
                                   + bench_tick.BASELINE_BLOCK_CALLS)
    assert tick_us > 0.0 and base_us > 0.0
