"""DockingController.step: start-up, safety, limits, heartbeat, encoder watch (no I/O)."""

from __future__ import annotations

import math

import pytest

from controller.step import ControllerConfig, DockingController, EncoderWatch
from controller.types import (
    ControllerHeartbeat,
    DiffDriveCommand,
    DriveMode,
    ImuSample,
    Measurements,
    Phase,
    Pose2D,
    VehicleState,
    VehicleStatus,
    WheelOdometry,
)

DT = 0.01


def _meas(t, ticks=(0, 0), status=VehicleState.OK, ages=None, odo=True, battery_low=False,
          charging=False):
    """A healthy tick of measurements at t [s] (odometry, IMU, status all fresh)."""
    ages = ages or {"odometry": 0.0, "imu": 0.0, "status": 0.0, "dock_pose": math.inf,
                    "steering": math.inf}
    return Measurements(
        t_s=t,
        odometry=(WheelOdometry(t, t, ticks[0], ticks[1]),) if odo else (),
        imu=(ImuSample(t, 0.0, 0.0, 0.0),),
        status=(VehicleStatus(t, status, False, charging, 24.0, 0, battery_low),),
        ages_s=ages,
    )


def _controller():
    c = DockingController(ControllerConfig())
    c.initialise_pose(Pose2D(-3.0, 1.0, 0.3), 0.05, 0.03)
    return c


def test_waits_for_first_measurements_before_moving():
    c = _controller()
    c.request_dock()
    out = c.step(Measurements(t_s=0.0, ages_s={}), 0.0, DT)
    cmd = out.commands[0]
    assert isinstance(cmd, DiffDriveCommand)
    assert (cmd.mode, cmd.left_mps, cmd.right_mps) == (DriveMode.IDLE, 0.0, 0.0)
    assert "waiting for first measurements" in c.summary()["reason"]
    out = c.step(_meas(DT), DT, DT)
    assert out.telemetry.phase == Phase.NAVIGATE


def _drive(c, n, t0=0.0, ticks_per_tick=(30, 30), **kw):
    """Step n healthy ticks; the wheel counters advance as if the wheels turn."""
    outs = []
    for k in range(n):
        t = t0 + k * DT
        ticks = ((k * ticks_per_tick[0]) % 65536, (k * ticks_per_tick[1]) % 65536)
        outs.append(c.step(_meas(t, ticks, **kw), t, DT))
    return outs


def test_stale_odometry_is_a_safe_stop_that_decelerates_within_the_limit():
    c = _controller()
    c.request_dock()
    outs = _drive(c, 150)
    moving = outs[-1].commands[0]
    assert moving.mode == DriveMode.DRIVE and max(abs(moving.left_mps), abs(moving.right_mps)) > 0.1
    ages = {"odometry": 1.0, "imu": 0.0, "status": 0.0, "dock_pose": math.inf}
    prev = moving
    steps = []
    for k in range(200):  # from up to 1 m/s at 1 m/s^2: at rest within 1 s
        t = 1.5 + k * DT
        out = c.step(_meas(t, ages=ages, odo=False), t, DT)
        cmd = out.commands[0]
        steps.append(max(abs(cmd.left_mps - prev.left_mps), abs(cmd.right_mps - prev.right_mps)))
        prev = cmd
    assert out.telemetry.phase == Phase.SAFE_STOP
    assert "stale measurements: odometry" in out.telemetry.mission.reason
    assert (prev.left_mps, prev.right_mps) == (0.0, 0.0)
    assert max(steps) <= c.config.accel_limit_mps2 * DT + 1e-12


@pytest.mark.parametrize("state", [VehicleState.WATCHDOG, VehicleState.ESTOP,
                                   VehicleState.FAULT])
def test_vehicle_fault_states_stop_the_controller(state):
    c = _controller()
    c.request_dock()
    _drive(c, 50)
    out = _drive(c, 5, t0=0.5, status=state)[-1]
    assert out.telemetry.phase == Phase.SAFE_STOP
    assert state.name in out.telemetry.mission.reason


