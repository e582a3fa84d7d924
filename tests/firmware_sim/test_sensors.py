"""Acceptance 2: sensor noise/outlier rates over 10,000 samples, dock visibility, wraps."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.wire import VEHICLE_TIME_PERIOD_S, Wire, wrap_ticks, wrap_vehicle_time_s
from firmware_sim.plant import PlantState
from firmware_sim.rng import RandomStreams
from firmware_sim.scenario import (
    DockGeometry,
    DockSensorParams,
    FaultSpec,
    FreezeEvent,
    GlitchEvent,
    ImuParams,
    VehicleParams,
    Window,
)
from firmware_sim.sensors import DockCamera, Encoders, Imu

N = 10_000
WIRE = Wire()


def _camera(seed: int = 1, faults: FaultSpec | None = None, **kw: float) -> DockCamera:
    p = dataclasses.replace(DockSensorParams(), **kw)
    return DockCamera(p, DockGeometry(), VehicleParams().camera_offset_m, faults or FaultSpec(),
                      RandomStreams(seed).get("dock"), WIRE)


def test_imu_yaw_rate_and_accel_noise_std_within_10_percent() -> None:
    """Stationary IMU, no bias walk: yaw-rate noise std and mean bias, accel noise std."""
    p = dataclasses.replace(ImuParams(), yaw_rate_bias_rw_radps_rt_s=0.0)
    imu = Imu(p, FaultSpec(), RandomStreams(3).get("imu"), WIRE)
    s = PlantState()
    rows = np.array([[v for v in imu.sample(i * 0.01, s).values()] for i in range(N)])
    yaw, ax, ay = rows[:, 0], rows[:, 1], rows[:, 2]
    assert np.std(yaw) == pytest.approx(p.yaw_rate_noise_std_radps, rel=0.1)
    assert np.mean(yaw) == pytest.approx(p.yaw_rate_bias_radps, abs=4 * 0.002 / math.sqrt(N))
    assert np.std(ax) == pytest.approx(p.accel_noise_std_mps2, rel=0.1)
    assert np.std(ay) == pytest.approx(p.accel_noise_std_mps2, rel=0.1)
    print(f"\nIMU over {N}: yaw-rate std {np.std(yaw):.6f} (set {p.yaw_rate_noise_std_radps}), "
          f"accel std {np.std(ax):.4f}/{np.std(ay):.4f} (set {p.accel_noise_std_mps2})")


def test_imu_bias_random_walk_increment_std_within_10_percent() -> None:
    """Bias random walk: per-sample increments have std rw * sqrt(dt)."""
    rw = 0.001
    p = dataclasses.replace(ImuParams(), yaw_rate_bias_rw_radps_rt_s=rw,
                            yaw_rate_noise_std_radps=0.0)
    imu = Imu(p, FaultSpec(), RandomStreams(4).get("imu"), WIRE)
    s = PlantState()
    yaw = np.array([imu.sample(i * 0.01, s)["YawRate"] for i in range(N)])
    # the wire resolution (1e-5 rad/s) is far below rw*sqrt(0.01) = 1e-4; values are not quantised
    inc = float(np.std(np.diff(yaw)))
    assert inc == pytest.approx(rw * math.sqrt(1.0 / p.rate_hz), rel=0.1)
    print(f"\nIMU bias walk increments std {inc:.3e} (set {rw * math.sqrt(1.0 / p.rate_hz):.3e})")


def _dock_samples(cam: DockCamera, pose: tuple[float, float, float], n: int) -> np.ndarray:
    s = PlantState(x_m=pose[0], y_m=pose[1], yaw_rad=pose[2])
    out = []
    for i in range(n):
        d = cam.sample(i / 15.0, s)
        out.append((d["Valid"], d["X"], d["Y"], d["Yaw"]))
    return np.array(out)


def test_dock_sensor_noise_std_within_10_percent() -> None:
    """In view, no outliers: x, y noise std 3 mm and yaw noise std 0.3 deg over 10,000 samples."""
    cam = _camera(outlier_prob=0.0, dropout_prob=0.0)
    pose = (-1.0, 0.1, 0.05)
    rows = _dock_samples(cam, pose, N)
    assert np.all(rows[:, 0] == 1)
    assert np.std(rows[:, 1] - pose[0]) == pytest.approx(0.003, rel=0.1)
    assert np.std(rows[:, 2] - pose[1]) == pytest.approx(0.003, rel=0.1)
    assert np.std(rows[:, 3] - pose[2]) == pytest.approx(math.radians(0.3), rel=0.1)
    print(f"\ndock over {N}: x std {np.std(rows[:, 1] - pose[0]) * 1e3:.3f} mm, y std "
          f"{np.std(rows[:, 2] - pose[1]) * 1e3:.3f} mm (set 3), yaw std "
          f"{math.degrees(np.std(rows[:, 3] - pose[2])):.4f} deg (set 0.3)")


@pytest.mark.parametrize(("prob", "n"), [(0.10, N), (0.01, 10 * N)])
def test_dock_sensor_outlier_rate_within_10_percent(prob: float, n: int) -> None:
    """Outliers (error 20..30 mm) counted as error > 14 mm (noise alone: p = 2e-5) at the set rate.

    10,000 samples at 10 % (expected 1000 +- 32), and the default 1 % over 100,000 samples
    (1000 +- 31): at 1 % over only 10,000 samples the Poisson spread alone is 10 %.
    """
    cam = _camera(seed=5, outlier_prob=prob, dropout_prob=0.0)
    pose = (-1.5, -0.2, -0.1)
    rows = _dock_samples(cam, pose, n)
    err = np.hypot(rows[:, 1] - pose[0], rows[:, 2] - pose[1])
    rate = float(np.mean(err > 0.014))
    assert rate == pytest.approx(prob, rel=0.1)
    print(f"\ndock outliers over {n}: rate {rate:.5f} (set {prob})")
    assert np.max(err) <= 0.030 + 5 * 0.003


def test_dock_sensor_dropout_rate_within_10_percent() -> None:
    """Dropouts (Valid = 0 while in view) at the configured rate over 10,000 samples."""
    cam = _camera(seed=6, dropout_prob=0.2)
    rows = _dock_samples(cam, (-1.0, 0.0, 0.0), N)
    rate = float(np.mean(rows[:, 0] == 0))
    assert rate == pytest.approx(0.2, rel=0.1)
    print(f"\ndock dropouts over {N}: rate {rate:.4f} (set 0.2)")


def test_dock_sensor_reports_nothing_outside_range_or_field_of_view() -> None:
    """10,000 random poses around the dock: a valid sample only if range <= 3 m, |bearing| <= 35."""
    cam = _camera(seed=7, dropout_prob=0.0)
    gen = np.random.default_rng(8)
    cam_off = VehicleParams().camera_offset_m
    fid_x = DockGeometry().fiducial_x_m
    valid_count = 0
    for _ in range(N):
        x, y = gen.uniform(-5.0, 0.0), gen.uniform(-3.5, 3.5)
        yaw = gen.uniform(-math.pi, math.pi)
        d = cam.sample(0.0, PlantState(x_m=x, y_m=y, yaw_rad=yaw))
        # independent geometry: camera on the vehicle axis, fiducial on the dock x axis
        cx, cy = x + cam_off * math.cos(yaw), y + cam_off * math.sin(yaw)
        rng = math.hypot(fid_x - cx, -cy)
        bearing = math.atan2(-cy, fid_x - cx) - yaw
        bearing = math.atan2(math.sin(bearing), math.cos(bearing))
        if d["Valid"]:
            valid_count += 1
            assert rng <= 3.0
            assert abs(bearing) <= math.radians(35.0)
        else:
            assert d["X"] == d["Y"] == d["Yaw"] == 0.0
    assert valid_count > 500  # the test saw plenty of in-view poses too
    print(f"\ndock visibility: {valid_count} valid of {N} random poses, none outside "
          "range/FOV")


def test_dock_blackout_and_freeze() -> None:
    """A dock_blackout window gives Valid = 0; a frozen dock sensor repeats its last sample."""
    faults = FaultSpec(dock_blackout=(Window(1.0, 1.0),),
                       freeze=(FreezeEvent("dock", Window(3.0, 1.0)),))
    cam = _camera(faults=faults, dropout_prob=0.0, outlier_prob=0.0)
    s = PlantState(x_m=-1.0)
    assert cam.sample(0.5, s)["Valid"] == 1
    assert cam.sample(1.5, s)["Valid"] == 0
    before = cam.sample(2.9, s)
    assert cam.sample(3.5, s) == before
    assert cam.sample(4.1, s) != before


def test_encoder_counters_wrap_and_vehicle_time_wraps() -> None:
    """uint16 counters wrap forward and backward; VehicleTime wraps every 104.8576 s."""
    vp = VehicleParams()
    enc = Encoders(vp, FaultSpec())
    s = PlantState()
    per_rad = vp.ticks_per_rev / (2 * math.pi)
    s.left_angle_rad = 70000.5 / per_rad
    s.right_angle_rad = -10.5 / per_rad
    d = enc.sample(VEHICLE_TIME_PERIOD_S + 1.0, s)
    assert d["LeftTicks"] == 70000 - 65536
    assert d["RightTicks"] == 65536 - 11
    assert d["VehicleTime"] == pytest.approx(1.0, abs=1e-4)
    # encoder counts are the rim rotation quantised to whole ticks
    s.left_angle_rad = 2 * math.pi * 3.25
    assert enc.sample(0.0, s)["LeftTicks"] == round(3.25 * vp.ticks_per_rev)


def test_encoder_glitch_and_freeze() -> None:
    """A glitch jumps the counter by its ticks at its time; a frozen encoder holds its counts."""
    faults = FaultSpec(encoder_glitch=(GlitchEvent("left", 1.0, 500),),
                       freeze=(FreezeEvent("encoder", Window(2.0, 1.0)),))
    enc = Encoders(VehicleParams(), faults)
    s = PlantState()
    assert enc.sample(0.5, s)["LeftTicks"] == 0
    assert enc.sample(1.0, s)["LeftTicks"] == 500
    assert enc.sample(1.5, s)["RightTicks"] == 0
    held = enc.sample(1.99, s)
    s.left_angle_rad = 10.0
    assert enc.sample(2.5, s)["LeftTicks"] == held["LeftTicks"]
    assert enc.sample(3.0, s)["LeftTicks"] != held["LeftTicks"]


@settings(max_examples=50, deadline=None)
@given(t_s=st.floats(0.0, 5000.0), offset_s=st.floats(0.0, 1000.0),
       left=st.floats(-1e4, 1e4), right=st.floats(-1e4, 1e4))
def test_encoder_wraps_equal_the_bridge_helpers(t_s: float, offset_s: float, left: float,
                                                right: float) -> None:
    """The inlined VehicleTime / tick wraps give exactly bridge.wire's helper values."""
    vp = dataclasses.replace(VehicleParams(), clock_offset_s=offset_s)
    enc = Encoders(vp, FaultSpec())
    s = PlantState(left_angle_rad=left, right_angle_rad=right)
    d = enc.sample(t_s, s)
    per_rad = vp.ticks_per_rev / (2 * math.pi)
    assert d["VehicleTime"] == wrap_vehicle_time_s(t_s + offset_s)
    assert d["LeftTicks"] == wrap_ticks(math.floor(left * per_rad))
    assert d["RightTicks"] == wrap_ticks(math.floor(right * per_rad))


