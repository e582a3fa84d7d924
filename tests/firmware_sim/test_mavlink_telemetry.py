"""MavlinkVehicle telemetry: intervals, the 25 Hz cap, stream groups, frames of the contents."""

from __future__ import annotations

import dataclasses
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_sim.ahrs import dock_pose_to_ned
from firmware_sim.plant import wrap_angle
from firmware_sim.scenario import Scenario
from tests.firmware_sim.mavlink_client import Client, of_type

SET_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
ATTITUDE, LOCAL_POS, WHEEL = 30, 32, 9000


def rate_hz(log, kind: str) -> float:
    """Messages per second of one type over the log's span after the first."""
    times = [t for t, _ in of_type(log, kind)]
    return (len(times) - 1) / (times[-1] - times[0])


def test_nothing_but_heartbeats_until_asked() -> None:
    c = Client()
    kinds = {m.get_type() for _, m in c.run(3.0)}
    assert kinds == {"HEARTBEAT"}


def test_set_message_interval_honoured_and_25_hz_cap() -> None:
    c = Client()
    c.command(SET_INTERVAL, ATTITUDE, 40_000)  # 25 Hz: accepted
    assert c.ack(SET_INTERVAL) == mavlink.MAV_RESULT_ACCEPTED
    c.command(SET_INTERVAL, LOCAL_POS, 100_000)  # 10 Hz
    assert c.ack(SET_INTERVAL) == mavlink.MAV_RESULT_ACCEPTED
    c.command(SET_INTERVAL, LOCAL_POS, 20_000)  # 50 Hz: denied, the 10 Hz stays
    assert c.ack(SET_INTERVAL) == mavlink.MAV_RESULT_DENIED
    c.command(SET_INTERVAL, ATTITUDE, 10_000)  # 100 Hz: denied
    assert c.ack(SET_INTERVAL) == mavlink.MAV_RESULT_DENIED
    log = c.run(4.0)
    assert rate_hz(log, "ATTITUDE") == pytest.approx(25.0, rel=1e-6)
    assert rate_hz(log, "LOCAL_POSITION_NED") == pytest.approx(10.0, rel=1e-6)
    c.command(SET_INTERVAL, ATTITUDE, -1)  # off
    assert c.ack(SET_INTERVAL) == mavlink.MAV_RESULT_ACCEPTED
    assert not of_type(c.run(1.0), "ATTITUDE")


def test_wheel_distance_only_via_a_stream_group() -> None:
    c = Client()
    c.command(SET_INTERVAL, WHEEL, 100_000)
    assert c.ack(SET_INTERVAL) == mavlink.MAV_RESULT_UNSUPPORTED
    assert not of_type(c.run(1.0), "WHEEL_DISTANCE")
    c.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA3, 5, 1)
    log = c.run(2.0)
    assert rate_hz(log, "WHEEL_DISTANCE") == pytest.approx(5.0, rel=1e-6)
    m = of_type(log, "WHEEL_DISTANCE")[-1][1]
    assert m.count == 2


def test_a_later_group_request_resets_the_per_message_interval() -> None:
    c = Client()
    c.command(SET_INTERVAL, ATTITUDE, 40_000)
    assert c.ack(SET_INTERVAL) == mavlink.MAV_RESULT_ACCEPTED
    c.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 4, 1)
    log = c.run(3.0)
    assert rate_hz([p for p in log if p[0] > 0.5], "ATTITUDE") == pytest.approx(4.0, rel=1e-6)
    c.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 50, 1)  # capped at 25
    log = c.run(2.0)
    assert rate_hz([p for p in log if p[0] > c.vehicle.t_s - 1.5], "ATTITUDE") == \
        pytest.approx(25.0, rel=1e-6)
    c.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 0, 0)  # stop all
    c.run(0.1)
    assert {m.get_type() for _, m in c.run(2.0)} == {"HEARTBEAT"}


