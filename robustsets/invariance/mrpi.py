"""Minimal robust positively invariant (mRPI) set: outer ε-approximation and bounds.

For ``x+ = A x + w, w ∈ W`` with A Schur and W a polytope, the mRPI set is
``F_∞ = ⊕_{i≥0} A^i W`` (the closure of the reachable set from 0; Kolmanovsky & Gilbert
1998, [78] of the dissertation).  Chapter 4 uses it as the attractor of the closed loop
``A_K = A + B K`` (the target-set condition ``F_∞ ⊆ X_t`` of Section 4.4), chapter 5 as
the starting set (5.3)/(5.27) of the MRIA iteration.
"""

from __future__ import annotations

from typing import Any, Literal, overload

import numpy as np

from .._zonotope_geometry import parallelotope
from ..errors import InvalidInputError, NotConvergedError
from ..polytope import Polytope
from ..tolerance import Tolerance, resolve
from ..validation import as_square, check_choice, check_dims, tolerance_argument
from ..zonotope import Zonotope
from ._common import check_positive, check_set, krylov_basis, matrix_powers, require_schur
from ._progress import ProgressBar
from ._vertex_ops import (
    affine_frame,
    hull_facets,
    hull_points,
    minkowski_vertices,
    series_vertices,
)
from .mrpi_zonotope import mrpi_zonotope
from .results import MRPIResult

__all__ = ["mrpi", "mrpi_inner", "mrpi_bounds", "minkowski_series", "MRPI_REPRESENTATIONS",
           "AUTO_POLYTOPE_MAX_DIM"]


def _prepare(op: str, A: Any, W: Any, tol: Tolerance):
    A = as_square("A", A)
    n = A.shape[0]
    check_set(op, "W", W, n)
    rho = require_schur(op, "A", A)
    VW = W.vertices
    w_c = VW.mean(axis=0)                       # a point of the relative interior of W
    V0 = VW - w_c                               # W0 = W − w_c, 0 ∈ relint W0
    c_inf = np.linalg.solve(np.eye(n) - A, w_c)  # Σ_i A^i w_c
    return A, n, rho, V0, c_inf


def minkowski_series(A: Any, W: Polytope, s: int, *, tolerance: Tolerance | None = None,
                     tol: Tolerance | None = None) -> Polytope:
    """``F_s = ⊕_{i=0}^{s−1} A^i W``, the set reachable from 0 in s steps of x+ = A x + w.

    Parameters
    ----------
    A : (n, n) array
        Any matrix (stability is not needed for a finite sum).
    W : Polytope
        Bounded non-empty set in R^n.
    s : int
        Number of terms, s >= 0 (s = 0 gives {0}).
    tolerance : Tolerance, optional
        Tolerance policy.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    Polytope
        F_s, by its vertices.

    Raises
    ------
    InvalidInputError
        s < 0, or bad A / W.

    Notes
    -----
    Zonotopic W (a point, a segment, a centrally symmetric polygon) in a planar space:
    all ``A^i g_j`` are collected and the boundary is walked once, O(s m log(s m)).
    Otherwise the terms are added one at a time on vertices, each sum pruned by a hull:
    O(s · k_F · k_W) plus s hulls.
    """
    t = resolve(tolerance_argument("minkowski_series", tolerance, tol=tol))
    A = as_square("A", A)
    n = A.shape[0]
    check_set("minkowski_series", "W", W, n)
    s = int(s)
    if s < 0:
        from ..errors import InvalidInputError
        raise InvalidInputError(f"minkowski_series: s must be >= 0; got {s}")
    if s == 0:
        return Polytope.point(np.zeros(n))
    return Polytope.from_vrep(series_vertices(matrix_powers(A, s), W.vertices, t), tolerance=t)


