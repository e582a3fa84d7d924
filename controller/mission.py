"""Docking mission state machine (issue 5): staging, detection, final approach, docked, undock.

Pure logic: no I/O, no clock reads. The caller (controller.step) passes the time and what the
estimator and the link know, once per control tick:

    out = mission.update(t_s, pose_dock, dock_seen=..., dock_stable=..., vehicle_state=...,
                         contact_docked=..., fault_reason=..., speed_mps=...)

and hands out.twist (v [m/s], omega [rad/s]; for a car also out.steer_rad) to the output
stage (controller.output_stage). The output is ALWAYS a Twist, whatever the vehicle.

Phases (controller.types.Phase), all positions in the dock frame (vehicle reference point: axle
centre for a diff drive, rear axle for a car; docked = (0, 0, 0), staging default (-0.7, 0, 0)):

    IDLE --adopt_docked()--> DOCKED (a vehicle already on the dock: contact + pose in tolerance)
    IDLE --dock()--> NAVIGATE --staging reached--> WAIT_DETECTION --stable detection-->
    FINAL_APPROACH --contact, or pose within tolerance (position AND heading) for N ticks-->
    DOCKED (holds zero) --undock()--> UNDOCK (back out to staging, held undock_settle_s) --> IDLE

    failed approach (timeout, lateral/heading error at the dock entry line, overshoot, no
    stable detection, dock lost for too long) --> RETRY (back to staging) --> WAIT_DETECTION ...
    after max_retries (3) retries the next failure --> ABORTED (zero, with the reason)

    WAIT_DETECTION, detection stable but the corrected estimate is off staging --> NAVIGATE
    again (re-staging, at most max_restages, not a retry); no detection at all --> a diff drive
    scans for the dock by turning in place around the staging heading.

    any fault (fault_reason non-empty: stale measurements, estimator or link fault; or vehicle
    state WATCHDOG / ESTOP / FAULT) while NAVIGATE/WAIT_DETECTION/FINAL_APPROACH/RETRY/UNDOCK
    --> SAFE_STOP (zero twist, reason); once clear for fault_clear_s it resumes: NAVIGATE and
    WAIT_DETECTION resume at NAVIGATE, UNDOCK at UNDOCK, FINAL_APPROACH and RETRY at RETRY (an
    interrupted approach counts as a failed one). Dock lost during the final approach is a
    SAFE_STOP too, left for RETRY when the dock is seen again (or after dock_lost_resume_s).
    A fault that does not clear within safe_stop_timeout_s aborts. While the only remaining
    fault is a vehicle WATCHDOG, the output asks the caller to clear it (clear_watchdog, for
    the controller heartbeat).

Commands: dock() when DOCKED or docking is a no-op (accepted, reason says why); undock() when
not DOCKED is refused (CommandResult accepted=False), never raised; cancel() -> IDLE.
adopt_docked(pose, contact_docked=...) in IDLE takes a vehicle found on the dock as DOCKED
(IDLE -> DOCKED) when it reports dock contact and the estimate is within the docked
tolerances, so that undock() can back it out; refused with the reason otherwise.

Vehicles: what differs (to staging, scanning, final approach law, backing out) is one
VehicleBehaviour (controller.mission_types), chosen once from MissionParams.vehicle:
DiffDriveBehaviour (controller.docking_diffdrive) or CarBehaviour (controller.docking_car).
Phases are dispatched through a table; transitions are declared once (TRANSITIONS).
Units: m, s, rad, m/s, rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from controller.docking_car import (
    LEAD_IN_FACTORS,
    SHORT_LEAD_IN_PENALTY,
    CarBehaviour,
    ackermann_approach_path,
    straight_path,
)
from controller.docking_diffdrive import DiffDriveBehaviour, dock_axis_twist
from controller.mission_checks import (
    adopt_refusal,
    approach_failure,
    check_tick_inputs,
    within_docked_tolerance,
)
from controller.mission_params import (
    ACKERMANN,
    DIFF_DRIVE,
    VEHICLES,
    FinalLaw,
    MissionParams,
    _default_approach,
    _default_backout,
    _default_navigate,
    _default_pursuit,
)
from controller.mission_types import (
    ACTIVE_PHASES,
    STILL,
    TRANSITIONS,
    ZERO_TWIST,
    CommandResult,
    MissionOutput,
    Move,
    SafeStopCause,
    TickInput,
    VehicleBehaviour,
)
from controller.path import Path
from controller.pose_regulator import to_goal_frame
from controller.types import Phase, Pose2D, VehicleState

__all__ = ["ACKERMANN", "ACTIVE_PHASES", "DIFF_DRIVE", "LEAD_IN_FACTORS", "SHORT_LEAD_IN_PENALTY",
           "TRANSITIONS", "VEHICLES", "CarBehaviour", "CommandResult", "DiffDriveBehaviour",
           "DockingMission", "FinalLaw", "MissionOutput", "MissionParams", "VehicleBehaviour",
           "ackermann_approach_path", "dock_axis_twist", "straight_path", "_default_approach",
           "_default_backout", "_default_navigate", "_default_pursuit"]

BEHAVIOURS: dict[str, Callable[[MissionParams], VehicleBehaviour]] = {
    DIFF_DRIVE: DiffDriveBehaviour,
    ACKERMANN: CarBehaviour,
}
"""The vehicle behaviour of each MissionParams.vehicle."""

_V_SIGN_EPS_MPS = 5e-3
"""|v| [m/s] below which the commanded speed has no direction (for direction-change counts):
below any motor deadband, so estimate noise near a goal does not count as a reversal."""

_WAITING = "waiting for a pose estimate"

_DOCKED, _RETRY, _SAFE_STOP = Phase.DOCKED, Phase.RETRY, Phase.SAFE_STOP
_VEHICLE_OK, _WATCHDOG = VehicleState.OK, VehicleState.WATCHDOG
_DOCK_LOST = SafeStopCause.DOCK_LOST
"""Enum members the tick compares against, looked up once (in CPython 3.11 reading a member
off its Enum class costs about four plain attribute reads)."""


class DockingMission:
    """The docking state machine; see the module docstring for phases, inputs and outputs."""

    def __init__(self, params: MissionParams | None = None) -> None:
        """Create an IDLE mission with params (defaults: MissionParams())."""
        self.params = p = params if params is not None else MissionParams()
        self.behaviour: VehicleBehaviour = BEHAVIOURS[p.vehicle](p)
        self._handlers: dict[Phase, Callable[[TickInput], Move]] = {
            Phase.IDLE: self._hold,
            Phase.NAVIGATE: self._navigate,
            Phase.WAIT_DETECTION: self._wait_detection,
            Phase.FINAL_APPROACH: self._final_approach,
            Phase.DOCKED: self._hold,
            Phase.UNDOCK: self._back_out,
            Phase.RETRY: self._back_out,
            Phase.ABORTED: self._hold,
            Phase.SAFE_STOP: self._safe_stop,
        }
        self._phase = Phase.IDLE
        self._phase_t0: float | None = None
        self._last_t: float | None = None
        self._reason = ""
        self._events: list[str] = []
        self._retries = 0
        self._restages = 0
        self._dir_changes = 0
        self._last_v_sign = 0
        self._last_v = 0.0
        self._resume = Phase.NAVIGATE
        self._safe_cause = SafeStopCause.FAULT
        self._clear_since: float | None = None
        self._lost_since: float | None = None
        self._stable_since: float | None = None
        self._at_staging_since: float | None = None
        self._docked_count = 0

    # ----------------------------------------------------------------------- properties
    @property
    def phase(self) -> Phase:
        """Current phase."""
        return self._phase

    @property
    def retries(self) -> int:
        """Retries used since the last dock()."""
        return self._retries

    @property
    def direction_changes(self) -> int:
        """Sign changes of the commanded speed since the last dock() / undock()."""
        return self._dir_changes

    @property
    def reason(self) -> str:
        """Reason attached to the current phase ("" if none)."""
        return self._reason

    @property
    def path(self) -> Path | None:
        """Path the car is pursuing (None for a diff drive or when not following one)."""
        return self.behaviour.path

    # ----------------------------------------------------------------------- commands
    def dock(self) -> CommandResult:
        """Start docking; a no-op when DOCKED or already docking (the reason says which)."""
        ph = self._phase
        if ph == Phase.DOCKED:
            return CommandResult(True, "already docked: dock() is a no-op")
        if ph in (Phase.NAVIGATE, Phase.WAIT_DETECTION, Phase.FINAL_APPROACH, Phase.RETRY) or (
            ph == Phase.SAFE_STOP and self._resume != Phase.UNDOCK
        ):
            return CommandResult(True, f"already docking (phase {ph.name}): dock() is a no-op")
        if ph == Phase.SAFE_STOP:  # was undocking: resume into docking instead
            self._resume = Phase.NAVIGATE
            return CommandResult(True, "docking will start once the safe stop clears")
        self._retries = 0
        self._restages = 0
        self._dir_changes = 0
        self._last_v_sign = 0
        self._enter(Phase.NAVIGATE, f"dock() requested in {ph.name}")
        self._phase_t0 = None  # a command: the phase clock starts at the next update()
        return CommandResult(True, "docking started")

    def undock(self) -> CommandResult:
        """Back out to the staging pose; refused (accepted=False) unless DOCKED."""
        if self._phase != Phase.DOCKED:
            return CommandResult(False, f"undock refused: not docked (phase {self._phase.name})")
        self._dir_changes = 0
        self._last_v_sign = 0
        self._enter(Phase.UNDOCK, "undock() requested")
        self._phase_t0 = None
        return CommandResult(True, "undocking started")

    def adopt_docked(
        self, pose_dock: Pose2D | None, *, contact_docked: bool, missing: str = ""
    ) -> CommandResult:
        """Start in DOCKED: a vehicle found on the dock (IDLE -> DOCKED), so that undock() backs
        it out. Accepted in IDLE when no stream is missing (missing: the required streams not
        received yet, "" if none), the vehicle reports dock contact (or charging) and the
        measured pose_dock (None: none yet) is within the docked tolerances; refused with the
        reason otherwise. A no-op when already DOCKED."""
        ph = self._phase
        if ph == Phase.DOCKED:
            return CommandResult(True, "already docked: adopt_docked() is a no-op")
        if ph != Phase.IDLE:
            return CommandResult(False, f"adopt refused: not idle (phase {ph.name})")
        why = adopt_refusal(pose_dock, contact_docked, missing, self.params)
        if why:
            return CommandResult(False, f"adopt refused: {why}")
        self._retries = 0
        self._enter(Phase.DOCKED, "adopted: dock contact, estimate within the docked tolerance")
        self._phase_t0 = None
        return CommandResult(True, "adopted as docked")

    def cancel(self) -> CommandResult:
        """Stop whatever the mission is doing and go IDLE (zero twist)."""
        was = self._phase
        self._enter(Phase.IDLE, "cancel() requested")
        self._phase_t0 = None
        return CommandResult(True, f"cancelled (was {was.name})")

    # ----------------------------------------------------------------------- the tick
    def update(
        self,
        t_s: float,
        pose_dock: Pose2D | None,
        dock_seen: bool,
        dock_stable: bool,
        vehicle_state: VehicleState = VehicleState.OK,
        contact_docked: bool = False,
        fault_reason: str = "",
        speed_mps: float | None = None,
    ) -> MissionOutput:
        """Advance one control tick and return the desired twist and the mission status.

        t_s [s]: controller time (non-decreasing); pose_dock: estimated pose of the vehicle
        reference point in the dock frame (None: no estimate yet, the mission holds still);
        dock_seen: a valid dock detection arrived recently; dock_stable: the detection has been
        stable (e.g. several consistent samples in a row); vehicle_state: from the status frame;
        contact_docked: the vehicle's dock contact reports docked; fault_reason: non-empty when
        measurements are stale or the estimator / link is faulted (the text is reported);
        speed_mps: measured speed [m/s] for the pure-pursuit lookahead (None: last command).
        Every argument may be passed by position (the controller's tick does: a keyword call
        costs more).
        """
        check_tick_inputs(t_s, self._last_t, pose_dock)
        self._last_t = t_s
        if self._phase_t0 is None:  # phase entered by a command: its clock starts now
            self._phase_t0 = t_s
        fault = fault_reason
        if vehicle_state != _VEHICLE_OK:
            vs = f"vehicle status {VehicleState(vehicle_state).name}"
            fault = f"{fault}; {vs}" if fault else vs
        if fault and self._phase in ACTIVE_PHASES:
            self._to_safe_stop(fault)
        speed = abs(self._last_v) if speed_mps is None else abs(speed_mps)
        tick = TickInput(t_s, pose_dock, dock_seen, dock_stable, contact_docked, fault, speed)
        ph = self._phase
        move = self._handlers[ph](tick)
        twist = move.twist if self._phase == ph else ZERO_TWIST  # a new phase moves next tick
        v = twist.v_mps
        self._count_direction(v)
        self._last_v = v
        if self._events:  # includes transitions made by commands since last tick
            events = tuple(self._events)
            self._events.clear()
        else:
            events = ()
        phase = self._phase
        return MissionOutput._make((  # from one tuple: cheaper than binding 12 arguments
            phase,
            twist,
            self.behaviour.steer_rad,
            self._reason,
            events,
            self._retries,
            self._dir_changes,
            phase == _DOCKED,
            phase == _SAFE_STOP and vehicle_state == _WATCHDOG
            and not fault_reason,  # clear_watchdog: the watchdog is the only fault left
            t_s - self._phase_t0,
            move.regulator,
            move.pursuit,
        ))

    # ----------------------------------------------------------------------- transitions
    def _enter(self, phase: Phase, why: str, reason: str = "") -> None:
        """Switch phase (one of TRANSITIONS[current]), record the event, reset per-phase state."""
        assert phase in TRANSITIONS[self._phase], f"{self._phase.name}->{phase.name}: {why}"
        self._events.append(f"{self._phase.name}->{phase.name}: {why}")
        self._phase = phase
        self._phase_t0 = self._last_t
        self._reason = reason
        self._lost_since = None
        self._stable_since = None
        self._at_staging_since = None
        self._docked_count = 0
        self._clear_since = None
        self.behaviour.reset(phase)

    def _fail(self, reason: str, via_safe_stop: bool = False) -> None:
        """A failed approach: retry from staging (optionally after a safe stop) or abort."""
        if self._retries >= self.params.max_retries:
            self._enter(
                Phase.ABORTED,
                "giving up",
                f"{reason}; aborted after {self._retries} retries",
            )
            return
        self._retries += 1
        if via_safe_stop:
            self._resume = Phase.RETRY
            self._enter(Phase.SAFE_STOP, f"retry {self._retries} after the stop clears", reason)
            self._safe_cause = SafeStopCause.DOCK_LOST
        else:
            self._enter(Phase.RETRY, f"retry {self._retries}", reason)

    def _to_safe_stop(self, fault: str) -> None:
        """Enter SAFE_STOP from an active phase, choosing where to resume."""
        ph = self._phase
        if ph == Phase.FINAL_APPROACH:
            if self._retries >= self.params.max_retries:
                self._enter(
                    Phase.ABORTED,
                    "fault in the last attempt",
                    f"{fault} during the final approach; aborted after {self._retries} retries",
                )
                return
            self._retries += 1
            resume = Phase.RETRY
        elif ph == Phase.RETRY or ph == Phase.UNDOCK:
            resume = ph
        else:
            resume = Phase.NAVIGATE
        self._resume = resume
        self._enter(Phase.SAFE_STOP, f"fault in {ph.name}", fault)
        self._safe_cause = SafeStopCause.FAULT

    def _timed_out(self, t_s: float, limit_s: float) -> bool:
        """True if the current phase has lasted longer than limit_s [s]."""
        return t_s - self._phase_t0 > limit_s

    def _count_direction(self, v: float) -> None:
        """Count sign changes of the commanded speed (|v| below _V_SIGN_EPS_MPS has no sign)."""
        sign = 1 if v > _V_SIGN_EPS_MPS else (-1 if v < -_V_SIGN_EPS_MPS else 0)
        if sign:
            if self._last_v_sign and sign != self._last_v_sign:
                self._dir_changes += 1
            self._last_v_sign = sign

    # ----------------------------------------------------------------------- phases
    def _hold(self, tick: TickInput) -> Move:
        """IDLE, DOCKED, ABORTED: hold zero."""
        return STILL

    def _safe_stop(self, tick: TickInput) -> Move:
        """Hold zero; resume once the cause has been clear for fault_clear_s, else time out."""
        p = self.params
        t_s, fault = tick.t_s, tick.fault
        lost = self._safe_cause == _DOCK_LOST
        if lost and not fault and t_s - self._phase_t0 >= p.dock_lost_resume_s:
            # still blind: back out to staging on odometry and look again from there
            self._enter(
                self._resume,
                f"dock still not seen after {p.dock_lost_resume_s:g} s",
                f"resumed after: {self._reason}",
            )
            return STILL
        if fault and not lost:
            self._reason = fault  # the latest fault text (it may change while stopped)
        if not fault and (not lost or tick.dock_seen):
            if self._clear_since is None:
                self._clear_since = t_s
            if t_s - self._clear_since >= p.fault_clear_s:
                why = "dock seen again" if lost else "fault cleared"
                self._enter(self._resume, why, f"resumed after: {self._reason}")
                return STILL
        else:
            self._clear_since = None
        if t_s - self._phase_t0 > p.safe_stop_timeout_s:
            self._enter(
                Phase.ABORTED,
                "safe stop timed out",
                f"not cleared within {p.safe_stop_timeout_s:g} s: {self._reason}",
            )
        return STILL

    def _navigate(self, tick: TickInput) -> Move:
        """Drive to the staging pose (the behaviour's way)."""
        p = self.params
        if self._timed_out(tick.t_s, p.navigate_timeout_s):
            self._fail(f"staging pose not reached within {p.navigate_timeout_s:g} s")
            return STILL
        pose = tick.pose
        if pose is None:
            self._reason = _WAITING
            return STILL
        self._reason = ""
        move = self.behaviour.to_staging(tick.t_s, pose, tick.speed_mps, self._last_v)
        if move.failure:
            self._fail(move.failure)
        elif move.done:
            self._enter(Phase.WAIT_DETECTION, "staging reached")
        return move

    def _wait_detection(self, tick: TickInput) -> Move:
        """At staging: wait for a stable detection (scan for the dock when none comes), then
        re-stage if the detection moved the estimate, else approach."""
        p = self.params
        t_s, pose = tick.t_s, tick.pose
        if tick.dock_stable:
            if self._stable_since is None:
                self._stable_since = t_s
            settled = t_s - self._stable_since >= p.wait_settle_s
            if settled and t_s - self._phase_t0 >= p.wait_settle_s:
                self._end_wait(pose)
                return STILL
        else:
            self._stable_since = None
        if self._timed_out(t_s, p.wait_detection_timeout_s):
            self._fail(f"no stable dock detection within {p.wait_detection_timeout_s:g} s")
            return STILL
        if (
            p.scan_rate_radps > 0.0
            and pose is not None
            and not tick.dock_seen
            and t_s - self._phase_t0 >= p.scan_after_s
        ):
            return Move(self.behaviour.scan(pose))
        return STILL

    def _end_wait(self, pose: Pose2D | None) -> None:
        """Detection settled: re-stage when it puts the vehicle off staging, else approach."""
        p = self.params
        restage = self._restages < p.max_restages
        if pose is not None and restage and self.behaviour.off_staging(pose):
            local = to_goal_frame(pose, p.staging_pose_dock)
            self._restages += 1
            self._enter(
                Phase.NAVIGATE,
                f"re-staging {self._restages}: the detection puts the vehicle at "
                f"({local.x_m:+.3f} m, {local.y_m:+.3f} m, "
                f"{math.degrees(local.yaw_rad):+.1f} deg) from staging",
            )
            return
        self._restages = 0
        self._enter(Phase.FINAL_APPROACH, "stable dock detection")

    def _final_approach(self, tick: TickInput) -> Move:
        """Final approach to the dock; docked on contact or pose in tolerance for N ticks."""
        p = self.params
        t_s, pose = tick.t_s, tick.pose
        if tick.contact_docked:
            self._enter(Phase.DOCKED, "dock contact")
            return STILL
        if not tick.dock_seen:
            if self._lost_since is None:
                self._lost_since = t_s
            if t_s - self._lost_since > p.dock_lost_timeout_s:
                self._fail(
                    f"dock lost for more than {p.dock_lost_timeout_s:g} s during the "
                    "final approach",
                    via_safe_stop=True,
                )
                return STILL
        else:
            self._lost_since = None
        if self._timed_out(t_s, p.final_approach_timeout_s):
            self._fail(f"final approach not done within {p.final_approach_timeout_s:g} s")
            return STILL
        if pose is None:
            self._reason = _WAITING
            return STILL
        local = to_goal_frame(pose, p.dock_pose_dock)
        if self._docked_by_pose(local):
            return STILL
        why = approach_failure(local, p)  # past the dock entry off in lateral/heading, overshoot
        if why:
            self._fail(why)
            return STILL
        return self.behaviour.approach(pose, local, tick.speed_mps)

    def _docked_by_pose(self, local: Pose2D) -> bool:
        """Count ticks with the pose within the docked tolerances; DOCKED after docked_ticks."""
        if not within_docked_tolerance(local, self.params):
            self._docked_count = 0
            return False
        self._docked_count += 1
        n = self.params.docked_ticks
        if self._docked_count >= n:
            self._enter(Phase.DOCKED, f"pose within tolerance for {n} ticks")
            return True
        return False

    def _back_out(self, tick: TickInput) -> Move:
        """RETRY / UNDOCK: back out to the staging pose."""
        p = self.params
        retry = self._phase == _RETRY
        limit = p.retry_timeout_s if retry else p.undock_timeout_s
        if self._timed_out(tick.t_s, limit):
            if retry:
                self._fail(f"staging pose not regained within {limit:g} s")
            else:
                self._enter(
                    Phase.ABORTED,
                    "undock timed out",
                    f"staging pose not reached within {limit:g} s of undock()",
                )
            return STILL
        pose = tick.pose
        if pose is None:
            self._reason = _WAITING
            return STILL
        move = self.behaviour.back_out(tick.t_s, pose, tick.speed_mps, self._last_v, retry)
        if move.failure:
            self._fail(move.failure)
        elif not move.done:
            self._at_staging_since = None
        elif retry:
            self._enter(Phase.WAIT_DETECTION, "staging regained")
        elif self._settled_at_staging(tick.t_s):
            self._enter(Phase.IDLE, "undocked: staging reached")
        return move

    def _settled_at_staging(self, t_s: float) -> bool:
        """UNDOCK: the staging pose held for undock_settle_s while commanding zero (a vehicle
        still turning when it got there coasts on: if that takes it out of the tolerance, the
        behaviour drives again and the settle restarts)."""
        if self._at_staging_since is None:
            self._at_staging_since = t_s
        return t_s - self._at_staging_since >= self.params.undock_settle_s
