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

Commands (COMMAND_LONG) go one at a time with a bounded COMMAND_ACK wait and retries; a
refusal is reported by its MAV_RESULT name. The mode is confirmed from HEARTBEAT.custom_mode
and arming from HEARTBEAT.base_mode, never from the ACK alone. Telemetry: a stream-group
request for WHEEL_DISTANCE (ArduPilot sends it only so) first, because a later group request
resets per-message intervals; then MAV_CMD_SET_MESSAGE_INTERVAL per message (capped at
25 Hz, ArduPilot denies more); re-requested when a stream goes quiet.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import Enum
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mav

ROVER_MODES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW",
               7: "SIMPLE", 8: "DOCK", 9: "CIRCLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL",
               15: "GUIDED", 16: "INITIALISING"}
"""ArduPilot Rover custom_mode numbers."""
GUIDED = 15
HOLD = 4
ARMED_FLAG = mav.MAV_MODE_FLAG_SAFETY_ARMED
MAX_STREAM_HZ = 25.0
"""ArduPilot accepts SET_MESSAGE_INTERVAL up to 25 Hz for ATTITUDE / LOCAL_POSITION_NED."""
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
    ack_timeout_s: float = 1.0
    attempts: int = 3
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
        self._last_seen: dict[str, float] = {}
        self._next_rerequest = -math.inf
        self.been_active = False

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
            self._request_streams()
            self._enter(State.WAIT_POSITION, now)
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
        if p.fatal and self.state in (State.SET_GUIDED, State.ARMING):
            self._fail(f"vehicle refused {p.label}: {name}", "refused", now)
        else:
            self.refusals.append(f"{p.label}: {name}")
            self._event(f"vehicle refused {p.label}: {name}")

    def on_message(self, name: str, now: float) -> None:
        """Any other message of the target (for quiet-stream detection)."""
        self._last_seen[name] = now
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
        self._pump_commands(now)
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
        elif st is State.ACTIVE:
            self._rerequest_quiet(now)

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
            if self._pending_attempt >= self.cfg.attempts:
                self._pending = None
                if p.fatal and self.state in (State.SET_GUIDED, State.ARMING):
                    self._fail(f"no COMMAND_ACK for {p.label} after {self.cfg.attempts} "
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

    def _request_streams(self) -> None:
        """Stream group for WHEEL_DISTANCE first (it resets intervals), then per message."""
        if self.cfg.wheel_distance_hz > 0:
            self._send(mav.MAVLink_request_data_stream_message(
                self.target_system or 0, self.target_component or 0,
                mav.MAV_DATA_STREAM_EXTRA3, round(min(self.cfg.wheel_distance_hz,
                                                      MAX_STREAM_HZ)), 1))
        for name, hz in self.cfg.streams_hz:
            msgid = getattr(mav, f"MAVLINK_MSG_ID_{name}")
            interval_us = 1e6 / min(hz, MAX_STREAM_HZ)
            self._queue.append(_Command(mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                                        (msgid, interval_us, 0, 0, 0, 0, 0),
                                        f"{name} at {min(hz, MAX_STREAM_HZ):g} Hz", False))

    def _rerequest_quiet(self, now: float) -> None:
        """Ask again for the streams when one has gone quiet for 2 s (at most every 5 s)."""
        if now < self._next_rerequest or self._queue or self._pending is not None:
            return
        names = [n for n, _ in self.cfg.streams_hz if n != "BATTERY_STATUS"]
        quiet = [n for n in names if now - self._last_seen.get(n, -math.inf) > 2.0]
        if quiet:
            self._next_rerequest = now + 5.0
            self._event("streams quiet (" + ", ".join(quiet) + "): requested again")
            self._request_streams()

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
