"""Vehicle sensors: each samples the plant at its own rate and returns DBC signal dicts.

All sensors read the true plant state (firmware_sim.plant.PlantState) and add their
own noise from their own random source. Values are clipped to the DBC signal range
(the wire refuses out-of-range values; it never wraps silently), wrapping fields
(encoder counters, vehicle time) are wrapped here as bridge.wire's helpers do.

- Encoders (ODOM): counter = floor(wheel angle / 2 pi * ticks_per_rev) + glitches,
  modulo 65536; VehicleTime = vehicle clock (sim time + clock_offset_s) modulo
  104.8576 s. The encoders see the wheel rotation, not the ground: radius mismatch
  and slip are invisible to them.
- IMU: yaw rate = true omega + bias + white noise; the bias does a random walk
  (std rw * sqrt(dt) per sample); AccelX = body longitudinal acceleration from the
  wheel drive, AccelY = v * omega; white noise on both.
- Dock camera (DOCK_POSE): the camera sits camera_offset_m ahead of the reference
  point on the vehicle axis and sees the fiducial at (fiducial_x_m, 0) in the dock
  frame when min_range <= range <= max_range, |bearing| <= fov_half_deg and the angle
  off the fiducial's normal (-x_dock) <= max_view_angle_deg. An image taken at t is
  sent at the first substep >= t + latency_s, Latency = that image-to-send time
  (VehicleSim fills it in; tx fault delays come on top, unknown to the sensor).
  Images are taken at k / rate_hz (k = 1, 2, ...). In view: the vehicle's reference
  point pose in the dock frame + N(0, noise_xy_std_m) on x and y, N(0, noise_yaw_std)
  on yaw; with probability outlier_prob the position is moved by a distance uniform in
  [outlier_min_m, outlier_max_m] in a uniform random direction; with probability
  dropout_prob (or during a dock_blackout) no detection. Not in view / no detection:
  Valid = 0, X = Y = Yaw = 0, Quality = 0. Quality falls from 7 (close) with range.
- Steering feedback (STEER_FB, Ackermann only): steer angle + white noise.
- Battery: voltage falls while the motors drive, rises while charging, + noise.

A frozen sensor (fault `freeze=SENSOR@START:DURATION`) repeats its last output and sets
its `frozen` attribute (the ECU notices a sensor whose sample counter stops: it reports
ErrorFlag.SENSOR_FAULT); an implausible encoder jump (Encoders.implausible) does too.
DOCK_POSE's Latency is filled in by VehicleSim when the frame is sent.
"""

from __future__ import annotations

import math

from bridge.wire import (
    TICKS_MODULO,
    VEHICLE_TIME_RESOLUTION_S,
    Wire,
)
from firmware_sim.plant import PlantState, wrap_angle
from firmware_sim.rng import RandomSource
from firmware_sim.scenario import (
    BatteryParams,
    BatterySensorParams,
    DockGeometry,
    DockSensorParams,
    FaultSpec,
    ImuParams,
    SteerSensorParams,
    VehicleParams,
    Window,
)

TWO_PI = 2.0 * math.pi
_TIME_RAW_MOD = 1 << 20
"""ODOM VehicleTime is a 20-bit raw count of VEHICLE_TIME_RESOLUTION_S (bridge.wire)."""


class _Clip:
    """The DBC [minimum, maximum] of a message's signals, what a sensor clamps its values to."""

    def __init__(self, wire: Wire, message: str) -> None:
        self._ranges = {s.name: (s.minimum, s.maximum) for s in wire.message(message).user_signals}

    def bounds(self, signal: str) -> tuple[float, float]:
        """(minimum, maximum) of a signal."""
        return self._ranges[signal]


_NO_DETECTION = (0.0, 0.0, 0.0, 0, 0)
"""DOCK_POSE X, Y, Yaw, Quality, Valid of an image without a detection."""


def _freeze_windows(faults: FaultSpec, sensor: str) -> tuple[Window, ...]:
    """Freeze windows of one sensor from the fault spec."""
    return tuple(e.window for e in faults.freeze if e.sensor == sensor)


def _in_any(windows: tuple[Window, ...], t_s: float) -> bool:
    """True if t_s [s] lies in any of the windows."""
    for w in windows:
        if w.start_s <= t_s < w.start_s + w.duration_s:
            return True
    return False


