"""Polar pose regulator for a unicycle / differential drive (THEORY 5.7.7, eqs. 5.22-5.34).

Convention, stated once (THEORY 5.7.7, the dock/goal frame of controller.types):
the goal sits at the origin of its own frame with desired heading 0; the robot is at
(x, y, psi) in that frame and (dx, dy) = (-x, -y) is the vector from the robot to the goal.

    rho   = sqrt(dx^2 + dy^2)                 distance to the goal [m]            (5.22)
    alpha = wrap(atan2(dy, dx) - psi)          bearing of the goal seen from the robot (5.23)
    theta = wrap(atan2(dy, dx))                direction of robot->goal in the goal frame (5.24)
    beta  = -theta                             the angle the *linear* law uses
    heading error = psi = theta - alpha        (0 when docked)

            y_goal
              ^        robot (x, y, psi), x < 0: approaching from behind the goal
              |      o--> psi
              |       \\  alpha = angle from the heading to the line robot->goal
              |        \\
      --------+---------> x_goal      goal at (0, 0), heading 0 (into the dock)

Polar kinematics (5.25): rho' = -v cos(alpha), alpha' = v sin(alpha)/rho - omega,
theta' = v sin(alpha)/rho = -beta'.

Laws:
  * linear (5.30, 5.31): v = k_rho rho, omega = k_alpha alpha + k_beta beta; locally stable
    iff k_rho > 0, k_beta < 0, k_alpha - k_rho > 0 (5.32-5.34), refused otherwise.
  * Lyapunov (Aicardi et al. 1995; all gains > 0): v = k_rho rho cos(alpha),
    omega = k_alpha alpha + (v / rho) (sin(alpha) / alpha) (alpha + k_beta theta), which for the
    nominal v is THEORY's k_alpha alpha + k_rho (sin a cos a / a)(alpha + k_beta theta).
    With V = rho^2/2 + (alpha^2 + k_beta theta^2)/2 this form gives
    V' = -rho v cos(alpha) - k_alpha alpha^2 for ANY speed v with v cos(alpha) >= 0, which is
    what lets a minimum speed (motor deadband, `v_min_mps`) be imposed near the goal without
    losing convergence. Linearised it is the linear law with k_alpha' = k_alpha + k_rho and
    k_beta' = -k_rho k_beta.

Reverse driving ("backwards approach", optional): the robot driving backwards is a forward
unicycle with heading psi + pi; seen from the goal frame turned by pi (robot at (-x, -y, psi))
it again has goal heading 0, so the same law runs on that mirrored state and the command is
(-v', omega'). The drive direction is latched and flips only when |alpha| in the current
direction exceeds pi/2 + hysteresis, so it cannot chatter at |alpha| = pi/2.

Saturation scales v and omega by one common factor (the path curvature omega/v is kept; for the
Lyapunov law this is a time rescaling, so V still decreases). The stop rule needs position AND
heading within tolerance. Units: m, s, rad, m/s, rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from controller.angles import wrap_angle
from controller.params import flag, number, validate
from controller.types import Pose2D, Twist

_PI = math.pi
_HALF_PI = 0.5 * math.pi
_SERIES_BELOW = 1e-4
"""|alpha| [rad] below which sin(a)/a and sin(a)cos(a)/a use their Taylor series."""


# --------------------------------------------------------------------------- helpers
def sin_over(a_rad: float) -> float:
    """sin(a)/a [-] for a [rad], 1 at a = 0 (series near 0, no division by zero)."""
    if abs(a_rad) < _SERIES_BELOW:
        return 1.0 - a_rad * a_rad / 6.0
    return math.sin(a_rad) / a_rad


def sin_cos_over(a_rad: float) -> float:
    """sin(a)cos(a)/a [-] for a [rad], 1 at a = 0 (= sin(2a)/(2a), series near 0)."""
    return sin_over(2.0 * a_rad)


def _finite(name: str, value: float) -> float:
    """Return value as float, or raise ValueError naming the non-finite field."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}={value!r}: expected a finite number")
    return value


