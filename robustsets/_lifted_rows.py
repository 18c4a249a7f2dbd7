"""Row algebra of a projection kept implicit (arrays in, arrays out).

The kernels behind :class:`~robustsets.projected.ProjectedPolytope`, which stores a
polyhedron ``L = {(x, z) : F x + G z <= g, F_e x + G_e z = g_e}`` and the coordinates
kept: the check of those coordinates, the fixed dual model of the membership LP, and the
stacked rows of the intersection of two projections (or of a projection and a
polyhedron in x).

Siblings: :mod:`robustsets.projected` (the set type, whose methods state the
mathematics and costs and call these kernels).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._canonical_form import normalize_rows
from .errors import DimensionMismatchError, InvalidInputError
from .lp import LinearProgram
from .tolerance import Tolerance

__all__ = ["kept_coordinates", "membership_dual", "intersection_rows"]

#: L's stored rows split into the x and z columns: ``(F, G, g, Fe, Ge, ge)``
Blocks = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def kept_coordinates(keep: Any, N: int) -> np.ndarray:
    """``keep`` as distinct indices into 0..N-1, or a typed error naming the argument."""
    try:
        k = np.asarray(list(keep))
    except TypeError:
        raise InvalidInputError("ProjectedPolytope: keep must be a sequence of coordinate "
                                f"indices; got {type(keep).__name__}") from None
    if k.size == 0:
        raise InvalidInputError("ProjectedPolytope: keep must not be empty")
    if k.dtype.kind not in "iu" and not (
            k.dtype.kind == "f" and np.all(np.isfinite(k)) and np.all(k == np.round(k))):
        raise InvalidInputError(
            f"ProjectedPolytope: keep must hold integer coordinate indices; got {k.tolist()}")
    k = k.astype(int).reshape(-1)
    if k.min() < 0 or k.max() >= N:
        raise DimensionMismatchError(
            f"ProjectedPolytope: keep must lie in 0..{N - 1} for a lifted set of "
            f"dimension {N}; got {k.tolist()}")
    if np.unique(k).size != k.size:
        raise InvalidInputError(f"ProjectedPolytope: keep contains repeated indices: "
                                f"{k.tolist()}")
    return k


def membership_dual(blocks: Blocks, tol: Tolerance
                    ) -> tuple[LinearProgram, np.ndarray, np.ndarray]:
    """``(lp, Fx, r)``: the dual model of the membership LP, its x-rows and right-hand side.

    ``v(x) = min{s : F_i x + G_i z − g_i <= s c_i}`` over (z, s), with unit rows
    (equalities as two rows) and ``c_i = max(1, |g_i|)``, equals by LP duality
    ``max{λ·(F x − g) : Gᵀλ = 0, c·λ = 1, λ >= 0}``, whose constraints do not depend
    on x; ``lp`` holds them, the objective of a point x is ``Fx x − r``.
    """
    F, G, g, Fe, Ge, ge = blocks
    M = np.vstack([np.hstack([F, G]), np.hstack([Fe, Ge]), -np.hstack([Fe, Ge])])
    r = np.r_[g, ge, -ge]
    M, r, _ = normalize_rows(M, r, tol)
    n = F.shape[1]
    Fx, Gz = M[:, :n], M[:, n:]
    c = np.maximum(1.0, np.abs(r))
    m = M.shape[0]
    Aeq = np.vstack([Gz.T, c[None, :]])
    beq = np.r_[np.zeros(Gz.shape[1]), 1.0]
    lp = LinearProgram(np.zeros((0, m)), np.zeros(0), Aeq, beq,
                       lower=np.zeros(m), upper=np.full(m, np.inf), tolerance=tol, n=m)
    return lp, Fx, r


def intersection_rows(blocks: Blocks, other: Blocks
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, b, E, e)`` of ``{(x, z, z2) : (x, z) ∈ L, (x, z2) ∈ L2}`` (x first).

    ``other`` holds L2's blocks; a polyhedron in x alone has ``G2``, ``Ge2`` with no
    columns.  Row concatenation with zero blocks, O(rows · N).
    """
    F, G, g, Fe, Ge, ge = blocks
    A2, G2, b2, E2, Ge2, e2 = other
    q, q2 = G.shape[1], G2.shape[1]
    A = np.vstack([np.hstack([F, G, np.zeros((F.shape[0], q2))]),
                   np.hstack([A2, np.zeros((A2.shape[0], q)), G2])])
    E = np.vstack([np.hstack([Fe, Ge, np.zeros((Fe.shape[0], q2))]),
                   np.hstack([E2, np.zeros((E2.shape[0], q)), Ge2])])
    return A, np.r_[g, b2], E, np.r_[ge, e2]
