"""Small dense linear algebra of the compiled stage kernels (numba helpers).

Used by :mod:`.recursion_kernels`, :mod:`.null_space_kernels` and
:mod:`.back_propagation_kernels`; importing this module imports numba.  Every product is
summed in index order (the loops over independent entries run innermost), so the stage
kernels reproduce the reference's arithmetic to rounding; the factorisations follow
LAPACK's (getrf/getrs, potrf/potrs).  Plain compiled functions, linked into the kernels
that call them.

numba's disk cache tracks only the file of the function it caches: after a change here,
clear the callers' caches (their ``__pycache__/*.nbi``/``*.nbc``) or touch their files.

Costs: O(n^3) for the factorisations, O(n q m) for a product.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba

_nb: Any = _numba()
# (numba-level inlining costs compile time); only kernels call these, so no CPython or
# cfunc wrapper is compiled for them
_inline = _nb.njit(cache=True, fastmath=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)

__all__: list[str] = []  # helpers of the kernel modules, imported by name

@_inline
def _pmax(a: float, b: float) -> float:
    """Python's ``max(a, b)`` (the first argument unless the second is greater)."""
    return b if b > a else a


@_inline
def _lu_solve(A, B, X, trans):
    """X = A^{-1} B (or A^{-T} B when ``trans``) by Gaussian elimination with partial
    pivoting (as LAPACK getrf/getrs); A (n, n) and B (n, m) are not changed.
    Returns False when a pivot is exactly zero."""
    n = A.shape[0]
    m = B.shape[1]
    L = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            L[i, j] = A[j, i] if trans else A[i, j]
    for i in range(n):
        for j in range(m):
            X[i, j] = B[i, j]
    for col in range(n):
        piv = col
        big = abs(L[col, col])
        for i in range(col + 1, n):
            if abs(L[i, col]) > big:
                big = abs(L[i, col])
                piv = i
        if L[piv, col] == 0.0:
            return False
        if piv != col:
            for j in range(n):
                t = L[col, j]
                L[col, j] = L[piv, j]
                L[piv, j] = t
            for j in range(m):
                t = X[col, j]
                X[col, j] = X[piv, j]
                X[piv, j] = t
        for i in range(col + 1, n):
            f = L[i, col] / L[col, col]
            for j in range(col + 1, n):
                L[i, j] -= f * L[col, j]
            for j in range(m):
                X[i, j] -= f * X[col, j]
    for i in range(n - 1, -1, -1):
        for j in range(m):
            acc = X[i, j]
            for p in range(i + 1, n):
                acc -= L[i, p] * X[p, j]
            X[i, j] = acc / L[i, i]
    return True


@_inline
def _load_s(SB, k, S):
    n1 = S.shape[0]
    for i in range(n1):
        for j in range(n1):
            S[i, j] = SB[k, i * n1 + j]


@_inline
def _matmul(A, B, C):
    """C = A B, each entry summed in index order (the loop over the entries of a row
    runs innermost).  Every caller passes C-contiguous float64 operands (whole buffers
    or ``X[k]``): one compiled signature."""
    n = A.shape[0]
    q = A.shape[1]
    m = B.shape[1]
    for i in range(n):
        for j in range(m):
            C[i, j] = 0.0
        for p in range(q):
            a = A[i, p]
            for j in range(m):
                C[i, j] += a * B[p, j]


@_inline
def _matmul_tn(A, B, C):
    """C = A^T B, each entry summed in index order (as :func:`_matmul`).  Its own loop
    rather than ``_matmul(A.T, B, C)``: the transposed view is non-contiguous and would
    compile a second specialisation of :func:`_matmul`."""
    n = A.shape[1]
    q = A.shape[0]
    m = B.shape[1]
    for i in range(n):
        for j in range(m):
            C[i, j] = 0.0
        for p in range(q):
            a = A[p, i]
            for j in range(m):
                C[i, j] += a * B[p, j]


@_inline
def _stage_z(Ga, Ha, k, S, T, Z):
    """Z = Ga(k)^T (S Ga(k)) + Ha(k) (2.25), T = S Ga(k) (each entry summed in index
    order; the loops run over independent entries innermost)."""
    nz = Ga.shape[2]
    _matmul(S, Ga[k], T)
    _matmul_tn(Ga[k], T, Z)
    for i in range(nz):
        for j in range(nz):
            Z[i, j] += Ha[k, i, j]


@_inline
def _store_sym(SB, k, Sw):
    """SB[k] <- (Sw + Sw^T)/2 (row-major n1 x n1)."""
    n1 = Sw.shape[0]
    for i in range(n1):
        for j in range(n1):
            SB[k, i * n1 + j] = 0.5 * (Sw[i, j] + Sw[j, i])


@_inline
def _cholesky(A, L):
    """Lower Cholesky factor of A from its lower triangle; False when a pivot is <= 0.
    (As the OpenBLAS potrf behind scipy's ``dpotrf``: a NaN pivot does not stop it.)"""
    n = A.shape[0]
    for j in range(n):
        acc = A[j, j]
        for p in range(j):
            acc -= L[j, p] * L[j, p]
        if acc <= 0.0:
            return False
        ljj = np.sqrt(acc)
        L[j, j] = ljj
        for i in range(j + 1, n):
            acc = A[i, j]
            for p in range(j):
                acc -= L[i, p] * L[j, p]
            L[i, j] = acc / ljj
        for i in range(j):
            L[i, j] = 0.0
    return True


@_inline
def _cho_solve(L, B, X):
    """X = (L L^T)^{-1} B (as LAPACK potrs)."""
    n = L.shape[0]
    m = B.shape[1]
    for c in range(m):
        for u in range(n):
            acc = B[u, c]
            for q in range(u):
                acc -= L[u, q] * X[q, c]
            X[u, c] = acc / L[u, u]
        for u in range(n - 1, -1, -1):
            acc = X[u, c]
            for q in range(u + 1, n):
                acc -= L[q, u] * X[q, c]
            X[u, c] = acc / L[u, u]
