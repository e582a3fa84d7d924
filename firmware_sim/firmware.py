"""The emulated vehicle ECU: E2E-checked commands, watchdog, e-stop, limits, status flags.

Behaviour (times in integer microseconds of sim time, one `tick` per substep: 10 ms by
default, a 100 Hz ECU):

- Only command frames whose E2E status is OK or OK_SOME_LOST (bridge.e2e) are
  used; every other class (CRC_ERROR, WRONG_LENGTH, REPEATED, WRONG_SEQUENCE) is
  counted and sets ErrorFlag.E2E_ERROR in the next status frame. The vehicle obeys
  its own command type only (DD_CMD for a differential drive, ACK_CMD for a car).
- Commands outside the firmware limits are clamped and ErrorFlag.CMD_CLAMPED is set.
- ErrorFlags of a VEH_STATUS frame = the events since the previous status frame
  (CMD_CLAMPED, E2E_ERROR, BUSOFF_RECOVERED, SENSOR_FAULT: a frozen sensor or an
  implausible encoder jump, WATCHDOG_TRIPPED / ESTOP_LATCHED when they happened, even if
  already cleared) plus the current conditions (WATCHDOG / ESTOP state, LOW_BATTERY).
- Watchdog: armed by the first valid command. No valid command for
  watchdog_timeout_s (0.1 s) -> state WATCHDOG at that tick: the command target is
  zeroed and the wheel speed setpoints ramp to zero at decel_limit_mps2 (a car
  brakes at that rate). A REPEATED frame (stuck sender, duplicate) never refreshes it.
- Leaving WATCHDOG (and ESTOP, which latches on Mode ESTOP): the controller sends
  CTRL_HB with ClearWatchdog = 1 (E2E valid), then a fresh stream of resume_frames
  (3) consecutive commands classified strictly OK (counter +1), none in Mode ESTOP,
  each within watchdog_timeout_s of the previous. Anything else (a replayed old
  frame: REPEATED / WRONG_SEQUENCE, a CRC error, ESTOP) restarts the count; so an old
  command replayed on its own never restarts motion.
- Mode IDLE: setpoints ramp to zero at decel_limit_mps2; Mode ESTOP: state ESTOP,
  ramp at estop_decel_mps2.
- Holding brake (differential drive; firmware_sim.plant): in state WATCHDOG, ESTOP or FAULT,
  once the stop ramp has brought both setpoints to zero, the motors are switched off and the
  brake closes (`brake_engaged`; a stop of category 1: controlled ramp, then brake); it opens
  only when the firmware accepts commands again (state OK). A car brakes at the ramp rate
  and holds (`brake_decel_mps2`).
- Ackermann: an inner PI speed loop (feed-forward k*v + kp*e + ki*integral, anti-windup
  by conditional integration, output clamped to +-max_throttle_n) when LongType = SPEED;
  the throttle force is used directly (clamped) when LongType = THROTTLE. The speed
  the loop sees is the rear-wheel encoder speed at the nominal radius.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Any

from bridge.e2e import E2EStatus
from bridge.wire import ErrorFlag, Wire
from firmware_sim.limits import slew
from firmware_sim.scenario import VehicleParams


class FirmwareState(IntEnum):
    """VEH_STATUS State values (the DBC's VAL_ table)."""

    OK = 0
    WATCHDOG = 1
    ESTOP = 2
    FAULT = 3


MODE_IDLE, MODE_DRIVE, MODE_ESTOP = 0, 1, 2
"""DD_CMD / ACK_CMD Mode values (the DBC's VAL_ table)."""

_USED: dict[str, tuple[str, ...]] = {
    "CTRL_HB": ("Phase", "FaultCode", "ClearWatchdog"),
    "DD_CMD": ("Mode", "LeftSpeed", "RightSpeed"),
    "ACK_CMD": ("Mode", "LongType", "Longitudinal", "SteerAngle"),
}
"""Signals the ECU uses per controller message, in the order Firmware unpacks them."""

_OK = FirmwareState.OK
_ESTOP = FirmwareState.ESTOP
_UNKNOWN_ID = E2EStatus.UNKNOWN_ID
_E2E_OK = E2EStatus.OK
_E2E_OK_SOME_LOST = E2EStatus.OK_SOME_LOST


class Firmware:
    """Vehicle ECU logic: receives frames, runs the watchdog, produces actuator setpoints."""

    def __init__(self, vp: VehicleParams, wire: Wire, h_us: int) -> None:
        self.vp = vp
        self.is_car = vp.type == "ackermann"
        self.h_us = h_us
        self.h_s = h_us * 1e-6
        self.receiver = wire.receiver("CTRL")
        self._check = self.receiver.e2e.check
        # CAN ID -> (message name, unpacker of the signals used, in _USED order)
        self._routes: dict[int, tuple[str, Any]] = {}
        for i in self.receiver.e2e.known_ids:
            name = wire.message_by_id(i).name
            self._routes[i] = (name, wire.unpacker(name, _USED.get(name, ())))
        self.cmd_name = "ACK_CMD" if self.is_car else "DD_CMD"
        self.timeout_us = round(vp.watchdog_timeout_s * 1e6)
        self.state = FirmwareState.OK
        self.armed = False
        self.last_cmd_us = 0
        self._watchdog_due_us: float = math.inf
        """last_cmd_us + timeout_us once armed: the tick at or after it trips the watchdog."""
        self.clear_pending = False
        self.fresh_count = 0
        self._last_fresh_us = 0
        self.mode = MODE_IDLE
        # targets = the latest accepted (clamped) command; setpoints = what the actuators get
        self.target_left_mps = 0.0
        self.target_right_mps = 0.0
        self.setpoint_left_mps = 0.0
        self.setpoint_right_mps = 0.0
        self.target_speed_mps = 0.0
        self.target_force_n = 0.0
        self.speed_mode = True
        self.target_steer_rad = 0.0
        self.force_n = 0.0
        self.brake_decel_mps2 = 0.0
        self.brake_engaged = False
        """Diff drive: holding brake engaged, motors off (ESTOP / WATCHDOG once ramped to zero)."""
        self.motors_driving = False
        """The actuators are being driven since the latest tick (a drive force or a wheel speed
        setpoint; for the battery drain)."""
        self._integral = 0.0
        self.phase = 0
        self.fault_code = 0
        self._flags = 0
        self.watchdog_trips = 0
        self.watchdog_trip_us: int | None = None
        """Sim time of the latest watchdog trip [us] (None if never)."""
        self.commands_accepted = 0
        self.commands_rejected = 0
        self.other_type_ignored = 0
        self._estop_due_us: list[int] = []
        """Times [us] the vehicle's own e-stop is pressed (fault injection), soonest last."""
        self.estop_presses = 0
        self._steer_limit = math.radians(vp.steer_limit_deg)
        self._decel = vp.decel_limit_mps2
        self._estop_decel = vp.estop_decel_mps2

    # ------------------------------------------------------------------ frames
    def receive(self, t_us: int, arb_id: int, data: bytes) -> None:
        """Handle one frame from the bus at sim time t_us [us]."""
        # = self.receiver.receive(arb_id, data) without the RxResult (same E2E counts)
        status = self._check(arb_id, data)
        if status is _UNKNOWN_ID:
            return  # not a controller frame (other bus traffic)
        name, unpack = self._routes[arb_id]
        if status is not _E2E_OK and status is not _E2E_OK_SOME_LOST:
            self._flags |= ErrorFlag.E2E_ERROR
            if name == self.cmd_name:
                self.commands_rejected += 1
                self.fresh_count = 0
            return
        if name == "CTRL_HB":
            phase, fault_code, clear = unpack(data)
            self.phase = int(phase)
            self.fault_code = int(fault_code)
            if clear and self.state in (
                FirmwareState.WATCHDOG, FirmwareState.ESTOP
            ):
                self.clear_pending = True
                self.fresh_count = 0
            return
        if name != self.cmd_name:
            self.other_type_ignored += 1
            return
        self.commands_accepted += 1
        sig = unpack(data)  # the _USED signals of the command, Mode first
        mode = sig[0]  # Mode and LongType are (1,0) integer signals: unpacked as ints
        if self.state is _OK:
            self._apply(t_us, mode, sig)
            return
        # WATCHDOG / ESTOP: only a clear followed by a fresh stream resumes
        fresh = (
            self.clear_pending
            and status is _E2E_OK
            and mode != MODE_ESTOP
            and (self.fresh_count == 0 or t_us - self._last_fresh_us <= self.timeout_us)
        )
        if not fresh:
            self.fresh_count = 0
            return
        self.fresh_count += 1
        self._last_fresh_us = t_us
        if self.fresh_count >= self.vp.resume_frames:
            self.state = FirmwareState.OK
            self.clear_pending = False
            self.fresh_count = 0
            self._apply(t_us, mode, sig)

    def _apply(self, t_us: int, mode: int, sig: tuple[float, ...]) -> None:
        """Use one valid command in state OK: refresh the watchdog, clamp, set targets.

        sig: the command's signal values in _USED order (ACK_CMD: Mode, LongType,
        Longitudinal, SteerAngle; DD_CMD: Mode, LeftSpeed, RightSpeed).
        """
        self.armed = True
        self.last_cmd_us = t_us
        self._watchdog_due_us = t_us + self.timeout_us
        self.mode = mode
        if mode == MODE_ESTOP:
            self.state = FirmwareState.ESTOP
            self._flags |= ErrorFlag.ESTOP_LATCHED
            self.clear_pending = False
            self._zero_targets()
            return
        if self.is_car:
            _, long_type, longitudinal, steer = sig
            self.target_steer_rad = self._clamp(steer, self._steer_limit)
            self.speed_mode = long_type == 0
            lim = self.vp.max_speed_mps if self.speed_mode else self.vp.max_throttle_n
            value = self._clamp(longitudinal, lim)
            if self.speed_mode:
                self.target_speed_mps, self.target_force_n = value, 0.0
            else:
                self.target_speed_mps, self.target_force_n = 0.0, value
            if mode != MODE_DRIVE:
                self.target_speed_mps = self.target_force_n = 0.0
        else:
            lim = self.vp.max_wheel_speed_mps
            left = self._clamp(sig[1], lim)
            right = self._clamp(sig[2], lim)
            if mode == MODE_DRIVE:
                self.target_left_mps, self.target_right_mps = left, right
            else:
                self.target_left_mps = self.target_right_mps = 0.0

    def _clamp(self, value: float, limit: float) -> float:
        """Clamp |value| to limit, flagging CMD_CLAMPED if it was outside."""
        if value > limit:
            self._flags |= ErrorFlag.CMD_CLAMPED
            return limit
        if value < -limit:
            self._flags |= ErrorFlag.CMD_CLAMPED
            return -limit
        return value

    def _zero_targets(self) -> None:
        self.target_left_mps = self.target_right_mps = 0.0
        self.target_speed_mps = self.target_force_n = 0.0

    # ------------------------------------------------------------------ control tick
    def schedule_estop(self, times_s: tuple[float, ...]) -> None:
        """Press the vehicle's e-stop at each of times_s [s] (it latches: state ESTOP)."""
        self._estop_due_us = sorted((round(t * 1e6) for t in times_s), reverse=True)

    def press_estop(self) -> None:
        """The e-stop button: state ESTOP (latched until ClearWatchdog + a fresh stream)."""
        self.state = FirmwareState.ESTOP
        self.estop_presses += 1
        self._flags |= ErrorFlag.ESTOP_LATCHED
        self.clear_pending = False
        self.fresh_count = 0
        self._zero_targets()

    def tick(self, t_us: int, left_rim_mps: float, right_rim_mps: float) -> None:
        """One firmware tick at t_us [us]; rim speeds [m/s] are the encoder-measured speeds."""
        due = self._estop_due_us
        if due and t_us >= due[-1]:
            due.pop()
            self.press_estop()
        state = self.state
        if t_us >= self._watchdog_due_us and state is _OK:
            self.state = state = FirmwareState.WATCHDOG
            self.clear_pending = False
            self.fresh_count = 0
            self.watchdog_trips += 1
            self.watchdog_trip_us = t_us
            self._flags |= ErrorFlag.WATCHDOG_TRIPPED
            self._zero_targets()
        driving = state is _OK and self.mode == MODE_DRIVE
        if self.is_car:  # it brakes at the ramp rate (brake_decel_mps2), brake_engaged stays off
            decel = self._estop_decel if state is _ESTOP else self._decel
            self._tick_car(driving, decel, 0.5 * (left_rim_mps + right_rim_mps))
            self.motors_driving = self.force_n != 0.0
            return
        if driving:
            self.setpoint_left_mps = self.target_left_mps
            self.setpoint_right_mps = self.target_right_mps
            self.brake_engaged = False
        else:
            if self.setpoint_left_mps or self.setpoint_right_mps:
                step = (self._estop_decel if state is _ESTOP else self._decel) * self.h_s
                self.setpoint_left_mps = slew(self.setpoint_left_mps, 0.0, step)
                self.setpoint_right_mps = slew(self.setpoint_right_mps, 0.0, step)
            # stop category 1: the holding brake closes (motors off) once the ramp is done
            self.brake_engaged = state is not _OK and not (
                self.setpoint_left_mps or self.setpoint_right_mps)
        self.motors_driving = self.setpoint_left_mps != 0.0 or self.setpoint_right_mps != 0.0

    def _tick_car(self, driving: bool, decel: float, speed_mps: float) -> None:
        vp = self.vp
        if not driving:
            self.force_n = 0.0
            self.brake_decel_mps2 = decel
            self._integral = 0.0
            return
        if not self.speed_mode:
            self.force_n = self.target_force_n
            self.brake_decel_mps2 = 0.0
            self._integral = 0.0
            return
        v_set = self.target_speed_mps
        if v_set == 0.0 and abs(speed_mps) < 0.01:
            self.force_n = 0.0
            self.brake_decel_mps2 = vp.decel_limit_mps2  # hold still
            self._integral = 0.0
            return
        err = v_set - speed_mps
        u_lim = vp.max_throttle_n
        u = vp.drag_n_per_mps * v_set + vp.speed_kp_n_per_mps * err + vp.speed_ki_n_per_m * (
            self._integral
        )
        if -u_lim < u < u_lim or (u >= u_lim and err < 0.0) or (u <= -u_lim and err > 0.0):
            self._integral += err * self.h_s
        self.force_n = -u_lim if u < -u_lim else u_lim if u > u_lim else u  # min(max()), no calls
        self.brake_decel_mps2 = 0.0

    # ------------------------------------------------------------------ status
    def note_busoff_recovered(self) -> None:
        """Remember a bus-off recovery for the next status frame."""
        self._flags |= ErrorFlag.BUSOFF_RECOVERED

    def note_sensor_fault(self) -> None:
        """Remember a sensor fault (frozen sensor, implausible encoder jump) for the next status."""
        self._flags |= ErrorFlag.SENSOR_FAULT

    def status_flags(self, low_battery: bool) -> int:
        """ErrorFlags for a status frame: events since the previous one + current conditions."""
        flags = self._flags
        self._flags = 0
        if self.state is FirmwareState.WATCHDOG:
            flags |= ErrorFlag.WATCHDOG_TRIPPED
        if self.state is FirmwareState.ESTOP:
            flags |= ErrorFlag.ESTOP_LATCHED
        if low_battery:
            flags |= ErrorFlag.LOW_BATTERY
        return int(flags)

