"""Comparing polytopes: containment, set equality, distances and the Hausdorff distance.

Each function states which representation it works on and its cost.  Containment and
equality use the H-data of the outer set and support functions of the inner one (LPs,
no vertex enumeration); the distances project points by one batched QP.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .conversion import normalize_rows
from .errors import EmptySetError, InvalidInputError, SolverError, UnboundedSetError
from .polytope import Polytope
from .tolerance import Tolerance, resolve
from .validation import as_matrix, check_dims, tolerance_argument

__all__ = ["is_subset", "equals", "distances_to", "hausdorff_distance"]


def _check_poly(op: str, name: str, P: Any) -> None:
    if not isinstance(P, Polytope):
        raise InvalidInputError(f"{op}: {name} must be a Polytope; got {type(P).__name__}")


def is_subset(P: Polytope, Q: Polytope, *, tolerance: Tolerance | None = None,
              tol: Tolerance | None = None) -> bool:
    """Containment ``P ⊆ Q`` (``P <= Q``).

    Parameters
    ----------
    P, Q : Polytope
        Sets of the same dimension.
    tolerance : Tolerance, optional
        Policy for this call (default: P's); ``feasibility`` sets the margins.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    bool
        Whether ``h_P(a_i) <= b_i`` for every inequality of Q and ``h_P(±E) = ±e`` for
        its equalities, within ``feasibility · max(1, |b_i|)``.

    Raises
    ------
    InvalidInputError
        When P or Q is not a Polytope.
    DimensionMismatchError
        When the dimensions differ.

    Notes
    -----
    One support evaluation of P per row of Q's stored H-data (a matrix product when P's
    vertices are known, else warm-started LPs): no vertex enumeration when Q is known by
    inequalities.  Emptiness of P and Q: one LP each.
    """
    _check_poly("is_subset", "P", P)
    _check_poly("is_subset", "Q", Q)
    check_dims("is_subset", ("P", P.dim), ("Q", Q.dim))
    t = resolve(tolerance_argument("is_subset", tolerance, tol=tol) or P.tolerance)
    return _subset_margin(P, Q, t.feasibility, t)


def _subset_margin(P: Polytope, Q: Polytope, margin: float, t: Tolerance) -> bool:
    if P.is_empty:
        return True
    if Q.is_empty:
        return False
    A, b, E, e = Q.hrep(minimal=not Q.has_hrep)
    A, b, _ = normalize_rows(A, b, t)
    if A.shape[0]:
        h = P.support(A)
        if np.any(h > b + margin * np.maximum(1.0, np.abs(b))):
            return False
    if E.shape[0]:
        E, e, _ = normalize_rows(E, e, t)
        up = P.support(E)
        lo = -P.support(-E)
        scale = margin * np.maximum(1.0, np.abs(e))
        if np.any(up > e + scale) or np.any(lo < e - scale):
            return False
    return True


def equals(P: Polytope, Q: Polytope, *, tolerance: Tolerance | None = None,
           tol: Tolerance | None = None) -> bool:
    """Set equality ``P = Q`` within the policy's ``equality`` margin (``P == Q``).

    Parameters
    ----------
    P, Q : Polytope
        Sets of the same dimension.
    tolerance : Tolerance, optional
        Policy for this call (default: P's).
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    bool
        ``P ⊆ Q`` and ``Q ⊆ P``, each with the margin ``equality · max(1, |b_i|)``.

    Raises
    ------
    InvalidInputError
        When P or Q is not a Polytope.
    DimensionMismatchError
        When the dimensions differ.

    Notes
    -----
    Two containment tests (:func:`is_subset`): support evaluations of each set on the
    other's stored inequalities.
    """
    _check_poly("equals", "P", P)
    _check_poly("equals", "Q", Q)
    check_dims("equals", ("P", P.dim), ("Q", Q.dim))
    t = resolve(tolerance_argument("equals", tolerance, tol=tol) or P.tolerance)
    if P.is_empty or Q.is_empty:
        return P.is_empty and Q.is_empty
    return _subset_margin(P, Q, t.equality, t) and _subset_margin(Q, P, t.equality, t)


def distances_to(X: Any, Q: Polytope) -> np.ndarray:
    """Euclidean distances ``d(x_j, Q)`` for the rows of X (k, n), as one QP plus a polish.

    Parameters
    ----------
    X : array_like
        Points (k, n).
    Q : Polytope
        A non-empty set in R^n.

    Returns
    -------
    ndarray
        Distances (k,), 0 for points in Q.

    Raises
    ------
    EmptySetError
        When Q is empty.
    SolverError
        When the QP solver fails.

    Notes
    -----
    The projections of all points outside Q are found together by Clarabel on the
    separable problem ``min Σ_j ½‖y_j − x_j‖²  s.t.  y_j ∈ Q`` (block diagonal, so each
    y_j is the projection of x_j), solved to ``tol.feasibility``.  Each projection is
    then polished on its active set ``𝒜``: ``y = x − M⁺(M x − c)`` with
    ``M = [A_𝒜; E]``, kept when it lies in Q and its multipliers are non-negative (the
    KKT conditions hold, so it is the exact projection).  Points inside Q cost nothing.
    Cost: one sparse QP of k·n variables and k·m constraints, plus k small least squares.
    """
    _check_poly("distances_to", "Q", Q)
    X = as_matrix("X", X, cols=Q.dim)
    if Q.is_empty:
        raise EmptySetError("distances_to: Q is empty")
    out = np.zeros(X.shape[0])
    inside = np.asarray(Q.contains(X), dtype=bool) if X.shape[0] else np.zeros(0, bool)
    idx = np.flatnonzero(~inside)
    if idx.size == 0:
        return out
    import clarabel
    import scipy.sparse as sp
    tol = Q.tolerance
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
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol.feasibility
    solver = clarabel.DefaultSolver(sp.eye(k * n, format="csc"), -X[idx].reshape(-1), Acon,
                                    np.concatenate(rhs), cones, settings)
    sol = solver.solve()
    if str(sol.status) not in ("Solved", "AlmostSolved"):
        raise SolverError(f"distances_to: the projection QP stopped with status {sol.status}")
    Y = np.array(sol.x).reshape(k, n)
    Xo = X[idx]
    scale = 1.0 + np.abs(b)
    for j in range(k):
        act = A @ Y[j] - b >= -tol.lp_residual * scale
        M = np.vstack([A[act], E])
        c = np.r_[b[act], e]
        if M.shape[0] == 0:
            continue
        lam, *_ = np.linalg.lstsq(M @ M.T, M @ Xo[j] - c, rcond=None)
        y = Xo[j] - M.T @ lam
        n_act = int(act.sum())
        if np.all(lam[:n_act] >= -tol.feasibility) and Q.contains(y):
            Y[j] = y
    out[idx] = np.linalg.norm(Y - Xo, axis=1)
    return out


def hausdorff_distance(P: Polytope, Q: Polytope) -> float:
    """Euclidean Hausdorff distance ``max(sup_{p∈P} d(p, Q), sup_{q∈Q} d(q, P))``.

    Parameters
    ----------
    P, Q : Polytope
        Bounded, non-empty sets of the same dimension.

    Returns
    -------
    float
        The distance.

    Raises
    ------
    EmptySetError
        When a set is empty.
    UnboundedSetError
        When a set is unbounded.

    Notes
    -----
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
