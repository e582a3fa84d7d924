"""Dock-frame pose estimator: an extended Kalman filter fed with the link's Measurements.

Why the EKF and not the UKF: the process model (kinematic unicycle, THEORY 5.16) is only mildly
non-linear over one tick and is propagated with the *exact* arc and its analytic Jacobian;
every measurement is linear or bilinear in the state. A UKF would cost 17 sigma-point
propagations per predict for no accuracy gain, and the whole tick has to fit a 1 kHz loop.

State (dock frame, see controller/types.py; x into the dock, a docked vehicle is at (0, 0, 0)):

    X = [x_m, y_m, psi_rad, v_mps, omega_radps, gyro_bias_radps, c, d_1pm]

c and d are the encoders' systematic scale errors (below). Predict (exact arc of constant v,
omega over dt; h = omega*dt/2, chord s = v*dt*sin(h)/h), controller/estimator_motion.py:

    x += s*cos(psi + h)    y += s*sin(psi + h)    psi += omega*dt    (v, omega, bias, c, d:
                                                                      random walks)
    P = F P F' + Q dt      (F: the arc's Jacobian; Q diagonal, the densities of EstimatorParams)

Updates (controller/ekf.py), each gated by its Mahalanobis distance NIS = y' S^-1 y against a
chi-square bound (pose 3 dof at gate_probability, rates at rate_gate_probability); the gate is
evaluated before the update, so a rejected sample leaves the state untouched:

    y = z - h(x),  S = H P H' + R (R diagonal),  K = P H' S^-1,  x += K y,  P -= K H P

Measurement models (z = h(x) + noise; std = 1 sigma of the noise):

- wheel odometry (CAN): raw uint16 tick deltas (signed, modulo 65536) over vehicle-timestamp
  deltas with the nominal wheel radius and ticks/rev give the encoder wheel speeds u_l, u_r.
  They are rim speeds at the NOMINAL radius; the ground moves at the true radius (and slips),
  so u_w = (1 + g_w) v_w with g_w = r_nominal / r_true - 1 (plus slip). The slow part of g is
  in the state, c = (g_l + g_r) / 2 and d = (g_r - g_l) / b (track width b):

      v_enc = (u_r + u_l) / 2 = (1 + c) v + (b^2 / 4) d omega
      omega_enc = (u_r - u_l) / b = (1 + c) omega + d v

  R per wheel: tick quantisation (q^2/6 per delta, over dt^2), wheel_speed_std_mps^2 and the
  fast slip (wheel_slip_rths^2 u^2 / dt); the mean of the two wheels' variances is used for
  both (the diagonal of the (v, omega) covariance exact, its correlation dropped). The scale
  states make gyro bias and a wheel radius difference separable (docs/estimator.md).
- wheel distances (autopilot WHEEL_DISTANCE, cumulative metres per wheel): differences over
  the vehicle-time delta are the wheel speeds u_l, u_r of the same encoder model, without the
  quantisation term.
- zero-velocity update: when both wheels have not moved for zupt_after_samples consecutive
  samples the vehicle stands still: (v, omega) = (0, 0) with zupt_std_mps per wheel replaces the
  encoder update (if it fails its gate, the encoder update is tried). It makes the gyro bias
  observable within a fraction of a second: robots start at rest.
- gyro (CAN IMU, or the autopilot's ATTITUDE yaw rate already turned to the dock frame's CCW
  sign): z = omega + bias, std gyro_std_radps.
- body velocity (autopilot's forward speed estimate): z = v, std body_velocity_std_mps. The
  autopilot's speed is of the ground, so it carries no encoder scale.
- fused rates: a speed sample (encoders or body velocity) and a gyro sample of the same receive
  time are applied as one update when both pass their gates (the gyro's conditioned on the
  speed rows, exactly as a sequential update would gate it): the same linear update as the two
  sequential ones.
- dock pose (latency compensated): a sample describes the pose at t_s - latency_s. A ring
  buffer keeps a *dead-reckoning track* (the same arcs as predict, never corrected,
  controller/estimator_track.py). The motion D from the track at t_s - latency_s to the track
  now, in the body frame at the earlier time, turns the current state into the predicted
  measurement (an odometry-delta / delayed-state update: O(1), no re-filtering):

      pose(t - latency) = pose(t) (-) D:    psi_m = psi - dpsi,
                                            [x_m, y_m] = [x, y] - Rot(psi - dpsi) [dx, dy]

  std dock_xy_std_m, dock_yaw_std_rad (times dock_quality_var_factor per quality step below
  7), plus the slip noise over the latency.
- local pose (autopilot LOCAL_POSITION_NED + yaw): converted to the dock frame with
  controller.frames.ned_to_dock and the dock's local pose (`set_dock_ned`); z = (x, y, psi),
  std local_pose_xy_std_m, local_pose_yaw_std_rad: a slow navigation prior. It initialises the
  pose when nothing else has, is gated like the dock pose, and is NOT fused for
  local_pose_holdoff_s after an accepted dock pose: the autopilot's local frame drifts against
  the dock, and the dock sensor is the reference for docking.
- steering (Ackermann, when wheelbase_m > 0): pseudo-measurement 0 = omega - v tan(delta) / L.
  A steering sample of the fused rates' receive time is one more row of that update, gated
  conditioned on the rate rows (dropped, and counted rejected, if it fails its gate).

Rate sensors: when the speed sensor AND the gyro both disagree with the prior (a manoeuvre
faster than the process noise), the prior is wrong, not the sensors: the v/omega covariance is
reset (`rate_resyncs`). When one disagrees for `fault_after_rejections` samples, or the
scale-corrected encoder yaw rate and the bias-corrected gyro differ by more than 5 sigma + a
floor, it is a fault (frozen encoder, stuck gyro) reported in `faults`.

The first valid, good-quality dock pose (or local pose) initialises x, y, psi (before that
`initialised` is False), unless `initialise_pose` gave a prior. A run of
reinit_after_rejections rejected dock poses re-initialises from the camera: a recovery, not a
fault; counted (`reinitialisations`) and timed (`last_reinit_t_s`) in the estimate.
Staleness: the required streams (EstimatorParams.speed_streams, imu, dock_pose, steering for
a car) each have a maximum age; `stale` lists those older than that (`stale_streams`), and
`rate_streams` names those whose staleness is a safety fault.
A non-finite state or covariance is reported as a fault and stays so until `reset()`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from controller.ekf import IB, IC, ID, IPSI, IV, IW, IX, IY, NX, GatedEkf
from controller.estimator_delay import DelayCompensation
from controller.estimator_health import Counters, FaultMonitor, StreamClock
from controller.estimator_motion import TICK_MODULO, predict_arc, tick_delta
from controller.estimator_params import CHI2_QUANTILES, SPEED_STREAMS, EstimatorParams
from controller.estimator_pose import PoseFixes
from controller.estimator_rates import RateFusion
from controller.estimator_track import DeadReckoningTrack
from controller.frames import DockNed
from controller.types import (
    BodyVelocitySample,
    DockPoseSample,
    ImuSample,
    LocalPoseSample,
    Measurements,
    Pose2D,
    SteeringFeedback,
    WheelDistanceSample,
    WheelOdometry,
)

__all__ = ["CHI2_QUANTILES", "IB", "IC", "ID", "IPSI", "IV", "IW", "IX", "IY", "NX",
           "SPEED_STREAMS", "STREAM_NAMES", "TICK_MODULO", "DockEstimator", "EstimatorParams",
           "PoseEstimate", "tick_delta"]

STREAM_NAMES = ("odometry", "imu", "dock_pose", "steering")
"""The streams of a CAN vehicle (the default required set, steering for a car)."""


class PoseEstimate(NamedTuple):
    """Estimator output at t_s [s]: dock-frame pose, body velocity, bias, 1-sigma std, health.

    stale: names of streams older than their max age; outliers_rejected: gated dock poses;
    nis_last: NIS of the newest dock pose evaluated; nis_mean: mean NIS of accepted dock poses
    (about 3 when the filter is consistent); dock_streak: consecutive valid dock poses accepted
    (reset by an invalid sample or a long gap); dock_age_s: age of the newest accepted dock pose
    (inf if none); rate_resyncs: times both rate sensors disagreed with the prior and the
    v/omega covariance was reset; faults: human-readable estimator faults (a re-initialisation is
    a recovery, not a fault); wheel_scale_left/right: estimated true / nominal wheel radius;
    zero_velocity_updates: samples applied as standstill; last_reinit_t_s: newest
    re-initialisation (-inf if none); local_pose_*: the autopilot's local pose as a prior.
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
    dock_age_s: float = math.inf
    odometry_rejected: int = 0
    imu_rejected: int = 0
    steering_rejected: int = 0
    reinitialisations: int = 0
    rate_resyncs: int = 0
    faults: tuple[str, ...] = ()
    wheel_scale_left: float = 1.0
    wheel_scale_right: float = 1.0
    zero_velocity_updates: int = 0
    last_reinit_t_s: float = -math.inf
    body_velocity_rejected: int = 0
    local_pose_updates: int = 0
    local_pose_rejected: int = 0


