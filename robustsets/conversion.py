"""Conversion between H- and V-representations, and canonical (minimal) forms.

This module holds the algorithms; :class:`~robustsets.polytope.Polytope` only calls them
lazily and caches their results.

Canonical form
--------------
A non-empty polyhedron ``P ⊆ R^n`` of affine dimension ``r`` is stored as

* its affine hull ``{x : E x = e}`` with ``E`` (n − r, n) having orthonormal rows,
* a minimal list of facet inequalities ``A x <= b`` whose rows have unit norm and lie in
  the direction space of the affine hull (``A Eᵀ = 0``), so the description is unique up
  to row order,
* its vertices ``V`` (k, n) and, when unbounded, extreme rays ``R`` (lines appear as two
  opposite rays).

Algorithms
----------
V → H (``canonical_from_points``): affine hull by SVD, then Qhull (``scipy.spatial.
ConvexHull``) in hull coordinates; coplanar triangles of one facet are merged (Qhull
copies the facet's hyperplane to each of them).  Cost O(k log k) in 2-D/3-D and
O(k^⌊r/2⌋) in general.  1-D and 0-D hulls are closed form.

H → V (``canonical_from_halfspaces``): explicit equalities are eliminated by an
orthonormal null-space basis; a Chebyshev-ball LP decides emptiness and yields an
interior point; implicit equalities (zero Chebyshev radius) are found with cddlib's
``matrix_canonicalize_linearity``; boundedness is read off the polar dual about the
interior point: the set is bounded iff the origin is interior to the hull of the dual
points ``a_i/(b_i − a_i·c)``.
Bounded sets then take their facets (the dual hull's vertices) and vertices (its
facets) from that one Qhull hull; unbounded ones use cddlib's double description
(vertices and rays) and its LP redundancy removal.  Qhull failures fall back
to cddlib.

Degenerate H-data (vertices on many more than r rows, e.g. the facets of the hull of a
few random points in 6-D) make the triangulated dual hull explode (scipy's Qhull always
triangulates: 17 vertices on 202 rows give 11 133 dual simplices).  Such sets go through
an output-sensitive iterative hull instead — one LP per vertex, certified when every
facet of the hull of the vertices found is a row of the data
(``_iterative_facets_vertices``).  The route rule is a cost model: the number of dual
simplices predicted from the rows tight at the vertices found so far, against one LP's
worth of simplices per vertex; simple sets leave the iterative route after one LP-free
vertex, and whatever it cannot certify goes to the dual hull.

After each conversion the result is checked: every vertex satisfies every inequality,
and every facet is tight at ``r`` affinely independent vertices.  A violation raises
:class:`~robustsets.errors.NumericalError` with the measured residual — a conversion
that changed the set is a numerical failure, not a result.

Modules
-------
This module holds the two conversions, the Qhull dual hull and the cddlib engines.
:mod:`robustsets._canonical_form` holds :class:`Canonical` and the row/point primitives
(re-exported here), :mod:`robustsets._iterative_vertices` the LP-based iterative route.
"""

from __future__ import annotations

from itertools import chain
from typing import Any

import cdd
import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from ._canonical_form import (
    Canonical,
    _axis_reach,
    _cdd_matrix,
    _column_scale,
    _facet_check,
    _merge_rows,
    affine_hull,
    facets_by_incidence,
    normalize_rows,
    unique_points,
)
from ._iterative_vertices import _UNBOUNDED, _iterative_facets_vertices
from .errors import NumericalError
from .hrep import reduce_halfspaces
from .tolerance import Tolerance

__all__ = ["Canonical", "affine_hull", "canonical_from_points", "canonical_from_halfspaces",
           "normalize_rows", "unique_points", "facets_by_incidence"]


