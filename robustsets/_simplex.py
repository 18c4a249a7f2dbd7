"""Dense, warm-started primal simplex for ``max c·x  s.t.  G x <= h`` with m >> n.

This is the engine behind :class:`robustsets.lp.LinearProgram` for small dense systems
(see the rule in :mod:`robustsets.lp`).  HiGHS spends about 1 ms per re-solve of a
1000 × 6 dense system even when the warm start needs 3–7 simplex iterations; here one
iteration is one m × n matrix–vector product plus O(n²) work, so a warm re-solve costs
tens of microseconds.

Method (vertex form of the primal simplex)
------------------------------------------
A *basis* is a set ``B`` of n row indices with ``G_B`` nonsingular; its vertex is
``x = G_B^{-1} h_B``.  The basis is primal feasible when ``G x <= h``.  Its multipliers
``λ = G_B^{-T} c`` solve ``c = G_Bᵀ λ``; ``λ >= 0`` is the dual certificate of optimality
(``y = λ`` on ``B``, 0 elsewhere, is dual feasible and complementary to ``x``).
Otherwise one basis row ``j`` with ``λ_j < 0`` is released: the edge direction
``d = −G_B^{-1} e_j`` keeps the other basis rows tight and raises the objective by
``−λ_j`` per unit step; the ratio test over all m rows (one product ``G d``) gives the
blocking row ``r``, which replaces ``j``.  ``G_B^{-1}`` is kept explicitly and updated by
the Sherman–Morrison formula (rank one, O(n²)); it is recomputed from ``G_B`` every
:data:`REFACTOR` pivots and before the final certificate.

Degeneracy.  Vertices of H-representations obtained from hulls of points lie on many
facets (≈ 135 tight rows per vertex for the hull of 40 points in 6-D), so most pivots can
be degenerate (step 0).  The ratio test is Harris's two-pass test (rows within the
feasibility tolerance of the minimum ratio are ties, the largest pivot element wins —
well-conditioned bases); after :data:`DEGENERATE_SWITCH` consecutive degenerate pivots
Bland's rule (smallest row index for the released and the entering row) takes over until
a pivot makes progress, which excludes cycling.  An iteration cap ends hopeless runs.

Starting basis (no HiGHS call): from a feasible point, ``n`` *crash* steps move along
the objective projected onto the null space of the rows made tight so far until a new
row blocks; this ends at a vertex (or finds that the polyhedron has a lineality space,
where no vertex exists).  When the origin is infeasible a phase 1 first minimises the
artificial ``s`` over ``{(x, s) : G x − s <= h, s >= 0}`` from ``(0, max(−h))``.
Every later solve starts from the previous optimal basis (warm start).

Every answer carries its certificate; :class:`DenseSimplex` returns ``None`` whenever it
cannot certify (iteration cap, near-singular basis, residual too large, suspected
unboundedness or infeasibility), and the caller falls back to HiGHS.

Complexity: crash O(n (m n + n³)); one pivot O(m n + n²).

Siblings: :mod:`robustsets._simplex_batch` (many objectives at once) and
:mod:`robustsets._simplex_shadow` (the shadow-vertex walk over the same system, for 2-D
images); both work on a :class:`DenseSimplex` and its pivots.
"""

from __future__ import annotations

import numpy as np

from .tolerance import Tolerance

__all__ = ["DenseSimplex", "REFACTOR", "DEGENERATE_SWITCH", "CACHE", "WARM_CAP"]

#: pivots between two recomputations of the explicit basis inverse
REFACTOR = 25
#: consecutive degenerate pivots after which Bland's rule is used
DEGENERATE_SWITCH = 8
#: optimal bases kept for warm starts: a new objective starts from the cached vertex
#: with the best objective value (one (CACHE, n) product), not just the last one
CACHE = 64
#: pivot cap of a warm-started solve is WARM_CAP + 4 n (the first solve may take
#: ``max_iter``): a warm start that needs more is far from its optimum, and HiGHS's
#: dual simplex in C is then the faster way (the caller falls back)
WARM_CAP = 20


