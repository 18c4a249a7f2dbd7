"""The :class:`Polytope` value type: an immutable convex polyhedron in R^n.

A Polytope is created from H-data ``{x : A x <= b, Aeq x = beq}`` or V-data
``conv{v_1, ..., v_k}``.  What it knows is cached, and nothing the user sees changes:

* queries on H-data are LPs on the stored inequalities (:mod:`robustsets.hrep`): the
  affine hull and an interior point (``is_empty``, ``affine_dim``, ``is_fulldim``,
  ``chebyshev_center``), support values (``support``, ``bounding_box``, ``is_bounded``,
  containment), and the minimal H-rep (``A``, ``b``, ``hrep()``) by LP redundancy
  removal;
* the canonical form of :mod:`robustsets.conversion` — minimal facets, affine hull,
  vertices and rays — is built only when vertices are asked for (``vertices``,
  ``generators``, ``volume`` of a general polytope, plots, vertex-based operations), for
  the facets of a set known by points, or where a rule measures it to be cheaper
  (:func:`robustsets.hrep.prefer_vertex_route`).

Algorithms that combine sets live in :mod:`robustsets.operations` and
:mod:`robustsets.projection`; the operators (:mod:`robustsets._polytope_algebra`) only
dispatch to them.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ._polytope_algebra import PolytopeAlgebra
from ._polytope_queries import PolytopeQueries
from .conversion import (
    Canonical,
    affine_hull,
    canonical_from_halfspaces,
    canonical_from_points,
    normalize_rows,
    unique_points,
)
from .errors import (
    EmptySetError,
    InvalidInputError,
    UnboundedSetError,
)
from .hrep import (
    HullReduction,
    minimal_hrep,
    prefer_vertex_route,
    reduce_halfspaces,
)
from .lp import LinearProgram
from .tolerance import Tolerance, resolve
from .validation import as_matrix, as_vector, tolerance_argument

__all__ = ["Polytope"]


class Polytope(PolytopeQueries, PolytopeAlgebra):
    """Convex polyhedron ``P ⊆ R^n`` in H- and/or V-representation (immutable).

    Use the constructors :meth:`from_hrep`, :meth:`from_vrep`, :meth:`box`,
    :meth:`empty`, :meth:`point`, :meth:`full` rather than ``Polytope(...)``.

    Unbounded polyhedra are allowed in H-representation: their support function is
    ``+inf`` in unbounded directions, and operations that need a bounded set raise
    :class:`~robustsets.errors.UnboundedSetError` naming the operation.
    """

    __slots__ = ("_n", "_hraw", "_vraw", "_canon", "_lp", "_tol", "_red", "_hmin", "_box",
                 "__weakref__")

    # numpy must defer to Polytope.__rmatmul__ / __radd__ for `M @ P`, `v + P`
    __array_ufunc__ = None

    def __init__(self, n: int, *, hraw: tuple[np.ndarray, ...] | None = None,
                 vraw: np.ndarray | None = None, canon: Canonical | None = None,
                 tolerance: Tolerance | None = None, tol: Tolerance | None = None):
        """Low-level constructor; use :meth:`from_hrep`, :meth:`from_vrep`, :meth:`box`.

        Parameters
        ----------
        n : int
            Ambient dimension.
        hraw : tuple of arrays, optional
            Checked H-data ``(A, b, Aeq, beq)``.
        vraw : ndarray, optional
            Checked points (k, n).
        canon : Canonical, optional
            A canonical form computed elsewhere.
        tolerance : Tolerance, optional
            The tolerance policy of the set (default :data:`robustsets.tolerance.DEFAULT`).
        tol : Tolerance, optional
            Deprecated spelling of ``tolerance``.

        Notes
        -----
        The parts are taken as given (no checks, no conversion); O(1).  Library code
        uses :meth:`_from_parts`.
        """
        tolerance = tolerance_argument("Polytope", tolerance, tol=tol)
        self._set_parts(int(n), hraw, vraw, canon, resolve(tolerance))

    def _set_parts(self, n: int, hraw: tuple[np.ndarray, ...] | None,
                   vraw: np.ndarray | None, canon: Canonical | None,
                   tolerance: Tolerance) -> None:
        self._n = n
        self._hraw = hraw
        self._vraw = vraw
        self._canon = canon
        self._lp: LinearProgram | None = None
        self._tol = tolerance
        self._red: HullReduction | None = None
        self._hmin: tuple[np.ndarray, ...] | None = None
        self._box: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def _from_parts(cls, n: int, *, hraw: tuple[np.ndarray, ...] | None = None,
                    vraw: np.ndarray | None = None, canon: Canonical | None = None,
                    tolerance: Tolerance | None = None) -> Polytope:
        """A Polytope from already-checked parts (the library's internal constructor).

        ``hraw`` is ``(A, b, Aeq, beq)`` with matching shapes and finite entries, ``vraw``
        a finite (k, n) array, ``canon`` a canonical form of the same set; any
        combination may be given, and they must describe the same set (nothing is
        checked or converted).  Operations, I/O and the invariant-set code build their
        results through this method instead of writing private slots.
        """
        out = cls.__new__(cls)
        out._set_parts(int(n), hraw, vraw, canon, resolve(tolerance))
        return out

    def __getstate__(self) -> dict:
        # the cached LP model cannot be pickled; it is rebuilt on demand
        return {k: getattr(self, k) for k in ("_n", "_hraw", "_vraw", "_canon", "_tol",
                                              "_red", "_hmin", "_box")}

    def __setstate__(self, state: dict) -> None:
        self._set_parts(state["_n"], state["_hraw"], state["_vraw"], state["_canon"],
                        state["_tol"])
        for k in ("_red", "_hmin", "_box"):
            setattr(self, k, state.get(k))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_hrep(cls, A: Any, b: Any, *, Aeq: Any = None, beq: Any = None,
                  tolerance: Tolerance | None = None, tol: Tolerance | None = None
                  ) -> Polytope:
        """The polyhedron ``{x : A x <= b, Aeq x = beq}``.

        Parameters
        ----------
        A : array_like
            Inequality matrix (m, n); m may be 0 (pass ``np.zeros((0, n))``).
        b : array_like
            Right-hand side (m,).
        Aeq : array_like, optional
            Equality matrix (p, n); given together with ``beq``.
        beq : array_like, optional
            Equality right-hand side (p,).
        tolerance : Tolerance, optional
            The set's tolerance policy (default :data:`robustsets.DEFAULT_TOLERANCE`).
        tol : Tolerance, optional
            Deprecated spelling of ``tolerance``.

        Returns
        -------
        Polytope
            The set, known by its inequalities.

        Raises
        ------
        InvalidInputError
            Non-numeric, NaN or inf data, or only one of ``Aeq``, ``beq``.
        DimensionMismatchError
            Shapes that do not agree.

        Notes
        -----
        No conversion and no LP happen here; O(m n) for the checks.  Queries on the
        result are LPs on these inequalities (see the class docstring).
        """
        tolerance = tolerance_argument("Polytope.from_hrep", tolerance, tol=tol)
        A = as_matrix("A", A)
        n = A.shape[1]
        b = as_vector("b", b, size=A.shape[0])
        if (Aeq is None) != (beq is None):
            raise InvalidInputError("Aeq and beq must be given together")
        if Aeq is None:
            Aeq, beq = np.zeros((0, n)), np.zeros(0)
        else:
            Aeq = as_matrix("Aeq", Aeq, cols=n)
            beq = as_vector("beq", beq, size=Aeq.shape[0])
        return cls._from_parts(n, hraw=(A, b, Aeq, beq), tolerance=tolerance)

    @classmethod
    def from_vrep(cls, V: Any, *, tolerance: Tolerance | None = None,
                  tol: Tolerance | None = None) -> Polytope:
        """The convex hull ``conv{v_1, ..., v_k}`` of the rows of ``V``.

        Parameters
        ----------
        V : array_like
            Points (k, n); ``k = 0`` gives the empty set.
        tolerance : Tolerance, optional
            The set's tolerance policy.
        tol : Tolerance, optional
            Deprecated spelling of ``tolerance``.

        Returns
        -------
        Polytope
            The hull, known by its points.

        Raises
        ------
        InvalidInputError
            Non-numeric, NaN or inf data, or not a 2-D array.

        Notes
        -----
        O(k n); facets are computed only when a query needs them.
        """
        tolerance = tolerance_argument("Polytope.from_vrep", tolerance, tol=tol)
        V = as_matrix("V", V)
        return cls._from_parts(V.shape[1], vraw=V, tolerance=tolerance)

    @classmethod
    def box(cls, lower: Any, upper: Any, *, tolerance: Tolerance | None = None,
            tol: Tolerance | None = None) -> Polytope:
        """The axis-aligned box ``{x : lower <= x <= upper}``.

        Parameters
        ----------
        lower : array_like
            Lower bounds (n,).
        upper : array_like
            Upper bounds (n,).
        tolerance : Tolerance, optional
            The set's tolerance policy.
        tol : Tolerance, optional
            Deprecated spelling of ``tolerance``.

        Returns
        -------
        Polytope
            The box as 2n inequalities (its 2^n vertices are formed only on demand).

        Raises
        ------
        InvalidInputError
            When ``lower_i > upper_i`` for some i (equal bounds give a flat box).

        Notes
        -----
        O(n).
        """
        tolerance = tolerance_argument("Polytope.box", tolerance, tol=tol)
        lower = as_vector("lower", lower)
        upper = as_vector("upper", upper, size=lower.size)
        if np.any(lower > upper):
            i = int(np.argmax(lower > upper))
            raise InvalidInputError(
                f"box: lower[{i}] = {lower[i]} exceeds upper[{i}] = {upper[i]}")
        n = lower.size
        A = np.vstack([np.eye(n), -np.eye(n)])
        return cls._from_parts(n, hraw=(A, np.r_[upper, -lower], np.zeros((0, n)),
                                        np.zeros(0)), tolerance=tolerance)

    @classmethod
    def empty(cls, n: int) -> Polytope:
        """The empty subset of R^n.

        Parameters
        ----------
        n : int
            Ambient dimension (positive).

        Returns
        -------
        Polytope
            ``∅ ⊂ R^n``.

        Raises
        ------
        InvalidInputError
            When n is not a positive integer.
        """
        if not isinstance(n, (int, np.integer)) or int(n) < 1:
            raise InvalidInputError(f"empty: n must be a positive integer; got {n}")
        return cls._from_parts(int(n), canon=Canonical.empty_set(int(n)))

    @classmethod
    def point(cls, x: Any) -> Polytope:
        """The singleton ``{x}``.

        Parameters
        ----------
        x : array_like
            The point (n,).

        Returns
        -------
        Polytope
            ``{x}``, known by its one point.
        """
        x = as_vector("x", x)
        return cls.from_vrep(x[None, :])

    @classmethod
    def full(cls, n: int) -> Polytope:
        """The whole space R^n (an unbounded polyhedron with no constraints).

        Parameters
        ----------
        n : int
            Ambient dimension (positive).

        Returns
        -------
        Polytope
            ``R^n``.

        Raises
        ------
        InvalidInputError
            When n is not a positive integer.
        """
        if not isinstance(n, (int, np.integer)) or int(n) < 1:
            raise InvalidInputError(f"full: n must be a positive integer; got {n!r}")
        n = int(n)
        return cls._from_parts(n, hraw=(np.zeros((0, n)), np.zeros(0), np.zeros((0, n)),
                                        np.zeros(0)))

    # ------------------------------------------------------------------ representations
    @property
    def dim(self) -> int:
        """Ambient dimension n."""
        return self._n

    @property
    def tolerance(self) -> Tolerance:
        """The tolerance policy this set was created with."""
        return self._tol

    @property
    def tol(self) -> Tolerance:
        """Deprecated alias of :attr:`tolerance`."""
        warnings.warn("Polytope.tol is deprecated; use Polytope.tolerance",
                      DeprecationWarning, stacklevel=2)
        return self._tol

    def _canonical(self) -> Canonical:
        """The canonical form (facets, affine hull, vertices, rays): vertex enumeration."""
        if self._canon is None:
            if self._vraw is not None:
                self._canon = canonical_from_points(self._vraw, self._tol)
            else:
                A, b, Aeq, beq = self._hraw  # type: ignore[misc]
                self._canon = canonical_from_halfspaces(A, b, Aeq, beq, self._tol,
                                                        reduction=self._red)
        return self._canon

    def _reduction(self) -> HullReduction:
        """Affine hull and interior point: LPs on the stored H-data (module hrep), or read
        off the canonical form when only points are known."""
        if self._red is None:
            if self._hraw is not None:
                A, b, Aeq, beq = self._hraw
                self._red = reduce_halfspaces(A, b, Aeq, beq, self._tol)
            else:
                self._red = _reduction_of(self._canonical(), self._tol)
        return self._red

    def _minimal_h(self) -> tuple[np.ndarray, ...]:
        """Minimal ``(A, b, Aeq, beq)``: the canonical form's when it is known, else by LP
        redundancy removal on the H-data (no vertex enumeration)."""
        if self._canon is not None:
            c = self._canon
            return c.A, c.b, c.E, c.e
        if self._hmin is None:
            if self._hraw is None:
                c = self._canonical()
                return c.A, c.b, c.E, c.e
            red = self._reduction()
            if red.empty:
                c = Canonical.empty_set(self._n)
                self._hmin = (c.A, c.b, c.E, c.e)
            elif prefer_vertex_route(red.A.shape[0], red.affine_dim):
                c = self._canonical()  # small case: cheaper, and the vertices come along
                return c.A, c.b, c.E, c.e
            else:
                self._hmin = minimal_hrep(red, self._tol)
        return self._hmin

    @property
    def A(self) -> np.ndarray:
        """Minimal inequality matrix (unit rows, orthogonal to the affine hull's normals).

        For a set known by inequalities this is LP redundancy removal
        (:func:`robustsets.hrep.minimal_hrep`), no vertex enumeration — except in small
        cases where the dual hull is measured to be faster
        (:func:`robustsets.hrep.prefer_vertex_route`; its vertices are then cached too);
        for a set known by points, facet enumeration.  Cached.
        """
        return self._minimal_h()[0].copy()

    @property
    def b(self) -> np.ndarray:
        """Right-hand side of the minimal inequalities ``A x <= b`` (see :attr:`A`)."""
        return self._minimal_h()[1].copy()

    @property
    def Aeq(self) -> np.ndarray:
        """Affine hull equalities ``Aeq x = beq``, orthonormal rows, shape (n − r, n)."""
        return self._minimal_h()[2].copy()

    @property
    def beq(self) -> np.ndarray:
        """Right-hand side of the affine hull equalities."""
        return self._minimal_h()[3].copy()

    @property
    def vertices(self) -> np.ndarray:
        """Vertices, shape (k, n) (vertex enumeration of an H-set, cached).

        Raises UnboundedSetError for unbounded polyhedra (see :attr:`generators`).
        """
        c = self._canonical()
        if not c.bounded:
            raise UnboundedSetError("vertices: the polyhedron is unbounded (it has rays); "
                                    "see .rays and .generators")
        return c.V.copy()

    @property
    def rays(self) -> np.ndarray:
        """Extreme rays (q, n), unit norm; empty for polytopes; lines appear as ±pairs
        (vertex enumeration of an H-set, cached)."""
        return self._canonical().R.copy()

    @property
    def generators(self) -> tuple[np.ndarray, np.ndarray]:
        """``(points, rays)`` with ``P = conv(points) + cone(rays)`` (vertex enumeration)."""
        c = self._canonical()
        return c.V.copy(), c.R.copy()

    def hrep(self, minimal: bool = True) -> tuple[np.ndarray, ...]:
        """An inequality description ``(A, b, Aeq, beq)``.

        Parameters
        ----------
        minimal : bool, optional
            The minimal form (default), or the stored data when ``False`` and H-data is
            at hand (no work at all).

        Returns
        -------
        tuple of ndarray
            ``(A, b, Aeq, beq)``, copies.

        Notes
        -----
        The minimal form of an H-set takes LPs only (see :attr:`A`); a set known by
        points needs facet enumeration.
        """
        if not minimal and self._hraw is not None:
            return tuple(x.copy() for x in self._hraw)
        return tuple(x.copy() for x in self._minimal_h())

    @property
    def has_vrep(self) -> bool:
        """Whether points or vertices are already known (no conversion needed; O(1))."""
        return self._vraw is not None or self._canon is not None

    @property
    def has_hrep(self) -> bool:
        """Whether an H-description is already known (no conversion needed; O(1))."""
        return self._hraw is not None or self._canon is not None

    # ------------------------------------------------------------------ predicates
    @property
    def is_empty(self) -> bool:
        """Whether P = ∅: at most one LP on the inequalities (none when the origin is a
        well-placed interior point, :data:`robustsets.hrep.CENTER_CHORD_FRACTION`;
        cached), O(1) for known points."""
        if self._canon is not None:
            return self._canon.empty
        if self._vraw is not None:
            return self._vraw.shape[0] == 0
        return self._reduction().empty

    @property
    def is_bounded(self) -> bool:
        """Whether P is bounded (the empty set is).  H-data: the 2n LPs of
        :meth:`bounding_box` (cached); points: O(1)."""
        if self._canon is not None:
            return self._canon.bounded
        if self._vraw is not None:
            return True
        if self.is_empty:
            return True
        lo, hi = self.bounding_box()
        return bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)))

    @property
    def is_fulldim(self) -> bool:
        """Whether P has non-empty interior in R^n (see :attr:`affine_dim`)."""
        return self.affine_dim == self._n

    @property
    def affine_dim(self) -> int:
        """Dimension of the affine hull (−1 for the empty set).

        H-data: one LP for a full-dimensional set (none when the origin is a
        well-placed interior point), a few more for a flat one
        (:func:`robustsets.hrep.reduce_halfspaces`); points: one SVD.
        """
        if self._canon is not None:
            return self._canon.affine_dim
        if self._vraw is not None:
            if self._vraw.shape[0] == 0:
                return -1
            return affine_hull(unique_points(self._vraw, self._tol), self._tol)[1].shape[1]
        return self._reduction().affine_dim

    def affine_hull(self) -> tuple[np.ndarray, np.ndarray]:
        """The affine hull ``aff(P) = {x : Aeq x = beq}``.

        Returns
        -------
        Aeq, beq : ndarray
            Orthonormal rows (n − r, n) and right-hand side (n − r,).

        Raises
        ------
        EmptySetError
            When P is empty.

        Notes
        -----
        From :func:`robustsets.hrep.reduce_halfspaces` for H-data (LPs only).
        """
        self._require_nonempty("affine_hull")
        if self._canon is None and self._hraw is not None:
            red = self._reduction()
            return red.E.copy(), red.e.copy()
        return self.Aeq, self.beq

    def _require_nonempty(self, op: str) -> None:
        if self.is_empty:
            raise EmptySetError(f"{op}: the set is empty")

    def _require_bounded(self, op: str) -> None:
        if not self.is_bounded:
            raise UnboundedSetError(f"{op}: the set is unbounded")

    # ------------------------------------------------------------------ queries
    def _solver(self) -> LinearProgram:
        """The reused LP model of P's H-data, rows scaled to unit norm (badly scaled rows
        otherwise cost the LP its accuracy)."""
        if self._lp is None:
            if self._hraw is not None:
                A, b, Aeq, beq = self._hraw
            else:
                c = self._canonical()
                A, b, Aeq, beq = c.A, c.b, c.E, c.e
            A, b, _ = normalize_rows(A, b, self._tol)
            Aeq, beq, _ = normalize_rows(Aeq, beq, self._tol)
            self._lp = LinearProgram(A, b, Aeq, beq, tolerance=self._tol, n=self._n)
        return self._lp

    def _points_rays(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Known generators (stored points, or the canonical form's), None for H-only."""
        if self._canon is not None:
            return self._canon.V, self._canon.R
        if self._vraw is not None:
            return self._vraw, np.zeros((0, self._n))
        return None

    # ------------------------------------------------------------------ misc
    def __repr__(self) -> str:
        if self._canon is not None:
            c = self._canon
            if c.empty:
                return f"Polytope(dim={self._n}, empty)"
            kind = "polytope" if c.bounded else "polyhedron"
            return (f"Polytope(dim={self._n}, {kind}, affine_dim={c.affine_dim}, "
                    f"{c.A.shape[0]} facets, {c.V.shape[0]} vertices)")
        if self._vraw is not None:
            return f"Polytope(dim={self._n}, V-rep with {self._vraw.shape[0]} points)"
        return f"Polytope(dim={self._n}, H-rep with {self._hraw[0].shape[0]} inequalities)"  # type: ignore[index]


def _reduction_of(c: Canonical, tolerance: Tolerance) -> HullReduction:
    """The :class:`HullReduction` read off a canonical form (no LP)."""
    if c.empty:
        return HullReduction.empty_set(c.n)
    Ay = c.A @ c.basis
    by = c.b - c.A @ c.origin
    Ay, by, _ = normalize_rows(Ay, by, tolerance)
    center = (c.V.mean(axis=0) - c.origin) @ c.basis  # relative interior when bounded
    return HullReduction(c.n, False, c.E, c.e, c.origin, c.basis, Ay, by,
                         1.0 + np.abs(by), center, 0.0)
