"""Values that cross a seam: immutable NamedTuples in SI units (m, s, rad, m/s, rad/s).

Frames: `_dock` fields are in the dock frame, which is also the goal frame of
THEORY.md 5.7.7: its origin is where the vehicle's reference point (centre of
the wheel axle for a differential drive, rear axle for a car) sits when fully
docked, its x axis points *into* the dock (the heading of a docked vehicle), z
up. A docked vehicle is at (0, 0, yaw 0); it approaches from x < 0; the
staging pose is (-0.7, 0, 0) by default.

              y_dock
                ^
   staging      |
   (-0.7,0) o---+----> x_dock  |#| dock (contact plate just ahead of x = 0)
                |

Times: `t_s` is the receive time on the controller's Clock; `t_vehicle_s`
is the vehicle's own sample time (already unwrapped by the bridge).
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import IntEnum
from types import MappingProxyType
from typing import NamedTuple


class DriveMode(IntEnum):
    """Mode field of every command frame."""

    IDLE = 0
    DRIVE = 1
    ESTOP = 2


class VehicleState(IntEnum):
    """State reported by the vehicle firmware in its status frame."""

    OK = 0
    WATCHDOG = 1
    ESTOP = 2
    FAULT = 3


class Phase(IntEnum):
    """Docking mission phase (reported in the controller heartbeat)."""

    IDLE = 0
    NAVIGATE = 1
    WAIT_DETECTION = 2
    FINAL_APPROACH = 3
    DOCKED = 4
    UNDOCK = 5
    RETRY = 6
    ABORTED = 7
    SAFE_STOP = 8


# --------------------------------------------------------------------------- geometry
class Pose2D(NamedTuple):
    """Planar pose: position x_m, y_m [m] and heading yaw_rad [rad, wrapped to [-pi, pi)]."""

    x_m: float
    y_m: float
    yaw_rad: float


class Twist(NamedTuple):
    """Body velocity: forward speed v_mps [m/s] and yaw rate omega_radps [rad/s, CCW +]."""

    v_mps: float
    omega_radps: float


class WheelSpeeds(NamedTuple):
    """Differential-drive wheel rim speeds [m/s], forward positive."""

    left_mps: float
    right_mps: float


class AckermannSetpoint(NamedTuple):
    """Car-like actuation: longitudinal setpoint and front steering angle steer_rad [rad, left +].

    `longitudinal` is a speed [m/s] when `is_speed` is True, else a throttle force [N].
    """

    longitudinal: float
    steer_rad: float
    is_speed: bool = True


# --------------------------------------------------------------------------- commands
class DiffDriveCommand(NamedTuple):
    """Controller -> vehicle wheel-speed command [m/s] with a drive mode."""

    mode: DriveMode
    left_mps: float
    right_mps: float


class AckermannCommand(NamedTuple):
    """Controller -> vehicle throttle/speed + steering command.

    longitudinal: speed setpoint [m/s] if is_speed else throttle force [N];
    steer_rad: front steering angle [rad, left +].
    """

    mode: DriveMode
    longitudinal: float
    steer_rad: float
    is_speed: bool = True


class TwistCommand(NamedTuple):
    """Controller -> autopilot body-frame twist: forward speed v_mps [m/s, reverse -] and yaw
    rate omega_radps [rad/s, CCW + seen from above, i.e. dock-frame z up]; the autopilot closes
    its own wheel/steering loops (MAVLink vehicles)."""

    mode: DriveMode
    v_mps: float
    omega_radps: float


Command = DiffDriveCommand | AckermannCommand | TwistCommand


class ControllerHeartbeat(NamedTuple):
    """Controller -> vehicle liveness: mission phase, fault code, watchdog-clear request."""

    phase: Phase
    fault_code: int = 0
    clear_watchdog: bool = False


# --------------------------------------------------------------------------- measurements
class WheelOdometry(NamedTuple):
    """Raw wrapping encoder counters sampled at vehicle time t_vehicle_s [s]; t_s = rx time [s]."""

    t_s: float
    t_vehicle_s: float
    left_ticks: int
    right_ticks: int


class ImuSample(NamedTuple):
    """Gyro yaw rate [rad/s, CCW +] and body accelerations [m/s^2]; t_s = receive time [s]."""

    t_s: float
    yaw_rate_radps: float
    accel_x_mps2: float
    accel_y_mps2: float


class DockPoseSample(NamedTuple):
    """Vehicle pose in the dock frame seen by the dock sensor.

    t_s: receive time [s]; latency_s: how long before t_s the image was taken [s];
    quality: 0 (worst) .. 7 (best); valid False means "dock not in view" (pose fields meaningless).
    """

    t_s: float
    latency_s: float
    pose_dock: Pose2D
    quality: int
    valid: bool


class SteeringFeedback(NamedTuple):
    """Measured front steering angle steer_rad [rad, left +]; t_s = receive time [s]."""

    t_s: float
    steer_rad: float


class BodyVelocitySample(NamedTuple):
    """Autopilot's body-frame velocity estimate: forward v_mps [m/s], lateral vy_left_mps
    [m/s, left +]; t_s = receive time [s], t_vehicle_s = the autopilot's sample time [s]."""

    t_s: float
    t_vehicle_s: float
    v_mps: float
    vy_left_mps: float


