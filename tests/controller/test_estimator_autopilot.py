"""Estimator measurement models of an autopilot (MAVLink) vehicle, on synthetic data made here.

Streams as ArduPilot Rover delivers them to the bridge: forward speed (body_velocity), yaw rate
(imu, already in the dock frame's CCW sign), cumulative wheel distances (wheel_distance) and
the local NED pose (local_pose), converted with the dock's local pose.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.angles import wrap_angle
from controller.estimator import DockEstimator, EstimatorParams, PoseEstimate
from controller.frames import DockNed, dock_to_ned
from controller.params import ParamError
from controller.types import (
    BodyVelocitySample,
    DockPoseSample,
    ImuSample,
    LocalPoseSample,
    Measurements,
    Pose2D,
    WheelDistanceSample,
    WheelOdometry,
)

DOCK = DockNed(north_m=12.0, east_m=-4.0, yaw_ned_rad=math.radians(30.0))
TRACK = 0.5


def autopilot_params(**kw: object) -> EstimatorParams:
    """Parameters of an autopilot vehicle whose speed comes as body_velocity."""
    base: dict[str, object] = {"speed_streams": "body_velocity", "track_width_m": TRACK}
    base.update(kw)
    return EstimatorParams(**base)  # type: ignore[arg-type]


def local_sample(t_s: float, pose: Pose2D, noise: tuple[float, float, float] = (0.0, 0.0, 0.0)
                 ) -> LocalPoseSample:
    """The autopilot's local NED pose of a dock-frame pose (plus dock-frame noise)."""
    noisy = Pose2D(pose.x_m + noise[0], pose.y_m + noise[1], pose.yaw_rad + noise[2])
    n, e, yaw = dock_to_ned(DOCK, noisy)
    return LocalPoseSample(t_s, t_s, n, e, yaw)


# ----------------------------------------------------------------------------- params, streams
def test_speed_streams_param_is_validated_and_sets_the_required_streams() -> None:
    with pytest.raises(ParamError) as info:
        EstimatorParams(speed_streams="gps")
    assert "speed_streams='gps'" in str(info.value) and "expected one of" in str(info.value)
    can = DockEstimator()
    assert can.stale_streams(0.0) == ("odometry", "imu", "dock_pose")
    assert can.rate_streams == ("odometry", "imu")
    ap = DockEstimator(autopilot_params())
    assert ap.stale_streams(0.0) == ("body_velocity", "imu", "dock_pose")
    assert ap.rate_streams == ("body_velocity", "imu")
    both = DockEstimator(autopilot_params(speed_streams="body_velocity,wheel_distance",
                                          wheelbase_m=1.0))
    assert both.rate_streams == ("body_velocity", "wheel_distance", "imu", "steering")


def test_an_optional_stream_is_stale_only_once_seen_and_silent() -> None:
    est = DockEstimator(autopilot_params(max_age_local_pose_s=0.5))
    est.set_dock_ned(DOCK)
    assert "local_pose" not in est.stale_streams(0.0)
    est.add_local_pose(local_sample(0.1, Pose2D(-3.0, 0.5, 0.1)))
    assert "local_pose" not in est.stale_streams(0.5)
    assert "local_pose" in est.stale_streams(0.7)


# ----------------------------------------------------------------------------- body velocity
def test_body_velocity_gives_the_speed_and_rejects_a_wild_sample() -> None:
    rng = np.random.default_rng(2)
    est = DockEstimator(autopilot_params())
    for i in range(100):
        t = 0.04 * i
        est.add_body_velocity(BodyVelocitySample(t, t, 0.4 + float(rng.normal(0, 0.02)), 0.0))
    e = est.estimate(4.0)
    # the speed follows the samples (its random walk is fast against 25 Hz): within 2.5 sigma
    assert e.v_mps == pytest.approx(0.4, abs=0.05) and e.body_velocity_rejected == 0
    est.predict_to(4.0)
    before = est.state
    assert est.add_body_velocity(BodyVelocitySample(4.0, 4.0, 3.0, 0.0)) is False
    after = est.estimate(4.0)
    assert after.body_velocity_rejected == 1 and after.faults == ()
    np.testing.assert_allclose(est.state, before, atol=1e-12)


