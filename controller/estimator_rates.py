"""Rate-sensor updates of the dock estimator: encoders, wheel distances, body speed, gyro, steering.

Each sample is applied at the state the estimator has predicted to its receive time. A speed
sample and a gyro sample of the same receive time are fused as one update (GatedEkf.
joint_update) when each passes its gate, else applied one after the other. A car's steering
sample of that receive time joins the same update as its extra row (gated conditioned on the
speed and gyro rows, as the sequential update gates it; dropped and counted rejected if it
fails). The measurement models and their noise are in controller/estimator.py.
"""

from __future__ import annotations

import math

import numpy as np

from controller.ekf import IB, IC, ID, IV, IW, NX, EntryWriter, GatedEkf
from controller.estimator_health import Counters, FaultMonitor, StreamClock
from controller.estimator_motion import tick_delta
from controller.estimator_params import EstimatorParams
from controller.types import (
    BodyVelocitySample,
    ImuSample,
    SteeringFeedback,
    WheelDistanceSample,
    WheelOdometry,
)

SteeringRow = tuple[float, float, float]
"""(k, y, r) of the steering row 0 = omega - v k, k = tan(delta) / L: its IV entry is -k."""
EncoderInnovation = tuple[bool, tuple[float, float], tuple[float, float], tuple[float, float]]
"""(still, y, r, y_zupt) of the encoder (v, omega) rows: standstill detected, innovation, noise,
and the standstill rows' innovation (v, omega) = (0, 0) (a plain tuple: built every tick)."""
State = list[float]
"""The state x as a list (read once per sample from the filter: ekf.x.tolist())."""


def _rows(m: int, *entries: tuple[int, int]) -> np.ndarray:
    """An m x NX Jacobian with ones at the (row, state) entries."""
    H = np.zeros((m, NX))
    for row, col in entries:
        H[row, col] = 1.0
    return H


