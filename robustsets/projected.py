r"""The :class:`ProjectedPolytope` set type: the projection of an H-polyhedron, kept implicit.

``S = π(L) = {x ∈ R^n : ∃z ∈ R^q, (x, z) ∈ L}`` for a polyhedron
``L = {(x, z) : F x + G z <= g, F_e x + G_e z = g_e}`` in a lifted space of dimension
``n + q``.  The explicit H-representation of S can have exponentially many facets (the
one-step controllable set of a chain of two masses has 900); the implicit form has the
rows of L and answers every query of the :class:`~robustsets.sets.ConvexSet` protocol
by linear programs on them:

* support function ``h_S(d) = h_L((d, 0))``: one LP per direction over L;
* membership ``x ∈ S``: one feasibility LP in z (solved in its dual form, below);
* bounding box: 2n support LPs; emptiness: one LP on L; a relative interior point: the
  projection of L's Chebyshev centre (``π(ri L) = ri π(L)``).

Intersections with a polyhedron in x, preimages under ``y ↦ M y + c`` and
intersections of two projections stay implicit by stacking rows in the lifted space;
that is what makes the N-step recursion of :func:`robustsets.n_step_controllable_set`
cheap (``representation="implicit"``).  A Pontryagin difference ``S ⊖ W`` does not
(``{x : x + W ⊆ π(L)}`` needs ``∀w ∃z``); it is available on the explicit set only.

The explicit projection is formed only by :meth:`ProjectedPolytope.to_polytope` (and by
:meth:`~ProjectedPolytope.plot`, which needs it in 1 to 3 dimensions).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._lifted_rows import intersection_rows, kept_coordinates, membership_dual
from .conversion import normalize_rows
from .errors import EmptySetError, InvalidInputError
from .lp import LinearProgram
from .polytope import Polytope
from .tolerance import Tolerance, resolve
from .validation import as_matrix, as_points, as_vector, check_dims

__all__ = ["ProjectedPolytope", "SCHEMA_VERSION"]

#: version of the dictionary written by :meth:`ProjectedPolytope.to_dict`
SCHEMA_VERSION = 1


class ProjectedPolytope:
    r"""The projection ``S = {x : ∃z, (x, z) ∈ L}`` of an H-polyhedron L (immutable).

    Parameters
    ----------
    lifted : Polytope
        The polyhedron L in R^N, known by inequalities (and equalities); it may be
        unbounded in the eliminated coordinates.
    keep : sequence of int
        The coordinates of L that are kept, in this order: ``x = (ℓ_{keep[0]}, ...)``;
        the others are the auxiliary variables z (q = N − len(keep) of them, q may be 0).
    tolerance : Tolerance, optional
        Tolerance policy (default: the one of ``lifted``).

    Raises
    ------
    InvalidInputError
        ``lifted`` not a Polytope, ``keep`` empty, repeated or not integers.
    DimensionMismatchError
        An index of ``keep`` outside ``0..N−1``.

    Notes
    -----
    Construction stores L and the index lists, O(N); no LP and no projection.  Every
    query is an LP on L's stored rows (see the module docstring for the cost of each);
    the explicit H-polytope comes only from :meth:`to_polytope`.  ``==`` is object
    identity: set equality of two projections is not decided by LPs on their rows
    (compare ``to_polytope()`` results, or support functions in chosen directions).
    """

    __slots__ = ("_L", "_keep", "_aux", "_tol", "_box", "_dual", "__weakref__")

    # numpy must defer to the reflected operators of this class (``P & S``)
    __array_ufunc__ = None

    def __init__(self, lifted: Polytope, keep: Any, *, tolerance: Tolerance | None = None):
        if not isinstance(lifted, Polytope):
            raise InvalidInputError("ProjectedPolytope: lifted must be a Polytope; got "
                                    f"{type(lifted).__name__}")
        k = kept_coordinates(keep, lifted.dim)
        self._L = lifted
        self._keep = k
        self._aux = np.setdiff1d(np.arange(lifted.dim), k)
        self._tol = lifted.tolerance if tolerance is None else resolve(tolerance)
        self._box: tuple[np.ndarray, np.ndarray] | None = None
        self._dual: tuple[LinearProgram, np.ndarray, np.ndarray] | None = None

    def __getstate__(self) -> dict:
        # the cached membership LP holds a solver model that cannot be pickled
        return {"L": self._L, "keep": self._keep, "tol": self._tol, "box": self._box}

    def __setstate__(self, state: dict) -> None:
        self._L, self._keep, self._tol = state["L"], state["keep"], state["tol"]
        self._aux = np.setdiff1d(np.arange(self._L.dim), self._keep)
        self._box = state["box"]
        self._dual = None

    @classmethod
    def from_rows(cls, F: Any, G: Any, g: Any, *, tolerance: Tolerance | None = None
                  ) -> ProjectedPolytope:
        """The set ``{x : ∃z, F x + G z <= g}`` (x first in the lifted space).

        Parameters
        ----------
        F : array_like
            Rows on x, shape (r, n).
        G : array_like
            Rows on z, shape (r, q); q may be 0.
        g : array_like
            Right-hand side (r,).
        tolerance : Tolerance, optional
            Tolerance policy.

        Returns
        -------
        ProjectedPolytope
            The projection of ``{(x, z) : [F G](x, z) <= g}`` onto x.

        Raises
        ------
        InvalidInputError, DimensionMismatchError
            Non-finite data or shapes that do not agree.
        """
        F = as_matrix("F", F)
        r, n = F.shape
        try:
            G0: np.ndarray | None = np.asarray(G, dtype=float)
        except (TypeError, ValueError):
            G0 = None
        if G0 is not None and G0.size == 0 and (G0.ndim == 1 or G0.shape[0] == r):
            G = np.zeros((r, 0))
        else:
            G = as_matrix("G", G, rows=r)
        g = as_vector("g", g, size=r)
        L = Polytope.from_hrep(np.hstack([F, G]), g, tolerance=tolerance)
        return cls(L, range(n), tolerance=tolerance)

    # ------------------------------------------------------------------ data
    @property
    def dim(self) -> int:
        """Ambient dimension n of the projection (``len(keep)``)."""
        return int(self._keep.size)

    @property
    def lifted(self) -> Polytope:
        """The lifted polyhedron L."""
        return self._L

    @property
    def keep(self) -> tuple[int, ...]:
        """The kept coordinates of L, in the order of the projection's coordinates."""
        return tuple(int(i) for i in self._keep)

    @property
    def lifted_dim(self) -> int:
        """Dimension N = n + q of the lifted space."""
        return self._L.dim

    @property
    def num_rows(self) -> int:
        """Number of stored inequality rows of L (equalities not counted)."""
        return int(self._L.hrep(minimal=False)[0].shape[0])

    @property
    def tolerance(self) -> Tolerance:
        """The tolerance policy of the set."""
        return self._tol

    @property
    def is_empty(self) -> bool:
        """Whether S = ∅, i.e. L = ∅: one LP on L's rows (cached by L)."""
        return self._L.is_empty

    @property
    def is_bounded(self) -> bool:
        """Whether S is bounded: the 2n LPs of :meth:`bounding_box` (the empty set is)."""
        if self.is_empty:
            return True
        lo, hi = self.bounding_box()
        return bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)))

    # ------------------------------------------------------------------ internals
    def _lift_directions(self, D: np.ndarray) -> np.ndarray:
        out = np.zeros((D.shape[0], self._L.dim))
        out[:, self._keep] = D
        return out

    def _blocks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                               np.ndarray]:
        """``(F, G, g, Fe, Ge, ge)``: L's stored rows split into the x and z columns."""
        A, b, E, e = self._L.hrep(minimal=False)
        k, a = self._keep, self._aux
        return A[:, k], A[:, a], b, E[:, k], E[:, a], e

    def _membership_lp(self) -> tuple[LinearProgram, np.ndarray, np.ndarray]:
        """The fixed dual model of the membership LP (built once, re-solved per point).

        ``v(x) = min{s : F_i x + G_i z − g_i <= s c_i}`` over (z, s), with unit rows
        (equalities as two rows) and ``c_i = max(1, |g_i|)``, equals by LP duality
        ``max{λ·(F x − g) : Gᵀλ = 0, c·λ = 1, λ >= 0}``, whose constraints do not
        depend on x.
        """
        if self._dual is None:
            self._dual = membership_dual(self._blocks(), self._tol)
        return self._dual

    # ------------------------------------------------------------------ queries
    def support(self, d: Any) -> float | np.ndarray:
        """Support function ``h_S(d) = sup{d·x : x ∈ S} = h_L((d, 0))``.

        Parameters
        ----------
        d : array_like
            A direction (n,) or a batch (k, n).

        Returns
        -------
        float or ndarray
            ``h_S(d)`` (a float, or (k,) for a batch); ``+inf`` in unbounded directions,
            ``-inf`` for the empty set.

        Raises
        ------
        DimensionMismatchError
            When d does not have n entries (columns).

        Notes
        -----
        One warm-started LP per direction on L's reused model
        (:meth:`Polytope.support` of L: the dense simplex up to 20 lifted variables,
        HiGHS beyond); no projection.
        """
        D, single = as_points("d", d, self.dim)
        vals = np.asarray(self._L.support(self._lift_directions(D)), dtype=float)
        return float(vals[0]) if single else vals

    def support_vector(self, d: Any) -> np.ndarray:
        """A maximiser of ``d·x`` over S: the x part of a maximiser over L.

        Parameters
        ----------
        d : array_like
            A direction (n,) or a batch (k, n).

        Returns
        -------
        ndarray
            A point (n,) of S, or (k, n) for a batch.

        Raises
        ------
        EmptySetError
            When S is empty.
        UnboundedSetError
            When the supremum is infinite.

        Notes
        -----
        Cost as for :meth:`support`.
        """
        D, single = as_points("d", d, self.dim)
        X = np.atleast_2d(self._L.support_vector(self._lift_directions(D)))[:, self._keep]
        return X[0] if single else X

    def violation(self, x: Any) -> float | np.ndarray:
        """Scaled distance to membership ``v(x) = min_z max_i (F_i x + G_i z − g_i)/c_i``.

        Parameters
        ----------
        x : array_like
            A point (n,) or a batch (k, n).

        Returns
        -------
        float or ndarray
            ``v(x)`` per point: <= 0 inside S (negative in the interior), > 0 outside;
            ``+inf`` for every point when S is empty.

        Raises
        ------
        DimensionMismatchError
            When x does not have n entries (columns).

        Notes
        -----
        Rows of L scaled to unit norm (equalities as two rows), ``c_i = max(1, |g_i|)``.
        Solved in the dual form ``max{λ·(F x − g) : Gᵀλ = 0, c·λ = 1, λ >= 0}``, one
        model built once and re-solved warm for each point (an LP with one variable per
        row of L and q + 1 equalities).
        """
        X, single = as_points("x", x, self.dim)
        if self.is_empty:
            out = np.full(X.shape[0], np.inf)
        else:
            lp, Fx, r = self._membership_lp()
            out = np.empty(X.shape[0])
            for i, xi in enumerate(X):
                out[i] = lp.maximize(Fx @ xi - r).value
        return float(out[0]) if single else out

    def contains(self, x: Any, *, tolerance: Tolerance | None = None) -> bool | np.ndarray:
        """Membership ``x ∈ S``, i.e. ``∃z : (x, z) ∈ L``, for a point or each row of a batch.

        Parameters
        ----------
        x : array_like
            A point (n,) or a batch (k, n).
        tolerance : Tolerance, optional
            Policy for this call (default: the set's own).

        Returns
        -------
        bool or ndarray of bool
            One answer per point.

        Raises
        ------
        DimensionMismatchError
            When x does not have n entries (columns).

        Notes
        -----
        A point belongs when some z satisfies every unit row of L within
        ``feasibility · max(1, |g_i|)`` (the margin of :meth:`Polytope.contains`), i.e.
        when :meth:`violation` is at most ``feasibility``.  One warm LP per point
        (see :meth:`violation`), after the one LP of :attr:`is_empty`.
        """
        t = self._tol if tolerance is None else resolve(tolerance)
        v = np.atleast_1d(np.asarray(self.violation(x), dtype=float))
        ok = v <= t.feasibility
        return bool(ok[0]) if np.ndim(x) == 1 else ok

    def __contains__(self, x: Any) -> bool:
        return bool(self.contains(x))

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Tightest axis-aligned box ``(lower, upper)`` containing S.

        Returns
        -------
        lower, upper : ndarray
            Bounds (n,); ±inf in unbounded coordinates.

        Raises
        ------
        EmptySetError
            When S is empty.

        Notes
        -----
        ``h_S(±e_i)``: 2n support LPs over L, cached.
        """
        if self.is_empty:
            raise EmptySetError("bounding_box: the set is empty")
        if self._box is None:
            eye = np.eye(self.dim)
            h = np.asarray(self.support(np.vstack([eye, -eye])), dtype=float)
            self._box = (-h[self.dim:], h[:self.dim])
        return self._box[0].copy(), self._box[1].copy()

    def interior_point(self) -> np.ndarray:
        """A point of the relative interior of S: the x part of L's Chebyshev centre.

        Returns
        -------
        ndarray
            A point (n,) of ``ri S``.

        Raises
        ------
        EmptySetError
            When S is empty.

        Notes
        -----
        A linear map sends the relative interior of a convex set onto the relative
        interior of its image, so the projection of a relative interior point of L
        (:meth:`Polytope.interior_point`, the LPs of L's affine hull and one Chebyshev
        LP) lies in ``ri S``.  No projection.
        """
        if self.is_empty:
            raise EmptySetError("interior_point: the set is empty")
        return self._L.interior_point()[self._keep]

    def __le__(self, other: Any) -> bool:
        """``S <= Q`` for a Polytope Q: ``h_S(a_i) <= b_i`` (feasibility margin) on every
        row of Q's stored inequalities (equalities as two rows), one support LP each."""
        if not isinstance(other, Polytope):
            return NotImplemented
        check_dims("ProjectedPolytope <= Polytope", ("S", self.dim), ("Q", other.dim))
        if self.is_empty:
            return True
        if other.is_empty:
            return False
        A, b, E, e = other.hrep(minimal=False)
        A, b, _ = normalize_rows(np.vstack([A, E, -E]), np.r_[b, e, -e], self._tol)
        if A.shape[0] == 0:
            return True
        h = np.asarray(self.support(A), dtype=float)
        return bool(np.all(h <= b + self._tol.feasibility * np.maximum(1.0, np.abs(b))))

    # ------------------------------------------------------------------ operations
    def intersect(self, other: Polytope | ProjectedPolytope) -> ProjectedPolytope:
        """Intersection ``S ∩ Q`` kept implicit (rows stacked in the lifted space).

        Parameters
        ----------
        other : Polytope or ProjectedPolytope
            Q, a set of the same dimension n.

        Returns
        -------
        ProjectedPolytope
            For a Polytope Q = {x : A x <= b, E x = e}: the projection of
            ``{(x, z) : (x, z) ∈ L', A x <= b, E x = e}`` (the same auxiliary variables);
            for Q = π(L2): the projection of ``{(x, z, z2) : (x, z) ∈ L', (x, z2) ∈ L2'}``
            (L' is L with x first).

        Raises
        ------
        InvalidInputError
            Q of another type.
        DimensionMismatchError
            Q of another dimension.

        Notes
        -----
        Row concatenation, O(rows · N); no LP.
        """
        if not isinstance(other, (Polytope, ProjectedPolytope)):
            raise InvalidInputError("ProjectedPolytope.intersect: other must be a Polytope "
                                    f"or a ProjectedPolytope; got {type(other).__name__}")
        check_dims("ProjectedPolytope.intersect", ("S", self.dim), ("other", other.dim))
        if isinstance(other, Polytope):
            A2, b2, E2, e2 = other.hrep(minimal=False)
            blocks2 = (A2, np.zeros((A2.shape[0], 0)), b2, E2, np.zeros((E2.shape[0], 0)), e2)
        else:
            blocks2 = other._blocks()
        A, b, E, e = intersection_rows(self._blocks(), blocks2)
        L = Polytope.from_hrep(A, b, Aeq=E, beq=e, tolerance=self._tol)
        return ProjectedPolytope(L, range(self.dim), tolerance=self._tol)

    def __and__(self, other: Any) -> ProjectedPolytope:
        if not isinstance(other, (Polytope, ProjectedPolytope)):
            return NotImplemented
        return self.intersect(other)

    __rand__ = __and__

    def preimage(self, M: Any, c: Any = None) -> ProjectedPolytope:
        """The preimage ``{y : M y + c ∈ S}`` kept implicit.

        Parameters
        ----------
        M : array_like
            Matrix (n, n'), n = dim S; any n', no inverse is formed.
        c : array_like, optional
            Offset (n,).

        Returns
        -------
        ProjectedPolytope
            The projection onto y of ``{(y, z) : F (M y + c) + G z <= g, ...}`` (the
            same auxiliary variables).

        Raises
        ------
        InvalidInputError, DimensionMismatchError
            Non-finite data or shapes that do not agree.

        Notes
        -----
        O(rows · n · n'); no LP.
        """
        M = as_matrix("M", M, rows=self.dim)
        c = np.zeros(self.dim) if c is None else as_vector("c", c, size=self.dim)
        F, G, g, Fe, Ge, ge = self._blocks()
        L = Polytope.from_hrep(np.hstack([F @ M, G]), g - F @ c,
                               Aeq=np.hstack([Fe @ M, Ge]), beq=ge - Fe @ c,
                               tolerance=self._tol)
        return ProjectedPolytope(L, range(M.shape[1]), tolerance=self._tol)

    def to_polytope(self, method: str = "auto") -> Polytope:
        """The explicit projection ``π(L)`` as a Polytope (only when asked for).

        Parameters
        ----------
        method : str, optional
            ``"auto"``, ``"lp"``, ``"vertex"`` or ``"fourier-motzkin"``: the method of
            :meth:`Polytope.project` (see :mod:`robustsets.projection`).

        Returns
        -------
        Polytope
            S with its minimal representation.

        Notes
        -----
        The cost is that of the projection of L from R^N to R^n: output-sensitive for
        ``"lp"`` (about one LP per facet and vertex of S, which may number thousands
        beyond three states), a vertex enumeration of L for ``"vertex"``, up to
        ``m²/4`` rows per eliminated coordinate for Fourier–Motzkin.
        """
        return self._L.project(self._keep, method=method)

    def plot(self, ax: Any = None, **style: Any) -> Any:
        """Draw the set (1 to 3 dimensions); returns the matplotlib artist(s).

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

        Raises
        ------
        InvalidInputError
            Dimension above 3 (draw ``ProjectedPolytope(S.lifted, [S.keep[i], S.keep[j]])``).

        Notes
        -----
        Needs the explicit set: :meth:`to_polytope` with ``method="auto"`` (in 2-D the
        shadow-vertex walk of the LP route over L), then :func:`robustsets.plotting.plot`.
        """
        if self.dim > 3:
            raise InvalidInputError(f"plot: a set of dimension {self.dim} cannot be drawn; "
                                    "plot a projection onto 2 or 3 of its coordinates")
        from . import plotting
        return plotting.plot(self.to_polytope(), ax=ax, **style)

    def to_dict(self) -> dict:
        """JSON-ready dictionary of the set.

        Returns
        -------
        dict
            ``{"type": "ProjectedPolytope", "schema_version": 1, "dim": n,
            "keep": [...], "lifted": L.to_dict()}``.

        Notes
        -----
        O(size of L's data); read back by :meth:`from_dict` and :func:`robustsets.load`.
        """
        return {"type": "ProjectedPolytope", "schema_version": SCHEMA_VERSION,
                "dim": self.dim, "keep": [int(i) for i in self._keep],
                "lifted": self._L.to_dict()}

    @classmethod
    def from_dict(cls, d: Any) -> ProjectedPolytope:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            As written by :meth:`to_dict`.

        Returns
        -------
        ProjectedPolytope
            The stored set.

        Raises
        ------
        FileFormatError
            A field is missing or malformed (the message names it).
        """
        from .io import projected_from_dict
        return projected_from_dict(d)

    def __repr__(self) -> str:
        return (f"ProjectedPolytope(dim={self.dim}, lifted_dim={self.lifted_dim}, "
                f"{self.num_rows} rows)")
