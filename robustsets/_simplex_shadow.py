"""The shadow-vertex walk of the dense simplex: a 2-D image of ``{x : G x <= h}`` by pivots.

:meth:`robustsets.lp.LinearProgram.shadow_vertices` (projections onto two coordinates,
2-D images of polytopes known by inequalities) needs the maximisers of
``(cos θ c1 + sin θ c2)·x`` for every θ.  Starting from the optimal basis of
:class:`~robustsets._simplex.DenseSimplex` for ``c1``, one pivot per breakpoint of θ
walks the vertices of the image in angular order (the multipliers of a basis are
sinusoids in θ, and the first one to turn negative is released); the whole path is then
certified in one batched check (fresh inverses, condition numbers, primal feasibility,
the multipliers at both ends of every interval).

The pivots are those of :mod:`robustsets._simplex` (its ratio test, Bland's rule after
:data:`~robustsets._simplex.DEGENERATE_SWITCH` degenerate pivots at one breakpoint, a
fresh inverse every :data:`~robustsets._simplex.REFACTOR` pivots), run on the
simplex's state, which the walk leaves at its last basis.  Sibling of
:mod:`robustsets._simplex_batch` (many objectives at once).

Cost: one pivot (O(m n + n²)) per basis on the path, plus one batched check.
"""

from __future__ import annotations

from math import hypot as _hypot

import numpy as np

from ._simplex import DEGENERATE_SWITCH, REFACTOR, DenseSimplex, _blocking_row

__all__ = ["shadow_walk"]


def shadow_walk(S: DenseSimplex, c1: np.ndarray, c2: np.ndarray) -> np.ndarray | None:
    """Shadow-vertex walk: maximisers of ``c(θ)·x``, ``c(θ) = cos θ c1 + sin θ c2``,
    for θ sweeping ``[0, 2π)``, with a certificate for every θ.

    Parameters
    ----------
    S : DenseSimplex
        The system ``G x <= h``; the walk starts from its basis (a crash, with phase 1
        if needed, when it has none) and leaves its last basis there.
    c1, c2 : ndarray
        The two objectives (n,), in the simplex's variables.

    Returns
    -------
    ndarray or None
        The distinct vertices ``x_k`` (rows, in angular order), or None when the walk
        cannot finish or certify (unbounded, pivot cap, a failed check).

    Notes
    -----
    From the optimal basis at θ = 0 the multipliers are ``λ(θ) = cos θ p + sin θ q``
    (``p = G_B^{-T} c1``, ``q = G_B^{-T} c2``); component i stays nonnegative until
    ``θ = atan2(q_i, p_i) + π/2``.  At the first such breakpoint θ* that row is
    released and the ratio test picks the entering row; the new basis keeps the old
    multipliers at θ* (the released one was 0), so it is optimal at θ* again, and the
    walk goes on until θ passes 2π.  Every basis ``B_k`` of the path is optimal on
    its interval ``[θ_k, θ_{k+1}]``.

    Certificate (after the walk, batched over the path): fresh inverses of all
    ``G_{B_k}`` (condition number at most ``1/tol.rank``), their vertices ``x_k``
    feasible to ``feasibility · (1 + max |h|)``, and ``λ_k(θ) >= −feasibility ·
    ‖(c1, c2)‖`` at both ends of the interval (``λ_k(θ)`` is a sinusoid, so it is
    then nonnegative on an interval shorter than π).  Hence
    ``h(θ) = c(θ)·x_k`` on ``[θ_k, θ_{k+1}]`` and the 2-D image
    ``{(c1·x, c2·x)}`` of the polyhedron is the convex hull of the ``(c1·x_k,
    c2·x_k)``.

    Cost: one pivot (O(m n + n²)) per basis on the path, plus one batched check.
    """
    # the optimal basis at θ = 0 (its certificate is part of the path's, below)
    if not S.usable:
        return None
    if S.basis is None and S._start(c1) != "ok":
        return None
    if S._iterate(c1, S.G, S.h) != "optimal" or S.basis is None:
        return None
    S._cold = False
    G, h = S.G, S.h
    B = S.basis.copy()
    Binv = S.Binv.copy()
    x = S.x.copy()
    slack = h - G @ x
    T = (slack <= S.ftol).nonzero()[0]
    GT = G[T]
    theta = 0.0
    two_pi = 2.0 * np.pi
    eta = S.tol.rank  # angular tolerance of a breakpoint
    cscale = float(np.sqrt(c1 @ c1 + c2 @ c2))
    rtol = S.tol.feasibility * cscale
    piv, ftol = S.tol.rank, S.ftol
    bases: list[np.ndarray] = []
    ends: list[float] = [0.0]
    runs: list[int] = []  # for every basis: index of the first basis at its vertex
    run = 0
    since = 0
    same = 0
    C = np.vstack([c1, c2])
    off = 0.5 * np.pi + eta
    n = S.n
    K = np.empty((n + 2, n))  # [G_B^{-1}; multipliers of c1, c2], updated together
    K[:n] = Binv
    K[n:] = C @ Binv
    Binv = K[:n]
    for _ in range(S.max_iter):
        p, q = K[n], K[n + 1]
        ex = np.arctan2(q, p)  # exit angles, relative: θ_exit − θ + η in [0, 2π)
        ex += off - theta
        np.mod(ex, two_pi, out=ex)
        j = int(ex.argmin())
        if _hypot(float(p[j]), float(q[j])) <= rtol:
            # a multiplier vanishing on the whole plane has no exit angle: mask all
            R = np.hypot(p, q)
            ex[R <= rtol] = np.inf
            j = int(ex.argmin())
        th = float(ex[j]) + theta - eta
        bases.append(B)
        runs.append(run)
        if th >= two_pi:
            ends.append(two_pi)
            S.basis, S.Binv, S.x = B, Binv.copy(), x
            S._certified = False
            return _certify_path(S, C, bases, ends, runs, cscale)
        if th <= theta + eta:
            same += 1
            if same >= DEGENERATE_SWITCH:  # Bland's rule at a repeated breakpoint
                tied = np.flatnonzero(ex <= th - theta + 2.0 * eta)
                j = int(tied[np.argmin(B[tied])])
        else:
            same = 0
        theta = max(theta, th)
        ends.append(theta)
        col = Binv[:, j]
        # a tight row blocking the edge gives a degenerate pivot (step 0): found
        # among the tight rows T alone, without the full ratio test
        GdT = GT @ col  # = −G_T d
        k = int(GdT.argmin())  # the largest pivot element among the tight rows
        if GdT[k] < -piv:
            if same >= DEGENERATE_SWITCH:
                k = int((GdT < -piv).nonzero()[0].min())
            r, gr = int(T[k]), -float(GdT[k])
        else:
            Gd = G @ col
            np.negative(Gd, out=Gd)
            cand = (Gd > piv).nonzero()[0]
            if cand.size == 0:
                return None
            r = _blocking_row(Gd, slack, cand, ftol, same >= DEGENERATE_SWITCH)
            gr = float(Gd[r])
            t = max(float(slack[r]), 0.0) / gr
            if t:
                x = x - t * col
                slack -= t * Gd
                run = len(bases)
            slack[r] = 0.0
            T = (slack <= ftol).nonzero()[0]
            GT = G[T]
        w = G[r] @ Binv
        w[j] -= 1.0
        w /= gr
        K += K[:, j, None] * w  # Sherman–Morrison on G_B^{-1} and the multipliers
        B = B.copy()
        B[j] = r
        S.pivots += 1
        since += 1
        if since >= REFACTOR:
            since = 0
            try:
                K[:n] = np.linalg.inv(G[B])
            except np.linalg.LinAlgError:
                S.basis = None
                return None
            K[n:] = C @ Binv
            x = Binv @ h[B]
            slack = h - G @ x
            T = (slack <= ftol).nonzero()[0]
            GT = G[T]
            run = len(bases)
    S.basis = None
    return None


