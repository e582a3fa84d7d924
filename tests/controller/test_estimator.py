"""Estimator tests on synthetic data generated here: an exact unicycle approach to the dock.

Sensors as the SIL vehicle has them: encoders 100 Hz (uint16 counters starting near the wrap,
true wheel radii 0.2% off nominal), gyro 100 Hz (bias 0.01 rad/s, 0.003 rad/s noise), dock pose
15 Hz with 50 ms latency (3 mm / 0.3 deg noise, 1% outliers of 15..30 mm). Frames are delivered
at the next 100 Hz controller tick, as a lockstep link does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.angles import wrap_angle
from controller.estimator import (
    IB,
    IV,
    IW,
    DockEstimator,
    EstimatorParams,
    PoseEstimate,
    tick_delta,
)
from controller.params import describe
from controller.types import (
    DockPoseSample,
    ImuSample,
    Measurements,
    Pose2D,
    SteeringFeedback,
    WheelOdometry,
)

R_NOM = 0.1
TRACK = 0.5
TPR = 4096


def make_params(**kw: object) -> EstimatorParams:
    """Estimator parameters matching the synthetic vehicle."""
    base = dict(wheel_radius_m=R_NOM, track_width_m=TRACK, ticks_per_rev=TPR)
    base.update(kw)
    return EstimatorParams(**base)  # type: ignore[arg-type]


@dataclass
class Run:
    """Result of one synthetic run: per tick (t, truth x, y, yaw, estimate) and counters."""

    rows: list[tuple[float, float, float, float, PoseEstimate]] = field(default_factory=list)
    outliers_injected: int = 0
    dock_samples: int = 0
    est: DockEstimator | None = None

    def approach_errors(self, x_from: float = -1.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Errors (along x, along y, yaw) over the ticks with truth x > x_from."""
        ex, ey, eyaw = [], [], []
        for _, x, y, yaw, e in self.rows:
            if x > x_from and e.initialised:
                ex.append(e.pose_dock.x_m - x)
                ey.append(e.pose_dock.y_m - y)
                eyaw.append(wrap_angle(e.pose_dock.yaw_rad - yaw))
        return np.array(ex), np.array(ey), np.array(eyaw)

    def position_rms_m(self, x_from: float = -1.5) -> float:
        """RMS position error [m] over the last part of the approach (truth x > x_from)."""
        ex, ey, _ = self.approach_errors(x_from)
        return float(np.sqrt(np.mean(ex**2 + ey**2)))


def simulate(
    seed: int,
    params: EstimatorParams | None = None,
    *,
    start: tuple[float, float, float] = (-2.6, 0.4, 0.3),
    outlier_rate: float = 0.01,
    outlier_min_m: float = 0.015,
    gyro_bias: float = 0.01,
    radius_scale: tuple[float, float] = (1.002, 0.998),
    latency_s: float = 0.05,
    max_time_s: float = 40.0,
    circle: bool = False,
    tick_offset: int = 65400,
) -> Run:
    """Exact unicycle (1 ms exact arcs) driven towards the dock, sensors, estimator at 100 Hz.

    circle=True drives a slow circle instead (for long outlier statistics).
    """
    rng = np.random.default_rng(seed)
    est = DockEstimator(params or make_params())
    run = Run(est=est)
    dt = 0.001
    period = 0.01
    x, y, psi = start
    v = 0.0
    pos_l = pos_r = 0.0
    mpt_l = 2 * math.pi * R_NOM * radius_scale[0] / TPR
    mpt_r = 2 * math.pi * R_NOM * radius_scale[1] / TPR
    odo: list[WheelOdometry] = []
    imu: list[ImuSample] = []
    dock: list[DockPoseSample] = []
    images: list[tuple[float, float, float, float]] = []
    step = 0
    k = 0
    while True:
        t_tick = k * period
        e = est.step(Measurements(t_s=t_tick, odometry=tuple(odo), imu=tuple(imu),
                                  dock_pose=tuple(dock)), t_tick)
        odo, imu, dock = [], [], []
        run.rows.append((t_tick, x, y, psi, e))
        if (not circle and x >= -0.002) or t_tick >= max_time_s:
            break
        t_recv = (k + 1) * period
        for _ in range(10):
            if circle:
                v_des, w = 0.1, 0.2
            else:
                v_des = min(0.3, max(0.05, 0.5 * math.hypot(x, y)))
                w = max(-1.0, min(1.0, 2.0 * wrap_angle(-math.atan(2.0 * y) - psi)))
            v += max(-0.5 * dt, min(0.5 * dt, v_des - v))
            h = 0.5 * w * dt
            s = v * dt * (math.sin(h) / h if h != 0.0 else 1.0)
            x += s * math.cos(psi + h)
            y += s * math.sin(psi + h)
            psi += w * dt
            pos_l += (v - 0.5 * w * TRACK) * dt
            pos_r += (v + 0.5 * w * TRACK) * dt
            step += 1
            t = step * dt
            if step % 10 == 3:  # encoders and gyro at 100 Hz, vehicle time stamps
                odo.append(WheelOdometry(
                    t_s=t_recv, t_vehicle_s=t,
                    left_ticks=(tick_offset + math.floor(pos_l / mpt_l)) % 65536,
                    right_ticks=(tick_offset + math.floor(pos_r / mpt_r)) % 65536))
                imu.append(ImuSample(t_s=t_recv, yaw_rate_radps=w + gyro_bias
                                     + float(rng.normal(0.0, 0.003)),
                                     accel_x_mps2=0.0, accel_y_mps2=0.0))
            if step % 200 in (20, 87, 153):  # 15 Hz camera (67/66/67 ms)
                images.append((t + latency_s, x, y, psi))
            while images and images[0][0] <= t + 1e-9:
                _, xi, yi, yawi = images.pop(0)
                nx, ny = rng.normal(0.0, 0.003, 2)
                if rng.random() < outlier_rate:
                    mag = rng.uniform(outlier_min_m, 0.030)
                    ang = rng.uniform(-math.pi, math.pi)
                    nx += mag * math.cos(ang)
                    ny += mag * math.sin(ang)
                    run.outliers_injected += 1
                run.dock_samples += 1
                dock.append(DockPoseSample(
                    t_s=t_recv, latency_s=latency_s,
                    pose_dock=Pose2D(xi + nx, yi + ny,
                                     wrap_angle(yawi + float(rng.normal(0, math.radians(0.3))))),
                    quality=7, valid=True))
        k += 1
    return run


