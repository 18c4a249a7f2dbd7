r"""A fixed-complexity RPI outer set by one linear program (any disturbance set).

Given template directions ``t_1, ..., t_r`` (rows of T), the template polytopes are
``X(c) = {x : T x <= c}``.  ``X(c)`` is robust positively invariant for
``x+ = A x + w, w ∈ W`` iff ``φ(c) <= c`` with

    φ_i(c) = max{ t_iᵀ A x : T x <= c } + h_W(t_i).

Trodden (2016), *A one-step approach to computing a polytopic robust positively
invariant set*, IEEE TAC 61(12), finds the fixed point ``c* = φ(c*)`` with one LP:

    maximise Σ_i c_i   over c ∈ R^r, x_1, ..., x_r ∈ R^n
    subject to  c_i <= t_iᵀ A x_i + h_W(t_i),   T x_i <= c   (i = 1..r).

Every feasible c satisfies ``c <= φ(c)``; φ is monotone, so the iterates ``φ^k(c)``
increase to the fixed point and ``c <= c*``: the maximiser is c*.  W enters only
through the r numbers ``h_W(t_i)`` (the maximising disturbance of each row is chosen
independently), so W may be any set with a support function — a Polytope with many
vertices in 10-D, a Zonotope.  The answer is verified afterwards by r LPs on ``X(c*)``.
"""

from __future__ import annotations

import math
from typing import Any, Literal, overload

import numpy as np

from ..errors import InvalidInputError, NotConvergedError
from ..lp import LinearProgram
from ..polytope import Polytope
from ..tolerance import Tolerance, resolve
from ..validation import as_matrix, as_square, tolerance_argument
from ._common import check_set, require_schur
from .results import TemplateRPIResult

__all__ = ["rpi_template", "modal_template", "MAX_LP_ENTRIES"]

#: the template LP is dense; templates whose LP would have more entries are refused
MAX_LP_ENTRIES = 4_000_000


def modal_template(A: Any, *, tolerance: Tolerance | None = None) -> np.ndarray:
    r"""Template directions in which a Schur A is contractive (the default of rpi_template).

    Parameters
    ----------
    A : (n, n) array
        Schur matrix, diagonalisable.
    tolerance : Tolerance, optional
        Tolerance policy (conditioning of the eigenvector matrix).

    Returns
    -------
    ndarray, shape (r, n)
        Unit rows ``T = Y V^{-1}``: in the real modal coordinates ``y = V^{-1} x``
        (``V^{-1} A V`` block-diagonal with a scalar λ per real eigenvalue and a block
        ``ρ R(θ)`` per complex pair), ``±e_j`` for a real eigenvalue and the q normals of
        a regular q-gon for a complex pair, q the least even number >= 4 with
        ``ρ / cos(π/q) <= (1 + ρ)/2``.

    Raises
    ------
    InvalidInputError
        A is not diagonalisable to working accuracy (ill-conditioned eigenvectors);
        pass ``template=`` to :func:`rpi_template` instead.

    Notes
    -----
    In these directions ``A X(c) ⊆ μ X(c)`` with ``μ = max (1 + ρ_j)/2 < 1`` for
    ``c`` constant on each block, so a template RPI set exists for every bounded W.
    O(n³) (one eigendecomposition); r <= n·q/2.
    """
    t = resolve(tolerance)
    A = as_square("A", A)
    n = A.shape[0]
    lam, Vc = np.linalg.eig(A)
    cond = np.linalg.cond(Vc)
    if not np.isfinite(cond) or cond > 1.0 / (t.rank * 1e3):
        raise InvalidInputError(
            f"modal_template: A is not diagonalisable to working accuracy (eigenvector "
            f"condition number {cond:.3g}); pass template= to rpi_template")
    cols: list[np.ndarray] = []
    blocks: list[tuple[int, float]] = []        # (size, rho)
    used = np.zeros(n, dtype=bool)
    for j in range(n):
        if used[j]:
            continue
        used[j] = True
        if abs(lam[j].imag) <= t.zero * max(1.0, abs(lam[j])) * 1e3:
            cols.append(np.real(Vc[:, j]))
            blocks.append((1, abs(lam[j])))
            continue
        k = int(np.argmin(np.where(used, np.inf, np.abs(lam - np.conj(lam[j])))))
        used[k] = True
        cols.extend([np.real(Vc[:, j]), np.imag(Vc[:, j])])
        blocks.append((2, abs(lam[j])))
    V = np.column_stack(cols)
    Vinv = np.linalg.inv(V)
    rows: list[np.ndarray] = []
    pos = 0
    for size, rho in blocks:
        if size == 1:
            e = np.zeros(n)
            e[pos] = 1.0
            rows.extend([e, -e])
        else:
            mu = 0.5 * (1.0 + rho)
            angle = math.acos(min(rho / mu, 1.0))  # the polygon's half-angle budget
            q = 64 if angle == 0.0 else min(64, max(4, 2 * math.ceil(0.5 * math.pi / angle)))
            for ang in 2.0 * math.pi * np.arange(q) / q:
                e = np.zeros(n)
                e[pos], e[pos + 1] = math.cos(ang), math.sin(ang)
                rows.append(e)
        pos += size
    T = np.array(rows) @ Vinv
    return T / np.linalg.norm(T, axis=1)[:, None]


