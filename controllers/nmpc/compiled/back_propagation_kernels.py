r"""Compiled (numba) back-propagated stages: the SVD stage of (2.21)-(2.27) and (2.20).

Driven by :mod:`controllers.nmpc.compiled.recursion` and :mod:`controllers.nmpc.compiled.qp`;
importing this module imports numba.  :func:`chain` does what the reference
:func:`controllers.nmpc.engine.recursion.constrained_stage` (with
:func:`~controllers.nmpc.engine.recursion.stage_rows` and
:func:`~controllers.nmpc.engine.recursion.orthonormal_rows`) does for a run of stages
that receive rows from the stage above or hold rows the other stage kernels cannot take
(more rows than inputs, dependent rows, working state rows): per stage the working rows
:math:`E = [C_a(k, idx_c);\ [\hat C_x | \hat c](k+1) G_a(k);\ \bar C_a(k, idx_b)]`, the
SVD :math:`E_u = U \Sigma V^T`, rank r by ``thr_rel`` times the row scale, the rows
:math:`U_0^T E_a` that δu(k) cannot meet re-orthonormalised and sent to k-1, and the
null-space solve with a Cholesky factor of :math:`V_0^T Z_{uu} V_0`.  :func:`terminal`
is (2.20)'s terminal rows, :func:`multipliers` these stages' part of the forward run.
Same formulas and operation order as the reference (products summed in index order), so
the results agree to rounding; the SVDs are LAPACK's (gesdd) in both paths.

It is a module of its own, called from Python between runs of
:func:`.recursion_kernels.backward`, so that a problem that never has such a stage
never compiles it (the SVDs are the dearest code to compile).

Buffer layouts (besides those of :mod:`controllers.nmpc.compiled.recursion`), with
``pmax = nc + nx + ncs``:

* ``BPF`` (N+1, pmax, n1 + nx + nu) float: per stage [Om | Bq | Ar] -- the working-row
  multiplier map ω = Om [δx; 1] + Bq μ̂(k) (p rows), Bq (p, q) and Ar (p, r); row N holds
  the terminal B (pb, q) in the Bq columns;
* ``BPG`` (N, nu, nu + 2 n1) float: [V^T | Ma | C~_a] -- the right singular vectors of
  E_u, μ~ = Ma [δx; 1] (r rows) and [C~_x | c~] (r rows);
* ``CH`` (N+1, nx, n1) float: [Ĉ_x | ĉ](k) (q rows), the rows sent from k to k-1
  (row N: the terminal rows);
* ``BPI`` (N+1, 5 + pmax) int64: [p1, p2, pb, q, r, idx_c (p1), idx_b (pb)].

Cost: O((n + m + p)^3) per stage.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba
from .linalg_kernels import _matmul, _matmul_tn, _stage_z
from .null_space_kernels import _reduced_gains

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["chain", "terminal", "multipliers", "DONE", "REFERENCE"]

#: status codes of :func:`chain` (``status[0]``)
DONE, REFERENCE = 0, 1


@_njit
def _orthonormal_rows(M, v, thr, Chat, chat, B):
    """(2.23)'s re-orthonormalisation (the reference ``orthonormal_rows``): SVD M = W s Y^T,
    q = #(s > thr); Ĉ = Y_q^T, ĉ = W_q^T v / s_q, B = W_q / s_q.  Writes Chat[:q],
    chat[:q], B[:, :q]; returns (q, max |v - W_q W_q^T v|)."""
    p = M.shape[0]
    if p == 0:
        return 0, 0.0
    W, s, Yt = np.linalg.svd(M, full_matrices=False)
    q = 0
    for i in range(s.shape[0]):
        if s[i] > thr:
            q += 1
    n = M.shape[1]
    for i in range(q):
        for j in range(n):
            Chat[i, j] = Yt[i, j]
    wv = np.empty(q)
    for i in range(q):
        acc = 0.0
        for j in range(p):
            acc += W[j, i] * v[j]
        wv[i] = acc
        chat[i] = acc / s[i]
    worst = 0.0
    for j in range(p):
        acc = 0.0
        for i in range(q):
            acc += W[j, i] * wv[i]
        res = abs(v[j] - acc)
        if res > worst or res != res:
            worst = res
        for i in range(q):
            B[j, i] = W[j, i] / s[i]
    return q, worst


@_njit
def _stage(k, Z, E, p1, p2, nx, nu, thr_rel, SB, KA, Zall, BPF, BPG, CH, BPI, fout):
    """One back-propagated stage from Z(k) and its rows E (p, nz); returns DONE, REFERENCE
    (non-finite rows or a reduced Hessian that is not positive definite: the reference
    routine takes the stage) -- the buffers of stage k are written on DONE only."""
    n1 = nx + 1
    nz = n1 + nu
    p = E.shape[0]
    amax = 0.0
    for i in range(p):
        for m in range(nz):
            v = E[i, m]
            if not np.isfinite(v):
                return REFERENCE
            if m != nx and abs(v) > amax:
                amax = abs(v)
    thr = thr_rel * (amax if amax > 1.0 else 1.0)
    Eu = np.empty((p, nu))
    Ea = np.empty((p, n1))
    for i in range(p):
        for m in range(n1):
            Ea[i, m] = E[i, m]
        for m in range(nu):
            Eu[i, m] = E[i, n1 + m]
    U, sig, Vt = np.linalg.svd(Eu, full_matrices=True)
    r = 0
    for i in range(sig.shape[0]):
        if sig[i] > thr:
            r += 1
    Ar = np.empty((p, r))  # U_r / σ_r: multipliers of the rows from μ~ (2.57)
    for i in range(p):
        for j in range(r):
            Ar[i, j] = U[i, j] / sig[j]
    Vr = np.empty((nu, r))
    V0 = np.empty((nu, nu - r))
    for i in range(nu):
        for j in range(r):
            Vr[i, j] = Vt[j, i]
        for j in range(nu - r):
            V0[i, j] = Vt[r + j, i]
    Ct = np.empty((r, n1))  # [C~_x | c~] = Ar^T E_a (2.24)
    _matmul_tn(Ar, Ea, Ct)
    q = 0
    if r < p:  # rows that δu(k) cannot meet go back to k-1 (2.23)
        U0 = np.empty((p, p - r))
        for i in range(p):
            for j in range(p - r):
                U0[i, j] = U[i, r + j]
        raw = np.empty((p - r, n1))
        _matmul_tn(U0, Ea, raw)
        Mx = np.empty((p - r, nx))
        vx = np.empty(p - r)
        for i in range(p - r):
            for j in range(nx):
                Mx[i, j] = raw[i, j]
            vx[i] = raw[i, nx]
        Chat = np.empty((p - r, nx))
        chat = np.empty(p - r)
        Bw = np.empty((p - r, p - r))
        q, incons = _orthonormal_rows(Mx, vx, thr, Chat, chat, Bw)
        if incons > fout[0]:  # (Python's max: a NaN residual does not replace)
            fout[0] = incons
        for i in range(q):
            for j in range(nx):
                CH[k, i, j] = Chat[i, j]
            CH[k, i, nx] = chat[i]
        oB = n1
        for i in range(p):  # Bq = U_0 Bw
            for j in range(q):
                acc = 0.0
                for m in range(p - r):
                    acc += U0[i, m] * Bw[m, j]
                BPF[k, i, oB + j] = acc
    # δu = V_r u_r + V_0 w, u_r = -(C~_x δx + c~), w from (2.27); μ~ = Ma [δx; 1] (2.65)
    Zs = np.empty((nu, nu))
    Zua = np.empty((nu, n1))
    Ka = np.empty((nu, n1))
    Ma = np.empty((r, n1))
    if not _reduced_gains(Z, Vr, V0, Ct, Zs, Zua, Ka, Ma):
        return REFERENCE
    # [S | T] = Z[x, :] + Z_ux^T Ka + C~_x^T Ma (2.26), (2.77)
    Zux = np.empty((nu, nx))
    for u in range(nu):
        for j in range(nx):
            Zux[u, j] = Zua[u, j]
    ZKa = np.empty((nx, n1))
    _matmul_tn(Zux, Ka, ZKa)
    Ctx = np.empty((r, nx))
    for i in range(r):
        for j in range(nx):
            Ctx[i, j] = Ct[i, j]
    CMa = np.empty((nx, n1))
    _matmul_tn(Ctx, Ma, CMa)
    for i in range(nx):
        for j in range(nx):
            a = (Z[i, j] + ZKa[i, j]) + CMa[i, j]
            b = (Z[j, i] + ZKa[j, i]) + CMa[j, i]
            SB[k, i * n1 + j] = 0.5 * (a + b)
        t = (Z[i, nx] + ZKa[i, nx]) + CMa[i, nx]
        SB[k, i * n1 + nx] = t
        SB[k, nx * n1 + i] = t
    SB[k, nx * n1 + nx] = 0.0
    for u in range(nu):
        for m in range(n1):
            KA[k, u, m] = Ka[u, m]
        for v in range(nu):
            Zall[k, u, v] = Zs[u, v]
            BPG[k, u, v] = Vt[u, v]
    for i in range(r):
        for m in range(n1):
            BPG[k, i, nu + m] = Ma[i, m]
            BPG[k, i, nu + n1 + m] = Ct[i, m]
    Om = np.empty((p, n1))  # ω = Ar Ma [δx; 1] (+ Bq μ̂)
    _matmul(Ar, Ma, Om)
    oA = n1 + nx
    for i in range(p):
        for m in range(n1):
            BPF[k, i, m] = Om[i, m]
        for j in range(r):
            BPF[k, i, oA + j] = Ar[i, j]
    BPI[k, 0] = p1
    BPI[k, 1] = p2
    BPI[k, 2] = p - p1 - p2
    BPI[k, 3] = q
    BPI[k, 4] = r
    return DONE


@_njit
def chain(k0, Ga, Ha, Ca, Cba, Wc, Wb, SB, KA, Zall, tau, pd, kind, BPF, BPG, CH, BPI,
          thr_rel, status, fout):
    """Back-propagated stages from k0 down while rows are received from the stage above.

    Parameters
    ----------
    k0
        First stage: it has rows the stage kernels cannot take, or receives
        ``BPI[k0+1, 3]`` rows ``CH[k0+1]`` from stage k0+1 (k0 = N-1: the terminal rows).
    Ga, Ha, Ca, Cba
        Stage blocks.
    Wc, Wb
        Working sets.
    SB, KA, Zall, tau, pd, kind
        The run's buffers (S(k0+1) read from SB; stage rows written).
    BPF, BPG, CH, BPI
        The back-propagation buffers (module docstring).
    thr_rel
        Relative rank threshold.
    status
        int64 (2,) output: [code, stage] -- :data:`DONE` (stage: the next stage for the
        stage kernels, -1 when stage 0 is done) or :data:`REFERENCE` (stage: the stage
        the reference routine must take, with the rows received in CH/BPI).
    fout
        float64 (1,): the largest residual of dependent inconsistent rows (updated).

    Returns
    -------
    int
        The number of stages taken.

    Notes
    -----
    Stage k's rows: the working mixed rows, the q rows of CH[k+1] times G_a(k) (the
    affine column as in Ga), the working state rows of stages k > 0, in this order.
    """
    N = Ga.shape[0]
    n1 = Ga.shape[1]
    nz = Ga.shape[2]
    nu = nz - n1
    nx = n1 - 1
    nc = Wc.shape[1]
    ncs = Wb.shape[1]
    S = np.empty((n1, n1))
    T = np.empty((n1, nz))
    Z = np.empty((nz, nz))
    taken = 0
    k = k0
    while k >= 0:
        q_in = BPI[k + 1, 3] if (k + 1 == N or kind[k + 1] == 3) else 0
        if taken > 0 and q_in == 0:
            break
        for i in range(n1):
            for j in range(n1):
                S[i, j] = SB[k + 1, i * n1 + j]
        _stage_z(Ga, Ha, k, S, T, Z)
        p1 = 0
        for r in range(nc):
            if Wc[k, r]:
                p1 += 1
        pb = 0
        if k > 0:
            for r in range(ncs):
                if Wb[k, r]:
                    pb += 1
        p = p1 + q_in + pb
        E = np.empty((p, nz))
        i = 0
        for r in range(nc):
            if Wc[k, r]:
                for m in range(nz):
                    E[i, m] = Ca[k, r, m]
                BPI[k, 5 + i] = r
                i += 1
        for j in range(q_in):  # [Ĉ_x | ĉ] G_a(k), each entry summed in index order
            for m in range(nz):
                acc = 0.0
                for s in range(n1):
                    acc += CH[k + 1, j, s] * Ga[k, s, m]
                E[i, m] = acc
            i += 1
        if pb:
            for r in range(ncs):
                if Wb[k, r]:
                    for m in range(nz):
                        E[i, m] = Cba[k, r, m]
                    BPI[k, 5 + i - q_in] = r
                    i += 1
        code = _stage(k, Z, E, p1, q_in, nx, nu, thr_rel, SB, KA, Zall, BPF, BPG, CH, BPI,
                      fout)
        if code != DONE:
            status[0] = REFERENCE
            status[1] = k
            return taken
        tau[k] = 0.0
        pd[k] = True
        kind[k] = 3
        taken += 1
        k -= 1
    status[0] = DONE
    status[1] = k
    return taken


@_njit
def terminal(Wb, Cbx, cb, affine, thr_rel, CH, BPF, BPI, fout):
    """The working state rows at N, orthonormalised (2.20) (reference ``terminal_rows``).

    Parameters
    ----------
    Wb
        Working state rows (row N is read).
    Cbx, cb
        State rows and values, (N+1, ncs, nx) and (N+1, ncs).
    affine
        Use cb(N) (else 0).
    thr_rel
        Relative rank threshold.
    CH, BPF, BPI
        Outputs: row N holds [Ĉ_x(N) | ĉ(N)], B (pb, q) in the Bq columns and
        [0, 0, pb, q, 0, idx_b].
    fout
        float64 (1,): the residual of dependent inconsistent rows (set).

    Returns
    -------
    int
        q, the number of rows sent to stage N-1; -1 for non-finite rows (the reference
        routine takes them, nothing written).
    """
    N = Wb.shape[0] - 1
    ncs = Wb.shape[1]
    nx = Cbx.shape[2]
    n1 = nx + 1
    pb = 0
    for r in range(ncs):
        if Wb[N, r]:
            BPI[N, 5 + pb] = r
            pb += 1
    M = np.empty((pb, nx))
    v = np.empty(pb)
    amax = 0.0
    for i in range(pb):
        r = BPI[N, 5 + i]
        for j in range(nx):
            M[i, j] = Cbx[N, r, j]
            if not np.isfinite(M[i, j]):
                return -1
            if abs(M[i, j]) > amax:
                amax = abs(M[i, j])
        v[i] = cb[N, r] if affine else 0.0
    thr = thr_rel * (amax if amax > 1.0 else 1.0)
    Chat = np.empty((pb, nx))
    chat = np.empty(pb)
    B = np.empty((pb, pb))
    q, incons = _orthonormal_rows(M, v, thr, Chat, chat, B)
    fout[0] = incons
    for i in range(q):
        for j in range(nx):
            CH[N, i, j] = Chat[i, j]
        CH[N, i, nx] = chat[i]
    for i in range(pb):
        for j in range(q):
            BPF[N, i, n1 + j] = B[i, j]
    BPI[N, 0] = 0
    BPI[N, 1] = 0
    BPI[N, 2] = pb
    BPI[N, 3] = q
    BPI[N, 4] = 0
    return q


@_njit
def multipliers(kind, BPF, CH, BPI, affine, dx, dlam, dmu, dmub):
    """The back-propagated stages' share of the forward run (2.57), (2.65).

    Parameters
    ----------
    kind
        Stage kinds (3: back-propagated).
    BPF, CH, BPI
        The back-propagation buffers (module docstring).
    affine
        Keep the affine terms.
    dx
        δx of the forward run.
    dlam, dmu, dmub
        δλ (the Ĉ_x^T μ̂ terms are added) and the multipliers (``dmub`` zero on entry;
        the rows of the back-propagated stages and of N are written).

    Notes
    -----
    Stages in increasing order: δλ(k) += Ĉ_x(k)^T μ̂(k) and ω = Om [δx; 1] + B_q μ̂(k),
    whose rows after the mixed ones are μ̂(k+1) (μ̂(k) = 0 when stage k-1 is not
    back-propagated); at N, δλ(N) += Ĉ_x(N)^T μ̂(N) and the terminal rows' multipliers
    B μ̂(N).  O(N p (n + q)).
    """
    N = kind.shape[0]
    nx = dx.shape[1]
    n1 = nx + 1
    mh = np.zeros(nx)  # μ̂ passed from stage k-1 to k (mq entries)
    mq = 0
    om = np.empty(BPF.shape[1])
    for k in range(N):
        if kind[k] != 3:
            mq = 0
            continue
        p1 = BPI[k, 0]
        p2 = BPI[k, 1]
        pb = BPI[k, 2]
        q = BPI[k, 3]
        if mq != q:  # the rows k sent back were not received (k = 0): μ̂ = 0
            for j in range(q):
                mh[j] = 0.0
        for i in range(nx):
            acc = 0.0
            for j in range(q):
                acc += CH[k, j, i] * mh[j]
            dlam[k, i] += acc
        for i in range(p1 + p2 + pb):
            acc = 0.0
            for j in range(nx):
                acc += BPF[k, i, j] * dx[k, j]
            if affine:
                acc += BPF[k, i, nx]
            b = 0.0
            for j in range(q):
                b += BPF[k, i, n1 + j] * mh[j]
            om[i] = acc + b if q else acc
        for i in range(p1):
            dmu[k, BPI[k, 5 + i]] = om[i]
        for i in range(p2):
            mh[i] = om[p1 + i]
        mq = p2
        for i in range(pb):
            dmub[k, BPI[k, 5 + p1 + i]] = om[p1 + p2 + i]
    q = BPI[N, 3]
    if mq > 0 and mq == q:  # μ̂(N): the terminal rows' multipliers
        for i in range(nx):
            acc = 0.0
            for j in range(q):
                acc += CH[N, j, i] * mh[j]
            dlam[N, i] += acc
        for i in range(BPI[N, 2]):
            acc = 0.0
            for j in range(q):
                acc += BPF[N, i, n1 + j] * mh[j]
            dmub[N, BPI[N, 5 + i]] = acc
