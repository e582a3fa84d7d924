"""Car (Ackermann) docking behaviour: Dubins lead-in + pure pursuit, axis law, reverse out.

A car follows pure pursuit (controller.pure_pursuit) along `ackermann_approach_path`: a Dubins
curve (controller.dubins: forward only, turn radius >= the car's minimum) to a lead-in point on
the dock axis, then straight to the staging pose, re-planned when the car gets off it (estimate
jumps at the first dock sighting). Its final approach steers the dock-axis law as a curvature
(car_final_law "axis", stiffer gains until the last 20 cm; "pursuit" = pure pursuit on the
axis line, whose heading error at the dock is ~2 y / lookahead); backing out is pure pursuit in
reverse, then (retry only) forward to staging again. The twist it returns is
(v, v tan(delta) / L), and steer_rad is delta itself.
"""

from __future__ import annotations

import math
from dataclasses import replace
from enum import IntEnum

from controller.angles import wrap_angle
from controller.dubins import DubinsPath, dubins_shortest
from controller.mission_params import FinalLaw, MissionParams
from controller.mission_types import STILL, ZERO_TWIST, Move
from controller.path import Path
from controller.pose_regulator import to_goal_frame
from controller.pure_pursuit import PurePursuit, PursuitStatus
from controller.types import Phase, Pose2D, Twist

_HALF_PI = 0.5 * math.pi

LEAD_IN_FACTORS = (1.0, 0.5, 0.25, 0.0, 1.5, 2.0, 3.0)
"""Lead-in lengths tried by ackermann_approach_path, as multiples of lead_in_m."""
SHORT_LEAD_IN_PENALTY = 4.0
"""Path metres charged per metre of lead-in below lead_in_m when choosing among them."""
_CORRIDOR_LATERAL_M = 0.3
_CORRIDOR_HEADING_RAD = math.radians(30.0)
"""Between staging and the dock within these: backing out goes straight back (reverse leg)."""
_JUMP_TURN_RAD = math.radians(3.0)
"""Heading slack of the pose-jump check beyond what driving turns [rad]."""


class CarLeg(IntEnum):
    """Leg of a car backing out to staging."""

    NONE = 0
    """Not chosen yet (first tick of the phase)."""
    REVERSE = 1
    """Straight back towards staging."""
    FORWARD = 2
    """Forward along a Dubins path to staging (retry only)."""


_NO_LEG, _REVERSE = CarLeg.NONE, CarLeg.REVERSE
"""Enum members the tick compares against, looked up once (in CPython 3.11 reading a member
off its Enum class costs about four plain attribute reads)."""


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


