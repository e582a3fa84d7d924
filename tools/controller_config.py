"""Build the ControllerConfig from a scenario: nominal vehicle geometry + the [controller] table.

The scenario's [vehicle] table holds the vehicle's *nominal* parameters (what a datasheet says;
the emulator alone also knows the true deviations). The [controller] table may set:

    rate_hz, accel_limit_mps2, status_max_age_s, dock_seen_max_age_s, dock_stable_count,
    heartbeat_period_s, max_wheel_speed_mps     (any scalar field of ControllerConfig)
    output                                      "auto" | "wheels" | "ackermann" | "twist"
    required_streams                            list of stream names (default: by output)
    staging_distance_m                          staging pose (-d, 0, 0) [m]
    nav_prior_std_m, nav_prior_std_deg          SIL: error of the navigation prior pose
    [controller.estimator]                      any field of controller.estimator.EstimatorParams
    [controller.mission]                        any scalar field of controller.mission.MissionParams

Stream ages of a CAN vehicle default to STALE_AFTER_PERIODS periods of each stream's nominal
rate from [sensors.*] (VEH_STATUS at 10 Hz: 1.0 s; ODOM, IMU, STEER_FB at 100 Hz: 0.1 s); an
autopilot's are AUTOPILOT_STREAM_AGES_S. [controller] / [controller.estimator] override them.

Unknown keys and bad values are refused with an error naming the key, the value and what is
expected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from controller.estimator import EstimatorParams
from controller.frames import DockNed
from controller.mission import MissionParams, _default_pursuit
from controller.step import ControllerConfig
from controller.types import Pose2D


class ConfigError(ValueError):
    """A [controller] key or value the controller cannot accept."""


@dataclass(frozen=True, slots=True)
class NavPrior:
    """1-sigma error of the navigation prior pose given to the estimator at start (SIL)."""

    std_m: float = 0.05
    std_deg: float = 2.0


_TOP_EXTRA = {"staging_distance_m", "nav_prior_std_m", "nav_prior_std_deg"}
_CFG_SCALARS = {f.name for f in fields(ControllerConfig)} - {"estimator", "mission", "vehicle"}
_EST_FIELDS = {f.name for f in fields(EstimatorParams)}
_MISSION_SCALARS = {
    f.name for f in fields(MissionParams)
    if f.name not in ("vehicle", "staging_pose_dock", "dock_pose_dock", "navigate", "approach",
                      "backout", "pursuit")
}


def _check_keys(table: dict[str, Any], allowed: set[str], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{where}.{key}: unknown key; allowed: {', '.join(sorted(allowed))}")


def _build(factory: Any, where: str, **kwargs: Any) -> Any:
    """Call factory(**kwargs), re-raising a ValueError with the table name in front."""
    try:
        return factory(**kwargs)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _pursuit_for(vehicle: Any) -> Any:
    """Pure-pursuit parameters for the scenario's car geometry."""
    return replace(_default_pursuit(), wheelbase_m=vehicle.wheelbase_m,
                   steer_limit_rad=math.radians(vehicle.steer_limit_deg))


STALE_AFTER_PERIODS = 10
"""A CAN stream is stale after this many periods of its nominal rate without a valid frame:
a gap that 20 % random loss reaches with probability 0.2**10 = 1e-7 per frame."""
MIN_STREAM_AGE_S = 0.1
"""Floor of a CAN stream's max age [s] (ten control ticks at 100 Hz; a stream faster than the
loop is not held to a tighter age than the loop can see)."""


def can_stream_ages_s(sensors: Any) -> tuple[dict[str, float], float]:
    """(estimator max ages, status max age) [s] of a CAN vehicle: STALE_AFTER_PERIODS periods
    of each stream's nominal rate ([sensors.*].rate_hz), at least MIN_STREAM_AGE_S."""
    def age(rate_hz: float) -> float:
        return max(STALE_AFTER_PERIODS / rate_hz, MIN_STREAM_AGE_S)

    est = {"max_age_odometry_s": age(sensors.encoder.rate_hz),
           "max_age_imu_s": age(sensors.imu.rate_hz),
           "max_age_steering_s": age(sensors.steer.rate_hz)}
    return est, age(sensors.status.rate_hz)


AUTOPILOT_STREAM_AGES_S = {"max_age_imu_s": 0.5, "max_age_body_velocity_s": 0.5,
                           "max_age_wheel_distance_s": 0.5}
"""Stream ages of an autopilot (MAVLink) vehicle [s]: its ATTITUDE and LOCAL_POSITION_NED come
at 25 Hz at most (CAN: 100 Hz), so 0.5 s is 12 periods, a gap that 20 % packet loss does not
reach by chance; the scenario's [controller.estimator] table still overrides them."""
AUTOPILOT_STATUS_MAX_AGE_S = 1.5
"""Vehicle status age of an autopilot [s]: SYS_STATUS at 5 Hz, BATTERY_STATUS at 2 Hz."""


