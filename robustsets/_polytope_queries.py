"""Queries of :class:`~robustsets.polytope.Polytope` (a mixin): support function,
membership, volume, Chebyshev ball, bounding box.

On H-data every query here is LPs (or a product) on the stored inequalities; vertices
are used when they are known, and enumerated only by :meth:`volume` of a general
polytope and in the rare fallback of :meth:`support` described there.  Batches of
directions are solved together (:meth:`robustsets.lp.LinearProgram.maximize_batch`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .conversion import normalize_rows
from .errors import EmptySetError, NumericalError, UnboundedSetError
from .hrep import chebyshev_ball, prefer_vertex_route
from .lp import LinearProgram
from .tolerance import Tolerance
from .validation import as_points, tolerance_argument

if TYPE_CHECKING:
    from .polytope import Polytope

__all__ = ["PolytopeQueries"]


class PolytopeQueries:
    """Support, membership, volume, Chebyshev ball and bounding box of a Polytope."""

    __slots__ = ()

    def support(self, d: Any) -> float | np.ndarray:
        """Support function ``h_P(d) = sup{d·x : x ∈ P}``.

        Parameters
        ----------
        d : array_like
            A direction (n,) or a batch of directions (m, n).

        Returns
        -------
        float or ndarray
            ``h_P(d)``, or an (m,) array for a batch; ``+inf`` in unbounded directions,
            ``-inf`` for the empty set.

        Raises
        ------
        DimensionMismatchError
            When d does not have n entries (columns).

        Notes
        -----
        Points known (given, or a cached V-rep): one product, O(m k n).  Otherwise LPs
        on a reused model of the inequalities, no vertex enumeration: emptiness first
        (:attr:`is_empty`: no LP when the origin is a well-placed interior point, see
        :data:`robustsets.hrep.CENTER_CHORD_FRACTION`, else one LP), then the k
        directions by :meth:`robustsets.lp.LinearProgram.maximize_batch` — from
        :data:`robustsets.lp.BATCH_MIN` directions on solved together by the vectorised
        dense simplex (a screen of the cached optimal bases, then batched pivots: O(1)
        numpy calls per pivot for all directions), fewer one warm-started LP each.
        Measured (2-core machine under load, random 4n × n sets, fresh Polytope, 20
        directions, 10th percentile): 0.9 / 1.1 / 2.0 / 9 ms at n = 2 / 4 / 8 / 20,
        against 2.0 / 2.9–3.3 / 6.7–11 / 18–38 ms with one LP per direction and an LP
        for emptiness.
        An infinite value
        is kept only when a recession direction that satisfies the rows strictly is found
        (one more LP per such direction); otherwise — facets nearly parallel beyond the
        LP tolerances — small sets (:func:`robustsets.hrep.prefer_vertex_route`) are
        decided by their vertices.
        """
        P = _me(self)
        D, single = as_points("d", d, P._n)
        vals = P._support_batch(D)
        return float(vals[0]) if single else vals

    def _support_batch(self, D: np.ndarray) -> np.ndarray:
        P = _me(self)
        gens = P._points_rays()
        if gens is not None:
            if P.is_empty:
                return np.full(D.shape[0], -np.inf)
            V, R = gens
            vals = np.max(D @ V.T, axis=1)
            if R.shape[0]:
                unb = np.max(D @ R.T, axis=1) > P._tol.zero
                vals = np.where(unb, np.inf, vals)
            return vals
        if P.is_empty:
            return np.full(D.shape[0], -np.inf)
        out = np.array([r.value for r in P._solver().maximize_batch(D)], dtype=float)
        unb = out == np.inf
        m = P._hraw[0].shape[0]  # type: ignore[index]
        if unb.any() and prefer_vertex_route(m, P._n) and not P._rays_certified(D[unb]):
            # the LP solver's "unbounded" is not backed by a ray that satisfies the rows
            # strictly (a set thinner than the LP tolerances, e.g. nearly parallel
            # facets): where vertex enumeration is cheap (the rule of the minimal
            # H-rep), the exact route decides; beyond it the LP's answer stands
            c = P._canonical()
            out = np.max(D @ c.V.T, axis=1)
            if c.R.shape[0]:
                out = np.where(np.max(D @ c.R.T, axis=1) > P._tol.zero, np.inf, out)
        return out

    def _rays_certified(self, D: np.ndarray) -> bool:
        """Whether each direction d of D has a recession direction r of P with d·r > 0.

        ``max{d·r : A r <= 0, Aeq r = 0, −1 <= r <= 1}`` on unit rows, solved with the
        ``zero`` threshold as feasibility tolerance (so a ray violating a row by the
        feasibility tolerance, the signature of nearly parallel facets, is refused);
        certified when the maximum exceeds ``lp_residual`` and the ray violates no row by
        more than ``zero``.  One warm LP per direction.
        """
        P = _me(self)
        A, b, Aeq, beq = P._hraw  # type: ignore[misc]
        A, _, _ = normalize_rows(A, b, P._tol)
        Aeq, _, _ = normalize_rows(Aeq, beq, P._tol)
        strict = P._tol.replace(feasibility=P._tol.zero)
        cone = LinearProgram(A, np.zeros(A.shape[0]), Aeq, np.zeros(Aeq.shape[0]),
                             lower=-np.ones(P._n), upper=np.ones(P._n),
                             tolerance=strict, n=P._n)
        for d in D:
            res = cone.maximize(d)
            if res.x is None or res.value <= P._tol.lp_residual:
                return False
            # HiGHS answers within its own feasibility tolerance: re-check the ray
            viol = max(float(np.max(A @ res.x, initial=0.0)),
                       float(np.max(np.abs(Aeq @ res.x), initial=0.0)))
            if viol > P._tol.zero:
                return False
        return True

    def support_vector(self, d: Any) -> np.ndarray:
        """A maximiser of ``d·x`` over P.

        Parameters
        ----------
        d : array_like
            A direction (n,) or a batch (m, n).

        Returns
        -------
        ndarray
            A point (n,) of P, or (m, n) for a batch.

        Raises
        ------
        EmptySetError
            When P is empty.
        UnboundedSetError
            When the supremum is infinite.

        Notes
        -----
        Cost and route as for :meth:`support` (the same batched LPs on H-data).
        """
        P = _me(self)
        D, single = as_points("d", d, P._n)
        P._require_nonempty("support_vector")
        out = np.empty_like(D)
        gens = P._points_rays()
        if gens is not None:
            V, R = gens
            if R.shape[0] and np.any(np.max(D @ R.T, axis=1) > P._tol.zero):
                raise UnboundedSetError("support_vector: the set is unbounded in direction d")
            out[:] = V[np.argmax(D @ V.T, axis=1)]
        else:
            for i, res in enumerate(P._solver().maximize_batch(D)):
                if res.status == "unbounded":
                    raise UnboundedSetError("support_vector: the set is unbounded in direction d")
                if res.status == "infeasible":
                    raise EmptySetError("support_vector: the set is empty")
                out[i] = res.x
        return out[0] if single else out

    def contains(self, x: Any, *, tolerance: Tolerance | None = None,
                 tol: Tolerance | None = None) -> bool | np.ndarray:
        """Membership ``x ∈ P`` for a point or each row of a batch.

        Parameters
        ----------
        x : array_like
            A point (n,) or a batch (k, n).
        tolerance : Tolerance, optional
            Policy for this call (default: the set's own).
        tol : Tolerance, optional
            Deprecated spelling of ``tolerance``.

        Returns
        -------
        bool or ndarray
            Membership, or a (k,) bool array for a batch.

        Raises
        ------
        DimensionMismatchError
            When x does not have n entries (columns).

        Notes
        -----
        A point belongs when every normalised inequality holds within
        ``feasibility · max(1, |b_i|)`` and every equality within the same amount.
        O(k m n) on the stored inequalities, no LP; a set known only by points takes
        its facets first (one facet enumeration, cached).
        """
        P = _me(self)
        t = tolerance_argument("Polytope.contains", tolerance, tol=tol)
        X, single = as_points("x", x, P._n)
        t = P._tol if t is None else t
        if P.is_empty:
            res = np.zeros(X.shape[0], dtype=bool)
            return bool(res[0]) if single else res
        if P._hraw is not None:
            A, b, Aeq, beq = P._hraw
            A, b, _ = normalize_rows(A, b, t)
        else:
            c = P._canonical()
            A, b, Aeq, beq = c.A, c.b, c.E, c.e
        ok = np.all(A @ X.T - b[:, None] <= t.feasibility * np.maximum(1.0, np.abs(b))[:, None],
                    axis=0)
        if Aeq.shape[0]:
            En, en, _ = normalize_rows(Aeq, beq, t)
            ok &= np.all(np.abs(En @ X.T - en[:, None])
                         <= t.feasibility * np.maximum(1.0, np.abs(en))[:, None], axis=0)
        return bool(ok[0]) if single else ok

    def __contains__(self, x: Any) -> bool:
        P = _me(self)
        return bool(P.contains(x))

    def volume(self) -> float:
        """n-dimensional Lebesgue measure; 0 for lower-dimensional or empty sets.

        Returns
        -------
        float
            ``vol(P)``.

        Raises
        ------
        UnboundedSetError
            For unbounded polyhedra.
        NumericalError
            When Qhull fails.

        Notes
        -----
        Parallelotopes ``{x : l <= N x <= u}`` (boxes among them; 2n facets in opposite
        pairs) in closed form, ``prod(u − l) / |det N|``, O(n³) after the LP minimal
        form (no vertices); other polytopes by Qhull from the vertices (vertex
        enumeration of an H-set).
        """
        P = _me(self)
        if P.is_empty or not P.is_fulldim:
            return 0.0
        P._require_bounded("volume")
        if P._n == 1:
            lo, hi = P.bounding_box()
            return float(hi[0] - lo[0])
        A, b = P._minimal_h()[:2]
        par = _parallelotope_volume(A, b, P._tol)
        if par is not None:
            return par
        c = P._canonical()
        from scipy.spatial import ConvexHull, QhullError
        try:
            return float(ConvexHull(c.V).volume)
        except QhullError as exc:
            raise NumericalError(f"volume: Qhull failed on the {c.V.shape[0]} vertices "
                                 f"({str(exc).splitlines()[0]})") from None

    def chebyshev_center(self) -> tuple[np.ndarray, float]:
        """Center and radius of the largest Euclidean ball inside P.

        Returns
        -------
        center : ndarray
            A point (n,) of the relative interior of P.
        radius : float
            The (relative) Chebyshev radius; ``inf`` for a set that contains balls of
            every radius (the center is then still a point of P).

        Raises
        ------
        EmptySetError
            When P is empty.

        Notes
        -----
        For a lower-dimensional P the ball is taken inside the affine hull.  One LP on
        the inequalities in hull coordinates (two when the radius is infinite), after
        the LPs of :attr:`affine_dim` (:func:`robustsets.hrep.chebyshev_ball`); no vertex
        enumeration for an H-set.
        """
        P = _me(self)
        P._require_nonempty("chebyshev_center")
        return chebyshev_ball(P._reduction(), P._tol)

    def interior_point(self) -> np.ndarray:
        """A point of the relative interior (the Chebyshev center).

        Returns
        -------
        ndarray
            A point (n,) of P, in its relative interior.

        Raises
        ------
        EmptySetError
            When P is empty.

        Notes
        -----
        Cost of :meth:`chebyshev_center`.
        """
        P = _me(self)
        return P.chebyshev_center()[0]

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Tightest axis-aligned box containing P.

        Returns
        -------
        lower, upper : ndarray
            Bounds (n,); ±inf in unbounded coordinates.

        Raises
        ------
        EmptySetError
            When P is empty.

        Notes
        -----
        ``h_P(±e_i)``: 2n support evaluations (:meth:`support`: batched LPs on the
        inequalities, or one product with known points), cached.
        """
        P = _me(self)
        P._require_nonempty("bounding_box")
        if P._box is None:
            eye = np.eye(P._n)
            h = P._support_batch(np.vstack([eye, -eye]))
            P._box = (-h[P._n:], h[: P._n])
        return P._box[0].copy(), P._box[1].copy()


def _me(obj: PolytopeQueries) -> Polytope:
    """The receiver as the Polytope it is (the mixin has one subclass)."""
    return cast("Polytope", obj)


def _parallelotope_volume(A: np.ndarray, b: np.ndarray, tol: Tolerance) -> float | None:
    """Volume of ``{x : A x <= b}`` when its 2n unit rows come in opposite pairs, else None."""
    n = A.shape[1]
    if A.shape[0] != 2 * n:
        return None
    G = A @ A.T
    partner = np.argmin(G, axis=1)
    if not np.allclose(G[np.arange(2 * n), partner], -1.0, atol=tol.redundancy * 1e3):
        return None
    first = np.flatnonzero(np.arange(2 * n) < partner)
    if first.size != n or not np.array_equal(np.sort(np.r_[first, partner[first]]),
                                             np.arange(2 * n)):
        return None
    N = A[first]
    det = abs(float(np.linalg.det(N)))
    if det <= tol.rank:
        return None
    widths = b[first] + b[partner[first]]
    return float(np.prod(widths) / det)
