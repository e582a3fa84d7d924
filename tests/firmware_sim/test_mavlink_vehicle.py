"""MavlinkVehicle in lockstep: heartbeat, modes and arming, guided targets, timeout, determinism."""

from __future__ import annotations

import dataclasses
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_sim.autopilot import RoverMode
from firmware_sim.mavlink_vehicle import MavlinkVehicle
from firmware_sim.scenario import FloorParams, Scenario, SlopeRegion, default_scenario
from tests.firmware_sim.mavlink_client import MASK_VEL_YAWRATE, Client, of_type

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


def autopilot_heartbeats(log):
    """HEARTBEATs of component 1 (the camera component sends its own)."""
    return [(t, m) for t, m in of_type(log, "HEARTBEAT") if m.get_srcComponent() == 1]


def test_heartbeat_content_and_rate() -> None:
    c = Client()
    hb = autopilot_heartbeats(c.run(10.0))
    times = [t for t, _ in hb]
    assert len(hb) == 11  # at boot (first tick) and every second after
    gaps = [b - a for a, b in zip(times[1:], times[2:], strict=False)]
    assert all(abs(g - 1.0) < 1e-9 for g in gaps)
    m = hb[-1][1]
    assert m.type == mavlink.MAV_TYPE_GROUND_ROVER
    assert m.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert m.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert m.custom_mode == RoverMode.HOLD == 4
    assert m.get_srcSystem() == 1
    cam = [m for _, m in of_type(c.log, "HEARTBEAT") if m.get_srcComponent() == 100]
    assert cam and cam[0].type == mavlink.MAV_TYPE_CAMERA
    assert cam[0].autopilot == mavlink.MAV_AUTOPILOT_INVALID


def test_mode_and_arm_refused_before_position_then_accepted() -> None:
    c = Client()
    c.run(0.1)
    assert c.set_mode(15) == mavlink.MAV_RESULT_FAILED
    assert c.arm() == mavlink.MAV_RESULT_FAILED
    assert any(b"PreArm" in m.text.encode() if isinstance(m.text, str) else b"PreArm" in m.text
               for _, m in of_type(c.log, "STATUSTEXT"))
    assert c.set_mode(0) == ACCEPTED  # MANUAL needs no position
    assert c.set_mode(99) == mavlink.MAV_RESULT_UNSUPPORTED
    c.run(1.0)
    assert c.set_mode(15) == ACCEPTED
    assert c.arm() == ACCEPTED
    hb = autopilot_heartbeats(c.run(1.1))[-1][1]
    assert hb.custom_mode == 15
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert c.arm(False) == ACCEPTED
    assert not c.vehicle.autopilot.armed


def test_set_mode_message_is_acknowledged() -> None:
    c = Client()
    c.run(1.1)
    c.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
    assert c.ack(mavlink.MAV_CMD_DO_SET_MODE) == ACCEPTED
    assert c.vehicle.autopilot.mode is RoverMode.GUIDED


def test_mask_1479_drives_forward_backward_and_turns() -> None:
    c = Client()
    c.guided_armed()
    x0, y0, yaw0 = c.vehicle.truth.pose_dock
    c.drive(0.3, 0.0, 2.0)
    t = c.vehicle.truth
    assert t.v_mps == pytest.approx(0.3, abs=0.02)
    travelled = math.hypot(t.x_m - x0, t.y_m - y0)
    assert 0.45 < travelled < 0.65
    c.drive(-0.2, 0.0, 1.5)
    assert c.vehicle.truth.v_mps == pytest.approx(-0.2, abs=0.02)
    c.drive(0.0, -0.4, 1.0)  # FRD yaw rate -0.4 = counter-clockwise 0.4 rad/s
    assert c.vehicle.truth.omega_radps == pytest.approx(0.4, abs=0.03)


@pytest.mark.parametrize("mask", [0b10111000111 & ~0b111000000,  # acceleration not ignored
                                  MASK_VEL_YAWRATE & ~0b111000000 | 0b011000000,
                                  MASK_VEL_YAWRATE | (1 << 11)])  # yaw rate ignored
def test_wrong_mask_is_ignored(mask: int) -> None:
    c = Client()
    c.guided_armed()
    c.drive(0.3, 0.0, 1.0, mask=mask)
    assert c.vehicle.truth.v_mps == 0.0
    assert c.vehicle.stats()["masks_ignored"] == 20


def test_targets_outside_guided_are_ignored() -> None:
    c = Client()
    c.run(1.1)
    assert c.arm() == ACCEPTED  # armed in HOLD
    c.drive(0.3, 0.0, 0.5)
    assert c.vehicle.truth.v_mps == 0.0
    assert c.vehicle.autopilot.targets_ignored == 10


def test_attitude_target_thrust_times_cruise_speed() -> None:
    c = Client()
    c.guided_armed()
    mask = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE | 0b11  # roll/pitch rate ignored
    for _ in range(40):
        c.mav.set_attitude_target_send(0, 1, 1, mask, [1, 0, 0, 0], 0, 0, 0.0, 0.25)
        c.run(0.05)
    cruise = c.vehicle.scenario.autopilot.cruise_speed_mps
    assert c.vehicle.truth.v_mps == pytest.approx(0.25 * cruise, abs=0.02)


