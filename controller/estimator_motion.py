"""The process model of the dock estimator: the exact unicycle arc and its Jacobian F.

x += s cos(psi + h), y += s sin(psi + h), psi += omega dt with h = omega dt / 2 and the chord
s = v dt sin(h) / h (controller/estimator.py has the whole model).
"""

from __future__ import annotations

import math

import numpy as np

from controller.angles import wrap_angle
from controller.ekf import IPSI, IV, IW, IX, IY

TICK_MODULO = 65536
_HALF_MODULO = TICK_MODULO // 2


def tick_delta(new_ticks: int, old_ticks: int) -> int:
    """Signed difference of two wrapping uint16 counters (modulo 65536, in [-32768, 32767])."""
    return ((int(new_ticks) - int(old_ticks) + _HALF_MODULO) % TICK_MODULO) - _HALF_MODULO


def predict_arc(x: np.ndarray, F: np.ndarray, dt: float) -> tuple[float, float, float]:
    """Move state x along the exact arc over dt [s] in place and write the Jacobian F.

    F is the identity but for the pose rows' derivatives by psi, v and omega. Returns the arc
    (chord_m along psi + half_turn_rad, then turn_rad of heading) for the dead-reckoning track
    (a plain tuple: built every tick).
    """
    px, py, psi, v, w, _, _, _ = x.tolist()
    h = 0.5 * w * dt
    if abs(h) < 1e-4:
        sinc = 1.0 - h * h / 6.0
        dsinc = -h / 3.0
    else:
        sh = math.sin(h)
        sinc = sh / h
        dsinc = (h * math.cos(h) - sh) / (h * h)
    s = v * dt * sinc
    ds_dv = dt * sinc
    ds_dw = v * dt * dsinc * 0.5 * dt
    phi = psi + h
    c = math.cos(phi)
    sn = math.sin(phi)
    sc = s * c
    ss = s * sn
    F[IX, IPSI] = -ss
    F[IX, IV] = c * ds_dv
    F[IX, IW] = c * ds_dw - ss * 0.5 * dt
    F[IY, IPSI] = sc
    F[IY, IV] = sn * ds_dv
    F[IY, IW] = sn * ds_dw + sc * 0.5 * dt
    F[IPSI, IW] = dt
    x[IX] = px + sc
    x[IY] = py + ss
    x[IPSI] = wrap_angle(psi + w * dt)
    return s, h, w * dt
