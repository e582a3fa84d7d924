"""The lockstep SIL gives the same run on bridge.bus.LockstepBus as on python-can's virtual bus."""

from __future__ import annotations

import pytest

from firmware_sim.scenario import load_scenario
from tools.sil import run_sil


@pytest.mark.parametrize("vehicle_type", ["diffdrive", "ackermann"])
def test_sil_run_on_the_lockstep_bus_equals_the_run_on_the_virtual_bus(vehicle_type: str) -> None:
    scenario = load_scenario(None, vehicle_type=vehicle_type)
    ref = run_sil(scenario, seed=3, max_time_s=5.0, bus="virtual")
    got = run_sil(scenario, seed=3, max_time_s=5.0, bus="lockstep")
    assert len(got.ticks) == len(ref.ticks) > 400
    assert got.ticks == ref.ticks
    assert got.events == ref.events
