"""Controller configuration (declared with controller.params) and the heartbeat fault kinds.

The output stage (controller.output_stage) is chosen by `output`: "wheels" (differential drive
on CAN: mixer + wheel PI + encoder watch), "ackermann" (car on CAN: speed + steering) or
"twist" (an autopilot closes its own loops: limited body twist, e.g. a MAVLink rover); "auto"
picks wheels or ackermann from `vehicle`. `required_streams` (None: by output stage) names the
measurement streams that must arrive before docking starts and whose staleness stops it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from enum import IntEnum
from typing import Any

from controller.estimator import EstimatorParams
from controller.mission_params import ACKERMANN, DIFF_DRIVE, VEHICLES, MissionParams
from controller.params import choice, flag, integer, number, validate
from controller.types import STREAMS

OUTPUTS = ("auto", "wheels", "ackermann", "twist")
"""Values of ControllerConfig.output."""

REQUIRED_STREAMS = {
    "wheels": ("odometry", "imu", "status"),
    "ackermann": ("odometry", "imu", "status", "steering"),
    "twist": ("imu", "body_velocity", "status"),
}
"""Default ControllerConfig.required_streams of each output stage."""


class FaultKind(IntEnum):
    """Fault code sent in the controller heartbeat (0 = none)."""

    NONE = 0
    STALE = 1
    ESTIMATOR = 2
    LINK = 3
    VEHICLE = 4
    NO_ESTIMATE = 5


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Controller configuration (SI units): vehicle geometry and limits, rate, sub-parameters.

    Each scalar's range, unit and meaning are in its declaration (controller.params.describe).
    wheel_kp / wheel_ki_per_s: the PI wheel-speed loop (wheels output) around the vehicle's own
    motor loop, with the desired speed as feed-forward: it removes what a stiff-less motor loop
    loses on a slope or at the dock spring, and pushes through the motor deadband.
    """

    vehicle: str = choice(DIFF_DRIVE, VEHICLES, "vehicle kind")
    rate_hz: float = number(100.0, 1.0, 1000.0, "Hz", "control rate")
    track_width_m: float = number(0.5, 0.01, 10.0, "m", "nominal track width (odometry)")
    wheel_radius_m: float = number(0.1, 0.005, 5.0, "m", "nominal wheel radius (odometry)")
    ticks_per_rev: int = integer(4096, 1, 2**31 - 1, "encoder ticks per wheel revolution")
    wheelbase_m: float = number(0.6, 0.01, 20.0, "m", "car wheelbase")
    steer_limit_rad: float = number(math.radians(30.0), 0.01, 1.5, "rad", "car steering limit")
    max_wheel_speed_mps: float = number(1.0, 0.01, 50.0, "m/s", "wheel mixer saturation")
    accel_limit_mps2: float = number(1.0, 0.01, 50.0, "m/s^2", "command slew limit")
    status_max_age_s: float = number(
        1.0, 0.01, 60.0, "s", "older vehicle status is a fault (10 periods of 10 Hz VEH_STATUS)")
    stop_on_battery_low: bool = flag(
        True, "a vehicle reporting a low battery (and not charging) is a fault: safe stop")
    dock_seen_max_age_s: float = number(0.3, 0.01, 60.0, "s", "detection this recent is 'seen'")
    max_pose_range_m: float = number(
        200.0, 1.0, 1e5, "m", "a pose estimate farther from the dock is a fault (never planned on)")
    dock_stable_count: int = integer(5, 1, 100000, "accepted dock poses in a row for 'stable'")
    heartbeat_period_s: float = number(0.1, 0.01, 10.0, "s", "controller heartbeat period")
    encoder_frozen_after_s: float = number(
        0.3, 0.05, 60.0, "s", "encoder unchanged this long while commanded: frozen")
    encoder_frozen_min_speed_mps: float = number(
        0.05, 0.001, 10.0, "m/s", "wheel command that counts for the frozen-encoder check")
    wheel_kp: float = number(0.3, 0.0, 10.0, "-", "wheel PI loop proportional gain")
    wheel_ki_per_s: float = number(4.0, 0.0, 100.0, "1/s", "wheel PI loop integral gain")
    output: str = choice("auto", OUTPUTS, "output stage (auto: wheels or ackermann by vehicle)")
    twist_max_speed_mps: float = number(1.0, 0.01, 50.0, "m/s", "twist output: |v| limit")
    twist_max_yaw_rate_radps: float = number(
        1.5, 0.01, 20.0, "rad/s", "twist output: |omega| limit")
    twist_yaw_accel_limit_radps2: float = number(
        4.0, 0.01, 200.0, "rad/s^2", "twist output: yaw-rate slew limit")
    required_streams: tuple[str, ...] | None = None
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    mission: MissionParams = field(default_factory=MissionParams)

    def __post_init__(self) -> None:
        """Validate; errors name the field, the value and the expected range."""
        validate(self)
        if self.mission.vehicle != self.vehicle:
            raise ValueError(f"mission.vehicle={self.mission.vehicle!r}: expected "
                             f"{self.vehicle!r} (the controller's vehicle)")
        if self.output in ("wheels", "ackermann"):
            needs = DIFF_DRIVE if self.output == "wheels" else ACKERMANN
            if self.vehicle != needs:
                raise ValueError(f"output={self.output!r}: expected 'twist' or 'auto' for "
                                 f"vehicle={self.vehicle!r} ({self.output!r} needs {needs!r})")
        streams = self.required_streams
        if streams is not None and not (
            isinstance(streams, tuple) and all(s in STREAMS for s in streams)
        ):
            raise ValueError(f"required_streams={streams!r}: expected None or a tuple of "
                             f"{', '.join(STREAMS)}")

    @property
    def output_stage(self) -> str:
        """The output stage: "wheels", "ackermann" or "twist" ("auto" resolved by vehicle)."""
        if self.output != "auto":
            return self.output
        return "ackermann" if self.vehicle == ACKERMANN else "wheels"

    @property
    def streams_required(self) -> tuple[str, ...]:
        """Streams that must arrive before docking and must not go stale (by output stage)."""
        if self.required_streams is not None:
            return self.required_streams
        return REQUIRED_STREAMS[self.output_stage]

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
