"""Geometry kernels of :class:`~robustsets.zonotope.Zonotope` (arrays in, arrays out).

Range bases, merging of parallel generators, the equality test of two zonotopes (centres
and generator multisets), membership by the ℓ1-distance LP, facet normals of a
full-dimensional zonotope, and recognition of parallelotopes among H-descriptions.
Everything is exact up to floating point; thresholds come from the
:class:`~robustsets.tolerance.Tolerance`.

Siblings: :mod:`robustsets.zonotope` (the value type, whose methods call these kernels),
:mod:`robustsets._zonotope_algebra` (its operators) and
:mod:`robustsets._zonotope_conversion` (order reduction, H-form, vertices, parallelotope
generators).
"""

from __future__ import annotations

import itertools

import numpy as np

from .lp import LinearProgram
from .tolerance import Tolerance

__all__ = ["range_basis", "complement", "merge_parallel", "same_generators",
           "same_zonotope", "contained_points", "facet_normals", "parallelotope"]


def range_basis(G: np.ndarray, tol: Tolerance) -> np.ndarray:
    """Orthonormal basis (n, r) of range(G); rank by ``tol.rank`` relative to σ_max."""
    n = G.shape[0]
    if G.shape[1] == 0:
        return np.zeros((n, 0))
    U, s, _ = np.linalg.svd(G, full_matrices=False)
    if s.size == 0 or s[0] <= tol.zero:
        return np.zeros((n, 0))
    r = int(np.sum(s > tol.rank * s[0]))
    return U[:, :r]


