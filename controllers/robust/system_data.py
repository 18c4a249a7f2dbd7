"""System data and set helpers shared by the robust controllers' offline constraint code.

Validation of the system matrices (shapes, Schur stability of the closed loop), matrix
powers, the inequality rows of a constraint polytope, the accepted disturbance-set types
and their linear images, and the LP-only support and emptiness of a set given by rows.
:mod:`controllers.robust.constraints` builds the chapter-4 constraint data on these.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robustsets import Polytope, Zonotope
from robustsets.conversion import normalize_rows
from robustsets.errors import (
    DimensionMismatchError,
    EmptySetError,
    InvalidInputError,
    UnboundedSetError,
    UnstableSystemError,
)
from robustsets.tolerance import Tolerance
from robustsets.validation import as_matrix, as_square

#: the set types a controller accepts as disturbance set, tube or terminal ingredient
SetLike = Polytope | Zonotope

__all__ = ["SetLike", "system_matrices", "require_schur", "matrix_powers", "halfspaces",
           "disturbance_set", "linear_image", "hrep_support", "hrep_is_empty"]


def system_matrices(A: Any, B: Any, K: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate ``A`` (n, n), ``B`` (n, m) and ``K`` (m, n) of x+ = A x + B u, u = K x.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    B : (n, m) array_like
        Input matrix, m >= 1.
    K : (m, n) array_like
        Feedback gain in the u = K x convention.

    Returns
    -------
    tuple of numpy.ndarray
        ``(A, B, K)`` as float arrays.

    Raises
    ------
    InvalidInputError, DimensionMismatchError
        Wrong shapes, non-finite entries, or B without columns.
    """
    A = as_square("A", A)
    n = A.shape[0]
    B = as_matrix("B", B, rows=n)
    m = B.shape[1]
    if m == 0:
        raise InvalidInputError("B must have at least one column (one input)")
    K = as_matrix("K", K, rows=m, cols=n)
    return A, B, K


def require_schur(name: str, M: np.ndarray, tolerance: Tolerance) -> float:
    """Return the spectral radius of ``M``; raise UnstableSystemError unless it is < 1.

    Parameters
    ----------
    name : str
        Name of the matrix for the message (e.g. ``"A_K = A + B K"``).
    M : (n, n) array
        The matrix.
    tolerance : Tolerance
        ρ(M) must be below ``1 − tolerance.zero``.

    Returns
    -------
    float
        ρ(M).

    Raises
    ------
    UnstableSystemError
        ρ(M) >= 1 (the message points at the sign convention of K).

    Notes
    -----
    One eigenvalue computation, O(n³).
    """
    rho = float(np.max(np.abs(np.linalg.eigvals(M)))) if M.size else 0.0
    if not rho < 1.0 - tolerance.zero:
        raise UnstableSystemError(
            f"{name} must be Schur stable (spectral radius < 1); its spectral radius is "
            f"{rho:.6g}. Check the sign convention of K (u = K x, so A_K = A + B K)")
    return rho


def matrix_powers(M: np.ndarray, count: int) -> np.ndarray:
    """``[M^0, M^1, ..., M^(count-1)]`` as a (count, n, n) array.

    Parameters
    ----------
    M : (n, n) array
        The matrix.
    count : int
        Number of powers.

    Returns
    -------
    numpy.ndarray
        (count, n, n) powers, starting with the identity.

    Notes
    -----
    O(count n³).
    """
    n = M.shape[0]
    out = np.empty((count, n, n))
    P = np.eye(n)
    for i in range(count):
        out[i] = P
        P = M @ P
    return out


def halfspaces(P: Polytope, tolerance: Tolerance) -> tuple[np.ndarray, np.ndarray]:
    """A valid description ``{x : H x <= h}`` of P with unit rows (equalities split in two).

    Parameters
    ----------
    P : Polytope
        The set.
    tolerance : Tolerance
        Policy for normalising the rows (zero rows, trivial infeasibility).

    Returns
    -------
    tuple of numpy.ndarray
        ``(H, h)`` with unit-norm rows.

    Raises
    ------
    EmptySetError
        A zero row demands ``0 <= b`` with ``b < 0``.

    Notes
    -----
    Uses the stored H-data when there is some (O(r n), no conversion), else the minimal
    form (a vertex-to-facet conversion).
    """
    A, b, Aeq, beq = P.hrep(minimal=not P.has_hrep)
    if Aeq.shape[0]:
        A = np.vstack([A, Aeq, -Aeq])
        b = np.r_[b, beq, -beq]
    H, h, infeasible = normalize_rows(A, b, tolerance)
    if infeasible:
        raise EmptySetError("the set is empty (a zero row demands 0 <= b with b < 0)")
    return H, h