def mrpi_inner(A: Any, W: Polytope, s: int, *, tolerance: Tolerance | None = None,
               tol: Tolerance | None = None) -> Polytope:
    """Inner approximation ``F_s ⊕ {A^s c} ⊆ F_∞`` with ``c = (I − A)^{-1} w_c``.

    ``w_c`` is the vertex mean of W (a point of W), so ``c ∈ F_∞`` and
    ``F_∞ = F_s ⊕ A^s F_∞ ⊇ F_s ⊕ {A^s c}``.  When 0 ∈ W, ``F_s`` itself is also inside
    F_∞.  The sets increase to F_∞ in the Hausdorff metric as s → ∞.

    Parameters
    ----------
    A : (n, n) array
        Schur matrix.
    W : Polytope
        Bounded non-empty disturbance set.
    s : int
        Number of terms (s <= 0 gives the point c).
    tolerance : Tolerance, optional
        Tolerance policy.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    Polytope
        ``F_s(W − w_c) + c`` (vertices).

    Raises
    ------
    UnstableSystemError
        ρ(A) >= 1.

    Notes
    -----
    Cost as :func:`minkowski_series`.
    """
    t = resolve(tolerance_argument("mrpi_inner", tolerance, tol=tol))
    A, n, _, V0, c_inf = _prepare("mrpi_inner", A, W, t)
    s = int(s)
    if s <= 0:
        return Polytope.point(c_inf)
    V = series_vertices(matrix_powers(A, s), V0, t)
    return Polytope.from_vrep(V + c_inf, tolerance=t)


def mrpi_bounds(A: Any, W: Polytope, s: int, *, tolerance: Tolerance | None = None,
                tol: Tolerance | None = None) -> tuple[Polytope, Polytope, float]:
    """Kolmanovsky–Gilbert style sandwich ``inner ⊆ F_∞ ⊆ outer = inner ⊕ r·B_∞``.

    Returns ``(inner, outer, r)`` with inner from :func:`mrpi_inner` and

        F_∞ = F_s ⊕ A^s F_∞,   A^s F_∞ = A^s c ⊕ ⊕_{i≥s} A^i W_0,   W_0 = W − w_c,

    so ``A^s F_∞ ⊆ A^s c ⊕ r B_∞`` with ``r = Σ_{i≥s} ν_i``, ``ν_i = max_{w∈W_0}‖A^i w‖_∞``.
    The tail is bounded rigorously: with the least k such that ``γ = ‖A^k‖_∞ < 1``
    (it exists because A is Schur), ``ν_{i+k} <= γ ν_i``, hence
    ``r <= (ν_s + ... + ν_{s+k−1}) / (1 − γ)``.

    Parameters
    ----------
    A : (n, n) array
        Schur matrix.
    W : Polytope
        Bounded non-empty disturbance set.
    s : int
        Number of exact terms.
    tolerance : Tolerance, optional
        Tolerance policy.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    tuple
        ``(inner, outer, r)``: two Polytopes and the tail radius.

    Raises
    ------
    UnstableSystemError
        ρ(A) >= 1.

    Notes
    -----
    Cost: s + k matrix powers and one Minkowski sum with a box (2^n vertices).
    """
    t = resolve(tolerance_argument("mrpi_bounds", tolerance, tol=tol))
    A, n, _, V0, c_inf = _prepare("mrpi_bounds", A, W, t)
    s = max(int(s), 0)
    inner = mrpi_inner(A, W, s, tolerance=t)
    P = np.eye(n)
    k = 0
    while True:
        k += 1
        P = A @ P
        gamma = float(np.max(np.sum(np.abs(P), axis=1)))
        if gamma < 1.0:
            break
        if k > 100000:  # pragma: no cover - ρ(A) < 1 guarantees termination
            raise NotConvergedError("mrpi_bounds: no k with ‖A^k‖_∞ < 1 found")
    pw = matrix_powers(A, k, start=np.linalg.matrix_power(A, s))
    nu = np.max(np.abs(np.einsum("kij,vj->kvi", pw, V0)), axis=(1, 2))
    r = float(np.sum(nu) / (1.0 - gamma))
    corners = np.array(np.meshgrid(*[[-r, r]] * n, indexing="ij")).reshape(n, -1).T
    outer = Polytope.from_vrep(minkowski_vertices(inner.vertices, corners, t), tolerance=t)
    return inner, outer, r


MRPI_REPRESENTATIONS = ("auto", "polytope", "zonotope")

#: ``representation="auto"`` keeps the exact Polytope route up to this dimension
#: (measured: the polytope route costs 8 ms at n = 2 but 2.7 s at n = 3 for a box W,
#: > 40 s at n = 4; the zonotope route stays below 10 ms up to n = 10; see the module
#: :mod:`bench.scaling_invariance_bench`)
AUTO_POLYTOPE_MAX_DIM = 2