def _certify_path(S: DenseSimplex, C: np.ndarray, bases: list[np.ndarray],
                  ends: list[float], runs: list[int], cscale: float) -> np.ndarray | None:
    """The batched certificate of :func:`shadow_walk`; the path's vertices or None.

    Feasibility is evaluated at one vertex per run of degenerate pivots (``runs``);
    another basis of the run is accepted when that vertex's violation plus its
    distance to it stays within the tolerance (rows have unit norm)."""
    Bs = np.array(bases)
    GB = S.G[Bs]
    try:
        Binvs = np.linalg.inv(GB)
    except np.linalg.LinAlgError:
        return None
    cond = np.abs(GB).sum(axis=1).max(axis=1) * np.abs(Binvs).sum(axis=1).max(axis=1)
    if float(cond.max()) > 1.0 / S.tol.rank:
        return None
    X = np.einsum("kij,kj->ki", Binvs, S.h[Bs])
    R = np.asarray(runs)  # non-decreasing: a run's bases are consecutive
    new = np.empty(R.size, dtype=bool)
    new[0] = True
    np.not_equal(R[1:], R[:-1], out=new[1:])
    first, pos = R[new], np.cumsum(new) - 1
    viol = (S.G @ X[first].T - S.h[:, None]).max(axis=0)
    dist = np.sqrt(np.einsum("ki,ki->k", X - X[R], X - X[R]))
    if float((viol[pos] + dist).max()) > S.ftol:
        return None
    T = np.asarray(ends)
    U = np.column_stack([np.cos(T), np.sin(T)]) @ C  # c(θ) at every interval end
    lam0 = np.einsum("ki,kij->kj", U[:-1], Binvs)
    lam1 = np.einsum("ki,kij->kj", U[1:], Binvs)
    if min(float(lam0.min()), float(lam1.min())) < -S.tol.feasibility * cscale:
        return None
    if float(np.max(T[1:] - T[:-1])) >= np.pi:  # a sinusoid's positive arc is < π
        return None
    return X[first]