def canonical_from_points(X: np.ndarray, tol: Tolerance) -> Canonical:
    """Canonical form of ``conv(rows of X)`` (V → H).

    Parameters
    ----------
    X : ndarray
        Points (k, n); k = 0 gives the empty set.
    tol : Tolerance
        The policy.

    Returns
    -------
    Canonical
        Facets, affine hull and vertices.

    Raises
    ------
    NumericalError
        When the conversion fails its after-the-fact check.

    Notes
    -----
    Qhull in hull coordinates (cddlib when Qhull fails); see the module docstring.
    """
    n = X.shape[1]
    if X.shape[0] == 0:
        return Canonical.empty_set(n)
    X = unique_points(X, tol)
    origin, basis, normals = affine_hull(X, tol)
    r = basis.shape[1]
    E = normals.T.copy()
    e = E @ origin
    Y = X - origin if r == n else (X - origin) @ basis  # basis = I when r = n
    if r == 0:
        return Canonical(n, False, np.zeros((0, n)), np.zeros(0), E, e, origin[None, :],
                         np.zeros((0, n)), origin, basis)
    if r == 1:
        lo, hi = int(np.argmin(Y[:, 0])), int(np.argmax(Y[:, 0]))
        Asub = np.array([[1.0], [-1.0]])
        bsub = np.array([Y[hi, 0], -Y[lo, 0]])
        V = X[[lo, hi]]
    else:
        t = _column_scale(Y)
        try:
            hull = ConvexHull(Y / t)
        except QhullError:
            return _canonical_from_points_cdd(X, origin, basis, E, e, tol)
        # one equation per simplex of the triangulated hull: coplanar copies merge here
        eq = hull.equations
        Asub, bsub, _ = normalize_rows(eq[:, :-1] / t, -eq[:, -1], tol)
        Asub, bsub = _merge_rows(Asub, bsub, tol)
        # scipy lists the vertices sorted above 2-D (counter-clockwise in 2-D)
        V = X[hull.vertices if r > 2 else np.sort(hull.vertices)]
    if r == n:  # basis = I: the rows are unit already
        A, b = Asub, bsub + Asub @ origin
    else:
        A = Asub @ basis.T
        b = bsub + A @ origin
        A, b, _ = normalize_rows(A, b, tol)
    _facet_check(A, b, V, np.zeros((0, n)), r, tol, "vertex-to-facet conversion")
    return Canonical(n, False, A, b, E, e, V, np.zeros((0, n)), origin, basis)


def _canonical_from_points_cdd(X, origin, basis, E, e, tol) -> Canonical:
    """cddlib fallback for V → H in hull coordinates."""
    n, r = X.shape[1], basis.shape[1]
    Y = (X - origin) @ basis
    mat = _cdd_matrix(np.hstack([np.ones((Y.shape[0], 1)), Y]),
                                rep_type=cdd.RepType.GENERATOR)
    poly = cdd.polyhedron_from_matrix(mat)
    H = np.array(cdd.copy_inequalities(poly).array, dtype=float).reshape(-1, r + 1)
    Asub, bsub = -H[:, 1:], H[:, 0]
    Asub, bsub, _ = normalize_rows(Asub, bsub, tol)
    A = Asub @ basis.T
    b = bsub + A @ origin
    ext = np.array(cdd.copy_generators(poly).array, dtype=float).reshape(-1, r + 1)
    # cddlib lists the input points; the vertices are those on r independent facets
    Ye = ext[:, 1:]
    tight = Asub @ Ye.T - bsub[:, None] >= -tol.lp_residual * (1.0 + float(np.max(np.abs(bsub))))
    keep = [j for j in range(Ye.shape[0])
            if np.linalg.matrix_rank(Asub[tight[:, j]], tol=tol.rank) >= r]
    V = origin + Ye[keep] @ basis.T
    _facet_check(A, b, V, np.zeros((0, n)), r, tol, "vertex-to-facet conversion (cddlib)")
    return Canonical(n, False, A, b, E, e, V, np.zeros((0, n)), origin, basis)


