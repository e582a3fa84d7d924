"""Docking mission state machine (issue 5): staging, detection, final approach, docked, undock.

Pure logic: no I/O, no clock reads. The caller (controller.step) passes the time and what the
estimator and the link know, once per control tick:

    out = mission.update(t_s, pose_dock, dock_seen=..., dock_stable=..., vehicle_state=...,
                         contact_docked=..., fault_reason=..., speed_mps=...)

and sends out.twist (v [m/s], omega [rad/s]) to the mixers: DiffDriveMixer for a differential
drive, or AckermannMixer for a car (which gives back exactly out.steer_rad = atan(omega L / v),
the pure-pursuit steering angle, and holds it at v = 0). The output is ALWAYS a Twist; for a car
the mission runs pure pursuit itself, so the caller never needs a second code path.

Phases (controller.types.Phase), all positions in the dock frame (vehicle reference point: axle
centre for a diff drive, rear axle for a car; docked = (0, 0, 0), staging default (-0.7, 0, 0)):

    IDLE --dock()--> NAVIGATE --staging reached--> WAIT_DETECTION --stable detection-->
    FINAL_APPROACH --contact, or pose within tolerance (position AND heading) for N ticks-->
    DOCKED (holds zero) --undock()--> UNDOCK (back out to staging) --> IDLE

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

Commands: dock() when DOCKED or already docking is a no-op (accepted, reason says why);
undock() when not DOCKED is refused with a CommandResult(accepted=False, reason) rather than an
exception, so an operator request can never crash the control loop; cancel() -> IDLE.

Controllers: diff drive uses the pose regulator (controller.pose_regulator) towards the staging
pose (arriving forwards, so the camera sees the dock early) and, with a speed floor above the
motor deadband, towards the dock; for the last 20 cm it switches to `dock_axis_twist`, a line
law along the dock axis, because the polar law is singular at its goal and steers after
estimate noise there.
A car follows pure pursuit (controller.pure_pursuit) along `ackermann_approach_path`: a Dubins
curve (controller.dubins: forward only, turn radius >= the car's minimum) to a lead-in point on
the dock axis, then
straight to the staging pose, re-planned when the car gets off it (estimate jumps at the first
dock sighting); its final approach steers the same axis law as a curvature (car_final_law
"axis", stiffer gains until the last 20 cm; "pursuit" = pure pursuit on the axis line, whose
heading error at the dock is ~2 y / lookahead), and backing out is pure pursuit in reverse.

Units: m, s, rad, m/s, rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

from controller.angles import wrap_angle
from controller.dubins import DubinsPath, dubins_shortest
from controller.path import Path
from controller.pose_regulator import (
    PoseRegulator,
    PoseRegulatorParams,
    PoseRegulatorStatus,
    saturate_twist,
    to_goal_frame,
)
from controller.pure_pursuit import PurePursuit, PurePursuitParams, PursuitStatus
from controller.types import Phase, Pose2D, Twist, VehicleState

DIFF_DRIVE = "diffdrive"
ACKERMANN = "ackermann"
VEHICLES = (DIFF_DRIVE, ACKERMANN)

ACTIVE_PHASES = frozenset(
    {Phase.NAVIGATE, Phase.WAIT_DETECTION, Phase.FINAL_APPROACH, Phase.RETRY, Phase.UNDOCK}
)
"""Phases in which a fault causes SAFE_STOP (IDLE, DOCKED, ABORTED already hold zero)."""

_V_SIGN_EPS_MPS = 5e-3
"""|v| [m/s] below which the commanded speed has no direction (for direction-change counts):
below any motor deadband, so estimate noise near a goal does not count as a reversal."""

_ZERO = Twist(0.0, 0.0)
_TickResult = tuple[Twist, PoseRegulatorStatus | None, PursuitStatus | None]
_HALF_PI = 0.5 * math.pi


# --------------------------------------------------------------------------- car paths
LEAD_IN_FACTORS = (1.0, 0.5, 0.25, 0.0, 1.5, 2.0, 3.0)
"""Lead-in lengths tried by ackermann_approach_path, as multiples of lead_in_m."""
SHORT_LEAD_IN_PENALTY = 4.0
"""Path metres charged per metre of lead-in below lead_in_m when choosing among them."""


def ackermann_approach_path(
    start: Pose2D,
    staging: Pose2D,
    turn_radius_m: float,
    lead_in_m: float = 1.0,
    step_m: float = 0.05,
) -> Path:
    """Forward path for a car from start to the staging pose [dock frame, m].

    A Dubins curve (radius turn_radius_m [m]) to a lead-in pose on the staging axis, then the
    straight lead-in, so the car arrives aligned with the dock. The lead-in length is chosen
    among lead_in_m x LEAD_IN_FACTORS to minimise the path length plus SHORT_LEAD_IN_PENALTY
    per metre below lead_in_m: a start near the axis gets an S-curve onto a shorter lead-in
    instead of a full loop back to the nominal one.
    """
    if not (math.isfinite(lead_in_m) and lead_in_m >= 0.0):
        raise ValueError(f"lead_in_m={lead_in_m!r}: expected a finite number >= 0")
    if not (math.isfinite(step_m) and step_m > 0.0):
        raise ValueError(f"step_m={step_m!r}: expected a finite number > 0")
    c, s = math.cos(staging.yaw_rad), math.sin(staging.yaw_rad)
    best: tuple[float, float, Pose2D, DubinsPath] | None = None
    for f in LEAD_IN_FACTORS:
        length = f * lead_in_m
        lead = Pose2D(staging.x_m - length * c, staging.y_m - length * s, staging.yaw_rad)
        curve = dubins_shortest(start, lead, turn_radius_m)
        cost = curve.length_m + length + SHORT_LEAD_IN_PENALTY * max(0.0, lead_in_m - length)
        if best is None or cost < best[0] - 1e-9:
            best = (cost, length, lead, curve)
    assert best is not None  # LEAD_IN_FACTORS is not empty
    _, length, lead, curve = best
    curve_x, curve_y = curve.sample_xy(step_m)
    xs = curve_x.tolist()
    ys = curve_y.tolist()
    n = max(1, math.ceil(length / step_m)) if length > 0.0 else 0
    for i in range(1, n + 1):
        f = i / n
        xs.append(lead.x_m + f * (staging.x_m - lead.x_m))
        ys.append(lead.y_m + f * (staging.y_m - lead.y_m))
    return Path(xs, ys, name="approach")


def straight_path(a: tuple[float, float], b: tuple[float, float], step_m: float = 0.05) -> Path:
    """Straight polyline from point a to point b [m], a vertex every <= step_m [m]."""
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    n = max(1, math.ceil(length / step_m))
    xs = [a[0] + (b[0] - a[0]) * i / n for i in range(n + 1)]
    ys = [a[1] + (b[1] - a[1]) * i / n for i in range(n + 1)]
    return Path(xs, ys, name="straight")


def dock_axis_twist(
    local: Pose2D, approach: PoseRegulatorParams, k_y_1pm2: float, k_yaw_1pm: float
) -> Twist:
    """Final-centimetres law along the dock axis (diff drive), pose in the dock goal frame.

    The polar regulator is singular at its goal: 1 mm of estimate noise at 2 cm range is 3 deg
    of bearing, and it steers after it. Along the axis the error dynamics in arc length s,
    y'' = -k_y y - k_yaw y' (y' = sin(yaw)), have no singularity:

        v = clamp(k_rho * (distance to go), v_min, v_max),   omega = -v (k_y y + k_yaw sin(yaw))

    with approach's k_rho, speed floor and limits (common-factor saturation); zero once the
    distance to go is within approach.position_tolerance_m. The defaults 25 / 25 put
    the roots at 1.0 and 24 /m: the heading lines up within a few cm while the lateral error
    (already ~1 mm from the polar law) is only trimmed, so the heading left at the dock is about
    1 /m x the lateral offset (1 mm -> 0.06 deg). In SIL sweeps this halved the heading p95
    against a 10 /m double root (100 / 20).
    """
    to_go = -local.x_m
    if to_go <= approach.position_tolerance_m:
        return _ZERO
    gains = approach.gains
    v = min(approach.v_max_mps, max(approach.v_min_mps, gains.k_rho * to_go))
    omega = -v * (k_y_1pm2 * local.y_m + k_yaw_1pm * math.sin(local.yaw_rad))
    v, omega, _ = saturate_twist(v, omega, approach.v_max_mps, approach.omega_max_radps)
    return Twist(v, omega)


# --------------------------------------------------------------------------- parameters
def _default_navigate() -> PoseRegulatorParams:
    """Regulator towards staging: fast, 2 cm / 2 deg, arriving forwards.

    Forward arrival (no latched reverse) keeps the dock camera looking at the dock over the
    last metres, so the estimator gets dock fixes and cancels the odometry drift before staging;
    a heading error left on the staging point is turned out on the spot.
    """
    return PoseRegulatorParams(
        v_max_mps=0.5,
        omega_max_radps=1.5,
        position_tolerance_m=0.02,
        heading_tolerance_rad=math.radians(2.0),
        allow_reverse=False,
        align_in_place=True,
    )


def _default_approach() -> PoseRegulatorParams:
    """Regulator towards the dock: forward only, speed floor above the deadband, 2 mm / 0.2 deg."""
    return PoseRegulatorParams(
        v_max_mps=0.25,
        omega_max_radps=1.0,
        position_tolerance_m=0.002,
        heading_tolerance_rad=math.radians(0.2),
        allow_reverse=False,
        v_min_mps=0.03,
    )


def _default_backout() -> PoseRegulatorParams:
    """Regulator backing out to staging (undock, retry): slow, reverse allowed, 2 cm / 2 deg."""
    return PoseRegulatorParams(
        v_max_mps=0.25,
        omega_max_radps=1.0,
        position_tolerance_m=0.02,
        heading_tolerance_rad=math.radians(2.0),
        allow_reverse=True,
        align_in_place=True,
    )


def _default_pursuit() -> PurePursuitParams:
    """Pure pursuit for the firmware_sim car (wheelbase 0.6 m, steering limit 30 deg)."""
    return PurePursuitParams(
        wheelbase_m=0.6,
        k_dd_s=1.0,
        lookahead_min_m=0.35,
        lookahead_max_m=1.5,
        steer_limit_rad=math.radians(30.0),
        lat_accel_max_mps2=0.5,
        decel_mps2=0.5,
        speed_min_mps=0.05,
        goal_tolerance_m=0.03,
    )


@dataclass(frozen=True, slots=True)
class MissionParams:
    """Docking mission parameters (SI units, dock frame).

    vehicle: "diffdrive" or "ackermann". staging_pose_dock / dock_pose_dock: staging and docked
    goal poses. navigate / approach / backout: pose-regulator parameters (diff drive) for
    going to staging, the final approach (forward, speed floor) and backing out. pursuit: pure
    pursuit parameters (car); navigate_speed_mps, approach_speed_mps, backout_speed_mps: car
    speed references [m/s]; turn_radius_m: Dubins radius (None: 1.25 L / tan(steer limit));
    lead_in_m: straight run before staging [m]; path_step_m: path vertex spacing [m];
    car_staging_tolerance_m / car_dock_tolerance_m: pursuit end tolerances [m];
    car_staging_lateral_tolerance_m [m], car_staging_heading_tolerance_rad [rad]: the car is at
    staging only if also this well aligned (else re-planned); car_replan_cross_track_m [m]:
    re-plan when this far off the path or heading away from it (at most every
    car_replan_interval_s [s]) or at once when the estimate jumps by more than driving explains
    plus car_replan_jump_m [m]; car_max_replans plans per phase, then a failed attempt.
    car_final_law: "axis" (curvature -(k_y y + k_yaw sin(yaw)) with car_k_y_1pm2 [1/m^2],
    car_k_yaw_1pm [1/m], the axis_* gains past axis_mode_x_m) or "pursuit" (pure pursuit on
    the dock axis line).
    docked_position_tolerance_m, docked_heading_tolerance_rad, docked_ticks: the pose docked
    check (both must hold for N consecutive ticks). entry_x_m: dock-entry line (x in the dock
    goal frame) past which |y| <= entry_max_lateral_m and |yaw| <= entry_max_heading_rad must
    hold; overshoot_m: x beyond the goal that counts as an overshoot. axis_mode_x_m: diff drive,
    past this x (and within the entry limits) the final metres follow the dock axis with
    `dock_axis_twist` gains axis_k_y_1pm2 [1/m^2], axis_k_yaw_1pm [1/m] (None: regulator to
    the end). dock_lost_timeout_s: dock unseen this long in the final approach -> SAFE_STOP +
    retry, or after dock_lost_resume_s [s] even if still unseen (back to staging to look
    again). wait_settle_s: stable detection this long before the approach; if the detection
    then puts the vehicle more than restage_position_m [m] / restage_heading_rad [rad] from
    staging (car: outside the car_staging_* tolerances), it re-stages (NAVIGATE again, at most
    max_restages times, not a retry). Diff drive: no detection after scan_after_s [s] at
    staging -> turn in place within
    +-scan_amplitude_rad at scan_rate_radps [rad/s] until the dock is seen (0: no scan).
    *_timeout_s: per-phase timeouts. fault_clear_s: a fault must be clear this long to resume.
    max_retries: retries before ABORTED.
    """

    vehicle: str = DIFF_DRIVE
    staging_pose_dock: Pose2D = Pose2D(-0.7, 0.0, 0.0)
    dock_pose_dock: Pose2D = Pose2D(0.0, 0.0, 0.0)
    navigate: PoseRegulatorParams = field(default_factory=_default_navigate)
    approach: PoseRegulatorParams = field(default_factory=_default_approach)
    backout: PoseRegulatorParams = field(default_factory=_default_backout)
    pursuit: PurePursuitParams = field(default_factory=_default_pursuit)
    navigate_speed_mps: float = 0.5
    approach_speed_mps: float = 0.15
    backout_speed_mps: float = 0.2
    turn_radius_m: float | None = None
    lead_in_m: float = 1.0
    path_step_m: float = 0.05
    car_staging_tolerance_m: float = 0.03
    car_staging_lateral_tolerance_m: float = 0.05
    car_staging_heading_tolerance_rad: float = math.radians(8.0)
    car_replan_cross_track_m: float = 0.15
    car_replan_jump_m: float = 0.05
    car_final_law: str = "axis"
    car_k_y_1pm2: float = 100.0
    car_k_yaw_1pm: float = 20.0
    car_replan_interval_s: float = 2.0
    car_max_replans: int = 6
    car_dock_tolerance_m: float = 0.003
    docked_position_tolerance_m: float = 0.004
    docked_heading_tolerance_rad: float = math.radians(0.4)
    docked_ticks: int = 10
    entry_x_m: float = -0.15
    entry_max_lateral_m: float = 0.02
    entry_max_heading_rad: float = math.radians(5.0)
    overshoot_m: float = 0.03
    axis_mode_x_m: float | None = -0.2
    axis_k_y_1pm2: float = 25.0
    axis_k_yaw_1pm: float = 25.0
    dock_lost_timeout_s: float = 0.5
    dock_lost_resume_s: float = 3.0
    wait_settle_s: float = 0.3
    restage_position_m: float = 0.05
    restage_heading_rad: float = math.radians(5.0)
    max_restages: int = 2
    scan_after_s: float = 1.0
    scan_rate_radps: float = 0.3
    scan_amplitude_rad: float = math.radians(40.0)
    navigate_timeout_s: float = 60.0
    wait_detection_timeout_s: float = 15.0
    final_approach_timeout_s: float = 30.0
    retry_timeout_s: float = 40.0
    undock_timeout_s: float = 30.0
    safe_stop_timeout_s: float = 30.0
    fault_clear_s: float = 0.2
    max_retries: int = 3

    def __post_init__(self) -> None:
        """Validate every field; errors name the field, its value and what is expected."""
        if self.car_final_law not in ("axis", "pursuit"):
            raise ValueError(f"car_final_law={self.car_final_law!r}: expected 'axis' or 'pursuit'")
        if self.vehicle not in VEHICLES:
            raise ValueError(f"vehicle={self.vehicle!r}: expected one of {VEHICLES}")
        for name in ("staging_pose_dock", "dock_pose_dock"):
            pose = getattr(self, name)
            if not all(math.isfinite(v) for v in (pose.x_m, pose.y_m, pose.yaw_rad)):
                raise ValueError(f"{name}={pose!r}: expected finite x_m, y_m, yaw_rad")
        positive = (
            "navigate_speed_mps", "approach_speed_mps", "backout_speed_mps", "path_step_m",
            "car_staging_tolerance_m", "car_dock_tolerance_m", "docked_position_tolerance_m",
            "car_staging_lateral_tolerance_m", "car_staging_heading_tolerance_rad",
            "car_replan_cross_track_m", "car_replan_interval_s", "car_replan_jump_m",
            "car_k_y_1pm2", "car_k_yaw_1pm", "restage_position_m", "restage_heading_rad",
            "scan_amplitude_rad", "dock_lost_resume_s",
            "docked_heading_tolerance_rad", "entry_max_lateral_m", "entry_max_heading_rad",
            "overshoot_m", "dock_lost_timeout_s", "navigate_timeout_s", "axis_k_y_1pm2",
            "axis_k_yaw_1pm",
            "wait_detection_timeout_s", "final_approach_timeout_s", "retry_timeout_s",
            "undock_timeout_s", "safe_stop_timeout_s",
        )  # fmt: skip
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}={value!r}: expected a finite number > 0")
        for name in (
            "lead_in_m",
            "wait_settle_s",
            "fault_clear_s",
            "scan_after_s",
            "scan_rate_radps",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name}={value!r}: expected a finite number >= 0")
        if self.axis_mode_x_m is not None and not (
            math.isfinite(self.axis_mode_x_m) and self.axis_mode_x_m < 0.0
        ):
            raise ValueError(f"axis_mode_x_m={self.axis_mode_x_m!r}: expected None or < 0")
        if not (math.isfinite(self.entry_x_m) and self.entry_x_m < 0.0):
            raise ValueError(f"entry_x_m={self.entry_x_m!r}: expected a finite number < 0")
        if self.turn_radius_m is not None and not (
            math.isfinite(self.turn_radius_m) and self.turn_radius_m > 0.0
        ):
            raise ValueError(f"turn_radius_m={self.turn_radius_m!r}: expected None or > 0")
        for name, low in (
            ("docked_ticks", 1),
            ("max_retries", 0),
            ("car_max_replans", 1),
            ("max_restages", 0),
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or value < low:
                raise ValueError(f"{name}={value!r}: expected an int >= {low}")
        if self.approach.allow_reverse:
            raise ValueError("approach.allow_reverse=True: expected False (dock driving forward)")
        if self.docked_position_tolerance_m < self.approach.position_tolerance_m:
            raise ValueError(
                f"docked_position_tolerance_m={self.docked_position_tolerance_m!r}: expected >= "
                f"approach.position_tolerance_m={self.approach.position_tolerance_m!r} (else the "
                "regulator may stop outside the docked check)"
            )
        if self.docked_heading_tolerance_rad < self.approach.heading_tolerance_rad:
            raise ValueError(
                f"docked_heading_tolerance_rad={self.docked_heading_tolerance_rad!r}: expected >= "
                f"approach.heading_tolerance_rad={self.approach.heading_tolerance_rad!r}"
            )

    @property
    def car_turn_radius_m(self) -> float:
        """Dubins turn radius [m]: turn_radius_m, else 1.25 L / tan(steer limit)."""
        if self.turn_radius_m is not None:
            return self.turn_radius_m
        p = self.pursuit
        return 1.25 * p.wheelbase_m / math.tan(p.steer_limit_rad)


# --------------------------------------------------------------------------- outputs
@dataclass(frozen=True, slots=True)
class CommandResult:
    """Answer to dock() / undock() / cancel(): accepted, and why (always a readable reason)."""

    accepted: bool
    reason: str


@dataclass(frozen=True, slots=True)
class MissionOutput:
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


_OUTPUT_SETTERS = tuple(MissionOutput.__dict__[f.name].__set__ for f in fields(MissionOutput))


def _mission_output(*values: object) -> MissionOutput:
    """MissionOutput(*values) with all 12 fields, without the frozen __init__ (~3x cheaper).

    Writes the slots directly; tests compare it with the dataclass constructor.
    """
    obj = object.__new__(MissionOutput)
    for setter, value in zip(_OUTPUT_SETTERS, values, strict=True):
        setter(obj, value)
    return obj


# --------------------------------------------------------------------------- the mission
class DockingMission:
    """The docking state machine; see the module docstring for phases, inputs and outputs."""

    def __init__(self, params: MissionParams | None = None) -> None:
        """Create an IDLE mission with params (defaults: MissionParams())."""
        self.params = params if params is not None else MissionParams()
        p = self.params
        self._nav_reg = PoseRegulator(p.navigate)
        self._app_reg = PoseRegulator(p.approach)
        self._back_reg = PoseRegulator(p.backout)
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
        self._safe_cause = ""
        self._clear_since: float | None = None
        self._lost_since: float | None = None
        self._stable_since: float | None = None
        self._docked_count = 0
        self._pursuit: PurePursuit | None = None
        self._steer = 0.0
        self._axis_mode = False
        self._car_leg = ""
        self._replans = 0
        self._last_plan_t = -math.inf
        self._car_last_pose: tuple[float, Pose2D] | None = None
        self._scan_dir = 0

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
        return self._pursuit.path if self._pursuit is not None else None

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
        *,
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
        """
        if not math.isfinite(t_s):
            raise ValueError(f"t_s={t_s!r}: expected a finite time [s]")
        if self._last_t is not None and t_s < self._last_t:
            raise ValueError(f"t_s={t_s!r}: expected >= previous t_s={self._last_t!r}")
        if pose_dock is not None and not all(
            math.isfinite(v) for v in (pose_dock.x_m, pose_dock.y_m, pose_dock.yaw_rad)
        ):
            raise ValueError(f"pose_dock={pose_dock!r}: expected finite x_m, y_m, yaw_rad")
        self._last_t = t_s
        if self._phase_t0 is None:  # phase entered by a command: its clock starts now
            self._phase_t0 = t_s
        speed = abs(self._last_v) if speed_mps is None else abs(speed_mps)

        fault = fault_reason
        if vehicle_state != VehicleState.OK:
            vs = f"vehicle status {VehicleState(vehicle_state).name}"
            fault = f"{fault}; {vs}" if fault else vs
        if fault and self._phase in ACTIVE_PHASES:
            self._to_safe_stop(fault, "fault")

        twist, reg, pur = _ZERO, None, None
        ph = self._phase
        if ph == Phase.SAFE_STOP:
            self._safe_stop_tick(t_s, fault, dock_seen)
        elif ph == Phase.NAVIGATE:
            twist, reg, pur = self._navigate_tick(t_s, pose_dock, speed)
        elif ph == Phase.WAIT_DETECTION:
            twist = self._wait_tick(t_s, pose_dock, dock_seen, dock_stable)
        elif ph == Phase.FINAL_APPROACH:
            twist, reg, pur = self._approach_tick(t_s, pose_dock, dock_seen, contact_docked, speed)
        elif ph in (Phase.RETRY, Phase.UNDOCK):
            twist, reg, pur = self._backout_tick(t_s, pose_dock, speed)
        if self._phase != ph:
            twist = _ZERO  # a transition this tick: the new phase starts moving next tick
        self._count_direction(twist.v_mps)
        self._last_v = twist.v_mps
        steer = self._steer if self.params.vehicle == ACKERMANN else None
        clear_wd = (
            self._phase == Phase.SAFE_STOP
            and vehicle_state == VehicleState.WATCHDOG
            and not fault_reason
        )
        events = tuple(self._events)  # includes transitions made by commands since last tick
        self._events.clear()
        return _mission_output(
            self._phase,  # phase
            twist,
            steer,  # steer_rad
            self._reason,  # reason
            events,
            self._retries,  # retries
            self._dir_changes,  # direction_changes
            self._phase == Phase.DOCKED,  # docked
            clear_wd,  # clear_watchdog
            t_s - self._phase_t0,  # phase_time_s
            reg,  # regulator
            pur,  # pursuit
        )

    # ----------------------------------------------------------------------- transitions
    def _enter(self, phase: Phase, why: str, reason: str = "") -> None:
        """Switch phase, record the event, reset the per-phase state."""
        self._events.append(f"{self._phase.name}->{phase.name}: {why}")
        self._phase = phase
        self._phase_t0 = self._last_t
        self._reason = reason
        self._lost_since = None
        self._stable_since = None
        self._docked_count = 0
        self._clear_since = None
        self._pursuit = None
        self._axis_mode = False
        self._car_leg = ""
        self._replans = 0
        self._last_plan_t = -math.inf
        self._car_last_pose: tuple[float, Pose2D] | None = None
        self._scan_dir = 0
        if phase == Phase.NAVIGATE:
            self._nav_reg.reset()
        elif phase == Phase.FINAL_APPROACH:
            self._app_reg.reset()
        elif phase in (Phase.RETRY, Phase.UNDOCK):
            self._back_reg.reset()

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
            self._safe_cause = "dock_lost"
        else:
            self._enter(Phase.RETRY, f"retry {self._retries}", reason)

    def _to_safe_stop(self, fault: str, cause: str) -> None:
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
        elif ph == Phase.RETRY:
            resume = Phase.RETRY
        elif ph == Phase.UNDOCK:
            resume = Phase.UNDOCK
        else:
            resume = Phase.NAVIGATE
        self._resume = resume
        self._enter(Phase.SAFE_STOP, f"fault in {ph.name}", fault)
        self._safe_cause = cause

    def _safe_stop_tick(self, t_s: float, fault: str, dock_seen: bool) -> None:
        """Hold zero; resume once the cause has been clear for fault_clear_s, else time out."""
        p = self.params
        lost = self._safe_cause == "dock_lost"
        clear = not fault and (not lost or dock_seen)
        if lost and not fault and t_s - self._phase_t0 >= p.dock_lost_resume_s:
            # still blind: back out to staging on odometry and look again from there
            self._enter(
                self._resume,
                f"dock still not seen after {p.dock_lost_resume_s:g} s",
                f"resumed after: {self._reason}",
            )
            return
        if fault and self._safe_cause == "fault":
            self._reason = fault  # the latest fault text (it may change while stopped)
        if clear:
            if self._clear_since is None:
                self._clear_since = t_s
            if t_s - self._clear_since >= p.fault_clear_s:
                why = "dock seen again" if self._safe_cause == "dock_lost" else "fault cleared"
                self._enter(self._resume, why, f"resumed after: {self._reason}")
                return
        else:
            self._clear_since = None
        if t_s - self._phase_t0 > p.safe_stop_timeout_s:
            self._enter(
                Phase.ABORTED,
                "safe stop timed out",
                f"not cleared within {p.safe_stop_timeout_s:g} s: {self._reason}",
            )

    def _timed_out(self, t_s: float, limit_s: float) -> bool:
        """True if the current phase has lasted longer than limit_s [s]."""
        return t_s - self._phase_t0 > limit_s

    # ----------------------------------------------------------------------- phases
    def _navigate_tick(self, t_s: float, pose: Pose2D | None, speed: float) -> _TickResult:
        """Drive to the staging pose (regulator, or pure pursuit along the approach path)."""
        p = self.params
        if self._timed_out(t_s, p.navigate_timeout_s):
            self._fail(f"staging pose not reached within {p.navigate_timeout_s:g} s")
            return _ZERO, None, None
        if pose is None:
            self._reason = "waiting for a pose estimate"
            return _ZERO, None, None
        self._reason = ""
        if p.vehicle == DIFF_DRIVE:
            twist, st = self._nav_reg.update(pose, p.staging_pose_dock)
            if st.at_goal:
                self._enter(Phase.WAIT_DETECTION, "staging reached")
                return _ZERO, st, None
            return twist, st, None
        twist, st, done = self._car_to_staging(t_s, pose, speed, p.navigate_speed_mps)
        if done:
            self._enter(Phase.WAIT_DETECTION, "staging reached")
            return _ZERO, None, st
        return twist, None, st

    def _wait_tick(
        self, t_s: float, pose: Pose2D | None, dock_seen: bool, dock_stable: bool
    ) -> Twist:
        """At staging: wait for a stable detection (diff drive: scan for the dock in place when
        none comes), then re-stage if the detection moved the estimate, else approach."""
        p = self.params
        if dock_stable:
            if self._stable_since is None:
                self._stable_since = t_s
            if (
                t_s - self._stable_since >= p.wait_settle_s
                and t_s - self._phase_t0 >= p.wait_settle_s
            ):
                local = None if pose is None else to_goal_frame(pose, p.staging_pose_dock)
                if local is None:
                    off = False
                elif p.vehicle == ACKERMANN:  # the same check NAVIGATE ends on
                    off = not self._car_at_staging(pose)
                else:
                    off = (
                        math.hypot(local.x_m, local.y_m) > p.restage_position_m
                        or abs(local.yaw_rad) > p.restage_heading_rad
                    )
                if off and self._restages < p.max_restages:
                    assert local is not None
                    self._restages += 1
                    self._enter(
                        Phase.NAVIGATE,
                        f"re-staging {self._restages}: the detection puts the vehicle at "
                        f"({local.x_m:+.3f} m, {local.y_m:+.3f} m, "
                        f"{math.degrees(local.yaw_rad):+.1f} deg) from staging",
                    )
                    return _ZERO
                self._restages = 0
                self._enter(Phase.FINAL_APPROACH, "stable dock detection")
                return _ZERO
        else:
            self._stable_since = None
        if self._timed_out(t_s, p.wait_detection_timeout_s):
            self._fail(f"no stable dock detection within {p.wait_detection_timeout_s:g} s")
            return _ZERO
        if (
            p.vehicle == DIFF_DRIVE
            and p.scan_rate_radps > 0.0
            and pose is not None
            and not dock_seen
            and t_s - self._phase_t0 >= p.scan_after_s
        ):
            return self._scan_twist(pose)
        return _ZERO

    def _scan_twist(self, pose: Pose2D) -> Twist:
        """Turn in place between staging yaw +- scan_amplitude_rad at scan_rate_radps."""
        p = self.params
        err = wrap_angle(pose.yaw_rad - p.staging_pose_dock.yaw_rad)
        if self._scan_dir == 0:
            self._scan_dir = 1
        if self._scan_dir * err >= p.scan_amplitude_rad:
            self._scan_dir = -self._scan_dir
        return Twist(0.0, self._scan_dir * p.scan_rate_radps)

    def _approach_tick(
        self, t_s: float, pose: Pose2D | None, dock_seen: bool, contact_docked: bool, speed: float
    ) -> _TickResult:
        """Final approach to the dock; docked on contact or pose in tolerance for N ticks."""
        p = self.params
        if contact_docked:
            self._enter(Phase.DOCKED, "dock contact")
            return _ZERO, None, None
        if not dock_seen:
            if self._lost_since is None:
                self._lost_since = t_s
            if t_s - self._lost_since > p.dock_lost_timeout_s:
                self._fail(
                    f"dock lost for more than {p.dock_lost_timeout_s:g} s during the "
                    "final approach",
                    via_safe_stop=True,
                )
                return _ZERO, None, None
        else:
            self._lost_since = None
        if self._timed_out(t_s, p.final_approach_timeout_s):
            self._fail(f"final approach not done within {p.final_approach_timeout_s:g} s")
            return _ZERO, None, None
        if pose is None:
            self._reason = "waiting for a pose estimate"
            return _ZERO, None, None
        local = to_goal_frame(pose, p.dock_pose_dock)
        rho = math.hypot(local.x_m, local.y_m)
        if rho <= p.docked_position_tolerance_m and abs(local.yaw_rad) <= (
            p.docked_heading_tolerance_rad
        ):
            self._docked_count += 1
            if self._docked_count >= p.docked_ticks:
                self._enter(Phase.DOCKED, f"pose within tolerance for {p.docked_ticks} ticks")
                return _ZERO, None, None
        else:
            self._docked_count = 0
        if local.x_m >= p.entry_x_m:
            if abs(local.y_m) > p.entry_max_lateral_m:
                self._fail(
                    f"lateral error {local.y_m:+.3f} m past the dock entry "
                    f"(x >= {p.entry_x_m:g} m) exceeds {p.entry_max_lateral_m:g} m"
                )
                return _ZERO, None, None
            if abs(local.yaw_rad) > p.entry_max_heading_rad:
                self._fail(
                    f"heading error {math.degrees(local.yaw_rad):+.1f} deg past the "
                    f"dock entry exceeds {math.degrees(p.entry_max_heading_rad):g} deg"
                )
                return _ZERO, None, None
        if local.x_m > p.overshoot_m:
            self._fail(f"overshoot: x = {local.x_m:+.3f} m past the dock without contact")
            return _ZERO, None, None
        if p.vehicle == DIFF_DRIVE:
            if (
                not self._axis_mode
                and p.axis_mode_x_m is not None
                and local.x_m >= p.axis_mode_x_m
                and abs(local.y_m) <= p.entry_max_lateral_m
                and abs(local.yaw_rad) <= p.entry_max_heading_rad
            ):
                self._axis_mode = True  # latched for this approach
            if self._axis_mode:
                return (
                    dock_axis_twist(local, p.approach, p.axis_k_y_1pm2, p.axis_k_yaw_1pm),
                    None,
                    None,
                )
            twist, st = self._app_reg.update(pose, p.dock_pose_dock)
            return twist, st, None
        to_go = -local.x_m - p.car_dock_tolerance_m
        if p.car_final_law == "axis":
            if to_go <= 0.0:  # at the dock line: hold still, wait for contact / docked check
                return _ZERO, None, None
            near = p.axis_mode_x_m is not None and local.x_m >= p.axis_mode_x_m
            k_y, k_yaw = (
                (p.axis_k_y_1pm2, p.axis_k_yaw_1pm) if near else (p.car_k_y_1pm2, p.car_k_yaw_1pm)
            )
            kappa = -(k_y * local.y_m + k_yaw * math.sin(local.yaw_rad))
            lim = p.pursuit.steer_limit_rad
            self._steer = max(-lim, min(lim, math.atan(p.pursuit.wheelbase_m * kappa)))
            v = min(
                p.approach_speed_mps,
                max(p.pursuit.speed_min_mps, math.sqrt(2.0 * p.pursuit.decel_mps2 * to_go)),
            )
            return Twist(v, v * math.tan(self._steer) / p.pursuit.wheelbase_m), None, None
        if self._pursuit is None:
            # The dock axis from staging (or from here, if farther out) to lookahead_max_m past
            # the dock: the target stays on the line, so pure pursuit never enters its
            # end-of-path steering hold before contact; the stop is decided here instead.
            d = p.dock_pose_dock
            start_x = min(local.x_m, to_goal_frame(p.staging_pose_dock, d).x_m)
            end_x = p.pursuit.lookahead_max_m
            c, sn = math.cos(d.yaw_rad), math.sin(d.yaw_rad)
            a = (d.x_m + start_x * c, d.y_m + start_x * sn)
            b = (d.x_m + end_x * c, d.y_m + end_x * sn)
            self._start_pursuit(straight_path(a, b, p.path_step_m), p.car_dock_tolerance_m)
        if to_go <= 0.0:  # at the dock line: hold still, wait for contact / the docked check
            return _ZERO, None, None
        floor = p.pursuit.speed_min_mps
        ref = min(p.approach_speed_mps, max(floor, math.sqrt(2.0 * p.pursuit.decel_mps2 * to_go)))
        twist, st = self._pursue(pose, speed, ref)
        return twist, None, st

    def _backout_tick(self, t_s: float, pose: Pose2D | None, speed: float) -> _TickResult:
        """RETRY / UNDOCK: back out to the staging pose."""
        p = self.params
        retry = self._phase == Phase.RETRY
        limit = p.retry_timeout_s if retry else p.undock_timeout_s
        if self._timed_out(t_s, limit):
            if retry:
                self._fail(f"staging pose not regained within {limit:g} s")
            else:
                self._enter(
                    Phase.ABORTED,
                    "undock timed out",
                    f"staging pose not reached within {limit:g} s of undock()",
                )
            return _ZERO, None, None
        if pose is None:
            self._reason = "waiting for a pose estimate"
            return _ZERO, None, None
        done_phase = Phase.WAIT_DETECTION if retry else Phase.IDLE
        done_why = "staging regained" if retry else "undocked: staging reached"
        if p.vehicle == DIFF_DRIVE:
            twist, st = self._back_reg.update(pose, p.staging_pose_dock)
            if st.at_goal:
                self._enter(done_phase, done_why)
                return _ZERO, st, None
            return twist, st, None
        # Car: first back straight out towards staging when in the approach corridor (between
        # staging and the dock, roughly aligned), then - RETRY only - drive forward to the
        # staging pose (re-planned Dubins) unless already there and aligned.
        if self._car_leg == "":
            local = to_goal_frame(pose, p.staging_pose_dock)
            in_corridor = (
                local.x_m > p.car_staging_tolerance_m
                and abs(local.y_m) < 0.3
                and abs(local.yaw_rad) < math.radians(30.0)
            )
            far = math.hypot(local.x_m, local.y_m) > p.car_staging_tolerance_m
            if not retry and not far:
                self._enter(done_phase, done_why)
                return _ZERO, None, None
            self._car_leg = "reverse" if far and (in_corridor or not retry) else "forward"
            if self._car_leg == "reverse":
                path = straight_path(
                    (pose.x_m, pose.y_m),
                    (p.staging_pose_dock.x_m, p.staging_pose_dock.y_m),
                    p.path_step_m,
                )
                self._start_pursuit(path, p.car_staging_tolerance_m)
        if self._car_leg == "reverse":
            assert self._pursuit is not None
            twist, st = self._pursue(pose, speed, -p.backout_speed_mps)
            # an undock keeps backing (it may not drive forward into the dock); a retry that
            # drifts off its line re-plans forward instead
            if not st.at_end and (not retry or abs(st.cross_track_m) <= p.car_replan_cross_track_m):
                return twist, None, st
            if not retry:
                self._enter(done_phase, done_why)
                return _ZERO, None, st
            self._car_leg = "forward"
            self._pursuit = None
        twist, st2, done = self._car_to_staging(t_s, pose, speed, p.backout_speed_mps)
        if done:
            self._enter(done_phase, done_why)
            return _ZERO, None, st2
        return twist, None, st2

    # ----------------------------------------------------------------------- car helpers
    def _pose_jumped(self, t_s: float, pose: Pose2D, speed: float) -> bool:
        """True if the estimate moved more than driving can explain since the last call
        (e.g. corrected by the first dock sighting): car_replan_jump_m / 3 deg of slack."""
        last = self._car_last_pose
        self._car_last_pose = (t_s, pose)
        if last is None:
            return False
        t0, p0 = last
        reach = max(speed, abs(self._last_v)) * max(t_s - t0, 0.0) + self.params.car_replan_jump_m
        moved = math.hypot(pose.x_m - p0.x_m, pose.y_m - p0.y_m)
        turned = abs(wrap_angle(pose.yaw_rad - p0.yaw_rad))
        max_turn = math.radians(3.0) + 2.0 * max(t_s - t0, 0.0)  # 2 rad/s is beyond any car here
        return moved > reach or turned > max_turn

    def _car_at_staging(self, pose: Pose2D) -> bool:
        """Car within the staging tolerances (position along and across, heading)."""
        p = self.params
        local = to_goal_frame(pose, p.staging_pose_dock)
        return (
            abs(local.x_m) <= p.car_staging_tolerance_m
            and abs(local.y_m) <= p.car_staging_lateral_tolerance_m
            and abs(local.yaw_rad) <= p.car_staging_heading_tolerance_rad
        )

    def _car_to_staging(
        self, t_s: float, pose: Pose2D, speed: float, speed_ref: float
    ) -> tuple[Twist, PursuitStatus | None, bool]:
        """Pure pursuit along a Dubins approach path to staging, re-planned when the car is
        off it (e.g. the estimate jumped at the first dock sighting) or arrives misaligned.

        Returns (twist, pursuit status, done); fails the phase after car_max_replans.
        """
        p = self.params
        replan = self._pursuit is None
        st = None
        jumped = self._pose_jumped(t_s, pose, speed)
        if not replan:
            twist, st = self._pursue(pose, speed, speed_ref)
            assert self._pursuit is not None
            off_heading = abs(
                wrap_angle(pose.yaw_rad - self._pursuit.path.heading_at(st.progress_m))
            )
            if st.at_end:
                if self._car_at_staging(pose):
                    return _ZERO, st, True
                replan = True
            elif jumped or (
                (abs(st.cross_track_m) > p.car_replan_cross_track_m or off_heading > _HALF_PI)
                and t_s - self._last_plan_t >= p.car_replan_interval_s
            ):
                replan = True
            else:
                return twist, st, False
        elif self._car_at_staging(pose):
            return _ZERO, None, True
        if self._replans >= p.car_max_replans:
            self._fail(f"staging pose not reached aligned after {self._replans} path plans")
            return _ZERO, st, False
        self._replans += 1
        self._last_plan_t = t_s
        path = ackermann_approach_path(
            pose, p.staging_pose_dock, p.car_turn_radius_m, p.lead_in_m, p.path_step_m
        )
        self._start_pursuit(path, p.car_staging_tolerance_m)
        twist, st = self._pursue(pose, speed, speed_ref)
        return twist, st, False

    def _start_pursuit(self, path: Path, tolerance_m: float) -> None:
        """Begin following path with pure pursuit, end tolerance tolerance_m [m]."""
        params = replace(self.params.pursuit, goal_tolerance_m=tolerance_m)
        self._pursuit = PurePursuit(path, params)

    def _pursue(self, pose: Pose2D, speed: float, speed_ref: float) -> tuple[Twist, PursuitStatus]:
        """One pure pursuit step -> twist (v, v tan(delta) / L) and the pursuit status."""
        assert self._pursuit is not None
        sp, st = self._pursuit.step(pose, speed, speed_ref)
        v = sp.longitudinal
        omega = v * math.tan(sp.steer_rad) / self.params.pursuit.wheelbase_m
        self._steer = sp.steer_rad
        return Twist(v, omega), st

    def _count_direction(self, v: float) -> None:
        """Count sign changes of the commanded speed (|v| below _V_SIGN_EPS_MPS has no sign)."""
        sign = 1 if v > _V_SIGN_EPS_MPS else (-1 if v < -_V_SIGN_EPS_MPS else 0)
        if sign:
            if self._last_v_sign and sign != self._last_v_sign:
                self._dir_changes += 1
            self._last_v_sign = sign