def _zonotope_of(W: Any, tol: Tolerance) -> Zonotope | None:
    """W as a Zonotope when it is one, or a box/parallelotope known by H-data (no
    conversion is triggered); else None."""
    if isinstance(W, Zonotope):
        return W
    if isinstance(W, Polytope) and W.has_hrep:
        A, b, Aeq, _ = W.hrep(minimal=False)
        if Aeq.shape[0] == 0 and parallelotope(A, b, tol) is not None:
            return Zonotope.from_polytope(W, tolerance=tol)
    return None


@overload
def mrpi(A: Any, W: Any, epsilon: float = ..., *, representation: Literal["polytope"],
         order: None = ..., max_iter: int = ..., tolerance: Tolerance | None = ...,
         progress: bool = ..., return_diagnostics: Literal[False] = ...,
         tol: Tolerance | None = ...) -> Polytope: ...


@overload
def mrpi(A: Any, W: Any, epsilon: float = ..., *, representation: Literal["polytope"],
         order: None = ..., max_iter: int = ..., tolerance: Tolerance | None = ...,
         progress: bool = ..., return_diagnostics: Literal[True],
         tol: Tolerance | None = ...) -> tuple[Polytope, MRPIResult]: ...


@overload
def mrpi(A: Any, W: Any, epsilon: float = ..., *, representation: Literal["zonotope"],
         order: float | None = ..., max_iter: int = ..., tolerance: Tolerance | None = ...,
         progress: bool = ..., return_diagnostics: Literal[False] = ...,
         tol: Tolerance | None = ...) -> Zonotope: ...


@overload
def mrpi(A: Any, W: Any, epsilon: float = ..., *, representation: Literal["zonotope"],
         order: float | None = ..., max_iter: int = ..., tolerance: Tolerance | None = ...,
         progress: bool = ..., return_diagnostics: Literal[True],
         tol: Tolerance | None = ...) -> tuple[Zonotope, MRPIResult]: ...


@overload
def mrpi(A: Any, W: Any, epsilon: float = ..., *, representation: str = ...,
         order: float | None = ..., max_iter: int = ..., tolerance: Tolerance | None = ...,
         progress: bool = ..., return_diagnostics: Literal[False] = ...,
         tol: Tolerance | None = ...) -> Polytope | Zonotope: ...


@overload
def mrpi(A: Any, W: Any, epsilon: float = ..., *, representation: str = ...,
         order: float | None = ..., max_iter: int = ..., tolerance: Tolerance | None = ...,
         progress: bool = ..., return_diagnostics: Literal[True],
         tol: Tolerance | None = ...) -> tuple[Polytope | Zonotope, MRPIResult]: ...


