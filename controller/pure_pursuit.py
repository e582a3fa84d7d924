"""Pure pursuit path tracking on the rear-axle bicycle (THEORY 5.7.6, eqs. 5.19-5.21).

The pursued point is the REAR AXLE (it moves tangent to the heading, no slip), and the caller
must integrate that same point (controller.kinematics.rear_axle_step):

                         target (on the path, |target - B| = l_d)
                        .*
                   .  '  |            kappa = 1/R = 2 sin(alpha) / l_d        (5.19)
              .  '       |            tan(delta) = L kappa                    (5.20)
     B  o - - - - - - - -+---->  direction of travel (heading, or heading + pi in reverse)
        rear axle   alpha = angle from the direction of travel to the target, + left

- Lookahead l_d = K_dd |v| clamped to [l_d_min, l_d_max] (5.21 divides by zero at v = 0). If
  the vehicle is farther than 0.8 l_d from the path, l_d grows to 1.25 |cross-track| so the
  circle still cuts the path ahead.
- The target is where the path leaves the circle of radius l_d around the rear axle, solved
  exactly on the segment (interpolated, not snapped to a vertex), so a circular path is pursued
  with curvature exactly 1/R. The search runs forward from the previous target: the target's
  arc length never decreases, so a self-crossing path is never jumped back on. The closest-point
  projection likewise only searches forward from its previous segment: first over the few
  segments a tick's motion can reach (_LOCAL_SEGMENTS), then, if the best of those is the
  window's last segment or farther from the rear axle than the window is long (the pose
  jumped), over the whole search window.
- Reverse: a negative speed reference drives backwards along the path (still start -> end);
  alpha is measured from heading + pi and delta = -atan(L kappa).
- Speed: |v| <= sqrt(a_lat_max / |kappa_path|) over the lookahead window, and near the end
  |v| <= sqrt(2 a_decel * remaining) (floored at v_min until the end is reached).
- End: when the rest of the path lies inside the lookahead circle the target is the end point;
  within lookahead_min/2 of it the steering is held (5.19 gets stiff as the distance -> 0).
  Once the remaining arc length is within goal_tolerance_m (or the rear axle is past the end),
  `at_end` latches and the speed command is 0 (steering held).

Cross-track error is signed with respect to the path direction: + when the rear axle is left
of the path. Units: m, s, rad, m/s, 1/m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from controller.angles import wrap_angle
from controller.params import number, validate
from controller.path import Path, ProjectionValues
from controller.types import AckermannSetpoint, Pose2D

_FAR_FACTOR = 1.25
"""Lookahead used when far off the path: _FAR_FACTOR * |cross-track| (if larger than l_d)."""
_LOCAL_SEGMENTS = 3
"""Segments from the previous projection searched first: a tick moves less than one (5 cm
vertices); the best at the last of them sends the search over the whole window."""


@dataclass(frozen=True, slots=True)
class PurePursuitParams:
    """Pure pursuit tuning (defaults: the `dockpilot track` car, wheelbase 2.9 m, 45 deg).

    wheelbase_m: L [m]; k_dd_s: lookahead gain K_dd [s]; lookahead_min_m / lookahead_max_m:
    clamp of l_d [m]; steer_limit_rad: |delta| limit [rad]; lat_accel_max_mps2: curvature speed
    limit [m/s^2]; decel_mps2: end-of-path approach deceleration [m/s^2]; speed_min_mps: floor
    of the regulated speed before the end [m/s]; goal_tolerance_m: end reached when the remaining
    arc length is below this [m]; search_window_m: how far ahead of the projection the target
    search and the projection look [m] (None: 2 lookahead_max_m + 2).
    """

    wheelbase_m: float = number(2.9, 1e-3, 100.0, "m", "wheelbase L")
    k_dd_s: float = number(1.0, 0.0, 100.0, "s", "lookahead gain K_dd")
    lookahead_min_m: float = number(1.5, 1e-3, 1000.0, "m", "lookahead clamp: minimum")
    lookahead_max_m: float = number(8.0, 1e-3, 1000.0, "m", "lookahead clamp: maximum")
    steer_limit_rad: float = number(math.radians(45.0), 1e-6, 0.5 * math.pi - 1e-6, "rad",
                                    "steering angle limit")
    lat_accel_max_mps2: float = number(1.5, 1e-3, 100.0, "m/s^2", "curvature speed limit")
    decel_mps2: float = number(1.0, 1e-3, 100.0, "m/s^2", "end-of-path deceleration")
    speed_min_mps: float = number(0.1, 0.0, 100.0, "m/s", "regulated speed floor before the end")
    goal_tolerance_m: float = number(0.05, 1e-6, 100.0, "m", "end reached within this arc length")
    search_window_m: float | None = None

    def __post_init__(self) -> None:
        """Validate every declared field, then the optional and cross-field rules."""
        validate(self)
        if self.lookahead_max_m < self.lookahead_min_m:
            raise ValueError(
                f"lookahead_max_m={self.lookahead_max_m!r}: expected >= lookahead_min_m="
                f"{self.lookahead_min_m!r}"
            )
        if self.search_window_m is not None and not (
            math.isfinite(self.search_window_m) and self.search_window_m > 0.0
        ):
            raise ValueError(
                f"search_window_m={self.search_window_m!r}: expected None or a finite number > 0"
            )

    @property
    def window_m(self) -> float:
        """Effective search window [m] ahead of the projection."""
        if self.search_window_m is not None:
            return self.search_window_m
        return 2.0 * self.lookahead_max_m + 2.0

    def lookahead(self, speed_mps: float) -> float:
        """l_d = K_dd |v| clamped to [lookahead_min_m, lookahead_max_m] [m] (5.21)."""
        # min(max(l, lo), hi) as conditionals (per tick: docs/performance.md, session 4)
        look = self.k_dd_s * abs(speed_mps)
        look = self.lookahead_min_m if self.lookahead_min_m > look else look
        return self.lookahead_max_m if self.lookahead_max_m < look else look


class PursuitStatus(NamedTuple):
    """What one pure pursuit step saw and decided.

    cross_track_m: signed offset of the rear axle from the path, + left of the path [m];
    target_index: segment index of the target point; lookahead_m: l_d used [m]; saturated:
    steering hit steer_limit_rad; at_end: end of path reached (latched, speed command 0);
    target_x_m / target_y_m: the target [m]; alpha_rad: angle travel direction -> target [rad];
    curvature_1pm: commanded curvature of the travel direction [1/m, + left]; progress_m: arc
    length of the projection [m]; remaining_m: arc length left to the end [m]; speed_limited:
    curvature, end approach or at_end cut the speed below the reference; reverse: driving
    backwards.
    """

    cross_track_m: float
    target_index: int
    lookahead_m: float
    saturated: bool
    at_end: bool
    target_x_m: float
    target_y_m: float
    alpha_rad: float
    curvature_1pm: float
    progress_m: float
    remaining_m: float
    speed_limited: bool
    reverse: bool


class PurePursuit:
    """Stateful pure pursuit on a Path: `step(pose_rear, speed, speed_ref)` once per tick."""

    def __init__(self, path: Path, params: PurePursuitParams | None = None) -> None:
        """Track `path` with `params` (defaults: PurePursuitParams())."""
        self.path = path
        self.params = params if params is not None else PurePursuitParams()
        self._window_m = self.params.window_m
        # last segment of the search window ahead of each vertex (path.segment_at's index)
        last = path.n_segments - 1
        ends = np.clip(np.searchsorted(path.s_m, path.s_m + self._window_m, side="right") - 1,
                       0, last)
        self._window_end: list[int] = ends.tolist()
        # the local search's last segment ahead of each vertex, and the arc length it spans
        local_ends = np.minimum(np.arange(path.n_vertices) + (_LOCAL_SEGMENTS - 1), ends)
        self._local_end: list[int] = local_ends.tolist()
        self._local_span_m: list[float] = (path.s_m[local_ends + 1] - path.s_m).tolist()
        self._last_segment = last
        self._length_m = path.length_m
        p = self.params
        self._half_goal_tolerance_m = 0.5 * p.goal_tolerance_m
        self._two_decel_mps2 = 2.0 * p.decel_mps2
        self._hold_within_m = 0.5 * p.lookahead_min_m
        """Per-path and per-parameter constants of the tick, computed once here."""
        k_max = path.max_abs_curvature(0.0, path.length_m)
        self._v_curv_min_mps = (
            math.sqrt(self.params.lat_accel_max_mps2 / k_max) if k_max > 0.0 else math.inf
        )
        """Curvature speed limit of the path's sharpest vertex [m/s]: a speed reference at or
        below it is never cut by the curvature, so the window's curvature need not be read."""
        self.reset()

    def reset(self) -> None:
        """Forget progress: the next step projects onto the whole path (earliest part wins)."""
        self._proj_index: int | None = None
        self._target: tuple[int, float, float, float] | None = None  # (index, t, x, y)
        self._at_end = False
        self._steer_rad = 0.0
        self._final_hold = False
        self._held_steer_rad = 0.0

    @property
    def at_end(self) -> bool:
        """True once the end of the path has been reached (until reset)."""
        return self._at_end

    def step(self, pose_rear: Pose2D, speed_mps: float,
             speed_ref_mps: float) -> tuple[AckermannSetpoint, PursuitStatus]:
        """One tick from the rear-axle pose, its measured speed [m/s] and the speed reference
        [m/s, negative = reverse]; returns (speed + steering setpoint, status)."""
        v_cmd, steer, status = self.step_values(pose_rear, speed_mps, speed_ref_mps)
        return AckermannSetpoint(v_cmd, steer, True), status

    def step_values(self, pose_rear: Pose2D, speed_mps: float,
                    speed_ref_mps: float) -> tuple[float, float, PursuitStatus]:
        """step() without building the setpoint record: (speed [m/s, negative = reverse],
        steering angle [rad], status)."""
        if not math.isfinite(pose_rear.x_m + pose_rear.y_m + pose_rear.yaw_rad + speed_mps
                             + speed_ref_mps):  # a NaN or inf among them (or an overflow)
            for name, value in (("pose_rear.x_m", pose_rear.x_m), ("pose_rear.y_m", pose_rear.y_m),
                                ("pose_rear.yaw_rad", pose_rear.yaw_rad), ("speed_mps", speed_mps),
                                ("speed_ref_mps", speed_ref_mps)):
                if not math.isfinite(value):
                    raise ValueError(f"{name}={value!r}: expected a finite number")
        p = self.params
        x, y = pose_rear.x_m, pose_rear.y_m
        reverse = speed_ref_mps < 0.0
        j, t_proj, s_proj, _, _, _, ct, along = self._project(x, y)
        remaining = self._length_m - s_proj - along
        if remaining <= p.goal_tolerance_m:
            self._at_end = True

        look = p.lookahead(speed_mps)
        if abs(ct) > 0.8 * look:
            look = _FAR_FACTOR * abs(ct)
        t_index, tx, ty = self._find_target(x, y, look, j, t_proj, s_proj)

        travel_yaw = pose_rear.yaw_rad + (math.pi if reverse else 0.0)
        dx, dy = tx - x, ty - y
        dist = math.hypot(dx, dy)
        if dist > 1e-9:
            alpha = wrap_angle(math.atan2(dy, dx) - travel_yaw)
            kappa = 2.0 * math.sin(alpha) / dist
        else:
            alpha = 0.0
            kappa = 0.0
        steer = math.atan(kappa * p.wheelbase_m)
        if reverse:
            steer = -steer
        steer, saturated = self._limit_steer(steer, dist)
        v_ref = abs(speed_ref_mps)
        if self._at_end:
            v_cmd = 0.0
            steer = self._steer_rad
        else:
            v_cmd = self._regulated_speed(v_ref, s_proj, look, remaining)
        self._steer_rad = steer
        status = PursuitStatus._make((  # from one tuple: cheaper than binding 13 arguments
            ct, t_index, look, saturated, self._at_end, tx, ty, alpha, kappa, s_proj, remaining,
            v_cmd < v_ref, reverse))
        return (-v_cmd if reverse else v_cmd), steer, status

    def _limit_steer(self, steer: float, dist_m: float) -> tuple[float, bool]:
        """Clamp steer [rad] to the limit; hold it over the last half-lookahead to the end
        point, where (5.19) gets stiff as dist -> 0. Returns (steer, saturated)."""
        p = self.params
        saturated = abs(steer) > p.steer_limit_rad
        if saturated:
            steer = math.copysign(p.steer_limit_rad, steer)
        if self._final_hold or (
            self._target is not None and self._target[1] >= 1.0
            and self._target[0] == self._last_segment and dist_m < self._hold_within_m
        ):
            if not self._final_hold:
                self._final_hold = True
                self._held_steer_rad = steer
            steer = self._held_steer_rad
            saturated = abs(steer) >= p.steer_limit_rad
        return steer, saturated

    def _regulated_speed(
        self, v_ref: float, s_m: float, look_m: float, remaining_m: float
    ) -> float:
        """|v| [m/s]: v_ref limited by the path curvature ahead and the end-of-path stop."""
        p = self.params
        v_curv = math.inf  # the same result as the window's limit when v_ref is below it
        if v_ref > self._v_curv_min_mps:
            k_path = self.path.max_abs_curvature(s_m, s_m + look_m)
            if k_path > 0.0:
                v_curv = math.sqrt(p.lat_accel_max_mps2 / k_path)
        # min/max as conditionals, same operands in the same order (docs/performance.md)
        to_stop_m = remaining_m - self._half_goal_tolerance_m
        to_stop_m = 0.0 if 0.0 > to_stop_m else to_stop_m
        v_end = math.sqrt(self._two_decel_mps2 * to_stop_m)
        v = v_end if v_end < v_curv else v_curv
        v = p.speed_min_mps if p.speed_min_mps > v else v
        return v if v < v_ref else v_ref

    # ----------------------------------------------------------------------- internals
    def _project(self, x: float, y: float) -> ProjectionValues:
        """Closest point, searched forward from the previous projection segment only: over
        _LOCAL_SEGMENTS segments, then over the search window if the best of those is at the
        local window's end or the pose jumped farther off than the local window is long.
        Returns the Projection's fields (Path.project_values)."""
        path = self.path
        i0 = self._proj_index
        if i0 is None:
            proj: ProjectionValues = path.project(x, y)
        else:
            end = self._window_end[i0]
            local_end = self._local_end[i0]
            proj = path.project_values(x, y, i0, local_end)  # step() checked x, y: finite
            if local_end < end and (proj[0] == local_end or proj[5] > self._local_span_m[i0]):
                proj = path.project_values(x, y, i0, end)  # [0]: index, [5]: distance_m
        self._proj_index = proj[0]
        return proj

    def _find_target(self, x: float, y: float, look: float, j: int, t_min: float,
                     s_proj_m: float) -> tuple[int, float, float]:
        """Target (segment index, x_m, y_m): first exit of the path from the lookahead circle
        at or after the previous target (and the projection: segment j, t_min on it, arc length
        s_proj_m [m]); the previous target is held while it is >= look away and not behind the
        projection."""
        path = self.path
        prev = self._target
        if prev is not None:
            if prev[0] < j or (prev[0] == j and prev[1] < t_min):
                prev = None  # the projection has passed it: it is behind, search from there
            elif math.hypot(prev[2] - x, prev[3] - y) >= look:
                return prev[0], prev[2], prev[3]
            elif prev[0] > j or prev[1] > t_min:
                j, t_min = prev[0], prev[1]
        last = self._last_segment
        s_limit = s_proj_m + self._window_m
        look2 = look * look
        while True:
            x0, y0, ddx, ddy = path.segment(j)
            a = ddx * ddx + ddy * ddy
            fx, fy = x0 - x, y0 - y
            b = 2.0 * (fx * ddx + fy * ddy)
            c = fx * fx + fy * fy - look2
            disc = b * b - 4.0 * a * c
            if disc >= 0.0:
                t_exit = (-b + math.sqrt(disc)) / (2.0 * a)
                if t_min <= t_exit <= 1.0:
                    return self._set_target(j, t_exit, x0 + t_exit * ddx, y0 + t_exit * ddy)
            if j == last:
                # The whole rest of the path is inside the circle: aim at the end point. An arc
                # tangent to the heading through it follows a path that ends on a curve exactly.
                ex, ey = path.vertex(last + 1)
                return self._set_target(last, 1.0, ex, ey)
            if path.vertex_s(j + 1) > s_limit:
                break
            j += 1
            t_min = 0.0
        # No exit within the window: aim at the point l_d ahead in arc length (never backwards).
        s_goal = min(s_proj_m + look, path.length_m)
        i, t = path.segment_at(s_goal)
        if prev is not None and (i, t) < (prev[0], prev[1]):
            return prev[0], prev[2], prev[3]
        gx, gy = path.point_at(s_goal)
        return self._set_target(i, t, gx, gy)

    def _set_target(self, index: int, t: float, x: float, y: float) -> tuple[int, float, float]:
        """Store and return the new target."""
        self._target = (index, t, x, y)
        return index, x, y
