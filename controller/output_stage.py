"""Output stages: the mission's Twist -> the vehicle's command, chosen once by configuration.

    WheelsStage     differential drive on CAN: DiffDriveMixer (curvature-keeping saturation),
                    a PI loop per wheel on the estimated wheel speeds, a wheel acceleration
                    limit on a stop, and the frozen-encoder watch -> DiffDriveCommand
    AckermannStage  car on CAN: acceleration-limited speed setpoint + the mission's steering
                    angle (AckermannMixer when it has none), encoder watch -> AckermannCommand
    TwistStage      an autopilot closes its own wheel/steering loops (MAVLink): the twist is
                    limited in |v|, |omega| (one common factor, the curvature is kept) and in
                    acceleration -> TwistCommand; zero at once in SAFE_STOP / ABORTED

Each stage: check(meas, t_s) -> fault text ("" if none), before the mission runs, and
command(out, est, dt_s) -> Command, after it. The mission is the same for all three.
"""

from __future__ import annotations

import math
from typing import Protocol

from controller.estimator import PoseEstimate
from controller.longitudinal import PIController, PIParams
from controller.mission_types import MissionOutput
from controller.mixers import AckermannMixer, DiffDriveMixer
from controller.pose_regulator import saturate_twist
from controller.step_config import ControllerConfig
from controller.types import (
    AckermannCommand,
    Command,
    DiffDriveCommand,
    DriveMode,
    Measurements,
    Phase,
    TwistCommand,
)

_STOP_PHASES = frozenset({Phase.SAFE_STOP, Phase.ABORTED})
"""Phases in which the twist stage commands zero at once (the autopilot brakes itself)."""
_DRIVE, _IDLE = DriveMode.DRIVE, DriveMode.IDLE
"""Enum members every command picks from, looked up once (in CPython 3.11 reading a member
off its Enum class costs about four plain attribute reads)."""


def slew(target: float, current: float, max_step: float) -> float:
    """Move current towards target by at most max_step (same units)."""
    d = target - current
    if d > max_step:
        return current + max_step
    if d < -max_step:
        return current - max_step
    return target


class OutputStage(Protocol):
    """Turns the mission's output into the vehicle's command."""

    def check(self, meas: Measurements, t_s: float) -> str:
        """Faults the stage sees in this tick's measurements ("" if none)."""
        ...

    def command(self, out: MissionOutput, est: PoseEstimate, dt_s: float) -> Command:
        """This tick's command for the mission output out (dt_s [s] since the last tick)."""
        ...


class EncoderWatch:
    """Detects a frozen wheel encoder: commanded to move, counter unchanged for too long."""

    __slots__ = ("after_s", "min_speed_mps", "_ticks", "_changed_t", "_cmd_since", "_last_t")

    def __init__(self, after_s: float, min_speed_mps: float) -> None:
        """after_s [s]: how long unchanged; min_speed_mps [m/s]: commanded speed that counts."""
        self.after_s = after_s
        self.min_speed_mps = min_speed_mps
        self._ticks: list[int | None] = [None, None]
        self._changed_t = [-math.inf, -math.inf]
        self._cmd_since: list[float | None] = [None, None]
        self._last_t = -math.inf

    def update(self, meas: Measurements, commanded_mps: tuple[float, float], t_s: float) -> str:
        """Feed this tick's odometry and the wheel speeds commanded so far; "" or a fault text."""
        changed = self._changed_t
        odometry = meas.odometry
        if odometry:
            ticks = self._ticks
            for o in odometry:
                if o.left_ticks != ticks[0]:
                    ticks[0] = o.left_ticks
                    changed[0] = o.t_s
                if o.right_ticks != ticks[1]:
                    ticks[1] = o.right_ticks
                    changed[1] = o.t_s
            self._last_t = odometry[-1].t_s
        frozen = ""
        cmd_since = self._cmd_since
        min_speed, last_t = self.min_speed_mps, self._last_t
        for i in (0, 1):
            if abs(commanded_mps[i]) < min_speed:
                cmd_since[i] = None
                continue
            since = cmd_since[i]
            if since is None:
                cmd_since[i] = since = t_s
            if changed[i] > since:
                since = changed[i]
            # judged on samples that keep arriving (no odometry at all is staleness instead:
            # until the first sample last_t is -inf, so nothing is frozen)
            if last_t - since >= self.after_s:
                frozen += (f"{'; ' if frozen else ''}{('left', 'right')[i]} wheel encoder frozen:"
                           f" counter unchanged for more than {self.after_s:g} s while commanded"
                           " to move")
        return frozen


