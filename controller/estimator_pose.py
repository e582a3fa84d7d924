"""Pose updates of the dock estimator: the latency-compensated dock pose and the autopilot's
local pose (a slow navigation prior), initialisation and re-initialisation of the pose.

The measurement models and their noise are in controller/estimator.py.
"""

from __future__ import annotations

import math

import numpy as np

from controller.angles import wrap_angle
from controller.ekf import IPSI, IX, IY, NX, GatedEkf
from controller.estimator_health import Counters, StreamClock
from controller.estimator_params import EstimatorParams
from controller.estimator_track import DeadReckoningTrack, TrackPose
from controller.frames import DockNed, ned_to_dock
from controller.types import DockPoseSample, LocalPoseSample, Pose2D

Variances = tuple[float, float, float]


class PoseFixes:
    """Applies dock poses and local poses; knows whether (and since when) the pose is known."""

    def __init__(self, p: EstimatorParams, ekf: GatedEkf, track: DeadReckoningTrack,
                 clock: StreamClock, counts: Counters) -> None:
        """Constant Jacobians and gates from the parameters; pose unknown."""
        self.p, self.ekf, self.track, self.clock, self.counts = p, ekf, track, clock, counts
        self._chi2_3 = p.chi2(3)
        self.H_dock = np.zeros((3, NX))
        self.H_dock[0, IX] = self.H_dock[1, IY] = self.H_dock[2, IPSI] = 1.0
        self.H_local = self.H_dock.copy()
        xy, yaw = p.local_pose_xy_std_m**2, p.local_pose_yaw_std_rad**2
        self.r_local = (xy, xy, yaw)
        self.dock_ned: DockNed | None = None
        self.reset()

    def reset(self) -> None:
        """Pose unknown, no dock pose accepted, NIS statistics empty."""
        self.initialised = False
        self.dock_streak = 0
        self.last_dock_accept_t = -math.inf
        self.last_reinit_t = -math.inf
        self.nis_last = math.nan
        self._nis_sum = 0.0
        self._nis_count = 0
        self.nis_mean = math.nan
        """Mean NIS of the accepted dock poses (nan before the first)."""
        self._dock_reject_run = 0
        self._local_reject_run = 0

    def set_pose(self, x_m: float, y_m: float, yaw_rad: float, var: Variances) -> None:
        """Set x, y, psi with independent variances var; forget their correlations."""
        x = self.ekf.x
        x[IX] = x_m
        x[IY] = y_m
        x[IPSI] = wrap_angle(yaw_rad)
        self.ekf.reset_block(IX, IPSI, var)
        self.initialised = True
        self._dock_reject_run = 0

    # ------------------------------------------------------------------ dock pose
    def _dock_noise(self, sample: DockPoseSample, latency_s: float) -> Variances:
        """R of a dock pose: quality-inflated sensor noise plus the slip over the latency."""
        p = self.p
        inflation = p.dock_quality_var_factor ** (7 - min(max(sample.quality, 0), 7))
        r_xy = p.dock_xy_std_m**2 * inflation + p.pos_noise_m_rths**2 * latency_s
        return r_xy, r_xy, p.dock_yaw_std_rad**2 * inflation + p.yaw_noise_rad_rths**2 * latency_s

    def _usable(self, sample: DockPoseSample) -> bool:
        """Book an invalid or low-quality dock pose; True if the sample can be used."""
        pose = sample.pose_dock
        if not (sample.valid and math.isfinite(pose.x_m) and math.isfinite(pose.y_m)
                and math.isfinite(pose.yaw_rad) and math.isfinite(sample.latency_s)):
            self.counts.dock_invalid += 1
            self.dock_streak = 0
            return False
        if sample.quality < self.p.dock_min_quality:
            self.counts.dock_low_quality += 1
            return False
        return True

    def dock_pose(self, sample: DockPoseSample, t_now_s: float) -> bool:
        """Latency-compensated dock pose update (or initialisation) at filter time t_now_s."""
        if not self._usable(sample):
            return False
        p = self.p
        latency = min(max(sample.latency_s, 0.0), p.max_latency_s) if p.compensate_latency else 0.0
        past = self.track.at(t_now_s - latency)
        if past is None:
            self.counts.dock_too_old += 1
            return False
        self.clock.seen("dock_pose", sample.t_s)
        if sample.t_s - self.last_dock_accept_t > p.max_age_dock_pose_s:
            self.dock_streak = 0
        motion = self.track.motion_since(past)
        r = self._dock_noise(sample, latency)
        if not self.initialised:
            self._init_from_dock(sample.pose_dock, motion, r, t_now_s)
            return True
        ok, nis = self._dock_update(sample.pose_dock, motion, r)
        self.nis_last = nis
        if ok:
            self._accept_dock(sample.t_s, nis)
            return True
        self.counts.outliers_rejected += 1
        self._dock_reject_run += 1
        if self._dock_reject_run >= p.reinit_after_rejections:
            # the run was the filter disagreeing with the camera, not outliers
            self.counts.outliers_rejected -= self._dock_reject_run
            self.counts.reinitialisations += 1
            self.last_reinit_t = sample.t_s  # a recovery (reported), not a fault
            self._init_from_dock(sample.pose_dock, motion, r, t_now_s)
        return False

    def _dock_update(self, pose: Pose2D, motion: TrackPose, r: Variances) -> tuple[bool, float]:
        """pose(t - latency) = pose(t) (-) D as a gated update; (accepted, nis)."""
        ddx, ddy, dpsi = motion
        x = self.ekf.x
        a = x.item(IPSI) - dpsi  # heading at t - latency
        ca = math.cos(a)
        sa = math.sin(a)
        ax = ca * ddx - sa * ddy
        ay = sa * ddx + ca * ddy
        H = self.H_dock
        H[0, IPSI] = ay
        H[1, IPSI] = -ax
        y = (pose.x_m - (x.item(IX) - ax), pose.y_m - (x.item(IY) - ay),
             wrap_angle(pose.yaw_rad - wrap_angle(a)))
        return self.ekf.gated_update(H, y, r, self._chi2_3)

    def _init_from_dock(self, pose: Pose2D, motion: TrackPose, var: Variances,
                        t_s: float) -> None:
        """Initialise x, y, psi from a dock pose at t - latency composed with the motion D."""
        ddx, ddy, dpsi = motion
        c = math.cos(pose.yaw_rad)
        s = math.sin(pose.yaw_rad)
        self.set_pose(pose.x_m + c * ddx - s * ddy, pose.y_m + s * ddx + c * ddy,
                      pose.yaw_rad + dpsi, var)
        self._accept_dock(t_s, math.nan)

    def _accept_dock(self, t_s: float, nis: float) -> None:
        """Book an accepted dock pose received at t_s [s] with its NIS (nan: initialisation)."""
        self.counts.dock_updates += 1
        self.dock_streak += 1
        self._dock_reject_run = 0
        self.last_dock_accept_t = t_s
        if math.isfinite(nis):
            self._nis_sum += nis
            self._nis_count += 1
            self.nis_mean = self._nis_sum / self._nis_count

    # ------------------------------------------------------------------ local pose
    def local_pose(self, sample: LocalPoseSample) -> bool:
        """Autopilot local pose (NED) as a gated navigation prior; True if applied.

        Ignored without the dock's local pose (set_dock_ned) and for local_pose_holdoff_s after
        an accepted dock pose; initialises the pose when nothing else has; a run of
        reinit_after_rejections rejected samples re-initialises from it while no dock pose is
        recent (a prior that drifted).
        """
        self.clock.seen("local_pose", sample.t_s)
        dock = self.dock_ned
        if dock is None or sample.t_s - self.last_dock_accept_t <= self.p.local_pose_holdoff_s:
            return False
        pose = ned_to_dock(dock, sample.north_m, sample.east_m, sample.yaw_ned_rad)
        if not (math.isfinite(pose.x_m) and math.isfinite(pose.y_m)
                and math.isfinite(pose.yaw_rad)):
            self.counts.local_pose_rejected += 1
            return False
        if not self.initialised:
            self.set_pose(pose.x_m, pose.y_m, pose.yaw_rad, self.r_local)
            self.counts.local_pose_updates += 1
            return True
        x = self.ekf.x
        y = (pose.x_m - x.item(IX), pose.y_m - x.item(IY),
             wrap_angle(pose.yaw_rad - x.item(IPSI)))
        ok, _ = self.ekf.gated_update(self.H_local, y, self.r_local, self._chi2_3)
        if ok:
            self.counts.local_pose_updates += 1
            self._local_reject_run = 0
            return True
        self.counts.local_pose_rejected += 1
        self._local_reject_run += 1
        if self._local_reject_run >= self.p.reinit_after_rejections:
            self._local_reject_run = 0
            self.counts.reinitialisations += 1
            self.last_reinit_t = sample.t_s
            self.set_pose(pose.x_m, pose.y_m, pose.yaw_rad, self.r_local)
        return False
