"""Pose regulator (THEORY 5.7.7): conventions, gain conditions, linearisation, convergence."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controller.pose_regulator import (
    LinearGains,
    LyapunovGains,
    PolarError,
    PoseRegulator,
    PoseRegulatorParams,
    linear_closed_loop_matrix,
    linear_gain_violations,
    linear_law_unchecked,
    lyapunov_law,
    polar_error,
    saturate_twist,
    sin_cos_over,
    sin_over,
    to_goal_frame,
    validate_linear_gains,
)
from controller.types import Pose2D

TWO_PI = 2.0 * math.pi


def unicycle_step(x: float, y: float, psi: float, v: float, w: float, dt: float):
    """Exact unicycle (5.16) over dt for constant (v, w): the arc, not an Euler step."""
    h = 0.5 * w * dt
    s = 1.0 - h * h / 6.0 if abs(h) < 1e-4 else math.sin(h) / h
    c = v * dt * s
    return (
        x + c * math.cos(psi + h),
        y + c * math.sin(psi + h),
        (psi + w * dt + math.pi) % TWO_PI - math.pi,
    )


def polar_dynamics(err: PolarError, v: float, w: float) -> np.ndarray:
    """(5.25): d/dt [rho, alpha, beta] for command (v, w)."""
    a = err.alpha_rad
    return np.array(
        [-v * math.cos(a), v * math.sin(a) / err.rho_m - w, -v * math.sin(a) / err.rho_m]
    )


# --------------------------------------------------------------------------- conventions
def test_polar_error_convention_matches_theory():
    """Robot behind the goal on the axis, pointing at it: rho = distance, all angles 0."""
    e = polar_error(Pose2D(-2.0, 0.0, 0.0))
    assert (e.rho_m, e.alpha_rad, e.theta_rad, e.beta_rad) == (2.0, 0.0, 0.0, -0.0)
    # Robot left of the axis (y > 0), heading 0: the goal is to its right -> alpha < 0.
    e = polar_error(Pose2D(-1.0, 1.0, 0.0))
    assert e.rho_m == pytest.approx(math.sqrt(2.0))
    assert e.theta_rad == pytest.approx(-math.pi / 4)
    assert e.alpha_rad == pytest.approx(-math.pi / 4)
    assert e.beta_rad == pytest.approx(math.pi / 4)
    # heading error is psi = theta - alpha
    e = polar_error(Pose2D(-1.0, 0.3, 0.4))
    assert e.heading_rad == pytest.approx(0.4)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-10, 10),
    st.floats(-10, 10),
    st.floats(-math.pi, math.pi),
    st.floats(-10, 10),
    st.floats(-10, 10),
    st.floats(-math.pi, math.pi),
)
def test_to_goal_frame_puts_goal_at_origin(x, y, yaw, gx, gy, gyaw):
    """The goal itself maps to (0, 0, 0); distances are preserved."""
    goal = Pose2D(gx, gy, gyaw)
    g = to_goal_frame(goal, goal)
    assert abs(g.x_m) < 1e-9 and abs(g.y_m) < 1e-9 and abs(g.yaw_rad) < 1e-12
    p = to_goal_frame(Pose2D(x, y, yaw), goal)
    assert math.hypot(p.x_m, p.y_m) == pytest.approx(math.hypot(x - gx, y - gy), abs=1e-9)


def test_sinc_terms_are_smooth_through_zero():
    """sin(a)/a and sin(a)cos(a)/a equal 1 at 0 and match the closed form on both sides."""
    assert sin_over(0.0) == 1.0 and sin_cos_over(0.0) == 1.0
    for a in (1e-9, -3e-5, 9.9e-5, 1.01e-4, 0.3, -2.0):
        assert sin_over(a) == pytest.approx(math.sin(a) / a, rel=1e-12)
        assert sin_cos_over(a) == pytest.approx(math.sin(a) * math.cos(a) / a, rel=1e-12)


# --------------------------------------------------------------------------- linear gains
@pytest.mark.parametrize(
    ("gains", "condition"),
    [
        ((0.0, 8.0, -1.5), "k_rho > 0"),
        ((-1.0, 8.0, -1.5), "k_rho > 0"),
        ((3.0, 8.0, 0.0), "k_beta < 0"),
        ((3.0, 8.0, 1.5), "k_beta < 0"),
        ((3.0, 3.0, -1.5), "k_alpha - k_rho > 0"),
        ((3.0, 2.0, -1.5), "k_alpha - k_rho > 0"),
    ],
)
def test_invalid_linear_gains_are_refused_naming_the_condition(gains, condition):
    """ValueError names the violated condition and the offending values."""
    with pytest.raises(ValueError, match=re_escape(condition)) as info:
        LinearGains(*gains)
    assert repr(gains[0]) in str(info.value) or repr(gains[2]) in str(info.value)
    with pytest.raises(ValueError, match=re_escape(condition)):
        validate_linear_gains(*gains)


def re_escape(text: str) -> str:
    """Regex-escape a literal for pytest.raises(match=...)."""
    import re

    return re.escape(text)


def test_textbook_linear_gains_are_accepted():
    """k_rho = 3, k_alpha = 8, k_beta = -1.5 (THEORY's example) passes validation."""
    g = LinearGains(3.0, 8.0, -1.5)
    assert linear_gain_violations(g.k_rho, g.k_alpha, g.k_beta) == []
    with pytest.raises(ValueError, match="k_alpha=nan"):
        LinearGains(3.0, float("nan"), -1.5)


_gain = st.floats(-5.0, 5.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(_gain, _gain, _gain)
def test_linearised_eigenvalues_stable_exactly_when_conditions_hold(k_rho, k_alpha, k_beta):
    """All Re(eig) < 0 of the linearised linear-law loop <=> (5.32-5.34); margin 0.02 off the
    boundaries (where an eigenvalue sits on the imaginary axis)."""
    m = 0.02
    assume(abs(k_rho) > m and abs(k_beta) > m and abs(k_alpha - k_rho) > m)
    eig = np.linalg.eigvals(linear_closed_loop_matrix(k_rho, k_alpha, k_beta))
    stable = bool(np.all(eig.real < 0.0))
    conditions = k_rho > 0 and k_beta < 0 and k_alpha - k_rho > 0
    assert stable == conditions
    assert (linear_gain_violations(k_rho, k_alpha, k_beta) == []) == conditions
    if conditions:
        LinearGains(k_rho, k_alpha, k_beta)
    else:
        with pytest.raises(ValueError):
            LinearGains(k_rho, k_alpha, k_beta)


def test_linear_matrix_is_the_jacobian_of_the_linear_closed_loop():
    """Finite-difference Jacobian of (5.25) under the linear law equals the stated matrix."""
    k = (3.0, 8.0, -1.5)
    J = _jacobian(lambda e: linear_law_unchecked(e, *k))
    assert np.allclose(J, linear_closed_loop_matrix(*k), atol=1e-6)


def _jacobian(law, rho0: float = 1.0, h: float = 1e-6) -> np.ndarray:
    """Numerical Jacobian of the closed-loop polar dynamics at (rho0, 0, 0) [rho, alpha, beta]."""
    J = np.zeros((3, 3))
    for j in range(3):
        xs = []
        for sign in (1.0, -1.0):
            s = np.array([rho0, 0.0, 0.0])
            s[j] += sign * h
            err = PolarError(s[0], s[1], -s[2])
            v, w = law(err)
            xs.append(polar_dynamics(err, v, w))
        J[:, j] = (xs[0] - xs[1]) / (2 * h)
    # rho row: rho' = -k rho cos(alpha) is linear in rho, so the point rho0 > 0 is exact;
    # alpha/beta rows do not depend on rho under either law.
    return J


_pos_gain = st.floats(0.05, 10.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(_pos_gain, _pos_gain, _pos_gain)
def test_nonlinear_law_linearises_to_linear_law_with_mapped_gains(k_rho, k_alpha, k_beta):
    """Aicardi law linearised = linear law with k_alpha' = k_alpha + k_rho, k_beta' = -k_rho k_beta,
    which meets (5.32-5.34)."""
    g = LyapunovGains(k_rho, k_alpha, k_beta)
    J = _jacobian(lambda e: lyapunov_law(e, g))
    expected = linear_closed_loop_matrix(k_rho, k_alpha + k_rho, -k_rho * k_beta)
    assert np.allclose(J, expected, atol=1e-5 * (1 + k_rho * k_beta + k_alpha))
    lin = g.linearised()  # validates: would raise if (5.32-5.34) failed
    assert (lin.k_alpha, lin.k_beta) == (k_alpha + k_rho, -k_rho * k_beta)
    # the commands themselves agree to first order
    e = PolarError(0.5, 1e-4, -2e-4)
    v1, w1 = lyapunov_law(e, g)
    v2, w2 = linear_law_unchecked(e, lin.k_rho, lin.k_alpha, lin.k_beta)
    assert v1 == pytest.approx(v2, rel=1e-7)
    assert w1 == pytest.approx(w2, rel=1e-6, abs=1e-7 * (k_rho + k_alpha) * (1 + k_beta))  # O(a^2)


@pytest.mark.parametrize("bad", [(0.0, 1.0, 1.0), (1.0, -1.0, 1.0), (1.0, 1.0, 0.0)])
def test_lyapunov_gains_must_be_positive(bad):
    """Non-positive Aicardi gains are refused with the gain's name."""
    with pytest.raises(ValueError, match="expected > 0"):
        LyapunovGains(*bad)


# --------------------------------------------------------------------------- closed loop, linear
def _simulate_linear(k, start=(-1.0, 0.1, 0.05), t_s=20.0, dt=0.01):
    """Closed loop of the (unchecked) linear law on the exact unicycle, no saturation."""
    x, y, psi = start
    for _ in range(int(t_s / dt)):
        v, w = linear_law_unchecked(polar_error(Pose2D(x, y, psi)), *k)
        x, y, psi = unicycle_step(x, y, psi, v, w, dt)
    return polar_error(Pose2D(x, y, psi))


def test_valid_linear_gains_converge_in_closed_loop():
    """Textbook gains from a small offset: rho and the heading go to ~0."""
    e = _simulate_linear((3.0, 8.0, -1.5))
    assert e.rho_m < 1e-9 and abs(e.heading_rad) < 1e-9


@pytest.mark.parametrize(
    "k",
    [(-0.5, 8.0, -1.5), (3.0, 8.0, 1.5), (3.0, 8.0, 0.2), (3.0, 2.0, -1.5), (3.0, 2.9, -1.5)],
    ids=["k_rho<0", "k_beta>0", "k_beta small>0", "k_alpha<k_rho", "k_alpha slightly<k_rho"],
)
def test_gains_outside_conditions_are_unstable_in_closed_loop(k):
    """Each violated condition: from the same small offset (rho 1 m, heading 0.05 rad) the loop
    does not reach the goal pose: rho grows or the heading error grows at least 5x."""
    e = _simulate_linear(k)
    print(f"gains {k}: final rho={e.rho_m:.3g} m, heading={math.degrees(e.heading_rad):.1f} deg")
    assert e.rho_m > 1.0 or abs(e.heading_rad) > 5 * 0.05


# --------------------------------------------------------------------------- saturation, stop
@settings(max_examples=100, deadline=None)
@given(st.floats(-20, 20), st.floats(-20, 20))
def test_saturation_scales_both_and_keeps_curvature(v, w):
    """|v| <= v_max, |w| <= w_max, one common factor (curvature kept), no change if inside."""
    vs, ws, s = saturate_twist(v, w, 0.5, 1.5)
    assert abs(vs) <= 0.5 + 1e-12 and abs(ws) <= 1.5 + 1e-12 and 0 < s <= 1.0
    assert vs == pytest.approx(v * s) and ws == pytest.approx(w * s)
    if abs(v) <= 0.5 and abs(w) <= 1.5:
        assert s == 1.0


def test_stop_rule_needs_position_and_heading():
    """Within 1 mm but 2 deg off: keep regulating; both within tolerance: zero command."""
    reg = PoseRegulator()
    twist, st_ = reg.update(Pose2D(-0.0005, 0.0, math.radians(2.0)))
    assert not st_.at_goal and abs(twist.omega_radps) > 0.0
    twist, st_ = reg.update(Pose2D(-0.0005, 0.0, math.radians(0.05)))
    assert st_.at_goal and (twist.v_mps, twist.omega_radps) == (0.0, 0.0)
    twist, st_ = reg.update(Pose2D(-0.01, 0.0, 0.0))  # heading fine, position not
    assert not st_.at_goal and twist.v_mps > 0.0


def test_regulator_refuses_non_finite_pose_and_bad_params():
    """NaN pose and out-of-range parameters give ValueError naming the field."""
    reg = PoseRegulator()
    with pytest.raises(ValueError, match="pose.y_m=nan"):
        reg.update(Pose2D(-1.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="v_max_mps=-1"):
        PoseRegulatorParams(v_max_mps=-1.0)
    with pytest.raises(ValueError, match="v_min_mps=0.9"):
        PoseRegulatorParams(v_min_mps=0.9)
    with pytest.raises(ValueError, match="needs LyapunovGains"):
        PoseRegulatorParams(gains=LinearGains(), v_min_mps=0.05)
    with pytest.raises(ValueError, match="reverse_hysteresis_rad"):
        PoseRegulatorParams(reverse_hysteresis_rad=2.0)


# --------------------------------------------------------------------------- direction latch
def test_direction_latch_has_hysteresis_no_chatter():
    """alpha dithering +-0.1 rad around pi/2 never flips (hysteresis 0.2); past it, one flip."""
    reg = PoseRegulator(PoseRegulatorParams(allow_reverse=True, reverse_hysteresis_rad=0.2))
    # robot at (-1, 0) so theta = 0 and alpha = -psi
    for i in range(100):
        psi = math.pi / 2 + (0.1 if i % 2 else -0.1)
        twist, st_ = reg.update(Pose2D(-1.0, 0.0, psi))
        assert st_.direction == 1
    assert reg.direction_changes == 0
    for _ in range(10):
        twist, st_ = reg.update(Pose2D(-1.0, 0.0, math.pi / 2 + 0.25))
    assert st_.direction == -1 and reg.direction_changes == 1 and twist.v_mps <= 0.0
    for i in range(100):  # and it does not flip back inside the band either
        _, st_ = reg.update(Pose2D(-1.0, 0.0, math.pi / 2 + (0.1 if i % 2 else -0.1)))
    assert st_.direction == -1 and reg.direction_changes == 1
    reg.reset()
    assert reg.direction == 0 and reg.direction_changes == 0


def test_backwards_approach_arrives_in_reverse():
    """Goal straight behind the robot (robot at x = +1 facing +x): it backs in, heading kept 0."""
    reg = PoseRegulator(PoseRegulatorParams(allow_reverse=True))
    x, y, psi = 1.0, 0.05, 0.02
    for _ in range(3000):
        twist, st_ = reg.update(Pose2D(x, y, psi))
        if st_.at_goal:
            break
        assert twist.v_mps <= 0.0
        x, y, psi = unicycle_step(x, y, psi, twist.v_mps, twist.omega_radps, 0.01)
    assert st_.at_goal and reg.direction == -1 and reg.direction_changes == 0


def test_regulates_to_an_arbitrary_goal_pose():
    """Goal = staging pose (-0.7, 0, 0) and a rotated goal: reached within the tolerances."""
    for goal in (Pose2D(-0.7, 0.0, 0.0), Pose2D(1.0, -2.0, 2.5)):
        reg = PoseRegulator(PoseRegulatorParams(allow_reverse=True))
        x, y, psi = -3.0, 1.0, -1.0
        for _ in range(4500):
            twist, st_ = reg.update(Pose2D(x, y, psi), goal)
            if st_.at_goal:
                break
            x, y, psi = unicycle_step(x, y, psi, twist.v_mps, twist.omega_radps, 0.01)
        assert st_.at_goal
        assert math.hypot(x - goal.x_m, y - goal.y_m) <= 1e-3


# --------------------------------------------------------------------------- acceptance run
def _run_to_goal(reg: PoseRegulator, x, y, psi, dt=0.01, t_max_s=45.0, deadband_mps=0.0):
    """Closed loop on the exact unicycle; returns (t_reached or None, direction changes, x, y, psi).

    Direction changes count sign changes of the commanded v (zeros skipped)."""
    reg.reset()
    last = 0
    changes = 0
    for i in range(int(round(t_max_s / dt)) + 1):
        twist, st_ = reg.update(Pose2D(x, y, psi))
        if st_.at_goal:
            return i * dt, changes, x, y, psi
        v = twist.v_mps
        sign = (v > 0.0) - (v < 0.0)
        if sign:
            if last and sign != last:
                changes += 1
            last = sign
        if abs(v) < deadband_mps:
            v = 0.0
        x, y, psi = unicycle_step(x, y, psi, v, twist.omega_radps, dt)
    return None, changes, x, y, psi


@pytest.mark.parametrize("allow_reverse", [True, False], ids=["reverse-allowed", "forward-only"])
def test_acceptance_200_random_starts_reach_1mm_and_0p1deg(allow_reverse):
    """Issue 2 item 4: 100 Hz, |v| <= 0.5, |omega| <= 1.5, 200 seeded starts 0.5-5 m, any bearing,
    any heading: all reach <= 1 mm AND <= 0.1 deg within 45 s with <= 2 direction changes."""
    params = PoseRegulatorParams(
        v_max_mps=0.5,
        omega_max_radps=1.5,
        position_tolerance_m=1e-3,
        heading_tolerance_rad=math.radians(0.1),
        allow_reverse=allow_reverse,
    )
    reg = PoseRegulator(params)
    rng = random.Random(20240601)
    results = []
    for _ in range(200):
        d = rng.uniform(0.5, 5.0)
        b = rng.uniform(-math.pi, math.pi)
        h = rng.uniform(-math.pi, math.pi)
        t, changes, x, y, psi = _run_to_goal(reg, d * math.cos(b), d * math.sin(b), h)
        results.append((t if t is not None else math.inf, changes, math.hypot(x, y), psi, d, b, h))
    worst_t = max(results, key=lambda r: r[0])
    worst_pos = max(r[2] for r in results)
    worst_head = max(abs(math.degrees(r[3])) for r in results)
    worst_changes = max(r[1] for r in results)
    print(
        f"\n[{'reverse' if allow_reverse else 'forward'}] worst: time {worst_t[0]:.2f} s "
        f"(start d={worst_t[4]:.2f} m bearing={math.degrees(worst_t[5]):.0f} deg "
        f"heading={math.degrees(worst_t[6]):.0f} deg), position {worst_pos * 1e3:.3f} mm, "
        f"heading {worst_head:.4f} deg, direction changes {worst_changes}"
    )
    assert all(r[0] <= 45.0 for r in results)
    assert worst_pos <= 1e-3 and worst_head <= 0.1
    assert worst_changes <= 2


# --------------------------------------------------------------------------- deadband, v_min
def test_v_min_beats_motor_deadband_near_goal():
    """Plant ignores |v| < 2.5 cm/s: without v_min the robot stops ~2.5 cm short; with v_min =
    5 cm/s (capped at 10 rho per second) it reaches 3 mm / 0.3 deg from staging-like starts."""
    base = dict(position_tolerance_m=3e-3, heading_tolerance_rad=math.radians(0.3))
    for start in ((-0.7, 0.02, 0.03), (-0.7, -0.03, -0.05), (-0.75, 0.0, 0.1)):
        without = PoseRegulator(PoseRegulatorParams(**base))
        t, _, x, y, _ = _run_to_goal(without, *start, t_max_s=20.0, deadband_mps=0.025)
        assert t is None and math.hypot(x, y) > 0.02
        print(f"start {start}: without v_min stopped {math.hypot(x, y) * 1e3:.1f} mm short")
        with_floor = PoseRegulator(PoseRegulatorParams(v_min_mps=0.05, **base))
        t, changes, x, y, psi = _run_to_goal(with_floor, *start, t_max_s=20.0, deadband_mps=0.025)
        assert t is not None and math.hypot(x, y) <= 3e-3
        assert abs(psi) <= math.radians(0.3) and changes == 0
        print(
            f"  with v_min: {math.hypot(x, y) * 1e3:.2f} mm, {math.degrees(psi):.3f} deg, {t:.2f} s"
        )


def test_v_min_keeps_lyapunov_function_decreasing():
    """With the speed floor the Lyapunov function V = rho^2/2 + (alpha^2 + k_beta theta^2)/2 never
    increases along the closed loop (discretisation slack 1e-9), and the goal is reached."""
    g = LyapunovGains()
    reg = PoseRegulator(PoseRegulatorParams(gains=g, v_min_mps=0.08, v_min_alpha_max_rad=0.5))
    assert reg.params.v_min_rate_max_hz * 0.01 <= 0.1
    rng = random.Random(3)
    for _ in range(10):
        x, y, psi = -rng.uniform(0.3, 1.5), rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.4)
        reg.reset()
        v_prev = math.inf
        floor_used = False
        for _ in range(4000):
            twist, st_ = reg.update(Pose2D(x, y, psi))
            if st_.at_goal:
                break
            floor_used |= st_.v_min_active
            V = 0.5 * (st_.rho_m**2 + st_.alpha_rad**2 + g.k_beta * st_.theta_rad**2)
            assert V <= v_prev + 1e-9
            v_prev = V
            x, y, psi = unicycle_step(x, y, psi, twist.v_mps, twist.omega_radps, 0.01)
        assert st_.at_goal and floor_used


def test_align_in_place_inside_the_position_tolerance():
    """On the goal point but 10 deg off: with align_in_place the robot turns on the spot (v = 0)
    and stops at the heading tolerance; without it the polar law needs to move."""
    params = PoseRegulatorParams(
        position_tolerance_m=0.02, heading_tolerance_rad=math.radians(1), align_in_place=True
    )
    reg = PoseRegulator(params)
    x, y, psi = -0.005, 0.003, math.radians(10.0)
    for _ in range(500):
        twist, st_ = reg.update(Pose2D(x, y, psi))
        if st_.at_goal:
            break
        assert twist.v_mps == 0.0 and st_.aligning_in_place and twist.omega_radps < 0.0
        x, y, psi = unicycle_step(x, y, psi, twist.v_mps, twist.omega_radps, 0.01)
    assert st_.at_goal and abs(math.degrees(psi)) <= 1.0 and (x, y) == (-0.005, 0.003)
    twist, st_ = PoseRegulator(PoseRegulatorParams(position_tolerance_m=0.02)).update(
        Pose2D(-0.005, 0.003, math.radians(10.0))
    )
    assert not st_.aligning_in_place and twist.v_mps != 0.0


def test_status_is_an_immutable_named_tuple() -> None:
    """The per-update status is a typing.NamedTuple (cheap to build every tick, immutable)."""
    from controller.pose_regulator import PoseRegulatorStatus

    _, st_ = PoseRegulator().update(Pose2D(-1.0, 0.1, 0.0))
    assert isinstance(st_, PoseRegulatorStatus) and isinstance(st_, tuple)
    assert st_ == PoseRegulatorStatus(*st_) and not st_.at_goal
    with pytest.raises(AttributeError):
        st_.rho_m = 0.0  # type: ignore[misc]