class WheelsStage:
    """Differential drive on CAN: mixer + wheel PI + encoder watch -> DiffDriveCommand."""

    def __init__(self, cfg: ControllerConfig) -> None:
        """Mixer, PI loops and encoder watch from cfg."""
        self._accel_mps2 = cfg.accel_limit_mps2
        self._half_track_m = 0.5 * cfg.track_width_m
        self._mixer = DiffDriveMixer(cfg.track_width_m, cfg.max_wheel_speed_mps)
        self._encoders = EncoderWatch(cfg.encoder_frozen_after_s, cfg.encoder_frozen_min_speed_mps)
        wheel_pi = PIParams(k_p=cfg.wheel_kp, k_i=cfg.wheel_ki_per_s, k_ff=1.0,
                            u_min=-cfg.max_wheel_speed_mps, u_max=cfg.max_wheel_speed_mps,
                            rate_max=cfg.accel_limit_mps2)
        self._pi = (PIController(wheel_pi), PIController(wheel_pi))
        self.left_mps = 0.0
        """Left wheel speed commanded last [m/s]."""
        self.right_mps = 0.0
        """Right wheel speed commanded last [m/s]."""

    def check(self, meas: Measurements, t_s: float) -> str:
        """Frozen-encoder fault against the wheel speeds commanded so far."""
        return self._encoders.update(meas, (self.left_mps, self.right_mps), t_s)

    def command(self, out: MissionOutput, est: PoseEstimate, dt_s: float) -> DiffDriveCommand:
        """Wheel setpoints [m/s]: mixer, then a PI loop on the estimated wheel speeds.

        A zero twist: ramp to zero at the acceleration limit, integrators reset.
        """
        tw = out.twist
        moving = tw.v_mps != 0.0 or tw.omega_radps != 0.0  # e.g. a scan in place while waiting
        mode = _DRIVE if (moving or self.left_mps != 0.0 or self.right_mps != 0.0) else _IDLE
        pl, pr = self._pi
        if moving:
            target_l, target_r = self._mixer.mix_lr(tw.v_mps, tw.omega_radps)
            w_half = est.omega_radps * self._half_track_m
            v = est.v_mps
            self.left_mps = left = pl.step_output(target_l, v - w_half, dt_s)
            self.right_mps = right = pr.step_output(target_r, v + w_half, dt_s)
        else:
            max_dv = self._accel_mps2 * dt_s
            self.left_mps = left = slew(0.0, self.left_mps, max_dv)
            self.right_mps = right = slew(0.0, self.right_mps, max_dv)
            pl.reset(left)
            pr.reset(right)
        return DiffDriveCommand(mode, left, right)


class AckermannStage:
    """Car on CAN: acceleration-limited speed + steering angle -> AckermannCommand."""

    def __init__(self, cfg: ControllerConfig) -> None:
        """Steering mixer and encoder watch from cfg."""
        self._accel_mps2 = cfg.accel_limit_mps2
        self._mixer = AckermannMixer(cfg.wheelbase_m, cfg.steer_limit_rad)
        self._encoders = EncoderWatch(cfg.encoder_frozen_after_s, cfg.encoder_frozen_min_speed_mps)
        self.speed_mps = 0.0

    def check(self, meas: Measurements, t_s: float) -> str:
        """Frozen-encoder fault against the speed commanded so far (both wheels)."""
        return self._encoders.update(meas, (self.speed_mps, self.speed_mps), t_s)

    def command(self, out: MissionOutput, est: PoseEstimate, dt_s: float) -> AckermannCommand:
        """Speed setpoint slewed at the acceleration limit; the mission's steering angle."""
        tw = out.twist
        moving = tw.v_mps != 0.0 or tw.omega_radps != 0.0
        mode = _DRIVE if (moving or self.speed_mps != 0.0) else _IDLE
        self.speed_mps = slew(tw.v_mps, self.speed_mps, self._accel_mps2 * dt_s)
        steer = out.steer_rad if out.steer_rad is not None else self._mixer.mix(tw).steer_rad
        return AckermannCommand(mode, self.speed_mps, steer, True)


class TwistStage:
    """Autopilot vehicle: limited body twist -> TwistCommand (no mixer, no wheel loop)."""

    def __init__(self, cfg: ControllerConfig) -> None:
        """Speed, yaw-rate and acceleration limits from cfg."""
        self._v_max_mps = cfg.twist_max_speed_mps
        self._omega_max_radps = cfg.twist_max_yaw_rate_radps
        self._accel_mps2 = cfg.accel_limit_mps2
        self._yaw_accel_radps2 = cfg.twist_yaw_accel_limit_radps2
        self.v_mps = 0.0
        self.omega_radps = 0.0

    def check(self, meas: Measurements, t_s: float) -> str:
        """The autopilot watches its own wheels: nothing to check here."""
        return ""

    def command(self, out: MissionOutput, est: PoseEstimate, dt_s: float) -> TwistCommand:
        """Saturate (common factor), then slew v and omega; zero at once in a stop phase."""
        if out.phase in _STOP_PHASES:
            self.v_mps = self.omega_radps = 0.0
            return TwistCommand(_IDLE, 0.0, 0.0)
        tw = out.twist
        v, omega, _ = saturate_twist(tw.v_mps, tw.omega_radps, self._v_max_mps,
                                     self._omega_max_radps)
        self.v_mps = v = slew(v, self.v_mps, self._accel_mps2 * dt_s)
        self.omega_radps = omega = slew(omega, self.omega_radps, self._yaw_accel_radps2 * dt_s)
        mode = _DRIVE if (v != 0.0 or omega != 0.0) else _IDLE
        return TwistCommand(mode, v, omega)


STAGES: dict[str, type[WheelsStage] | type[AckermannStage] | type[TwistStage]] = {
    "wheels": WheelsStage,
    "ackermann": AckermannStage,
    "twist": TwistStage,
}
"""The output stage class of each ControllerConfig.output_stage."""


def make_output_stage(cfg: ControllerConfig) -> OutputStage:
    """The output stage cfg asks for (cfg.output_stage)."""
    return STAGES[cfg.output_stage](cfg)
