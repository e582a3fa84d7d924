"""Ackermann docking approach: plans (forward, corridor, reverse), keep-out, and closed loop.

The closed-loop plant is the exact rear-axle bicycle (controller.kinematics.rear_axle_step) with
a first-order steering lag (0.02 s) and a 90 deg/s steering rate limit, steering limit 30 deg,
wheelbase 0.6 m, and a first-order speed response (0.1 s, 1.5 m/s^2 limit), at 100 Hz.
"""

from __future__ import annotations

import math
import random
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import pytest

from controller.ackermann_approach import (
    AckermannApproach,
    ApproachParams,
    ApproachStatus,
    in_corridor,
    keepout_x_limit,
    plan_docking_path,
    plan_forward_leg,
)
from controller.kinematics import rear_axle_step
from controller.types import Pose2D

DT_S = 0.01
L_M = 0.6
STEER_LIMIT_RAD = math.radians(30.0)
STEER_TAU_S = 0.02
STEER_RATE_RADPS = math.radians(90.0)
SPEED_TAU_S = 0.1
ACCEL_MPS2 = 1.5
V_SIGN_MPS = 0.005
"""|v| below this has no driving direction (for counting direction changes)."""


@dataclass
class Car:
    """Rear-axle bicycle with steering lag/rate limit and a first-order speed response."""

    pose: Pose2D
    v_mps: float = 0.0
    steer_rad: float = 0.0
    direction_changes: int = 0
    _sign: int = 0
    _k_steer: float = field(default=1.0 - math.exp(-DT_S / STEER_TAU_S))
    _k_speed: float = field(default=1.0 - math.exp(-DT_S / SPEED_TAU_S))

    def step(self, speed_cmd_mps: float, steer_cmd_rad: float) -> None:
        """Advance one tick of DT_S under the commands."""
        target = min(max(steer_cmd_rad, -STEER_LIMIT_RAD), STEER_LIMIT_RAD)
        steer = self.steer_rad + (target - self.steer_rad) * self._k_steer
        steer = min(max(steer, self.steer_rad - STEER_RATE_RADPS * DT_S),
                    self.steer_rad + STEER_RATE_RADPS * DT_S)
        dv = (speed_cmd_mps - self.v_mps) * self._k_speed
        v = self.v_mps + min(max(dv, -ACCEL_MPS2 * DT_S), ACCEL_MPS2 * DT_S)
        self.pose = rear_axle_step(self.pose, 0.5 * (self.v_mps + v),
                                   0.5 * (self.steer_rad + steer), DT_S, L_M)
        self.v_mps, self.steer_rad = v, steer
        sign = 1 if v > V_SIGN_MPS else (-1 if v < -V_SIGN_MPS else 0)
        if sign:
            if self._sign and sign != self._sign:
                self.direction_changes += 1
            self._sign = sign


@dataclass
class Run:
    """Outcome of one closed-loop run (true final pose, times, counts)."""

    start: Pose2D
    final: Pose2D
    reached_end: bool
    sim_time_s: float
    direction_changes: int
    approach_changes: int
    kind: str
    min_speed_before_end_mps: float


def drive(approach: AckermannApproach, car: Car, t_max_s: float = 90.0,
          hold_at_staging: bool = False) -> tuple[Run, list[ApproachStatus]]:
    """Close the loop until the end of the plan is reached and the car has stopped."""
    statuses: list[ApproachStatus] = []
    start = car.pose
    t = 0.0
    min_speed = math.inf
    reached = False
    while t < t_max_s:
        sp, st = approach.step(car.pose, car.v_mps, hold_at_staging=hold_at_staging)
        statuses.append(st)
        if st.at_end or st.at_staging:
            reached = True
            if abs(car.v_mps) < 1e-3:
                break
        elif st.segment_index == st.n_segments - 1 and sp.longitudinal != 0.0:
            min_speed = min(min_speed, abs(sp.longitudinal))
        car.step(sp.longitudinal, sp.steer_rad)
        t += DT_S
    plan = approach.plan
    kind = plan.status.kind if plan is not None else "none"
    return Run(start, car.pose, reached, t, car.direction_changes, approach.direction_changes,
               kind, min_speed), statuses


