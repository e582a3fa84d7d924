"""Kinematic models: exact arc integration (acceptance: 1e-9 m on the circle after 1000 steps)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.angles import angle_diff
from controller.kinematics import (
    arc_step,
    bicycle_rates,
    bicycle_step,
    bicycle_yaw_rate,
    cg_to_rear_axle,
    curvature_to_steer,
    rear_axle_step,
    rear_axle_to_cg,
    rear_axle_yaw_rate,
    sinc,
    slip_angle,
    unicycle_rates,
    unicycle_step,
)
from controller.types import Pose2D

STEPS = 1000
DT_S = 0.01


def _circle_centre(pose: Pose2D, radius_m: float, travel_yaw_rad: float) -> tuple[float, float]:
    """Centre of the CCW (radius > 0) or CW circle tangent to the direction of travel."""
    return (pose.x_m - radius_m * math.sin(travel_yaw_rad),
            pose.y_m + radius_m * math.cos(travel_yaw_rad))


def test_unicycle_stays_on_analytic_circle_after_1000_steps() -> None:
    v, omega = 1.3, 0.45
    start = Pose2D(1.0, -2.0, 0.3)
    radius = v / omega
    cx, cy = _circle_centre(start, radius, start.yaw_rad)
    pose = start
    worst = 0.0
    for _ in range(STEPS):
        pose = unicycle_step(pose, v, omega, DT_S)
        worst = max(worst, abs(math.hypot(pose.x_m - cx, pose.y_m - cy) - radius))
    t = STEPS * DT_S
    yaw_t = start.yaw_rad + omega * t
    exact = (cx + radius * math.sin(yaw_t), cy - radius * math.cos(yaw_t))
    end_err = math.hypot(pose.x_m - exact[0], pose.y_m - exact[1])
    print(f"unicycle: max radial error {worst:.2e} m, end-point error {end_err:.2e} m")
    assert worst <= 1e-9
    assert end_err <= 1e-9
    assert abs(angle_diff(pose.yaw_rad, yaw_t)) <= 1e-12


def test_euler_would_leave_the_circle() -> None:
    """Why the closed form: forward Euler on the same drive spirals out by far more than 1e-9."""
    v, omega = 1.3, 0.45
    x, y, yaw = 1.0, -2.0, 0.3
    radius = v / omega
    cx, cy = _circle_centre(Pose2D(x, y, yaw), radius, yaw)
    for _ in range(STEPS):
        x, y, yaw = x + v * math.cos(yaw) * DT_S, y + v * math.sin(yaw) * DT_S, yaw + omega * DT_S
    assert abs(math.hypot(x - cx, y - cy) - radius) > 1e-4


def test_cg_bicycle_stays_on_analytic_circle_after_1000_steps() -> None:
    l_f, l_r, steer, v = 1.2, 1.7, 0.3, 2.0
    beta = slip_angle(steer, l_f, l_r)
    omega = bicycle_yaw_rate(v, steer, l_f, l_r)
    radius = v / omega
    start = Pose2D(-3.0, 4.0, -2.5)
    cx, cy = _circle_centre(start, radius, start.yaw_rad + beta)
    pose = start
    worst = 0.0
    for _ in range(STEPS):
        pose = bicycle_step(pose, v, steer, DT_S, l_f, l_r)
        worst = max(worst, abs(math.hypot(pose.x_m - cx, pose.y_m - cy) - radius))
    print(f"CG bicycle: max radial error {worst:.2e} m (R = {radius:.3f} m, beta = {beta:.4f})")
    assert worst <= 1e-9
    # The CG circle radius of the kinematic bicycle: R = L / (cos(beta) tan(delta)).
    assert radius == pytest.approx((l_f + l_r) / (math.cos(beta) * math.tan(steer)), rel=1e-12)


def test_rear_axle_bicycle_stays_on_circle_of_radius_l_over_tan_delta() -> None:
    wheelbase, steer, v = 2.9, -0.25, 1.5
    radius = wheelbase / math.tan(steer)  # negative: CW
    start = Pose2D(0.0, 0.0, 1.0)
    cx, cy = _circle_centre(start, radius, start.yaw_rad)
    pose = start
    worst = 0.0
    for _ in range(STEPS):
        pose = rear_axle_step(pose, v, steer, DT_S, wheelbase)
        worst = max(worst, abs(math.hypot(pose.x_m - cx, pose.y_m - cy) - abs(radius)))
    print(f"rear-axle bicycle: max radial error {worst:.2e} m")
    assert worst <= 1e-9


def test_reverse_drive_stays_on_the_same_circle() -> None:
    wheelbase, steer = 2.9, 0.4
    radius = wheelbase / math.tan(steer)
    start = Pose2D(0.5, 0.5, 0.0)
    cx, cy = _circle_centre(start, radius, start.yaw_rad)
    pose = start
    for _ in range(STEPS):
        pose = rear_axle_step(pose, -1.0, steer, DT_S, wheelbase)
    assert abs(math.hypot(pose.x_m - cx, pose.y_m - cy) - radius) <= 1e-9
    # Backwards with left steer turns the heading clockwise.
    assert pose.yaw_rad == pytest.approx(-1.0 * math.tan(steer) / wheelbase * STEPS * DT_S)


@pytest.mark.parametrize("omega", [0.0, 1e-15, -1e-12, 1e-9])
def test_straight_line_limit_has_no_division_by_zero(omega: float) -> None:
    pose = unicycle_step(Pose2D(1.0, 2.0, 0.7), 2.0, omega, 0.5)
    assert pose.x_m == pytest.approx(1.0 + math.cos(0.7), abs=1e-9)
    assert pose.y_m == pytest.approx(2.0 + math.sin(0.7), abs=1e-9)
    assert rear_axle_step(Pose2D(0.0, 0.0, 0.0), 1.0, 0.0, 1.0, 2.9) == Pose2D(1.0, 0.0, 0.0)


def test_sinc_is_continuous_across_the_series_switch() -> None:
    for h in (0.0, 1e-8, 9.999e-5, 1.0001e-4, 0.3):
        expected = 1.0 if h == 0.0 else math.sin(h) / h
        assert sinc(h) == pytest.approx(expected, rel=1e-15, abs=1e-16)
        assert sinc(-h) == sinc(h)


@settings(max_examples=60, deadline=None)
@given(
    v=st.floats(-3.0, 3.0),
    omega=st.floats(-2.0, 2.0),
    dt1=st.floats(0.0, 0.5),
    dt2=st.floats(0.0, 0.5),
    yaw=st.floats(-math.pi, math.pi),
    slip=st.floats(-0.5, 0.5),
)
def test_arc_step_composes_exactly(v: float, omega: float, dt1: float, dt2: float, yaw: float,
                                   slip: float) -> None:
    """Exactness as a property: two steps of dt1 and dt2 equal one step of dt1 + dt2."""
    start = Pose2D(0.3, -0.2, yaw)
    two = arc_step(arc_step(start, v, omega, dt1, slip), v, omega, dt2, slip)
    one = arc_step(start, v, omega, dt1 + dt2, slip)
    assert two.x_m == pytest.approx(one.x_m, abs=1e-12)
    assert two.y_m == pytest.approx(one.y_m, abs=1e-12)
    assert abs(angle_diff(two.yaw_rad, one.yaw_rad)) <= 1e-12


@settings(max_examples=40, deadline=None)
@given(v=st.floats(-3.0, 3.0), steer=st.floats(-0.7, 0.7), yaw=st.floats(-math.pi, math.pi))
def test_steps_match_the_model_rates(v: float, steer: float, yaw: float) -> None:
    """For a tiny dt the step's finite difference is the model's right-hand side (5.14, 5.16)."""
    dt = 1e-7
    pose = Pose2D(1.0, 1.0, yaw)
    nxt = unicycle_step(pose, v, 0.8 * steer, dt)
    rates = unicycle_rates(pose, v, 0.8 * steer)
    assert (nxt.x_m - pose.x_m) / dt == pytest.approx(rates[0], abs=1e-5)
    assert (nxt.y_m - pose.y_m) / dt == pytest.approx(rates[1], abs=1e-5)
    nxt = bicycle_step(pose, v, steer, dt, 1.1, 1.8)
    rates = bicycle_rates(pose, v, steer, 1.1, 1.8)
    assert (nxt.x_m - pose.x_m) / dt == pytest.approx(rates[0], abs=1e-5)
    assert (nxt.y_m - pose.y_m) / dt == pytest.approx(rates[1], abs=1e-5)
    assert angle_diff(nxt.yaw_rad, pose.yaw_rad) / dt == pytest.approx(rates[2], abs=1e-5)


@settings(max_examples=40, deadline=None)
@given(v=st.floats(-3.0, 3.0), steer=st.floats(-0.7, 0.7), yaw=st.floats(-math.pi, math.pi))
def test_cg_and_rear_axle_models_describe_the_same_rigid_motion(v: float, steer: float,
                                                                yaw: float) -> None:
    """CG bicycle at speed v == rear-axle bicycle at v cos(beta) (same car, other point)."""
    l_f, l_r = 1.3, 1.6
    cg = Pose2D(2.0, -1.0, yaw)
    beta = slip_angle(steer, l_f, l_r)
    after_cg = cg_to_rear_axle(bicycle_step(cg, v, steer, 0.7, l_f, l_r), l_r)
    after_rear = rear_axle_step(cg_to_rear_axle(cg, l_r), v * math.cos(beta), steer, 0.7,
                                l_f + l_r)
    assert after_cg.x_m == pytest.approx(after_rear.x_m, abs=1e-9)
    assert after_cg.y_m == pytest.approx(after_rear.y_m, abs=1e-9)
    assert abs(angle_diff(after_cg.yaw_rad, after_rear.yaw_rad)) <= 1e-9
    back = rear_axle_to_cg(cg_to_rear_axle(cg, l_r), l_r)
    assert back.x_m == pytest.approx(cg.x_m) and back.y_m == pytest.approx(cg.y_m)


def test_rear_axle_rate_and_curvature_to_steer_are_inverse() -> None:
    steer = curvature_to_steer(0.2, 2.9)
    assert steer == pytest.approx(math.atan(0.58))
    assert rear_axle_yaw_rate(1.5, steer, 2.9) == pytest.approx(1.5 * 0.2)


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: slip_angle(math.pi / 2, 1.0, 1.0), "steer_rad"),
        (lambda: slip_angle(0.1, -1.0, 1.0), "l_f_m"),
        (lambda: rear_axle_step(Pose2D(0, 0, 0), 1.0, 0.1, 0.1, 0.0), "wheelbase_m"),
        (lambda: unicycle_step(Pose2D(0, 0, 0), math.nan, 0.0, 0.1), "v_mps"),
        (lambda: unicycle_step(Pose2D(0, 0, 0), 1.0, 0.0, math.inf), "dt_s"),
        (lambda: curvature_to_steer(math.nan, 2.9), "curvature_1pm"),
    ],
)
def test_bad_input_raises_naming_the_field(call, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        call()