def _profile(t: float) -> tuple[float, float]:
    """(v [m/s], omega [rad/s]) set points: stand, turn on the spot, a 6 m drive, slow, drive."""
    if t < 0.3:
        return 0.0, 0.0
    if t < 2.0:
        return 0.0, 1.0
    if t < 2.3:
        return 0.0, 0.0
    if t < 8.0:
        return 0.5, 0.15 * math.sin(0.8 * t)
    if t < 10.0:
        return 0.2, -0.1
    return 0.5, 0.1 * math.sin(0.5 * t)


def dead_reckon(
    params: EstimatorParams | None = None,
    *,
    seed: int = 1,
    scales: tuple[float, float] = (1.0043, 0.9903),
    gyro_bias: float = 0.003,
    prior_std: tuple[float, float] = (0.005, math.radians(0.2)),
    slip_std: float = 0.003,
    duration_s: float = 15.0,
) -> list[tuple[float, float, float, float, PoseEstimate]]:
    """A drive without dock poses: wheels of true/nominal radius `scales`, slip, gyro bias.

    1 ms exact plant (wheel accelerations limited to 2 m/s^2, ground speed = rim speed * scale
    * (1 + slip), slip an Ornstein-Uhlenbeck noise of std slip_std and 0.2 s correlation time);
    encoders and gyro (0.002 rad/s noise) read every 10 ms and given to the estimator at once.
    The estimator starts from the true pose with the prior std prior_std. Rows (t, truth x,
    y, yaw, estimate) every 0.1 s (sweep run 114 of the SIL is the default scales and bias).
    """
    rng = np.random.default_rng(seed)
    est = DockEstimator(params or make_params())
    x, y, psi = -6.0, 0.3, 0.5
    est.initialise_pose(Pose2D(x, y, psi), *prior_std)
    mpt = 2 * math.pi * R_NOM / TPR
    vl = vr = rim_l = rim_r = slip_l = slip_r = w_true = 0.0
    phi = math.exp(-0.001 / 0.2)
    q = slip_std * math.sqrt(1.0 - phi * phi)
    rows = []
    for k in range(int(duration_s * 1000) + 1):
        t = k * 0.001
        if k % 10 == 0:
            odo = WheelOdometry(t, t, (65000 + math.floor(rim_l / mpt)) % 65536,
                                (65000 + math.floor(rim_r / mpt)) % 65536)
            imu = ImuSample(t, w_true + gyro_bias + float(rng.normal(0.0, 0.002)), 0.0, 0.0)
            e = est.step(Measurements(t_s=t, odometry=(odo,), imu=(imu,)), t)
            if k % 100 == 0:
                rows.append((t, x, y, psi, e))
        v_set, w_set = _profile(t)
        vl += max(-0.002, min(0.002, v_set - 0.5 * w_set * TRACK - vl))
        vr += max(-0.002, min(0.002, v_set + 0.5 * w_set * TRACK - vr))
        slip_l = slip_l * phi + q * float(rng.normal())
        slip_r = slip_r * phi + q * float(rng.normal())
        gl, gr = vl * 0.001, vr * 0.001  # ground distances [m]
        rim_l += gl / (scales[0] * (1.0 + slip_l))
        rim_r += gr / (scales[1] * (1.0 + slip_r))
        d = 0.5 * (gl + gr)
        dyaw = (gr - gl) / TRACK
        x += d * math.cos(psi + 0.5 * dyaw)
        y += d * math.sin(psi + 0.5 * dyaw)
        psi += dyaw
        w_true = dyaw / 0.001
    return rows


def _normalised_errors(rows: list[tuple[float, float, float, float, PoseEstimate]]
                       ) -> tuple[float, float]:
    """Worst |yaw error| / std_yaw and position error / std_xy over the rows."""
    z_yaw = z_pos = 0.0
    for _, x, y, yaw, e in rows:
        z_yaw = max(z_yaw, abs(wrap_angle(e.pose_dock.yaw_rad - yaw)) / e.std_yaw_rad)
        z_pos = max(z_pos, math.hypot(e.pose_dock.x_m - x, e.pose_dock.y_m - y)
                    / math.hypot(e.std_x_m, e.std_y_m))
    return z_yaw, z_pos