def mrpi(A: Any, W: Any, epsilon: float = 1e-4, *, representation: str = "auto",
         order: float | None = None, max_iter: int = 100000,
         tolerance: Tolerance | None = None, progress: bool = False,
         return_diagnostics: bool = False, tol: Tolerance | None = None
         ) -> Polytope | Zonotope | tuple[Polytope | Zonotope, MRPIResult]:
    r"""Outer ε-approximation F of the minimal RPI set of ``x+ = A x + w, w ∈ W``.

    Guarantee: ``F_∞ ⊆ F ⊆ F_∞ ⊕ ε·B_∞`` with ``F_∞ = ⊕_{i≥0} A^i W`` and
    ``B_∞ = {x : ‖x‖_∞ <= 1}``; moreover F is robust positively invariant,
    ``A F ⊕ W ⊆ F``.

    Parameters
    ----------
    A : (n, n) array
        Schur matrix (ρ(A) < 1), e.g. ``A_K = A + B K``.
    W : Polytope or Zonotope
        Bounded non-empty disturbance set in R^n.  It may be lower-dimensional (a
        segment ``B_w·[-0.2, 0.2]`` in the fin stabilizer) and need not contain 0.
    epsilon : float
        ε > 0, the accuracy in the ∞-norm.
    representation : {"auto", "polytope", "zonotope"}
        ``"polytope"``: an exact Polytope (vertex sums; cost grows like s^(n−1) facets).
        ``"zonotope"``: a Zonotope with ``s · p`` generators (W a Zonotope, a box or a
        parallelotope; closed-form support functions, no vertex; see
        :func:`~robustsets.invariance.mrpi_zonotope.mrpi_zonotope`).  ``"auto"``: the
        zonotope route when W is a zonotope (a Zonotope, or a Polytope whose stored
        inequalities describe a box or parallelotope) and n > AUTO_POLYTOPE_MAX_DIM (= 2),
        otherwise the polytope route (so 2-state results, the fin stabilizer's among
        them, are the exact polytopes of earlier releases).
    order : float, optional
        Zonotope route only (``>= 1``): return an RPI zonotope of at most
        ``order · n`` generators instead, the smaller of a re-scaled reduction of F and
        ``F_j ⊕ T`` (j exact terms and a tail from the containment LP of
        :func:`~robustsets.invariance.rpi_zonotope`; it works on lightly damped loops,
        from order about 2 on the chain of masses, where the re-scaling fails).  It
        still contains F_∞, but the ε-bound no longer holds: status
        ``"approximation"`` (``"converged"`` only if the certified distance is <= ε),
        ``error_bound`` the certified distance to F_∞ (inf for the re-scaled
        reduction), the message names the route.
    max_iter : int
        Cap on s; NotConvergedError (with the α(s) history) beyond it.
    tolerance : Tolerance, optional
        Tolerance policy.
    progress : bool
        Draw a progress bar on stderr.
    return_diagnostics : bool
        Also return an :class:`~robustsets.invariance.MRPIResult` (s, α, block m,
        certified error bound, inner approximation, histories, status, representation).
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    Polytope or Zonotope, or tuple
        F, or ``(F, result)``.

    Raises
    ------
    UnstableSystemError
        ρ(A) >= 1.
    EmptySetError, UnboundedSetError
        W empty or unbounded.
    InvalidInputError
        Unknown ``representation``; ``"zonotope"`` with a W that is not a zonotope;
        ``order`` with the polytope route.
    NotConvergedError
        No admissible s <= max_iter (ρ(A) very close to 1).

    Notes
    -----
    *Algorithm* (Raković, Kerrigan, Kouramas & Mayne 2005, generalised to
    lower-dimensional W).  Write ``W = w_c + W_0`` with ``w_c`` the vertex mean, so
    ``0 ∈ relint W_0`` and ``F_∞(W) = c + F_∞(W_0)``, ``c = (I − A)^{-1} w_c``; from now
    on ``W = W_0`` and ``F_s = ⊕_{i<s} A^i W_0``.  Let K be the smallest A-invariant
    subspace containing W_0 (a Krylov space) and m the least number of terms with
    ``span F_m = K`` (m = 1 iff W_0 spans K, e.g. full-dimensional W).  F_m then contains
    0 in its interior relative to K, so ``F_m = {x ∈ K : a_i·x <= b_i}`` with ``b_i > 0``,
    and for s a multiple of m let

        α(s) = max_i h_{F_m}((A^s)ᵀ a_i) / b_i,     h_{F_m}(d) = Σ_{j<m} h_{W_0}((A^j)ᵀ d),

    the least α with ``A^s F_m ⊆ α F_m`` (A^s F_m ⊆ K since K is invariant).  The literal
    test ``A^s W ⊆ α W`` of the paper never holds for a flat W; ``F_m`` is the
    full-dimensional (in K) surrogate that is exact: F_∞ is also the mRPI set of the
    m-step system ``x+ = A^m x + w̃``, ``w̃ ∈ F_m``.

    *Proof of the guarantee.*  (i) ``F_∞ = ⊕_j A^{mj} F_m``, so
    ``A^s F_∞ = ⊕_j A^{mj} (A^s F_m) ⊆ α F_∞``; with ``F_∞ = F_s ⊕ A^s F_∞`` this gives
    ``F_∞ ⊆ F_s ⊕ α F_∞ ⊆ ... ⊆ (1 + α + ... + α^k) F_s ⊕ α^{k+1} F_∞``, and letting
    k → ∞ (F_∞ bounded, F_s convex): ``F_∞ ⊆ S := (1 − α)^{-1} F_s``.
    (ii) Raković's argument applied to the m-step system (s = m s') shows
    ``A^m S ⊕ F_m ⊆ S``, i.e. S is invariant for m steps.  With the reach map
    ``R(X) = A X ⊕ W_0`` (``R^j(X) = A^j X ⊕ F_j``) the returned set is

        F = c + conv( S ∪ R(S) ∪ ... ∪ R^{m−1}(S) ).

    R commutes with convex hulls of unions (``conv(U) ⊕ W_0 = conv(U ⊕ W_0)``), and
    ``R^m(S) ⊆ S``, so ``R(F − c) ⊆ F − c``: F is RPI, and ``F ⊇ c + S ⊇ F_∞``.
    (iii) ``R^j(S) = F_{s+j} ⊕ β A^j F_s`` with ``β = α/(1 − α)`` (F_s convex), and
    ``F_{s+j} ⊆ F_∞`` (0 ∈ W_0).  The stopping rule

        β · max_{j<m} max_i h_{A^j F_s}(±e_i) <= ε

    therefore gives ``R^j(S) ⊆ F_∞ ⊕ ε B_∞`` for every j < m, and the hull inherits it
    (the right side is convex).  For m = 1 this is exactly the paper's
    ``α <= ε / (ε + M(s))`` and ``F = (1 − α)^{-1} F_s``.  The zonotope route is the
    m = 1 case with closed-form support functions (a flat W is first enlarged inside K
    by a certified ε/2, see :func:`~robustsets.invariance.mrpi_zonotope.mrpi_zonotope`).

    *Cost.*  Polytope route: α(s) and the error bound for all s come from the vertices of
    W and the powers A^s in a few vectorised products (O(s_final · k_W · n² + s_final ·
    q · k_W), q = facets of F_m); the set itself is one Minkowski series (zonotopic W in
    a plane: one sort of all generators) and, when m > 1, m − 1 more sums and one hull.
    The fin stabilizer (segment W, ε = 1e-5) needs s ≈ 50 and takes about a millisecond.
    Zonotope route: O(s_final · (q + n) · n · p) for q facets of W (2n for a box), no
    vertex and no LP.
    """
    t = resolve(tolerance_argument("mrpi", tolerance, tol=tol))
    check_choice("representation", representation, MRPI_REPRESENTATIONS, where="mrpi")
    A = as_square("A", A)
    n = A.shape[0]
    max_iter = int(check_positive("mrpi", "max_iter", max_iter, integer=True))
    eps = check_positive("mrpi", "epsilon", epsilon)
    route = representation
    Wz = None
    if representation != "polytope":
        if isinstance(W, (Polytope, Zonotope)):
            check_dims("mrpi", ("A", n), ("W", W.dim))
        # a parallelotope read off the stored inequalities is non-empty and bounded:
        # no emptiness test (which would convert W) is needed
        Wz = _zonotope_of(W, t)
    if Wz is None:
        check_set("mrpi", "W", W, n, zonotope=True)
    if representation == "auto":
        route = "zonotope" if Wz is not None and n > AUTO_POLYTOPE_MAX_DIM else "polytope"
    if route == "zonotope":
        if Wz is None:
            raise InvalidInputError(
                "mrpi: representation='zonotope' needs W to be a Zonotope, a box or a "
                "parallelotope; use representation='polytope' (exact, low dimension) or "
                "rs.rpi_template(A, W) (a fixed-complexity RPI set by one LP)")
        rho = require_schur("mrpi", "A", A)
        if order is not None:
            order = check_positive("mrpi", "order", order)
        Fz, resz = mrpi_zonotope(A, Wz, eps, max_iter=max_iter, order=order, rho=rho,
                                 tolerance=t, progress=progress)
        return (Fz, resz) if return_diagnostics else Fz
    if order is not None:
        raise InvalidInputError("mrpi: order= applies to the zonotope route only "
                                "(representation='zonotope')")
    if isinstance(W, Zonotope):
        W = Polytope.from_vrep(W.vertices, tolerance=t)
    return _mrpi_polytope(A, W, eps, max_iter, t, progress, return_diagnostics)


