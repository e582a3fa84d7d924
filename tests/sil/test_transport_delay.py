"""Closed loop with transport delay (fault campaign row 3): the Smith predictor keeps the time."""

from __future__ import annotations

from dataclasses import replace

from firmware_sim.scenario import with_faults
from tools.campaign import case_scenario
from tools.sil import run_sil

DELAY = "delay=0.02,jitter=0.04,reorder=0.05,dup=0.02"


def test_delayed_run_docks_within_1_3x_of_its_fault_free_twin() -> None:
    """Campaign case 9 took 2.11x without compensation (circling at the staging pose)."""
    scenario, seed = case_scenario("diffdrive", 2026, 9)
    base = run_sil(scenario, seed=seed, max_time_s=60.0, record=False)
    late = run_sil(with_faults(scenario, DELAY), seed=seed, max_time_s=60.0, record=False)
    assert base.docked and late.docked, (base.reason, late.reason)
    assert late.time_to_dock_s <= 1.3 * base.time_to_dock_s
    assert late.final_lateral_error_m <= 0.005 and late.final_heading_error_deg <= 0.5


def test_compensation_is_off_in_a_fault_free_lockstep_run() -> None:
    """Lockstep SIL has no transport delay: the prediction horizon stays 0, so switching the
    compensation off changes nothing."""
    scenario, seed = case_scenario("diffdrive", 2026, 3)
    on = run_sil(scenario, seed=seed, max_time_s=60.0, record=False)
    table = dict(scenario.controller or {})
    table["estimator"] = {**table.get("estimator", {}), "compensate_transport_delay": False}
    off = run_sil(replace(scenario, controller=table), seed=seed, max_time_s=60.0, record=False)
    assert on.docked and on.time_to_dock_s == off.time_to_dock_s
    assert on.final_lateral_error_m == off.final_lateral_error_m
