"""Ackermann docking approach: a Dubins + straight plan to the dock, followed by pure pursuit.

Frame: the dock frame (controller.types), which is the goal frame. The reference point is the
rear axle centre; docked = (0, 0, yaw 0); x points into the dock; the car approaches from x < 0.

    y_dock
      ^      start o--.                    keep-out: before the final straight the rear axle
      |                '-._  Dubins (R_plan)   stays at x <= max(x_start, clearance_x_m)
      |                    '-.___
      +----------------------o================================o==|>  x_dock
                          staging (-1.8, 0, 0)     final straight  goal (0,0,0) + press_m

Plan (`plan_docking_path`), tried in this order; the first that exists is used:
1. "forward": a forward Dubins path (controller.dubins) from the start to the staging pose
   (staging_x_m, 0, 0), then the straight staging -> goal, extended press_m past the goal so the
   vehicle presses into the contact plate. The Dubins radius is R_plan = radius_safety * R_min,
   R_min = L / tan(steer_limit) (1.04 m for L = 0.6 m, 30 deg); the margin (24 deg of the 30)
   leaves pure pursuit steering authority to correct tracking errors on the arcs. Of the six
   words the shortest one that respects the keep-out is taken.
2. "corridor" (not for retries): already near the dock axis, x <= 0, |y| <= corridor_lateral_m,
   |yaw| <= corridor_yaw_rad, and far enough from the dock for pure pursuit alone to close the
   offset: -x >= l ln(e / corridor_tol_m), l = corridor_decay_m, e = |(y, y + l sin yaw)| (the
   amplitude of the decaying lateral error, see below). The plan is just the axis line.
   This is what a replan after a dock-sensor correction on the final straight gives: no jerk,
   no reverse.
3. "closer_staging" (not for retries): as 1 with the staging pose moved towards the dock in
   staging_step_m steps, keeping a final straight >= final_straight_min_m.
4. "reverse": Reeds-Shepp-lite. Reverse first (straight or at +-R_plan full-circle curvature,
   a length in reverse_step_m steps up to max_reverse_m, never towards the dock past the
   keep-out), then plan 1 from the reverse end pose; the cheapest (reverse + forward length)
   wins. One cusp, so at most 2 changes of driving direction even if the initial reverse is
   counted as one.
Why staging at -1.8 m: on a straight, pure pursuit's linearised lateral error obeys
e'' + (2/l_d) e' + (2/l_d^2) e = 0 in arc length (poles (-1 +- i)/l_d, damping 0.71), so an
offset decays by e every l_d of travel. With l_d = 0.2-0.4 m here, 1.8 m of final straight is
4.5-9 decay lengths: the residual of the arcs (a few cm where the curvature jumps, which the
steering rate limit cannot follow) is far below 1 mm at the dock. A shorter straight would also
leave the dock sensor less time to see the fiducial square-on before the end.
Why the keep-out (clearance_x_m = -1.0): until it is aligned on the axis the car never gets
closer to the dock plane than it started or than x = -1 m, so its front (0.75 m ahead of the
rear axle) stays about 1 m short of the plate while it is still turning.

Following (`AckermannApproach`): pure pursuit (controller.pure_pursuit) on each leg, its path
extended by a runout beyond the leg end so the target stays ahead on the dock axis (no end-point
stiffness), lookahead K_dd |v| in [lookahead_min_m, lookahead_max_m], fixed at the smaller
lookahead_near_m within near_dock_m of the end (the last residual decays faster: ~l_d per e).
Speed reference per leg:

    v_ref = min(v_leg, sqrt(v_creep^2 + 2 a max(remaining - creep_distance, 0)))   >= v_creep

(v_creep above the motor deadband, so the car does not stop short), 0 once the leg end is
reached. At a cusp the car stops (|v| < stop_speed_mps), the forward leg is re-planned from the
actual pose, then driven. `at_end` reports the end of the plan; the mission decides "docked".
Units: m, s, rad, m/s, 1/m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from controller.angles import wrap_angle
from controller.dubins import DubinsPath, arc_bounds, dubins_paths
from controller.kinematics import arc_step
from controller.path import Path
from controller.pure_pursuit import PurePursuit, PurePursuitParams, PursuitStatus
from controller.types import AckermannSetpoint, Pose2D

GOAL_POSE_DOCK = Pose2D(0.0, 0.0, 0.0)
"""The docked rear-axle pose in the dock frame."""
_PAST_STAGING_M = 0.2
"""Progress beyond the staging pose [m] after which hold_at_staging no longer applies."""


@dataclass(frozen=True, slots=True)
class ApproachParams:
    """Planner and follower settings (defaults: the examples/default_ackermann.toml car).

    Vehicle: wheelbase_m L [m]; steer_limit_rad [rad].
    Plan: radius_safety R_plan / R_min (>= 1); staging_x_m: staging pose (staging_x_m, 0, 0)
    [m]; press_m: path extension past the goal [m]; final_straight_min_m: shortest final
    straight for a moved staging [m]; staging_step_m: staging move step [m]; clearance_x_m:
    keep-out x limit before the final straight [m]; corridor_lateral_m [m], corridor_yaw_rad
    [rad], corridor_decay_m [m], corridor_tol_m [m]: corridor plan test; reverse_step_m,
    max_reverse_m: reverse leg lengths [m]; spacing_m: path vertex spacing [m].
    Follow: cruise_speed_mps, reverse_speed_mps: leg speeds [m/s]; creep_speed_mps: floor near
    leg ends [m/s] (above the motor deadband); creep_distance_m: creep before a leg end [m];
    decel_mps2: profile deceleration [m/s^2]; lat_accel_max_mps2: curvature speed cap [m/s^2];
    k_dd_s, lookahead_min_m, lookahead_max_m: pure pursuit lookahead [s, m, m];
    lookahead_near_m: lookahead within near_dock_m [m] of the end; end_tolerance_m: a leg ends
    this close to its end (arc length) [m]; stop_speed_mps: |v| under which the car counts as
    stopped at a cusp [m/s].
    """

    wheelbase_m: float = 0.6
    steer_limit_rad: float = math.radians(30.0)
    radius_safety: float = 1.3
    staging_x_m: float = -1.8
    press_m: float = 0.03
    final_straight_min_m: float = 0.5
    staging_step_m: float = 0.1
    clearance_x_m: float = -1.0
    corridor_lateral_m: float = 0.15
    corridor_yaw_rad: float = math.radians(10.0)
    corridor_decay_m: float = 0.4
    corridor_tol_m: float = 0.002
    reverse_step_m: float = 0.25
    max_reverse_m: float = 3.0
    spacing_m: float = 0.05
    cruise_speed_mps: float = 1.0
    reverse_speed_mps: float = 0.4
    creep_speed_mps: float = 0.1
    creep_distance_m: float = 0.15
    decel_mps2: float = 0.4
    lat_accel_max_mps2: float = 0.6
    k_dd_s: float = 0.4
    lookahead_min_m: float = 0.25
    lookahead_max_m: float = 0.6
    lookahead_near_m: float = 0.2
    near_dock_m: float = 0.6
    end_tolerance_m: float = 0.005
    stop_speed_mps: float = 0.02

    def __post_init__(self) -> None:
        """Validate every field; errors name the field, its value and what is expected."""
        positive = ("wheelbase_m", "final_straight_min_m", "staging_step_m", "reverse_step_m",
                    "max_reverse_m", "spacing_m", "cruise_speed_mps", "reverse_speed_mps",
                    "creep_speed_mps", "decel_mps2", "lat_accel_max_mps2", "lookahead_min_m",
                    "lookahead_max_m", "lookahead_near_m", "end_tolerance_m", "stop_speed_mps",
                    "corridor_lateral_m", "corridor_yaw_rad", "corridor_decay_m",
                    "corridor_tol_m")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}={value!r}: expected a finite number > 0")
        for name in ("press_m", "creep_distance_m", "k_dd_s", "near_dock_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name}={value!r}: expected a finite number >= 0")
        if not (0.0 < self.steer_limit_rad < 0.5 * math.pi):
            raise ValueError(f"steer_limit_rad={self.steer_limit_rad!r}: expected in (0, pi/2)")
        if not (math.isfinite(self.radius_safety) and self.radius_safety >= 1.0):
            raise ValueError(f"radius_safety={self.radius_safety!r}: expected a number >= 1")
        if not (math.isfinite(self.staging_x_m)
                and self.staging_x_m <= -self.final_straight_min_m):
            raise ValueError(
                f"staging_x_m={self.staging_x_m!r}: expected <= -final_straight_min_m="
                f"{-self.final_straight_min_m!r}"
            )
        if not math.isfinite(self.clearance_x_m):
            raise ValueError(f"clearance_x_m={self.clearance_x_m!r}: expected a finite number")
        if self.lookahead_max_m < self.lookahead_min_m:
            raise ValueError(
                f"lookahead_max_m={self.lookahead_max_m!r}: expected >= lookahead_min_m="
                f"{self.lookahead_min_m!r}"
            )
        if self.creep_speed_mps > min(self.cruise_speed_mps, self.reverse_speed_mps):
            raise ValueError(
                f"creep_speed_mps={self.creep_speed_mps!r}: expected <= cruise_speed_mps and "
                "reverse_speed_mps"
            )

    @property
    def min_radius_m(self) -> float:
        """Smallest turning radius of the rear axle, L / tan(steer_limit) [m]."""
        return self.wheelbase_m / math.tan(self.steer_limit_rad)

    @property
    def radius_m(self) -> float:
        """Planning radius R_plan = radius_safety * min_radius_m [m]."""
        return self.radius_safety * self.min_radius_m

    @property
    def staging_pose(self) -> Pose2D:
        """The nominal staging pose (staging_x_m, 0, 0) in the dock frame."""
        return Pose2D(self.staging_x_m, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class PlanSegment:
    """One driving leg: `path` driven start -> end, backwards if `reverse`.

    label: what the leg is ("reverse:S", "dubins:LSR+straight", "corridor"); staging_s_m: arc
    length of the staging pose along the path [m] (None if the leg does not pass it); end_pose:
    the planned pose at the leg end (dock frame).
    """

    path: Path
    reverse: bool
    label: str
    staging_s_m: float | None
    end_pose: Pose2D


@dataclass(frozen=True, slots=True)
class PlanStatus:
    """Outcome of a plan.

    ok: a plan exists; kind: "forward" | "corridor" | "closer_staging" | "reverse" | "failed";
    word: Dubins word of the forward leg ("" if none); radius_m: planning radius [m];
    staging_x_m: staging x used [m] (nan for corridor); length_m: total length of all legs [m];
    reverse_length_m: length driven backwards [m]; direction_changes: cusps in the plan;
    final_straight_m: straight on the dock axis before the goal [m]; keepout_x_m: x limit of the
    rear axle before the final straight [m]; reason: why it failed ("" if ok).
    """

    ok: bool
    kind: str
    word: str
    radius_m: float
    staging_x_m: float
    length_m: float
    reverse_length_m: float
    direction_changes: int
    final_straight_m: float
    keepout_x_m: float
    reason: str = ""


@dataclass(frozen=True, slots=True)
class DockingPlan:
    """A docking plan: legs in driving order (the last one ends at the dock) and its status."""

    segments: tuple[PlanSegment, ...]
    status: PlanStatus

    @property
    def path(self) -> Path | None:
        """The final forward leg's path (ends press_m past the goal), None if no plan."""
        return self.segments[-1].path if self.segments else None

    @property
    def direction_changes(self) -> int:
        """Number of cusps (changes of driving direction) between the legs."""
        return sum(a.reverse != b.reverse for a, b in zip(self.segments, self.segments[1:],
                                                         strict=False))


