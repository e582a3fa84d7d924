"""Polyline paths with arc length, projection and curvature, plus the standard test courses.

A `Path` is an ordered polyline of vertices (x_m, y_m) [m]; consecutive (near-)duplicates
(closer than MIN_SEGMENT_M) are dropped, so every segment has a positive length. s_m[i] is the
arc length [m] at vertex i; segment i runs from vertex i to vertex i + 1. Signed offsets follow
the path direction:

        left of the path  (+ cross-track)
    o-------->o-------->o          path direction ->
        right of the path (- cross-track)

Curvature [1/m] is estimated at each vertex from the circle through it and its neighbours
(Menger curvature, + = turning left) and interpolated linearly in s in between.

CSV course format (parsed by `path_from_csv_text`; reading the file is the caller's I/O):
- one vertex per line, ``x_m,y_m`` in metres, comma separated (extra columns are ignored);
- an optional first non-comment line that is a header (any non-numeric row, e.g. ``x_m,y_m``);
- blank lines and lines starting with ``#`` are ignored, except a directive comment
  ``# initial_yaw_rad: <float>`` that sets the vehicle's start heading [rad] (default: the
  heading of the first segment, i.e. zero heading error at the start).

Generators: `circle_path(radius_m, laps)` (CCW, starts at the origin heading +x, centre at
(0, R)) and `scurve_path()` (y = 3 sin(x/4), x in [0, 60] m).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from typing import NamedTuple

import numpy as np

from controller.angles import wrap_angle

_INITIAL_YAW_KEY = "initial_yaw_rad"
MIN_SEGMENT_M = 1e-9
"""Vertices closer than this [m] to the previous kept vertex are dropped (no zero segments)."""
_TIE_REL = 1e-9
"""Relative tolerance on squared distances under which two projections count as a tie."""
_SCALAR_SEGMENTS = 16
"""Projections onto at most this many segments run on plain floats (numpy calls cost more)."""


class Projection(NamedTuple):
    """Closest point of a path to a query point.

    index: segment index; t: position on the segment [0, 1]; s_m: arc length of the point [m];
    x_m, y_m: the point [m]; distance_m: unsigned distance [m]; cross_track_m: signed offset of
    the query point, + left of the path [m] (beyond an end: the offset from the extended end
    segment); along_m: how far the query lies beyond the path ends along the end segment's
    direction, + past the end, - before the start, else 0 [m].
    """

    index: int
    t: float
    s_m: float
    x_m: float
    y_m: float
    distance_m: float
    cross_track_m: float
    along_m: float = 0.0


ProjectionValues = tuple[int, float, float, float, float, float, float, float]
"""A Projection's fields as a plain tuple, in its order (Path.project_values)."""


