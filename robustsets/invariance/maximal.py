"""Maximal (robust) positively invariant subsets: Gilbert–Tan / Kolmanovsky–Gilbert.

For ``x+ = A x + w, w ∈ W`` and constraints ``x ∈ X = {x : H x <= h}`` the maximal RPI
subset of X is

    O_∞ = {x : H A^k x <= h − τ_k  for all k >= 0},   τ_k = Σ_{j<k} h_W((A^j)ᵀ Hᵀ),

the support-function tightening of [78] (Kolmanovsky & Gilbert 1998) also used in
(4.52) and (4.54).  Chapter 4 takes the terminal set X_f of the robust controller as this
set.
"""

from __future__ import annotations

from typing import Any, Literal, overload

import numpy as np

from ..conversion import normalize_rows
from ..errors import InvalidInputError, NotConvergedError, NumericalError, SolverError
from ..lp import LinearProgram
from ..polytope import Polytope
from ..tolerance import Tolerance, resolve
from ..validation import as_square, tolerance_argument
from ..zonotope import Zonotope
from ._common import check_positive, check_set, spectral_radius
from ._progress import ProgressBar
from .results import MaxRPIResult

__all__ = ["max_rpi", "constraint_rows"]


def constraint_rows(S: Polytope, tol: Tolerance) -> tuple[np.ndarray, np.ndarray]:
    """Inequalities ``H x <= h`` (unit rows) describing S; equalities become two rows.

    Uses the stored H-data when there is some (no conversion), else the minimal form.

    Parameters
    ----------
    S : Polytope
        The set.
    tol : Tolerance
        Tolerance policy (zero rows).

    Returns
    -------
    tuple of ndarray
        ``(H, h)`` with unit rows.

    Raises
    ------
    InvalidInputError
        A zero row with a negative right-hand side (S is empty by its data).
    """
    A, b, E, e = S.hrep(minimal=False)
    if E.shape[0]:
        A, b = np.vstack([A, E, -E]), np.r_[b, e, -e]
    H, h, infeasible = normalize_rows(A, b, tol)
    if infeasible:
        raise InvalidInputError("max_rpi: X has a zero row with a negative right-hand side")
    return H, h


def _finitely_determined(A: np.ndarray, H: np.ndarray, h: np.ndarray,
                         W: Any, tol: Tolerance) -> bool | None:
    """Sufficient condition of Kolmanovsky–Gilbert (1998, Thm 6.3) for finite determination.

    A Schur; (H, A) observable (so O_∞ is bounded); and 0 ∈ int(X ⊖ F) with F an outer
    mRPI approximation (F = {0} without disturbance).  None when A is not Schur.  A W
    known only by its support function is replaced by its bounding box B ⊇ W: the mRPI
    set of B contains that of W, so the condition stays sufficient (more conservative).
    """
    n = A.shape[0]
    if spectral_radius(A) >= 1.0:
        return None
    O = np.vstack([H @ np.linalg.matrix_power(A, k) for k in range(n)])
    if np.linalg.matrix_rank(O) < n:
        return False
    margin = h.copy()
    if W is not None:
        from .mrpi import mrpi
        if not isinstance(W, (Polytope, Zonotope)):
            lo, up = W.bounding_box()   # 2n support values: W ⊆ box
            W = Zonotope.from_box(lo, up)
        F = mrpi(A, W, tol.convergence, tolerance=tol)
        margin = h - np.asarray(F.support(H))
    return bool(np.all(margin > tol.feasibility * np.maximum(1.0, np.abs(h))))


@overload
def max_rpi(A: Any, X: Polytope, W: Any = ..., *, max_iter: int = ..., verify: bool = ...,
            tolerance: Tolerance | None = ..., progress: bool = ...,
            return_diagnostics: Literal[False] = ..., tol: Tolerance | None = ...
            ) -> Polytope: ...


@overload
def max_rpi(A: Any, X: Polytope, W: Any = ..., *, max_iter: int = ..., verify: bool = ...,
            tolerance: Tolerance | None = ..., progress: bool = ...,
            return_diagnostics: Literal[True], tol: Tolerance | None = ...
            ) -> tuple[Polytope, MaxRPIResult]: ...