def disturbance_set(name: str, W: Any, n: int) -> SetLike:
    """Validate a disturbance set: a bounded, non-empty Polytope or a Zonotope in R^n.

    Parameters
    ----------
    name : str
        Argument name for the messages.
    W : Polytope or Zonotope
        The set.
    n : int
        Required dimension.

    Returns
    -------
    Polytope or Zonotope
        W itself.

    Raises
    ------
    InvalidInputError
        W is of another type.
    DimensionMismatchError
        W is not in R^n.
    EmptySetError, UnboundedSetError
        A Polytope W is empty or unbounded.

    Notes
    -----
    A Zonotope is non-empty and bounded by construction (O(1)); a Polytope needs the
    emptiness and boundedness queries of :class:`~robustsets.Polytope` (LPs on its
    inequalities, or O(k n) on stored vertices).
    """
    if not isinstance(W, (Polytope, Zonotope)):
        raise InvalidInputError(f"{name} must be a Polytope or a Zonotope in R^{n}; got "
                                f"{type(W).__name__}")
    if W.dim != n:
        raise DimensionMismatchError(f"{name} must have dimension n = {n}; got {W.dim}")
    if isinstance(W, Polytope):
        if W.is_empty:
            raise EmptySetError(f"{name} is empty: the disturbance set must contain at "
                                "least one point")
        if not W.is_bounded:
            raise UnboundedSetError(f"{name} must be bounded (a polytope)")
    return W


def linear_image(W: SetLike, M: np.ndarray) -> SetLike:
    """The image ``M W = {M w : w ∈ W}`` in the cheapest exact form.

    Parameters
    ----------
    W : Polytope or Zonotope
        The set.
    M : (k, n) array
        The map.

    Returns
    -------
    Polytope or Zonotope
        A Zonotope for a Zonotope W (centre and generators mapped, O(k n p)); for a
        Polytope, the image from stored vertices when W has them (O(v k n)), else
        :func:`robustsets.operations.linear_map`.
    """
    if isinstance(W, Zonotope):
        return M @ W
    if W.has_vrep:
        return Polytope.from_vrep(W.vertices @ M.T, tolerance=W.tolerance)
    return M @ W


def hrep_support(H: np.ndarray, h: np.ndarray, D: np.ndarray, tolerance: Tolerance
                 ) -> np.ndarray:
    """Support function of ``{x : H x <= h}`` in the directions of the rows of D.

    Parameters
    ----------
    H : (r, n) array
        Inequality rows.
    h : (r,) array
        Bounds.
    D : (k, n) array
        Directions.
    tolerance : Tolerance
        Tolerance policy of the LP.

    Returns
    -------
    numpy.ndarray
        (k,) values ``max{d·x : H x <= h}`` (``inf`` where unbounded, ``-inf`` for every
        direction when the set is empty).

    Notes
    -----
    The set layer's LP-only support function (:meth:`robustsets.Polytope.support` of the
    H-polytope, no vertex enumeration): one warm-started LP per direction on one model of
    the rows, plus one emptiness LP.
    """
    D = np.atleast_2d(np.asarray(D, dtype=float))
    if D.shape[0] == 0:
        return np.empty(0)
    return np.asarray(Polytope.from_hrep(H, h, tolerance=tolerance).support(D), dtype=float)


def hrep_is_empty(H: np.ndarray, h: np.ndarray, tolerance: Tolerance) -> bool:
    """Whether ``{x : H x <= h}`` is empty: one feasibility LP.

    Parameters
    ----------
    H : (r, n) array
        Inequality rows.
    h : (r,) array
        Bounds.
    tolerance : Tolerance
        Tolerance policy of the LP.

    Returns
    -------
    bool
        True when the set is empty (:attr:`robustsets.Polytope.is_empty`, one LP).
    """
    return Polytope.from_hrep(H, h, tolerance=tolerance).is_empty
