"""Differential-drive docking behaviour: pose regulator to staging and dock, dock-axis law.

The vehicle turns in place, so it reaches staging with the polar pose regulator (arriving
forwards, so the camera sees the dock early), scans for the dock by turning on the spot, docks
with the regulator and a speed floor above the motor deadband and, for the last 20 cm, the
dock-axis line law (`dock_axis_twist`): the polar law is singular at its goal and steers after
estimate noise there. Backing out (undock, retry) is the regulator with reverse allowed.
"""

from __future__ import annotations

import math

from controller.angles import wrap_angle
from controller.mission_params import MissionParams
from controller.mission_types import ZERO_TWIST, Move
from controller.path import Path
from controller.pose_regulator import (
    PoseRegulator,
    PoseRegulatorParams,
    saturate_twist,
    to_goal_frame,
)
from controller.types import Phase, Pose2D, Twist


def dock_axis_twist(
    local: Pose2D, approach: PoseRegulatorParams, k_y_1pm2: float, k_yaw_1pm: float
) -> Twist:
    """Final-centimetres law along the dock axis (diff drive), pose in the dock goal frame.

    The polar regulator is singular at its goal: 1 mm of estimate noise at 2 cm range is 3 deg
    of bearing, and it steers after it. Along the axis the error dynamics in arc length s,
    y'' = -k_y y - k_yaw y' (y' = sin(yaw)), have no singularity:

        v = clamp(k_rho * (distance to go), v_min, v_max),   omega = -v (k_y y + k_yaw sin(yaw))

    with approach's k_rho, speed floor and limits (common-factor saturation); zero once the
    distance to go is within approach.position_tolerance_m. The defaults 25 / 25 put the roots
    at 1.0 and 24 /m: the heading lines up within a few cm while the lateral error (already
    ~1 mm from the polar law) is only trimmed, so the heading left at the dock is about 1 /m x
    the lateral offset (1 mm -> 0.06 deg).
    """
    to_go = -local.x_m
    if to_go <= approach.position_tolerance_m:
        return ZERO_TWIST
    gains = approach.gains
    v = min(approach.v_max_mps, max(approach.v_min_mps, gains.k_rho * to_go))
    omega = -v * (k_y_1pm2 * local.y_m + k_yaw_1pm * math.sin(local.yaw_rad))
    v, omega, _ = saturate_twist(v, omega, approach.v_max_mps, approach.omega_max_radps)
    return Twist(v, omega)


class DiffDriveBehaviour:
    """VehicleBehaviour of a differential drive (see the module docstring)."""

    __slots__ = ("params", "_nav_reg", "_app_reg", "_back_reg", "_axis_mode", "_scan_dir")

    steer_rad: float | None = None
    """A differential drive has no steering angle."""

    def __init__(self, params: MissionParams) -> None:
        """One pose regulator per leg (navigate, approach, back out) from params."""
        self.params = params
        self._nav_reg = PoseRegulator(params.navigate)
        self._app_reg = PoseRegulator(params.approach)
        self._back_reg = PoseRegulator(params.backout)
        self._axis_mode = False
        self._scan_dir = 0

    @property
    def path(self) -> Path | None:
        """A differential drive follows no path."""
        return None

    def reset(self, phase: Phase) -> None:
        """Leave axis mode, restart the scan and reset the regulator of the new phase."""
        self._axis_mode = False
        self._scan_dir = 0
        if phase == Phase.NAVIGATE:
            self._nav_reg.reset()
        elif phase == Phase.FINAL_APPROACH:
            self._app_reg.reset()
        elif phase == Phase.RETRY or phase == Phase.UNDOCK:
            self._back_reg.reset()

    def to_staging(self, t_s: float, pose: Pose2D, speed_mps: float, last_v_mps: float) -> Move:
        """Pose regulator to the staging pose (forward arrival, then align in place)."""
        twist, st = self._nav_reg.update(pose, self.params.staging_pose_dock)
        if st.at_goal:
            return Move(ZERO_TWIST, st, None, True)
        return Move(twist, st)

    def off_staging(self, pose: Pose2D) -> bool:
        """Farther than restage_position_m or restage_heading_rad from staging."""
        p = self.params
        local = to_goal_frame(pose, p.staging_pose_dock)
        return (
            math.hypot(local.x_m, local.y_m) > p.restage_position_m
            or abs(local.yaw_rad) > p.restage_heading_rad
        )

    def scan(self, pose: Pose2D) -> Twist:
        """Turn in place between staging yaw +- scan_amplitude_rad at scan_rate_radps."""
        p = self.params
        err = wrap_angle(pose.yaw_rad - p.staging_pose_dock.yaw_rad)
        if self._scan_dir == 0:
            self._scan_dir = 1
        if self._scan_dir * err >= p.scan_amplitude_rad:
            self._scan_dir = -self._scan_dir
        return Twist(0.0, self._scan_dir * p.scan_rate_radps)

    def approach(self, pose: Pose2D, local: Pose2D, speed_mps: float) -> Move:
        """Regulator to the dock; past axis_mode_x_m (within the entry limits) the axis law."""
        p = self.params
        if (
            not self._axis_mode
            and p.axis_mode_x_m is not None
            and local.x_m >= p.axis_mode_x_m
            and abs(local.y_m) <= p.entry_max_lateral_m
            and abs(local.yaw_rad) <= p.entry_max_heading_rad
        ):
            self._axis_mode = True  # latched for this approach
        if self._axis_mode:
            return Move(dock_axis_twist(local, p.approach, p.axis_k_y_1pm2, p.axis_k_yaw_1pm))
        twist, st = self._app_reg.update(pose, p.dock_pose_dock)
        return Move(twist, st)

    def back_out(
        self, t_s: float, pose: Pose2D, speed_mps: float, last_v_mps: float, retry: bool
    ) -> Move:
        """Regulator (reverse allowed) back to the staging pose."""
        twist, st = self._back_reg.update(pose, self.params.staging_pose_dock)
        if st.at_goal:
            return Move(ZERO_TWIST, st, None, True)
        return Move(twist, st)

