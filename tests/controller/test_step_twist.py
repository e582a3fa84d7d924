"""Twist output stage (autopilot vehicles): limits, stop, and a lockstep closed loop, no wire."""

from __future__ import annotations

import math
import random

import pytest

from controller.mission import MissionOutput
from controller.output_stage import TwistStage
from controller.step import ControllerConfig, DockingController
from controller.types import (
    DockPoseSample,
    DriveMode,
    ImuSample,
    Measurements,
    Phase,
    Pose2D,
    Twist,
    TwistCommand,
    VehicleState,
    VehicleStatus,
    WheelOdometry,
)

DT = 0.01
TWIST_CFG = ControllerConfig(output="twist", required_streams=("odometry", "imu", "status"))
"""Twist output; until the estimator fuses body_velocity, the closed loop below feeds
synthetic wheel odometry (computed from the unicycle's wheel speeds) instead."""


def _out(v: float, omega: float, phase: Phase = Phase.NAVIGATE) -> MissionOutput:
    """A mission output asking for (v, omega) in phase."""
    return MissionOutput(phase, Twist(v, omega), None, "", (), 0, 0, False, False, 0.0)


def test_twist_stage_limits_speed_yaw_rate_and_acceleration() -> None:
    """|v| and |omega| saturate by one common factor (curvature kept) and both are slewed."""
    cfg = ControllerConfig(output="twist", twist_max_speed_mps=0.4, twist_max_yaw_rate_radps=0.5,
                           accel_limit_mps2=1.0, twist_yaw_accel_limit_radps2=2.0)
    stage = TwistStage(cfg)
    cmds = [stage.command(_out(2.0, 1.0), None, DT) for _ in range(100)]  # type: ignore[arg-type]
    assert all(isinstance(c, TwistCommand) and c.mode == DriveMode.DRIVE for c in cmds)
    assert cmds[0].v_mps == pytest.approx(0.01) and cmds[0].omega_radps == pytest.approx(0.02)
    prev_v = prev_w = 0.0
    for c in cmds:
        assert abs(c.v_mps - prev_v) <= 1.0 * DT + 1e-12
        assert abs(c.omega_radps - prev_w) <= 2.0 * DT + 1e-12
        assert abs(c.v_mps) <= 0.4 + 1e-12 and abs(c.omega_radps) <= 0.5 + 1e-12
        prev_v, prev_w = c.v_mps, c.omega_radps
    assert (cmds[-1].v_mps, cmds[-1].omega_radps) == pytest.approx((0.4, 0.2))  # omega/v = 0.5
    back = [stage.command(_out(-2.0, 0.0), None, DT) for _ in range(100)]  # type: ignore[arg-type]
    assert back[-1].v_mps == pytest.approx(-0.4) and back[-1].omega_radps == pytest.approx(0.0)


@pytest.mark.parametrize("phase", [Phase.SAFE_STOP, Phase.ABORTED])
def test_twist_stage_commands_zero_at_once_in_a_stop_phase(phase: Phase) -> None:
    stage = TwistStage(ControllerConfig(output="twist"))
    for _ in range(50):
        moving = stage.command(_out(0.3, 0.2), None, DT)  # type: ignore[arg-type]
    assert moving.v_mps > 0.2
    stop = stage.command(_out(0.3, 0.2, phase), None, DT)  # type: ignore[arg-type]
    assert stop == TwistCommand(DriveMode.IDLE, 0.0, 0.0)
    again = stage.command(_out(0.3, 0.2), None, DT)  # type: ignore[arg-type]
    assert again.v_mps == pytest.approx(0.01)  # starts again from rest


def test_twist_controller_stops_at_once_when_a_required_stream_goes_stale() -> None:
    """Default twist streams: imu, body_velocity, status (no odometry needed to start); a stale
    IMU is a SAFE_STOP whose command is zero on the same tick."""
    c = DockingController(ControllerConfig(output="twist"))
    assert c.config.streams_required == ("imu", "body_velocity", "status")
    c.initialise_pose(Pose2D(-3.0, 0.5, 0.0), 0.05, 0.03)
    c.request_dock()
    ages = {"imu": 0.0, "body_velocity": 0.0, "status": 0.0}
    outs = []
    for k in range(100):
        t = k * DT
        m = Measurements(t_s=t, imu=(ImuSample(t, 0.0, 0.0, 0.0),),
                         status=(VehicleStatus(t, VehicleState.OK, False, False, 24.0, 0),),
                         ages_s=ages)
        outs.append(c.step(m, t, DT))
    assert outs[-1].telemetry.phase == Phase.NAVIGATE
    assert isinstance(outs[-1].commands[0], TwistCommand) and outs[-1].commands[0].v_mps > 0.0
    stale = Measurements(t_s=1.5, ages_s={**ages, "imu": 1.0})
    out = c.step(stale, 1.5, DT)
    assert out.telemetry.phase == Phase.SAFE_STOP and "imu" in out.telemetry.mission.reason
    assert out.commands[0] == TwistCommand(DriveMode.IDLE, 0.0, 0.0)


