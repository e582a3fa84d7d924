"""Mixers: body twist (v [m/s], omega [rad/s]) to actuator set-points, and back (THEORY 5.7.4).

Differential drive, track width b [m] (centre of wheel contact to centre):

    v_l = v - omega b / 2      v_r = v + omega b / 2          (and back)
    v = (v_r + v_l) / 2        omega = (v_r - v_l) / b

          left wheel  ||
                      ||--- b ---+  axle centre (reference point), x forward, omega CCW +
          right wheel ||

Saturation scales BOTH wheels by one factor so the ratio v_r / v_l, hence the curvature
omega / v and the path, is unchanged (clipping each wheel separately would bend the path).

Ackermann (rear-axle bicycle, wheelbase L [m]): tan(delta) = L kappa = omega L / v (5.20),
delta limited to [-steer_max, steer_max]. At v = 0 the curvature omega / v is undefined: the
steering angle is then held at the previous value (`last_steer_rad`, 0 by default), because a car
that is stopped cannot turn and re-steering to 0 between creeps would only wear the rack.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from controller.types import Twist, WheelSpeeds

V_STOPPED_MPS = 1e-6
"""|v| [m/s] below which the Ackermann mixer treats the vehicle as stopped (curvature undefined)."""


def _finite(name: str, value: float) -> float:
    """Return value as float, or raise ValueError naming the non-finite field."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}={value!r}: expected a finite number")
    return value


def _positive(name: str, value: float) -> float:
    """Return value as float, or raise ValueError unless finite and > 0."""
    value = _finite(name, value)
    if not value > 0.0:
        raise ValueError(f"{name}={value!r}: expected > 0")
    return value


# --------------------------------------------------------------------------- differential drive
def twist_to_wheels(v_mps: float, omega_radps: float, track_width_m: float) -> WheelSpeeds:
    """Wheel rim speeds [m/s] for body speed v_mps [m/s] and yaw rate omega_radps [rad/s]."""
    half = 0.5 * _positive("track_width_m", track_width_m) * _finite("omega_radps", omega_radps)
    v = _finite("v_mps", v_mps)
    return WheelSpeeds(v - half, v + half)


def wheels_to_twist(wheels: WheelSpeeds, track_width_m: float) -> Twist:
    """Body twist (v [m/s], omega [rad/s]) of wheel rim speeds [m/s] (inverse of the mixer)."""
    b = _positive("track_width_m", track_width_m)
    left = _finite("left_mps", wheels.left_mps)
    right = _finite("right_mps", wheels.right_mps)
    return Twist(0.5 * (right + left), (right - left) / b)


def saturate_wheels(wheels: WheelSpeeds, max_wheel_mps: float) -> tuple[WheelSpeeds, float]:
    """Scale both wheels by one factor s <= 1 so max |wheel| <= max_wheel_mps; -> (wheels, s).

    The common factor keeps the curvature (and the sign of each wheel).
    """
    limit = _positive("max_wheel_mps", max_wheel_mps)
    peak = max(abs(wheels.left_mps), abs(wheels.right_mps))
    if peak <= limit:
        return wheels, 1.0
    s = limit / peak
    return WheelSpeeds(wheels.left_mps * s, wheels.right_mps * s), s


@dataclass(frozen=True, slots=True)
class DiffDriveMix:
    """Result of the differential-drive mixer: wheels [m/s], common scale factor, saturated flag."""

    wheels: WheelSpeeds
    scale: float
    saturated: bool


@dataclass(frozen=True, slots=True)
class DiffDriveMixer:
    """Differential-drive mixer: track_width_m [m], max_wheel_mps [m/s] (inf: no limit)."""

    track_width_m: float
    max_wheel_mps: float = math.inf

    def __post_init__(self) -> None:
        """Validate the geometry and the wheel limit, naming the field and its value."""
        _positive("track_width_m", self.track_width_m)
        if not (self.max_wheel_mps > 0.0):  # inf allowed
            raise ValueError(f"max_wheel_mps={self.max_wheel_mps!r}: expected > 0 (or inf)")

    def mix(self, twist: Twist) -> DiffDriveMix:
        """Wheel speeds [m/s] for twist, both scaled by one factor if a wheel exceeds the limit."""
        wheels = twist_to_wheels(twist.v_mps, twist.omega_radps, self.track_width_m)
        if math.isinf(self.max_wheel_mps):
            return DiffDriveMix(wheels, 1.0, False)
        wheels, s = saturate_wheels(wheels, self.max_wheel_mps)
        return DiffDriveMix(wheels, s, s < 1.0)

    def mix_lr(self, v_mps: float, omega_radps: float) -> tuple[float, float]:
        """mix(Twist(v_mps, omega_radps)).wheels as (left, right) [m/s], no objects built."""
        if not (math.isfinite(v_mps) and math.isfinite(omega_radps)):
            w = self.mix(Twist(v_mps, omega_radps)).wheels  # raises, naming the field
            return w.left_mps, w.right_mps
        half = 0.5 * float(self.track_width_m) * float(omega_radps)
        v = float(v_mps)
        left = v - half
        right = v + half
        limit = self.max_wheel_mps
        if limit == math.inf:
            return left, right
        peak = max(abs(left), abs(right))
        if peak <= limit:
            return left, right
        s = limit / peak
        return left * s, right * s

    def unmix(self, wheels: WheelSpeeds) -> Twist:
        """Body twist (v [m/s], omega [rad/s]) of wheel rim speeds [m/s]."""
        return wheels_to_twist(wheels, self.track_width_m)


