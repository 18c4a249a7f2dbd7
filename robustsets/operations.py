"""Set operations on :class:`~robustsets.polytope.Polytope` values: sums, differences,
maps, intersection and hull (comparisons are in :mod:`robustsets.comparison`).

Each function states which representation it works on and its cost.  None of them
mutates its arguments; every one returns a new set.
"""

from __future__ import annotations

from typing import Any

import numpy as np

# containment, equality and distances live in robustsets.comparison; they stay importable
# from here, where they were first published
from .comparison import distances_to, equals, hausdorff_distance, is_subset
from .conversion import Canonical, canonical_from_points, normalize_rows
from .errors import EmptySetError, InvalidInputError
from .polytope import Polytope
from .tolerance import Tolerance
from .validation import as_matrix, as_vector, check_choice, check_dims

__all__ = [
    "translate", "minkowski_sum", "pontryagin_difference", "linear_map", "affine_map",
    "scale", "intersection", "preimage", "is_subset", "equals", "convex_hull",
    "hausdorff_distance", "distances_to", "MINKOWSKI_METHODS", "LINEAR_MAP_METHODS",
]


def _check_poly(op: str, name: str, P: Any) -> None:
    if not isinstance(P, Polytope):
        raise InvalidInputError(f"{op}: {name} must be a Polytope; got {type(P).__name__}")


def translate(P: Polytope, v: Any) -> Polytope:
    """The translate ``P + v = {x + v : x ∈ P}``.

    Parameters
    ----------
    P : Polytope
        The set.
    v : array_like
        The shift (n,).

    Returns
    -------
    Polytope
        The shifted set, with every representation P already knows shifted.

    Raises
    ------
    DimensionMismatchError
        When v does not have n entries.

    Notes
    -----
    O(m n + k n) on whichever representations are known; no conversion.
    """
    _check_poly("translate", "P", P)
    v = as_vector("v", v, size=P.dim)
    hraw = P._hraw
    canon = P._canon
    return Polytope._from_parts(
        P.dim,
        hraw=None if hraw is None else (hraw[0], hraw[1] + hraw[0] @ v, hraw[2],
                                        hraw[3] + hraw[2] @ v),
        vraw=None if P._vraw is None else P._vraw + v,
        canon=None if canon is None else _shift_canonical(canon, v),
        tolerance=P.tolerance)


def _shift_canonical(c: Canonical, v: np.ndarray) -> Canonical:
    if c.empty:
        return c
    return Canonical(c.n, False, c.A, c.b + c.A @ v, c.E, c.e + c.E @ v, c.V + v, c.R,
                     c.origin + v, c.basis)


def _operand_lift(S: Polytope) -> tuple[np.ndarray, ...]:
    """A lifted H-description of S: ``S = {L w : A w <= b, Aeq w = beq}``.

    H-data known: ``w = x``, ``L = I``.  Only V-data known (points V, rays R):
    ``w = (λ, μ)``, ``λ, μ >= 0``, ``Σλ = 1``, ``L = [Vᵀ Rᵀ]`` — exact, no conversion.
    """
    n = S.dim
    if S.has_hrep:
        A, b, Aeq, beq = S.hrep(minimal=False)
        return A, b, Aeq, beq, np.eye(n)
    if S._canon is not None or S._vraw is None:
        V, R = S.generators
    else:
        V, R = S._vraw, np.zeros((0, n))
    k, q = V.shape[0], R.shape[0]
    A = -np.eye(k + q)
    b = np.zeros(k + q)
    Aeq = np.r_[np.ones(k), np.zeros(q)][None, :]
    return A, b, Aeq, np.ones(1), np.hstack([V.T, R.T])


def _block_lift(parts: list[tuple[np.ndarray, ...]], maps: list[np.ndarray]
                ) -> tuple[np.ndarray, ...]:
    """Stack lifted descriptions block-diagonally; the output map is Σ_i maps_i L_i."""
    import scipy.linalg as sla
    A = sla.block_diag(*[p[0] for p in parts])
    b = np.concatenate([p[1] for p in parts])
    Aeq = sla.block_diag(*[p[2] for p in parts])
    beq = np.concatenate([p[3] for p in parts])
    L = np.hstack([M @ p[4] for p, M in zip(parts, maps, strict=True)])
    # block_diag of (0, w) blocks keeps the column count right
    return A.reshape(-1, L.shape[1]), b, Aeq.reshape(-1, L.shape[1]), beq, L


