"""Scenario files for the SIL vehicle: one schema, TOML loading, validation, fault specs.

The schema lives in ONE place: the frozen dataclasses below. Every field carries its
type, default, allowed range (or choices) and a one-line doc in `dataclasses.field`
metadata; `schema_table()` lists them as rows (key, type, default, allowed, doc).
A scenario file is TOML with the tables

    [sim]            firmware tick / plant substep (default 10 ms)
    [vehicle]        type = "diffdrive" | "ackermann", nominal parameters, limits,
                     motor parameters and the true vehicle's deviation from nominal
    [battery]        battery voltage model
    [start]          start pose in the dock frame (x_m, y_m, yaw_deg), or at = "docked"
    [dock]           dock geometry (contact plate, spring stop, fiducial position)
    [[floor.slope]]  slope regions (axis-aligned rectangles in the dock frame)
    [sensors.*]      encoder, imu, dock, steer, status, battery
    [faults]         fault injection (same keys as the CLI --faults SPEC)
    [autopilot]      the emulated ArduPilot Rover of the MAVLink vehicle (local NED frame)
    [controller]     belongs to the controller side: passed through untouched

Unknown keys and out-of-range values are refused with `ScenarioError` naming the
key, the value and the allowed range. Missing keys take their defaults, so the
built-in default scenario is `Scenario()`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_sim.fault_spec import (  # noqa: F401 - re-exported
    _EVENT_PARSERS,
    FREEZE_SENSORS,
    GLITCH_SIDES,
    FaultSpec,
    FreezeEvent,
    GlitchEvent,
    Window,
)
from firmware_sim.schema_fields import (  # noqa: F401 - re-exported
    ScenarioError,
    _choice,
    _events,
    _int,
    _num,
    _section,
)

__all__ = [
    "ScenarioError",
    "SimParams",
    "VehicleParams",
    "BatteryParams",
    "StartPose",
    "DockGeometry",
    "SlopeRegion",
    "FloorParams",
    "EncoderParams",
    "ImuParams",
    "DockSensorParams",
    "SteerSensorParams",
    "StatusParams",
    "BatterySensorParams",
    "SensorParams",
    "AutopilotParams",
    "Window",
    "FreezeEvent",
    "GlitchEvent",
    "FaultSpec",
    "Scenario",
    "load_scenario",
    "default_scenario",
    "ACKERMANN_DEFAULT",
    "scenario_from_dict",
    "parse_fault_spec",
    "with_faults",
    "with_vehicle_type",
    "with_start",
    "START_AT",
    "schema_table",
    "DEFAULT_SCENARIO_PATHS",
]


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True, slots=True)
class SimParams:
    """[sim]: integration settings."""

    substep_s: float = _num(
        0.01, 0.0001, 0.01, "firmware tick and plant substep [s] (sensor rates <= 1/substep)"
    )


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """[vehicle]: nominal parameters (what the controller is told), limits and true deviation."""

    type: str = _choice("diffdrive", ("diffdrive", "ackermann"), "vehicle kind")
    mass_kg: float = _num(20.0, 0.1, 10000.0, "vehicle mass m [kg]")
    track_width_m: float = _num(0.5, 0.05, 5.0, "nominal track width b (rear track for a car) [m]")
    wheel_radius_m: float = _num(0.1, 0.01, 2.0, "nominal wheel radius [m]")
    ticks_per_rev: int = _int(4096, 1, 1_000_000, "encoder ticks per wheel revolution")
    wheel_radius_scale_left: float = _num(1.01, 0.8, 1.2, "true/nominal left wheel radius")
    wheel_radius_scale_right: float = _num(1.0, 0.8, 1.2, "true/nominal right wheel radius")
    track_width_scale: float = _num(1.0, 0.8, 1.2, "true/nominal track width")
    slip_noise_std: float = _num(0.003, 0.0, 0.2, "slip: std of the ground/rim speed error [-]")
    slip_corr_time_s: float = _num(0.2, 0.001, 100.0, "wheel slip correlation time (OU) [s]")
    contact_offset_m: float = _num(0.25, 0.0, 5.0, "contact point ahead of the reference point [m]")
    camera_offset_m: float = _num(0.2, -5.0, 5.0, "dock camera ahead of the reference point [m]")
    clock_offset_s: float = _num(0.0, 0.0, 1.0e6, "vehicle clock minus sim time at start [s]")
    # differential drive wheel motors (speeds are rim speeds at the nominal radius)
    motor_time_constant_s: float = _num(0.05, 0.001, 5.0, "wheel speed loop time constant [s]")
    motor_accel_limit_mps2: float = _num(2.0, 0.01, 100.0, "wheel rim acceleration limit [m/s^2]")
    motor_speed_limit_mps: float = _num(1.5, 0.01, 20.0, "wheel rim speed limit [m/s]")
    motor_deadband_mps: float = _num(0.01, 0.0, 1.0, "|setpoint| below this: wheel stays still")
    # firmware limits (both kinds)
    max_wheel_speed_mps: float = _num(1.2, 0.01, 10.0, "firmware clamp on |wheel speed cmd| [m/s]")
    decel_limit_mps2: float = _num(1.0, 0.01, 50.0, "stop ramp on watchdog / idle [m/s^2]")
    estop_decel_mps2: float = _num(2.0, 0.01, 50.0, "stop ramp on e-stop [m/s^2]")
    watchdog_timeout_s: float = _num(0.1, 0.01, 5.0, "no valid command this long -> WATCHDOG [s]")
    resume_frames: int = _int(3, 1, 100, "fresh OK commands needed after ClearWatchdog")
    # Ackermann car
    wheelbase_m: float = _num(0.6, 0.1, 10.0, "wheelbase l_f + l_r [m]")
    cg_to_rear_m: float = _num(0.3, 0.0, 10.0, "centre of gravity to rear axle l_r [m]")
    drag_n_per_mps: float = _num(20.0, 0.01, 1.0e5, "longitudinal drag k of (5.8) [N/(m/s)]")
    max_throttle_n: float = _num(100.0, 0.1, 1.0e6, "firmware clamp on |throttle force| [N]")
    max_speed_mps: float = _num(1.5, 0.01, 20.0, "firmware clamp on |speed setpoint| [m/s]")
    steer_limit_deg: float = _num(30.0, 1.0, 60.0, "steering angle limit [deg]")
    steer_rate_limit_dps: float = _num(90.0, 1.0, 2000.0, "steering rate limit [deg/s]")
    steer_time_constant_s: float = _num(0.02, 0.0, 2.0, "steering actuator time constant [s]")
    speed_kp_n_per_mps: float = _num(200.0, 0.0, 1.0e6, "inner speed loop P gain [N/(m/s)]")
    speed_ki_n_per_m: float = _num(400.0, 0.0, 1.0e6, "inner speed loop I gain [N/m]")


@dataclass(frozen=True, slots=True)
class BatteryParams:
    """[battery]: a simple voltage model (drains while driving, charges when docked)."""

    start_v: float = _num(24.0, 0.0, 100.0, "voltage at start [V]")
    full_v: float = _num(25.2, 0.0, 100.0, "voltage when full [V]")
    empty_v: float = _num(21.0, 0.0, 100.0, "voltage when empty [V]")
    drain_v_per_s: float = _num(0.002, 0.0, 10.0, "drop while the motors drive [V/s]")
    charge_v_per_s: float = _num(0.01, 0.0, 10.0, "rise while charging [V/s]")


START_AT = ("pose", "docked")
"""Values of [start] at: the given pose, or on the dock (`dockpilot emulate --start docked`)."""


@dataclass(frozen=True, slots=True)
class StartPose:
    """[start]: the vehicle's reference point at t = 0, in the dock frame."""

    x_m: float = _num(-3.5, -100.0, 100.0, "start x in the dock frame [m]")
    y_m: float = _num(1.8, -100.0, 100.0, "start y in the dock frame [m]")
    yaw_deg: float = _num(30.0, -180.0, 180.0, "start heading in the dock frame [deg]")
    at: str = _choice("pose", START_AT, "'docked': on the dock, contact made and charging "
                      "(x_m, y_m, yaw_deg are then the docked pose)")


