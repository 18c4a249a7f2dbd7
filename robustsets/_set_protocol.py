"""Validation of a set given only through the :class:`~robustsets.sets.ConvexSet` protocol,
and the linear image of such a set by its support function.

Code that needs only support functions (tightenings, Pontryagin differences on rows, the
max-RPI recursion, template RPI sets) accepts any object with the protocol's members; a
user's ellipsoid or norm ball works as well as a Polytope.  These helpers never build a
representation: they call ``support`` (and ``contains``) of the given object only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import DimensionMismatchError, EmptySetError, InvalidInputError, UnboundedSetError
from .sets import ConvexSet
from .tolerance import Tolerance, resolve

__all__ = ["check_convex_set", "LinearImage"]

_MEMBERS = "dim, support, contains, bounding_box, plot, to_dict"


def _prefix(op: str | None) -> str:
    return f"{op}: " if op else ""


def check_convex_set(op: str | None, name: str, S: Any, n: int | None = None, *,
                     nonempty: bool = True, tolerance: Tolerance | None = None) -> ConvexSet:
    r"""Validate a bounded set known by its support function (the ConvexSet protocol).

    Parameters
    ----------
    op : str or None
        Operation name for the messages (None: messages start with ``name``).
    name : str
        Argument name for the messages.
    S : ConvexSet
        Any object with the members of :class:`~robustsets.sets.ConvexSet`.
    n : int, optional
        Required dimension.
    nonempty : bool
        Raise EmptySetError for an empty S.
    tolerance : Tolerance, optional
        Policy of the comparison ``h_S(-e_i) + h_S(e_i) >= 0`` (``feasibility``, relative).

    Returns
    -------
    ConvexSet
        S itself.

    Raises
    ------
    InvalidInputError
        S lacks a protocol member, its ``dim`` is not a positive integer, or ``support`` of
        a (2n, n) batch does not return 2n real values (NaN included).
    DimensionMismatchError
        ``S.dim != n``.
    UnboundedSetError
        ``h_S(±e_i) = +inf`` for some i: S is not bounded.
    EmptySetError
        ``nonempty`` and S is empty: some ``h_S(±e_i) = −inf`` (the convention
        ``sup ∅ = −∞``), or ``h_S(e_i) < −h_S(−e_i)`` beyond the tolerance (the two
        support values bound an empty slab), or ``S.is_empty`` is true when S has it.

    Notes
    -----
    S is bounded iff ``h_S(d) < ∞`` for all d, iff ``h_S(±e_i) < ∞`` for i = 1..n (its
    bounding box ``∏ [−h_S(−e_i), h_S(e_i)]`` is then finite).  Cost: one batched
    ``support`` call with the 2n directions ±e_i, plus ``S.is_empty`` when present.
    """
    t = resolve(tolerance)
    where = _prefix(op)
    if not isinstance(S, ConvexSet):
        raise InvalidInputError(
            f"{where}{name} must be a convex set known by its support function (a Polytope, "
            f"Zonotope, ProjectedPolytope or any type with the rs.ConvexSet members "
            f"{_MEMBERS}); got {type(S).__name__}")
    dim = S.dim
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise InvalidInputError(f"{where}{name}.dim must be a positive integer; got {dim!r}")
    dim = int(dim)
    if n is not None and dim != n:
        raise DimensionMismatchError(f"{where}{name} must have dimension n = {n}; got {dim}")
    E = np.vstack([np.eye(dim), -np.eye(dim)])
    try:
        h = np.asarray(S.support(E), dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{where}{name}.support of a (2n, n) batch of directions must "
                                f"return 2n real values ({exc})") from None
    if h.shape != (2 * dim,):
        raise InvalidInputError(f"{where}{name}.support of a ({2 * dim}, {dim}) batch must "
                                f"return shape ({2 * dim},); got {h.shape}")
    if np.any(np.isnan(h)):
        raise InvalidInputError(f"{where}{name}.support returned NaN in a coordinate direction")
    empty = bool(np.any(h == -np.inf))
    if not empty and np.any(h == np.inf):
        raise UnboundedSetError(f"{where}{name} must be bounded: its support function is "
                                "+inf in a coordinate direction")
    if nonempty:
        if not empty:
            up, lo = h[:dim], -h[dim:]
            empty = bool(np.any(lo - up > t.feasibility * np.maximum(1.0, np.abs(up))))
        if not empty and hasattr(S, "is_empty"):
            flag = S.is_empty
            empty = bool(flag() if callable(flag) else flag)
        if empty:
            raise EmptySetError(f"{where}{name} is empty: the set must contain at least "
                                "one point")
    return S


class LinearImage:
    r"""The image ``M S = {M s : s ∈ S}`` of a ConvexSet, known by its support function.

    Parameters
    ----------
    S : ConvexSet
        The set in R^n.
    M : (k, n) array_like
        The linear map.
    tolerance : Tolerance, optional
        Policy of the range test in :meth:`contains` (``equality``, relative).

    Notes
    -----
    ``h_{M S}(d) = sup_{s ∈ S} d·M s = h_S(Mᵀ d)``: one support call of S per batch, plus
    one (q, k)·(k, n) product.  A ConvexSet itself (so the tightening sums, max_rpi and
    the terminal-set checks take it), used by the controllers for ``A_K^N W`` when W is
    neither a Polytope nor a Zonotope.  Membership needs M of full column rank
    (``x ∈ M S ⟺ x ∈ range(M)`` and ``M⁺ x ∈ S``); plot and JSON I/O need an explicit
    representation and are refused.
    """

    def __init__(self, S: ConvexSet, M: Any, tolerance: Tolerance | None = None):
        M = np.asarray(M, dtype=float)
        if M.ndim != 2 or M.shape[1] != S.dim:
            raise DimensionMismatchError(
                f"LinearImage: M must be a (k, {S.dim}) matrix; got shape {M.shape}")
        self.S = S
        self.M = M
        self.tolerance = resolve(tolerance)

    @property
    def dim(self) -> int:
        """Ambient dimension k (rows of M)."""
        return int(self.M.shape[0])

    def support(self, d: Any) -> float | np.ndarray:
        r"""``h_{M S}(d) = h_S(Mᵀ d)`` for one direction (k,) or a batch (q, k).

        Parameters
        ----------
        d : array_like
            Direction(s) in R^k.

        Returns
        -------
        float or ndarray
            Support value(s); cost one support call of S on the mapped directions.
        """
        D = np.asarray(d, dtype=float)
        if D.ndim == 1:
            return float(np.asarray(self.S.support(self.M.T @ D), dtype=float))
        return np.asarray(self.S.support(D @ self.M), dtype=float).reshape(D.shape[0])

    def contains(self, x: Any) -> bool | np.ndarray:
        r"""Membership ``x ∈ M S``, exact when M has full column rank.

        Parameters
        ----------
        x : array_like
            One point (k,) or a batch (q, k).

        Returns
        -------
        bool or ndarray of bool
            ``x ∈ range(M)`` (residual within ``tolerance.equality``) and ``M⁺ x ∈ S``.
            Cost: one least-squares solve and one ``contains`` call of S.

        Raises
        ------
        InvalidInputError
            M has rank below n: membership in the image is an existence problem over the
            preimage that the support function alone does not answer.
        """
        if np.linalg.matrix_rank(self.M) < self.M.shape[1]:
            raise InvalidInputError(
                "LinearImage.contains: M does not have full column rank; membership in "
                "M S needs a representation of S (vertices, inequalities or generators)")
        X = np.atleast_2d(np.asarray(x, dtype=float))
        Y = np.linalg.lstsq(self.M, X.T, rcond=None)[0].T
        res = np.linalg.norm(Y @ self.M.T - X, axis=1)
        ok = res <= self.tolerance.equality * np.maximum(1.0, np.linalg.norm(X, axis=1))
        inside = np.atleast_1d(np.asarray(self.S.contains(Y if X.shape[0] > 1 else Y[0])))
        out = ok & inside.astype(bool)
        return bool(out[0]) if np.ndim(x) == 1 else out

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Tightest box ``[−h(−e_i), h(e_i)]``: one batched support call of 2k directions.

        Returns
        -------
        tuple of ndarray
            Lower and upper bounds, each (k,).
        """
        k = self.dim
        h = np.asarray(self.support(np.vstack([np.eye(k), -np.eye(k)])), dtype=float)
        return -h[k:], h[:k]

    def plot(self, ax: Any = None, **style: Any) -> Any:
        """Refused: drawing M S needs its boundary, which a support function does not give.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Unused.
        **style
            Unused.

        Returns
        -------
        None
            Never returns.

        Raises
        ------
        InvalidInputError
            Always.
        """
        raise InvalidInputError("LinearImage.plot: the image of a set known only by its "
                                "support function has no explicit boundary to draw")

    def to_dict(self) -> dict:
        """Refused: a set known only by its support function has no JSON form.

        Returns
        -------
        dict
            Never returns.

        Raises
        ------
        InvalidInputError
            Always.
        """
        raise InvalidInputError("LinearImage.to_dict: the image of a user set known by its "
                                "support function has no JSON representation")

    def __repr__(self) -> str:
        return f"LinearImage(dim={self.dim}, of {type(self.S).__name__} in R^{self.S.dim})"
