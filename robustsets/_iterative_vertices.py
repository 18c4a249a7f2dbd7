"""The output-sensitive H → V route for degenerate H-data: one LP per vertex.

The iterative hull (Lassez/Kerrigan, with the identity map) on a full-dimensional
``{y : A y <= b}``: vertices by LPs until every facet of their hull is certified by a row
of the data, with the cost model that decides when the route is worth trying
(``_LP_COST_SIMPLICES``, ``_dual_simplices``) and the LP-free first vertex by ray shooting
(``_ray_vertex``).  :func:`robustsets.conversion.canonical_from_halfspaces` calls it
before the Qhull dual hull and after a failed check of the dual hull's answer.

Siblings: :mod:`robustsets.conversion` (the conversions and the Qhull/cddlib engines) and
:mod:`robustsets._canonical_form` (the shared primitives).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from ._canonical_form import _axis_reach, _column_scale, _facet_check, _merge_rows, unique_points
from .errors import NumericalError, RobustSetsError
from .lp import LinearProgram
from .tolerance import Tolerance

__all__: list[str] = []


#: Marker returned by :func:`_iterative_facets_vertices` when an LP proved the set unbounded.
_UNBOUNDED: Any = object()


#: Cost model of the H → V route choice (see :func:`_iterative_facets_vertices`), measured on
#: the 2-core reference machine: one LP of the iterative route (with its snapping and
#: bookkeeping, m ≈ 200, r = 6) costs as much as Qhull spends on this many simplices of a
#: triangulated dual hull.
_LP_COST_SIMPLICES = 270.0


def _dual_simplices(d: np.ndarray | float, r: int) -> np.ndarray | float:
    """Predicted simplices Qhull's triangulated dual hull spends on a vertex on ``d`` rows.

    The dual facet of such a vertex has ``d`` points in dimension ``r − 1``; its
    triangulation was measured (random polytopes, r = 4..8, d up to 550) to have about
    ``(d − r + 1)^((r + 2)/5)`` simplices (1 for a simple vertex).
    """
    return np.maximum(np.asarray(d, dtype=float) - r + 1, 1.0) ** ((r + 2) / 5.0)


def _iterative_facets_vertices(A: np.ndarray, b: np.ndarray, center: np.ndarray,
                               tol: Tolerance, budget: bool = True,
                               seed: np.ndarray | None = None) -> Any:
    """Facets and vertices of the full-dimensional ``P = {y : A y <= b}`` by LPs.

    Output-sensitive route for degenerate H-data (vertices lying on many rows), where the
    triangulated dual hull of ``conversion._bounded_facets_vertices`` explodes (a 6-D polytope
    with 17 vertices on ~70 of its 202 rows each gives Qhull 11 133 dual simplices).

    Algorithm (the iterative hull of Lassez/Kerrigan with the identity map): LP vertices
    ``v = argmax{u·y : y ∈ P}`` for ``r + 1`` directions ``u`` spanning ``R^r`` give a
    simplex ``V' ⊆ P``; then, while a facet ``{w·y = β}`` of ``conv(V')`` (Qhull on the few
    points found) is not a row of ``A y <= b``, one LP ``max w·y`` over P finds a vertex
    beyond it.  A facet is *certified* when some row is tight (slack ≤ ``tol.lp_residual``
    · (1 + max|b|)) at every vertex of the facet's simplex and has the facet's normal
    (``1 − w·a_i <= tol.lp_residual``).  When every facet is certified,
    ``conv(V') = ∩ {certified rows} ⊇ P ⊇ conv(V')``, so ``P = conv(V')`` with no further
    LP.  Each LP optimum is snapped to the vertex its tight rows define (least squares,
    rank r required), so the output points are exact vertices.  Within one round, facets
    already beyond a vertex found in that round get no LP; every LP on a facet that
    fails certification yields a new vertex, so the cost is about
    ``#vertices + r`` LPs plus one small hull per round.

    Route rule (``budget=True``): the route is tried only if ``r >= 4`` and a vertex on
    all ``m`` rows would cost the dual hull more than one LP
    (``_dual_simplices(m, r) >= _LP_COST_SIMPLICES``).  It then stops and returns None
    (the dual hull takes over) as soon as its work — ``_LP_COST_SIMPLICES`` per LP plus
    the simplices of its own hulls — exceeds the dual hull's predicted work on the
    vertices found so far, ``Σ_v _dual_simplices(d_v, r)`` (``d_v`` = rows tight at v);
    checked after the first vertex with an 8-fold margin (one sample) and after the
    initial simplex and every LP thereafter.  Since the found vertices are a subset of all
    vertices, a bail-out wastes at most about the dual hull's own cost: simple polytopes
    (d_v = r; 200 random facets in 6-D have ~18 000 vertices) leave after one LP, while
    the 17-vertex case above runs ~20 LPs instead of the 11 133-simplex hull.

    ``seed`` (k, r): points of P to start from instead of the ray-shooting vertex (the
    dual hull's vertices when its answer failed the after-the-fact check); each is
    snapped to the vertex its tight rows define, and a seed point that is not a vertex
    (tight rows of rank < r) makes the route decline.

    Returns ``(A_facets, b_facets, V)``, ``_UNBOUNDED`` when an LP is unbounded, or None
    (rule declined, budget exceeded, or the answer could not be certified: snapping
    failed, a valid facet matched no row, Qhull or the LP solver failed) so that the
    dual hull or cddlib decides.  Cost O((k + r) · LP(m, r) + rounds · hull(k)) for k
    vertices.
    """
    m, r = A.shape
    if budget and (r < 4 or float(_dual_simplices(m, r)) < _LP_COST_SIMPLICES):
        return None
    # equilibrated coordinates z = (y − center) / S (as for the dual hull): thin or badly
    # scaled sets become round, so the tightness and rank tests below are meaningful
    A_in, b_in = A, b
    S = _axis_reach(A, b - A @ center)
    A = A * S
    norms = np.linalg.norm(A, axis=1)
    A, b = A / norms[:, None], (b - A_in @ center) / norms
    thr = tol.lp_residual * (1.0 + float(np.max(np.abs(b))))
    lp: LinearProgram | None = None
    V: list[np.ndarray] = []
    T: list[np.ndarray] = []
    seen: dict[bytes, int] = {}
    spent = 0.0
    found = 0.0

    def vertex(u: np.ndarray | None, x0: np.ndarray | None = None) -> int | None | Any:
        """Index in V of the snapped LP vertex maximising u (u None: the point x0, or the
        vertex reached from the interior point by ray shooting; no LP), _UNBOUNDED, or
        None."""
        nonlocal spent, found, lp
        if u is None:
            x = _ray_vertex(A, b, thr, tol) if x0 is None else x0
            if x is None:
                return None
        else:
            spent += _LP_COST_SIMPLICES
            try:
                if lp is None:
                    lp = LinearProgram(A, b, tolerance=tol)
                res = lp.maximize(u)
            except RobustSetsError:
                return None
            if res.status == "unbounded":
                return _UNBOUNDED
            if res.x is None:
                return None
            x = res.x
        tight = b - A @ x <= thr
        # snap: least-squares point of the tight rows, one correction step from x with
        # the (unit-row) Gram matrix; rank r required (eigenvalues ≥ (tol.rank·σ_max)²)
        At = A[tight]
        G = At.T @ At
        w = np.linalg.eigvalsh(G)
        if w[0] <= tol.rank**2 * w[-1]:
            return None
        y = x + np.linalg.solve(G, At.T @ (b[tight] - At @ x))
        slack = b - A @ y
        if float(np.min(slack)) < -thr:
            return None
        tight = slack <= thr
        key = np.packbits(tight).tobytes()
        if key in seen:
            return seen[key]
        seen[key] = len(V)
        V.append(y)
        T.append(tight)
        found += float(_dual_simplices(int(tight.sum()), r))
        return len(V) - 1

    # initial simplex: each direction is normal (in equilibrated coordinates) to the
    # affine hull of the vertices found so far
    if seed is not None:
        for x0 in (seed - center) / S:
            if vertex(None, x0) is None:
                return None
    else:
        if vertex(None) is None:
            return None
        if budget and _LP_COST_SIMPLICES > 8.0 * found:
            return None
    for _ in range(r + 1 - len(V)):
        Z = np.array(V) - V[0]
        _, s, vt = np.linalg.svd(Z, full_matrices=True)
        k = int(np.sum(s > tol.rank * float(s[0]))) if s.size and s[0] > 0 else 0
        u = vt[k]
        for sign in (1.0, -1.0):
            j = vertex(sign * u)
            if j is None or j is _UNBOUNDED:
                return j
            if abs(float(u @ (V[j] - V[0]))) > thr:
                break
        else:
            return None  # P is flat along u although it has an interior point
    while True:
        X = np.array(V)
        t = _column_scale(X)
        try:
            hull = ConvexHull(X / t)
        except QhullError:
            return None
        spent += hull.simplices.shape[0]
        N = hull.equations[:, :-1] / t
        norms = np.linalg.norm(N, axis=1)
        N = N / norms[:, None]
        off = -hull.equations[:, -1] / norms
        TT = np.array(T)
        match = TT[hull.simplices].all(axis=1) & (N @ A.T >= 1.0 - tol.lp_residual)
        open_ = np.flatnonzero(~match.any(axis=1))
        if open_.size == 0:
            break
        beyond = np.zeros(N.shape[0], dtype=bool)
        for f in open_:
            if beyond[f]:
                continue  # a vertex found in this round already lies beyond it
            if budget and spent > found:
                return None
            n0 = len(V)
            j = vertex(N[f])
            if j is None or j is _UNBOUNDED:
                return j
            if len(V) == n0 or float(V[j] @ N[f]) <= off[f] + thr:
                return None  # a valid facet of P that matched no row: not certified
            beyond |= N @ V[j] > off + thr
    rows = np.unique(np.argmax(np.where(match, N @ A.T, -np.inf), axis=1))
    Asub, bsub = _merge_rows(A_in[rows], b_in[rows], tol)
    Y = unique_points(center + X * S, tol)
    try:  # the caller's after-the-fact check, here so that a failure falls back
        _facet_check(Asub, bsub, Y, np.zeros((0, r)), r, tol, "iterative vertex enumeration")
    except NumericalError:
        return None
    return Asub, bsub, Y


def _ray_vertex(A: np.ndarray, b: np.ndarray, thr: float, tol: Tolerance
                ) -> np.ndarray | None:
    """A vertex of ``{z : A z <= b}`` (b > 0, so 0 is interior) without an LP.

    Ray shooting with a growing active set: move from 0 along a direction in the null
    space of the rows already hit until a new row is hit (ratio test); each step raises
    the rank of the active rows, so at most r steps of O(m r) reach a vertex.  Returns
    None when a direction leaves the set both ways (unbounded; the caller decides).
    """
    m, r = A.shape
    x = np.zeros(r)
    d = np.eye(r)[0]
    for _ in range(r):
        for sign in (1.0, -1.0):
            Ad = A @ (sign * d)
            up = Ad > tol.zero
            if up.any():
                step = float(np.min((b[up] - A[up] @ x) / Ad[up]))
                x = x + max(step, 0.0) * sign * d
                break
        else:
            return None
        At = A[b - A @ x <= thr]
        _, s, vt = np.linalg.svd(At, full_matrices=True)
        k = int(np.sum(s > tol.rank * float(s[0])))
        if k >= r:
            return x
        d = vt[k]
    return None