# --------------------------------------------------------------------------- planning
@dataclass(frozen=True, slots=True)
class _Forward:
    """A candidate forward leg before sampling."""

    kind: str
    dubins: DubinsPath | None
    staging_x_m: float
    axis_start_x_m: float  # where the final straight on the axis begins [m]
    length_m: float


def _check_pose(name: str, pose: Pose2D) -> None:
    """Raise ValueError naming a non-finite pose field."""
    for field in ("x_m", "y_m", "yaw_rad"):
        value = getattr(pose, field)
        if not math.isfinite(value):
            raise ValueError(f"{name}.{field}={value!r}: expected a finite number")


def in_corridor(pose_dock: Pose2D, params: ApproachParams | None = None) -> bool:
    """True if pure pursuit on the dock axis alone can dock from pose_dock (plan 2 test)."""
    p = params if params is not None else ApproachParams()
    yaw = wrap_angle(pose_dock.yaw_rad)
    if not (pose_dock.x_m <= GOAL_POSE_DOCK.x_m and abs(pose_dock.y_m) <= p.corridor_lateral_m
            and abs(yaw) <= p.corridor_yaw_rad):
        return False
    # e(s) = exp(-s/l) (A cos(s/l) + B sin(s/l)), A = y, B = y + l sin(yaw): amplitude |(A, B)|.
    lat = pose_dock.y_m
    offset = math.hypot(lat, lat + p.corridor_decay_m * math.sin(yaw))
    needed = p.corridor_decay_m * math.log(max(offset / p.corridor_tol_m, 1.0))
    return GOAL_POSE_DOCK.x_m - pose_dock.x_m >= needed


