"""`dockpilot run --undock` as a user runs it: a refusal exits 1 with the reason (no dock contact,
the estimate outside the docked tolerance, no measured pose, nothing heard), against an
emulated vehicle running in real time on a thread of this process (python-can virtual bus)."""

from __future__ import annotations

import json
import threading
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest

from bridge.bus import open_bus
from firmware_sim.realtime import run_realtime
from firmware_sim.scenario import scenario_from_dict, with_start
from firmware_sim.vehicle import VehicleSim
from tools.cli import main


@contextmanager
def emulator(table: dict[str, Any], start: str | None = None) -> Iterator[str]:
    """A VehicleSim of scenario `table` stepped in real time on a fresh virtual channel."""
    scenario = scenario_from_dict(table)
    if start:
        scenario = with_start(scenario, start)
    channel = f"undock-{uuid.uuid4().hex[:8]}"
    bus = open_bus(f"can:virtual:{channel}")
    sim = VehicleSim(scenario, bus, seed=1)
    stop = threading.Event()
    thread = threading.Thread(target=run_realtime, args=(sim, 100.0, stop.is_set),
                              kwargs={"emit": lambda _line: None}, daemon=True)
    thread.start()
    try:
        yield f"can:virtual:{channel}"
    finally:
        stop.set()
        thread.join(timeout=5)
        bus.shutdown()


def _undock(link: str, capsys: pytest.CaptureFixture[str], wait_s: str = "1.5",
            ) -> tuple[int, dict, str]:
    code = main(["run", "--undock", "--link", link, "--wait-s", wait_s, "--json"])
    cap = capsys.readouterr()
    return code, json.loads(cap.out.strip().splitlines()[-1]), cap.err


@pytest.mark.parametrize(("name", "table", "start", "expect"), [
    ("at staging, no contact", {"start": {"x_m": -0.7, "y_m": 0.0, "yaw_deg": 0.0}}, None,
     "the vehicle reports no dock contact (nor charging)"),
    ("docked 1.5 deg crooked", {"start": {"x_m": 0.0, "y_m": 0.0, "yaw_deg": 1.5}}, None,
     "is outside the docked tolerance (4 mm, 0.4 deg)"),
    ("docked, dock camera blind", {"faults": {"dock_blackout": "0:600"}}, "docked",
     "no measured pose: no stable dock pose"),
])
def test_undock_refusals_exit_1_with_the_reason(name: str, table: dict[str, Any],
                                                start: str | None, expect: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    with emulator(table, start) as link:
        code, out, err = _undock(link, capsys)
    print(f"\n{name}: exit {code}, {out['reason']}")
    assert code == 1 and out["undocked"] is False and out["adopted"] is False
    assert out["reason"].startswith("refused after 1.5 s: undock refused: not docked (phase "
                                    "IDLE); adopt refused: ")
    assert expect in out["reason"], out["reason"]
    assert out["phase"] == "IDLE" and "IDLE->DOCKED" not in err


def test_undock_adopts_and_backs_out_on_a_virtual_bus(capsys: pytest.CaptureFixture[str]) -> None:
    """The same vehicle standing on the dock is adopted and backed out: exit 0."""
    with emulator({}, "docked") as link:
        code, out, err = _undock(link, capsys, wait_s="5")
    assert code == 0, out
    assert "IDLE->DOCKED: adopted" in err and "UNDOCK->IDLE: undocked" in err
    assert out["undocked"] and out["adopted"] and out["reason"] == ""
    assert out["est_staging_error_m"] <= 0.025 and out["est_staging_heading_error_deg"] <= 2.5
