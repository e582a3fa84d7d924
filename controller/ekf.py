"""The filter equations of the dock estimator: EKF predict and gated update on numpy arrays.

State indices (controller/estimator.py has the model): x = [x, y, psi, v, omega, bias, c, d].

    predict   x = f(x) (the caller writes it),  P = F P F' + Q dt = [F, Q dt] [P F' ; I]
              (Q diagonal, Q dt kept until dt changes: two products, no separate sum)
    update    y = z - h(x),  S = H P H' + R  (R diagonal),  NIS = y' S^-1 y
              gate: only if NIS <= chi2:  K = P H' S^-1,  x += K y,  P -= K H P

The arrays are held here (x, P, F, Q and the work arrays of each measurement size m = 1..4,
allocated once). An update whitens its innovation by the Cholesky factor of the m x m S,
S = L L', written out in closed form (`whiten`: a few multiplications and square roots where a
library factorisation is a call): e = L^-1 y, NIS = e' e, and with W = L^-1 H P

    K y = P H' S^-1 y,  K H P = W' W

Small matrices are flat row-major lists, so that G = [L^-1 ; (S^-1 y)'] (S^-1 y = L^-T e)
reaches numpy in one write and G H P gives W and (K y)' in one product. P -= K H P equals
filterpy's Joseph form (I - KH) P (I - KH)' + K R K' for the optimal K up to rounding (a test
checks it against filterpy's ExtendedKalmanFilter.update).

`joint_update` applies a leading block of rows (odometry, a speed) and one trailing row (the
gyro) as one update when each passes its own gate, the trailing row's gated conditioned on the
leading block exactly as a sequential update would gate it: the whitened innovation's k-th
square is row k's NIS conditioned on the rows before it (the joint NIS splits so), and the
leading rows' factor is the leading block of L^-1. The same linear update as two sequential
ones, for one update's work.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Callable
from math import sqrt
from operator import itemgetter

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
    start = _flat_index(a, first)
    if not 0 < n <= a.size - start:
        raise ValueError(f"n={n}: expected 1..{a.size - start} elements from index {first}")
    return functools.partial(struct.Struct(f"{n}d").pack_into, memoryview(a).cast("B"),
                             start * a.itemsize)


def _flat_index(a: np.ndarray, index: tuple[int, ...]) -> int:
    """Row-major position of element `index` of a C-contiguous float64 array a."""
    if a.dtype != np.float64 or not a.flags.c_contiguous:
        raise ValueError(f"array {a.dtype} {a.shape}: expected a C-contiguous float64 array")
    return int(np.ravel_multi_index(index, a.shape))


class EntryWriter:
    """write(*values) puts values into the named entries of an array, in one C call.

    The entries (index tuples such as (IPSI, IX)) are named once, here. They span a run of
    the array's row-major memory; the run's other elements must not change after this
    writer is made (the constant part of a Jacobian: its identity and zeros), and are kept
    as constants. write() picks the run from the values followed by those constants and
    writes it with struct, where element assignments are one numpy call each.
    """

    __slots__ = ("_constants", "_pick", "_write_run")

    def __init__(self, a: np.ndarray, entries: tuple[tuple[int, ...], ...]) -> None:
        """Entries `entries` of the C-contiguous float64 array a (its other values read now)."""
        flat = [_flat_index(a, e) for e in entries]
        if len(set(flat)) != len(flat) or len(flat) < 2:
            raise ValueError(f"entries = {entries!r}: expected at least 2 distinct entries")
        first, last = min(flat), max(flat)
        run = a.reshape(a.size)[first:last + 1].tolist()
        value_at = {k - first: i for i, k in enumerate(flat)}
        constant_at = [k for k in range(len(run)) if k not in value_at]
        self._constants = tuple(run[k] for k in constant_at)
        # run position k -> its value's index, or len(entries) + its constant's index
        source = {**{k: len(flat) + c for c, k in enumerate(constant_at)}, **value_at}
        self._pick = itemgetter(*(source[k] for k in range(len(run))))
        self._write_run = element_writer(a, np.unravel_index(first, a.shape), len(run))

    def write(self, *values: float) -> None:
        """The values of the entries, in the order they were named."""
        self._write_run(*self._pick(values + self._constants))


def whiten(S: Rows, r: tuple[float, ...], y: tuple[float, ...]) -> tuple[Flat, list[float]]:
    """Whitening of the innovation y by the Cholesky factor L of S + diag(r) (m = len(r) =
    1..4 rows; S's leading m x m block, its lower triangle): (L^-1 row-major, e = L^-1 y).

    e[k]^2 is row k's NIS conditioned on rows 0..k-1 (what a sequential update would gate it
    by), so the NIS of rows 0..k is the sum of e[:k + 1]^2. If a pivot is not positive (S +
    diag(r) not positive definite), the factor of the rows before it is returned (len(e) < m).
    """
    m = len(r)
    d0 = S[0][0] + r[0]
    if not d0 > 0.0:  # also NaN
        return [], []
    i00 = 1.0 / sqrt(d0)
    e0 = y[0] * i00
    if m == 1:
        return [i00], [e0]
    s1 = S[1]
    l10 = s1[0] * i00
    d1 = s1[1] + r[1] - l10 * l10
    if not d1 > 0.0:
        return [i00], [e0]
    i11 = 1.0 / sqrt(d1)
    e1 = (y[1] - l10 * e0) * i11
    i10 = -l10 * i00 * i11
    if m == 2:
        return [i00, 0.0, i10, i11], [e0, e1]
    s2 = S[2]
    l20 = s2[0] * i00
    l21 = (s2[1] - l20 * l10) * i11
    d2 = s2[2] + r[2] - l20 * l20 - l21 * l21
    if not d2 > 0.0:
        return [i00, 0.0, i10, i11], [e0, e1]
    i22 = 1.0 / sqrt(d2)
    e2 = (y[2] - l20 * e0 - l21 * e1) * i22
    i21 = -l21 * i11 * i22
    i20 = -(l20 * i00 + l21 * i10) * i22
    if m == 3:
        return [i00, 0.0, 0.0, i10, i11, 0.0, i20, i21, i22], [e0, e1, e2]
    s3 = S[3]
    l30 = s3[0] * i00
    l31 = (s3[1] - l30 * l10) * i11
    l32 = (s3[2] - l30 * l20 - l31 * l21) * i22
    d3 = s3[3] + r[3] - l30 * l30 - l31 * l31 - l32 * l32
    if not d3 > 0.0:
        return [i00, 0.0, 0.0, i10, i11, 0.0, i20, i21, i22], [e0, e1, e2]
    i33 = 1.0 / sqrt(d3)
    e3 = (y[3] - l30 * e0 - l31 * e1 - l32 * e2) * i33
    i32 = -l32 * i22 * i33
    i31 = -(l31 * i11 + l32 * i21) * i33
    i30 = -(l30 * i00 + l31 * i10 + l32 * i20) * i33
    return ([i00, 0.0, 0.0, 0.0, i10, i11, 0.0, 0.0, i20, i21, i22, 0.0, i30, i31, i32, i33],
            [e0, e1, e2, e3])


def solve_whitened(Li: Flat, e: list[float]) -> list[float]:
    """S^-1 y = L^-T e from the row-major lower-triangular L^-1 = Li and e = L^-1 y (m =
    len(e) = 1..4): the gain's right-hand side, K y = P H' S^-1 y."""
    m = len(e)
    if m == 1:
        return [Li[0] * e[0]]
    if m == 2:
        i00, _, i10, i11 = Li
        e0, e1 = e
        return [i00 * e0 + i10 * e1, i11 * e1]
    if m == 3:
        i00, _, _, i10, i11, _, i20, i21, i22 = Li
        e0, e1, e2 = e
        return [i00 * e0 + i10 * e1 + i20 * e2, i11 * e1 + i21 * e2, i22 * e2]
    i00, _, _, _, i10, i11, _, _, i20, i21, i22, _, i30, i31, i32, i33 = Li
    e0, e1, e2, e3 = e
    return [i00 * e0 + i10 * e1 + i20 * e2 + i30 * e3, i11 * e1 + i21 * e2 + i31 * e3,
            i22 * e2 + i32 * e3, i33 * e3]


def leading_block(Li: Flat, m: int, n: int) -> Flat:
    """The leading n x n block of the row-major m x m matrix Li (for a lower-triangular L^-1:
    the inverse factor of the first n rows)."""
    return [v for k in range(n) for v in Li[k * m:k * m + n]]


def sum_squares(e: list[float], n: int) -> float:
    """e[0]^2 + ... + e[n-1]^2 (the NIS of the first n whitened rows)."""
    if n == 1:
        return e[0] * e[0]
    if n == 2:
        return e[0] * e[0] + e[1] * e[1]
    total = 0.0
    for v in e[:n]:
        total += v * v
    return total


class _UpdateWork:
    """Work arrays of an m-row update, allocated once."""

    __slots__ = ("HP", "HPt", "HP_lead", "S", "G", "write_G", "KtKy", "W", "Wt", "Ky")

    def __init__(self, m: int) -> None:
        """Arrays for m measurement rows."""
        self.HP = np.zeros((m, NX))  # H P  (= (P H')', P symmetric)
        self.HPt = self.HP.T  # (H P)' = P H' (a view)
        self.HP_lead = self.HP[:m - 1]  # H P of all rows but the last (a view)
        self.S = np.zeros((m, m))  # H P H' (without R)
        self.G = np.zeros((m + 1, m))  # [L^-1 ; (S^-1 y)'] (S = L L')
        # G from (m + 1) * m Python floats in one write per update (struct writes a list of
        # floats about twice as fast as numpy's sequence assignment)
        self.write_G = element_writer(self.G, (0, 0), (m + 1) * m)
        self.KtKy = np.zeros((m + 1, NX))  # G H P = [W ; (K y)'], W = L^-1 H P
        self.W = self.KtKy[:m]  # a view
        self.Wt = self.W.T  # W' (a view: W' W is one symmetric product)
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
        self.F = self._Ft.T  # the Jacobian F (a view)
        self.F[...] = np.eye(NX)
        # the arc's Jacobian entries, held in F' (F[i, j] is F'[j, i]): predict_pose's order
        self._write_arc_jacobian = EntryWriter(self._Ft, tuple(
            (j, i) for i, j in ((IX, IPSI), (IY, IPSI), (IX, IV), (IY, IV), (IX, IW), (IY, IW),
                                (IPSI, IW)))).write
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
        self._write_arc_jacobian(dx_dpsi, dy_dpsi, dx_dv, dy_dv, dx_domega, dy_domega, dt)
        self.predict(dt)

    def _hph(self, H: np.ndarray) -> Rows:
        """H P into the work array of that m; returns H P H' (m x m, without R)."""
        w = self._work[H.shape[0]]
        H.dot(self.P, out=w.HP)
        H.dot(w.HPt, out=w.S)  # H (H P)' = H P H' (P symmetric)
        return w.S.tolist()  # type: ignore[no-any-return]

    def _correct(self, Li: Flat, e: list[float], HP: np.ndarray | None = None) -> None:
        """x += K y, P -= K H P with K = P H' S^-1 from the whitening S = L L', L^-1 = Li,
        e = L^-1 y (H P: given, else from the preceding _hph of that m).

        [L^-1 ; (S^-1 y)'] H P gives W = L^-1 H P and (K y)' = (S^-1 y)' H P in one product;
        K H P = W' W.
        """
        w = self._work[len(e)]
        if HP is None:
            HP = w.HP
        w.write_G(*Li, *solve_whitened(Li, e))
        w.G.dot(HP, out=w.KtKy)
        x = self.x
        x += w.Ky
        x[IPSI] = wrap_angle(x.item(IPSI))
        w.Wt.dot(w.W, out=self._KHP)
        self.P -= self._KHP

    def gated_update(self, H: np.ndarray, y: tuple[float, ...], r: tuple[float, ...],
                     chi2: float) -> tuple[bool, float]:
        """Update with innovation y, Jacobian H (m x NX), R = diag(r) if NIS <= chi2.

        Returns (accepted, nis); a rejected sample, or a non-positive S, changes nothing.
        """
        m = len(r)
        Li, e = whiten(self._hph(H), r, y)
        if len(e) < m:
            return False, math.nan
        nis = sum_squares(e, m)
        if not nis <= chi2:  # also rejects NaN
            return False, nis
        self._correct(Li, e)
        return True, nis

    def joint_update(self, H: np.ndarray, y: tuple[float, ...], r: tuple[float, ...],
                     chi2_lead: float, chi2_last: float, chi2_extra: float | None = None) -> int:
        """Rows 0..m-2 (lead) and row m-1 (last) of H as one update if both pass their gates.

        The lead block is gated on its own, the last row conditioned on it, as the sequential
        update gates it: the whitened innovation's squares split the joint NIS into the lead's
        and each later row's conditional NIS. Returns 2 if applied, 1 if the lead passes but
        the last row does not, 0 if the lead does not pass (nothing is changed unless >= 2).

        With chi2_extra, H, y and r carry one extra row after those (m + 1 rows): gated
        conditioned on all the rows before it, it joins the update if it passes (returns 3);
        if it fails its gate it is dropped and the others are applied without it (returns 2).
        """
        m = len(r)
        n = m - 1 if chi2_extra is None else m - 2
        Li, e = whiten(self._hph(H), r, y)
        if len(e) < n or not sum_squares(e, n) <= chi2_lead:  # also rejects NaN
            return 0
        if len(e) == n or not e[n] * e[n] <= chi2_last:  # conditioned on the lead rows
            return 1
        if chi2_extra is None:
            self._correct(Li, e)
            return 2
        if len(e) < m:  # the extra row's pivot is not positive: Li, e are the others' factor
            self._correct(Li, e, self._work[m].HP_lead)
            return 2
        if not e[m - 1] * e[m - 1] <= chi2_extra:  # conditioned on all the rows before it
            self._correct(leading_block(Li, m, m - 1), e[:m - 1], self._work[m].HP_lead)
            return 2
        self._correct(Li, e)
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
        total = float(self._ones.dot(self._P_elements)) + x_sum
        return math.isfinite(total) or bool(np.isfinite(self.x).all()
                                             and np.isfinite(self.P).all())  # an overflow