class Encoders:
    """Wheel encoders + vehicle clock -> ODOM signals (uint16 counters, wrapping time).

    `implausible` is True after a sample whose count change on either wheel exceeds
    PLAUSIBLE_MARGIN x the most the wheel can turn in one sample period at the vehicle's
    speed limit (an encoder glitch, or the jump after a frozen encoder): the firmware
    reports it as ErrorFlag.SENSOR_FAULT. `frozen` is True while the freeze fault repeats
    the last counts (the ECU sees the encoder's sample counter stop).
    """

    PLAUSIBLE_MARGIN = 3.0

    def __init__(self, vp: VehicleParams, faults: FaultSpec, rate_hz: float = 100.0) -> None:
        self._ticks_per_rad = vp.ticks_per_rev / TWO_PI
        self._clock_offset_s = vp.clock_offset_s
        self._freeze = _freeze_windows(faults, "encoder")
        self._glitches = sorted(faults.encoder_glitch, key=lambda g: g.t_s)
        self._gi = 0
        self._next_glitch_s = self._glitches[0].t_s if self._glitches else math.inf
        self.glitch_left = 0
        self.glitch_right = 0
        self._last: tuple[int, int] | None = None
        v_max = max(vp.motor_speed_limit_mps, vp.max_speed_mps, vp.max_wheel_speed_mps)
        self.max_ticks_per_sample = (
            self.PLAUSIBLE_MARGIN * v_max / rate_hz / vp.wheel_radius_m * self._ticks_per_rad + 2
        )
        """Largest plausible count change between two samples [ticks]."""
        self.implausible = False
        self.frozen = False

    def raw_counts(self, state: PlantState) -> tuple[int, int]:
        """Unwrapped counts (left, right) including glitch offsets."""
        return (
            math.floor(state.left_angle_rad * self._ticks_per_rad) + self.glitch_left,
            math.floor(state.right_angle_rad * self._ticks_per_rad) + self.glitch_right,
        )

    FIELDS = ("VehicleTime", "LeftTicks", "RightTicks")
    """ODOM signal names, the order of `values()`."""

    def sample(self, t_s: float, state: PlantState) -> dict[str, float]:
        """ODOM signals at sim time t_s [s]."""
        return dict(zip(self.FIELDS, self.values(t_s, state), strict=True))

    def values(self, t_s: float, state: PlantState) -> tuple[float, int, int]:
        """ODOM signal values at sim time t_s [s], in FIELDS order."""
        if t_s >= self._next_glitch_s:
            self._apply_glitches(t_s)
        last = self._last
        if self._freeze and last is not None and _in_any(self._freeze, t_s):
            left, right = last
            self.frozen = True
            self.implausible = False
        else:
            tpr = self._ticks_per_rad
            left = math.floor(state.left_angle_rad * tpr) + self.glitch_left
            right = math.floor(state.right_angle_rad * tpr) + self.glitch_right
            self.frozen = False
            if last is not None:
                lim = self.max_ticks_per_sample
                self.implausible = abs(left - last[0]) > lim or abs(right - last[1]) > lim
            self._last = (left, right)
        # bridge.wire.wrap_vehicle_time_s / wrap_ticks inlined (t_s >= 0 here; test_sensors)
        raw_t = round((t_s + self._clock_offset_s) / VEHICLE_TIME_RESOLUTION_S) % _TIME_RAW_MOD
        return (raw_t * VEHICLE_TIME_RESOLUTION_S, left % TICKS_MODULO, right % TICKS_MODULO)

    def _apply_glitches(self, t_s: float) -> None:
        """Add the counter jumps of every glitch due by t_s [s]."""
        while self._gi < len(self._glitches) and self._glitches[self._gi].t_s <= t_s:
            g = self._glitches[self._gi]
            if g.side in ("left", "both"):
                self.glitch_left += g.ticks
            if g.side in ("right", "both"):
                self.glitch_right += g.ticks
            self._gi += 1
        self._next_glitch_s = (
            self._glitches[self._gi].t_s if self._gi < len(self._glitches) else math.inf)


