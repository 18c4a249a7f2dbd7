"""The canonical form of a polyhedron and the primitives every conversion shares.

:class:`Canonical` (the unique description of a polyhedron that
:mod:`robustsets.conversion` computes), and the small array kernels its engines and
:mod:`robustsets.hrep` use: unit-norm rows (:func:`normalize_rows`), merging of equal
points and rows (:func:`unique_points`, ``_merge_rows``), the affine hull of points
(:func:`affine_hull`) and the null space of equalities, the equilibrating scales of
points and of H-sets, cddlib's matrix constructor, the after-the-fact check of a
conversion (``_facet_check``) and the facet test by vertex incidence
(:func:`facets_by_incidence`).

Siblings: :mod:`robustsets.conversion` (the V → H and H → V conversions and their
Qhull/cddlib engines, re-exporting the public names of this module) and
:mod:`robustsets._iterative_vertices` (the LP-based H → V route for degenerate data).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import cdd
import numpy as np

from .errors import NumericalError
from .tolerance import Tolerance

__all__ = ["Canonical", "affine_hull", "normalize_rows", "unique_points",
           "facets_by_incidence"]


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


def _axis_reach(A: np.ndarray, slack: np.ndarray) -> np.ndarray:
    """Half the width of ``{y : A y <= b}`` along each axis through the interior point.

    Ray shooting from the point whose slacks are ``slack``: the scale used to equilibrate
    thin or badly scaled sets (1 along an axis the rays do not leave by).  O(m r).
    """
    with np.errstate(divide="ignore"):
        reach = np.where(np.abs(A) > 0, slack[:, None] / np.abs(A), np.inf)
    ext = np.where(A > 0, reach, np.inf).min(axis=0) + np.where(A < 0, reach, np.inf).min(axis=0)
    return np.where(np.isfinite(ext) & (ext > 0), ext / 2.0, 1.0)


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
