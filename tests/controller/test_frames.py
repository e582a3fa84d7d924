"""controller.frames: NED/FRD <-> dock frame, checked on hand-worked cases and round trips."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from controller.angles import wrap_angle
from controller.frames import (
    DockNed,
    body_frd_target_to_dock,
    dock_to_ned,
    frd_yaw_rate_to_dock,
    ned_to_dock,
    ned_velocity_to_body,
    quaternion_yaw_frd,
)
from controller.types import Pose2D


def test_dock_facing_north_hand_cases() -> None:
    """1 m south of a north-facing dock is x = -1; 1 m east of the axis is to the right (y < 0)."""
    dock = DockNed(10.0, 5.0, 0.0)
    p = ned_to_dock(dock, 9.0, 5.0, 0.0)
    assert math.isclose(p.x_m, -1.0) and abs(p.y_m) < 1e-12 and abs(p.yaw_rad) < 1e-12
    p = ned_to_dock(dock, 9.0, 6.0, math.radians(10.0))
    assert math.isclose(p.y_m, -1.0)
    assert math.isclose(p.yaw_rad, math.radians(-10.0))  # turned clockwise = to the right


def test_dock_facing_east_hand_case() -> None:
    """A dock facing east: a vehicle 2 m west of it, heading east, sits at x = -2 on the axis."""
    dock = DockNed(0.0, 0.0, math.pi / 2)
    p = ned_to_dock(dock, 0.0, -2.0, math.pi / 2)
    assert math.isclose(p.x_m, -2.0) and abs(p.y_m) < 1e-12 and abs(p.yaw_rad) < 1e-12
    p = ned_to_dock(dock, 1.0, -2.0, math.pi / 2)  # 1 m north = left of an east-facing vehicle
    assert math.isclose(p.y_m, 1.0)


_f = st.floats(-100.0, 100.0)
_a = st.floats(-math.pi, math.pi)


@given(_f, _f, _a, _f, _f, _a)
def test_round_trip(dn: float, de: float, dyaw: float, n: float, e: float, yaw: float) -> None:
    """dock_to_ned(ned_to_dock(p)) == p."""
    dock = DockNed(dn, de, dyaw)
    back = dock_to_ned(dock, ned_to_dock(dock, n, e, yaw))
    assert math.isclose(back[0], n, abs_tol=1e-9) and math.isclose(back[1], e, abs_tol=1e-9)
    assert abs(math.remainder(back[2] - yaw, 2 * math.pi)) < 1e-9


def test_body_velocity_and_yaw_rate() -> None:
    """Heading east, moving north = sliding to the left; a clockwise FRD rate is negative CCW."""
    v, vy_left = ned_velocity_to_body(1.0, 0.0, math.pi / 2)
    assert abs(v) < 1e-12 and math.isclose(vy_left, 1.0)
    v, vy_left = ned_velocity_to_body(0.0, 2.0, math.pi / 2)
    assert math.isclose(v, 2.0) and abs(vy_left) < 1e-12
    assert frd_yaw_rate_to_dock(0.3) == -0.3


def test_landing_target_hand_cases() -> None:
    """The dock 0.7 m ahead = staging (-0.7, 0, 0); seen 0.2 m to the right = 0.2 m left of it."""
    p = body_frd_target_to_dock(0.7, 0.0, 0.0)
    assert math.isclose(p.x_m, -0.7) and abs(p.y_m) < 1e-12 and abs(p.yaw_rad) < 1e-12
    p = body_frd_target_to_dock(0.7, 0.2, 0.0)
    assert math.isclose(p.x_m, -0.7) and math.isclose(p.y_m, 0.2)
    # vehicle turned 10 deg left (CCW) on the dock: the dock frame is 10 deg clockwise of the body
    p = body_frd_target_to_dock(0.0, 0.0, math.radians(10.0))
    assert math.isclose(p.yaw_rad, math.radians(10.0))
    # a fiducial mounted 0.3 m into the dock, seen 1 m ahead: the vehicle is at x = -0.7
    p = body_frd_target_to_dock(1.0, 0.0, 0.0, Pose2D(0.3, 0.0, 0.0))
    assert math.isclose(p.x_m, -0.7)


@given(_f, _f, _a)
def test_landing_target_round_trip(x: float, y: float, yaw: float) -> None:
    """Projecting the dock origin into the body of a dock-frame pose and back is the identity."""
    c, s = math.cos(yaw), math.sin(yaw)
    # the dock origin in the body frame (z up) of a vehicle at (x, y, yaw)
    bx, by = c * -x + s * -y, -s * -x + c * -y
    p = body_frd_target_to_dock(bx, -by, yaw)  # FRD: y right, yaw of the dock seen clockwise
    assert math.isclose(p.x_m, x, abs_tol=1e-9) and math.isclose(p.y_m, y, abs_tol=1e-9)
    assert abs(wrap_angle(p.yaw_rad - yaw)) < 1e-9


def test_quaternion_yaw_frd() -> None:
    """A rotation of a about z (FRD) has yaw a."""
    a = 0.4
    assert math.isclose(quaternion_yaw_frd(math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)), a)
