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
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import chain
from typing import Any, cast

import cdd
import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from .errors import NumericalError, RobustSetsError
from .lp import LinearProgram
from .tolerance import Tolerance

__all__ = ["Canonical", "affine_hull", "canonical_from_points", "canonical_from_halfspaces",
           "normalize_rows", "unique_points", "facets_by_incidence"]


@dataclass(frozen=True)
class Canonical:
    """Canonical data of a polyhedron (see module docstring); ``empty`` sets carry no data.

    Attributes
    ----------
    n : int
        Ambient dimension.
    empty : bool
        Whether the set is empty.
    A, b : ndarray
        Minimal facet inequalities, unit rows orthogonal to ``E``'s rows.
    E, e : ndarray
        Affine hull ``E x = e`` with orthonormal rows, shape (n − r, n).
    V : ndarray
        Vertices (k, n).
    R : ndarray
        Extreme rays (q, n), empty when bounded.
    origin, basis : ndarray
        Affine hull parametrisation ``x = origin + basis @ y``, basis (n, r).
    """

    n: int
    empty: bool
    A: np.ndarray
    b: np.ndarray
    E: np.ndarray
    e: np.ndarray
    V: np.ndarray
    R: np.ndarray
    origin: np.ndarray
    basis: np.ndarray

    @property
    def affine_dim(self) -> int:
        """Dimension r of the affine hull (−1 when empty)."""
        return -1 if self.empty else self.basis.shape[1]

    @property
    def bounded(self) -> bool:
        """Whether there are no extreme rays."""
        return self.R.shape[0] == 0

    @staticmethod
    def empty_set(n: int) -> Canonical:
        """The canonical form of the empty subset of R^n (the row ``0·x <= −1``).

        Parameters
        ----------
        n : int
            Ambient dimension.

        Returns
        -------
        Canonical
            ``empty=True``.
        """
        z = np.zeros((0, n))
        return Canonical(n, True, np.zeros((1, n)) if n else z, np.array([-1.0]),
                         z, np.zeros(0), z, z, np.zeros(n), np.zeros((n, 0)))


def _cdd_matrix(array: np.ndarray, **kwargs: Any) -> cdd.Matrix:
    """``cdd.matrix_from_array`` for a 2-D numpy array (cddlib accepts them directly)."""
    return cdd.matrix_from_array(cast(Any, array), **kwargs)


def normalize_rows(A: np.ndarray, b: np.ndarray, tol: Tolerance,
                   ref: np.ndarray | float | None = None
                   ) -> tuple[np.ndarray, np.ndarray, bool]:
    """Scale rows of ``A x <= b`` to unit norm and drop zero rows.

    Parameters
    ----------
    A : ndarray
        Rows (m, n).
    b : ndarray
        Right-hand sides (m,).
    tol : Tolerance
        The policy (``zero``, ``feasibility``).
    ref : ndarray or float, optional
        Reference norms of the rows (see below).

    Returns
    -------
    A, b : ndarray
        The unit rows kept and their right-hand sides.
    infeasible : bool
        Whether a dropped zero row demands ``0 <= b_i`` with ``b_i < 0``.

    Notes
    -----
    A row is zero when its norm is at most ``tol.zero · ref_i``; ``ref`` gives the norms
    the rows had before a projection (rows that became orthogonal to a subspace).
    Without ``ref`` only exactly zero rows are dropped: the data's own scale is kept,
    so rows of norm 1e-9 beside rows of norm 1e9 are not mistaken for zero.

    ``infeasible`` allows the feasibility tolerance.  O(m n).
    """
    norms = np.linalg.norm(A, axis=1)
    zero = norms <= (0.0 if ref is None else tol.zero * np.asarray(ref, dtype=float))
    if not zero.any():  # the common case, without the masks
        return A / norms[:, None], b / norms, False
    infeasible = bool(np.any(b[zero] < -tol.feasibility * (1.0 + np.abs(b[zero]))))
    keep = ~zero
    return A[keep] / norms[keep, None], b[keep] / norms[keep], infeasible


