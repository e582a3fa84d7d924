"""Dock-frame pose estimator: an extended Kalman filter (filterpy ExtendedKalmanFilter).

Why the EKF and not the UKF: the process model (kinematic unicycle, THEORY 5.16) is only mildly
non-linear over one tick and is propagated here with the *exact* arc and its analytic Jacobian;
every measurement (odometry v/omega, gyro omega + bias, dock pose, steering pseudo-measurement)
is linear or bilinear in the state. A UKF would cost 17 sigma-point propagations per predict for
no accuracy gain, and the whole tick has to fit a 1 kHz loop.

State (dock frame, see controller/types.py; x into the dock, a docked vehicle is at (0, 0, 0)):

    X = [x_m, y_m, psi_rad, v_mps, omega_radps, gyro_bias_radps, c, d_1pm]

c and d are the encoders' systematic scale errors (below). Predict (exact arc of constant v,
omega over dt; h = omega*dt/2, chord s = v*dt*sin(h)/h):

    x += s*cos(psi + h)    y += s*sin(psi + h)    psi += omega*dt    (v, omega, bias, c, d:
                                                                      random walks)

Updates, each gated by its Mahalanobis distance (NIS = y' S^-1 y) against a chi-square bound
(dock pose 3 dof at gate_probability, rates at rate_gate_probability); the gate is evaluated
before the update, so a rejected sample leaves the state untouched:

- wheel odometry: raw uint16 tick deltas (signed, modulo 65536) over vehicle-timestamp deltas
  with the nominal wheel radius and ticks/rev give the encoder wheel speeds u_l, u_r. They are
  rim speeds at the NOMINAL radius; the ground moves at the true radius (and slips), so
  u_w = (1 + g_w) v_w with g_w = r_nominal / r_true - 1 (plus slip). The slow part of g is in
  the state, c = (g_l + g_r) / 2 and d = (g_r - g_l) / b (track width b), which makes the
  encoder measurement (exact for this definition of c, d; bilinear)

      v_enc = (u_r + u_l) / 2 = (1 + c) v + (b^2 / 4) d omega
      omega_enc = (u_r - u_l) / b = (1 + c) omega + d v

  R per wheel: tick quantisation (q^2/6 per delta, over dt^2), a white wheel_speed_std and the
  fast slip (wheel_slip_rths^2 u^2 / dt, the white-noise equivalent of a correlated slip);
  the mean of the two wheels' variances is used for both, which keeps the diagonal of the
  (v, omega) covariance exact and drops only its correlation.
  Why the scale states: with no absolute heading, gyro - encoder yaw rate = bias - c omega - d v
  (first order), so a differential radius error of 1 % at 0.5 m/s (0.014 rad/s) is
  indistinguishable from gyro bias while driving straight. Without c, d the bias absorbed it
  and the heading followed the encoders (sweep run 114, wheels 1.0043 / 0.9903: bias -0.010
  instead of +0.003 rad/s, 6 deg of heading drift in 8 s while std_yaw stayed at 2 deg, the
  first five dock poses gated out at NIS 19-23 and a re-initialisation). With them the three
  are separable: at standstill (bias), turning on the spot (bias - c omega), whenever the
  speed changes (d), and through the dock pose (c from the distance, d from the heading);
  while moving the gyro dominates the yaw rate and the encoders the distance, and the pose
  covariance grows with the scale uncertainty (an honest std_xy, std_yaw before the first
  dock pose).
- zero-velocity update: when both tick deltas have been zero for zupt_after_samples
  consecutive samples the vehicle stands still: (v, omega) = (0, 0) with zupt_std_mps per
  wheel replaces the odometry update (if it fails its gate, the odometry update is tried). It
  is what makes the gyro bias observable within a fraction of a second: robots start at rest.
- gyro: z = omega + bias. An odometry and a gyro sample of the same receive time (the usual
  tick) are applied as one 3-row update when both pass their gates (the gyro's conditioned on
  the odometry, exactly as a sequential update would gate it); that is the same linear update
  as the two sequential ones.
- dock pose (latency compensated): a sample describes the pose at t_s - latency_s. The filter
  keeps a short ring buffer of a *dead-reckoning track* (the same arcs as predict, without any
  correction). The motion D from the track at t_s - latency_s to the track now, expressed in the
  body frame at the earlier time, turns the current state into the predicted measurement:

      pose(t - latency) = pose(t) (-) D:    psi_m = psi - dpsi,
                                            [x_m, y_m] = [x, y] - Rot(psi - dpsi) [dx, dy]

  (an odometry-delta / delayed-state update: O(1), no re-filtering of the history).
- steering (Ackermann, when wheelbase_m > 0): pseudo-measurement 0 = omega - v tan(delta) / L.

What is filterpy and what is not: the filter *state* is a filterpy `ExtendedKalmanFilter`
(`kf.x`, `kf.P`, and `kf.F`, `kf.Q` of the last predict), but filterpy's `predict()` and
`update()` are not called: per call they allocate about ten arrays, deep-copy z, invert S
through scipy.linalg with finiteness checks, keep prior/posterior copies and rebind x and P
(~50 us per update, most of the controller tick). The same EKF equations are written here for
this 8-state filter, in place on those arrays with preallocated work arrays:

    predict   x += arc,  P = F P F' + Q dt
    update    S = H P H' + R (R diagonal),  S^-1 in closed form (m = 1..3 rows),
              K = P H' S^-1,  x += K y,  P -= K S K'

The covariance update is the standard form: with the optimal gain K it equals filterpy's
Joseph form (I - KH) P (I - KH)' + K R K' up to rounding (tests/controller/test_estimator.py
checks it against filterpy's update).

Rate sensors: when odometry AND gyro both disagree with the prior (a manoeuvre faster than the
process noise), the prior is wrong, not the sensors: the v/omega covariance is reset
(`rate_resyncs`). When only one disagrees for `fault_after_rejections` samples, or the
scale-corrected encoder yaw rate and the bias-corrected gyro differ by more than 5 sigma + a
floor, it is a fault (frozen encoder, stuck gyro) reported in `faults`.

The first valid, good-quality dock pose initialises x, y, psi (before that `initialised` is
False and the pose is unknown), unless `initialise_pose` gave a prior. A run of
reinit_after_rejections rejected dock poses (the filter disagrees with what the camera sees,
e.g. the first fix after a drifted prior, or a first fix that was an outlier) re-initialises
from the camera: a recovery, not a fault; it is counted (`reinitialisations`) and timed
(`last_reinit_t_s`) in the estimate.
Staleness: each stream has a maximum age; `stale` lists the streams older than that.
A non-finite state or covariance is reported as a fault and stays so until `reset()`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from controller.angles import wrap_angle
from controller.types import (
    DockPoseSample,
    ImuSample,
    Measurements,
    Pose2D,
    SteeringFeedback,
    WheelOdometry,
)

# Chi-square quantiles by (probability, degrees of freedom); no scipy in controller/.
CHI2_QUANTILES: dict[float, tuple[float, float, float]] = {
    0.99: (6.635, 9.210, 11.345),
    0.995: (7.879, 10.597, 12.838),
    0.999: (10.828, 13.816, 16.266),
    0.9999: (15.137, 18.421, 21.108),
}

TICK_MODULO = 65536
_HALF_MOD = TICK_MODULO // 2
STREAM_NAMES = ("odometry", "imu", "dock_pose", "steering")
IX, IY, IPSI, IV, IW, IB, IC, ID = range(8)
NX = 8  # state dimension


@dataclass(frozen=True, slots=True)
class EstimatorParams:
    """Estimator parameters in SI units: nominal geometry, noise, gates, ages, buffers.

    Process noise are densities of white noise driving a random walk:
    accel_noise_mps2_rthz [m/s^2/sqrt(Hz)], yaw_accel_noise_radps2_rthz [rad/s^2/sqrt(Hz)],
    gyro_bias_walk_radps_rths [rad/s/sqrt(s)], pos_noise_m_rths / yaw_noise_rad_rths (slip),
    wheel_scale_walk_rths [1/sqrt(s)]. Measurement noise are per-sample standard deviations
    except wheel_slip_rths (a density, see the module docstring).
    """

    # vehicle nominal geometry
    wheel_radius_m: float = 0.1
    track_width_m: float = 0.5
    ticks_per_rev: int = 4096
    wheelbase_m: float = 0.0
    """> 0 enables the Ackermann steering pseudo-measurement omega = v tan(delta) / L."""
    # process noise densities
    accel_noise_mps2_rthz: float = 0.5
    yaw_accel_noise_radps2_rthz: float = 1.0
    gyro_bias_walk_radps_rths: float = 2e-4
    pos_noise_m_rths: float = 0.002
    yaw_noise_rad_rths: float = 0.002
    wheel_scale_walk_rths: float = 1e-4
    """Random walk of each wheel's scale error g [1/sqrt(s)] (tyre load, wear)."""
    # measurement noise (per sample)
    wheel_speed_std_mps: float = 0.005
    wheel_slip_rths: float = 0.002
    """Density of the fast relative wheel-speed error (slip) [sqrt(s)]: R += (slip u)^2 / dt.

    A slip of stationary std sigma and correlation time tau has the density sigma sqrt(2 tau).
    """
    zupt_std_mps: float = 0.001
    """Per-wheel speed std of the zero-velocity update at standstill [m/s]."""
    zupt_after_samples: int = 3
    """Consecutive odometry samples with both tick deltas zero that mean standstill.

    3 samples of 10 ms: each wheel below one tick per 30 ms (5 mm/s with 4096 ticks on a 0.1 m
    wheel); a crawl slower than that loses well under 1 mm of distance to the update.
    """
    gyro_std_radps: float = 0.003
    dock_xy_std_m: float = 0.003
    dock_yaw_std_rad: float = math.radians(0.3)
    dock_quality_var_factor: float = 1.0
    """Variance multiplier per quality step below 7 (1.0 = quality ignored)."""
    dock_min_quality: int = 0
    steer_std_rad: float = 0.005
    steer_model_std_radps: float = 0.02
    # initial uncertainty of the non-pose states
    init_v_std_mps: float = 0.5
    init_omega_std_radps: float = 0.5
    init_bias_std_radps: float = 0.02
    wheel_scale_std: float = 0.01
    """Prior 1-sigma of each wheel's scale error g = r_nominal / r_true - 1 [-]."""
    # gating
    gate_probability: float = 0.999
    """Gate of the dock pose (3 dof) innovations."""
    rate_gate_probability: float = 0.9999
    """Gate of the odometry (2 dof), gyro and steering (1 dof) innovations."""
    reinit_after_rejections: int = 5
    """Consecutive rejected dock poses that make the filter re-initialise from the camera.

    Those samples are then not counted as outliers. A recovery, not a fault: reported as
    PoseEstimate.reinitialisations and last_reinit_t_s.
    """
    fault_after_rejections: int = 10
    """Consecutive rejected odometry / gyro samples that raise an estimator fault."""
    rate_mismatch_floor_radps: float = 0.1
    """Encoder-vs-gyro yaw rate difference tolerated on top of 5 sigma [rad/s]."""
    max_position_std_m: float = 1.0
    """Position std above which (once initialised) the estimate is reported as a fault [m]."""
    # staleness: maximum age per input stream [s]
    max_age_odometry_s: float = 0.1
    max_age_imu_s: float = 0.1
    max_age_dock_pose_s: float = 0.5
    max_age_steering_s: float = 0.1
    # latency compensation and odometry gaps
    compensate_latency: bool = True
    max_latency_s: float = 0.3
    history_capacity: int = 1024
    max_odom_gap_s: float = 0.5

    def __post_init__(self) -> None:
        """Validate every field; errors name the field, the value and the allowed range."""
        for f in fields(self):
            name = f.name
            value = getattr(self, name)
            if name == "compensate_latency":
                if not isinstance(value, bool):
                    raise ValueError(f"{name}={value!r}: expected True or False")
                continue
            if name in ("gate_probability", "rate_gate_probability"):
                if value not in CHI2_QUANTILES:
                    raise ValueError(f"{name}={value!r}: expected one of "
                                     f"{sorted(CHI2_QUANTILES)}")
                continue
            lo, hi, integer = _RANGES[name]
            if integer:
                ok = isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi
            else:
                ok = (isinstance(value, int | float) and not isinstance(value, bool)
                      and math.isfinite(value) and lo <= value <= hi)
            if not ok:
                kind = "an integer" if integer else "a number"
                raise ValueError(f"{name}={value!r}: expected {kind} in [{lo:g}, {hi:g}]")

    def chi2(self, dof: int, probability: float | None = None) -> float:
        """Gate bound for a dof-dimensional innovation (1..3) at probability (gate_probability)."""
        return CHI2_QUANTILES[probability or self.gate_probability][dof - 1]