def max_rpi(A: Any, X: Polytope, W: Any = None, *, max_iter: int = 1000,
            verify: bool = True, tolerance: Tolerance | None = None, progress: bool = False,
            return_diagnostics: bool = False, tol: Tolerance | None = None
            ) -> Polytope | tuple[Polytope, MaxRPIResult]:
    """Maximal (robust) positively invariant subset O_∞ of X for ``x+ = A x (+ w)``.

    ``O_∞ = {x : x(k) ∈ X for all k >= 0 and all w(0), w(1), ... ∈ W}``, computed by the
    recursion ``O_{k+1} = X ∩ Pre(O_k)`` in its support-function form

        O_k = {x : H A^j x <= h − τ_j,  j = 0..k},   τ_j = Σ_{i<j} h_W((A^i)ᵀ Hᵀ).

    Parameters
    ----------
    A : (n, n) array
        Need not be Schur; then convergence is not guaranteed.
    X : Polytope
        Non-empty constraint set in R^n, possibly unbounded in directions that the
        dynamics make harmless (output admissible sets ``X = {x : C x ∈ Y}`` with
        (C, A) observable).
    W : ConvexSet, optional
        Bounded disturbance set (only its support function is used): a Polytope, a
        Zonotope, a ProjectedPolytope or any :class:`~robustsets.ConvexSet` (e.g. a user's
        ellipsoid); None for the nominal system.
    max_iter : int
        Cap on k; NotConvergedError (carrying O_k as ``last_iterate``) beyond it.
    verify : bool
        Check ``A O ⊕ W ⊆ O`` and ``O ⊆ X`` afterwards (one LP per row).
    tolerance : Tolerance, optional
        Tolerance policy.
    progress : bool
        Draw a progress bar on stderr.
    return_diagnostics : bool
        Also return the :class:`~robustsets.invariance.MaxRPIResult`.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    Polytope or tuple
        O_∞ (an H-polytope with unit rows; the empty set when no state can be kept in X),
        or ``(O_∞, MaxRPIResult)`` with the determination index k*, the tightening table,
        the number of new rows per step, the a-priori finite-determination test and the
        verification.

    Raises
    ------
    NotConvergedError
        Not determined within ``max_iter`` steps (status ``"max_iter"``), or the
        constraint rows ``H A^k`` grow without bound because A is not stable (status
        ``"diverged"``; the message gives ρ(A)).
    InvalidInputError, DimensionMismatchError, EmptySetError, UnboundedSetError
        Bad arguments (X empty, W empty or unbounded, wrong dimensions).

    Notes
    -----
    *Determination index.*  At step k the rows ``H A^{k+1} x <= h − τ_{k+1}`` are tested
    for redundancy against O_k; redundant rows are dropped for good (they stay redundant
    for every smaller set); the first k at which all new rows are redundant is k*, and
    then O_{k*+1} = O_{k*} implies O_j = O_{k*} for all j > k* (the recursion is a
    function of O_k), so ``O_∞ = O_{k*}``.  A row is redundant when its maximum over O_k
    is below the bound by the feasibility tolerance (relative).  *Finite determination*
    is guaranteed (Gilbert & Tan 1991, Kolmanovsky & Gilbert 1998) when A is Schur,
    (H, A) is observable and ``0 ∈ int(X ⊖ F_∞)``; ``result.finitely_determined``
    reports this sufficient test.

    *No vertex enumeration.*  Each test is decided, cheapest first, by (1) an interval
    bound: ``max_{x ∈ O_k} g·x <= Σ_j max(g_j l_j, g_j u_j)`` over the bounding box
    ``[l, u]`` of X (2n LPs, once), which settles the late, small rows of a Schur A;
    (2) a witness: a point already known to lie in O_k (the maximisers of this and the
    previous steps, filtered by the rows added since) with ``g·x`` above the bound
    proves the row non-redundant; (3) otherwise one LP on O_k (a reused, warm-started
    :class:`~robustsets.lp.LinearProgram`).  X is checked for emptiness by one LP on its
    stored rows.  *Cost.*  k* steps of at most (rows of X) tests; in the 12-state chain
    of masses (benchmarks) about a third of the tests need an LP.
    """
    t = resolve(tolerance_argument("max_rpi", tolerance, tol=tol))
    A = as_square("A", A)
    n = A.shape[0]
    check_set("max_rpi", "X", X, n, bounded=False)
    if W is not None:
        check_set("max_rpi", "W", W, n, zonotope=True, protocol=True, tolerance=t)
    max_iter = int(check_positive("max_rpi", "max_iter", max_iter, integer=True))
    H, h = constraint_rows(X, t)
    m = H.shape[0]
    rho = spectral_radius(A)
    lo, up = _box_of(H, h, t)
    rows = [H]
    rhs = [h]
    tau = np.zeros(m)
    taus = [tau.copy()]
    counts: list[int] = [m]
    Pk = np.eye(n)          # A^k
    det: int | None = None
    empty = False
    pool = np.zeros((0, n))  # points known to lie in the current O_k
    scale0 = float(np.max(np.abs(H)))
    k = 0
    with ProgressBar(max_iter, progress, "max_rpi") as bar:
        for k in range(max_iter):
            if W is not None:
                tau = tau + np.asarray(W.support(H @ Pk), dtype=float)   # now τ_{k+1}
            Pk = A @ Pk
            taus.append(tau.copy())
            G, g = H @ Pk, h - tau
            grow = float(np.max(np.abs(G)))
            if rho >= 1.0 and grow > 1e8 * max(scale0, 1.0):
                _diverged(A, rows, rhs, k, rho, taus, counts, t)
            G, g = _unit_rows(G, g)
            R, r = np.vstack(rows), np.concatenate(rhs)
            keep: list[int] = []
            lp: LinearProgram | None = None
            pts: list[np.ndarray] = []
            try:
                for i in range(m):
                    margin = t.feasibility * max(1.0, abs(g[i]))
                    if np.all(np.isfinite(lo)) and np.all(np.isfinite(up)):
                        ub = float(np.sum(np.maximum(G[i] * lo, G[i] * up)))
                        if ub <= g[i] + margin:
                            continue                       # redundant by the box bound
                    if pool.shape[0] and float(np.max(pool @ G[i])) > g[i] + margin:
                        keep.append(i)                     # a witness violates it
                        continue
                    if lp is None:
                        lp = LinearProgram(R, r, tolerance=t)
                    lpres = lp.maximize(G[i])
                    if lpres.status == "infeasible":
                        empty = True
                        break
                    if lpres.x is not None:
                        pts.append(lpres.x)
                        pool = np.vstack([pool, lpres.x[None, :]])
                    if not lpres.value <= g[i] + margin:
                        keep.append(i)
            except (NumericalError, SolverError) as exc:
                if rho >= 1.0:
                    _diverged(A, rows, rhs, k, rho, taus, counts, t)
                O_last = Polytope.from_hrep(R, r, tolerance=t)
                diag = MaxRPIResult(set=O_last, determination_index=None, iterations=k,
                                    converged=False, status="diverged",
                                    message=f"stopped at step {k}: {exc}",
                                    tightening=np.array(taus), rows_per_step=tuple(counts))
                raise NotConvergedError(
                    f"max_rpi: the LP on the constraint rows failed at step {k} (ρ(A) = "
                    f"{rho:.4g}): {exc}", last_iterate=O_last, diagnostics=diag) from None
            bar.update(k + 1, f"new rows={len(keep)}")
            if empty:
                break
            counts.append(len(keep))
            if not keep:
                det = k
                break
            rows.append(G[keep])
            rhs.append(g[keep])
            if pool.shape[0]:       # keep only the witnesses that satisfy the new rows
                ok = np.all(pool @ G[keep].T <= g[keep] + t.feasibility
                            * np.maximum(1.0, np.abs(g[keep])), axis=1)
                pool = pool[ok][-4 * m:]
    R, r = np.vstack(rows), np.concatenate(rhs)
    if empty or LinearProgram(R, r, tolerance=t).minimize(np.zeros(n)).status == "infeasible":
        O = Polytope.empty(n)
        res = MaxRPIResult(set=O, determination_index=k if empty else det,
                           iterations=len(counts), converged=True, status="empty",
                           message="no state can be kept in X: the maximal RPI set is empty",
                           tightening=np.array(taus), rows_per_step=tuple(counts))
        return (O, res) if return_diagnostics else O
    O = Polytope.from_hrep(R, r, tolerance=t)
    if det is None:
        diag = MaxRPIResult(set=O, determination_index=None, iterations=max_iter,
                            converged=False, status="max_iter",
                            message=f"not determined within max_iter = {max_iter} steps",
                            tightening=np.array(taus), rows_per_step=tuple(counts))
        raise NotConvergedError(
            f"max_rpi: the rows of step {max_iter} are still not redundant (ρ(A) = "
            f"{rho:.4g}); O_∞ may not be finitely determined — check that A "
            "is Schur, (H, A) observable and 0 ∈ int(X ⊖ F_∞), or raise max_iter",
            last_iterate=O, diagnostics=diag)
    verified = _verify(A, O, R, r, W, H, h, t) if verify else None
    if not return_diagnostics:
        return O
    fd = _finitely_determined(A, H, h, W, t)
    res = MaxRPIResult(set=O, determination_index=det, iterations=det + 1, converged=True,
                       status="converged",
                       message=f"determined at k* = {det} ({R.shape[0]} rows)",
                       tightening=np.array(taus[: det + 2]), rows_per_step=tuple(counts),
                       finitely_determined=fd, verified=verified)
    return O, res