@overload
def rpi_template(A: Any, W: Any, template: Any = ..., *,
                 tolerance: Tolerance | None = ..., return_diagnostics: Literal[False] = ...,
                 tol: Tolerance | None = ...) -> Polytope: ...


@overload
def rpi_template(A: Any, W: Any, template: Any = ..., *,
                 tolerance: Tolerance | None = ..., return_diagnostics: Literal[True],
                 tol: Tolerance | None = ...) -> tuple[Polytope, TemplateRPIResult]: ...


def rpi_template(A: Any, W: Any, template: Any = None, *,
                 tolerance: Tolerance | None = None, return_diagnostics: bool = False,
                 tol: Tolerance | None = None
                 ) -> Polytope | tuple[Polytope, TemplateRPIResult]:
    r"""RPI set ``{x : T x <= c*}`` of fixed complexity by one LP (Trodden 2016).

    Parameters
    ----------
    A : (n, n) array
        Schur matrix of ``x+ = A x + w``.
    W : ConvexSet
        Bounded non-empty disturbance set (a Polytope, a Zonotope or any
        :class:`~robustsets.ConvexSet`); only its support function in the r template
        directions is used.
    template : (r, n) array, optional
        Template directions (rows); default :func:`modal_template` (A must then be
        diagonalisable).
    tolerance : Tolerance, optional
        Tolerance policy.
    return_diagnostics : bool
        Also return a :class:`~robustsets.invariance.TemplateRPIResult`.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    Polytope or tuple
        ``X(c*) = {x : T x <= c*}`` (H-data, r rows), or ``(X, result)``.

    Raises
    ------
    UnstableSystemError
        ρ(A) >= 1.
    InvalidInputError
        Bad template shape, or a template LP above :data:`MAX_LP_ENTRIES` entries.
    NotConvergedError
        The LP is unbounded or infeasible (no RPI set of this template exists, e.g. a
        template in which A is not contractive), or the verification failed.

    Notes
    -----
    The LP (module docstring) has ``r (n + 1)`` variables and ``r (r + 1)`` rows; it is
    solved once by :class:`~robustsets.lp.LinearProgram` (HiGHS beyond 20 variables).
    ``X(c*)`` is RPI (``A X ⊕ W ⊆ X``, checked by r LPs) and contains the mRPI set
    ``F_∞`` (every non-empty closed RPI set does, A being Schur).  It is not ε-close to
    F_∞: its error is that of the template.  Cost: one LP of the size above plus r
    verification LPs on n variables.
    """
    t = resolve(tolerance_argument("rpi_template", tolerance, tol=tol))
    A = as_square("A", A)
    n = A.shape[0]
    check_set("rpi_template", "W", W, n, zonotope=True, protocol=True, tolerance=t)
    require_schur("rpi_template", "A", A)
    T = modal_template(A, tolerance=t) if template is None else as_matrix(
        "template", template, cols=n, allow_empty_rows=False)
    nrm = np.linalg.norm(T, axis=1)
    if np.any(nrm <= t.zero):
        raise InvalidInputError("rpi_template: template has a zero row")
    T = T / nrm[:, None]
    r = T.shape[0]
    nv = r + r * n
    rows_count = r + r * r
    if nv * rows_count > MAX_LP_ENTRIES:
        raise InvalidInputError(
            f"rpi_template: a template of {r} rows in R^{n} gives an LP with "
            f"{rows_count} x {nv} entries (limit {MAX_LP_ENTRIES}); use fewer directions")
    d = np.asarray(W.support(T), dtype=float)
    TA = T @ A
    M = np.zeros((rows_count, nv))
    for i in range(r):
        M[i, i] = 1.0
        M[i, r + i * n: r + (i + 1) * n] = -TA[i]
        blk = slice(r + r * i, r + r * (i + 1))
        M[blk, r + i * n: r + (i + 1) * n] = T
        M[blk, :r] = -np.eye(r)
    rhs = np.r_[d, np.zeros(r * r)]
    lp = LinearProgram(M, rhs, tolerance=t)
    res = lp.maximize(np.r_[np.ones(r), np.zeros(r * n)])
    if res.status != "optimal" or res.x is None:
        raise NotConvergedError(
            f"rpi_template: the template LP is {res.status}: no RPI set {{T x <= c}} with "
            "these directions was found (A must be contractive in the template; try the "
            "default modal template or more directions)")
    c = res.x[:r]
    X = Polytope.from_hrep(T, c, tolerance=t)
    check = LinearProgram(T, c, tolerance=t)
    phi = np.array([check.maximize(TA[i]).value for i in range(r)]) + d
    slack = 1e3 * t.feasibility * np.maximum(1.0, np.abs(c))
    verified = bool(np.all(phi <= c + slack))
    if not verified:
        raise NotConvergedError(
            "rpi_template: the LP answer failed the invariance check "
            f"(max violation {float(np.max(phi - c)):.3e}); the data may be badly scaled")
    if not return_diagnostics:
        return X
    out = TemplateRPIResult(set=X, template=T, offsets=c, iterations=1, converged=True,
                            status="converged",
                            message=f"fixed point of the {r}-row template by one LP; "
                                    "A X ⊕ W ⊆ X verified",
                            verified=verified)
    return X, out
