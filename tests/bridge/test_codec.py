"""Typed codec: controller.types <-> frames, round trip, refusals naming the field."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bridge.codec import SPEED_LIMIT_MPS, Codec, VehicleTimeUnwrapper
from bridge.wire import VEHICLE_TIME_PERIOD_S, ErrorFlag
from controller.types import (
    AckermannCommand,
    ControllerHeartbeat,
    DiffDriveCommand,
    DockPoseSample,
    DriveMode,
    ImuSample,
    Phase,
    Pose2D,
    SteeringFeedback,
    VehicleState,
    VehicleStatus,
    WheelOdometry,
)

CODEC = Codec()


def fl(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Finite floats in [lo, hi]."""
    return st.floats(lo, hi, allow_nan=False)


VALUES = st.one_of(
    st.builds(DiffDriveCommand, st.sampled_from(DriveMode), fl(-10, 10), fl(-10, 10)),
    st.builds(AckermannCommand, st.sampled_from(DriveMode), fl(-10, 10), fl(-1.5708, 1.5708),
              st.just(True)),
    st.builds(AckermannCommand, st.sampled_from(DriveMode), fl(-5000, 5000),
              fl(-1.5708, 1.5708), st.just(False)),
    st.builds(ControllerHeartbeat, st.sampled_from(Phase), st.integers(0, 255), st.booleans()),
    st.builds(WheelOdometry, st.just(0.0), fl(0, 104.8575), st.integers(0, 65535),
              st.integers(0, 65535)),
    st.builds(ImuSample, st.just(0.0), fl(-5, 5), fl(-32, 32), fl(-32, 32)),
    st.builds(DockPoseSample, st.just(0.0), fl(0, 0.255),
              st.builds(Pose2D, fl(-4.096, 4.095), fl(-4.096, 4.095), fl(-1.6384, 1.6382)),
              st.integers(0, 7), st.booleans()),
    st.builds(SteeringFeedback, st.just(0.0), fl(-1.5708, 1.5708)),
    st.builds(VehicleStatus, st.just(0.0), st.sampled_from(VehicleState), st.booleans(),
              st.booleans(), fl(0, 655.35), st.integers(0, 255)).map(
        lambda s: s._replace(battery_low=bool(s.error_flags & ErrorFlag.LOW_BATTERY))),
)


def _close(a: object, b: object, path: str = "") -> None:
    """Recursive equality within one LSB (0.01 covers the coarsest float signal)."""
    if isinstance(a, float) and isinstance(b, float):
        assert abs(a - b) <= 0.0051, path  # half an LSB + rounding; worst LSB is 0.01 V
        return
    if hasattr(a, "_fields"):  # a NamedTuple seam record
        assert type(a) is type(b), path
        for f in a._fields:
            _close(getattr(a, f), getattr(b, f), f"{path}.{f}")
        return
    assert a == b, path


@settings(max_examples=300, deadline=None)
@given(VALUES, st.integers(0, 15))
def test_typed_round_trip(value: object, counter: int) -> None:
    arb_id, data = CODEC.encode(value, counter)
    assert data[1] & 0x0F == counter
    _close(CODEC.decode_frame(arb_id, data, t_s=0.0), value)


def test_decoded_measurements_carry_receive_time_and_types() -> None:
    pose = DockPoseSample(0.0, 0.05, Pose2D(-1.234, 0.567, 0.1234), 6, True)
    got = CODEC.decode_frame(*CODEC.encode(pose, 0), t_s=12.5)
    assert got.t_s == 12.5 and got.valid is True and got.quality == 6
    assert got.pose_dock.x_m == pytest.approx(-1.234, abs=5e-4)
    st_ = CODEC.decode_frame(*CODEC.encode(VehicleStatus(0, VehicleState.WATCHDOG, True, False,
                                                         24.31, 0b101), 3), t_s=1.0)
    assert st_.state is VehicleState.WATCHDOG and st_.error_flags == 5
    assert st_.battery_v == pytest.approx(24.31)


@pytest.mark.parametrize(("value", "match"), [
    (DiffDriveCommand(DriveMode.DRIVE, 10.2, 0.0),
     r"DiffDriveCommand\.left_mps: DD_CMD\.LeftSpeed = 10\.2 is outside the allowed range"),
    (DiffDriveCommand(DriveMode.DRIVE, 0.0, math.nan), r"DiffDriveCommand\.right_mps: .*nan"),
    (AckermannCommand(DriveMode.DRIVE, SPEED_LIMIT_MPS + 0.5, 0.0, is_speed=True),
     r"AckermannCommand\.longitudinal = 10\.5 m/s \(is_speed=True\) is outside"),
    (AckermannCommand(DriveMode.DRIVE, 6000.0, 0.0, is_speed=False),
     r"AckermannCommand\.longitudinal: ACK_CMD\.Longitudinal = 6000\.0"),
    (AckermannCommand(DriveMode.DRIVE, 1.0, 2.0), r"AckermannCommand\.steer_rad"),
    (ControllerHeartbeat(Phase.IDLE, fault_code=300), r"ControllerHeartbeat\.fault_code"),
    (DockPoseSample(0.0, 0.3, Pose2D(0, 0, 0), 1, True), r"DockPoseSample\.latency_s"),
    (DockPoseSample(0.0, 0.0, Pose2D(-4.5, 0, 0), 1, True), r"DockPoseSample\.pose_dock\.x_m"),
    (WheelOdometry(0.0, 1.0, 70000, 0), r"WheelOdometry\.left_ticks"),
    (WheelOdometry(0.0, -1.0, 0, 0), r"WheelOdometry\.t_vehicle_s = -1\.0"),
    (Pose2D(0, 0, 0), r"value of type Pose2D: expected one of"),
])
def test_refusals_name_field_signal_value_and_range(value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CODEC.encode(value, 0)


def test_odometry_vehicle_time_wraps_on_the_wire() -> None:
    odo = WheelOdometry(0.0, VEHICLE_TIME_PERIOD_S + 1.0, 1, 2)
    got = CODEC.decode_frame(*CODEC.encode(odo, 0))
    assert got.t_vehicle_s == pytest.approx(1.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(fl(0.0, 0.49 * VEHICLE_TIME_PERIOD_S), min_size=1, max_size=50),
       fl(0, 104.8))
def test_unwrapper_recovers_the_true_time(steps: list[float], t0: float) -> None:
    """Property: forward steps < half a period are recovered exactly across any number of wraps."""
    u = VehicleTimeUnwrapper()
    t_true = t0
    assert u.update(t0 % VEHICLE_TIME_PERIOD_S) == pytest.approx(t0)
    for dt in steps:
        t_true += dt
        assert u.update(t_true % VEHICLE_TIME_PERIOD_S) == pytest.approx(t_true, abs=1e-6)
    assert u.backsteps == 0


def test_unwrapper_is_monotonic_on_a_vehicle_clock_reset() -> None:
    u = VehicleTimeUnwrapper()
    assert u.update(50.0) == 50.0
    assert u.update(50.01) == pytest.approx(50.01)
    assert u.update(0.5) == pytest.approx(50.01)  # reset: held, counted
    assert u.backsteps == 1
    assert u.update(0.52) == pytest.approx(50.03)  # continues from the new raw base
    with pytest.raises(ValueError, match="period_s = 0"):
        VehicleTimeUnwrapper(0)