def _dubins_within(start: Pose2D, staging: Pose2D, radius_m: float,
                   x_limit_m: float) -> DubinsPath | None:
    """Shortest forward Dubins word start -> staging whose rear-axle x stays <= x_limit_m."""
    for candidate in dubins_paths(start, staging, radius_m):
        if candidate.max_x_m() <= x_limit_m + 1e-9:
            return candidate
    return None


def _forward_leg(start: Pose2D, p: ApproachParams, x_limit_m: float,
                 via_staging: bool) -> _Forward | None:
    """Best forward-only leg from start (options 1-3 of the module docstring), or None."""
    r = p.radius_m
    press_x = GOAL_POSE_DOCK.x_m + p.press_m
    staging = p.staging_pose
    d = _dubins_within(start, staging, r, x_limit_m)
    if d is not None:
        return _Forward("forward", d, staging.x_m, staging.x_m, d.length_m + press_x - staging.x_m)
    if via_staging:
        return None
    if in_corridor(start, p):
        return _Forward("corridor", None, math.nan, start.x_m, press_x - start.x_m)
    n_steps = math.floor((-p.final_straight_min_m - staging.x_m) / p.staging_step_m + 1e-9)
    for k in range(1, n_steps + 1):
        x_k = staging.x_m + k * p.staging_step_m
        d = _dubins_within(start, Pose2D(x_k, 0.0, 0.0), r, x_limit_m)
        if d is not None:
            return _Forward("closer_staging", d, x_k, x_k, d.length_m + press_x - x_k)
    return None