def canonical_from_halfspaces(A: np.ndarray, b: np.ndarray, Aeq: np.ndarray,
                              beq: np.ndarray, tol: Tolerance,
                              reduction: Any = None) -> Canonical:
    """Canonical form of ``{x : A x <= b, Aeq x = beq}`` (H → V).  See the module docstring.

    Parameters
    ----------
    A, b : ndarray
        Inequalities (m, n) and (m,).
    Aeq, beq : ndarray
        Equalities (p, n) and (p,).
    tol : Tolerance
        The tolerance policy.
    reduction : HullReduction, optional
        The affine-hull reduction of the same data, when already computed
        (:func:`robustsets.hrep.reduce_halfspaces`).

    Returns
    -------
    Canonical
        Facets, affine hull, vertices and rays.

    Raises
    ------
    NumericalError
        When the conversion fails its after-the-fact check.

    Notes
    -----
    Cost: the LPs of the reduction, then one Qhull hull of the polar dual (bounded
    case), or about one LP per vertex for degenerate data in r >= 4 dimensions (the
    iterative route's rule, see ``_iterative_facets_vertices``), or one cddlib
    double-description run (unbounded case).
    """
    n = A.shape[1]
    red = reduction if reduction is not None else reduce_halfspaces(A, b, Aeq, beq, tol)
    if red.empty:
        return Canonical.empty_set(n)
    E, xp, Z = red.E, red.origin, red.basis
    if Z.shape[1] == 0:
        return Canonical(n, False, np.zeros((0, n)), np.zeros(0), E, E @ xp, xp[None, :],
                         np.zeros((0, n)), xp, Z)
    Ar, br, center = red.A, red.b, red.center
    r = Z.shape[1]
    # full-dimensional in y-coordinates, interior point `center`
    bounded = _iterative_facets_vertices(Ar, br, center, tol)
    from_dual = bounded is None
    if bounded is None:
        bounded = _bounded_facets_vertices(Ar, br, center, tol)
    elif bounded is _UNBOUNDED:
        bounded = None
    if bounded is not None:
        Asub, bsub, Y = bounded
        Ry = np.zeros((0, r))
    else:
        Asub, bsub, Y, Ry = _cdd_facets_generators(Ar, br, tol)
    try:
        return _lifted(n, Asub, bsub, Y, Ry, E, xp, Z, tol)
    except NumericalError:
        if bounded is None or not from_dual:
            raise
    # the dual hull's vertex list (its facets) and facet list (its vertices) disagree:
    # Qhull can report near-coplanar dual points as hull vertices and so keep rows that
    # touch only an edge.  Repair: the iterative route, seeded with the dual's points,
    # certifies every facet of their hull by a row (and finds missing vertices by LPs)
    repaired = _iterative_facets_vertices(Ar, br, center, tol, budget=False, seed=Y)
    if repaired is None or repaired is _UNBOUNDED:
        Asub, bsub, Y, Ry = _cdd_facets_generators(Ar, br, tol)
    else:
        Asub, bsub, Y = repaired
    return _lifted(n, Asub, bsub, Y, Ry, E, xp, Z, tol)


def _lifted(n: int, Asub: np.ndarray, bsub: np.ndarray, Y: np.ndarray, Ry: np.ndarray,
            E: np.ndarray, xp: np.ndarray, Z: np.ndarray, tol: Tolerance) -> Canonical:
    """Canonical form from facets/vertices/rays in the coordinates ``x = xp + Z y``,
    checked (see :func:`_facet_check`)."""
    r = Z.shape[1]
    if r == n and not xp.any() and np.array_equal(Z, np.eye(n)):
        # the identity parametrisation (no equalities): the unit rows are final
        Afull, bfull, V, R = Asub, bsub, Y, Ry
    else:
        Afull = Asub @ Z.T
        bfull = bsub + Afull @ xp
        Afull, bfull, _ = normalize_rows(Afull, bfull, tol, ref=1.0)
        V = xp + Y @ Z.T
        R = Ry @ Z.T
    if R.shape[0]:
        R = R / np.linalg.norm(R, axis=1, keepdims=True)
    _facet_check(Afull, bfull, V, R, r, tol, "facet-to-vertex conversion")
    return Canonical(n, False, Afull, bfull, E, E @ xp, V, R, xp, Z)


#: Engine of the bounded dual hull (:func:`_bounded_facets_vertices`): Qhull's halfspace
#: intersection (``scipy.spatial.HalfspaceIntersection``, facets merged, not triangulated)
#: up to this dimension, Qhull's triangulated convex hull of the dual points
#: (``scipy.spatial.ConvexHull``) above it.  The triangulation spends one simplex per
#: triangle of every non-simplicial dual facet — a degenerate vertex on d rows costs about
#: ``(d − r + 1)^((r + 2)/5)`` simplices — while the halfspace intersection returns its
#: facets as Python lists, one per vertex.  Measured (2-core machine, 10th percentile of
#: 60 runs, µs, ConvexHull vs HalfspaceIntersection, both with this module's
#: post-processing): r = 3: random rows m = 12/30/75: 293/323/348 vs 171/202/227; hulls
#: of 9/15/36 points: 329/353/434 vs 189/207/266.  r = 4: random rows m = 16/40/100:
#: 330/460/619 vs 228/368/509; hulls of 10/20/48 points (26/55/116 facets):
#: 575/1108/2333 vs 361/775/1767.  r = 5: random rows m = 20/50/125: 539/1110/2292 vs
#: 488/1103/2388 (many simple vertices: the lists cost what the triangulation saves);
#: r = 6, 24 random rows (350 vertices): 1299 vs 1692.
HALFSPACE_ENGINE_MAX_DIM = 4


