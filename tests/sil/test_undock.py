"""Undocking a vehicle that starts on the dock, lockstep on the SimClock: the controller adopts
it as DOCKED (dock contact + a measured pose within the docked tolerances), backs it out to
the staging pose and stops; for both vehicle kinds on CAN and the diff drive over MAVLink."""

from __future__ import annotations

import math

import pytest

from firmware_sim.scenario import load_scenario, with_start
from tools.controller_config import controller_config_from_scenario
from tools.sil import run_sil


def _staging_tolerance(scenario) -> tuple[float, float]:
    """Where the mission calls the staging pose reached [m, deg] (back-out regulator / car)."""
    p = controller_config_from_scenario(scenario).mission
    if scenario.vehicle.type == "ackermann":
        return p.car_staging_tolerance_m, math.degrees(p.car_staging_heading_tolerance_rad)
    return p.backout.position_tolerance_m, math.degrees(p.backout.heading_tolerance_rad)


@pytest.mark.parametrize(("vehicle", "wire"), [("diffdrive", "can"), ("ackermann", "can"),
                                               ("diffdrive", "mavlink")])
def test_docked_start_is_adopted_and_undocked_to_staging(vehicle: str, wire: str) -> None:
    sc = with_start(load_scenario(None, vehicle), "docked")
    r = run_sil(sc, seed=3, wire=wire, max_time_s=40.0)
    u = r.undock
    tol_m, tol_deg = _staging_tolerance(sc)
    print(f"\n{vehicle} over {wire}: adopted at {u['t_adopted_s']:.2f} s, undocked in "
          f"{r.sim_time_s:.1f} s; final error from staging (truth) "
          f"{u['staging_error_m'] * 1e3:.1f} mm, {u['staging_heading_error_deg']:.2f} deg "
          f"(mission tolerance {tol_m * 1e3:g} mm, {tol_deg:g} deg)")
    assert u["undocked"] and u["adopted"] and u["reason"] == "", u
    assert [e["event"].split(":")[0] for e in r.events] == [
        "IDLE->DOCKED", "DOCKED->UNDOCK", "UNDOCK->IDLE"], r.events
    assert "adopted: dock contact" in r.events[0]["event"]
    assert not r.safe_stops and r.direction_changes == 0
    # it stands at the staging pose: within the mission's tolerance plus the estimate's error
    assert u["staging_error_m"] <= tol_m + 0.005
    assert u["staging_heading_error_deg"] <= tol_deg + 0.5
    ticks = r.ticks
    assert ticks[-1]["phase"] == "IDLE" and abs(ticks[-1]["truth"]["v_mps"]) < 0.05
    assert all(t["twist"]["v_mps"] <= 1e-9 for t in ticks)  # backing out only
    assert not ticks[-1]["truth_docked"]


def test_docked_start_then_dock_undock_cycles() -> None:
    """`--start docked --cycles 2`: the first cycle is the adopted vehicle's undock."""
    r = run_sil(with_start(load_scenario(None), "docked"), seed=1, cycles=2, max_time_s=200.0)
    assert r.docked, r.reason
    assert [(c["docked"], c["undocked"], c["time_to_dock_s"] == 0.0) for c in r.cycles] == [
        (True, True, True), (True, True, False)]
    assert r.cycles[1]["final_lateral_error_m"] <= 0.005