def test_config_picks_the_output_stage_and_refuses_a_mismatch() -> None:
    assert ControllerConfig().output_stage == "wheels"
    assert ControllerConfig().streams_required == ("odometry", "imu", "status")
    with pytest.raises(ValueError, match="output='ackermann'"):
        ControllerConfig(output="ackermann")
    with pytest.raises(ValueError, match="output='tank'"):
        ControllerConfig(output="tank")
    with pytest.raises(ValueError, match="required_streams"):
        ControllerConfig(required_streams=("odometry", "sonar"))


class UnicyclePlant:
    """An autopilot rover seen from the companion computer: its own rate loops follow the
    commanded twist with a first-order lag; sensors built from the truth."""

    TAU_S = 0.05
    """Rate-loop time constant of the autopilot [s]."""

    def __init__(self, pose: Pose2D, seed: int) -> None:
        self.pose = pose
        self.v = self.w = 0.0
        self.ticks = [0.0, 0.0]
        self.rng = random.Random(seed)
        self.t = 0.0

    def step(self, cmd: TwistCommand) -> None:
        """Advance one tick under cmd (exact unicycle integration of the lagged twist)."""
        a = DT / self.TAU_S
        self.v += a * (cmd.v_mps - self.v)
        self.w += a * (cmd.omega_radps - self.w)
        p = self.pose
        yaw = p.yaw_rad + 0.5 * self.w * DT
        self.pose = Pose2D(p.x_m + self.v * DT * math.cos(yaw), p.y_m + self.v * DT * math.sin(yaw),
                           math.remainder(p.yaw_rad + self.w * DT, 2 * math.pi))
        m_per_tick = 2 * math.pi * 0.1 / 4096
        self.ticks[0] += (self.v - 0.25 * self.w) * DT / m_per_tick
        self.ticks[1] += (self.v + 0.25 * self.w) * DT / m_per_tick
        self.t += DT

    def contact(self) -> bool:
        p = self.pose
        return p.x_m >= -0.005 and abs(p.y_m) <= 0.01 and abs(p.yaw_rad) <= math.radians(2.0)

    def sees_dock(self) -> bool:
        p = self.pose
        r = math.hypot(p.x_m, p.y_m)
        bearing = math.remainder(math.atan2(-p.y_m, -p.x_m) - p.yaw_rad, 2 * math.pi)
        return r < 0.05 or (r <= 3.0 and abs(bearing) <= math.radians(35.0))

    def measurements(self, k: int) -> Measurements:
        """IMU yaw rate and odometry every tick, a dock pose at 10 Hz when in view, status."""
        t, p, g = self.t, self.pose, self.rng.gauss
        dock = ()
        if k % 10 == 0 and self.sees_dock():
            seen = Pose2D(p.x_m + g(0, 5e-4), p.y_m + g(0, 5e-4), p.yaw_rad + g(0, 2e-3))
            dock = (DockPoseSample(t, 0.0, seen, 7, True),)
        odo = WheelOdometry(t, t, int(round(self.ticks[0])) % 65536,
                            int(round(self.ticks[1])) % 65536)
        return Measurements(
            t_s=t, odometry=(odo,), imu=(ImuSample(t, self.w + g(0, 1e-3), 0.0, 0.0),),
            dock_pose=dock,
            status=(VehicleStatus(t, VehicleState.OK, self.contact(), False, 24.0, 0),),
            ages_s={"odometry": 0.0, "imu": 0.0, "status": 0.0,
                    "dock_pose": 0.0 if dock else math.inf})


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_twist_closed_loop_docks_within_5mm_and_half_degree(seed: int) -> None:
    """Lockstep: controller (twist output) + unicycle autopilot plant, no wire: docks on
    contact with |lateral| <= 5 mm and |heading| <= 0.5 deg."""
    rng = random.Random(seed)
    d, b = rng.uniform(1.5, 3.0), rng.uniform(-0.5, 0.5)
    start = Pose2D(-d * math.cos(b), d * math.sin(b), rng.uniform(-0.5, 0.5))
    plant = UnicyclePlant(start, seed)
    c = DockingController(TWIST_CFG)
    c.initialise_pose(Pose2D(start.x_m + 0.03, start.y_m - 0.02, start.yaw_rad + 0.02), 0.05, 0.03)
    c.request_dock()
    out = None
    for k in range(int(60.0 / DT)):
        out = c.step(plant.measurements(k), plant.t, DT)
        cmd = out.commands[0]
        assert isinstance(cmd, TwistCommand)
        if out.telemetry.phase in (Phase.DOCKED, Phase.ABORTED):
            break
        plant.step(cmd)
    assert out is not None and out.telemetry.phase == Phase.DOCKED, c.summary()
    assert abs(plant.pose.y_m) <= 0.005 and abs(math.degrees(plant.pose.yaw_rad)) <= 0.5
    print(f"seed {seed}: lateral {plant.pose.y_m * 1e3:+.2f} mm, "
          f"heading {math.degrees(plant.pose.yaw_rad):+.3f} deg, {plant.t:.1f} s")
