"""The control tick: Measurements -> estimator -> mission -> output stage -> commands.

`DockingController.step(meas, t_s, dt_s)` is the whole controller for one tick; it does no I/O
and reads no clock (t_s and dt_s come from the runner). Per tick:

    1. estimator.process(meas), predict to t_s          -> PoseEstimate (dock frame)
    2. safety: stale required streams (ControllerConfig.streams_required), estimator faults,
       link down, the output stage's own checks (frozen encoders) -> fault_reason
    3. mission.update(...)                              -> desired Twist, phase, reason
    4. the output stage chosen once by the configuration (controller.output_stage): wheels
       (mixer + wheel PI), ackermann (speed + steering) or twist (autopilot vehicles)
    5. a ControllerHeartbeat every heartbeat_period_s (phase, fault code, watchdog clear)

Outputs are the commands to write and a Telemetry record for the log; mission events are
returned as dicts so the log can keep them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any, NamedTuple

from controller.estimator import DockEstimator, PoseEstimate
from controller.mission import DockingMission, MissionOutput
from controller.output_stage import EncoderWatch, make_output_stage
from controller.step_config import ControllerConfig, FaultKind
from controller.types import (
    AckermannCommand,
    Command,
    ControllerHeartbeat,
    DiffDriveCommand,
    Measurements,
    Phase,
    Pose2D,
    VehicleState,
    VehicleStatus,
)

__all__ = ["FAULT_CODES", "ControllerConfig", "DockingController", "EncoderWatch", "FaultKind",
           "StepOutput", "Telemetry"]

_PHASE_NAMES = {p: p.name for p in Phase}
_NUMBERS = re.compile(r"[-+]?\d+(\.\d+)?")
_SAFE_STOP = Phase.SAFE_STOP
_VEHICLE_OK = VehicleState.OK
"""Enum members the tick compares against, looked up once (in CPython 3.11 reading a member
off its Enum class costs about four plain attribute reads)."""
_NO_FAULT = ("", FaultKind.NONE)

FAULT_CODES = {k.name.lower() if k else "": int(k) for k in FaultKind}
"""Fault code sent in the controller heartbeat by kind name ("" = none): FaultKind's values."""


class Telemetry(NamedTuple):
    """One tick's record: time, estimate, mission output, command, safety (SI units)."""

    t_s: float
    dt_s: float
    estimate: PoseEstimate
    mission: MissionOutput
    command: Command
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
        elif isinstance(c, AckermannCommand):
            rec["cmd"] = {"mode": c.mode.name, "speed_mps": c.longitudinal,
                          "steer_rad": c.steer_rad}
        else:
            rec["cmd"] = {"mode": c.mode.name, "v_mps": c.v_mps, "omega_radps": c.omega_radps}
        return rec


def _num(x: float) -> float | None:
    """JSON-safe float (None for inf/nan)."""
    return x if math.isfinite(x) else None


class StepOutput(NamedTuple):
    """What one tick produces: commands to write (in order), telemetry, mission events."""

    commands: tuple[Command | ControllerHeartbeat, ...]
    telemetry: Telemetry
    events: tuple[dict[str, Any], ...]