def random_starts(n: int, seed: int) -> list[Pose2D]:
    """Distance 1-6 m, bearing within +-60 deg of the dock axis (x < 0 side), any heading."""
    rng = random.Random(seed)
    starts = []
    for _ in range(n):
        d = rng.uniform(1.0, 6.0)
        bearing = math.radians(rng.uniform(-60.0, 60.0))
        starts.append(Pose2D(-d * math.cos(bearing), d * math.sin(bearing),
                             rng.uniform(-math.pi, math.pi)))
    return starts


def _max_abs_curvature(plan_path) -> float:
    return float(np.max(np.abs(plan_path.curvature_1pm)))


# --------------------------------------------------------------------------- parameters
def test_default_radius_staging_and_limits() -> None:
    p = ApproachParams()
    assert p.min_radius_m == pytest.approx(0.6 / math.tan(math.radians(30.0)))  # 1.039 m
    assert p.radius_m == pytest.approx(1.3 * p.min_radius_m)
    assert p.staging_pose == Pose2D(-1.8, 0.0, 0.0)
    assert keepout_x_limit(Pose2D(-3.0, 1.0, 0.0), p) == p.clearance_x_m
    assert keepout_x_limit(Pose2D(-0.4, 1.0, 0.0), p) == -0.4


@pytest.mark.parametrize(
    ("kwargs", "field_name"),
    [
        ({"wheelbase_m": 0.0}, "wheelbase_m"),
        ({"steer_limit_rad": 2.0}, "steer_limit_rad"),
        ({"radius_safety": 0.9}, "radius_safety"),
        ({"staging_x_m": -0.2}, "staging_x_m"),
        ({"press_m": -0.01}, "press_m"),
        ({"cruise_speed_mps": math.nan}, "cruise_speed_mps"),
        ({"creep_speed_mps": 2.0}, "creep_speed_mps"),
        ({"lookahead_max_m": 0.1}, "lookahead_max_m"),
        ({"clearance_x_m": math.inf}, "clearance_x_m"),
    ],
)
def test_invalid_params_name_the_field(kwargs: dict, field_name: str) -> None:
    with pytest.raises(ValueError, match=field_name):
        ApproachParams(**kwargs)


def test_non_finite_inputs_raise() -> None:
    with pytest.raises(ValueError, match="start_pose_dock.y_m"):
        plan_docking_path(Pose2D(-3.0, math.nan, 0.0))
    approach = AckermannApproach()
    with pytest.raises(ValueError, match="speed_mps"):
        approach.step(Pose2D(-3.0, 0.0, 0.0), math.inf)
    with pytest.raises(ValueError, match="pose_rear_dock.yaw_rad"):
        approach.step(Pose2D(-3.0, 0.0, math.nan), 0.0)


# --------------------------------------------------------------------------- planning
def test_forward_plan_goes_through_staging_and_presses_past_the_goal() -> None:
    p = ApproachParams()
    start = Pose2D(-3.5, 1.0, math.radians(15.0))  # examples/default_ackermann.toml
    plan = plan_docking_path(start, p)
    st = plan.status
    assert st.ok and st.kind == "forward" and st.direction_changes == 0
    assert len(plan.segments) == 1 and not plan.segments[0].reverse
    path = plan.path
    assert path is not None
    assert path.vertex(0) == pytest.approx((start.x_m, start.y_m))
    assert path.start_yaw_rad == pytest.approx(start.yaw_rad)
    assert path.vertex(path.n_vertices - 1) == pytest.approx((p.press_m, 0.0), abs=1e-12)
    staging_s = plan.segments[0].staging_s_m
    assert staging_s is not None
    assert path.point_at(staging_s) == pytest.approx((-1.8, 0.0), abs=1e-9)
    assert st.final_straight_m == pytest.approx(1.8 + p.press_m)
    # after staging: exactly the dock axis
    i0 = path.segment_at(staging_s + 1e-6)[0]
    assert np.all(path.y_m[i0 + 1:] == 0.0) and np.all(np.diff(path.x_m[i0:]) > 0.0)
    assert _max_abs_curvature(path) <= (1.0 + 1e-9) / p.radius_m
    assert st.length_m == pytest.approx(path.length_m, rel=1e-3)  # chords vs arcs


