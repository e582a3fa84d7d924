"""A short soak (5 simulated minutes) of dock/undock cycles with noise and random faults; the
full hour is `dockpilot soak` (docs/reliability.md)."""

from __future__ import annotations

from tools.soak_cmd import MEMORY_LIMIT_B, judge_cycles, random_faults, run_soak


def test_five_minute_soak_holds_every_check() -> None:
    res = run_soak(300.0, seed=3)
    print(f"\nsoak: {res['cycles']} cycles, docked {res['docked']}, stopped {res['stopped']} "
          f"{res['stop_reasons']}, memory growth {res['memory_growth_b']} B, "
          f"{res['fault_events']} fault events, wall {res['wall_time_s']:.1f} s")
    assert res["checks"] and all(res["checks"].values()), res["checks"]
    assert res["memory_growth_b"] <= MEMORY_LIMIT_B
    assert res["cycles"] >= 10 and res["fault_events"] >= 2
    assert res["docked"] + res["stopped"] >= res["cycles"]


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