def to_goal_frame(pose: Pose2D, goal: Pose2D) -> Pose2D:
    """Express pose (frame F) in the frame of goal (a pose in F): goal at origin, heading 0."""
    dx = pose.x_m - goal.x_m
    dy = pose.y_m - goal.y_m
    c = math.cos(goal.yaw_rad)
    s = math.sin(goal.yaw_rad)
    return Pose2D(c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose.yaw_rad - goal.yaw_rad))


class PolarError(NamedTuple):
    """Polar error of a robot in the goal frame: rho_m [m], alpha_rad, theta_rad [rad] (5.22-5.24).

    beta_rad = -theta_rad is the angle of the linear law; heading_rad = theta - alpha = psi.
    """

    rho_m: float
    alpha_rad: float
    theta_rad: float

    @property
    def beta_rad(self) -> float:
        """beta = -theta [rad], the angle the linear law (5.31) feeds back."""
        return -self.theta_rad

    @property
    def heading_rad(self) -> float:
        """Heading error psi [rad] (wrapped), 0 when the robot points along the goal's x axis."""
        return wrap_angle(self.theta_rad - self.alpha_rad)


def polar_error(pose_goal: Pose2D) -> PolarError:
    """Polar error (5.22-5.24) of a pose given in the goal frame [m, rad]."""
    dx = -pose_goal.x_m
    dy = -pose_goal.y_m
    theta = math.atan2(dy, dx)
    return PolarError(math.hypot(dx, dy), wrap_angle(theta - pose_goal.yaw_rad), wrap_angle(theta))


# --------------------------------------------------------------------------- gains
def linear_gain_violations(k_rho: float, k_alpha: float, k_beta: float) -> list[str]:
    """Conditions (5.32-5.34) that the linear-law gains violate (empty list: stable)."""
    out = []
    if not k_rho > 0.0:
        out.append(f"k_rho > 0 (5.32) violated: k_rho={k_rho!r}")
    if not k_beta < 0.0:
        out.append(f"k_beta < 0 (5.33) violated: k_beta={k_beta!r}")
    if not k_alpha - k_rho > 0.0:
        out.append(
            f"k_alpha - k_rho > 0 (5.34) violated: k_alpha={k_alpha!r}, k_rho={k_rho!r}, "
            f"k_alpha - k_rho={k_alpha - k_rho!r}"
        )
    return out


def validate_linear_gains(k_rho: float, k_alpha: float, k_beta: float) -> None:
    """Raise ValueError naming every violated condition of (5.32-5.34) and the gain values."""
    for name, value in (("k_rho", k_rho), ("k_alpha", k_alpha), ("k_beta", k_beta)):
        _finite(name, value)
    bad = linear_gain_violations(k_rho, k_alpha, k_beta)
    if bad:
        raise ValueError("unstable linear pose-regulator gains: " + "; ".join(bad))


def linear_closed_loop_matrix(k_rho: float, k_alpha: float, k_beta: float) -> np.ndarray:
    """3x3 matrix A of the linear law's closed loop linearised at the goal, d/dt[rho, alpha, beta].

    rho' = -k_rho rho, alpha' = (k_rho - k_alpha) alpha - k_beta beta, beta' = -k_rho alpha;
    no validation (it is how the stability conditions are checked). Units 1/s.
    """
    return np.array(
        [
            [-k_rho, 0.0, 0.0],
            [0.0, k_rho - k_alpha, -k_beta],
            [0.0, -k_rho, 0.0],
        ],
        dtype=float,
    )


@dataclass(frozen=True, slots=True)
class LinearGains:
    """Gains of the linear law (5.30, 5.31) [1/s]; validated against (5.32-5.34) on creation."""

    k_rho: float = 3.0
    k_alpha: float = 8.0
    k_beta: float = -1.5

    def __post_init__(self) -> None:
        """Refuse gains that violate (5.32-5.34) with a message naming the condition."""
        validate_linear_gains(self.k_rho, self.k_alpha, self.k_beta)