def test_plans_over_the_start_set_respect_keepout_curvature_and_cusps() -> None:
    p = ApproachParams()
    kinds: Counter[str] = Counter()
    for start in random_starts(300, seed=11):
        plan = plan_docking_path(start, p)
        st = plan.status
        assert st.ok, (start, st.reason)
        kinds[st.kind] += 1
        assert plan.direction_changes == st.direction_changes <= 1
        limit = keepout_x_limit(start, p)
        assert st.keepout_x_m == limit
        for seg in plan.segments:
            path = seg.path
            assert _max_abs_curvature(path) <= (1.0 + 1e-9) / p.radius_m
            before = path.s_m <= (seg.staging_s_m if seg.staging_s_m is not None else -1.0)
            if seg.reverse:
                before[:] = True
            assert np.all(path.x_m[before] <= limit + 1e-9)
        if st.kind == "reverse":
            rev, fwd = plan.segments
            assert rev.reverse and not fwd.reverse
            assert rev.path.vertex(0) == pytest.approx((start.x_m, start.y_m))
            assert fwd.path.vertex(0) == pytest.approx((rev.end_pose.x_m, rev.end_pose.y_m))
            assert 0.0 < st.reverse_length_m <= p.max_reverse_m
        if st.kind in ("forward", "reverse"):
            assert st.final_straight_m == pytest.approx(1.8 + p.press_m)
    print(f"\nplan kinds over 300 random starts: {dict(kinds)}")
    assert kinds["forward"] > 200 and kinds["reverse"] > 0


def test_close_start_facing_the_dock_reverses_first() -> None:
    plan = plan_docking_path(Pose2D(-0.5, 0.866, 0.0))
    assert plan.status.kind == "reverse" and plan.status.direction_changes == 1
    assert [s.reverse for s in plan.segments] == [True, False]
    assert plan.segments[0].label.startswith("reverse:")


def test_on_the_axis_is_a_corridor_plan_and_a_retry_goes_back_through_staging() -> None:
    p = ApproachParams()
    on_axis = Pose2D(-1.4, 0.04, math.radians(-2.0))  # e.g. after a dock-sensor correction
    assert in_corridor(on_axis, p)
    plan = plan_docking_path(on_axis, p)
    assert plan.status.kind == "corridor" and len(plan.segments) == 1
    assert plan.path is not None and np.all(plan.path.y_m == 0.0)
    assert plan.path.project(on_axis.x_m, on_axis.y_m).along_m == 0.0  # the car is on it
    # Too close for pure pursuit alone to close 4 cm: not a corridor case.
    assert not in_corridor(Pose2D(-0.3, 0.04, 0.0), p)
    # A retry from the dock (lateral error 3 cm): back out, then forward through staging.
    retry = plan_docking_path(Pose2D(0.0, 0.03, 0.01), p, via_staging=True)
    assert retry.status.kind == "reverse" and retry.status.staging_x_m == -1.8
    # Without via_staging the same pose is "continue": nothing left to drive.
    assert plan_docking_path(Pose2D(0.0, 0.0, 0.0), p).status.kind == "corridor"


