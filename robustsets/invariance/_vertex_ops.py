"""Vertex-level helpers for the invariant-set loops (arrays in, arrays out).

The loops of :mod:`robustsets.invariance` sum, map and clip bounded sets hundreds of
times; they work on vertex arrays here and build :class:`~robustsets.Polytope` values
only for what they return.  Everything is exact up to floating point except where a
docstring says otherwise (the near-duplicate merge of :func:`hull_points`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from ..conversion import affine_hull
from ..tolerance import Tolerance, resolve

__all__ = ["hull_points", "hull_facets", "minkowski_vertices", "zonotope_vertices_2d",
           "zonotope_generators", "series_vertices", "affine_frame"]


def affine_frame(X: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, np.ndarray]:
    """``(origin, basis)`` of the affine hull of the rows of X (basis (n, r) orthonormal).

    :func:`robustsets.conversion.affine_hull` (coordinates equilibrated by spread, so
    badly scaled units keep their dimension) with the rank threshold ``1e3 · tol.rank``
    (a little looser than the conversion's, so sets flat to rounding are treated as flat).
    """
    origin, basis, _ = affine_hull(X, tol.replace(rank=tol.rank * 1e3))
    return origin, basis


def _merge_close(Y: np.ndarray, rel: float) -> np.ndarray:
    """Merge points closer than ``rel`` times the data's extent (grid rounding)."""
    ext = float(np.max(np.ptp(Y, axis=0))) if Y.shape[0] > 1 else 1.0
    h = max(ext, 1e-300) * rel
    key = np.round(Y / h)
    _, idx = np.unique(key, axis=0, return_index=True)
    return Y[np.sort(idx)]


def hull_points(X: np.ndarray, tol: Tolerance, merge: float = 0.0) -> np.ndarray:
    """The extreme points of ``conv(rows of X)`` (a subset of the rows, or X itself).

    Works in the affine hull of X (so flat sets are fine).  1-D: the two end points;
    2-D and up: Qhull.  If Qhull rejects the data (nearly flat or nearly duplicate
    points), points closer than ``1e-9`` of the extent are merged and Qhull is retried;
    if it still fails, X is returned unpruned (a correct, larger V-representation).
    ``merge > 0`` merges points closer than ``merge`` times the extent first (moves each
    vertex by at most that amount; used by the MRIA loop, documented there).
    Cost O(k log k) in 2-D/3-D.
    """
    if X.shape[0] <= 1:
        return X
    if merge > 0.0:
        X = _merge_close(X, merge)
    origin, basis = affine_frame(X, tol)
    r = basis.shape[1]
    if r == 0:
        return X[:1]
    Y = (X - origin) @ basis
    if r == 1:
        return X[[int(np.argmin(Y[:, 0])), int(np.argmax(Y[:, 0]))]]
    if Y.shape[0] <= r + 1:
        return X
    for attempt in range(2):
        try:
            return X[np.sort(ConvexHull(Y).vertices)]
        except QhullError:
            if attempt == 0:
                keep = _unique_idx(Y, tol.rank)
                X, Y = X[keep], Y[keep]
    return X


def _unique_idx(Y: np.ndarray, rel: float) -> np.ndarray:
    ext = float(np.max(np.ptp(Y, axis=0))) if Y.shape[0] > 1 else 1.0
    key = np.round(Y / (max(ext, 1e-300) * rel))
    _, idx = np.unique(key, axis=0, return_index=True)
    return np.sort(idx)


def hull_facets(Y: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, np.ndarray]:
    """Facets ``A y <= b`` (unit rows) of a full-dimensional ``conv(Y)``, r >= 1.

    Duplicated hyperplanes of a triangulated facet are merged.  One Qhull call.
    """
    r = Y.shape[1]
    if r == 1:
        return np.array([[1.0], [-1.0]]), np.array([Y[:, 0].max(), -Y[:, 0].min()])
    hull = ConvexHull(Y)
    eq = hull.equations
    A, b = eq[:, :-1], -eq[:, -1]
    nrm = np.linalg.norm(A, axis=1)
    A, b = A / nrm[:, None], b / nrm
    key = np.round(np.hstack([A, b[:, None]]) / max(tol.redundancy * 1e3, tol.zero))
    _, idx = np.unique(key, axis=0, return_index=True)
    idx = np.sort(idx)
    return A[idx], b[idx]


def minkowski_vertices(VP: np.ndarray, VQ: np.ndarray, tol: Tolerance) -> np.ndarray:
    """Vertices of ``conv(VP) ⊕ conv(VQ)``: pairwise sums pruned by one hull.  O(k_P k_Q n)."""
    S = (VP[:, None, :] + VQ[None, :, :]).reshape(-1, VP.shape[1])
    return hull_points(S, tol)


def zonotope_vertices_2d(G: np.ndarray, c: np.ndarray | None = None,
                         tol: Tolerance | None = None) -> np.ndarray:
    """Vertices of the planar zonotope ``c + Σ_j [-1, 1] g_j`` (rows of G), in order.

    Generators are turned into the upper half plane, sorted by angle, and the boundary
    is walked once: 2m vertices (fewer when generators are parallel; parallel
    generators are merged first).  O(m log m).
    """
    c = np.zeros(2) if c is None else c
    G = G[np.linalg.norm(G, axis=1) > 0]
    if G.shape[0] == 0:
        return c[None, :]
    G = np.where((G[:, 1] < 0) | ((G[:, 1] == 0) & (G[:, 0] < 0)), -1.0, 1.0)[:, None] * G
    ang = np.arctan2(G[:, 1], G[:, 0])
    order = np.argsort(ang)
    G, ang = G[order], ang[order]
    # merge parallel generators: angles equal to the policy's zero threshold
    groups = np.r_[0, np.cumsum(np.diff(ang) > resolve(tol).zero)]
    Gm = np.zeros((groups[-1] + 1, 2))
    np.add.at(Gm, groups, G)
    start = c - Gm.sum(axis=0)
    steps = 2.0 * Gm
    lower = start + np.vstack([np.zeros(2), np.cumsum(steps, axis=0)[:-1]])
    upper = 2 * c - lower
    return np.vstack([lower, upper])


def zonotope_generators(V: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, np.ndarray] | None:
    """``(center, G)`` when ``conv(V)`` is recognisably a zonotope, else None.

    Recognised: a point, a segment (any dimension), and a centrally symmetric polygon in a
    2-D affine hull (every centrally symmetric polygon is a zonotope: its generators are
    half of every other edge).  Symmetry is tested to ``tol.equality`` relative to size.
    """
    if V.shape[0] == 1:
        return V[0], np.zeros((0, V.shape[1]))
    origin, basis = affine_frame(V, tol)
    r = basis.shape[1]
    Y = (V - origin) @ basis
    if r == 1:
        lo, hi = int(np.argmin(Y[:, 0])), int(np.argmax(Y[:, 0]))
        return 0.5 * (V[lo] + V[hi]), 0.5 * (V[hi] - V[lo])[None, :]
    if r != 2 or Y.shape[0] % 2:
        return None
    try:
        hull = ConvexHull(Y)
    except QhullError:
        return None
    ring = Y[hull.vertices]  # counter-clockwise order in 2-D
    k = ring.shape[0]
    if k % 2:
        return None
    center = ring.mean(axis=0)
    scale = max(1.0, float(np.max(np.abs(ring - center))))
    if np.max(np.abs((ring - center) + (ring[np.r_[k // 2:k, 0:k // 2]] - center))) > \
            tol.equality * scale:
        return None
    edges = np.roll(ring, -1, axis=0) - ring
    G = 0.5 * edges[: k // 2] @ basis.T
    return origin + basis @ center, G


def series_vertices(powers: np.ndarray, VW: np.ndarray, tol: Tolerance,
                    frame: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Vertices of ``⊕_i M_i conv(VW)`` for the matrices ``powers[i]`` (s, n, n).

    ``VW`` must contain the origin's affine combination data as given (no centering is
    done here).  Zonotopic ``conv(VW)`` (see :func:`zonotope_generators`) in a planar
    frame: all generators ``M_i g_j`` at once and one walk (O(s m log(s m))); otherwise
    incremental sums pruned by a hull after each term (O(s k_F k_W) plus s hulls).
    ``frame = (origin, basis)`` gives the planar coordinates when the result lies in a
    2-D subspace through the origin of a larger space.
    """
    s, n = powers.shape[0], VW.shape[1]
    if s == 0:
        return np.zeros((1, n))
    zg = zonotope_generators(VW, tol)
    if zg is not None:
        c, G = zg
        centers = np.einsum("sij,j->i", powers, c)
        allG = np.einsum("sij,kj->ski", powers, G).reshape(-1, n)
        if n == 2:
            return zonotope_vertices_2d(allG, centers, tol)
        if frame is not None and frame[1].shape[1] == 2:
            o, B = frame
            Y = zonotope_vertices_2d(allG @ B, (centers - o) @ B, tol)
            return o + Y @ B.T
    V = VW @ powers[0].T
    for i in range(1, s):
        V = minkowski_vertices(V, VW @ powers[i].T, tol)
    return V
