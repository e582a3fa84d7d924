"""Records and the one interface of the docking mission (controller.mission).

`VehicleBehaviour` is what differs between vehicle kinds: how to drive to the staging pose, how
to scan for the dock there, the final approach law and backing out. The state machine
(controller.mission.DockingMission) holds one behaviour, chosen once from MissionParams.vehicle
(controller.docking_diffdrive.DiffDriveBehaviour, controller.docking_car.CarBehaviour), and its
phase handlers never ask which vehicle they drive.
"""

from __future__ import annotations

from enum import StrEnum
from typing import NamedTuple, Protocol

from controller.path import Path
from controller.pose_regulator import PoseRegulatorStatus
from controller.pure_pursuit import PursuitStatus
from controller.types import Phase, Pose2D, Twist

ZERO_TWIST = Twist(0.0, 0.0)

ACTIVE_PHASES = frozenset(
    {Phase.NAVIGATE, Phase.WAIT_DETECTION, Phase.FINAL_APPROACH, Phase.RETRY, Phase.UNDOCK}
)
"""Phases in which a fault causes SAFE_STOP (IDLE, DOCKED, ABORTED already hold zero)."""

_P = Phase
TRANSITIONS: dict[Phase, frozenset[Phase]] = {
    _P.IDLE: frozenset({_P.NAVIGATE, _P.IDLE, _P.DOCKED}),  # DOCKED: adopt_docked()
    _P.NAVIGATE: frozenset({_P.WAIT_DETECTION, _P.RETRY, _P.ABORTED, _P.SAFE_STOP, _P.IDLE}),
    _P.WAIT_DETECTION: frozenset(
        {_P.FINAL_APPROACH, _P.NAVIGATE, _P.RETRY, _P.ABORTED, _P.SAFE_STOP, _P.IDLE}
    ),
    _P.FINAL_APPROACH: frozenset({_P.DOCKED, _P.RETRY, _P.ABORTED, _P.SAFE_STOP, _P.IDLE}),
    _P.DOCKED: frozenset({_P.UNDOCK, _P.IDLE}),
    _P.UNDOCK: frozenset({_P.IDLE, _P.NAVIGATE, _P.ABORTED, _P.SAFE_STOP}),
    _P.RETRY: frozenset({_P.WAIT_DETECTION, _P.RETRY, _P.ABORTED, _P.SAFE_STOP, _P.IDLE}),
    _P.ABORTED: frozenset({_P.NAVIGATE, _P.IDLE}),
    _P.SAFE_STOP: frozenset({_P.NAVIGATE, _P.RETRY, _P.UNDOCK, _P.ABORTED, _P.IDLE}),
}
"""Allowed phase transitions (from -> to), the only ones DockingMission._enter makes.
IDLE -> DOCKED is DockingMission.adopt_docked(): a vehicle found standing on the dock."""


class SafeStopCause(StrEnum):
    """Why the mission is in SAFE_STOP: a fault (stale data, estimator, link, vehicle state) or
    the dock lost during the final approach (resumes when it is seen again)."""

    FAULT = "fault"
    DOCK_LOST = "dock_lost"


class CommandResult(NamedTuple):
    """Answer to dock() / undock() / cancel(): accepted, and why (always a readable reason)."""

    accepted: bool
    reason: str


class TickInput(NamedTuple):
    """What the mission is told on one tick (see DockingMission.update): time t_s [s], pose
    estimate (None: none yet), dock seen / stable, dock contact, fault text ("" if none) and
    the speed [m/s, >= 0] for the pure-pursuit lookahead."""

    t_s: float
    pose: Pose2D | None
    dock_seen: bool
    dock_stable: bool
    contact_docked: bool
    fault: str
    speed_mps: float


class Move(NamedTuple):
    """What a behaviour or phase handler decided this tick: twist, controller status, whether
    its goal is reached (done) and, if the attempt failed, why (failure, "" if not)."""

    twist: Twist
    regulator: PoseRegulatorStatus | None = None
    pursuit: PursuitStatus | None = None
    done: bool = False
    failure: str = ""


STILL = Move(ZERO_TWIST)
"""Hold still, nothing to report."""


class MissionOutput(NamedTuple):
    """What the mission wants this tick.

    phase; twist: desired body twist (v [m/s], omega [rad/s]), zero when stopped; steer_rad:
    car only, pure-pursuit steering [rad] (None for a diff drive); reason: why the mission is in
    this phase (fault, failure, abort; "" if nothing to say); events: transitions that happened
    this tick ("NAVIGATE->WAIT_DETECTION: staging reached"); retries: retries used;
    direction_changes: sign changes of the commanded v since dock()/undock(); docked: phase is
    DOCKED; clear_watchdog: ask the vehicle to clear its WATCHDOG (only remaining fault);
    phase_time_s: time in the current phase [s]; regulator / pursuit: controller status.
    """

    phase: Phase
    twist: Twist
    steer_rad: float | None
    reason: str
    events: tuple[str, ...]
    retries: int
    direction_changes: int
    docked: bool
    clear_watchdog: bool
    phase_time_s: float
    regulator: PoseRegulatorStatus | None = None
    pursuit: PursuitStatus | None = None


class VehicleBehaviour(Protocol):
    """The vehicle-specific half of the mission; all poses in the dock frame [m, rad]."""

    @property
    def steer_rad(self) -> float | None:
        """Steering angle the behaviour last commanded [rad] (None: not a steered vehicle)."""
        ...

    @property
    def path(self) -> Path | None:
        """Path being followed (None when not following one)."""
        ...

    def reset(self, phase: Phase) -> None:
        """Forget the per-phase state on entering phase."""
        ...

    def to_staging(self, t_s: float, pose: Pose2D, speed_mps: float, last_v_mps: float) -> Move:
        """Drive to the staging pose (NAVIGATE); done when there and aligned."""
        ...

    def off_staging(self, pose: Pose2D) -> bool:
        """True if a detection-corrected pose is too far from staging to approach from."""
        ...

    def scan(self, pose: Pose2D) -> Twist:
        """Twist that looks for the dock at staging when none is seen (zero: cannot scan)."""
        ...

    def approach(self, pose: Pose2D, local: Pose2D, speed_mps: float) -> Move:
        """Final approach step; local is the pose in the docked goal frame."""
        ...

    def back_out(
        self, t_s: float, pose: Pose2D, speed_mps: float, last_v_mps: float, retry: bool
    ) -> Move:
        """Back out to staging (RETRY when retry, else UNDOCK); done when there."""
        ...