@pytest.mark.parametrize(("stream", "one", "many", "sizes"), [
    ("imu", "normal", "normals", (7, 1500, 1493)),
    ("dock", "uniform", "uniforms", (4, 1500, 1496)),
])
def test_block_draws_equal_single_draws(stream: str, one: str, many: str,
                                        sizes: tuple[int, ...]) -> None:
    """RandomSource.normals(n) / uniforms(n) give the same numbers as n calls of normal() /
    uniform() (across blocks)."""
    a, b = RandomStreams(5).get(stream), RandomStreams(5).get(stream)
    singles = [getattr(a, one)() for _ in range(sum(sizes))]
    blocks = [x for n in sizes for x in getattr(b, many)(n)]
    assert singles == blocks


@pytest.mark.parametrize(("n", "taken"), [(1, 0), (4, 0), (3, 5)])
def test_normal_groups_are_the_normals_in_order(n: int, taken: int) -> None:
    """RandomSource.normal_groups(n) hands out n-tuples of the numbers normal() would give,
    across blocks, going on from draws already taken."""
    a, b = RandomStreams(5).get("imu"), RandomStreams(5).get("imu")
    singles = [a.normal() for _ in range(taken + 3000)]
    head = [b.normal() for _ in range(taken)]
    groups = b.normal_groups(n)
    tuples = [next(groups) for _ in range(3000 // n)]
    assert all(len(t) == n for t in tuples)
    assert head + [x for t in tuples for x in t] == singles[:taken + n * (3000 // n)]


def test_implausible_encoder_jump_is_detected_only_beyond_the_speed_limit() -> None:
    """A count change above 3 x the speed-limit motion per sample is implausible."""
    vp = VehicleParams()
    enc = Encoders(vp, FaultSpec(encoder_glitch=(GlitchEvent("right", 0.5, 300),)), 100.0)
    s = PlantState()
    per_rad = vp.ticks_per_rev / (2 * math.pi)
    enc.sample(0.0, s)
    s.left_angle_rad = s.right_angle_rad = vp.motor_speed_limit_mps * 0.01 / vp.wheel_radius_m
    enc.sample(0.01, s)  # flat out for one period: plausible
    assert not enc.implausible
    assert enc.max_ticks_per_sample == pytest.approx(3 * s.left_angle_rad * per_rad + 2)
    enc.sample(0.5, s)  # the +300 tick glitch
    assert enc.implausible
    enc.sample(0.51, s)
    assert not enc.implausible


def test_camera_values_are_the_sample_without_latency() -> None:
    """DockCamera.values() draws like sample() and gives its X, Y, Yaw, Quality, Valid."""
    geom = DockGeometry()
    p = DockSensorParams(outlier_prob=0.2, dropout_prob=0.1)
    a = DockCamera(p, geom, 0.2, FaultSpec(), RandomStreams(4).get("dock"), WIRE)
    b = DockCamera(p, geom, 0.2, FaultSpec(), RandomStreams(4).get("dock"), WIRE)
    valid = 0
    for i in range(300):
        s = PlantState(x_m=-1.0 - 0.01 * i, y_m=0.002 * i, yaw_rad=0.001 * i)
        d = a.sample(i / 15.0, s)
        values = b.values(i / 15.0, s)
        assert tuple(d.values()) == (*values, min(p.latency_s, a.latency_max_s))
        assert tuple(d) == DockCamera.FIELDS
        valid += values[4]
    assert 0 < valid < 300