@dataclass(frozen=True, slots=True)
class DockGeometry:
    """[dock]: contact plate, spring stop and fiducial (see firmware_sim.plant docstring)."""

    contact_x_m: float = _num(-0.010, -0.1, 0.0, "ref-point x of first contact at yaw 0 [m]")
    docked_press_m: float = _num(0.005, 0.0, 0.05, "press-in needed for 'docked' [m]")
    lateral_tol_m: float = _num(0.010, 0.0, 0.2, "|contact point y| allowed for 'docked' [m]")
    yaw_tol_deg: float = _num(2.0, 0.0, 30.0, "|yaw| allowed for 'docked' [deg]")
    spring_n_per_m: float = _num(1000.0, 0.0, 1.0e7, "plate spring stiffness [N/m]")
    stop_x_m: float = _num(0.02, 0.0, 0.2, "hard stop: ref-point x limit at yaw 0 [m]")
    fiducial_x_m: float = _num(0.5, -5.0, 5.0, "fiducial position on the dock x axis [m]")
    charge_delay_s: float = _num(0.5, 0.0, 60.0, "docked this long before charging starts [s]")


@dataclass(frozen=True, slots=True)
class SlopeRegion:
    """[[floor.slope]]: an axis-aligned floor rectangle with a grade rising towards uphill_deg."""

    x_min_m: float = _num(-100.0, -1000.0, 1000.0, "region x min [m]")
    x_max_m: float = _num(100.0, -1000.0, 1000.0, "region x max [m]")
    y_min_m: float = _num(-100.0, -1000.0, 1000.0, "region y min [m]")
    y_max_m: float = _num(100.0, -1000.0, 1000.0, "region y max [m]")
    grade_deg: float = _num(0.0, -30.0, 30.0, "slope angle [deg]")
    uphill_deg: float = _num(0.0, -180.0, 180.0, "uphill direction in the dock frame [deg]")