def _unit_rows(G: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows scaled to unit norm (zero rows kept as they are)."""
    nrm = np.linalg.norm(G, axis=1)
    nrm = np.where(nrm > 0, nrm, 1.0)
    return G / nrm[:, None], g / nrm


def _box_of(H: np.ndarray, h: np.ndarray, t: Tolerance) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box of ``{x : H x <= h}`` by 2n LPs (±inf where unbounded)."""
    n = H.shape[1]
    lp = LinearProgram(H, h, tolerance=t)
    lo, up = np.full(n, -np.inf), np.full(n, np.inf)
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        rmax = lp.maximize(e)
        if rmax.status == "optimal":
            up[j] = rmax.value
        rmin = lp.minimize(e)
        if rmin.status == "optimal":
            lo[j] = rmin.value
    return lo, up


def _diverged(A: np.ndarray, rows: list, rhs: list, k: int, rho: float, taus: list,
              counts: list, t: Tolerance) -> None:
    O_last = Polytope.from_hrep(np.vstack(rows), np.concatenate(rhs), tolerance=t)
    diag = MaxRPIResult(set=O_last, determination_index=None, iterations=k, converged=False,
                        status="diverged",
                        message=f"the rows H A^k grew without bound by step {k}",
                        tightening=np.array(taus), rows_per_step=tuple(counts))
    raise NotConvergedError(
        f"max_rpi: the iterates diverge because the closed loop is not stable (spectral "
        f"radius ρ(A) = {rho:.4g} >= 1): the rows H A^k grew without bound by step {k}, so "
        "O_∞ is not finitely determined; stabilise the loop (e.g. A + B K with an LQR K) "
        "or bound X in the unstable directions", last_iterate=O_last, diagnostics=diag)


def _verify(A, O, R, r, W, H, h, t) -> bool:
    """``A O ⊕ W ⊆ O`` and ``O ⊆ X`` by LPs on O's rows."""
    lp = LinearProgram(R, r, tolerance=t)
    hw = W.support(R) if W is not None else np.zeros(R.shape[0])
    for i in range(R.shape[0]):
        v = lp.maximize(A.T @ R[i]).value + hw[i]
        if not v <= r[i] + 1e3 * t.feasibility * max(1.0, abs(r[i])):
            return False
    for i in range(H.shape[0]):
        if not lp.maximize(H[i]).value <= h[i] + 1e3 * t.feasibility * max(1.0, abs(h[i])):
            return False
    return True