def _sample_forward(fwd: _Forward, p: ApproachParams, start: Pose2D) -> PlanSegment:
    """Sample a forward candidate into a PlanSegment (Dubins part + axis straight + press)."""
    press_x = GOAL_POSE_DOCK.x_m + p.press_m
    if fwd.dubins is not None:
        xs, ys = fwd.dubins.sample_xy(p.spacing_m)
        x0 = fwd.axis_start_x_m
        label = f"dubins:{fwd.dubins.word}+straight"
        # Arc length of the staging vertex along the polyline (chords, a bit under the arcs).
        staging_s: float | None = float(np.sum(np.hypot(np.diff(xs), np.diff(ys))))
    else:
        # Corridor: the dock axis from just behind the car (its projection lies on the path).
        x0 = start.x_m - p.lookahead_max_m
        xs, ys = np.array([x0]), np.array([0.0])
        label = "corridor"
        staging_s = None
    n = max(1, math.ceil((press_x - x0) / p.spacing_m))
    line_x = np.linspace(x0, press_x, n + 1)[1:]
    path = Path(np.concatenate((xs, line_x)), np.concatenate((ys, np.zeros(n))),
                initial_yaw_rad=start.yaw_rad if fwd.dubins is not None else 0.0, name=label)
    return PlanSegment(path, False, label, staging_s, Pose2D(press_x, 0.0, 0.0))


def _reverse_leg(start: Pose2D, kappa: float, length_m: float, p: ApproachParams) -> PlanSegment:
    """Reverse leg of length_m [m] at path curvature kappa [1/m] (steering held)."""
    n = max(1, math.ceil(length_m / p.spacing_m))
    xs = [start.x_m]
    ys = [start.y_m]
    for j in range(1, n + 1):
        d = length_m * j / n
        q = arc_step(start, -d, -kappa * d, 1.0)
        xs.append(q.x_m)
        ys.append(q.y_m)
    end = arc_step(start, -length_m, -kappa * length_m, 1.0)
    kind = "S" if kappa == 0.0 else ("L" if kappa > 0.0 else "R")
    label = f"reverse:{kind}"
    return PlanSegment(Path(xs, ys, initial_yaw_rad=wrap_angle(start.yaw_rad + math.pi),
                            name=label), True, label, None, end)


