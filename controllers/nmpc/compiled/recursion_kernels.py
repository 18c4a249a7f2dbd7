"""Compiled (numba) stage loops of the backward-forward recursion.

Driven by :mod:`controllers.nmpc.compiled.recursion`; importing this module imports
numba.  Every kernel mirrors a block of the reference
:mod:`controllers.nmpc.engine.recursion` with the same formulas; each entry is summed
in index order (the loops over independent entries run innermost), so the results agree
with the reference to rounding (BLAS may sum in another order).  The kernels take
preallocated float64 / bool / int8 / int64 C-contiguous arrays only (one compiled
signature each) and allocate nothing that is returned.

The buffer layouts (``SB``, ``KA``, ``kind``, ``R``, ``rowidx``) are documented in
:mod:`controllers.nmpc.compiled.recursion`; ``kind`` holds the codes of
:class:`~controllers.nmpc.engine.factorization.StageKind` (0 free, 1 determined, 2 null
space, 3 back-propagated, 5 determined candidate).

Costs: O(N (n + m)^3) for ``backward``, O(N (n + m)^2) for the others.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba
from .linalg_kernels import (
    _cho_solve,
    _cholesky,
    _load_s,
    _lu_solve,
    _matmul,
    _matmul_tn,
    _pmax,
    _stage_z,
    _store_sym,
)
from .null_space_kernels import _row_stage

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["prepare", "setup", "determined", "backward", "null_space_argument", "stage_z",
           "forward"]


@_njit
def prepare(fx, fu, d, Hxx, Hxu, Huu, hx, hu, Cx, Cu, c, Cbx, cb, affine, Ga, Ha, Ca, Cba):
    """Fill the augmented stage blocks (copies only; the reference is ``stage_blocks``).

    Parameters
    ----------
    fx, fu, d, Hxx, Hxu, Huu, hx, hu, Cx, Cu, c, Cbx, cb
        The arrays of the QP (float64, C-contiguous).
    affine
        Fill the affine column (else zeros).
    Ga, Ha, Ca, Cba
        Outputs (N, n1, nz), (N, nz, nz), (N, nc, nz), (N, ncs, nz).
    """
    N = fx.shape[0]
    nx = fx.shape[1]
    nu = fu.shape[2]
    n1 = nx + 1
    nz = n1 + nu
    nc = Cx.shape[1]
    ncs = Cbx.shape[1]
    for k in range(N):
        for i in range(n1):
            for j in range(nz):
                Ga[k, i, j] = 0.0
        for i in range(nx):
            for j in range(nx):
                Ga[k, i, j] = fx[k, i, j]
            Ga[k, i, nx] = d[k, i] if affine else 0.0
            for j in range(nu):
                Ga[k, i, n1 + j] = fu[k, i, j]
        Ga[k, nx, nx] = 1.0
        for i in range(nx):
            for j in range(nx):
                Ha[k, i, j] = Hxx[k, i, j]
            for j in range(nu):
                Ha[k, i, n1 + j] = Hxu[k, i, j]
                Ha[k, n1 + j, i] = Hxu[k, i, j]
            v = hx[k, i] if affine else 0.0
            Ha[k, i, nx] = v
            Ha[k, nx, i] = v
        Ha[k, nx, nx] = 0.0
        for i in range(nu):
            for j in range(nu):
                Ha[k, n1 + i, n1 + j] = Huu[k, i, j]
            v = hu[k, i] if affine else 0.0
            Ha[k, n1 + i, nx] = v
            Ha[k, nx, n1 + i] = v
        for r in range(nc):
            for j in range(nx):
                Ca[k, r, j] = Cx[k, r, j]
            Ca[k, r, nx] = c[k, r] if affine else 0.0
            for j in range(nu):
                Ca[k, r, n1 + j] = Cu[k, r, j]
        for r in range(ncs):
            for j in range(nx):
                Cba[k, r, j] = Cbx[k, r, j]
            Cba[k, r, nx] = cb[k, r] if affine else 0.0
            for j in range(nu):
                Cba[k, r, n1 + j] = 0.0


@_njit
def setup(Wc, Wb, S_N_in, hx, affine, S_N, s_N, SB, tau, pd, kind):
    """Initialise the terminal block and the per-stage outputs of a backward run.

    Parameters
    ----------
    Wc, Wb
        Working sets.
    S_N_in, hx
        S(N) and the gradients (row N: h_x(N)).
    affine
        Use h_x(N) (else 0).
    S_N, s_N
        Outputs: copies of S(N) and h_x(N) or 0.
    SB
        Output: row N = [[S(N), s(N)], [s(N)^T, 0]].
    tau, pd, kind
        Outputs: 0, True, 0 (free) for every stage.

    Returns
    -------
    int
        2 (number of working mixed rows) + (any working state row at N).
    """
    N = Wc.shape[0]
    nx = S_N.shape[0]
    n1 = nx + 1
    for k in range(N):
        tau[k] = 0.0
        pd[k] = True
        kind[k] = 0
    cnt = 0
    for k in range(N):
        for r in range(Wc.shape[1]):
            if Wc[k, r]:
                cnt += 1
    bN = 0
    for r in range(Wb.shape[1]):
        if Wb[N, r]:
            bN = 1
    for i in range(nx):
        for j in range(nx):
            S_N[i, j] = S_N_in[i, j]
            SB[N, i * n1 + j] = S_N_in[i, j]
        v = hx[N, i] if affine else 0.0
        s_N[i] = v
        SB[N, i * n1 + nx] = v
        SB[N, nx * n1 + i] = v
    SB[N, nx * n1 + nx] = 0.0
    return 2 * cnt + bN


@_njit
def determined(Wc, Ca, thr_rel, kind, rowidx, R):
    """Mark the fully determined candidates (nu = 1, 2), as ``determined_stages``.

    Parameters
    ----------
    Wc
        Working mixed rows.
    Ca
        Augmented mixed rows [C_x | c | C_u].
    thr_rel
        Relative rank threshold: σ_min(C_u) > thr_rel · max(1, max |[C_x | C_u]|).
    kind, rowidx, R
        Outputs: kind[k] = 5 and the row indices, rows E and gains Ka = -C_u^{-1} [C_x | c].

    Returns
    -------
    int
        The number of candidates.
    """
    N = Wc.shape[0]
    nc = Wc.shape[1]
    nz = Ca.shape[2]
    nu = rowidx.shape[1] - 1
    n1 = nz - nu
    nx = n1 - 1
    Eu = np.empty((nu, nu))
    Ex = np.empty((nu, n1))
    F = 0
    for k in range(N):
        cnt = 0
        for r in range(nc):
            if Wc[k, r]:
                cnt += 1
        if cnt != nu:
            continue
        j = 0
        for r in range(nc):
            if Wc[k, r]:
                rowidx[k, j] = r
                j += 1
        amax = 0.0
        nan = False
        for i in range(nu):
            for m in range(nz):
                v = Ca[k, rowidx[k, i], m]
                R[k, i, n1 + m] = v
                if m != nx:
                    a = abs(v)
                    if a != a:
                        nan = True
                    elif a > amax:
                        amax = a
            for m in range(nu):
                Eu[i, m] = R[k, i, n1 + n1 + m]
            for m in range(n1):
                Ex[i, m] = R[k, i, n1 + m]
        scale = np.nan if nan else (amax if amax > 1.0 else 1.0)
        if nu == 1:
            smin = abs(Eu[0, 0])
        else:
            e00 = Eu[0, 0]
            e01 = Eu[0, 1]
            e10 = Eu[1, 0]
            e11 = Eu[1, 1]
            fro = e00 * e00 + e01 * e01 + e10 * e10 + e11 * e11
            det = abs(e00 * e11 - e01 * e10)
            disc = fro * fro - 4.0 * det * det
            if disc < 0.0:  # np.maximum(disc, 0) (keeps a NaN)
                disc = 0.0
            smax = np.sqrt(0.5 * (fro + np.sqrt(disc)))
            smin = det / smax if smax > 0 else 0.0
        if not smin > thr_rel * scale:
            continue
        kind[k] = 5
        F += 1
        if nu == 1:
            e = -Eu[0, 0]
            for m in range(n1):
                R[k, 0, m] = Ex[0, m] / e
        else:
            # ("A" layout and a run-time flag: one compiled signature of _lu_solve)
            _lu_solve(Eu, Ex[:, :], R[k, :, :n1], np.bool_(False))
            for i in range(nu):
                for m in range(n1):
                    R[k, i, m] = -R[k, i, m]
    return F


@_njit
def stage_z(k, Ga, Ha, SB, Z):
    """Z(k) = Ha + Ga^T S(k+1) Ga (2.25) of stage k.

    Parameters
    ----------
    k
        The stage.
    Ga, Ha
        Stage blocks.
    SB
        Value functions (row k+1 is read).
    Z
        Output (nz, nz).
    """
    n1 = Ga.shape[1]
    nz = Ga.shape[2]
    S = np.empty((n1, n1))
    T = np.empty((n1, nz))
    _load_s(SB, k + 1, S)
    _stage_z(Ga, Ha, k, S, T, Z)


def null_space_argument(nu: int, nc: int) -> bool | None:
    """``backward``'s ``null_space`` argument for a QP with ``nu`` inputs and ``nc`` mixed
    rows per stage: True when a stage can hold fewer working rows than inputs but some
    (``nu > 1`` and ``nc > 0``), else None (its signature compiles without that route).

    Parameters
    ----------
    nu, nc
        Inputs and mixed rows per stage.

    Returns
    -------
    bool or None
        The argument; O(1).
    """
    return True if nu > 1 and nc > 0 else None


@_njit
def backward(k0, Ga, Ha, SB, KA, Zall, tau, pd, kind, Wc, Wb, Ca, R, rowidx, Zbuf, convexify,
             reg, thr_rel, info, null_space):
    """Backward run from stage k0 (no rows from k0+1) down to the first stage that needs the
    reference stage routine.

    Parameters
    ----------
    k0
        First stage.
    Ga, Ha, Ca
        Stage blocks.
    SB, KA, Zall, tau, pd, kind, R, rowidx
        The run's buffers (read and written).
    Wc, Wb
        Working sets.
    Zbuf
        Work array (nz, nz): Z(k) of the stage handed back.
    convexify, reg
        Convexification rule and floor.
    thr_rel
        Relative rank threshold.
    info
        int64 (4,) status: see Returns.
    null_space
        True when a stage can take the null-space route (more than one input and mixed
        rows: :func:`null_space_argument`), else None.  With None numba prunes that
        branch, so this signature compiles without the null-space stage and its small
        SVD (5 instead of 13 CPU s; the route is never taken with one input anyway).

    Returns
    -------
    int
        -1 when stage 0 is done; k >= 0 when stage k needs the reference routine (Z(k) in
        Zbuf; info[2] = 0: a back-propagated stage, 1: a nu > 1 Z_uu without rows that
        needs convexification); -2 - k on a Z_uu(k) that is not positive definite without
        ``convexify`` (info[0] = 1: Z_uu, 2: the reduced Z_uu).  info[1] is set to 1 when a
        stage was convexified; info[3] counts the determined stages taken.

    Notes
    -----
    Per stage k (S(k+1) read from SB[k+1], S(k) written to SB[k]): a determined candidate
    without working state rows (kind 1) propagates S(k) = Φ^T S(k+1) Φ + P^T Ha P
    (P = [I; Ka], Φ = Ga P) and stores W and the ω map -C_u^{-T} W in R; a stage without
    working rows (kind 0) takes the Schur complement of Z(k) (2.26)/(2.77) (nu = 1: with
    the convexification shift); a stage with p < nu working mixed rows of full rank and no
    state rows (kind 2) takes the null-space solution of (2.27).
    """
    n1 = Ga.shape[1]
    nz = Ga.shape[2]
    nu = nz - n1
    oE = n1
    oW = n1 + nz
    oO = 2 * n1 + nz
    S = np.empty((n1, n1))
    T = np.empty((n1, nz))
    Z = np.empty((nz, nz))
    Sw = np.empty((n1, n1))
    Phi = np.empty((n1, n1))
    HP = np.empty((nz, n1))
    SP = np.empty((n1, n1))
    Gu = np.empty((n1, nu))
    GS = np.empty((nu, n1))
    GP = np.empty((nu, n1))
    Zau = np.empty((n1, nu))
    ZS = np.empty((n1, n1))
    L = np.empty((nu, nu))
    sol = np.empty((nu, n1))
    Zuu = np.empty((nu, nu))
    Eu = np.empty((nu, nu))
    for k in range(k0, -1, -1):
        _load_s(SB, k + 1, S)
        has_b = False
        if k > 0:
            for r in range(Wb.shape[1]):
                if Wb[k, r]:
                    has_b = True
        if kind[k] == 5 and not has_b:
            # fully determined: δu = Ka [δx; 1] with P = [I; Ka], Φ = Ga P.  The
            # products with P are summed in place from the identity block (the order of
            # the NumPy path's Ga P); _matmul with an explicit P gives the same bits but
            # multiplies out the identity block (+0.15 us per determined stage)
            for u in range(nu):
                for m in range(n1):
                    KA[k, u, m] = R[k, u, m]
            for i in range(n1):
                for m in range(n1):
                    Phi[i, m] = Ga[k, i, m]
                for u in range(nu):
                    g = Ga[k, i, n1 + u]
                    for m in range(n1):
                        Phi[i, m] += g * R[k, u, m]
            for i in range(nz):
                for m in range(n1):
                    HP[i, m] = Ha[k, i, m]
                for u in range(nu):
                    h = Ha[k, i, n1 + u]
                    for m in range(n1):
                        HP[i, m] += h * R[k, u, m]
            _matmul(S, Phi, SP)
            _matmul_tn(Phi, SP, Sw)  # Sw = Φ^T S Φ + P^T Ha P
            for i in range(n1):
                for m in range(n1):
                    v = HP[i, m]
                    for u in range(nu):
                        v += R[k, u, i] * HP[n1 + u, m]
                    Sw[i, m] += v
            # Z_uu = H_uu + G_u^T S G_u and W = Ha[u, :] P + G_u^T S Φ at S = S(k+1)
            for i in range(n1):
                for u in range(nu):
                    Gu[i, u] = Ga[k, i, n1 + u]
            _matmul_tn(Gu, S, GS)
            _matmul(GS, Gu, Zuu)
            for u in range(nu):
                for v in range(nu):
                    Zuu[u, v] += Ha[k, n1 + u, n1 + v]
            for u in range(nu):
                for v in range(nu):
                    Zall[k, u, v] = 0.5 * (Zuu[u, v] + Zuu[v, u]) if nu > 1 else Zuu[u, v]
            _matmul(GS, Phi, GP)
            for u in range(nu):
                for m in range(n1):
                    R[k, u, oW + m] = HP[n1 + u, m] + GP[u, m]
            if nu == 1:
                e = -R[k, 0, oE + n1]
                for m in range(n1):
                    R[k, 0, oO + m] = R[k, 0, oW + m] / e
            else:  # ω = -C_u^{-T} W
                for u in range(nu):
                    for v in range(nu):
                        Eu[u, v] = R[k, u, oE + n1 + v]
                _lu_solve(Eu, R[k, :, oW:oW + n1], R[k, :, oO:oO + n1], np.bool_(True))
                for u in range(nu):
                    for m in range(n1):
                        R[k, u, oO + m] = -R[k, u, oO + m]
            rowidx[k, nu] = nu
            _store_sym(SB, k, Sw)
            kind[k] = 1
            info[3] += 1
            continue
        has_c = False
        for r in range(Wc.shape[1]):
            if Wc[k, r]:
                has_c = True
        if has_b or kind[k] == 5:
            _stage_z(Ga, Ha, k, S, T, Zbuf)
            info[2] = 0
            return k
        if has_c:
            _stage_z(Ga, Ha, k, S, T, Zbuf)
            st = 1
            if null_space is not None:  # (a branch numba prunes for None: see above)
                if nu > 1:
                    st = _row_stage(k, Wc, Ca, Zbuf, thr_rel, convexify, SB, KA, Zall, R,
                                    rowidx)
            if st == 0:
                kind[k] = 2
                continue
            if st == 2:
                info[0] = 2
                return -2 - k
            info[2] = 0
            return k
        _stage_z(Ga, Ha, k, S, T, Z)
        if nu == 1:
            z = Z[n1, n1]
            Zall[k, 0, 0] = z
            if not z > 0.0:
                if not convexify:
                    info[0] = 1
                    return -2 - k
                t = 1.5 * _pmax(0.0, -z) + reg * _pmax(1.0, abs(z))
                tau[k] = t
                pd[k] = False
                info[1] = 1
                z += t
            mz = -z
            for m in range(n1):
                KA[k, 0, m] = Z[n1, m] / mz
            for i in range(n1):
                zi = Z[i, n1]
                for m in range(n1):
                    Sw[i, m] = Z[i, m] + zi * KA[k, 0, m]
        else:
            for u in range(nu):
                for v in range(nu):
                    Zall[k, u, v] = Z[n1 + u, n1 + v]
                    Zuu[u, v] = Z[n1 + u, n1 + v]
            if not _cholesky(Zuu, L):
                if not convexify:
                    info[0] = 1
                    return -2 - k
                for i in range(nz):
                    for m in range(nz):
                        Zbuf[i, m] = Z[i, m]
                info[2] = 1
                return k
            _cho_solve(L, Z[n1:, :n1], sol)  # Z_uu^{-1} [Z_ux | z_u]
            for u in range(nu):
                for m in range(n1):
                    KA[k, u, m] = -sol[u, m]
            for i in range(n1):
                for u in range(nu):
                    Zau[i, u] = Z[i, n1 + u]
            _matmul(Zau, sol, ZS)
            for i in range(n1):
                for m in range(n1):
                    Sw[i, m] = Z[i, m] - ZS[i, m]
        _store_sym(SB, k, Sw)
    return -1


@_njit
def forward(KA, fx, fu, d, SB, S_N, s_N, kind, R, rowidx, affine, dx0, dx, du, dlam, dmu):
    """Forward run (2.76)/(2.79) on the buffers of a compiled backward run.

    Parameters
    ----------
    KA, fx, fu, d, SB, S_N, s_N, kind, R, rowidx
        Gains, dynamics, value functions and stage data.
    affine
        Keep the affine terms.
    dx0
        δx(0).
    dx, du, dlam, dmu
        Outputs.

    Notes
    -----
    δx(k+1) = (f_x + f_u K) δx + (d + f_u k), δu = K δx + k, δλ(k) = S δx + T (the
    Ĉ_x^T μ̂ terms of the back-propagated stages are added by
    :func:`.back_propagation_kernels.multipliers`), the multipliers ω = Om [δx; 1] of
    the kind-1/2 stages, and δλ(N) = S(N) δx(N) + s(N).
    """
    N = KA.shape[0]
    nu = KA.shape[1]
    n1 = KA.shape[2]
    nx = n1 - 1
    oO = R.shape[2] - n1
    for i in range(nx):
        dx[0, i] = dx0[i]
    for k in range(N):
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                g = 0.0
                for u in range(nu):
                    g += fu[k, i, u] * KA[k, u, j]
                acc += (fx[k, i, j] + g) * dx[k, j]
            if affine:
                g = 0.0
                for u in range(nu):
                    g += fu[k, i, u] * KA[k, u, nx]
                acc += d[k, i] + g
            dx[k + 1, i] = acc
        for u in range(nu):
            acc = 0.0
            for j in range(nx):
                acc += KA[k, u, j] * dx[k, j]
            du[k, u] = acc + KA[k, u, nx] if affine else acc
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                acc += SB[k, i * n1 + j] * dx[k, j]
            if affine:
                acc += SB[k, i * n1 + nx]
            dlam[k, i] = acc
        if kind[k] == 1 or kind[k] == 2:
            for r in range(rowidx[k, nu]):
                acc = 0.0
                for j in range(nx):
                    acc += R[k, r, oO + j] * dx[k, j]
                if affine:
                    acc += R[k, r, oO + nx]
                dmu[k, rowidx[k, r]] = acc
    for i in range(nx):
        acc = 0.0
        for j in range(nx):
            acc += S_N[i, j] * dx[N, j]
        dlam[N, i] = acc + s_N[i] if affine else acc
