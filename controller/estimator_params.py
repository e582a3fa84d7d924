"""Parameters of the dock-frame estimator, declared once with controller.params (SI units).

Each field carries its allowed range, unit and doc; `EstimatorParams()` validates every field in
`__post_init__` (errors name the key, the value and the allowed range). The measurement models
and the equations the parameters enter are in controller/estimator.py; their tuning history in
docs/estimator.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controller.params import choice, flag, integer, number, validate

# Chi-square quantiles by (probability, degrees of freedom 1..3); no scipy in controller/.
CHI2_QUANTILES: dict[float, tuple[float, float, float]] = {
    0.99: (6.635, 9.210, 11.345),
    0.995: (7.879, 10.597, 12.838),
    0.999: (10.828, 13.816, 16.266),
    0.9999: (15.137, 18.421, 21.108),
}
_GATES = tuple(CHI2_QUANTILES)

SPEED_STREAMS = ("odometry", "body_velocity", "wheel_distance", "body_velocity,wheel_distance")
"""Allowed values of EstimatorParams.speed_streams: which link streams carry the vehicle speed."""


@dataclass(frozen=True, slots=True)
class EstimatorParams:
    """Estimator parameters in SI units: nominal geometry, noise, gates, ages, buffers.

    Process noise are densities of white noise driving a random walk:
    accel_noise_mps2_rthz [m/s^2/sqrt(Hz)], yaw_accel_noise_radps2_rthz [rad/s^2/sqrt(Hz)],
    gyro_bias_walk_radps_rths [rad/s/sqrt(s)], pos_noise_m_rths / yaw_noise_rad_rths (slip),
    wheel_scale_walk_rths [1/sqrt(s)]. Measurement noise are per-sample standard deviations
    except wheel_slip_rths (a density, see controller/estimator.py).
    """

    # vehicle nominal geometry
    wheel_radius_m: float = number(0.1, 0.005, 5.0, "m", "nominal wheel radius")
    track_width_m: float = number(0.5, 0.01, 10.0, "m", "distance between the wheels")
    ticks_per_rev: int = integer(4096, 1, 10_000_000, "encoder ticks per wheel revolution")
    wheelbase_m: float = number(0.0, 0.0, 20.0, "m",
                                "> 0 enables the Ackermann steering pseudo-measurement "
                                "omega = v tan(delta) / L")
    # process noise densities
    accel_noise_mps2_rthz: float = number(0.5, 1e-6, 100.0, "m/s^2/sqrt(Hz)",
                                          "random walk of v")
    yaw_accel_noise_radps2_rthz: float = number(1.0, 1e-6, 100.0, "rad/s^2/sqrt(Hz)",
                                                "random walk of omega")
    gyro_bias_walk_radps_rths: float = number(2e-4, 0.0, 1.0, "rad/s/sqrt(s)",
                                              "random walk of the gyro bias")
    pos_noise_m_rths: float = number(0.002, 0.0, 1.0, "m/sqrt(s)", "position slip noise")
    yaw_noise_rad_rths: float = number(0.002, 0.0, 1.0, "rad/sqrt(s)", "heading slip noise")
    wheel_scale_walk_rths: float = number(1e-4, 0.0, 1.0, "1/sqrt(s)",
                                          "random walk of each wheel's scale error g "
                                          "(tyre load, wear)")
    # measurement noise (per sample)
    wheel_speed_std_mps: float = number(0.005, 1e-6, 10.0, "m/s", "white wheel speed noise")
    wheel_slip_rths: float = number(0.002, 0.0, 1.0, "sqrt(s)",
                                    "density of the fast relative wheel-speed error (slip): "
                                    "R += (slip u)^2 / dt; a slip of std sigma and correlation "
                                    "time tau has the density sigma sqrt(2 tau)")
    zupt_std_mps: float = number(0.001, 1e-6, 1.0, "m/s",
                                 "per-wheel speed std of the zero-velocity update")
    zupt_after_samples: int = integer(3, 1, 1_000_000,
                                      "consecutive samples with both wheels unmoved that mean "
                                      "standstill (3 x 10 ms: below one tick per 30 ms)")
    gyro_std_radps: float = number(0.003, 1e-6, 10.0, "rad/s", "gyro noise per sample")
    dock_xy_std_m: float = number(0.003, 1e-6, 10.0, "m", "dock pose position noise")
    dock_yaw_std_rad: float = number(math.radians(0.3), 1e-6, 3.0, "rad",
                                     "dock pose heading noise")
    dock_quality_var_factor: float = number(1.0, 1.0, 100.0, "-",
                                            "variance multiplier per quality step below 7 "
                                            "(1.0 = quality ignored)")
    dock_min_quality: int = integer(0, 0, 7, "dock poses of lower quality are refused")
    steer_std_rad: float = number(0.005, 1e-6, 1.0, "rad", "steering angle noise")
    steer_model_std_radps: float = number(0.02, 1e-6, 10.0, "rad/s",
                                          "error of the Ackermann yaw-rate model")
    body_velocity_std_mps: float = number(0.02, 1e-6, 10.0, "m/s",
                                          "noise of the autopilot's forward speed estimate")
    local_pose_xy_std_m: float = number(0.3, 1e-6, 100.0, "m",
                                        "noise of the autopilot's local position (navigation "
                                        "prior, drifts relative to the dock)")
    local_pose_yaw_std_rad: float = number(math.radians(3.0), 1e-6, 3.0, "rad",
                                           "noise of the autopilot's heading (navigation prior)")
    local_pose_holdoff_s: float = number(5.0, 0.0, 3600.0, "s",
                                         "the local pose is not fused for this long after an "
                                         "accepted dock pose")
    # initial uncertainty of the non-pose states
    init_v_std_mps: float = number(0.5, 1e-6, 100.0, "m/s", "prior std of v")
    init_omega_std_radps: float = number(0.5, 1e-6, 100.0, "rad/s", "prior std of omega")
    init_bias_std_radps: float = number(0.02, 1e-6, 10.0, "rad/s", "prior std of the gyro bias")
    wheel_scale_std: float = number(0.01, 1e-6, 0.5, "-",
                                    "prior std of each wheel's scale error "
                                    "g = r_nominal / r_true - 1")
    # gating
    gate_probability: float = choice(0.999, _GATES, "gate of the dock pose (3 dof) innovations")
    rate_gate_probability: float = choice(0.9999, _GATES,
                                          "gate of the rate innovations (odometry 2 dof, gyro, "
                                          "speed and steering 1 dof)")
    reinit_after_rejections: int = integer(5, 1, 1_000_000,
                                           "consecutive rejected dock poses that re-initialise "
                                           "from the camera (a recovery, not a fault)")
    fault_after_rejections: int = integer(10, 1, 1_000_000,
                                          "consecutive rejected rate samples that raise a fault")
    rate_mismatch_floor_radps: float = number(0.1, 0.0, 10.0, "rad/s",
                                              "encoder-vs-gyro yaw rate difference tolerated "
                                              "on top of 5 sigma")
    max_position_std_m: float = number(1.0, 1e-6, 1e6, "m",
                                       "position std above which (once initialised) the "
                                       "estimate is a fault")
    # staleness: which streams are required, maximum age per stream [s]
    speed_streams: str = choice("odometry", SPEED_STREAMS,
                                "the link streams that carry the vehicle speed (CAN: odometry; "
                                "an autopilot: body_velocity and/or wheel_distance); with imu, "
                                "dock_pose (and steering) they are the required streams")
    max_age_odometry_s: float = number(0.1, 1e-4, 3600.0, "s", "maximum age of odometry")
    max_age_imu_s: float = number(0.1, 1e-4, 3600.0, "s", "maximum age of the gyro")
    max_age_dock_pose_s: float = number(0.5, 1e-4, 3600.0, "s", "maximum age of the dock pose")
    max_age_steering_s: float = number(0.1, 1e-4, 3600.0, "s", "maximum age of steering")
    max_age_body_velocity_s: float = number(0.2, 1e-4, 3600.0, "s",
                                            "maximum age of the autopilot's body velocity")
    max_age_wheel_distance_s: float = number(0.2, 1e-4, 3600.0, "s",
                                             "maximum age of the wheel distances")
    max_age_local_pose_s: float = number(1.0, 1e-4, 3600.0, "s",
                                         "maximum age of the autopilot's local pose")
    # latency compensation and odometry gaps
    compensate_latency: bool = flag(True, "compensate the dock pose latency")
    max_latency_s: float = number(0.3, 0.0, 2.0, "s", "longest latency compensated")
    compensate_transport_delay: bool = flag(
        True, "predict the pose over the transport delay measured from ODOM's vehicle time "
        "(controller.estimator_delay)")
    vehicle_clock_synchronised: bool = flag(
        False, "the vehicle time runs on the controller's time base (lockstep SIL, a "
        "time-synchronised ECU); otherwise its offset is the smallest delay seen")
    max_transport_delay_s: float = number(0.15, 0.0, 1.0, "s",
                                          "longest transport delay compensated per direction")
    history_capacity: int = integer(1024, 8, 1_000_000, "entries of the dead-reckoning track")
    max_odom_gap_s: float = number(0.5, 1e-4, 60.0, "s",
                                   "a longer gap between speed samples restarts their "
                                   "delta reference")

    def __post_init__(self) -> None:
        """Validate every field; errors name the field, the value and the allowed range."""
        validate(self)

    def chi2(self, dof: int, probability: float | None = None) -> float:
        """Gate bound for a dof-dimensional innovation (1..3) at probability (gate_probability)."""
        return CHI2_QUANTILES[probability or self.gate_probability][dof - 1]

    def max_age_s(self, stream: str) -> float:
        """Maximum age [s] of a measurement stream before it counts as stale."""
        return float(getattr(self, f"max_age_{stream}_s"))