def _blocking_row(Gd: np.ndarray, slack: np.ndarray, cand: np.ndarray, ftol: float,
                  bland: bool) -> int:
    """Blocking row of the ratio test along an edge with ``G d = Gd`` (Harris's two-pass
    test): the rows ``cand`` (those with ``Gd > 0``) within ``ftol`` of the minimum ratio
    ``slack / Gd`` tie, and the largest pivot element among them enters (a well-conditioned
    basis) — or the smallest row index under Bland's rule.  O(|cand|)."""
    gc = Gd[cand]
    sc = np.maximum(slack[cand], 0.0)
    tmax = float(((sc + ftol) / gc).min())
    ties = cand[sc <= tmax * gc]
    if bland:
        return int(ties.min())
    if ties.size == 1:
        return int(ties[0])
    return int(ties[Gd[ties].argmax()])


class DenseSimplex:
    """Warm-started vertex simplex for ``max c·x  s.t.  G x <= h`` (module docstring).

    Parameters
    ----------
    G, h
        Constraint data, shapes (m, n) and (m,); rows are scaled to unit norm inside
        (the polyhedron is unchanged).  Zero rows are dropped when ``h_i >= 0``; a zero
        row with ``h_i < 0`` makes the system infeasible (``usable`` becomes False).
    tol
        Tolerance policy: ``feasibility`` (relative to ``1 + max |h|``) is the primal
        tolerance of the ratio test and of the final residual, and (relative to
        ``‖c‖``) the dual tolerance on the multipliers; ``rank`` bounds the accepted
        condition number of a basis (``cond <= 1/rank``) and the pivot elements.
    max_iter
        Pivot cap of the first solve and of a shadow walk (default ``50 + 2 (m + n)``);
        warm-started solves stop after ``WARM_CAP + 4 n`` pivots ("failed").

    Attributes
    ----------
    usable
        False once the system is known to have no vertex (lineality space), to be
        infeasible, or to defeat the method; callers should then use another solver.
    iterations
        Pivots of the last :meth:`maximize` call (crash steps not counted).
    """

    def __init__(self, G: np.ndarray, h: np.ndarray, tol: Tolerance,
                 max_iter: int | None = None):
        G = np.asarray(G, dtype=float)
        h = np.asarray(h, dtype=float)
        norms = np.sqrt(np.einsum("ij,ij->i", G, G))
        zero = norms <= tol.zero * max(1.0, float(np.max(norms, initial=0.0)))
        self.scale = 1.0 + float(np.max(np.abs(h), initial=0.0))
        self.ftol = tol.feasibility * self.scale
        self.tol = tol
        self.usable = not bool(np.any(h[zero] < -self.ftol))
        keep = ~zero
        self.G = np.ascontiguousarray(G[keep] / norms[keep, None])
        self.h = h[keep] / norms[keep]
        self.rows = np.flatnonzero(keep)  # original index of every kept row
        self.m, self.n = self.G.shape
        if self.m < self.n or self.n == 0:
            self.usable = False
        self.max_iter = int(max_iter if max_iter is not None else 50 + 2 * (self.m + self.n))
        self.warm_cap = min(self.max_iter, WARM_CAP + 4 * self.n)
        self._cold = True
        self.basis: np.ndarray | None = None
        self.Binv = np.zeros((self.n, self.n))
        self.x = np.zeros(self.n)
        self.iterations = 0
        self.pivots = 0  # shadow-walk pivots (all calls)
        self._certified = False
        # certified optimal bases of earlier solves (ring buffer of CACHE entries)
        self._cB = np.zeros((CACHE, self.n), dtype=int)
        self._cX = np.zeros((CACHE, self.n))
        self._cBinv = np.zeros((CACHE, self.n, self.n))
        self._cok = np.zeros(CACHE, dtype=bool)  # inverse recomputed and certified
        self._nc = 0
        self._next = 0

    # ------------------------------------------------------------------ public
    def maximize(self, c: np.ndarray) -> tuple[str, np.ndarray | None, np.ndarray | None]:
        """Maximise ``c·x``.

        Returns ``(status, x, lam)``: ``("optimal", x, λ)`` with ``λ`` (n,) the
        multipliers of the basis rows (:attr:`basis_rows` gives their original
        indices), certified as described in the module docstring; ``("unbounded", None,
        None)`` or ``("infeasible", None, None)`` when the method found a ray or a
        positive phase-1 optimum (uncertified: confirm with another solver);
        ``("failed", None, None)`` when it cannot certify an answer.
        """
        self.iterations = 0
        if not self.usable:
            return "failed", None, None
        c = np.asarray(c, dtype=float)
        if self.basis is None:
            status = self._start(c)
            if status != "ok":
                return status, None, None
        else:
            if self._certified:  # the last certified basis may already be optimal
                lam = c @ self.Binv
                if float(lam.min()) >= -self.tol.feasibility * float(np.sqrt(c @ c)):
                    return "optimal", self.x, lam
            if self._nc:
                self._best_cached(c)
        status = self._iterate(c, self.G, self.h)
        self._cold = False
        if status != "optimal":
            return status, None, None
        return self._certify(c)

    @property
    def basis_rows(self) -> np.ndarray:
        """Original row indices (of the G passed in) of the current basis."""
        if self.basis is None:
            return np.zeros(0, dtype=int)
        return self.rows[self.basis]

    # ------------------------------------------------------------------ start
    def _start(self, c: np.ndarray) -> str:
        """Find a feasible basis: crash from the origin, or phase 1 then crash."""
        self._cold = True
        G, h, n = self.G, self.h, self.n
        if float(np.min(h)) >= -self.ftol:
            basis = self._crash(G, h, np.zeros(n), c)
            if basis is None:
                self.usable = False
                return "failed"
            return self._set_basis(G, h, basis)
        # phase 1 on {(x, s): G x - s <= h, -s <= 0}, maximise -s from (0, max(-h))
        s0 = float(np.max(-h))
        Ga = np.zeros((self.m + 1, n + 1))
        Ga[: self.m, :n] = G
        Ga[: self.m, n] = -1.0
        Ga[self.m, n] = -1.0
        ha = np.r_[h, 0.0]
        na = np.linalg.norm(Ga, axis=1)
        Ga /= na[:, None]
        ha = ha / na
        g = np.zeros(n + 1)
        g[n] = -1.0
        y0 = np.zeros(n + 1)
        y0[n] = s0
        basis = self._crash(Ga, ha, y0, g)
        if basis is None:
            self.usable = False
            return "failed"
        saved = (self.basis, self.Binv, self.x)
        if self._set_basis(Ga, ha, basis) != "ok":
            return "failed"
        status = self._iterate(g, Ga, ha)
        if status != "optimal":
            self.basis, self.Binv, self.x = saved
            self.usable = status != "failed" and self.usable
            return "failed"
        if self.x[n] > self.ftol:  # positive phase-1 optimum: no feasible point
            self.basis = None
            self.usable = False
            return "infeasible"
        B = self.basis
        assert B is not None
        if self.m not in set(B.tolist()):  # bring the row s >= 0 into the basis
            p = int(np.argmax(np.abs(self.Binv[n, :])))
            if abs(self.Binv[n, p]) <= self.tol.rank * float(np.max(np.abs(self.Binv))):
                self.basis = None
                self.usable = False
                return "failed"
            B = np.r_[B[:p], B[p + 1:], self.m]
        basis2 = np.array([i for i in B.tolist() if i != self.m], dtype=int)
        return self._set_basis(G, h, basis2)

    def _crash(self, G: np.ndarray, h: np.ndarray, y: np.ndarray,
               g: np.ndarray) -> np.ndarray | None:
        """From a feasible ``y``, walk to a vertex making one row tight per step.

        Direction: ``g`` projected onto the null space of the rows made tight so far
        (any null-space vector when that projection vanishes); a direction blocked by
        no row is reversed; blocked in neither sense means a lineality space (None).
        The span of the tight rows is kept as orthonormal rows ``U`` (Gram–Schmidt).
        """
        N = G.shape[1]
        U = np.zeros((N, N))
        slack = h - G @ y  # only the slacks are walked (the point itself is not needed)
        W: list[int] = []
        piv, ftol = self.tol.rank, self.ftol
        gn = float(np.sqrt(g @ g))
        for k in range(N):
            Uk = U[:k]
            d = g - (g @ Uk.T) @ Uk if k else g.copy()
            dn = float(np.sqrt(d @ d))
            if dn <= piv * max(gn, 1.0):
                E = np.eye(N) - Uk.T @ Uk  # columns: projections of the unit vectors
                i = int(np.einsum("ij,ij->j", E, E).argmax())
                d = E[:, i]
                dn = float(np.sqrt(d @ d))
            d /= dn
            Gd = G @ d
            cand = (Gd > piv).nonzero()[0]
            if cand.size == 0:  # blocked only in the reverse sense: walk that way
                np.negative(Gd, out=Gd)
                cand = (Gd > piv).nonzero()[0]
                if cand.size == 0:
                    return None
            r = _blocking_row(Gd, slack, cand, ftol, False)
            t = max(float(slack[r]), 0.0) / float(Gd[r])
            W.append(r)
            if k == N - 1:
                break
            slack -= t * Gd
            u = G[r] - (G[r] @ Uk.T) @ Uk if k else G[r].copy()
            U[k] = u / np.sqrt(u @ u)
        return np.array(W, dtype=int)

    def _set_basis(self, G: np.ndarray, h: np.ndarray, basis: np.ndarray) -> str:
        B = G[basis]
        try:
            Binv = np.linalg.inv(B)
        except np.linalg.LinAlgError:
            self.usable = False
            return "failed"
        if float(np.linalg.norm(B, 1) * np.linalg.norm(Binv, 1)) > 1.0 / self.tol.rank:
            self.usable = False
            return "failed"
        self.basis = np.asarray(basis, dtype=int)
        self._certified = False
        self.Binv = Binv
        self.x = Binv @ h[basis]
        return "ok"

    # ------------------------------------------------------------------ pivots
    def _iterate(self, c: np.ndarray, G: np.ndarray, h: np.ndarray) -> str:
        """Simplex pivots from the current feasible basis; 'optimal', 'unbounded' or
        'failed'."""
        B = self.basis
        assert B is not None
        Binv = self.Binv
        x = self.x
        slack: np.ndarray | None = None  # computed at the first pivot
        cn = float(np.sqrt(c @ c))
        dtol = self.tol.feasibility * cn
        piv = self.tol.rank
        ftol = self.ftol
        bland = False
        degenerate = 0
        since = 0
        cap = self.max_iter if self._cold else self.warm_cap
        for it in range(cap + 1):
            lam = c @ Binv
            if bland:
                neg = np.flatnonzero(lam < -dtol)
                if neg.size == 0:
                    break
                j = int(neg[np.argmin(B[neg])])
            else:
                j = int(np.argmin(lam))
                if lam[j] >= -dtol:
                    break
            if it == cap:
                self.iterations = it
                self.basis, self.Binv, self.x = B, Binv, x
                return "failed"
            if slack is None:
                slack = h - G @ x
            col = Binv[:, j]
            Gd = G @ col
            np.negative(Gd, out=Gd)  # G d with d = -Binv e_j
            cand = (Gd > piv).nonzero()[0]
            if cand.size == 0:
                self.iterations = it
                self.basis, self.Binv, self.x = B, Binv, x
                return "unbounded"
            r = _blocking_row(Gd, slack, cand, ftol, bland)
            t = max(float(slack[r]), 0.0) / float(Gd[r])
            if t * float(Gd[r]) <= ftol:
                degenerate += 1
                if degenerate >= DEGENERATE_SWITCH:
                    bland = True
            else:
                degenerate = 0
                bland = False
            if t:
                x = x - t * col
                slack -= t * Gd
            slack[r] = 0.0
            # Sherman–Morrison: row j of G_B becomes G[r]
            w = G[r] @ Binv
            w[j] -= 1.0
            Binv = Binv + col[:, None] * (w / Gd[r])
            B = B.copy()
            B[j] = r
            since += 1
            if since >= REFACTOR:
                since = 0
                try:
                    Binv = np.linalg.inv(G[B])
                except np.linalg.LinAlgError:
                    self.basis = None
                    return "failed"
                x = Binv @ h[B]
                slack = h - G @ x
        self.iterations = it
        if it:
            self._certified = False
        self.basis, self.Binv, self.x = B, Binv, x
        return "optimal"

    # ------------------------------------------------------------------ certificate
    def _best_cached(self, c: np.ndarray) -> None:
        """Warm start from the cached optimal vertex with the largest ``c·x``."""
        vals = self._cX[: self._nc] @ c
        k = int(np.argmax(vals))
        vmax = float(vals[k])
        near = np.flatnonzero(vals >= vmax - self.ftol * max(1.0, abs(vmax)))
        if near.size > 1:  # tied vertices: prefer a basis whose multipliers certify c
            dtol = self.tol.feasibility * float(np.sqrt(c @ c))
            lam_min = np.einsum("j,kjl->kl", c, self._cBinv[near]).min(axis=1)
            good = near[lam_min >= -dtol]
            if good.size:
                k = int(good[0])
        if vals[k] >= float(c @ self.x) - self.ftol * max(1.0, abs(vmax)):
            self.basis = self._cB[k].copy()
            self.x = self._cX[k].copy()
            self.Binv = self._cBinv[k].copy()
            self._certified = bool(self._cok[k])

    def _remember(self, B: np.ndarray, x: np.ndarray, Binv: np.ndarray,
                  certified: bool) -> None:
        """Cache a feasible basis unless its vertex is cached already."""
        if self._nc and float(np.abs(self._cX[: self._nc] - x).sum(axis=1).min()) \
                <= self.ftol:
            return
        k = self._next
        self._cB[k] = B
        self._cX[k] = x
        self._cBinv[k] = Binv
        self._cok[k] = certified
        self._next = (k + 1) % CACHE
        self._nc = min(self._nc + 1, CACHE)

    def _certify(self, c: np.ndarray) -> tuple[str, np.ndarray | None, np.ndarray | None]:
        """Recompute the vertex and multipliers from G_B and check both certificates.

        The vertex part (fresh inverse, condition number, primal residual) is redone only
        when the basis changed since the last certified solve."""
        B = self.basis
        assert B is not None
        if not self._certified:
            GB = self.G[B]
            try:
                Binv = np.linalg.inv(GB)
            except np.linalg.LinAlgError:
                self.basis = None
                return "failed", None, None
            cond = float(np.abs(GB).sum(axis=0).max() * np.abs(Binv).sum(axis=0).max())
            if cond > 1.0 / self.tol.rank:
                self.basis = None  # restart from a crash next time
                return "failed", None, None
            x = Binv @ self.h[B]
            viol = float((self.G @ x - self.h).max())
            # c - G_Bᵀ λ = c (I - G_B^{-1} G_B) for every c: bounded by this residual
            inv_res = float(np.abs(Binv @ GB - np.eye(self.n)).max())
            self.Binv, self.x = Binv, x
            if viol > self.ftol or inv_res > self.tol.feasibility:
                self.basis = None
                return "failed", None, None
            self._certified = True
            self._remember(B, x, Binv, True)
        lam = c @ self.Binv
        if float(lam.min()) < -self.tol.feasibility * float(np.sqrt(c @ c)):
            return "failed", None, None
        return "optimal", self.x, lam
