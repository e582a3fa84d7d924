"""Undocking a vehicle found standing on the dock (`dockpilot run --undock`, `sim --start docked`).

After each controller tick, until the mission has accepted, the driver asks
`DockingController.request_undock()`, which first adopts the vehicle as DOCKED (the mission's
`adopt_docked()`: every required stream and a measured pose received, dock contact or
charging reported, the estimate within the docked tolerances). A refusal is asked again on the
next tick (the dock pose may not have settled yet) until `wait_s` after the first tick; then
the run gives up with the last refusal. Once accepted, UNDOCK backs out to the staging pose;
the mission is IDLE again there (undocked) and commands zero: done once the estimated speed
has stayed below STOPPED_MPS for STOPPED_S (a car reaches staging still rolling), or
ABORTED (a safe stop that did not clear, a time-out: the mission's reason).
"""

from __future__ import annotations

import math
from typing import Any

from controller.angles import wrap_angle
from controller.step import DockingController
from controller.types import Phase, Pose2D

STOPPED_MPS = 0.01
"""|estimated speed| [m/s] below which the undocked vehicle counts as standing."""
STOPPED_S = 0.2
"""How long [s] it must stand before the undock is done (at most STOP_TIMEOUT_S)."""
STOP_TIMEOUT_S = 3.0
"""Longest wait [s] for the vehicle to stand after the staging pose was reached."""


class UndockDriver:
    """Adopt-and-undock of one vehicle through a DockingController, one tick at a time."""

    def __init__(self, ctrl: DockingController, wait_s: float) -> None:
        """ctrl: the controller (no dock requested); wait_s [s]: how long refusals are retried."""
        self.ctrl = ctrl
        self.wait_s = wait_s
        self.t0_s: float | None = None
        self.accepted = False
        """The mission accepted the undock (the vehicle was adopted as DOCKED)."""
        self.t_accepted_s: float | None = None
        self.undocked = False
        """The staging pose was reached (the mission is IDLE after UNDOCK)."""
        self._t_idle_s: float | None = None
        self._t_still_s: float | None = None
        self.done = False
        self.reason = ""
        """Why it did not undock ("" while it runs or when it undocked)."""

    def after_tick(self, t_s: float, phase: Phase, reason: str, speed_mps: float) -> bool:
        """Advance after a controller tick at t_s [s] (its phase, reason and estimated speed
        [m/s]); True when done."""
        if self.done:
            return True
        if self.t0_s is None:
            self.t0_s = t_s
        if not self.accepted:
            accepted, why = self.ctrl.request_undock()
            if accepted:
                self.accepted = True
                self.t_accepted_s = t_s
            elif t_s - self.t0_s >= self.wait_s:
                self.done = True
                self.reason = f"refused after {self.wait_s:g} s: {why}"
            return self.done
        if phase == Phase.IDLE:
            self.undocked = True
            self._stopping(t_s, speed_mps)
        elif phase == Phase.ABORTED:
            self.done = True
            self.reason = reason or "aborted"
        return self.done

    def _stopping(self, t_s: float, speed_mps: float) -> None:
        """At staging, commanding zero: done once standing for STOPPED_S (or STOP_TIMEOUT_S)."""
        if self._t_idle_s is None:
            self._t_idle_s = t_s
        if abs(speed_mps) > STOPPED_MPS:
            self._t_still_s = None
        elif self._t_still_s is None:
            self._t_still_s = t_s
        self.done = (self._t_still_s is not None and t_s - self._t_still_s >= STOPPED_S) or (
            t_s - self._t_idle_s >= STOP_TIMEOUT_S)

    def result(self, interrupted: str = "") -> dict[str, Any]:
        """JSON-ready outcome: undocked, reason, times [s] and the estimate's error from the
        staging pose (position [m], heading [deg])."""
        reason = self.reason
        if not self.undocked and not reason:
            mission = self.ctrl.mission
            reason = interrupted or (f"timed out in {mission.phase.name}"
                                     + (f": {mission.reason}" if mission.reason else ""))
        out: dict[str, Any] = {"undocked": self.undocked, "reason": "" if self.undocked
                               else reason, "adopted": self.accepted,
                               "t_adopted_s": self.t_accepted_s}
        est = self.ctrl.estimator.estimate()
        if est.initialised:
            err = staging_error(est.pose_dock, self.ctrl.mission.params.staging_pose_dock)
            out["est_staging_error_m"], out["est_staging_heading_error_deg"] = err
        return out


def staging_error(pose: Pose2D, staging: Pose2D) -> tuple[float, float]:
    """(position error [m], |heading error| [deg]) of pose from the staging pose."""
    dyaw = wrap_angle(pose.yaw_rad - staging.yaw_rad)
    return math.hypot(pose.x_m - staging.x_m, pose.y_m - staging.y_m), abs(math.degrees(dyaw))
