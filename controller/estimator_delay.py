"""Transport-delay compensation: the vehicle's own timestamps and a Smith predictor.

A sample's `t_s` is its receive time, so everything the estimator knows is `d_tx` old (the
vehicle -> controller transport delay), and a command sent now acts `d_rx` later (controller ->
vehicle). Around a loop with delay d_tx + d_rx the pose regulator keeps correcting an error
it has already corrected: near the staging pose it overshoots heading and position and
circles (docs/reliability.md, row 3).

1. Delay: ODOM carries the vehicle's sample time (`WheelOdometry.t_vehicle_s`). Each sample's
   transport delay is d = t_s - (t_vehicle_s + offset). With `vehicle_clock_synchronised`
   (the vehicle time runs on the controller's time base: one simulated clock in lockstep SIL,
   or a time-synchronised ECU, e.g. AUTOSAR CanTSyn / gPTP) the offset is 0; otherwise it is
   the smallest t_s - t_vehicle_s seen (a CAN frame's fastest crossing is a fraction of a
   millisecond), so a constant part of the delay is taken for clock offset and only the
   variable part is compensated. The newest sample's delay is d_tx; d_rx is not observable
   from the vehicle's frames and is taken as the smoothed d_tx (the symmetric-path assumption
   of PTP).
2. Prediction (Smith predictor): the commands of the last H = d_tx + d_rx seconds have not
   shown up in any measurement yet; the pose handed to the mission is the estimate moved
   along those commanded twists (exact unicycle arcs, one per control tick). With no delay
   (H = 0) the estimate is passed through unchanged.

Pure logic, no clock reads: the caller passes every time.
"""

from __future__ import annotations

import math
from collections import deque

from controller.angles import wrap_angle
from controller.pose_regulator import sin_over
from controller.types import Pose2D

DELAY_SMOOTHING = 0.05
"""Weight of a new sample in the smoothed transport delay (about 20 samples' memory)."""


class DelayCompensation:
    """Vehicle -> controller transport delay (from vehicle time stamps) and the command
    history that predicts the pose over the loop delay."""

    __slots__ = ("synchronised", "max_delay_s", "offset_s", "delay_s", "mean_delay_s",
                 "_history", "_max_entries")

    def __init__(self, synchronised: bool, max_delay_s: float, max_entries: int = 256) -> None:
        """synchronised: vehicle time on the controller's time base; max_delay_s: the
        longest delay [s] compensated (each direction); max_entries: commands kept."""
        self.synchronised = synchronised
        self.max_delay_s = max_delay_s
        self._max_entries = max_entries
        self._history: deque[tuple[float, float, float]] = deque(maxlen=max_entries)
        self.reset()

    def reset(self) -> None:
        """Forget the delay estimate and the command history."""
        self.offset_s = 0.0 if self.synchronised else math.inf
        self.delay_s = 0.0
        """Transport delay of the newest timestamped sample [s]."""
        self.mean_delay_s = 0.0
        """Smoothed transport delay [s] (the assumed command delay)."""
        self._history.clear()

    def observe(self, t_rx_s: float, t_vehicle_s: float) -> None:
        """One sample received at t_rx_s [s] with the vehicle's sample time t_vehicle_s [s]."""
        off = t_rx_s - t_vehicle_s
        if not math.isfinite(off):
            return
        if off < self.offset_s and not self.synchronised:
            self.offset_s = off
        d = off - self.offset_s  # clamped to [0, max_delay_s] as min(max(d, 0), max) would
        d = 0.0 if 0.0 > d else d
        d = self.max_delay_s if self.max_delay_s < d else d
        self.delay_s = d
        self.mean_delay_s += DELAY_SMOOTHING * (d - self.mean_delay_s)

    @property
    def horizon_s(self) -> float:
        """Loop delay predicted over [s]: the newest sample's delay + the assumed command delay."""
        return self.delay_s + self.mean_delay_s

    def record_command(self, v_mps: float, omega_radps: float, dt_s: float) -> None:
        """The twist commanded this tick (held for dt_s [s], the control period)."""
        if dt_s > 0.0 and math.isfinite(v_mps) and math.isfinite(omega_radps):
            self._history.append((v_mps, omega_radps, dt_s))

    def predict(self, pose: Pose2D) -> Pose2D:
        """pose moved along the commands of the last horizon_s seconds (oldest first; the
        oldest of them cut to what is left of the horizon)."""
        remaining = self.horizon_s
        history = self._history
        if remaining <= 0.0 or not history:
            return pose
        n = 0  # the newest n commands are within the horizon
        for _, _, dt in reversed(history):
            n += 1
            if dt >= remaining:
                break
            remaining -= dt  # stays > 0
        else:
            remaining = history[0][2]  # the horizon holds the whole history
        x, y, yaw = pose
        for i in range(-n, 0):
            v, w, dt = history[i]
            step = remaining if i == -n else dt
            dist, turn = v * step, w * step
            mid = yaw + 0.5 * turn
            chord = dist * sin_over(0.5 * turn)
            x += chord * math.cos(mid)
            y += chord * math.sin(mid)
            yaw += turn
        return Pose2D(x, y, wrap_angle(yaw))
