"""Mixers: differential drive (round trip, curvature-preserving saturation) and Ackermann."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.mixers import (
    V_STOPPED_MPS,
    AckermannMixer,
    DiffDriveMixer,
    curvature_from_steer,
    saturate_wheels,
    steer_from_curvature,
    steer_from_twist,
    twist_from_steer,
    twist_to_wheels,
    wheels_to_twist,
)
from controller.types import Twist, WheelSpeeds

_speed = st.floats(-5.0, 5.0, allow_nan=False)
_rate = st.floats(-10.0, 10.0, allow_nan=False)
_track = st.floats(0.1, 2.0)


def test_diff_drive_mix_matches_theory():
    """v_l = v - omega b/2, v_r = v + omega b/2 (THEORY 5.7.4); CCW turn speeds up the right."""
    w = twist_to_wheels(0.5, 1.0, 0.4)
    assert (w.left_mps, w.right_mps) == pytest.approx((0.3, 0.7))
    w = twist_to_wheels(0.0, -2.0, 0.5)  # turn on the spot, clockwise
    assert (w.left_mps, w.right_mps) == pytest.approx((0.5, -0.5))


@settings(max_examples=100, deadline=None)
@given(_speed, _rate, _track)
def test_diff_drive_round_trip(v, omega, b):
    """wheels_to_twist(twist_to_wheels(v, omega)) = (v, omega)."""
    back = wheels_to_twist(twist_to_wheels(v, omega, b), b)
    assert back.v_mps == pytest.approx(v, abs=1e-12)
    assert back.omega_radps == pytest.approx(omega, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(_speed, _rate, _track, st.floats(0.1, 2.0))
def test_diff_drive_saturation_preserves_curvature(v, omega, b, limit):
    """Saturated: both wheels within the limit, one common factor, curvature omega/v unchanged."""
    mixer = DiffDriveMixer(b, limit)
    res = mixer.mix(Twist(v, omega))
    raw = twist_to_wheels(v, omega, b)
    assert max(abs(res.wheels.left_mps), abs(res.wheels.right_mps)) <= limit * (1 + 1e-12)
    assert res.wheels.left_mps == pytest.approx(raw.left_mps * res.scale, abs=1e-12)
    assert res.wheels.right_mps == pytest.approx(raw.right_mps * res.scale, abs=1e-12)
    assert res.saturated == (res.scale < 1.0)
    out = mixer.unmix(res.wheels)
    if abs(v) > 1e-6:
        assert out.omega_radps / out.v_mps == pytest.approx(omega / v, rel=1e-9, abs=1e-9)
    if not res.saturated:
        assert res.wheels == raw


def test_saturate_wheels_example_and_validation():
    """(0.2, 1.2) with limit 0.6 -> (0.1, 0.6): ratio kept; bad inputs name the field."""
    w, s = saturate_wheels(WheelSpeeds(0.2, 1.2), 0.6)
    assert (w.left_mps, w.right_mps, s) == pytest.approx((0.1, 0.6, 0.5))
    with pytest.raises(ValueError, match="max_wheel_mps=0.0"):
        saturate_wheels(WheelSpeeds(0.2, 1.2), 0.0)
    with pytest.raises(ValueError, match="track_width_m=-0.3"):
        twist_to_wheels(0.1, 0.1, -0.3)
    with pytest.raises(ValueError, match="v_mps=nan"):
        twist_to_wheels(float("nan"), 0.1, 0.3)
    with pytest.raises(ValueError, match="max_wheel_mps"):
        DiffDriveMixer(0.4, -1.0)
    assert DiffDriveMixer(0.4).mix(Twist(10.0, 0.0)).saturated is False  # no limit by default


# --------------------------------------------------------------------------- Ackermann
def test_ackermann_steer_is_atan_omega_l_over_v():
    """delta = atan(omega L / v), forward and reverse; and the inverse gives back omega."""
    L = 2.9
    r = steer_from_twist(1.0, 0.2, L, math.radians(45))
    assert r.steer_rad == pytest.approx(math.atan(0.2 * L / 1.0)) and not r.saturated
    back = twist_from_steer(1.0, r.steer_rad, L)
    assert back.omega_radps == pytest.approx(0.2)
    # reverse: the same curvature (left turn of the path) needs the opposite yaw rate sign
    r_rev = steer_from_twist(-1.0, -0.2, L, math.radians(45))
    assert r_rev.steer_rad == pytest.approx(r.steer_rad)
    assert curvature_from_steer(r.steer_rad, L) == pytest.approx(0.2)


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(0.5, 4.0), st.floats(0.1, 1.2))
def test_ackermann_limit(kappa, L, limit):
    """|delta| <= limit always; saturated exactly when atan(L kappa) exceeds it."""
    r = steer_from_curvature(kappa, L, limit)
    assert abs(r.steer_rad) <= limit
    assert r.saturated == (abs(math.atan(L * kappa)) > limit)
    if not r.saturated:
        assert curvature_from_steer(r.steer_rad, L) == pytest.approx(kappa, abs=1e-9)


def test_ackermann_defined_at_zero_speed_holds_last_angle():
    """At v = 0 the curvature is undefined: keep the last angle (0 initially), clamp to limit."""
    L, lim = 2.9, math.radians(30)
    r = steer_from_twist(0.0, 0.5, L, lim)
    assert (r.steer_rad, r.stopped) == (0.0, True)
    r = steer_from_twist(0.5 * V_STOPPED_MPS, 0.5, L, lim, last_steer_rad=0.2)
    assert r.steer_rad == 0.2 and r.stopped and not r.saturated
    r = steer_from_twist(0.0, 0.0, L, lim, last_steer_rad=1.0)
    assert r.steer_rad == pytest.approx(lim) and r.saturated
    mixer = AckermannMixer(L, lim)
    first = mixer.mix(Twist(1.0, 0.1))
    held = mixer.mix(Twist(0.0, 0.0))
    assert held.steer_rad == first.steer_rad and held.stopped
    assert mixer.last_steer_rad == first.steer_rad
    mixer.reset()
    assert mixer.mix(Twist(0.0, 0.3)).steer_rad == 0.0


def test_ackermann_validation_names_the_field():
    """Bad geometry or limits give ValueError naming the field and value."""
    with pytest.raises(ValueError, match="wheelbase_m=0.0"):
        steer_from_curvature(0.1, 0.0, 0.5)
    with pytest.raises(ValueError, match="max_steer_rad=2.0"):
        AckermannMixer(2.9, 2.0)
    with pytest.raises(ValueError, match="steer_rad=1.6"):
        curvature_from_steer(1.6, 2.9)
    with pytest.raises(ValueError, match="omega_radps=inf"):
        steer_from_twist(1.0, math.inf, 2.9, 0.5)


@settings(max_examples=60, deadline=None)
@given(st.floats(-5.0, 5.0), st.floats(-10.0, 10.0),
       st.sampled_from([0.4, 1.0, math.inf]))
def test_mix_lr_equals_mix(v: float, w: float, limit: float) -> None:
    """mix_lr returns mix(...).wheels as a (left, right) tuple, bit for bit."""
    mixer = DiffDriveMixer(0.5, limit)
    wheels = mixer.mix(Twist(v, w)).wheels
    assert mixer.mix_lr(v, w) == (wheels.left_mps, wheels.right_mps)


def test_mix_lr_rejects_non_finite_naming_the_field() -> None:
    """A non-finite yaw rate raises, naming omega_radps."""
    with pytest.raises(ValueError, match="omega_radps=inf"):
        DiffDriveMixer(0.5, 1.0).mix_lr(0.1, math.inf)