class RateFusion:
    """Applies rate samples to the filter and keeps their bookkeeping (previous samples, runs)."""

    def __init__(self, p: EstimatorParams, ekf: GatedEkf, clock: StreamClock,
                 faults: FaultMonitor, counts: Counters) -> None:
        """Constant Jacobian rows and noise from the parameters; no previous sample."""
        self.p, self.ekf, self.clock, self.faults, self.counts = p, ekf, clock, faults, counts
        self._b = b = p.track_width_m
        self._q4 = 0.25 * b * b
        self._zupt_after = p.zupt_after_samples
        self._m_per_tick = 2.0 * math.pi * p.wheel_radius_m / p.ticks_per_rev
        self._chi2_1 = p.chi2(1, p.rate_gate_probability)
        self._chi2_2 = p.chi2(2, p.rate_gate_probability)
        # Jacobians: encoder (v_enc, omega_enc; bilinear rows written per sample), standstill
        # (v = 0, omega = 0), gyro (omega + bias), speed (v), steering (omega - v k)
        self.H_enc_gyro_steer = _rows(4, (2, IW), (2, IB), (3, IW))
        self.H_enc_gyro = self.H_enc_gyro_steer[:3]  # without the steering row (a view)
        self.H_enc = self.H_enc_gyro[:2]  # the encoder rows alone (a view)
        # the encoder rows' state-dependent entries, written in one call per sample
        self._write_enc_rows = EntryWriter(self.H_enc, (
            (0, IV), (0, IW), (0, IC), (0, ID), (1, IV), (1, IW), (1, IC), (1, ID))).write
        self.H_zupt = _rows(2, (0, IV), (1, IW))
        self.H_zupt_gyro_steer = _rows(4, (0, IV), (1, IW), (2, IW), (2, IB), (3, IW))
        self.H_zupt_gyro = self.H_zupt_gyro_steer[:3]  # without the steering row (a view)
        self.H_gyro = _rows(1, (0, IW), (0, IB))
        self.H_speed = _rows(1, (0, IV))
        self.H_speed_gyro = _rows(2, (0, IV), (1, IW), (1, IB))
        self.H_steer = _rows(1, (0, IW))
        zv = p.zupt_std_mps**2
        self.r_zupt = (0.5 * zv, 2.0 * zv / (b * b))
        self.r_gyro = p.gyro_std_radps**2
        self.r_speed = p.body_velocity_std_mps**2
        self._var_quant = self._m_per_tick * self._m_per_tick / 6.0
        self._var_speed = p.wheel_speed_std_mps**2
        self._var_slip = p.wheel_slip_rths * p.wheel_slip_rths * 0.5
        self._wheelbase_m = p.wheelbase_m
        self._steer_std_rad = p.steer_std_rad
        self._steer_model_var = p.steer_model_std_radps**2
        self._enc_max_age_s = 2.5 * p.max_age_odometry_s  # encoder rate compared with the gyro
        self._mismatch_floor = p.rate_mismatch_floor_radps
        first = p.speed_streams.split(",")[0]
        # the gyro's partner for the resync: (fault run, stream of the clock)
        self._partner = ("odometry" if first == "wheel_distance" else first, first)
        self.reset()

    def reset(self) -> None:
        """Forget the previous samples (delta references) and the standstill run."""
        self._prev_odo: WheelOdometry | None = None
        self._prev_dist: WheelDistanceSample | None = None
        self._still_run = 0
        self._enc_omega = 0.0
        self._enc_omega_var = 0.0
        self._enc_omega_t = -math.inf

    # ------------------------------------------------------------------ encoders
    def _ticks_to_speeds(self, s: WheelOdometry) -> tuple[float, float, float, float] | None:
        """(u_l, u_r [m/s], dt [s], quantisation variance [m^2]) or None (no update)."""
        prev = self._prev_odo
        if prev is None:
            self._prev_odo = s
            return None
        dt = s.t_vehicle_s - prev.t_vehicle_s
        if not dt > 0.0:
            return None  # duplicate or reordered (older) frame: keep the newer reference
        self._prev_odo = s
        if dt > self.p.max_odom_gap_s:
            self._still_run = 0
            return None  # restart the delta reference after a gap
        mpt = self._m_per_tick
        n_l = tick_delta(s.left_ticks, prev.left_ticks)
        n_r = tick_delta(s.right_ticks, prev.right_ticks)
        return n_l * mpt / dt, n_r * mpt / dt, dt, self._var_quant

    def _distances_to_speeds(self, s: WheelDistanceSample
                             ) -> tuple[float, float, float, float] | None:
        """(u_l, u_r [m/s], dt [s], 0) from cumulative wheel distances, or None (no update)."""
        prev = self._prev_dist
        if prev is None:
            self._prev_dist = s
            return None
        dt = s.t_vehicle_s - prev.t_vehicle_s
        if not dt > 0.0:
            return None
        self._prev_dist = s
        d_l, d_r = s.left_m - prev.left_m, s.right_m - prev.right_m
        if dt > self.p.max_odom_gap_s or not (math.isfinite(d_l) and math.isfinite(d_r)):
            self._still_run = 0
            return None
        return d_l / dt, d_r / dt, dt, 0.0

    def _encoder_innovation(self, speeds: tuple[float, float, float, float], t_s: float,
                            state: State) -> EncoderInnovation:
        """Encoder model at wheel speeds (u_l, u_r [m/s], dt [s], quantisation variance) and
        the prior state: fills H_enc, returns still, y, r, y_zupt.

        v_enc = (1 + c) v + b^2/4 d omega,  omega_enc = (1 + c) omega + d v.
        """
        u_l, u_r, dt, var_quant = speeds
        self._still_run = self._still_run + 1 if (u_l == 0.0 and u_r == 0.0) else 0
        b = self._b
        v_z = 0.5 * (u_l + u_r)
        w_z = (u_r - u_l) / b
        inv_dt = 1.0 / dt
        var_wheel = (var_quant * inv_dt * inv_dt + self._var_speed
                     + self._var_slip * (u_l * u_l + u_r * u_r) * inv_dt)
        _, _, _, v, w, _, c, d = state
        c1, q4 = 1.0 + c, self._q4
        q4d = q4 * d
        # H_enc[0, IV], [0, IW], [0, IC], [0, ID], then row 1's, as named in __init__
        self._write_enc_rows(c1, q4d, v, q4 * w, d, c1, w, v)
        r_w = 2.0 * var_wheel / (b * b)
        self._enc_omega, self._enc_omega_var, self._enc_omega_t = w_z, r_w, t_s
        return (self._still_run >= self._zupt_after,
                (v_z - (c1 * v + q4d * w), w_z - (c1 * w + d * v)), (0.5 * var_wheel, r_w),
                (-v, -w))

    def _encoder_update(self, inn: EncoderInnovation, t_s: float) -> bool:
        """Zero-velocity update if still and it passes its gate, else the encoder update."""
        ekf = self.ekf
        still, y, r, y_zupt = inn
        if still:
            ok, _ = ekf.gated_update(self.H_zupt, y_zupt, self.r_zupt, self._chi2_2)
            if ok:
                self.counts.zero_velocity_updates += 1
                self.faults.result("odometry", True)
                return True
        ok, _ = ekf.gated_update(self.H_enc, y, r, self._chi2_2)
        if not ok and self._should_resync(self.faults.runs["imu"], "imu", t_s,
                                          self.faults.runs["odometry"] + 1):
            ok, _ = ekf.gated_update(self.H_enc, y, r, self._chi2_2)
        self._rate_result("odometry", ok)
        return ok

    def _encoder_sample(self, speeds: tuple[float, float, float, float] | None, t_s: float,
                        imu: ImuSample | None, steer: SteeringFeedback | None) -> bool:
        """Encoder update from wheel speeds (fused with imu and steer of the same time if
        given; steer alone is fused only together with imu)."""
        if speeds is None or imu is None:
            ok = speeds is not None and self._encoder_update(
                self._encoder_innovation(speeds, t_s, self.ekf.x.tolist()), t_s)
            if imu is not None:
                self.imu(imu)
            if steer is not None:
                self.steering(steer)
            return ok
        state = self.ekf.x.tolist()  # the prior of all three rows
        inn = self._encoder_innovation(speeds, t_s, state)
        row = self._steering_row(steer, state) if steer is not None else None
        still, y, r, y_zupt = inn
        y_g = imu.yaw_rate_radps - (state[IW] + state[IB])
        res = 0
        if still:
            res = self._joint(self.H_zupt_gyro, self.H_zupt_gyro_steer, y_zupt, self.r_zupt, y_g,
                              row)
            if res >= 2:
                self.counts.zero_velocity_updates += 1
        if res == 0:
            res = self._joint(self.H_enc_gyro, self.H_enc_gyro_steer, y, r, y_g, row)
        if res < 2:
            ok = self._encoder_update(inn, t_s)
            self.imu(imu)
            if row is not None:
                self.steering(steer)  # its row again, at the state the others left
            return ok
        self.faults.result("odometry", True)
        self._imu_accepted(imu)
        if row is not None and res == 2:
            self.counts.steering_rejected += 1
        return True

    def _joint(self, H: np.ndarray, H_steer: np.ndarray, y: tuple[float, float],
               r: tuple[float, float], y_g: float, row: SteeringRow | None) -> int:
        """Speed rows (y, r) + gyro row (y_g), and the steering row if given, as one update:
        GatedEkf.joint_update's result (3: the steering row applied too)."""
        if row is None:
            return self.ekf.joint_update(H, (*y, y_g), (*r, self.r_gyro), self._chi2_2,
                                         self._chi2_1)
        k, y_s, r_s = row
        H_steer[3, IV] = -k
        return self.ekf.joint_update(H_steer, (*y, y_g, y_s), (*r, self.r_gyro, r_s),
                                     self._chi2_2, self._chi2_1, self._chi2_1)

    def odometry(self, sample: WheelOdometry, imu: ImuSample | None = None,
                 steer: SteeringFeedback | None = None) -> bool:
        """Wheel tick deltas -> encoder (v, omega) update (imu, steer of the same time fused)."""
        self.clock.seen("odometry", sample.t_s)
        return self._encoder_sample(self._ticks_to_speeds(sample), sample.t_s, imu, steer)

    def wheel_distance(self, sample: WheelDistanceSample, imu: ImuSample | None = None,
                       steer: SteeringFeedback | None = None) -> bool:
        """Cumulative wheel distances -> the same encoder update, without tick quantisation."""
        self.clock.seen("wheel_distance", sample.t_s)
        return self._encoder_sample(self._distances_to_speeds(sample), sample.t_s, imu, steer)

    # ------------------------------------------------------------------ speed, gyro, steering
    def body_velocity(self, sample: BodyVelocitySample, imu: ImuSample | None = None,
                      steer: SteeringFeedback | None = None) -> bool:
        """Autopilot forward speed z = v (with imu of the same time fused, then steer applied);
        True if applied."""
        ok = self._body_velocity(sample, imu)
        if steer is not None:
            self.steering(steer)
        return ok

    def _body_velocity(self, sample: BodyVelocitySample, imu: ImuSample | None) -> bool:
        """body_velocity without the steering sample."""
        self.clock.seen("body_velocity", sample.t_s)
        x = self.ekf.x
        if not math.isfinite(sample.v_mps):
            self._rate_result("body_velocity", False)
            if imu is not None:
                self.imu(imu)
            return False
        y_v = sample.v_mps - x.item(IV)
        if imu is not None:
            y_g = imu.yaw_rate_radps - (x.item(IW) + x.item(IB))
            res = self.ekf.joint_update(self.H_speed_gyro, (y_v, y_g), (self.r_speed, self.r_gyro),
                                        self._chi2_1, self._chi2_1)
            if res == 2:
                self._rate_result("body_velocity", True)
                self._imu_accepted(imu)
                return True
        ok, _ = self.ekf.gated_update(self.H_speed, (y_v,), (self.r_speed,), self._chi2_1)
        if not ok and self._should_resync(self.faults.runs["imu"], "imu", sample.t_s,
                                          self.faults.runs["body_velocity"] + 1):
            ok, _ = self.ekf.gated_update(self.H_speed, (y_v,), (self.r_speed,), self._chi2_1)
        self._rate_result("body_velocity", ok)
        if imu is not None:
            self.imu(imu)
        return ok

    def imu(self, sample: ImuSample) -> bool:
        """Gyro update z = omega + bias [rad/s]; True if applied."""
        self.clock.seen("imu", sample.t_s)
        x = self.ekf.x
        y = (sample.yaw_rate_radps - (x.item(IW) + x.item(IB)),)
        r = (self.r_gyro,)
        ok, _ = self.ekf.gated_update(self.H_gyro, y, r, self._chi2_1)
        run_key, stream = self._partner
        if not ok and self._should_resync(self.faults.runs[run_key], stream, sample.t_s,
                                          self.faults.runs["imu"] + 1):
            ok, _ = self.ekf.gated_update(self.H_gyro, y, r, self._chi2_1)
        if ok:
            self._imu_accepted(sample)
        else:
            self._rate_result("imu", False)
            self._check_rate_consistency(sample)
        return ok

    def _imu_accepted(self, sample: ImuSample) -> None:
        """Book an applied gyro sample (received at sample.t_s)."""
        self.clock.seen("imu", sample.t_s)  # the fused paths have not booked it yet
        self.faults.result("imu", True)
        self._check_rate_consistency(sample)

    def steering(self, sample: SteeringFeedback) -> bool:
        """Ackermann pseudo-measurement 0 = omega - v tan(delta)/L; True if applied."""
        row = self._steering_row(sample, self.ekf.x.tolist())
        return row is not None and self._steering_update(row)

    def _steering_row(self, sample: SteeringFeedback, state: State) -> SteeringRow | None:
        """Book the sample; its row (k, y, r) at the prior state, or None (no wheelbase, or
        an invalid angle: counted rejected)."""
        self.clock.seen("steering", sample.t_s)
        L = self._wheelbase_m
        if L <= 0.0:
            return None
        delta = sample.steer_rad
        if not (math.isfinite(delta) and abs(delta) < 1.4):
            self.counts.steering_rejected += 1
            return None
        v = state[IV]
        tan_d = math.tan(delta)
        k = tan_d / L
        r = (v * (1.0 + tan_d * tan_d) / L * self._steer_std_rad) ** 2 + self._steer_model_var
        return k, 0.0 - (state[IW] - v * k), r

    def _steering_update(self, row: SteeringRow) -> bool:
        """The steering row as its own gated update; True if applied."""
        k, y, r = row
        self.H_steer[0, IV] = -k
        ok, _ = self.ekf.gated_update(self.H_steer, (y,), (r,), self._chi2_1)
        if not ok:
            self.counts.steering_rejected += 1
        return ok

    # ------------------------------------------------------------------ consistency
    def _rate_result(self, sensor: str, ok: bool) -> None:
        """Book a rate sample's gate result (counters and fault runs)."""
        self.faults.result(sensor, ok)
        if not ok:
            name = f"{sensor}_rejected"
            setattr(self.counts, name, getattr(self.counts, name) + 1)

    def _should_resync(self, other_run: int, other: str, t_s: float, own_run: int) -> bool:
        """Both rate sensors disagree with the prior (or the other is silent): the prior is wrong.

        Resets the v / omega covariance to its initial value so the sensors re-capture the rates
        (a manoeuvre faster than the process noise allows); True if a resync was done.
        """
        if not (other_run >= 1 or (self.clock.silent(other, t_s) and own_run >= 3)):
            return False
        p = self.p
        self.ekf.reset_block(IV, IW, (p.init_v_std_mps**2, p.init_omega_std_radps**2))
        self.counts.rate_resyncs += 1
        return True

    def _check_rate_consistency(self, sample: ImuSample) -> None:
        """Count gyro samples whose yaw rate disagrees with the encoders' (both corrected).

        Encoders: (omega_enc - d v) / (1 + c); gyro: yaw rate - bias.
        """
        if sample.t_s - self._enc_omega_t > self._enc_max_age_s:
            self.faults.mismatch_run = 0
            return
        _, _, _, v, _, bias, c, d = self.ekf.x.tolist()
        P = self.ekf.P
        w_enc = (self._enc_omega - d * v) / (1.0 + c)
        r = w_enc - (sample.yaw_rate_radps - bias)
        sigma = math.sqrt(self._enc_omega_var + self.r_gyro + P.item(IB, IB)
                          + v * v * P.item(ID, ID))
        self.faults.mismatch(r, 5.0 * sigma + self._mismatch_floor)