def test_body_velocity_and_gyro_of_one_tick_fuse_like_the_sequential_updates() -> None:
    rng = np.random.default_rng(4)
    fused, seq = DockEstimator(autopilot_params()), DockEstimator(autopilot_params())
    for est in (fused, seq):
        est.initialise_pose(Pose2D(-3.0, 0.2, 0.1), 0.1, 0.05)
    for i in range(200):
        t = 0.04 * i
        bv = BodyVelocitySample(t, t, 0.3 + float(rng.normal(0, 0.02)), 0.0)
        spike = 2.0 if i == 120 else 0.0
        imu = ImuSample(t, 0.2 + 0.01 + float(rng.normal(0, 0.003)) + spike, 0.0, 0.0)
        fused.process(Measurements(t_s=t, body_velocity=(bv,), imu=(imu,)))
        seq.add_body_velocity(bv)
        seq.add_imu(imu)
        seq.predict_to(t)
        np.testing.assert_allclose(fused.state, seq.state, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(fused.covariance, seq.covariance, rtol=1e-7, atol=1e-15)
    a, b = fused.estimate(8.0), seq.estimate(8.0)
    assert a.imu_rejected == b.imu_rejected == 1
    assert a.omega_radps == pytest.approx(0.2, abs=0.02)


# ----------------------------------------------------------------------------- wheel distance
def test_wheel_distances_give_the_same_speeds_as_fine_encoders() -> None:
    # wheel speeds 0.3 -/+ 0.05 m/s: v = 0.3, omega = 0.1 / TRACK
    dist = DockEstimator(autopilot_params(speed_streams="wheel_distance"))
    for i in range(300):
        t = 0.02 * i
        dist.add_wheel_distance(WheelDistanceSample(t, t, 0.25 * t, 0.35 * t))
        dist.add_imu(ImuSample(t, 0.1 / TRACK, 0.0, 0.0))
    e = dist.estimate(6.0)
    assert e.v_mps == pytest.approx(0.3, abs=0.005)
    assert e.omega_radps == pytest.approx(0.1 / TRACK, abs=0.005)
    assert e.odometry_rejected == 0 and e.imu_rejected == 0 and e.faults == ()
    assert "wheel_distance" not in e.stale and "odometry" not in e.stale


def test_wheel_distances_at_rest_make_zero_velocity_updates() -> None:
    est = DockEstimator(autopilot_params(speed_streams="wheel_distance"))
    for i in range(50):
        t = 0.02 * i
        est.step(Measurements(t, wheel_distance=(WheelDistanceSample(t, t, 1.5, 2.5),),
                              imu=(ImuSample(t, 0.02, 0.0, 0.0),)), t)
    e = est.estimate(1.0)
    assert e.zero_velocity_updates >= 40
    assert e.gyro_bias_radps == pytest.approx(0.02, abs=0.002)


def test_tick_odometry_and_wheel_distance_share_the_encoder_model() -> None:
    mpt = 2 * math.pi * 0.1 / 4096
    ticks, dist = DockEstimator(EstimatorParams()), DockEstimator(
        EstimatorParams(speed_streams="wheel_distance"))
    for i in range(100):
        t = 0.01 * i
        n = round(0.5 * t / mpt)
        ticks.add_odometry(WheelOdometry(t, t, n % 65536, n % 65536))
        dist.add_wheel_distance(WheelDistanceSample(t, t, n * mpt, n * mpt))
    # the same speeds; the distances carry no quantisation noise, so they are trusted more
    assert dist.estimate(1.0).v_mps == pytest.approx(ticks.estimate(1.0).v_mps, abs=2e-3)
    assert dist.covariance[3, 3] < ticks.covariance[3, 3]


# ----------------------------------------------------------------------------- local pose
def test_local_pose_needs_the_dock_and_initialises_the_pose() -> None:
    est = DockEstimator(autopilot_params())
    truth = Pose2D(-4.0, 1.0, 0.3)
    assert est.add_local_pose(local_sample(0.1, truth)) is False  # no dock pose in NED yet
    assert not est.initialised
    est.set_dock_ned(DOCK)
    assert est.add_local_pose(local_sample(0.2, truth)) is True
    e = est.estimate(0.2)
    assert e.initialised and e.local_pose_updates == 1
    assert (e.pose_dock.x_m, e.pose_dock.y_m, e.pose_dock.yaw_rad) == pytest.approx(truth)
    assert e.std_x_m == pytest.approx(0.3) and e.std_yaw_rad == pytest.approx(math.radians(3))


def test_local_pose_outlier_is_gated_and_a_drifted_prior_recovers() -> None:
    est = DockEstimator(autopilot_params(reinit_after_rejections=3))
    est.set_dock_ned(DOCK)
    est.add_local_pose(local_sample(0.0, Pose2D(-4.0, 1.0, 0.0)))
    assert est.add_local_pose(local_sample(0.1, Pose2D(-1.0, 1.0, 0.0))) is False
    e = est.estimate(0.1)
    assert e.local_pose_rejected == 1 and e.pose_dock.x_m == pytest.approx(-4.0, abs=0.01)
    for i in range(2, 4):  # the autopilot insists: a prior that drifted, re-initialise
        est.add_local_pose(local_sample(0.1 * i, Pose2D(-1.0, 1.0, 0.0)))
    e = est.estimate(0.3)
    assert e.reinitialisations == 1 and e.pose_dock.x_m == pytest.approx(-1.0)
    assert e.faults == ()


def test_local_pose_is_not_fused_after_a_dock_pose() -> None:
    est = DockEstimator(autopilot_params(local_pose_holdoff_s=5.0))
    est.set_dock_ned(DOCK)
    est.add_dock_pose(DockPoseSample(1.0, 0.0, Pose2D(-1.0, 0.0, 0.0), 7, True))
    before = est.state
    assert est.add_local_pose(local_sample(2.0, Pose2D(-1.2, 0.1, 0.02))) is False
    np.testing.assert_allclose(est.state, before, atol=1e-12)
    assert est.add_local_pose(local_sample(6.5, Pose2D(-1.0, 0.0, 0.0))) is True


# ----------------------------------------------------------------------------- closed loop
def _unicycle_rows(seed: int, duration_s: float, dock_from_s: float
                   ) -> list[tuple[float, Pose2D, PoseEstimate]]:
    """A known unicycle drive with autopilot streams; dock poses from dock_from_s on.

    Truth: 1 ms exact arcs, v 0.4 m/s, omega a slow sine. Autopilot at 25 Hz: speed (0.02 m/s
    noise), yaw rate (bias 0.01 rad/s, 0.003 rad/s noise), local pose at 5 Hz (0.3 m / 3 deg
    noise, plus a 0.15 m offset: the local frame's drift against the dock). Dock poses at
    15 Hz (3 mm / 0.3 deg noise, no latency). Rows (t, truth, estimate) per 40 ms tick.
    """
    rng = np.random.default_rng(seed)
    est = DockEstimator(autopilot_params())
    est.set_dock_ned(DOCK)
    x, y, psi = -9.0, 2.0, -0.2
    rows = []
    for k in range(int(duration_s / 0.04) + 1):
        t = 0.04 * k
        truth = Pose2D(x, y, wrap_angle(psi))
        v, w = 0.4, 0.15 * math.sin(0.3 * t)
        meas = Measurements(
            t_s=t,
            body_velocity=(BodyVelocitySample(t, t, v + float(rng.normal(0, 0.02)), 0.0),),
            imu=(ImuSample(t, w + 0.01 + float(rng.normal(0, 0.003)), 0.0, 0.0),),
            local_pose=(local_sample(t, Pose2D(truth.x_m + 0.15, truth.y_m, truth.yaw_rad),
                                     (float(rng.normal(0, 0.3)), float(rng.normal(0, 0.3)),
                                      float(rng.normal(0, math.radians(3))))),)
            if k % 5 == 0 else (),
            dock_pose=(DockPoseSample(t, 0.0, Pose2D(
                x + float(rng.normal(0, 0.003)), y + float(rng.normal(0, 0.003)),
                wrap_angle(psi + float(rng.normal(0, math.radians(0.3))))), 7, True),)
            if t >= dock_from_s and k % 2 == 0 else ())
        rows.append((t, truth, est.step(meas, t)))
        for _ in range(40):
            h = 0.5 * w * 0.001
            s = v * 0.001 * (math.sin(h) / h if h else 1.0)
            x += s * math.cos(psi + h)
            y += s * math.sin(psi + h)
            psi += w * 0.001
    return rows


def _errors(rows: list[tuple[float, Pose2D, PoseEstimate]], t0: float, t1: float
            ) -> tuple[float, float]:
    """RMS position error [m] and RMS heading error [rad] over t0 <= t < t1."""
    pos, yaw = [], []
    for t, truth, e in rows:
        if t0 <= t < t1:
            pos.append(math.hypot(e.pose_dock.x_m - truth.x_m, e.pose_dock.y_m - truth.y_m))
            yaw.append(wrap_angle(e.pose_dock.yaw_rad - truth.yaw_rad))
    return float(np.sqrt(np.mean(np.square(pos)))), float(np.sqrt(np.mean(np.square(yaw))))


def test_autopilot_streams_converge_then_dock_poses_take_over() -> None:
    rows = _unicycle_rows(seed=11, duration_s=30.0, dock_from_s=20.0)
    pos_nav, yaw_nav = _errors(rows, 10.0, 20.0)
    pos_dock, yaw_dock = _errors(rows, 21.0, 30.0)
    at_dock = next(e for _, _, e in rows if e.dock_updates > 0)
    last = rows[-1][2]
    print(f"navigation prior: position RMS {pos_nav:.3f} m, heading RMS "
          f"{math.degrees(yaw_nav):.2f} deg; dock poses: {pos_dock * 1000:.2f} mm, "
          f"{math.degrees(yaw_dock):.3f} deg; bias {last.gyro_bias_radps:.4f} rad/s; local "
          f"pose updates {at_dock.local_pose_updates} -> {last.local_pose_updates}")
    assert rows[0][2].initialised  # the first local pose initialised the pose
    # the local frame's offset against the dock is more than the prior's std: the camera's first
    # fixes are gated until they re-initialise the pose (a recovery, not a fault), at most once
    assert last.reinitialisations <= 1 and at_dock.t_s < 20.5
    assert pos_nav < 0.25 and yaw_nav < math.radians(2.0)
    assert pos_dock < 0.005 and yaw_dock < math.radians(0.3)
    assert last.gyro_bias_radps == pytest.approx(0.01, abs=0.002)
    assert last.v_mps == pytest.approx(0.4, abs=0.02)
    # once the dock is seen, the drifting local frame is no longer fused
    assert last.local_pose_updates == at_dock.local_pose_updates
    assert last.faults == () and last.body_velocity_rejected == 0 and last.imu_rejected == 0
