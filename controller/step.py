"""The control tick: Measurements -> estimator -> mission -> mixer + limits -> commands.

`DockingController.step(meas, t_s, dt_s)` is the whole controller for one tick; it does no I/O
and reads no clock (t_s and dt_s come from the runner). Per tick:

    1. estimator.process(meas), predict to t_s          -> PoseEstimate (dock frame)
    2. safety: stale odometry/IMU/status, estimator faults, link down -> fault_reason
    3. mission.update(...)                              -> desired Twist, phase, reason
    4. diff drive: DiffDriveMixer (curvature-keeping saturation), then a wheel acceleration
       limit (so a stop always decelerates within accel_limit_mps2);
       car: speed setpoint (acceleration-limited) + steering angle from the mission
    5. a ControllerHeartbeat every heartbeat_period_s (phase, fault code, watchdog clear)

Outputs are the commands to write and a Telemetry record for the log; mission events are
returned as dicts so the log can keep them.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field
from typing import Any

from controller.estimator import DockEstimator, EstimatorParams, PoseEstimate
from controller.longitudinal import PIController, PIParams
from controller.mission import ACKERMANN, DIFF_DRIVE, DockingMission, MissionOutput, MissionParams
from controller.mixers import AckermannMixer, DiffDriveMixer
from controller.types import (
    AckermannCommand,
    ControllerHeartbeat,
    DiffDriveCommand,
    DriveMode,
    Measurements,
    Phase,
    Pose2D,
    Twist,
    VehicleState,
    VehicleStatus,
    WheelSpeeds,
)

_PHASE_NAMES = {p: p.name for p in Phase}
_NUMBERS = re.compile(r"[-+]?\d+(\.\d+)?")

FAULT_CODES = {"": 0, "stale": 1, "estimator": 2, "link": 3, "vehicle": 4, "no_estimate": 5}
"""Fault code sent in the controller heartbeat (0 = none)."""


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Controller configuration (SI units): vehicle geometry and limits, rate, sub-parameters.

    vehicle: "diffdrive" | "ackermann"; rate_hz: control rate [Hz]; track_width_m,
    wheel_radius_m, ticks_per_rev: nominal odometry geometry; wheelbase_m, steer_limit_rad: car
    geometry; max_wheel_speed_mps [m/s]: mixer saturation; accel_limit_mps2 [m/s^2]: command
    slew limit; status_max_age_s [s]: vehicle status older than this is a fault;
    dock_seen_max_age_s [s]: a dock detection this recent counts as "seen"; dock_stable_count:
    consecutive accepted dock poses for a "stable" detection; heartbeat_period_s [s];
    encoder_frozen_after_s [s], encoder_frozen_min_speed_mps [m/s]: a wheel commanded at least
    this fast whose encoder counter has not moved for this long is a frozen-encoder fault;
    wheel_kp [-], wheel_ki_per_s [1/s]: the PI wheel-speed loop (diff drive) around the vehicle's
    own motor loop, with the desired speed as feed-forward: it removes what a stiff-less motor
    loop loses on a slope or at the dock spring, and pushes through the motor deadband.
    """

    vehicle: str = DIFF_DRIVE
    rate_hz: float = 100.0
    track_width_m: float = 0.5
    wheel_radius_m: float = 0.1
    ticks_per_rev: int = 4096
    wheelbase_m: float = 0.6
    steer_limit_rad: float = math.radians(30.0)
    max_wheel_speed_mps: float = 1.0
    accel_limit_mps2: float = 1.0
    status_max_age_s: float = 0.5
    dock_seen_max_age_s: float = 0.3
    dock_stable_count: int = 5
    heartbeat_period_s: float = 0.1
    encoder_frozen_after_s: float = 0.3
    encoder_frozen_min_speed_mps: float = 0.05
    wheel_kp: float = 0.3
    wheel_ki_per_s: float = 4.0
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    mission: MissionParams = field(default_factory=MissionParams)

    def __post_init__(self) -> None:
        """Validate; errors name the field, the value and the expected range."""
        if self.vehicle not in (DIFF_DRIVE, ACKERMANN):
            raise ValueError(f"vehicle={self.vehicle!r}: expected 'diffdrive' or 'ackermann'")
        if self.mission.vehicle != self.vehicle:
            raise ValueError(f"mission.vehicle={self.mission.vehicle!r}: expected "
                             f"{self.vehicle!r} (the controller's vehicle)")
        checks = {
            "rate_hz": (1.0, 1000.0), "track_width_m": (0.01, 10.0),
            "wheel_radius_m": (0.005, 5.0), "wheelbase_m": (0.01, 20.0),
            "steer_limit_rad": (0.01, 1.5), "max_wheel_speed_mps": (0.01, 50.0),
            "accel_limit_mps2": (0.01, 50.0), "status_max_age_s": (0.01, 60.0),
            "dock_seen_max_age_s": (0.01, 60.0), "heartbeat_period_s": (0.01, 10.0),
            "encoder_frozen_after_s": (0.05, 60.0), "encoder_frozen_min_speed_mps": (0.001, 10.0),
            "wheel_kp": (0.0, 10.0), "wheel_ki_per_s": (0.0, 100.0),
        }
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name}={v!r}: expected a number in [{lo:g}, {hi:g}]")
        for name in ("ticks_per_rev", "dock_stable_count"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"{name}={v!r}: expected an integer >= 1")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of the whole configuration (for the log's /config record)."""
        return _jsonable(asdict(self))


def _jsonable(x: Any) -> Any:
    """Turn nested dataclass dicts into JSON-ready values (inf/nan -> str)."""
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, int | float | str | bool) or x is None:
        return x
    return str(x)


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One tick's record: time, estimate, mission output, command, safety (SI units)."""

    t_s: float
    dt_s: float
    estimate: PoseEstimate
    mission: MissionOutput
    command: DiffDriveCommand | AckermannCommand
    fault_reason: str

    @property
    def phase(self) -> Phase:
        """Mission phase after this tick."""
        return self.mission.phase

    def to_record(self) -> dict[str, Any]:
        """Flat JSON-ready dict for the log (the /tick topic) and the plot."""
        e, m, c = self.estimate, self.mission, self.command
        p = e.pose_dock
        rec: dict[str, Any] = {
            "t_s": self.t_s,
            "phase": m.phase.name,
            "est": {"x_m": p.x_m, "y_m": p.y_m, "yaw_rad": p.yaw_rad, "v_mps": e.v_mps,
                    "omega_radps": e.omega_radps, "gyro_bias_radps": e.gyro_bias_radps,
                    "std_x_m": e.std_x_m, "std_y_m": e.std_y_m, "std_yaw_rad": e.std_yaw_rad,
                    "valid": e.initialised, "nis_last": _num(e.nis_last),
                    "outliers_rejected": e.outliers_rejected, "dock_age_s": _num(e.dock_age_s)},
            "twist": {"v_mps": m.twist.v_mps, "omega_radps": m.twist.omega_radps},
            "fault": self.fault_reason,
            "reason": m.reason,
            "retries": m.retries,
        }
        if isinstance(c, DiffDriveCommand):
            rec["cmd"] = {"mode": c.mode.name, "left_mps": c.left_mps, "right_mps": c.right_mps}
        else:
            rec["cmd"] = {"mode": c.mode.name, "speed_mps": c.longitudinal,
                          "steer_rad": c.steer_rad}
        return rec


