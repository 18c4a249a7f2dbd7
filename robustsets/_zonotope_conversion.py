"""Order reduction and the exact conversions of a zonotope (arrays in, arrays out).

The algorithms behind :meth:`Zonotope.reduce <robustsets.zonotope.Zonotope.reduce>`
(Girard's and the PCA box of the removed generators), :meth:`Zonotope.to_polytope
<robustsets.zonotope.Zonotope.to_polytope>` (the facets of a zonotope from its
generators), :attr:`Zonotope.vertices <robustsets.zonotope.Zonotope.vertices>` in
affine dimension up to 2 (the angular walk) and :meth:`Zonotope.from_polytope
<robustsets.zonotope.Zonotope.from_polytope>` (centre and generators of a parallelotope).
The methods check the arguments, state the mathematics and costs, and build the result
objects; these functions take the centre ``c`` (n,), the generators ``G`` (n, p) (or
the Polytope) and the tolerance.

Siblings: :mod:`robustsets.zonotope` (the value type),
:mod:`robustsets._zonotope_algebra` (its operators) and
:mod:`robustsets._zonotope_geometry` (range bases, merging of parallel generators, facet
normals, parallelotopes).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ._zonotope_geometry import (
    complement,
    facet_normals,
    merge_parallel,
    parallelotope,
    range_basis,
)
from .errors import EmptySetError, InvalidInputError
from .tolerance import Tolerance

if TYPE_CHECKING:
    from .polytope import Polytope

__all__ = ["reduced_generators", "zonotope_hrep", "low_dim_vertices",
           "parallelotope_generators"]


def reduced_generators(G: np.ndarray, order: float, method: str, tol: Tolerance
                       ) -> np.ndarray:
    """Generators of the order reduction of ``c ⊕ G [−1, 1]^p`` (see ``Zonotope.reduce``).

    ``order >= 1`` and ``method`` in ``REDUCTION_METHODS`` are checked by the caller.
    Returns the merged generators when there are at most ``floor(order · n)`` of them.
    """
    n = G.shape[0]
    G = merge_parallel(G, tol)
    target = int(math.floor(order * n))
    if G.shape[1] <= target:
        return G
    keep_count = target - n
    score = np.abs(G).sum(axis=0) - np.abs(G).max(axis=0)
    order_idx = np.argsort(-score, kind="stable")
    keep = G[:, order_idx[:keep_count]]
    rest = G[:, order_idx[keep_count:]]
    if method == "girard":
        box = np.diag(np.abs(rest).sum(axis=1))
    else:
        U, _, _ = np.linalg.svd(rest, full_matrices=True)
        box = U * np.abs(U.T @ rest).sum(axis=1)
    box = box[:, np.linalg.norm(box, axis=0) > tol.zero]
    return np.hstack([keep, box])


def zonotope_hrep(c: np.ndarray, G: np.ndarray, tol: Tolerance, max_candidates: int,
                  force: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                        np.ndarray | None]:
    """H-data ``(A, b, Aeq, beq)`` of the zonotope (see ``Zonotope.to_polytope``).

    ``Aeq, beq`` are None when the zonotope is full-dimensional.  Raises
    InvalidInputError when there are more than ``max_candidates`` facet candidates and
    ``force`` is False.
    """
    n = c.size
    G = merge_parallel(G, tol)
    Q = range_basis(G, tol)
    r = Q.shape[1]
    Eq = complement(Q)
    if r == 0:
        return np.zeros((0, n)), np.zeros(0), np.eye(n), c
    Gr = Q.T @ G                                    # (r, p)
    p = Gr.shape[1]
    if r == 1:
        N = np.array([[1.0]])
    else:
        count = math.comb(p, r - 1)
        if count > max_candidates and not force:
            raise InvalidInputError(
                f"to_polytope: a zonotope with {p} generators in dimension {r} has "
                f"{count} facet candidates (limit {max_candidates}); reduce it "
                "first (Z.reduce(order)) or pass force=True")
        N = facet_normals(Gr, tol)
    A = np.vstack([N, -N]) @ Q.T                   # (2q, n), unit rows
    b = A @ c + np.abs(A @ G).sum(axis=1)
    if Eq.shape[1]:
        return A, b, Eq.T, Eq.T @ c
    return A, b, None, None


def low_dim_vertices(c: np.ndarray, G: np.ndarray, tol: Tolerance) -> np.ndarray | None:
    """Vertices (k, n) of a zonotope of affine dimension <= 2, None above.

    Dimension 0 and 1 in closed form; dimension 2 by the angular walk over the generators
    sorted by angle in their plane (O(p log p)).
    """
    G = merge_parallel(G, tol)
    Q = range_basis(G, tol)
    r = Q.shape[1]
    if r == 0:
        return c[None, :].copy()
    if r == 1:
        s = np.abs(Q[:, 0] @ G).sum()
        return np.vstack([c - s * Q[:, 0], c + s * Q[:, 0]])
    if r == 2:
        Gr = Q.T @ G
        Gr = np.where((Gr[1] < 0) | ((Gr[1] == 0) & (Gr[0] < 0)), -Gr, Gr)
        ang = np.arctan2(Gr[1], Gr[0])
        Gs = Gr[:, np.argsort(ang)]
        start = -Gs.sum(axis=1)
        steps = np.cumsum(np.hstack([2 * Gs, -2 * Gs]), axis=1)
        pts = start[:, None] + np.hstack([np.zeros((2, 1)), steps[:, :-1]])
        return c + (Q @ pts).T
    return None


def parallelotope_generators(P: Polytope, t: Tolerance) -> tuple[np.ndarray, np.ndarray]:
    """Centre (n,) and generators (n, p) of a parallelotope P (see ``Zonotope.from_polytope``).

    The stored inequalities are tried first, the minimal H-form only when they are not
    a parallelotope.  ``P`` being a Polytope is checked by the caller.  Raises
    EmptySetError for an empty P and InvalidInputError when P is not a full-dimensional
    box or parallelotope.
    """
    for minimal in (False, True):
        if not minimal and not P.has_hrep:
            continue
        if minimal and P.is_empty:     # the stored rows of a parallelotope need no test
            raise EmptySetError("from_polytope: P is empty")
        A, b, Aeq, _ = P.hrep(minimal=minimal)    # the minimal form only if needed
        if Aeq.shape[0]:
            continue
        got = parallelotope(A, b, t)
        if got is not None:
            N, lo, up = got
            Ninv = np.linalg.inv(N)
            half = 0.5 * (up - lo)
            keep = half > t.zero
            return Ninv @ (0.5 * (lo + up)), (Ninv * half)[:, keep]
    raise InvalidInputError(
        "from_polytope: P is not a full-dimensional box or parallelotope "
        "(2n facets in opposite pairs); only those are zonotopes in general")