@dataclass(frozen=True, slots=True)
class FloorParams:
    """[floor]: slope regions (the first region containing the point applies)."""

    slope: tuple[SlopeRegion, ...] = field(
        default=(), metadata={"kind": "list", "item": SlopeRegion, "doc": "slope regions"}
    )


@dataclass(frozen=True, slots=True)
class EncoderParams:
    """[sensors.encoder]: wheel encoders in the ODOM frame (uint16 counters)."""

    rate_hz: float = _num(100.0, 1.0, 1000.0, "ODOM frame rate [Hz]")


@dataclass(frozen=True, slots=True)
class ImuParams:
    """[sensors.imu]: gyro (bias, bias random walk, white noise) and accelerometer."""

    rate_hz: float = _num(100.0, 1.0, 1000.0, "IMU frame rate [Hz]")
    yaw_rate_noise_std_radps: float = _num(0.002, 0.0, 1.0, "gyro white noise std [rad/s]")
    yaw_rate_bias_radps: float = _num(0.003, -1.0, 1.0, "gyro bias at start [rad/s]")
    yaw_rate_bias_rw_radps_rt_s: float = _num(
        0.0002, 0.0, 1.0, "gyro bias random walk [rad/s/sqrt(s)]"
    )
    accel_noise_std_mps2: float = _num(0.05, 0.0, 10.0, "accelerometer white noise std [m/s^2]")


@dataclass(frozen=True, slots=True)
class DockSensorParams:
    """[sensors.dock]: a camera on the vehicle that sees a fiducial on the dock."""

    rate_hz: float = _num(15.0, 0.5, 100.0, "image rate [Hz]")
    latency_s: float = _num(0.05, 0.0, 0.25, "image-to-frame latency [s]")
    max_range_m: float = _num(3.0, 0.1, 20.0, "max camera-to-fiducial range [m]")
    min_range_m: float = _num(0.1, 0.0, 5.0, "min camera-to-fiducial range [m]")
    fov_half_deg: float = _num(35.0, 1.0, 90.0, "half field of view [deg]")
    max_view_angle_deg: float = _num(70.0, 1.0, 90.0, "max angle off the fiducial normal [deg]")
    noise_xy_std_m: float = _num(0.003, 0.0, 1.0, "x and y noise std [m]")
    noise_yaw_std_deg: float = _num(0.3, 0.0, 10.0, "yaw noise std [deg]")
    outlier_prob: float = _num(0.01, 0.0, 1.0, "probability a valid sample is an outlier")
    outlier_min_m: float = _num(0.020, 0.0, 1.0, "outlier position error min [m]")
    outlier_max_m: float = _num(0.030, 0.0, 1.0, "outlier position error max [m]")
    dropout_prob: float = _num(0.02, 0.0, 1.0, "probability an in-view image yields no pose")


