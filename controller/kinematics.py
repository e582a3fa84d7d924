"""Kinematic vehicle models (THEORY 5.7.3-5.7.4) with exact integration over dt.

Every model here moves its reference point along a circular arc while the inputs are held
constant, so each ``*_step`` integrates the arc in closed form instead of taking an Euler step:
a constant-curvature drive stays on its analytic circle to rounding error, however many steps.

    unicycle (5.16):          x' = v cos(psi)          y' = v sin(psi)          psi' = omega
    bicycle at the CG (5.14): x' = v cos(psi + beta)   y' = v sin(psi + beta)
                              psi' = v cos(beta) tan(delta) / (l_f + l_r)
                              beta = atan(l_r tan(delta) / (l_f + l_r))                  (5.15)
    bicycle at the rear axle: beta = 0, psi' = v tan(delta) / L    (what pure pursuit drives)

Shared closed form, with chi = psi + beta the direction of travel and h = omega*dt/2:

    dx = v dt cos(chi + h) sinc(h)      dy = v dt sin(chi + h) sinc(h)      dpsi = omega dt

where sinc(h) = sin(h)/h is evaluated by its series near h = 0 (the straight-line limit), so
omega -> 0 needs no division by zero. Angles are wrapped to [-pi, pi); lengths in m, speeds in
m/s, steering (front wheel, left +) in rad.
"""

from __future__ import annotations

import math

from controller.angles import wrap_angle
from controller.types import Pose2D

_SINC_SERIES_BELOW = 1e-4
"""|h| below which sinc(h) uses its series 1 - h^2/6 + h^4/120 (error < 1e-24)."""


def sinc(h: float) -> float:
    """sin(h)/h [-] for h [rad], equal to 1 at h = 0 and smooth through it."""
    if abs(h) < _SINC_SERIES_BELOW:
        h2 = h * h
        return 1.0 - h2 / 6.0 + h2 * h2 / 120.0
    return math.sin(h) / h


def _check_finite(**values: float) -> None:
    """Raise ValueError naming the first non-finite input."""
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{name}={value!r}: expected a finite number")


def arc_step(pose: Pose2D, v_mps: float, omega_radps: float, dt_s: float,
             slip_rad: float = 0.0) -> Pose2D:
    """Exact pose after dt_s [s] of constant speed v_mps [m/s] and yaw rate omega_radps [rad/s].

    slip_rad [rad] is the constant angle between the heading and the velocity of the reference
    point (beta of 5.15; 0 for a unicycle or a rear axle). Negative v_mps drives backwards.
    """
    _check_finite(v_mps=v_mps, omega_radps=omega_radps, dt_s=dt_s, slip_rad=slip_rad)
    half = 0.5 * omega_radps * dt_s
    chord_m = v_mps * dt_s * sinc(half)
    chi = pose.yaw_rad + slip_rad + half
    return Pose2D(
        pose.x_m + chord_m * math.cos(chi),
        pose.y_m + chord_m * math.sin(chi),
        wrap_angle(pose.yaw_rad + omega_radps * dt_s),
    )


# --------------------------------------------------------------------------- unicycle (5.16)
def unicycle_rates(pose: Pose2D, v_mps: float, omega_radps: float) -> tuple[float, float, float]:
    """Time derivatives (x' [m/s], y' [m/s], psi' [rad/s]) of the unicycle (5.16)."""
    return (v_mps * math.cos(pose.yaw_rad), v_mps * math.sin(pose.yaw_rad), omega_radps)


def unicycle_step(pose: Pose2D, v_mps: float, omega_radps: float, dt_s: float) -> Pose2D:
    """Unicycle (5.16) pose after dt_s [s] at constant v_mps [m/s], omega_radps [rad/s] (exact)."""
    return arc_step(pose, v_mps, omega_radps, dt_s)


# --------------------------------------------------------------------------- bicycle (5.14/15)
def _check_geometry(l_f_m: float, l_r_m: float) -> None:
    """Validate the axle distances of the bicycle [m]."""
    _check_finite(l_f_m=l_f_m, l_r_m=l_r_m)
    if l_f_m < 0.0 or l_r_m < 0.0 or l_f_m + l_r_m <= 0.0:
        raise ValueError(
            f"l_f_m={l_f_m!r}, l_r_m={l_r_m!r}: expected both >= 0 with l_f_m + l_r_m > 0"
        )


def _check_wheelbase(wheelbase_m: float) -> None:
    """Validate a wheelbase [m]: finite and > 0."""
    if not (math.isfinite(wheelbase_m) and wheelbase_m > 0.0):
        raise ValueError(f"wheelbase_m={wheelbase_m!r}: expected a finite number > 0")


