"""Acceptance 3: the command watchdog, replayed commands, e-stop, limits, E2E, status frames."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import pytest

from bridge.e2e import E2EStatus
from bridge.wire import ErrorFlag
from firmware_sim.firmware import FirmwareState
from firmware_sim.scenario import (
    FloorParams,
    Scenario,
    SimParams,
    SlopeRegion,
    VehicleParams,
    default_scenario,
    with_faults,
)
from tests.firmware_sim.harness import Harness

TICK = 0.001


def _quiet(s: Scenario) -> Scenario:
    """No slip or radius mismatch: clean numbers for the stop-time checks."""
    return dataclasses.replace(s, vehicle=dataclasses.replace(
        s.vehicle, slip_noise_std=0.0, wheel_radius_scale_left=1.0))


@pytest.fixture
def h() -> Iterator[Harness]:
    hh = Harness(_quiet(Scenario()))
    yield hh
    hh.close()


def _drive(h: Harness, left: float, right: float, seconds: float) -> tuple[int, bytes]:
    last = (0, b"")
    for _ in range(round(seconds / 0.01)):
        last = h.dd(left, right)
        h.sim.step(0.01)
    return last


def _states(h: Harness) -> list[int]:
    return [int(r.signals["State"]) for r in h.read()
            if r.name == "VEH_STATUS" and r.signals is not None]


@pytest.mark.parametrize("tick_s", [0.01, 0.001])
def test_watchdog_zeroes_setpoint_in_time_and_wheels_stop_at_the_decel_limit(
    tick_s: float,
) -> None:
    """Stream stops -> target 0 by 100 ms + 1 tick; ramp at 1 m/s^2; wheels at rest in time.

    Both the default 10 ms firmware tick and a 1 ms one (sim.substep_s).
    """
    h = Harness(dataclasses.replace(_quiet(Scenario()), sim=SimParams(substep_s=tick_s)))
    try:
        _check_watchdog(h, tick_s)
    finally:
        h.close()


def _check_watchdog(h: Harness, tick: float) -> None:
    v0 = 0.8
    _drive(h, v0, v0, 1.0)
    fw, plant = h.sim.firmware, h.sim.plant
    assert plant.left.speed_mps == pytest.approx(v0)  # type: ignore[union-attr]
    t_last = h.sim.t_s - 0.01  # the last command was consumed at the start of the last step
    h.sim.step(tick)
    trace = []
    while h.sim.t_s < t_last + 2.0:
        trace.append((h.sim.t_s, fw.state, fw.target_left_mps, fw.setpoint_left_mps,
                      plant.left.speed_mps, plant.right.speed_mps))  # type: ignore[union-attr]
        h.sim.step(tick)
    trip = fw.watchdog_trip_us * 1e-6  # type: ignore[operator]
    assert 0.1 - 1e-9 <= trip - t_last <= 0.1 + tick + 1e-9
    t_target_zero = next(t for t, st, tgt, *_ in trace if st is FirmwareState.WATCHDOG and tgt == 0)
    assert t_target_zero - t_last <= 0.1 + tick + 1e-9
    decel = h.sim.scenario.vehicle.decel_limit_mps2
    tau = h.sim.scenario.vehicle.motor_time_constant_s
    t_sp_zero = next(t for t, _, _, sp, *_ in trace if sp == 0.0)
    assert t_sp_zero - trip == pytest.approx(v0 / decel, abs=2 * tick)
    t_rest = next(t for t, *_, vl, vr in trace if vl == 0.0 and vr == 0.0)
    # prediction: ramp time v0/decel, plus the motor's first-order lag (tau) behind the ramp
    assert t_rest - trip <= v0 / decel + 2 * tau
    assert t_rest - trip >= (v0 - 0.06) / decel  # never faster than the decel limit allows
    # while the ramp is above the deadband the wheel decelerates no faster than the limit
    speeds = [(t, vl) for t, _, _, sp, vl, _ in trace if t >= trip and sp >= 0.01]
    for (_, a), (_, b) in zip(speeds, speeds[1:], strict=False):
        assert a - b <= decel * tick * (1 + 1e-6)
    assert FirmwareState.WATCHDOG in {FirmwareState(s) for s in _states(h)}
    print(f"\nwatchdog ({tick * 1e3:g} ms tick): trip {(trip - t_last) * 1e3:.1f} ms after the "
          f"last command (target 0 at {(t_target_zero - t_last) * 1e3:.1f} ms), ramp at zero "
          f"{t_sp_zero - trip:.3f} s after the trip (v0/decel = {v0 / decel:.3f} s), wheels at "
          f"rest {t_rest - trip:.3f} s after (bound v0/decel + 2 tau = "
          f"{v0 / decel + 2 * tau:.3f} s)")


def test_replayed_old_commands_never_restart_motion(h: Harness) -> None:
    """After a trip: exact replays (REPEATED) and old frames (WRONG_SEQUENCE) move nothing."""
    recorded = [h.dd(0.5, 0.5) for _ in range(1)]
    h.sim.step(0.01)
    for _ in range(60):
        recorded.append(h.dd(0.5, 0.5))
        h.sim.step(0.01)
    for _ in range(150):  # stream stops; watchdog trips; wheels stop
        h.sim.step(0.01)
    fw, plant = h.sim.firmware, h.sim.plant
    assert fw.state is FirmwareState.WATCHDOG
    assert plant.left.speed_mps == 0.0  # type: ignore[union-attr]
    counts = fw.receiver.counts
    moved = 0.0

    def replay(frames: list[tuple[int, bytes]]) -> None:
        nonlocal moved
        for arb_id, data in frames:
            h.send_raw(arb_id, data)
            h.sim.step(0.01)
            moved = max(moved, abs(plant.left.speed_mps), abs(h.sim.truth.v_mps))  # type: ignore[union-attr]

    replay([recorded[-1]] * 30)  # the last frame again and again: REPEATED
    assert counts[E2EStatus.REPEATED] >= 30
    replay([recorded[-9]] * 30)  # an old frame: WRONG_SEQUENCE, then REPEATED
    assert counts[E2EStatus.WRONG_SEQUENCE] >= 1
    h.clear()  # even after a ClearWatchdog, replayed frames do not count as a fresh stream
    replay([recorded[-9]] * 30)
    replay([recorded[-1], recorded[-1], recorded[-5], recorded[-5]] * 10)
    assert moved == 0.0
    assert fw.state is FirmwareState.WATCHDOG
    # a fresh stream after a clear resumes motion
    h.clear()
    h.sim.step(0.01)
    _drive(h, 0.5, 0.5, 0.5)
    assert fw.state is FirmwareState.OK
    assert plant.left.speed_mps > 0.3  # type: ignore[union-attr]


def test_resume_needs_clear_watchdog_then_a_fresh_stream(h: Harness) -> None:
    """Without ClearWatchdog a fresh stream stays stopped; with it, 3 OK frames resume."""
    _drive(h, 0.3, 0.3, 0.3)
    for _ in range(20):
        h.sim.step(0.01)
    fw = h.sim.firmware
    assert fw.state is FirmwareState.WATCHDOG
    h.sender = type(h.sender)(h.sender.wire)  # a restarted controller: counters from 0
    _drive(h, 0.3, 0.3, 0.5)
    assert fw.state is FirmwareState.WATCHDOG
    assert h.sim.plant.left.speed_mps == 0.0  # type: ignore[union-attr]
    h.clear()
    h.sim.step(0.01)
    h.dd(0.3, 0.3)
    h.sim.step(0.01)
    h.dd(0.3, 0.3)
    h.sim.step(0.01)
    assert fw.state is FirmwareState.WATCHDOG  # two fresh frames are not enough
    h.dd(0.3, 0.3)
    h.sim.step(0.01)
    assert fw.state is FirmwareState.OK


def test_stuck_sender_repeating_one_frame_trips_the_watchdog(h: Harness) -> None:
    """A REPEATED frame (same counter) never refreshes the watchdog."""
    arb_id, data = _drive(h, 0.4, 0.4, 0.5)
    for _ in range(11):
        h.send_raw(arb_id, data)
        h.sim.step(0.01)
    assert h.sim.firmware.state is FirmwareState.WATCHDOG


def test_lost_commands_below_the_timeout_do_not_trip(h: Harness) -> None:
    """A 90 ms gap (8 lost frames) is tolerated; the E2E counter jump is WRONG_SEQUENCE only."""
    _drive(h, 0.4, 0.4, 0.5)
    for _ in range(8):
        h.sender.encode("DD_CMD", {"Mode": 1, "LeftSpeed": 0.4, "RightSpeed": 0.4})  # lost
        h.sim.step(0.01)
    h.sim.step(0.009)
    h.dd(0.4, 0.4)
    h.sim.step(0.001)
    _drive(h, 0.4, 0.4, 0.1)
    assert h.sim.firmware.watchdog_trips == 0


def test_estop_latches_and_stops_at_the_estop_decel(h: Harness) -> None:
    """Mode ESTOP -> state ESTOP, ramp at estop_decel; DRIVE frames alone do not restart."""
    _drive(h, 0.8, 0.8, 1.0)
    h.dd(0.0, 0.0, mode=2)
    h.sim.step(0.01)
    fw = h.sim.firmware
    assert fw.state is FirmwareState.ESTOP
    _drive(h, 0.8, 0.8, 0.6)  # ignored
    assert h.sim.plant.left.speed_mps == 0.0  # type: ignore[union-attr]
    flags = [int(r.signals["ErrorFlags"]) for r in h.read()
             if r.name == "VEH_STATUS" and r.signals is not None]
    assert flags[-1] & ErrorFlag.ESTOP_LATCHED
    h.clear()
    h.sim.step(0.01)
    _drive(h, 0.3, 0.3, 0.3)
    assert fw.state is FirmwareState.OK


def test_out_of_limit_command_is_clamped_and_flagged(h: Harness) -> None:
    """5 m/s > max_wheel_speed 1.2 m/s: setpoint 1.2, ErrorFlags CMD_CLAMPED, then cleared."""
    _drive(h, 5.0, -5.0, 0.2)
    fw = h.sim.firmware
    assert fw.setpoint_left_mps == pytest.approx(1.2)
    assert fw.setpoint_right_mps == pytest.approx(-1.2)
    statuses = [r.signals for r in h.read() if r.name == "VEH_STATUS" and r.signals is not None]
    assert int(statuses[-1]["ErrorFlags"]) & ErrorFlag.CMD_CLAMPED
    _drive(h, 0.2, 0.2, 0.3)
    statuses = [r.signals for r in h.read() if r.name == "VEH_STATUS" and r.signals is not None]
    assert not int(statuses[-1]["ErrorFlags"]) & ErrorFlag.CMD_CLAMPED


def test_corrupted_command_is_ignored_and_flagged(h: Harness) -> None:
    """A frame failing the CRC is never used (E2E_ERROR flagged); no motion results."""
    arb_id, data = h.sender.encode("DD_CMD", {"Mode": 1, "LeftSpeed": 0.9, "RightSpeed": 0.9})
    bad = bytes([data[0] ^ 0x01]) + data[1:]
    for _ in range(30):
        h.send_raw(arb_id, bad)
        h.sim.step(0.01)
    assert h.sim.plant.left.speed_mps == 0.0  # type: ignore[union-attr]
    assert h.sim.firmware.receiver.counts[E2EStatus.CRC_ERROR] == 30
    statuses = [r.signals for r in h.read() if r.name == "VEH_STATUS" and r.signals is not None]
    assert int(statuses[-1]["ErrorFlags"]) & ErrorFlag.E2E_ERROR


def test_status_frame_schedule_and_contents(h: Harness) -> None:
    """VEH_STATUS 10 Hz, ODOM and IMU 100 Hz, DOCK_POSE 15 Hz; no STEER_FB on a diff drive."""
    for _ in range(100):
        h.sim.step(0.01)
    names = [r.name for r in h.read() if r.status in (E2EStatus.OK,)]
    assert names.count("VEH_STATUS") == 10
    assert names.count("ODOM") == 100
    assert names.count("IMU") == 100
    assert names.count("DOCK_POSE") == 14  # images at k/15 s, sent 50 ms later
    assert "STEER_FB" not in names


def test_ackermann_speed_loop_throttle_and_watchdog_brake() -> None:
    """Car: speed mode tracks; throttle mode reaches u/k; the watchdog brakes at the limit."""
    s = _quiet(default_scenario("ackermann"))
    h = Harness(s)
    try:
        vp: VehicleParams = s.vehicle
        for _ in range(300):
            h.send("ACK_CMD", {"Mode": 1, "LongType": 0, "Longitudinal": 0.6, "SteerAngle": 0.0})
            h.sim.step(0.01)
        assert h.sim.truth.v_mps == pytest.approx(0.6, rel=0.01)
        for _ in range(800):
            h.send("ACK_CMD", {"Mode": 1, "LongType": 1, "Longitudinal": 30.0,
                               "SteerAngle": 0.2})
            h.sim.step(0.01)
        assert h.sim.plant.speed_cg_mps == pytest.approx(30.0 / vp.drag_n_per_mps, rel=0.005)  # type: ignore[union-attr]
        assert h.sim.truth.steer_rad == pytest.approx(0.2, abs=1e-6)
        assert any(r.name == "STEER_FB" for r in h.read())
        v0 = h.sim.plant.speed_cg_mps  # type: ignore[union-attr]
        t_last = h.sim.t_s - 0.01
        while h.sim.plant.speed_cg_mps > 0.0:  # type: ignore[union-attr]
            h.sim.step(TICK)
        trip = h.sim.firmware.watchdog_trip_us * 1e-6  # type: ignore[operator]
        assert trip - t_last <= 0.1 + TICK + 1e-9
        assert h.sim.t_s - trip == pytest.approx(v0 / vp.decel_limit_mps2, abs=2 * TICK)
        h.sim.step(TICK)  # truth.v_mps is the mean over the last substep
        assert math.isclose(h.sim.truth.v_mps, 0.0, abs_tol=1e-12)
    finally:
        h.close()


def _status_frames(h: Harness) -> list[tuple[float, dict[str, float]]]:
    """(time [s], signals) of every VEH_STATUS frame the vehicle sent so far."""
    arb = h.sim.wire.message("VEH_STATUS").arb_id
    return [(t, h.sim.wire.decode(a, d)[1]) for t, a, d in h.frames if a == arb]


def test_sensor_faults_set_the_sensor_fault_flag() -> None:
    """A frozen IMU (1.0-1.5 s) and an encoder glitch (2.5 s) set SENSOR_FAULT; else clear."""
    h = Harness(with_faults(_quiet(Scenario()), "freeze=imu@1:0.5,encoder_glitch=left@2.5"))
    try:
        _drive(h, 0.3, 0.3, 3.5)
        flagged = [round(t, 2) for t, sig in _status_frames(h)
                   if int(sig["ErrorFlags"]) & ErrorFlag.SENSOR_FAULT]
    finally:
        h.close()
    # status frames every 100 ms report the events since the previous one; at a common grid
    # time the sensors are sampled before the status frame: the frozen IMU samples at
    # 1.00 .. 1.49 s are in the frames at 1.0 .. 1.5 s, the glitch at 2.5 s in the one at 2.5 s
    assert flagged == [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 2.5]
    print(f"\nSENSOR_FAULT in the status frames at {flagged} s")


def test_a_watchdog_trip_cleared_between_status_frames_is_still_reported() -> None:
    """Trip at 1.10 s, cleared and resumed by 1.14 s: the 1.2 s status (state OK) says so."""
    h = Harness(_quiet(Scenario()))
    try:
        _drive(h, 0.3, 0.3, 1.01)  # the last command is consumed at 1.00 s
        for _ in range(10):
            h.sim.step(0.01)  # the tick at 1.10 s trips
        assert h.sim.firmware.state is FirmwareState.WATCHDOG
        h.clear()
        h.sim.step(0.01)
        _drive(h, 0.3, 0.3, 0.08)  # three fresh commands resume, then keep driving
        assert h.sim.firmware.state is FirmwareState.OK
        status = dict((round(t, 2), sig) for t, sig in _status_frames(h))
    finally:
        h.close()
    assert status[1.1]["State"] == FirmwareState.OK  # sampled just before the trip
    assert not int(status[1.1]["ErrorFlags"]) & ErrorFlag.WATCHDOG_TRIPPED
    assert status[1.2]["State"] == FirmwareState.OK
    assert int(status[1.2]["ErrorFlags"]) & ErrorFlag.WATCHDOG_TRIPPED


def _downhill(grade_deg: float) -> Scenario:
    """The quiet default scenario on a floor that falls along the start heading."""
    s = _quiet(Scenario())
    region = SlopeRegion(grade_deg=grade_deg, uphill_deg=s.start.yaw_deg + 180.0)
    return dataclasses.replace(s, floor=FloorParams(slope=(region,)))


@pytest.mark.parametrize("fault", ["estop", "watchdog"])
def test_holding_brake_keeps_a_stopped_vehicle_standing_downhill(fault: str) -> None:
    """ESTOP / WATCHDOG on a 2.3 deg downhill: ramp, brake closes, the vehicle stands; it opens
    only when the firmware accepts commands again (ClearWatchdog + a fresh stream)."""
    h = Harness(_downhill(2.3))
    try:
        fw, sim = h.sim.firmware, h.sim
        _drive(h, 0.3, 0.3, 1.0)
        assert not fw.brake_engaged
        if fault == "estop":
            fw.press_estop()
        for _ in range(60):  # 0.6 s: trip, ramp (0.15 / 0.3 s), brake
            sim.step(0.01)
        assert fw.state is (FirmwareState.ESTOP if fault == "estop" else FirmwareState.WATCHDOG)
        assert fw.brake_engaged and fw.setpoint_left_mps == fw.setpoint_right_mps == 0.0
        x0, y0 = sim.truth.x_m, sim.truth.y_m
        for _ in range(500):
            sim.step(0.01)
            assert sim.truth.v_mps == 0.0
        assert (sim.truth.x_m, sim.truth.y_m) == (x0, y0)
        h.clear()
        sim.step(0.01)
        _drive(h, 0.3, 0.3, 0.02)
        assert fw.brake_engaged  # two fresh frames: still parked
        _drive(h, 0.3, 0.3, 0.5)
        assert fw.state is FirmwareState.OK and not fw.brake_engaged
        assert sim.truth.v_mps > 0.2
    finally:
        h.close()
