"""Vehicle plants: differential drive (5.16) and Ackermann car (5.14, 5.15 with (5.8)), dock, floor.

Everything is in the dock frame (x into the dock, y left, yaw CCW from x). The
reference point is the wheel-axle centre of a differential drive and the rear-axle
centre of a car; a fully docked vehicle sits at (0, 0, yaw 0).

Dock geometry (defaults of the [dock] table; c = vehicle.contact_offset_m = 0.25 m)::

      y_dock
        ^                      plate plane x = c + contact_x_m
        |      contact point    |       fiducial (x = fiducial_x_m = 0.5)
        |  ref  (c ahead)       |       *
   -----o=========>-------------|#######*--------> x_dock
     x_ref                      |  spring, hard stop
        first contact: x_ref = contact_x_m = -0.010 (at yaw 0)
        docked goal:   x_ref = 0      (pressed 10 mm)
        "docked":      press >= 5 mm (x_ref >= -0.005), |y_contact| <= 10 mm, |yaw| <= 2 deg
        hard stop:     x_ref <= stop_x_m = +0.020 (press <= 30 mm)

The contact point is `c` ahead of the reference point on the vehicle axis; the
plate is the plane x = c + contact_x_m spanning |y| <= face_half_width_m (0.3 m).
press = x_contact - plate_x. While press > 0 the plate pushes back along -x_dock
with F = spring_n_per_m * press (no yaw torque is modelled); beyond the hard stop
the vehicle is put back on the stop (its wheels slip).

Differential drive: each wheel motor is a first-order speed loop (time constant
tau) with an acceleration limit, a speed limit and a deadband (|setpoint| below it
-> the wheel does not turn; a stopped wheel with a zero setpoint is held by its
gear/brake). Wheel speeds are rim speeds at the NOMINAL radius (what the firmware
commands and the encoders count); the ground moves at rim speed * true/nominal
radius scale * (1 + slip), slip an Ornstein-Uhlenbeck noise. Slope and dock spring
act on the motors as a load acceleration a_d (the same on both wheels):

    dv/dt = sat((v_set - v) / tau, +-a_max) + a_d,    a_d = -g sin(grade_along) - F cos(yaw) / m

so a constant load shifts the steady wheel speed by tau * a_d (a speed loop of finite
stiffness). grade_along = grade * cos(yaw - uphill) (exact when driving along the
grade; the lateral component is ignored).

Ackermann: kinematic bicycle (5.14, 5.15) of the centre of gravity C with the
longitudinal dynamics (5.8) m dv/dt = -k v + u + d, d = -m g sin(grade_along) - F cos(yaw),
u the drive force; a steering actuator with angle and rate limits and a first-order
lag; an optional brake that decelerates at a given rate and then holds. The reported
pose is the rear axle B = C - l_r (cos yaw, sin yaw).

Integration is exact over one substep for constant inputs: first-order/(5.8) speed
by its exponential solution, the pose by the arc (chord) formula with the mean
speed of the substep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_sim.rng import RandomSource
from firmware_sim.scenario import DockGeometry, SlopeRegion, VehicleParams

G_MPS2 = 9.80665
"""Standard gravity [m/s^2]."""

FACE_HALF_WIDTH_M = 0.3
"""Half width of the dock face / contact plate [m]."""


def wrap_angle(a_rad: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (a_rad + math.pi) % (2.0 * math.pi) - math.pi


def _sinc(z: float) -> float:
    """sin(z)/z, 1 at z = 0."""
    if abs(z) < 1e-6:
        return 1.0 - z * z / 6.0
    return math.sin(z) / z


def _sign(x: float) -> float:
    """Sign of x (0 for 0)."""
    return (x > 0.0) - (x < 0.0)


class Floor:
    """Slope regions of the floor: the along-heading sine of the grade at a pose."""

    def __init__(self, regions: tuple[SlopeRegion, ...]) -> None:
        self._regions = [
            (
                r.x_min_m,
                r.x_max_m,
                r.y_min_m,
                r.y_max_m,
                math.sin(math.radians(r.grade_deg)),
                math.radians(r.uphill_deg),
            )
            for r in regions
            if r.grade_deg != 0.0
        ]

    def sin_grade_along(self, x_m: float, y_m: float, yaw_rad: float) -> float:
        """sin(grade) * cos(yaw - uphill) of the first region containing (x, y); 0 elsewhere."""
        for x0, x1, y0, y1, s, up in self._regions:
            if x0 <= x_m <= x1 and y0 <= y_m <= y1:
                return s * math.cos(yaw_rad - up)
        return 0.0


class Dock:
    """Contact-plate geometry, spring force and hard stop (see the module docstring)."""

    def __init__(self, geom: DockGeometry, contact_offset_m: float) -> None:
        self.geom = geom
        self.offset_m = contact_offset_m
        self.plate_x_m = contact_offset_m + geom.contact_x_m
        self.max_press_m = geom.stop_x_m - geom.contact_x_m
        self._yaw_tol_rad = math.radians(geom.yaw_tol_deg)

    def contact_point(self, x_m: float, y_m: float, yaw_rad: float) -> tuple[float, float]:
        """Contact point (x, y) [m] in the dock frame for a reference-point pose."""
        return x_m + self.offset_m * math.cos(yaw_rad), y_m + self.offset_m * math.sin(yaw_rad)

    def press_m(self, x_m: float, y_m: float, yaw_rad: float) -> float:
        """How far [m] the contact point is pressed into the plate (<= 0: no contact)."""
        p = x_m + self.offset_m * math.cos(yaw_rad) - self.plate_x_m
        if p > 0.0 and abs(y_m + self.offset_m * math.sin(yaw_rad)) > FACE_HALF_WIDTH_M:
            return 0.0  # beside the dock face: no contact
        return p

    def force_n(self, press_m: float) -> float:
        """Spring force magnitude [N] pushing the vehicle back along -x_dock at a press depth."""
        return self.geom.spring_n_per_m * press_m if press_m > 0.0 else 0.0

    def docked(self, x_m: float, y_m: float, yaw_rad: float, press_m: float) -> bool:
        """Docked: pressed >= docked_press_m, |y_contact| <= lateral_tol_m, |yaw| <= yaw_tol."""
        if press_m < self.geom.docked_press_m:
            return False
        yc = y_m + self.offset_m * math.sin(yaw_rad)
        return abs(yc) <= self.geom.lateral_tol_m and abs(wrap_angle(yaw_rad)) <= self._yaw_tol_rad


class WheelMotor:
    """First-order wheel speed loop with accel limit, speed limit, deadband and holding brake."""

    __slots__ = ("tau_s", "accel_limit", "speed_limit", "deadband", "hold", "speed_mps", "_e", "_h")

    def __init__(
        self, tau_s: float, accel_limit_mps2: float, speed_limit_mps: float, deadband_mps: float
    ) -> None:
        self.tau_s = tau_s
        self.accel_limit = accel_limit_mps2
        self.speed_limit = speed_limit_mps
        self.deadband = deadband_mps
        self.hold = max(deadband_mps, 1e-4)
        self.speed_mps = 0.0
        self._h = -1.0
        self._e = 0.0

    def step(self, setpoint_mps: float, a_dist_mps2: float, h_s: float) -> float:
        """Advance h_s [s] towards setpoint_mps [m/s] under load a_dist_mps2; return the speed."""
        if h_s != self._h:
            self._h = h_s
            self._e = math.exp(-h_s / self.tau_s)
        target = setpoint_mps if abs(setpoint_mps) >= self.deadband else 0.0
        if target > self.speed_limit:
            target = self.speed_limit
        elif target < -self.speed_limit:
            target = -self.speed_limit
        v = self.speed_mps
        if target == 0.0 and abs(v) <= self.hold:
            self.speed_mps = 0.0
            return 0.0
        drive = (target - v) / self.tau_s
        if abs(drive) <= self.accel_limit:
            v_eq = target + self.tau_s * a_dist_mps2
            v_new = v_eq + (v - v_eq) * self._e
        else:
            v_new = v + (math.copysign(self.accel_limit, drive) + a_dist_mps2) * h_s
            if (target - v_new) * (target - v) < 0.0 and a_dist_mps2 == 0.0:
                v_new = target
        if v_new > self.speed_limit:
            v_new = self.speed_limit
        elif v_new < -self.speed_limit:
            v_new = -self.speed_limit
        if target == 0.0 and (v_new * v < 0.0 or abs(v_new) <= self.hold):
            v_new = 0.0
        self.speed_mps = v_new
        return v_new


class _Slip:
    """Ornstein-Uhlenbeck slip fraction with stationary std `std` and correlation time."""

    __slots__ = ("value", "_phi", "_q", "_rng")

    def __init__(self, std: float, corr_time_s: float, h_s: float, rng: RandomSource) -> None:
        self._phi = math.exp(-h_s / corr_time_s)
        self._q = std * math.sqrt(1.0 - self._phi * self._phi)
        self._rng = rng
        self.value = std * rng.normal() if std > 0.0 else 0.0

    def step(self) -> float:
        """Advance one substep; return the slip fraction."""
        if self._q:
            self.value = self.value * self._phi + self._q * self._rng.normal()
        return self.value


@dataclass(slots=True)
class PlantState:
    """Mutable plant outputs after the latest substep (reference-point pose, dock frame)."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    v_mps: float = 0.0
    omega_radps: float = 0.0
    accel_x_mps2: float = 0.0
    left_mps: float = 0.0
    right_mps: float = 0.0
    left_angle_rad: float = 0.0
    right_angle_rad: float = 0.0
    steer_rad: float = 0.0
    press_m: float = 0.0


