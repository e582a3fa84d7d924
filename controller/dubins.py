"""Dubins shortest paths (forward only, bounded curvature) between two planar poses.

A Dubins path joins a start pose to a goal pose with at most three segments, each a left arc
(L, curvature +1/R), a right arc (R, curvature -1/R) or a straight (S), at a minimum turning
radius R. The shortest path is one of the six words LSL, RSR, LSR, RSL, RLR, LRL (Dubins 1957).
Each word is solved in closed form in the normalised frame (Shkel & Lumelsky 2001):

    d = |goal - start| / R,   phi = atan2(dy, dx),   a = start_yaw - phi,   b = goal_yaw - phi

and its segment lengths (t, p, q) are in units of R (angles for arcs); words with no real
solution are infeasible. Poses along a path are evaluated with the exact arc step of
controller.kinematics, so the end of a path lands on the goal to rounding error (~1e-15 m).

        L arc (CCW, +)         S           R arc (CW, -)
    start o--.             .-------.             .--o goal
              '-._______.-'         '-._______.-'

Lengths in m, angles in rad (wrapped to [-pi, pi)), curvature in 1/m (+ = left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.angles import wrap_angle
from controller.kinematics import arc_step
from controller.path import MIN_SEGMENT_M, Path
from controller.types import Pose2D

TWO_PI = 2.0 * math.pi
WORDS: tuple[str, ...] = ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL")
"""The six Dubins words, in the order they are tried (ties keep this order)."""

_SIGN = {"L": 1.0, "S": 0.0, "R": -1.0}
_EPS = 1e-12
"""Rounding slack on the feasibility tests (p^2 >= 0, |cos| <= 1): tangent cases count."""


def _mod2pi(a: float) -> float:
    """Angle [rad] mapped to [0, 2 pi)."""
    r = math.fmod(a, TWO_PI)
    if r < 0.0:
        r += TWO_PI
    if r >= TWO_PI:  # fmod of a tiny negative number + 2 pi can round up to 2 pi
        r = 0.0
    return r


def _check_pose(name: str, pose: Pose2D) -> None:
    """Raise ValueError naming the first non-finite field of a pose."""
    for field in ("x_m", "y_m", "yaw_rad"):
        value = getattr(pose, field)
        if not math.isfinite(value):
            raise ValueError(f"{name}.{field}={value!r}: expected a finite number")


def _check_radius(radius_m: float) -> None:
    """Raise ValueError unless radius_m is finite and > 0."""
    if not (math.isfinite(radius_m) and radius_m > 0.0):
        raise ValueError(f"radius_m={radius_m!r}: expected a finite number > 0")


@dataclass(frozen=True, slots=True)
class DubinsPath:
    """One Dubins word from `start` at turning radius radius_m [m].

    word: three letters of L/S/R; lengths_m: the three segment lengths [m] (>= 0).
    """

    start: Pose2D
    word: str
    radius_m: float
    lengths_m: tuple[float, float, float]

    @property
    def length_m(self) -> float:
        """Total length [m]."""
        return self.lengths_m[0] + self.lengths_m[1] + self.lengths_m[2]

    def segment_curvatures(self) -> tuple[float, float, float]:
        """Curvature of each segment [1/m, + left]."""
        k = 1.0 / self.radius_m
        return (_SIGN[self.word[0]] * k, _SIGN[self.word[1]] * k, _SIGN[self.word[2]] * k)

    def segment_starts(self) -> tuple[Pose2D, Pose2D, Pose2D, Pose2D]:
        """Poses at the start of each segment and at the end of the path."""
        poses = [self.start]
        for length, kappa in zip(self.lengths_m, self.segment_curvatures(), strict=True):
            poses.append(arc_step(poses[-1], length, kappa * length, 1.0))
        return (poses[0], poses[1], poses[2], poses[3])

    def end_pose(self) -> Pose2D:
        """Pose at the end of the path (the goal, to rounding error)."""
        return self.segment_starts()[3]

    def pose_at(self, s_m: float) -> Pose2D:
        """Pose at arc length s_m [m] from the start, clamped to [0, length_m]."""
        if not math.isfinite(s_m):
            raise ValueError(f"s_m={s_m!r}: expected a finite number")
        s = min(max(s_m, 0.0), self.length_m)
        starts = self.segment_starts()
        kappas = self.segment_curvatures()
        for i in range(3):
            length = self.lengths_m[i]
            if s <= length or i == 2:
                ds = min(s, length)
                return arc_step(starts[i], ds, kappas[i] * ds, 1.0)
            s -= length
        raise AssertionError("unreachable")  # pragma: no cover

    def curvature_at(self, s_m: float) -> float:
        """Curvature [1/m, + left] at arc length s_m [m] (a junction takes the next segment's)."""
        kappas = self.segment_curvatures()
        s = s_m
        for i in range(2):
            if s < self.lengths_m[i]:
                return kappas[i]
            s -= self.lengths_m[i]
        return kappas[2]

    def sample_xy(self, spacing_m: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
        """Points (x_m, y_m) [m] exactly on the path, at most spacing_m [m] apart along it,
        including the start, every segment junction and the end."""
        if not (math.isfinite(spacing_m) and spacing_m > 0.0):
            raise ValueError(f"spacing_m={spacing_m!r}: expected a finite number > 0")
        xs = [self.start.x_m]
        ys = [self.start.y_m]
        starts = self.segment_starts()
        for i, kappa in enumerate(self.segment_curvatures()):
            length = self.lengths_m[i]
            if length <= 0.0:
                continue
            n = max(1, math.ceil(length / spacing_m - 1e-9))
            p0 = starts[i]
            if kappa == 0.0:
                c, s = math.cos(p0.yaw_rad), math.sin(p0.yaw_rad)
                for j in range(1, n):
                    d = length * j / n
                    xs.append(p0.x_m + d * c)
                    ys.append(p0.y_m + d * s)
            else:
                for j in range(1, n):
                    d = length * j / n
                    p = arc_step(p0, d, kappa * d, 1.0)
                    xs.append(p.x_m)
                    ys.append(p.y_m)
            xs.append(starts[i + 1].x_m)
            ys.append(starts[i + 1].y_m)
        return np.asarray(xs), np.asarray(ys)

    def to_path(self, spacing_m: float = 0.05, name: str | None = None) -> Path:
        """The path sampled into a controller.path.Path (start heading = start yaw); a path of
        zero length (start == goal) has no polyline and raises ValueError."""
        if self.length_m < MIN_SEGMENT_M:
            raise ValueError(
                f"{self.word}: length_m={self.length_m!r} (start equals goal); expected > 0")
        xs, ys = self.sample_xy(spacing_m)
        return Path(xs, ys, initial_yaw_rad=self.start.yaw_rad,
                    name=name if name is not None else f"dubins:{self.word}")

    def max_x_m(self) -> float:
        """Largest x [m] the path reaches (the x_max of `bounds`, computed more cheaply)."""
        starts = self.segment_starts()
        x_hi = max(p.x_m for p in starts)
        r = self.radius_m
        for i, c in enumerate(self.word):
            length = self.lengths_m[i]
            if c == "S" or length <= 0.0:
                continue
            p0 = starts[i]
            sign = _SIGN[c]
            sweep = length / r
            h_lo = p0.yaw_rad if sign > 0.0 else p0.yaw_rad - sweep
            # x = cx + sign R sin h is largest at sin h = sign (heading +-pi/2 crossed).
            if _interval_contains(h_lo, h_lo + sweep, sign * 0.5 * math.pi):
                x_hi = max(x_hi, p0.x_m - sign * r * math.sin(p0.yaw_rad) + r)
        return x_hi

    def bounds(self) -> tuple[float, float, float, float]:
        """Exact axis-aligned bounding box (x_min, x_max, y_min, y_max) [m] of the path."""
        starts = self.segment_starts()
        box = (self.start.x_m, self.start.x_m, self.start.y_m, self.start.y_m)
        for i, kappa in enumerate(self.segment_curvatures()):
            if self.lengths_m[i] > 0.0:
                box = _union(box, arc_bounds(starts[i], kappa, self.lengths_m[i]))
        return box


def _union(a: tuple[float, float, float, float],
           b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """Union of two (x_min, x_max, y_min, y_max) boxes [m]."""
    return (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))


def arc_bounds(start: Pose2D, curvature_1pm: float,
               length_m: float) -> tuple[float, float, float, float]:
    """Exact bounding box (x_min, x_max, y_min, y_max) [m] of the arc (or straight, curvature 0)
    driven forward length_m >= 0 [m] from `start` with constant curvature_1pm [1/m, + left]."""
    if not (math.isfinite(length_m) and length_m >= 0.0):
        raise ValueError(f"length_m={length_m!r}: expected a finite number >= 0")
    end = arc_step(start, length_m, curvature_1pm * length_m, 1.0)
    x_lo, x_hi = min(start.x_m, end.x_m), max(start.x_m, end.x_m)
    y_lo, y_hi = min(start.y_m, end.y_m), max(start.y_m, end.y_m)
    if curvature_1pm == 0.0 or length_m == 0.0:
        return (x_lo, x_hi, y_lo, y_hi)
    sign = 1.0 if curvature_1pm > 0.0 else -1.0
    r = 1.0 / abs(curvature_1pm)
    # Centre c = p0 + sign R (-sin h0, cos h0); on the arc p = c + sign R (sin h, -cos h), so the
    # extremes are where the swept heading interval crosses the headings with sin/cos = +-1.
    cx = start.x_m - sign * r * math.sin(start.yaw_rad)
    cy = start.y_m + sign * r * math.cos(start.yaw_rad)
    sweep = length_m / r
    h_lo = start.yaw_rad if sign > 0.0 else start.yaw_rad - sweep
    h_hi = h_lo + sweep
    if _interval_contains(h_lo, h_hi, 0.5 * math.pi):  # sin h = +1: x = cx + sign R
        x_lo, x_hi = min(x_lo, cx + sign * r), max(x_hi, cx + sign * r)
    if _interval_contains(h_lo, h_hi, -0.5 * math.pi):  # sin h = -1: x = cx - sign R
        x_lo, x_hi = min(x_lo, cx - sign * r), max(x_hi, cx - sign * r)
    if _interval_contains(h_lo, h_hi, 0.0):  # cos h = +1: y = cy - sign R
        y_lo, y_hi = min(y_lo, cy - sign * r), max(y_hi, cy - sign * r)
    if _interval_contains(h_lo, h_hi, math.pi):  # cos h = -1: y = cy + sign R
        y_lo, y_hi = min(y_lo, cy + sign * r), max(y_hi, cy + sign * r)
    return (x_lo, x_hi, y_lo, y_hi)


def _interval_contains(lo: float, hi: float, target: float) -> bool:
    """True if target + 2 pi k lies in [lo, hi] for some integer k (lo <= hi) [rad]."""
    k = math.ceil((lo - target) / TWO_PI)
    return target + k * TWO_PI <= hi


def _word_tpq(word: str, d: float, a: float, b: float) -> tuple[float, float, float] | None:
    """Normalised segment lengths (t, p, q) [R units] of a word, or None if infeasible."""
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    cab = math.cos(a - b)
    # 2 - 2 cos(a - b) without cancellation when a ~ b (nearly parallel start and goal).
    one_minus_cab_x2 = 4.0 * math.sin(0.5 * (a - b)) ** 2
    if word == "LSL":
        p2 = one_minus_cab_x2 + d * d + 2.0 * d * (sa - sb)
        if p2 < -_EPS:
            return None
        tmp = math.atan2(cb - ca, d + sa - sb)
        return (_mod2pi(tmp - a), math.sqrt(max(p2, 0.0)), _mod2pi(b - tmp))
    if word == "RSR":
        p2 = one_minus_cab_x2 + d * d + 2.0 * d * (sb - sa)
        if p2 < -_EPS:
            return None
        tmp = math.atan2(ca - cb, d - sa + sb)
        return (_mod2pi(a - tmp), math.sqrt(max(p2, 0.0)), _mod2pi(tmp - b))
    if word == "LSR":
        p2 = d * d - one_minus_cab_x2 + 2.0 * d * (sa + sb)
        if p2 < -_EPS:
            return None
        p = math.sqrt(max(p2, 0.0))
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        return (_mod2pi(tmp - a), p, _mod2pi(tmp - b))
    if word == "RSL":
        p2 = d * d - one_minus_cab_x2 - 2.0 * d * (sa + sb)
        if p2 < -_EPS:
            return None
        p = math.sqrt(max(p2, 0.0))
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        return (_mod2pi(a - tmp), p, _mod2pi(b - tmp))
    if word == "RLR":
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
        if abs(c) > 1.0 + _EPS:
            return None
        p = _mod2pi(TWO_PI - math.acos(min(max(c, -1.0), 1.0)))
        t = _mod2pi(a - math.atan2(ca - cb, d - sa + sb) + 0.5 * p)
        return (t, p, _mod2pi(a - b - t + p))
    if word == "LRL":
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
        if abs(c) > 1.0 + _EPS:
            return None
        p = _mod2pi(TWO_PI - math.acos(min(max(c, -1.0), 1.0)))
        t = _mod2pi(-a - math.atan2(ca - cb, d + sa - sb) + 0.5 * p)
        return (t, p, _mod2pi(b - a - t + p))
    raise ValueError(f"word={word!r}: expected one of {WORDS}")


def _normalise(start: Pose2D, goal: Pose2D, radius_m: float) -> tuple[float, float, float]:
    """(d, a, b) of the normalised frame (module docstring)."""
    dx, dy = goal.x_m - start.x_m, goal.y_m - start.y_m
    d = math.hypot(dx, dy) / radius_m
    phi = math.atan2(dy, dx) if d > 0.0 else 0.0
    return d, _mod2pi(start.yaw_rad - phi), _mod2pi(goal.yaw_rad - phi)


def dubins_word(start: Pose2D, goal: Pose2D, radius_m: float, word: str) -> DubinsPath | None:
    """The Dubins path of one word from start to goal at radius_m [m], or None if infeasible."""
    _check_pose("start", start)
    _check_pose("goal", goal)
    _check_radius(radius_m)
    if word not in WORDS:
        raise ValueError(f"word={word!r}: expected one of {WORDS}")
    tpq = _word_tpq(word, *_normalise(start, goal, radius_m))
    if tpq is None:
        return None
    t, p, q = tpq
    start_wrapped = Pose2D(start.x_m, start.y_m, wrap_angle(start.yaw_rad))
    return DubinsPath(start_wrapped, word, radius_m, (t * radius_m, p * radius_m, q * radius_m))


def dubins_paths(start: Pose2D, goal: Pose2D, radius_m: float) -> list[DubinsPath]:
    """Every feasible Dubins word from start to goal at radius_m [m], shortest first."""
    _check_pose("start", start)
    _check_pose("goal", goal)
    _check_radius(radius_m)
    d, a, b = _normalise(start, goal, radius_m)
    start_wrapped = Pose2D(start.x_m, start.y_m, wrap_angle(start.yaw_rad))
    found = []
    for word in WORDS:
        tpq = _word_tpq(word, d, a, b)
        if tpq is not None:
            found.append(DubinsPath(start_wrapped, word, radius_m,
                                    (tpq[0] * radius_m, tpq[1] * radius_m, tpq[2] * radius_m)))
    found.sort(key=lambda w: w.length_m)  # stable: ties keep the WORDS order
    return found


def dubins_shortest(start: Pose2D, goal: Pose2D, radius_m: float) -> DubinsPath:
    """The shortest Dubins path from start to goal at radius_m [m] (always exists)."""
    paths = dubins_paths(start, goal, radius_m)
    if not paths:  # pragma: no cover - p^2(LSL) + p^2(RSR) >= 2 d^2: one of them is real
        raise ValueError(f"start={start!r}, goal={goal!r}: no feasible Dubins word")
    return paths[0]


def dubins_path(start: Pose2D, goal: Pose2D, radius_m: float, spacing_m: float = 0.05) -> Path:
    """Shortest Dubins path from start to goal at radius_m [m] sampled every <= spacing_m [m]."""
    return dubins_shortest(start, goal, radius_m).to_path(spacing_m)
