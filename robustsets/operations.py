"""Set operations on :class:`~robustsets.polytope.Polytope` values.

Each function states which representation it works on and its cost.  None of them
mutates its arguments; every one returns a new set.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validation import as_matrix, as_vector, check_dims
from .conversion import normalize_rows
from .errors import EmptySetError, InvalidInputError, UnboundedSetError
from .polytope import Polytope
from .tolerance import Tolerance, resolve

__all__ = [
    "translate", "minkowski_sum", "pontryagin_difference", "linear_map", "affine_map",
    "scale", "intersection", "preimage", "is_subset", "equals", "convex_hull",
    "hausdorff_distance", "distances_to",
]


def _check_poly(op: str, name: str, P: Any) -> None:
    if not isinstance(P, Polytope):
        raise InvalidInputError(f"{op}: {name} must be a Polytope; got {type(P).__name__}")


def translate(P: Polytope, v: Any) -> Polytope:
    """``P + v = {x + v : x ∈ P}``.  Works on whichever representation is known; O(m n)."""
    v = as_vector("v", v, size=P.dim)
    if P.has_hrep and P._hraw is not None:
        A, b, Aeq, beq = P._hraw
        out = Polytope(P.dim, hraw=(A, b + A @ v, Aeq, beq + Aeq @ v), tol=P.tol)
        if P._canon is not None and not P._canon.empty:
            out._canon = _shift_canonical(P._canon, v)
        return out
    if P._canon is not None:
        return Polytope(P.dim, canon=_shift_canonical(P._canon, v), tol=P.tol)
    return Polytope(P.dim, vraw=P._vraw + v, tol=P.tol)  # type: ignore[operator]


def _shift_canonical(c, v):
    from .conversion import Canonical
    if c.empty:
        return c
    return Canonical(c.n, False, c.A, c.b + c.A @ v, c.E, c.e + c.E @ v, c.V + v, c.R,
                     c.origin + v, c.basis)


def minkowski_sum(P: Polytope, Q: Polytope) -> Polytope:
    """Minkowski sum ``P ⊕ Q = {p + q : p ∈ P, q ∈ Q}``.

    Bounded operands: the hull of the k_P · k_Q pairwise vertex sums, pruned to the true
    vertices by Qhull in the affine hull of the result (lower-dimensional operands work
    unchanged).  Cost O(k_P k_Q n) plus one hull.  An empty operand gives the empty set.
    """
    _check_poly("minkowski_sum", "P", P)
    _check_poly("minkowski_sum", "Q", Q)
    check_dims("minkowski_sum", ("P", P.dim), ("Q", Q.dim))
    if P.is_empty or Q.is_empty:
        return Polytope.empty(P.dim)
    if not (P.is_bounded and Q.is_bounded):
        raise UnboundedSetError("minkowski_sum: unbounded operands are not supported yet")
    VP, VQ = P.vertices, Q.vertices
    sums = (VP[:, None, :] + VQ[None, :, :]).reshape(-1, P.dim)
    return Polytope.from_vrep(sums, tol=P.tol)


def pontryagin_difference(P: Polytope, Q: Polytope) -> Polytope:
    """Pontryagin difference ``P ⊖ Q = {x : x + Q ⊆ P}``.

    Exact on P's minimal H-representation: ``b_i − h_Q(a_i)`` for each facet, and the
    affine hull shifted by Q's (unique) offset along its normals; when Q is not flat along
    those normals the result is empty.  ``P ⊖ P = {0}``.  Q may be lower-dimensional or
    given by vertices: only its support function is used.  Cost: one support evaluation
    per facet of P (a matrix product when Q's vertices are known).
    """
    _check_poly("pontryagin_difference", "P", P)
    _check_poly("pontryagin_difference", "Q", Q)
    check_dims("pontryagin_difference", ("P", P.dim), ("Q", Q.dim))
    if Q.is_empty:
        raise EmptySetError("pontryagin_difference: Q is empty (P ⊖ ∅ is the whole space)")
    if P.is_empty:
        return Polytope.empty(P.dim)
    A, b, E, e = P.hrep()
    hq = Q.support(A) if A.shape[0] else np.zeros(0)
    if np.any(~np.isfinite(hq)):
        return Polytope.empty(P.dim)
    tol = P.tol
    if E.shape[0]:
        up = Q.support(E)
        lo = -Q.support(-E)
        if np.any(~np.isfinite(up)) or np.any(up - lo > tol.feasibility * (1 + np.abs(e))):
            return Polytope.empty(P.dim)
        return Polytope.from_hrep(A, b - hq, Aeq=E, beq=e - 0.5 * (up + lo), tol=tol)
    return Polytope.from_hrep(A, b - hq, tol=tol)


def linear_map(M: Any, P: Polytope) -> Polytope:
    """Linear image ``M P = {M x : x ∈ P}`` for any M of shape (k, n).

    Bounded P: the hull of the mapped vertices (rank-deficient M gives a lower-dimensional
    result, k > n an embedded one).  O(k_V n k) plus one hull.
    """
    _check_poly("linear_map", "P", P)
    M = as_matrix("M", M, cols=P.dim)
    if P.is_empty:
        return Polytope.empty(M.shape[0])
    if not P.is_bounded:
        raise UnboundedSetError("linear_map: unbounded polyhedra are not supported yet")
    return Polytope.from_vrep(P.vertices @ M.T, tol=P.tol)


def affine_map(P: Polytope, M: Any, c: Any = None) -> Polytope:
    """``{M x + c : x ∈ P}``; see :func:`linear_map`."""
    out = linear_map(M, P)
    if c is None:
        return out
    return translate(out, as_vector("c", c, size=out.dim))


def scale(P: Polytope, s: Any) -> Polytope:
    """``s P = {s x : x ∈ P}`` for a finite scalar s.  O(m n) on either representation."""
    _check_poly("scale", "P", P)
    try:
        s = float(s)
    except (TypeError, ValueError):
        raise InvalidInputError(f"scale: s must be a scalar; got {type(s).__name__}") from None
    if not np.isfinite(s):
        raise InvalidInputError("scale: s must be finite")
    if P.is_empty:
        return Polytope.empty(P.dim)
    if s == 0.0:
        return Polytope.point(np.zeros(P.dim))
    if P._vraw is not None or P._canon is not None:
        if P.is_bounded:
            return Polytope.from_vrep(s * P.vertices, tol=P.tol)
    A, b, Aeq, beq = P.hrep(minimal=False)
    if s > 0:
        return Polytope.from_hrep(A, s * b, Aeq=Aeq, beq=s * beq, tol=P.tol)
    return Polytope.from_hrep(-A, -s * b, Aeq=Aeq, beq=s * beq, tol=P.tol)


def intersection(P: Polytope, Q: Polytope) -> Polytope:
    """``P ∩ Q`` by stacking H-descriptions (no LP until the result is queried).  O(1)."""
    _check_poly("intersection", "P", P)
    _check_poly("intersection", "Q", Q)
    check_dims("intersection", ("P", P.dim), ("Q", Q.dim))
    A1, b1, E1, e1 = P.hrep(minimal=False)
    A2, b2, E2, e2 = Q.hrep(minimal=False)
    return Polytope.from_hrep(np.vstack([A1, A2]), np.r_[b1, b2], Aeq=np.vstack([E1, E2]),
                              beq=np.r_[e1, e2], tol=P.tol)


def preimage(P: Polytope, M: Any, c: Any = None) -> Polytope:
    """``{x : M x + c ∈ P}`` for any M of shape (dim P, n); no inverse is formed.

    From P's H-data: ``A M x <= b − A c``.  O(m k n).
    """
    _check_poly("preimage", "P", P)
    M = as_matrix("M", M, rows=P.dim)
    c = np.zeros(P.dim) if c is None else as_vector("c", c, size=P.dim)
    if P.is_empty:
        return Polytope.empty(M.shape[1])
    A, b, E, e = P.hrep(minimal=False)
    return Polytope.from_hrep(A @ M, b - A @ c, Aeq=E @ M, beq=e - E @ c, tol=P.tol)


def is_subset(P: Polytope, Q: Polytope, *, tol: Tolerance | None = None) -> bool:
    """``P ⊆ Q``: ``h_P(a_i) <= b_i`` for every inequality of Q and ``h_P(±E) = ±e``.

    Margins are ``tol.feasibility · max(1, |b_i|)``.  Cost: one support evaluation of P
    per row of Q (a matrix product when P's vertices are known, else LPs).
    """
    _check_poly("is_subset", "P", P)
    _check_poly("is_subset", "Q", Q)
    check_dims("is_subset", ("P", P.dim), ("Q", Q.dim))
    t = resolve(tol) if tol is not None else P.tol
    return _subset_margin(P, Q, t.feasibility)


def _subset_margin(P: Polytope, Q: Polytope, margin: float) -> bool:
    if P.is_empty:
        return True
    if Q.is_empty:
        return False
    A, b, E, e = Q.hrep(minimal=not Q.has_hrep)
    A, b, _ = normalize_rows(A, b, P.tol)
    if A.shape[0]:
        h = P.support(A)
        if np.any(h > b + margin * np.maximum(1.0, np.abs(b))):
            return False
    if E.shape[0]:
        E, e, _ = normalize_rows(E, e, P.tol)
        up = P.support(E)
        lo = -P.support(-E)
        scale = margin * np.maximum(1.0, np.abs(e))
        if np.any(up > e + scale) or np.any(lo < e - scale):
            return False
    return True


def equals(P: Polytope, Q: Polytope, *, tol: Tolerance | None = None) -> bool:
    """Set equality within ``tol.equality``: ``P ⊆ Q`` and ``Q ⊆ P`` with that margin."""
    _check_poly("equals", "P", P)
    _check_poly("equals", "Q", Q)
    check_dims("equals", ("P", P.dim), ("Q", Q.dim))
    t = resolve(tol) if tol is not None else P.tol
    if P.is_empty or Q.is_empty:
        return P.is_empty and Q.is_empty
    return _subset_margin(P, Q, t.equality) and _subset_margin(Q, P, t.equality)


def convex_hull(*sets: Polytope) -> Polytope:
    """Convex hull of the union of bounded sets: Qhull on all their vertices."""
    if not sets:
        raise InvalidInputError("convex_hull: give at least one set")
    for i, S in enumerate(sets):
        _check_poly("convex_hull", f"sets[{i}]", S)
        check_dims("convex_hull", ("sets[0]", sets[0].dim), (f"sets[{i}]", S.dim))
    live = [S for S in sets if not S.is_empty]
    if not live:
        return Polytope.empty(sets[0].dim)
    for i, S in enumerate(live):
        if not S.is_bounded:
            raise UnboundedSetError(f"convex_hull: sets[{i}] is unbounded")
    return Polytope.from_vrep(np.vstack([S.vertices for S in live]), tol=sets[0].tol)


def distances_to(X: Any, Q: Polytope) -> np.ndarray:
    """Euclidean distances ``d(x_j, Q)`` for the rows of X (k, n), as one QP.

    The projections of all points outside Q are found together by Clarabel on the
    separable problem ``min Σ_j ½‖y_j − x_j‖²  s.t.  y_j ∈ Q`` (block diagonal, so each
    y_j is the projection of x_j).  Points inside Q cost nothing.
    """
    _check_poly("distances_to", "Q", Q)
    X = as_matrix("X", X, cols=Q.dim)
    self_empty = Q.is_empty
    if self_empty:
        raise EmptySetError("distances_to: Q is empty")
    out = np.zeros(X.shape[0])
    inside = np.asarray(Q.contains(X), dtype=bool) if X.shape[0] else np.zeros(0, bool)
    idx = np.flatnonzero(~inside)
    if idx.size == 0:
        return out
    import clarabel
    import scipy.sparse as sp
    A, b, E, e = Q.hrep()
    k, n = idx.size, Q.dim
    blocks = [sp.kron(sp.eye(k), sp.csc_matrix(E))] if E.shape[0] else []
    rhs = [np.tile(e, k)] if E.shape[0] else []
    blocks.append(sp.kron(sp.eye(k), sp.csc_matrix(A)))
    rhs.append(np.tile(b, k))
    Acon = sp.vstack(blocks).tocsc()
    cones = ([clarabel.ZeroConeT(E.shape[0] * k)] if E.shape[0] else []) + [
        clarabel.NonnegativeConeT(A.shape[0] * k)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(sp.eye(k * n, format="csc"), -X[idx].reshape(-1), Acon,
                                    np.concatenate(rhs), cones, settings)
    sol = solver.solve()
    Y = np.array(sol.x).reshape(k, n)
    out[idx] = np.linalg.norm(Y - X[idx], axis=1)
    return out


def hausdorff_distance(P: Polytope, Q: Polytope) -> float:
    """Euclidean Hausdorff distance ``max(sup_{p∈P} d(p, Q), sup_{q∈Q} d(q, P))``.

    The distance to a convex set is convex, so each supremum is attained at a vertex:
    the result is the largest vertex-to-set distance, from two batched QPs
    (:func:`distances_to`).  Both sets must be bounded and non-empty.
    """
    _check_poly("hausdorff_distance", "P", P)
    _check_poly("hausdorff_distance", "Q", Q)
    check_dims("hausdorff_distance", ("P", P.dim), ("Q", Q.dim))
    for name, S in (("P", P), ("Q", Q)):
        if S.is_empty:
            raise EmptySetError(f"hausdorff_distance: {name} is empty")
        if not S.is_bounded:
            raise UnboundedSetError(f"hausdorff_distance: {name} is unbounded")
    d1 = distances_to(P.vertices, Q)
    d2 = distances_to(Q.vertices, P)
    return float(max(np.max(d1, initial=0.0), np.max(d2, initial=0.0)))
