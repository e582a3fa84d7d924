"""P / PI speed control on the cruise plant (5.8): steady-state error, PI, anti-windup, limits."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.longitudinal import PIController, PIParams, p_control

DT_S = 0.01
MASS_KG = 1000.0


class CruisePlant:
    """(5.8): m x'' = -k x' + u + d, y = x'; exact zero-order-hold step (test-only plant)."""

    def __init__(self, mass_kg: float, drag_nspm: float, v0_mps: float = 0.0) -> None:
        self.m = mass_kg
        self.k = drag_nspm
        self.v = v0_mps

    def step(self, u_n: float, dt_s: float, d_n: float = 0.0) -> float:
        force = u_n + d_n
        if self.k == 0.0:
            self.v += force / self.m * dt_s
        else:
            decay = math.exp(-self.k * dt_s / self.m)
            self.v = self.v * decay + (1.0 - decay) * force / self.k
        return self.v


def _run(ctrl: PIController, plant: CruisePlant, r: float, t_s: float,
         d_n: float = 0.0) -> list[float]:
    """Closed loop for t_s seconds; returns y at every tick."""
    ys = []
    for _ in range(round(t_s / DT_S)):
        u, _ = ctrl.step(r, plant.v, DT_S)
        ys.append(plant.step(u, DT_S, d_n))
    return ys


def test_p_law_is_5_12() -> None:
    assert p_control(3.0, 1.0, 2.5) == 5.0


def test_p_with_drag_leaves_the_predicted_steady_state_error() -> None:
    k, k_p, r = 50.0, 500.0, 20.0
    plant = CruisePlant(MASS_KG, k)
    ys = _run(PIController(PIParams(k_p=k_p)), plant, r, 40.0)
    e_ss = r - ys[-1]
    predicted = k * r / (k + k_p)
    print(f"P on (5.8), k={k}: e_ss = {e_ss:.6f} m/s, predicted k r/(k+K_p) = {predicted:.6f}")
    assert e_ss == pytest.approx(predicted, rel=1e-6)
    assert e_ss > 1.0  # clearly non-zero


def test_p_without_drag_or_disturbance_converges_to_zero_error() -> None:
    plant = CruisePlant(1.0, 0.0)
    ys = _run(PIController(PIParams(k_p=2.0)), plant, 5.0, 20.0)
    assert abs(5.0 - ys[-1]) < 1e-9


def test_pi_removes_the_steady_state_error_within_10_s() -> None:
    k, r = 50.0, 20.0
    plant = CruisePlant(MASS_KG, k)
    # Critically damped: m s^2 + (k + K_p) s + K_i with omega_n = 1.5 rad/s.
    params = PIParams(k_p=2 * 1.5 * MASS_KG - k, k_i=1.5**2 * MASS_KG)
    ys = _run(PIController(params), plant, r, 20.0)
    i10 = round(10.0 / DT_S) - 1
    worst_after_10 = max(abs(r - y) for y in ys[i10:]) / r
    print(f"PI on (5.8): error at 10 s = {100 * abs(r - ys[i10]) / r:.5f} % of setpoint, "
          f"worst after 10 s = {100 * worst_after_10:.5f} %")
    assert worst_after_10 <= 1e-3


def test_pi_rejects_a_hill_and_feed_forward_removes_the_p_error() -> None:
    k, r = 50.0, 10.0
    hill = -MASS_KG * 9.81 * math.sin(math.radians(3.0))
    plant = CruisePlant(MASS_KG, k)
    ys = _run(PIController(PIParams(k_p=2950.0, k_i=2250.0)), plant, r, 30.0, d_n=hill)
    assert abs(r - ys[-1]) <= 1e-3 * r
    # P + feed-forward k_ff = k (the drag) on a flat road: no steady-state error, no integral.
    plant = CruisePlant(MASS_KG, k)
    ys = _run(PIController(PIParams(k_p=500.0, k_ff=k)), plant, r, 40.0)
    assert abs(r - ys[-1]) < 1e-6
    # The explicit u_ff input cancels the hill for a P law.
    ctrl, plant = PIController(PIParams(k_p=500.0, k_ff=k)), CruisePlant(MASS_KG, k)
    for _ in range(4000):
        u, _ = ctrl.step(r, plant.v, DT_S, u_ff=-hill)
        plant.step(u, DT_S, hill)
    assert abs(r - plant.v) < 1e-6


def _time_to_leave_saturation(anti_windup: str, below_mps: float = 2.0) -> tuple[float, float]:
    """Saturate for 5 s (setpoint far above reach), then step the setpoint to below_mps [m/s]
    under the current speed, so the error changes sign.

    Returns (time saturated before the sign change [s], time from the sign change until the
    output is below u_max [s]).
    """
    u_max = 1000.0
    params = PIParams(k_p=500.0, k_i=100.0, u_min=-u_max, u_max=u_max, anti_windup=anti_windup,
                      tracking_time_s=0.2)
    ctrl = PIController(params)
    plant = CruisePlant(MASS_KG, 50.0)
    saturated_s = 0.0
    for _ in range(round(5.0 / DT_S)):
        u, status = ctrl.step(30.0, plant.v, DT_S)
        assert u == u_max and status.saturated_high
        saturated_s += DT_S
        plant.step(u, DT_S)
    r_low = plant.v - below_mps
    t = 0.0
    while True:
        u, status = ctrl.step(r_low, plant.v, DT_S)
        t += DT_S
        plant.step(u, DT_S)
        if u < u_max or t > 60.0:
            return saturated_s, t


@pytest.mark.parametrize("mode", ["conditional", "back_calculation"])
@pytest.mark.parametrize("below_mps", [2.0, 0.05])
def test_anti_windup_leaves_saturation_within_half_a_second(mode: str, below_mps: float) -> None:
    saturated_s, t_leave = _time_to_leave_saturation(mode, below_mps)
    print(f"anti-windup {mode}, setpoint {below_mps} m/s below: {saturated_s:.2f} s saturated, "
          "left "
          f"saturation {t_leave:.3f} s after the error changed sign")
    assert saturated_s >= 5.0 - 1e-9
    assert t_leave <= 0.5


def test_without_anti_windup_the_integral_winds_up() -> None:
    """Contrast for the test above: plain integration stays saturated for seconds."""
    for below in (2.0, 0.05):
        _, t_leave = _time_to_leave_saturation("none", below)
        assert t_leave > 2.0


def test_output_rate_limit_and_status_flags() -> None:
    ctrl = PIController(PIParams(k_p=10.0, u_min=-5.0, u_max=5.0, rate_max=20.0))
    u, status = ctrl.step(1.0, 0.0, DT_S)
    assert u == pytest.approx(0.2) and status.rate_limited and not status.saturated_high
    outputs = [ctrl.step(1.0, 0.0, DT_S)[0] for _ in range(100)]
    assert max(b - a for a, b in zip([0.2, *outputs], outputs, strict=False)) <= 0.2 + 1e-12
    u, status = ctrl.step(1.0, 0.0, DT_S)
    assert u == 5.0 and status.saturated_high and status.saturated and not status.rate_limited
    u, status = ctrl.step(-1.0, 0.0, 1.0)
    assert u == -5.0 and status.saturated_low


@settings(max_examples=50, deadline=None)
@given(
    steps=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(1e-3, 0.1)),
                   min_size=1, max_size=40),
    mode=st.sampled_from(["conditional", "back_calculation", "none"]),
)
def test_output_always_respects_limits(steps: list[tuple[float, float, float]], mode: str) -> None:
    ctrl = PIController(PIParams(k_p=3.0, k_i=2.0, k_ff=0.5, u_min=-4.0, u_max=6.0,
                                 rate_max=30.0, anti_windup=mode))
    prev = 0.0
    for r, y, dt in steps:
        u, _ = ctrl.step(r, y, dt)
        assert -4.0 <= u <= 6.0
        assert abs(u - prev) <= 30.0 * dt + 1e-9
        prev = u


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"k_p": -1.0}, "k_p"),
        ({"k_p": 1.0, "k_i": -0.1}, "k_i"),
        ({"k_p": 1.0, "u_min": 2.0, "u_max": 1.0}, "u_min"),
        ({"k_p": 1.0, "rate_max": 0.0}, "rate_max"),
        ({"k_p": 1.0, "anti_windup": "magic"}, "anti_windup"),
        ({"k_p": math.nan}, "k_p"),
    ],
)
def test_invalid_params_raise_naming_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        PIParams(**kwargs)


def test_non_finite_input_raises_and_keeps_state() -> None:
    ctrl = PIController(PIParams(k_p=1.0, k_i=1.0))
    ctrl.step(1.0, 0.0, DT_S)
    before = (ctrl.integral, ctrl.output)
    with pytest.raises(ValueError, match="y"):
        ctrl.step(1.0, math.nan, DT_S)
    with pytest.raises(ValueError, match="dt_s"):
        ctrl.step(1.0, 0.0, 0.0)
    assert (ctrl.integral, ctrl.output) == before


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)), min_size=1, max_size=30),
       st.sampled_from(["conditional", "back_calculation", "none"]))
def test_step_output_equals_step_output_value(seq: list[tuple[float, float]],
                                              mode: str) -> None:
    """step_output (no status) gives the same outputs and state as step, bit for bit."""
    params = PIParams(k_p=1.5, k_i=2.0, k_ff=0.5, u_min=-1.0, u_max=1.0, rate_max=4.0,
                      anti_windup=mode)  # type: ignore[arg-type]
    a, b = PIController(params), PIController(params)
    for r, y in seq:
        u_a, _ = a.step(r, y, 0.01)
        assert b.step_output(r, y, 0.01) == u_a
        assert (b.integral, b.output) == (a.integral, a.output)


def test_step_output_rejects_non_finite_input_naming_it() -> None:
    """step_output validates like step: the bad field is named and the state kept."""
    pi = PIController(PIParams(k_p=1.0, k_i=1.0))
    with pytest.raises(ValueError, match="y=nan"):
        pi.step_output(1.0, math.nan, 0.01)
    assert (pi.integral, pi.output) == (0.0, 0.0)