# ----------------------------------------------------------------------------- params
@pytest.mark.parametrize(
    ("field_name", "value"),
    [("wheel_radius_m", 0.0), ("track_width_m", -1.0), ("ticks_per_rev", 0),
     ("ticks_per_rev", 10.5), ("gyro_std_radps", math.nan), ("gate_probability", 0.95),
     ("max_age_imu_s", 0.0), ("compensate_latency", 1), ("dock_min_quality", 8),
     ("history_capacity", 2)],
)
def test_params_validation_names_field_and_value(field_name: str, value: object) -> None:
    with pytest.raises(ValueError) as info:
        EstimatorParams(**{field_name: value})  # type: ignore[arg-type]
    msg = str(info.value)
    assert field_name in msg and repr(value) in msg and "expected" in msg


def test_every_param_is_declared_with_range_unit_and_doc() -> None:
    rows = describe(EstimatorParams)
    assert [r[0] for r in rows] == [f.name for f in fields(EstimatorParams)]
    assert all(unit and doc for _, _, _, unit, doc in rows)
    # the defaults are the documented ones scenario files rely on (a few spot checks)
    p = EstimatorParams()
    assert (p.wheel_radius_m, p.ticks_per_rev, p.gate_probability, p.history_capacity) == (
        0.1, 4096, 0.999, 1024)


def test_chi2_bounds_for_999() -> None:
    p = EstimatorParams()
    assert p.chi2(1) == pytest.approx(10.828)
    assert p.chi2(3) == pytest.approx(16.266)


# ----------------------------------------------------------------------------- ticks
@settings(max_examples=200, deadline=None)
@given(start=st.integers(0, 65535), delta=st.integers(-32768, 32767))
def test_tick_delta_inverts_wrapping_counter(start: int, delta: int) -> None:
    assert tick_delta((start + delta) % 65536, start) == delta


def _odometry_run(offset: int, v_mps: float, n: int = 100) -> DockEstimator:
    est = DockEstimator(make_params())
    mpt = 2 * math.pi * R_NOM / TPR
    for i in range(n):
        t = 0.01 * i
        ticks = (offset + round(v_mps * t / mpt)) % 65536
        est.add_odometry(WheelOdometry(t_s=t, t_vehicle_s=t, left_ticks=ticks, right_ticks=ticks))
    return est


@pytest.mark.parametrize("v_mps", [0.8, -0.8])
def test_odometry_speed_across_counter_wrap(v_mps: float) -> None:
    # 0.8 m/s = 52 ticks per 10 ms: starting 200 ticks from the wrap crosses it in both directions
    wrapped = _odometry_run(65535 - 200 if v_mps > 0 else 200, v_mps)
    plain = _odometry_run(30000, v_mps)
    assert wrapped.estimate().v_mps == pytest.approx(v_mps, abs=0.01)
    assert wrapped.counts.odometry_rejected == 0
    np.testing.assert_allclose(wrapped.state, plain.state, atol=1e-12)


def test_duplicated_and_reordered_odometry_frames_are_ignored() -> None:
    mpt = 2 * math.pi * R_NOM / TPR

    def sample(i: int) -> WheelOdometry:
        ticks = round(0.5 * 0.01 * i / mpt) % 65536
        return WheelOdometry(0.01 * i, 0.01 * i, ticks, ticks)

    clean = DockEstimator(make_params())
    messy = DockEstimator(make_params())
    order = [0, 1, 2, 2, 3, 5, 4, 6, 7, 7, 8]
    for i in (0, 1, 2, 3, 5, 6, 7, 8):
        clean.add_odometry(sample(i))
    for i in order:
        messy.add_odometry(sample(i))
    assert messy.counts.odometry_rejected == 0
    assert messy.estimate().v_mps == pytest.approx(0.5, abs=0.01)
    np.testing.assert_allclose(messy.state, clean.state, atol=1e-9)


def test_odometry_gap_restarts_reference_instead_of_huge_speed() -> None:
    est = DockEstimator(make_params(max_odom_gap_s=0.2))
    est.add_odometry(WheelOdometry(0.0, 0.0, 0, 0))
    assert est.add_odometry(WheelOdometry(1.0, 1.0, 5000, 5000)) is False
    assert est.counts.odometry_rejected == 0
    assert est.add_odometry(WheelOdometry(1.01, 1.01, 5000, 5000)) is True