@dataclass(frozen=True, slots=True)
class SteerSensorParams:
    """[sensors.steer]: steering angle feedback (Ackermann only)."""

    rate_hz: float = _num(100.0, 1.0, 1000.0, "STEER_FB frame rate [Hz]")
    noise_std_deg: float = _num(0.1, 0.0, 10.0, "steering angle noise std [deg]")


@dataclass(frozen=True, slots=True)
class StatusParams:
    """[sensors.status]: the VEH_STATUS frame."""

    rate_hz: float = _num(10.0, 0.5, 1000.0, "VEH_STATUS frame rate [Hz]")


@dataclass(frozen=True, slots=True)
class BatterySensorParams:
    """[sensors.battery]: battery voltage measurement (sent in VEH_STATUS)."""

    noise_std_v: float = _num(0.02, 0.0, 5.0, "voltage noise std [V]")


@dataclass(frozen=True, slots=True)
class SensorParams:
    """[sensors]: one sub-table per sensor."""

    encoder: EncoderParams = _section(EncoderParams, "wheel encoders")
    imu: ImuParams = _section(ImuParams, "IMU")
    dock: DockSensorParams = _section(DockSensorParams, "dock pose camera")
    steer: SteerSensorParams = _section(SteerSensorParams, "steering feedback")
    status: StatusParams = _section(StatusParams, "status frame")
    battery: BatterySensorParams = _section(BatterySensorParams, "battery voltage")


@dataclass(frozen=True, slots=True)
class AutopilotParams:
    """[autopilot]: the emulated ArduPilot Rover (`dockpilot emulate --link mavlink:...`)."""

    system_id: int = _int(1, 1, 255, "MAVLink system id of the vehicle (SYSID_THISMAV)")
    dock_north_m: float = _num(12.0, -1.0e4, 1.0e4, "dock pose in the local NED frame: north [m]")
    dock_east_m: float = _num(-5.0, -1.0e4, 1.0e4, "dock pose in the local NED frame: east [m]")
    dock_yaw_deg: float = _num(
        60.0, -180.0, 180.0, "heading of a vehicle docked on it, clockwise from north [deg]")
    position_ready_s: float = _num(
        1.0, 0.0, 600.0, "no position estimate before this (GUIDED and arming refused) [s]")
    guided_timeout_s: float = _num(
        3.0, 0.1, 60.0, "GUIDED stops this long after the last target [s]")
    cruise_speed_mps: float = _num(1.0, 0.05, 10.0, "CRUISE_SPEED: speed at thrust 1 [m/s]")
    accel_max_mps2: float = _num(2.0, 0.01, 50.0, "ATC_ACCEL_MAX: speed target slew [m/s^2]")
    turn_accel_max_radps2: float = _num(20.0, 0.01, 500.0, "turn rate target slew [rad/s^2]")
    speed_kp: float = _num(0.5, 0.0, 20.0, "speed loop P gain [(m/s)/(m/s)]")
    speed_ki: float = _num(2.0, 0.0, 100.0, "speed loop I gain [(m/s)/m]")
    rate_kp: float = _num(0.5, 0.0, 20.0, "turn rate loop P gain [(rad/s)/(rad/s)]")
    rate_ki: float = _num(2.0, 0.0, 100.0, "turn rate loop I gain [(rad/s)/rad]")
    pos_noise_std_m: float = _num(0.02, 0.0, 10.0, "LOCAL_POSITION_NED white noise std [m]")
    pos_drift_rw_m_rt_s: float = _num(
        0.005, 0.0, 1.0, "LOCAL_POSITION_NED drift random walk [m/sqrt(s)]")
    vel_noise_std_mps: float = _num(0.01, 0.0, 1.0, "LOCAL_POSITION_NED velocity noise std [m/s]")
    yaw_noise_std_deg: float = _num(0.1, 0.0, 10.0, "ATTITUDE yaw white noise std [deg]")
    yaw_drift_rw_deg_rt_s: float = _num(
        0.01, 0.0, 10.0, "ATTITUDE yaw drift random walk [deg/sqrt(s)]")
    wheel_encoders: int = _int(1, 0, 1, "1: WHEEL_DISTANCE available (wheel encoders fitted)")


