"""The dead-reckoning track of the latency compensation: a ring buffer of uncorrected poses.

The estimator advances the track with the same arcs as its predict, but never corrects it; the
motion between two times on the track is what the vehicle did in between, which turns a
delayed dock pose into a measurement of the current state (controller/estimator.py).
"""

from __future__ import annotations

import math

TrackPose = tuple[float, float, float]
TrackEntry = tuple[float, float, float, float]
"""(t_s, x_m, y_m, psi_rad) of one recorded track pose."""


class DeadReckoningTrack:
    """Ring buffer of (t_s, x_m, y_m, psi_rad) of the uncorrected dead-reckoning track."""

    __slots__ = ("_entries", "_cap", "_head", "_n", "x_m", "y_m", "psi_rad")

    def __init__(self, capacity: int) -> None:
        """An empty track of `capacity` entries, starting at the origin."""
        self._cap = capacity
        self._entries: list[TrackEntry] = [(0.0, 0.0, 0.0, 0.0)] * capacity
        self.clear()

    def clear(self) -> None:
        """Forget every entry; the track pose returns to the origin."""
        self._head = 0
        self._n = 0
        self.x_m = self.y_m = self.psi_rad = 0.0

    def record(self, t_s: float) -> None:
        """Store the current track pose at time t_s [s] (overwrites the oldest when full)."""
        i = self._head
        self._entries[i] = (t_s, self.x_m, self.y_m, self.psi_rad)
        self._head = (i + 1) % self._cap
        if self._n < self._cap:
            self._n += 1

    def advance(self, t_s: float, chord_m: float, half_turn_rad: float, turn_rad: float) -> None:
        """Move along the arc (chord along psi + half_turn, heading + turn), record at t_s."""
        psi = self.psi_rad
        phi = psi + half_turn_rad
        self.x_m += chord_m * math.cos(phi)
        self.y_m += chord_m * math.sin(phi)
        self.psi_rad = psi + turn_rad
        self.record(t_s)

    def at(self, t_s: float) -> TrackPose | None:
        """Track pose at t_s [s] (linear interpolation) or None if older than the buffer.

        Before the first entry the track is taken as standing still.
        """
        n = self._n
        if n == 0:
            return None
        cap = self._cap
        entries = self._entries
        i = (self._head - 1) % cap
        t_i, x_i, y_i, psi_i = entries[i]
        if t_s >= t_i:
            return x_i, y_i, psi_i
        for _ in range(n - 1):
            t_j, x_j, y_j, psi_j = entries[(i - 1) % cap]
            if t_j <= t_s:
                a = (t_s - t_j) / (t_i - t_j) if t_i > t_j else 1.0
                return (x_j + a * (x_i - x_j), y_j + a * (y_i - y_j),
                        psi_j + a * (psi_i - psi_j))
            i = (i - 1) % cap
            t_i, x_i, y_i, psi_i = t_j, x_j, y_j, psi_j
        if n < cap:  # the track holds everything since the filter started: no motion before it
            return x_i, y_i, psi_i
        return None

    def motion_since(self, past: TrackPose) -> TrackPose:
        """Motion D from the track pose `past` to now, in the body frame at `past`."""
        ex = self.x_m - past[0]
        ey = self.y_m - past[1]
        cp = math.cos(past[2])
        sp = math.sin(past[2])
        return cp * ex + sp * ey, -sp * ex + cp * ey, self.psi_rad - past[2]
