"""Ackermann car plant: kinematic bicycle (5.14, 5.15) of the centre of gravity C with the
longitudinal dynamics (5.8) m dv/dt = -k v + u + d, d = -m g sin(grade_along) - F cos(yaw),
u the drive force; a steering actuator with angle and rate limits and a first-order
lag; an optional brake that decelerates at a given rate and then holds. The reported
pose is the rear axle B = C - l_r (cos yaw, sin yaw).

Dock geometry, floor, state, slip and the exact piecewise integration are those of
firmware_sim.plant (its module docstring).
"""

from __future__ import annotations

import math

import numpy as np

from firmware_sim.plant import (
    G_MPS2,
    Dock,
    Floor,
    PlantState,
    Slip,
    apply_stop,
    sinc,
    slip_factors,
    wrap_angle,
)
from firmware_sim.rng import RandomSource
from firmware_sim.scenario import VehicleParams


class AckermannPlant:
    """Car: kinematic bicycle (5.14/5.15) of the CG, (5.8) longitudinal dynamics, steering."""

    def __init__(
        self,
        vp: VehicleParams,
        dock: Dock,
        floor: Floor,
        x_m: float,
        y_m: float,
        yaw_rad: float,
        h_s: float,
        slip_left: RandomSource,
        slip_right: RandomSource,
    ) -> None:
        self.vp = vp
        self.dock = dock
        self.floor = floor
        self.h_s = h_s
        self.m = vp.mass_kg
        self.k = vp.drag_n_per_mps
        self.L = vp.wheelbase_m
        self.l_r = vp.cg_to_rear_m
        self.steer_limit = math.radians(vp.steer_limit_deg)
        self.steer_rate = math.radians(vp.steer_rate_limit_dps)
        self.steer_e = (
            math.exp(-h_s / vp.steer_time_constant_s) if vp.steer_time_constant_s > 0 else 0.0
        )
        self._e_long = math.exp(-self.k * h_s / self.m)
        self._m_over_k_s = self.m / self.k
        self._max_steer_step_rad = self.steer_rate * h_s  # steering rate limit over a substep
        self.track_true_m = vp.track_width_m * vp.track_width_scale
        self._half_track_m = 0.5 * self.track_true_m
        self.inv_r_left = 1.0 / (vp.wheel_radius_m * vp.wheel_radius_scale_left)
        self.inv_r_right = 1.0 / (vp.wheel_radius_m * vp.wheel_radius_scale_right)
        self.slip_left = Slip(vp.slip_noise_std, vp.slip_corr_time_s, h_s, slip_left)
        self.slip_right = Slip(vp.slip_noise_std, vp.slip_corr_time_s, h_s, slip_right)
        self._kl = self.inv_r_left / (1.0 + self.slip_left.value)
        self._kr = self.inv_r_right / (1.0 + self.slip_right.value)
        self._slip_factors = slip_factors(self._slip_factor_block)
        """(left, right) wheel angle / ground distance factors of the coming substeps."""
        yaw = wrap_angle(yaw_rad)
        self.speed_cg_mps = 0.0
        """Longitudinal state of (5.8): speed of the centre of gravity [m/s]."""
        self.xc_m = x_m + self.l_r * math.cos(yaw)
        self.yc_m = y_m + self.l_r * math.sin(yaw)
        self.s = PlantState(x_m=x_m, y_m=y_m, yaw_rad=yaw)
        self.s.press_m = dock.press_m(x_m, y_m, yaw)

    def disturbance_n(self) -> float:
        """d of (5.8) [N]: slope -m g sin(grade_along) minus the dock spring along the heading."""
        s = self.s
        d = -self.m * G_MPS2 * self.floor.sin_grade_along(s.x_m, s.y_m, s.yaw_rad)
        if s.press_m > 0.0:
            d -= self.dock.force_n(s.press_m) * math.cos(s.yaw_rad)
        return d

    def begin_substep(self) -> None:
        """Start a substep (once per firmware tick): its wheel slip factors (held over it)."""
        self._kl, self._kr = next(self._slip_factors)

    def _slip_factor_block(self) -> list[tuple[float, float]]:
        """(left, right) factors 1 / (r (1 + slip)) of the next slip block (numpy: the same
        IEEE operations per element)."""
        left = self.inv_r_left / (1.0 + np.array(self.slip_left.block()))
        right = self.inv_r_right / (1.0 + np.array(self.slip_right.block()))
        return list(zip(left.tolist(), right.tolist(), strict=True))

    def step(self, force_n: float, steer_cmd_rad: float, brake_decel_mps2: float = 0.0) -> None:
        """Advance one substep: drive force u [N], steering command [rad]; brake if decel > 0."""
        self.begin_substep()
        self.advance(force_n, steer_cmd_rad, brake_decel_mps2, self.h_s)

    def advance(
        self, force_n: float, steer_cmd_rad: float, brake_decel_mps2: float, h_s: float
    ) -> None:
        """Advance h_s [s] (a substep or part of one) with constant inputs (see `step`)."""
        s = self.s
        h = h_s
        std = h == self.h_s
        # steering actuator: clamp, first-order lag, rate limit (each min(max()), no calls)
        lim = self.steer_limit
        cmd = steer_cmd_rad
        target = -lim if cmd < -lim else lim if cmd > lim else cmd
        delta0 = s.steer_rad
        if delta0 != target:
            e_s = self.steer_e if std else self._steer_e(h)
            delta = target + (delta0 - target) * e_s
            max_d = self._max_steer_step_rad if std else self.steer_rate * h
            lo, hi = delta0 - max_d, delta0 + max_d
            delta = lo if delta < lo else hi if delta > hi else delta
            s.steer_rad = delta
        else:
            delta = target
        # longitudinal (5.8): exact speed and distance over h
        v0 = self.speed_cg_mps
        v_inf = 0.0
        if brake_decel_mps2 > 0.0:
            if v0 == 0.0:
                v1 = dist = 0.0
            else:
                t_stop = abs(v0) / brake_decel_mps2
                if t_stop <= h:
                    v1, dist = 0.0, 0.5 * v0 * t_stop
                else:
                    v1 = v0 - math.copysign(brake_decel_mps2 * h, v0)
                    dist = 0.5 * (v0 + v1) * h
        else:
            d = self.disturbance_n() if s.press_m > 0.0 or self.floor.sloped else 0.0
            v_inf = (force_n + d) / self.k
            e_l = self._e_long if std else math.exp(-self.k * h / self.m)
            v1 = v_inf + (v0 - v_inf) * e_l
            dist = v_inf * h + (v0 - v_inf) * self._m_over_k_s * (1.0 - e_l)
        self.speed_cg_mps = v1
        vm = dist / h
        # kinematic bicycle (5.14, 5.15) with the mean steering angle of the piece
        d_m = 0.5 * (delta0 + delta)
        tan_d = math.tan(d_m)
        beta = math.atan(self.l_r * tan_d / self.L)
        cos_b = math.cos(beta)
        w = vm * cos_b * tan_d / self.L
        dyaw = w * h
        chord = dist * sinc(0.5 * dyaw)
        mid = s.yaw_rad + beta + 0.5 * dyaw
        self.xc_m += chord * math.cos(mid)
        self.yc_m += chord * math.sin(mid)
        yaw = wrap_angle(s.yaw_rad + dyaw)
        s.yaw_rad = yaw
        cos_y = math.cos(yaw)
        sin_y = math.sin(yaw)
        s.x_m = self.xc_m - self.l_r * cos_y
        s.y_m = self.yc_m - self.l_r * sin_y
        half_track = self._half_track_m
        v_bm = vm * cos_b  # means over the piece: the wheels' rotation (encoders)
        s.left_angle_rad += (v_bm - half_track * w) * self._kl * h
        s.right_angle_rad += (v_bm + half_track * w) * self._kr * h
        if apply_stop(self.dock, s):
            self.xc_m = s.x_m + self.l_r * cos_y
            if self.speed_cg_mps * cos_y > 0.0:
                self.speed_cg_mps = v1 = 0.0
        # velocities and acceleration now (end of the piece): what the IMU samples
        if delta != d_m:
            tan_d = math.tan(delta)
            beta = math.atan(self.l_r * tan_d / self.L)
            cos_b = math.cos(beta)
        v_b = v1 * cos_b
        w1 = v_b * tan_d / self.L
        s.v_mps = v_b
        s.omega_radps = w1
        s.left_mps = v_b - half_track * w1
        s.right_mps = v_b + half_track * w1
        if v1 == 0.0:
            s.accel_x_mps2 = 0.0
        elif brake_decel_mps2 > 0.0:
            s.accel_x_mps2 = -math.copysign(brake_decel_mps2, v1)
        else:
            s.accel_x_mps2 = (v_inf - v1) * self.k / self.m

    def _steer_e(self, h_s: float) -> float:
        """exp(-h_s / steer time constant) (0 without a lag)."""
        tc = self.vp.steer_time_constant_s
        return math.exp(-h_s / tc) if tc > 0 else 0.0
