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
from controller.types import Pose2D

TWO_PI = 2.0 * math.pi
WORDS: tuple[str, ...] = ("LSL", "RSR", "LSR", "RSL", "RLR", "LRL")
"""The six Dubins words, in the order they are tried (ties keep this order)."""

_SIGN = {"L": 1.0, "S": 0.0, "R": -1.0}
_EPS = 1e-12
"""Rounding slack on the feasibility tests (CSC p^2 >= 0, CCC 0 <= 8 (1 - c) <= 16): tangent
cases count."""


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

def _word_tpq(word: str, d: float, a: float, b: float) -> tuple[float, float, float] | None:
    """Normalised segment lengths (t, p, q) [R units] of a word, or None if infeasible."""
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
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
    # CCC: the middle arc is 2 pi - acos(c) with 8 (1 - c) = the p^2 of the CSC word with the
    # same outer turns; acos(c) = 2 asin(sqrt(1 - c) / 2) keeps it accurate at c ~ 1 (tiny d).
    if word == "RLR":
        q2 = one_minus_cab_x2 + d * d + 2.0 * d * (sb - sa)  # 8 (1 - c), the RSR p^2
        if not -_EPS <= q2 <= 16.0 + _EPS:
            return None
        p = _mod2pi(TWO_PI - 2.0 * math.asin(min(math.sqrt(max(q2, 0.0)) / 4.0, 1.0)))
        t = _mod2pi(a - math.atan2(ca - cb, d - sa + sb) + 0.5 * p)
        return (t, p, _mod2pi(a - b - t + p))
    if word == "LRL":
        q2 = one_minus_cab_x2 + d * d + 2.0 * d * (sa - sb)  # 8 (1 - c), the LSL p^2
        if not -_EPS <= q2 <= 16.0 + _EPS:
            return None
        p = _mod2pi(TWO_PI - 2.0 * math.asin(min(math.sqrt(max(q2, 0.0)) / 4.0, 1.0)))
        t = _mod2pi(-a - math.atan2(ca - cb, d + sa - sb) + 0.5 * p)
        return (t, p, _mod2pi(b - a - t + p))
    raise ValueError(f"word={word!r}: expected one of {WORDS}")


def _normalise(start: Pose2D, goal: Pose2D, radius_m: float) -> tuple[float, float, float]:
    """(d, a, b) of the normalised frame (module docstring)."""
    dx, dy = goal.x_m - start.x_m, goal.y_m - start.y_m
    d = math.hypot(dx, dy) / radius_m
    phi = math.atan2(dy, dx) if d > 0.0 else 0.0
    return d, _mod2pi(start.yaw_rad - phi), _mod2pi(goal.yaw_rad - phi)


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
