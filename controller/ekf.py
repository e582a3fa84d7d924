"""The filter equations of the dock estimator: EKF predict and gated update on numpy arrays.

State indices (controller/estimator.py has the model): x = [x, y, psi, v, omega, bias, c, d].

    predict   x = f(x) (the caller writes it),  P = F P F' + Q dt = [F, Q dt] [P F' ; I]
              (Q diagonal, Q dt kept until dt changes: two products, no separate sum)
    update    y = z - h(x),  S = H P H' + R  (R diagonal),  NIS = y' S^-1 y
              gate: only if NIS <= chi2:  K = P H' S^-1,  x += K y,  P -= K H P

The arrays are held here (x, P, F, Q and the work arrays of each measurement size m = 1..3,
allocated once); S^-1 of the m x m S is written out in closed form (`inverse_spd`), which for
m <= 3 is a few multiplications where a general inverse is a library call; small matrices are
flat row-major lists, so that [S^-1 ; (S^-1 y)'] reaches numpy in one write. P -= K H P equals
filterpy's Joseph form (I - KH) P (I - KH)' + K R K' for the optimal K up to rounding (a test
checks it against filterpy's ExtendedKalmanFilter.update).

`joint_update` applies a leading block of rows (odometry, a speed) and one trailing row (the
gyro) as one update when each passes its own gate, the trailing row's gated conditioned on the
leading block exactly as a sequential update would gate it: bordering the block's inverse by
the row (`border_inverse`) gives the joint inverse and the row's conditional NIS y_c^2 / s_c
(the joint NIS minus the block's) at once. The same linear update as two sequential ones, for
one update's work.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Callable

import numpy as np

from controller.angles import wrap_angle

IX, IY, IPSI, IV, IW, IB, IC, ID = range(8)
NX = 8
"""State dimension."""

Rows = list[list[float]]
"""A small matrix as a list of rows (H P H' from numpy's tolist)."""
Flat = list[float]
"""A small m x m matrix as one row-major list of m * m floats (written to numpy in one call)."""


def element_writer(a: np.ndarray, first: tuple[int, ...], n: int) -> Callable[..., None]:
    """A callable writing its n float arguments into n consecutive elements (row-major, from
    index first) of the C-contiguous float64 array a: one C call (struct into a's memory) where
    element assignments are n numpy calls."""
    if a.dtype != np.float64 or not a.flags.c_contiguous:
        raise ValueError(f"array {a.dtype} {a.shape}: expected a C-contiguous float64 array")
    start = int(np.ravel_multi_index(first, a.shape))
    if not 0 < n <= a.size - start:
        raise ValueError(f"n={n}: expected 1..{a.size - start} elements from index {first}")
    return functools.partial(struct.Struct(f"{n}d").pack_into, memoryview(a).cast("B"),
                             start * a.itemsize)


def inverse_spd(S: Rows, r: tuple[float, ...]) -> Flat | None:
    """Inverse (row-major) of the symmetric m x m matrix S + diag(r), m = len(r) = 1..3 (S may
    be larger: its leading m x m block is used); None if not positive definite."""
    m = len(r)
    a = S[0][0] + r[0]
    if m == 1:
        return [1.0 / a] if a > 0.0 else None
    b = 0.5 * (S[0][1] + S[1][0])
    d = S[1][1] + r[1]
    if m == 2:
        det = a * d - b * b
        if not (a > 0.0 and det > 0.0):
            return None
        return [d / det, -b / det, -b / det, a / det]
    c = 0.5 * (S[0][2] + S[2][0])
    e = 0.5 * (S[1][2] + S[2][1])
    f = S[2][2] + r[2]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    if not (a > 0.0 and c22 > 0.0 and det > 0.0):  # leading minors: positive definite
        return None
    i = 1.0 / det
    c01 *= i
    c02 *= i
    c12 = (b * c - a * e) * i
    return [c00 * i, c01, c02, c01, (a * f - c * c) * i, c12, c02, c12, c22 * i]


def solve(Si: Flat, y: tuple[float, ...]) -> tuple[list[float], float]:
    """(S^-1 y, y' S^-1 y) for S^-1 = Si (row-major) of size len(y) = 1..3: the gain's
    right-hand side and the NIS."""
    if len(y) == 1:
        w0 = Si[0] * y[0]
        return [w0], y[0] * w0
    if len(y) == 2:
        y0, y1 = y
        a, b, c, d = Si
        w0, w1 = a * y0 + b * y1, c * y0 + d * y1
        return [w0, w1], y0 * w0 + y1 * w1
    y0, y1, y2 = y
    a, b, c, d, e, f, g, h, i = Si
    w0, w1, w2 = a * y0 + b * y1 + c * y2, d * y0 + e * y1 + f * y2, g * y0 + h * y1 + i * y2
    return [w0, w1, w2], y0 * w0 + y1 * w1 + y2 * w2


def border_inverse(Si: Flat, Si_y: list[float], col: list[float], s_last: float,
                   y_last: float) -> tuple[Flat, list[float], float] | None:
    """Bordering of an n x n inverse by one row (n = len(col) = 1..3): from Si = S^-1
    (row-major) and Si_y = S^-1 y, the (n+1) x (n+1) inverse and S^-1 y of [[S, col],
    [col', s_last]] with innovation y_last appended, and that row's NIS conditioned on the n
    rows (what a sequential update would gate it by); None if s_c <= 0.

        b = S^-1 col,  s_c = s_last - col' b,  y_c = y_last - col' S^-1 y,  NIS_c = y_c^2 / s_c
        inverse = [[S^-1 + b b' / s_c, -b / s_c], [-b' / s_c, 1 / s_c]]
    """
    n = len(col)
    if n == 1:
        (a00,), (c0,), (w0,) = Si, col, Si_y
        b0 = a00 * c0
        s_c = s_last - c0 * b0
        if not s_c > 0.0:
            return None
        g = 1.0 / s_c
        y_c = y_last - c0 * w0
        w = y_c * g
        g0 = b0 * g
        return [a00 + b0 * g0, -g0, -g0, g], [w0 - b0 * w, w], y_c * w
    if n == 2:
        (a00, a01, a10, a11), (c0, c1), (w0, w1) = Si, col, Si_y
        b0 = a00 * c0 + a01 * c1
        b1 = a10 * c0 + a11 * c1
        s_c = s_last - (c0 * b0 + c1 * b1)
        if not s_c > 0.0:
            return None
        g = 1.0 / s_c
        y_c = y_last - (c0 * w0 + c1 * w1)
        w = y_c * g
        g0, g1 = b0 * g, b1 * g
        return ([a00 + b0 * g0, a01 + b0 * g1, -g0,
                 a10 + b1 * g0, a11 + b1 * g1, -g1,
                 -g0, -g1, g], [w0 - b0 * w, w1 - b1 * w, w], y_c * w)
    (a00, a01, a02, a10, a11, a12, a20, a21, a22), (c0, c1, c2), (w0, w1, w2) = Si, col, Si_y
    b0 = a00 * c0 + a01 * c1 + a02 * c2
    b1 = a10 * c0 + a11 * c1 + a12 * c2
    b2 = a20 * c0 + a21 * c1 + a22 * c2
    s_c = s_last - (c0 * b0 + c1 * b1 + c2 * b2)
    if not s_c > 0.0:
        return None
    g = 1.0 / s_c
    y_c = y_last - (c0 * w0 + c1 * w1 + c2 * w2)
    w = y_c * g
    g0, g1, g2 = b0 * g, b1 * g, b2 * g
    return ([a00 + b0 * g0, a01 + b0 * g1, a02 + b0 * g2, -g0,
             a10 + b1 * g0, a11 + b1 * g1, a12 + b1 * g2, -g1,
             a20 + b2 * g0, a21 + b2 * g1, a22 + b2 * g2, -g2,
             -g0, -g1, -g2, g], [w0 - b0 * w, w1 - b1 * w, w2 - b2 * w, w], y_c * w)


class _UpdateWork:
    """Work arrays of an m-row update, allocated once."""

    __slots__ = ("HP", "HPt", "HP_lead", "S", "G", "write_G", "KtKy", "K", "Ky")

    def __init__(self, m: int) -> None:
        """Arrays for m measurement rows."""
        self.HP = np.zeros((m, NX))  # H P  (= (P H')', P symmetric)
        self.HPt = self.HP.T  # (H P)' = P H' (a view)
        self.HP_lead = self.HP[:m - 1]  # H P of all rows but the last (a view)
        self.S = np.zeros((m, m))  # H P H' (without R)
        self.G = np.zeros((m + 1, m))  # [S^-1 ; (S^-1 y)']
        # G from (m + 1) * m Python floats in one write per update (struct writes a list of
        # floats about twice as fast as numpy's sequence assignment)
        self.write_G = element_writer(self.G, (0, 0), (m + 1) * m)
        self.KtKy = np.zeros((m + 1, NX))  # G H P = [K' ; (K y)']
        self.K = self.KtKy[:m].T  # K (NX x m, a view)
        self.Ky = self.KtKy[m]  # K y (a view)


class GatedEkf:
    """x (NX,), P (NX, NX), F and Q of an EKF with a chi-square gate on every update."""

    def __init__(self, q_density: np.ndarray) -> None:
        """q_density: diagonal of the process noise density Q (Q dt is the noise over dt)."""
        self.x = np.zeros(NX)
        self.P = np.zeros((NX, NX))
        # predict as two products: F P F' + Q dt = [F, Q dt] [P F' ; I], the Jacobian held
        # transposed under Q dt ([F' ; Q dt], contiguous: both products take BLAS's fast path)
        self._Ft_Qdt = np.zeros((2 * NX, NX))  # [F' ; Q dt]
        self._Ft = self._Ft_Qdt[:NX]  # F' (a view)
        # the arc's Jacobian entries: F' rows psi, v, omega from (psi, x) to (omega, psi)
        self._write_arc_jacobian = element_writer(self._Ft, (IPSI, IX), 3 * NX - 5)
        self.F = self._Ft.T  # the Jacobian F (a view)
        self.F[...] = np.eye(NX)
        self._Qdt_diagonal = self._Ft_Qdt.reshape(2 * NX * NX)[NX * NX::NX + 1]  # a view
        self._F_Qdt = self._Ft_Qdt.T  # [F, Q dt] (a view)
        self._PFt_I = np.zeros((2 * NX, NX))  # [P F' ; I]
        self._PFt_I[NX:] = np.eye(NX)
        self._PFt = self._PFt_I[:NX]  # a view
        self._q_density = np.array(q_density, dtype=float)
        self._q_dt = 0.0  # the dt of the Q held (0: none yet)
        self._write_pose = element_writer(self.x, (IX,), 3)  # x, y, psi
        self._P_elements = self.P.reshape(NX * NX)  # a view: read by finite()
        self.P_diagonal = self._P_elements[::NX + 1]  # the variances (a view)
        self._ones = np.ones(NX * NX)
        self._KHP = np.zeros((NX, NX))
        self._work = {m: _UpdateWork(m) for m in (1, 2, 3, 4)}

    def predict(self, dt: float) -> None:
        """P = F P F' + Q dt (the caller has written x = f(x) and the Jacobian F)."""
        if dt != self._q_dt:
            np.multiply(self._q_density, dt, out=self._Qdt_diagonal)
            self._q_dt = dt
        P = self.P
        P.dot(self._Ft, out=self._PFt)
        self._F_Qdt.dot(self._PFt_I, out=P)

    def predict_pose(self, dt: float, x_m: float, y_m: float, psi_rad: float, dx_dpsi: float,
                     dy_dpsi: float, dx_dv: float, dy_dv: float, dx_domega: float,
                     dy_domega: float) -> None:
        """Predict over dt [s] with a motion that moves only the pose: x, y, psi are written
        into x, their derivatives by psi, v, omega (and dpsi/domega = dt) into F (the rest of
        F stays the identity), then P = F P F' + Q dt. One write each for x and F."""
        self._write_pose(x_m, y_m, psi_rad)
        self._write_arc_jacobian(dx_dpsi, dy_dpsi, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                 dx_dv, dy_dv, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0,
                                 dx_domega, dy_domega, dt)
        self.predict(dt)

    def _hph(self, H: np.ndarray) -> Rows:
        """H P into the work array of that m; returns H P H' (m x m, without R)."""
        w = self._work[H.shape[0]]
        H.dot(self.P, out=w.HP)
        H.dot(w.HPt, out=w.S)  # H (H P)' = H P H' (P symmetric)
        return w.S.tolist()  # type: ignore[no-any-return]

    def _correct(self, Si: Flat, Si_y: list[float], HP: np.ndarray | None = None) -> None:
        """x += K y, P -= K H P with K = P H' S^-1 (H P: given, else from the preceding _hph
        of that m).

        [S^-1 ; (S^-1 y)'] H P gives K' and (K y)' in one product.
        """
        w = self._work[len(Si_y)]
        if HP is None:
            HP = w.HP
        w.write_G(*Si, *Si_y)
        w.G.dot(HP, out=w.KtKy)
        x = self.x
        x += w.Ky
        x[IPSI] = wrap_angle(x.item(IPSI))
        w.K.dot(HP, out=self._KHP)
        self.P -= self._KHP

    def gated_update(self, H: np.ndarray, y: tuple[float, ...], r: tuple[float, ...],
                     chi2: float) -> tuple[bool, float]:
        """Update with innovation y, Jacobian H (m x NX), R = diag(r) if NIS <= chi2.

        Returns (accepted, nis); a rejected sample, or a non-positive S, changes nothing.
        """
        Si = inverse_spd(self._hph(H), r)
        if Si is None:
            return False, math.nan
        Si_y, nis = solve(Si, y)
        if not nis <= chi2:  # also rejects NaN
            return False, nis
        self._correct(Si, Si_y)
        return True, nis

    def joint_update(self, H: np.ndarray, y: tuple[float, ...], r: tuple[float, ...],
                     chi2_lead: float, chi2_last: float, chi2_extra: float | None = None) -> int:
        """Rows 0..m-2 (lead) and row m-1 (last) of H as one update if both pass their gates.

        The lead block is gated on its own, the last row conditioned on it, as the sequential
        update gates it: the conditional NIS of the last row is the joint NIS minus the lead's
        (the Mahalanobis distance splits so). Returns 2 if applied, 1 if the lead passes but the
        last row does not, 0 if the lead does not pass (nothing is changed unless >= 2).

        With chi2_extra, H, y and r carry one extra row after those (m + 1 rows): gated
        conditioned on all the rows before it, it joins the update if it passes (returns 3);
        if it fails its gate it is dropped and the others are applied without it (returns 2).
        """
        S = self._hph(H)
        n = len(y) - 1 if chi2_extra is None else len(y) - 2
        Si_lead = inverse_spd(S, r[:n])  # uses the leading n x n block of S
        if Si_lead is None:
            return 0
        Si_y_lead, nis_lead = solve(Si_lead, y[:n])
        if not nis_lead <= chi2_lead:
            return 0
        row = S[n]
        bordered = border_inverse(Si_lead, Si_y_lead, row[:n], row[n] + r[n], y[n])
        if bordered is None:
            return 1
        Si, Si_y, nis_last = bordered  # nis_last: conditioned on the lead rows
        if not nis_last <= chi2_last:  # also rejects NaN
            return 1
        if chi2_extra is None:
            self._correct(Si, Si_y)
            return 2
        m = n + 1
        row = S[m]
        bordered = border_inverse(Si, Si_y, row[:m], row[m] + r[m], y[m])
        if bordered is None or not bordered[2] <= chi2_extra:  # also rejects NaN
            self._correct(Si, Si_y, self._work[m + 1].HP_lead)
            return 2
        self._correct(bordered[0], bordered[1])
        return 3

    def reset_block(self, first: int, last: int, variances: tuple[float, ...]) -> None:
        """Forget the correlations of states first..last and set their variances."""
        P = self.P
        P[first:last + 1, :] = 0.0
        P[:, first:last + 1] = 0.0
        for k, var in enumerate(variances):
            P[first + k, first + k] = var

    def finite(self, x_sum: float) -> bool:
        """True if every element of x (whose sum is x_sum) and P is finite."""
        # finite sums: every element is finite (the dot's numpy float is a float already)
        if math.isfinite(x_sum) and math.isfinite(self._ones.dot(self._P_elements)):
            return True
        return bool(np.isfinite(self.x).all() and np.isfinite(self.P).all())  # an overflow
