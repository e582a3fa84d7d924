"""Builders of the emulated Rover's outgoing MAVLink messages from its state (one per message).

Frames and units as ArduPilot sends them: ATTITUDE yaw in local NED (clockwise from north,
[-pi, pi)), yawspeed and SCALED_IMU/RAW_IMU zgyro body FRD (clockwise +); LOCAL_POSITION_NED
the autopilot's own estimate (firmware_sim.ahrs), sent once it has a position; WHEEL_DISTANCE
cumulative wheel distances [m] (left, right) from the encoder counts at the nominal radius;
BATTERY_STATUS charge_state CHARGING while docked and charging; LANDING_TARGET (built by
`landing_target`) the dock fiducial in the body FRD frame, origin at the reference point.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_sim.ahrs import Ahrs
from firmware_sim.autopilot import Autopilot, RoverMode
from firmware_sim.scenario import BatteryParams, VehicleParams
from firmware_sim.sensors import Battery, Encoders

G_MPS2 = 9.80665
SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_AHRS | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
           | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
FLIGHT_SW_VERSION = 0x040500FF
"""Reported as Rover 4.5.0 official (AUTOPILOT_VERSION.flight_sw_version)."""


def heartbeat(ap: Autopilot) -> Any:
    """HEARTBEAT: GROUND_ROVER / ARDUPILOTMEGA, base_mode flags, Rover custom_mode."""
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if ap.mode is RoverMode.GUIDED:
        base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    if ap.armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(ap.mode),
        status, 3)


def camera_heartbeat() -> Any:
    """HEARTBEAT of the dock camera component (MAV_TYPE_CAMERA, no autopilot)."""
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3)


def battery_percent(bp: BatteryParams, voltage_v: float) -> int:
    """Remaining charge [%] from the voltage (linear between empty_v and full_v)."""
    span = bp.full_v - bp.empty_v
    frac = (voltage_v - bp.empty_v) / span if span > 0.0 else 1.0
    return int(round(100.0 * min(max(frac, 0.0), 1.0)))


def sys_status(ap: Autopilot, voltage_v: float, percent: int, t_us: int) -> Any:
    """SYS_STATUS: sensors (AHRS healthy once there is a position), battery voltage and %."""
    health = SENSORS if ap.has_position(t_us) else SENSORS & ~mavlink.MAV_SYS_STATUS_AHRS
    return mavlink.MAVLink_sys_status_message(
        SENSORS, SENSORS, health, 200, min(int(voltage_v * 1000.0), 65535), -1, percent,
        0, 0, 0, 0, 0, 0, 0, 0, 0)


def battery_status(battery: Battery, voltage_v: float, charging: bool) -> Any:
    """BATTERY_STATUS: voltage, remaining %, charge_state (CHARGING when docked and charging)."""
    percent = battery_percent(battery.p, voltage_v)
    if charging:
        state = mavlink.MAV_BATTERY_CHARGE_STATE_CHARGING
    elif voltage_v < battery.low_v:
        state = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
    else:
        state = mavlink.MAV_BATTERY_CHARGE_STATE_OK
    cells = [min(int(voltage_v * 1000.0), 65534)] + [65535] * 9
    return mavlink.MAVLink_battery_status_message(
        0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LION, 32767, cells, -1, -1,
        -1, percent, 0, state, [0, 0, 0, 0], 0, 0)


def imu_fields(imu: tuple[float, float, float]) -> tuple[int, int, int, int]:
    """(xacc, yacc, zacc [mG], zgyro [mrad/s]) in body FRD from (yaw rate CCW, ax, ay left)."""
    yaw_rate, ax, ay = imu
    return (int(round(ax / G_MPS2 * 1000.0)), int(round(-ay / G_MPS2 * 1000.0)), -1000,
            int(round(-yaw_rate * 1000.0)))


def scaled_imu(t_boot_us: int, imu: tuple[float, float, float]) -> Any:
    """SCALED_IMU: accelerations [mG] and yaw rate [mrad/s] in body FRD."""
    xa, ya, za, zg = imu_fields(imu)
    return mavlink.MAVLink_scaled_imu_message(t_boot_us // 1000, xa, ya, za, 0, 0, zg, 0, 0, 0, 0)


def raw_imu(t_boot_us: int, imu: tuple[float, float, float]) -> Any:
    """RAW_IMU (ArduPilot fills it with the scaled values: mG, mrad/s)."""
    xa, ya, za, zg = imu_fields(imu)
    return mavlink.MAVLink_raw_imu_message(t_boot_us, xa, ya, za, 0, 0, zg, 0, 0, 0, 0, 0)


def attitude(t_boot_us: int, ahrs: Ahrs, imu: tuple[float, float, float]) -> Any:
    """ATTITUDE: yaw in local NED, yawspeed FRD (the gyro's rate, clockwise +)."""
    return mavlink.MAVLink_attitude_message(t_boot_us // 1000, 0.0, 0.0, ahrs.yaw_ned_rad,
                                            0.0, 0.0, -imu[0])


def local_position_ned(t_boot_us: int, ahrs: Ahrs) -> Any:
    """LOCAL_POSITION_NED: the autopilot's position/velocity estimate in its local frame."""
    return mavlink.MAVLink_local_position_ned_message(
        t_boot_us // 1000, ahrs.north_m, ahrs.east_m, 0.0, ahrs.vn_mps, ahrs.ve_mps, 0.0)


def vfr_hud(ahrs: Ahrs, ap: Autopilot, vp: VehicleParams) -> Any:
    """VFR_HUD: ground speed (no sign), heading [deg 0..359], throttle [%]."""
    speed = math.hypot(ahrs.vn_mps, ahrs.ve_mps)
    heading = int(math.degrees(ahrs.yaw_ned_rad)) % 360
    peak = max(abs(ap.setpoint_left_mps), abs(ap.setpoint_right_mps))
    throttle = int(round(100.0 * peak / vp.max_wheel_speed_mps))
    return mavlink.MAVLink_vfr_hud_message(speed, speed, heading, throttle, 0.0, 0.0)


def wheel_distance(t_boot_us: int, encoders: Encoders, s: Any, vp: VehicleParams) -> Any:
    """WHEEL_DISTANCE: cumulative (left, right) distances [m] from the encoder counts."""
    left, right = encoders.raw_counts(s)
    k = 2.0 * math.pi * vp.wheel_radius_m / vp.ticks_per_rev
    return mavlink.MAVLink_wheel_distance_message(t_boot_us, 2,
                                                  [left * k, right * k] + [0.0] * 14)


def autopilot_version(system_id: int) -> Any:
    """AUTOPILOT_VERSION: capabilities (MAVLink 2, guided targets, COMMAND_INT)."""
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
        system_id, [0] * 18)


def landing_target(t_image_boot_us: int, x_m: float, y_m: float, yaw_rad: float,
                   fiducial_x_m: float) -> Any:
    """LANDING_TARGET of the fiducial (at (fiducial_x_m, 0) in the dock frame, dock axes)
    seen from a measured reference-point pose (x_m, y_m, yaw_rad) in the dock frame.

    x, y, z: the fiducial in body FRD [m]; q = (w, x, y, z) its orientation in body FRD (a yaw
    of +yaw_rad about z down: the dock's x axis is yaw_rad clockwise of the body's, seen from
    above); angle_x/angle_y the bearing/elevation [rad], distance [m].
    """
    dx, dy = fiducial_x_m - x_m, -y_m
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    fwd = c * dx + s * dy
    left = -s * dx + c * dy
    right = -left
    half = 0.5 * yaw_rad
    q = [math.cos(half), 0.0, 0.0, math.sin(half)]
    return mavlink.MAVLink_landing_target_message(
        t_image_boot_us, 0, mavlink.MAV_FRAME_BODY_FRD, math.atan2(right, fwd), 0.0,
        math.hypot(fwd, right), 0.0, 0.0, fwd, right, 0.0, q,
        mavlink.LANDING_TARGET_TYPE_VISION_FIDUCIAL, 1)
