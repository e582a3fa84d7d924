"""bridge.mavlink_session / mavlink_streams: the retries of the start-up, driven directly
(no transport): a lost COMMAND_LONG is re-sent with confirmation + 1 until its COMMAND_ACK, a
lost stream request is made again, an overdue HEARTBEAT is asked for."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav

from bridge.mavlink_session import GUIDED, Session, SessionConfig, State
from bridge.mavlink_streams import StreamKeeper

NO_STREAMS = SessionConfig(streams_hz=(), wheel_distance_hz=0.0)


def _heartbeat(mode: int = 4, armed: bool = False):
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed
                                                     else 0)
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GROUND_ROVER,
                                         mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode,
                                         mav.MAV_STATE_ACTIVE, 3)


def _ack(command: int, result: int = mav.MAV_RESULT_ACCEPTED):
    return mav.MAVLink_command_ack_message(command, result, 0, 0, 0, 0)


def _commands(sent, command: int):
    return [m for m in sent if m.get_type() == "COMMAND_LONG" and m.command == command]


def _session(cfg: SessionConfig = NO_STREAMS):
    sent: list = []
    s = Session(sent.append, cfg)
    s.on_heartbeat(_heartbeat(), 1, 1, 0.0)
    return s, sent


def _to_set_guided(s: Session) -> None:
    s.on_message("LOCAL_POSITION_NED", 0.0)
    s.tick(0.0)
    assert s.state is State.SET_GUIDED


def test_lost_command_is_resent_with_confirmation_plus_one_until_acked() -> None:
    s, sent = _session()
    _to_set_guided(s)
    for k in range(4):  # every send lost: re-sent each ack_timeout_s, confirmation + 1
        t = 0.01 + k * s.cfg.ack_timeout_s
        s.on_heartbeat(_heartbeat(), 1, 1, t)
        s.tick(t)
    modes = _commands(sent, mav.MAV_CMD_DO_SET_MODE)
    assert [m.confirmation for m in modes] == [0, 1, 2, 3]
    assert all(m.param2 == GUIDED for m in modes)
    s.on_ack(_ack(mav.MAV_CMD_DO_SET_MODE), 1.6)  # the fourth got through
    for t in (1.7, 2.2, 2.7):
        s.on_heartbeat(_heartbeat(GUIDED), 1, 1, t)
        s.tick(t)
    assert len(_commands(sent, mav.MAV_CMD_DO_SET_MODE)) == 4  # no send after the ACK
    assert s.state is State.ARMING
    arms = _commands(sent, mav.MAV_CMD_COMPONENT_ARM_DISARM)
    assert arms and arms[0].confirmation == 0 and arms[0].param1 == 1


def test_a_command_never_acked_fails_the_start_up_after_ack_attempts() -> None:
    s, sent = _session()
    _to_set_guided(s)
    t = 0.0
    while s.state is State.SET_GUIDED and t < 30.0:
        t += 0.05
        s.on_heartbeat(_heartbeat(), 1, 1, t)
        s.tick(t)
    modes = _commands(sent, mav.MAV_CMD_DO_SET_MODE)
    assert len(modes) == s.cfg.ack_attempts
    assert [m.confirmation for m in modes] == list(range(s.cfg.ack_attempts))
    assert s.state is State.FAILED and s.failure_kind == "refused"
    assert s.failure == f"no COMMAND_ACK for GUIDED after {s.cfg.ack_attempts} attempts"


def test_a_refusal_names_the_mav_result_and_is_not_retried() -> None:
    s, sent = _session()
    _to_set_guided(s)
    s.tick(0.05)
    s.on_ack(_ack(mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_DENIED), 0.1)
    for t in (0.6, 1.1, 1.6):
        s.tick(t)
    assert len(_commands(sent, mav.MAV_CMD_DO_SET_MODE)) == 1
    assert s.state is State.FAILED and s.failure == "vehicle refused GUIDED: MAV_RESULT_DENIED"


def test_a_lost_stream_request_is_made_again_until_the_stream_arrives() -> None:
    s, sent = _session(SessionConfig(streams_hz=(("ATTITUDE", 25.0),), wheel_distance_hz=0.0))
    t = 0.0
    while t < 3.0:  # no ATTITUDE ever arrives: the request (or its answer) was lost
        t = round(t + 0.02, 2)
        s.on_heartbeat(_heartbeat(), 1, 1, t)
        s.tick(t)
    requests = _commands(sent, mav.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert len(requests) >= 3  # the first one and at least two more (each re-sent until ACK)
    assert all(m.param1 == mav.MAVLINK_MSG_ID_ATTITUDE and m.param2 == 40000
               for m in requests)
    assert any("streams quiet (ATTITUDE)" in e for e in s.events)
    s.on_ack(_ack(mav.MAV_CMD_SET_MESSAGE_INTERVAL), t)
    n = len(_commands(sent, mav.MAV_CMD_SET_MESSAGE_INTERVAL))
    while t < 8.0:  # the stream flows: no more requests
        t = round(t + 0.04, 2)
        s.on_message("ATTITUDE", t)
        s.on_heartbeat(_heartbeat(), 1, 1, t)
        s.tick(t)
    assert len(_commands(sent, mav.MAV_CMD_SET_MESSAGE_INTERVAL)) == n


def test_a_stream_that_stops_later_in_the_run_is_requested_again() -> None:
    s, sent = _session(SessionConfig(streams_hz=(("SYS_STATUS", 5.0),), wheel_distance_hz=0.0))
    t = 0.0
    while t < 4.0:
        t = round(t + 0.2, 2)
        s.on_message("SYS_STATUS", t)
        s.on_heartbeat(_heartbeat(), 1, 1, t)
        s.tick(t)
        s.on_ack(_ack(mav.MAV_CMD_SET_MESSAGE_INTERVAL), t)
    n = len(_commands(sent, mav.MAV_CMD_SET_MESSAGE_INTERVAL))
    assert n == 1
    while t < 5.6:  # the stream stops: asked again 1 s (5 periods) after its last message
        t = round(t + 0.2, 2)
        s.on_heartbeat(_heartbeat(), 1, 1, t)
        s.tick(t)
        s.on_ack(_ack(mav.MAV_CMD_SET_MESSAGE_INTERVAL), t)
    again = _commands(sent, mav.MAV_CMD_SET_MESSAGE_INTERVAL)[n:]
    assert len(again) == 1 and again[0].param1 == mav.MAVLINK_MSG_ID_SYS_STATUS
    assert any("streams quiet (SYS_STATUS)" in e for e in s.events)


def test_a_group_request_is_resent_and_re_asks_the_members_it_resets() -> None:
    s, sent = _session(SessionConfig(streams_hz=(("BATTERY_STATUS", 2.0),),
                                     wheel_distance_hz=25.0))
    groups = [m for m in sent if m.get_type() == "REQUEST_DATA_STREAM"]
    assert [(g.req_stream_id, g.req_message_rate) for g in groups] == [
        (mav.MAV_DATA_STREAM_EXTRA3, 25)]
    t = 0.0
    while t < 1.5:  # BATTERY_STATUS flows, WHEEL_DISTANCE never comes: the group was lost
        t = round(t + 0.1, 2)
        s.on_message("BATTERY_STATUS", t)
        s.tick(t)
        s.on_ack(_ack(mav.MAV_CMD_SET_MESSAGE_INTERVAL), t)
    groups = [i for i, m in enumerate(sent) if m.get_type() == "REQUEST_DATA_STREAM"]
    assert len(groups) == 2
    after = _commands(sent[groups[1]:], mav.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert after and after[0].param1 == mav.MAVLINK_MSG_ID_BATTERY_STATUS


def test_a_refused_stream_is_not_asked_again() -> None:
    s, sent = _session(SessionConfig(streams_hz=(("ATTITUDE", 25.0),), wheel_distance_hz=0.0))
    s.tick(0.01)
    s.on_ack(_ack(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_RESULT_UNSUPPORTED), 0.02)
    for k in range(100):
        t = 0.02 + 0.05 * k
        s.on_heartbeat(_heartbeat(), 1, 1, t)
        s.tick(t)
    assert len(_commands(sent, mav.MAV_CMD_SET_MESSAGE_INTERVAL)) == 1
    assert "ATTITUDE at 25 Hz: MAV_RESULT_UNSUPPORTED" in s.refusals


def test_an_overdue_heartbeat_is_asked_for_then_the_vehicle_is_lost() -> None:
    s, sent = _session()
    t = 0.0
    while t < 1.4:  # heartbeats on time: nothing asked
        t = round(t + 0.1, 2)
        if t % 1.0 < 0.05:
            s.on_heartbeat(_heartbeat(), 1, 1, t)
        s.tick(t)
    assert not _commands(sent, mav.MAV_CMD_REQUEST_MESSAGE)
    s.on_heartbeat(_heartbeat(), 1, 1, t)
    t_last = t
    first_ask_s = None
    while s.state is not State.FAILED and t < 10.0:  # no HEARTBEAT any more
        t = round(t + 0.05, 2)
        s.tick(t)
        if first_ask_s is None and _commands(sent, mav.MAV_CMD_REQUEST_MESSAGE):
            first_ask_s = t
    asks = _commands(sent, mav.MAV_CMD_REQUEST_MESSAGE)
    assert asks and all(m.param1 == mav.MAVLINK_MSG_ID_HEARTBEAT for m in asks)
    assert first_ask_s is not None
    assert s.cfg.hb_request_after_s <= first_ask_s - t_last < s.cfg.hb_request_after_s + 0.1
    expected = int((s.cfg.lost_after_s - s.cfg.hb_request_after_s) / s.cfg.hb_request_every_s)
    assert len(asks) >= expected
    assert "vehicle lost during start-up" in s.failure  # lost after lost_after_s all the same


def test_stream_keeper_backs_off_a_stream_the_vehicle_never_sends() -> None:
    k = StreamKeeper((("BATTERY_STATUS", 2.0),), max_wait_s=10.0)
    times = []
    t = 0.0
    while t < 60.0:
        if k.due(t):
            times.append(t)
        t = round(t + 0.1, 1)
    gaps = [round(b - a, 1) for a, b in zip(times, times[1:], strict=False)]
    assert gaps[:3] == [2.5, 5.0, 10.0] and set(gaps[3:]) == {10.0}
    k.seen("BATTERY_STATUS", t)
    assert not k.due(t + 2.4) and k.due(t + 2.5)  # a message resets the wait
