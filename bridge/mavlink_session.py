"""The connection lifecycle with an autopilot, timed from the control loop's clock (no thread).

    WAIT_HEARTBEAT -> WAIT_POSITION -> SET_GUIDED -> ARMING -> ACTIVE  (commanding allowed)
         | timeout        | timeout     | refused / not confirmed |
         v                v             v                v       v
       FAILED           FAILED        FAILED           FAILED   LOST (no HEARTBEAT for 3 s)
                                                            NOT_GUIDED (mode left GUIDED or
                                                              disarmed: a pilot or failsafe)
    LOST / NOT_GUIDED -> ACTIVE once a fresh HEARTBEAT shows GUIDED and armed (never re-asked:
    dockpilot does not fight a pilot). shutdown(): STOPPING (HOLD, then disarm unless
    stay_armed) -> STOPPED.

Commands (COMMAND_LONG) go one at a time; one whose COMMAND_ACK does not come within
ack_timeout_s is sent again with `confirmation` + 1 (as ground stations do), up to
ack_attempts sends; a refusal is reported by its MAV_RESULT name. The mode is confirmed from
HEARTBEAT.custom_mode and arming from HEARTBEAT.base_mode, never from the ACK alone.
Telemetry (bridge.mavlink_streams.StreamKeeper): a stream-group request for WHEEL_DISTANCE
(ArduPilot sends it only so) first, because a group request resets per-message intervals;
then MAV_CMD_SET_MESSAGE_INTERVAL per message (capped at 25 Hz, ArduPilot denies more); any
stream whose messages stop arriving is asked for again, during the start-up and later.
A HEARTBEAT overdue by hb_request_after_s is asked for (MAV_CMD_REQUEST_MESSAGE) every
hb_request_every_s, so a lost packet or two does not declare a live vehicle lost; the vehicle
is LOST only when no HEARTBEAT at all came for lost_after_s (docs/mavlink_link.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import Enum
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mav

from bridge.mavlink_streams import StreamKeeper, StreamRequest, members_reset_by

ROVER_MODES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW",
               7: "SIMPLE", 8: "DOCK", 9: "CIRCLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL",
               15: "GUIDED", 16: "INITIALISING"}
"""ArduPilot Rover custom_mode numbers."""
GUIDED = 15
HOLD = 4
ARMED_FLAG = mav.MAV_MODE_FLAG_SAFETY_ARMED
_NOT_AUTOPILOT_TYPES = {mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_TYPE_CAMERA,
                        mav.MAV_TYPE_GIMBAL, mav.MAV_TYPE_ADSB}
_RESULT_NAMES = {k: v.name for k, v in mav.enums["MAV_RESULT"].items()}


class State(Enum):
    """Session states (see the module docstring)."""

    WAIT_HEARTBEAT = "waiting for the vehicle's HEARTBEAT"
    SET_GUIDED = "switching to GUIDED"
    WAIT_POSITION = "waiting for a position estimate"
    ARMING = "arming"
    ACTIVE = "active"
    LOST = "vehicle lost"
    NOT_GUIDED = "vehicle not in GUIDED"
    STOPPING = "stopping"
    STOPPED = "stopped"
    FAILED = "failed"


class SessionConfig(NamedTuple):
    """Timing and policy of a session [s]; stream rates [Hz] by message name."""

    heartbeat_timeout_s: float = 10.0
    lost_after_s: float = 3.0
    ack_timeout_s: float = 0.5
    ack_attempts: int = 10
    """Sends of one COMMAND_LONG without a COMMAND_ACK before it counts as unanswered (a
    stream request: `attempts`; the stream keeper asks again later anyway)."""
    attempts: int = 3
    """Confirmation rounds (mode / arming not seen in the HEARTBEAT) and TEMPORARILY_REJECTED
    retries."""
    hb_request_after_s: float = 1.5
    hb_request_every_s: float = 0.25
    confirm_timeout_s: float = 3.0
    position_timeout_s: float = 30.0
    stay_armed: bool = False
    arm: bool = True
    streams_hz: tuple[tuple[str, float], ...] = (
        ("ATTITUDE", 25.0), ("LOCAL_POSITION_NED", 25.0), ("SYS_STATUS", 5.0),
        ("BATTERY_STATUS", 2.0))
    wheel_distance_hz: float = 25.0
    """Rate of the EXTRA3 stream group (WHEEL_DISTANCE); 0: not requested."""


class _Command(NamedTuple):
    """A queued COMMAND_LONG: what, its 7 params, a label, whether a refusal is fatal."""

    command: int
    params: tuple[float, ...]
    label: str
    fatal: bool
    stream: str = ""
    """The telemetry stream a SET_MESSAGE_INTERVAL asks for ("" for other commands)."""


def mode_name(custom_mode: int) -> str:
    """Rover mode name of a custom_mode number (or 'mode N')."""
    return ROVER_MODES.get(custom_mode, f"mode {custom_mode}")


class Session:
    """The lifecycle state machine; tick(now) sends what is due through send(message)."""

    def __init__(self, send: Callable[[Any], None], config: SessionConfig | None = None,
                 *, target_system: int | None = None, target_component: int | None = None,
                 start_s: float = 0.0) -> None:
        """send(msg): pack and transmit a pymavlink message; start_s: clock time now [s]."""
        self._send = send
        self.cfg = config or SessionConfig()
        self.target_system = target_system
        self.target_component = target_component
        self.state = State.WAIT_HEARTBEAT
        self.reason = State.WAIT_HEARTBEAT.value
        self.failure = ""
        self.failure_kind = ""  # "connect" (exit 2) or "refused" (exit 1)
        self.events: list[str] = []
        self._t0 = start_s
        self._state_t = start_s
        self._next_hb = -math.inf
        self.last_hb_s = -math.inf
        self.custom_mode = -1
        self.armed = False
        self.system_status = 0
        self._queue: list[_Command] = []
        self._pending: _Command | None = None
        self._pending_sent = -math.inf
        self._pending_attempt = 0
        self._confirm_since: float | None = None
        self._rounds = 0
        self.refusals: list[str] = []
        self.position_seen = False
        self.streams = StreamKeeper(self._wanted_streams())
        self._next_hb_request = -math.inf
        self.heartbeat_requests = 0
        self.been_active = False

    def _wanted_streams(self) -> tuple[tuple[str, float], ...]:
        """(message, rate [Hz]) of every stream to keep, WHEEL_DISTANCE (a group) first."""
        wd = (("WHEEL_DISTANCE", self.cfg.wheel_distance_hz),) \
            if self.cfg.wheel_distance_hz > 0 else ()
        return wd + tuple(self.cfg.streams_hz)

    # ------------------------------------------------------------------ inputs
    def on_heartbeat(self, m: Any, src_system: int, src_component: int, now: float) -> bool:
        """A HEARTBEAT; True if it is (or now becomes) the target vehicle's."""
        if self.target_system is None or self.target_component is None:
            if m.autopilot == mav.MAV_AUTOPILOT_INVALID or m.type in _NOT_AUTOPILOT_TYPES:
                return False
            if self.target_system is not None and src_system != self.target_system:
                return False
            self.target_system, self.target_component = src_system, src_component
        if src_system != self.target_system or src_component != self.target_component:
            return False
        self.last_hb_s = now
        self.custom_mode = m.custom_mode
        self.armed = bool(m.base_mode & ARMED_FLAG)
        self.system_status = m.system_status
        if self.state is State.WAIT_HEARTBEAT:
            self._event(f"vehicle found: system {src_system} component {src_component}, "
                        f"{mode_name(self.custom_mode)}, {'armed' if self.armed else 'disarmed'}")
            self._enter(State.WAIT_POSITION, now)
            self._keep_streams(now)
        elif self.state is State.LOST:
            self._event("vehicle HEARTBEAT back")
            self._resume_or_hold(now)
        elif self.state is State.NOT_GUIDED and self.custom_mode == GUIDED and self.armed:
            self._event("vehicle back in GUIDED and armed: resuming")
            self._enter(State.ACTIVE, now)
        elif self.state is State.ACTIVE and not (self.custom_mode == GUIDED and self.armed):
            self._leave_active(now)
        return True

    def on_ack(self, m: Any, now: float) -> None:
        """A COMMAND_ACK from the target."""
        p = self._pending
        if p is None or m.command != p.command:
            return
        if m.result == mav.MAV_RESULT_IN_PROGRESS:
            self._pending_sent = now  # keep waiting
            return
        self._pending = None
        if m.result == mav.MAV_RESULT_ACCEPTED:
            return
        if m.result == mav.MAV_RESULT_TEMPORARILY_REJECTED and self._pending_attempt < \
                self.cfg.attempts:
            self._queue.insert(0, p)
            return
        name = _RESULT_NAMES.get(m.result, f"MAV_RESULT {m.result}")
        if p.stream:
            self.streams.refuse(p.stream)
        if p.fatal and self.state in (State.SET_GUIDED, State.ARMING):
            self._fail(f"vehicle refused {p.label}: {name}", "refused", now)
        else:
            self.refusals.append(f"{p.label}: {name}")
            self._event(f"vehicle refused {p.label}: {name}")

    def on_message(self, name: str, now: float) -> None:
        """Any other message of the target (for quiet-stream detection)."""
        self.streams.seen(name, now)
        if name == "LOCAL_POSITION_NED":
            self.position_seen = True

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float) -> None:
        """Advance the lifecycle to `now` [s]: heartbeat out, timeouts, commands, states."""
        if self.target_system is not None and now >= self._next_hb:
            self._next_hb = max(self._next_hb + 1.0, now)
            self._send(mav.MAVLink_heartbeat_message(
                mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                mav.MAV_STATE_ACTIVE, 3))
        st = self.state
        if st in (State.FAILED, State.STOPPED):
            return
        if st is State.WAIT_HEARTBEAT:
            if now - self._state_t > self.cfg.heartbeat_timeout_s:
                self._fail(f"no HEARTBEAT from a vehicle within {self.cfg.heartbeat_timeout_s:g} s",
                           "connect", now)
            return
        if now - self.last_hb_s > self.cfg.lost_after_s and st is not State.LOST:
            if st is State.STOPPING:
                self._enter(State.STOPPED, now)
                return
            if st in (State.SET_GUIDED, State.WAIT_POSITION, State.ARMING):
                self._fail(f"vehicle lost during start-up ({st.value}): no HEARTBEAT for "
                           f"{now - self.last_hb_s:.1f} s", "connect", now)
                return
            self._event(f"vehicle lost: no HEARTBEAT for {now - self.last_hb_s:.1f} s; "
                        "stopped commanding")
            self._enter(State.LOST, now, f"vehicle lost: no HEARTBEAT for more than "
                                         f"{self.cfg.lost_after_s:g} s")
            self._pending = None
            return
        self._ask_heartbeat(now)
        if st is not State.STOPPING:
            self._keep_streams(now)
        self._pump_commands(now)
        st = self.state  # a command that went unanswered may have failed the start-up
        if st is State.SET_GUIDED:
            self._tick_mode(now, GUIDED, "GUIDED", State.ARMING)
        elif st is State.WAIT_POSITION:
            if self.position_seen:
                self._enter(State.SET_GUIDED, now)
            elif now - self._state_t > self.cfg.position_timeout_s:
                self._fail(f"no position estimate (LOCAL_POSITION_NED) within "
                           f"{self.cfg.position_timeout_s:g} s: not switching to GUIDED, "
                           "not arming", "refused", now)
        elif st is State.ARMING:
            self._tick_arm(now)
        elif st is State.STOPPING:
            self._tick_stop(now)

    def _tick_mode(self, now: float, mode: int, label: str, then: State) -> None:
        """Ask for `mode` until HEARTBEAT.custom_mode confirms it, then enter `then`."""
        if self.custom_mode == mode:
            self._confirm_since = None
            self._enter(then, now)
            return
        self._confirm_until(now, _Command(mav.MAV_CMD_DO_SET_MODE,
                                          (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, 0, 0,
                                           0, 0, 0), label, True),
                            f"{label} not confirmed by HEARTBEAT custom_mode (still "
                            f"{mode_name(self.custom_mode)})")

    def _tick_arm(self, now: float) -> None:
        if self.armed or not self.cfg.arm:
            self._confirm_since = None
            if self.armed:
                self._enter(State.ACTIVE, now)
            return
        self._confirm_until(now, _Command(mav.MAV_CMD_COMPONENT_ARM_DISARM,
                                          (1, 0, 0, 0, 0, 0, 0), "arming", True),
                            "arming not confirmed by HEARTBEAT base_mode")

    def _confirm_until(self, now: float, cmd: _Command, why: str) -> None:
        """Queue cmd (again after confirm_timeout_s); fail after cfg.attempts rounds."""
        if self._pending is not None or self._queue:
            return
        if self._confirm_since is None or now - self._confirm_since > self.cfg.confirm_timeout_s:
            if self._confirm_since is not None and self._rounds >= self.cfg.attempts:
                self._fail(why, "refused", now)
                return
            self._rounds = self._rounds + 1 if self._confirm_since is not None else 1
            self._confirm_since = now
            self._queue.append(cmd)
            self._pump_commands(now)

    def _tick_stop(self, now: float) -> None:
        """HOLD (confirmed or timed out), then disarm unless stay_armed."""
        if self._pending is not None or self._queue:
            return
        if now - self._state_t > self.cfg.confirm_timeout_s or (
                self.custom_mode == HOLD and (self.cfg.stay_armed or not self.armed)):
            self._enter(State.STOPPED, now)
            self._event(f"vehicle left in {mode_name(self.custom_mode)}, "
                        f"{'armed' if self.armed else 'disarmed'}")

    # ------------------------------------------------------------------ commands
    def _pump_commands(self, now: float) -> None:
        """Send the next queued command, or re-send the pending one after ack_timeout_s."""
        p = self._pending
        if p is not None:
            if now - self._pending_sent < self.cfg.ack_timeout_s:
                return
            if self._pending_attempt >= (self.cfg.attempts if p.stream else self.cfg.ack_attempts):
                self._pending = None
                if p.fatal and self.state in (State.SET_GUIDED, State.ARMING):
                    self._fail(f"no COMMAND_ACK for {p.label} after {self.cfg.ack_attempts} "
                               "attempts", "refused", now)
                else:
                    self.refusals.append(f"{p.label}: no COMMAND_ACK")
                return
            self._pending_attempt += 1
        elif self._queue:
            p = self._pending = self._queue.pop(0)
            self._pending_attempt = 1
        else:
            return
        self._pending_sent = now
        self._send(mav.MAVLink_command_long_message(
            self.target_system or 0, self.target_component or 0, p.command,
            self._pending_attempt - 1, *p.params))

    def _keep_streams(self, now: float) -> None:
        """(Re-)request every wanted stream that is quiet (bridge.mavlink_streams)."""
        busy = frozenset(c.stream for c in (*self._queue, self._pending) if c is not None
                         and c.stream)
        due = self.streams.due(now, busy)
        if not due:
            return
        if any(self.streams.requests[r.name] > 1 for r in due):
            self._event("streams quiet (" + ", ".join(r.name for r in due)
                        + "): requested again")
        names = {r.name for r in due}
        for r in due:
            if r.group is not None:
                self._send(mav.MAVLink_request_data_stream_message(
                    self.target_system or 0, self.target_component or 0, r.group,
                    round(r.hz), 1))
                # the group request reset its members' intervals: ask for those again
                for member in members_reset_by(r.group):
                    if member not in names and member in self.streams.hz \
                            and member not in busy and member not in self.streams.refused:
                        self.streams.asked_before(member, now)
                        self._queue_interval(StreamRequest(member, self.streams.hz[member], None))
            else:
                self._queue_interval(r)

    def _queue_interval(self, r: StreamRequest) -> None:
        """Queue MAV_CMD_SET_MESSAGE_INTERVAL for stream r (not fatal if refused)."""
        msgid = getattr(mav, f"MAVLINK_MSG_ID_{r.name}")
        self._queue.append(_Command(mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                                    (msgid, 1e6 / r.hz, 0, 0, 0, 0, 0),
                                    f"{r.name} at {r.hz:g} Hz", False, r.name))

    def _ask_heartbeat(self, now: float) -> None:
        """Ask for a HEARTBEAT (MAV_CMD_REQUEST_MESSAGE 0) while one is overdue."""
        late = now - self.last_hb_s
        if late < self.cfg.hb_request_after_s or now < self._next_hb_request:
            return
        self._next_hb_request = now + self.cfg.hb_request_every_s
        self.heartbeat_requests += 1
        self._send(mav.MAVLink_command_long_message(
            self.target_system or 0, self.target_component or 0, mav.MAV_CMD_REQUEST_MESSAGE,
            0, mav.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0))

    # ------------------------------------------------------------------ transitions
    def _resume_or_hold(self, now: float) -> None:
        if self.custom_mode == GUIDED and self.armed:
            self._enter(State.ACTIVE, now)
            self._event("vehicle in GUIDED and armed: resuming")
        else:
            self._leave_active(now)

    def _leave_active(self, now: float) -> None:
        why = (f"vehicle left GUIDED: now {mode_name(self.custom_mode)} (a pilot or a failsafe)"
               if self.custom_mode != GUIDED else "vehicle disarmed (a pilot or a failsafe)")
        self._event(why + "; stopped commanding")
        self._enter(State.NOT_GUIDED, now, why)

    def _enter(self, state: State, now: float, reason: str = "") -> None:
        if state is State.ACTIVE and not self.been_active:
            self._event("GUIDED confirmed by HEARTBEAT, armed: commanding")
        self.been_active = self.been_active or state is State.ACTIVE
        self.state = state
        self.reason = reason or state.value
        self._state_t = now

    def _fail(self, why: str, kind: str, now: float) -> None:
        self.failure = why
        self.failure_kind = kind
        self._event(why)
        self._queue.clear()
        self._pending = None
        self._enter(State.FAILED, now, why)

    def _event(self, text: str) -> None:
        self.events.append(text)

    # ------------------------------------------------------------------ shutdown
    @property
    def active(self) -> bool:
        """Commanding allowed (GUIDED confirmed, armed, heartbeat fresh)."""
        return self.state is State.ACTIVE

    @property
    def done(self) -> bool:
        """Nothing more to do: STOPPED or FAILED (or never connected)."""
        return self.state in (State.STOPPED, State.FAILED)

    def shutdown(self, now: float) -> None:
        """Begin the exit sequence: HOLD, then disarm unless stay_armed (see tick)."""
        if self.state in (State.STOPPING, State.STOPPED):
            return
        if self.target_system is None or now - self.last_hb_s > self.cfg.lost_after_s:
            self._enter(State.STOPPED, now)
            return
        self._queue.clear()
        self._pending = None
        self._queue.append(_Command(mav.MAV_CMD_DO_SET_MODE,
                                    (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, HOLD, 0, 0, 0, 0, 0),
                                    "HOLD", False))
        if not self.cfg.stay_armed:
            self._queue.append(_Command(mav.MAV_CMD_COMPONENT_ARM_DISARM,
                                        (0, 0, 0, 0, 0, 0, 0), "disarming", False))
        self._enter(State.STOPPING, now)  # after a failure too (self.failure keeps its text)
        self._pump_commands(now)