def complement(Q: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the orthogonal complement of range(Q) (Q orthonormal)."""
    n, r = Q.shape
    if r == n:
        return np.zeros((n, 0))
    if r == 0:
        return np.eye(n)
    U, _, _ = np.linalg.svd(Q, full_matrices=True)
    return U[:, r:]


def merge_parallel(G: np.ndarray, tol: Tolerance) -> np.ndarray:
    """Drop zero generators and add up parallel ones (``g + sign(g·h) h``): same set."""
    if G.shape[1] == 0:
        return G
    norms = np.linalg.norm(G, axis=0)
    scale = max(float(norms.max()), 1.0)
    G = G[:, norms > tol.zero * scale]
    if G.shape[1] <= 1:
        return G
    U = G / np.linalg.norm(G, axis=0)
    C = U.T @ U
    par = np.abs(C) >= 1.0 - tol.redundancy
    out = []
    used = np.zeros(G.shape[1], dtype=bool)
    for j in range(G.shape[1]):
        if used[j]:
            continue
        grp = np.flatnonzero(par[j] & ~used)
        used[grp] = True
        out.append((G[:, grp] * np.sign(C[j, grp])).sum(axis=1))
    return np.column_stack(out)


def same_generators(G1: np.ndarray, G2: np.ndarray, tol: Tolerance, atol: float) -> bool:
    """Whether ``G1`` and ``G2`` generate the same zonotope about a common centre.

    Parallel generators are merged and zeros dropped (:func:`merge_parallel`); then each
    generator of ``G1`` is matched to an unused ``±`` generator of ``G2`` within ``atol``
    (max-norm).  A zonotope determines this multiset, so the test is exact; O(p² n).
    """
    G1 = merge_parallel(G1, tol)
    G2 = merge_parallel(G2, tol)
    if G1.shape[1] != G2.shape[1]:
        return False
    # match each generator of G1 to an unused ±generator of G2
    free = np.ones(G2.shape[1], dtype=bool)
    for g in G1.T:
        dist = np.minimum(np.max(np.abs(G2 - g[:, None]), axis=0),
                          np.max(np.abs(G2 + g[:, None]), axis=0))
        dist[~free] = np.inf
        j = int(np.argmin(dist))
        if not dist[j] <= atol:
            return False
        free[j] = False
    return True


def same_zonotope(c1: np.ndarray, G1: np.ndarray, c2: np.ndarray, G2: np.ndarray,
                  tol: Tolerance) -> bool:
    """Whether ``c1 ⊕ G1 [−1, 1]^p`` and ``c2 ⊕ G2 [−1, 1]^q`` are equal (see ``Zonotope.equals``).

    The margin is ``tol.equality · max(1, ‖c1‖_∞, max |G1_ij|)`` (scaled to the first
    zonotope); the centres must agree within it, then the generators by
    :func:`same_generators`.  O(p² n), no LP.
    """
    scale = max(1.0, float(np.max(np.abs(c1), initial=0.0)),
                float(np.max(np.abs(G1), initial=0.0)))
    atol = tol.equality * scale
    if not np.allclose(c1, c2, rtol=0.0, atol=atol):
        return False
    return same_generators(G1, G2, tol, atol)


def contained_points(c: np.ndarray, G: np.ndarray, X: np.ndarray, t: Tolerance
                     ) -> np.ndarray:
    """Membership of each row of ``X`` (k, n) in ``c ⊕ G [−1, 1]^p`` (see ``Zonotope.contains``).

    Points outside the bounding box (with the margin) are rejected without an LP; the
    others by one warm solve each of the ℓ1-distance LP of :func:`_distance_lp`.
    """
    r = np.abs(G).sum(axis=1)
    lo, up = c - r, c + r
    Y = X - c
    scale = np.maximum(1.0, np.max(np.abs(Y), axis=1))
    margin = t.feasibility * scale
    inbox = np.all((X >= lo - margin[:, None]) & (X <= up + margin[:, None]), axis=1)
    ok = np.zeros(X.shape[0], dtype=bool)
    idx = np.flatnonzero(inbox)
    if idx.size:
        p = G.shape[1]
        if p == 0:
            ok[idx] = np.max(np.abs(Y[idx]), axis=1) <= margin[idx]
        else:
            lp = _distance_lp(G, t)
            for i in idx:
                res = lp.maximize(np.r_[Y[i], -np.ones(p)])
                ok[i] = res.value <= margin[i]
    return ok


def _distance_lp(G: np.ndarray, t: Tolerance) -> LinearProgram:
    """``max {d·y − 1ᵀ s : −s <= Gᵀ d <= s, ‖d‖_∞ <= 1}`` over (d, s); y enters the objective."""
    n, p = G.shape
    GT = G.T
    I = np.eye(p)
    Aub = np.vstack([np.hstack([GT, -I]), np.hstack([-GT, -I])])
    lower = np.r_[np.full(n, -1.0), np.zeros(p)]
    upper = np.r_[np.full(n, 1.0), np.full(p, np.inf)]
    return LinearProgram(Aub, np.zeros(2 * p), lower=lower, upper=upper, tolerance=t, n=n + p)


def facet_normals(Gr: np.ndarray, tol: Tolerance) -> np.ndarray:
    """Distinct unit normals (q, r) of the facets of a full-dimensional zonotope in R^r."""
    r, p = Gr.shape
    combos = np.array(list(itertools.combinations(range(p), r - 1)), dtype=int)
    out = []
    for chunk in np.array_split(combos, max(1, combos.shape[0] // 4096 + 1)):
        if chunk.size == 0:
            continue
        B = np.transpose(Gr[:, chunk], (1, 2, 0))        # (k, r-1, r)
        _, s, Vt = np.linalg.svd(B, full_matrices=True)
        ok = s[:, -1] > tol.rank * 1e3 * np.maximum(s[:, 0], tol.zero)
        out.append(Vt[ok, -1, :])
    N = np.vstack(out) if out else np.zeros((0, r))
    lead = N[np.arange(N.shape[0]), np.argmax(np.abs(N), axis=1)]
    N = N * np.sign(lead)[:, None]
    _, idx = np.unique(np.round(N, 9), axis=0, return_index=True)
    return N[np.sort(idx)]


def parallelotope(A: np.ndarray, b: np.ndarray, tol: Tolerance
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(N, l, u)`` with ``{A x <= b} = {l <= N x <= u}``, or None if not of that form."""
    n = A.shape[1]
    norms = np.linalg.norm(A, axis=1)
    if np.any(norms <= tol.zero):
        return None
    U = A / norms[:, None]
    c = b / norms
    # merge duplicate directions (keep the tightest bound)
    C = U @ U.T
    same = C >= 1.0 - tol.redundancy
    opp = C <= -1.0 + tol.redundancy
    rows: list[int] = []
    seen = np.zeros(U.shape[0], dtype=bool)
    for i in range(U.shape[0]):
        if seen[i]:
            continue
        grp = np.flatnonzero(same[i])
        seen[grp] = True
        rows.append(int(grp[np.argmin(c[grp])]))
    rows_a = np.array(rows)
    if rows_a.size != 2 * n:
        return None
    N, lo, up = [], [], []
    paired: set[int] = set()
    for i in rows_a:
        if int(i) in paired:
            continue
        partners = [int(j) for j in rows_a if opp[i, j] and int(j) not in paired]
        if len(partners) != 1:
            return None
        j = partners[0]
        paired.update((int(i), j))
        N.append(U[i])
        up.append(c[i])
        lo.append(-c[j])
    if len(N) != n:
        return None
    Nm = np.array(N)
    if np.linalg.matrix_rank(Nm, tol=tol.rank * 1e3) < n:
        return None
    lo_a, up_a = np.array(lo), np.array(up)
    if np.any(lo_a > up_a + tol.feasibility * np.maximum(1.0, np.abs(up_a))):
        return None
    return Nm, np.minimum(lo_a, up_a), up_a
