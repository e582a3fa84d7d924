"""Dock/undock cycles in one lockstep run (`dockpilot sim --cycles N`, the soak).

One cycle: dock() -> DOCKED, hold `hold_s`, undock() -> UNDOCK backs out to the staging pose
-> IDLE. The next cycle docks again from there. A cycle that ends ABORTED (or runs longer than
`cycle_timeout_s`) is recorded as a safe stop with the controller's reason, the mission is
cancelled and the next cycle starts from wherever the vehicle stands. Every cycle record says
how it ended: `docked` (and `undocked`), or `stopped` with the reason and the vehicle's ground
truth speed at that moment (a safe stop leaves it standing). A run that starts on the dock
(start_docked) adopts the vehicle as DOCKED in its first cycle (tools.undock) and undocks it.
"""

from __future__ import annotations

import math
from typing import Any

from controller.step import DockingController
from controller.types import Phase
from tools.undock import UndockDriver


class CycleDriver:
    """Drives `cycles` dock/undock cycles through a DockingController, one tick at a time."""

    def __init__(self, ctrl: DockingController, cycles: int, hold_s: float = 1.0,
                 cycle_timeout_s: float = 180.0, start_docked: bool = False,
                 wait_s: float = 10.0) -> None:
        """ctrl: the controller (dock already requested, unless start_docked: the vehicle
        stands on the dock, the first cycle adopts it and undocks, tools.undock, refusals
        retried for wait_s); cycles >= 1; times in seconds."""
        if cycles < 1:
            raise ValueError(f"cycles={cycles!r}: expected an integer >= 1")
        self.ctrl = ctrl
        self.cycles = cycles
        self.hold_s = hold_s
        self.cycle_timeout_s = cycle_timeout_s
        self.records: list[dict[str, Any]] = []
        self._adopt = UndockDriver(ctrl, wait_s) if start_docked else None
        self._stage = "adopting" if start_docked else "docking"
        self._t0 = 0.0
        self._t_docked: float | None = None
        self._rec: dict[str, Any] = self._new_record(0.0)

    def _new_record(self, t_s: float) -> dict[str, Any]:
        return {"cycle": len(self.records), "t_start_s": t_s, "docked": False,
                "time_to_dock_s": None, "undocked": False, "stopped": False, "reason": "",
                "final_lateral_error_m": None, "final_heading_error_deg": None,
                "stop_speed_mps": None}

    def _finish(self, t_s: float) -> bool:
        """Close the current cycle; start the next one. True when all cycles are done."""
        self.records.append(self._rec)
        if len(self.records) >= self.cycles:
            return True
        self._rec = self._new_record(t_s)
        self._stage = "docking"
        self._t0 = t_s
        self.ctrl.request_dock()
        return False

    def _stop(self, t_s: float, reason: str, truth: Any) -> bool:
        """The cycle ended without completing: record the reason, cancel, next cycle."""
        rec = self._rec
        rec["stopped"] = True
        rec["reason"] = reason or "stopped without a reason"
        rec["stop_speed_mps"] = abs(truth.v_mps)
        self.ctrl.mission.cancel()
        return self._finish(t_s)

    def after_tick(self, t_s: float, phase: Phase, reason: str, truth: Any) -> bool:
        """Advance after one control tick (phase/reason from the telemetry); True when done."""
        rec = self._rec
        if phase == Phase.ABORTED:
            return self._stop(t_s, reason, truth)
        if t_s - self._t0 > self.cycle_timeout_s:
            return self._stop(t_s, f"cycle not finished within {self.cycle_timeout_s:g} s "
                                   f"(phase {phase.name}: {reason})", truth)
        if self._stage == "adopting":
            return self._adopting(t_s, phase, reason, truth)
        if self._stage == "docking" and phase == Phase.DOCKED:
            self._stage = "hold"
            self._t_docked = t_s
            rec["docked"] = True
            rec["time_to_dock_s"] = t_s - self._t0
        elif self._stage == "hold":
            assert self._t_docked is not None
            if t_s - self._t_docked >= self.hold_s:
                rec["final_lateral_error_m"] = abs(truth.y_m)
                rec["final_heading_error_deg"] = abs(math.degrees(truth.yaw_rad))
                accepted, why = self.ctrl.request_undock()
                if not accepted:
                    return self._stop(t_s, why, truth)
                self._stage = "undocking"
        elif self._stage == "undocking" and phase == Phase.IDLE:
            rec["undocked"] = True
            return self._finish(t_s)
        return False

    def _adopting(self, t_s: float, phase: Phase, reason: str, truth: Any) -> bool:
        """First cycle of a docked start: adopt the vehicle as DOCKED, then undock."""
        assert self._adopt is not None
        self._adopt.after_tick(t_s, phase, reason, 0.0)
        if self._adopt.accepted:
            rec = self._rec
            rec["docked"] = True
            rec["time_to_dock_s"] = 0.0
            rec["final_lateral_error_m"] = abs(truth.y_m)
            rec["final_heading_error_deg"] = abs(math.degrees(truth.yaw_rad))
            self._stage = "undocking"
        elif self._adopt.done:
            return self._stop(t_s, self._adopt.reason, truth)
        return False


def cycles_summary(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts over cycle records: cycles, docked, undocked, stopped (with reasons)."""
    return {
        "cycles": len(records),
        "docked": sum(r["docked"] for r in records),
        "undocked": sum(r["undocked"] for r in records),
        "stopped": sum(r["stopped"] for r in records),
        "stop_reasons": sorted({r["reason"] for r in records if r["stopped"]}),
    }