class Path:
    """Ordered 2-D polyline [m] with cumulative arc length, projection and curvature."""

    def __init__(self, xs_m: object, ys_m: object, initial_yaw_rad: float | None = None,
                 name: str = "path") -> None:
        """Build from vertex coordinates [m]; initial_yaw_rad [rad] overrides the start heading."""
        x = np.asarray(xs_m, dtype=float).ravel()
        y = np.asarray(ys_m, dtype=float).ravel()
        if x.shape != y.shape:
            raise ValueError(f"xs_m/ys_m: lengths {x.size} and {y.size} differ; expected equal")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            bad = int(np.flatnonzero(~(np.isfinite(x) & np.isfinite(y)))[0])
            raise ValueError(f"vertex {bad}=({x[bad]!r}, {y[bad]!r}): expected finite x_m, y_m")
        if x.size:
            keep = _kept_vertices(x, y)
            x, y = x[keep], y[keep]  # a copy: the caller's arrays stay theirs
        if x.size < 2:
            raise ValueError(
                f"{name}: {x.size} distinct vertices; expected at least 2 to make a path"
            )
        if initial_yaw_rad is not None and not math.isfinite(initial_yaw_rad):
            raise ValueError(f"initial_yaw_rad={initial_yaw_rad!r}: expected a finite number")
        self.name = name
        self.x_m = x
        self.y_m = y
        self.dx_m = np.diff(x)
        self.dy_m = np.diff(y)
        self.seg_len_m = np.hypot(self.dx_m, self.dy_m)
        self.s_m = np.concatenate(([0.0], np.cumsum(self.seg_len_m)))
        self.seg_yaw_rad = np.arctan2(self.dy_m, self.dx_m)
        self.curvature_1pm = _vertex_curvature(x, y)
        self._initial_yaw = initial_yaw_rad
        self._x_list = x.tolist()
        self._y_list = y.tolist()
        # Plain-float copies for the per-tick scalar helpers (no numpy call overhead).
        self._s_list = self.s_m.tolist()
        self._seg_len_list = self.seg_len_m.tolist()
        self._dx_list = self.dx_m.tolist()
        self._dy_list = self.dy_m.tolist()
        self._k_list = self.curvature_1pm.tolist()
        self._yaw_list = self.seg_yaw_rad.tolist()
        self._seg2_m2 = self.seg_len_m**2
        self._seg2_list = self._seg2_m2.tolist()
        self._n_segments = int(x.size - 1)
        self._segments = list(zip(self._x_list, self._y_list, self._dx_list, self._dy_list,
                                  self._seg2_list, strict=False))
        """Per segment (x0_m, y0_m, dx_m, dy_m, squared length [m^2]): what a projection reads."""
        self._length_m = self._s_list[-1]
        self._abs_k_max = _range_max_table(np.abs(self.curvature_1pm))

    # ----------------------------------------------------------------------- basics
    @property
    def n_vertices(self) -> int:
        """Number of vertices."""
        return int(self.x_m.size)

    @property
    def n_segments(self) -> int:
        """Number of segments (n_vertices - 1)."""
        return self._n_segments

    @property
    def length_m(self) -> float:
        """Total arc length [m]."""
        return self._length_m

    @property
    def start_yaw_rad(self) -> float:
        """Start heading [rad]: the file's initial_yaw_rad, else the first segment's heading."""
        if self._initial_yaw is not None:
            return wrap_angle(self._initial_yaw)
        return float(self.seg_yaw_rad[0])

    @property
    def has_initial_yaw(self) -> bool:
        """True if the start heading was given explicitly (not taken from the first segment)."""
        return self._initial_yaw is not None

    def vertex(self, i: int) -> tuple[float, float]:
        """Vertex i as (x_m, y_m) [m]."""
        return (self._x_list[i], self._y_list[i])

    def vertex_s(self, i: int) -> float:
        """Arc length [m] at vertex i."""
        return self._s_list[i]

    def segment(self, i: int) -> tuple[float, float, float, float]:
        """Segment i as (x0_m, y0_m, dx_m, dy_m): its start vertex and its vector [m]."""
        return self._segments[i][:4]

    def segment_at(self, s_m: float) -> tuple[int, float]:
        """(segment index, t in [0, 1]) of arc length s_m [m], clamped to the path."""
        s_list = self._s_list
        s = 0.0 if s_m < 0.0 else (self._length_m if s_m > self._length_m else s_m)
        i = bisect_right(s_list, s) - 1  # >= 0: s_list[0] = 0 <= s
        if i >= self._n_segments:  # s == length (or NaN): the last segment
            i = self._n_segments - 1
        return i, (s - s_list[i]) / self._seg_len_list[i]

    def point_at(self, s_m: float) -> tuple[float, float]:
        """Point (x_m, y_m) [m] at arc length s_m [m], clamped to [0, length]."""
        i, t = self.segment_at(s_m)
        return (self._x_list[i] + t * self._dx_list[i], self._y_list[i] + t * self._dy_list[i])

    def heading_at(self, s_m: float) -> float:
        """Heading [rad] of the segment containing arc length s_m [m]."""
        return self._yaw_list[self.segment_at(s_m)[0]]

    def curvature_at(self, s_m: float) -> float:
        """Curvature estimate [1/m, + left] at arc length s_m [m], linear between vertices."""
        i, t = self.segment_at(s_m)
        k = self._k_list
        return (1.0 - t) * k[i] + t * k[i + 1]

    def max_abs_curvature(self, s0_m: float, s1_m: float) -> float:
        """Largest |curvature| [1/m] over the vertices bracketing arc lengths [s0_m, s1_m]."""
        i0 = self.segment_at(s0_m)[0]
        i1 = self.segment_at(max(s0_m, s1_m))[0] + 1
        level = (i1 - i0 + 1).bit_length() - 1  # two blocks of 2**level vertices cover i0..i1
        maxima = self._abs_k_max[level]
        return float(max(maxima[i0], maxima[i1 + 1 - (1 << level)]))

    # ----------------------------------------------------------------------- projection
    def project(self, x_m: float, y_m: float, start_index: int = 0,
                end_index: int | None = None) -> Projection:
        """Closest point to (x_m, y_m) [m] on segments start_index..end_index (inclusive).

        Ties go to the lowest segment index, so on a path that overlaps itself the earliest
        matching part wins; pass start_index to search forward from a known progress point.
        """
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            raise ValueError(f"(x_m, y_m)=({x_m!r}, {y_m!r}): expected finite numbers")
        last = self._n_segments - 1
        i0 = min(max(int(start_index), 0), last)
        i1 = last if end_index is None else min(max(int(end_index), i0), last)
        return self.project_range(x_m, y_m, i0, i1)

    def project_range(self, x_m: float, y_m: float, i0: int, i1: int) -> Projection:
        """project() on segments i0..i1 for a caller that has checked its inputs: finite
        (x_m, y_m) [m] and 0 <= i0 <= i1 < n_segments (e.g. a pure pursuit's search window)."""
        return Projection._make(self.project_values(x_m, y_m, i0, i1))

    def project_values(self, x_m: float, y_m: float, i0: int, i1: int) -> ProjectionValues:
        """project_range()'s fields as a plain tuple, in Projection's order, without building
        the record (a per-tick caller that reads a few fields: the pure pursuit)."""
        last = self._n_segments - 1
        if i1 - i0 < _SCALAR_SEGMENTS:
            i, tk = self._nearest_scalar(x_m, y_m, i0, i1)
        else:
            i, tk = self._nearest(x_m, y_m, i0, i1)
        x0, y0, dx, dy, _ = self._segments[i]
        cx = x0 + tk * dx
        cy = y0 + tk * dy
        seg_len = self._seg_len_list[i]
        ux = dx / seg_len
        uy = dy / seg_len
        rx, ry = x_m - cx, y_m - cy
        cross = ux * ry - uy * rx
        dist = math.hypot(rx, ry)
        along = 0.0
        if i == last and tk >= 1.0:
            along = max(0.0, ux * rx + uy * ry)
        elif i == 0 and tk <= 0.0:
            along = min(0.0, ux * rx + uy * ry)
        if along != 0.0:
            signed = cross  # beyond an end: lateral offset from the extended end segment
        else:
            if cross == 0.0 and dist > 0.0:  # at a vertex, in line with this segment: the side
                cross = self._neighbour_cross(i, tk, rx, ry)  # is the neighbour segment's
            signed = math.copysign(dist, cross) if cross != 0.0 else 0.0
        return (i, tk, self._s_list[i] + tk * seg_len, cx, cy, dist, signed, along)

    def _neighbour_cross(self, i: int, tk: float, rx: float, ry: float) -> float:
        """Cross product of the unit direction of the segment next to vertex (i, tk) with the
        offset (rx, ry) [m]: the side of the path for a point in line with segment i."""
        j = i + 1 if tk >= 1.0 else i - 1
        if not 0 <= j < self._n_segments:
            return 0.0
        seg_len = self._seg_len_list[j]
        return (self._dx_list[j] * ry - self._dy_list[j] * rx) / seg_len

    def _nearest(self, x_m: float, y_m: float, i0: int, i1: int) -> tuple[int, float]:
        """(segment, t) of the closest point on segments i0..i1, vectorised (project_values
        takes _nearest_scalar for a few segments: the same arithmetic, so the same result).

        Lowest index among the (near-)minima: rounding on overlapping laps must not make a
        later lap win over an earlier one.
        """
        sl = slice(i0, i1 + 1)
        px = x_m - self.x_m[sl]
        py = y_m - self.y_m[sl]
        dx = self.dx_m[sl]
        dy = self.dy_m[sl]
        t = (px * dx + py * dy) / self._seg2_m2[sl]
        np.maximum(t, 0.0, out=t)
        np.minimum(t, 1.0, out=t)
        px -= t * dx  # now the offset from the closest point of each segment
        py -= t * dy
        d2 = px * px + py * py
        k = int(d2.argmin())
        if k:
            k = int((d2 <= float(d2[k]) * (1.0 + _TIE_REL) + 1e-24).argmax())
        return i0 + k, float(t[k])

    def _nearest_scalar(self, x_m: float, y_m: float, i0: int, i1: int) -> tuple[int, float]:
        """_nearest on plain floats, segment by segment."""
        d2s: list[float] = []
        ts: list[float] = []
        for x0, y0, dx, dy, seg2 in self._segments[i0 : i1 + 1]:
            px, py = x_m - x0, y_m - y0
            t = (px * dx + py * dy) / seg2
            if t < 0.0:
                t = 0.0
            elif t > 1.0:
                t = 1.0
            px -= t * dx
            py -= t * dy
            d2s.append(px * px + py * py)
            ts.append(t)
        bound = min(d2s) * (1.0 + _TIE_REL) + 1e-24
        k = 0
        while d2s[k] > bound:  # the lowest index among the (near-)minima
            k += 1
        return i0 + k, ts[k]

    def closest_point(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Closest point (x_m, y_m) [m] of the whole path to the query point."""
        p = self.project(x_m, y_m)
        return (p.x_m, p.y_m)


def _kept_vertices(x: np.ndarray, y: np.ndarray) -> np.ndarray | list[int]:
    """Indices of the vertices kept: each at least MIN_SEGMENT_M [m] from the last kept one
    (all of them, found at once, when every segment is clearly longer than that)."""
    if np.all(np.hypot(np.diff(x), np.diff(y)) >= 2.0 * MIN_SEGMENT_M):
        return np.arange(x.size)
    keep = [0]
    for i in range(1, x.size):
        j = keep[-1]
        if math.hypot(x[i] - x[j], y[i] - y[j]) >= MIN_SEGMENT_M:
            keep.append(i)
    return keep


def _range_max_table(values: np.ndarray) -> list[np.ndarray]:
    """Sparse table of range maxima: level k holds max(values[i : i + 2**k]) at index i, so
    the maximum over any index range is that of two overlapping blocks of one level."""
    levels = [values]
    width = 1
    while 2 * width <= values.size:
        prev = levels[-1]
        levels.append(np.maximum(prev[:-width], prev[width:]))
        width *= 2
    return levels


def _vertex_curvature(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Signed Menger curvature [1/m] at every vertex; end vertices copy their neighbour."""
    n = x.size
    k = np.zeros(n)
    if n >= 3:
        ax, ay = x[1:-1] - x[:-2], y[1:-1] - y[:-2]
        bx, by = x[2:] - x[1:-1], y[2:] - y[1:-1]
        cx, cy = x[2:] - x[:-2], y[2:] - y[:-2]
        cross = ax * by - ay * bx
        denom = np.hypot(ax, ay) * np.hypot(bx, by) * np.hypot(cx, cy)
        with np.errstate(divide="ignore", invalid="ignore"):
            inner = np.where(denom > 0.0, 2.0 * cross / denom, 0.0)
        k[1:-1] = inner
        k[0] = k[1]
        k[-1] = k[-2]
    return k


# --------------------------------------------------------------------------- courses
def circle_path(radius_m: float, laps: float = 2.0, spacing_m: float = 0.05) -> Path:
    """CCW circle of radius_m [m] from the origin heading +x (centre (0, R)), `laps` turns,
    vertices every ~spacing_m [m] along the arc (exactly on the circle); start yaw = tangent."""
    for name, value in (("radius_m", radius_m), ("laps", laps), ("spacing_m", spacing_m)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name}={value!r}: expected a finite number > 0")
    per_lap = max(8, math.ceil(2.0 * math.pi * radius_m / spacing_m))
    n = max(2, math.ceil(per_lap * laps - 1e-9))  # same vertices on every lap
    theta = np.linspace(0.0, 2.0 * math.pi * laps, n + 1)
    return Path(radius_m * np.sin(theta), radius_m * (1.0 - np.cos(theta)),
                initial_yaw_rad=0.0, name=f"circle:{radius_m:g}")


def scurve_path(spacing_x_m: float = 0.05) -> Path:
    """S-curve course y = 3 sin(x/4) [m], x in [0, 60] m, vertices every spacing_x_m [m];
    start yaw = the analytic tangent atan(3/4)."""
    if not (math.isfinite(spacing_x_m) and 0.0 < spacing_x_m <= 60.0):
        raise ValueError(f"spacing_x_m={spacing_x_m!r}: expected a number in (0, 60]")
    n = math.ceil(60.0 / spacing_x_m)
    x = np.linspace(0.0, 60.0, n + 1)
    return Path(x, 3.0 * np.sin(x / 4.0), initial_yaw_rad=math.atan(0.75), name="scurve")


def path_from_csv_text(text: str, source: str = "<csv>") -> Path:
    """Parse the CSV course format of the module docstring; errors name source and line."""
    xs: list[float] = []
    ys: list[float] = []
    initial_yaw: float | None = None
    header_allowed = True
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line.lstrip("#").strip()
            key, sep, value = body.partition(":")
            if not sep:
                key, sep, value = body.partition("=")
            if sep and key.strip().lower() == _INITIAL_YAW_KEY:
                try:
                    initial_yaw = float(value)
                except ValueError:
                    raise ValueError(
                        f"{source}:{lineno}: {_INITIAL_YAW_KEY}={value.strip()!r}: "
                        "expected a number [rad]"
                    ) from None
                if not math.isfinite(initial_yaw):
                    raise ValueError(
                        f"{source}:{lineno}: {_INITIAL_YAW_KEY}={value.strip()!r}: "
                        "expected a finite number [rad]"
                    )
            continue
        cells = [c.strip() for c in line.split(",")]
        try:
            if len(cells) < 2:
                raise ValueError
            x, y = float(cells[0]), float(cells[1])
        except ValueError:
            if header_allowed and not _looks_numeric(cells[0]):
                header_allowed = False
                continue
            raise ValueError(
                f"{source}:{lineno}: {line!r}: expected 'x_m,y_m' (two numbers, comma separated)"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"{source}:{lineno}: {line!r}: expected finite x_m, y_m")
        header_allowed = False
        xs.append(x)
        ys.append(y)
    return Path(xs, ys, initial_yaw_rad=initial_yaw, name=source)


def _looks_numeric(cell: str) -> bool:
    """True if the cell parses as a float (a malformed data row, not a header)."""
    try:
        float(cell)
    except ValueError:
        return False
    return True