@dataclass(frozen=True, slots=True)
class LyapunovGains:
    """Gains of the Lyapunov (Aicardi) law [k_rho 1/s, k_alpha 1/s, k_beta -]; all must be > 0.

    Defaults: linearised angle modes s^2 + k_alpha s + k_rho^2 k_beta = (s + 2)(s + 4) decay
    twice as fast as rho (rate k_rho = 1/s), so the heading is settled before the last
    millimetres (matters when a speed floor takes over near the dock).
    """

    k_rho: float = 1.0
    k_alpha: float = 6.0
    k_beta: float = 8.0

    def __post_init__(self) -> None:
        """Refuse non-positive or non-finite gains, naming the field and its value."""
        for name in ("k_rho", "k_alpha", "k_beta"):
            value = _finite(name, getattr(self, name))
            if not value > 0.0:
                raise ValueError(
                    f"Lyapunov pose-regulator gain {name}={value!r}: expected > 0 "
                    "(Aicardi law is stable for positive gains only)"
                )

    def linearised(self) -> LinearGains:
        """Equivalent linear-law gains: k_alpha' = k_alpha + k_rho, k_beta' = -k_rho k_beta."""
        return LinearGains(self.k_rho, self.k_alpha + self.k_rho, -self.k_rho * self.k_beta)


Gains = LinearGains | LyapunovGains


# --------------------------------------------------------------------------- laws
def linear_law_unchecked(
    err: PolarError, k_rho: float, k_alpha: float, k_beta: float
) -> tuple[float, float]:
    """Linear law (5.30, 5.31) for ANY gains (no validation; for stability studies).

    Returns (v [m/s], omega [rad/s]) = (k_rho rho, k_alpha alpha + k_beta beta).
    """
    return k_rho * err.rho_m, k_alpha * err.alpha_rad + k_beta * err.beta_rad


def linear_law(err: PolarError, gains: LinearGains) -> tuple[float, float]:
    """Linear law (5.30, 5.31) with validated gains: (v [m/s], omega [rad/s])."""
    return linear_law_unchecked(err, gains.k_rho, gains.k_alpha, gains.k_beta)


def lyapunov_law(
    err: PolarError, gains: LyapunovGains, v_mps: float | None = None
) -> tuple[float, float]:
    """Aicardi law: (v [m/s], omega [rad/s]); v_mps overrides the nominal k_rho rho cos(alpha).

    omega = k_alpha alpha + (v/rho)(sin a/a)(alpha + k_beta theta) keeps V' <= 0 for any v with
    v cos(alpha) >= 0; an override needs rho > 0.
    """
    a = err.alpha_rad
    if v_mps is None:
        v = gains.k_rho * err.rho_m * math.cos(a)
        v_over_rho_sinc = gains.k_rho * sin_cos_over(a)
    else:
        if not err.rho_m > 0.0:
            raise ValueError(f"rho_m={err.rho_m!r}: a speed override needs rho_m > 0")
        v = v_mps
        v_over_rho_sinc = v / err.rho_m * sin_over(a)
    omega = gains.k_alpha * a + v_over_rho_sinc * (a + gains.k_beta * err.theta_rad)
    return v, omega


def saturate_twist(
    v_mps: float, omega_radps: float, v_max_mps: float, omega_max_radps: float
) -> tuple[float, float, float]:
    """Scale (v, omega) by one factor s <= 1 so |v| <= v_max and |omega| <= omega_max; -> (v, w, s).

    One common factor keeps the curvature omega/v (the path) unchanged.
    """
    s = 1.0
    av = abs(v_mps)
    aw = abs(omega_radps)
    if av > v_max_mps:
        s = v_max_mps / av
    if aw * s > omega_max_radps:
        s = omega_max_radps / aw
    return v_mps * s, omega_radps * s, s


