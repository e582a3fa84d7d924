"""Pure checks of the docking mission: tick inputs, the docked pose, a failed approach, and
whether a vehicle found on the dock may be adopted as DOCKED."""

from __future__ import annotations

import math

from controller.mission_params import MissionParams
from controller.pose_regulator import to_goal_frame
from controller.types import Pose2D


def check_tick_inputs(t_s: float, last_t_s: float | None, pose_dock: Pose2D | None) -> None:
    """Refuse a non-finite or backwards time and a non-finite pose (ValueError naming it)."""
    total = t_s if pose_dock is None else t_s + pose_dock.x_m + pose_dock.y_m + pose_dock.yaw_rad
    finite = math.isfinite(total)  # no NaN or inf among them (one check for the common case)
    if not finite and not math.isfinite(t_s):
        raise ValueError(f"t_s={t_s!r}: expected a finite time [s]")
    if last_t_s is not None and t_s < last_t_s:
        raise ValueError(f"t_s={t_s!r}: expected >= previous t_s={last_t_s!r}")
    if not finite and pose_dock is not None and not (  # a NaN or inf, or the sum overflowed
        math.isfinite(pose_dock.x_m)
        and math.isfinite(pose_dock.y_m)
        and math.isfinite(pose_dock.yaw_rad)
    ):
        raise ValueError(f"pose_dock={pose_dock!r}: expected finite x_m, y_m, yaw_rad")


def within_docked_tolerance(local: Pose2D, p: MissionParams) -> bool:
    """Pose in the docked goal frame within the docked position AND heading tolerances."""
    return (
        math.hypot(local.x_m, local.y_m) <= p.docked_position_tolerance_m
        and abs(local.yaw_rad) <= p.docked_heading_tolerance_rad
    )


def approach_failure(local: Pose2D, p: MissionParams) -> str:
    """Why the final approach failed ("" if it did not): past the dock entry line with too
    large a lateral or heading error, or an overshoot past the dock without contact."""
    if local.x_m >= p.entry_x_m:
        if abs(local.y_m) > p.entry_max_lateral_m:
            return (
                f"lateral error {local.y_m:+.3f} m past the dock entry "
                f"(x >= {p.entry_x_m:g} m) exceeds {p.entry_max_lateral_m:g} m"
            )
        if abs(local.yaw_rad) > p.entry_max_heading_rad:
            return (
                f"heading error {math.degrees(local.yaw_rad):+.1f} deg past the "
                f"dock entry exceeds {math.degrees(p.entry_max_heading_rad):g} deg"
            )
    if local.x_m > p.overshoot_m:
        return f"overshoot: x = {local.x_m:+.3f} m past the dock without contact"
    return ""


def adopt_refusal(pose_dock: Pose2D | None, contact_docked: bool, missing: str,
                  p: MissionParams) -> str:
    """Why a vehicle may NOT be adopted as DOCKED ("" if it may): streams missing, no dock
    contact reported, no measured pose, or the estimate outside the docked tolerances."""
    if missing:
        return f"streams missing: {missing}"
    if not contact_docked:
        return "the vehicle reports no dock contact (nor charging)"
    if pose_dock is None:
        return ("no measured pose: no stable dock pose (nor the autopilot's local position) "
                "received")
    local = to_goal_frame(pose_dock, p.dock_pose_dock)
    if within_docked_tolerance(local, p):
        return ""
    return (f"the estimate ({local.x_m * 1e3:+.1f} mm, {local.y_m * 1e3:+.1f} mm, "
            f"{math.degrees(local.yaw_rad):+.2f} deg from the docked pose) is outside the docked "
            f"tolerance ({p.docked_position_tolerance_m * 1e3:g} mm, "
            f"{math.degrees(p.docked_heading_tolerance_rad):g} deg)")