def _status(kind: str, fwd: _Forward | None, p: ApproachParams, x_limit_m: float,
            reverse_m: float = 0.0, reason: str = "") -> PlanStatus:
    """Build a PlanStatus."""
    if fwd is None:
        return PlanStatus(False, kind, "", p.radius_m, math.nan, math.nan, reverse_m, 0,
                          math.nan, x_limit_m, reason)
    return PlanStatus(
        ok=True, kind=kind, word=fwd.dubins.word if fwd.dubins is not None else "",
        radius_m=p.radius_m, staging_x_m=fwd.staging_x_m, length_m=fwd.length_m + reverse_m,
        reverse_length_m=reverse_m, direction_changes=1 if reverse_m > 0.0 else 0,
        final_straight_m=GOAL_POSE_DOCK.x_m + p.press_m - fwd.axis_start_x_m,
        keepout_x_m=x_limit_m,
    )


def keepout_x_limit(start_pose_dock: Pose2D, params: ApproachParams | None = None) -> float:
    """Rear-axle x limit [m] before the final straight: max(start x, clearance_x_m)."""
    p = params if params is not None else ApproachParams()
    return max(start_pose_dock.x_m, p.clearance_x_m)


def plan_forward_leg(start_pose_dock: Pose2D, params: ApproachParams | None = None,
                     x_limit_m: float | None = None,
                     via_staging: bool = False) -> tuple[PlanSegment | None, PlanStatus]:
    """Forward-only leg to the dock (plans 1-3) from start_pose_dock, keep-out x_limit_m [m]
    (default keepout_x_limit(start)); (None, failed status) if there is none."""
    p = params if params is not None else ApproachParams()
    _check_pose("start_pose_dock", start_pose_dock)
    limit = keepout_x_limit(start_pose_dock, p) if x_limit_m is None else x_limit_m
    fwd = _forward_leg(start_pose_dock, p, limit, via_staging)
    if fwd is None:
        return None, _status("failed", None, p, limit, reason="no forward path within keep-out")
    return _sample_forward(fwd, p, start_pose_dock), _status(fwd.kind, fwd, p, limit)


def plan_docking_path(start_pose_dock: Pose2D, params: ApproachParams | None = None,
                      via_staging: bool = False) -> DockingPlan:
    """Plan from the rear-axle pose start_pose_dock (dock frame) to the dock (module docstring).

    via_staging=True (retries) forces the path through the nominal staging pose: no corridor or
    moved staging. A failed plan has no segments and status.ok False with the reason.
    """
    p = params if params is not None else ApproachParams()
    _check_pose("start_pose_dock", start_pose_dock)
    start = Pose2D(start_pose_dock.x_m, start_pose_dock.y_m, wrap_angle(start_pose_dock.yaw_rad))
    limit = keepout_x_limit(start, p)
    fwd = _forward_leg(start, p, limit, via_staging)
    if fwd is not None:
        return DockingPlan((_sample_forward(fwd, p, start),), _status(fwd.kind, fwd, p, limit))

    # Reeds-Shepp-lite: one reverse leg, then a forward leg through the nominal staging pose.
    best: tuple[float, float, float, _Forward, Pose2D] | None = None
    k_plan = 1.0 / p.radius_m
    staging = p.staging_pose
    final_m = GOAL_POSE_DOCK.x_m + p.press_m - staging.x_m
    n_rev = math.floor(p.max_reverse_m / p.reverse_step_m + 1e-9)
    for kappa in (0.0, k_plan, -k_plan):
        for i in range(1, n_rev + 1):
            length = i * p.reverse_step_m
            end = arc_step(start, -length, -kappa * length, 1.0)
            # The reverse arc covers the same points as the forward arc from its end pose.
            if arc_bounds(end, kappa, length)[1] > limit + 1e-9:
                break  # a longer reverse covers this one's points too: it crosses the keep-out
            end = Pose2D(end.x_m, end.y_m, wrap_angle(end.yaw_rad))
            if best is not None and length + math.hypot(
                    end.x_m - staging.x_m, end.y_m - staging.y_m) + final_m >= best[0]:
                continue  # cannot beat the best: a path is at least the straight-line distance
            cand = _forward_leg(end, p, limit, via_staging=True)
            if cand is None:
                continue
            cost = length + cand.length_m
            if best is None or cost < best[0]:
                best = (cost, kappa, length, cand, end)
    if best is None:
        return DockingPlan((), _status(
            "failed", None, p, limit,
            reason=(f"no forward path within the keep-out x <= {limit:.3f} m and no reverse "
                    f"of up to {p.max_reverse_m:g} m that makes one")))
    _, kappa, length, cand, end = best
    rev = _reverse_leg(start, kappa, length, p)
    fwd_seg = _sample_forward(cand, p, end)
    return DockingPlan((rev, fwd_seg), _status("reverse", cand, p, limit, reverse_m=length))