class Imu:
    """Gyro with bias + bias random walk + white noise; accelerometer with white noise."""

    def __init__(self, p: ImuParams, faults: FaultSpec, rng: RandomSource, wire: Wire) -> None:
        self.p = p
        self._noise = rng.normal_groups(4)  # per sample: bias walk, gyro, accel x, accel y
        self.bias_radps = p.yaw_rate_bias_radps
        self._rw_step = p.yaw_rate_bias_rw_radps_rt_s * math.sqrt(1.0 / p.rate_hz)
        self._freeze = _freeze_windows(faults, "imu")
        self._clip = _Clip(wire, "IMU")
        # (lo, hi) of YawRate, AccelX, AccelY, flat
        self._bounds = tuple(b for n in self.FIELDS for b in self._clip.bounds(n))
        self._gyro_std = p.yaw_rate_noise_std_radps
        self._acc_std = p.accel_noise_std_mps2
        self._last: tuple[float, float, float] | None = None
        self.frozen = False
        """The latest sample repeated the previous one (freeze fault)."""

    FIELDS = ("YawRate", "AccelX", "AccelY")
    """IMU signal names, the order of `values()`."""

    def sample(self, t_s: float, state: PlantState) -> dict[str, float]:
        """IMU signals at sim time t_s [s]."""
        return dict(zip(self.FIELDS, self.values(t_s, state), strict=True))

    def values(self, t_s: float, state: PlantState) -> tuple[float, float, float]:
        """IMU signal values at sim time t_s [s], in FIELDS order."""
        n0, n1, n2, n3 = next(self._noise)  # bias walk, gyro, accel x, accel y
        self.bias_radps += self._rw_step * n0
        w = state.omega_radps
        yaw = w + self.bias_radps + self._gyro_std * n1
        ax = state.accel_x_mps2 + self._acc_std * n2
        ay = state.v_mps * w + self._acc_std * n3
        if self._freeze and self._last is not None and _in_any(self._freeze, t_s):
            self.frozen = True
            return self._last
        self.frozen = False
        ylo, yhi, xlo, xhi, alo, ahi = self._bounds
        out = (ylo if yaw < ylo else yhi if yaw > yhi else yaw,
               xlo if ax < xlo else xhi if ax > xhi else ax,
               alo if ay < alo else ahi if ay > ahi else ay)
        self._last = out
        return out


class DockCamera:
    """Dock pose sensor (camera + fiducial): visibility, noise, outliers, dropouts, latency."""

    def __init__(
        self,
        p: DockSensorParams,
        geom: DockGeometry,
        camera_offset_m: float,
        faults: FaultSpec,
        rng: RandomSource,
        wire: Wire,
    ) -> None:
        self.p = p
        self._fx = geom.fiducial_x_m
        self._cam = camera_offset_m
        self._rng = rng
        self._fov = math.radians(p.fov_half_deg)
        self._view = math.radians(p.max_view_angle_deg)
        self._yaw_std = math.radians(p.noise_yaw_std_deg)
        self._blackout = faults.dock_blackout
        self._freeze = _freeze_windows(faults, "dock")
        spec = {s.name: s for s in wire.message("DOCK_POSE").user_signals}
        self._xy_max = min(spec["X"].maximum, -spec["X"].minimum,
                           spec["Y"].maximum, -spec["Y"].minimum)
        self._yaw_max = min(spec["Yaw"].maximum, -spec["Yaw"].minimum)
        self.latency_max_s = spec["Latency"].maximum
        """Largest Latency the DOCK_POSE frame can carry [s]."""
        self._latency_s = min(p.latency_s, self.latency_max_s)
        self._last: tuple[float, float, float, int, int] | None = None
        self.frozen = False
        """The latest sample repeated the previous one (freeze fault)."""
        self.last_outlier = False
        """Whether the latest valid sample was an outlier (side information for tests)."""
        self.outliers_injected = 0
        """Outliers put into valid samples so far (side information for SIL summaries)."""

    def geometry(self, x_m: float, y_m: float, yaw_rad: float) -> tuple[float, float, float]:
        """(range [m], bearing [rad], angle off the fiducial normal [rad]) for a vehicle pose."""
        cx = x_m + self._cam * math.cos(yaw_rad)
        cy = y_m + self._cam * math.sin(yaw_rad)
        dx = self._fx - cx
        dy = -cy
        rng = math.hypot(dx, dy)
        bearing = wrap_angle(math.atan2(dy, dx) - yaw_rad)
        view = abs(math.atan2(cy, dx))  # angle of fiducial->camera off the normal -x_dock
        return rng, bearing, view

    def in_view(self, x_m: float, y_m: float, yaw_rad: float) -> bool:
        """True if the fiducial is within range, field of view and viewing angle."""
        r, bearing, view = self.geometry(x_m, y_m, yaw_rad)
        p = self.p
        return (p.min_range_m <= r <= p.max_range_m and abs(bearing) <= self._fov
                and view <= self._view)

    FIELDS = ("X", "Y", "Yaw", "Quality", "Valid", "Latency")
    """DOCK_POSE signal names: `values()` gives all but the last (Latency, known at sending)."""

    def sample(self, t_s: float, state: PlantState) -> dict[str, float]:
        """DOCK_POSE signals for an image taken at sim time t_s [s] (sent latency_s later)."""
        values = (*self.values(t_s, state), self._latency_s)
        return dict(zip(self.FIELDS, values, strict=True))

    def values(self, t_s: float, state: PlantState) -> tuple[float, float, float, int, int]:
        """(X, Y, Yaw, Quality, Valid) for an image taken at sim time t_s [s]."""
        p = self.p
        rng = self._rng
        x, y, yaw = state.x_m, state.y_m, state.yaw_rad
        # fixed number of draws per image, whatever the branch: stable random streams
        u_drop, u_out, u_mag, u_dir = rng.uniforms(4)
        nx, ny, nyaw = rng.normals(3)
        if self._freeze and self._last is not None and _in_any(self._freeze, t_s):
            self.frozen = True
            return self._last
        self.frozen = False
        self.last_outlier = False
        r, bearing, view = self.geometry(x, y, yaw)
        visible = (p.min_range_m <= r <= p.max_range_m and abs(bearing) <= self._fov
                   and view <= self._view)
        if visible and (u_drop < p.dropout_prob or _in_any(self._blackout, t_s)):
            visible = False
        out: tuple[float, float, float, int, int] = _NO_DETECTION
        if visible:
            mx = x + p.noise_xy_std_m * nx
            my = y + p.noise_xy_std_m * ny
            myaw = wrap_angle(yaw + self._yaw_std * nyaw)
            if u_out < p.outlier_prob:
                mag = p.outlier_min_m + (p.outlier_max_m - p.outlier_min_m) * u_mag
                ang = TWO_PI * u_dir
                mx += mag * math.cos(ang)
                my += mag * math.sin(ang)
                self.last_outlier = True
                self.outliers_injected += 1
            if abs(mx) <= self._xy_max and abs(my) <= self._xy_max and abs(myaw) <= self._yaw_max:
                q = 7 - int(6.0 * r / p.max_range_m)
                quality = 1 if q < 1 else 7 if q > 7 else q
                out = (mx, my, myaw, quality, 1)
        self._last = out
        return out


