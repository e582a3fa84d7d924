"""firmware_sim.limits.slew: the rate limit of the drive firmware's ramps and the autopilot."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from firmware_sim.limits import slew

_F = st.floats(-10.0, 10.0, allow_nan=False)


@given(_F, _F, st.floats(0.0, 5.0, allow_nan=False))
def test_slew_moves_by_at_most_step_and_never_past_the_target(
    value: float, target: float, step: float
) -> None:
    """|out - value| <= step; out lies between value and target; reaches it when within step."""
    out = slew(value, target, step)
    assert abs(out - value) <= step * (1 + 1e-12) + 1e-12
    assert min(value, target) <= out <= max(value, target)
    if abs(target - value) <= step:
        assert abs(out - target) <= 1e-12 * max(1.0, abs(target))