def test_moved_staging_when_the_nominal_one_is_behind() -> None:
    p = ApproachParams()
    start = Pose2D(-2.3, 0.2, 0.0)  # staging at -1.8 is too close ahead for an S: a loop
    leg, st = plan_forward_leg(start, p)
    assert leg is not None and st.kind == "closer_staging"
    assert -1.8 < st.staging_x_m <= p.clearance_x_m
    assert st.final_straight_m >= p.final_straight_min_m


def test_no_plan_gives_a_reason_and_a_zero_command() -> None:
    p = ApproachParams(max_reverse_m=0.25)
    start = Pose2D(-0.5, 0.866, -0.5)  # facing the dock, 1 m out: needs a long reverse
    plan = plan_docking_path(start, p)
    assert not plan.status.ok and plan.status.kind == "failed"
    assert "keep-out" in plan.status.reason and plan.path is None
    approach = AckermannApproach(p)
    sp, st = approach.step(start, 0.0)
    assert sp.longitudinal == 0.0 and not st.plan_ok and st.pursuit is None


# --------------------------------------------------------------------------- closed loop
def test_closed_loop_200_random_starts_dock_within_tolerance() -> None:
    runs = []
    for start in random_starts(200, seed=1):
        run, _ = drive(AckermannApproach(), Car(start))
        runs.append(run)
    lat = np.array([abs(r.final.y_m) for r in runs])
    head = np.array([abs(math.degrees(r.final.yaw_rad)) for r in runs])
    ok = (lat <= 0.02) & (head <= 1.0)
    kinds = Counter(r.kind for r in runs)
    worst = runs[int(np.argmax(lat))]
    print(f"\n200 runs {dict(kinds)}: lateral p95 {1e3 * np.percentile(lat, 95):.4f} mm, worst "
          f"{1e3 * lat.max():.4f} mm (start {worst.start}); heading p95 "
          f"{np.percentile(head, 95):.4f} deg, worst {head.max():.4f} deg; sim time max "
          f"{max(r.sim_time_s for r in runs):.1f} s; direction changes max "
          f"{max(r.direction_changes for r in runs)}; within 0.02 m / 1 deg: {ok.mean():.3f}")
    assert ok.mean() >= 0.995
    assert np.percentile(lat, 95) <= 0.02 and np.percentile(head, 95) <= 1.0
    assert all(r.reached_end for r in runs)
    assert all(r.sim_time_s <= 90.0 for r in runs)
    assert all(r.direction_changes <= 2 for r in runs)
    assert all(r.direction_changes == r.approach_changes for r in runs)
    assert all(r.min_speed_before_end_mps >= ApproachParams().creep_speed_mps - 1e-12
               for r in runs)  # never below the deadband floor before the end
    assert all(r.final.x_m >= 0.0 for r in runs)  # pressed past the goal, into the plate


def test_reverse_start_changes_direction_once_and_docks() -> None:
    run, statuses = drive(AckermannApproach(), Car(Pose2D(-0.5, 0.866, 0.0)))
    assert run.kind == "reverse" and run.reached_end
    assert run.direction_changes == 1 == run.approach_changes
    assert any(s.waiting_at_cusp for s in statuses) and statuses[0].reverse
    assert abs(run.final.y_m) <= 0.002 and abs(math.degrees(run.final.yaw_rad)) <= 0.2


def test_hold_at_staging_stops_there_and_release_continues() -> None:
    approach = AckermannApproach()
    car = Car(Pose2D(-4.0, -1.5, math.radians(40.0)))
    run, statuses = drive(approach, car, hold_at_staging=True)
    assert statuses[-1].at_staging and not statuses[-1].at_end
    assert abs(car.pose.x_m - (-1.8)) <= 0.03 and abs(car.pose.y_m) <= 0.01
    assert abs(car.v_mps) < 1e-3
    run, statuses = drive(approach, car)
    assert run.reached_end and statuses[-1].past_staging
    assert abs(car.pose.y_m) <= 0.002 and run.direction_changes == 0


