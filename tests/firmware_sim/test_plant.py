"""Acceptance 1: plants against closed forms: (5.8), first-order motors, slope, circle."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.car_plant import AckermannPlant
from firmware_sim.plant import (
    G_MPS2,
    PARKING_BRAKE_GRADE,
    DiffDrivePlant,
    Dock,
    Floor,
    Slip,
    WheelMotor,
    brake_hold_mps2,
    wrap_angle,
)
from firmware_sim.rng import RandomStreams
from firmware_sim.scenario import DockGeometry, Scenario, SlopeRegion, VehicleParams

H = 0.001


def _vp(**kw: object) -> VehicleParams:
    base = dict(slip_noise_std=0.0, wheel_radius_scale_left=1.0, wheel_radius_scale_right=1.0)
    base.update(kw)
    return dataclasses.replace(VehicleParams(), **base)  # type: ignore[arg-type]


def _car(vp: VehicleParams, slope: tuple[SlopeRegion, ...] = (), x: float = -50.0,
         yaw: float = 0.0, h: float = H) -> AckermannPlant:
    rs = RandomStreams(0)
    return AckermannPlant(vp, Dock(DockGeometry(), vp.contact_offset_m), Floor(slope),
                          x, 0.0, yaw, h, rs.get("slip_left"), rs.get("slip_right"))


def _dd(vp: VehicleParams, slope: tuple[SlopeRegion, ...] = (), x: float = -50.0,
        y: float = 0.0, yaw: float = 0.0, h: float = H,
        brake_grade: float = PARKING_BRAKE_GRADE) -> DiffDrivePlant:
    rs = RandomStreams(0)
    return DiffDrivePlant(vp, Dock(DockGeometry(), vp.contact_offset_m), Floor(slope),
                          x, y, yaw, h, rs.get("slip_left"), rs.get("slip_right"),
                          brake_grade=brake_grade)


# --------------------------------------------------------------------------- (5.8)
def test_longitudinal_plant_terminal_speed_and_time_constant() -> None:
    """(5.8) under constant throttle u: v(t) = u/k (1 - exp(-k t / m)); terminal u/k, tau m/k."""
    m, k, u = 30.0, 25.0, 50.0
    car = _car(_vp(type="ackermann", mass_kg=m, drag_n_per_mps=k))
    tau = m / k
    n = round(8 * tau / H)
    v = np.empty(n)
    for i in range(n):
        car.step(u, 0.0)
        v[i] = car.speed_cg_mps
    t = (np.arange(n) + 1) * H
    closed = (u / k) * (1.0 - np.exp(-t / tau))
    assert np.max(np.abs(v - closed)) < 1e-9
    # terminal speed after 8 time constants, extrapolated: v_inf = v(t) / (1 - e^-8)
    terminal = v[-1] / (1.0 - math.exp(-8.0))
    assert terminal == pytest.approx(u / k, rel=0.005)
    # time constant: first time v >= (1 - 1/e) u/k
    t63 = t[np.argmax(v >= (1.0 - math.exp(-1.0)) * u / k)]
    assert t63 == pytest.approx(tau, rel=0.005)
    print(f"\n(5.8): terminal {terminal:.6f} vs u/k {u / k:.6f} "
          f"({abs(terminal / (u / k) - 1) * 100:.2e} %), time constant {t63:.4f} s vs m/k "
          f"{tau:.4f} s ({abs(t63 / tau - 1) * 100:.3f} %), max |v - closed form| "
          f"{np.max(np.abs(v - closed)):.1e} m/s")


def test_slope_reduces_terminal_speed_by_m_g_sin_over_k() -> None:
    """A hill d = -m g sin(slope): terminal speed drops by m g sin(slope) / k."""
    m, k, u, grade = 30.0, 25.0, 100.0, 3.0
    hill = (SlopeRegion(x_min_m=-1000, x_max_m=1000, grade_deg=grade, uphill_deg=0.0),)
    flat = _car(_vp(type="ackermann", mass_kg=m, drag_n_per_mps=k), x=-900.0)
    up = _car(_vp(type="ackermann", mass_kg=m, drag_n_per_mps=k), slope=hill, x=-900.0)
    for _ in range(round(15 * m / k / H)):
        flat.step(u, 0.0)
        up.step(u, 0.0)
    drop = flat.speed_cg_mps - up.speed_cg_mps
    predicted = m * G_MPS2 * math.sin(math.radians(grade)) / k
    assert drop == pytest.approx(predicted, rel=0.005)
    print(f"\nslope {grade} deg: terminal speed drop {drop:.6f} m/s vs m g sin/k "
          f"{predicted:.6f} m/s ({abs(drop / predicted - 1) * 100:.2e} %)")
    assert up.speed_cg_mps == pytest.approx((u - m * G_MPS2 * math.sin(math.radians(grade))) / k,
                                           rel=0.005)


def test_slope_on_diff_drive_shifts_wheel_speed_by_tau_g_sin() -> None:
    """Diff drive: slope = load a_d = -g sin(grade) on the speed loop: v_ss = v_set + tau a_d."""
    tau, grade, v_set = 0.05, 4.0, 0.5
    hill = (SlopeRegion(x_min_m=-1000, x_max_m=1000, grade_deg=grade, uphill_deg=0.0),)
    dd = _dd(_vp(motor_time_constant_s=tau), slope=hill)
    for _ in range(round(20 * tau / H)):
        dd.step(v_set, v_set)
    predicted = v_set - tau * G_MPS2 * math.sin(math.radians(grade))
    assert dd.left.speed_mps == pytest.approx(predicted, rel=0.005)
    print(f"\ndiff-drive slope {grade} deg: wheel speed {dd.left.speed_mps:.6f} vs "
          f"v_set - tau g sin {predicted:.6f} m/s")
    assert dd.s.v_mps == pytest.approx(predicted, rel=0.005)


# --------------------------------------------------------------------------- wheel motor
def test_wheel_motor_step_response_is_first_order() -> None:
    """v(t) = v_set (1 - exp(-t/tau)) when the accel limit is not reached."""
    tau, target = 0.08, 0.6
    mot = WheelMotor(tau, accel_limit_mps2=100.0, speed_limit_mps=2.0, deadband_mps=0.01)
    n = round(6 * tau / H)
    v = np.array([mot.step(target, 0.0, H) for _ in range(n)])
    t = (np.arange(n) + 1) * H
    err = np.max(np.abs(v - target * (1.0 - np.exp(-t / tau))))
    assert err < 1e-12
    t63 = t[np.argmax(v >= (1.0 - math.exp(-1.0)) * target)]
    assert t63 == pytest.approx(tau, rel=0.02)  # 1 ms grid on 80 ms
    print(f"\nwheel motor step: max |v - v_set(1 - e^-t/tau)| {err:.1e} m/s, 63 % at {t63:.3f} s "
          f"(tau {tau} s)")


def test_wheel_motor_accel_limit_speed_limit_and_deadband() -> None:
    """Saturated: a linear ramp at the accel limit; speed limit; deadband: no motion."""
    mot = WheelMotor(0.05, accel_limit_mps2=1.0, speed_limit_mps=0.8, deadband_mps=0.02)
    for _ in range(100):
        mot.step(5.0, 0.0, H)
    assert mot.speed_mps == pytest.approx(0.1, abs=1e-12)  # 100 ms at 1 m/s^2
    for _ in range(2000):
        mot.step(5.0, 0.0, H)
    assert mot.speed_mps == pytest.approx(0.8)
    still = WheelMotor(0.05, 1.0, 0.8, deadband_mps=0.02)
    for _ in range(500):
        still.step(0.015, 0.0, H)
    assert still.speed_mps == 0.0


def test_stopped_wheel_with_zero_setpoint_is_held_against_load() -> None:
    """The gear/brake holds a stopped wheel whose setpoint is zero (no creep downhill)."""
    mot = WheelMotor(0.05, 2.0, 1.5, 0.01)
    for _ in range(1000):
        mot.step(0.0, -1.5, H)
    assert mot.speed_mps == 0.0


# --------------------------------------------------------------------------- holding brake
def _grade(percent: float) -> tuple[SlopeRegion, ...]:
    """The whole floor rising along +x_dock at `percent` % (rise over run)."""
    return (SlopeRegion(grade_deg=math.degrees(math.atan(percent / 100.0))),)


@pytest.mark.parametrize("h_s", [0.01, H])
def test_braked_plant_stands_on_a_10_percent_slope_and_rolls_without_the_brake(h_s: float) -> None:
    """Motors off on a 10 % grade: the 15 % brake holds; with no brake it rolls as g sin."""
    a_slope = G_MPS2 * math.sin(math.atan(0.10))
    n = round(3.0 / h_s)
    braked = _dd(_vp(), _grade(10.0), h=h_s)
    free = _dd(_vp(), _grade(10.0), h=h_s, brake_grade=0.0)
    for _ in range(n):
        braked.step(0.0, 0.0, braked=True)
        free.step(0.0, 0.0, braked=True)
    assert braked.brake_mps2 == pytest.approx(G_MPS2 * 0.15 / math.sqrt(1.0225))
    assert (braked.s.x_m, braked.s.y_m, braked.s.yaw_rad, braked.s.v_mps) == (-50.0, 0.0, 0.0,
                                                                              0.0)
    assert braked.s.left_angle_rad == braked.s.right_angle_rad == 0.0
    t = n * h_s  # downhill is -x: free rolling from rest, v = -a t, x = -a t^2 / 2
    assert free.s.v_mps == pytest.approx(-a_slope * t, rel=1e-9)
    assert free.s.x_m - -50.0 == pytest.approx(-0.5 * a_slope * t * t, rel=1e-9)
    assert free.s.accel_x_mps2 == pytest.approx(-a_slope, rel=1e-9)


def test_brake_stops_a_rolling_wheel_in_v_squared_over_twice_the_net_friction() -> None:
    """A wheel rolling downhill at v0 when the brake closes stops after v0^2 / 2 (a_b - a)."""
    a_slope = G_MPS2 * math.sin(math.atan(0.10))
    a_b = brake_hold_mps2(PARKING_BRAKE_GRADE)
    v0 = -0.3
    for h_s in (0.01, H):
        dd = _dd(_vp(), _grade(10.0), h=h_s)
        dd.left.speed_mps = dd.right.speed_mps = v0
        for _ in range(round(1.0 / h_s)):
            dd.step(0.0, 0.0, braked=True)
        assert dd.s.v_mps == 0.0
        assert dd.s.x_m - -50.0 == pytest.approx(-v0 * v0 / (2.0 * (a_b - a_slope)), rel=1e-9)


def test_brake_slips_beyond_its_grade_and_unbraked_zero_setpoint_creeps() -> None:
    """On 20 % (> 15 %) the braked wheel slides at g sin - a_b; unbraked at 0 it creeps."""
    a_b = brake_hold_mps2(PARKING_BRAKE_GRADE)
    a20 = G_MPS2 * math.sin(math.atan(0.20))
    mot = WheelMotor(0.05, 2.0, 1.5, 0.01)
    for _ in range(1000):
        mot.roll(-a20, a_b, H)
    assert mot.speed_mps == pytest.approx(-(a20 - a_b) * 1.0, rel=1e-9)
    # what the brake is for: a wheel still rolling when its speed loop gets a zero setpoint
    # settles at tau * a_d on a slope (the loop's finite stiffness) and never stops
    a10 = G_MPS2 * math.sin(math.atan(0.10))
    loop = WheelMotor(0.05, 2.0, 1.5, 0.01)
    loop.speed_mps = -0.2
    for _ in range(3000):
        loop.step(0.0, -a10, H)
    assert loop.speed_mps == pytest.approx(-0.05 * a10, rel=1e-6)


# --------------------------------------------------------------------------- circle
def test_constant_wheel_speeds_give_the_analytic_circle() -> None:
    """v = (vr+vl)/2, omega = (vr-vl)/b: the axle centre runs on a circle of radius v/omega."""
    vl, vr, b = 0.2, 0.3, 0.5
    dd = _dd(_vp(track_width_m=b, motor_accel_limit_mps2=100.0), x=-40.0, y=3.0, yaw=0.3)
    dd.left.speed_mps, dd.right.speed_mps = vl, vr
    v, w = 0.5 * (vl + vr), (vr - vl) / b
    x0, y0, yaw0 = -40.0, 3.0, 0.3
    radius = v / w
    cx, cy = x0 - radius * math.sin(yaw0), y0 + radius * math.cos(yaw0)
    worst = 0.0
    for i in range(1, 20001):
        dd.step(vl, vr)
        if i % 500 == 0:
            t = i * H
            yaw = yaw0 + w * t
            xa, ya = cx + radius * math.sin(yaw), cy - radius * math.cos(yaw)
            worst = max(worst, math.hypot(dd.s.x_m - xa, dd.s.y_m - ya),
                        abs(wrap_angle(dd.s.yaw_rad - yaw)))
            assert math.hypot(dd.s.x_m - cx, dd.s.y_m - cy) == pytest.approx(radius, abs=1e-9)
    assert worst < 1e-9
    print(f"\ncircle R = {radius:.4f} m over 20 s: worst pose error {worst:.1e} (m / rad)")


def test_ackermann_constant_steer_gives_rear_axle_circle() -> None:
    """Bicycle (5.14/5.15): at constant steer the rear axle circles with R = L / tan(delta)."""
    vp = _vp(type="ackermann", steer_time_constant_s=0.0, steer_rate_limit_dps=2000.0)
    car = _car(vp, x=-40.0)
    delta = math.radians(20.0)
    car.s.steer_rad = delta
    car.speed_cg_mps = 1.0
    radius = vp.wheelbase_m / math.tan(delta)
    cx, cy = -40.0, radius
    u = vp.drag_n_per_mps * 1.0  # holds v at 1 m/s exactly
    for _ in range(10000):
        car.step(u, delta)
        assert math.hypot(car.s.x_m - cx, car.s.y_m - cy) == pytest.approx(radius, abs=1e-9)
    beta = math.atan(vp.cg_to_rear_m * math.tan(delta) / vp.wheelbase_m)
    assert car.s.omega_radps == pytest.approx(math.cos(beta) * math.tan(delta) / vp.wheelbase_m)


def test_steering_actuator_rate_and_angle_limits() -> None:
    """The steering angle moves no faster than the rate limit and stops at the angle limit."""
    vp = _vp(type="ackermann", steer_limit_deg=25.0, steer_rate_limit_dps=50.0,
             steer_time_constant_s=0.0)
    car = _car(vp)
    angles = []
    for _ in range(1000):
        car.step(0.0, math.radians(80.0))
        angles.append(car.s.steer_rad)
    rates = np.diff(np.array([0.0] + angles)) / H
    assert np.max(rates) <= math.radians(50.0) + 1e-9
    assert angles[-1] == pytest.approx(math.radians(25.0))
    assert angles[99] == pytest.approx(math.radians(5.0))


@settings(max_examples=25, deadline=None)
@given(h_ms=st.sampled_from([0.5, 1.0, 2.0]), v_set=st.floats(0.05, 1.0))
def test_results_do_not_depend_on_the_substep_beyond_its_size(h_ms: float, v_set: float) -> None:
    """The exact per-substep solutions make the pose nearly independent of the substep size."""
    vp = _vp(motor_accel_limit_mps2=100.0)
    ref = _dd(vp, h=0.0005)
    dd = _dd(vp, h=h_ms * 1e-3)
    for _ in range(round(2.0 / 0.0005)):
        ref.step(v_set, 0.8 * v_set)
    for _ in range(round(2.0 / (h_ms * 1e-3))):
        dd.step(v_set, 0.8 * v_set)
    assert math.hypot(dd.s.x_m - ref.s.x_m, dd.s.y_m - ref.s.y_m) < 2e-4 * v_set


# --------------------------------------------------------------------------- true vs nominal
def test_wheel_radius_mismatch_scales_ground_speed_not_encoders() -> None:
    """+1 % left radius: the left ground speed is 1 % above the rim speed the encoder counts."""
    dd = _dd(_vp(wheel_radius_scale_left=1.01, motor_accel_limit_mps2=100.0))
    for _ in range(3000):
        dd.step(0.5, 0.5)
    assert dd.s.left_mps == pytest.approx(1.01 * 0.5, rel=1e-9)
    assert dd.s.right_mps == pytest.approx(0.5, rel=1e-9)
    assert dd.s.omega_radps < 0.0  # the larger left wheel turns the robot right
    assert dd.s.left_angle_rad == pytest.approx(dd.s.right_angle_rad, rel=1e-9)


def test_slip_noise_statistics() -> None:
    """Slip noise is zero-mean with the configured std (the OU stationary std)."""
    std = 0.01
    dd = _dd(_vp(slip_noise_std=std, slip_corr_time_s=0.01, motor_accel_limit_mps2=100.0))
    dd.left.speed_mps = dd.right.speed_mps = 1.0
    ratios = []
    for _ in range(20000):
        dd.step(1.0, 1.0)
        ratios.append(dd.s.left_mps - 1.0)
    assert abs(np.mean(ratios)) < 0.15 * std
    assert np.std(ratios) == pytest.approx(std, rel=0.1)


# --------------------------------------------------------------------------- dock
def test_dock_geometry_first_contact_docked_and_hard_stop() -> None:
    """Contact at x = -0.010, docked at x >= -0.005 (yaw 0, y 0), never beyond x = +0.020."""
    dock = Dock(DockGeometry(), VehicleParams().contact_offset_m)
    assert dock.press_m(-0.0101, 0.0, 0.0) < 0.0 < dock.press_m(-0.0099, 0.0, 0.0)
    assert not dock.docked(-0.0051, 0.0, 0.0, dock.press_m(-0.0051, 0.0, 0.0))
    assert dock.docked(-0.0049, 0.0, 0.0, dock.press_m(-0.0049, 0.0, 0.0))
    assert dock.docked(0.0, 0.0, 0.0, dock.press_m(0.0, 0.0, 0.0))
    assert dock.press_m(0.0, 0.0, 0.0) == pytest.approx(0.010)
    assert not dock.docked(0.0, 0.011, 0.0, 0.01)  # lateral
    assert not dock.docked(0.0, 0.0, math.radians(2.1), 0.01)  # heading
    # driving hard into the dock never passes the stop
    dd = _dd(_vp(), x=-0.3)
    worst = -1.0
    for _ in range(3000):
        dd.step(1.0, 1.0)
        worst = max(worst, dd.s.x_m)
    assert worst <= 0.020 + 1e-12
    assert worst == pytest.approx(0.020)


def test_slow_push_docks_and_stays_docked_when_stopped() -> None:
    """Pushing at 0.05 m/s compresses the spring to docked; a zero setpoint then holds it."""
    dd = _dd(_vp(), x=-0.2)
    dock = dd.dock
    for _ in range(10000):
        dd.step(0.05, 0.05)
    assert dock.docked(dd.s.x_m, dd.s.y_m, dd.s.yaw_rad, dd.s.press_m)
    for _ in range(5000):
        dd.step(0.0, 0.0)
    assert dock.docked(dd.s.x_m, dd.s.y_m, dd.s.yaw_rad, dd.s.press_m)
    assert dd.left.speed_mps == 0.0


def test_default_scenario_starts_about_four_metres_out_at_an_angle() -> None:
    """The default scenario: diff drive, about 4 m from the dock, heading 30 deg."""
    s = Scenario()
    assert s.vehicle.type == "diffdrive"
    assert 3.5 < math.hypot(s.start.x_m, s.start.y_m) < 4.5
    assert s.start.yaw_deg == 30.0


# --------------------------------------------------------------------------- coarse substeps
def test_accel_limited_start_matches_the_closed_form_at_10_ms_steps() -> None:
    """0 -> 0.6 m/s, a_max 2, tau 0.05: ramp to 0.5 m/s at 0.25 s, then 0.6 - 0.1 e^-(t-t1)/tau."""
    tau, acc, target, h = 0.05, 2.0, 0.6, 0.01
    mot = WheelMotor(tau, acc, 2.0, 0.01)
    t1 = (target - tau * acc) / acc
    worst_v = worst_d = 0.0
    dist = 0.0
    for k in range(1, 101):
        v = mot.step(target, 0.0, h)
        dist += mot.distance_m
        t = k * h
        if t <= t1:
            v_ref, d_ref = acc * t, 0.5 * acc * t * t
        else:
            e = math.exp(-(t - t1) / tau)
            v_ref = target - tau * acc * e
            d_ref = 0.5 * acc * t1 * t1 + target * (t - t1) - tau * acc * tau * (1.0 - e)
        worst_v = max(worst_v, abs(v - v_ref))
        worst_d = max(worst_d, abs(dist - d_ref))
    assert worst_v < 1e-12 and worst_d < 1e-12
    print(f"\naccel-limited start, 10 ms steps: max |v - closed form| {worst_v:.1e} m/s, "
          f"max |distance - closed form| {worst_d:.1e} m")


@settings(max_examples=60, deadline=None)
@given(v0=st.floats(-1.5, 1.5), target=st.sampled_from([0.0, 0.005, 0.3, -0.8, 1.4, 3.0]),
       a_d=st.floats(-3.0, 3.0), acc=st.floats(0.5, 5.0), tau=st.floats(0.01, 0.3))
def test_one_10_ms_motor_step_equals_a_thousand_10_us_steps(
    v0: float, target: float, a_d: float, acc: float, tau: float
) -> None:
    """The piecewise-exact solution does not depend on the step: speed and distance agree."""
    coarse = WheelMotor(tau, acc, 1.5, 0.01)
    fine = WheelMotor(tau, acc, 1.5, 0.01)
    coarse.speed_mps = fine.speed_mps = v0
    coarse.step(target, a_d, 0.01)
    dist = 0.0
    for _ in range(1000):
        fine.step(target, a_d, 1e-5)
        dist += fine.distance_m
    # the speed limit and the stop/hold rules act at step ends: a fine grid resolves them
    # 1000x better, so allow their size for those cases only
    exact = abs(coarse.speed_mps) < 1.5 and fine.speed_mps != 0.0
    tol = 1e-9 if exact else 2e-3
    assert coarse.speed_mps == pytest.approx(fine.speed_mps, abs=tol)
    # a hold (the wheel stops below the deadband) on the fine grid can come anywhere inside the
    # coarse step: then the two distances differ by at most what that one step travels
    dist_tol = 1e-11 if exact else max(abs(v0), abs(coarse.speed_mps), 1.5) * 0.01
    assert coarse.distance_m == pytest.approx(dist, abs=dist_tol)


@pytest.mark.parametrize("vehicle", ["diffdrive", "ackermann"])
def test_pose_with_10_ms_substeps_matches_1_ms_to_micrometres(vehicle: str) -> None:
    """A 20 s manoeuvre (accel-limited starts, turns, stops): 10 ms vs 1 ms substeps."""
    def run(h: float) -> tuple[float, float, float]:
        if vehicle == "diffdrive":
            plant: DiffDrivePlant | AckermannPlant = _dd(_vp(), x=-40.0, h=h)
        else:
            plant = _car(_vp(type="ackermann"), x=-40.0, h=h)
        n = round(20.0 / h)
        for i in range(n):
            t = i * h
            phase = int(t // 5.0)  # 0: go, 1: turn, 2: reverse turn, 3: stop
            if vehicle == "diffdrive":
                left, right = [(0.6, 0.6), (0.3, 0.6), (-0.4, -0.2), (0.0, 0.0)][phase]
                plant.step(left, right)  # type: ignore[call-arg]
            else:
                force, steer, brake = [(30.0, 0.0, 0.0), (30.0, 0.3, 0.0), (20.0, -0.3, 0.0),
                                       (0.0, 0.0, 1.0)][phase]
                plant.step(force, steer, brake)  # type: ignore[call-arg]
        return plant.s.x_m, plant.s.y_m, plant.s.yaw_rad

    fine, coarse = run(0.001), run(0.01)
    err = math.hypot(coarse[0] - fine[0], coarse[1] - fine[1])
    print(f"\n{vehicle}: 20 s manoeuvre, 10 ms vs 1 ms substeps: pose differs by {err:.2e} m, "
          f"{abs(coarse[2] - fine[2]):.2e} rad")
    assert err < 2e-4 and abs(wrap_angle(coarse[2] - fine[2])) < 2e-4


def test_braking_car_stops_after_v0_squared_over_two_decel() -> None:
    """Brake at 1 m/s^2 from 1 m/s with 10 ms steps: stops after exactly 0.5 m and 1 s."""
    car = _car(_vp(type="ackermann"), h=0.01)
    car.speed_cg_mps = 1.0
    x0 = car.s.x_m
    steps = 0
    while car.speed_cg_mps > 0.0:
        car.step(0.0, 0.0, 1.0)
        steps += 1
    assert steps == 100
    assert car.s.x_m - x0 == pytest.approx(0.5, abs=1e-12)


def test_reported_velocities_and_acceleration_are_the_values_at_the_step_end() -> None:
    """What the IMU samples: v, omega, accel at the instant, not means over the 10 ms step."""
    dd = _dd(_vp(), h=0.01)
    tau, acc = dd.vp.motor_time_constant_s, dd.vp.motor_accel_limit_mps2
    for k in range(1, 41):
        dd.step(0.6, 0.6)
        t = 0.01 * k
        t1 = (0.6 - tau * acc) / acc  # end of the accel-limited ramp
        v_ref = acc * t if t <= t1 else 0.6 - tau * acc * math.exp(-(t - t1) / tau)
        a_ref = acc if t < t1 else (0.6 - v_ref) / tau
        assert dd.s.v_mps == pytest.approx(v_ref, abs=1e-12)
        assert dd.s.accel_x_mps2 == pytest.approx(a_ref, abs=1e-9)
    car = _car(_vp(type="ackermann", steer_time_constant_s=0.0, steer_rate_limit_dps=2000.0),
               h=0.01)
    for _ in range(50):
        car.step(30.0, 0.2)
    beta = math.atan(car.l_r * math.tan(0.2) / car.L)
    assert car.s.v_mps == pytest.approx(car.speed_cg_mps * math.cos(beta), rel=1e-12)
    assert car.s.omega_radps == pytest.approx(car.s.v_mps * math.tan(0.2) / car.L, rel=1e-12)
    assert car.s.accel_x_mps2 == pytest.approx((30.0 - car.k * car.speed_cg_mps) / car.m,
                                               rel=1e-9)


def test_slip_is_the_ou_recursion_of_its_normal_draws_across_blocks() -> None:
    """Slip.block() hands out v_k = phi v_(k-1) + q n_k of its source's normals, block after
    block; a zero std draws nothing and stays 0."""
    std, corr, h = 0.02, 0.5, 0.01
    slip = Slip(std, corr, h, RandomStreams(9).get("slip_left"))
    twin = RandomStreams(9).get("slip_left")
    phi = math.exp(-h / corr)
    q = std * math.sqrt(1.0 - phi * phi)
    v = std * twin.normal()
    assert slip.value == v
    for _ in range(3):
        block = slip.block()
        assert len(block) == Slip.SLIP_BLOCK
        for got in block:
            v = v * phi + q * twin.normal()
            assert got == v
        assert slip.value == v
    quiet_source = RandomStreams(9).get("slip_right")
    quiet = Slip(0.0, corr, h, quiet_source)
    assert quiet.block() == [0.0] * Slip.SLIP_BLOCK
    assert quiet.block() == [0.0] * Slip.SLIP_BLOCK
    assert quiet_source.normal() == RandomStreams(9).get("slip_right").normal()  # no draw taken