def _mrpi_polytope(A: np.ndarray, W: Polytope, eps: float, max_s: int, t: Tolerance,
                   progress: bool, return_diagnostics: bool
                   ) -> Polytope | tuple[Polytope, MRPIResult]:
    """The exact polytope route of :func:`mrpi` (vertex sums; notes there)."""
    A, n, rho, V0, c_inf = _prepare("mrpi", A, W, t)
    # direction space of W_0 and the reachable (Krylov) subspace K
    if V0.shape[0] > 1:
        _, S0 = affine_frame(V0, t)
    else:
        S0 = np.zeros((n, 0))
    Q, m = krylov_basis(A, S0, t)
    r = Q.shape[1]
    if r == 0:  # W is a single point: F_∞ = {c}
        F = Polytope.point(c_inf)
        res = MRPIResult(F, F, 0, 0.0, 0, eps, 0.0, c_inf, 0, 0, True, "converged",
                         "W is a point; F_inf = {(I - A)^-1 w}", np.zeros(0), np.zeros(0))
        return (F, res) if return_diagnostics else F
    # facets of F_m in K coordinates, lifted to R^n
    Pm = matrix_powers(A, m)
    VFm = series_vertices(Pm, V0, t, frame=(np.zeros(n), Q))
    Ar, b = hull_facets(VFm @ Q, t)
    Afac = Ar @ Q.T
    alphas: list[float] = []
    bounds: list[float] = []
    L = max(64, 4 * m)
    found: tuple[int, float, float] | None = None
    with ProgressBar(max_s, progress, "mrpi") as bar:
        while found is None:
            P = matrix_powers(A, L + m)
            T = np.einsum("kij,vj->kvi", P, V0)             # A^k v for each vertex v
            Hf = np.max(np.einsum("qi,kvi->kqv", Afac, T), axis=2)  # h_{W0}(A^kᵀ a_q)
            E = np.concatenate([np.max(T, axis=1), np.max(-T, axis=1)], axis=1)  # (K, 2n)
            C = np.vstack([np.zeros((1, 2 * n)), np.cumsum(E, axis=0)])  # C[t] = Σ_{i<t}
            win = np.stack([Hf[j: L + j] for j in range(m)]).sum(axis=0)  # (L, q)
            start = len(alphas) * m + m
            for s in range(start, L, m):
                a = float(np.max(win[s] / b))
                Mstar = float(max(np.max(C[s + j] - C[j]) for j in range(m)))
                bound = a / (1.0 - a) * Mstar if a < 1.0 else np.inf
                alphas.append(a)
                bounds.append(bound)
                bar.update(s, f"alpha={a:.3e}")
                if a < 1.0 and bound <= eps:
                    found = (s, a, bound)
                    break
                if s >= max_s:
                    break
            if found is None:
                if len(alphas) * m >= max_s:
                    raise NotConvergedError(
                        f"mrpi: no s <= max_iter = {max_s} with α(s)/(1-α(s))·M(s) <= ε = "
                        f"{eps:g} (ρ(A) = {rho:.6g}; last α = {alphas[-1]:.3e}); raise "
                        "max_iter or ε",
                        last_iterate=None,
                        diagnostics={"alpha_history": np.array(alphas),
                                     "bound_history": np.array(bounds)})
                L *= 2
    s, a, bound = found
    Ps = matrix_powers(A, s)
    frame = (np.zeros(n), Q)
    VF = series_vertices(Ps, V0, t, frame=frame)
    VS = VF / (1.0 - a)
    pieces = [VS]
    for j in range(1, m):
        Fj = series_vertices(Ps[:j], V0, t, frame=frame)
        pieces.append(minkowski_vertices(VS @ Ps[j].T, Fj, t))
    V = hull_points(np.vstack(pieces), t) if m > 1 else VS
    F = Polytope.from_vrep(V + c_inf, tolerance=t)
    if not return_diagnostics:
        return F
    inner = Polytope.from_vrep(VF + c_inf, tolerance=t)
    res = MRPIResult(F, inner, s, a, m, eps, bound, c_inf, r, len(alphas), True, "converged",
                     f"A^{s} F_{m} ⊆ {a:.3e} F_{m}; certified error {bound:.3e} <= {eps:g}",
                     np.array(alphas), np.array(bounds))
    return F, res