def _from_points_rays(V: np.ndarray, R: np.ndarray, tol: Tolerance) -> Polytope:
    if R.shape[0]:
        from .generators import from_generators
        return from_generators(V, R, tolerance=tol)
    return Polytope.from_vrep(V, tolerance=tol)


def _raw_generators(S: Polytope) -> tuple[np.ndarray, np.ndarray]:
    """Points and rays without conversion when only V-data is stored."""
    if S._canon is None and S._vraw is not None:
        return S._vraw, np.zeros((0, S.dim))
    V, R = S.generators
    if V.shape[0] == 0 and not S.is_empty:
        # cddlib lists no vertex for a pointed cone {A y <= 0} in hull coordinates
        # (robustsets.conversion keeps that): its apex is the hull origin
        apex = S._canonical().origin
        if not S.contains(apex):
            from .errors import NumericalError
            raise NumericalError("generators: a non-empty polyhedron came without vertices "
                                 "and its hull origin is not a point of it")
        V = apex[None, :]
    return V, R


MINKOWSKI_METHODS = ("auto", "vertex", "projection")

#: auto rule of :func:`minkowski_sum`: largest number of pairwise sums for "vertex"
MAX_PAIRWISE_SUMS = 20_000


def _minkowski_auto(P: Polytope, Q: Polytope) -> str:
    if (P.has_vrep and Q.has_vrep) or P.dim <= 3:
        kp = _raw_generators(P)[0].shape[0]
        kq = _raw_generators(Q)[0].shape[0]
        return "vertex" if kp * kq <= MAX_PAIRWISE_SUMS else "projection"
    return "projection"


def minkowski_sum(P: Polytope, Q: Polytope, *, method: str = "auto") -> Polytope:
    """Minkowski sum ``P ⊕ Q = {p + q : p ∈ P, q ∈ Q}``.

    Parameters
    ----------
    P, Q : Polytope
        Sets of the same dimension n (bounded or not, any affine dimension).
    method : str, optional
        ``"auto"`` (default), ``"vertex"`` or ``"projection"``.

    Returns
    -------
    Polytope
        The sum (empty when an operand is empty).

    Raises
    ------
    InvalidInputError
        Unknown method, or an operand that is not a Polytope.
    DimensionMismatchError
        When the dimensions differ.

    Notes
    -----
    Methods:

    ``"vertex"``
        Generators: the hull of the ``k_P · k_Q`` pairwise sums of points, plus the union
        of the rays, ``P ⊕ Q = conv{v_i + w_j} + cone(R_P ∪ R_Q)``.  Bounded results are
        pruned to their true vertices at once (one Qhull run in the affine hull, so a
        segment plus a polygon works unchanged).  Cost O(k_P k_Q n) plus one hull.
    ``"projection"``
        H-data: ``P ⊕ Q = π_z{(z, y) : y ∈ Q, z − y ∈ P}``, the projection of the lifted set,
        computed by the output-sensitive iterative hull (:mod:`robustsets.iterative_hull`)
        on one LP over the block-diagonal lifted system.  An operand known only by points
        enters the lifted system through convex weights (no conversion).  Cost
        ``O((f + v) · LP)`` in the size ``f + v`` of the result.
    ``"auto"``
        ``"vertex"`` when both operands have V-data at hand or ``n <= 3`` (vertex
        enumeration is then cheap) and there are at most ``MAX_PAIRWISE_SUMS`` pairs;
        otherwise ``"projection"``.

    An empty operand gives the empty set.  Translation ``P + v`` is :func:`translate`.
    """
    _check_poly("minkowski_sum", "P", P)
    _check_poly("minkowski_sum", "Q", Q)
    check_dims("minkowski_sum", ("P", P.dim), ("Q", Q.dim))
    check_choice("method", method, MINKOWSKI_METHODS, where="minkowski_sum")
    if P.is_empty or Q.is_empty:
        return Polytope.empty(P.dim)
    if method == "auto":
        method = _minkowski_auto(P, Q)
    if method == "projection":
        from .iterative_hull import lifted_image
        eye = np.eye(P.dim)
        A, b, Aeq, beq, L = _block_lift([_operand_lift(P), _operand_lift(Q)], [eye, eye])
        return lifted_image(A, b, Aeq, beq, L, tolerance=P.tolerance)
    VP, RP = _raw_generators(P)
    VQ, RQ = _raw_generators(Q)
    sums = (VP[:, None, :] + VQ[None, :, :]).reshape(-1, P.dim)
    if not (RP.shape[0] or RQ.shape[0]):
        # prune to the true vertices now, not in every later query
        canon = canonical_from_points(sums, P.tolerance)
        return Polytope._from_parts(P.dim, canon=canon, tolerance=P.tolerance)
    return _from_points_rays(sums, np.vstack([RP, RQ]), P.tolerance)


