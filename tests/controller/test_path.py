"""Polyline path: arc length, projection, curvature, CSV format and the standard courses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.path import Path, circle_path, path_from_csv_text, scurve_path

SQUARE = Path([0.0, 2.0, 2.0, 0.0], [0.0, 0.0, 2.0, 2.0])


def test_arc_length_points_and_headings() -> None:
    assert SQUARE.length_m == 6.0
    assert list(SQUARE.s_m) == [0.0, 2.0, 4.0, 6.0]
    assert SQUARE.point_at(3.0) == (2.0, 1.0)
    assert SQUARE.point_at(-1.0) == (0.0, 0.0) and SQUARE.point_at(99.0) == (0.0, 2.0)
    assert SQUARE.heading_at(1.0) == 0.0
    assert SQUARE.heading_at(3.0) == pytest.approx(math.pi / 2)
    assert SQUARE.segment_at(4.0) == (2, 0.0)
    assert SQUARE.start_yaw_rad == 0.0 and not SQUARE.has_initial_yaw


def test_duplicates_are_dropped_and_degenerate_paths_refused() -> None:
    p = Path([0.0, 0.0, 1.0, 1.0, 2.0], [0.0, 0.0, 0.0, 0.0, 0.0])
    assert p.n_vertices == 3 and np.all(p.seg_len_m > 0)
    with pytest.raises(ValueError, match="distinct vertices"):
        Path([1.0, 1.0], [2.0, 2.0])
    with pytest.raises(ValueError, match="differ"):
        Path([0.0, 1.0], [0.0])
    with pytest.raises(ValueError, match="vertex 1"):
        Path([0.0, math.nan], [0.0, 1.0])


def test_projection_signs_and_ends() -> None:
    left = SQUARE.project(1.0, 0.5)  # inside the square = left of the CCW path
    assert (left.index, left.t, left.s_m) == (0, 0.5, 1.0)
    assert left.cross_track_m == pytest.approx(0.5)
    right = SQUARE.project(1.0, -0.3)
    assert right.cross_track_m == pytest.approx(-0.3)
    past = SQUARE.project(-1.0, 2.2)  # beyond the end (last segment heads -x)
    assert past.index == 2 and past.t == 1.0
    assert past.along_m == pytest.approx(1.0)
    assert past.cross_track_m == pytest.approx(-0.2)
    before = SQUARE.project(-0.5, 0.1)
    assert before.along_m == pytest.approx(-0.5) and before.cross_track_m == pytest.approx(0.1)


def _brute_distance(path: Path, x: float, y: float) -> float:
    """Exact distance to the polyline, segment by segment (independent reference)."""
    best = math.inf
    for i in range(path.n_segments):
        ax, ay = path.vertex(i)
        bx, by = path.vertex(i + 1)
        dx, dy = bx - ax, by - ay
        t = max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)))
        best = min(best, math.hypot(x - ax - t * dx, y - ay - t * dy))
    return best


@settings(max_examples=60, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10)), min_size=2, max_size=12),
    q=st.tuples(st.floats(-15, 15), st.floats(-15, 15)),
)
def test_projection_is_the_closest_point(pts: list[tuple[float, float]],
                                         q: tuple[float, float]) -> None:
    xs, ys = zip(*pts, strict=True)
    try:
        path = Path(xs, ys)
    except ValueError:
        return  # fewer than 2 distinct vertices: refused, covered above
    proj = path.project(*q)
    assert proj.distance_m == pytest.approx(_brute_distance(path, *q), abs=1e-9)
    assert math.hypot(proj.x_m - q[0], proj.y_m - q[1]) == pytest.approx(proj.distance_m)
    assert path.point_at(proj.s_m) == pytest.approx((proj.x_m, proj.y_m), abs=1e-9)
    assert 0.0 <= proj.s_m <= path.length_m + 1e-12
    if proj.along_m == 0.0:
        assert abs(proj.cross_track_m) == pytest.approx(proj.distance_m)


def test_overlapping_laps_prefer_the_earliest_unless_told_to_search_forward() -> None:
    circle = circle_path(5.0, laps=2.0)
    first = circle.project(0.0, 0.01)
    assert first.s_m == pytest.approx(0.0, abs=1e-3)
    lap = circle.length_m / 2
    i_second = circle.segment_at(lap - 1.0)[0]
    second = circle.project(0.0, 0.01, start_index=i_second)
    assert second.s_m == pytest.approx(lap, abs=1e-3)
    # Exactly on a shared vertex (start of both laps and the end): the earliest wins.
    assert circle.project(0.0, 0.0).s_m == 0.0
    window = circle.project(0.0, 5.0, start_index=0, end_index=10)  # far point, short window
    assert window.index <= 10


def test_curvature_of_circles_and_of_the_scurve() -> None:
    ccw = circle_path(5.0, laps=1.0)
    assert np.allclose(ccw.curvature_1pm, 0.2, rtol=1e-6)
    cw = Path(ccw.x_m, -ccw.y_m)
    assert np.allclose(cw.curvature_1pm, -0.2, rtol=1e-6)
    s = scurve_path()
    # y = 3 sin(x/4): curvature y'' / (1 + y'^2)^1.5 = -3/16 at the crest x = 2 pi.
    i_crest = int(np.argmin(np.abs(s.x_m - 2 * math.pi)))
    assert s.curvature_at(float(s.s_m[i_crest])) == pytest.approx(-3 / 16, rel=2e-3)
    assert s.max_abs_curvature(0.0, s.length_m) == pytest.approx(3 / 16, rel=2e-3)
    assert SQUARE.max_abs_curvature(0.0, 1.0) > 0.0  # corner vertex inside the window
    straight = Path([0.0, 1.0, 2.0], [0.0, 0.0, 0.0])
    assert straight.curvature_at(1.3) == 0.0


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 200), st.integers(0, 2**32 - 1), st.floats(-1.0, 1.1), st.floats(0.0, 1.2))
def test_max_abs_curvature_is_the_maximum_over_the_bracketing_vertices(
    n: int, seed: int, f0: float, f1: float
) -> None:
    rng = np.random.default_rng(seed)
    p = Path(np.cumsum(rng.uniform(0.01, 0.2, n)), rng.normal(0.0, 0.1, n))
    s0, s1 = f0 * p.length_m, (f0 + f1) * p.length_m
    i0 = p.segment_at(s0)[0]
    i1 = p.segment_at(max(s0, s1))[0] + 1
    assert p.max_abs_curvature(s0, s1) == float(np.max(np.abs(p.curvature_1pm[i0 : i1 + 1])))


def test_standard_courses() -> None:
    c = circle_path(5.0)
    assert c.length_m == pytest.approx(2 * 2 * math.pi * 5.0, rel=1e-4)
    assert c.vertex(0) == (0.0, 0.0) and c.start_yaw_rad == 0.0
    assert np.allclose(np.hypot(c.x_m, c.y_m - 5.0), 5.0)
    s = scurve_path()
    assert s.vertex(0) == (0.0, 0.0)
    assert s.vertex(s.n_vertices - 1)[0] == pytest.approx(60.0)
    assert np.allclose(s.y_m, 3.0 * np.sin(s.x_m / 4.0))
    assert s.start_yaw_rad == pytest.approx(math.atan(0.75))
    with pytest.raises(ValueError, match="radius_m"):
        circle_path(0.0)
    with pytest.raises(ValueError, match="laps"):
        circle_path(1.0, laps=-1.0)


def test_csv_format_header_comments_and_initial_yaw() -> None:
    text = "# a course\nx_m,y_m\n\n0,0\n1.0, 0.5\n# initial_yaw_rad: 0.25\n2,1,extra\n"
    p = path_from_csv_text(text, source="c.csv")
    assert p.n_vertices == 3 and p.vertex(1) == (1.0, 0.5)
    assert p.has_initial_yaw and p.start_yaw_rad == 0.25
    assert path_from_csv_text("0,0\n3,4\n").start_yaw_rad == pytest.approx(math.atan2(4, 3))
    assert path_from_csv_text("# initial_yaw_rad = -1.5\n0,0\n1,0\n").start_yaw_rad == -1.5


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("0,0\n1,x\n", r"c\.csv:2: '1,x': expected 'x_m,y_m'"),
        ("x,y\n0,0\nfoo,bar\n", r"c\.csv:3"),
        ("0,0\n5\n", r"c\.csv:2"),
        ("# initial_yaw_rad: north\n0,0\n1,0\n", r"c\.csv:1: initial_yaw_rad='north'"),
        ("0,0\n1,inf\n", r"c\.csv:2: .*finite"),
        ("x,y\n0,0\n", r"c\.csv: 1 distinct vertices"),
    ],
)
def test_csv_errors_name_the_line_and_value(text: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        path_from_csv_text(text, source="c.csv")


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-8.0, 8.0), y=st.floats(-2.0, 12.0), i0=st.integers(0, 1200),
       n=st.integers(0, 15))
def test_plain_float_projection_equals_the_vectorised_one(x: float, y: float, i0: int,
                                                          n: int) -> None:
    """A few segments are projected on plain floats: the same (segment, t) as numpy's, ties
    (the overlapping laps of the circle) included."""
    circle = circle_path(5.0, laps=2.0, spacing_m=0.05)
    i0 = min(i0, circle.n_segments - 1)
    i1 = min(i0 + n, circle.n_segments - 1)
    i_scalar, t_scalar = circle._nearest_scalar(x, y, i0, i1)
    sl = slice(i0, i1 + 1)  # the vectorised arithmetic of Path._nearest, written out
    px, py = x - circle.x_m[sl], y - circle.y_m[sl]
    t = np.clip((px * circle.dx_m[sl] + py * circle.dy_m[sl]) / circle.seg_len_m[sl] ** 2, 0, 1)
    d2 = (px - t * circle.dx_m[sl]) ** 2 + (py - t * circle.dy_m[sl]) ** 2
    k = int(np.flatnonzero(d2 <= d2.min() * (1.0 + 1e-9) + 1e-24)[0])
    assert (i_scalar, t_scalar) == (i0 + k, pytest.approx(float(t[k]), abs=1e-12))
    assert circle.project(x, y, i0, i1).index == i_scalar


def test_project_range_is_project_on_checked_inputs() -> None:
    """project_range (the pursuit's checked window) gives project()'s answer on valid inputs."""
    circle = circle_path(5.0, laps=2.0, spacing_m=0.05)
    for x, y, i0, i1 in ((0.3, 0.1, 0, 2), (4.9, 5.2, 300, 340), (-1.0, 3.0, 10, 900),
                         (0.0, 0.0, circle.n_segments - 1, circle.n_segments - 1)):
        assert circle.project_range(x, y, i0, i1) == circle.project(x, y, i0, i1)


def test_segment_at_clamps_to_the_path_and_keeps_the_last_segment_at_the_end() -> None:
    p = Path([0.0, 1.0, 3.0], [0.0, 0.0, 0.0])
    assert p.segment_at(-1.0) == (0, 0.0)
    assert p.segment_at(0.0) == (0, 0.0)
    assert p.segment_at(1.0) == (1, 0.0)
    assert p.segment_at(2.0) == (1, 0.5)
    assert p.segment_at(3.0) == (1, 1.0)
    assert p.segment_at(7.0) == (1, 1.0)
    assert p.heading_at(3.0) == 0.0
