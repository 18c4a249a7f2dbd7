r"""Compiled (numba) NULL_SPACE stage: fewer working mixed rows than inputs, full rank.

Called by :func:`.recursion_kernels.backward`; importing this module imports numba.
:func:`_row_stage` is the null-space solution of the reference
:func:`controllers.nmpc.engine.recursion.constrained_stage` for a stage whose p < nu
working mixed rows have full rank and that receives no rows and holds no state rows:
the SVD of C_u, :math:`\tilde C_a = \Sigma^{-1} U^T E_a` (2.24) and the Cholesky factor
of the reduced Hessian :math:`V_0^T Z_{uu} V_0` (2.27), with the same operation order as
the reference (products summed in index order); the SVD is :func:`.svd_kernels._svd`
where the reference calls LAPACK's gesdd (the products kept are basis-free).

Cost: O((n + m)^3) per stage.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba
from .linalg_kernels import _cho_solve, _cholesky, _matmul, _matmul_tn
from .svd_kernels import _svd

_nb: Any = _numba()
# only the backward kernels call these: no CPython or cfunc wrapper
_njit = _nb.njit(cache=True, fastmath=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)

__all__: list[str] = []  # helpers of the kernel modules, imported by name

@_njit
def _reduced_gains(Z, Vr, V0, Ct, Zs, Zua, Ka, Ma):
    r"""The gains and row multipliers of a stage whose rows fix :math:`V_r^T\delta u`.

    With :math:`\delta u = V_r u_r + V_0 w`, :math:`u_r = -(\tilde C_x \delta x +
    \tilde c)` (2.24) and w from the reduced Hessian :math:`V_0^T Z_{uu} V_0` (2.27):
    ``Ka`` = [K | kff] = -V_r C~ - V_0 (V_0^T Z_uu V_0)^{-1} V_0^T (Z_ua - Z_uu V_r C~)
    (just -V_r C~ when V_0 is empty) and ``Ma`` = -V_r^T (Z_uu Ka + Z_ua), the multipliers
    μ~ = Ma [δx; 1] (2.65).  Also writes ``Zs`` (the symmetrised Z_uu) and ``Zua``
    (the rows of u of Z, columns [x | 1]).  Returns False, with Ka and Ma not written,
    when the reduced Hessian is not positive definite.  Shared by the null-space stage
    and the back-propagated stage (the same operation order in both)."""
    nu = Vr.shape[0]
    r = Vr.shape[1]
    nr = V0.shape[1]
    n1 = Ct.shape[1]
    for u in range(nu):
        for v in range(nu):
            Zs[u, v] = 0.5 * (Z[n1 + u, n1 + v] + Z[n1 + v, n1 + u])
        for m in range(n1):
            Zua[u, m] = Z[n1 + u, m]
    VC = np.empty((nu, n1))
    _matmul(Vr, Ct, VC)
    if nr > 0:
        T1 = np.empty((nr, nu))
        _matmul_tn(V0, Zs, T1)
        Zr = np.empty((nr, nr))
        _matmul(T1, V0, Zr)
        L = np.empty((nr, nr))
        if not _cholesky(Zr, L):
            return False
        ZV = np.empty((nu, r))
        _matmul(Zs, Vr, ZV)
        ZVC = np.empty((nu, n1))
        _matmul(ZV, Ct, ZVC)
        for u in range(nu):
            for m in range(n1):
                ZVC[u, m] = Zua[u, m] - ZVC[u, m]
        rhs = np.empty((nr, n1))
        _matmul_tn(V0, ZVC, rhs)
        sol = np.empty((nr, n1))
        _cho_solve(L, rhs[:, :], sol)  # ("A" layout: _cho_solve's one signature)
        V0s = np.empty((nu, n1))
        _matmul(V0, sol, V0s)
        for u in range(nu):
            for m in range(n1):
                Ka[u, m] = -VC[u, m] - V0s[u, m]
    else:
        for u in range(nu):
            for m in range(n1):
                Ka[u, m] = -VC[u, m]
    ZK = np.empty((nu, n1))
    _matmul(Zs, Ka, ZK)
    for u in range(nu):
        for m in range(n1):
            ZK[u, m] += Zua[u, m]
    _matmul_tn(Vr, ZK, Ma)
    for i in range(r):
        for m in range(n1):
            Ma[i, m] = -Ma[i, m]
    return True


@_njit
def _row_stage(k, Wc, Ca, Z, thr_rel, convexify, SB, KA, Zall, R, rowidx):
    """Stage k with p < nu working mixed rows of full rank and no other rows: the
    null-space solution of :func:`recursion._constrained_stage` (SVD of C_u, Cholesky
    of the reduced Hessian).  Returns 0 when done, 1 when the stage needs the NumPy
    path (rank-deficient rows, non-finite rows, an SVD that did not converge, a reduced
    Hessian to convexify) and
    2 when the reduced Hessian is not positive definite and ``convexify`` is off."""
    nz = Z.shape[0]
    nu = KA.shape[1]
    n1 = nz - nu
    nx = n1 - 1
    p = 0
    for r in range(Wc.shape[1]):
        if Wc[k, r]:
            p += 1
    if p >= nu:
        return 1
    p = 0
    for r in range(Wc.shape[1]):
        if Wc[k, r]:
            rowidx[k, p] = r
            p += 1
    Ex = np.empty((p, n1))  # the working rows [C_x | c | C_u] = [Ex | Eu]
    Eu = np.empty((p, nu))
    amax = 0.0
    for i in range(p):
        for m in range(nz):
            v = Ca[k, rowidx[k, i], m]
            if not np.isfinite(v):
                return 1
            if m < n1:
                Ex[i, m] = v
            else:
                Eu[i, m - n1] = v
            if m != nx and abs(v) > amax:
                amax = abs(v)
    thr = thr_rel * (amax if amax > 1.0 else 1.0)
    U = np.empty((p, p))
    sig = np.empty(p)
    Vt = np.empty((nu, nu))
    if not _svd(Eu, U, sig, Vt):  # E_u = U Σ V^T (p < nu)
        return 1
    for i in range(p):
        if not sig[i] > thr:
            return 1  # dependent rows: Ĉ_x(k) is not empty
    nr = nu - p
    Ar = np.empty((p, p))  # U / σ
    for i in range(p):
        for j in range(p):
            Ar[i, j] = U[i, j] / sig[j]
    Vr = np.empty((nu, p))
    V0 = np.empty((nu, nr))
    for i in range(nu):
        for j in range(p):
            Vr[i, j] = Vt[j, i]
        for j in range(nr):
            V0[i, j] = Vt[p + j, i]
    Ct = np.empty((p, n1))  # [C~_x | c~] = Ar^T [C_x | c] (2.24)
    _matmul_tn(Ar, Ex, Ct)
    Zs = np.empty((nu, nu))
    Zua = np.empty((nu, n1))
    Ka = np.empty((nu, n1))
    Ma = np.empty((p, n1))
    if not _reduced_gains(Z, Vr, V0, Ct, Zs, Zua, Ka, Ma):
        return 1 if convexify else 2
    # [S | T] = Z[x, :] + Z_ux^T Ka + C~_x^T Ma (2.26), (2.77); rows x of the n1 rows
    ZKa = np.empty((n1, n1))
    _matmul_tn(Zua, Ka, ZKa)
    CMa = np.empty((n1, n1))
    _matmul_tn(Ct, Ma, CMa)
    Sa = np.empty((nx, n1))
    for i in range(nx):
        for m in range(n1):
            Sa[i, m] = (Z[i, m] + ZKa[i, m]) + CMa[i, m]
    for i in range(nx):
        for j in range(nx):
            SB[k, i * n1 + j] = 0.5 * (Sa[i, j] + Sa[j, i])
        SB[k, i * n1 + nx] = Sa[i, nx]
        SB[k, nx * n1 + i] = Sa[i, nx]
    SB[k, nx * n1 + nx] = 0.0
    for u in range(nu):
        for m in range(n1):
            KA[k, u, m] = Ka[u, m]
        for v in range(nu):
            Zall[k, u, v] = Zs[u, v]
    oO = 2 * n1 + nz
    Om = np.empty((p, n1))  # working-row multipliers ω = Ar Ma [δx; 1]
    _matmul(Ar, Ma, Om)
    for i in range(p):
        for m in range(n1):
            R[k, i, oO + m] = Om[i, m]
    rowidx[k, nu] = p
    return 0
