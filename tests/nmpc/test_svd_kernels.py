"""The compiled stages' small SVD (controllers/nmpc/compiled/svd_kernels.py) against LAPACK.

Random matrices of the stages' sizes (0-7 rows, 0-5 columns), rank-deficient ones,
repeated rows, zero columns and scaled ones: U and V orthogonal, U Σ V^T = A, singular
values non-negative, descending and equal to ``np.linalg.svd``'s (gesdd) to a few ulps
of ||A||, and the numerical null spaces the stages split off (U_0, V_0 at a threshold
between the singular values) equal to gesdd's as projectors.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.nmpc import compiled

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def svd():
    import numba

    from controllers.nmpc.compiled.svd_kernels import _svd

    @numba.njit
    def run(A):
        m, n = A.shape
        U = np.empty((m, m))
        s = np.empty(min(m, n))
        Vt = np.empty((n, n))
        ok = _svd(A, U, s, Vt)
        return ok, U, s, Vt

    return run


def _matrix(rng, m, n, kind, scale):
    A = rng.standard_normal((m, n))
    if m and n:
        if kind == 1:  # rank r < min(m, n)
            r = int(rng.integers(0, min(m, n)))
            A = rng.standard_normal((m, r)) @ rng.standard_normal((r, n))
        elif kind == 2 and m > 1:  # a repeated row (a row received twice)
            A[1] = A[0]
        elif kind == 3:
            A[:, 0] = 0.0
        elif kind == 4:  # a repeated singular value: orthogonal columns of one length
            Q = np.linalg.qr(rng.standard_normal((max(m, n), max(m, n))))[0]
            A = Q[:m, :n]
    return scale * A


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(0, 7), n=st.integers(0, 5),
       kind=st.integers(0, 4), scale=st.sampled_from([1.0, 1e-150, 1e-8, 1e8, 1e150]))
def test_small_svd_is_lapacks(svd, seed, m, n, kind, scale):
    rng = np.random.default_rng(seed)
    A = _matrix(rng, m, n, kind, scale)
    ok, U, s, Vt = svd(A)
    assert ok
    nrm = max(np.linalg.norm(A), np.finfo(float).tiny)
    tol = 16 * EPS
    np.testing.assert_allclose(U @ U.T, np.eye(m), rtol=0, atol=tol)
    np.testing.assert_allclose(Vt @ Vt.T, np.eye(n), rtol=0, atol=tol)
    assert (s >= 0).all() and (np.diff(s) <= 0).all()
    S = np.zeros((m, n))
    S[: s.size, : s.size] = np.diag(s)
    np.testing.assert_allclose(U @ S @ Vt, A, rtol=0, atol=tol * nrm)
    ref_s = np.linalg.svd(A, compute_uv=False) if m and n else np.zeros(0)
    np.testing.assert_allclose(s, ref_s, rtol=0, atol=tol * nrm)
    if m and n:  # the spaces the stages split off, at thresholds in gaps of the spectrum
        Ur, _, Vr = np.linalg.svd(A)
        floor = 1e3 * tol * nrm
        for r in range(1, s.size + 1):
            below = max(ref_s[r], tol * nrm) if r < s.size else tol * nrm
            if ref_s[r - 1] <= max(1e3 * below, floor):
                continue
            np.testing.assert_allclose(U[:, r:] @ U[:, r:].T, Ur[:, r:] @ Ur[:, r:].T,
                                       rtol=0, atol=1e-10, err_msg=f"U_0 at rank {r}")
            np.testing.assert_allclose(Vt[r:].T @ Vt[r:], Vr[r:].T @ Vr[r:], rtol=0,
                                       atol=1e-10, err_msg=f"V_0 at rank {r}")


def test_exact_rank_deficiency(svd):
    """Exactly dependent rows (the same row received twice, a zero row): the null
    singular values are zero to rounding and U_0 spans the left null space."""
    e = np.array([[1.0, 2.0], [1.0, 2.0], [0.0, 0.0]])
    ok, U, s, Vt = svd(e)
    assert ok
    assert s[0] == pytest.approx(np.sqrt(10.0), rel=1e-15) and s[1] <= 4 * EPS * s[0]
    U0 = U[:, 1:]
    np.testing.assert_allclose(U0.T @ e, 0.0, atol=8 * EPS)
