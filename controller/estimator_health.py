"""Bookkeeping of the estimator's health: stream staleness, counters, fault conditions.

Staleness: every stream has a maximum age (EstimatorParams.max_age_*_s); the required streams
are the speed streams the link carries (EstimatorParams.speed_streams: odometry on CAN,
body_velocity and/or wheel_distance from an autopilot), the gyro (imu), the dock pose, and the
steering when the vehicle is a car. A stream of the link that is not required is reported
stale only once it has been seen and then went quiet.

Faults: a rate sensor rejected by its gate for fault_after_rejections consecutive samples, the
encoder and gyro yaw rates disagreeing for as long, a non-finite state or covariance (sticky
until reset), or a position std above max_position_std_m. The text is only built when a fault
condition holds.
"""

from __future__ import annotations

import math

from controller.estimator_params import EstimatorParams

FRESH_MARGIN_S = 1e-6
"""How far before its deadline (newest receive time + max age) a stream counts as surely fresh:
well above the rounding of t - last at any run time (so the shortcut never differs from the
exact test)."""

RATE_SENSORS = ("odometry", "imu", "body_velocity")
"""Rate sensors whose consecutive rejections are a fault (wheel distances count as odometry)."""

_FAULT_TEXT = {
    "odometry": "odometry rejected {n} consecutive samples (inconsistent with gyro / model: "
                "encoder fault?)",
    "imu": "gyro rejected {n} consecutive samples (inconsistent with odometry: IMU fault?)",
    "body_velocity": "body velocity rejected {n} consecutive samples (inconsistent with the "
                     "model: autopilot speed fault?)",
}


def required_streams(p: EstimatorParams) -> tuple[str, ...]:
    """The streams whose absence is staleness from the start, in report order."""
    speed = tuple(p.speed_streams.split(","))
    steering = ("steering",) if p.wheelbase_m > 0.0 else ()
    if speed == ("odometry",):
        return ("odometry", "imu", "dock_pose", *steering)
    return (*speed, "imu", "dock_pose", *steering)


class StreamClock:
    """Newest receive time of every measurement stream, and which ones are stale."""

    __slots__ = ("required", "rate_streams", "_max_age", "_last_t", "_watched", "_fresh_until")

    OPTIONAL = ("local_pose", "wheel_distance", "body_velocity")

    def __init__(self, p: EstimatorParams) -> None:
        """Required streams and maximum ages from the parameters; nothing seen yet."""
        self.required = required_streams(p)
        self.rate_streams = tuple(s for s in self.required if s != "dock_pose")
        """Required streams whose staleness is a safety fault (the rate sensors)."""
        streams = ("odometry", "imu", "dock_pose", "steering", *self.OPTIONAL)
        self._max_age = {s: p.max_age_s(s) for s in streams}
        self._last_t = dict.fromkeys(streams, -math.inf)
        self.reset()

    def reset(self) -> None:
        """Forget every stream's receive time."""
        for s in self._last_t:
            self._last_t[s] = -math.inf
        self._watched = tuple((s, self._max_age[s]) for s in self.required)
        self._fresh_until = -math.inf
        """Before this time [s] no watched stream can be stale (a newer sample only moves a
        stream's deadline later, so it stays valid until the watched set changes)."""

    def seen(self, stream: str, t_s: float) -> None:
        """Note a sample of stream received at t_s [s] (the newest time wins)."""
        last = self._last_t
        prev = last[stream]
        if t_s > prev:
            if prev == -math.inf and stream not in self.required:
                self._watched += ((stream, self._max_age[stream]),)
                self._fresh_until = -math.inf
            last[stream] = t_s

    def last(self, stream: str) -> float:
        """Newest receive time of stream [s] (-inf if never)."""
        return self._last_t[stream]

    def silent(self, stream: str, t_s: float) -> bool:
        """True if stream's newest sample is older than its maximum age at t_s."""
        return t_s - self._last_t[stream] > self._max_age[stream]

    def stale(self, t_s: float) -> tuple[str, ...]:
        """Required (and seen optional) streams older than their maximum age at t_s [s]."""
        if t_s < self._fresh_until:
            return ()
        last = self._last_t
        stale = tuple([name for name, max_age in self._watched if t_s - last[name] > max_age])
        if not stale:
            self._fresh_until = min([last[name] + max_age for name, max_age in self._watched]
                                    ) - FRESH_MARGIN_S
        return stale


class Counters:
    """Event counters of the estimator (reported in PoseEstimate)."""

    __slots__ = ("outliers_rejected", "odometry_rejected", "imu_rejected", "steering_rejected",
                 "body_velocity_rejected", "local_pose_updates", "local_pose_rejected",
                 "dock_updates", "dock_invalid", "dock_low_quality", "dock_too_old",
                 "reinitialisations", "rate_resyncs", "zero_velocity_updates")

    def __init__(self) -> None:
        """All zero."""
        self.reset()

    def reset(self) -> None:
        """Set every counter to zero."""
        for name in self.__slots__:
            setattr(self, name, 0)


class FaultMonitor:
    """Consecutive rejections per rate sensor, encoder-vs-gyro mismatch, divergence."""

    __slots__ = ("_n_max", "_max_pos_var", "runs", "mismatch_radps", "mismatch_run", "diverged")

    def __init__(self, p: EstimatorParams) -> None:
        """Thresholds from the parameters; healthy."""
        self._n_max = p.fault_after_rejections
        self._max_pos_var = p.max_position_std_m**2
        self.reset()

    def reset(self) -> None:
        """Healthy: no rejection runs, no mismatch, not diverged."""
        self.runs = dict.fromkeys(RATE_SENSORS, 0)
        self.mismatch_radps = 0.0
        self.mismatch_run = 0
        self.diverged = False

    def result(self, sensor: str, accepted: bool) -> None:
        """Count an accepted (run ends) or rejected (run grows) sample of a rate sensor."""
        self.runs[sensor] = 0 if accepted else self.runs[sensor] + 1

    def mismatch(self, residual_radps: float, bound_radps: float) -> None:
        """Count a gyro sample whose yaw rate differs from the encoders' by residual."""
        self.mismatch_radps = residual_radps
        self.mismatch_run = self.mismatch_run + 1 if abs(residual_radps) > bound_radps else 0

    def healthy(self, finite: bool, pos_var_m2: float) -> bool:
        """No fault condition holds (finite: state and covariance finite now)."""
        if not finite:
            self.diverged = True
        n = self._n_max
        return (not self.diverged and self.mismatch_run < n and not pos_var_m2 > self._max_pos_var
                and max(self.runs.values()) < n)

    def faults(self, pos_var_m2: float, max_position_std_m: float) -> tuple[str, ...]:
        """Human-readable fault texts (built here, only when some condition holds)."""
        n = self._n_max
        out: list[str] = []
        if self.diverged:
            out.append("estimator diverged: non-finite state or covariance")
        for sensor in RATE_SENSORS:
            if self.runs[sensor] >= n:
                out.append(_FAULT_TEXT[sensor].format(n=self.runs[sensor]))
            if sensor == "odometry" and self.mismatch_run >= n:
                out.append(f"encoder yaw rate and gyro disagree by {self.mismatch_radps:+.3f} "
                           f"rad/s for {self.mismatch_run} samples (frozen encoder or gyro?)")
        std_pos = math.sqrt(pos_var_m2)
        if std_pos > max_position_std_m:
            out.append(f"position std {std_pos:.3f} m exceeds max_position_std_m="
                       f"{max_position_std_m:g} m")
        return tuple(out)
