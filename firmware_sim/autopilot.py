"""The emulated ArduPilot Rover autopilot: modes, arming, the GUIDED twist target, rate loops.

What a Rover autopilot does with a companion computer's commands (one `tick` per firmware
substep, times in integer microseconds of sim time since boot):

- Modes (HEARTBEAT custom_mode, Rover's numbers): MANUAL 0, ACRO 1, STEERING 3, HOLD 4,
  LOITER 5, AUTO 10, RTL 11, SMART_RTL 12, GUIDED 15; it boots in HOLD. Only GUIDED drives
  (from the twist target); every other mode stops the vehicle (no RC input, no mission).
  Modes that need a position estimate (GUIDED, LOITER, AUTO, RTL, SMART_RTL) are refused
  with MAV_RESULT_FAILED before it has one (`position_ready_s` after boot); an unknown mode
  number gets MAV_RESULT_UNSUPPORTED. Leaving GUIDED clears the target.
- Arming (MAV_CMD_COMPONENT_ARM_DISARM): refused with MAV_RESULT_FAILED ("PreArm: Need
  Position Estimate") before the position estimate, unless forced (param2 = 21196, as
  ArduPilot's force arming). Disarmed: the wheel setpoints are zero.
- GUIDED twist target: forward speed v [m/s, reverse -] and yaw rate [rad/s, CCW + seen from
  above; the MAVLink side converts from FRD]. A target older than `guided_timeout_s` (3 s)
  is dropped: the vehicle stops (ArduPilot Rover's guided-target timeout), the speed
  reference slewing to zero at accel_max like any other target change.
- Rate loops (differential drive): the speed and turn-rate references slew towards the
  target at accel_max / turn_accel_max; a PI loop each on the speed and turn rate measured
  from the wheel encoders (rim speeds at the nominal radius, nominal track) adds to the
  feed-forward; the result is mixed into left/right wheel speed setpoints clamped to the
  vehicle's max_wheel_speed_mps (both scaled to keep the curvature). An Ackermann rover is
  not emulated over MAVLink yet (MavlinkVehicle refuses it).
- Holding brake (firmware_sim.plant): engaged, motors off, while disarmed and whenever the
  references have slewed to zero without a live GUIDED target (HOLD or any other mode, the
  guided-timeout stop); released as soon as the vehicle drives again (a new target in GUIDED).
"""

from __future__ import annotations

import math
from enum import IntEnum

from firmware_sim.limits import slew
from firmware_sim.scenario import AutopilotParams, VehicleParams

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
FORCE_ARM_MAGIC = 21196
"""MAV_CMD_COMPONENT_ARM_DISARM param2 that skips the arming checks (ArduPilot)."""