def test_guided_timeout_stops_within_3_1_s_of_the_last_target() -> None:
    c = Client()
    c.guided_armed()
    c.drive(0.1, 0.0, 2.0)
    last_us = c.vehicle.autopilot.target_us  # when the last target was taken [us]
    stop_us = stand_us = None
    while c.vehicle.t_s < last_us * 1e-6 + 4.0:
        c.run(0.01)
        ap = c.vehicle.autopilot
        if stop_us is None and ap.timeout_us_at is not None:
            stop_us = ap.timeout_us_at
        if stand_us is None and stop_us is not None and abs(c.vehicle.truth.v_mps) < 1e-3:
            stand_us = round(c.vehicle.t_s * 1e6)
    assert stop_us is not None and stand_us is not None
    print(f"guided timeout: stop commanded {(stop_us - last_us) * 1e-6:.3f} s, standstill "
          f"{(stand_us - last_us) * 1e-6:.3f} s after the last target (from 0.1 m/s)")
    assert 3_000_000 <= stop_us - last_us <= 3_100_000
    assert stand_us - last_us <= 3_200_000  # 0.1 m/s braked at 2 m/s^2 + motor lag
    assert c.vehicle.truth.state.name == "WATCHDOG"
    c.drive(0.1, 0.0, 0.5)  # a fresh target resumes
    assert c.vehicle.truth.v_mps > 0.05
    assert c.vehicle.truth.state.name == "OK"


def test_commands_for_another_system_are_ignored() -> None:
    c = Client()
    c.run(1.1)
    c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, target=(2, 1))
    c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, target=(1, 50))
    c.run(0.1)
    assert not c.vehicle.autopilot.armed
    assert c.vehicle.stats()["wrong_target"] == 2


def test_same_seed_same_bytes_and_truth() -> None:
    def run(seed: int) -> tuple[bytes, tuple]:
        c = Client(seed=seed)
        c.mav.request_data_stream_send(1, 1, 0, 10, 1)
        c.guided_armed()
        c.drive(0.2, 0.1, 3.0)
        return b"".join(c.sent_bytes), c.vehicle.truth

    a, b, other = run(5), run(5), run(6)
    assert a == b
    assert a != other


def test_ackermann_is_refused_with_a_clear_error() -> None:
    from bridge.byte_pipe import BytePipe

    with pytest.raises(ValueError, match="vehicle.type = 'ackermann'"):
        MavlinkVehicle(default_scenario("ackermann"), 0, BytePipe().a)


def test_step_refuses_bad_dt() -> None:
    c = Client()
    with pytest.raises(ValueError, match="dt_s"):
        c.vehicle.step(0.0)


def test_docked_start_charges_and_reports_it() -> None:
    s = dataclasses.replace(Scenario(), start=dataclasses.replace(Scenario().start, x_m=0.0,
                                                                  y_m=0.0, yaw_deg=0.0))
    c = Client(s)
    c.mav.request_data_stream_send(1, 1, 12, 5, 1)  # EXTRA3: BATTERY_STATUS
    log = c.run(2.0)
    states = [m.charge_state for _, m in of_type(log, "BATTERY_STATUS")]
    assert states[0] == mavlink.MAV_BATTERY_CHARGE_STATE_OK  # charge_delay_s 0.5 s first
    assert states[-1] == mavlink.MAV_BATTERY_CHARGE_STATE_CHARGING
    assert c.vehicle.truth.charging


def _downhill(grade_deg: float) -> Scenario:
    """The default scenario on a floor that falls along the start heading."""
    s = Scenario()
    region = SlopeRegion(grade_deg=grade_deg, uphill_deg=s.start.yaw_deg + 180.0)
    return dataclasses.replace(s, floor=FloorParams(slope=(region,)))


@pytest.mark.parametrize("stop", ["timeout", "hold", "disarm"])
def test_autopilot_parks_on_its_holding_brake_downhill(stop: str) -> None:
    """Guided-timeout stop, HOLD and disarming on a 2.3 deg downhill: the brake closes once the
    references are at zero and the rover stands (no creep); a new GUIDED target releases it."""
    c = Client(_downhill(2.3))
    c.guided_armed()
    ap = c.vehicle.autopilot
    assert ap.brake_engaged  # armed, no target yet: parked
    c.drive(0.5, 0.0, 2.0)
    assert not ap.brake_engaged and c.vehicle.truth.v_mps > 0.4
    if stop == "hold":
        assert c.set_mode(RoverMode.HOLD) == ACCEPTED
    elif stop == "disarm":
        assert c.arm(False) == ACCEPTED
    c.run(3.6 if stop == "timeout" else 0.5)
    assert ap.brake_engaged and ap.setpoint_left_mps == ap.setpoint_right_mps == 0.0
    x0 = c.vehicle.truth.x_m
    for _ in range(200):
        c.run(0.01)
        assert c.vehicle.truth.v_mps == 0.0
    assert c.vehicle.truth.x_m == x0
    if stop == "hold":
        assert c.set_mode(RoverMode.GUIDED) == ACCEPTED
    elif stop == "disarm":
        assert c.arm() == ACCEPTED
    c.drive(0.3, 0.0, 1.0)
    assert not ap.brake_engaged and c.vehicle.truth.v_mps > 0.2
