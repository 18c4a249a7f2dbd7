r"""The outer ε-approximation of the mRPI set as a zonotope (any dimension).

For ``x+ = A x + w``, ``w ∈ W = c_W ⊕ G_W B_∞`` a zonotope, every partial sum
``F_s = ⊕_{i<s} A^i W`` is a zonotope with generators ``[G_W, A G_W, ..., A^{s−1} G_W]``,
so the set ``(1 − α)^{-1} F_s`` of Raković, Kerrigan, Kouramas & Mayne (2005), *Invariant
approximations of the minimal robust positively invariant set*, IEEE TAC 50(3), is a
zonotope too.  Nothing is enumerated: α(s) and the error bound are support functions
(closed form ``h_{A^s W}(a) = ‖G_Wᵀ (A^s)ᵀ a‖_1``), evaluated on the 2·C(p, n−1) facet
normals of W only (2n for a box).  :func:`robustsets.invariance.mrpi` calls this with
``representation="zonotope"``.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidInputError, NotConvergedError
from ..tolerance import Tolerance
from ..zonotope import MAX_FACET_CANDIDATES, Zonotope
from ._common import krylov_basis
from ._progress import ProgressBar
from .results import MRPIResult

__all__ = ["mrpi_zonotope", "tail_bound"]


def tail_bound(A: np.ndarray, G: np.ndarray, start: int) -> float:
    r"""Rigorous bound on ``Σ_{i>=start} max_{ξ∈B_∞} ‖A^i G ξ‖_∞``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        A Schur matrix.
    G : ndarray, shape (n, p)
        Generators of a centred zonotope ``G B_∞``.
    start : int
        First index of the tail.

    Returns
    -------
    float
        ``(ν_start + ... + ν_{start+k−1}) / (1 − γ)`` with ``ν_i = ‖A^i G‖_∞`` (max
        absolute row sum: the ∞-norm radius of ``A^i G B_∞``) and k the least power with
        ``γ = ‖A^k‖_∞ < 1``; valid because ``ν_{i+k} <= γ ν_i``.

    Raises
    ------
    NotConvergedError
        No k <= 100000 with ``‖A^k‖_∞ < 1`` (A is not Schur).

    Notes
    -----
    O((start + k) n² p).
    """
    n = A.shape[0]
    P = np.eye(n)
    k = 0
    while True:
        k += 1
        P = A @ P
        gamma = float(np.max(np.sum(np.abs(P), axis=1)))
        if gamma < 1.0:
            break
        if k > 100000:
            raise NotConvergedError("tail_bound: no k with ‖A^k‖_∞ < 1 (A is not Schur)")
    X = np.linalg.matrix_power(A, start) @ G
    total = 0.0
    for _ in range(k):
        total += float(np.max(np.abs(X).sum(axis=1)))
        X = A @ X
    return total / (1.0 - gamma)


def mrpi_zonotope(A: np.ndarray, W: Zonotope, eps: float, *, max_iter: int,
                  order: float | None, rho: float, tolerance: Tolerance, progress: bool
                  ) -> tuple[Zonotope, MRPIResult]:
    r"""Zonotopic outer ε-approximation of F_∞ (see :func:`robustsets.mrpi`).

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Schur matrix (checked by the caller).
    W : Zonotope
        The disturbance set.
    eps : float
        ε > 0.
    max_iter : int
        Cap on s.
    order : float or None
        Replace the result by an RPI zonotope of at most ``order · n`` generators
        (Notes: facet scaling or the containment LP); None keeps the exact
        ``(1 − α)^{-1} F_s``.
    rho : float
        Spectral radius of A (for messages).
    tolerance : Tolerance
        Tolerance policy.
    progress : bool
        Draw a progress bar on stderr.

    Returns
    -------
    tuple
        ``(F, MRPIResult)``.

    Raises
    ------
    NotConvergedError
        No admissible s <= max_iter, or (with ``order``) neither reduction route gives
        an RPI zonotope of that order.
    InvalidInputError
        W has too many generators for its facet normals to be listed.

    Notes
    -----
    Write ``W = c_W + W_0``, ``W_0 = G B_∞`` (symmetric, 0 ∈ W_0), ``c = (I − A)^{-1} c_W``
    and let K be the smallest A-invariant subspace containing range(G) (orthonormal
    basis Q, dimension r).  If G does not span K (a flat W, e.g. one disturbance input in
    a 2-state loop), W_0 is enlarged to ``W_0' = W_0 ⊕ δ Q B_∞`` with
    ``δ = (ε/2) / T``, T the :func:`tail_bound` of ``Σ_i ‖A^i Q‖_∞``: then
    ``F_∞(W_0) ⊆ F_∞(W_0') ⊆ F_∞(W_0) ⊕ (ε/2) B_∞`` and the rest runs with ε/2.  In K
    coordinates W_0' is full-dimensional with facets ``{a_i·y <= b_i}``, ``b_i > 0``, and

        α(s) = max_i ‖G'ᵀ (A^s)ᵀ a_i‖_1 / b_i,      M(s) = max_j Σ_{k<s} ‖e_jᵀ A^k G'‖_1,

    (the least α with ``A^s W_0' ⊆ α W_0'``, and ``max_j h_{F_s}(±e_j)``).  The first s
    with ``α(s)/(1 − α(s)) · M(s) <= ε`` gives ``F = c + (1 − α)^{-1} F_s(W_0')``, which
    is RPI and satisfies ``F_∞ ⊆ F ⊆ F_∞ ⊕ ε B_∞`` (Raković et al. 2005, Thm 2 and
    its corollary, applied to W_0').  F has ``s · p'`` generators.

    *Reduction* (``order``): two routes to an RPI zonotope of at most ``order · n``
    generators; the one with the smaller bounding box is returned.

    1. Facet scaling: ``F' = reduce(F, order) ⊇ F`` (Girard; if A does not contract it
       on every facet, the PCA reduction), then the least ``λ >= 1`` with
       ``A (λ F'_0) ⊕ W_0 ⊆ λ F'_0`` on the facets ``(a_i, b_i)`` of ``F'_0 = F' − c``:
       ``λ = max_i h_{W_0}(a_i) / (b_i − h_{F'_0}(Aᵀ a_i))``.  It exists only when
       ``h_{F'_0}(Aᵀ a_i) < b_i`` on every facet (A contracts F'), and needs the facets
       of F' (low dimension only).  It fails on lightly damped loops (the chain of
       masses under LQR at every order tried, 1–4).
    2. Head and LP tail, :func:`~robustsets.invariance.zonotope_rpi_lp.rpi_zonotope`
       with ``head="auto"``: ``Z = c ⊕ F_j(W_0) ⊕ T``, T an RPI zonotope of
       ``A^j W_0`` from the containment LP on the modal polygon template (A
       diagonalisable; ``order`` at least the minimal template's ``p_min / n``, about
       1.2–1.8 on the chain).  Any dimension; certified ``Z ⊆ F_∞ ⊕ r B_∞`` with r
       the tail's ∞-radius.

    Both results are RPI and contain F_∞, but the requested ε-bound no longer holds in
    general: ``error_bound`` is r for route 2 (status ``"converged"`` only if
    ``r <= ε``, else ``"approximation"``) and inf for route 1; the message names the
    route.  If neither route succeeds, NotConvergedError gives both reasons.

    Cost: per s one product ``a_i ↦ (A^s)ᵀ a_i`` for the q facet normals of W_0'
    (O(q r p')) and one for the n rows of the error bound (O(n r p')); the set itself
    costs O(s n p').  No LP and no vertex.
    """
    tol = tolerance
    n = A.shape[0]
    if order is not None and not order >= 1.0:
        raise InvalidInputError(f"mrpi: order must be >= 1 (at most order·n generators); "
                                f"got {order!r}")
    c_w = W.center
    c_inf = np.linalg.solve(np.eye(n) - A, c_w)
    from .._zonotope_geometry import merge_parallel
    G = merge_parallel(W.generators, tol)
    if G.shape[1] == 0:
        F = Zonotope(c_inf, np.zeros((n, 0)), tolerance=tol)
        res = MRPIResult(set=F, inner=F, s=0, alpha=0.0, block=0, epsilon=eps,
                         error_bound=0.0, center=c_inf, subspace_dim=0, iterations=0,
                         converged=True, status="converged",
                         message="W is a point; F_inf = {(I - A)^-1 w}",
                         alpha_history=np.zeros(0), bound_history=np.zeros(0),
                         representation="zonotope")
        return F, res
    Q, _ = krylov_basis(A, G, tol)
    r = Q.shape[1]
    Ar = Q.T @ A @ Q
    Gr = Q.T @ G
    sv = np.linalg.svd(Gr, compute_uv=False)
    eps_run = eps
    inflation = 0.0
    infl_bound = 0.0
    if sv.size < r or sv[min(r, sv.size) - 1] <= tol.rank * 1e3 * sv[0]:
        T = tail_bound(Ar, np.eye(r), 0) * float(np.max(np.abs(Q).sum(axis=1)))
        eps_run = 0.5 * eps
        inflation = eps_run / T
        infl_bound = inflation * T
        Gr = np.hstack([Gr, inflation * np.eye(r)])
    p = Gr.shape[1]
    count = math.comb(p, r - 1) if r >= 2 else 0
    if count > MAX_FACET_CANDIDATES:
        raise InvalidInputError(
            f"mrpi: W has {p} generators in dimension {r} ({count} facet candidates, "
            f"limit {MAX_FACET_CANDIDATES}); pass W.reduce(order) (an outer W gives an "
            "outer, still RPI, answer) or use representation='polytope'")
    W0r = Zonotope(np.zeros(r), Gr, tolerance=tol).to_polytope()
    Nf, bf = W0r.hrep(minimal=False)[:2]
    Gfull = Q @ Gr                                         # (n, p) generators in R^n
    alphas: list[float] = []
    bounds: list[float] = []
    Ps = Gr.copy()                                          # Ar^s Gr
    Mrow = np.zeros(n)                                      # Σ_{k<s} |e_j^T A^k G'|_1
    found: tuple[int, float, float] | None = None
    with ProgressBar(max_iter, progress, "mrpi") as bar:
        for s in range(1, max_iter + 1):
            Mrow += np.abs(Q @ Ps).sum(axis=1)
            Ps = Ar @ Ps
            a = float(np.max(np.abs(Nf @ Ps).sum(axis=1) / bf))
            Mstar = float(np.max(Mrow))
            bound = a / (1.0 - a) * Mstar if a < 1.0 else np.inf
            alphas.append(a)
            bounds.append(bound)
            bar.update(s, f"alpha={a:.3e}")
            if a < 1.0 and bound <= eps_run:
                found = (s, a, bound)
                break
    if found is None:
        raise NotConvergedError(
            f"mrpi: no s <= max_iter = {max_iter} with α(s)/(1-α(s))·M(s) <= ε = {eps:g} "
            f"(ρ(A) = {rho:.6g}; last α = {alphas[-1]:.3e}); raise max_iter or ε",
            last_iterate=None,
            diagnostics={"alpha_history": np.array(alphas), "bound_history": np.array(bounds)})
    s, a, bound = found
    blocks = [Gfull]
    X = Gfull
    for _ in range(1, s):
        X = A @ X
        blocks.append(X)
    Gs = np.hstack(blocks)
    F = Zonotope(c_inf, Gs / (1.0 - a), tolerance=tol)
    Gin = np.hstack([np.linalg.matrix_power(A, k) @ G for k in range(s)])
    inner = Zonotope(c_inf, Gin, tolerance=tol)
    total = bound + infl_bound
    msg = f"A^{s} W ⊆ {a:.3e} W; certified error {total:.3e} <= {eps:g}"
    if inflation:
        msg += f" (flat W enlarged by {inflation:.3e}·B_inf in its reachable subspace)"
    status = "converged"
    if order is not None:
        F, how, total = _reduced_rpi(A, F, Zonotope(c_w, G, tolerance=tol), order, tol)
        status = "converged" if total <= eps else "approximation"
        how_far = ("distance to F_inf not certified, error_bound = inf"
                   if total == np.inf else f"certified distance to F_inf {total:.3e}")
        msg = (f"{msg}; then replaced by an RPI zonotope of {F.num_generators} generators "
               f"(order {order:g}, {how}): RPI and contains F_inf, "
               + ("within ε" if total <= eps else "but the ε-bound no longer holds")
               + f" ({how_far})")
    res = MRPIResult(set=F, inner=inner, s=s, alpha=a, block=1, epsilon=eps,
                     error_bound=total, center=c_inf, subspace_dim=r, iterations=len(alphas),
                     converged=True, status=status, message=msg,
                     alpha_history=np.array(alphas), bound_history=np.array(bounds),
                     representation="zonotope")
    return F, res


def _box_size(Z: Zonotope) -> float:
    """``Σ_j h_{Z−c}(e_j)``: the sum of the bounding-box half-widths (O(n p))."""
    return float(np.abs(Z.generators).sum())


def _reduced_rpi(A: np.ndarray, F: Zonotope, W: Zonotope, order: float,
                 tol: Tolerance) -> tuple[Zonotope, str, float]:
    """The smaller (by bounding-box width) of the two order-``order`` RPI routes.

    Facet scaling of the reduced F (:func:`_reduce_rpi`, distance to F_∞ not
    certified) and head + LP tail
    (:func:`~robustsets.invariance.zonotope_rpi_lp.rpi_zonotope` with ``head="auto"``,
    certified distance); each may fail (A does not contract the reduction; the modal
    template needs a larger order; A not diagonalisable).  Returns the set, a note
    naming the route and the certified distance to F_∞ (inf if none).
    """
    from .zonotope_rpi_lp import rpi_zonotope
    found: list[tuple[Zonotope, str, float]] = []
    reasons: list[str] = []
    try:
        found.append((_reduce_rpi(A, F, W.generators, order, tol),
                      "facet scaling of the reduced F", float("inf")))
    except (NotConvergedError, InvalidInputError) as exc:
        reasons.append(str(exc))
    try:
        Z, res = rpi_zonotope(A, W, order=order, head="auto", tolerance=tol,
                              return_diagnostics=True)
        found.append((Z, f"F_{res.head} and a containment-LP tail", res.error_bound))
    except (NotConvergedError, InvalidInputError) as exc:
        reasons.append(str(exc))
    if not found:
        raise NotConvergedError(
            f"mrpi: no RPI zonotope of order {order:g} was found: " + "; ".join(reasons))
    return min(found, key=lambda z: _box_size(z[0]))


def _reduce_rpi(A: np.ndarray, F: Zonotope, G: np.ndarray, order: float,
                tol: Tolerance) -> Zonotope:
    """``c + λ·(reduce(F) − c)``, the least λ >= 1 that makes it RPI (module notes).

    Girard's reduction is tried first, then the PCA one; the first whose facets are all
    strictly contracted by A is scaled and returned.
    """
    for method in ("girard", "pca"):
        R = F.reduce(order, method=method)
        c = R.center
        R0 = Zonotope(np.zeros(F.dim), R.generators, tolerance=tol)
        try:
            P = R0.to_polytope()
        except InvalidInputError:
            raise InvalidInputError(
                f"mrpi: the reduced set (order {order}) has too many facets to check its "
                "invariance; use a smaller order (order=1 gives a parallelotope)") from None
        Af, bf = P.hrep(minimal=False)[:2]
        hw = np.abs(Af @ G).sum(axis=1)
        denom = bf - np.asarray(R0.support(Af @ A), dtype=float)
        if np.any(denom <= tol.feasibility * np.maximum(1.0, np.abs(bf))):
            continue
        lam = max(1.0, float(np.max(hw / denom)) * (1.0 + tol.feasibility))
        return Zonotope(c, lam * R.generators, tolerance=tol)
    raise NotConvergedError(
        f"mrpi: A does not contract the order-{order} reductions (Girard, PCA) of F on "
        "every facet, so no scaling of them is RPI; use a larger order or order=None")