class DiffDrivePlant:
    """Differential-drive vehicle (unicycle 5.16) driven by two WheelMotor instances."""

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
        mk = (vp.motor_time_constant_s, vp.motor_accel_limit_mps2, vp.motor_speed_limit_mps,
              vp.motor_deadband_mps)
        self.left = WheelMotor(*mk)
        self.right = WheelMotor(*mk)
        self.scale_left = vp.wheel_radius_scale_left
        self.scale_right = vp.wheel_radius_scale_right
        self.track_true_m = vp.track_width_m * vp.track_width_scale
        self.inv_r_nom = 1.0 / vp.wheel_radius_m
        self.slip_left = _Slip(vp.slip_noise_std, vp.slip_corr_time_s, h_s, slip_left)
        self.slip_right = _Slip(vp.slip_noise_std, vp.slip_corr_time_s, h_s, slip_right)
        self.s = PlantState(x_m=x_m, y_m=y_m, yaw_rad=wrap_angle(yaw_rad))
        self.s.press_m = dock.press_m(x_m, y_m, self.s.yaw_rad)

    def load_accel_mps2(self) -> float:
        """Load acceleration a_d [m/s^2] on each wheel from the slope and the dock spring."""
        s = self.s
        sin_g = self.floor.sin_grade_along(s.x_m, s.y_m, s.yaw_rad)
        a = -G_MPS2 * sin_g
        if s.press_m > 0.0:
            a -= self.dock.force_n(s.press_m) * math.cos(s.yaw_rad) / self.vp.mass_kg
        return a

    def step(self, left_set_mps: float, right_set_mps: float) -> None:
        """Advance one substep with wheel speed setpoints [m/s] (rim speeds, nominal radius)."""
        s = self.s
        h = self.h_s
        a_d = self.load_accel_mps2()
        vl0 = self.left.speed_mps
        vr0 = self.right.speed_mps
        vl1 = self.left.step(left_set_mps, a_d, h)
        vr1 = self.right.step(right_set_mps, a_d, h)
        rim_l = 0.5 * (vl0 + vl1)
        rim_r = 0.5 * (vr0 + vr1)
        gl = rim_l * self.scale_left * (1.0 + self.slip_left.step())
        gr = rim_r * self.scale_right * (1.0 + self.slip_right.step())
        v = 0.5 * (gl + gr)
        w = (gr - gl) / self.track_true_m
        dyaw = w * h
        chord = v * h * _sinc(0.5 * dyaw)
        mid = s.yaw_rad + 0.5 * dyaw
        s.x_m += chord * math.cos(mid)
        s.y_m += chord * math.sin(mid)
        s.yaw_rad = wrap_angle(s.yaw_rad + dyaw)
        s.left_angle_rad += rim_l * self.inv_r_nom * h
        s.right_angle_rad += rim_r * self.inv_r_nom * h
        s.accel_x_mps2 = ((vl1 - vl0) * self.scale_left + (vr1 - vr0) * self.scale_right) / (2 * h)
        s.v_mps = v
        s.omega_radps = w
        s.left_mps = gl
        s.right_mps = gr
        _apply_stop(self.dock, s)