# --------------------------------------------------------------------------- scenario
@dataclass(frozen=True, slots=True)
class Scenario:
    """A whole SIL scenario; `Scenario()` is the built-in default (diff drive ~4 m out)."""

    sim: SimParams = _section(SimParams, "integration")
    vehicle: VehicleParams = _section(VehicleParams, "vehicle parameters")
    battery: BatteryParams = _section(BatteryParams, "battery model")
    start: StartPose = _section(StartPose, "start pose")
    dock: DockGeometry = _section(DockGeometry, "dock geometry")
    floor: FloorParams = _section(FloorParams, "floor slopes")
    sensors: SensorParams = _section(SensorParams, "sensors")
    faults: FaultSpec = _section(FaultSpec, "fault injection")
    autopilot: AutopilotParams = _section(AutopilotParams, "emulated autopilot (MAVLink)")
    controller: Mapping[str, Any] = field(
        default_factory=dict,
        compare=True,
        metadata={"kind": "passthrough", "doc": "controller settings, passed through untouched"},
    )
    source: str = field(default="<built-in default>", compare=False, metadata={"kind": "meta"})


# --------------------------------------------------------------------------- validation
def _type_name(kind: Any) -> str:
    """Human name of a schema kind."""
    return {float: "float", int: "int", str: "string"}.get(kind, str(kind))


def _check_value(key: str, meta: Mapping[str, Any], value: Any) -> Any:
    """Validate one scalar value against its schema metadata; return the converted value."""
    kind = meta["kind"]
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(f"{key} = {value!r}: expected a number")
        value = float(value)
        lo, hi = meta["range"]
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ScenarioError(f"{key} = {value!r} is out of range; allowed [{lo}, {hi}]")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{key} = {value!r}: expected an integer")
        lo, hi = meta["range"]
        if not lo <= value <= hi:
            raise ScenarioError(f"{key} = {value!r} is out of range; allowed [{lo}, {hi}]")
        return value
    if kind is str:
        choices = meta["choices"]
        if value not in choices:
            raise ScenarioError(f"{key} = {value!r}: allowed {', '.join(map(repr, choices))}")
        return value
    if kind == "events":
        items = [value] if isinstance(value, str) else value
        if not isinstance(items, list | tuple) or not all(isinstance(s, str) for s in items):
            raise ScenarioError(
                f"{key} = {value!r}: expected a string '{meta['syntax']}' or a list of them"
            )
        short = key.rsplit(".", 1)[-1]
        return tuple(_EVENT_PARSERS[meta["parser"]](short, s) for s in items)
    raise AssertionError(f"unhandled schema kind {kind!r} for {key}")


def _build(cls: type, table: Any, prefix: str) -> Any:
    """Build dataclass `cls` from TOML `table`, refusing unknown keys and bad values."""
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{prefix} = {table!r}: expected a table")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.metadata.get("kind") != "meta"}
    kwargs: dict[str, Any] = {}
    for name, value in table.items():
        key = f"{prefix}.{name}" if prefix else name
        f = fields.get(name)
        if f is None:
            allowed = ", ".join(sorted(fields))
            raise ScenarioError(f"unknown key {key} = {value!r}; allowed keys: {allowed}")
        kind = f.metadata["kind"]
        if kind == "section":
            kwargs[name] = _build(f.default_factory, value, key)  # type: ignore[misc]
        elif kind == "list":
            if not isinstance(value, list):
                raise ScenarioError(f"{key} = {value!r}: expected an array of tables [[{key}]]")
            kwargs[name] = tuple(
                _build(f.metadata["item"], item, f"{key}[{i}]") for i, item in enumerate(value)
            )
        elif kind == "passthrough":
            if not isinstance(value, Mapping):
                raise ScenarioError(f"{key} = {value!r}: expected a table")
            kwargs[name] = dict(value)
        else:
            kwargs[name] = _check_value(key, f.metadata, value)
    return cls(**kwargs)


