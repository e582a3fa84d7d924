"""MAVLink messages from an autopilot -> dockpilot measurement samples (controller.types).

    ATTITUDE            -> ImuSample (yaw rate, dock-frame sign: -yawspeed FRD); keeps yaw
    LOCAL_POSITION_NED  -> LocalPoseSample (north, east, yaw of the newest ATTITUDE) and
                           BodyVelocitySample (vx, vy rotated into the body by that yaw:
                           ArduPilot Rover sends no body velocity, VFR_HUD has no sign)
    WHEEL_DISTANCE      -> WheelDistanceSample (distance[0] left, distance[1] right)
    LANDING_TARGET      -> DockPoseSample (position_valid, MAV_FRAME_BODY_FRD only; x, y and
                           the yaw of q through controller.frames.body_frd_target_to_dock)
    SYS_STATUS, BATTERY_STATUS, HEARTBEAT -> VehicleStatus (battery, charging = charge_state
                           CHARGING, also the dock-contact signal), built by the link

The yaw rate comes from ATTITUDE.yawspeed (the autopilot's bias-corrected gyro), not from
SCALED_IMU/RAW_IMU zgyro (raw, uncorrected): fusing both would count one gyro twice.

Every decoded number is checked finite and in a plausible range; anything else is counted as
`implausible` and dropped, so a corrupted value cannot reach the estimator.

Vehicle times: ATTITUDE/LOCAL_POSITION_NED time_boot_ms and WHEEL_DISTANCE/LANDING_TARGET
time_usec are the autopilot's boot clock. VehicleClock maps it onto the controller's clock by
the smallest observed offset (receive time - vehicle time), the usual one-way estimate, which
gives LANDING_TARGET its latency (capture time -> now).
"""

from __future__ import annotations

import math
from typing import Any

from controller.frames import (
    DOCK_ORIGIN,
    body_frd_target_to_dock,
    frd_yaw_rate_to_dock,
    ned_velocity_to_body,
    quaternion_yaw_frd,
)
from controller.types import (
    BodyVelocitySample,
    DockPoseSample,
    ImuSample,
    LocalPoseSample,
    Pose2D,
    WheelDistanceSample,
)

MAV_FRAME_BODY_FRD = 12
MAX_SPEED_MPS = 20.0
"""Speeds beyond this are implausible for a docking ground vehicle [m/s]."""
MAX_RATE_RADPS = 20.0
MAX_POSITION_M = 1.0e5
MAX_TARGET_DISTANCE_M = 100.0
ATTITUDE_MAX_AGE_S = 0.25
"""LOCAL_POSITION_NED is rotated into the body only with an ATTITUDE at most this old [s]."""
UNIX_EPOCH_THRESHOLD_US = 1.0e15
"""time_usec above this is Unix time (after 2001), below it time since boot [us]."""
MAX_DOCK_LATENCY_S = 2.0


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class VehicleClock:
    """Maps a source's vehicle time [s] onto the controller's clock (min one-way offset)."""

    def __init__(self) -> None:
        self.offset_s = math.inf

    def observe(self, t_rx_s: float, t_vehicle_s: float) -> None:
        """Record one message received at t_rx_s [s] with vehicle time t_vehicle_s [s]."""
        off = t_rx_s - t_vehicle_s
        if off < self.offset_s:
            self.offset_s = off

    def to_local(self, t_vehicle_s: float) -> float:
        """Controller time [s] of a vehicle time [s] (nan before any observation)."""
        return t_vehicle_s + self.offset_s if math.isfinite(self.offset_s) else math.nan


