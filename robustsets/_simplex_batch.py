r"""Many objectives over one system at once: the dense simplex vectorised over k objectives.

:meth:`robustsets.lp.LinearProgram.maximize_batch` (support functions of a batch of
directions, bounding boxes, containment tests) solves ``max c_i·x  s.t.  G x <= h`` for
the rows ``c_i`` of a (k, n) matrix ``C``.  The reference is the loop
``[DenseSimplex.maximize(c_i)]``: each warm solve is a handful of pivots, but every pivot
is a dozen small numpy calls, so at n <= 20 the fixed cost of the calls (a few µs each),
not arithmetic, sets the time.  Here the k solves advance together and every step is
one numpy call over all of them, so k directions cost about as many calls as one.

Method
------
0. *Fresh system.*  When the simplex has no basis yet and the origin is feasible, every
   objective gets its own crash vertex: the crash of the single solve (from the origin,
   n steps along the objective projected onto the null space of the rows made tight so
   far, each ending where a new row blocks; any null-space direction when the
   objective is spanned, the reverse one when only that is blocked), vectorised over
   the objectives.  Each starts near its own optimum (measured: 20 random directions
   on 4n random rows need 1 batched pivot at n = 2–4, 5 at n = 12, 11 at n = 20,
   against 3/5/21/38 from one shared crash vertex).  Otherwise (the origin infeasible)
   the single crash with its phase 1 gives one basis for all.
1. *Cached bases.*  The :class:`~robustsets._simplex.DenseSimplex` keeps up to
   :data:`~robustsets._simplex.CACHE` certified optimal bases of earlier solves (their
   vertices ``x_j`` and fresh inverses ``G_{B_j}^{-1}``).  For every objective the
   multipliers of every cached basis, ``λ_{ij} = c_i G_{B_j}^{-1}`` (one (k, q, n)
   product), are checked: ``min λ_{ij} >= −feasibility·‖c_i‖`` certifies ``x_j`` optimal
   for ``c_i`` with no pivot.  The others start from the cached vertex with the largest
   ``c_i·x_j`` (ties broken by the largest ``min λ_{ij}``).
2. *Vectorised pivots.*  Each active objective releases the basis row of its most
   negative multiplier, the ratio test over all m rows (Harris's two-pass test, largest
   pivot element among the ties, as in :mod:`robustsets._simplex`) picks the entering
   row, and the explicit inverses are updated by Sherman–Morrison — one (k, m) and a few
   (k, n, n) array operations per step for all active objectives.  The inverses are
   recomputed every :data:`~robustsets._simplex.REFACTOR` pivots.  An objective leaves
   the batch as soon as its multipliers are nonnegative; it is *dropped* (handed to the
   sequential solver, which has Bland's rule and the HiGHS fallback) when no row blocks
   its edge (suspected unboundedness), after
   :data:`~robustsets._simplex.DEGENERATE_SWITCH` consecutive degenerate pivots, or when
   the pivot cap of a warm solve is reached.
3. *Certificate.*  The optimal bases are certified exactly as a single solve is
   (:meth:`DenseSimplex._certify`), batched: fresh inverses, condition number at most
   ``1/rank``, ``G x <= h + feasibility·(1 + max|h|)``, ``‖G_B^{-1} G_B − I‖_max <=
   feasibility`` and ``λ >= −feasibility·‖c‖``.  Certified bases join the cache.

Every objective not certified here is reported as such; the caller solves it by the
sequential path, so the answers are those of the reference up to the choice among
equally good maximisers.

Cost: the batched crash (n steps of O(k (m n + n²))) on a fresh system, or one
(k, q, n²) product for the cache screen; then per batched pivot O(k (m n + n²))
arithmetic in O(1) numpy calls; the number of batched pivots is the largest number any
objective needs.
"""

from __future__ import annotations

import numpy as np

from ._simplex import CACHE, DEGENERATE_SWITCH, REFACTOR, DenseSimplex

__all__ = ["maximize_batch"]


