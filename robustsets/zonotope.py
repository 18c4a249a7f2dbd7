r"""The :class:`Zonotope` value type: ``Z = {c + G ξ : ‖ξ‖_∞ <= 1}`` in R^n.

A zonotope is stored as its centre ``c`` (n,) and its generator matrix ``G`` (n, p),
whose columns are the generators (the convention of CORA and LazySets).  Support
functions, linear maps, Minkowski sums and bounding boxes are closed-form in these data,
so they cost O(n p) whatever the dimension; this is what invariant sets of plants with
ten or twenty states need (:func:`robustsets.mrpi` with ``representation="zonotope"``).
The exact polytope of a zonotope has up to ``2·C(p, n−1)`` facets and is formed only by
:meth:`Zonotope.to_polytope` (refused above :data:`MAX_FACET_CANDIDATES` unless
``force=True``).

Zonotopes are immutable values, like :class:`~robustsets.polytope.Polytope`; every
operation returns a new set.  ``==`` is set equality (decided without an LP for two
zonotopes: a zonotope determines its merged, sign-normalised generator multiset).

The class keeps the public methods, which check their arguments and state the
mathematics; the operators (``+``, ``-``, ``@``, ``*``, ``==``) are the mixin
:mod:`robustsets._zonotope_algebra`, and the algorithms on the arrays are
:mod:`robustsets._zonotope_conversion` and :mod:`robustsets._zonotope_geometry`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._zonotope_algebra import ZonotopeAlgebra
from ._zonotope_conversion import (
    low_dim_vertices,
    parallelotope_generators,
    reduced_generators,
    zonotope_hrep,
)
from ._zonotope_geometry import (
    contained_points,
    merge_parallel,
    range_basis,
    same_zonotope,
)
from .errors import InvalidInputError
from .io import zonotope_from_dict
from .polytope import Polytope
from .tolerance import Tolerance, resolve
from .validation import as_matrix, as_points, as_vector, check_choice, check_dims

__all__ = ["Zonotope", "MAX_FACET_CANDIDATES", "REDUCTION_METHODS", "SCHEMA_VERSION"]

#: :meth:`Zonotope.to_polytope` refuses (without ``force=True``) when the number of
#: facet candidates ``C(p, r−1)`` (p merged generators, r = affine dimension) exceeds this
MAX_FACET_CANDIDATES = 20000

#: the order-reduction methods of :meth:`Zonotope.reduce`
REDUCTION_METHODS = ("girard", "pca")

#: version of the dictionary written by :meth:`Zonotope.to_dict`
SCHEMA_VERSION = 1


class Zonotope(ZonotopeAlgebra):
    r"""Zonotope ``Z = {c + G ξ : ‖ξ‖_∞ <= 1} ⊂ R^n`` (immutable).

    Parameters
    ----------
    center : array_like, shape (n,)
        The centre c.
    generators : array_like, shape (n, p)
        The generator matrix G; its p columns are the generators (p may be 0: a point).
    tolerance : Tolerance, optional
        Tolerance policy of the set (membership margins, rank and parallelism tests).

    Raises
    ------
    InvalidInputError
        NaN or inf in the data, or ``generators`` not a 2-D array.
    DimensionMismatchError
        ``generators`` has a number of rows other than ``len(center)``.

    Notes
    -----
    ``Z = c ⊕ [−g_1, g_1] ⊕ ... ⊕ [−g_p, g_p]``, the image of the unit cube of R^p
    under ``ξ ↦ c + G ξ``.  Construction is O(n p); nothing is converted.
    """

    __slots__ = ("_c", "_G", "_tol", "__weakref__")

    # numpy must defer to Zonotope.__rmatmul__ / __radd__ for `M @ Z`, `v + Z`
    __array_ufunc__ = None
    __hash__ = None  # type: ignore[assignment]  # sets are values compared by ==

    def __init__(self, center: Any, generators: Any, *, tolerance: Tolerance | None = None):
        c = as_vector("center", center)
        n = c.size
        try:
            G0: np.ndarray | None = np.asarray(generators, dtype=float)
        except (TypeError, ValueError):
            G0 = None
        if G0 is not None and G0.size == 0 and (G0.ndim == 1 or (
                G0.ndim == 2 and G0.shape[0] == n)):
            G = np.zeros((n, 0))
        else:
            G = as_matrix("generators", generators, rows=n)
        self._c = c
        self._G = G
        self._tol = resolve(tolerance)

    @classmethod
    def _trusted(cls, c: np.ndarray, G: np.ndarray, tol: Tolerance) -> Zonotope:
        """Internal constructor for already-checked finite data (no copies, no checks)."""
        Z = object.__new__(cls)
        Z._c, Z._G, Z._tol = c, G, tol
        return Z

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_box(cls, lower: Any, upper: Any, *,
                 tolerance: Tolerance | None = None) -> Zonotope:
        """The box ``{x : lower <= x <= upper}`` as a zonotope.

        Parameters
        ----------
        lower, upper : array_like, shape (n,)
            Bounds; ``lower <= upper`` entrywise.
        tolerance : Tolerance, optional
            Tolerance policy of the result.

        Returns
        -------
        Zonotope
            Centre ``(lower + upper)/2``, one axis generator per coordinate of positive
            width (coordinates of zero width add no generator).

        Raises
        ------
        InvalidInputError
            ``lower_i > upper_i`` for some i, or non-finite data.

        Notes
        -----
        O(n).
        """
        lo = as_vector("lower", lower)
        up = as_vector("upper", upper, size=lo.size)
        if np.any(lo > up):
            i = int(np.argmax(lo > up))
            raise InvalidInputError(
                f"from_box: lower[{i}] = {lo[i]} exceeds upper[{i}] = {up[i]}")
        half = 0.5 * (up - lo)
        keep = half > 0
        return cls(0.5 * (lo + up), np.diag(half)[:, keep], tolerance=tolerance)

    @classmethod
    def from_polytope(cls, P: Polytope, *, tolerance: Tolerance | None = None) -> Zonotope:
        r"""Convert a Polytope that is a box or a parallelotope.

        Parameters
        ----------
        P : Polytope
            A full-dimensional parallelotope ``{x : l <= N x <= u}`` (N invertible; boxes
            are the case N = I).
        tolerance : Tolerance, optional
            Tolerance policy of the result (default: P's).

        Returns
        -------
        Zonotope
            ``c = N^{-1}(l + u)/2`` and ``G = N^{-1} diag((u − l)/2)``.

        Raises
        ------
        InvalidInputError
            P is not a Polytope, or not a parallelotope (for other polytopes no exact
            zonotope exists in general).
        EmptySetError
            P is empty.

        Notes
        -----
        The stored inequalities are paired into opposite rows first (O(m² n), no
        conversion); only when that fails is the minimal H-form used (a conversion).
        """
        if not isinstance(P, Polytope):
            raise InvalidInputError(
                f"from_polytope: P must be a Polytope; got {type(P).__name__}")
        t = resolve(tolerance) if tolerance is not None else P.tolerance
        c, G = parallelotope_generators(P, t)
        return cls(c, G, tolerance=t)

    # ------------------------------------------------------------------ data
    @property
    def dim(self) -> int:
        """Ambient dimension n."""
        return int(self._c.size)

    @property
    def center(self) -> np.ndarray:
        """The centre c, shape (n,) (a copy)."""
        return self._c.copy()

    @property
    def generators(self) -> np.ndarray:
        """The generator matrix G, shape (n, p), columns are generators (a copy)."""
        return self._G.copy()

    @property
    def num_generators(self) -> int:
        """Number p of generators (columns of G)."""
        return int(self._G.shape[1])

    @property
    def order(self) -> float:
        """Order ``p / n`` of the zonotope."""
        return self.num_generators / self.dim

    @property
    def tolerance(self) -> Tolerance:
        """The tolerance policy this set was created with."""
        return self._tol

    @property
    def is_empty(self) -> bool:
        """Always False: a zonotope contains its centre."""
        return False

    @property
    def is_bounded(self) -> bool:
        """Always True."""
        return True

    @property
    def affine_dim(self) -> int:
        """Dimension of the affine hull, the rank of G (by ``tolerance.rank``)."""
        return int(range_basis(self._G, self._tol).shape[1])

    # ------------------------------------------------------------------ queries
    def support(self, d: Any) -> float | np.ndarray:
        r"""Support function ``h_Z(d) = d·c + ‖Gᵀ d‖_1``.

        Parameters
        ----------
        d : array_like, shape (n,) or (k, n)
            One direction or a batch of directions (rows).

        Returns
        -------
        float or ndarray
            A float for one direction, a (k,) array for a batch.

        Raises
        ------
        DimensionMismatchError
            ``d`` does not have n entries (columns).

        Notes
        -----
        ``h_Z(d) = sup_{‖ξ‖_∞<=1} d·(c + Gξ) = d·c + Σ_j |d·g_j|``.  One matrix product,
        O(k n p); exact.
        """
        D, single = as_points("d", d, self.dim)
        vals = D @ self._c + np.abs(D @ self._G).sum(axis=1)
        return float(vals[0]) if single else vals

    def support_vector(self, d: Any) -> np.ndarray:
        r"""A maximiser ``c + G sign(Gᵀ d)`` of ``d·x`` over Z.

        Parameters
        ----------
        d : array_like, shape (n,) or (k, n)
            One direction or a batch of directions.

        Returns
        -------
        ndarray
            Shape (n,) for one direction, (k, n) for a batch.

        Raises
        ------
        DimensionMismatchError
            ``d`` does not have n entries (columns).

        Notes
        -----
        Generators orthogonal to d get ξ_j = 0 (any value in [−1, 1] maximises).  O(k n p).
        """
        D, single = as_points("d", d, self.dim)
        X = self._c[None, :] + np.sign(D @ self._G) @ self._G.T
        return X[0] if single else X

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        r"""Tightest axis-aligned box ``(lower, upper)``.

        Returns
        -------
        tuple of ndarray
            ``c ∓ Σ_j |g_j|`` (entrywise absolute values).

        Notes
        -----
        The interval hull, ``h_Z(±e_i) = ±c_i + Σ_j |G_ij|``; O(n p).
        """
        r = np.abs(self._G).sum(axis=1)
        return self._c - r, self._c + r

    def contains(self, x: Any, *, tolerance: Tolerance | None = None) -> bool | np.ndarray:
        r"""Membership ``x ∈ Z`` for a point (n,) or each row of a batch (k, n).

        Parameters
        ----------
        x : array_like, shape (n,) or (k, n)
            Points.
        tolerance : Tolerance, optional
            Policy for the margin (default: the set's).

        Returns
        -------
        bool or ndarray of bool
            One answer per point.

        Raises
        ------
        DimensionMismatchError
            ``x`` does not have n entries (columns).

        Notes
        -----
        By LP duality the ℓ1 distance from x to Z is

            dist_1(x, Z) = max { d·(x − c) − ‖Gᵀ d‖_1 : ‖d‖_∞ <= 1 },

        one LP in (d, s) ∈ R^{n+p} (``−s <= Gᵀ d <= s``) whose constraints do not depend
        on x, so one model is built and re-solved warm for every point.  A point belongs
        when that distance is at most ``tolerance.feasibility · max(1, ‖x − c‖_∞)``.
        Points outside the bounding box are rejected first without an LP.  Cost: one
        warm LP with n + p variables and 2p rows per point inside the box.
        """
        X, single = as_points("x", x, self.dim)
        t = resolve(tolerance) if tolerance is not None else self._tol
        ok = contained_points(self._c, self._G, X, t)
        return bool(ok[0]) if single else ok

    def __contains__(self, x: Any) -> bool:
        return bool(self.contains(x))

    # ------------------------------------------------------------------ set algebra
    def linear_map(self, M: Any) -> Zonotope:
        """Image ``{M x : x ∈ Z} = Zonotope(M c, M G)``.

        Parameters
        ----------
        M : array_like, shape (k, n)
            Any matrix with n columns (k may differ from n).

        Returns
        -------
        Zonotope
            The image, in R^k.

        Raises
        ------
        DimensionMismatchError
            M does not have n columns.

        Notes
        -----
        O(k n p); exact.  Same as ``M @ Z``.
        """
        M = as_matrix("M", M, cols=self.dim)
        return Zonotope._trusted(M @ self._c, M @ self._G, self._tol)

    # ------------------------------------------------------------------ equality
    def equals(self, other: Any, *, tolerance: Tolerance | None = None) -> bool:
        r"""Set equality ``Z = other`` within ``tolerance.equality``.

        Parameters
        ----------
        other : Zonotope or Polytope
            The set to compare with.
        tolerance : Tolerance, optional
            Policy (default: the set's).

        Returns
        -------
        bool
            Whether the two sets are equal.

        Raises
        ------
        InvalidInputError
            ``other`` is not a Zonotope or Polytope.
        DimensionMismatchError
            The dimensions differ.

        Notes
        -----
        Two zonotopes: equal iff their centres agree and their generator multisets agree
        up to sign after merging parallel generators (``g + |λ| h`` for ``g ∥ h``) and
        dropping zeros — a zonotope determines these; O(p² n), no LP.  A
        Polytope: ``to_polytope()`` compared by :meth:`Polytope.equals`.
        """
        t = resolve(tolerance) if tolerance is not None else self._tol
        if isinstance(other, Polytope):
            check_dims("equals", ("Z", self.dim), ("other", other.dim))
            return self.to_polytope().equals(other, tolerance=t)
        if not isinstance(other, Zonotope):
            raise InvalidInputError(
                f"equals: other must be a Zonotope or Polytope; got {type(other).__name__}")
        check_dims("equals", ("Z", self.dim), ("other", other.dim))
        return same_zonotope(self._c, self._G, other._c, other._G, t)

    # ------------------------------------------------------------------ reduction
    def reduce(self, order: float, *, method: str = "girard") -> Zonotope:
        r"""Outer approximation with at most ``floor(order · n)`` generators.

        Parameters
        ----------
        order : float
            Target order, ``order >= 1``.
        method : {"girard", "pca"}
            ``"girard"``: keep the ``floor(order·n) − n`` generators with the largest
            ``‖g‖_1 − ‖g‖_∞`` and replace the others by their interval hull (n axis
            generators), Girard (2005), *Reachability of uncertain linear systems using
            zonotopes*, HSCC.  ``"pca"``: the same split, but the removed generators are
            boxed in the frame of their principal directions (the left singular vectors
            of the removed block), Kopetzki, Schürmann & Althoff (2017), *Methods for
            order reduction of zonotopes*, CDC.

        Returns
        -------
        Zonotope
            ``Z' ⊇ Z`` with the same centre; Z itself when it already has few enough
            generators (after merging parallel ones and dropping zeros).

        Raises
        ------
        InvalidInputError
            ``order < 1`` or unknown ``method``.

        Notes
        -----
        Containment: the removed part ``⊕_j [−g_j, g_j]`` lies in the box (or
        rotated box) ``U·{y : |y_i| <= Σ_j |u_iᵀ g_j|}`` for any orthogonal U, so the
        result contains Z.  Cost: O(p n) scoring, O(p log p) sorting, plus one SVD of
        an n × (p − k) block for ``"pca"``.
        """
        check_choice("method", method, REDUCTION_METHODS, where="reduce")
        try:
            o = float(order)
        except (TypeError, ValueError):
            raise InvalidInputError(f"reduce: order must be a number; got {order!r}") from None
        if not math.isfinite(o) or o < 1.0:
            raise InvalidInputError(f"reduce: order must be >= 1; got {order!r}")
        return Zonotope._trusted(self._c, reduced_generators(self._G, o, method, self._tol),
                                 self._tol)

    # ------------------------------------------------------------------ conversions
    def facet_candidates(self) -> int:
        """Number of generator subsets :meth:`to_polytope` examines, ``C(p, r − 1)``.

        Returns
        -------
        int
            With p the merged generators and r the affine dimension (0 for r <= 1).

        Notes
        -----
        The zonotope has at most ``2·C(p, r−1)`` facets.  O(p² n).
        """
        G = merge_parallel(self._G, self._tol)
        r = range_basis(G, self._tol).shape[1]
        return math.comb(G.shape[1], r - 1) if r >= 2 else 0

    def to_polytope(self, *, force: bool = False) -> Polytope:
        r"""The same set as an H-polytope (exact).

        Parameters
        ----------
        force : bool
            Compute even when there are more than :data:`MAX_FACET_CANDIDATES`
            facet candidates.

        Returns
        -------
        Polytope
            ``{x : a·x <= a·c + ‖Gᵀ a‖_1 for each facet normal a, E x = E c}`` with E the
            normals of the affine hull (a lower-dimensional zonotope gives equalities).

        Raises
        ------
        InvalidInputError
            More than :data:`MAX_FACET_CANDIDATES` candidates and ``force`` is False.

        Notes
        -----
        In the r-dimensional range of G (orthonormal basis Q), with parallel generators
        merged, each facet of a full-dimensional zonotope is parallel to r − 1
        independent generators; its normal is the null vector of those generators, and
        both signs give a facet (Althoff, Stursberg & Buss 2010, *Computing reachable
        sets of hybrid systems using a combination of zonotopes and polytopes*).  Cost:
        ``C(p, r−1)`` small SVDs and one support evaluation each,
        ``O(C(p, r−1) (r³ + p r))``; at most ``2·C(p, r−1)`` inequalities.  No vertices
        are formed.
        """
        A, b, Aeq, beq = zonotope_hrep(self._c, self._G, self._tol, MAX_FACET_CANDIDATES,
                                       force)
        return Polytope.from_hrep(A, b, Aeq=Aeq, beq=beq, tolerance=self._tol)

    @property
    def vertices(self) -> np.ndarray:
        """Vertices, shape (k, n).

        In an affine dimension up to 2 by an angular walk over the generators
        (O(p log p)); otherwise through :meth:`to_polytope` (vertex enumeration of up to
        ``2·C(p, r−1)`` facets, subject to its size limit).
        """
        V = low_dim_vertices(self._c, self._G, self._tol)
        return self.to_polytope().vertices if V is None else V

    def plot(self, ax: Any = None, **style: Any) -> Any:
        """Draw the set (dimension 1, 2 or 3); returns the matplotlib artist(s).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Where to draw (current axes when None).
        **style
            matplotlib keywords, as for :meth:`Polytope.plot`.

        Returns
        -------
        list
            The created artists.

        Notes
        -----
        Through ``Polytope.from_vrep(self.vertices)`` and
        :func:`robustsets.plotting.plot`.
        """
        from . import plotting
        return plotting.plot(Polytope.from_vrep(self.vertices, tolerance=self._tol), ax=ax, **style)

    def to_dict(self) -> dict:
        """JSON-ready dictionary.

        Returns
        -------
        dict
            ``{"type": "Zonotope", "schema_version": 1, "dim": n, "center": [...],
            "generators": [[...], ...]}`` with ``generators`` as n rows of p numbers.

        Notes
        -----
        O(n p); floats round-trip exactly through :func:`robustsets.save`.
        """
        return {"type": "Zonotope", "schema_version": SCHEMA_VERSION, "dim": self.dim,
                "center": [float(x) for x in self._c],
                "generators": [[float(x) for x in row] for row in self._G]}

    @classmethod
    def from_dict(cls, d: Any) -> Zonotope:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            As written by :meth:`to_dict`.

        Returns
        -------
        Zonotope
            The stored set.

        Raises
        ------
        FileFormatError
            A field is missing or malformed (the message names it).
        """
        return zonotope_from_dict(d)

    def __repr__(self) -> str:
        return f"Zonotope(dim={self.dim}, {self.num_generators} generators)"