def _num(x: float) -> float | None:
    """JSON-safe float (None for inf/nan)."""
    return x if math.isfinite(x) else None


@dataclass(frozen=True, slots=True)
class StepOutput:
    """What one tick produces: commands to write (in order), telemetry, mission events."""

    commands: tuple[DiffDriveCommand | AckermannCommand | ControllerHeartbeat, ...]
    telemetry: Telemetry
    events: tuple[dict[str, Any], ...]


def _slew(target: float, current: float, max_step: float) -> float:
    """Move current towards target by at most max_step (same units)."""
    d = target - current
    if d > max_step:
        return current + max_step
    if d < -max_step:
        return current - max_step
    return target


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
        ticks = self._ticks
        changed = self._changed_t
        for o in meas.odometry:
            self._last_t = o.t_s
            if o.left_ticks != ticks[0]:
                ticks[0] = o.left_ticks
                changed[0] = o.t_s
            if o.right_ticks != ticks[1]:
                ticks[1] = o.right_ticks
                changed[1] = o.t_s
        frozen = []
        cmd_since = self._cmd_since
        for i in (0, 1):
            if abs(commanded_mps[i]) < self.min_speed_mps:
                cmd_since[i] = None
                continue
            since_cmd = cmd_since[i]
            if since_cmd is None:
                cmd_since[i] = since_cmd = t_s
            since = max(since_cmd, changed[i])
            # judged on samples that keep arriving (no odometry at all is staleness instead)
            if ticks[i] is not None and self._last_t - since >= self.after_s:
                frozen.append(f"{('left', 'right')[i]} wheel encoder frozen: counter unchanged "
                              f"for more than {self.after_s:g} s while commanded to move")
        return "; ".join(frozen) if frozen else ""


