"""Angle helpers [rad]: wrapping to [-pi, pi) and differences."""

from __future__ import annotations

import math

PI = math.pi
TWO_PI = 2.0 * math.pi


def wrap_angle(a_rad: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (a_rad + PI) % TWO_PI - PI  # module constants: no attribute read per call


def angle_diff(a_rad: float, b_rad: float) -> float:
    """Smallest signed difference a - b [rad], wrapped to [-pi, pi)."""
    return wrap_angle(a_rad - b_rad)