class CarBehaviour:
    """VehicleBehaviour of a car-like vehicle (see the module docstring)."""

    __slots__ = ("params", "steer_rad", "_axis_law", "_axis_near_x_m", "_near_gains",
                 "_far_gains", "_wheelbase_m", "_steer_limit_rad", "_two_decel_mps2", "_pursuit",
                 "_leg", "_replans", "_last_plan_t", "_last_pose", "_last_pose_t")

    def __init__(self, params: MissionParams) -> None:
        """A car with no path yet, wheels straight."""
        self.params = params
        self.steer_rad: float | None = 0.0
        """Steering angle last commanded [rad] (held while stopped)."""
        self._axis_law = params.car_final_law == FinalLaw.AXIS
        """The final approach steers the dock-axis law (else pure pursuit on the axis line)."""
        near_x = params.axis_mode_x_m
        self._axis_near_x_m = near_x if near_x is not None else math.inf
        self._near_gains = (params.axis_k_y_1pm2, params.axis_k_yaw_1pm)
        self._far_gains = (params.car_k_y_1pm2, params.car_k_yaw_1pm)
        pp = params.pursuit
        self._wheelbase_m = pp.wheelbase_m
        self._steer_limit_rad = pp.steer_limit_rad
        self._two_decel_mps2 = 2.0 * pp.decel_mps2
        """The axis law's stiffer gains from local x >= _axis_near_x_m [m] (inf: never), its
        gains (k_y [1/m^2], k_yaw [1/m]) there and farther out, and the pursuit parameters
        the approach reads: constants of the parameter set, read once here."""
        self._pursuit: PurePursuit | None = None
        self._leg = CarLeg.NONE
        self._replans = 0
        self._last_plan_t = -math.inf
        self._last_pose: Pose2D | None = None
        self._last_pose_t = -math.inf
        """The pose the re-plan check saw last (None: none this phase) and its time [s]."""

    @property
    def path(self) -> Path | None:
        """Path being pursued (None when not following one)."""
        return self._pursuit.path if self._pursuit is not None else None

    def reset(self, phase: Phase) -> None:
        """Drop the path, the back-out leg and the re-plan bookkeeping (steering is kept)."""
        self._pursuit = None
        self._leg = _NO_LEG
        self._replans = 0
        self._last_plan_t = -math.inf
        self._last_pose = None
        self._last_pose_t = -math.inf

    def to_staging(self, t_s: float, pose: Pose2D, speed_mps: float, last_v_mps: float) -> Move:
        """Pure pursuit along the Dubins approach path at navigate_speed_mps."""
        speed_ref = self.params.navigate_speed_mps
        return self._car_to_staging(t_s, pose, speed_mps, last_v_mps, speed_ref)

    def off_staging(self, pose: Pose2D) -> bool:
        """Outside the car staging tolerances (the same check NAVIGATE ends on)."""
        return not self._at_staging(pose)

    def scan(self, pose: Pose2D) -> Twist:
        """A car cannot turn in place: it waits still."""
        return ZERO_TWIST

    def approach(self, pose: Pose2D, local: Pose2D, speed_mps: float) -> Move:
        """Axis law as a curvature, or pure pursuit on the dock axis; stop at the dock line."""
        p = self.params
        to_go = -local.x_m - p.car_dock_tolerance_m
        if self._axis_law:
            if to_go <= 0.0:  # at the dock line: hold still, wait for contact / docked check
                return STILL
            k_y, k_yaw = self._near_gains if local.x_m >= self._axis_near_x_m else self._far_gains
            kappa = -(k_y * local.y_m + k_yaw * math.sin(local.yaw_rad))
            lim = self._steer_limit_rad
            wheelbase = self._wheelbase_m
            # max(-lim, min(lim, a)) and min(v_max, max(v_min, v_stop)) as conditionals, the
            # same operands in the same order (per tick: docs/performance.md, session 4)
            steer = math.atan(wheelbase * kappa)
            steer = steer if steer < lim else lim
            self.steer_rad = steer = steer if steer > -lim else -lim
            v_stop = math.sqrt(self._two_decel_mps2 * to_go)
            v_min = p.pursuit.speed_min_mps
            v = v_stop if v_stop > v_min else v_min
            v = v if v < p.approach_speed_mps else p.approach_speed_mps
            return Move(Twist(v, v * math.tan(steer) / wheelbase))
        if self._pursuit is None:
            self._start_pursuit(self._axis_line(local), p.car_dock_tolerance_m)
        if to_go <= 0.0:  # at the dock line: hold still, wait for contact / the docked check
            return STILL
        floor = p.pursuit.speed_min_mps
        ref = min(p.approach_speed_mps, max(floor, math.sqrt(self._two_decel_mps2 * to_go)))
        twist, st = self._pursue(pose, speed_mps, ref)
        return Move(twist, None, st)

    def _axis_line(self, local: Pose2D) -> Path:
        """The dock axis from staging (or from here, if farther out) to lookahead_max_m past
        the dock: the target stays on the line, so pure pursuit never enters its end-of-path
        steering hold before contact; the stop is decided by approach() instead."""
        p = self.params
        d = p.dock_pose_dock
        start_x = min(local.x_m, to_goal_frame(p.staging_pose_dock, d).x_m)
        end_x = p.pursuit.lookahead_max_m
        c, sn = math.cos(d.yaw_rad), math.sin(d.yaw_rad)
        a = (d.x_m + start_x * c, d.y_m + start_x * sn)
        b = (d.x_m + end_x * c, d.y_m + end_x * sn)
        return straight_path(a, b, p.path_step_m)

    def back_out(
        self, t_s: float, pose: Pose2D, speed_mps: float, last_v_mps: float, retry: bool
    ) -> Move:
        """Back straight out when in the approach corridor, then (retry only) drive forward to
        the staging pose (re-planned Dubins) unless already there and aligned."""
        p = self.params
        if self._leg == _NO_LEG:
            local = to_goal_frame(pose, p.staging_pose_dock)
            in_corridor = (
                local.x_m > p.car_staging_tolerance_m
                and abs(local.y_m) < _CORRIDOR_LATERAL_M
                and abs(local.yaw_rad) < _CORRIDOR_HEADING_RAD
            )
            far = math.hypot(local.x_m, local.y_m) > p.car_staging_tolerance_m
            if not retry and not far:
                return Move(ZERO_TWIST, None, None, True)
            reverse = far and (in_corridor or not retry)
            self._leg = CarLeg.REVERSE if reverse else CarLeg.FORWARD
            if reverse:
                staging = p.staging_pose_dock
                path = straight_path((pose.x_m, pose.y_m), (staging.x_m, staging.y_m),
                                     p.path_step_m)
                self._start_pursuit(path, p.car_staging_tolerance_m)
        if self._leg == _REVERSE:
            twist, st = self._pursue(pose, speed_mps, -p.backout_speed_mps)
            # an undock keeps backing (it may not drive forward into the dock); a retry that
            # drifts off its line re-plans forward instead
            if not st.at_end and (not retry or abs(st.cross_track_m) <= p.car_replan_cross_track_m):
                return Move(twist, None, st)
            if not retry:
                return Move(ZERO_TWIST, None, st, True)
            self._leg = CarLeg.FORWARD
            self._pursuit = None
        return self._car_to_staging(t_s, pose, speed_mps, last_v_mps, p.backout_speed_mps)

    # ----------------------------------------------------------------------- helpers
    def _pose_jumped(self, t_s: float, pose: Pose2D, speed_mps: float, last_v_mps: float) -> bool:
        """True if the estimate moved more than driving can explain since the last call
        (e.g. corrected by the first dock sighting): car_replan_jump_m / 3 deg of slack."""
        p0, t0 = self._last_pose, self._last_pose_t
        self._last_pose, self._last_pose_t = pose, t_s
        if p0 is None:
            return False
        dt = t_s - t0  # >= 0: the mission refuses a time that goes backwards
        speed = abs(last_v_mps)
        speed = speed if speed > speed_mps else speed_mps  # max(speed_mps, |last_v|)
        reach = speed * dt + self.params.car_replan_jump_m
        moved = math.hypot(pose.x_m - p0.x_m, pose.y_m - p0.y_m)
        turned = abs(wrap_angle(pose.yaw_rad - p0.yaw_rad))
        max_turn = _JUMP_TURN_RAD + 2.0 * dt  # 2 rad/s is beyond any car here
        return moved > reach or turned > max_turn

    def _at_staging(self, pose: Pose2D) -> bool:
        """Car within the staging tolerances (position along and across, heading)."""
        p = self.params
        local = to_goal_frame(pose, p.staging_pose_dock)
        return (
            abs(local.x_m) <= p.car_staging_tolerance_m
            and abs(local.y_m) <= p.car_staging_lateral_tolerance_m
            and abs(local.yaw_rad) <= p.car_staging_heading_tolerance_rad
        )

    def _needs_replan(self, t_s: float, pose: Pose2D, st: PursuitStatus, jumped: bool) -> bool:
        """Off the path (or heading away from it) for a re-plan interval, or the pose jumped."""
        p = self.params
        assert self._pursuit is not None
        if jumped:
            return True
        if t_s - self._last_plan_t < p.car_replan_interval_s:
            return False
        if abs(st.cross_track_m) > p.car_replan_cross_track_m:
            return True
        heading = self._pursuit.path.heading_at(st.progress_m)
        return abs(wrap_angle(pose.yaw_rad - heading)) > _HALF_PI

    def _car_to_staging(
        self, t_s: float, pose: Pose2D, speed_mps: float, last_v_mps: float, speed_ref: float
    ) -> Move:
        """Pure pursuit along a Dubins approach path to staging, re-planned when the car is
        off it (e.g. the estimate jumped at the first dock sighting) or arrives misaligned;
        a failed attempt after car_max_replans plans."""
        p = self.params
        st = None
        jumped = self._pose_jumped(t_s, pose, speed_mps, last_v_mps)
        if self._pursuit is not None:
            twist, st = self._pursue(pose, speed_mps, speed_ref)
            if st.at_end:
                if self._at_staging(pose):
                    return Move(ZERO_TWIST, None, st, True)
            elif not self._needs_replan(t_s, pose, st, jumped):
                return Move(twist, None, st)
        elif self._at_staging(pose):
            return Move(ZERO_TWIST, None, None, True)
        if self._replans >= p.car_max_replans:
            why = f"staging pose not reached aligned after {self._replans} path plans"
            return Move(ZERO_TWIST, None, st, False, why)
        self._replans += 1
        self._last_plan_t = t_s
        path = ackermann_approach_path(
            pose, p.staging_pose_dock, p.car_turn_radius_m, p.lead_in_m, p.path_step_m
        )
        self._start_pursuit(path, p.car_staging_tolerance_m)
        twist, st = self._pursue(pose, speed_mps, speed_ref)
        return Move(twist, None, st)

    def _start_pursuit(self, path: Path, tolerance_m: float) -> None:
        """Begin following path with pure pursuit, end tolerance tolerance_m [m]."""
        params = replace(self.params.pursuit, goal_tolerance_m=tolerance_m)
        self._pursuit = PurePursuit(path, params)

    def _pursue(
        self, pose: Pose2D, speed_mps: float, speed_ref: float
    ) -> tuple[Twist, PursuitStatus]:
        """One pure pursuit step -> twist (v, v tan(delta) / L) and the pursuit status."""
        assert self._pursuit is not None
        v, steer, st = self._pursuit.step_values(pose, speed_mps, speed_ref)
        self.steer_rad = steer
        return Twist(v, v * math.tan(steer) / self._wheelbase_m), st
