"""Command rate limiting shared by the drive firmware (stop ramps) and the autopilot (slews)."""

from __future__ import annotations


def slew(value: float, target: float, step: float) -> float:
    """Move value towards target by at most step (>= 0), never past it."""
    if target > value + step:
        return value + step
    if target < value - step:
        return value - step
    return target