def unique_points(X: np.ndarray, tol: Tolerance) -> np.ndarray:
    """Merge points that agree to ``1e3 · tol.redundancy`` of each coordinate's spread.

    Parameters
    ----------
    X : ndarray
        Points (k, n).
    tol : Tolerance
        The policy (``redundancy``, ``zero``).

    Returns
    -------
    ndarray
        The first point of each group of equal points, in the original order.

    Notes
    -----
    The grid is per coordinate (its spread among the points), so a slab 1e-8 thick keeps
    both of its sides while Qhull's near-copies of one degenerate vertex merge.
    O(k log k · n).
    """
    if X.shape[0] <= 1:
        return X
    cell = max(tol.redundancy, tol.zero)
    x0 = X[:, 0]
    s0 = float(x0.max() - x0.min())
    if s0 > 0:  # distinct keys in the first coordinate alone: no two points merge
        k0 = np.sort(np.round(x0 / (s0 * cell * 1e3)))
        if (k0[1:] != k0[:-1]).all():
            return X
    spread = X.max(axis=0) - X.min(axis=0)
    scale = spread if spread.all() else np.where(
        spread > 0, spread, np.maximum(1.0, np.abs(X).max(axis=0)))
    key = np.round(X / (scale * cell * 1e3))
    # first occurrence of each distinct key row: a stable lexicographic sort and a
    # comparison of neighbours (np.unique(axis=0) does the same through a slower
    # structured-array sort)
    order = np.lexsort(key.T[::-1])
    ks = key[order]
    differs = (ks[1:] != ks[:-1]).any(axis=1)
    if differs.all():
        return X
    return X[np.sort(order[np.concatenate(([True], differs))])]


def _column_scale(X: np.ndarray) -> np.ndarray:
    """Per-coordinate spread of the rows of X (1 where a coordinate is constant)."""
    if not X.shape[0]:
        return np.ones(X.shape[1])
    spread = X.max(axis=0) - X.min(axis=0)
    return spread if spread.all() else np.where(spread > 0, spread, 1.0)


