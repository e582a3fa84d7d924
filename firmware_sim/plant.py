"""Vehicle plants: differential drive (5.16), dock and floor (the car: firmware_sim.car_plant).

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

Holding (parking) brake of the differential drive: a spring-applied friction brake on each
wheel, as real drive units have. Engaged (`advance(..., braked=True)`), the motors are
unpowered and the brake acts as Coulomb friction of capacity a_b at the rim (static = kinetic):

    moving: dv/dt = a_d - sign(v) a_b;   at rest: stays at rest while |a_d| <= a_b, else
    dv/dt = a_d - sign(a_d) a_b

a_b = g sin(atan(PARKING_BRAKE_GRADE)): the brake torque a_b m r / 2 per wheel holds the
vehicle on grades up to PARKING_BRAKE_GRADE (15 %, 8.5 deg), dock spring included. Released,
the speed loops drive as above. Who engages it: firmware_sim.firmware (ESTOP, WATCHDOG once the
stop ramp is done) and firmware_sim.autopilot (HOLD, disarmed, guided-timeout stop).

The Ackermann car is firmware_sim.car_plant (it shares Dock, Floor, PlantState and Slip).

Integration: `step()` is one substep (`begin_substep()`: slip drawn, then `advance(h)`);
VehicleSim calls `begin_substep()` once per firmware tick and `advance(inputs, h)` for the
piece(s) of the substep (a caller's step boundary may split one). PlantState's
velocities, wheel speeds and acceleration are the values at the end of the piece (what an
IMU samples at that instant), not means over it.
Over a piece with constant inputs the speeds are exact: a wheel motor through its
accel-limited (linear) and first-order (exponential) pieces, (5.8) by its exponential
solution, a braking car until it stops; the distance is the exact integral of that
speed, so the wheel angles (encoders) are exact too. The pose follows the arc (chord)
of that distance and the heading change (differential drive: (d_right - d_left) / b;
car: bicycle at the mean steering angle of the piece), exact for constant curvature.
Loads (slope, dock spring) are evaluated at the start of a piece. So a 10 ms substep
(the default) matches a 1 ms one to well below the sensor resolution
(tests/firmware_sim/test_plant.py).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from firmware_sim.rng import RandomSource
from firmware_sim.scenario import DockGeometry, SlopeRegion, VehicleParams

G_MPS2 = 9.80665
"""Standard gravity [m/s^2]."""

FACE_HALF_WIDTH_M = 0.3
"""Half width of the dock face / contact plate [m]."""

PARKING_BRAKE_GRADE = 0.15
"""Steepest grade (rise over run: 15 %, 8.5 deg) the diff drive's holding brake holds."""


def brake_hold_mps2(grade: float) -> float:
    """Rim deceleration capacity [m/s^2] of a holding brake that holds on `grade` (rise/run)."""
    return G_MPS2 * grade / math.sqrt(1.0 + grade * grade)