def test_replan_after_an_estimate_correction_on_the_final_straight_avoids_a_reverse() -> None:
    approach = AckermannApproach()
    car = Car(Pose2D(-4.5, 1.2, 0.0))
    statuses: list[ApproachStatus] = []
    while car.pose.x_m < -1.6:
        sp, st = approach.step(car.pose, car.v_mps)
        statuses.append(st)
        car.step(sp.longitudinal, sp.steer_rad)
    # The dock sensor reveals the car is 4 cm further left and 1.5 deg off than believed.
    car.pose = Pose2D(car.pose.x_m, car.pose.y_m + 0.04, car.pose.yaw_rad + math.radians(1.5))
    status = approach.replan(car.pose)
    assert status.kind == "corridor" and status.direction_changes == 0
    run, after = drive(approach, car)
    assert run.reached_end and approach.direction_changes == 0
    assert max(abs(s.pursuit.cross_track_m) for s in after if s.pursuit) <= 0.045
    assert not any(s.steer_saturated for s in after)
    assert abs(car.pose.y_m) <= 0.003 and abs(math.degrees(car.pose.yaw_rad)) <= 0.5
    assert after[-1].replans == 2


def test_retry_from_a_missed_dock_backs_out_and_docks_with_two_changes() -> None:
    approach = AckermannApproach()
    car = Car(Pose2D(-3.0, 0.5, 0.0))
    run, _ = drive(approach, car)
    assert run.reached_end
    car.pose = Pose2D(car.pose.x_m, car.pose.y_m + 0.03, car.pose.yaw_rad)  # "missed" by 3 cm
    status = approach.replan(car.pose, via_staging=True)
    assert status.kind == "reverse"
    run, _ = drive(approach, car)
    assert run.reached_end
    assert approach.direction_changes == 2 == car.direction_changes  # fwd -> rev -> fwd
    assert abs(car.pose.y_m) <= 0.002 and abs(math.degrees(car.pose.yaw_rad)) <= 0.2


def test_lookahead_is_small_near_the_dock_and_speed_profile_slows_to_creep() -> None:
    p = ApproachParams()
    run, statuses = drive(AckermannApproach(p), Car(Pose2D(-3.0, 0.5, 0.0)))
    assert run.reached_end
    tracking = [s for s in statuses if s.pursuit is not None and not s.at_end]
    near = [s for s in tracking if s.remaining_m <= p.near_dock_m - 0.02]
    far = [s for s in tracking if s.remaining_m > p.near_dock_m + 0.02]
    assert near and far
    assert all(s.lookahead_m == p.lookahead_near_m for s in near)
    assert all(p.lookahead_min_m <= s.lookahead_m <= p.lookahead_max_m for s in far)
    assert max(s.speed_ref_mps for s in far) == pytest.approx(p.cruise_speed_mps)
    last = [s.speed_ref_mps for s in tracking if s.remaining_m <= p.creep_distance_m - 0.02]
    assert last and all(v == pytest.approx(p.creep_speed_mps) for v in last)


def test_replan_into_reverse_while_driving_forward_waits_for_a_stop() -> None:
    approach = AckermannApproach()
    car = Car(Pose2D(-3.0, 0.0, 0.0))
    while car.pose.x_m < -1.0:
        sp, _ = approach.step(car.pose, car.v_mps)
        car.step(sp.longitudinal, sp.steer_rad)
    assert car.v_mps > 0.5
    status = approach.replan(Pose2D(car.pose.x_m, car.pose.y_m + 0.3, car.pose.yaw_rad),
                             via_staging=True)
    assert status.kind == "reverse"
    sp, st = approach.step(car.pose, car.v_mps)
    assert sp.longitudinal == 0.0 and st.waiting_at_cusp
    while st.waiting_at_cusp:
        car.step(sp.longitudinal, sp.steer_rad)
        sp, st = approach.step(car.pose, car.v_mps)
    assert abs(car.v_mps) <= ApproachParams().stop_speed_mps and sp.longitudinal < 0.0
    assert approach.direction_changes == 1