def controller_config_from_scenario(
    scenario: Any, *, rate_hz: float | None = None, output: str | None = None,
    vehicle_clock_synchronised: bool = False,
) -> ControllerConfig:
    """ControllerConfig for `scenario` (nominal geometry + its [controller] table) [SI units].

    rate_hz / output (e.g. "twist" for a MAVLink wire) override the table when given;
    vehicle_clock_synchronised: the vehicle's time runs on the controller's clock (lockstep
    SIL), the default of [controller.estimator] vehicle_clock_synchronised.
    """
    table = dict(scenario.controller or {})
    est_table = dict(table.pop("estimator", {}) or {})
    mission_table = dict(table.pop("mission", {}) or {})
    _check_keys(table, _CFG_SCALARS | _TOP_EXTRA, "controller")
    _check_keys(est_table, _EST_FIELDS, "controller.estimator")
    _check_keys(mission_table, _MISSION_SCALARS, "controller.mission")
    for extra in _TOP_EXTRA:
        table.pop(extra, None)
    v = scenario.vehicle
    vehicle_type = v.type
    staging_d = float(scenario.controller.get("staging_distance_m", 0.7))
    if not (math.isfinite(staging_d) and 0.2 <= staging_d <= 5.0):
        raise ConfigError(f"controller.staging_distance_m={staging_d!r}: expected 0.2..5.0 m")
    autopilot = output == "twist"
    can_ages, can_status_age = can_stream_ages_s(scenario.sensors)
    est = _build(EstimatorParams, "controller.estimator",
                 **{"wheel_radius_m": v.wheel_radius_m, "track_width_m": v.track_width_m,
                    "ticks_per_rev": v.ticks_per_rev,
                    "wheelbase_m": v.wheelbase_m if vehicle_type == "ackermann" else 0.0,
                    "vehicle_clock_synchronised": vehicle_clock_synchronised,
                    **(AUTOPILOT_STREAM_AGES_S if autopilot else can_ages),
                    **est_table})
    # final approach keeps |v| above the wheel-motor deadband (with margin)
    approach = MissionParams().approach
    deadband = getattr(v, "motor_deadband_mps", 0.0)
    if vehicle_type == "diffdrive" and approach.v_min_mps < 3.0 * deadband:
        approach = replace(approach, v_min_mps=min(3.0 * deadband, approach.v_max_mps))
    mission = _build(MissionParams, "controller.mission", vehicle=vehicle_type,
                     staging_pose_dock=Pose2D(-staging_d, 0.0, 0.0),
                     approach=approach, pursuit=_pursuit_for(v), **mission_table)
    kwargs: dict[str, Any] = {
        "vehicle": vehicle_type,
        "track_width_m": v.track_width_m,
        "wheel_radius_m": v.wheel_radius_m,
        "ticks_per_rev": v.ticks_per_rev,
        "wheelbase_m": v.wheelbase_m,
        "steer_limit_rad": math.radians(v.steer_limit_deg),
        "max_wheel_speed_mps": min(v.max_wheel_speed_mps, 1.0),
        "accel_limit_mps2": min(v.decel_limit_mps2, 1.0),
        "estimator": est,
        "mission": mission,
    }
    kwargs["status_max_age_s"] = AUTOPILOT_STATUS_MAX_AGE_S if autopilot else can_status_age
    kwargs.update(table)
    if isinstance(kwargs.get("required_streams"), list):  # TOML arrays are lists
        kwargs["required_streams"] = tuple(kwargs["required_streams"])
    if rate_hz is not None:
        kwargs["rate_hz"] = rate_hz
    if output is not None:
        kwargs["output"] = output
    return _build(ControllerConfig, "controller", **kwargs)


def dock_ned_from_scenario(scenario: Any) -> DockNed:
    """The dock's pose in the autopilot's local NED frame from the scenario's [autopilot]."""
    ap = scenario.autopilot
    return DockNed(ap.dock_north_m, ap.dock_east_m, math.radians(ap.dock_yaw_deg))


def nav_prior_from_scenario(scenario: Any) -> NavPrior:
    """The SIL navigation-prior error of the scenario's [controller] table [m, deg]."""
    t = scenario.controller or {}
    prior = NavPrior(float(t.get("nav_prior_std_m", 0.05)),
                     float(t.get("nav_prior_std_deg", 2.0)))
    for name, value, hi in (("nav_prior_std_m", prior.std_m, 2.0),
                            ("nav_prior_std_deg", prior.std_deg, 45.0)):
        if not (math.isfinite(value) and 0.0 <= value <= hi):
            raise ConfigError(f"controller.{name}={value!r}: expected 0..{hi:g}")
    return prior

