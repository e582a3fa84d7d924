"""Safety in SIL: faults lead to a safe stop with the reason, and recovery where it is possible."""

from __future__ import annotations

from firmware_sim.scenario import load_scenario, with_faults
from tools.sil import run_sil


def _run(spec: str, **kw):
    return run_sil(with_faults(load_scenario(None), spec), seed=1, **kw)


def _stop_phases(r):
    return [t["phase"] for t in r.ticks]


def test_dock_blackout_in_final_approach_stops_then_retries_and_docks():
    # the default run is in its final approach from about 11 s to 16 s
    r = _run("dock_blackout=13:2")
    print(f"\nblackout: safe stops {r.safe_stops}, retries {r.retries}, docked {r.docked}")
    assert any("dock lost" in s for s in r.safe_stops)
    assert r.retries >= 1
    assert r.docked, r.reason
    assert r.final_lateral_error_m <= 0.005
    # zero command during the safe stop: the vehicle decelerates and stands still
    stopped = [t for t in r.ticks if t["phase"] == "SAFE_STOP"]
    assert stopped and all(t["twist"]["v_mps"] == 0.0 for t in stopped)
    assert abs(stopped[-1]["truth"]["v_mps"]) < 0.01


def test_frozen_wheel_encoder_is_a_safe_stop_with_the_reason():
    r = _run("freeze=encoder@3:3")
    print(f"\nfrozen encoder: safe stops {r.safe_stops}")
    assert any("encoder frozen" in s for s in r.safe_stops)
    assert r.docked, r.reason  # the freeze ends at 6 s and docking resumes


def test_vehicle_watchdog_status_is_a_safe_stop_and_is_cleared():
    # a bus-off of 0.5 s starves the vehicle of commands: its firmware goes WATCHDOG
    r = _run("busoff=5:0.5")
    print(f"\nbus-off: safe stops {r.safe_stops}")
    assert any("WATCHDOG" in s for s in r.safe_stops)
    assert any("stale measurements" in s for s in r.safe_stops)
    assert r.docked, r.reason  # the controller cleared the watchdog and went on


def test_permanent_blackout_aborts_with_a_reason():
    r = _run("dock_blackout=0:1000", max_time_s=120.0)
    print(f"\npermanent blackout: {r.reason}")
    assert not r.docked
    assert r.reason
