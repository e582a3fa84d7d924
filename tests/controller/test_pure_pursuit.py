"""Pure pursuit: geometry (5.19-5.21), limits, reverse, monotonic target search, end of path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.kinematics import rear_axle_step
from controller.path import Path, circle_path, scurve_path
from controller.pure_pursuit import PurePursuit, PurePursuitParams, PursuitStatus
from controller.types import Pose2D

L_M = 2.9
DT_S = 0.01


def _drive(pp: PurePursuit, pose: Pose2D, speed_ref: float,
           t_max_s: float = 120.0) -> tuple[Pose2D, list[PursuitStatus]]:
    """Closed loop with an ideal speed response (v = commanded speed), rear axle integrated."""
    statuses: list[PursuitStatus] = []
    v = 0.0
    for _ in range(round(t_max_s / DT_S)):
        sp, status = pp.step(pose, v, speed_ref)
        statuses.append(status)
        if status.at_end:
            break
        v = sp.longitudinal
        pose = rear_axle_step(pose, v, sp.steer_rad, DT_S, pp.params.wheelbase_m)
    return pose, statuses


def _straight(x0: float = 0.0, x1: float = 40.0) -> Path:
    return Path(np.linspace(x0, x1, 81), np.zeros(81))


def test_tangent_start_on_a_circle_commands_its_curvature() -> None:
    pp = PurePursuit(circle_path(5.0))
    sp, status = pp.step(Pose2D(0.0, 0.0, 0.0), 1.5, 1.5)
    # The target lies on a chord, up to a sagitta (6e-5 m) inside the circle: ~1e-4 relative.
    assert status.curvature_1pm == pytest.approx(0.2, rel=3e-4)
    assert sp.steer_rad == pytest.approx(math.atan(L_M * 0.2), rel=3e-4)
    assert status.lookahead_m == pytest.approx(1.5)
    assert math.hypot(status.target_x_m, status.target_y_m) == pytest.approx(1.5)
    assert not status.saturated and not status.at_end and status.target_index > 0


def test_lookahead_is_k_dd_v_clamped() -> None:
    p = PurePursuitParams(k_dd_s=0.8, lookahead_min_m=1.0, lookahead_max_m=4.0)
    assert p.lookahead(0.0) == 1.0
    assert p.lookahead(2.5) == pytest.approx(2.0)
    assert p.lookahead(-2.5) == pytest.approx(2.0)
    assert p.lookahead(50.0) == 4.0


def test_left_offset_steers_right_and_converges_forward() -> None:
    pp = PurePursuit(_straight(-5.0, 60.0))
    sp, status = pp.step(Pose2D(0.0, 0.5, 0.0), 0.0, 1.5)
    assert status.cross_track_m == pytest.approx(0.5)
    assert sp.steer_rad < 0.0 and status.alpha_rad < 0.0
    _, statuses = _drive(pp, Pose2D(0.0, 0.5, 0.0), 1.5)
    ct = np.array([s.cross_track_m for s in statuses])
    assert statuses[-1].at_end
    assert abs(ct[-1]) < 1e-3
    assert ct.min() > -0.05  # no large overshoot to the right


def test_reverse_driving_tracks_backwards_along_the_path() -> None:
    """Vehicle faces -x and backs along +x; it converges from a lateral offset and stops."""
    path = _straight(0.0, 40.0)
    pp = PurePursuit(path)
    sp, status = pp.step(Pose2D(0.0, 0.5, math.pi), 0.0, -1.0)
    assert status.reverse and sp.longitudinal < 0.0
    # Backing with the rear axle left of the path: the commanded steering must move it
    # toward the path (checked with the model rather than a hand-derived sign).
    pose = rear_axle_step(Pose2D(0.0, 0.5, math.pi), -1.0, sp.steer_rad, 0.5, L_M)
    assert pose.y_m < 0.5
    pose, statuses = _drive(PurePursuit(path), Pose2D(0.0, 0.5, math.pi), -1.0)
    assert statuses[-1].at_end
    assert abs(statuses[-1].cross_track_m) < 1e-3
    assert pose.x_m == pytest.approx(40.0, abs=0.1)
    assert abs(pose.yaw_rad) == pytest.approx(math.pi, abs=1e-2)


@pytest.mark.parametrize("speed", [1.5, -1.5])
def test_closed_loop_on_a_circle_keeps_millimetre_error(speed: float) -> None:
    path = circle_path(5.0, laps=1.0)
    yaw = 0.0 if speed > 0 else math.pi
    _, statuses = _drive(PurePursuit(path), Pose2D(0.0, 0.0, yaw), speed)
    ct = np.abs([s.cross_track_m for s in statuses])
    assert statuses[-1].at_end
    assert ct.max() < 1e-3


def test_steering_limit_sets_the_saturation_flag() -> None:
    params = PurePursuitParams(steer_limit_rad=math.radians(30))
    pp = PurePursuit(_straight(), params)
    sp, status = pp.step(Pose2D(5.0, 0.0, math.pi / 2), 1.0, 1.0)
    assert status.saturated
    assert sp.steer_rad == pytest.approx(-math.radians(30))


def test_far_from_the_path_the_lookahead_grows_to_reach_it() -> None:
    pp = PurePursuit(_straight())
    _, status = pp.step(Pose2D(5.0, 4.0, 0.0), 1.0, 1.0)
    assert status.lookahead_m == pytest.approx(1.25 * 4.0)
    assert status.target_x_m == pytest.approx(5.0 + 3.0) and status.target_y_m == 0.0


def _figure_eight() -> Path:
    """Lemniscate-like figure eight crossing itself at the origin (twice in total)."""
    t = np.linspace(0.0, 2.0 * math.pi, 1200)
    return Path(12.0 * np.sin(t), 6.0 * np.sin(2.0 * t))


def test_self_crossing_path_is_never_jumped_back_on() -> None:
    path = _figure_eight()
    # At the crossing the path passes through the origin at s = 0, s = L/2 and s = L.
    yaw0 = path.start_yaw_rad
    _, statuses = _drive(PurePursuit(path), Pose2D(0.0, 0.0, yaw0), 1.5)
    assert statuses[-1].at_end
    progress = np.array([s.progress_m for s in statuses])
    targets = np.array([s.target_index for s in statuses])
    assert np.all(np.diff(progress) >= -1e-9)
    assert np.all(np.diff(targets) >= 0)
    assert progress[-1] > 0.99 * path.length_m
    assert max(abs(s.cross_track_m) for s in statuses) < 0.1
    # A fresh controller at the mid-course crossing would match the start: the memory is
    # what keeps the running one on the second pass.
    half = path.length_m / 2
    x, y = path.point_at(half)
    assert path.project(x, y).s_m < 1.0
    crossing = [s for s in statuses if abs(s.progress_m - half) < 0.05]
    assert crossing and all(abs(s.progress_m - half) < 0.05 for s in crossing)


def test_end_of_path_latches_at_end_and_stops() -> None:
    path = _straight(0.0, 20.0)
    pp = PurePursuit(path)
    pose, statuses = _drive(pp, Pose2D(0.0, 0.2, 0.0), 2.0)
    assert statuses[-1].at_end and pp.at_end
    assert statuses[-1].remaining_m <= pp.params.goal_tolerance_m
    assert math.hypot(pose.x_m - 20.0, pose.y_m) < 0.1
    speeds = [s.speed_limited for s in statuses[-50:]]
    assert all(speeds)  # the end approach slowed it down
    sp, status = pp.step(pose, 0.0, 2.0)
    assert status.at_end and sp.longitudinal == 0.0
    pp.reset()
    assert not pp.at_end


def test_speed_is_regulated_down_on_high_curvature() -> None:
    params = PurePursuitParams(lat_accel_max_mps2=1.0)
    pp = PurePursuit(circle_path(2.0, laps=1.0), params)
    sp, status = pp.step(Pose2D(0.0, 0.0, 0.0), 3.0, 3.0)
    assert status.speed_limited
    assert sp.longitudinal == pytest.approx(math.sqrt(1.0 / 0.5), rel=1e-3)
    straight = PurePursuit(_straight(), params)
    sp, status = straight.step(Pose2D(0.0, 0.0, 0.0), 3.0, 3.0)
    assert sp.longitudinal == 3.0 and not status.speed_limited


@pytest.mark.parametrize("v_ref", [0.5, 0.9, 1.2, 2.0, 3.0])
def test_regulated_speed_is_the_curvature_limit_over_the_lookahead_window(v_ref: float) -> None:
    """Below the path's sharpest-vertex limit and above it: the command is the formula over
    the lookahead window (max |curvature| there, end-of-path stop, floor)."""
    path = scurve_path()
    params = PurePursuitParams(lat_accel_max_mps2=0.25)
    pp = PurePursuit(path, params)
    for s in np.linspace(0.5, 60.0, 40):
        x, y = path.point_at(float(s))
        sp, status = pp.step(Pose2D(x, y, path.heading_at(float(s))), v_ref, v_ref)
        s_m, look = status.progress_m, status.lookahead_m
        k = path.max_abs_curvature(s_m, s_m + look)
        v_curv = math.sqrt(params.lat_accel_max_mps2 / k) if k > 0.0 else math.inf
        v_end = math.sqrt(2.0 * params.decel_mps2
                          * max(status.remaining_m - 0.5 * params.goal_tolerance_m, 0.0))
        expected = min(v_ref, max(min(v_curv, v_end), params.speed_min_mps))
        assert sp.longitudinal == (0.0 if status.at_end else expected)


def test_target_stays_ahead_of_the_projection_after_a_jump_forward() -> None:
    path = scurve_path()
    pp = PurePursuit(path)
    for s in (5.0, 20.0):  # e.g. a relocalisation moves the vehicle 15 m ahead
        x, y = path.point_at(s)
        _, status = pp.step(Pose2D(x, y, path.heading_at(s)), 1.5, 1.5)
        tx_s = path.project(status.target_x_m, status.target_y_m,
                            start_index=path.segment_at(s)[0]).s_m
        assert tx_s > status.progress_m + 1.0
        assert status.progress_m == pytest.approx(s, abs=1e-6)


def test_projection_searches_the_whole_window_when_the_pose_jumps_off_the_path() -> None:
    """Tracking, the projection searches a few segments ahead; a pose far from them (a
    relocalisation next to a later part of a hairpin) gets the search window's projection."""
    out = np.linspace(0.0, 10.0, 201)
    path = Path(np.concatenate((out, [10.0], out[::-1])),
                np.concatenate((np.zeros(201), [1.0], np.full(201, 2.0))))
    pp = PurePursuit(path)
    for x in np.linspace(3.0, 3.9, 10):  # tracking along the first leg
        _, status = pp.step(Pose2D(float(x), 0.0, 0.0), 1.0, 1.0)
        assert status.progress_m == pytest.approx(float(x), abs=1e-9)
    _, status = pp.step(Pose2D(4.0, 1.9, math.pi), 1.0, 1.0)
    assert status.progress_m == pytest.approx(10.0 + 2.0 + 6.0, abs=1e-6)  # the return leg
    assert status.cross_track_m == pytest.approx(0.1, abs=1e-9)  # heading -x: left is -y