# (min, max, integer) for every numeric field of EstimatorParams.
_RANGES: dict[str, tuple[float, float, bool]] = {
    "wheel_radius_m": (0.005, 5.0, False),
    "track_width_m": (0.01, 10.0, False),
    "ticks_per_rev": (1, 10_000_000, True),
    "wheelbase_m": (0.0, 20.0, False),
    "accel_noise_mps2_rthz": (1e-6, 100.0, False),
    "yaw_accel_noise_radps2_rthz": (1e-6, 100.0, False),
    "gyro_bias_walk_radps_rths": (0.0, 1.0, False),
    "pos_noise_m_rths": (0.0, 1.0, False),
    "yaw_noise_rad_rths": (0.0, 1.0, False),
    "wheel_scale_walk_rths": (0.0, 1.0, False),
    "wheel_speed_std_mps": (1e-6, 10.0, False),
    "wheel_slip_rths": (0.0, 1.0, False),
    "zupt_std_mps": (1e-6, 1.0, False),
    "zupt_after_samples": (1, 1_000_000, True),
    "gyro_std_radps": (1e-6, 10.0, False),
    "dock_xy_std_m": (1e-6, 10.0, False),
    "dock_yaw_std_rad": (1e-6, 3.0, False),
    "dock_quality_var_factor": (1.0, 100.0, False),
    "dock_min_quality": (0, 7, True),
    "steer_std_rad": (1e-6, 1.0, False),
    "steer_model_std_radps": (1e-6, 10.0, False),
    "init_v_std_mps": (1e-6, 100.0, False),
    "init_omega_std_radps": (1e-6, 100.0, False),
    "init_bias_std_radps": (1e-6, 10.0, False),
    "wheel_scale_std": (1e-6, 0.5, False),
    "reinit_after_rejections": (1, 1_000_000, True),
    "fault_after_rejections": (1, 1_000_000, True),
    "rate_mismatch_floor_radps": (0.0, 10.0, False),
    "max_position_std_m": (1e-6, 1e6, False),
    "max_age_odometry_s": (1e-4, 3600.0, False),
    "max_age_imu_s": (1e-4, 3600.0, False),
    "max_age_dock_pose_s": (1e-4, 3600.0, False),
    "max_age_steering_s": (1e-4, 3600.0, False),
    "max_latency_s": (0.0, 2.0, False),
    "history_capacity": (8, 1_000_000, True),
    "max_odom_gap_s": (1e-4, 60.0, False),
}


