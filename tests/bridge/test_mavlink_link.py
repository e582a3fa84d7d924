"""bridge.mavlink_link: lifecycle (heartbeat, GUIDED confirmed from the HEARTBEAT, arming,
vehicle lost / back, refusals), twist encoding, decoding, tlog; lockstep on a fake rover."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from bridge.byte_pipe import BytePipe
from bridge.links import open_link
from bridge.mavlink_session import SessionConfig, State
from controller.clock import SimClock
from controller.types import ControllerHeartbeat, DriveMode, Phase, TwistCommand
from tests.bridge.mavlink_fake_rover import FakeRover

PERIOD_S = 0.02


def _pair(session: SessionConfig | None = None, **rover_kw):
    pipe = BytePipe()
    clock = SimClock()
    rover = FakeRover(pipe.a, **rover_kw)
    link = open_link("mavlink:pipe", clock_now=clock.now, pipe=pipe.b,
                     session=session or SessionConfig(heartbeat_timeout_s=5.0))
    return clock, rover, link


DRIVE = TwistCommand(DriveMode.DRIVE, 0.3, 0.1)


def _run(clock, rover, link, seconds: float, cmd=DRIVE):
    """Lockstep: the rover steps, the link reads, the controller's command goes out."""
    sent = []
    for _ in range(round(seconds / PERIOD_S)):
        clock.advance(PERIOD_S)
        rover.step(clock.now())
        meas = link.read(clock.now())
        sent.append((clock.now(), link.write(cmd), meas))
    return sent


def test_connects_guided_confirmed_armed_then_commands() -> None:
    clock, rover, link = _pair()
    out = _run(clock, rover, link, 3.0)
    assert link.session.state is State.ACTIVE
    assert rover.mode == 15 and rover.armed
    assert rover.targets > 0 and rover.v == pytest.approx(0.3)
    assert any(ok for _, ok, _ in out)
    meas = out[-1][2]
    assert meas.health.up and meas.imu and meas.local_pose and meas.body_velocity
    assert meas.body_velocity[-1].v_mps == pytest.approx(0.3, abs=1e-6)
    # dock frame yaw rate CCW + -> the rover (NED, CW +) turns with -omega
    assert rover.yaw_rate == pytest.approx(-0.1)
    assert meas.imu[-1].yaw_rate_radps == pytest.approx(0.1)
    assert meas.status and meas.status[-1].battery_v == pytest.approx(12.6)
    assert link.write(ControllerHeartbeat(Phase.NAVIGATE)) is True
    assert any("GUIDED confirmed" in e for e in link.events)


def test_heartbeat_lost_stops_commanding_and_resumes() -> None:
    clock, rover, link = _pair()
    _run(clock, rover, link, 3.0)
    assert link.session.active
    rover.heartbeat_on = False
    t_stop = clock.now()
    out = _run(clock, rover, link, 5.0)
    first_refused = next(t for t, ok, _ in out if not ok)
    assert first_refused - t_stop <= 3.5
    assert not out[-1][2].health.up
    assert "vehicle lost" in out[-1][2].health.detail
    assert any("vehicle lost" in e for e in link.events)
    rover.heartbeat_on = True
    rover._next_hb = clock.now()
    out = _run(clock, rover, link, 1.0)
    assert out[-1][1] and link.session.active
    assert any("resuming" in e for e in link.events)


def test_pilot_mode_change_stops_commanding_never_fights() -> None:
    clock, rover, link = _pair()
    _run(clock, rover, link, 3.0)
    rover.mode = 0  # the pilot switched to MANUAL
    out = _run(clock, rover, link, 2.0)
    assert not out[-1][1] and link.session.state is State.NOT_GUIDED
    assert rover.mode == 0  # not switched back
    assert "left GUIDED: now MANUAL" in out[-1][2].health.detail


@pytest.mark.parametrize("what,kw,text", [
    ("mode", {"refuse_mode": mav.MAV_RESULT_DENIED}, "refused GUIDED: MAV_RESULT_DENIED"),
    ("arm", {"refuse_arm": mav.MAV_RESULT_FAILED}, "refused arming: MAV_RESULT_FAILED"),
])
def test_refusals_name_the_mav_result(what, kw, text) -> None:
    clock, rover, link = _pair(**kw)
    _run(clock, rover, link, 3.0)
    assert link.session.state is State.FAILED and link.session.failure_kind == "refused"
    assert text in link.failure
    assert rover.targets == 0