class SteeringSensor:
    """Steering angle feedback with white noise (STEER_FB)."""

    def __init__(
        self, p: SteerSensorParams, faults: FaultSpec, rng: RandomSource, wire: Wire
    ) -> None:
        self._std = math.radians(p.noise_std_deg)
        self._noise = rng.normal_groups(1)
        self._freeze = _freeze_windows(faults, "steer")
        self._bounds = _Clip(wire, "STEER_FB").bounds("SteerAngle")
        self._last: tuple[float] | None = None
        self.frozen = False
        """The latest sample repeated the previous one (freeze fault)."""

    FIELDS = ("SteerAngle",)
    """STEER_FB signal names, the order of `values()`."""

    def sample(self, t_s: float, state: PlantState) -> dict[str, float]:
        """STEER_FB signals at sim time t_s [s]."""
        return dict(zip(self.FIELDS, self.values(t_s, state), strict=True))

    def values(self, t_s: float, state: PlantState) -> tuple[float]:
        """STEER_FB signal values at sim time t_s [s], in FIELDS order."""
        (n,) = next(self._noise)
        value = state.steer_rad + self._std * n
        if self._freeze and self._last is not None and _in_any(self._freeze, t_s):
            self.frozen = True
            return self._last
        self.frozen = False
        lo, hi = self._bounds
        out = (lo if value < lo else hi if value > hi else value,)
        self._last = out
        return out


class Battery:
    """Battery voltage state [V] (drains while driving, charges when docked) and its sensor."""

    def __init__(
        self, p: BatteryParams, sp: BatterySensorParams, faults: FaultSpec, rng: RandomSource
    ) -> None:
        self.p = p
        self.voltage_v = p.start_v
        self._std = sp.noise_std_v
        self._rng = rng
        self._freeze = _freeze_windows(faults, "battery")
        self._last: float | None = None
        self.frozen = False
        """The latest measurement repeated the previous one (freeze fault)."""
        self.low_v = p.empty_v + 0.1 * (p.full_v - p.empty_v)
        """Below this the firmware flags LOW_BATTERY [V]."""

    def update(self, h_s: float, driving: bool, charging: bool) -> None:
        """Advance the voltage by one substep h_s [s]."""
        if not (driving or charging):
            return
        p = self.p
        v = self.voltage_v
        if driving:
            v -= p.drain_v_per_s * h_s
        if charging:
            v += p.charge_v_per_s * h_s
        lo, hi = p.empty_v, p.full_v
        self.voltage_v = lo if v < lo else hi if v > hi else v  # min(max()) without calls

    def measure(self, t_s: float) -> float:
        """Measured voltage [V] at sim time t_s [s] (>= 0)."""
        value = self.voltage_v + self._std * self._rng.normal()
        if not value > 0.0:  # max(0.0, value)
            value = 0.0
        if self._freeze and self._last is not None and _in_any(self._freeze, t_s):
            self.frozen = True
            return self._last
        self.frozen = False
        self._last = value
        return value