def wrap_angle(a_rad: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (a_rad + math.pi) % (2.0 * math.pi) - math.pi


def slip_factors(block: Callable[[], list[tuple[float, float]]]) -> Iterator[tuple[float, float]]:
    """Endless (left, right) slip factors, one per substep: block() computes the next slip
    block's pairs when the previous ones are used up (a list is never None: iter() never stops)."""
    return itertools.chain.from_iterable(iter(block, None))


def sinc(z: float) -> float:
    """sin(z)/z, 1 at z = 0."""
    if -1e-6 < z < 1e-6:  # |z| < 1e-6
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
        self.sloped = bool(self._regions)
        """True if any region has a non-zero grade."""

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
    """First-order wheel speed loop with accel limit, speed limit, deadband and holding brake.

    dv/dt = sat((target - v) / tau, +-accel_limit) + a_d, integrated exactly for a constant
    target and load over any step: the saturated (linear ramp) and unsaturated (exponential)
    pieces are solved in closed form and joined where the drive leaves or enters the
    accel limit, so a 10 ms step gives the same speed as ten 1 ms steps (to rounding).
    With a zero target the wheel stops where its speed crosses zero (the brake holds it)
    and is held once |v| <= max(deadband, 0.1 mm/s); a wheel still rolling under a load
    settles at tau * a_d instead (a speed loop of finite stiffness: on a slope it creeps).
    `roll` is the unpowered wheel against the holding brake. `distance_m` is the rim
    distance [m] of the latest step (the exact integral of the speed).
    """

    __slots__ = ("tau_s", "accel_limit", "speed_limit", "deadband", "hold", "speed_mps",
                 "distance_m", "accel_mps2", "_e", "_h", "_band")

    def __init__(
        self, tau_s: float, accel_limit_mps2: float, speed_limit_mps: float, deadband_mps: float
    ) -> None:
        self.tau_s = tau_s
        self.accel_limit = accel_limit_mps2
        self.speed_limit = speed_limit_mps
        self.deadband = deadband_mps
        self.hold = max(deadband_mps, 1e-4)
        self.speed_mps = 0.0
        self.distance_m = 0.0
        """Rim distance covered in the latest step [m]."""
        self.accel_mps2 = 0.0
        """Rim acceleration at the end of the latest step [m/s^2] (0 when held or limited)."""
        self._band = tau_s * accel_limit_mps2  # |target - v| above this: accel-limited
        self._h = -1.0
        self._e = 0.0

    def step(self, setpoint_mps: float, a_dist_mps2: float, h_s: float) -> float:
        """Advance h_s [s] towards setpoint_mps [m/s] under load a_dist_mps2; return the speed."""
        target = setpoint_mps if abs(setpoint_mps) >= self.deadband else 0.0
        lim = self.speed_limit
        if target > lim:
            target = lim
        elif target < -lim:
            target = -lim
        v = self.speed_mps
        if target == 0.0 and abs(v) <= self.hold:
            self.speed_mps = 0.0
            self.distance_m = 0.0
            self.accel_mps2 = 0.0
            return 0.0
        tau = self.tau_s
        band = self._band
        a_d = a_dist_mps2
        gap = target - v
        if abs(gap) <= band and abs(a_d) <= self.accel_limit:
            # unsaturated for the whole step (the band is invariant): one exponential piece
            if h_s != self._h:
                self._h = h_s
                self._e = math.exp(-h_s / tau)
            v_eq = target + tau * a_d
            dv = v - v_eq
            e = self._e
            if target == 0.0 and v * v_eq < 0.0:  # crosses zero on its way: the brake stops it
                t0 = tau * math.log(dv / -v_eq)
                if t0 < h_s:
                    self.distance_m = v_eq * t0 + dv * tau * (1.0 - math.exp(-t0 / tau))
                    self.speed_mps = 0.0
                    self.accel_mps2 = 0.0
                    return 0.0
            v_new = v_eq + dv * e
            dist = v_eq * h_s + dv * tau * (1.0 - e)
        else:
            v_new, dist = self._pieces(v, target, a_d, h_s)
        limited = False
        if v_new > lim:
            v_new = lim
            dist = min(dist, lim * h_s)
            limited = True
        elif v_new < -lim:
            v_new = -lim
            dist = max(dist, -lim * h_s)
            limited = True
        if target == 0.0 and (v_new * v < 0.0 or abs(v_new) <= self.hold):
            v_new = 0.0
            limited = True
        if limited:
            self.accel_mps2 = 0.0
        else:
            drive = (target - v_new) / tau
            acc = self.accel_limit
            self.accel_mps2 = (acc if drive > acc else -acc if drive < -acc else drive) + a_d
        self.speed_mps = v_new
        self.distance_m = dist
        return v_new

    def roll(self, a_dist_mps2: float, brake_mps2: float, h_s: float) -> float:
        """Advance h_s [s] unpowered against a brake of capacity brake_mps2 (0: free); speed.

        Coulomb friction (see the module docstring), integrated exactly: a moving wheel
        decelerates at brake - |load| until it stops, and then stays if |load| <= brake.
        """
        v = self.speed_mps
        a_d = a_dist_mps2
        dist = 0.0
        if v != 0.0:
            a = a_d - math.copysign(brake_mps2, v)
            if a * v < 0.0 and -v / a < h_s:  # the brake stops it within the step
                t_stop = -v / a
                dist = 0.5 * v * t_stop
                h_s -= t_stop
                v = 0.0
            else:
                self.speed_mps = v + a * h_s
                self.distance_m = (v + 0.5 * a * h_s) * h_s
                self.accel_mps2 = a
                return self.speed_mps
        if abs(a_d) <= brake_mps2:  # at rest: the static friction holds it
            self.speed_mps = 0.0
            self.distance_m = dist
            self.accel_mps2 = 0.0
            return 0.0
        a = a_d - math.copysign(brake_mps2, a_d)  # the load overcomes the brake
        self.speed_mps = a * h_s
        self.distance_m = dist + 0.5 * a * h_s * h_s
        self.accel_mps2 = a
        return self.speed_mps

    def _pieces(self, v: float, target: float, a_d: float, h_s: float) -> tuple[float, float]:
        """Exact solution over h_s [s] through the saturated/unsaturated pieces: (v, distance)."""
        tau = self.tau_s
        acc = self.accel_limit
        band = self._band
        t_left = h_s
        dist = 0.0
        forced: bool | None = None  # regime fixed by the previous piece's boundary (no ping-pong)
        for _ in range(3):  # sat -> unsat -> sat (only if |a_d| > accel limit): at most 3 pieces
            gap = target - v
            if forced is True or (forced is None and (gap > band or gap < -band)):
                sgn = 1.0 if gap > 0.0 else -1.0
                slope = sgn * acc + a_d
                v_b = target - sgn * band  # the drive leaves the accel limit here
                t_exit = (v_b - v) / slope if slope * sgn > 0.0 else math.inf
                t = t_left if t_exit >= t_left else t_exit
                if target == 0.0 and v * (v + slope * t) < 0.0:  # stops at zero (brake)
                    return 0.0, dist - 0.5 * v * v / slope
                dist += (v + 0.5 * slope * t) * t
                v = v + slope * t if t < t_exit else v_b
                forced = False
            else:
                v_eq = target + tau * a_d
                dv = v - v_eq
                t = t_left
                forced = None
                if dv != 0.0 and abs(a_d) > acc:  # heading out of the band: saturates again
                    v_b = target + math.copysign(band, v_eq - target)
                    ratio = (v_b - v_eq) / dv
                    if 0.0 < ratio < 1.0 and -tau * math.log(ratio) < t_left:
                        t = -tau * math.log(ratio)
                        forced = True
                if target == 0.0 and v * v_eq < 0.0:
                    t0 = tau * math.log(dv / -v_eq)
                    if t0 < t:
                        return 0.0, dist + v_eq * t0 + dv * tau * (1.0 - math.exp(-t0 / tau))
                e = math.exp(-t / tau)
                dist += v_eq * t + dv * tau * (1.0 - e)
                v = v_b if forced else v_eq + dv * e
            t_left -= t
            if t_left <= 0.0:
                break
        return v, dist


class Slip:
    """Ornstein-Uhlenbeck slip fraction with stationary std `std` and correlation time.

    value_k = phi value_(k-1) + q n_k (n_k standard normal, phi = exp(-h / corr),
    q = std sqrt(1 - phi^2)), one value per substep, computed SLIP_BLOCK values at a time
    (`block()`) from the source; a zero std draws nothing and stays at 0.
    """

    SLIP_BLOCK = 256

    __slots__ = ("value", "_phi", "_q", "_rng")

    def __init__(self, std: float, corr_time_s: float, h_s: float, rng: RandomSource) -> None:
        self._phi = math.exp(-h_s / corr_time_s)
        self._q = std * math.sqrt(1.0 - self._phi * self._phi)
        self._rng = rng
        self.value = std * rng.normal() if std > 0.0 else 0.0
        """The latest value (the last one of the latest block; the initial one before)."""

    def block(self) -> list[float]:
        """The values of the next SLIP_BLOCK substeps (SLIP_BLOCK normal draws if std > 0)."""
        v = self.value
        if not self._q:
            return [v] * self.SLIP_BLOCK
        phi, q = self._phi, self._q
        out = []
        append = out.append
        for n in self._rng.normals(self.SLIP_BLOCK):
            v = v * phi + q * n
            append(v)
        self.value = v
        return out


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
        brake_grade: float = PARKING_BRAKE_GRADE,
    ) -> None:
        self.vp = vp
        self.dock = dock
        self.floor = floor
        self.h_s = h_s
        self.brake_mps2 = brake_hold_mps2(brake_grade)
        """Holding brake capacity at the rim [m/s^2] (holds up to brake_grade; 0: none)."""
        mk = (vp.motor_time_constant_s, vp.motor_accel_limit_mps2, vp.motor_speed_limit_mps,
              vp.motor_deadband_mps)
        self.left = WheelMotor(*mk)
        self.right = WheelMotor(*mk)
        self.scale_left = vp.wheel_radius_scale_left
        self.scale_right = vp.wheel_radius_scale_right
        self.track_true_m = vp.track_width_m * vp.track_width_scale
        self.inv_r_nom = 1.0 / vp.wheel_radius_m
        self.slip_left = Slip(vp.slip_noise_std, vp.slip_corr_time_s, h_s, slip_left)
        self.slip_right = Slip(vp.slip_noise_std, vp.slip_corr_time_s, h_s, slip_right)
        self._kl = self.scale_left * (1.0 + self.slip_left.value)
        self._kr = self.scale_right * (1.0 + self.slip_right.value)
        self._slip_factors = slip_factors(self._slip_factor_block)
        """(left, right) ground/rim factors of the coming substeps."""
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

    def begin_substep(self) -> None:
        """Start a substep (once per firmware tick): its wheel slip factors (held over it)."""
        self._kl, self._kr = next(self._slip_factors)

    def _slip_factor_block(self) -> list[tuple[float, float]]:
        """(left, right) ground/rim factors scale * (1 + slip) of the next slip block (numpy:
        the same IEEE operations per element)."""
        left = self.scale_left * (1.0 + np.array(self.slip_left.block()))
        right = self.scale_right * (1.0 + np.array(self.slip_right.block()))
        return list(zip(left.tolist(), right.tolist(), strict=True))


    def step(self, left_set_mps: float, right_set_mps: float, braked: bool = False) -> None:
        """Advance one substep with wheel speed setpoints [m/s] (rim speeds, nominal radius)."""
        self.begin_substep()
        self.advance(left_set_mps, right_set_mps, self.h_s, braked)

    def advance(
        self, left_set_mps: float, right_set_mps: float, h_s: float, braked: bool = False
    ) -> None:
        """Advance h_s [s] (a substep or part of one) with the current slip and setpoints [m/s].

        braked: the holding brake is engaged and the motors are unpowered (setpoints unused).
        """
        s = self.s
        a_d = self.load_accel_mps2() if s.press_m > 0.0 or self.floor.sloped else 0.0
        left = self.left
        right = self.right
        if braked:
            vl1 = left.roll(a_d, self.brake_mps2, h_s)
            vr1 = right.roll(a_d, self.brake_mps2, h_s)
        else:
            vl1 = left.step(left_set_mps, a_d, h_s)
            vr1 = right.step(right_set_mps, a_d, h_s)
        kl = self._kl
        kr = self._kr
        # velocities and acceleration now (end of the piece): what the IMU samples
        vgl = vl1 * kl
        vgr = vr1 * kr
        s.left_mps = vgl
        s.right_mps = vgr
        s.v_mps = 0.5 * (vgl + vgr)
        s.omega_radps = (vgr - vgl) / self.track_true_m
        s.accel_x_mps2 = 0.5 * (left.accel_mps2 * self.scale_left
                                + right.accel_mps2 * self.scale_right)
        dl = left.distance_m
        dr = right.distance_m
        if dl == 0.0 and dr == 0.0:
            return
        gl = dl * kl  # ground distances [m]
        gr = dr * kr
        d = 0.5 * (gl + gr)
        dyaw = (gr - gl) / self.track_true_m
        chord = d * sinc(0.5 * dyaw)
        mid = s.yaw_rad + 0.5 * dyaw
        s.x_m += chord * math.cos(mid)
        s.y_m += chord * math.sin(mid)
        s.yaw_rad = wrap_angle(s.yaw_rad + dyaw)
        s.left_angle_rad += dl * self.inv_r_nom
        s.right_angle_rad += dr * self.inv_r_nom
        apply_stop(self.dock, s)


def apply_stop(dock: Dock, s: PlantState) -> bool:
    """Keep the vehicle out of the dock beyond the hard stop; update press_m; True if at it."""
    p = dock.press_m(s.x_m, s.y_m, s.yaw_rad)
    if p > dock.max_press_m:
        s.x_m -= p - dock.max_press_m
        s.press_m = dock.max_press_m
        return True
    s.press_m = p
    return False