def _initial_variances(p: EstimatorParams) -> np.ndarray:
    """Diagonal of P before anything is known (the pose unknown: 10 m, pi)."""
    g_var = p.wheel_scale_std**2
    b = p.track_width_m
    return np.array([100.0, 100.0, math.pi**2, p.init_v_std_mps**2, p.init_omega_std_radps**2,
                     p.init_bias_std_radps**2, 0.5 * g_var, 2.0 * g_var / (b * b)])


def _process_noise_density(p: EstimatorParams) -> np.ndarray:
    """Diagonal of the process noise density Q (per second)."""
    walk = p.wheel_scale_walk_rths**2
    b = p.track_width_m
    return np.array([p.pos_noise_m_rths**2, p.pos_noise_m_rths**2, p.yaw_noise_rad_rths**2,
                     p.accel_noise_mps2_rthz**2, p.yaw_accel_noise_radps2_rthz**2,
                     p.gyro_bias_walk_radps_rths**2, 0.5 * walk, 2.0 * walk / (b * b)])


SpeedSample = WheelOdometry | WheelDistanceSample | BodyVelocitySample


def _fusable_pair(meas: Measurements) -> tuple[SpeedSample, ImuSample] | None:
    """The tick's lone speed and gyro sample if they share a receive time no other sample of
    the tick precedes (they can then be fused into one update), else None."""
    imu = meas.imu
    if len(imu) != 1:
        return None
    odometry, wheel_distance, body_velocity = meas.odometry, meas.wheel_distance, meas.body_velocity
    if odometry and not (wheel_distance or body_velocity):
        group = odometry
    elif wheel_distance and not (odometry or body_velocity):
        group = wheel_distance
    elif body_velocity and not (odometry or wheel_distance):
        group = body_velocity
    else:
        return None
    speed = group[0]
    t0 = speed.t_s
    if len(group) != 1 or imu[0].t_s != t0:
        return None
    for samples in (meas.steering, meas.local_pose, meas.dock_pose):
        for s in samples:
            if s.t_s < t0:
                return None
    return speed, imu[0]