# --------------------------------------------------------------------------- Ackermann
@dataclass(frozen=True, slots=True)
class SteerResult:
    """Ackermann mixer output: steer_rad [rad, left +], saturated (limit hit), stopped (held)."""

    steer_rad: float
    saturated: bool
    stopped: bool


def steer_from_curvature(
    curvature_1pm: float, wheelbase_m: float, max_steer_rad: float
) -> SteerResult:
    """Front steering angle [rad] for path curvature curvature_1pm [1/m]: atan(L kappa), limited."""
    kappa = _finite("curvature_1pm", curvature_1pm)
    L = _positive("wheelbase_m", wheelbase_m)
    limit = _positive("max_steer_rad", max_steer_rad)
    if limit >= 0.5 * math.pi:
        raise ValueError(f"max_steer_rad={limit!r}: expected < pi/2")
    delta = math.atan(L * kappa)
    if abs(delta) > limit:
        return SteerResult(math.copysign(limit, delta), True, False)
    return SteerResult(delta, False, False)


def steer_from_twist(
    v_mps: float,
    omega_radps: float,
    wheelbase_m: float,
    max_steer_rad: float,
    last_steer_rad: float = 0.0,
) -> SteerResult:
    """Front steering angle [rad] for (v [m/s], omega [rad/s]): atan(omega L / v), limited.

    Forward or reverse (the sign of v is taken into account). When |v| < V_STOPPED_MPS the
    curvature is undefined: last_steer_rad [rad] (clamped to the limit) is returned, stopped=True.
    """
    v = _finite("v_mps", v_mps)
    omega = _finite("omega_radps", omega_radps)
    if abs(v) < V_STOPPED_MPS:
        limit = _positive("max_steer_rad", max_steer_rad)
        _positive("wheelbase_m", wheelbase_m)
        last = _finite("last_steer_rad", last_steer_rad)
        held = max(-limit, min(limit, last))
        return SteerResult(held, held != last, True)
    return steer_from_curvature(omega / v, wheelbase_m, max_steer_rad)


def curvature_from_steer(steer_rad: float, wheelbase_m: float) -> float:
    """Path curvature [1/m] of the rear axle for front steering steer_rad [rad]: tan(delta)/L."""
    delta = _finite("steer_rad", steer_rad)
    if abs(delta) >= 0.5 * math.pi:
        raise ValueError(f"steer_rad={delta!r}: expected |steer_rad| < pi/2")
    return math.tan(delta) / _positive("wheelbase_m", wheelbase_m)


def twist_from_steer(v_mps: float, steer_rad: float, wheelbase_m: float) -> Twist:
    """Body twist of the rear axle: (v [m/s], v tan(delta) / L [rad/s]) (inverse mixer)."""
    v = _finite("v_mps", v_mps)
    return Twist(v, v * curvature_from_steer(steer_rad, wheelbase_m))


class AckermannMixer:
    """Stateful Ackermann mixer: remembers the last steering angle to hold it while stopped."""

    __slots__ = ("wheelbase_m", "max_steer_rad", "_last")

    def __init__(self, wheelbase_m: float, max_steer_rad: float) -> None:
        """wheelbase_m [m] > 0, max_steer_rad [rad] in (0, pi/2)."""
        self.wheelbase_m = _positive("wheelbase_m", wheelbase_m)
        self.max_steer_rad = _positive("max_steer_rad", max_steer_rad)
        if self.max_steer_rad >= 0.5 * math.pi:
            raise ValueError(f"max_steer_rad={max_steer_rad!r}: expected < pi/2")
        self._last = 0.0

    @property
    def last_steer_rad(self) -> float:
        """Steering angle [rad] of the previous mix (0 after construction or reset)."""
        return self._last

    def reset(self, steer_rad: float = 0.0) -> None:
        """Set the remembered steering angle [rad] (e.g. to the measured one)."""
        self._last = _finite("steer_rad", steer_rad)

    def mix(self, twist: Twist) -> SteerResult:
        """Steering angle [rad] for twist; held at the previous angle while |v| ~ 0."""
        res = steer_from_twist(
            twist.v_mps, twist.omega_radps, self.wheelbase_m, self.max_steer_rad, self._last
        )
        self._last = res.steer_rad
        return res