# --------------------------------------------------------------------------- regulator
@dataclass(frozen=True, slots=True)
class PoseRegulatorParams:
    """Parameters of PoseRegulator (SI units).

    gains: LinearGains or LyapunovGains (picks the law). v_max_mps, omega_max_radps: limits of the
    common-factor saturation. position_tolerance_m, heading_tolerance_rad: the stop rule (both
    must hold). allow_reverse: allow the backwards approach with a latched direction;
    reverse_hysteresis_rad: how far past |alpha| = pi/2 before the direction flips.
    v_min_mps: minimum |v| (motor deadband) while rho > position tolerance and |alpha| <
    v_min_alpha_max_rad (Lyapunov law only; 0 disables); the floor never exceeds
    rho * v_min_rate_max_hz, so it cannot ask to cover the remaining distance in less than
    1 / v_min_rate_max_hz seconds (keeps v/rho, the angular coupling, small against the
    control period: v_min_rate_max_hz * period <= 0.1 keeps V monotone in discrete time).
    align_in_place: inside the position tolerance but outside the heading tolerance, turn on
    the spot (v = 0, omega = -k_alpha * heading error) instead of regulating a pose whose
    bearing is pure noise; for vehicles that can turn in place (diff drive) with a motor
    deadband that would stall the polar law's millimetre manoeuvres.
    """

    gains: Gains = field(default_factory=LyapunovGains)
    v_max_mps: float = number(0.5, 1e-6, 100.0, "m/s", "speed limit (common-factor saturation)")
    omega_max_radps: float = number(1.5, 1e-6, 100.0, "rad/s", "yaw rate limit")
    position_tolerance_m: float = number(1e-3, 1e-9, 100.0, "m", "stop rule: position")
    heading_tolerance_rad: float = number(math.radians(0.1), 1e-9, _PI, "rad",
                                          "stop rule: heading")
    allow_reverse: bool = flag(False, "backwards approach with a latched direction")
    reverse_hysteresis_rad: float = number(0.2, 0.0, _HALF_PI - 1e-9, "rad",
                                           "past |alpha| = pi/2 before the direction flips")
    v_min_mps: float = number(0.0, 0.0, 100.0, "m/s", "speed floor (motor deadband), 0: none")
    v_min_alpha_max_rad: float = number(0.3, 1e-9, _HALF_PI - 1e-9, "rad",
                                        "speed floor only while |alpha| is below this")
    v_min_rate_max_hz: float = 10.0
    align_in_place: bool = flag(False, "inside the position tolerance: turn on the spot")

    def __post_init__(self) -> None:
        """Validate limits and tolerances, naming the field, its value and the expected range."""
        if not isinstance(self.gains, (LinearGains, LyapunovGains)):
            raise ValueError(f"gains={self.gains!r}: expected LinearGains or LyapunovGains")
        validate(self)
        vmin = self.v_min_mps
        if not vmin <= self.v_max_mps:
            raise ValueError(f"v_min_mps={vmin!r}: expected in [0, v_max_mps={self.v_max_mps!r}]")
        if vmin > 0.0 and not isinstance(self.gains, LyapunovGains):
            raise ValueError(
                f"v_min_mps={vmin!r} needs LyapunovGains: the linear law loses stability once "
                "v/rho exceeds k_alpha - (its damping becomes negative near the goal)"
            )
        rate = float(self.v_min_rate_max_hz)
        if not rate > 0.0:  # inf allowed: no cap
            raise ValueError(f"v_min_rate_max_hz={rate!r}: expected > 0 (or inf)")


class PoseRegulatorStatus(NamedTuple):
    """What the regulator saw and did on one update.

    rho_m [m]; alpha_rad, theta_rad, beta_rad [rad] in the current driving frame (mirrored when
    reversing); heading_error_rad [rad] = robot yaw - goal yaw; direction +1 forward / -1 reverse
    (latched); direction_changes: latch flips since reset; saturated / scale: common saturation
    factor (1 = none); v_min_active: the deadband floor raised |v|; at_goal: stop rule met;
    aligning_in_place: turning on the spot to the goal heading (align_in_place).
    """

    rho_m: float
    alpha_rad: float
    theta_rad: float
    beta_rad: float
    heading_error_rad: float
    direction: int
    direction_changes: int
    saturated: bool
    scale: float
    v_min_active: bool
    at_goal: bool
    aligning_in_place: bool = False