def _is_set_operand(Q: Any) -> bool:
    """Whether Q follows the set protocol far enough for support-function algorithms."""
    return isinstance(Q, Polytope) or (hasattr(Q, "dim") and hasattr(Q, "support"))


def pontryagin_difference(P: Polytope, Q: Any) -> Polytope:
    r"""Pontryagin difference ``P ⊖ Q = {x : x + Q ⊆ P}``.

    Parameters
    ----------
    P : Polytope
        The minuend.
    Q : Polytope or set
        The subtrahend: a Polytope, or any set with ``dim`` and a batched
        ``support(D)`` (D (k, n) -> (k,)), e.g. a Zonotope.

    Returns
    -------
    Polytope
        ``P ⊖ Q`` known by inequalities (``Polytope.empty(n)`` when empty).

    Raises
    ------
    InvalidInputError
        When Q is not a set.
    DimensionMismatchError
        When the dimensions differ.
    EmptySetError
        When Q is empty (``P ⊖ ∅`` is the whole space).

    Notes
    -----
    For any H-description ``P = {x : a_i·x <= b_i, E x = e}`` (redundant rows allowed):
    :math:`P \ominus Q = \{x : a_i\cdot x \le b_i - h_Q(a_i),\ E x = e - E q\}`, where
    the equalities need Q to be flat along E's rows (``E q`` constant on Q; otherwise the
    result is empty).  Exact; only Q's support function is used, so Q may be
    lower-dimensional, unbounded, given by vertices or of another set type.  A row with
    ``h_Q(a_i) = +inf`` makes the result empty.  ``P ⊖ P = {0}`` for every non-empty
    polytope P.

    Cost: one batched support evaluation of Q on the rows of P's stored H-data (one
    matrix product when Q's vertices are known, else one LP per row on a reused model;
    closed form for a zonotope).  P's facets are computed first only if P is known by
    points.  No LP on the result.
    """
    _check_poly("pontryagin_difference", "P", P)
    if not _is_set_operand(Q):
        raise InvalidInputError("pontryagin_difference: Q must be a set with dim and "
                                f"support(D); got {type(Q).__name__}")
    check_dims("pontryagin_difference", ("P", P.dim), ("Q", int(Q.dim)))
    if isinstance(Q, Polytope) and Q.is_empty:
        raise EmptySetError("pontryagin_difference: Q is empty (P ⊖ ∅ is the whole space)")
    if P.is_empty:
        return Polytope.empty(P.dim)
    tol = P.tolerance
    A, b, E, e = P.hrep(minimal=not P.has_hrep)
    A, b, bad = normalize_rows(A, b, tol)
    if bad:
        return Polytope.empty(P.dim)
    hq = np.asarray(Q.support(A), dtype=float).reshape(-1) if A.shape[0] else np.zeros(0)
    if np.any(~np.isfinite(hq)):
        return Polytope.empty(P.dim)
    if E.shape[0]:
        E, e, bad = normalize_rows(E, e, tol)
        up = np.asarray(Q.support(E), dtype=float).reshape(-1)
        lo = -np.asarray(Q.support(-E), dtype=float).reshape(-1)
        if np.any(~np.isfinite(up)) or np.any(up - lo > tol.feasibility * (1 + np.abs(e))):
            return Polytope.empty(P.dim)
        return Polytope._from_parts(P.dim, hraw=(A, b - hq, E, e - 0.5 * (up + lo)),
                                    tolerance=tol)
    return Polytope._from_parts(P.dim, hraw=(A, b - hq, np.zeros((0, P.dim)), np.zeros(0)),
                                tolerance=tol)