@dataclass(frozen=True, slots=True)
class PoseEstimate:
    """Estimator output at t_s [s]: dock-frame pose, body velocity, bias, 1-sigma std, health.

    stale: names of streams older than their max age; outliers_rejected: gated dock poses;
    nis_last: NIS of the newest dock pose evaluated; nis_mean: mean NIS of accepted dock poses
    (about 3 when the filter is consistent); faults: human-readable estimator faults (a
    re-initialisation from the dock sensor is a recovery, not a fault).
    """

    t_s: float
    pose_dock: Pose2D
    v_mps: float
    omega_radps: float
    gyro_bias_radps: float
    std_x_m: float
    std_y_m: float
    std_yaw_rad: float
    initialised: bool
    stale: tuple[str, ...]
    outliers_rejected: int
    nis_last: float
    nis_mean: float
    dock_updates: int = 0
    dock_streak: int = 0
    """Consecutive valid dock poses accepted (reset by an invalid sample or a long gap)."""
    dock_age_s: float = math.inf
    """Age of the newest accepted dock pose [s] (inf if none)."""
    odometry_rejected: int = 0
    imu_rejected: int = 0
    steering_rejected: int = 0
    reinitialisations: int = 0
    rate_resyncs: int = 0
    """Times both rate sensors disagreed with the prior and the v/omega covariance was reset."""
    faults: tuple[str, ...] = ()
    wheel_scale_left: float = 1.0
    """Estimated true / nominal radius of the left wheel (encoder scale state) [-]."""
    wheel_scale_right: float = 1.0
    """Estimated true / nominal radius of the right wheel [-]."""
    zero_velocity_updates: int = 0
    """Odometry samples applied as a standstill (zero-velocity) update."""
    last_reinit_t_s: float = -math.inf
    """Time of the newest re-initialisation from the dock sensor [s] (-inf if none)."""


# slot descriptors of PoseEstimate in field order (for _pose_estimate)
_POSE_ESTIMATE_SETTERS = tuple(PoseEstimate.__dict__[f.name].__set__
                               for f in fields(PoseEstimate))


def _make_pose_estimate() -> object:
    """Build _pose_estimate: the slot setters of PoseEstimate unrolled (no loop, no zip)."""
    names = [f"s{i}" for i in range(len(_POSE_ESTIMATE_SETTERS))]
    body = "".join(f"    {n}(obj, values[{i}])\n" for i, n in enumerate(names))
    src = (f"def _pose_estimate(values, *, _new=_new, _cls=_cls, "
           f"{', '.join(f'{n}={n}' for n in names)}):\n    obj = _new(_cls)\n{body}"
           "    return obj\n")
    env: dict[str, object] = dict(zip(names, _POSE_ESTIMATE_SETTERS, strict=True))
    env["_new"] = object.__new__
    env["_cls"] = PoseEstimate
    exec(src, env)  # noqa: S102 - generated from the dataclass fields, no outside input
    return env["_pose_estimate"]


_pose_estimate_unrolled = _make_pose_estimate()


def _pose_estimate(values: tuple[object, ...]) -> PoseEstimate:
    """PoseEstimate(*values) (all fields, in order) without the frozen dataclass __init__.

    The generated __init__ of a frozen dataclass sets each of the 26 fields through
    object.__setattr__ (~2.5 us, a tenth of a tick); writing the slots directly is the same
    object (tests compare the two) at a third of the cost.
    """
    return _pose_estimate_unrolled(values)  # type: ignore[operator, no-any-return]


def _pose2d(x_m: float, y_m: float, yaw_rad: float) -> Pose2D:
    """Pose2D(x_m, y_m, yaw_rad) [m, m, rad]."""
    return Pose2D(x_m, y_m, yaw_rad)