def test_attitude_and_local_position_in_ned_against_truth() -> None:
    c = Client()
    c.mav.request_data_stream_send(1, 1, 0, 10, 1)
    c.guided_armed()
    c.drive(0.3, 0.2, 3.0)  # FRD yaw rate +0.2: turning clockwise (right)
    truth = c.vehicle.truth
    att = of_type(c.log, "ATTITUDE")[-1][1]
    pos = of_type(c.log, "LOCAL_POSITION_NED")[-1][1]
    imu = of_type(c.log, "SCALED_IMU")[-1][1]
    ap = c.vehicle.scenario.autopilot
    north, east, yaw_ned = dock_pose_to_ned(ap, truth.x_m, truth.y_m, truth.yaw_rad)
    assert abs(wrap_angle(att.yaw - yaw_ned)) < math.radians(2.0)
    assert truth.omega_radps < -0.15  # clockwise seen from above = negative in the dock frame
    assert att.yawspeed == pytest.approx(-truth.omega_radps, abs=0.02)  # FRD
    assert imu.zgyro * 1e-3 == pytest.approx(-truth.omega_radps, abs=0.02)
    assert math.hypot(pos.x - north, pos.y - east) < 0.15  # drift + noise, 0.1 s old
    speed = math.hypot(pos.vx, pos.vy)
    assert speed == pytest.approx(0.3, abs=0.05)
    assert math.atan2(pos.vy, pos.vx) == pytest.approx(att.yaw, abs=0.1)  # moving forward


def test_dock_pose_to_ned_places_the_dock_and_its_heading() -> None:
    c = Client()
    ap = c.vehicle.scenario.autopilot
    n, e, yaw = dock_pose_to_ned(ap, 0.0, 0.0, 0.0)
    assert (n, e) == pytest.approx((ap.dock_north_m, ap.dock_east_m))
    assert yaw == pytest.approx(math.radians(ap.dock_yaw_deg))
    n1, e1, _ = dock_pose_to_ned(ap, -1.0, 0.0, 0.0)  # 1 m in front of the dock, facing it
    psi = math.radians(ap.dock_yaw_deg)
    assert (n - n1, e - e1) == pytest.approx((math.cos(psi), math.sin(psi)))


def test_no_local_position_before_the_estimate() -> None:
    c = Client()
    c.command(SET_INTERVAL, LOCAL_POS, 100_000)
    log = c.run(2.0)
    first = of_type(log, "LOCAL_POSITION_NED")[0][0]
    assert first >= c.vehicle.scenario.autopilot.position_ready_s


def _fiducial_in_body(x: float, y: float, yaw: float, fx: float) -> tuple[float, float, float]:
    """(forward, right, yaw FRD) of the fiducial seen from pose (x, y, yaw) in the dock frame."""
    dx, dy = fx - x, -y
    c, s = math.cos(yaw), math.sin(yaw)
    return c * dx + s * dy, -(-s * dx + c * dy), yaw


@pytest.mark.parametrize("camera_link", [False, True])
def test_landing_target_matches_truth_at_capture_time(camera_link: bool) -> None:
    base = Scenario()
    s = dataclasses.replace(base, start=dataclasses.replace(base.start, x_m=-1.5, y_m=0.2,
                                                            yaw_deg=5.0))
    c = Client(s, camera_link=camera_link)
    c.guided_armed()
    poses: dict[int, tuple[float, float, float]] = {}
    for _ in range(60):
        c.twist(0.2, 0.05)
        for _ in range(5):
            c.run(0.01)
            poses[round(c.vehicle.t_s * 1e6)] = c.vehicle.truth.pose_dock
    targets = [m for _, m in of_type(c.cam_log if camera_link else c.log, "LANDING_TARGET")]
    if camera_link:  # on its own link only, with the camera's heartbeat
        assert not of_type(c.log, "LANDING_TARGET")
        assert of_type(c.cam_log, "HEARTBEAT")
    assert {m.get_srcComponent() for m in targets} == {mavlink.MAV_COMP_ID_CAMERA}
    targets = [m for m in targets if m.time_usec >= min(poses)]  # while driving
    assert len(targets) > 30  # 15 Hz for 3 s, minus dropouts
    fx = s.dock.fiducial_x_m
    errs = []
    for m in targets:
        assert m.frame == mavlink.MAV_FRAME_BODY_FRD and m.position_valid == 1
        x, y, yaw = poses[m.time_usec]  # capture time = a grid time we recorded
        fwd, right, yaw_frd = _fiducial_in_body(x, y, yaw, fx)
        q_yaw = math.atan2(2 * m.q[0] * m.q[3], 1 - 2 * m.q[3] ** 2)
        errs.append((abs(m.x - fwd), abs(m.y - right), abs(wrap_angle(q_yaw - yaw_frd))))
        assert m.distance == pytest.approx(math.hypot(m.x, m.y), rel=1e-5)
    errs.sort(key=lambda e: e[0] + e[1])
    good = errs[: int(0.9 * len(errs))]  # outliers (1 %) excluded
    assert max(e[0] for e in good) < 0.02 and max(e[1] for e in good) < 0.02
    assert max(e[2] for e in good) < math.radians(1.5)
