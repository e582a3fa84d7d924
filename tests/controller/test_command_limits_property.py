"""Property: whatever measurements arrive (NaN, inf, extreme, out of order, missing), every
command the controller emits is finite and within its configured limits, and step never raises."""

from __future__ import annotations

import math
from types import MappingProxyType

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller.step import ControllerConfig, DockingController
from controller.types import (
    STREAMS,
    AckermannCommand,
    DiffDriveCommand,
    DockPoseSample,
    ImuSample,
    LinkHealth,
    Measurements,
    Pose2D,
    SteeringFeedback,
    VehicleState,
    VehicleStatus,
    WheelOdometry,
)
from firmware_sim.scenario import load_scenario
from tools.controller_config import controller_config_from_scenario

PERIOD_S = 0.01

# floats a decoder could hand over: ordinary values, the extremes, and the non-finite ones
WILD = st.one_of(
    st.floats(-5.0, 5.0),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 1e-300, 0.0, -0.0]),
    st.floats(allow_nan=True, allow_infinity=True),
)
TICKS = st.integers(0, 65535)


def maybe_wild(draw: st.DrawFn, plausible: float) -> float:
    """Mostly the plausible value; sometimes a wild one (NaN, inf, extreme)."""
    return draw(WILD) if draw(st.integers(0, 40)) == 0 else plausible


@st.composite
def tick_measurements(draw: st.DrawFn, k: int, ticks: list[int]) -> Measurements:
    """Tick k's Measurements: plausible streams (the vehicle creeping forward) with wild values,
    missing streams and jumps mixed in."""
    t_s = k * PERIOD_S
    step = draw(st.integers(0, 40)) if draw(st.integers(0, 40)) else draw(TICKS)
    ticks[0] = (ticks[0] + step) % 65536
    ticks[1] = (ticks[1] + draw(st.integers(0, 40))) % 65536
    odo = tuple(WheelOdometry(t_s, maybe_wild(draw, t_s), ticks[0], ticks[1])
                for _ in range(draw(st.integers(0, 20)) > 0))
    imu = tuple(ImuSample(t_s, maybe_wild(draw, 0.01), maybe_wild(draw, 0.0),
                          maybe_wild(draw, 0.0)) for _ in range(draw(st.integers(0, 20)) > 0))
    dock = tuple(DockPoseSample(t_s, maybe_wild(draw, 0.05),
                                Pose2D(maybe_wild(draw, -0.7 + 0.001 * k), maybe_wild(draw, 0.0),
                                       maybe_wild(draw, 0.0)),
                                draw(st.integers(0, 7)), draw(st.booleans()))
                 for _ in range(draw(st.integers(0, 5)) == 0))
    steer = tuple(SteeringFeedback(t_s, maybe_wild(draw, 0.0))
                  for _ in range(draw(st.integers(0, 1))))
    state = VehicleState.OK if draw(st.integers(0, 20)) else draw(st.sampled_from(VehicleState))
    status = tuple(VehicleStatus(t_s, state,
                                 draw(st.booleans()), draw(st.booleans()),
                                 maybe_wild(draw, 24.0), draw(st.integers(0, 255)))
                   for _ in range(draw(st.integers(0, 1))))
    ages = MappingProxyType({name: maybe_wild(draw, 0.0) for name in STREAMS})
    health = LinkHealth(draw(st.integers(0, 20)) > 0, draw(st.integers(0, 10**6)), 0, 0, 0, "")
    return Measurements(t_s, odo, imu, dock, steer, status, ages, health)


@st.composite
def streams(draw: st.DrawFn) -> list[Measurements]:
    """A stream of ticks on the 10 ms grid, each with wild values mixed in."""
    n = draw(st.integers(1, 150))
    ticks = [0, 0]
    return [draw(tick_measurements(k, ticks)) for k in range(n)]


def _controller(vehicle: str) -> tuple[DockingController, ControllerConfig]:
    cfg = controller_config_from_scenario(load_scenario(None, vehicle_type=vehicle))
    ctrl = DockingController(cfg)
    ctrl.initialise_pose(Pose2D(-2.0, 0.5, 0.2), 0.05, 0.05)
    ctrl.request_dock()
    return ctrl, cfg


def _check(cmd: object, cfg: ControllerConfig) -> None:
    if isinstance(cmd, DiffDriveCommand):
        for v in (cmd.left_mps, cmd.right_mps):
            assert math.isfinite(v) and abs(v) <= cfg.max_wheel_speed_mps + 1e-9, cmd
    elif isinstance(cmd, AckermannCommand):
        assert math.isfinite(cmd.longitudinal) and math.isfinite(cmd.steer_rad), cmd
        assert abs(cmd.steer_rad) <= cfg.steer_limit_rad + 1e-9, cmd
        assert abs(cmd.longitudinal) <= cfg.max_wheel_speed_mps + 1e-9, cmd


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.data_too_large])
@given(stream=streams(), vehicle=st.sampled_from(["diffdrive", "ackermann"]))
def test_every_command_is_finite_and_within_limits(stream: list[Measurements],
                                                   vehicle: str) -> None:
    ctrl, cfg = _controller(vehicle)
    for meas in stream:
        out = ctrl.step(meas, meas.t_s, PERIOD_S)
        for cmd in out.commands:
            _check(cmd, cfg)
        _check(out.telemetry.command, cfg)