LINEAR_MAP_METHODS = ("auto", "vertex", "inverse", "projection")


def linear_map(M: Any, P: Polytope, *, method: str = "auto") -> Polytope:
    """Linear image ``M P = {M x : x ∈ P}`` for any M of shape (k, n).

    Parameters
    ----------
    M : array_like
        The matrix (k, n); k may differ from n, M may be singular.
    P : Polytope
        The set in R^n.
    method : str, optional
        ``"auto"`` (default), ``"vertex"``, ``"inverse"`` or ``"projection"``.

    Returns
    -------
    Polytope
        The image in R^k.

    Raises
    ------
    InvalidInputError
        Unknown method, or ``"inverse"`` for a singular or non-square M.
    DimensionMismatchError
        When M does not have n columns.

    Notes
    -----
    Methods:

    ``"vertex"``
        Map the generators: ``M P = conv(M v_i) + cone(M r_j)``; a rank-deficient M
        gives a lower-dimensional result, ``k > n`` an embedded one.  O(k_V n k) plus one
        hull when the result is queried.
    ``"inverse"``
        Square, well-conditioned M (``cond(M) < 1/tol.rank``):
        ``M P = {y : A M⁻¹ y <= b, Aeq M⁻¹ y = beq}`` from P's stored H-data, one solve,
        O(m n²); no conversion.
    ``"projection"``
        ``M P = π_y{(y, x) : y = M x, x ∈ P}`` by the iterative hull on P's H-data
        (output-sensitive; unbounded P works).
    ``"auto"``
        ``"vertex"`` when V-data is known; else ``"inverse"`` when M is square and
        well-conditioned; else ``"vertex"`` for n <= 3 and ``"projection"`` otherwise.
    """
    _check_poly("linear_map", "P", P)
    M = as_matrix("M", M, cols=P.dim)
    check_choice("method", method, LINEAR_MAP_METHODS, where="linear_map")
    k, n = M.shape
    if P._canon is not None and P._canon.empty or P._vraw is not None and not P._vraw.size:
        return Polytope.empty(k)
    square_ok = k == n and np.linalg.cond(M) < 1.0 / P.tolerance.rank
    if method == "auto":
        if P.has_vrep:
            method = "vertex"
        elif square_ok:
            method = "inverse"
        else:
            method = "vertex" if n <= 3 else "projection"
    if method == "inverse":
        if not square_ok:
            raise InvalidInputError("linear_map: method 'inverse' needs a square, "
                                    "well-conditioned M")
        A, b, Aeq, beq = P.hrep(minimal=False)
        Minv = np.linalg.inv(M)
        return Polytope.from_hrep(A @ Minv, b, Aeq=Aeq @ Minv, beq=beq, tolerance=P.tolerance)
    if method == "projection":
        from .iterative_hull import lifted_image
        A, b, Aeq, beq, L = _operand_lift(P)
        return lifted_image(A, b, Aeq, beq, M @ L, tolerance=P.tolerance)
    if P.is_empty:
        return Polytope.empty(k)
    V, R = _raw_generators(P)
    return _from_points_rays(V @ M.T, R @ M.T, P.tolerance)


def affine_map(P: Polytope, M: Any, c: Any = None) -> Polytope:
    """Affine image ``{M x + c : x ∈ P}``.

    Parameters
    ----------
    P : Polytope
        The set in R^n.
    M : array_like
        The matrix (k, n).
    c : array_like, optional
        The offset (k,).

    Returns
    -------
    Polytope
        The image in R^k.

    Notes
    -----
    :func:`linear_map` then :func:`translate`; their costs.
    """
    out = linear_map(M, P)
    if c is None:
        return out
    return translate(out, as_vector("c", c, size=out.dim))