class MavlinkDecoder:
    """Turns autopilot messages into samples; keeps the state a sample needs (yaw, clocks)."""

    def __init__(self, fiducial_dock: Pose2D = DOCK_ORIGIN,
                 unix_time_s: Any = None) -> None:
        """fiducial_dock: the LANDING_TARGET frame's pose in the dock frame; unix_time_s():
        Unix time now [s], used when a detector stamps LANDING_TARGET in Unix time."""
        self.fiducial_dock = fiducial_dock
        self._unix_time_s = unix_time_s
        self.yaw_ned_rad = math.nan
        self._yaw_t_s = -math.inf
        self.clock = VehicleClock()
        self.implausible = 0

    def attitude(self, m: Any, t_s: float) -> ImuSample | None:
        """ATTITUDE -> ImuSample(yaw rate CCW +); remembers yaw for LOCAL_POSITION_NED."""
        yaw, rate = m.yaw, m.yawspeed
        if not (_finite(yaw, rate) and abs(rate) <= MAX_RATE_RADPS and abs(yaw) <= 7.0):
            self.implausible += 1
            return None
        self.clock.observe(t_s, m.time_boot_ms * 1e-3)
        self.yaw_ned_rad = yaw
        self._yaw_t_s = t_s
        return ImuSample(t_s, frd_yaw_rate_to_dock(rate), 0.0, 0.0)

    def local_position(self, m: Any,
                       t_s: float) -> tuple[LocalPoseSample, BodyVelocitySample] | None:
        """LOCAL_POSITION_NED -> (LocalPoseSample, BodyVelocitySample), given a recent yaw."""
        if not (_finite(m.x, m.y, m.vx, m.vy) and abs(m.x) <= MAX_POSITION_M
                and abs(m.y) <= MAX_POSITION_M and math.hypot(m.vx, m.vy) <= MAX_SPEED_MPS):
            self.implausible += 1
            return None
        if t_s - self._yaw_t_s > ATTITUDE_MAX_AGE_S:
            return None
        t_v = m.time_boot_ms * 1e-3
        self.clock.observe(t_s, t_v)
        yaw = self.yaw_ned_rad
        v, vy_left = ned_velocity_to_body(m.vx, m.vy, yaw)
        return (LocalPoseSample(t_s, t_v, m.x, m.y, yaw),
                BodyVelocitySample(t_s, t_v, v, vy_left))

    def wheel_distance(self, m: Any, t_s: float) -> WheelDistanceSample | None:
        """WHEEL_DISTANCE (count >= 2) -> WheelDistanceSample(left = [0], right = [1])."""
        if m.count < 2:
            return None
        left, right = m.distance[0], m.distance[1]
        if not (_finite(left, right) and abs(left) <= 1e7 and abs(right) <= 1e7):
            self.implausible += 1
            return None
        t_v = m.time_usec * 1e-6
        self.clock.observe(t_s, t_v)
        return WheelDistanceSample(t_s, t_v, left, right)

    def landing_target(self, m: Any, t_s: float,
                       clock: VehicleClock | None = None) -> DockPoseSample | None:
        """LANDING_TARGET (body FRD) -> DockPoseSample, latency from its capture time.

        clock: the vehicle clock of the detector's time base (default: the autopilot's).
        """
        valid = getattr(m, "position_valid", 0) == 1
        frame = getattr(m, "frame", 0)
        if not valid:
            return DockPoseSample(t_s, 0.0, DOCK_ORIGIN, 0, False)
        if frame != MAV_FRAME_BODY_FRD:
            self.implausible += 1
            return None
        q = m.q
        if not (_finite(m.x, m.y, *q) and math.hypot(m.x, m.y) <= MAX_TARGET_DISTANCE_M
                and 0.5 <= q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] <= 1.5):
            self.implausible += 1
            return None
        latency = self._latency(m.time_usec, t_s, clock or self.clock)
        if latency is None:
            self.implausible += 1
            return None
        pose = body_frd_target_to_dock(m.x, m.y, quaternion_yaw_frd(*q), self.fiducial_dock)
        return DockPoseSample(t_s, latency, pose, 7, True)

    def _latency(self, time_usec: int, t_s: float, clock: VehicleClock) -> float | None:
        """Capture-to-now latency [s] of a time_usec stamp (Unix or boot time); None if absurd."""
        if time_usec == 0:  # not stamped: latency unknown, taken as none
            return 0.0
        if time_usec >= UNIX_EPOCH_THRESHOLD_US and self._unix_time_s is not None:
            latency = self._unix_time_s() - time_usec * 1e-6
        else:
            t_local = clock.to_local(time_usec * 1e-6)
            latency = t_s - t_local if math.isfinite(t_local) else 0.0
        if not -0.05 <= latency <= MAX_DOCK_LATENCY_S:
            return None
        return max(0.0, latency)