def test_no_heartbeat_times_out_with_a_clear_reason() -> None:
    clock, rover, link = _pair()
    rover.heartbeat_on = False
    _run(clock, rover, link, 6.0)
    assert link.session.failure_kind == "connect"
    assert "no HEARTBEAT from a vehicle within 5 s" in link.failure


def test_shutdown_holds_and_disarms() -> None:
    clock, rover, link = _pair()
    _run(clock, rover, link, 3.0)
    link.shutdown()
    for _ in range(100):
        if link.shutdown_done:
            break
        _run(clock, rover, link, PERIOD_S)
    assert link.shutdown_done and rover.mode == 4 and not rover.armed
    link.close()


def test_zero_twist_when_not_driving_and_nan_guard() -> None:
    clock, rover, link = _pair()
    _run(clock, rover, link, 3.0)
    _run(clock, rover, link, 0.1, TwistCommand(DriveMode.IDLE, 0.5, 0.2))
    assert rover.v == 0.0 and rover.yaw_rate == 0.0
    _run(clock, rover, link, 0.1, TwistCommand(DriveMode.DRIVE, math.nan, 0.2))
    assert rover.v == 0.0


def test_wrong_command_type_is_a_caller_bug() -> None:
    _, _, link = _pair()
    from controller.types import DiffDriveCommand

    with pytest.raises(ValueError, match="TwistCommand"):
        link.write(DiffDriveCommand(DriveMode.DRIVE, 0.1, 0.1))


def test_quiet_streams_are_requested_again() -> None:
    # only the streams the fake rover has (it sends no BATTERY_STATUS / WHEEL_DISTANCE)
    clock, rover, link = _pair(SessionConfig(
        heartbeat_timeout_s=5.0, wheel_distance_hz=0.0,
        streams_hz=(("ATTITUDE", 25.0), ("LOCAL_POSITION_NED", 25.0), ("SYS_STATUS", 5.0))))
    _run(clock, rover, link, 3.0)
    assert not any("streams quiet" in e for e in link.events)
    rover.streaming = False  # e.g. the autopilot rebooted its telemetry port
    out = _run(clock, rover, link, 4.0)
    assert any("streams quiet" in e and "ATTITUDE" in e for e in link.events)
    assert rover.streaming and any(meas.imu for _, _, meas in out[-10:])


def test_signed_link_talks_to_a_signed_rover() -> None:
    from bridge.mavlink_signing import Signer, key_from_passphrase

    key = key_from_passphrase("k")
    pipe = BytePipe()
    clock = SimClock()
    rover = FakeRover(pipe.a, signer=Signer(key))
    link = open_link("mavlink:pipe", clock_now=clock.now, pipe=pipe.b, signer=Signer(key))
    _run(clock, rover, link, 3.0)
    assert link.session.active and rover.targets > 0
    assert rover.framer.counts["unsigned"] == 0 and link.framer.counts["unsigned"] == 0


def test_landing_target_of_another_fiducial_is_ignored() -> None:
    pipe = BytePipe()
    clock = SimClock()
    rover = FakeRover(pipe.a)
    link = open_link("mavlink:pipe", clock_now=clock.now, pipe=pipe.b, fiducial_id=7)
    _run(clock, rover, link, 3.0)
    camera = mav.MAVLink(None, srcSystem=1, srcComponent=100)
    for num in (3, 7):
        pipe.a.write(mav.MAVLink_landing_target_message(
            0, num, mav.MAV_FRAME_BODY_FRD, 0, 0, 1.0, 0, 0, 1.0, 0.0, 0.0, [1, 0, 0, 0], 2,
            1).pack(camera))
    meas = link.read()
    assert len(meas.dock_pose) == 1 and meas.dock_pose[0].pose_dock.x_m == pytest.approx(-1.0)
    assert link.counts["other_target"] == 1