def scale(P: Polytope, s: Any) -> Polytope:
    """Scaling ``s P = {s x : x ∈ P}`` by a finite scalar s.

    Parameters
    ----------
    P : Polytope
        The set.
    s : float
        The factor (0 gives ``{0}``, negative values reflect).

    Returns
    -------
    Polytope
        ``s P``.

    Raises
    ------
    InvalidInputError
        When s is not a finite scalar.

    Notes
    -----
    O(m n) on the stored inequalities (``A x <= s b``, rows negated for s < 0), or
    O(k n) on known vertices; no conversion.
    """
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
            return Polytope.from_vrep(s * P.vertices, tolerance=P.tolerance)
    A, b, Aeq, beq = P.hrep(minimal=False)
    if s > 0:
        return Polytope.from_hrep(A, s * b, Aeq=Aeq, beq=s * beq, tolerance=P.tolerance)
    return Polytope.from_hrep(-A, -s * b, Aeq=Aeq, beq=s * beq, tolerance=P.tolerance)


def intersection(P: Polytope, Q: Polytope) -> Polytope:
    """Intersection ``P ∩ Q``.

    Parameters
    ----------
    P, Q : Polytope
        Sets of the same dimension.

    Returns
    -------
    Polytope
        ``P ∩ Q`` known by the stacked inequalities (redundant rows kept).

    Raises
    ------
    InvalidInputError
        When P or Q is not a Polytope.
    DimensionMismatchError
        When the dimensions differ.

    Notes
    -----
    Stacks the stored H-descriptions, O(m n); no LP until the result is queried (its
    emptiness is then one LP).  An operand known only by points takes its facets first.
    """
    _check_poly("intersection", "P", P)
    _check_poly("intersection", "Q", Q)
    check_dims("intersection", ("P", P.dim), ("Q", Q.dim))
    A1, b1, E1, e1 = P.hrep(minimal=False)
    A2, b2, E2, e2 = Q.hrep(minimal=False)
    return Polytope.from_hrep(np.vstack([A1, A2]), np.r_[b1, b2], Aeq=np.vstack([E1, E2]),
                              beq=np.r_[e1, e2], tolerance=P.tolerance)


def preimage(P: Polytope, M: Any, c: Any = None) -> Polytope:
    """Preimage ``{x : M x + c ∈ P}`` for any M of shape (dim P, n).

    Parameters
    ----------
    P : Polytope
        The set in R^k.
    M : array_like
        The matrix (k, n); no inverse is formed.
    c : array_like, optional
        The offset (k,).

    Returns
    -------
    Polytope
        The preimage in R^n, known by inequalities.

    Raises
    ------
    DimensionMismatchError
        When M does not have k rows or c not k entries.

    Notes
    -----
    From P's stored H-data: ``A M x <= b − A c``, ``E M x = e − E c``; O(m k n), no LP.
    """
    _check_poly("preimage", "P", P)
    M = as_matrix("M", M, rows=P.dim)
    c = np.zeros(P.dim) if c is None else as_vector("c", c, size=P.dim)
    if P.is_empty:
        return Polytope.empty(M.shape[1])
    A, b, E, e = P.hrep(minimal=False)
    return Polytope.from_hrep(A @ M, b - A @ c, Aeq=E @ M, beq=e - E @ c, tolerance=P.tolerance)


def convex_hull(*sets: Polytope) -> Polytope:
    """Closed convex hull of the union ``cl conv(S_1 ∪ ... ∪ S_p)``.

    Parameters
    ----------
    *sets : Polytope
        One or more sets of the same dimension.

    Returns
    -------
    Polytope
        The hull (empty when every set is empty).

    Raises
    ------
    InvalidInputError
        When no set is given or an argument is not a Polytope.
    DimensionMismatchError
        When the dimensions differ.

    Notes
    -----
    From generators: ``conv(all points) + cone(all rays)`` — for polytopes the hull of
    all vertices (Qhull), for unbounded sets the closure of the hull (cddlib).  Empty
    sets are skipped.  Cost: one hull of ``Σ k_i`` points.
    """
    if not sets:
        raise InvalidInputError("convex_hull: give at least one set")
    for i, S in enumerate(sets):
        _check_poly("convex_hull", f"sets[{i}]", S)
        check_dims("convex_hull", ("sets[0]", sets[0].dim), (f"sets[{i}]", S.dim))
    live = [S for S in sets if not S.is_empty]
    if not live:
        return Polytope.empty(sets[0].dim)
    gens = [_raw_generators(S) for S in live]
    return _from_points_rays(np.vstack([g[0] for g in gens]), np.vstack([g[1] for g in gens]),
                             sets[0].tolerance)
