r"""A singular value decomposition for the small matrices of the compiled null-space stage.

The NULL_SPACE stage (:mod:`.null_space_kernels`: fewer working rows than inputs) splits
its rows with an SVD, :math:`E_u = U \Sigma V^T` (2.21)-(2.24), inside the backward
kernel.  These matrices are tiny (one to three rows, two to four columns), so LAPACK's
gesdd behind ``np.linalg.svd`` spends most of its time on the call itself: the copies to
Fortran order, the workspace query and the allocation of its outputs (2.7-4.9 µs a call
where the arithmetic is a few hundred flops; this one takes 0.4-1.6 µs).  :func:`_svd`
does the same decomposition in place, in two classical steps:

1. Householder QR of the matrix (of its transpose when it is wide):
   :math:`A = Q \begin{bmatrix} R \\ 0 \end{bmatrix}` with Q orthogonal, formed
   explicitly (Golub & Van Loan, Matrix Computations, 4th ed., algorithm 5.2.1);
2. two-sided (Kogbetliantz) Jacobi on the square triangle R: each sweep annihilates the
   off-diagonal pair (i, j) of every 2 x 2 principal submatrix with one rotation from the
   left (a symmetrising rotation followed by a symmetric Jacobi rotation) and one from
   the right, until a sweep leaves every off-diagonal entry below
   ``4 eps ||R||_F`` (Golub & Van Loan 8.6.3, Kogbetliantz 1955).  U and V are products
   of rotations, so they stay orthogonal when R is singular -- the null-space columns
   the stage needs (V_0) come out without a completion step.

The singular values are accurate to a few ulps of :math:`\|A\|_F` (the absolute
accuracy gesdd has), so the rank decisions :math:`\sigma_i > thr` of the stages agree
with the reference's except for singular values within rounding of the threshold.  The
singular vectors are a basis of the same spaces; their signs and, for repeated singular
values, the basis within the space may differ from gesdd's, which the stage does not
depend on: it keeps U_r Σ_r^{-1}-weighted products and the span of V_0.  The reference
path (:mod:`controllers.nmpc.engine.recursion`) keeps ``np.linalg.svd``; the tests
compare both on random and rank-deficient matrices.

The back-propagated stages (:mod:`.back_propagation_kernels`) keep gesdd: there this
routine made a call 30 µs cheaper (64 -> 34 µs for nine stages) but their first compile
6.6 s dearer (12.2 -> 18.8 s: it is linked into two SVD sites and two entry points),
and such stages are rare in the measured loops (5 chains in the DC/DC loop's 133 steps).

Plain compiled helpers (no CPython wrapper), linked into the kernels that call them;
importing this module imports numba.  Cost: O(m^2 n) for the QR of an m x n matrix
(m >= n) and O(n^3) a Jacobi sweep, with two or three sweeps at these sizes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba

_nb: Any = _numba()
_inline = _nb.njit(cache=True, fastmath=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)

__all__: list[str] = []  # helpers of the kernel modules, imported by name

#: Jacobi sweeps before :func:`_svd` gives up (it converges in two or three at these sizes)
MAX_SWEEPS = 60
#: the off-diagonal entries a sweep leaves, in units of eps * ||R||_F
_OFF = 4.0 * np.finfo(float).eps


@_inline
def _householder_qr(A, trans, Q, W):
    """A = Q [R; 0] for A (m, n), m >= n, or for A^T when ``trans`` (then A is (n, m)).

    Q (m, m) is written explicitly as the product of the n reflectors
    H_j = I - 2 v_j v_j^T / (v_j^T v_j); W (m, n) receives [R; 0] on and above the
    diagonal of its first n rows (R upper triangular; the entries below the diagonal
    are left at rounding level and not read).  A is not changed.
    """
    m = Q.shape[0]
    n = W.shape[1]
    for i in range(m):
        for j in range(n):
            W[i, j] = A[j, i] if trans else A[i, j]
    for i in range(m):
        for j in range(m):
            Q[i, j] = 1.0 if i == j else 0.0
    v = np.empty(m)
    for j in range(n):
        alpha = 0.0
        for i in range(j, m):
            alpha += W[i, j] * W[i, j]
        alpha = np.sqrt(alpha)
        if alpha == 0.0:
            continue  # the column is zero below the diagonal already
        beta = -alpha if W[j, j] >= 0.0 else alpha  # the new diagonal entry
        for i in range(j, m):
            v[i] = W[i, j]
        v[j] -= beta
        vv = 0.0
        for i in range(j, m):
            vv += v[i] * v[i]
        if vv == 0.0:
            continue
        f = 2.0 / vv
        for c in range(j, n):  # W <- H_j W
            acc = 0.0
            for i in range(j, m):
                acc += v[i] * W[i, c]
            acc *= f
            for i in range(j, m):
                W[i, c] -= acc * v[i]
        for r in range(m):  # Q <- Q H_j
            acc = 0.0
            for i in range(j, m):
                acc += Q[r, i] * v[i]
            acc *= f
            for i in range(j, m):
                Q[r, i] -= acc * v[i]


@_inline
def _rotate_columns(M, i, j, c, s):
    """M[:, [i, j]] <- M[:, [i, j]] [[c, s], [-s, c]]."""
    for r in range(M.shape[0]):
        a = M[r, i]
        b = M[r, j]
        M[r, i] = c * a - s * b
        M[r, j] = s * a + c * b


@_inline
def _jacobi_svd(B, U, V):
    """B = U diag(B) V^T in place for a square B (two-sided Jacobi); U, V (k, k) start
    at the identity and accumulate the rotations.  Returns False after MAX_SWEEPS sweeps
    without convergence."""
    k = B.shape[0]
    for i in range(k):
        for j in range(k):
            U[i, j] = 1.0 if i == j else 0.0
            V[i, j] = 1.0 if i == j else 0.0
    if k < 2:
        return True
    norm = 0.0
    for i in range(k):
        for j in range(k):
            norm += B[i, j] * B[i, j]
    off_tol = _OFF * np.sqrt(norm)
    for _ in range(MAX_SWEEPS):
        rotated = False
        for i in range(k - 1):
            for j in range(i + 1, k):
                a, b, e, d = B[i, i], B[i, j], B[j, i], B[j, j]
                if abs(b) <= off_tol and abs(e) <= off_tol:
                    continue
                rotated = True
                # [[c1, s1], [-s1, c1]]^T [[a, b], [e, d]] is symmetric: tan = (b - e)/(a + d)
                rho = np.hypot(b - e, a + d)
                c1, s1 = (1.0, 0.0) if rho == 0.0 else ((a + d) / rho, (b - e) / rho)
                p = c1 * a - s1 * e
                q = c1 * b - s1 * d
                t_ = s1 * b + c1 * d
                # symmetric Jacobi rotation J of [[p, q], [q, t_]]
                if q == 0.0:
                    c2, s2 = 1.0, 0.0
                else:
                    zeta = (t_ - p) / (2.0 * q)
                    t = 1.0 / (abs(zeta) + np.hypot(1.0, zeta))
                    if zeta < 0.0:
                        t = -t
                    c2 = 1.0 / np.hypot(1.0, t)
                    s2 = t * c2
                # left rotation L = R(θ1) J, right rotation J: L^T B J is diagonal in (i, j)
                cl = c1 * c2 - s1 * s2
                sl = c1 * s2 + s1 * c2
                for col in range(k):  # rows i, j of B <- L^T B
                    x = B[i, col]
                    y = B[j, col]
                    B[i, col] = cl * x - sl * y
                    B[j, col] = sl * x + cl * y
                _rotate_columns(B, i, j, c2, s2)
                B[i, j] = 0.0
                B[j, i] = 0.0
                _rotate_columns(U, i, j, cl, sl)
                _rotate_columns(V, i, j, c2, s2)
        if not rotated:
            return True
    return False


@_inline
def _svd(A, U, s, Vt):
    """A = U diag(s) V^T for A (m, n), as ``np.linalg.svd(A, full_matrices=True)``.

    Writes U (m, m), s (min(m, n),) in descending order, non-negative, and Vt (n, n).
    Returns False when the Jacobi sweeps did not converge or a singular value is not
    finite (the caller hands the stage to the reference path).  A is not changed.
    O(max(m, n)^2 min(m, n)).
    """
    m, n = A.shape
    k = min(m, n)
    trans = m < n
    big = n if trans else m
    Q = np.empty((big, big))
    W = np.empty((big, k))
    _householder_qr(A, trans, Q, W)
    B = np.empty((k, k))  # R, or R^T when trans (A^T = Q [R; 0]: A = [R^T 0] Q^T)
    for i in range(k):
        for j in range(k):
            if trans:
                B[i, j] = W[j, i] if i >= j else 0.0
            else:
                B[i, j] = W[i, j] if j >= i else 0.0
    Ub = np.empty((k, k))
    Vb = np.empty((k, k))
    if not _jacobi_svd(B, Ub, Vb):
        return False
    order = np.empty(k, np.int64)  # descending |diag(B)|, ties in index order
    for c in range(k):
        o = c
        while o > 0 and abs(B[order[o - 1], order[o - 1]]) < abs(B[c, c]):
            order[o] = order[o - 1]
            o -= 1
        order[o] = c
    for c in range(k):
        o = order[c]
        sv = B[o, o]
        if not np.isfinite(sv):  # (squares that overflowed: entries beyond ~1e150)
            return False
        s[c] = abs(sv)
        sign = -1.0 if sv < 0.0 else 1.0  # a negative value flips its right vector
        # A = Qk Ub diag Vb^T when m >= n; A = Ub diag (Qk Vb)^T when m < n
        if trans:
            for r in range(m):
                U[r, c] = Ub[r, o]
            for r in range(n):
                acc = 0.0
                for i in range(k):
                    acc += Q[r, i] * Vb[i, o]
                Vt[c, r] = sign * acc
        else:
            for r in range(m):
                acc = 0.0
                for i in range(k):
                    acc += Q[r, i] * Ub[i, o]
                U[r, c] = acc
            for r in range(n):
                Vt[c, r] = sign * Vb[r, o]
    for c in range(k, big):  # the columns of Q past the triangle complete U or V
        if trans:
            for r in range(n):
                Vt[c, r] = Q[r, c]
        else:
            for r in range(m):
                U[r, c] = Q[r, c]
    return True