class DockEstimator:
    """EKF over [x, y, psi, v, omega, gyro_bias, c, d] in the dock frame; feed it Measurements.

    Use `step(measurements, t_s)` once per control tick, or the add_* methods and `predict_to`.
    """

    def __init__(self, params: EstimatorParams | None = None) -> None:
        """A filter with params (default EstimatorParams()); pose unknown."""
        self.params = p = params if params is not None else EstimatorParams()
        self.ekf = GatedEkf(_process_noise_density(p))
        self.track = DeadReckoningTrack(p.history_capacity)
        self.clock = StreamClock(p)
        self.counts = Counters()
        self.health = FaultMonitor(p)
        self.rates = RateFusion(p, self.ekf, self.clock, self.health, self.counts)
        self.fixes = PoseFixes(p, self.ekf, self.track, self.clock, self.counts)
        self.delay = DelayCompensation(p.vehicle_clock_synchronised, p.max_transport_delay_s)
        self._observe_delay = p.compensate_transport_delay
        self._half_track_m = 0.5 * p.track_width_m
        self._handlers = (self.add_odometry, self.add_wheel_distance, self.add_body_velocity,
                          self.add_imu, self.add_steering, self.add_local_pose,
                          self.add_dock_pose)
        """The sample handlers in the order of _apply_in_order's groups (bound once)."""
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Forget everything: pose unknown, counters zero, history empty."""
        p = self.params
        self.ekf.x[:] = 0.0
        self.ekf.P[...] = np.diag(_initial_variances(p))
        self.track.clear()
        self.clock.reset()
        self.counts.reset()
        self.health.reset()
        self.rates.reset()
        self.fixes.reset()
        self.delay.reset()
        self._t: float | None = None

    def set_dock_ned(self, dock: DockNed | None) -> None:
        """The dock's pose in the autopilot's local NED frame (enables local_pose samples)."""
        self.fixes.dock_ned = dock

    def initialise_pose(self, pose_dock: Pose2D, std_xy_m: float, std_yaw_rad: float) -> None:
        """Set a prior pose (e.g. from a map) with 1-sigma std [m], [rad]; marks initialised."""
        for name, val in (("std_xy_m", std_xy_m), ("std_yaw_rad", std_yaw_rad)):
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name}={val!r}: expected a finite std > 0")
        for name, val in (("pose_dock.x_m", pose_dock.x_m), ("pose_dock.y_m", pose_dock.y_m),
                          ("pose_dock.yaw_rad", pose_dock.yaw_rad)):
            if not math.isfinite(val):
                raise ValueError(f"{name}={val!r}: expected a finite number")
        self.fixes.set_pose(pose_dock.x_m, pose_dock.y_m, pose_dock.yaw_rad,
                            (std_xy_m**2, std_xy_m**2, std_yaw_rad**2))

    @property
    def initialised(self) -> bool:
        """True once the pose is known (first dock pose, local pose or initialise_pose)."""
        return self.fixes.initialised

    @property
    def state(self) -> np.ndarray:
        """Copy of the state vector [x, y, psi, v, omega, bias, c, d] (8,)."""
        return self.ekf.x.copy()

    @property
    def covariance(self) -> np.ndarray:
        """Copy of the 8x8 state covariance."""
        return self.ekf.P.copy()

    @property
    def rate_streams(self) -> tuple[str, ...]:
        """Required streams whose staleness is a safety fault (speed, gyro, steering)."""
        return self.clock.rate_streams

    # ------------------------------------------------------------------ predict
    def predict_to(self, t_s: float) -> None:
        """Propagate the state to t_s [s] with the exact unicycle arc (never backwards)."""
        if self._t is None:
            self._t = t_s
            self.track.record(t_s)
            return
        dt = t_s - self._t
        if not dt > 0.0:
            return
        chord_m, half_turn_rad, turn_rad = predict_arc(self.ekf, dt)
        self.track.advance(t_s, chord_m, half_turn_rad, turn_rad)
        self._t = t_s

    # ------------------------------------------------------------------ measurements
    def add_odometry(self, sample: WheelOdometry) -> bool:
        """Wheel tick deltas since the previous sample -> (v, omega) update; True if applied."""
        self.predict_to(sample.t_s)
        if self._observe_delay:
            self.delay.observe(sample.t_s, sample.t_vehicle_s)
        return self.rates.odometry(sample)

    def add_wheel_distance(self, sample: WheelDistanceSample) -> bool:
        """Cumulative wheel distances -> (v, omega) encoder update; True if applied."""
        self.predict_to(sample.t_s)
        return self.rates.wheel_distance(sample)

    def add_body_velocity(self, sample: BodyVelocitySample) -> bool:
        """Autopilot forward speed update z = v; True if applied."""
        self.predict_to(sample.t_s)
        return self.rates.body_velocity(sample)

    def add_imu(self, sample: ImuSample) -> bool:
        """Gyro update z = omega + bias [rad/s]; True if applied."""
        self.predict_to(sample.t_s)
        return self.rates.imu(sample)

    def add_steering(self, sample: SteeringFeedback) -> bool:
        """Ackermann pseudo-measurement 0 = omega - v tan(delta)/L; True if applied."""
        self.predict_to(sample.t_s)
        return self.rates.steering(sample)

    def add_dock_pose(self, sample: DockPoseSample) -> bool:
        """Latency-compensated dock pose update (or initialisation); True if applied."""
        self.predict_to(sample.t_s)
        return self.fixes.dock_pose(sample, self._t if self._t is not None else sample.t_s)

    def add_local_pose(self, sample: LocalPoseSample) -> bool:
        """Autopilot local pose as a navigation prior (see set_dock_ned); True if applied."""
        self.predict_to(sample.t_s)
        return self.fixes.local_pose(sample)

    # ------------------------------------------------------------------ per tick
    def process(self, meas: Measurements) -> None:
        """Apply every sample of meas in receive-time order, then predict to meas.t_s.

        Ties in receive time go speed (odometry, wheel distance, body velocity), IMU, steering,
        local pose, dock pose (then arrival order). A lone speed sample and a lone gyro sample of
        the same receive time are fused into one update, with a lone steering sample of that
        time as its extra row.
        """
        pair = _fusable_pair(meas)
        if pair is None:
            self._apply_in_order((meas.odometry, meas.wheel_distance, meas.body_velocity,
                                  meas.imu, meas.steering, meas.local_pose, meas.dock_pose))
        else:
            speed, imu = pair
            steering, steer = meas.steering, None
            if len(steering) == 1 and steering[0].t_s == speed.t_s:
                steering, steer = (), steering[0]
            self._apply_fused(speed, imu, steer)
            if steering or meas.local_pose or meas.dock_pose:
                self._apply_in_order(((), (), (), (), steering, meas.local_pose, meas.dock_pose))
        self.predict_to(meas.t_s)

    def _apply_fused(self, speed: SpeedSample, imu: ImuSample,
                     steer: SteeringFeedback | None) -> None:
        """Apply a speed, a gyro and a steering sample of one receive time as one update."""
        self.predict_to(speed.t_s)
        if isinstance(speed, WheelOdometry):
            if self._observe_delay:
                self.delay.observe(speed.t_s, speed.t_vehicle_s)
            self.rates.odometry(speed, imu, steer)
        elif isinstance(speed, WheelDistanceSample):
            self.rates.wheel_distance(speed, imu, steer)
        else:
            self.rates.body_velocity(speed, imu, steer)

    def _apply_in_order(self, groups: tuple[tuple[object, ...], ...]) -> None:
        """Apply the samples of groups (speeds, imu, steering, local pose, dock pose) in
        receive-time order; ties in group order, then arrival order."""
        handlers = self._handlers
        events = [(s.t_s, k, i, s) for k, group in enumerate(groups)  # type: ignore[attr-defined]
                  if group for i, s in enumerate(group)]
        events.sort()  # (t, group, index) are unique: the samples themselves are never compared
        for _, kind, _, sample in events:
            handlers[kind](sample)  # type: ignore[operator]

    def step(self, meas: Measurements, t_s: float | None = None) -> PoseEstimate:
        """One control tick: process(meas), predict to t_s (default meas.t_s), return estimate."""
        self.process(meas)
        t = meas.t_s if t_s is None else t_s
        self.predict_to(t)
        return self.estimate(t)

    def stale_streams(self, t_s: float) -> tuple[str, ...]:
        """Names of the required (or seen) streams whose newest sample is too old at t_s."""
        return self.clock.stale(t_s)

    def faults(self, t_s: float) -> tuple[str, ...]:
        """Human-readable estimator faults at t_s [s] (empty when healthy)."""
        P = self.ekf.P
        return self._faults(sum(self.ekf.x.tolist()),
                            max(P.item(IX, IX), 0.0) + max(P.item(IY, IY), 0.0))

    def _faults(self, x_sum: float, pos_var: float) -> tuple[str, ...]:
        """faults() from the state's sum and the position variance (x + y, each clipped at 0;
        0 before the pose is known)."""
        if not self.fixes.initialised:
            pos_var = 0.0
        if self.health.healthy(self.ekf.finite(x_sum), pos_var):
            return ()
        return self.health.faults(pos_var, self.params.max_position_std_m)

    def estimate(self, t_s: float | None = None) -> PoseEstimate:
        """Current estimate as an immutable PoseEstimate (stale/faults evaluated at t_s)."""
        t = (self._t if self._t is not None else 0.0) if t_s is None else t_s
        state = self.ekf.x.tolist()
        x, y, psi, v, w, b, c, d = state
        var = self.ekf.P_diagonal.tolist()
        # each clipped at 0 as max(v, 0.0) would (NaN kept); a conditional: docs/performance.md
        var_x, var_y, var_yaw = var[IX], var[IY], var[IPSI]
        var_x = 0.0 if 0.0 > var_x else var_x
        var_y = 0.0 if 0.0 > var_y else var_y
        var_yaw = 0.0 if 0.0 > var_yaw else var_yaw
        g_l = 1.0 + c - self._half_track_m * d  # r_nominal / r_true
        g_r = 1.0 + c + self._half_track_m * d
        fixes, n = self.fixes, self.counts
        return PoseEstimate._make((
            t, Pose2D(x, y, psi), v, w, b, math.sqrt(var_x), math.sqrt(var_y),
            math.sqrt(var_yaw), fixes.initialised, self.clock.stale(t), n.outliers_rejected,
            fixes.nis_last, fixes.nis_mean, n.dock_updates, fixes.dock_streak,
            t - fixes.last_dock_accept_t, n.odometry_rejected, n.imu_rejected,
            n.steering_rejected, n.reinitialisations, n.rate_resyncs,
            self._faults(sum(state), var_x + var_y),
            1.0 / g_l if g_l > 0.0 else math.nan, 1.0 / g_r if g_r > 0.0 else math.nan,
            n.zero_velocity_updates, fixes.last_reinit_t, n.body_velocity_rejected,
            n.local_pose_updates, n.local_pose_rejected))