def _apply_stop(dock: Dock, s: PlantState) -> bool:
    """Keep the vehicle out of the dock beyond the hard stop; update press_m; True if at it."""
    p = dock.press_m(s.x_m, s.y_m, s.yaw_rad)
    if p > dock.max_press_m:
        s.x_m -= p - dock.max_press_m
        s.press_m = dock.max_press_m
        return True
    s.press_m = p
    return False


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
        self.track_true_m = vp.track_width_m * vp.track_width_scale
        self.inv_r_left = 1.0 / (vp.wheel_radius_m * vp.wheel_radius_scale_left)
        self.inv_r_right = 1.0 / (vp.wheel_radius_m * vp.wheel_radius_scale_right)
        self.slip_left = _Slip(vp.slip_noise_std, vp.slip_corr_time_s, h_s, slip_left)
        self.slip_right = _Slip(vp.slip_noise_std, vp.slip_corr_time_s, h_s, slip_right)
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

    def step(self, force_n: float, steer_cmd_rad: float, brake_decel_mps2: float = 0.0) -> None:
        """Advance one substep: drive force u [N], steering command [rad]; brake if decel > 0."""
        s = self.s
        h = self.h_s
        # steering actuator: clamp, first-order lag, rate limit
        target = min(max(steer_cmd_rad, -self.steer_limit), self.steer_limit)
        delta0 = s.steer_rad
        delta = target + (delta0 - target) * self.steer_e
        max_d = self.steer_rate * h
        delta = min(max(delta, delta0 - max_d), delta0 + max_d)
        s.steer_rad = delta
        # longitudinal (5.8)
        v0 = self.speed_cg_mps
        if brake_decel_mps2 > 0.0:
            v1 = v0 - _sign(v0) * min(abs(v0), brake_decel_mps2 * h)
        else:
            v_inf = (force_n + self.disturbance_n()) / self.k
            v1 = v_inf + (v0 - v_inf) * self._e_long
        self.speed_cg_mps = v1
        vm = 0.5 * (v0 + v1)
        # kinematic bicycle (5.14, 5.15)
        tan_d = math.tan(delta)
        beta = math.atan(self.l_r * tan_d / self.L)
        w = vm * math.cos(beta) * tan_d / self.L
        dyaw = w * h
        chord = vm * h * _sinc(0.5 * dyaw)
        mid = s.yaw_rad + beta + 0.5 * dyaw
        self.xc_m += chord * math.cos(mid)
        self.yc_m += chord * math.sin(mid)
        yaw = wrap_angle(s.yaw_rad + dyaw)
        s.yaw_rad = yaw
        s.x_m = self.xc_m - self.l_r * math.cos(yaw)
        s.y_m = self.yc_m - self.l_r * math.sin(yaw)
        v_b = vm * math.cos(beta)
        s.v_mps = v_b
        s.omega_radps = w
        s.accel_x_mps2 = (v1 - v0) / h
        half = 0.5 * self.track_true_m * w
        s.left_mps = v_b - half
        s.right_mps = v_b + half
        s.left_angle_rad += s.left_mps * self.inv_r_left / (1.0 + self.slip_left.step()) * h
        s.right_angle_rad += s.right_mps * self.inv_r_right / (1.0 + self.slip_right.step()) * h
        if _apply_stop(self.dock, s):
            self.xc_m = s.x_m + self.l_r * math.cos(yaw)
            if self.speed_cg_mps * math.cos(yaw) > 0.0:
                self.speed_cg_mps = 0.0