class RoverMode(IntEnum):
    """ArduPilot Rover mode numbers (HEARTBEAT custom_mode)."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15


NEEDS_POSITION = frozenset(
    {RoverMode.GUIDED, RoverMode.LOITER, RoverMode.AUTO, RoverMode.RTL, RoverMode.SMART_RTL})
"""Modes ArduPilot refuses without a position estimate."""


class Autopilot:
    """Rover mode/arming state machine, GUIDED target with timeout, speed/turn-rate PI loops."""

    def __init__(self, ap: AutopilotParams, vp: VehicleParams, h_us: int) -> None:
        if vp.type != "diffdrive":
            raise ValueError(
                f"vehicle.type = {vp.type!r}: the MAVLink autopilot emulates a differential "
                "drive rover only ('diffdrive'); an Ackermann rover is not emulated yet")
        self.ap = ap
        self.vp = vp
        self.h_us = h_us
        self.h_s = h_us * 1e-6
        self.mode = RoverMode.HOLD
        self.armed = False
        self.ready_us = round(ap.position_ready_s * 1e6)
        self.timeout_us = round(ap.guided_timeout_s * 1e6)
        self.target_v_mps = 0.0
        self.target_omega_radps = 0.0
        self.target_us: int | None = None
        """Sim time of the latest accepted GUIDED target [us] (None: no live target)."""
        self.timeout_us_at: int | None = None
        """Sim time the latest guided target timed out [us] (None if it never did)."""
        self.guided_timeouts = 0
        self.timed_out = False
        """The latest guided target timed out and no new one came since."""
        self.targets_accepted = 0
        self.targets_ignored = 0
        self.ref_v_mps = 0.0
        self.ref_omega_radps = 0.0
        self._int_v = 0.0
        self._int_w = 0.0
        self.setpoint_left_mps = 0.0
        self.setpoint_right_mps = 0.0
        self.brake_engaged = True
        """Holding brake engaged, motors off (disarmed, or stopped without a live target)."""
        self._half_track_m = 0.5 * vp.track_width_m
        self._dv = ap.accel_max_mps2 * self.h_s
        self._dw = ap.turn_accel_max_radps2 * self.h_s

    # ------------------------------------------------------------------ state
    def has_position(self, t_us: int) -> bool:
        """True once the autopilot has a position estimate (position_ready_s after boot)."""
        return t_us >= self.ready_us

    @property
    def driving(self) -> bool:
        """True if the wheels are driven (for the battery drain)."""
        return self.setpoint_left_mps != 0.0 or self.setpoint_right_mps != 0.0

    # ------------------------------------------------------------------ commands
    def set_mode(self, t_us: int, custom_mode: int) -> int:
        """Change mode; returns the MAV_RESULT (ACCEPTED, FAILED, UNSUPPORTED)."""
        try:
            mode = RoverMode(int(custom_mode))
        except ValueError:
            return MAV_RESULT_UNSUPPORTED
        if mode in NEEDS_POSITION and not self.has_position(t_us):
            return MAV_RESULT_FAILED
        if mode is not RoverMode.GUIDED:
            self._clear_target()
        self.mode = mode
        return MAV_RESULT_ACCEPTED

    def arm(self, t_us: int, arm: bool, force: bool = False) -> int:
        """Arm or disarm; returns the MAV_RESULT (arming refused without a position estimate)."""
        if not arm:
            self.armed = False
            self._clear_target()
            return MAV_RESULT_ACCEPTED
        if not force and not self.has_position(t_us):
            return MAV_RESULT_FAILED
        self.armed = True
        return MAV_RESULT_ACCEPTED

    def guided_twist(self, t_us: int, v_mps: float, omega_radps: float) -> bool:
        """A GUIDED speed + turn-rate (CCW +) target; False (ignored) outside GUIDED, or NaN."""
        if self.mode is not RoverMode.GUIDED or not (math.isfinite(v_mps)
                                                     and math.isfinite(omega_radps)):
            self.targets_ignored += 1
            return False
        self.target_v_mps = v_mps
        self.target_omega_radps = omega_radps
        self.target_us = t_us
        self.timed_out = False
        self.targets_accepted += 1
        return True

    def _clear_target(self) -> None:
        self.target_v_mps = self.target_omega_radps = 0.0
        self.target_us = None

    # ------------------------------------------------------------------ control tick
    def tick(self, t_us: int, left_rim_mps: float, right_rim_mps: float) -> None:
        """One autopilot tick at t_us [us]: target timeout, slew, PI rate loops, wheel mix."""
        if self.target_us is not None and t_us - self.target_us >= self.timeout_us:
            self._clear_target()
            self.guided_timeouts += 1
            self.timeout_us_at = t_us
            self.timed_out = True
        if not self.armed or self.mode is not RoverMode.GUIDED:
            self._clear_target()
        v_t, w_t = self.target_v_mps, self.target_omega_radps
        if not self.armed:
            self.ref_v_mps = self.ref_omega_radps = self._int_v = self._int_w = 0.0
            self.setpoint_left_mps = self.setpoint_right_mps = 0.0
            self.brake_engaged = True
            return
        self.ref_v_mps = v_ref = slew(self.ref_v_mps, v_t, self._dv)
        self.ref_omega_radps = w_ref = slew(self.ref_omega_radps, w_t, self._dw)
        if v_ref == 0.0 and w_ref == 0.0:
            # stopped (or stopping): no loop windup against a standing vehicle
            self._int_v = self._int_w = 0.0
            self.setpoint_left_mps = self.setpoint_right_mps = 0.0
            # no live GUIDED target (HOLD or another mode, timed out): park on the brake
            self.brake_engaged = self.target_us is None
            return
        self.brake_engaged = False
        half = self._half_track_m
        v_meas = 0.5 * (left_rim_mps + right_rim_mps)
        w_meas = (right_rim_mps - left_rim_mps) / (2.0 * half)
        ap = self.ap
        ev = v_ref - v_meas
        ew = w_ref - w_meas
        v_out = v_ref + ap.speed_kp * ev + ap.speed_ki * self._int_v
        w_out = w_ref + ap.rate_kp * ew + ap.rate_ki * self._int_w
        left = v_out - w_out * half
        right = v_out + w_out * half
        lim = self.vp.max_wheel_speed_mps
        peak = max(abs(left), abs(right))
        if peak > lim:  # saturated: scale both, hold the integrators (anti-windup)
            left *= lim / peak
            right *= lim / peak
        else:
            self._int_v += ev * self.h_s
            self._int_w += ew * self.h_s
        self.setpoint_left_mps = left
        self.setpoint_right_mps = right
