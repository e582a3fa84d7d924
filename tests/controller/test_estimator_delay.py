"""Transport-delay compensation: delay from vehicle time stamps, Smith-predictor pose."""

from __future__ import annotations

import math

import pytest

from controller.estimator import DockEstimator, EstimatorParams
from controller.estimator_delay import DelayCompensation
from controller.types import Pose2D, WheelOdometry


def test_synchronised_clock_measures_the_whole_delay_and_clamps_it() -> None:
    d = DelayCompensation(synchronised=True, max_delay_s=0.15)
    for k in range(200):
        d.observe(0.01 * k + 0.04, 0.01 * k)
    assert d.delay_s == pytest.approx(0.04)
    assert d.mean_delay_s == pytest.approx(0.04, abs=1e-4)
    assert d.horizon_s == pytest.approx(0.08, abs=1e-4)
    d.observe(10.0, 9.0)  # 1 s: clamped to max_delay_s
    assert d.delay_s == pytest.approx(0.15)
    d.reset()
    assert d.horizon_s == 0.0


def test_free_clock_takes_the_smallest_delay_for_offset() -> None:
    """Without a common time base a constant delay is indistinguishable from clock offset:
    only the part above the smallest delay seen is compensated."""
    d = DelayCompensation(synchronised=False, max_delay_s=0.15)
    offset = 1234.5  # vehicle booted earlier
    for k in range(100):
        d.observe(offset + 0.01 * k + 0.02, 0.01 * k)  # constant 20 ms
    assert d.horizon_s == pytest.approx(0.0, abs=1e-9)
    d.observe(offset + 1.0 + 0.05, 1.0)  # 30 ms above the smallest
    assert d.delay_s == pytest.approx(0.03)


def test_no_delay_passes_the_pose_through() -> None:
    d = DelayCompensation(synchronised=True, max_delay_s=0.15)
    d.record_command(0.5, 1.0, 0.01)
    pose = Pose2D(-1.0, 0.2, 0.3)
    assert d.predict(pose) is pose


def test_prediction_follows_only_the_commands_within_the_horizon() -> None:
    """Straight commands move the pose along its heading by v * H; older commands (outside the
    horizon) do not count; a partial tick counts pro rata."""
    d = DelayCompensation(synchronised=True, max_delay_s=0.15)
    for _ in range(50):
        d.record_command(-0.3, 0.0, 0.01)  # old: outside the horizon
    for _ in range(20):
        d.record_command(0.5, 0.0, 0.01)
    d.observe(0.045, 0.0)  # d_tx 45 ms, smoothed 2.25 ms: H = 47.25 ms
    h = d.horizon_s
    assert h == pytest.approx(0.04725)
    yaw = math.radians(30.0)
    p = d.predict(Pose2D(-1.0, 0.0, yaw))
    assert p.x_m == pytest.approx(-1.0 + 0.5 * h * math.cos(yaw))
    assert p.y_m == pytest.approx(0.5 * h * math.sin(yaw))
    assert p.yaw_rad == pytest.approx(yaw)


def test_prediction_of_a_turn_is_the_exact_arc() -> None:
    d = DelayCompensation(synchronised=True, max_delay_s=0.15)
    v, w = 0.4, 1.5
    for _ in range(30):
        d.record_command(v, w, 0.01)
    for k in range(400):
        d.observe(0.01 * k + 0.05, 0.01 * k)
    h = d.horizon_s
    p = d.predict(Pose2D(0.0, 0.0, 0.0))
    r = v / w
    assert p.yaw_rad == pytest.approx(w * h)
    assert p.x_m == pytest.approx(r * math.sin(w * h))
    assert p.y_m == pytest.approx(r * (1.0 - math.cos(w * h)))


@pytest.mark.parametrize(("compensate", "expected_s"), [(True, 0.08), (False, 0.0)])
def test_estimator_measures_the_delay_from_odometry_vehicle_time(
        compensate: bool, expected_s: float) -> None:
    est = DockEstimator(EstimatorParams(wheel_radius_m=0.1, track_width_m=0.5,
                                        vehicle_clock_synchronised=True,
                                        compensate_transport_delay=compensate))
    for k in range(300):
        t = 0.01 * k
        est.add_odometry(WheelOdometry(t_s=t + 0.04, t_vehicle_s=t, left_ticks=0, right_ticks=0))
    assert est.delay.horizon_s == pytest.approx(expected_s, abs=1e-4)
    est.reset()
    assert est.delay.horizon_s == 0.0