class DockingController:
    """The whole controller: `step(meas, t_s, dt_s) -> StepOutput`; requests dock()/undock()."""

    def __init__(self, config: ControllerConfig | None = None) -> None:
        """Build estimator, mission and output stage from config (defaults: ControllerConfig())."""
        self.config = cfg = config if config is not None else ControllerConfig()
        self.estimator = DockEstimator(cfg.estimator)
        self.mission = DockingMission(cfg.mission)
        self.output = make_output_stage(cfg)
        self._required = cfg.streams_required
        self._stale_watched = frozenset(self._required) - {"status"}
        self._status_required = "status" in self._required
        self._status_max_age_s = cfg.status_max_age_s
        self._max_pose_range_m = cfg.max_pose_range_m
        self._dock_seen_max_age_s = cfg.dock_seen_max_age_s
        self._dock_stable_count = cfg.dock_stable_count
        self._stop_on_battery_low = cfg.stop_on_battery_low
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
        self._last_in_range = False
        """The latest estimate is initialised and within max_pose_range_m of the dock (a path
        is only ever planned from such a pose: a wild estimate must not size a path plan)."""
        self._dock_pending = False
        self._waiting_for = ""
        self._ages: Mapping[str, float] = {}
        """Stream ages [s] of the latest tick's measurements (for an undock's adoption)."""

    # ------------------------------------------------------------------ requests
    def initialise_pose(self, pose_dock: Pose2D, std_xy_m: float, std_yaw_rad: float) -> None:
        """Give the estimator a prior pose (e.g. from the navigation stack) with its 1-sigma."""
        self.estimator.initialise_pose(pose_dock, std_xy_m, std_yaw_rad)

    def request_dock(self) -> str:
        """Ask to dock: starts once every required stream has been received (no-op if docked)."""
        if self.mission.phase == Phase.IDLE:
            self._dock_pending = True
            return f"docking starts once {', '.join(self._required)} have been received"
        return self.mission.dock().reason

    def request_undock(self) -> tuple[bool, str]:
        """Ask the mission to undock; (accepted, reason). In IDLE the vehicle is first adopted as
        DOCKED (mission.adopt_docked) from the latest tick: refused unless every required
        stream arrived, the vehicle reports dock contact or charging, and a measured pose
        (a stable dock pose, or the local position) lies within the docked tolerances."""
        if self.mission.phase == Phase.IDLE:
            pose, contact, missing = self._docked_evidence()
            r = self.mission.adopt_docked(pose, contact_docked=contact, missing=missing)
            if not r.accepted:  # "undock refused: not docked (phase IDLE); adopt refused: ..."
                return False, f"{self.mission.undock().reason}; {r.reason}"
        r = self.mission.undock()
        return r.accepted, r.reason

    def _docked_evidence(self) -> tuple[Pose2D | None, bool, str]:
        """(measured pose estimate or None, dock contact or charging, required streams not
        received yet) of the latest tick. A pose is measured once a stable dock pose, or the
        autopilot's local position (with the dock's local pose), has been fused: a prior
        alone is not evidence of where the vehicle stands."""
        est, status, cfg = self._last_estimate, self._status, self.config
        missing = [n for n in self._required if not math.isfinite(self._ages.get(n, math.inf))]
        pose = None
        if est is not None and self._last_in_range and (
                est.local_pose_updates > 0 or (est.dock_streak >= cfg.dock_stable_count
                                               and est.dock_age_s <= cfg.dock_seen_max_age_s)):
            pose = est.pose_dock
        contact = status is not None and (status.dock_contact or status.charging)
        return pose, contact, ", ".join(missing)

    # ------------------------------------------------------------------ the tick
    def _fault_reason(self, meas: Measurements, est: PoseEstimate,
                      in_range: bool) -> tuple[str, FaultKind]:
        """(fault text, fault kind) from staleness, link health, estimator faults, battery;
        in_range: the estimate is initialised and within max_pose_range_m (_last_in_range)."""
        status_stale = self._status_required and meas.ages_s.get("status", math.inf) > (
            self._status_max_age_s
        )
        if status_stale or not self._stale_watched.isdisjoint(est.stale):
            stale = [s for s in est.stale if s in self._stale_watched]
            if status_stale:
                stale.append("status")
            if stale:
                return "stale measurements: " + ", ".join(stale), FaultKind.STALE
        if not meas.health.up:
            return f"link down: {meas.health.detail or 'no detail'}", FaultKind.LINK
        if est.faults:
            return "estimator fault: " + "; ".join(est.faults), FaultKind.ESTIMATOR
        if est.initialised and not in_range:
            d = math.hypot(est.pose_dock.x_m, est.pose_dock.y_m)
            return (f"pose estimate {d:.3g} m from the dock: beyond max_pose_range_m="
                    f"{self.config.max_pose_range_m:g}", FaultKind.ESTIMATOR)
        status = self._status
        if (self._stop_on_battery_low and status is not None and status.battery_low
                and not status.charging):
            return f"vehicle battery low ({status.battery_v:.2f} V)", FaultKind.VEHICLE
        return _NO_FAULT

    def _start_when_streams_arrived(self, meas: Measurements) -> None:
        """A pending dock() starts once every required stream has been received."""
        missing = [n for n in self._required if not math.isfinite(meas.ages_s.get(n, math.inf))]
        if missing:
            self._waiting_for = "waiting for first measurements: " + ", ".join(missing)
        else:
            self._dock_pending = False
            self._waiting_for = ""
            self.mission.dock()

    def step(self, meas: Measurements, t_s: float, dt_s: float) -> StepOutput:
        """Run one control tick at t_s [s] (dt_s [s] since the previous one)."""
        estimator = self.estimator
        estimator.process(meas)
        estimator.predict_to(t_s)
        self._ages = meas.ages_s
        est = estimator.estimate(t_s)
        if meas.status:
            self._status = meas.status[-1]
        status = self._status
        p = est.pose_dock
        self._last_in_range = in_range = est.initialised and (
            math.hypot(p.x_m, p.y_m) <= self._max_pose_range_m)
        fault, kind = self._fault_reason(meas, est, in_range)
        stage_fault = self.output.check(meas, t_s)
        if stage_fault:
            fault = f"{fault}; {stage_fault}" if fault else stage_fault
            kind = kind or FaultKind.ESTIMATOR
        if self._dock_pending:
            self._start_when_streams_arrived(meas)
        vstate = status.state if status is not None else _VEHICLE_OK
        delay = estimator.delay
        out = self.mission.update(  # positional (a keyword call costs more): see update()
            t_s,
            delay.predict(p) if in_range else None,  # the pose predicted over the loop delay
            est.dock_age_s <= self._dock_seen_max_age_s,  # dock_seen
            est.dock_streak >= self._dock_stable_count,  # dock_stable
            vstate,  # vehicle_state
            status is not None and status.dock_contact,  # contact_docked
            fault,  # fault_reason
            est.v_mps,  # speed_mps
        )
        if vstate != _VEHICLE_OK and not kind:
            kind = FaultKind.VEHICLE
        twist = out.twist
        delay.record_command(twist.v_mps, twist.omega_radps, dt_s)
        cmd = self.output.command(out, est, dt_s)
        if t_s >= self._next_heartbeat:
            self._next_heartbeat = t_s + self.config.heartbeat_period_s - 1e-9
            commands: tuple[Any, ...] = (
                cmd, ControllerHeartbeat(out.phase, int(kind), out.clear_watchdog))
        else:
            commands = (cmd,)
        name = self._book(out, est, dt_s)
        events = tuple({"event": e, "phase": name, "reason": out.reason}
                       for e in out.events) if out.events else ()
        return StepOutput(commands, Telemetry(t_s, dt_s, est, out, cmd, fault), events)

    def _book(self, out: MissionOutput, est: PoseEstimate, dt_s: float) -> str:
        """Bookkeeping for the run summary (phase times, safe-stop reasons); the phase name."""
        phase = out.phase
        name = _PHASE_NAMES[phase]
        times = self._phase_times
        times[name] = times.get(name, 0.0) + dt_s
        if phase == _SAFE_STOP:
            if self._last_phase != _SAFE_STOP:
                self._stop_reasons = []
                self._stop_keys = set()
                self._safe_stops.append(self._stop_reasons)
            key = _NUMBERS.sub("#", out.reason)  # "rejected 11 samples" == "rejected 12 ..."
            if out.reason and key not in self._stop_keys:
                self._stop_keys.add(key)
                self._stop_reasons.append(out.reason)
        self._last_phase = phase
        self._last_out = out
        self._last_estimate = est
        return name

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