class LocalPoseSample(NamedTuple):
    """Autopilot's own position estimate in its local NED frame: north_m, east_m [m] and
    yaw_ned_rad [rad, clockwise from north]; t_s = receive time [s], t_vehicle_s = the
    autopilot's sample time [s]. The controller turns it into the dock frame with the dock's
    local pose (controller.frames); it is a slow navigation prior, not a docking sensor."""

    t_s: float
    t_vehicle_s: float
    north_m: float
    east_m: float
    yaw_ned_rad: float


class WheelDistanceSample(NamedTuple):
    """Cumulative distance travelled by each wheel [m, forward +] since the autopilot booted
    (MAVLink WHEEL_DISTANCE); t_s = receive time [s], t_vehicle_s = sample time [s]."""

    t_s: float
    t_vehicle_s: float
    left_m: float
    right_m: float


class VehicleStatus(NamedTuple):
    """Vehicle firmware status: state, dock contact, charging, battery [V], error bit flags;
    battery_low: the vehicle says its battery is low (CAN: ErrorFlags.LOW_BATTERY; MAVLink:
    BATTERY_STATUS charge_state LOW or worse)."""

    t_s: float
    state: VehicleState
    dock_contact: bool
    charging: bool
    battery_v: float
    error_flags: int
    battery_low: bool = False


class LinkHealth(NamedTuple):
    """Counters a link keeps: frames by E2E class, TX errors, and whether the link is up."""

    up: bool = True
    rx_ok: int = 0
    rx_rejected: int = 0
    tx_ok: int = 0
    tx_errors: int = 0
    detail: str = ""


class Measurements(NamedTuple):
    """Everything a link delivered since the previous read, oldest first, plus freshness.

    ages_s maps a stream name (STREAMS) to the age [s] of its newest valid frame at read time
    (inf if never received; a stream the link does not carry may be absent). CAN vehicles
    deliver odometry/imu/dock_pose/steering/status; an autopilot (MAVLink) delivers imu (yaw
    rate), body_velocity, local_pose, wheel_distance (with encoders), dock_pose and status.
    """

    t_s: float
    odometry: tuple[WheelOdometry, ...] = ()
    imu: tuple[ImuSample, ...] = ()
    dock_pose: tuple[DockPoseSample, ...] = ()
    steering: tuple[SteeringFeedback, ...] = ()
    status: tuple[VehicleStatus, ...] = ()
    ages_s: Mapping[str, float] = MappingProxyType({})
    health: LinkHealth = LinkHealth()
    body_velocity: tuple[BodyVelocitySample, ...] = ()
    local_pose: tuple[LocalPoseSample, ...] = ()
    wheel_distance: tuple[WheelDistanceSample, ...] = ()


STREAMS = ("odometry", "imu", "dock_pose", "steering", "status", "body_velocity", "local_pose",
           "wheel_distance")
"""Names of the measurement streams, as used in Measurements.ages_s."""