def test_battery_low_is_a_safe_stop_naming_the_battery_unless_charging_or_disabled():
    """A low battery while driving stops the vehicle; charging, or the option off, does not."""
    c = _controller()
    c.request_dock()
    _drive(c, 50)
    out = _drive(c, 5, t0=0.5, battery_low=True)[-1]
    assert out.telemetry.phase == Phase.SAFE_STOP
    assert "battery low" in out.telemetry.mission.reason
    for config in (ControllerConfig(), ControllerConfig(stop_on_battery_low=False)):
        c = DockingController(config)
        c.initialise_pose(Pose2D(-3.0, 1.0, 0.3), 0.05, 0.03)
        c.request_dock()
        _drive(c, 50)
        low_but_ok = config.stop_on_battery_low is False
        out = _drive(c, 5, t0=0.5, battery_low=True, charging=not low_but_ok)[-1]
        assert out.telemetry.phase == Phase.NAVIGATE


def test_watchdog_alone_is_cleared_through_the_heartbeat():
    c = _controller()
    c.request_dock()
    _drive(c, 50)
    outs = _drive(c, 30, t0=0.5, status=VehicleState.WATCHDOG)
    beats = [cmd for o in outs for cmd in o.commands if isinstance(cmd, ControllerHeartbeat)]
    assert beats and beats[-1].clear_watchdog
    assert beats[-1].phase == Phase.SAFE_STOP


def test_heartbeat_every_period():
    c = _controller()
    outs = _drive(c, 100)
    beats = [k for k, o in enumerate(outs)
             if any(isinstance(cmd, ControllerHeartbeat) for cmd in o.commands)]
    assert len(beats) == 10
    assert all(b - a == 10 for a, b in zip(beats, beats[1:], strict=False))


def test_undock_refused_when_not_docked_and_dock_is_a_noop_when_docking():
    c = _controller()
    ok, reason = c.request_undock()
    assert not ok and "not docked" in reason
    c.request_dock()
    _drive(c, 3)
    assert "no-op" in c.request_dock()


def test_encoder_watch_flags_a_frozen_counter_only_while_commanded_and_fed():
    w = EncoderWatch(after_s=0.3, min_speed_mps=0.05)
    faults = []
    for k in range(60):
        t = k * DT
        m = _meas(t, ticks=(100, 200 + k))  # left counter frozen, right moving
        faults.append(w.update(m, (0.2, 0.2), t))
    assert faults[20] == ""
    assert "left wheel encoder frozen" in faults[-1] and "right" not in faults[-1]
    # not commanded to move: no fault
    w2 = EncoderWatch(after_s=0.3, min_speed_mps=0.05)
    assert all(w2.update(_meas(k * DT, ticks=(5, 5)), (0.0, 0.0), k * DT) == ""
               for k in range(60))
    # both counters frozen: one text naming both wheels, "; "-separated
    w4 = EncoderWatch(after_s=0.3, min_speed_mps=0.05)
    both = [w4.update(_meas(k * DT, ticks=(7, 9)), (0.2, -0.2), k * DT) for k in range(60)]
    assert both[-1] == ("left wheel encoder frozen: counter unchanged for more than 0.3 s while"
                        " commanded to move; right wheel encoder frozen: counter unchanged for"
                        " more than 0.3 s while commanded to move")
    # no odometry at all is staleness, not a frozen encoder
    w3 = EncoderWatch(after_s=0.3, min_speed_mps=0.05)
    w3.update(_meas(0.0, ticks=(5, 5)), (0.2, 0.2), 0.0)
    assert all(w3.update(_meas(k * DT, odo=False), (0.2, 0.2), k * DT) == ""
               for k in range(1, 60))


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="rate_hz=5000"):
        ControllerConfig(rate_hz=5000)
    with pytest.raises(ValueError, match="vehicle='tank'"):
        ControllerConfig(vehicle="tank")


@pytest.mark.parametrize("vehicle", ["diffdrive", "ackermann"])
def test_a_pose_estimate_beyond_range_is_a_fault_and_never_planned_on(vehicle):
    """A wild estimate (here 1e9 m away) must not size a path plan: safe stop naming it."""
    from controller.mission import MissionParams

    c = DockingController(ControllerConfig(vehicle=vehicle, mission=MissionParams(vehicle=vehicle)))
    c.initialise_pose(Pose2D(-1e9, 0.0, 0.0), 0.05, 0.03)
    c.request_dock()
    out = _drive(c, 5)[-1]
    assert "beyond max_pose_range_m" in out.telemetry.fault_reason
    assert c.mission.path is None
    assert out.telemetry.phase in (Phase.IDLE, Phase.SAFE_STOP)
    assert all(math.isfinite(v) for cmd in out.commands for v in cmd[1:3])