def _check_steer(steer_rad: float) -> None:
    """Validate a front steering angle [rad]: finite and strictly inside (-pi/2, pi/2)."""
    _check_finite(steer_rad=steer_rad)
    if abs(steer_rad) >= 0.5 * math.pi:
        raise ValueError(f"steer_rad={steer_rad!r}: expected |steer_rad| < pi/2")


def slip_angle(steer_rad: float, l_f_m: float, l_r_m: float) -> float:
    """Slip angle beta [rad] of the CG velocity (5.15) for front steering steer_rad [rad]."""
    _check_geometry(l_f_m, l_r_m)
    _check_steer(steer_rad)
    return math.atan(l_r_m * math.tan(steer_rad) / (l_f_m + l_r_m))


def bicycle_yaw_rate(v_mps: float, steer_rad: float, l_f_m: float, l_r_m: float) -> float:
    """Yaw rate psi' [rad/s] of the kinematic bicycle (5.14): v cos(beta) tan(delta) / L."""
    beta = slip_angle(steer_rad, l_f_m, l_r_m)
    return v_mps * math.cos(beta) * math.tan(steer_rad) / (l_f_m + l_r_m)


def bicycle_rates(pose_cg: Pose2D, v_mps: float, steer_rad: float, l_f_m: float,
                  l_r_m: float) -> tuple[float, float, float]:
    """Time derivatives (x', y' [m/s], psi' [rad/s]) of the CG bicycle (5.14, 5.15)."""
    beta = slip_angle(steer_rad, l_f_m, l_r_m)
    chi = pose_cg.yaw_rad + beta
    return (v_mps * math.cos(chi), v_mps * math.sin(chi),
            bicycle_yaw_rate(v_mps, steer_rad, l_f_m, l_r_m))


def bicycle_step(pose_cg: Pose2D, v_mps: float, steer_rad: float, dt_s: float, l_f_m: float,
                 l_r_m: float) -> Pose2D:
    """CG bicycle (5.14, 5.15) pose after dt_s [s] at constant speed v_mps [m/s] at the CG and
    front steering steer_rad [rad] (exact arc); l_f_m / l_r_m: CG to front / rear axle [m]."""
    beta = slip_angle(steer_rad, l_f_m, l_r_m)
    omega = bicycle_yaw_rate(v_mps, steer_rad, l_f_m, l_r_m)
    return arc_step(pose_cg, v_mps, omega, dt_s, slip_rad=beta)


def rear_axle_yaw_rate(v_mps: float, steer_rad: float, wheelbase_m: float) -> float:
    """Yaw rate psi' [rad/s] of the rear-axle bicycle: v tan(delta) / L."""
    _check_wheelbase(wheelbase_m)
    _check_steer(steer_rad)
    return v_mps * math.tan(steer_rad) / wheelbase_m


def rear_axle_step(pose_rear: Pose2D, v_mps: float, steer_rad: float, dt_s: float,
                   wheelbase_m: float) -> Pose2D:
    """Rear-axle bicycle pose after dt_s [s] at constant rear-axle speed v_mps [m/s] and front
    steering steer_rad [rad] (exact arc); the point pure pursuit pursues and integrates."""
    omega = rear_axle_yaw_rate(v_mps, steer_rad, wheelbase_m)
    return arc_step(pose_rear, v_mps, omega, dt_s)


def cg_to_rear_axle(pose_cg: Pose2D, l_r_m: float) -> Pose2D:
    """Rear-axle pose of a vehicle whose CG is at pose_cg, l_r_m [m] behind the CG."""
    return Pose2D(pose_cg.x_m - l_r_m * math.cos(pose_cg.yaw_rad),
                  pose_cg.y_m - l_r_m * math.sin(pose_cg.yaw_rad), pose_cg.yaw_rad)


def rear_axle_to_cg(pose_rear: Pose2D, l_r_m: float) -> Pose2D:
    """CG pose of a vehicle whose rear axle is at pose_rear, CG l_r_m [m] ahead of it."""
    return Pose2D(pose_rear.x_m + l_r_m * math.cos(pose_rear.yaw_rad),
                  pose_rear.y_m + l_r_m * math.sin(pose_rear.yaw_rad), pose_rear.yaw_rad)


def curvature_to_steer(curvature_1pm: float, wheelbase_m: float) -> float:
    """Front steering angle [rad] that makes the rear axle follow curvature_1pm [1/m] (5.20)."""
    _check_finite(curvature_1pm=curvature_1pm)
    _check_wheelbase(wheelbase_m)
    return math.atan(curvature_1pm * wheelbase_m)