def _bounded_facets_vertices(A, b, center, tol, engine=None):
    """Facets and vertices of ``{y : A y <= b}`` if it is bounded, else None.

    Polar duality about the interior point c: the rows become the points
    ``a_i / (b_i − a_i·c)``; the set is bounded iff the origin lies in the interior of
    their hull.  Then Qhull's hull of these points has the non-redundant rows as its
    vertices and one facet ``ν·p + ω = 0`` (ω < 0) per vertex ``y = c − ν/ω`` of the
    polytope.  One hull in R^r, no LP and no incidence tests; duplicate rows map to one
    point.  ``engine`` ``"halfspaces"`` (Qhull's halfspace intersection, the same dual
    hull with merged facets) or ``"hull"`` (the triangulated convex hull of the dual
    points); default by :data:`HALFSPACE_ENGINE_MAX_DIM`.  Both give the same facets and
    vertices.  Returns None (unbounded, or Qhull failed) so that cddlib takes over.
    """
    r = A.shape[1]
    if r == 1:
        up, lo = A[:, 0] > 0, A[:, 0] < 0
        if not (up.any() and lo.any()):
            return None
        hi_i = np.flatnonzero(up)[np.argmin(b[up])]
        lo_i = np.flatnonzero(lo)[np.argmin(b[lo])]
        return A[[hi_i, lo_i]], b[[hi_i, lo_i]], np.array([[b[hi_i]], [-b[lo_i]]])
    if A.shape[0] <= r:
        return None
    if engine is None:
        engine = "halfspaces" if r <= HALFSPACE_ENGINE_MAX_DIM else "hull"
    slack = b - A @ center
    S = _axis_reach(A, slack)
    AS = A * S
    try:
        if engine == "halfspaces":
            # the same dual points a_i S / slack_i, interior point 0 in z = (y − c) / S
            with np.errstate(divide="ignore", invalid="ignore"):  # unbounded: vertices at inf
                hs = HalfspaceIntersection(np.hstack([AS, -slack[:, None]]), np.zeros(r))
            eq = hs.dual_equations
            on_facet = np.zeros(A.shape[0], dtype=bool)  # rows on some dual facet
            on_facet[np.fromiter(chain.from_iterable(hs.dual_facets), dtype=np.intp)] = True
            facets = np.flatnonzero(on_facet)
        else:
            hull = ConvexHull(AS / slack[:, None])
            eq = hull.equations
            facets = np.sort(hull.vertices)
    except QhullError:
        return None
    # origin strictly inside the dual hull <=> bounded; the margin is relative to the
    # dual points' scale
    dual_scale = float(np.max(np.linalg.norm(AS, axis=1) / slack))
    if np.max(eq[:, -1]) >= -tol.rank * max(1.0, dual_scale):
        return None
    Y = unique_points(center + S * (-eq[:, :-1] / eq[:, -1:]), tol)
    Asub, bsub = _merge_rows(A[facets], b[facets], tol)
    return Asub, bsub, Y


def _cdd_facets_generators(A, b, tol):
    """cddlib: minimal inequalities, vertices and rays of {y : A y <= b}."""
    r = A.shape[1]
    if A.shape[0] == 0:  # the whole space: one point and a line per axis
        return A, b, np.zeros((1, r)), np.vstack([np.eye(r), -np.eye(r)])
    mat = _cdd_matrix(np.hstack([b[:, None], -A]), rep_type=cdd.RepType.INEQUALITY)
    cdd.matrix_canonicalize(mat)
    H = np.array(mat.array, dtype=float).reshape(-1, r + 1)
    Asub, bsub, _ = normalize_rows(-H[:, 1:], H[:, 0], tol)
    poly = cdd.polyhedron_from_matrix(mat)
    gen = cdd.copy_generators(poly)
    G = np.array(gen.array, dtype=float).reshape(-1, r + 1)
    lines = sorted(gen.lin_set)
    is_vertex = G[:, 0] > 0.5
    Y = G[is_vertex, 1:] / G[is_vertex, :1]
    Ry = G[~is_vertex, 1:]
    if Y.shape[0] == 0 and G.shape[0]:
        # cddlib lists no point for a homogeneous system (a cone with apex 0, possibly
        # with lines); the apex is the point generator
        Y = np.zeros((1, r))
    if lines:
        Ry = np.vstack([Ry, -G[lines, 1:]])
    return Asub, bsub, Y, Ry
