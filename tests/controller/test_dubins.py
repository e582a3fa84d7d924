"""Dubins paths: exact endpoints, sampling, analytic lengths, curvature bound, shortest word."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from controller.angles import angle_diff
from controller.dubins import WORDS, DubinsPath, dubins_paths, dubins_shortest
from controller.path import Path
from controller.types import Pose2D

coord = st.floats(-8.0, 8.0, allow_nan=False)
yaw = st.floats(-math.pi, math.pi, allow_nan=False)
poses = st.builds(Pose2D, coord, coord, yaw)
radii = st.floats(0.2, 3.0, allow_nan=False)


def _pose_error(a: Pose2D, b: Pose2D) -> float:
    """Largest of |dx|, |dy| [m] and |dyaw| [rad]."""
    return max(abs(a.x_m - b.x_m), abs(a.y_m - b.y_m), abs(angle_diff(a.yaw_rad, b.yaw_rad)))


def _mod2pi(a: float) -> float:
    return a % (2.0 * math.pi)


def _word(start: Pose2D, goal: Pose2D, r: float, word: str) -> DubinsPath | None:
    """The feasible path of one word, or None."""
    return next((p for p in dubins_paths(start, goal, r) if p.word == word), None)


def _csc_length_geometric(start: Pose2D, goal: Pose2D, r: float, word: str) -> float | None:
    """Independent CSC length from the tangent lines between the two turning circles."""
    s1, s2 = (1.0 if word[0] == "L" else -1.0), (1.0 if word[2] == "L" else -1.0)
    c1 = (start.x_m - s1 * r * math.sin(start.yaw_rad),
          start.y_m + s1 * r * math.cos(start.yaw_rad))
    c2 = (goal.x_m - s2 * r * math.sin(goal.yaw_rad), goal.y_m + s2 * r * math.cos(goal.yaw_rad))
    dx, dy = c2[0] - c1[0], c2[1] - c1[1]
    dist = math.hypot(dx, dy)
    theta = math.atan2(dy, dx)
    if s1 == s2:  # outer tangent: parallel to the centre line
        straight, psi = dist, theta
    else:  # inner tangent crossing the centre line
        if dist < 2.0 * r * (1.0 - 1e-9):
            return None
        straight = math.sqrt(max(dist * dist - 4.0 * r * r, 0.0))
        psi = theta + s1 * math.atan2(2.0 * r, straight)
    arc1 = _mod2pi(s1 * (psi - start.yaw_rad))
    arc2 = _mod2pi(s2 * (goal.yaw_rad - psi))
    return r * (arc1 + arc2) + straight


def _inner_tangent_gap(start: Pose2D, goal: Pose2D, r: float, word: str) -> float:
    """|distance between the turning-circle centres - 2 r| [m] (0 for tangent circles)."""
    s1, s2 = (1.0 if word[0] == "L" else -1.0), (1.0 if word[2] == "L" else -1.0)
    c1 = (start.x_m - s1 * r * math.sin(start.yaw_rad),
          start.y_m + s1 * r * math.cos(start.yaw_rad))
    c2 = (goal.x_m - s2 * r * math.sin(goal.yaw_rad), goal.y_m + s2 * r * math.cos(goal.yaw_rad))
    return abs(math.hypot(c2[0] - c1[0], c2[1] - c1[1]) - 2.0 * r)


@settings(max_examples=150, deadline=None)
@given(poses, poses, radii)
def test_every_feasible_word_ends_exactly_on_the_goal(start: Pose2D, goal: Pose2D,
                                                      r: float) -> None:
    paths = dubins_paths(start, goal, r)
    assert {"LSL", "RSR"} & {p.word for p in paths}  # one of the two always exists
    for p in paths:
        assert _pose_error(p.segment_starts()[3], goal) <= 1e-9
        assert all(length >= 0.0 for length in p.lengths_m)
        xs, ys = p.sample_xy(0.2)
        assert (xs[0], ys[0]) == (start.x_m, start.y_m)
        assert math.hypot(xs[-1] - goal.x_m, ys[-1] - goal.y_m) <= 1e-9
        chords = np.hypot(np.diff(xs), np.diff(ys))
        assert np.all(chords <= 0.2 + 1e-9)
        assert float(np.sum(chords)) <= p.length_m + 1e-9  # chords never exceed the arcs


def test_ccc_words_stay_exact_for_a_goal_next_to_the_start() -> None:
    # d = 1e-7 R: c = 1 - d^2 / 8 rounds to 1, where acos(c) would lose half the digits and
    # the RLR/LRL loops missed the goal by 1.4e-9 m; the asin form of the middle arc does not.
    goal = Pose2D(0.0, 1.192092896e-07, 0.0)
    paths = dubins_paths(Pose2D(0.0, 0.0, 0.0), goal, 1.25)
    assert {"RLR", "LRL"} <= {p.word for p in paths}
    for p in paths:
        assert _pose_error(p.segment_starts()[3], goal) <= 1e-14


@settings(max_examples=150, deadline=None)
@given(poses, poses, radii)
def test_csc_lengths_match_the_tangent_line_construction(start: Pose2D, goal: Pose2D,
                                                         r: float) -> None:
    for word in ("LSL", "RSR", "LSR", "RSL"):
        path = _word(start, goal, r, word)
        expected = _csc_length_geometric(start, goal, r, word)
        if expected is None:
            assert path is None or path.lengths_m[1] <= 1e-5 * r  # None, or tangent circles
        else:
            if path is None:
                # inner circles tangent within rounding (start ~ goal): the algebraic p^2 may
                # round below zero where the tangent-line construction still finds a point
                # (that construction counts centre gaps up to 2e-9 R as tangent)
                assert _inner_tangent_gap(start, goal, r, word) <= 1e-8 * r
                continue
            # An arc of ~2 pi is the arc of ~0 up to rounding (start ~ goal): compare mod 2 pi R.
            diff = abs(path.length_m - expected) % (2.0 * math.pi * r)
            assert min(diff, 2.0 * math.pi * r - diff) <= 1e-7 * (1.0 + expected)


@pytest.mark.parametrize(
    ("goal", "r", "length", "first"),
    [
        (Pose2D(2.5, 0.0, 0.0), 1.0, 2.5, "LR"),  # straight ahead (any word with empty arcs)
        (Pose2D(1.2, 1.2, 0.5 * math.pi), 1.2, 0.5 * math.pi * 1.2, "L"),  # quarter turn left
        (Pose2D(0.8, -0.8, -0.5 * math.pi), 0.8, 0.5 * math.pi * 0.8, "R"),  # quarter right
        (Pose2D(0.0, 2.0, math.pi), 1.0, math.pi, "L"),  # U-turn on one circle
        (Pose2D(3.0, 2.0, math.pi), 1.0, 3.0 + math.pi, "LR"),  # straight then half circle
    ],
)
def test_simple_cases_have_the_analytic_length(goal: Pose2D, r: float, length: float,
                                               first: str) -> None:
    best = dubins_shortest(Pose2D(0.0, 0.0, 0.0), goal, r)
    assert best.length_m == pytest.approx(length, abs=1e-9)
    # Degenerate words tie (a quarter turn is LSL and LSR with empty S and last arcs); the
    # first arc that is driven must turn the expected way.
    driven = [c for c, seg in zip(best.word, best.lengths_m, strict=True) if seg > 1e-9]
    assert driven[0] in first + "S"


def test_a_ccc_word_wins_for_a_close_reversed_goal() -> None:
    # Goal 0.5 R ahead facing back: every CSC needs a long detour, RLR/LRL do it in ~7.26 R.
    paths = dubins_paths(Pose2D(0.0, 0.0, 0.0), Pose2D(0.5, 0.0, math.pi), 1.0)
    assert paths[0].word in ("RLR", "LRL")
    assert paths[0].length_m < min(p.length_m for p in paths if p.word[1] == "S")
    assert paths[0].lengths_m[1] > math.pi  # the middle arc of an optimal CCC exceeds pi R


@settings(max_examples=100, deadline=None)
@given(poses, poses, radii)
def test_the_chosen_word_is_the_shortest_feasible_one(start: Pose2D, goal: Pose2D,
                                                      r: float) -> None:
    best = dubins_shortest(start, goal, r)
    paths = dubins_paths(start, goal, r)
    assert len({p.word for p in paths}) == len(paths) and {p.word for p in paths} <= set(WORDS)
    assert best.length_m == min(p.length_m for p in paths)
    assert [p.length_m for p in paths] == sorted(p.length_m for p in paths)
    assert best.length_m >= math.hypot(goal.x_m - start.x_m, goal.y_m - start.y_m) - 1e-9


@settings(max_examples=100, deadline=None)
@given(poses, poses, radii)
# a full loop with 3e-9 m slivers at both ends (found by hypothesis): the Menger curvature
# over a 3e-9 m chord next to a 5 cm one carries ~3e-7 of rounding, hence the 1e-6 below
@example(Pose2D(0.0, 3.0, 0.0), Pose2D(0.0, 3.0, -5.960464477539063e-08), 0.2)
def test_sampled_curvature_never_exceeds_one_over_r(start: Pose2D, goal: Pose2D,
                                                    r: float) -> None:
    best = dubins_shortest(start, goal, r)
    if best.length_m < 1e-9:  # start == goal has no polyline
        goal = Pose2D(goal.x_m + 1.0, goal.y_m, goal.yaw_rad)
        best = dubins_shortest(start, goal, r)
    xs, ys = best.sample_xy(0.05)
    path = Path(xs, ys, initial_yaw_rad=start.yaw_rad)
    assert float(np.max(np.abs(path.curvature_1pm))) <= (1.0 + 1e-6) / r
    assert all(abs(k) in (0.0, pytest.approx(1.0 / r)) for k in best.segment_curvatures())


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: dubins_shortest(Pose2D(0, 0, 0), Pose2D(1, 0, 0), 0.0), "radius_m=0.0"),
        (lambda: dubins_shortest(Pose2D(0, 0, 0), Pose2D(1, 0, 0), math.inf), "radius_m=inf"),
        (lambda: dubins_shortest(Pose2D(math.nan, 0, 0), Pose2D(1, 0, 0), 1.0), "start.x_m"),
        (lambda: dubins_shortest(Pose2D(0, 0, 0), Pose2D(1, 0, math.inf), 1.0), "goal.yaw_rad"),
        (lambda: dubins_shortest(Pose2D(0, 0, 0), Pose2D(1, 0, 0), 1.0).sample_xy(0.0),
         "spacing_m=0.0"),
    ],
)
def test_bad_input_names_the_field(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()