def _cross_check(s: Scenario) -> None:
    """Checks that involve several keys."""
    v = s.vehicle
    if v.cg_to_rear_m > v.wheelbase_m:
        raise ScenarioError(
            f"vehicle.cg_to_rear_m = {v.cg_to_rear_m} is out of range; "
            f"allowed [0, vehicle.wheelbase_m = {v.wheelbase_m}]"
        )
    b = s.battery
    if not b.empty_v <= b.start_v <= b.full_v:
        raise ScenarioError(
            f"battery.start_v = {b.start_v} is out of range; allowed "
            f"[battery.empty_v = {b.empty_v}, battery.full_v = {b.full_v}]"
        )
    h = s.sim.substep_s
    for name in ("encoder", "imu", "dock", "steer", "status"):
        rate = getattr(s.sensors, name).rate_hz
        if rate * h > 1.0 + 1e-9:
            raise ScenarioError(
                f"sensors.{name}.rate_hz = {rate} is out of range; allowed "
                f"[1, 1/sim.substep_s = {1.0 / h:g}] (the firmware samples once per substep: "
                f"lower sim.substep_s for faster sensors)"
            )
    d = s.sensors.dock
    if d.min_range_m >= d.max_range_m:
        raise ScenarioError(
            f"sensors.dock.min_range_m = {d.min_range_m} is out of range; "
            f"allowed [0, sensors.dock.max_range_m = {d.max_range_m})"
        )
    if d.outlier_min_m > d.outlier_max_m:
        raise ScenarioError(
            f"sensors.dock.outlier_min_m = {d.outlier_min_m} is out of range; "
            f"allowed [0, sensors.dock.outlier_max_m = {d.outlier_max_m}]"
        )
    for i, r in enumerate(s.floor.slope):
        if r.x_min_m >= r.x_max_m or r.y_min_m >= r.y_max_m:
            raise ScenarioError(
                f"floor.slope[{i}]: x_min_m/y_min_m = {r.x_min_m}/{r.y_min_m} must be below "
                f"x_max_m/y_max_m = {r.x_max_m}/{r.y_max_m}"
            )


def scenario_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> Scenario:
    """Validate a parsed TOML document and build a Scenario (the [controller] table untouched)."""
    scenario = _build(Scenario, data, "")
    scenario = dataclasses.replace(scenario, source=source)
    _cross_check(scenario)
    return with_start(scenario, scenario.start.at)


_EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
DEFAULT_SCENARIO_PATHS = {
    "diffdrive": _EXAMPLES / "default_diffdrive.toml",
    "ackermann": _EXAMPLES / "default_ackermann.toml",
}
"""Where the example scenario files live in a source checkout."""


ACKERMANN_DEFAULT: Mapping[str, Any] = {
    "vehicle": {
        "type": "ackermann", "mass_kg": 30.0, "track_width_m": 0.45, "wheel_radius_m": 0.08,
        "ticks_per_rev": 2048, "wheel_radius_scale_left": 1.01, "wheel_radius_scale_right": 1.0,
        "wheelbase_m": 0.6, "cg_to_rear_m": 0.3, "drag_n_per_mps": 25.0,
        "max_throttle_n": 120.0, "max_speed_mps": 1.5, "steer_limit_deg": 30.0,
        "steer_rate_limit_dps": 90.0, "steer_time_constant_s": 0.02,
        "speed_kp_n_per_mps": 200.0, "speed_ki_n_per_m": 400.0, "decel_limit_mps2": 1.0,
        "estop_decel_mps2": 2.0, "contact_offset_m": 0.75, "camera_offset_m": 0.7,
    },
    "start": {"x_m": -3.5, "y_m": 1.0, "yaw_deg": 15.0},
    "dock": {"fiducial_x_m": 1.0},
}
"""The built-in Ackermann scenario (examples/default_ackermann.toml holds the same values)."""


def default_scenario(vehicle_type: str = "diffdrive") -> Scenario:
    """The built-in default scenario of a vehicle type ("diffdrive" or "ackermann")."""
    if vehicle_type == "diffdrive":
        return Scenario()
    if vehicle_type == "ackermann":
        return scenario_from_dict(ACKERMANN_DEFAULT, source="<built-in ackermann default>")
    raise ScenarioError(f"vehicle.type = {vehicle_type!r}: allowed 'diffdrive', 'ackermann'")


def load_scenario(path: str | Path | None = None, vehicle_type: str | None = None) -> Scenario:
    """Load and validate a scenario TOML file; None gives the built-in default scenario.

    vehicle_type (optional) replaces vehicle.type of a file; without a file it picks the
    built-in default of that type.
    """
    if path is None:
        return default_scenario(vehicle_type or "diffdrive")
    if vehicle_type is not None:
        return with_vehicle_type(load_scenario(path), vehicle_type)
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {str(p)!r}: no such file; expected a TOML "
                            "scenario file (e.g. examples/default_diffdrive.toml)") from None
    except OSError as exc:  # a directory, no permission, ...
        raise ScenarioError(f"scenario file {str(p)!r}: cannot be read "
                            f"({exc.strerror or exc}); expected a readable TOML file") from None
    try:
        return scenario_from_dict(data, source=str(p))
    except ScenarioError as exc:
        raise ScenarioError(f"{p}: {exc}") from None


