r"""LP-only facts of H-polyhedra: affine hull, emptiness, Chebyshev ball, minimal H-rep.

Everything here works on the inequalities of ``P = {x : A x <= b, Aeq x = beq}`` with
linear programs and never enumerates vertices, so its cost is polynomial in the number
of rows m and the dimension n (an LP of m rows in n variables is the unit).  The
:class:`~robustsets.polytope.Polytope` methods ``is_empty``, ``affine_dim``,
``is_fulldim``, ``chebyshev_center``, ``interior_point`` and the minimal H-rep
(``P.A``, ``P.b``, ``P.hrep(minimal=True)``) of a set known by inequalities call these
functions and cache their results.

Affine hull (:func:`reduce_halfspaces`)
---------------------------------------
The explicit equalities are eliminated through an orthonormal basis ``Z`` of the null
space of ``Aeq``: ``x = x_p + Z y``.  One LP in the reduced coordinates,

.. math::  \max\ t \quad \text{s.t.}\quad \bar a_i\cdot y + t\, w_i \le \bar b_i,\ t \le 1,

with unit rows ``ā_i`` and weights ``w_i = 1 + |b_i| + |a_i·x_p|`` (the scale of the
feasibility tolerance of :meth:`Polytope.contains`), decides: ``t < −feasibility``: empty;
``t > feasibility``: full-dimensional in the reduced space (the optimal ``y`` is an
interior point); otherwise the set is flat, its implicit equalities are found (cddlib's
``matrix_canonicalize_linearity``, LP-based), added to the equalities, and the step is
repeated in the smaller space (at most n repetitions; in practice one LP in total for a
full-dimensional set).

Minimal H-rep (:func:`minimal_hrep`)
------------------------------------
In hull coordinates ``P = {y : Ā y <= b̄}`` is full-dimensional with an interior point
``c``.  Rows equal after normalisation are merged (one sort); then every remaining row is
classified in three stages (:func:`redundant_rows`):

1. *Ray shooting*: from ``c`` along each row normal ``ā_i`` the first hyperplane hit,
   if it is hit alone (every other row has slack above the certification threshold
   there), is a facet (the hit point has a neighbourhood in that hyperplane inside P).
   A row that is nowhere tight on P is never hit first, so all rows take part.  One
   product ``Ā Āᵀ``, O(m² r).
2. *Support screen* on the rows not certified: ``h_P(ā_i) = max{ā_i·y : y ∈ P}`` by
   warm-started LPs on one reused model of P, solved together
   (:meth:`~robustsets.lp.LinearProgram.maximize_batch`).  A row with ``h_P(ā_i) < b̄_i − ε_i`` is
   nowhere tight, hence redundant, and all such rows can be dropped together (a point
   of the reduced set outside P would leave P through a row that is tight somewhere
   on P).
3. The rows left (touching P but not certified: weakly redundant rows, or facets that
   no normal ray reaches alone) get the plain test: ``max ā_i·y`` over the other rows
   kept and ``ā_i·y <= b̄_i + 1``; a maximum ``<= b̄_i + ε_i`` means redundant.

The cost is one warm LP per row not certified by its ray plus one cold LP per row that
reached stage 3 — no vertex enumeration; when most rows are facets (random rows: all
but a few), it is a handful of LPs.  The plain reference,
:func:`redundant_rows_reference`, removes rows one at a time, each by one cold LP over
all rows still kept; the tests compare the two and the vertex route.  (Clarkson's
output-sensitive algorithm, whose LPs have only the facets found so far as rows, was
tried first: its cold LPs cost about 2 ms each on the dense simplex, against a fraction
of that for a warm solve of the screen.)

The redundancy threshold ``ε_i = Tolerance.feasibility · max(1, |b̄_i|)`` is the
tolerance of :meth:`Polytope.contains`: a row removed as redundant is violated by no
point of the remaining set by more than ``contains`` accepts.  Weakly redundant rows
(touching P in a face of dimension < r − 1) are removed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cdd
import numpy as np

from ._canonical_form import _cdd_matrix, _merge_rows, _orthonormal_null, normalize_rows
from .errors import InvalidInputError, NumericalError
from .lp import LinearProgram
from .tolerance import Tolerance

__all__ = ["HullReduction", "reduce_halfspaces", "relative_interior", "chebyshev_ball",
           "minimal_hrep", "redundant_rows", "redundant_rows_reference",
           "prefer_vertex_route", "VERTEX_ROUTE_MAX_SIZE", "CENTER_CHORD_FRACTION",
           "CENTER_MAX_ROWS"]

#: Rule for the minimal H-rep of an H-set (:func:`prefer_vertex_route`): the vertex route
#: (the Qhull dual hull of :mod:`robustsets.conversion`, which also yields the vertices)
#: is taken when ``m^⌊r/2⌋`` — the upper-bound-theorem order of the number of vertices
#: of m facets in r dimensions — is at most this.  Measured on the 2-core machine under
#: load (random rows, best of 3, ms, LP route vs vertex route): r = 3, m = 75: 45 vs 0.7;
#: r = 4, m = 100: 102 vs 1.5; r = 5, m = 125: 179 vs 9.7; r = 6, m = 24: 18 vs 2.1;
#: r = 6, m = 150: 226 vs 223; r = 7, m = 28: 45 vs 3.4; r = 8, m = 32: 57 vs 166 (and
#: the vertex route's is_empty at r = 12, m = 48: 20 s).  Many redundant rows make the LP
#: route slower (each row its ray does not certify costs an LP).
VERTEX_ROUTE_MAX_SIZE = 50_000


#: Rule of the LP-free interior point of :func:`reduce_halfspaces`: a set given without
#: equalities takes the origin as its interior point, with no LP, when the origin's
#: weighted depth ``min_i b_i / w_i`` exceeds ``Tolerance.feasibility`` (so the set is
#: non-empty and full-dimensional) and the origin is *well placed*: along every unit row
#: normal ``a_i`` it is at least this fraction of the chord of P through it away from row
#: i, ``b_i >= CENTER_CHORD_FRACTION · (b_i + d_i)`` with ``d_i`` the distance from the
#: origin to the boundary along ``−a_i`` (``d_i = inf``, an unbounded chord, means the LP
#: decides).  The bound keeps the polar dual points ``a_i / b_i`` of the dual hull
#: (:mod:`robustsets.conversion`) and the ray shooting of :func:`redundant_rows` as well
#: conditioned as from the LP's centre; the value only trades that margin against how
#: often the LP is skipped.  Cost of the test: one m × m Gram product, O(m² n).
CENTER_CHORD_FRACTION = 0.1
#: the LP-free interior point is tried only up to this many rows (the Gram product).
#: Measured (2-core machine, random rows, ms, test vs the LP): n = 4: m = 50/100/150/250:
#: 0.07/0.10/0.16/1.5 vs 0.56/0.52/0.56/0.64; n = 10: 0.07/0.13/0.24/8.0 vs
#: 0.81/0.79/0.80/0.90; n = 20: 0.07/0.11/0.38/1.8 vs 1.07/1.62/2.12/11.2; m = 1000:
#: 27 vs 0.8 (n = 4), 23 vs 18 (n = 20)
CENTER_MAX_ROWS = 160


def _origin_well_placed(A: np.ndarray, b: np.ndarray, weight: np.ndarray,
                        tolerance: Tolerance) -> float | None:
    """Weighted depth of the origin in ``{y : A y <= b}`` (unit rows) when the rule of
    :data:`CENTER_CHORD_FRACTION` accepts it as the interior point, else None."""
    m = A.shape[0]
    if m == 0 or m > CENTER_MAX_ROWS:
        return None
    depth = float(np.min(b / weight))
    if not depth > tolerance.feasibility:
        return None
    G = A @ A.T  # moving along −a_i, row j approaches at rate −G_ij
    with np.errstate(divide="ignore"):
        back = np.where(G < -tolerance.zero, b[None, :] / np.where(G < 0, -G, 1.0), np.inf)
    d = back.min(axis=1)
    if np.all(b >= CENTER_CHORD_FRACTION * (b + d)):
        return depth
    return None


def prefer_vertex_route(m: int, r: int) -> bool:
    """Whether the minimal H-rep of m rows in r dimensions is cheaper by the vertex route.

    Parameters
    ----------
    m : int
        Number of inequalities (in hull coordinates).
    r : int
        Affine dimension.

    Returns
    -------
    bool
        ``m ** (r // 2) <= VERTEX_ROUTE_MAX_SIZE`` (see that constant for the
        measurements).
    """
    return float(m) ** (r // 2) <= VERTEX_ROUTE_MAX_SIZE


@dataclass(frozen=True)
class HullReduction:
    """``P = {x_p + Z y : Ā y <= b̄}`` with ``aff(P) = {x : E x = e}`` (from H-data by LPs).

    Attributes
    ----------
    n : int
        Ambient dimension.
    empty : bool
        Whether P is empty (the other fields are then placeholders).
    E, e : ndarray
        Affine hull ``E x = e``, orthonormal rows, shape (n − r, n).
    origin : ndarray
        ``x_p`` (n,), a point of the affine hull.
    basis : ndarray
        ``Z`` (n, r), orthonormal columns spanning the hull's direction space.
    A, b : ndarray
        Unit rows ``Ā`` (m', r) and right-hand sides ``b̄`` in hull coordinates
        (rows that vanish in the hull are dropped).
    weight : ndarray
        Tolerance scale of each row (m',), see the module docstring.
    center : ndarray
        An interior point ``c`` (r,) of ``{y : Ā y <= b̄}``.
    depth : float
        The weighted depth ``t`` of ``c`` (> 0).
    lp_center : bool
        Whether ``c`` is the LP's most interior point (False: the origin taken without
        an LP, :data:`CENTER_CHORD_FRACTION`).
    """

    n: int
    empty: bool
    E: np.ndarray
    e: np.ndarray
    origin: np.ndarray
    basis: np.ndarray
    A: np.ndarray
    b: np.ndarray
    weight: np.ndarray
    center: np.ndarray
    depth: float
    lp_center: bool = True

    @property
    def affine_dim(self) -> int:
        """Dimension r of the affine hull (−1 when empty)."""
        return -1 if self.empty else self.basis.shape[1]

    @staticmethod
    def empty_set(n: int) -> HullReduction:
        """The reduction of the empty subset of R^n.

        Parameters
        ----------
        n : int
            Ambient dimension.

        Returns
        -------
        HullReduction
            ``empty=True`` with zero-size fields.
        """
        z = np.zeros((0, n))
        return HullReduction(n, True, z, np.zeros(0), np.zeros(n), np.zeros((n, 0)),
                             np.zeros((0, 0)), np.zeros(0), np.zeros(0), np.zeros(0), -np.inf)


def relative_interior(A: np.ndarray, b: np.ndarray, tolerance: Tolerance,
                      weight: np.ndarray | None = None) -> tuple[np.ndarray | None, float]:
    r"""Most interior point of ``{y : A y <= b}`` in the weighted-slack sense; one LP.

    Parameters
    ----------
    A : ndarray
        Unit rows (m, r).
    b : ndarray
        Right-hand sides (m,).
    tolerance : Tolerance
        The policy (``feasibility`` decides emptiness).
    weight : ndarray, optional
        Row weights ``w_i`` (m,); default ``1 + |b_i|``.

    Returns
    -------
    point : ndarray or None
        The maximiser ``y`` (r,), None when the set is empty.
    depth : float
        The optimal ``t`` (``-inf`` when empty).

    Notes
    -----
    Solves :math:`\max t` s.t. :math:`A y + t w \le b,\ t \le 1`.  ``t < −feasibility``
    means empty, ``t > feasibility`` full-dimensional, anything between flat (implicit
    equalities), consistent with :meth:`~robustsets.polytope.Polytope.contains`.
    Cost: one LP of m rows in r + 1 variables.
    """
    m, r = A.shape
    if m == 0:
        return np.zeros(r), 1.0
    w = 1.0 + np.abs(b) if weight is None else weight
    lp = LinearProgram(np.hstack([A, w[:, None]]), b,
                       lower=np.r_[np.full(r, -np.inf), -np.inf],
                       upper=np.r_[np.full(r, np.inf), 1.0], tolerance=tolerance)
    res = lp.maximize(np.r_[np.zeros(r), 1.0])
    if res.x is None or res.value < -tolerance.feasibility:
        return None, -np.inf
    return res.x[:r], float(res.value)


def _implicit_equalities(A: np.ndarray, b: np.ndarray) -> list[int]:
    """Rows of ``A y <= b`` that hold with equality on the whole set (cddlib, LP-based)."""
    if A.shape[0] == 0:
        return []
    mat = _cdd_matrix(np.hstack([b[:, None], -A]), rep_type=cdd.RepType.INEQUALITY)
    lin, _ = cdd.matrix_canonicalize_linearity(mat)
    return sorted(int(i) for i in lin)


def reduce_halfspaces(A: np.ndarray, b: np.ndarray, Aeq: np.ndarray, beq: np.ndarray,
                      tolerance: Tolerance, center: str = "auto") -> HullReduction:
    """Affine hull, emptiness and an interior point of ``{x : A x <= b, Aeq x = beq}``.

    Parameters
    ----------
    A, b : ndarray
        Inequalities (m, n) and (m,).
    Aeq, beq : ndarray
        Equalities (p, n) and (p,); p may be 0.
    tolerance : Tolerance
        The policy (feasibility, rank and zero thresholds).
    center : {"auto", "lp"}
        How the interior point is found: ``"auto"`` takes the origin without an LP when
        the rule of :data:`CENTER_CHORD_FRACTION` accepts it (no equalities, the origin
        deep enough inside), else the LP; ``"lp"`` always solves the LP (the reference).

    Returns
    -------
    HullReduction
        The set in the coordinates of its affine hull (see the module docstring).

    Raises
    ------
    NumericalError
        When the set has no interior within the tolerance but no implicit equality is
        found (nearly degenerate data).

    Notes
    -----
    Cost: O(m² n) and no LP when the origin is accepted as the interior point (``center
    = "auto"``, rule of :data:`CENTER_CHORD_FRACTION`); otherwise one SVD of ``Aeq``
    (O(p n²)) and one LP of m rows in n + 1 variables for a full-dimensional set; a flat
    set adds one cddlib linearity detection and one LP per reduction step.  No vertex
    enumeration.
    """
    if center not in ("auto", "lp"):
        raise InvalidInputError(f"reduce_halfspaces: center must be 'auto' or 'lp', "
                                f"got {center!r}")
    n = A.shape[1]
    A, b, bad = normalize_rows(A, b, tolerance)
    if bad:
        return HullReduction.empty_set(n)
    if Aeq.shape[0] == 0 and center == "auto":
        weight = 1.0 + np.abs(b)
        depth0 = _origin_well_placed(A, b, weight, tolerance)
        if depth0 is not None:
            z = np.zeros((0, n))
            return HullReduction(n, False, z, np.zeros(0), np.zeros(n), np.eye(n), A, b,
                                 weight, np.zeros(n), depth0, lp_center=False)
    while True:
        # eliminate equalities: x = xp + Z y
        if Aeq.shape[0]:
            rows, Z = _orthonormal_null(Aeq, tolerance)
            xp, *_ = np.linalg.lstsq(Aeq, beq, rcond=None)
            res = float(np.max(np.abs(Aeq @ xp - beq)))
            if res > tolerance.feasibility * (1.0 + float(np.max(np.abs(beq)))) * 1e3:
                return HullReduction.empty_set(n)
        else:
            rows, Z, xp = np.zeros((0, n)), np.eye(n), np.zeros(n)
        r = Z.shape[1]
        shift = A @ xp
        # tolerance scale of each row: the magnitudes that were subtracted, not the
        # (possibly cancelled) difference
        weight = 1.0 + np.abs(b) + np.abs(shift)
        Ar = A @ Z
        br = b - shift
        norms = np.linalg.norm(Ar, axis=1)
        flat = norms <= tolerance.zero
        if np.any(br[flat] < -tolerance.feasibility * weight[flat]):
            return HullReduction.empty_set(n)
        keep = ~flat
        Ar, br, weight = Ar[keep] / norms[keep, None], br[keep] / norms[keep], \
            weight[keep] / norms[keep]
        E = rows
        if r == 0:
            return HullReduction(n, False, E, E @ xp, xp, Z, Ar, br, weight, np.zeros(0), 0.0)
        point, depth = relative_interior(Ar, br, tolerance, weight)
        if point is None:
            return HullReduction.empty_set(n)
        if depth > tolerance.feasibility:
            break
        # zero depth: find implicit equalities and repeat in the smaller space
        lin = _implicit_equalities(Ar, br)
        if not lin:
            if depth > 0.0:  # thinner than the tolerance, yet with an interior: keep it
                break
            raise NumericalError(
                f"halfspace conversion: the set has no interior (relative depth {depth:.2e})"
                " but no implicit equality was found (nearly degenerate data)")
        Aeq = np.vstack([Aeq, (Ar[lin] @ Z.T)])
        beq = np.r_[beq, br[lin] + Ar[lin] @ (Z.T @ xp)]
    return HullReduction(n, False, E, E @ xp, xp, Z, Ar, br, weight, point, float(depth))


def chebyshev_ball(red: HullReduction, tolerance: Tolerance) -> tuple[np.ndarray, float]:
    r"""Center and radius of the largest Euclidean ball in P, relative to its affine hull.

    Parameters
    ----------
    red : HullReduction
        A non-empty reduction (:func:`reduce_halfspaces`).
    tolerance : Tolerance
        The policy.

    Returns
    -------
    center : ndarray
        A point (n,) of the relative interior of P.
    radius : float
        The relative Chebyshev radius; ``inf`` when P contains balls of every radius.

    Raises
    ------
    NumericalError
        When the LP finds no ball in a non-empty set.

    Notes
    -----
    One LP in hull coordinates (``Z`` is orthonormal, so the ball is Euclidean):
    :math:`\max \rho` s.t. :math:`\bar a_i\cdot y + \rho \le \bar b_i`, :math:`\rho \ge 0`.
    When it is unbounded (radius ``inf``, an unbounded P) a second LP with
    :math:`\rho \le 1 + \max_i |\bar b_i|` returns a point of P that is the centre of a
    ball of that radius (MPT3's convention: a point of the set, radius ``inf``).
    """
    r = red.basis.shape[1]
    if r == 0:
        return red.origin.copy(), 0.0
    Ay, by = red.A, red.b
    if Ay.shape[0] == 0:  # the whole (affine) space
        return red.origin.copy(), float("inf")
    G = np.hstack([Ay, np.ones((Ay.shape[0], 1))])
    lp = LinearProgram(G, by, lower=np.r_[np.full(r, -np.inf), 0.0], tolerance=tolerance)
    res = lp.maximize(np.r_[np.zeros(r), 1.0])
    radius: float
    if res.status == "unbounded":
        cap = 1.0 + float(np.max(np.abs(by)))
        res = LinearProgram(G, by, lower=np.r_[np.full(r, -np.inf), 0.0],
                            upper=np.r_[np.full(r, np.inf), cap],
                            tolerance=tolerance).maximize(np.r_[np.zeros(r), 1.0])
        radius = float("inf")
    elif res.x is not None:
        radius = float(res.x[r])
    if res.x is None:
        raise NumericalError("chebyshev_center: the LP found no ball in a non-empty set")
    return red.origin + red.basis @ res.x[:r], radius


def _certify_threshold(b: np.ndarray, tolerance: Tolerance) -> float:
    """Slack above which a row counts as strictly satisfied in a ray-shooting hit."""
    return tolerance.lp_residual * (1.0 + float(np.max(np.abs(b), initial=0.0)))


def _first_hit(A: np.ndarray, slack: np.ndarray, d: np.ndarray, rows: np.ndarray,
               thr: float) -> int | None:
    """Row of ``rows`` hit first by the ray ``c + t d`` (``slack = b − A c > 0``), if alone.

    Returns None when no row is hit (unbounded ray) or another row's slack at the hit
    point is within ``thr`` (a tie)."""
    Ad = A[rows] @ d
    up = Ad > 0
    if not up.any():
        return None
    t = np.where(up, slack[rows] / np.where(up, Ad, 1.0), np.inf)
    k = int(np.argmin(t))
    s_at = slack[rows] - t[k] * Ad
    s_at[k] = np.inf
    if float(np.min(s_at)) <= thr:
        return None
    return int(rows[k])


def redundant_rows_reference(A: np.ndarray, b: np.ndarray, tolerance: Tolerance
                             ) -> np.ndarray:
    r"""Boolean mask of rows of ``{y : A y <= b}`` that are redundant (plain method).

    Parameters
    ----------
    A, b : ndarray
        Unit rows (m, r) and right-hand sides (m,) of a non-empty set.
    tolerance : Tolerance
        ``feasibility`` sets the threshold ``ε_i`` (module docstring).

    Returns
    -------
    ndarray
        Mask (m,), True for rows removed.  The kept rows describe the same set; among
        rows equal after normalisation the first is kept.

    Notes
    -----
    Rows in order; row i is removed when :math:`\max\{a_i\cdot y : a_j\cdot y \le b_j
    \ (j \ne i \text{ kept}),\ a_i\cdot y \le b_i + 1\} \le b_i + ε_i`.  One fresh LP of
    up to m rows per row: O(m · LP(m, r)).  The reference for :func:`redundant_rows`.
    """
    m = A.shape[0]
    removed = np.zeros(m, dtype=bool)
    for i in range(m):
        others = ~removed
        others[i] = False
        G = np.vstack([A[others], A[i]])
        h = np.r_[b[others], b[i] + 1.0]
        res = LinearProgram(G, h, tolerance=tolerance).maximize(A[i])
        if res.x is not None and res.value <= b[i] + tolerance.feasibility * max(1.0, abs(b[i])):
            removed[i] = True
    return removed


def redundant_rows(A: np.ndarray, b: np.ndarray, center: np.ndarray, tolerance: Tolerance
                   ) -> np.ndarray:
    """Boolean mask of redundant rows of a full-dimensional ``{y : A y <= b}``.

    Parameters
    ----------
    A, b : ndarray
        Unit rows (m, r) and right-hand sides (m,), no two rows equal.
    center : ndarray
        An interior point (r,): ``b − A c > 0``.
    tolerance : Tolerance
        ``feasibility`` sets the redundancy threshold, ``lp_residual`` the slack that
        certifies a ray-shooting hit.

    Returns
    -------
    ndarray
        Mask (m,), True for redundant rows.

    Notes
    -----
    Three stages (module docstring): ray shooting along every row normal (O(m² r),
    certifies facets), the support screen on the rows not certified (warm-started LPs
    on one reused model: a row that is nowhere tight, ``h_P(a_i) < b_i − ε_i``, is
    redundant, and all such rows can go at once), and the plain test of
    :func:`redundant_rows_reference` for the rows neither stage decided (one LP each;
    few in practice, weakly redundant rows among them).
    """
    m, r = A.shape
    eps = tolerance.feasibility * np.maximum(1.0, np.abs(b))
    removed = np.zeros(m, dtype=bool)
    facet = np.zeros(m, dtype=bool)
    # ray shooting along every row normal: a row hit first and alone is a facet (a row
    # that is nowhere tight on P is never hit first, so all rows take part)
    slack = b - A @ center
    thr = _certify_threshold(b, tolerance)
    G = A @ A.T
    with np.errstate(divide="ignore", invalid="ignore"):
        T = np.where(G > 0, slack[None, :] / np.where(G > 0, G, 1.0), np.inf)
    first = np.argmin(T, axis=1)
    tmin = T[np.arange(m), first]
    S_at = slack[None, :] - tmin[:, None] * G
    S_at[np.arange(m), first] = np.inf
    alone = np.min(S_at, axis=1, initial=np.inf) > thr
    facet[first[alone]] = True
    # support screen on the rows not certified: nowhere tight means redundant
    open_rows = np.flatnonzero(~facet)
    if open_rows.size:
        model = LinearProgram(A, b, tolerance=tolerance)
        results = model.maximize_batch(A[open_rows])
        for i, res in zip(open_rows.tolist(), results, strict=True):
            if res.x is not None and res.value < b[i] - eps[i]:
                removed[i] = True
    # the plain test for the rows left (touching P, not certified)
    for j in open_rows.tolist():
        if removed[j]:
            continue
        others = ~removed
        others[j] = False
        Gj = np.vstack([A[others], A[j]])
        hj = np.r_[b[others], b[j] + 1.0]
        res = LinearProgram(Gj, hj, tolerance=tolerance).maximize(A[j])
        if res.x is not None and res.value <= b[j] + eps[j]:
            removed[j] = True
    return removed


def minimal_hrep(red: HullReduction, tolerance: Tolerance) -> tuple[np.ndarray, ...]:
    """Minimal ``(A, b, Aeq, beq)`` of a non-empty P from its :class:`HullReduction`.

    Parameters
    ----------
    red : HullReduction
        A non-empty reduction.
    tolerance : Tolerance
        The policy.

    Returns
    -------
    tuple of ndarray
        ``(A, b, Aeq, beq)``: the facet rows (unit norm, orthogonal to the rows of
        ``Aeq``), and the affine hull ``Aeq x = beq`` with orthonormal rows — the same
        form as the canonical form of :mod:`robustsets.conversion`, up to row order.

    Notes
    -----
    Duplicate rows merged (one sort, O(m log m · r)), then :func:`redundant_rows` in hull
    coordinates, then the rows lifted back, ``a = ā Zᵀ``, ``β = b̄ + a·x_p``.  LPs only.
    The ray shooting of :func:`redundant_rows` starts from the LP's most interior point
    (one LP when the reduction took the origin without one: from a less central point
    fewer rays certify their facet alone, and each row left costs an LP — measured at
    n = 12, 48 random rows: 12.1 ms from the origin, 7.6 ms + 0.9 ms for the LP).
    """
    n = red.n
    Ay, by = red.A, red.b
    if Ay.shape[0]:
        center = red.center
        if not red.lp_center:
            point, _ = relative_interior(Ay, by, tolerance, red.weight)
            center = red.center if point is None else point
        Ay, by = _merge_rows(Ay, by, tolerance)
        removed = redundant_rows(Ay, by, center, tolerance)
        Ay, by = Ay[~removed], by[~removed]
    Afull = Ay @ red.basis.T if Ay.shape[0] else np.zeros((0, n))
    bfull = by + Afull @ red.origin
    Afull, bfull, _ = normalize_rows(Afull, bfull, tolerance, ref=1.0)
    return Afull, bfull, red.E.copy(), red.e.copy()
