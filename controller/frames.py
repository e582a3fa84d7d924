"""Frame conversions between an autopilot's NED/FRD frames and dockpilot's dock frame (one place).

The dock frame (controller.types) is planar, z up: x into the dock, y to the left, yaw
counter-clockwise from x. An autopilot (MAVLink, ArduPilot) reports in its local NED frame
(x north, y east, z down, yaw clockwise from north) and its body FRD frame (x forward, y right,
z down, yaw rate clockwise positive). The dock's own pose in the local NED frame, `DockNed`, is
the navigation prior (`--dock-local N,E,YAW_DEG` or a dock database entry): yaw_ned_rad is the
heading of a vehicle docked on it.

    north ^                               x_dock (into the dock)
          |      dock, facing yaw_ned        ^
          |          [#]                      |
          +----> east             y_dock <----+   (z up, yaw CCW)

A point p_ned = (n, e) and the dock d = (n_d, e_d, psi_d) give, with the planar frame
L = (north, west, up) in which yaw is CCW (yaw_L = -yaw_ned):

    p_dock = Rot(-yaw_L_dock) (p_L - d_L),   yaw_dock = wrap(psi_d - yaw_ned)
"""

from __future__ import annotations

import math
from typing import NamedTuple

from controller.angles import wrap_angle
from controller.types import Pose2D


class DockNed(NamedTuple):
    """The dock's pose in the autopilot's local NED frame: north_m, east_m [m], yaw_ned_rad
    [rad, clockwise from north; the heading of a vehicle docked on it]."""

    north_m: float
    east_m: float
    yaw_ned_rad: float


def ned_to_dock(dock: DockNed, north_m: float, east_m: float, yaw_ned_rad: float) -> Pose2D:
    """Vehicle pose in the dock frame from its local NED position and yaw."""
    dn = north_m - dock.north_m
    dw = -(east_m - dock.east_m)  # west component
    yaw_l_dock = -dock.yaw_ned_rad
    c, s = math.cos(yaw_l_dock), math.sin(yaw_l_dock)
    x = c * dn + s * dw
    y = -s * dn + c * dw
    return Pose2D(x, y, wrap_angle(dock.yaw_ned_rad - yaw_ned_rad))


def dock_to_ned(dock: DockNed, pose_dock: Pose2D) -> tuple[float, float, float]:
    """Inverse of ned_to_dock: (north_m, east_m, yaw_ned_rad) of a dock-frame pose."""
    yaw_l_dock = -dock.yaw_ned_rad
    c, s = math.cos(yaw_l_dock), math.sin(yaw_l_dock)
    dn = c * pose_dock.x_m - s * pose_dock.y_m
    dw = s * pose_dock.x_m + c * pose_dock.y_m
    yaw_ned = wrap_angle(dock.yaw_ned_rad - pose_dock.yaw_rad)
    return dock.north_m + dn, dock.east_m - dw, yaw_ned


def ned_velocity_to_body(vn_mps: float, ve_mps: float, yaw_ned_rad: float) -> tuple[float, float]:
    """Local NED velocity -> body (forward v_mps, left vy_left_mps) at heading yaw_ned_rad."""
    c, s = math.cos(yaw_ned_rad), math.sin(yaw_ned_rad)
    forward = c * vn_mps + s * ve_mps
    right = -s * vn_mps + c * ve_mps
    return forward, -right


def frd_yaw_rate_to_dock(yaw_rate_frd_radps: float) -> float:
    """Body FRD yaw rate (clockwise +, z down) -> dock-frame yaw rate (counter-clockwise +)."""
    return -yaw_rate_frd_radps


DOCK_ORIGIN = Pose2D(0.0, 0.0, 0.0)
"""The dock frame's own origin (the default fiducial pose: the target reported is the dock)."""


def quaternion_yaw_frd(w: float, x: float, y: float, z: float) -> float:
    """Yaw [rad] about the body z-down axis of an FRD quaternion (w, x, y, z); clockwise +."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def body_frd_target_to_dock(x_fwd_m: float, y_right_m: float, yaw_frd_rad: float,
                            fiducial_dock: Pose2D = DOCK_ORIGIN) -> Pose2D:
    """Vehicle pose in the dock frame from the dock fiducial seen in the body FRD frame.

    (x_fwd_m, y_right_m, yaw_frd_rad) is the fiducial frame's pose in the vehicle's body FRD
    frame (MAVLink LANDING_TARGET x, y and the yaw of q; origin at the vehicle's reference
    point); fiducial_dock is that fiducial frame's pose in the dock frame (identity: the target
    reported is the dock frame itself). Planar: z, roll and pitch are ignored.

        body (z up)       x_fwd                 T_dock_body = T_dock_fid * inverse(T_body_fid)
                           ^    [fid] at (x, -y_right), yaw -yaw_frd in the z-up body frame
               y_left <----+
    """
    px, py, th = x_fwd_m, -y_right_m, -yaw_frd_rad  # fiducial in the body frame, z up
    c, s = math.cos(th), math.sin(th)
    ix, iy = -(c * px + s * py), -(-s * px + c * py)  # body in the fiducial frame
    fc, fs = math.cos(fiducial_dock.yaw_rad), math.sin(fiducial_dock.yaw_rad)
    return Pose2D(fiducial_dock.x_m + fc * ix - fs * iy, fiducial_dock.y_m + fs * ix + fc * iy,
                  wrap_angle(fiducial_dock.yaw_rad - th))