@settings(max_examples=40, deadline=None)
@given(
    moves=st.lists(
        st.tuples(st.floats(0.0, 66.0), st.floats(-2.0, 2.0), st.floats(-math.pi, math.pi),
                  st.floats(-3.0, 3.0)),
        min_size=1, max_size=25),
)
def test_outputs_stay_bounded_and_targets_never_go_back(
        moves: list[tuple[float, float, float, float]]) -> None:
    path = scurve_path(spacing_x_m=0.5)
    params = PurePursuitParams()
    pp = PurePursuit(path, params)
    last_target = -1
    for s, offset, yaw, v in sorted(moves):  # progress increasing, random offsets/headings
        x, y = path.point_at(s)
        h = path.heading_at(s)
        pose = Pose2D(x - offset * math.sin(h), y + offset * math.cos(h), yaw)
        sp, status = pp.step(pose, v, 1.5)
        assert math.isfinite(sp.steer_rad) and abs(sp.steer_rad) <= params.steer_limit_rad
        assert 0.0 <= sp.longitudinal <= 1.5
        assert status.lookahead_m >= params.lookahead_min_m
        assert status.target_index >= last_target
        last_target = status.target_index


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"wheelbase_m": 0.0}, "wheelbase_m"),
        ({"lookahead_min_m": 3.0, "lookahead_max_m": 2.0}, "lookahead_max_m"),
        ({"steer_limit_rad": 2.0}, "steer_limit_rad"),
        ({"k_dd_s": -1.0}, "k_dd_s"),
        ({"search_window_m": 0.0}, "search_window_m"),
    ],
)
def test_invalid_params_raise_naming_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        PurePursuitParams(**kwargs)


def test_non_finite_pose_raises() -> None:
    with pytest.raises(ValueError, match="pose_rear.x_m"):
        PurePursuit(_straight()).step(Pose2D(math.nan, 0.0, 0.0), 1.0, 1.0)


def test_step_values_is_step_without_the_setpoint_record() -> None:
    """step_values returns step()'s speed, steering and status, tick for tick (fwd and rev)."""
    for speed_ref in (1.5, -1.0):
        a, b = PurePursuit(scurve_path()), PurePursuit(scurve_path())
        pose = Pose2D(0.5, 0.8, 0.3)
        for _ in range(200):
            sp, st_a = a.step(pose, abs(speed_ref), speed_ref)
            v, steer, st_b = b.step_values(pose, abs(speed_ref), speed_ref)
            assert (sp.longitudinal, sp.steer_rad, sp.is_speed, st_a) == (v, steer, True, st_b)
            pose = rear_axle_step(pose, v, steer, DT_S, L_M)