def tick_delta(new_ticks: int, old_ticks: int) -> int:
    """Signed difference of two wrapping uint16 counters (modulo 65536, in [-32768, 32767])."""
    return ((int(new_ticks) - int(old_ticks) + TICK_MODULO // 2) % TICK_MODULO) - TICK_MODULO // 2


def _inverse_sym(s: list[list[float]], r: tuple[float, ...]) -> list[list[float]] | None:
    """Inverse of the symmetric m x m matrix s + diag(r) (m = 1..3), None if not positive."""
    m = len(r)
    if m == 1:
        a = s[0][0] + r[0]
        return [[1.0 / a]] if a > 0.0 else None
    if m == 2:
        a = s[0][0] + r[0]
        b = 0.5 * (s[0][1] + s[1][0])
        d = s[1][1] + r[1]
        det = a * d - b * b
        if not (a > 0.0 and det > 0.0):
            return None
        return [[d / det, -b / det], [-b / det, a / det]]
    a = s[0][0] + r[0]
    b = 0.5 * (s[0][1] + s[1][0])
    c = 0.5 * (s[0][2] + s[2][0])
    d = s[1][1] + r[1]
    e = 0.5 * (s[1][2] + s[2][1])
    f = s[2][2] + r[2]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    if not (a > 0.0 and c22 > 0.0 and det > 0.0):  # leading minors: positive definite
        return None
    i = 1.0 / det
    c01 *= i
    c02 *= i
    c12 = (b * c - a * e) * i
    return [[c00 * i, c01, c02], [c01, (a * f - c * c) * i, c12], [c02, c12, c22 * i]]


def _event_key(e: tuple[float, int, object]) -> tuple[float, int]:
    return e[0], e[1]


class DockEstimator:
    """EKF over [x, y, psi, v, omega, gyro_bias, c, d] in the dock frame; feed it Measurements.

    Use `step(measurements, t_s)` once per control tick, or the add_* methods and `predict_to`.
    The filter state lives in a filterpy ExtendedKalmanFilter (`x`, `P`, `F`, `Q`); predict and
    update are computed here on its arrays in place (see the module docstring).
    """

    def __init__(self, params: EstimatorParams | None = None) -> None:
        self.params = params if params is not None else EstimatorParams()
        p = self.params
        self._m_per_tick = 2.0 * math.pi * p.wheel_radius_m / p.ticks_per_rev
        self._chi2_1 = p.chi2(1, p.rate_gate_probability)
        self._chi2_2 = p.chi2(2, p.rate_gate_probability)
        self._chi2_3 = p.chi2(3)
        self._expected = STREAM_NAMES if p.wheelbase_m > 0.0 else STREAM_NAMES[:3]
        self._max_age = {
            "odometry": p.max_age_odometry_s,
            "imu": p.max_age_imu_s,
            "dock_pose": p.max_age_dock_pose_s,
            "steering": p.max_age_steering_s,
        }
        self._expected_ages = tuple((n, self._max_age[n]) for n in self._expected)
        b = p.track_width_m
        self._q4 = 0.25 * b * b
        # measurement Jacobians, stored transposed (NX x m); the constant ones are set once,
        # the encoder rows (v_enc, omega_enc: bilinear in v, omega, c, d) per sample
        self._Ht_odo = np.zeros((NX, 2))
        self._Ht_zupt = np.zeros((NX, 2))  # standstill: v = 0, omega = 0
        self._Ht_zupt[IV, 0] = self._Ht_zupt[IW, 1] = 1.0
        zv = p.zupt_std_mps**2
        self._r_zupt = (0.5 * zv, 2.0 * zv / (b * b))
        self._Ht_gyro = np.zeros((NX, 1))
        self._Ht_gyro[IW, 0] = self._Ht_gyro[IB, 0] = 1.0
        self._r_gyro = (p.gyro_std_radps**2,)
        self._Ht_odo_gyro = np.zeros((NX, 3))  # rows v, omega (odometry), omega + bias (gyro)
        self._Ht_odo_gyro[IW, 2] = self._Ht_odo_gyro[IB, 2] = 1.0
        self._Ht_zupt_gyro = np.zeros((NX, 3))
        self._Ht_zupt_gyro[IV, 0] = self._Ht_zupt_gyro[IW, 1] = 1.0
        self._Ht_zupt_gyro[IW, 2] = self._Ht_zupt_gyro[IB, 2] = 1.0
        self._odo_rows = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # (1 + c, q4 d, v, q4 omega, d, omega)
        # flat views of the two matrices with encoder rows and the flat indices of those entries
        # (d v_enc / d(v, omega, c, d), then d omega_enc / d(v, omega, c, d))
        self._Ht_odo_f = self._Ht_odo.reshape(-1)
        self._Ht_odo_gyro_f = self._Ht_odo_gyro.reshape(-1)
        self._odo_idx = {m: tuple(i * m + col for col in (0, 1) for i in (IV, IW, IC, ID))
                         for m in (2, 3)}
        self._Ht_steer = np.zeros((NX, 1))
        self._Ht_steer[IW, 0] = 1.0
        self._Ht_dock = np.zeros((NX, 3))
        self._Ht_dock[IX, 0] = self._Ht_dock[IY, 1] = self._Ht_dock[IPSI, 2] = 1.0
        # preallocated work arrays of the update (by measurement dimension m = 1..3), all stored
        # transposed so that every product writes C-contiguous rows
        self._Bt = {m: np.zeros((m, NX)) for m in (1, 2, 3)}  # H P = (P H')' (P symmetric)
        self._S = {m: np.zeros((m, m)) for m in (1, 2, 3)}  # H P H'
        # [S^-1 ; (S^-1 y)'] ((m + 1) x m) and its product with H P: [K' ; (K y)'] ((m + 1) x NX),
        # i.e. the gain and the state correction in one product (S^-1 y formed in _apply)
        self._Si_aug = {m: np.zeros((m + 1, m)) for m in (1, 2, 3)}
        self._Kt_aug = {m: np.zeros((m + 1, NX)) for m in (1, 2, 3)}
        # per m: (H P, [S^-1 ; w'] and its flat view, [K' ; (K y)'], K (a view), K y (a view))
        self._work = {m: (self._Bt[m], self._Si_aug[m], self._Si_aug[m].reshape(-1),
                          self._Kt_aug[m], self._Kt_aug[m][:m].T, self._Kt_aug[m][m])
                      for m in (1, 2, 3)}
        self._T = np.zeros((NX, NX))
        walk = p.wheel_scale_walk_rths**2
        self._q_unit = np.diag([p.pos_noise_m_rths**2, p.pos_noise_m_rths**2,
                                p.yaw_noise_rad_rths**2, p.accel_noise_mps2_rthz**2,
                                p.yaw_accel_noise_radps2_rthz**2,
                                p.gyro_bias_walk_radps_rths**2,
                                0.5 * walk, 2.0 * walk / (b * b)])
        self._q_unit_diag = self._q_unit.diagonal().copy()
        self._q_diag_dt = np.zeros(NX)
        self._ones_p = np.ones(NX * NX)
        cap = p.history_capacity
        self._hist_t = [0.0] * cap
        self._hist_x = [0.0] * cap
        self._hist_y = [0.0] * cap
        self._hist_psi = [0.0] * cap
        self._cap = cap
        self._rate_check_age = 2.5 * p.max_age_odometry_s
        self._max_pos_var = p.max_position_std_m**2
        # per-sample constants of the odometry noise and the rate consistency check (the same
        # sub-expressions as written out there, so the same rounding)
        self._var_quant = self._m_per_tick * self._m_per_tick / 6.0
        self._var_speed = p.wheel_speed_std_mps**2
        self._var_slip = p.wheel_slip_rths * p.wheel_slip_rths * 0.5
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Forget everything: pose unknown, counters zero, history empty."""
        p = self.params
        kf = ExtendedKalmanFilter(dim_x=NX, dim_z=3)
        g_var = p.wheel_scale_std**2
        b = p.track_width_m
        kf.P = np.diag([100.0, 100.0, math.pi**2, p.init_v_std_mps**2,
                        p.init_omega_std_radps**2, p.init_bias_std_radps**2,
                        0.5 * g_var, 2.0 * g_var / (b * b)])
        kf.Q = np.zeros((NX, NX))
        self._q_dt = 0.0  # the dt of the Q dt held in kf.Q (0: none yet)
        self._kf = kf
        self._P_flat = kf.P.reshape(NX * NX)  # views, valid while kf.P / kf.F are not rebound
        self._Ft = kf.F.T
        self._F_flat = kf.F.reshape(NX * NX)
        self._P_diag = self._P_flat[::NX + 1]
        self._x_flat = kf.x.reshape(NX)
        self._t: float | None = None
        self._initialised = False
        self._odo_x = self._odo_y = self._odo_psi = 0.0
        self._hist_n = 0
        self._hist_head = 0
        self._last_t = dict.fromkeys(STREAM_NAMES, -math.inf)
        self._prev_odo: WheelOdometry | None = None
        self.outliers_rejected = 0
        self.odometry_rejected = 0
        self.imu_rejected = 0
        self.steering_rejected = 0
        self.dock_updates = 0
        self.dock_invalid = 0
        self.dock_low_quality = 0
        self.dock_too_old = 0
        self.reinitialisations = 0
        self._last_reinit_t = -math.inf
        self._dock_reject_run = 0
        self._odo_reject_run = 0
        self._imu_reject_run = 0
        self.rate_resyncs = 0
        self._odo_omega = 0.0
        self._odo_omega_var = 0.0
        self._odo_omega_t = -math.inf
        self._rate_mismatch = 0.0
        self._rate_mismatch_run = 0
        self._still_run = 0
        self.zero_velocity_updates = 0
        self._dock_streak = 0
        self._last_dock_accept_t = -math.inf
        self._nis_last = math.nan
        self._nis_sum = 0.0
        self._nis_count = 0
        self._diverged = False

    def initialise_pose(self, pose_dock: Pose2D, std_xy_m: float, std_yaw_rad: float) -> None:
        """Set a prior pose (e.g. from a map) with 1-sigma std [m], [rad]; marks initialised."""
        for name, val in (("std_xy_m", std_xy_m), ("std_yaw_rad", std_yaw_rad)):
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name}={val!r}: expected a finite std > 0")
        for name, val in (("pose_dock.x_m", pose_dock.x_m), ("pose_dock.y_m", pose_dock.y_m),
                          ("pose_dock.yaw_rad", pose_dock.yaw_rad)):
            if not math.isfinite(val):
                raise ValueError(f"{name}={val!r}: expected a finite number")
        self._set_pose(pose_dock.x_m, pose_dock.y_m, pose_dock.yaw_rad,
                       (std_xy_m**2, std_xy_m**2, std_yaw_rad**2))

    def _set_pose(self, x: float, y: float, yaw: float, var: tuple[float, float, float]) -> None:
        """Set x, y, psi with independent variances var; forget their correlations."""
        kf = self._kf
        kf.x[IX, 0] = x
        kf.x[IY, 0] = y
        kf.x[IPSI, 0] = wrap_angle(yaw)
        P = kf.P
        P[0:3, :] = 0.0
        P[:, 0:3] = 0.0
        P[IX, IX] = var[0]
        P[IY, IY] = var[1]
        P[IPSI, IPSI] = var[2]
        self._initialised = True
        self._dock_reject_run = 0

    @property
    def initialised(self) -> bool:
        """True once the pose is known (first dock pose or initialise_pose)."""
        return self._initialised

    @property
    def state(self) -> np.ndarray:
        """Copy of the state vector [x, y, psi, v, omega, bias, c, d] (8,)."""
        return self._kf.x[:, 0].copy()

    @property
    def covariance(self) -> np.ndarray:
        """Copy of the 8x8 state covariance."""
        return self._kf.P.copy()

    # ------------------------------------------------------------------ predict
    def predict_to(self, t_s: float) -> None:
        """Propagate the state to t_s [s] with the exact unicycle arc (never backwards).

        x += arc; P = F P F' + Q dt, written in place into the filterpy object's x, F, Q, P.
        """
        if self._t is None:
            self._t = t_s
            self._record(t_s)
            return
        dt = t_s - self._t
        if not dt > 0.0:
            return
        kf = self._kf
        _, _, psi, v, w, _, _, _ = self._x_flat.tolist()
        h = 0.5 * w * dt
        if abs(h) < 1e-4:
            sinc = 1.0 - h * h / 6.0
            dsinc = -h / 3.0
        else:
            sh = math.sin(h)
            sinc = sh / h
            dsinc = (h * math.cos(h) - sh) / (h * h)
        s = v * dt * sinc
        ds_dv = dt * sinc
        ds_dw = v * dt * dsinc * 0.5 * dt
        phi = psi + h
        c = math.cos(phi)
        sn = math.sin(phi)
        sc = s * c
        ss = s * sn
        F = self._F_flat  # flat view of kf.F (row-major 8 x 8)
        F[2] = -ss
        F[3] = c * ds_dv
        F[4] = c * ds_dw - ss * 0.5 * dt
        F[10] = sc
        F[11] = sn * ds_dv
        F[12] = sn * ds_dw + sc * 0.5 * dt
        F[20] = dt
        xf = self._x_flat
        xf[IX] += sc
        xf[IY] += ss
        xf[IPSI] = wrap_angle(psi + w * dt)
        P = kf.P
        T = self._T
        kf.F.dot(P, out=T)  # ndarray.dot: np.dot's product, half the call cost
        T.dot(self._Ft, out=P)
        if dt != self._q_dt:  # Q dt is kept in kf.Q: recomputed only when the period changes
            np.multiply(self._q_unit, dt, out=kf.Q)
            np.multiply(self._q_unit_diag, dt, out=self._q_diag_dt)
            self._q_dt = dt
        P_diag = self._P_diag  # Q is diagonal: only the diagonal of P changes
        P_diag += self._q_diag_dt
        # dead-reckoning track for the latency compensation (same arc, no corrections)
        phi_o = self._odo_psi + h
        self._odo_x += s * math.cos(phi_o)
        self._odo_y += s * math.sin(phi_o)
        self._odo_psi += w * dt
        self._t = t_s
        i = self._hist_head  # _record(t_s), inlined
        self._hist_t[i] = t_s
        self._hist_x[i] = self._odo_x
        self._hist_y[i] = self._odo_y
        self._hist_psi[i] = self._odo_psi
        cap = self._cap
        self._hist_head = (i + 1) % cap
        if self._hist_n < cap:
            self._hist_n += 1

    def _record(self, t_s: float) -> None:
        i = self._hist_head
        self._hist_t[i] = t_s
        self._hist_x[i] = self._odo_x
        self._hist_y[i] = self._odo_y
        self._hist_psi[i] = self._odo_psi
        cap = self._cap
        self._hist_head = (i + 1) % cap
        if self._hist_n < cap:
            self._hist_n += 1

    def _track_at(self, t_s: float) -> tuple[float, float, float] | None:
        """Dead-reckoning track pose at t_s [s] (linear interpolation) or None if too old.

        Before the filter's first time stamp the track is taken as standing still.
        """
        cap = self._cap
        n = self._hist_n
        i = (self._hist_head - 1) % cap
        if n == 0:
            return None
        if t_s >= self._hist_t[i]:
            return self._hist_x[i], self._hist_y[i], self._hist_psi[i]
        for _ in range(n - 1):
            j = (i - 1) % cap
            tj = self._hist_t[j]
            if tj <= t_s:
                ti = self._hist_t[i]
                a = (t_s - tj) / (ti - tj) if ti > tj else 1.0
                return (self._hist_x[j] + a * (self._hist_x[i] - self._hist_x[j]),
                        self._hist_y[j] + a * (self._hist_y[i] - self._hist_y[j]),
                        self._hist_psi[j] + a * (self._hist_psi[i] - self._hist_psi[j]))
            i = j
        if n < cap:  # the track holds everything since the filter started: no motion before it
            return self._hist_x[i], self._hist_y[i], self._hist_psi[i]
        return None

    # ------------------------------------------------------------------ gated update
    def _hph(self, Ht: np.ndarray) -> list[list[float]]:
        """B' = H P (= (P H')', P symmetric) into the work array of that size; returns H P H'.

        H P H' is m x m, without R.
        """
        m = Ht.shape[1]
        Bt = self._Bt[m]
        Ht.T.dot(self._kf.P, out=Bt)
        S = self._S[m]
        Bt.dot(Ht, out=S)
        return S.tolist()  # type: ignore[no-any-return]

    def _apply(self, si: list[list[float]], y: tuple[float, ...]) -> None:
        """x += K y, P -= K B' with K = B S^-1 (B = P H' from the preceding _hph of that m).

        w = S^-1 y is formed here (m^2 products), so one product [S^-1 ; w'] B' gives K' and
        (K y)' = w' B' together (the same values as (B S^-1) y up to rounding).
        """
        kf = self._kf
        m = len(y)
        Bt, si_aug, si_aug_flat, Kt_aug, K, dx = self._work[m]
        if m == 3:
            (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = si
            y0, y1, y2 = y
            si_aug_flat[:] = (a0, a1, a2, b0, b1, b2, c0, c1, c2, a0 * y0 + b0 * y1 + c0 * y2,
                              a1 * y0 + b1 * y1 + c1 * y2, a2 * y0 + b2 * y1 + c2 * y2)
        elif m == 2:
            (a0, a1), (b0, b1) = si
            y0, y1 = y
            si_aug_flat[:] = (a0, a1, b0, b1, a0 * y0 + b0 * y1, a1 * y0 + b1 * y1)
        else:
            a0 = si[0][0]
            si_aug_flat[:] = (a0, a0 * y[0])
        si_aug.dot(Bt, out=Kt_aug)
        xf = self._x_flat
        xf += dx
        xf[IPSI] = wrap_angle(xf.item(IPSI))
        T = self._T
        K.dot(Bt, out=T)  # K S K' = K (P H')'
        P = kf.P
        P -= T

    def _gated_update(self, Ht: np.ndarray, y: tuple[float, ...], r: tuple[float, ...],
                      chi2: float) -> tuple[bool, float]:
        """EKF update with innovation y, Jacobian H (given as Ht = H', NX x m), R = diag(r).

        The gate comes first: NIS = y' S^-1 y with S = H P H' + R; only if NIS <= chi2 the
        update x += K y, P -= K S K' (K = P H' S^-1) is applied, in place on the filterpy
        object's x and P. Returns (accepted, nis); a non-finite or non-positive S is rejected.
        """
        si = _inverse_sym(self._hph(Ht), r)
        if si is None:
            return False, math.nan
        nis = 0.0
        for i, row in enumerate(si):
            acc = 0.0
            for j, s_ij in enumerate(row):
                acc += s_ij * y[j]
            nis += y[i] * acc
        if not nis <= chi2:  # also rejects NaN
            return False, nis
        self._apply(si, y)
        return True, nis

    # ------------------------------------------------------------------ measurements
    def _odometry_innovation(self, sample: WheelOdometry
                             ) -> tuple[bool, tuple[float, float], tuple[float, float]] | None:
        """Predict to the sample, book it; (standstill, y, diag R) or None (no update).

        y, R: innovation and noise of the encoder (v, omega); their Jacobian rows are left in
        self._odo_rows (see _fill_odo). standstill: both tick deltas have been zero for
        zupt_after_samples samples (a zero-velocity update is tried first).
        """
        t_s = sample.t_s
        self.predict_to(t_s)
        last = self._last_t  # _seen("odometry", t_s), inlined
        if t_s > last["odometry"]:
            last["odometry"] = t_s
        prev = self._prev_odo
        if prev is None:
            self._prev_odo = sample
            return None
        dt = sample.t_vehicle_s - prev.t_vehicle_s
        if not dt > 0.0:
            return None  # duplicate or reordered (older) frame: keep the newer reference
        self._prev_odo = sample
        p = self.params
        if dt > p.max_odom_gap_s:
            self._still_run = 0
            return None  # restart the delta reference after a gap
        # tick_delta, inlined
        n_l = ((int(sample.left_ticks) - int(prev.left_ticks) + _HALF_MOD) % TICK_MODULO
               - _HALF_MOD)
        n_r = ((int(sample.right_ticks) - int(prev.right_ticks) + _HALF_MOD) % TICK_MODULO
               - _HALF_MOD)
        if n_l == 0 and n_r == 0:
            self._still_run += 1
        else:
            self._still_run = 0
        mpt = self._m_per_tick
        inv_dt = 1.0 / dt
        u_l = n_l * mpt * inv_dt  # encoder wheel speeds at the nominal radius [m/s]
        u_r = n_r * mpt * inv_dt
        b = p.track_width_m
        v_z = 0.5 * (u_l + u_r)
        w_z = (u_r - u_l) / b
        var_wheel = (self._var_quant * inv_dt * inv_dt + self._var_speed
                     + self._var_slip * (u_l * u_l + u_r * u_r) * inv_dt)
        _, _, _, v, w, _, c, d = self._x_flat.tolist()
        c1 = 1.0 + c
        q4 = self._q4
        self._odo_rows = (c1, q4 * d, v, q4 * w, d, w)  # for the rows of H (_fill_odo)
        self._odo_omega = w_z
        self._odo_omega_var = r1 = 2.0 * var_wheel / (b * b)
        self._odo_omega_t = sample.t_s
        return (self._still_run >= p.zupt_after_samples,
                (v_z - (c1 * v + q4 * d * w), w_z - (c1 * w + d * v)), (0.5 * var_wheel, r1))

    def _fill_odo(self, h: np.ndarray, m: int) -> None:
        """Write the newest sample's encoder Jacobian into columns 0, 1 of Ht (flat view h, m).

        Column 0 (v_enc): (1 + c, b^2/4 d, v, b^2/4 omega) at (v, omega, c, d); column 1
        (omega_enc): (d, 1 + c, omega, v).
        """
        c1, q4d, v, q4w, d, w = self._odo_rows
        i0, i1, i2, i3, i4, i5, i6, i7 = self._odo_idx[m]
        h[i0] = c1
        h[i1] = q4d
        h[i2] = v
        h[i3] = q4w
        h[i4] = d
        h[i5] = c1
        h[i6] = w
        h[i7] = v

    def _odometry_result(self, ok: bool) -> None:
        if ok:
            self._odo_reject_run = 0
        else:
            self.odometry_rejected += 1
            self._odo_reject_run += 1

    def _odometry_update(self, still: bool, y: tuple[float, float], r: tuple[float, float],
                         t_s: float) -> bool:
        """Zero-velocity update if still and it passes its gate, else the encoder update."""
        if still:
            x = self._kf.x
            ok, _ = self._gated_update(self._Ht_zupt, (-x.item(IV), -x.item(IW)), self._r_zupt,
                                       self._chi2_2)
            if ok:
                self.zero_velocity_updates += 1
                self._odometry_result(True)
                return True
        Ht = self._Ht_odo
        self._fill_odo(self._Ht_odo_f, 2)
        ok, _ = self._gated_update(Ht, y, r, self._chi2_2)
        if not ok and self._should_resync(self._imu_reject_run, "imu", t_s,
                                          self._odo_reject_run + 1):
            ok, _ = self._gated_update(Ht, y, r, self._chi2_2)
        self._odometry_result(ok)
        return ok

    def add_odometry(self, sample: WheelOdometry) -> bool:
        """Wheel tick deltas since the previous sample -> (v, omega) update; True if applied."""
        inn = self._odometry_innovation(sample)
        if inn is None:
            return False
        return self._odometry_update(*inn, sample.t_s)

    def _fused_rates(self, Ht: np.ndarray, y: tuple[float, float], r: tuple[float, float],
                     y2: float) -> int:
        """Odometry rows (0, 1) and gyro row (2) of Ht as one update if both pass their gates.

        Returns 2 if applied, 1 if the odometry passes but the gyro (conditioned on it, as the
        sequential update gates it) does not, 0 if the odometry does not pass.
        """
        y0, y1 = y
        s = self._hph(Ht)
        a = s[0][0] + r[0]
        b = 0.5 * (s[0][1] + s[1][0])
        d = s[1][1] + r[1]
        det = a * d - b * b
        if not (a > 0.0 and det > 0.0):
            return 0
        i00, i01, i11 = d / det, -b / det, a / det
        nis_odo = y0 * (i00 * y0 + i01 * y1) + y1 * (i01 * y0 + i11 * y1)
        if not nis_odo <= self._chi2_2:
            return 0
        # gyro innovation and variance given the odometry (the sequential update's)
        g0, g1 = s[2][0], s[2][1]
        t0 = i00 * g0 + i01 * g1
        t1 = i01 * g0 + i11 * g1
        s_g = s[2][2] + self._r_gyro[0] - (g0 * t0 + g1 * t1)
        y_g = y2 - (t0 * y0 + t1 * y1)
        if not (s_g > 0.0 and y_g * y_g / s_g <= self._chi2_1):
            return 1
        # joint S^-1 by blocks: the odometry block's inverse and the Schur complement s_g of
        # the gyro row
        g = 1.0 / s_g
        i02, i12 = -t0 * g, -t1 * g
        si = [[i00 + t0 * t0 * g, i01 + t0 * t1 * g, i02],
              [i01 + t0 * t1 * g, i11 + t1 * t1 * g, i12],
              [i02, i12, g]]
        self._apply(si, (y0, y1, y2))
        return 2

    def _add_odometry_and_imu(self, odo: WheelOdometry, imu: ImuSample) -> None:
        """add_odometry(odo) then add_imu(imu) for samples of the same receive time, fused.

        When both innovations pass their gates (the gyro's conditioned on the odometry, as the
        sequential updates gate it) they are applied as one 3-row update, which is the same
        linear update as the two sequential ones; otherwise the sequential path runs.
        """
        inn = self._odometry_innovation(odo)
        if inn is None:
            self.add_imu(imu)
            return
        still, y, r = inn
        rows = self._odo_rows
        v = rows[2]
        w = rows[5]
        y2 = imu.yaw_rate_radps - (w + self._x_flat.item(IB))
        res = 0
        if still:
            res = self._fused_rates(self._Ht_zupt_gyro, (-v, -w), self._r_zupt, y2)
            if res == 2:
                self.zero_velocity_updates += 1
        if res == 0:
            self._fill_odo(self._Ht_odo_gyro_f, 3)
            res = self._fused_rates(self._Ht_odo_gyro, y, r, y2)
        if res != 2:
            self._odometry_update(still, y, r, odo.t_s)
            self.add_imu(imu)
            return
        self._odo_reject_run = 0  # _odometry_result(True)
        t_imu = imu.t_s  # _seen("imu", t_imu) (add_imu's predict_to: same time as the odometry)
        last = self._last_t
        if t_imu > last["imu"]:
            last["imu"] = t_imu
        self._imu_reject_run = 0
        self._check_rate_consistency(imu)

    def _seen(self, stream: str, t_s: float) -> None:
        """Note a sample of stream received at t_s [s] (the newest time wins)."""
        if t_s > self._last_t[stream]:
            self._last_t[stream] = t_s

    def _should_resync(self, other_run: int, other: str, t_s: float, own_run: int) -> bool:
        """Both rate sensors disagree with the prior (or the other is silent): the prior is wrong.

        Resets the v / omega covariance to its initial value so the sensors re-capture the rates
        (a manoeuvre faster than the process noise allows); True if a resync was done.
        """
        other_silent = t_s - self._last_t[other] > self._max_age[other]
        if not (other_run >= 1 or (other_silent and own_run >= 3)):
            return False
        p = self.params
        P = self._kf.P
        P[IV:IW + 1, :] = 0.0
        P[:, IV:IW + 1] = 0.0
        P[IV, IV] = p.init_v_std_mps**2
        P[IW, IW] = p.init_omega_std_radps**2
        self.rate_resyncs += 1
        return True

    def add_imu(self, sample: ImuSample) -> bool:
        """Gyro update z = omega + bias [rad/s]; True if applied."""
        self.predict_to(sample.t_s)
        self._seen("imu", sample.t_s)
        x = self._kf.x
        y = (sample.yaw_rate_radps - (x.item(IW) + x.item(IB)),)
        ok, _ = self._gated_update(self._Ht_gyro, y, self._r_gyro, self._chi2_1)
        if not ok and self._should_resync(self._odo_reject_run, "odometry", sample.t_s,
                                          self._imu_reject_run + 1):
            ok, _ = self._gated_update(self._Ht_gyro, y, self._r_gyro, self._chi2_1)
        if ok:
            self._imu_reject_run = 0
        else:
            self.imu_rejected += 1
            self._imu_reject_run += 1
        self._check_rate_consistency(sample)
        return ok

    def _check_rate_consistency(self, sample: ImuSample) -> None:
        """Count consecutive gyro samples whose yaw rate disagrees with the encoders' yaw rate.

        Both corrected by the filter: the encoders' for the scale states (omega_enc - d v) /
        (1 + c), the gyro's for the bias.
        """
        p = self.params
        if sample.t_s - self._odo_omega_t > self._rate_check_age:
            self._rate_mismatch_run = 0
            return
        kf = self._kf
        _, _, _, v, _, bias, c, d = self._x_flat.tolist()
        w_enc = (self._odo_omega - d * v) / (1.0 + c)
        r = w_enc - (sample.yaw_rate_radps - bias)
        P = kf.P
        sigma = math.sqrt(self._odo_omega_var + self._r_gyro[0] + P.item(IB, IB)
                          + v * v * P.item(ID, ID))
        self._rate_mismatch = r
        if abs(r) > 5.0 * sigma + p.rate_mismatch_floor_radps:
            self._rate_mismatch_run += 1
        else:
            self._rate_mismatch_run = 0

    def add_steering(self, sample: SteeringFeedback) -> bool:
        """Ackermann pseudo-measurement 0 = omega - v tan(delta)/L; True if applied."""
        self.predict_to(sample.t_s)
        self._seen("steering", sample.t_s)
        L = self.params.wheelbase_m
        if L <= 0.0:
            return False
        delta = sample.steer_rad
        if not (math.isfinite(delta) and abs(delta) < 1.4):
            self.steering_rejected += 1
            return False
        x = self._kf.x
        v = x.item(IV)
        tan_d = math.tan(delta)
        k = tan_d / L
        Ht = self._Ht_steer
        Ht[IV, 0] = -k
        sec2 = 1.0 + tan_d * tan_d
        p = self.params
        r = ((v * sec2 / L * p.steer_std_rad) ** 2 + p.steer_model_std_radps**2,)
        ok, _ = self._gated_update(Ht, (0.0 - (x.item(IW) - v * k),), r, self._chi2_1)
        if not ok:
            self.steering_rejected += 1
        return ok

    def add_dock_pose(self, sample: DockPoseSample) -> bool:
        """Latency-compensated dock pose update (or initialisation); True if applied."""
        self.predict_to(sample.t_s)
        p = self.params
        if not sample.valid:
            self.dock_invalid += 1
            self._dock_streak = 0
            return False
        pose = sample.pose_dock
        if not (math.isfinite(pose.x_m) and math.isfinite(pose.y_m)
                and math.isfinite(pose.yaw_rad) and math.isfinite(sample.latency_s)):
            self.dock_invalid += 1
            self._dock_streak = 0
            return False
        if sample.quality < p.dock_min_quality:
            self.dock_low_quality += 1
            return False
        latency = min(max(sample.latency_s, 0.0), p.max_latency_s) if p.compensate_latency else 0.0
        t_now = self._t if self._t is not None else sample.t_s
        past = self._track_at(t_now - latency)
        if past is None:
            self.dock_too_old += 1
            return False
        self._seen("dock_pose", sample.t_s)
        if sample.t_s - self._last_dock_accept_t > p.max_age_dock_pose_s:
            self._dock_streak = 0
        # motion D from the track at t - latency to the track now, in the earlier body frame
        ex = self._odo_x - past[0]
        ey = self._odo_y - past[1]
        cp = math.cos(past[2])
        sp = math.sin(past[2])
        ddx = cp * ex + sp * ey
        ddy = -sp * ex + cp * ey
        dpsi = self._odo_psi - past[2]
        inflation = p.dock_quality_var_factor ** (7 - min(max(sample.quality, 0), 7))
        r_xy = p.dock_xy_std_m**2 * inflation + p.pos_noise_m_rths**2 * latency
        r = (r_xy, r_xy, p.dock_yaw_std_rad**2 * inflation + p.yaw_noise_rad_rths**2 * latency)
        if not self._initialised:
            self._init_from_dock(pose, ddx, ddy, dpsi, r)
            return True
        x = self._kf.x
        a = x.item(IPSI) - dpsi  # heading at t - latency
        ca = math.cos(a)
        sa = math.sin(a)
        ax = ca * ddx - sa * ddy
        ay = sa * ddx + ca * ddy
        Ht = self._Ht_dock
        Ht[IPSI, 0] = ay
        Ht[IPSI, 1] = -ax
        y = (pose.x_m - (x.item(IX) - ax), pose.y_m - (x.item(IY) - ay),
             wrap_angle(pose.yaw_rad - wrap_angle(a)))
        ok, nis = self._gated_update(Ht, y, r, self._chi2_3)
        self._nis_last = nis
        if ok:
            self._accept_dock(sample.t_s, nis)
            return True
        self.outliers_rejected += 1
        self._dock_reject_run += 1
        if self._dock_reject_run >= p.reinit_after_rejections:
            # the run was the filter disagreeing with the camera, not outliers
            self.outliers_rejected -= self._dock_reject_run
            self.reinitialisations += 1
            self._last_reinit_t = sample.t_s  # a recovery (reported), not a fault
            self._init_from_dock(pose, ddx, ddy, dpsi, r)
        return False

    def _init_from_dock(self, pose: Pose2D, ddx: float, ddy: float, dpsi: float,
                        var: tuple[float, float, float]) -> None:
        """Initialise x, y, psi from a dock pose at t - latency composed with the motion D."""
        c = math.cos(pose.yaw_rad)
        s = math.sin(pose.yaw_rad)
        self._set_pose(pose.x_m + c * ddx - s * ddy, pose.y_m + s * ddx + c * ddy,
                       pose.yaw_rad + dpsi, var)
        self._accept_dock(self._t if self._t is not None else 0.0, math.nan)

    def _accept_dock(self, t_s: float, nis: float) -> None:
        self.dock_updates += 1
        self._dock_streak += 1
        self._dock_reject_run = 0
        self._last_dock_accept_t = t_s
        if math.isfinite(nis):
            self._nis_sum += nis
            self._nis_count += 1

    # ------------------------------------------------------------------ per tick
    def process(self, meas: Measurements) -> None:
        """Apply every sample of meas in receive-time order, then predict to meas.t_s.

        Ties in receive time go odometry, IMU, steering, dock pose (then arrival order).
        """
        odo = meas.odometry
        imu = meas.imu
        if (len(odo) == 1 and len(imu) == 1 and not meas.steering and not meas.dock_pose
                and odo[0].t_s == imu[0].t_s):  # the usual tick: one of each, same time
            self._add_odometry_and_imu(odo[0], imu[0])
            t_last = self._t
            if t_last is None or meas.t_s > t_last:  # else predict_to would do nothing
                self.predict_to(meas.t_s)
            return
        groups = (odo, imu, meas.steering, meas.dock_pose)
        # the usual tick: already in order (receive times non-decreasing in this order)
        ordered = True
        prev = -math.inf
        for group in groups:
            for s in group:
                if s.t_s < prev:
                    ordered = False
                prev = s.t_s
        if ordered:
            odo, imu = groups[0], groups[1]
            if len(odo) == 1 and len(imu) == 1 and odo[0].t_s == imu[0].t_s:
                self._add_odometry_and_imu(odo[0], imu[0])
            else:
                for s in odo:
                    self.add_odometry(s)
                for s in imu:
                    self.add_imu(s)
            for s in groups[2]:
                self.add_steering(s)
            for s in groups[3]:
                self.add_dock_pose(s)
        else:
            events = [(s.t_s, k, s) for k, group in enumerate(groups) for s in group]
            events.sort(key=_event_key)
            handlers = (self.add_odometry, self.add_imu, self.add_steering, self.add_dock_pose)
            for _, kind, s in events:
                handlers[kind](s)  # type: ignore[operator]
        self.predict_to(meas.t_s)

    def step(self, meas: Measurements, t_s: float | None = None) -> PoseEstimate:
        """One control tick: process(meas), predict to t_s (default meas.t_s), return estimate."""
        self.process(meas)
        t = meas.t_s if t_s is None else t_s
        self.predict_to(t)
        return self.estimate(t)

    def stale_streams(self, t_s: float) -> tuple[str, ...]:
        """Names of the expected streams whose newest sample is older than its max age at t_s."""
        last = self._last_t
        out: tuple[str, ...] = ()
        for name, max_age in self._expected_ages:
            if t_s - last[name] > max_age:
                out += (name,)
        return out

    def _finite(self, x_sum: float | None = None) -> bool:
        """True while every element of the state and covariance is finite (sticky False).

        x_sum: sum of the state vector if the caller has it (saves reading it again).
        """
        if not self._diverged:
            kf = self._kf
            if x_sum is None:
                x_sum = sum(self._x_flat.tolist())
            total = float(self._ones_p.dot(self._P_flat)) + x_sum
            if not math.isfinite(total):  # a NaN or an infinity somewhere (or an overflow)
                self._diverged = not (np.isfinite(kf.x).all() and np.isfinite(kf.P).all())
        return not self._diverged

    def faults(self, t_s: float) -> tuple[str, ...]:
        """Human-readable estimator faults at t_s [s] (empty when healthy)."""
        pos_var = 0.0
        if self._initialised:
            P = self._kf.P
            pos_var = max(P.item(0, 0), 0.0) + max(P.item(1, 1), 0.0)
        return self._faults(t_s, None, pos_var)

    def _faults(self, t_s: float, x_sum: float | None, pos_var: float) -> tuple[str, ...]:
        """faults(t_s); the strings are only built when a fault condition holds.

        pos_var: var x + var y [m^2] (each clipped at 0) if initialised, else 0.
        """
        p = self.params
        n_max = p.fault_after_rejections
        finite = self._finite(x_sum)
        if (finite and self._odo_reject_run < n_max and self._rate_mismatch_run < n_max
                and self._imu_reject_run < n_max and not pos_var > self._max_pos_var):
            return ()  # healthy: no strings built
        out: list[str] = []
        if not finite:
            out.append("estimator diverged: non-finite state or covariance")
        if self._odo_reject_run >= n_max:
            out.append(f"odometry rejected {self._odo_reject_run} consecutive samples "
                       "(inconsistent with gyro / model: encoder fault?)")
        if self._rate_mismatch_run >= n_max:
            out.append(f"encoder yaw rate and gyro disagree by {self._rate_mismatch:+.3f} rad/s "
                       f"for {self._rate_mismatch_run} samples (frozen encoder or gyro?)")
        if self._imu_reject_run >= n_max:
            out.append(f"gyro rejected {self._imu_reject_run} consecutive samples "
                       "(inconsistent with odometry: IMU fault?)")
        if self._initialised:
            std_pos = math.sqrt(pos_var)
            if std_pos > p.max_position_std_m:
                out.append(f"position std {std_pos:.3f} m exceeds max_position_std_m="
                           f"{p.max_position_std_m:g} m")
        return tuple(out)

    def estimate(self, t_s: float | None = None) -> PoseEstimate:
        """Current estimate as a frozen PoseEstimate (stale/faults evaluated at t_s)."""
        t = (self._t if self._t is not None else 0.0) if t_s is None else t_s
        x, y, psi, v, w, b, c, d = self._x_flat.tolist()
        var_x, var_y, var_yaw = self._P_diag.tolist()[:3]
        # max(var, 0.0) without the call (same result for -0.0 and NaN)
        var_x = 0.0 if var_x < 0.0 else var_x
        var_y = 0.0 if var_y < 0.0 else var_y
        var_yaw = 0.0 if var_yaw < 0.0 else var_yaw
        n = self._nis_count
        last = self._last_t  # stale_streams(t), inlined (one call less per tick)
        stale: tuple[str, ...] = ()
        for name, max_age in self._expected_ages:
            if t - last[name] > max_age:
                stale += (name,)
        pos_var = var_x + var_y if self._initialised else 0.0
        n_max = self.params.fault_after_rejections
        if (not self._diverged and self._odo_reject_run < n_max and self._rate_mismatch_run < n_max
                and self._imu_reject_run < n_max and not pos_var > self._max_pos_var
                and math.isfinite(float(self._ones_p.dot(self._P_flat))
                                  + (x + y + psi + v + w + b + c + d))):
            faults: tuple[str, ...] = ()  # healthy (_faults' fast path, inlined)
        else:
            faults = self._faults(t, x + y + psi + v + w + b + c + d, pos_var)
        half = 0.5 * self.params.track_width_m * d
        g_l = 1.0 + c - half  # r_nominal / r_true
        g_r = 1.0 + c + half
        return _pose_estimate_unrolled((  # type: ignore[operator, no-any-return]
            t,
            _pose2d(x, y, psi),
            v,
            w,
            b,
            math.sqrt(var_x),
            math.sqrt(var_y),
            math.sqrt(var_yaw),
            self._initialised,
            stale,
            self.outliers_rejected,
            self._nis_last,
            self._nis_sum / n if n else math.nan,
            self.dock_updates,
            self._dock_streak,
            t - self._last_dock_accept_t,
            self.odometry_rejected,
            self.imu_rejected,
            self.steering_rejected,
            self.reinitialisations,
            self.rate_resyncs,
            faults,
            1.0 / g_l if g_l > 0.0 else math.nan,
            1.0 / g_r if g_r > 0.0 else math.nan,
            self.zero_velocity_updates,
            self._last_reinit_t,
        ))