class PoseRegulator:
    """Drives a unicycle to a goal pose: update(pose, goal) -> (Twist, PoseRegulatorStatus).

    Holds only the latched drive direction; call reset() before a new goal or approach.
    """

    __slots__ = ("params", "_direction", "_changes")

    def __init__(self, params: PoseRegulatorParams | None = None) -> None:
        """Create a regulator with params (defaults: Lyapunov law, 0.5 m/s, 1.5 rad/s, 1 mm)."""
        self.params = params if params is not None else PoseRegulatorParams()
        self._direction = 0
        self._changes = 0

    @property
    def direction(self) -> int:
        """Latched drive direction: +1 forward, -1 reverse, 0 not chosen yet."""
        return self._direction

    @property
    def direction_changes(self) -> int:
        """Number of latched direction flips since the last reset()."""
        return self._changes

    def reset(self) -> None:
        """Forget the latched direction and the flip count (new approach)."""
        self._direction = 0
        self._changes = 0

    def _choose_direction(self, alpha_fwd: float) -> int:
        """Latch the drive direction from the forward-frame alpha [rad], with hysteresis."""
        p = self.params
        if not p.allow_reverse:
            return 1
        d = self._direction
        if d == 0:
            return 1 if abs(alpha_fwd) <= _HALF_PI else -1
        alpha_d = alpha_fwd if d > 0 else wrap_angle(alpha_fwd + _PI)
        if abs(alpha_d) > _HALF_PI + p.reverse_hysteresis_rad:
            self._changes += 1
            return -d
        return d

    def update(self, pose: Pose2D, goal: Pose2D | None = None) -> tuple[Twist, PoseRegulatorStatus]:
        """Command (v [m/s], omega [rad/s]) that moves pose towards goal (default: the origin).

        pose and goal are in the same frame (e.g. the dock frame). Non-finite input -> ValueError.
        """
        p = self.params
        if not math.isfinite(pose.x_m + pose.y_m + pose.yaw_rad):  # a NaN or inf (or overflow)
            for name, value in zip(("pose.x_m", "pose.y_m", "pose.yaw_rad"), pose, strict=True):
                _finite(name, value)  # raises naming the first non-finite field
        local = pose if goal is None else to_goal_frame(pose, goal)
        fwd = polar_error(local)
        heading_err = wrap_angle(local.yaw_rad)
        d = self._choose_direction(fwd.alpha_rad)
        self._direction = d
        if d > 0:
            err = fwd
        else:
            err = PolarError(
                fwd.rho_m, wrap_angle(fwd.alpha_rad + _PI), wrap_angle(fwd.theta_rad + _PI)
            )
        at_goal = (
            fwd.rho_m <= p.position_tolerance_m and abs(heading_err) <= p.heading_tolerance_rad
        )
        if at_goal:
            return Twist(0.0, 0.0), PoseRegulatorStatus(
                err.rho_m, err.alpha_rad, err.theta_rad, -err.theta_rad, heading_err, d,
                self._changes, False, 1.0, False, True,
            )  # fmt: skip
        if p.align_in_place and fwd.rho_m <= p.position_tolerance_m:
            _, omega, scale = saturate_twist(
                0.0, -p.gains.k_alpha * heading_err, p.v_max_mps, p.omega_max_radps
            )
            return Twist(0.0, omega), PoseRegulatorStatus(
                err.rho_m, err.alpha_rad, err.theta_rad, -err.theta_rad, heading_err, d,
                self._changes, scale < 1.0, scale, False, False, True,
            )  # fmt: skip
        v, omega, v_min_active = self._law(err)
        v, omega, scale = saturate_twist(v, omega, p.v_max_mps, p.omega_max_radps)
        if d < 0:
            v = -v
        return Twist(v, omega), PoseRegulatorStatus(
            err.rho_m, err.alpha_rad, err.theta_rad, -err.theta_rad, heading_err, d,
            self._changes, scale < 1.0, scale, v_min_active, False, False,
        )  # fmt: skip

    def _law(self, err: PolarError) -> tuple[float, float, bool]:
        """(v [m/s], omega [rad/s], speed floor active) of the configured law, unsaturated."""
        p = self.params
        gains = p.gains
        if not isinstance(gains, LyapunovGains):
            v, omega = linear_law(err, gains)
            return v, omega, False
        v, omega = lyapunov_law(err, gains)
        if (
            p.v_min_mps > 0.0
            and err.rho_m > p.position_tolerance_m
            and abs(err.alpha_rad) < p.v_min_alpha_max_rad
        ):
            floor = min(p.v_min_mps, err.rho_m * p.v_min_rate_max_hz)
            if v < floor:
                v, omega = lyapunov_law(err, gains, floor)
                return v, omega, True
        return v, omega, False