def maximize_batch(S: DenseSimplex, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Certified maximisers of ``c_i·x`` over ``{x : G x <= h}`` for every row of C.

    Parameters
    ----------
    S : DenseSimplex
        The system; when it has no basis yet, each objective crashes from the origin
        (origin feasible), or the single crash with phase 1 finds one basis first.
    C : ndarray
        Objectives (k, n), in the simplex's variables.

    Returns
    -------
    ok : ndarray
        (k,) bool: whether objective i was solved and certified here.
    X : ndarray
        (k, n) maximisers; rows where ``ok`` is False are NaN.

    Notes
    -----
    See the module docstring.  Cost O(n k (m n + n²)) for the batched crash of a fresh
    system or O(k q n²) for the cache screen (q cached bases), plus O(k (m n + n²)) per
    batched pivot.
    """
    C = np.asarray(C, dtype=float)
    k, n = C.shape
    ok = np.zeros(k, dtype=bool)
    X = np.full((k, n), np.nan)
    S.iterations = 0
    if k == 0 or not S.usable:
        return ok, X
    G, h, tol = S.G, S.h, S.tol
    dtol = tol.feasibility * np.sqrt(np.einsum("ij,ij->i", C, C))
    crashed = None
    if S.basis is None and float(np.min(h)) >= -S.ftol:  # origin feasible: own crashes
        crashed = _crash_batch(S, C)
    if crashed is not None:
        act, B, Binv = crashed
        if act.size == 0:
            return ok, X
        x0 = np.einsum("kij,kj->ki", Binv, h[B])
    else:
        if S.basis is None and S._start(C[0]) != "ok":  # a feasible basis (phase 1)
            return ok, X
        act, B, Binv, x0 = _warm_starts(S, C, dtol, ok, X)
        if act.size == 0:
            return ok, X
    # ---- 2. vectorised pivots (no iterate is kept: the certificate recomputes it)
    slack = h[None, :] - x0 @ G.T
    Ca, da = C[act], dtol[act]
    alive = np.ones(act.size, dtype=bool)
    degenerate = np.zeros(act.size, dtype=int)
    piv, ftol = tol.rank, S.ftol
    Gt = -G.T  # (n, m): col @ Gt = G d for the edge d = −col
    finished: list[tuple[np.ndarray, np.ndarray]] = []  # (indices into C, bases)
    since = 0
    # rows that have left the batch keep being updated until the arrays are compacted
    # (fewer calls); their values are never read, so overflow there is harmless
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rows = np.arange(act.size)
        for step_no in range(S.warm_cap + 1):
            S.iterations = step_no
            lam = (Ca[:, None, :] @ Binv)[:, 0, :]
            j = lam.argmin(axis=1)
            col = Binv[rows, :, j]  # (ka, n)
            Gd = col @ Gt  # G d, (ka, m)
            cand = Gd > piv
            sc = np.maximum(slack, 0.0)
            tmax = np.where(cand, (sc + ftol) / Gd, np.inf).min(axis=1)
            opt = lam[rows, j] >= -da
            # leave: optimal; no blocking row (suspected unbounded) or stalled by
            # degenerate pivots (both left to the sequential solver)
            leave = alive & (opt | (tmax == np.inf) | (degenerate >= DEGENERATE_SWITCH))
            if leave.any():
                done_now = leave & opt
                finished.append((act[done_now], B[done_now]))
                alive &= ~leave
                left = int(alive.sum())
                if left == 0:
                    break
                if 2 * left <= alive.size:  # compact
                    act, B, Binv, slack, Ca, da, degenerate, j, col, Gd, cand, sc, tmax = (
                        a[alive] for a in (act, B, Binv, slack, Ca, da, degenerate, j, col,
                                           Gd, cand, sc, tmax))
                    alive = np.ones(act.size, dtype=bool)
                    rows = np.arange(act.size)
            ties = cand & (sc <= tmax[:, None] * Gd)
            r = np.where(ties, Gd, -np.inf).argmax(axis=1)
            gr = Gd[rows, r]
            sr = sc[rows, r]
            t = sr / gr
            degenerate = np.where(sr > ftol, 0, degenerate + 1)
            slack -= t[:, None] * Gd
            slack[rows, r] = 0.0
            w = (G[r][:, None, :] @ Binv)[:, 0, :]
            w[rows, j] -= 1.0
            w /= gr[:, None]
            Binv += col[:, :, None] * w[:, None, :]
            B[rows, j] = r
            since += 1
            if since >= REFACTOR:
                since = 0
                B, Binv, act, slack, Ca, da, degenerate = (
                    a[alive] for a in (B, Binv, act, slack, Ca, da, degenerate))
                alive = np.ones(act.size, dtype=bool)
                rows = np.arange(act.size)
                try:
                    Binv = np.linalg.inv(G[B])
                except np.linalg.LinAlgError:
                    break  # the active ones go to the sequential solver
                slack = h[None, :] - np.einsum("kij,kj->ki", Binv, h[B]) @ G.T
    return _certify_batch(S, C, dtol, finished, ok, X)


def _crash_batch(S: DenseSimplex, C: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Stage 1 on a fresh system whose origin is feasible: every objective gets its own
    crash vertex (the crash of :meth:`DenseSimplex._crash`, vectorised: from the origin,
    n steps along the objective projected onto the null space of the rows made tight so
    far, each ending where a new row blocks), so that it starts near its optimum.
    Returns ``(act, B, Binv)`` for the objectives whose crash reached a well-conditioned
    vertex (the others are left to the sequential solver), or None when the batched
    inverse fails (the single crash decides then)."""
    G, h = S.G, S.h
    k, n = C.shape
    piv, ftol = S.tol.rank, S.ftol
    U = np.zeros((k, n, n))  # orthonormal rows spanning the tight rows, per objective
    W = np.zeros((k, n), dtype=int)
    slack = np.repeat(h[None, :], k, axis=0)
    good = np.ones(k, dtype=bool)
    floor = piv * np.maximum(np.sqrt(np.einsum("ij,ij->i", C, C)), 1.0)
    rows = np.arange(k)
    eye = np.eye(n)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for s in range(n):
            Us = U[:, :s, :]
            d = C - np.einsum("ks,ksn->kn", np.einsum("kn,ksn->ks", C, Us), Us)
            dn = np.sqrt(np.einsum("kn,kn->k", d, d))
            small = dn <= floor
            if small.any():  # the objective is spanned: any null-space direction
                E = eye[None] - np.einsum("ksn,ksm->knm", Us[small], Us[small])
                cn = np.einsum("knm,knm->km", E, E)
                i = cn.argmax(axis=1)
                d[small] = E[np.arange(E.shape[0]), :, i]
                dn[small] = np.sqrt(cn[np.arange(E.shape[0]), i])
            d /= dn[:, None]
            Gd = d @ G.T
            cand = Gd > piv
            back = ~cand.any(axis=1)
            if back.any():  # blocked only in the reverse sense: walk that way
                Gd[back] = -Gd[back]
                cand[back] = Gd[back] > piv
                good &= cand.any(axis=1)  # blocked in neither sense: a lineality space
            sc = np.maximum(slack, 0.0)
            tmax = np.where(cand, (sc + ftol) / Gd, np.inf).min(axis=1)
            ties = cand & (sc <= tmax[:, None] * Gd)
            r = np.where(ties, Gd, -np.inf).argmax(axis=1)
            W[:, s] = r
            if s == n - 1:
                break
            slack -= (sc[rows, r] / Gd[rows, r])[:, None] * Gd
            g = G[r]
            u = g - np.einsum("ks,ksn->kn", np.einsum("kn,ksn->ks", g, Us), Us)
            U[:, s] = u / np.sqrt(np.einsum("kn,kn->k", u, u))[:, None]
    act = np.flatnonzero(good)
    B = W[act]
    GB = G[B]
    try:
        Binv = np.linalg.inv(GB)
    except np.linalg.LinAlgError:
        return None
    cond = np.abs(GB).sum(axis=1).max(axis=1) * np.abs(Binv).sum(axis=1).max(axis=1)
    well = cond <= 1.0 / S.tol.rank
    return act[well], B[well], Binv[well]


def _warm_starts(S: DenseSimplex, C: np.ndarray, dtol: np.ndarray, ok: np.ndarray,
                 X: np.ndarray) -> tuple[np.ndarray, ...]:
    """Stage 1 on a system with a basis: objectives certified by a cached basis are
    written to ``ok``/``X``; the others get the best cached basis as their start.
    Returns ``(act, B, Binv, x)`` for the objectives left."""
    assert S.basis is not None
    k = C.shape[0]
    # the cached certified bases (the current basis when nothing is cached)
    if S._nc:
        qB, qX, qBinv = S._cB[: S._nc], S._cX[: S._nc], S._cBinv[: S._nc]
        qok = S._cok[: S._nc]
    else:
        qB, qX, qBinv = S.basis[None], S.x[None], S.Binv[None]
        qok = np.array([S._certified])
    if qok.size == 1 and not qok[0]:  # a fresh crash basis, nothing certified yet
        act = np.arange(k)
        start = np.zeros(k, dtype=int)
    else:
        lam_min = np.einsum("ij,qjl->iql", C, qBinv).min(axis=2)  # (k, q)
        good = (lam_min >= -dtol[:, None]) & qok[None, :]
        done = good.any(axis=1)
        if done.any():
            first = np.argmax(good[done], axis=1)
            X[done] = qX[first]
            ok[done] = True
        act = np.flatnonzero(~done)
        if act.size == 0:
            return act, qB[:0], qBinv[:0], qX[:0]
        vals = C[act] @ qX.T  # (ka, q)
        vmax = vals.max(axis=1, keepdims=True)
        near = vals >= vmax - S.ftol * np.maximum(1.0, np.abs(vmax))
        start = np.argmax(np.where(near, lam_min[act], -np.inf), axis=1)
    return act, qB[start].copy(), qBinv[start].copy(), qX[start]


def _certify_batch(S: DenseSimplex, C: np.ndarray, dtol: np.ndarray,
                   finished: list[tuple[np.ndarray, np.ndarray]], ok: np.ndarray,
                   X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stage 3: the certificate of a single solve, batched, for the bases that left the
    pivots optimal; certified ones are written to ``ok``/``X`` and cached."""
    if not finished:
        return ok, X
    G, h, tol, n, ftol = S.G, S.h, S.tol, S.n, S.ftol
    idx = np.concatenate([f[0] for f in finished])
    Bf = np.concatenate([f[1] for f in finished])
    GB = G[Bf]
    try:
        Binvf = np.linalg.inv(GB)
    except np.linalg.LinAlgError:
        return ok, X
    cond = np.abs(GB).sum(axis=1).max(axis=1) * np.abs(Binvf).sum(axis=1).max(axis=1)
    xf = np.einsum("kij,kj->ki", Binvf, h[Bf])
    viol = (xf @ G.T - h[None, :]).max(axis=1)
    inv_res = np.abs(Binvf @ GB - np.eye(n)).max(axis=(1, 2))
    lamf = np.einsum("kj,kjl->kl", C[idx], Binvf).min(axis=1)
    cert = ((cond <= 1.0 / tol.rank) & (viol <= ftol) & (inv_res <= tol.feasibility)
            & (lamf >= -dtol[idx]))
    if not cert.any():
        return ok, X
    idx, Bf, Binvf, xf = idx[cert], Bf[cert], Binvf[cert], xf[cert]
    X[idx] = xf
    ok[idx] = True
    _remember_many(S, Bf, xf, Binvf)
    return ok, X


def _remember_many(S: DenseSimplex, B: np.ndarray, X: np.ndarray, Binv: np.ndarray) -> None:
    """Add certified bases to the simplex's warm-start cache (vertices not cached yet,
    one per vertex), and make the last one the current basis."""
    seen: dict[bytes, int] = {}
    for i, row in enumerate(np.sort(B, axis=1)):
        seen.setdefault(row.tobytes(), i)
    if len(seen) < B.shape[0]:
        first = np.fromiter(seen.values(), dtype=int)
        B, X, Binv = B[first], X[first], Binv[first]
    if S._nc:
        dist = np.abs(X[:, None, :] - S._cX[None, : S._nc, :]).sum(axis=2).min(axis=1)
        new = dist > S.ftol
        B, X, Binv = B[new], X[new], Binv[new]
    q = min(B.shape[0], CACHE)
    if q:
        B, X, Binv = B[-q:], X[-q:], Binv[-q:]
        slots = (S._next + np.arange(q)) % CACHE
        S._cB[slots] = B
        S._cX[slots] = X
        S._cBinv[slots] = Binv
        S._cok[slots] = True
        S._next = int((S._next + q) % CACHE)
        S._nc = min(S._nc + q, CACHE)
        S.basis, S.x, S.Binv = B[-1].copy(), X[-1].copy(), Binv[-1].copy()
        S._certified = True