# ----------------------------------------------------------------------------- predict
def test_predict_exact_arc_independent_of_step_size() -> None:
    one, many = DockEstimator(), DockEstimator()
    for est in (one, many):
        est.initialise_pose(Pose2D(-1.0, 0.5, 0.3), 0.01, 0.01)
        est.ekf.x[IV] = 0.4
        est.ekf.x[IW] = 0.9
        est.predict_to(0.0)
    one.predict_to(2.0)
    for i in range(1, 1001):
        many.predict_to(0.002 * i)
    np.testing.assert_allclose(one.state[:2], many.state[:2], atol=1e-9)
    assert wrap_angle(one.state[2] - many.state[2]) == pytest.approx(0.0, abs=1e-9)
    # closed form: circle of radius v/omega
    r = 0.4 / 0.9
    x_c = -1.0 - r * math.sin(0.3) + r * math.sin(0.3 + 1.8)
    y_c = 0.5 + r * math.cos(0.3) - r * math.cos(0.3 + 1.8)
    assert one.state[0] == pytest.approx(x_c, abs=1e-12)
    assert one.state[1] == pytest.approx(y_c, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(psi=st.floats(-3.1, 3.1), v=st.floats(-1.0, 1.0), w=st.floats(-2.0, 2.0),
       dt=st.floats(0.001, 0.2))
def test_predict_jacobian_matches_finite_differences(psi: float, v: float, w: float,
                                                     dt: float) -> None:
    def propagate(x0: np.ndarray) -> np.ndarray:
        est = DockEstimator()
        est.ekf.x[:] = x0
        est.predict_to(0.0)
        est.predict_to(dt)
        return est.state, est.ekf.F.copy()

    x0 = np.array([0.3, -0.2, psi, v, w, 0.01, 0.004, -0.02])
    _, F = propagate(x0)
    eps = 1e-6
    for j in (2, 3, 4):
        xp, xm = x0.copy(), x0.copy()
        xp[j] += eps
        xm[j] -= eps
        col = (propagate(xp)[0] - propagate(xm)[0]) / (2 * eps)
        col[2] = wrap_angle(col[2] * 2 * eps) / (2 * eps)
        np.testing.assert_allclose(F[:3, j], col[:3], atol=1e-6)


# ----------------------------------------------------------------------------- update
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 3))
def test_update_equals_filterpy_joseph_update(seed: int, m: int) -> None:
    """The hand-written in-place update = filterpy's ExtendedKalmanFilter.update (Joseph form)."""
    rng = np.random.default_rng(seed)
    n = est_dim = DockEstimator().state.size
    a = rng.normal(size=(n, n))
    P0 = a @ a.T * 0.1 + np.eye(n) * 1e-3
    x0 = rng.normal(size=(n, 1)) * 0.3
    H = rng.normal(size=(m, est_dim))
    r = tuple(float(v) for v in rng.uniform(0.01, 1.0, m))
    z = rng.normal(size=(m, 1))
    est = DockEstimator()
    est.ekf.P[...] = P0
    est.ekf.x[...] = x0[:, 0]
    ok, nis = est.ekf.gated_update(H, tuple((z - H @ x0)[:, 0]), r, 1e300)
    kf = ExtendedKalmanFilter(dim_x=n, dim_z=m)
    kf.x = x0.copy()
    kf.P = P0.copy()
    kf.update(z, lambda _x: H, lambda x: H @ x, R=np.diag(r))
    assert ok
    y = kf.y
    assert nis == pytest.approx(float((y.T @ kf.SI @ y)[0, 0]), rel=1e-9)
    x_ref = kf.x.copy()
    x_ref[2, 0] = wrap_angle(float(x_ref[2, 0]))
    np.testing.assert_allclose(est.ekf.x, x_ref[:, 0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(est.ekf.P, kf.P, rtol=1e-8, atol=1e-12)


def test_rejected_update_changes_nothing() -> None:
    est = DockEstimator()
    x0, P0 = est.state, est.covariance
    ok, nis = est.ekf.gated_update(est.rates.H_gyro, (100.0,), (est.rates.r_gyro,), 10.0)
    assert not ok and nis > 10.0
    np.testing.assert_array_equal(est.state, x0)
    np.testing.assert_array_equal(est.covariance, P0)


def _rate_samples(n: int, spikes: tuple[int, ...], still: int = 0
                  ) -> list[tuple[WheelOdometry, ImuSample]]:
    """Odometry + gyro pairs of one receive time each, standing for the first `still` samples,
    then turning; gyro spikes (outliers) at the sample numbers `spikes`."""
    mpt = 2 * math.pi * R_NOM / TPR
    out = []
    for i in range(n):
        t = 0.01 * i
        tm = 0.01 * max(i - still, 0)
        left = int((0.3 - 0.25 * 0.4) * tm / mpt) % 65536
        right = int((0.3 + 0.25 * 0.4) * tm / mpt) % 65536
        w = 0.4 if i > still else 0.0
        gyro = w + 0.01 + 0.003 * math.sin(7.0 * i) + (3.0 if i in spikes else 0.0)
        out.append((WheelOdometry(t, t, left, right), ImuSample(t, gyro, 0.0, 0.0)))
    return out


def test_fused_odometry_gyro_update_equals_the_sequential_updates() -> None:
    fused, seq = DockEstimator(make_params()), DockEstimator(make_params())
    for est in (fused, seq):
        est.initialise_pose(Pose2D(-2.0, 0.3, 0.1), 0.01, 0.01)
    # standstill first (zero-velocity updates, a spike among them), then turning (a spike)
    for odo, imu in _rate_samples(300, spikes=(50, 150), still=80):
        fused.process(Measurements(t_s=odo.t_s, odometry=(odo,), imu=(imu,)))
        seq.add_odometry(odo)
        seq.add_imu(imu)
        seq.predict_to(odo.t_s)
        np.testing.assert_allclose(fused.state, seq.state, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(fused.covariance, seq.covariance, rtol=1e-7, atol=1e-15)
    a, b = fused.estimate(3.0), seq.estimate(3.0)
    assert a.imu_rejected == b.imu_rejected == 2  # the spikes: gated, sequential fallback
    assert a.zero_velocity_updates == b.zero_velocity_updates >= 70
    assert (a.odometry_rejected, a.rate_resyncs, a.faults) == (b.odometry_rejected,
                                                                b.rate_resyncs, b.faults)


def test_fused_steering_row_equals_the_sequential_steering_update() -> None:
    """Odometry, gyro and steering of one receive time as one update = the three sequential
    updates (the steering angle noise, whose variance scales with v, made negligible: the fused
    row takes v before the rate rows, the sequential after); a steering spike fails its gate
    in both and is counted, an invalid angle is counted once."""
    params = make_params(wheelbase_m=1.2, steer_std_rad=1e-6)
    fused, seq = DockEstimator(params), DockEstimator(params)
    for est in (fused, seq):
        est.initialise_pose(Pose2D(-2.0, 0.3, 0.1), 0.01, 0.01)
    for i, (odo, imu) in enumerate(_rate_samples(300, spikes=(150,), still=80)):
        delta = math.atan(1.2 * 0.4 / 0.3) if i > 80 else 0.0  # omega = v tan(delta) / L
        if i in (120, 200):
            delta = -0.5  # a spike: far from the rates
        steer = SteeringFeedback(odo.t_s, math.nan if i == 250 else delta)
        fused.process(Measurements(t_s=odo.t_s, odometry=(odo,), imu=(imu,), steering=(steer,)))
        seq.add_odometry(odo)
        seq.add_imu(imu)
        seq.add_steering(steer)
        seq.predict_to(odo.t_s)
        np.testing.assert_allclose(fused.state, seq.state, rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(fused.covariance, seq.covariance, rtol=1e-6, atol=1e-14)
    a, b = fused.estimate(3.0), seq.estimate(3.0)
    assert a.steering_rejected == b.steering_rejected == 3  # two spikes, one NaN
    assert a.imu_rejected == b.imu_rejected == 1
    assert a.zero_velocity_updates == b.zero_velocity_updates >= 70
    assert (a.odometry_rejected, a.rate_resyncs, a.faults) == (b.odometry_rejected,
                                                                b.rate_resyncs, b.faults)


# ----------------------------------------------------------------------------- accuracy
@pytest.fixture(scope="module")
def approach_runs() -> list[Run]:
    """Three seeded approaches, compensated (the default estimator)."""
    return [simulate(seed) for seed in (1, 2, 3)]


def test_position_rms_below_1cm_over_last_1_5_m(approach_runs: list[Run]) -> None:
    for run in approach_runs:
        rms = run.position_rms_m()
        _, _, eyaw = run.approach_errors()
        yaw_rms_deg = math.degrees(float(np.sqrt(np.mean(eyaw**2))))
        last = run.rows[-1][4]
        print(f"position RMS {rms * 1000:.2f} mm, yaw RMS {yaw_rms_deg:.3f} deg, "
              f"NIS mean {last.nis_mean:.2f}, bias {last.gyro_bias_radps:.4f} rad/s")
        assert rms < 0.01
        assert yaw_rms_deg < 0.5
        assert last.initialised and last.faults == () and last.stale == ()
        assert last.odometry_rejected == 0 and last.imu_rejected == 0
        assert last.gyro_bias_radps == pytest.approx(0.01, abs=0.003)
        assert 1.5 < last.nis_mean < 4.5  # consistent filter: E[NIS] = 3 for 3 dof


def test_latency_compensation_matters(approach_runs: list[Run]) -> None:
    for seed, comp in zip((1, 2, 3), approach_runs, strict=True):
        raw = simulate(seed, make_params(compensate_latency=False))
        ex_c, _, _ = comp.approach_errors()
        ex_r, _, _ = raw.approach_errors()
        print(f"seed {seed}: RMS compensated {comp.position_rms_m() * 1000:.2f} mm, "
              f"uncompensated {raw.position_rms_m() * 1000:.2f} mm; mean along-track error "
              f"{ex_c.mean() * 1000:+.2f} vs {ex_r.mean() * 1000:+.2f} mm")
        assert raw.position_rms_m() > 2.0 * comp.position_rms_m()
        # uncompensated lags behind (x smaller than the truth), compensated is unbiased
        assert ex_r.mean() < -0.004
        assert abs(ex_c.mean()) < 0.0015


def test_outliers_rejected_and_counted() -> None:
    # slow circle, 1% outliers of 15-30 mm over ~1500 dock samples
    run = simulate(7, start=(-1.5, 0.0, 0.0), circle=True, max_time_s=100.0)
    e = run.rows[-1][4]
    inliers = run.dock_samples - run.outliers_injected
    false_alarms = max(0, e.outliers_rejected - run.outliers_injected)
    print(f"dock samples {run.dock_samples}, outliers injected {run.outliers_injected}, "
          f"rejected {e.outliers_rejected}, NIS mean {e.nis_mean:.2f}")
    assert run.outliers_injected >= 8
    assert e.outliers_rejected >= 0.9 * run.outliers_injected
    assert false_alarms <= 0.005 * inliers + 2
    assert e.reinitialisations == 0
    assert run.position_rms_m(x_from=-10.0) < 0.005


def test_gate_rejects_a_single_gross_outlier_without_moving_the_estimate() -> None:
    est = DockEstimator(make_params())
    for i in range(200):  # standing still: encoders, gyro and camera agree
        t = 0.01 * i
        est.add_odometry(WheelOdometry(t, t, 7, 7))
        est.add_imu(ImuSample(t, 0.0, 0.0, 0.0))
        if i % 7 == 0:
            est.add_dock_pose(DockPoseSample(t, 0.05, Pose2D(-1.0, 0.2, 0.1), 7, True))
    before = est.state
    assert est.add_dock_pose(DockPoseSample(t, 0.05, Pose2D(-0.97, 0.2, 0.1), 7, True)) is False
    after = est.estimate(t)
    assert after.outliers_rejected == 1 and after.nis_last > est.params.chi2(3)
    np.testing.assert_allclose(est.state, before, atol=1e-12)


# ----------------------------------------------------------------------------- init, stale
def test_pose_unknown_until_first_valid_dock_pose() -> None:
    est = DockEstimator(make_params())
    e = est.step(Measurements(t_s=0.0), 0.0)
    assert not e.initialised
    est.step(Measurements(t_s=0.2, dock_pose=(
        DockPoseSample(0.2, 0.05, Pose2D(9.0, 9.0, 0.0), 7, valid=False),)), 0.2)
    assert not est.initialised
    # low-quality samples are refused when a minimum quality is configured
    q = DockEstimator(make_params(dock_min_quality=3))
    q.step(Measurements(t_s=0.2, dock_pose=(
        DockPoseSample(0.2, 0.05, Pose2D(-1.0, 0.1, 0.0), 2, valid=True),)), 0.2)
    assert not q.initialised and q.counts.dock_low_quality == 1
    e = est.step(Measurements(t_s=0.3, dock_pose=(
        DockPoseSample(0.3, 0.05, Pose2D(-1.0, 0.1, 0.2), 7, valid=True),)), 0.3)
    assert e.initialised
    assert (e.pose_dock.x_m, e.pose_dock.y_m, e.pose_dock.yaw_rad) == pytest.approx(
        (-1.0, 0.1, 0.2))
    assert e.std_x_m == pytest.approx(0.003, rel=0.05)


def test_drifted_prior_is_corrected_by_the_first_fix_without_fault() -> None:
    est = DockEstimator(make_params(reinit_after_rejections=3))
    est.initialise_pose(Pose2D(-2.0, 0.0, 0.0), std_xy_m=0.001, std_yaw_rad=0.001)
    est.predict_to(0.0)
    for i in range(3):
        est.add_dock_pose(DockPoseSample(0.1 * (i + 1), 0.0, Pose2D(-1.0, 0.5, 0.0), 7, True))
    e = est.estimate(0.3)
    assert e.reinitialisations == 1 and e.outliers_rejected == 0
    assert e.pose_dock.x_m == pytest.approx(-1.0) and e.pose_dock.y_m == pytest.approx(0.5)
    assert e.faults == ()


def test_confirmed_pose_contradicted_by_the_camera_reinitialises_as_a_recovery() -> None:
    est = DockEstimator(make_params(reinit_after_rejections=3))
    for i in range(10):  # standing still, camera agrees
        t = 0.05 * i
        est.add_odometry(WheelOdometry(t, t, 0, 0))
        est.add_dock_pose(DockPoseSample(t, 0.0, Pose2D(-1.0, 0.0, 0.0), 7, True))
    for i in range(10, 13):  # the camera now sees the vehicle 20 cm away, encoders say still
        t = 0.05 * i
        est.add_odometry(WheelOdometry(t, t, 0, 0))
        est.add_dock_pose(DockPoseSample(t, 0.0, Pose2D(-0.8, 0.0, 0.0), 7, True))
    e = est.estimate(0.6)
    assert e.reinitialisations == 1 and e.outliers_rejected == 0
    assert e.pose_dock.x_m == pytest.approx(-0.8, abs=1e-3)
    # reported, but not a fault (step.py turns any fault into a safe stop)
    assert e.last_reinit_t_s == pytest.approx(0.6)
    assert e.faults == ()


def test_staleness_reports_each_stream() -> None:
    est = DockEstimator(make_params(max_age_imu_s=0.05))
    assert est.estimate(0.0).stale == ("odometry", "imu", "dock_pose")
    for i in range(20):
        t = 0.01 * i
        est.add_odometry(WheelOdometry(t, t, 0, 0))
        est.add_imu(ImuSample(t, 0.0, 0.0, 0.0))
    est.add_dock_pose(DockPoseSample(0.19, 0.05, Pose2D(-1.0, 0.0, 0.0), 7, True))
    assert est.estimate(0.2).stale == ()
    for i in range(20, 30):  # the gyro goes silent at t = 0.19 s
        t = 0.01 * i
        est.add_odometry(WheelOdometry(t, t, 0, 0))
    assert est.estimate(0.25).stale == ("imu",)
    assert est.estimate(0.8).stale == ("odometry", "imu", "dock_pose")
    ack = DockEstimator(make_params(wheelbase_m=1.0))
    assert "steering" in ack.estimate(0.0).stale


def test_dock_streak_and_age() -> None:
    est = DockEstimator(make_params())
    for i in range(5):
        est.add_dock_pose(DockPoseSample(0.1 + 0.067 * i, 0.05, Pose2D(-1.0, 0.0, 0.0), 7, True))
    e = est.estimate(0.45)
    assert e.dock_streak == 5 and e.dock_updates == 5
    assert e.dock_age_s == pytest.approx(0.45 - (0.1 + 0.067 * 4))
    est.add_dock_pose(DockPoseSample(0.5, 0.05, Pose2D(0, 0, 0), 0, False))
    assert est.estimate(0.5).dock_streak == 0


# ----------------------------------------------------------------------------- bias, faults
def test_gyro_bias_converges_at_standstill() -> None:
    rng = np.random.default_rng(3)
    est = DockEstimator(make_params())
    for i in range(500):
        t = 0.01 * i
        est.add_odometry(WheelOdometry(t, t, 100, 100))
        est.add_imu(ImuSample(t, 0.02 + float(rng.normal(0, 0.003)), 0.0, 0.0))
    e = est.estimate(5.0)
    assert e.gyro_bias_radps == pytest.approx(0.02, abs=0.002)
    assert e.omega_radps == pytest.approx(0.0, abs=0.005)


def _standstill(n: int, **kw: object) -> DockEstimator:
    """n samples at rest (encoders unchanged), gyro bias 0.02 rad/s with 0.003 rad/s noise."""
    rng = np.random.default_rng(3)
    est = DockEstimator(make_params(**kw))
    for i in range(n):
        t = 0.01 * i
        est.step(Measurements(t, odometry=(WheelOdometry(t, t, 100, 100),),
                              imu=(ImuSample(t, 0.02 + float(rng.normal(0, 0.003)), 0.0, 0.0),)), t)
    return est


def test_zero_velocity_update_gives_the_gyro_bias_within_0_2_s() -> None:
    # a robot starts at rest: 20 samples without a tick pin omega = 0, the gyro reads the bias
    zupt = _standstill(20)
    plain = _standstill(20, zupt_after_samples=1_000_000)  # the encoder update only
    e, e_plain = zupt.estimate(0.2), plain.estimate(0.2)
    std, std_plain = (math.sqrt(x.covariance[IB, IB]) for x in (zupt, plain))
    print(f"bias after 0.2 s at rest: {e.gyro_bias_radps:.4f} +- {std:.4f} rad/s with the "
          f"zero-velocity update, {e_plain.gyro_bias_radps:.4f} +- {std_plain:.4f} without")
    assert e.zero_velocity_updates == 17 and e_plain.zero_velocity_updates == 0
    assert e.gyro_bias_radps == pytest.approx(0.02, abs=0.002) and std < 0.0015
    assert std_plain > 3.0 * std
    assert e.omega_radps == pytest.approx(0.0, abs=1e-3) and e.v_mps == pytest.approx(0.0, abs=1e-3)


def test_zero_velocity_update_costs_a_slow_crawl_no_distance() -> None:
    mpt = 2 * math.pi * R_NOM / TPR
    for v in (0.002, 0.005, 0.01):  # 0.13 .. 0.65 ticks per 10 ms sample
        est = DockEstimator(make_params())
        est.initialise_pose(Pose2D(0.0, 0.0, 0.0), 0.01, 0.01)
        for i in range(1001):
            t = 0.01 * i
            ticks = math.floor(v * t / mpt)
            est.step(Measurements(t, odometry=(WheelOdometry(t, t, ticks, ticks),),
                                  imu=(ImuSample(t, 0.0, 0.0, 0.0),)), t)
        e = est.estimate(10.0)
        counted = ticks * mpt
        print(f"crawl {v * 1000:.0f} mm/s: {e.zero_velocity_updates} zero-velocity updates, "
              f"distance {e.pose_dock.x_m * 1000:.2f} mm (ticks counted {counted * 1000:.2f} mm)")
        assert e.pose_dock.x_m == pytest.approx(counted, abs=2.0 * mpt)  # two ticks: 0.3 mm
        assert e.odometry_rejected == 0 and e.faults == ()


def test_wheel_radius_mismatch_is_not_taken_for_gyro_bias() -> None:
    """Sweep run 114: wheels 1.0043 / 0.9903, the encoders' yaw rate 0.014 rad/s off at 0.5 m/s.

    The filter without encoder scale states converged to a gyro bias of -0.007 instead of
    +0.003 rad/s on this drive and ended 8.8 deg / 0.49 m off with std_yaw 0.7 deg (12 sigma).
    """
    rows = dead_reckon()
    _, x, y, yaw, e = rows[-1]
    yaw_err = math.degrees(wrap_angle(e.pose_dock.yaw_rad - yaw))
    pos_err = math.hypot(e.pose_dock.x_m - x, e.pose_dock.y_m - y)
    z_yaw, z_pos = _normalised_errors(rows)
    path_m = sum(math.hypot(b[1] - a[1], b[2] - a[2])
                 for a, b in zip(rows[:-1], rows[1:], strict=True))
    print(f"after 15 s ({path_m:.1f} m driven): yaw error {yaw_err:+.2f} deg "
          f"(std {math.degrees(e.std_yaw_rad):.2f}), position error {pos_err * 1000:.1f} mm "
          f"(std {math.hypot(e.std_x_m, e.std_y_m) * 1000:.1f}), bias {e.gyro_bias_radps:+.4f}, "
          f"wheel scales {e.wheel_scale_left:.4f} / {e.wheel_scale_right:.4f}; worst "
          f"|error| / std: yaw {z_yaw:.2f}, position {z_pos:.2f}")
    assert e.gyro_bias_radps == pytest.approx(0.003, abs=0.001)
    assert e.wheel_scale_left == pytest.approx(1.0043, abs=0.002)
    assert e.wheel_scale_right == pytest.approx(0.9903, abs=0.002)
    assert abs(yaw_err) < 0.5 and pos_err < 0.05
    assert z_yaw < 3.0 and z_pos < 3.0
    assert e.odometry_rejected == 0 and e.imu_rejected == 0 and e.faults == ()


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**16), left=st.floats(0.99, 1.01), right=st.floats(0.99, 1.01),
       bias=st.floats(-0.01, 0.01))
def test_dead_reckoned_covariance_covers_the_error(seed: int, left: float, right: float,
                                                   bias: float) -> None:
    # a tight prior (5 mm, 0.2 deg): the error is the drift, and std_xy / std_yaw must cover it
    rows = dead_reckon(seed=seed, scales=(left, right), gyro_bias=bias, duration_s=12.0)
    z_yaw, z_pos = _normalised_errors(rows)
    e = rows[-1][4]
    assert z_yaw < 3.5 and z_pos < 3.5
    assert e.gyro_bias_radps == pytest.approx(bias, abs=0.0015)


def _wheel_manoeuvre(tau_s: float, accel_limit_mps2: float) -> DockEstimator:
    """Wheel speed steps of +-0.5 m/s through a first-order motor with an acceleration limit."""
    rng = np.random.default_rng(5)
    est = DockEstimator(make_params())
    mpt = 2 * math.pi * R_NOM / TPR
    vl = vr = pl = pr = 0.0
    dv_max = accel_limit_mps2 * 0.001
    for i in range(1, 3001):  # 1 ms plant steps, sensors at 100 Hz, 3 s
        t = 0.001 * i
        sl, sr = [(0.5, -0.5), (-0.5, 0.5), (0.5, 0.5), (0.0, 0.3)][(i // 700) % 4]
        vl += max(-dv_max, min(dv_max, (sl - vl) * 0.001 / tau_s))
        vr += max(-dv_max, min(dv_max, (sr - vr) * 0.001 / tau_s))
        pl += vl * 0.001
        pr += vr * 0.001
        if i % 10 == 0:
            est.add_odometry(WheelOdometry(t, t, math.floor(pl / mpt) % 65536,
                                           math.floor(pr / mpt) % 65536))
            est.add_imu(ImuSample(t, (vr - vl) / TRACK + float(rng.normal(0, 0.003)), 0.0, 0.0))
    assert est.estimate(3.0).omega_radps == pytest.approx((vr - vl) / TRACK, abs=0.05)
    return est


def test_fast_legal_motion_is_never_gated() -> None:
    # 50 ms motors, 2 m/s^2 wheel acceleration limit: |domega/dt| <= 8 rad/s^2
    e = _wheel_manoeuvre(0.05, 2.0).estimate(3.0)
    assert e.odometry_rejected == 0 and e.imu_rejected == 0 and e.rate_resyncs == 0
    assert e.faults == ()


def test_brick_wall_rate_steps_resync_instead_of_losing_lock() -> None:
    # no acceleration limit: omega jumps by up to 0.7 rad/s in one 10 ms sample, beyond the
    # process noise; both sensors agree with each other, so the filter resyncs and keeps tracking
    e = _wheel_manoeuvre(0.05, 1e6).estimate(3.0)
    assert e.rate_resyncs >= 1
    assert e.faults == ()


def test_frozen_encoder_while_turning_raises_fault() -> None:
    est = DockEstimator(make_params(fault_after_rejections=10))
    mpt = 2 * math.pi * R_NOM / TPR
    w = 0.5  # turning on the spot: wheels at -/+ 0.125 m/s
    for i in range(300):
        t = 0.01 * i
        frozen = i >= 150
        k = 150 if frozen else i
        d = round(0.5 * w * TRACK * 0.01 * k / mpt)
        est.add_odometry(WheelOdometry(t, t, (-d) % 65536, d % 65536))
        est.add_imu(ImuSample(t, w, 0.0, 0.0))
        if i == 140:
            assert est.estimate(t).faults == ()
    e = est.estimate(3.0)
    print(e.faults)
    assert e.odometry_rejected >= 10
    assert any("odometry rejected" in f for f in e.faults)
    assert any("encoder yaw rate and gyro disagree" in f for f in e.faults)


def test_steering_pseudo_measurement_gives_yaw_rate_without_gyro() -> None:
    est = DockEstimator(make_params(wheelbase_m=1.2, max_age_imu_s=10.0))
    mpt = 2 * math.pi * R_NOM / TPR
    delta = 0.2
    v = 0.5
    for i in range(200):
        t = 0.01 * i
        ticks = round(v * t / mpt) % 65536  # encoders see only the mean speed
        est.add_odometry(WheelOdometry(t, t, ticks, ticks))
        est.add_steering(SteeringFeedback(t, delta))
    e = est.estimate(2.0)
    assert e.v_mps == pytest.approx(v, abs=0.01)
    # encoders say omega = 0, steering says v tan(delta)/L: the estimate fuses the two
    assert 0.0 < e.omega_radps <= v * math.tan(delta) / 1.2 + 1e-3
    assert e.steering_rejected == 0


def test_estimate_is_frozen_and_copyable() -> None:
    est = DockEstimator()
    est.initialise_pose(Pose2D(-1.0, 0.2, 0.1), 0.01, 0.01)
    e = est.estimate(0.0)
    with pytest.raises(AttributeError):
        e.t_s = 1.0  # type: ignore[misc]
    assert e._replace(t_s=1.0).t_s == 1.0
    # a NamedTuple: positional construction from every field gives the same record
    values = [getattr(e, name) for name in PoseEstimate._fields]
    assert PoseEstimate(*values) == e and len(values) == 29 and type(e) is PoseEstimate
    assert (e.body_velocity_rejected, e.local_pose_updates, e.local_pose_rejected) == (0, 0, 0)
    assert (e.wheel_scale_left, e.wheel_scale_right, e.zero_velocity_updates) == (1.0, 1.0, 0)
    assert e.last_reinit_t_s == -math.inf
    # the pose is a Pose2D NamedTuple, as frozen as the estimate
    pose = e.pose_dock
    assert pose == Pose2D(pose.x_m, pose.y_m, pose.yaw_rad) and type(pose) is Pose2D
    assert (pose.x_m, pose.y_m, pose.yaw_rad) == pytest.approx((-1.0, 0.2, 0.1))
    with pytest.raises(AttributeError):
        e.pose_dock.x_m = 0.0  # type: ignore[misc]
