"""The autopilot's navigation estimate (ATTITUDE yaw, LOCAL_POSITION_NED): truth + drift + noise.

The local NED frame (x north, y east, z down; yaw clockwise from north) is related to the
dock frame (x into the dock, y left, yaw CCW; firmware_sim.plant) by the dock's pose in local
NED, a scenario parameter ([autopilot] dock_north_m, dock_east_m, dock_yaw_deg: the heading
of a vehicle docked on it). With a = -dock_yaw (the dock's x axis in the planar frame
north/west/up) a dock-frame pose (x, y, yaw) is at

    north = n_d + cos(a) x - sin(a) y,   east = e_d - (sin(a) x + cos(a) y),
    yaw_ned = wrap(dock_yaw - yaw)

(the inverse of controller.frames.ned_to_dock; firmware_sim keeps its own copy on purpose:
the plant must not share the controller's model). The estimate adds a random-walk drift
(position and yaw) and white noise, updated once per substep from the "ahrs" random source
(a fixed number of draws per update: telemetry rates never change the numbers).
"""

from __future__ import annotations

import math

from firmware_sim.plant import PlantState, wrap_angle
from firmware_sim.rng import RandomSource
from firmware_sim.scenario import AutopilotParams


def dock_pose_to_ned(ap: AutopilotParams, x_m: float, y_m: float,
                     yaw_rad: float) -> tuple[float, float, float]:
    """(north_m, east_m, yaw_ned_rad) of a dock-frame pose, by the dock's pose in local NED."""
    psi = math.radians(ap.dock_yaw_deg)
    c, s = math.cos(-psi), math.sin(-psi)
    north = ap.dock_north_m + c * x_m - s * y_m
    east = ap.dock_east_m - (s * x_m + c * y_m)
    return north, east, wrap_angle(psi - yaw_rad)


class Ahrs:
    """The autopilot's estimate: local NED position/velocity and yaw with drift and noise."""

    __slots__ = ("ap", "_rng", "_rw_pos", "_rw_yaw", "_pos_std", "_vel_std", "_yaw_std",
                 "drift_n_m", "drift_e_m", "drift_yaw_rad", "north_m", "east_m", "vn_mps",
                 "ve_mps", "yaw_ned_rad")

    def __init__(self, ap: AutopilotParams, h_s: float, rng: RandomSource) -> None:
        self.ap = ap
        self._rng = rng
        self._rw_pos = ap.pos_drift_rw_m_rt_s * math.sqrt(h_s)
        self._rw_yaw = math.radians(ap.yaw_drift_rw_deg_rt_s) * math.sqrt(h_s)
        self._pos_std = ap.pos_noise_std_m
        self._vel_std = ap.vel_noise_std_mps
        self._yaw_std = math.radians(ap.yaw_noise_std_deg)
        self.drift_n_m = self.drift_e_m = self.drift_yaw_rad = 0.0
        self.north_m = self.east_m = self.vn_mps = self.ve_mps = self.yaw_ned_rad = 0.0

    def update(self, s: PlantState) -> None:
        """New estimate from the true plant state (one substep of drift)."""
        n = self._rng.normals(8)
        self.drift_n_m += self._rw_pos * n[0]
        self.drift_e_m += self._rw_pos * n[1]
        self.drift_yaw_rad += self._rw_yaw * n[2]
        north, east, yaw = dock_pose_to_ned(self.ap, s.x_m, s.y_m, s.yaw_rad)
        self.north_m = north + self.drift_n_m + self._pos_std * n[3]
        self.east_m = east + self.drift_e_m + self._pos_std * n[4]
        self.vn_mps = s.v_mps * math.cos(yaw) + self._vel_std * n[5]
        self.ve_mps = s.v_mps * math.sin(yaw) + self._vel_std * n[6]
        self.yaw_ned_rad = wrap_angle(yaw + self.drift_yaw_rad + self._yaw_std * n[7])
