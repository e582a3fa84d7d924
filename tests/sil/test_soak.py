"""A short soak (5 simulated minutes) of dock/undock cycles with noise and random faults; the
full hour is `dockpilot soak` (docs/reliability.md). The memory check is shown to catch a
deliberate leak, and its two readings (heap, trace windows) to see what they claim to see."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import tools.soak_cmd
from tools.soak_cmd import MEMORY_LIMIT_B, MemoryPlan, judge_cycles, random_faults, run_soak
from tools.soak_memory import heap_reading, heap_reading_available

RATE_HZ = 100.0  # the default scenario's control rate: one probe call per tick


def test_five_minute_soak_holds_every_check() -> None:
    res = run_soak(300.0, seed=3)
    print(f"\nsoak: {res['cycles']} cycles, docked {res['docked']}, stopped {res['stopped']} "
          f"{res['stop_reasons']}, memory growth {res['memory_growth_b']} B "
          f"({res['memory_growth_blocks']} blocks), windows "
          f"{[w['growth_b'] for w in res['trace_windows']]} B, "
          f"{res['fault_events']} fault events, wall {res['wall_time_s']:.1f} s")
    assert res["checks"] and all(res["checks"].values()), res["checks"]
    assert res["memory_growth_b"] <= MEMORY_LIMIT_B
    plan = MemoryPlan.for_run(300.0)
    assert [r["t_s"] for r in res["heap_readings"]] == pytest.approx(
        [plan.warmup_s, plan.end_s], abs=0.011)
    assert [w["window"] for w in res["trace_windows"]] == ["after warm-up", "end of run"]
    assert res["cycles"] >= 10 and res["fault_events"] >= 2
    assert res["docked"] + res["stopped"] >= res["cycles"]


def test_a_deliberate_leak_fails_the_memory_check_and_is_named_by_both_windows() -> None:
    leaked: list[bytes] = []

    def leak(t_s: float, meas: Any, out: Any, truth: Any) -> None:
        leaked.append(bytes(100))  # ~150 B a tick: ~1.6 MB over the 108 s after the warm-up

    sim_time_s = 120.0
    res = run_soak(sim_time_s, seed=3, observer=leak)
    assert not res["passed"] and not res["checks"]["memory_growth_ok"]
    assert res["memory_growth_b"] > MEMORY_LIMIT_B
    others = {k: v for k, v in res["checks"].items() if k != "memory_growth_ok"}
    assert all(others.values()), others  # the leak fails the memory check and nothing else
    window_ticks = MemoryPlan.for_run(sim_time_s).window_s * RATE_HZ
    for w in res["trace_windows"]:
        sites = {s["site"]: s for s in w["top_sites"]}
        here = [s for site, s in sites.items() if site.startswith(__file__)]
        assert here, (w["window"], list(sites))
        assert abs(here[0]["blocks"] - window_ticks) <= 1  # one leaked object per tick


def test_heap_reading_sees_small_objects_and_large_buffers() -> None:
    assert heap_reading_available()  # CPython on glibc >= 2.33, as on the project's machines
    n, small_b = 20_000, 133  # bytes(100): 33 B of header + 100 B, one pymalloc block each
    r0 = heap_reading(0.0)
    small = [bytes(100) for _ in range(n)]
    large = np.ones(250_000)  # 2 MB from malloc
    r1 = heap_reading(1.0)
    del small, large
    r2 = heap_reading(2.0)
    # 10 % of slack for whatever other threads of the test process allocate meanwhile
    assert r1.pymalloc_b - r0.pymalloc_b >= 0.9 * n * small_b, (r0, r1)
    assert r1.blocks - r0.blocks >= 0.9 * n, (r0, r1)
    assert r1.malloc_b - r0.malloc_b >= 0.9 * 2_000_000, (r0, r1)
    assert r1.total_b - r2.total_b >= 0.9 * (n * small_b + 2_000_000), (r1, r2)


def test_without_heap_readings_the_whole_run_is_traced(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tools.soak_cmd, "heap_reading_available", lambda: False)
    res = run_soak(30.0, seed=3)
    assert res["method"].startswith("tracemalloc over the whole run")
    assert [w["window"] for w in res["trace_windows"]] == ["whole run"]
    assert res["checks"]["memory_growth_ok"] and 0 < res["memory_growth_b"] <= MEMORY_LIMIT_B


@pytest.mark.parametrize("sim_time_s", [30.0, 300.0, 3600.0])
def test_the_memory_plan_reads_after_the_warm_up_in_order(sim_time_s: float) -> None:
    plan = MemoryPlan.for_run(sim_time_s)
    times = [t for t, _ in plan.events()]
    assert times == sorted(times) and times[-1] < sim_time_s
    actions = dict((a, t) for t, a in plan.events())
    assert actions["heap_start"] == actions["w1_start"] == plan.warmup_s
    assert actions["w1_end"] < actions["w2_start"]  # two separate windows
    assert actions["w2_end"] == actions["heap_end"] == plan.end_s


def test_random_faults_are_seeded_and_spread_over_the_run() -> None:
    spec, events = random_faults(7, 3600.0)
    assert (spec, events) == random_faults(7, 3600.0)
    assert 20 <= len(events) <= 100
    assert spec.startswith("loss=0.02,dup=0.005,") and all(b <= 3600.0 for _, b, _ in events)


def test_a_stop_without_a_fault_in_its_cycle_is_unexplained() -> None:
    cycles = [{"cycle": 0, "t_start_s": 0.0, "docked": True, "undocked": True, "reason": "",
               "stop_speed_mps": None},
              {"cycle": 1, "t_start_s": 20.0, "docked": False, "undocked": False,
               "reason": "safe stop timed out", "stop_speed_mps": 0.0}]
    assert judge_cycles(cycles, [(5.0, 6.0, "outage")])["unexplained_failures"] == [
        {"cycle": 1, "reason": "safe stop timed out"}]
    assert judge_cycles(cycles, [(25.0, 26.0, "outage")])["unexplained_failures"] == []
    moving = [dict(cycles[1], stop_speed_mps=0.4)]
    assert judge_cycles(moving, [(25.0, 26.0, "outage")])["unsafe_stops"] == [1]