def parse_fault_spec(spec: str) -> dict[str, Any]:
    """Parse a CLI fault SPEC "loss=0.05,dup=0.01,freeze=imu@20:5,..." into a [faults] table.

    Event keys (busoff, outage, estop, freeze, encoder_glitch, dock_blackout) may repeat; they
    accumulate.
    """
    table: dict[str, Any] = {}
    event_keys = {
        f.name for f in dataclasses.fields(FaultSpec) if f.metadata.get("kind") == "events"
    }
    for raw in spec.split(","):
        item = raw.strip()
        if not item:
            continue
        key, sep, text = item.partition("=")
        key = key.strip()
        text = text.strip()
        if not sep:
            raise ScenarioError(f"faults: {item!r} is not KEY=VALUE")
        if key in event_keys:
            table.setdefault(key, []).append(text)
        elif key == "apply_to":
            table[key] = text
        else:
            try:
                table[key] = float(text)
            except ValueError:
                table[key] = text  # let the schema name the key and the expected type
    # validate now so errors name the CLI key
    _build(FaultSpec, table, "faults")
    return table


def with_faults(scenario: Scenario, spec: str | Mapping[str, Any]) -> Scenario:
    """Return `scenario` with [faults] keys overridden by a CLI SPEC string or a table."""
    table = parse_fault_spec(spec) if isinstance(spec, str) else dict(spec)
    base = {
        f.name: getattr(scenario.faults, f.name) for f in dataclasses.fields(FaultSpec)
    }
    override = _build(FaultSpec, table, "faults")
    merged = {name: getattr(override, name) if name in table else base[name] for name in base}
    return dataclasses.replace(scenario, faults=FaultSpec(**merged))


def with_start(scenario: Scenario, at: str) -> Scenario:
    """Return `scenario` starting at its [start] pose ("pose") or on the dock ("docked": the
    reference point at the docked goal, pressed in past the docked press-in, yaw 0)."""
    meta = {f.name: f.metadata for f in dataclasses.fields(StartPose)}["at"]
    _check_value("start.at", meta, at)
    if at == "pose":
        return dataclasses.replace(scenario, start=dataclasses.replace(scenario.start, at=at))
    d = scenario.dock
    start = StartPose(x_m=max(0.0, d.contact_x_m + d.docked_press_m), y_m=0.0, yaw_deg=0.0,
                      at=at)
    return dataclasses.replace(scenario, start=start)


def with_vehicle_type(scenario: Scenario, vehicle_type: str) -> Scenario:
    """Return `scenario` with vehicle.type replaced (validated)."""
    meta = {f.name: f.metadata for f in dataclasses.fields(VehicleParams)}["type"]
    _check_value("vehicle.type", meta, vehicle_type)
    return dataclasses.replace(
        scenario, vehicle=dataclasses.replace(scenario.vehicle, type=vehicle_type)
    )


def schema_table() -> list[tuple[str, str, Any, str, str]]:
    """Every scenario key as (key, type, default, allowed, doc) rows: the schema in one table."""
    rows: list[tuple[str, str, Any, str, str]] = []

    def walk(cls: type, prefix: str) -> None:
        for f in dataclasses.fields(cls):
            meta = f.metadata
            kind = meta.get("kind")
            key = f"{prefix}.{f.name}" if prefix else f.name
            if kind == "section":
                walk(f.default_factory, key)  # type: ignore[arg-type]
            elif kind == "list":
                walk(meta["item"], f"{key}[]")
            elif kind == "passthrough":
                rows.append((key, "table", {}, "any (not validated here)", meta["doc"]))
            elif kind in (float, int):
                lo, hi = meta["range"]
                rows.append((key, _type_name(kind), f.default, f"[{lo}, {hi}]", meta["doc"]))
            elif kind is str:
                rows.append((key, "string", f.default, "|".join(meta["choices"]), meta["doc"]))
            elif kind == "events":
                rows.append((key, "string list", [], meta["syntax"], meta["doc"]))

    walk(Scenario, "")
    return rows