def affine_hull(X: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Affine hull of the rows of ``X``: ``(origin, basis, normals)``.

    Parameters
    ----------
    X : ndarray
        Points (k, n), k >= 1.
    tol : Tolerance
        The policy (``rank``).

    Returns
    -------
    origin : ndarray
        A point (n,) of the hull (the mean).
    basis : ndarray
        Orthonormal directions (n, r).
    normals : ndarray
        Orthonormal normals (n, n − r).

    Notes
    -----
    ``aff(X) = origin + range(basis)``, ``basis`` (n, r) orthonormal, ``normals`` (n, n − r)
    orthonormal with ``normalsᵀ (x − origin) = 0`` on the hull.  The coordinates are
    first scaled to unit spread (so a box of widths 1e-5 and 1e5 is not mistaken for a
    segment), then the rank is decided by ``σ_i > tol.rank · σ_max``.  O(k n²).
    """
    n = X.shape[1]
    origin = X.mean(axis=0)
    if X.shape[0] == 1:
        return origin, np.zeros((n, 0)), np.eye(n)
    scale = _column_scale(X)
    _, s, vt = np.linalg.svd((X - origin) / scale, full_matrices=False)
    r = int(np.sum(s > tol.rank * float(s[0]))) if s.size and s[0] > 0 else 0
    if r == 0:
        return origin, np.zeros((n, 0)), np.eye(n)
    if r == n:  # full-dimensional: the standard basis, no QR
        return origin, np.eye(n), np.zeros((n, 0))
    q, _ = np.linalg.qr(np.hstack([scale[:, None] * vt[:r].T, np.eye(n)]))
    return origin, q[:, :r], q[:, r:n]


def _orthonormal_null(E: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, np.ndarray]:
    """Row space and null space bases of E (orthonormal), rank by the rank tolerance."""
    n = E.shape[1]
    if E.shape[0] == 0:
        return np.zeros((0, n)), np.eye(n)
    _, s, vt = np.linalg.svd(E, full_matrices=True)
    r = int(np.sum(s > tol.rank * max(1.0, float(s[0]))))
    return vt[:r], vt[r:].T


def _facet_check(A: np.ndarray, b: np.ndarray, V: np.ndarray, R: np.ndarray, r: int,
                 tol: Tolerance, where: str) -> None:
    """Verify vertices satisfy every facet and each facet touches enough vertices."""
    if A.shape[0] == 0 or V.shape[0] == 0:
        return
    scale = 1.0 + float(np.max(np.abs(b)))
    slack = A @ V.T - b[:, None]
    viol = float(np.max(slack))
    if viol > tol.lp_residual * scale:
        raise NumericalError(f"{where}: a vertex violates a facet by {viol:.3e}; the float "
                             "conversion changed the set (data badly scaled or degenerate)")
    if R.shape[0]:
        rv = float(np.max(A @ R.T))
        if rv > tol.lp_residual * scale:
            raise NumericalError(f"{where}: a ray leaves the set (residual {rv:.3e})")
    if R.shape[0] == 0 and r >= 1:
        tight = (slack >= -tol.lp_residual * scale).sum(axis=1)
        if np.any(tight < r):
            raise NumericalError(f"{where}: a facet touches fewer than {r} vertices; "
                                 "the float conversion lost vertices")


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


def _merge_rows(A: np.ndarray, b: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, np.ndarray]:
    """Drop rows equal (within ``tol.redundancy``, rows normalised) to an earlier row.

    Rows are compared on a grid of that spacing (scaled to the data), so the cost is one
    sort, O(m log m · n).
    """
    if A.shape[0] <= 1:
        return A, b
    H = np.hstack([A, b[:, None]])
    kept = unique_points(H, tol)
    if kept.shape[0] == H.shape[0]:
        return A, b
    return kept[:, :-1], kept[:, -1]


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
    from .hrep import reduce_halfspaces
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


def _axis_reach(A: np.ndarray, slack: np.ndarray) -> np.ndarray:
    """Half the width of ``{y : A y <= b}`` along each axis through the interior point.

    Ray shooting from the point whose slacks are ``slack``: the scale used to equilibrate
    thin or badly scaled sets (1 along an axis the rays do not leave by).  O(m r).
    """
    with np.errstate(divide="ignore"):
        reach = np.where(np.abs(A) > 0, slack[:, None] / np.abs(A), np.inf)
    ext = np.where(A > 0, reach, np.inf).min(axis=0) + np.where(A < 0, reach, np.inf).min(axis=0)
    return np.where(np.isfinite(ext) & (ext > 0), ext / 2.0, 1.0)


#: Marker returned by :func:`_iterative_facets_vertices` when an LP proved the set unbounded.
_UNBOUNDED: Any = object()

#: Cost model of the H → V route choice (see :func:`_iterative_facets_vertices`), measured on
#: the 2-core reference machine: one LP of the iterative route (with its snapping and
#: bookkeeping, m ≈ 200, r = 6) costs as much as Qhull spends on this many simplices of a
#: triangulated dual hull.
_LP_COST_SIMPLICES = 270.0


def _dual_simplices(d: np.ndarray | float, r: int) -> np.ndarray | float:
    """Predicted simplices Qhull's triangulated dual hull spends on a vertex on ``d`` rows.

    The dual facet of such a vertex has ``d`` points in dimension ``r − 1``; its
    triangulation was measured (random polytopes, r = 4..8, d up to 550) to have about
    ``(d − r + 1)^((r + 2)/5)`` simplices (1 for a simple vertex).
    """
    return np.maximum(np.asarray(d, dtype=float) - r + 1, 1.0) ** ((r + 2) / 5.0)


def _iterative_facets_vertices(A: np.ndarray, b: np.ndarray, center: np.ndarray,
                               tol: Tolerance, budget: bool = True,
                               seed: np.ndarray | None = None) -> Any:
    """Facets and vertices of the full-dimensional ``P = {y : A y <= b}`` by LPs.

    Output-sensitive route for degenerate H-data (vertices lying on many rows), where the
    triangulated dual hull of :func:`_bounded_facets_vertices` explodes (a 6-D polytope
    with 17 vertices on ~70 of its 202 rows each gives Qhull 11 133 dual simplices).

    Algorithm (the iterative hull of Lassez/Kerrigan with the identity map): LP vertices
    ``v = argmax{u·y : y ∈ P}`` for ``r + 1`` directions ``u`` spanning ``R^r`` give a
    simplex ``V' ⊆ P``; then, while a facet ``{w·y = β}`` of ``conv(V')`` (Qhull on the few
    points found) is not a row of ``A y <= b``, one LP ``max w·y`` over P finds a vertex
    beyond it.  A facet is *certified* when some row is tight (slack ≤ ``tol.lp_residual``
    · (1 + max|b|)) at every vertex of the facet's simplex and has the facet's normal
    (``1 − w·a_i <= tol.lp_residual``).  When every facet is certified,
    ``conv(V') = ∩ {certified rows} ⊇ P ⊇ conv(V')``, so ``P = conv(V')`` with no further
    LP.  Each LP optimum is snapped to the vertex its tight rows define (least squares,
    rank r required), so the output points are exact vertices.  Within one round, facets
    already beyond a vertex found in that round get no LP; every LP on a facet that
    fails certification yields a new vertex, so the cost is about
    ``#vertices + r`` LPs plus one small hull per round.

    Route rule (``budget=True``): the route is tried only if ``r >= 4`` and a vertex on
    all ``m`` rows would cost the dual hull more than one LP
    (``_dual_simplices(m, r) >= _LP_COST_SIMPLICES``).  It then stops and returns None
    (the dual hull takes over) as soon as its work — ``_LP_COST_SIMPLICES`` per LP plus
    the simplices of its own hulls — exceeds the dual hull's predicted work on the
    vertices found so far, ``Σ_v _dual_simplices(d_v, r)`` (``d_v`` = rows tight at v);
    checked after the first vertex with an 8-fold margin (one sample) and after the
    initial simplex and every LP thereafter.  Since the found vertices are a subset of all
    vertices, a bail-out wastes at most about the dual hull's own cost: simple polytopes
    (d_v = r; 200 random facets in 6-D have ~18 000 vertices) leave after one LP, while
    the 17-vertex case above runs ~20 LPs instead of the 11 133-simplex hull.

    ``seed`` (k, r): points of P to start from instead of the ray-shooting vertex (the
    dual hull's vertices when its answer failed the after-the-fact check); each is
    snapped to the vertex its tight rows define, and a seed point that is not a vertex
    (tight rows of rank < r) makes the route decline.

    Returns ``(A_facets, b_facets, V)``, ``_UNBOUNDED`` when an LP is unbounded, or None
    (rule declined, budget exceeded, or the answer could not be certified: snapping
    failed, a valid facet matched no row, Qhull or the LP solver failed) so that the
    dual hull or cddlib decides.  Cost O((k + r) · LP(m, r) + rounds · hull(k)) for k
    vertices.
    """
    m, r = A.shape
    if budget and (r < 4 or float(_dual_simplices(m, r)) < _LP_COST_SIMPLICES):
        return None
    # equilibrated coordinates z = (y − center) / S (as for the dual hull): thin or badly
    # scaled sets become round, so the tightness and rank tests below are meaningful
    A_in, b_in = A, b
    S = _axis_reach(A, b - A @ center)
    A = A * S
    norms = np.linalg.norm(A, axis=1)
    A, b = A / norms[:, None], (b - A_in @ center) / norms
    thr = tol.lp_residual * (1.0 + float(np.max(np.abs(b))))
    lp: LinearProgram | None = None
    V: list[np.ndarray] = []
    T: list[np.ndarray] = []
    seen: dict[bytes, int] = {}
    spent = 0.0
    found = 0.0

    def vertex(u: np.ndarray | None, x0: np.ndarray | None = None) -> int | None | Any:
        """Index in V of the snapped LP vertex maximising u (u None: the point x0, or the
        vertex reached from the interior point by ray shooting; no LP), _UNBOUNDED, or
        None."""
        nonlocal spent, found, lp
        if u is None:
            x = _ray_vertex(A, b, thr, tol) if x0 is None else x0
            if x is None:
                return None
        else:
            spent += _LP_COST_SIMPLICES
            try:
                if lp is None:
                    lp = LinearProgram(A, b, tolerance=tol)
                res = lp.maximize(u)
            except RobustSetsError:
                return None
            if res.status == "unbounded":
                return _UNBOUNDED
            if res.x is None:
                return None
            x = res.x
        tight = b - A @ x <= thr
        # snap: least-squares point of the tight rows, one correction step from x with
        # the (unit-row) Gram matrix; rank r required (eigenvalues ≥ (tol.rank·σ_max)²)
        At = A[tight]
        G = At.T @ At
        w = np.linalg.eigvalsh(G)
        if w[0] <= tol.rank**2 * w[-1]:
            return None
        y = x + np.linalg.solve(G, At.T @ (b[tight] - At @ x))
        slack = b - A @ y
        if float(np.min(slack)) < -thr:
            return None
        tight = slack <= thr
        key = np.packbits(tight).tobytes()
        if key in seen:
            return seen[key]
        seen[key] = len(V)
        V.append(y)
        T.append(tight)
        found += float(_dual_simplices(int(tight.sum()), r))
        return len(V) - 1

    # initial simplex: each direction is normal (in equilibrated coordinates) to the
    # affine hull of the vertices found so far
    if seed is not None:
        for x0 in (seed - center) / S:
            if vertex(None, x0) is None:
                return None
    else:
        if vertex(None) is None:
            return None
        if budget and _LP_COST_SIMPLICES > 8.0 * found:
            return None
    for _ in range(r + 1 - len(V)):
        Z = np.array(V) - V[0]
        _, s, vt = np.linalg.svd(Z, full_matrices=True)
        k = int(np.sum(s > tol.rank * float(s[0]))) if s.size and s[0] > 0 else 0
        u = vt[k]
        for sign in (1.0, -1.0):
            j = vertex(sign * u)
            if j is None or j is _UNBOUNDED:
                return j
            if abs(float(u @ (V[j] - V[0]))) > thr:
                break
        else:
            return None  # P is flat along u although it has an interior point
    while True:
        X = np.array(V)
        t = _column_scale(X)
        try:
            hull = ConvexHull(X / t)
        except QhullError:
            return None
        spent += hull.simplices.shape[0]
        N = hull.equations[:, :-1] / t
        norms = np.linalg.norm(N, axis=1)
        N = N / norms[:, None]
        off = -hull.equations[:, -1] / norms
        TT = np.array(T)
        match = TT[hull.simplices].all(axis=1) & (N @ A.T >= 1.0 - tol.lp_residual)
        open_ = np.flatnonzero(~match.any(axis=1))
        if open_.size == 0:
            break
        beyond = np.zeros(N.shape[0], dtype=bool)
        for f in open_:
            if beyond[f]:
                continue  # a vertex found in this round already lies beyond it
            if budget and spent > found:
                return None
            n0 = len(V)
            j = vertex(N[f])
            if j is None or j is _UNBOUNDED:
                return j
            if len(V) == n0 or float(V[j] @ N[f]) <= off[f] + thr:
                return None  # a valid facet of P that matched no row: not certified
            beyond |= N @ V[j] > off + thr
    rows = np.unique(np.argmax(np.where(match, N @ A.T, -np.inf), axis=1))
    Asub, bsub = _merge_rows(A_in[rows], b_in[rows], tol)
    Y = unique_points(center + X * S, tol)
    try:  # the caller's after-the-fact check, here so that a failure falls back
        _facet_check(Asub, bsub, Y, np.zeros((0, r)), r, tol, "iterative vertex enumeration")
    except NumericalError:
        return None
    return Asub, bsub, Y


def _ray_vertex(A: np.ndarray, b: np.ndarray, thr: float, tol: Tolerance
                ) -> np.ndarray | None:
    """A vertex of ``{z : A z <= b}`` (b > 0, so 0 is interior) without an LP.

    Ray shooting with a growing active set: move from 0 along a direction in the null
    space of the rows already hit until a new row is hit (ratio test); each step raises
    the rank of the active rows, so at most r steps of O(m r) reach a vertex.  Returns
    None when a direction leaves the set both ways (unbounded; the caller decides).
    """
    m, r = A.shape
    x = np.zeros(r)
    d = np.eye(r)[0]
    for _ in range(r):
        for sign in (1.0, -1.0):
            Ad = A @ (sign * d)
            up = Ad > tol.zero
            if up.any():
                step = float(np.min((b[up] - A[up] @ x) / Ad[up]))
                x = x + max(step, 0.0) * sign * d
                break
        else:
            return None
        At = A[b - A @ x <= thr]
        _, s, vt = np.linalg.svd(At, full_matrices=True)
        k = int(np.sum(s > tol.rank * float(s[0])))
        if k >= r:
            return x
        d = vt[k]
    return None


def facets_by_incidence(A: np.ndarray, b: np.ndarray, V: np.ndarray, tol: Tolerance
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``A x <= b`` that are facets of the full-dimensional polytope ``conv(V)``.

    Parameters
    ----------
    A, b : ndarray
        Valid inequalities (m, r) and (m,) of ``conv(V)``.
    V : ndarray
        The vertices (k, r).
    tol : Tolerance
        The policy (``lp_residual``, ``rank``).

    Returns
    -------
    A, b : ndarray
        The facet rows, duplicates merged.

    Notes
    -----
    A row is a facet when the vertices on it span an affine set of dimension r − 1 (r the
    dimension of the space); duplicates are merged.  O(m k r²).
    """
    r = A.shape[1]
    scale = 1.0 + float(np.max(np.abs(b), initial=0.0))
    slack = A @ V.T - b[:, None]
    tight = slack >= -tol.lp_residual * scale
    keep = []
    for i in np.flatnonzero(tight.sum(axis=1) >= r):
        T = V[tight[i]]
        s = np.linalg.svd(T[1:] - T[0], compute_uv=False)
        if int(np.sum(s > tol.rank * max(1.0, float(s[0])))) >= r - 1:
            keep.append(i)
    return _merge_rows(A[keep], b[keep], tol)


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
