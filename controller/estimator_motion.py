"""The process model of the dock estimator: the exact unicycle arc and its Jacobian F.

x += s cos(psi + h), y += s sin(psi + h), psi += omega dt with h = omega dt / 2 and the chord
s = v dt sin(h) / h (controller/estimator.py has the whole model).
"""

from __future__ import annotations

import math

from controller.angles import wrap_angle
from controller.ekf import GatedEkf

TICK_MODULO = 65536
_HALF_MODULO = TICK_MODULO // 2


def tick_delta(new_ticks: int, old_ticks: int) -> int:
    """Signed difference of two wrapping uint16 counters (modulo 65536, in [-32768, 32767])."""
    return ((int(new_ticks) - int(old_ticks) + _HALF_MODULO) % TICK_MODULO) - _HALF_MODULO


def predict_arc(ekf: GatedEkf, dt: float) -> tuple[float, float, float]:
    """Predict the filter over dt [s]: its state moved along the exact arc, P = F P F' + Q dt.

    F is the identity but for the pose rows' derivatives by psi, v and omega. Returns the arc
    (chord_m along psi + half_turn_rad, then turn_rad of heading) for the dead-reckoning track
    (a plain tuple: built every tick).
    """
    px, py, psi, v, w, _, _, _ = ekf.x.tolist()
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
    turn = w * dt
    ekf.predict_pose(dt, px + sc, py + ss, wrap_angle(psi + turn), -ss, sc, c * ds_dv,
                     sn * ds_dv, c * ds_dw - ss * 0.5 * dt, sn * ds_dw + sc * 0.5 * dt)
    return s, h, turn