# --------------------------------------------------------------------------- following
@dataclass(frozen=True, slots=True)
class ApproachStatus:
    """What one AckermannApproach step saw and decided.

    plan_ok: a plan exists; segment_index / n_segments: the active leg; reverse: the active leg
    drives backwards; at_end: end of the plan reached (latched, speed 0); at_staging: stopped
    at the staging pose on request; past_staging: the staging pose is behind (final straight);
    waiting_at_cusp: stopping before changing direction; cross_track_m: offset from the leg's
    path [m, + left]; remaining_m: arc length left on the leg [m]; remaining_total_m: on the
    whole plan [m]; speed_ref_mps: speed reference given to pure pursuit [m/s, signed];
    lookahead_m [m]; steer_saturated; direction_changes: executed changes of driving direction
    since construction/reset; replans: plans made; pursuit: pure pursuit's status (None when
    not tracking this tick).
    """

    plan_ok: bool
    segment_index: int
    n_segments: int
    reverse: bool
    at_end: bool
    at_staging: bool
    past_staging: bool
    waiting_at_cusp: bool
    cross_track_m: float
    remaining_m: float
    remaining_total_m: float
    speed_ref_mps: float
    lookahead_m: float
    steer_saturated: bool
    direction_changes: int
    replans: int
    pursuit: PursuitStatus | None


def _with_runout(path: Path, runout_m: float, spacing_m: float) -> Path:
    """`path` extended straight along its last segment by runout_m [m] (pursuit target aid)."""
    x1, y1 = path.vertex(path.n_vertices - 1)
    yaw = float(path.seg_yaw_rad[-1])
    n = max(1, math.ceil(runout_m / spacing_m))
    d = np.linspace(0.0, runout_m, n + 1)[1:]
    init = path.start_yaw_rad if path.has_initial_yaw else None
    return Path(np.concatenate((path.x_m, x1 + d * math.cos(yaw))),
                np.concatenate((path.y_m, y1 + d * math.sin(yaw))),
                initial_yaw_rad=init, name=path.name)


