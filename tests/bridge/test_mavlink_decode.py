"""bridge.mavlink_decode: messages -> samples (signs, frames, latency, plausibility)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from bridge.mavlink_decode import MavlinkDecoder
from controller.types import Pose2D
from firmware_sim.mavlink_messages import landing_target


def _decoded(msg):
    """A message as the link gets it: packed and decoded by pymavlink (float32 fields)."""
    m = mav.MAVLink(None, 1, 1)
    return m.decode(bytearray(msg.pack(m)))


def test_landing_target_from_the_emulator_round_trips() -> None:
    dec = MavlinkDecoder(Pose2D(0.5, 0.0, 0.0))
    dec.attitude(_decoded(mav.MAVLink_attitude_message(10_000, 0, 0, 0, 0, 0, 0)), 10.0)
    lt = _decoded(landing_target(9_950_000, -0.7, 0.05, 0.1, 0.5))  # captured 50 ms earlier
    s = dec.landing_target(lt, 10.0)
    assert s.valid and s.quality == 7
    assert s.pose_dock.x_m == pytest.approx(-0.7, abs=1e-6)
    assert s.pose_dock.y_m == pytest.approx(0.05, abs=1e-6)
    assert s.pose_dock.yaw_rad == pytest.approx(0.1, abs=1e-6)
    assert s.latency_s == pytest.approx(0.05, abs=1e-6)


def test_signs_of_yaw_rate_and_body_velocity() -> None:
    dec = MavlinkDecoder()
    # heading east (yaw_ned +90 deg), turning clockwise (FRD yawspeed +0.2)
    imu = dec.attitude(_decoded(mav.MAVLink_attitude_message(0, 0, 0, math.pi / 2, 0, 0,
                                                             0.2)), 0.0)
    assert imu.yaw_rate_radps == pytest.approx(-0.2)  # dock frame: CCW +
    pose, vel = dec.local_position(_decoded(mav.MAVLink_local_position_ned_message(
        0, 1.0, 2.0, 0.0, 0.0, -0.5, 0.0)), 0.01)  # moving west = backwards
    assert vel.v_mps == pytest.approx(-0.5, abs=1e-6) and abs(vel.vy_left_mps) < 1e-6
    assert (pose.north_m, pose.east_m) == (1.0, 2.0)


def test_implausible_and_wrong_frame_are_dropped() -> None:
    dec = MavlinkDecoder()
    assert dec.attitude(_decoded(mav.MAVLink_attitude_message(0, 0, 0, math.nan, 0, 0, 0)),
                        0.0) is None
    assert dec.attitude(_decoded(mav.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 1e6)),
                        0.0) is None
    lt = mav.MAVLink_landing_target_message(0, 0, mav.MAV_FRAME_LOCAL_NED, 0, 0, 1, 0, 0, 1.0,
                                            0.0, 0.0, [1, 0, 0, 0], 2, 1)
    assert dec.landing_target(_decoded(lt), 0.0) is None
    assert dec.implausible == 3
    lt = mav.MAVLink_landing_target_message(0, 0, mav.MAV_FRAME_BODY_FRD, 0, 0, 1, 0, 0, 1.0,
                                            0.0, 0.0, [1, 0, 0, 0], 2, 0)
    assert dec.landing_target(_decoded(lt), 0.0).valid is False


def test_wheel_distance_needs_two_wheels() -> None:
    dec = MavlinkDecoder()
    d = [0.0] * 16
    d[0], d[1] = 1.25, 1.5
    s = dec.wheel_distance(_decoded(mav.MAVLink_wheel_distance_message(2_000_000, 2, d)), 2.0)
    assert (s.left_m, s.right_m, s.t_vehicle_s) == (1.25, 1.5, 2.0)
    assert dec.wheel_distance(_decoded(mav.MAVLink_wheel_distance_message(0, 1, d)), 2.0) is None