class DockingController:
    """The whole controller: `step(meas, t_s, dt_s) -> StepOutput`; requests dock()/undock()."""

    def __init__(self, config: ControllerConfig | None = None) -> None:
        """Build estimator, mission and mixer from config (defaults: ControllerConfig())."""
        self.config = cfg = config if config is not None else ControllerConfig()
        self.estimator = DockEstimator(cfg.estimator)
        self.mission = DockingMission(cfg.mission)
        self.is_car = cfg.vehicle == ACKERMANN
        self._encoders = EncoderWatch(cfg.encoder_frozen_after_s,
                                      cfg.encoder_frozen_min_speed_mps)
        self._diff_mixer = DiffDriveMixer(cfg.track_width_m, cfg.max_wheel_speed_mps)
        self._car_mixer = AckermannMixer(cfg.wheelbase_m, cfg.steer_limit_rad)
        self._wheels = WheelSpeeds(0.0, 0.0)
        wheel_pi = PIParams(k_p=cfg.wheel_kp, k_i=cfg.wheel_ki_per_s, k_ff=1.0,
                            u_min=-cfg.max_wheel_speed_mps, u_max=cfg.max_wheel_speed_mps,
                            rate_max=cfg.accel_limit_mps2)
        self._wheel_pi = (PIController(wheel_pi), PIController(wheel_pi))
        self._speed = 0.0
        self._status: VehicleStatus | None = None
        self._next_heartbeat = -math.inf
        self._phase_times: dict[str, float] = {}
        self._safe_stops: list[list[str]] = []
        """Reasons seen during each safe stop, in order (a stop may have several)."""
        self._stop_reasons: list[str] = []
        self._stop_keys: set[str] = set()
        """Reasons of the current safe stop, with their numbers blanked (for de-duplication)."""
        self._last_phase = Phase.IDLE
        self._last_out: MissionOutput | None = None
        self._last_estimate: PoseEstimate | None = None
        self._dock_pending = False
        self._waiting_for = ""
        self._required = ("odometry", "imu", "status") + (("steering",) if self.is_car else ())

    # ------------------------------------------------------------------ requests
    def initialise_pose(self, pose_dock: Pose2D, std_xy_m: float, std_yaw_rad: float) -> None:
        """Give the estimator a prior pose (e.g. from the navigation stack) with its 1-sigma."""
        self.estimator.initialise_pose(pose_dock, std_xy_m, std_yaw_rad)

    def request_dock(self) -> str:
        """Ask to dock: starts once every required stream has been received (no-op if docked)."""
        if self.mission.phase == Phase.IDLE:
            self._dock_pending = True
            return "docking starts once odometry, IMU and status have been received"
        return self.mission.dock().reason

    def request_undock(self) -> tuple[bool, str]:
        """Ask the mission to undock; (accepted, reason): refused unless docked."""
        r = self.mission.undock()
        return r.accepted, r.reason

    # ------------------------------------------------------------------ the tick
    def _fault_reason(self, meas: Measurements, est: PoseEstimate, t_s: float) -> tuple[str, str]:
        """(fault text, fault kind) from staleness, estimator faults, link health; "" if none."""
        stale = [s for s in est.stale if s in ("odometry", "imu", "steering")]
        status_age = meas.ages_s.get("status", math.inf)
        if status_age > self.config.status_max_age_s:
            stale.append("status")
        if stale:
            return "stale measurements: " + ", ".join(stale), "stale"
        if not meas.health.up:
            return f"link down: {meas.health.detail or 'no detail'}", "link"
        if est.faults:
            return "estimator fault: " + "; ".join(est.faults), "estimator"
        return "", ""

    def step(self, meas: Measurements, t_s: float, dt_s: float) -> StepOutput:
        """Run one control tick at t_s [s] (dt_s [s] since the previous one)."""
        cfg = self.config
        self.estimator.process(meas)
        self.estimator.predict_to(t_s)
        est = self.estimator.estimate(t_s)
        if meas.status:
            self._status = meas.status[-1]
        status = self._status
        fault, kind = self._fault_reason(meas, est, t_s)
        commanded = ((self._speed, self._speed) if self.is_car
                     else (self._wheels.left_mps, self._wheels.right_mps))
        frozen = self._encoders.update(meas, commanded, t_s)
        if frozen:
            fault = f"{fault}; {frozen}" if fault else frozen
            kind = kind or "estimator"
        pose = est.pose_dock if est.initialised else None
        if self._dock_pending:
            missing = [n for n in self._required
                       if not math.isfinite(meas.ages_s.get(n, math.inf))]
            if missing:
                self._waiting_for = "waiting for first measurements: " + ", ".join(missing)
            else:
                self._dock_pending = False
                self._waiting_for = ""
                self.mission.dock()
        vstate = status.state if status is not None else VehicleState.OK
        out = self.mission.update(
            t_s,
            pose,
            dock_seen=est.dock_age_s <= cfg.dock_seen_max_age_s,
            dock_stable=est.dock_streak >= cfg.dock_stable_count,
            vehicle_state=vstate,
            contact_docked=bool(status and status.dock_contact),
            fault_reason=fault,
            speed_mps=est.v_mps,
        )
        if vstate != VehicleState.OK and not kind:
            kind = "vehicle"
        w = self._wheels
        tw = out.twist
        moving = tw.v_mps != 0.0 or tw.omega_radps != 0.0  # e.g. a scan in place while waiting
        mode = DriveMode.DRIVE if (moving or w.left_mps != 0.0 or w.right_mps != 0.0
                                   or self._speed != 0.0) else DriveMode.IDLE
        cmd: DiffDriveCommand | AckermannCommand
        if self.is_car:
            self._speed = _slew(out.twist.v_mps, self._speed, cfg.accel_limit_mps2 * dt_s)
            steer = out.steer_rad if out.steer_rad is not None else \
                self._car_mixer.mix(out.twist).steer_rad
            cmd = AckermannCommand(mode, self._speed, steer, True)
        else:
            self._wheels = self._wheel_loop(tw, est, moving, dt_s)
            cmd = DiffDriveCommand(mode, self._wheels.left_mps, self._wheels.right_mps)

        commands: list[Any] = [cmd]
        if t_s >= self._next_heartbeat:
            self._next_heartbeat = t_s + cfg.heartbeat_period_s - 1e-9
            commands.append(ControllerHeartbeat(out.phase, FAULT_CODES.get(kind, 0),
                                                out.clear_watchdog))
        # bookkeeping for the run summary
        name = _PHASE_NAMES[out.phase]
        self._phase_times[name] = self._phase_times.get(name, 0.0) + dt_s
        if out.phase == Phase.SAFE_STOP:
            if self._last_phase != Phase.SAFE_STOP:
                self._stop_reasons = []
                self._stop_keys = set()
                self._safe_stops.append(self._stop_reasons)
            key = _NUMBERS.sub("#", out.reason)  # "rejected 11 samples" == "rejected 12 ..."
            if out.reason and key not in self._stop_keys:
                self._stop_keys.add(key)
                self._stop_reasons.append(out.reason)
        self._last_phase = out.phase
        self._last_out = out
        self._last_estimate = est
        events = tuple({"event": e, "phase": name, "reason": out.reason}
                       for e in out.events) if out.events else ()
        tel = Telemetry(t_s, dt_s, est, out, cmd, fault)
        return StepOutput(tuple(commands), tel, events)

    def _wheel_loop(self, twist: Twist, est: PoseEstimate, moving: bool,
                    dt_s: float) -> WheelSpeeds:
        """Wheel setpoints [m/s]: mixer, then a PI loop on the estimated wheel speeds.

        A zero twist (moving False): ramp to zero at the acceleration limit, integrators reset.
        """
        w = self._wheels
        pl, pr = self._wheel_pi
        if not moving:
            max_dv = self.config.accel_limit_mps2 * dt_s
            out = WheelSpeeds(_slew(0.0, w.left_mps, max_dv), _slew(0.0, w.right_mps, max_dv))
            pl.reset(out.left_mps)
            pr.reset(out.right_mps)
            return out
        target_l, target_r = self._diff_mixer.mix_lr(twist.v_mps, twist.omega_radps)
        half_b = 0.5 * self.config.track_width_m
        v = est.v_mps
        w_half = est.omega_radps * half_b
        ul = pl.step_output(target_l, v - w_half, dt_s)
        ur = pr.step_output(target_r, v + w_half, dt_s)
        return WheelSpeeds(ul, ur)

    # ------------------------------------------------------------------ summary
    def summary(self) -> dict[str, Any]:
        """Run summary the controller can know without ground truth (estimated errors)."""
        out, est = self._last_out, self._last_estimate
        d: dict[str, Any] = {
            "docked": bool(out and out.docked),
            "phase": out.phase.name if out else Phase.IDLE.name,
            "reason": self._waiting_for or (out.reason if out else ""),
            "retries": out.retries if out else 0,
            "direction_changes": out.direction_changes if out else 0,
            "phase_times_s": dict(self._phase_times),
            "safe_stops": [" -> ".join(r) for r in self._safe_stops],
            "outliers_rejected": est.outliers_rejected if est else 0,
        }
        if est is not None and est.initialised:
            p = est.pose_dock
            d["est_final_position_error_m"] = math.hypot(p.x_m, p.y_m)
            d["est_final_lateral_error_m"] = abs(p.y_m)
            d["est_final_heading_error_deg"] = abs(math.degrees(p.yaw_rad))
        return d
