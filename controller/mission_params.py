"""Docking mission parameters, declared once with range, unit and doc (controller.params).

Vehicle kinds (DIFF_DRIVE, ACKERMANN) and the default sub-parameters (pose regulators for a
differential drive, pure pursuit for a car) live here too, so the behaviours and the state
machine share one source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from controller.params import choice, integer, number, validate
from controller.pose_regulator import PoseRegulatorParams
from controller.pure_pursuit import PurePursuitParams
from controller.types import Pose2D

DIFF_DRIVE = "diffdrive"
ACKERMANN = "ackermann"
VEHICLES = (DIFF_DRIVE, ACKERMANN)

_DEG = math.pi / 180.0
_PI = math.pi


class FinalLaw(StrEnum):
    """Car final-approach steering law (MissionParams.car_final_law)."""

    AXIS = "axis"
    """Curvature -(k_y y + k_yaw sin(yaw)) along the dock axis."""
    PURSUIT = "pursuit"
    """Pure pursuit on the dock axis line (heading error at the dock ~2 y / lookahead)."""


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


def _timeout(default_s: float, doc: str) -> float:
    """A per-phase timeout [s] in [1 ms, 1 h]."""
    return number(default_s, 1e-3, 3600.0, "s", doc)


@dataclass(frozen=True, slots=True)
class MissionParams:
    """Docking mission parameters (SI units, dock frame); each field's doc is in its declaration.

    Diff drive: pose regulators `navigate` (to staging), `approach` (forward, speed floor),
    `backout` (undock, retry) and the dock-axis law past axis_mode_x_m. Car: `pursuit` along a
    Dubins lead-in path (turn_radius_m None: 1.25 L / tan(steer limit)), re-planned when off it,
    and the car_final_law for the last metres. axis_mode_x_m None: regulator to the end.
    """

    vehicle: str = choice(DIFF_DRIVE, VEHICLES, "vehicle kind: behaviour of the mission")
    staging_pose_dock: Pose2D = Pose2D(-0.7, 0.0, 0.0)
    dock_pose_dock: Pose2D = Pose2D(0.0, 0.0, 0.0)
    navigate: PoseRegulatorParams = field(default_factory=_default_navigate)
    approach: PoseRegulatorParams = field(default_factory=_default_approach)
    backout: PoseRegulatorParams = field(default_factory=_default_backout)
    pursuit: PurePursuitParams = field(default_factory=_default_pursuit)
    navigate_speed_mps: float = number(0.5, 1e-3, 10.0, "m/s", "car speed to staging")
    approach_speed_mps: float = number(0.15, 1e-3, 10.0, "m/s", "car final-approach speed")
    backout_speed_mps: float = number(0.2, 1e-3, 10.0, "m/s", "car backing-out speed")
    turn_radius_m: float | None = None
    lead_in_m: float = number(1.0, 0.0, 20.0, "m", "car straight run before staging")
    path_step_m: float = number(0.05, 1e-3, 1.0, "m", "car path vertex spacing")
    car_staging_tolerance_m: float = number(0.03, 1e-4, 1.0, "m", "car pursuit end at staging")
    car_staging_lateral_tolerance_m: float = number(
        0.05, 1e-4, 1.0, "m", "car at staging only this close to the axis (else re-planned)")
    car_staging_heading_tolerance_rad: float = number(
        8.0 * _DEG, 1e-4, _PI, "rad", "car at staging only this well aligned")
    car_replan_cross_track_m: float = number(
        0.15, 1e-3, 10.0, "m", "re-plan when this far off the path (or heading away from it)")
    car_replan_jump_m: float = number(
        0.05, 1e-3, 10.0, "m", "re-plan at once when the estimate jumps this much beyond driving")
    car_final_law: str = choice(
        FinalLaw.AXIS.value, tuple(law.value for law in FinalLaw), "car final-approach law")
    car_k_y_1pm2: float = number(100.0, 1e-3, 1e4, "1/m^2", "car axis law lateral gain")
    car_k_yaw_1pm: float = number(20.0, 1e-3, 1e3, "1/m", "car axis law heading gain")
    car_replan_interval_s: float = number(2.0, 1e-3, 60.0, "s", "minimum time between re-plans")
    car_max_replans: int = integer(6, 1, 1000, "path plans per phase before a failed attempt")
    car_dock_tolerance_m: float = number(0.003, 1e-4, 0.5, "m", "car pursuit end at the dock")
    docked_position_tolerance_m: float = number(
        0.004, 1e-4, 0.5, "m", "pose docked check: position (with heading, N ticks)")
    docked_heading_tolerance_rad: float = number(
        0.4 * _DEG, 1e-5, 0.5, "rad", "pose docked check: heading")
    docked_ticks: int = integer(10, 1, 100000, "consecutive ticks for the pose docked check")
    entry_x_m: float = number(-0.15, -5.0, -1e-4, "m", "dock-entry line (x, dock goal frame)")
    entry_max_lateral_m: float = number(0.02, 1e-4, 1.0, "m", "max |y| past the entry line")
    entry_max_heading_rad: float = number(
        5.0 * _DEG, 1e-4, 0.5 * _PI, "rad", "max |yaw| past the entry line")
    overshoot_m: float = number(0.03, 1e-4, 1.0, "m", "x beyond the goal that is an overshoot")
    axis_mode_x_m: float | None = -0.2
    axis_k_y_1pm2: float = number(25.0, 1e-3, 1e4, "1/m^2", "dock-axis law lateral gain")
    axis_k_yaw_1pm: float = number(25.0, 1e-3, 1e3, "1/m", "dock-axis law heading gain")
    dock_lost_timeout_s: float = number(
        0.5, 1e-3, 60.0, "s", "dock unseen this long in the final approach: safe stop + retry")
    dock_lost_resume_s: float = number(
        3.0, 1e-3, 600.0, "s", "retry after this long even if the dock is still unseen")
    wait_settle_s: float = number(0.3, 0.0, 60.0, "s", "stable detection this long to approach")
    restage_position_m: float = number(
        0.05, 1e-4, 5.0, "m", "detection this far from staging: re-stage")
    restage_heading_rad: float = number(
        5.0 * _DEG, 1e-4, _PI, "rad", "detection this far off the staging heading: re-stage")
    max_restages: int = integer(2, 0, 100, "re-stagings per attempt (not retries)")
    scan_after_s: float = number(1.0, 0.0, 600.0, "s", "diff drive: scan when unseen this long")
    scan_rate_radps: float = number(0.3, 0.0, 10.0, "rad/s", "scan turn rate (0: no scan)")
    scan_amplitude_rad: float = number(
        40.0 * _DEG, 1e-3, _PI, "rad", "scan within staging yaw +- this")
    navigate_timeout_s: float = _timeout(60.0, "NAVIGATE timeout")
    wait_detection_timeout_s: float = _timeout(15.0, "WAIT_DETECTION timeout")
    final_approach_timeout_s: float = _timeout(30.0, "FINAL_APPROACH timeout")
    retry_timeout_s: float = _timeout(40.0, "RETRY timeout (back to staging)")
    undock_timeout_s: float = _timeout(30.0, "UNDOCK timeout")
    undock_settle_s: float = number(
        0.5, 0.0, 10.0, "s", "UNDOCK: at staging this long, holding zero, before IDLE")
    safe_stop_timeout_s: float = _timeout(30.0, "SAFE_STOP not cleared this long: abort")
    fault_clear_s: float = number(0.2, 0.0, 60.0, "s", "a fault must be clear this long")
    max_retries: int = integer(3, 0, 100, "retries before ABORTED")

    def __post_init__(self) -> None:
        """Validate every declared field, then the optional and cross-field rules."""
        validate(self)
        for name in ("staging_pose_dock", "dock_pose_dock"):
            pose = getattr(self, name)
            if not all(math.isfinite(v) for v in (pose.x_m, pose.y_m, pose.yaw_rad)):
                raise ValueError(f"{name}={pose!r}: expected finite x_m, y_m, yaw_rad")
        if self.axis_mode_x_m is not None and not (
            math.isfinite(self.axis_mode_x_m) and self.axis_mode_x_m < 0.0
        ):
            raise ValueError(f"axis_mode_x_m={self.axis_mode_x_m!r}: expected None or < 0")
        if self.turn_radius_m is not None and not (
            math.isfinite(self.turn_radius_m) and self.turn_radius_m > 0.0
        ):
            raise ValueError(f"turn_radius_m={self.turn_radius_m!r}: expected None or > 0")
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
