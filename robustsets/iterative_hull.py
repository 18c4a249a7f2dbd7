"""Output-sensitive images of H-polyhedra by the iterative (convex-hull) method.

The image ``S = L·P = {L x : A x <= b, Aeq x = beq}`` of an H-polyhedron under a linear
map ``L`` (k × N) covers coordinate projection (``L`` a row selection), linear images
(``L = M``) and Minkowski sums of H-sets (``x = (p, q)``, ``L = [I I]``: the projection
of the lifted set).  Only a *support-vector oracle* of S is needed: for a direction
``d ∈ R^k`` one LP ``max (Lᵀd)·x`` over P, on one reused
:class:`~robustsets.lp.LinearProgram`, gives a maximiser ``x*`` and the point ``L x*`` of
S on its supporting hyperplane.

Algorithm (Lassez & Lassez 1992; Kerrigan 2000, "convex-hull method")
-----------------------------------------------------------------------
1. *Affine hull.*  Starting from one point of S, probe ``±u`` for a unit vector ``u``
   orthogonal to the span found so far: if ``h_S(u) + h_S(−u)`` is at most the LP accuracy
   ``ε`` the set is flat along ``u`` (an equality ``u·z = h_S(u)``), otherwise the farther
   point extends the span.  At most ``2k`` LPs; the result ``aff S = o + range(B)``,
   ``B`` (k, r) orthonormal.
2. *Inner hull.*  In hull coordinates ``y = Bᵀ(z − o)`` the points found so far span a
   full-dimensional polytope.  Compute its facets (Qhull; a closed form in 1-D); for every
   facet ``a·y <= β`` not yet certified ask the oracle in direction ``B a``: if the
   answer exceeds ``β + ε`` the new point is added, otherwise the facet is a facet of S
   (certified).  Repeat until a round adds no point.

Every LP either adds a point outside the current inner hull or certifies one facet of
S, so the cost is ``O((f + v) · LP)`` — output-sensitive in the number of facets ``f``
and vertices ``v`` of S, independent of the number of eliminated variables.  The
tolerance ``ε = tol.lp_residual · (1 + max |z|)`` is the accuracy accepted from LPs.

Unbounded images
----------------
When an LP is unbounded, S is described through the homogenisation
``C = {(x, t) : A x <= b t, Aeq x = beq t, t >= 0}``: its image
``D = {(L x, t) : (x, t) ∈ C}`` is a cone with ``S = {z : (z, 1) ∈ D}``.  The method
above runs on the polytope ``D ∩ {‖z‖_∞ <= 1, 0 <= t <= 1}``; its facets through the
origin are the facets of D, and putting ``t = 1`` in them gives S.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .conversion import Canonical
from .errors import NotConvergedError, NumericalError
from .lp import LinearProgram
from .polytope import Polytope
from .tolerance import Tolerance, resolve
from .validation import tolerance_argument

__all__ = ["lifted_image", "HullOracle"]


class _Unbounded(Exception):
    pass


class _Infeasible(Exception):
    pass


class HullOracle:
    """Support-vector oracle of ``S = {L x : A x <= b, Aeq x = beq, lower <= x <= upper}``.

    ``points(D)`` returns for each row ``d`` of D a point of S maximising ``d·z``; raises
    an internal signal when an LP is unbounded or infeasible.  ``calls`` counts LPs.

    Parameters
    ----------
    A, b : ndarray
        Inequalities of the lifted set (m, N), (m,).
    Aeq, beq : ndarray
        Equalities (p, N), (p,).
    L : ndarray
        The map (k, N).
    tolerance : Tolerance
        The policy of the LP model.
    lower, upper : ndarray, optional
        Variable bounds (N,).
    """

    def __init__(self, A: np.ndarray, b: np.ndarray, Aeq: np.ndarray, beq: np.ndarray,
                 L: np.ndarray, tolerance: Tolerance, lower: np.ndarray | None = None,
                 upper: np.ndarray | None = None):
        self.L = L
        self.lp = LinearProgram(A, b, Aeq, beq, lower=lower, upper=upper,
                                tolerance=tolerance, n=L.shape[1])
        self.calls = 0

    def points(self, D: np.ndarray) -> np.ndarray:
        """Maximisers in S of each row of D (one LP per row on the reused model).

        Parameters
        ----------
        D : ndarray
            Directions (q, k).

        Returns
        -------
        ndarray
            Points (q, k) of S.
        """
        out = np.empty((D.shape[0], self.L.shape[0]))
        C = D @ self.L
        for i, c in enumerate(C):
            self.calls += 1
            res = self.lp.maximize(c)
            if res.status == "unbounded":
                raise _Unbounded
            if res.status == "infeasible":
                raise _Infeasible
            out[i] = self.L @ res.x
        return out


def _complement(span: np.ndarray, k: int) -> np.ndarray:
    """Orthonormal basis (k, k − s) of the orthogonal complement of the columns of span."""
    if span.shape[1] == 0:
        return np.eye(k)
    q, _ = np.linalg.qr(span, mode="complete")
    return q[:, span.shape[1]:]


def _affine_hull(oracle: HullOracle, k: int, eps_of) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray, np.ndarray]:
    """Step 1: returns (origin, basis (k, r), E (k−r, k), points found)."""
    pts = [oracle.points(np.eye(k)[:1])[0]]
    origin = pts[0]
    dirs = np.zeros((k, 0))
    eqs: list[np.ndarray] = []
    while True:
        span = np.hstack([dirs] + ([np.array(eqs).T] if eqs else []))
        comp = _complement(span, k)
        if comp.shape[1] == 0:
            break
        u = comp[:, 0]
        p_plus, p_minus = oracle.points(np.vstack([u, -u]))
        pts += [p_plus, p_minus]
        width = u @ p_plus - u @ p_minus
        if width <= eps_of(np.vstack(pts)):
            eqs.append(u)
            continue
        p = p_plus if abs(u @ (p_plus - origin)) >= abs(u @ (p_minus - origin)) else p_minus
        v = p - origin
        if eqs:  # remove noise along the equality normals found so far
            Eq = np.array(eqs)
            v = v - Eq.T @ (Eq @ v)
        if dirs.shape[1]:
            v = v - dirs @ (dirs.T @ v)
        dirs = np.hstack([dirs, (v / np.linalg.norm(v))[:, None]])
    X = np.vstack(pts)
    E = np.array(eqs).reshape(-1, k)
    return origin, dirs, E, X


def _hull_equations(Y: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, np.ndarray,
                                                            np.ndarray]:
    """Facets ``a·y <= β`` (unit a) and vertex indices of conv(Y), duplicates merged."""
    r = Y.shape[1]
    if r == 1:
        lo, hi = int(np.argmin(Y[:, 0])), int(np.argmax(Y[:, 0]))
        return (np.array([[1.0], [-1.0]]), np.array([Y[hi, 0], -Y[lo, 0]]),
                np.array(sorted({lo, hi})))
    if r == 2:
        out = _hull_2d(Y, tol)
        if out is not None:
            return out
    try:
        hull = ConvexHull(Y)
    except QhullError:
        hull = ConvexHull(Y, qhull_options="QJ")
    eq = hull.equations
    a, beta = eq[:, :-1], -eq[:, -1]
    a, beta = _merge_hyperplanes(a, beta, tol)
    return a, beta, np.sort(hull.vertices)


def _hull_2d(Y: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, np.ndarray,
                                                     np.ndarray] | None:
    """Facets and vertices of a polygon conv(Y) by Andrew's monotone chain.

    A point within ``tol.redundancy · (1 + max |y|)`` of the chord of its neighbours is
    not a vertex (Qhull's merging of nearly collinear edges); consecutive facets whose
    ``(a, β)`` agree to ``tol.lp_residual`` are merged as in :func:`_merge_hyperplanes`.
    Returns None for fewer than three hull vertices (degenerate input: Qhull decides).
    Cost O(p log p) for p points, a Python loop over them.
    """
    scale = 1.0 + float(np.abs(Y).max())
    thr = tol.redundancy * scale
    order = np.lexsort((Y[:, 1], Y[:, 0])).tolist()
    P = Y.tolist()

    def chain(idx: list[int]) -> list[int]:
        out: list[int] = []
        for i in idx:
            px, py = P[i]
            while len(out) >= 2:
                ox, oy = P[out[-2]]
                ax, ay = P[out[-1]]
                ex, ey = px - ox, py - oy
                # distance of the middle point a to the right of the chord o -> p
                # (a counter-clockwise chain keeps its vertices on the right)
                right = ey * (ax - ox) - ex * (ay - oy)
                if right <= thr * (ex * ex + ey * ey) ** 0.5:
                    out.pop()
                else:
                    break
            out.append(i)
        return out

    lower = chain(order)
    upper = chain(order[::-1])
    ring = lower[:-1] + upper[:-1]  # counter-clockwise
    if len(ring) < 3:
        return None
    V = Y[ring]
    nxt = np.r_[1:len(ring), 0]
    E = V[nxt] - V
    a = np.column_stack([E[:, 1], -E[:, 0]])
    a /= np.sqrt(np.einsum("ij,ij->i", a, a))[:, None]
    beta = np.einsum("ij,ij->i", a, V)
    H = np.hstack([a, (beta / scale)[:, None]])
    dup = np.abs(H - H[nxt]).max(axis=1) <= tol.lp_residual
    if dup.any():
        a, beta = a[~dup], beta[~dup]
    return a, beta, np.sort(np.array(ring))


def _merge_hyperplanes(a: np.ndarray, beta: np.ndarray, tol: Tolerance
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Merge rows of unit normals that describe the same hyperplane (Qhull triangulation
    repeats a non-simplicial facet's hyperplane for each of its simplices)."""
    if a.shape[0] <= 1:
        return a, beta
    scale = 1.0 + float(np.max(np.abs(beta)))
    H = np.hstack([a, (beta / scale)[:, None]])
    grid = tol.lp_residual
    key = np.round(H / grid)
    _, idx = np.unique(key, axis=0, return_index=True)
    idx = np.sort(idx)
    H = H[idx]
    # rounding can split one hyperplane across a grid boundary: greedy check of neighbours
    keep: list[int] = []
    for i in range(H.shape[0]):
        if keep and np.min(np.max(np.abs(H[keep] - H[i]), axis=1)) <= grid:
            continue
        keep.append(i)
    H = H[keep]
    return H[:, :-1], H[:, -1] * scale


def _inner_hull(oracle: HullOracle, origin: np.ndarray, basis: np.ndarray, X: np.ndarray,
                tol: Tolerance, max_lps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 2 in hull coordinates: returns (a, β, vertices Y) of S."""
    Y = (X - origin) @ basis
    certified = np.zeros((0, basis.shape[1] + 1))
    while True:
        a, beta, vidx = _hull_equations(Y, tol)
        Y = Y[vidx]
        scale = 1.0 + float(np.max(np.abs(Y)))
        eps = tol.lp_residual * scale
        H = np.hstack([a, beta[:, None] / scale])
        if certified.shape[0]:
            dist = np.max(np.abs(H[:, None, :] - certified[None, :, :]), axis=2)
            todo = np.flatnonzero(np.min(dist, axis=1) > tol.lp_residual)
        else:
            todo = np.arange(a.shape[0])
        if todo.size == 0:
            return a, beta, Y
        if oracle.calls + todo.size > max_lps:
            raise NotConvergedError(
                f"iterative hull: more than {max_lps} LPs without convergence",
                diagnostics={"lps": oracle.calls, "points": Y.shape[0]})
        Z = oracle.points(a[todo] @ basis.T)
        Yn = (Z - origin) @ basis
        val = np.einsum("ij,ij->i", Yn, a[todo])
        out = val > beta[todo] + eps
        certified = np.vstack([certified, H[todo[~out]]])
        if not np.any(out):
            return a, beta, Y
        Y = np.vstack([Y, Yn[out]])


def _shadow_points(oracle: HullOracle, tol: Tolerance, eps_of
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Image points of the certified shadow-vertex walk for a 2-D image and their hull
    ``(Z, a, β, vertex indices)``, or None.

    The image is the convex hull of the returned points (the walk certifies the support
    function in every direction, see :func:`robustsets._simplex_shadow.shadow_walk`).
    None when the walk does not apply (see :meth:`LinearProgram.shadow_vertices`) or the
    points do not span a polygon of width above the LP accuracy ``ε`` (a flat image goes
    through the affine-hull step instead)."""
    L = oracle.L
    X = oracle.lp.shadow_vertices(L[0], L[1])
    if X is None:
        return None
    Z = X @ L.T
    hull = _hull_2d(Z, tol)
    if hull is None:
        return None
    a, beta, v = hull
    width = float(np.min(beta - np.min(Z[v] @ a.T, axis=0)))
    if width <= eps_of(Z):
        return None
    return Z, a, beta, v


def _bounded_image(oracle: HullOracle, k: int, tol: Tolerance, max_lps: int) -> Canonical:
    def eps_of(X: np.ndarray) -> float:
        return tol.lp_residual * (1.0 + float(np.max(np.abs(X))))

    if k == 2:  # shadow walk: the polygon's vertices and their certificate in one sweep
        shadow = _shadow_points(oracle, tol, eps_of)
        if shadow is not None:
            Z, a, beta, v = shadow
            V = Z[v]
            origin = V.mean(axis=0)
            return Canonical(k, False, a, beta, np.zeros((0, 2)), np.zeros(0), V,
                             np.zeros((0, 2)), origin, np.eye(2))

    origin, basis, E, X = _affine_hull(oracle, k, eps_of)
    r = basis.shape[1]
    if r == 0:
        p = X.mean(axis=0)
        return Canonical(k, False, np.zeros((0, k)), np.zeros(0), np.eye(k), p, p[None, :],
                         np.zeros((0, k)), p, np.zeros((k, 0)))
    if r == 1:
        u = basis[:, 0]
        X = np.vstack([X, oracle.points(np.vstack([u, -u]))])
    e = E @ X.mean(axis=0) if E.shape[0] else np.zeros(0)
    a, beta, Y = _inner_hull(oracle, origin, basis, X, tol, max_lps)
    A = a @ basis.T
    b = beta + A @ origin
    V = origin + Y @ basis.T
    return Canonical(k, False, A, b, E, e, V, np.zeros((0, k)), origin, basis)


def lifted_image(A: np.ndarray, b: np.ndarray, Aeq: np.ndarray, beq: np.ndarray,
                 L: np.ndarray, *, tolerance: Tolerance | None = None,
                 max_lps: int = 100_000, tol: Tolerance | None = None) -> Polytope:
    """``{L x : A x <= b, Aeq x = beq}`` by the iterative hull method (module docstring).

    Parameters
    ----------
    A, b, Aeq, beq : ndarray
        H-data of ``P ⊆ R^N`` (any, possibly redundant; P may be unbounded or
        lower-dimensional).
    L : ndarray
        The linear map (k, N).
    tolerance : Tolerance, optional
        The policy; ``lp_residual`` sets the accuracy ``ε`` of facet certificates.
    max_lps : int, optional
        Cap on the number of LPs (NotConvergedError beyond it).
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    Polytope
        Bounded images carry their canonical form (minimal facets, affine hull, vertices)
        at once; unbounded images carry their minimal H-data.

    Notes
    -----
    Complexity: ``O((f + v + k) · LP(m, N))`` plus one Qhull run per round in ``r`` dims.
    """
    t = resolve(tolerance_argument("lifted_image", tolerance, tol=tol))
    k, N = L.shape
    oracle = HullOracle(A, b, Aeq, beq, L, t)
    try:
        canon = _bounded_image(oracle, k, t, max_lps)
        return Polytope._from_parts(k, canon=canon, tolerance=t)
    except _Infeasible:
        return Polytope.empty(k)
    except _Unbounded:
        pass
    # homogenised cone, truncated by a box in (z, t)
    Ah = np.vstack([np.hstack([A, -b[:, None]]),
                    np.hstack([L, np.zeros((k, 1))]),
                    np.hstack([-L, np.zeros((k, 1))])])
    bh = np.r_[np.zeros(A.shape[0]), np.ones(2 * k)]
    Eh = np.hstack([Aeq, -beq[:, None]])
    lower = np.r_[np.full(N, -np.inf), 0.0]
    upper = np.r_[np.full(N, np.inf), 1.0]
    Lh = np.zeros((k + 1, N + 1))
    Lh[:k, :N] = L
    Lh[k, N] = 1.0
    cone_oracle = HullOracle(Ah, bh, Eh, np.zeros(Eh.shape[0]), Lh, t, lower=lower,
                             upper=upper)
    try:
        c = _bounded_image(cone_oracle, k + 1, t, max_lps)
    except (_Unbounded, _Infeasible):  # pragma: no cover - the truncated cone is a polytope
        raise NumericalError("iterative hull: the truncated homogenised cone was "
                             "reported unbounded or empty by the LP solver") from None
    eps = t.lp_residual
    through0 = np.abs(c.b) <= eps
    Ac = c.A[through0]
    az, at = Ac[:, :k], Ac[:, k]
    keep = np.linalg.norm(az, axis=1) > eps  # drop t >= 0
    Ez, et = c.E[:, :k], c.E[:, k]
    return Polytope.from_hrep(az[keep], -at[keep], Aeq=Ez, beq=-et, tolerance=t)
