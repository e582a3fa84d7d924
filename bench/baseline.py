"""The compute baseline of the suite: one bare filterpy EKF predict + update, 8 states, 3 rows.

A tick of dockpilot's controller is, at its heart, one Kalman filter step plus the geometry
around it; a bare filterpy ExtendedKalmanFilter step of the same size, timed in the same
process, is the yardstick that scales with the machine (and with its load) like the controller
does. The figures of bench_tick are ratios to this baseline.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

DIM_X = 8
"""States of the baseline filter (as the docking estimator's state)."""
DIM_Z = 3
"""Measurement rows of the baseline update (a dock pose: x, y, yaw)."""


def ekf_step() -> Callable[[], None]:
    """A callable doing one ExtendedKalmanFilter.predict() + update(z) of 8 states, 3 rows."""
    ekf = ExtendedKalmanFilter(dim_x=DIM_X, dim_z=DIM_Z)
    ekf.x = np.linspace(0.1, 0.8, DIM_X)
    ekf.F = np.eye(DIM_X) + 0.01 * np.eye(DIM_X, k=1)
    ekf.Q = 1e-4 * np.eye(DIM_X)
    ekf.R = 1e-3 * np.eye(DIM_Z)
    ekf.P = 0.1 * np.eye(DIM_X)
    H = np.zeros((DIM_Z, DIM_X))
    H[0, 0] = H[1, 1] = H[2, 2] = 1.0
    z = np.array([0.1, 0.2, 0.3])

    def h_jacobian(x: np.ndarray) -> np.ndarray:
        return H

    def hx(x: np.ndarray) -> np.ndarray:
        return H @ x

    def step() -> None:
        ekf.predict()
        ekf.update(z, h_jacobian, hx)

    return step
