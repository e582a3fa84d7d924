"""The gated EKF's whitening, and its joint update with an extra row against filterpy and
sequential updates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.angles import wrap_angle
from controller.ekf import (
    IPSI,
    IV,
    IW,
    IX,
    IY,
    NX,
    EntryWriter,
    GatedEkf,
    element_writer,
    leading_block,
    solve_whitened,
    sum_squares,
    whiten,
)


def _random_filter(seed: int) -> tuple[GatedEkf, np.ndarray, np.ndarray, tuple[float, ...]]:
    """A filter at a random x, P; a random 4-row H, innovation and noise."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(NX, NX))
    ekf = GatedEkf(np.ones(NX))
    ekf.P[...] = a @ a.T * 0.1 + np.eye(NX) * 1e-3
    ekf.x[...] = rng.normal(size=NX) * 0.3
    H = rng.normal(size=(4, NX))
    y = rng.normal(size=4)
    r = tuple(float(v) for v in rng.uniform(0.01, 1.0, 4))
    return ekf, H, y, r


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_whiten_is_the_inverse_cholesky_factor_solves_and_splits_the_nis(m: int) -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(m, m))
    S = a @ a.T + np.eye(m)
    r = tuple(float(v) for v in rng.uniform(0.01, 1.0, m))
    y = rng.normal(size=m)
    Li, e = whiten(S.tolist(), r, tuple(y.tolist()))
    Sr = S + np.diag(r)
    L_inv = np.reshape(Li, (m, m))
    np.testing.assert_allclose(L_inv, np.linalg.inv(np.linalg.cholesky(Sr)), rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(e, L_inv @ y, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(solve_whitened(Li, e), np.linalg.solve(Sr, y), rtol=1e-9,
                               atol=1e-12)
    for k in range(m):  # the first k + 1 rows' NIS is the sum of the first k + 1 squares
        nis = float(y[:k + 1] @ np.linalg.solve(Sr[:k + 1, :k + 1], y[:k + 1]))
        assert sum_squares(e, k + 1) == pytest.approx(nis, rel=1e-9)
    np.testing.assert_array_equal(np.reshape(leading_block(Li, m, m - 1), (m - 1, m - 1)),
                                  L_inv[:m - 1, :m - 1])


def test_whiten_stops_at_the_first_non_positive_pivot() -> None:
    S = [[1.0, 0.0, 0.0], [0.0, 1.0, 2.0], [0.0, 2.0, 1.0]]  # rows 1, 2 not positive definite
    Li, e = whiten(S, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    assert (Li, e) == ([1.0, 0.0, 0.0, 1.0], [1.0, 1.0])
    assert whiten(S, (math.nan, 0.0, 0.0), (1.0, 1.0, 1.0)) == ([], [])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_joint_update_with_extra_row_equals_filterpy(seed: int) -> None:
    """All gates passed: one 4-row update, the same as filterpy's (Joseph form)."""
    ekf, H, y, r = _random_filter(seed)
    x0, P0 = ekf.x.copy(), ekf.P.copy()
    res = ekf.joint_update(H, tuple(y.tolist()), r, 1e300, 1e300, 1e300)
    kf = ExtendedKalmanFilter(dim_x=NX, dim_z=4)
    kf.x = x0[:, None].copy()
    kf.P = P0.copy()
    z = (y + H @ x0)[:, None]
    kf.update(z, lambda _x: H, lambda x: H @ x, R=np.diag(r))
    assert res == 3
    x_ref = kf.x[:, 0].copy()
    x_ref[2] = wrap_angle(float(x_ref[2]))
    np.testing.assert_allclose(ekf.x, x_ref, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(ekf.P, kf.P, rtol=1e-7, atol=1e-11)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_extra_row_is_gated_as_the_sequential_update_gates_it(seed: int) -> None:
    """The extra row's gate sees the NIS a separate update after the other rows would see; a
    row failing its gate is dropped and the other rows are applied as without it."""
    joint, H, y, r = _random_filter(seed)
    seq, _, _, _ = _random_filter(seed)
    without, _, _, _ = _random_filter(seed)
    assert seq.joint_update(H[:3], tuple(y[:3].tolist()), r[:3], 1e300, 1e300) == 2
    y_last = float(y[3] - H[3] @ (seq.x - joint.x))  # the extra row's innovation after them
    ok, nis = seq.gated_update(H[3:], (y_last,), r[3:], 1e300)
    assert ok
    # a gate just above the sequential NIS passes, just below it drops the row
    passed, _, _, _ = _random_filter(seed)
    assert passed.joint_update(H, tuple(y.tolist()), r, 1e300, 1e300, nis * (1 + 1e-6)) == 3
    np.testing.assert_allclose(passed.x, seq.x, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(passed.P, seq.P, rtol=1e-7, atol=1e-11)
    assert joint.joint_update(H, tuple(y.tolist()), r, 1e300, 1e300, nis * (1 - 1e-6)) == 2
    assert without.joint_update(H[:3], tuple(y[:3].tolist()), r[:3], 1e300, 1e300) == 2
    np.testing.assert_allclose(joint.x, without.x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(joint.P, without.P, rtol=1e-12, atol=1e-15)


def test_an_extra_row_with_a_non_positive_pivot_is_dropped() -> None:
    joint, H, y, r = _random_filter(5)
    without, _, _, _ = _random_filter(5)
    assert joint.joint_update(H, tuple(y.tolist()), (*r[:3], -1e6), 1e300, 1e300, 1e300) == 2
    assert without.joint_update(H[:3], tuple(y[:3].tolist()), r[:3], 1e300, 1e300) == 2
    np.testing.assert_allclose(joint.x, without.x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(joint.P, without.P, rtol=1e-12, atol=1e-15)


def test_failing_lead_or_last_row_changes_nothing_with_an_extra_row() -> None:
    ekf, H, y, r = _random_filter(7)
    x0, P0 = ekf.x.copy(), ekf.P.copy()
    assert ekf.joint_update(H, tuple(y.tolist()), r, 0.0, 1e300, 1e300) == 0
    assert ekf.joint_update(H, tuple(y.tolist()), r, 1e300, 0.0, 1e300) == 1
    np.testing.assert_array_equal(ekf.x, x0)
    np.testing.assert_array_equal(ekf.P, P0)


def test_element_writer_writes_consecutive_elements_and_nothing_else() -> None:
    a = np.arange(12.0).reshape(3, 4)
    element_writer(a, (1, 2), 3)(-1.0, -2.0, -3.0)
    expected = np.arange(12.0).reshape(3, 4)
    expected[1, 2], expected[1, 3], expected[2, 0] = -1.0, -2.0, -3.0
    assert np.array_equal(a, expected)
    with pytest.raises(ValueError, match="n=5"):
        element_writer(a, (2, 0), 5)
    with pytest.raises(ValueError, match="C-contiguous"):
        element_writer(a.T, (0, 0), 1)


def test_entry_writer_puts_each_value_in_its_named_entry_and_keeps_the_others() -> None:
    F = np.eye(NX)
    entries = ((IX, IPSI), (IY, IPSI), (IX, IW), (IPSI, IW))
    write = EntryWriter(F, entries).write
    for values in ((0.5, -0.25, 2.0, 0.01), (1.5, 3.0, -4.0, 0.02)):
        write(*values)
        expected = np.eye(NX)
        for (i, j), v in zip(entries, values, strict=True):
            expected[i, j] = v
        assert np.array_equal(F, expected)


def test_predict_pose_writes_the_arc_jacobian_at_its_named_entries() -> None:
    ekf = GatedEkf(np.zeros(NX))
    ekf.P[...] = np.eye(NX)
    ekf.predict_pose(0.01, 1.0, 2.0, 0.3, -0.1, 0.2, 0.9, 0.8, 0.05, 0.06)
    F = np.eye(NX)
    F[IX, IPSI], F[IY, IPSI], F[IX, IV], F[IY, IV] = -0.1, 0.2, 0.9, 0.8
    F[IX, IW], F[IY, IW], F[IPSI, IW] = 0.05, 0.06, 0.01
    assert np.array_equal(ekf.F, F)
    assert ekf.x[:3].tolist() == [1.0, 2.0, 0.3]
    assert np.allclose(ekf.P, F @ F.T)


def test_entry_writer_refuses_fewer_than_two_or_repeated_entries() -> None:
    with pytest.raises(ValueError, match="at least 2 distinct entries"):
        EntryWriter(np.eye(3), ((0, 1),))
    with pytest.raises(ValueError, match="at least 2 distinct entries"):
        EntryWriter(np.eye(3), ((0, 1), (0, 1)))
