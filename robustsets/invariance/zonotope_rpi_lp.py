r"""A fixed-complexity RPI zonotope by one linear program (any dimension).

For ``x+ = A x + w``, ``w ∈ W = c_W ⊕ G_W B_∞`` (a zonotope with q generators) and a
*template* ``G ∈ R^{n×p}`` (its columns are generator directions), look for scalings
``s ∈ R^p, s >= 0`` such that

    Z(s) = c ⊕ G diag(s) B_∞,    c = (I − A)^{-1} c_W,    A Z(s) ⊕ W ⊆ Z(s).

The centres match (``A c + c_W = c``), so the containment is one of centred zonotopes,
``[A G diag(s), G_W] B_∞ ⊆ G diag(s) B_∞``.  Its linear sufficient condition
(Sadraddini & Tedrake 2019, *Linear encodings for polytope containment problems*, CDC,
Thm 3 with equal centres): ``X B_∞ ⊆ Y B_∞`` if ``X = Y Γ`` for some Γ with every row
``‖Γ_i‖_1 <= 1``.  With ``Y = G diag(s)`` and ``T = diag(s) Γ`` this is

    G T = [A G diag(s), G_W],     Σ_j |T_ij| <= s_i   (i = 1..p),

linear in (s, T): one LP.  It minimises ``Σ_k h_Z(d_k) = Σ_i s_i Σ_k |d_kᵀ g_i|`` for
chosen directions d_k (default ±e_j: the bounding-box width).

*When is it feasible?*  Only when the template is contractive for A in this ℓ1 sense
(``Σ_j |T_ij| < s_i`` must leave room for W).  Reductions of the mRPI approximation do
not have to be: on lightly damped loops (the chain of masses under LQR, |λ| ≈ 0.945,
rotation angles 0.06–0.3 rad per step) the Girard and PCA reductions of F at orders 1–3
give infeasible LPs.  The *modal polygon template*
(:func:`~robustsets.invariance.modal_zonotope.modal_generators`: a regular polygon of
generators in the plane of each complex mode, sized so that ``ρ R(θ)`` contracts it)
always works for a diagonalisable Schur A: with W spanned by the template the LP is
feasible (take T block diagonal).

*How tight?*  A modal template is a Minkowski sum of planar sets, one per mode, and
cannot follow the coupling of the modes in F_∞: on the chain of masses the sum of the
modal projections of F_∞ (the best such set, RPI or not) already tightens ``|u| <= 1``
by 0.61 / 0.82 / 1.15 / 1.67 at n = 4 / 6 / 8 / 12, against 0.41 / 0.51 / 0.56 / 0.63
for F_∞ itself.  The remedy is a *head* of exact terms: ``Z = c ⊕ F_j ⊕ T`` with the LP
set T for the disturbance ``A^j W`` (see :func:`rpi_zonotope`), whose tail shrinks
like ρ^j; on the chain a long head with the smallest modal tail is the best split at
every budget measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, overload

import numpy as np

from ..errors import InvalidInputError, NotConvergedError
from ..lp import LinearProgram
from ..tolerance import Tolerance, resolve
from ..validation import as_matrix, as_square, tolerance_argument
from ..zonotope import Zonotope
from ._common import require_schur
from .modal_zonotope import (
    _assemble,
    _check_order,
    _modal_blocks,
    _polygon_counts,
)
from .template import MAX_LP_ENTRIES

__all__ = ["rpi_zonotope", "ZonotopeRPIResult"]


@dataclass(frozen=True)
class ZonotopeRPIResult:
    """Diagnostics of :func:`rpi_zonotope`.

    Attributes
    ----------
    set : the RPI zonotope ``Z = c ⊕ F_j ⊕ G diag(s) B_∞`` (head F_j, LP tail).
    template : the tail template G (n, p) of the LP that produced Z (unit columns).
    scalings : s (p,), the certified scalings; zero for dropped template columns.
    scale : ``max_i s_i / s_i^LP``, the certified scalings against the LP's (<= 1 up
        to the certificate's margin: the exact solve for the LP's representation is
        never larger than the LP's answer).
    slack : (p',) ``s − |Γ| s − |Ω| 1 >= 0`` over the kept generators, the
        containment certificate row by row (see ``Notes`` of :func:`rpi_zonotope`).
    residual : ``max |G [Γ, Ω] − [A G, G_T]|`` of the corrected representation.
    objective : ``Σ_k h_{Z − c}(d_k)`` over the objective directions.
    head : j, the number of exact terms ``A^t W`` (t < j) in front of the tail.
    error_bound : r with ``Z ⊆ F_∞ ⊕ r B_∞`` (the tail's ∞-radius; certified).
    lp_variables, lp_rows : size of the LP solved.
    candidates : number of templates tried (the smallest answer is kept).
    iterations : int
        Number of LPs solved.
    converged : bool
        Whether an RPI zonotope was found (always True: failures raise).
    status : str
        ``"approximation"``: a certified RPI outer set of F_∞ whose distance to F_∞ is
        not bounded.
    message : str
        One line on what happened.
    """

    set: Zonotope
    template: np.ndarray = field(repr=False)
    scalings: np.ndarray = field(repr=False)
    scale: float = 1.0
    slack: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    residual: float = 0.0
    objective: float = 0.0
    head: int = 0
    error_bound: float = 0.0
    lp_variables: int = 0
    lp_rows: int = 0
    candidates: int = 1
    iterations: int = 1
    converged: bool = True
    status: str = "approximation"
    message: str = ""


def _directions(directions: Any, n: int) -> np.ndarray:
    if directions is None:
        return np.eye(n)
    D = as_matrix("directions", directions, cols=n, allow_empty_rows=False)
    return D


def _lp_entries(n: int, p: int, q: int) -> int:
    """Entries of the dense LP matrix of :func:`_lp_scalings`."""
    return (n * (p + q) + p) * (p + 2 * p * (p + q))


def _lp_scalings(A: np.ndarray, G: np.ndarray, GW: np.ndarray, weights: np.ndarray,
                 t: Tolerance) -> tuple[np.ndarray | None, np.ndarray | None, str, int, int]:
    """Solve the module's LP for (s, T); ``(s, T, status, variables, rows)``.

    The row sums are bounded by ``(1 − lp_residual) s_i`` (a margin for the certificate).

    Variables ``[s (p), T⁺ (p·k), T⁻ (p·k)]``, ``k = p + q``, ``T = T⁺ − T⁻``, all >= 0;
    T's entry (i, j) at offset ``i k + j``.
    """
    n, p = G.shape
    q = GW.shape[1]
    k = p + q
    nT = p * k
    nv = p + 2 * nT
    rows = n * k + p
    if _lp_entries(n, p, q) > MAX_LP_ENTRIES * 4:
        raise InvalidInputError(
            f"rpi_zonotope: a template of {p} generators in R^{n} with {q} disturbance "
            f"generators gives an LP of {rows} x {nv} entries (limit {4 * MAX_LP_ENTRIES});"
            " use a smaller order")
    Aeq = np.zeros((n * k, nv))
    beq = np.zeros(n * k)
    AG = A @ G
    for j in range(k):
        blk = slice(j * n, (j + 1) * n)
        idx = np.arange(p) * k + j
        Aeq[blk, p + idx] = G
        Aeq[blk, p + nT + idx] = -G
        if j < p:
            Aeq[blk, j] = -AG[:, j]
        else:
            beq[blk] = GW[:, j - p]
    # row sums <= (1 − lp_residual) s_i: the margin keeps a_i < 1 in the certificate
    # even when the solver's answer violates its rows by up to the accepted residual
    Aub = np.zeros((p, nv))
    for i in range(p):
        Aub[i, i] = -(1.0 - t.lp_residual)
        Aub[i, p + i * k: p + (i + 1) * k] = 1.0
        Aub[i, p + nT + i * k: p + nT + (i + 1) * k] = 1.0
    lp = LinearProgram(Aub, np.zeros(p), Aeq, beq, lower=np.zeros(nv), tolerance=t)
    # a small price on |T| picks, among optimal s, a certificate without spurious mass
    cost = np.r_[weights, np.full(2 * nT, t.feasibility * float(np.max(weights)))]
    res = lp.minimize(cost)
    if res.status != "optimal" or res.x is None:
        return None, None, res.status, nv, rows
    x = res.x
    T = (x[p:p + nT] - x[p + nT:]).reshape(p, k)
    return x[:p], T, "optimal", nv, rows


def _certify(A: np.ndarray, G: np.ndarray, GW: np.ndarray, Gam: np.ndarray,
             Om: np.ndarray, t: Tolerance) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Exact scalings for a fixed representation ``A G = G Γ``, ``G_W = G Ω``.

    ``[Γ, Ω]`` (from the LP) is first corrected by the least-squares solution of
    ``G [ΔΓ, ΔΩ] = [A G, G_W] − G [Γ, Ω]`` (the LP's equality residual; G unit
    columns).  With ``H = |Γ|`` and ``h = |Ω| 1`` the zonotope ``G diag(s) B_∞`` is RPI
    for every ``s >= 0`` with ``H s + h <= s`` (row i of the containment certificate
    of ``[A G diag(s), G_W]`` in ``G diag(s)``: ``Γ_s = diag(s)^{-1} Γ diag(s)``,
    ``Ω_s = diag(s)^{-1} Ω``).  If ``ρ(H) < 1`` the least such s is
    ``(I − H)^{-1} h``; ``s = (I − H)^{-1} (h + δ 1)``, ``δ = feasibility · max h``, keeps
    every row strictly inside so that rounding cannot break it, and rows with
    ``s_i <= 0`` are none (``(I − H)^{-1} >= 0``).  Returns ``(s, row slack, residual)``,
    or None when the residual is above rounding level or ``ρ(H) >= 1``.
    """
    target = np.hstack([A @ G, GW])
    X = np.hstack([Gam, Om])
    X = X + np.linalg.lstsq(G, target - G @ X, rcond=None)[0]
    residual = float(np.max(np.abs(G @ X - target), initial=0.0))
    if residual > t.zero * max(1.0, float(np.max(np.abs(target), initial=0.0))):
        return None
    p = G.shape[1]
    H = np.abs(X[:, :p])
    h = np.abs(X[:, p:]).sum(axis=1)
    if p == 0 or float(np.max(np.abs(np.linalg.eigvals(H)))) >= 1.0:
        return None
    delta = t.feasibility * max(float(np.max(h)), t.zero)
    scal = np.linalg.solve(np.eye(p) - H, h + delta)
    slack = scal - H @ scal - h                        # >= 0 is the certificate
    if np.any(scal <= 0) or np.any(slack < 0):
        return None
    return scal, slack, residual


def _solve_template(A: np.ndarray, G: np.ndarray, GW: np.ndarray, D: np.ndarray,
                    t: Tolerance) -> tuple[Any, ...] | None:
    """One template: LP, drop zero scalings, exact scalings for the LP's representation
    (:func:`_certify`).  None when infeasible or not certified."""
    G = G / np.linalg.norm(G, axis=0)
    wscale = float(np.max(np.abs(GW)))
    GWn = GW / wscale
    weights = np.abs(D @ G).sum(axis=0)
    weights = np.maximum(weights, t.zero)
    s, T, status, nv, rows = _lp_scalings(A, G, GWn, weights, t)
    if s is None or T is None:
        return None
    keep = s > t.zero * max(1.0, float(np.max(s)))
    if not np.any(keep):
        return None
    p = G.shape[1]
    idx = np.flatnonzero(keep)
    Gam = T[np.ix_(idx, idx)] / s[idx][None, :]        # A g_j = Σ_i Γ_ij g_i
    Om = T[idx][:, p:]                                 # G_W = G Ω
    got = _certify(A, G[:, idx], GWn, Gam, Om, t)
    if got is None:
        return None
    sc, slack, residual = got
    scal = np.zeros(p)
    scal[idx] = sc * wscale
    Gz = G[:, idx] * scal[idx]
    objective = float(np.abs(D @ Gz).sum())
    return Gz, G, scal, float(np.max(sc / s[idx])), slack, residual, objective, nv, rows


def _candidates(A: np.ndarray, GW: np.ndarray, order: float | None, t: Tolerance
                ) -> list[np.ndarray]:
    """Default templates: the modal polygon template filled to the budget, and (when the
    budget allows) the modal template with W's generators in part of the budget."""
    n = A.shape[0]
    blocks = _modal_blocks(A, t)
    p0 = sum(_polygon_counts(blocks, 0))
    if order is None:
        return [_assemble(blocks, _polygon_counts(blocks, 0))]
    budget = int(math.floor(order * n))
    if budget < p0:
        raise InvalidInputError(
            f"rpi_zonotope: order {order} allows {budget} generators, but the modal "
            f"template needs {p0} (order >= {p0 / n:.3g}) for A to contract it; raise "
            "order or pass template=")
    extra = budget - p0
    out = [_assemble(blocks, _polygon_counts(blocks, extra))]
    GWu = GW[:, np.linalg.norm(GW, axis=0) > t.zero]
    if extra > 0 and GWu.shape[1] > 0:
        nw = min(extra, GWu.shape[1])
        out.append(np.hstack([_assemble(blocks, _polygon_counts(blocks, extra - nw)),
                              GWu[:, :nw]]))
    return out


def _best_tail(A: np.ndarray, GT: np.ndarray, G: np.ndarray | None, budget: float | None,
               D: np.ndarray, t: Tolerance) -> tuple[Any, ...]:
    """The tail set: the LP on the given template G, or the smallest answer over the
    default templates within ``budget`` generators (``budget / n`` is their order)."""
    n = A.shape[0]
    cands = [G] if G is not None else _candidates(
        A, GT, None if budget is None else budget / n, t)
    best = None
    for Gc in cands:
        got = _solve_template(A, Gc, GT, D, t)
        if got is not None and (best is None or got[6] < best[6]):
            best = got
    return best, len(cands)


def _head_options(A: np.ndarray, q: int, order: float | None, head: Any, t: Tolerance
                  ) -> list[tuple[int, float | None]]:
    """(j, tail budget) pairs to try: the given head, or for ``head="auto"`` the split of
    ``floor(order·n)`` between j blocks of W's generators and a tail of order 2, 3, 4."""
    n = A.shape[0]
    if not (isinstance(head, str) and head == "auto"):
        if isinstance(head, bool) or not isinstance(head, (int, np.integer)) or head < 0:
            raise InvalidInputError(f"rpi_zonotope: head must be an integer >= 0 or 'auto'; "
                                    f"got {head!r}")
        if order is None:
            return [(int(head), None)]
        budget = math.floor(order * n) - int(head) * q
        if budget < 1:
            raise InvalidInputError(
                f"rpi_zonotope: head = {head} uses {int(head) * q} generators, order·n = "
                f"{math.floor(order * n)} leaves none for the tail")
        return [(int(head), float(budget))]
    if order is None:
        raise InvalidInputError("rpi_zonotope: head='auto' needs order=")
    budget = math.floor(order * n)
    p0 = sum(_polygon_counts(_modal_blocks(A, t), 0))
    out: list[tuple[int, float | None]] = []
    for kt in (p0 / n, *TAIL_ORDERS):
        b = min(budget, max(p0, math.floor(kt * n)))
        j = (budget - b) // q
        b = budget - j * q if j == 0 else b
        small = _lp_entries(n, b, q) <= MAX_LP_ENTRIES * 4
        if (j, b) not in out and b >= p0 and small:
            out.append((j, float(b)))
    if not out:
        raise InvalidInputError(
            f"rpi_zonotope: order {order} allows {budget} generators, but the modal "
            f"template needs {p0} (order >= {p0 / n:.3g}) for A to contract it; raise order")
    return out


#: tail orders tried by ``head="auto"`` besides the minimal modal template (larger tails
#: give LPs of p + 2p(p+q) columns; on the chain of masses the smallest tail and the
#: longest head won at every order measured, 4 to 48)
TAIL_ORDERS = (2, 3, 4)


@overload
def rpi_zonotope(A: Any, W: Zonotope, template: Any = ..., *, order: float | None = ...,
                 head: int | str = ..., directions: Any = ...,
                 tolerance: Tolerance | None = ...,
                 return_diagnostics: Literal[False] = ...) -> Zonotope: ...


@overload
def rpi_zonotope(A: Any, W: Zonotope, template: Any = ..., *, order: float | None = ...,
                 head: int | str = ..., directions: Any = ...,
                 tolerance: Tolerance | None = ...,
                 return_diagnostics: Literal[True]) -> tuple[Zonotope, ZonotopeRPIResult]:
    ...


def rpi_zonotope(A: Any, W: Zonotope, template: Any = None, *, order: float | None = None,
                 head: int | str = 0, directions: Any = None,
                 tolerance: Tolerance | None = None, return_diagnostics: bool = False
                 ) -> Zonotope | tuple[Zonotope, ZonotopeRPIResult]:
    r"""RPI zonotope ``c ⊕ F_j ⊕ G diag(s) B_∞`` of fixed complexity by linear programming.

    Parameters
    ----------
    A : (n, n) array_like
        Schur matrix of ``x+ = A x + w``.
    W : Zonotope
        Disturbance set ``c_W ⊕ G_W B_∞`` in R^n (q generators).
    template : (n, p) array_like, optional
        Generator directions of the tail (columns, non-zero).  Default: the modal
        polygon templates of
        :func:`~robustsets.invariance.modal_zonotope.modal_generators` within the
        tail's budget (the filled modal template, and the modal template with the tail
        disturbance's generators appended); the smallest certified answer is kept.
    order : float, optional
        Generator budget ``floor(order · n)`` (``>= 1``) of head and tail together;
        None: the minimal modal template, or the given template.
    head : int or "auto"
        j, the number of exact terms ``F_j = ⊕_{t<j} A^t W_0`` kept in front of the LP
        tail (default 0: the LP set alone).  ``"auto"`` (needs ``order``) tries the
        splits of the budget with the minimal modal tail and tails of order 2, 3 and 4,
        and keeps the smallest.
    directions : (r, n) array_like, optional
        Objective directions d_k: the LP minimises ``Σ_k h_{Z−c}(d_k)`` and the
        candidates are compared by it (default the unit vectors: the sum of the
        bounding-box half-widths).
    tolerance : Tolerance, optional
        Tolerance policy.
    return_diagnostics : bool
        Also return a :class:`ZonotopeRPIResult`.

    Returns
    -------
    Zonotope or tuple
        ``Z`` with ``A Z ⊕ W ⊆ Z`` (certified, see Notes) and ``F_∞ ⊆ Z ⊆ F_∞ ⊕ r B_∞``
        with r the ``error_bound`` of the diagnostics; or ``(Z, result)``.

    Raises
    ------
    UnstableSystemError
        ρ(A) >= 1.
    InvalidInputError
        Bad shapes, ``order < 1``, a zero template column, a bad ``head``, an order
        below what the minimal modal template needs, A not diagonalisable (default
        template only), an LP above the size limit.
    NotConvergedError
        The LP is infeasible for every template tried (the template is not contractive
        for A, or does not span the tail disturbance).

    Notes
    -----
    *Head and tail.*  With ``W_0 = G_W B_∞``, ``F_j = ⊕_{t<j} A^t W_0`` and a tail T
    with ``A T ⊕ A^j W_0 ⊆ T``, the set ``Z = c ⊕ F_j ⊕ T`` is RPI:
    ``A F_j ⊕ W_0 = F_j ⊕ A^j W_0``, so ``A (Z − c) ⊕ W_0 = F_j ⊕ A^j W_0 ⊕ A T ⊆
    F_j ⊕ T``.  F_j ⊆ F_∞ gives ``Z ⊆ F_∞ ⊕ T`` and so the certified Hausdorff bound
    ``r = max_i h_T(e_i)`` (the tail's ∞-radius), which shrinks like ρ(A)^j.  The tail
    is the LP set of the module docstring for the disturbance ``A^j W_0``.  On lightly
    damped loops the tail is far from tight (its modal-plane structure cannot follow the
    coupling of the planes), so the head is what makes the set small; ``Z`` has
    ``j q + p`` generators.

    *LP.*  ``p + 2 p (p + q)`` non-negative variables, ``n (p + q)`` equalities, p
    inequalities (row sums ``<= (1 − lp_residual) s_i``), dense, solved by HiGHS through
    :class:`~robustsets.lp.LinearProgram`.  Measured (chain of masses, 2-core
    machine): 1–30 ms at n <= 4, 0.1–0.3 s at n = 8, 0.4–1.5 s at n = 12 (tail order
    2–4) per template.

    *Certificate.*  Columns with ``s_i = 0`` are dropped; the LP's ``T`` gives a
    representation ``A G = G Γ``, ``G_T = G Ω`` (``Γ_ij = T_ij / s_j``), corrected by
    least squares so that it holds to rounding (``residual``, accepted below
    ``Tolerance.zero`` relative).  For a fixed representation the containment
    certificate of ``[A G diag(s), G_T]`` in ``G diag(s)`` has rows
    ``(|Γ| s + |Ω| 1)_i / s_i``, so every ``s`` with ``|Γ| s + |Ω| 1 <= s`` is RPI; when
    ``ρ(|Γ|) < 1`` the scalings are re-computed exactly as
    ``s = (I − |Γ|)^{-1} (|Ω| 1 + δ 1)`` (``δ = Tolerance.feasibility · max |Ω| 1``,
    a margin against rounding; ``slack`` reports the rows).  This is no larger than the
    LP's answer up to the margins (``scale``) and does not divide LP errors by small
    scalings.  Cost: the LPs above plus O(p³) for the certificate and O(j n² q) for
    the head.
    """
    t = resolve(tolerance_argument("rpi_zonotope", tolerance))
    A = as_square("A", A)
    n = A.shape[0]
    if not isinstance(W, Zonotope):
        raise InvalidInputError(f"rpi_zonotope: W must be a Zonotope; got {type(W).__name__}")
    if W.dim != n:
        raise InvalidInputError(f"rpi_zonotope: W has dimension {W.dim}, A is {n} x {n}")
    require_schur("rpi_zonotope", "A", A)
    o = None if order is None else _check_order(order)
    D = _directions(directions, n)
    GW = W.generators[:, np.linalg.norm(W.generators, axis=0) > t.zero]
    c = np.linalg.solve(np.eye(n) - A, W.center)
    if GW.shape[1] == 0:
        Z = Zonotope(c, np.zeros((n, 0)), tolerance=t)
        out = ZonotopeRPIResult(set=Z, template=np.zeros((n, 0)), scalings=np.zeros(0),
                                iterations=0, status="converged",
                                message="W is a point; F_inf = {(I - A)^-1 c_W} exactly")
        return (Z, out) if return_diagnostics else Z
    q = GW.shape[1]
    G = None
    if template is not None:
        G = as_matrix("template", template, rows=n)
        if G.shape[1] == 0 or np.any(np.linalg.norm(G, axis=0) <= t.zero):
            raise InvalidInputError("rpi_zonotope: template has a zero column (or none)")
    options = _head_options(A, q, o, head, t)
    if G is not None and o is not None:
        for j, b in options:
            if b is not None and G.shape[1] > b:
                raise InvalidInputError(
                    f"rpi_zonotope: template has {G.shape[1]} columns, more than the "
                    f"{int(b)} that order {o:g} leaves for the tail (head = {j})")
    best = None
    tried = 0
    powers = {0: GW}
    for j, b in options:
        if j not in powers:
            powers[j] = np.linalg.matrix_power(A, j) @ GW
        GT = powers[j]
        if float(np.max(np.abs(GT))) <= t.zero:
            continue
        got, count = _best_tail(A, GT, G, b, D, t)
        tried += count
        if got is None:
            continue
        Hd = np.hstack([np.linalg.matrix_power(A, i) @ GW for i in range(j)]) if j \
            else np.zeros((n, 0))
        total = float(np.abs(D @ Hd).sum()) + got[6]
        if best is None or total < best[0]:
            best = (total, j, Hd, got)
    if best is None:
        raise NotConvergedError(
            f"rpi_zonotope: the containment LP is infeasible for the {tried} template(s) "
            "tried: no RPI zonotope with these generator directions was found (A must "
            "contract the template in the ℓ1 sense of Sadraddini & Tedrake; try the "
            "default modal template or a larger order)")
    total, j, Hd, (Gz, Gt, scal, lam, slack, residual, _, nv, rows) = best
    Z = Zonotope(c, np.hstack([Hd, Gz]), tolerance=t)
    if not return_diagnostics:
        return Z
    r = float(np.max(np.abs(Gz).sum(axis=1)))
    out = ZonotopeRPIResult(
        set=Z, template=Gt, scalings=scal, scale=lam, slack=slack, residual=residual,
        objective=total, head=j, error_bound=r, lp_variables=nv, lp_rows=rows,
        candidates=tried, iterations=tried, converged=True, status="approximation",
        message=(f"RPI zonotope F_{j} ⊕ T with {Z.num_generators} generators (tail: "
                 f"{Gz.shape[1]} of {Gt.shape[1]} template generators, containment LP, "
                 f"{tried} LP(s)); certificate residual {residual:.1e}, min slack "
                 f"{float(np.min(slack)):.1e};"
                 f" F_inf ⊆ Z ⊆ F_inf ⊕ {r:.3e}·B_inf"))
    return Z, out