class AckermannApproach:
    """Follows a DockingPlan with pure pursuit: `step(pose_rear_dock, speed)` once per tick.

    The first step plans from its pose if `replan` was not called. `replan(pose)` replaces the
    plan from the current (e.g. corrected) pose; `replan(pose, via_staging=True)` for a retry.
    A failed plan commands zero speed (status.plan_ok False) until a replan succeeds. A leg
    whose direction is opposite to the car's motion waits (zero speed) until the car stops.
    """

    def __init__(self, params: ApproachParams | None = None) -> None:
        """Follow plans made with `params` (defaults: ApproachParams())."""
        self.params = params if params is not None else ApproachParams()
        p = self.params
        self._pp_far = PurePursuitParams(
            wheelbase_m=p.wheelbase_m, k_dd_s=p.k_dd_s, lookahead_min_m=p.lookahead_min_m,
            lookahead_max_m=p.lookahead_max_m, steer_limit_rad=p.steer_limit_rad,
            lat_accel_max_mps2=p.lat_accel_max_mps2, decel_mps2=max(p.decel_mps2, 1.0),
            speed_min_mps=p.creep_speed_mps, goal_tolerance_m=p.end_tolerance_m)
        self._pp_near = replace(self._pp_far, lookahead_min_m=p.lookahead_near_m,
                                lookahead_max_m=p.lookahead_near_m)
        self._runout_m = p.lookahead_max_m + 0.2
        self.reset()

    def reset(self) -> None:
        """Drop the plan and the counters; the next step plans from its pose."""
        self._plan: DockingPlan | None = None
        self._pursuit: PurePursuit | None = None
        self._leg = 0
        self._leg_len = 0.0
        self._remaining = 0.0
        self._at_end = False
        self._cusp_wait = False
        self._past_staging = False
        self._steer_rad = 0.0
        self._last_dir = 0
        self._changes = 0
        self._replans = 0

    # ----------------------------------------------------------------------- queries
    @property
    def plan(self) -> DockingPlan | None:
        """The plan being followed (None before the first plan)."""
        return self._plan

    @property
    def at_end(self) -> bool:
        """True once the end of the plan has been reached (until a replan/reset)."""
        return self._at_end

    @property
    def direction_changes(self) -> int:
        """Changes of driving direction executed since construction/reset."""
        return self._changes

    # ----------------------------------------------------------------------- commands
    def replan(self, pose_rear_dock: Pose2D, via_staging: bool = False) -> PlanStatus:
        """Plan again from pose_rear_dock (dock frame) and follow the new plan from its start."""
        plan = plan_docking_path(pose_rear_dock, self.params, via_staging=via_staging)
        self._replans += 1
        self._load(plan)
        return plan.status

    def step(self, pose_rear_dock: Pose2D, speed_mps: float,
             hold_at_staging: bool = False) -> tuple[AckermannSetpoint, ApproachStatus]:
        """One tick from the rear-axle pose (dock frame) and measured speed [m/s, signed].

        hold_at_staging: stop at the staging pose (e.g. to wait for a dock detection) instead
        of driving through it; release it to continue. Returns (speed + steering, status).
        """
        _check_pose("pose_rear_dock", pose_rear_dock)
        if not math.isfinite(speed_mps):
            raise ValueError(f"speed_mps={speed_mps!r}: expected a finite number")
        if self._plan is None:
            self.replan(pose_rear_dock)
        plan = self._plan
        assert plan is not None
        if not plan.status.ok:
            return self._idle(plan, 0.0, 0.0)
        if self._cusp_wait:
            if abs(speed_mps) > self.params.stop_speed_mps:
                return self._idle(plan, self._remaining, 0.0)
            self._next_leg(pose_rear_dock)
        if self._at_end:
            return self._idle(plan, 0.0, 0.0)

        p = self.params
        leg = plan.segments[self._leg]
        if speed_mps * (-1.0 if leg.reverse else 1.0) < -p.stop_speed_mps:
            return self._idle(plan, self._remaining, 0.0, waiting=True)  # stop before reversing
        pursuit = self._pursuit
        assert pursuit is not None
        last = self._leg == len(plan.segments) - 1
        near = last and self._remaining <= p.near_dock_m
        pursuit.params = self._pp_near if near else self._pp_far
        v_max = p.reverse_speed_mps if leg.reverse else p.cruise_speed_mps
        v_ref = self._profile(self._remaining, v_max)
        holding = hold_at_staging and leg.staging_s_m is not None and not self._past_staging
        if holding:
            assert leg.staging_s_m is not None
            v_ref = min(v_ref, self._profile(leg.staging_s_m - (self._leg_len - self._remaining),
                                             v_max))
        sign = -1.0 if leg.reverse else 1.0
        setpoint, ps = pursuit.step(pose_rear_dock, speed_mps, sign * v_ref)
        self._remaining = max(self._leg_len - ps.progress_m, 0.0)
        at_staging = False
        if leg.staging_s_m is not None:
            if ps.progress_m > leg.staging_s_m + _PAST_STAGING_M:
                self._past_staging = True
            at_staging = holding and ps.progress_m >= leg.staging_s_m - p.end_tolerance_m
        speed_cmd = setpoint.longitudinal
        if self._remaining <= p.end_tolerance_m:
            speed_cmd = 0.0
            if last:
                self._at_end = True
            else:
                self._cusp_wait = True
        elif at_staging:
            speed_cmd = 0.0
        if speed_cmd != 0.0:
            direction = -1 if leg.reverse else 1
            if self._last_dir not in (0, direction):
                self._changes += 1
            self._last_dir = direction
        self._steer_rad = setpoint.steer_rad
        status = ApproachStatus(
            plan_ok=True, segment_index=self._leg, n_segments=len(plan.segments),
            reverse=leg.reverse, at_end=self._at_end, at_staging=at_staging,
            past_staging=self._past_staging, waiting_at_cusp=self._cusp_wait,
            cross_track_m=ps.cross_track_m, remaining_m=self._remaining,
            remaining_total_m=self._remaining + self._later_legs_m(),
            speed_ref_mps=speed_cmd, lookahead_m=ps.lookahead_m, steer_saturated=ps.saturated,
            direction_changes=self._changes, replans=self._replans, pursuit=ps)
        return AckermannSetpoint(speed_cmd, setpoint.steer_rad, is_speed=True), status

    # ----------------------------------------------------------------------- internals
    def _profile(self, remaining_m: float, v_max_mps: float) -> float:
        """Speed reference [m/s] for remaining_m [m] to a stop (module docstring)."""
        p = self.params
        ramp = max(remaining_m - p.creep_distance_m, 0.0)
        return min(v_max_mps, math.sqrt(p.creep_speed_mps ** 2 + 2.0 * p.decel_mps2 * ramp))

    def _load(self, plan: DockingPlan) -> None:
        """Start following `plan` at its first leg."""
        self._plan = plan
        self._at_end = False
        self._cusp_wait = False
        self._past_staging = False
        self._leg = 0
        if plan.status.ok:
            self._start_leg(plan.segments[0])

    def _start_leg(self, leg: PlanSegment) -> None:
        """Fresh pursuit on `leg` (with its runout)."""
        self._pursuit = PurePursuit(_with_runout(leg.path, self._runout_m, self.params.spacing_m),
                                    self._pp_far)
        self._leg_len = leg.path.length_m
        self._remaining = self._leg_len
        assert self._plan is not None
        if leg is self._plan.segments[-1] and leg.staging_s_m is None:
            self._past_staging = True  # corridor leg: already on the final approach

    def _next_leg(self, pose: Pose2D) -> None:
        """After a cusp: re-plan the forward leg from the actual pose, then drive it."""
        plan = self._plan
        assert plan is not None
        self._cusp_wait = False
        self._leg += 1
        leg = plan.segments[self._leg]
        if not leg.reverse and self._leg == len(plan.segments) - 1:
            fresh, st = plan_forward_leg(pose, self.params, x_limit_m=plan.status.keepout_x_m,
                                         via_staging=True)
            if fresh is not None:
                segments = plan.segments[: self._leg] + (fresh,)
                status = replace(plan.status, word=st.word, staging_x_m=st.staging_x_m)
                self._plan = plan = DockingPlan(segments, status)
                leg = fresh
        self._start_leg(leg)

    def _later_legs_m(self) -> float:
        """Length of the legs after the active one [m]."""
        assert self._plan is not None
        return sum(s.path.length_m for s in self._plan.segments[self._leg + 1:])

    def _idle(self, plan: DockingPlan, remaining: float, speed: float,
              waiting: bool = False) -> tuple[AckermannSetpoint, ApproachStatus]:
        """Zero-speed output with the steering held (no plan, cusp wait, or at the end)."""
        n = len(plan.segments)
        leg = plan.segments[self._leg] if n else None
        status = ApproachStatus(
            plan_ok=plan.status.ok, segment_index=self._leg, n_segments=n,
            reverse=bool(leg and leg.reverse), at_end=self._at_end, at_staging=False,
            past_staging=self._past_staging, waiting_at_cusp=self._cusp_wait or waiting,
            cross_track_m=math.nan, remaining_m=remaining,
            remaining_total_m=remaining + (self._later_legs_m() if n else 0.0),
            speed_ref_mps=speed, lookahead_m=math.nan, steer_saturated=False,
            direction_changes=self._changes, replans=self._replans, pursuit=None)
        return AckermannSetpoint(speed, self._steer_rad, is_speed=True), status
