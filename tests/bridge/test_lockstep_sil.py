"""The lockstep SIL gives the same run on bridge.bus.LockstepBus as on python-can's virtual bus."""

from __future__ import annotations

from typing import Any

import pytest

import tools.sil as sil
from bridge.bus import open_bus
from bridge.links import open_link
from firmware_sim.scenario import load_scenario


def _lockstep(link: str) -> str:
    assert link.startswith("can:virtual:")
    return "can:lockstep:" + link[len("can:virtual:"):]


@pytest.mark.parametrize("vehicle_type", ["diffdrive", "ackermann"])
def test_sil_run_on_the_lockstep_bus_equals_the_run_on_the_virtual_bus(
        monkeypatch: pytest.MonkeyPatch, vehicle_type: str) -> None:
    scenario = load_scenario(None, vehicle_type=vehicle_type)
    ref = sil.run_sil(scenario, seed=3, max_time_s=5.0)

    def bus(link: str, **kw: Any) -> Any:
        return open_bus(_lockstep(link), **kw)

    def link(link: str, **kw: Any) -> Any:
        return open_link(_lockstep(link), **kw)

    monkeypatch.setattr(sil, "open_bus", bus)
    monkeypatch.setattr(sil, "open_link", link)
    got = sil.run_sil(scenario, seed=3, max_time_s=5.0)
    assert len(got.ticks) == len(ref.ticks) > 400
    assert got.ticks == ref.ticks
    assert got.events == ref.events
