"""Shared validation and linear-algebra helpers of the invariance package."""

from __future__ import annotations

from typing import Any, cast

import numpy as np

from .._set_protocol import check_convex_set
from ..errors import EmptySetError, InvalidInputError, UnboundedSetError, UnstableSystemError
from ..polytope import Polytope
from ..sets import ConvexSet
from ..tolerance import Tolerance
from ..validation import check_dims
from ..zonotope import Zonotope

__all__ = ["check_set", "spectral_radius", "require_schur",
           "matrix_powers", "krylov_basis", "check_positive"]


def check_set(op: str, name: str, S: Any, n: int | None = None, *, bounded: bool = True,
              nonempty: bool = True, zonotope: bool = False, protocol: bool = False,
              tolerance: Tolerance | None = None) -> Any:
    """Validate a set argument (type, dimension, non-empty, bounded).

    A Polytope always; a :class:`~robustsets.zonotope.Zonotope` too when ``zonotope``
    is set (arguments used through vertices or generators, support functions and
    membership); any :class:`~robustsets.sets.ConvexSet` when ``protocol`` is set
    (arguments used only through support functions: validated by
    :func:`robustsets._set_protocol.check_convex_set`, one batched support call in the
    2n directions ±e_i, emptiness by ``tolerance``).  Polytope and Zonotope take the
    same path in every case.
    """
    if protocol and not isinstance(S, (Polytope, Zonotope)):
        return check_convex_set(op, name, S, n, nonempty=nonempty, tolerance=tolerance)
    kinds: tuple[type, ...] = (Polytope, Zonotope) if zonotope else (Polytope,)
    if not isinstance(S, kinds):
        what = "a Polytope or a Zonotope" if zonotope else "a Polytope"
        why = (" (this operation needs its vertices or generators, not only its support "
               "function)" if zonotope and isinstance(S, ConvexSet) else "")
        raise InvalidInputError(f"{op}: {name} must be {what}; got {type(S).__name__}{why}")
    if n is not None:
        check_dims(op, ("A", n), (name, cast(Any, S).dim))
    if isinstance(S, Zonotope):
        return S
    S = cast(Polytope, S)
    if nonempty and S.is_empty:      # one LP on H-data (no vertex enumeration)
        raise EmptySetError(f"{op}: {name} is empty")
    if bounded and not S.is_bounded:  # 2n LPs on H-data
        raise UnboundedSetError(f"{op}: {name} must be bounded (a polytope)")
    return S


def check_positive(op: str, name: str, value: Any, *, integer: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{op}: {name} must be a number; got {value!r}") from None
    if not np.isfinite(v) or v <= 0 or (integer and v != int(v)):
        kind = "a positive integer" if integer else "positive and finite"
        raise InvalidInputError(f"{op}: {name} must be {kind}; got {value!r}")
    return v


def spectral_radius(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def require_schur(op: str, name: str, A: np.ndarray) -> float:
    """Return ρ(A) or raise UnstableSystemError when ρ(A) >= 1."""
    rho = spectral_radius(A)
    if rho >= 1.0:
        raise UnstableSystemError(
            f"{op}: {name} must be Schur stable (spectral radius < 1); got ρ = {rho:.6g}")
    return rho


def matrix_powers(A: np.ndarray, count: int, start: np.ndarray | None = None) -> np.ndarray:
    """``(count, n, n)`` array of ``start·A^0, start·A^1, ...`` (start = I by default)."""
    n = A.shape[0]
    out = np.empty((count, n, n))
    P = np.eye(n) if start is None else start.copy()
    for k in range(count):
        out[k] = P
        P = A @ P
    return out


def krylov_basis(A: np.ndarray, S: np.ndarray, tol: Tolerance) -> tuple[np.ndarray, int]:
    """Orthonormal basis Q (n, r) of ``span{A^i S : i >= 0}`` and the block count m.

    m is the least number of terms ``S, AS, ..., A^{m-1}S`` that span the whole Krylov
    space (m <= n; 0 when S = {0}).  Rank by ``tol.rank`` relative to the largest singular
    value of the coordinate-equilibrated Krylov matrix.  O(n^3).
    """
    n = A.shape[0]
    if S.shape[1] == 0:
        return np.zeros((n, 0)), 0
    blocks = [S]
    rank_prev = -1
    Q = np.zeros((n, 0))
    m = 0
    for k in range(n + 1):
        M = np.hstack(blocks)
        # equilibrate the coordinates first, so that a system in badly scaled units
        # (x1 in 1e-3, x2 in 1e3) keeps both directions
        d = np.linalg.norm(M, axis=1)
        d = np.where(d > 0, d, 1.0)
        U, s, _ = np.linalg.svd(M / d[:, None], full_matrices=False)
        r = int(np.sum(s > tol.rank * 1e3 * max(1.0, float(s[0]) if s.size else 0.0)))
        if r == rank_prev:
            break
        Qr, _ = np.linalg.qr(d[:, None] * U[:, :r]) if r else (np.zeros((n, 0)), None)
        rank_prev, Q, m = r, Qr, k + 1
        blocks.append(A @ blocks[-1])
    return Q, m
