"""The one place that talks to LP solvers.

Backends
--------
*Dense simplex* (:mod:`robustsets._simplex`) for systems with at most
:data:`FAST_MAX_N` variables (after the equalities are eliminated through an orthonormal
null-space basis ``x = x0 + N z``; variable bounds become rows): a warm-started vertex
simplex in numpy whose re-solve costs tens of microseconds, where HiGHS pays a per-run
overhead of about a millisecond even when its warm start needs only a few iterations.
The bound :data:`FAST_MAX_N` was set by timing both backends on random dense systems
(n = 2 to 30, m = 8 to 1000, warm sequences of objectives): beyond about 20 variables
HiGHS's sparse LU wins as n grows.

*HiGHS* through ``highspy``, one model per constraint system re-solved for each new
objective, built on first use: it is the fallback whenever the dense simplex cannot
certify its answer (iteration cap, near-singular basis, no vertex — a lineality space —
suspected unboundedness or infeasibility, residual too large).  A system on which more
than :data:`FAST_MISSES` solves (and a quarter of the successes) fell back is handed to
HiGHS for good.

Batches
-------
:meth:`LinearProgram.maximize_batch` solves many objectives over one system: from
:data:`BATCH_MIN` objectives on, the dense path advances them together
(:mod:`robustsets._simplex_batch`: one numpy call per pivot step for all of them, with
the same certificates), and whatever the batch does not certify is solved one by one.

Certificates
------------
An answer of the dense simplex is returned only with its certificate: a basis of n
tight rows whose fresh inverse has condition number at most ``1/Tolerance.rank``,
``G x <= h + Tolerance.feasibility · (1 + max |h|)`` (rows scaled to unit norm), and
multipliers ``λ = G_B^{-T} c >= −Tolerance.feasibility · ‖c‖`` with
``‖I − G_B^{-1} G_B‖_max <= Tolerance.feasibility`` (so ``c = G_Bᵀ λ`` to that accuracy).
Every returned point, from either backend, is re-checked against the original
constraints (inequalities, equalities, bounds): HiGHS's answers raise
:class:`~robustsets.errors.NumericalError` above ``Tolerance.lp_residual`` with the
measured residual, the dense simplex's answers fall back to HiGHS instead.  Every
HiGHS status is mapped explicitly (optimal, infeasible, unbounded; anything else raises
:class:`~robustsets.errors.SolverError`).

:meth:`LinearProgram.shadow_vertices` exposes the dense simplex's shadow-vertex walk
(:mod:`robustsets._simplex_shadow`: 2-D images of the feasible set, used by projection
to 2-D).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ._simplex import DenseSimplex
from ._simplex_batch import maximize_batch as _dense_batch
from ._simplex_shadow import shadow_walk as _dense_shadow
from .errors import NumericalError, SolverError
from .tolerance import Tolerance, resolve
from .validation import tolerance_argument

__all__ = ["LPResult", "LinearProgram", "solve_lp"]

try:  # the core class skips the Python wrapper's callback machinery and its banner
    from highspy._core import _Highs as _HighsClass
except ImportError:  # pragma: no cover - older or newer highspy layouts
    from highspy import Highs as _HighsClass
import highspy

_INF = highspy.kHighsInf
#: HiGHS's default ``infinite_bound`` option: data at or above it is read as infinite
_INFINITE_BOUND = 1e20
#: the dense simplex is used for systems with at most this many variables (measured:
#: see the module docstring)
FAST_MAX_N = 20
#: the dense simplex is dropped for a system once more than this many solves (and
#: more than a quarter of its successes) had to fall back to HiGHS
FAST_MISSES = 4
_MS = highspy.HighsModelStatus
#: :meth:`LinearProgram.maximize_batch` uses the vectorised simplex from this many
#: objectives on (fewer: the sequential loop).  Measured on the 2-core machine (random
#: 4n × n systems, fresh model each run — a crash per objective —, ms, batch vs loop,
#: 10th percentile): k = 2: n = 2: 0.60 vs 0.44, n = 4: 0.75 vs 0.70, n = 8: 1.29 vs
#: 0.97, n = 16: 2.07 vs 1.58; k = 4: n = 2: 0.59 vs 1.25, n = 3: 0.69 vs 0.87, n = 4:
#: 0.76 vs 1.16, n = 8: 1.34 vs 1.60, n = 16: 2.36 vs 6.09; k = 20: n = 4: 1.00 vs
#: 2.71, n = 20: 4.5 vs 32; k = 80: n = 4: 1.6 vs 6.9, n = 20: 19 vs 124.
BATCH_MIN = 4
#: ... and while the system has at most this many rows per variable: on tall systems the
#: batch's O(k m n) arithmetic per step outweighs the calls it saves, and each warm
#: sequential solve needs few pivots.  Measured (ms, batch vs loop, k = 20 unless
#: stated): n = 2, m = 1000: 5.1 vs 1.8; n = 4, m = 500: 6.9 vs 9.1; n = 4, m = 1000: 9.0
#: vs 10.2 (k = 80: 41.6 vs 33.7); n = 4, m = 2000, k = 40: 34 vs 23; n = 6, m = 1000:
#: 15.6 vs 18.4; n = 6, m = 2000: 19.3 vs 19.0; n = 10, m = 500: 10.9 vs 35.3; n = 10,
#: m = 2000: 40 vs 43; n = 20, m = 400, k = 40: 46 vs 130.
BATCH_MAX_ROWS_PER_VAR = 150


@dataclass(frozen=True)
class LPResult:
    """Outcome of one LP ``min c·x``.

    Attributes
    ----------
    status
        ``"optimal"``, ``"infeasible"`` or ``"unbounded"``.
    x
        An optimal point (``None`` unless optimal).
    value
        Optimal value ``c·x``; ``+inf`` when infeasible, ``-inf`` when unbounded.
    """

    status: str
    x: np.ndarray | None
    value: float

    @property
    def optimal(self) -> bool:
        """Whether the LP was solved to optimality."""
        return self.status == "optimal"


class LinearProgram:
    """Reusable LP ``min c·x  s.t.  A x <= b,  Aeq x = beq,  lower <= x <= upper``.

    The constraint system is fixed; :meth:`minimize` and :meth:`maximize` only change the
    objective, so consecutive solves are warm started (module docstring: the dense
    simplex for n <= FAST_MAX_N, HiGHS otherwise and as the fallback).  Cost per warm
    solve: O(m n) per pivot, typically a few pivots (tens of µs) on the dense path;
    about 0.2–1 ms with HiGHS; :meth:`maximize_batch` for many objectives at once.
    ``fast_solves`` and ``highs_solves`` count the solves answered by each backend.

    Parameters
    ----------
    A : array_like
        Inequality matrix (m, n); m may be 0.
    b : array_like
        Inequality right-hand side (m,).
    Aeq : array_like, optional
        Equality matrix (p, n).
    beq : array_like, optional
        Equality right-hand side (p,).
    lower : array_like, optional
        Variable lower bounds (n,), default −inf.
    upper : array_like, optional
        Variable upper bounds (n,), default +inf.
    tolerance : Tolerance, optional
        Tolerance policy; ``lp_residual`` bounds the accepted constraint violation.
    n : int, optional
        Number of variables when ``A`` has no rows and no columns to read it from.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Raises
    ------
    NumericalError
        When the data reaches the solver's infinite-bound range (rescale the problem).

    Notes
    -----
    Building costs O(m n) (plus the dense simplex's set-up, an SVD of the equalities);
    the HiGHS model is built on the first solve that needs it.
    """

    def __init__(self, A: np.ndarray, b: np.ndarray, Aeq: np.ndarray | None = None,
                 beq: np.ndarray | None = None, lower: np.ndarray | None = None,
                 upper: np.ndarray | None = None, *, tolerance: Tolerance | None = None,
                 n: int | None = None, tol: Tolerance | None = None):
        A = np.asarray(A, dtype=float)
        n = A.shape[1] if A.ndim == 2 else int(n or 0)
        A = A.reshape(-1, n)
        b = np.asarray(b, dtype=float).reshape(-1)
        if Aeq is None or np.size(Aeq) == 0:
            Aeq = np.zeros((0, n))
            beq = np.zeros(0)
        Aeq = np.asarray(Aeq, dtype=float).reshape(-1, n)
        beq = np.asarray(beq, dtype=float).reshape(-1)
        self.n = n
        self.A, self.b, self.Aeq, self.beq = A, b, Aeq, beq
        self.lower = np.full(n, -np.inf) if lower is None else np.asarray(lower, float)
        self.upper = np.full(n, np.inf) if upper is None else np.asarray(upper, float)
        self.tolerance = resolve(tolerance_argument("LinearProgram", tolerance, tol=tol))
        self._scale = 1.0 + max(np.max(np.abs(b), initial=0.0), np.max(np.abs(beq), initial=0.0))
        big = _INFINITE_BOUND
        finite = np.concatenate([b, beq, self.lower[np.isfinite(self.lower)],
                                 self.upper[np.isfinite(self.upper)], A.reshape(-1),
                                 Aeq.reshape(-1)])
        if finite.size and float(np.max(np.abs(finite))) >= big:
            raise NumericalError(
                f"LP data has magnitude {float(np.max(np.abs(finite))):.3e}, beyond the LP "
                f"solver's range ({big:.0e} counts as infinite); rescale the problem")
        self._idx = np.arange(n, dtype=np.int32)
        self._bounded_vars = bool(np.isfinite(self.lower).any() or np.isfinite(self.upper).any())
        self._h = None  # HiGHS model, built at the first solve that needs it
        self._fast: DenseSimplex | None = None
        self._x0 = np.zeros(n)
        self._N: np.ndarray | None = None
        self.fast_solves = 0
        self.highs_solves = 0
        self._fast_misses = 0
        if 1 <= n <= FAST_MAX_N:
            self._setup_fast()

    @property
    def tol(self) -> Tolerance:
        """Deprecated alias of :attr:`tolerance` (the tolerance policy)."""
        warnings.warn("LinearProgram.tol is deprecated; use LinearProgram.tolerance",
                      DeprecationWarning, stacklevel=2)
        return self.tolerance

    def _setup_fast(self) -> None:
        """The dense simplex on ``{z : G z <= h}`` with ``x = x0 + N z`` (bounds as rows,
        equalities through an orthonormal basis ``N`` of their null space)."""
        n, A, b = self.n, self.A, self.b
        lo, up = np.isfinite(self.lower), np.isfinite(self.upper)
        if lo.any() or up.any():
            I = np.eye(n)
            A = np.vstack([A, -I[lo], I[up]])
            b = np.r_[b, -self.lower[lo], self.upper[up]]
        if self.Aeq.shape[0]:
            U, S, Vt = np.linalg.svd(self.Aeq)
            r = int(np.sum(S > self.tolerance.rank * S[0])) if S.size and S[0] > 0 else 0
            x0 = Vt[:r].T @ ((U[:, :r].T @ self.beq) / S[:r])
            if float(np.max(np.abs(self.Aeq @ x0 - self.beq))) > \
                    self.tolerance.lp_residual * self._scale or r == n:
                return  # inconsistent or a single point: HiGHS decides
            N = Vt[r:].T
            self._x0, self._N = x0, N
            G, h = A @ N, b - A @ x0
        else:
            G, h = A, b
        if G.shape[0] < G.shape[1]:  # fewer rows than free variables: no vertex
            return
        self._fast = DenseSimplex(G, h, self.tolerance)

    def _highs(self):
        """The HiGHS model of the system (built once, on first use)."""
        if self._h is not None:
            return self._h
        A, Aeq, n = self.A, self.Aeq, self.n
        h = _HighsClass()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("log_to_console", False)
        M = np.vstack([A, Aeq])
        rows = M.shape[0]
        start = (np.arange(0, rows * n + 1, rows, dtype=np.int32) if rows
                 else np.zeros(n + 1, dtype=np.int32))
        index = np.tile(np.arange(rows, dtype=np.int32), n)
        value = np.ascontiguousarray(M.T).reshape(-1)
        # the array overload copies the data in C (the HighsLp attribute setters cost
        # ~1 ms for a 900 x 6 model)
        h.passModel(n, rows, rows * n, int(highspy.MatrixFormat.kColwise),
                    int(highspy.ObjSense.kMinimize), 0.0, np.zeros(n),
                    np.where(np.isfinite(self.lower), self.lower, -_INF),
                    np.where(np.isfinite(self.upper), self.upper, _INF),
                    np.concatenate([np.full(A.shape[0], -_INF), self.beq]),
                    np.concatenate([self.b, self.beq]), start, index, value,
                    np.zeros(n, dtype=np.int32))
        self._h = h
        return h

    def shadow_vertices(self, c1: np.ndarray, c2: np.ndarray) -> np.ndarray | None:
        """Vertices maximising ``(cos θ c1 + sin θ c2)·x`` as θ sweeps ``[0, 2π)``.

        Parameters
        ----------
        c1, c2 : ndarray
            The two objective directions (n,).

        Returns
        -------
        ndarray or None
            Points (k, n) in angular order, or None (see below).

        Notes
        -----
        The shadow-vertex walk of the dense simplex
        (:func:`~robustsets._simplex_shadow.shadow_walk`): the rows returned are feasible
        points (checked like every LP answer) whose images ``(c1·x, c2·x)`` are the
        vertices of the 2-D image of the feasible set, in angular order.  The walk
        certifies the support function in every direction, so the 2-D image is the
        convex hull of the images of these points.  None when the dense simplex does not
        apply or cannot finish or certify (unbounded or infeasible system, pivot cap,
        failed check); callers then use LPs.
        """
        fast = self._fast
        if fast is None or not fast.usable:
            return None
        c1 = np.asarray(c1, dtype=float).reshape(self.n)
        c2 = np.asarray(c2, dtype=float).reshape(self.n)
        N = self._N
        Z = _dense_shadow(fast, c1 if N is None else c1 @ N, c2 if N is None else c2 @ N)
        if Z is None:
            return None
        X = Z if N is None else self._x0 + Z @ N.T
        if self._violation(X) > self.tolerance.lp_residual * self._scale:
            return None
        return X

    def _fast_max(self, c: np.ndarray) -> np.ndarray | None:
        """A maximiser of ``c·x`` by the dense simplex, or None when it cannot certify
        one (the caller falls back to HiGHS)."""
        fast = self._fast
        assert fast is not None
        N = self._N
        status, z, _ = fast.maximize(c if N is None else c @ N)
        if status != "optimal" or z is None:
            self._fast_misses += 1
            if self._fast_misses > max(FAST_MISSES, self.fast_solves // 4):
                self._fast = None  # this system defeats the dense simplex: HiGHS from now
            return None
        x = z if N is None else self._x0 + N @ z
        if self._violation(x) > self.tolerance.lp_residual * self._scale:
            return None
        self.fast_solves += 1
        return x

    def minimize(self, c: np.ndarray) -> LPResult:
        """Solve ``min c·x`` over the fixed constraints.

        Parameters
        ----------
        c : array_like
            Objective (n,).

        Returns
        -------
        LPResult
            Status, a minimiser and the minimum.

        Raises
        ------
        NumericalError
            When HiGHS's point violates the constraints beyond ``lp_residual``.
        SolverError
            For any HiGHS status other than optimal, infeasible, unbounded.

        Notes
        -----
        Dense simplex (warm started) when it certifies its answer, else HiGHS.
        """
        c = np.asarray(c, dtype=float).reshape(self.n)
        if self._fast is not None and self._fast.usable:
            x = self._fast_max(-c)
            if x is not None:
                return LPResult("optimal", x, float(c @ x))
        return self._minimize_highs(c)

    def _minimize_highs(self, c: np.ndarray) -> LPResult:
        if self.n == 0:
            return self._empty_dim_result()
        h = self._highs()
        self.highs_solves += 1
        h.changeColsCost(self.n, self._idx, c)
        h.run()
        status = h.getModelStatus()
        if status == _MS.kOptimal:
            x = np.array(h.getSolution().col_value, dtype=float)
            self._check(x)
            return LPResult("optimal", x, float(c @ x))
        if status == _MS.kInfeasible:
            return LPResult("infeasible", None, np.inf)
        if status == _MS.kUnbounded:
            return LPResult("unbounded", None, -np.inf)
        if status == _MS.kModelEmpty:  # no rows: optimise over the bounds alone
            return self._bounds_only(c)
        if status == _MS.kUnboundedOrInfeasible:
            # decide with a zero objective: feasible means the original was unbounded
            h.changeColsCost(self.n, self._idx, np.zeros(self.n))
            h.run()
            if h.getModelStatus() == _MS.kOptimal:
                return LPResult("unbounded", None, -np.inf)
            return LPResult("infeasible", None, np.inf)
        raise SolverError(f"HiGHS stopped with model status {status.name}; "
                          "rescale the data or loosen the tolerance policy")

    def maximize(self, c: np.ndarray) -> LPResult:
        """Solve ``max c·x``; ``value`` is the maximum (``+inf`` when unbounded).

        Parameters
        ----------
        c : array_like
            Objective (n,).

        Returns
        -------
        LPResult
            Status, a maximiser and the maximum.

        Notes
        -----
        As :meth:`minimize` (same backends, same errors).
        """
        c = np.asarray(c, dtype=float).reshape(self.n)
        if self._fast is not None and self._fast.usable:
            x = self._fast_max(c)
            if x is not None:
                return LPResult("optimal", x, float(c @ x))
        res = self._minimize_highs(-c)
        if res.status == "infeasible":
            return LPResult("infeasible", None, -np.inf)
        if res.status == "unbounded":
            return LPResult("unbounded", None, np.inf)
        return LPResult("optimal", res.x, -res.value)

    def maximize_batch(self, C: np.ndarray) -> list[LPResult]:
        r"""Solve ``max c_i·x`` for every row ``c_i`` of C; the same answers as
        ``[self.maximize(c) for c in C]``.

        Parameters
        ----------
        C : array_like
            Objectives (k, n).

        Returns
        -------
        list of LPResult
            One result per row of C (the maximum ``c_i·x``; ``+inf`` when unbounded,
            ``-inf`` when infeasible).  Where the maximiser is not unique the point may
            differ from the one :meth:`maximize` would return; the value agrees within
            the tolerances.

        Raises
        ------
        NumericalError
            As :meth:`maximize`.
        SolverError
            As :meth:`maximize`.

        Notes
        -----
        Dense path (n <= FAST_MAX_N, at least :data:`BATCH_MIN` objectives, at most
        :data:`BATCH_MAX_ROWS_PER_VAR` rows per variable): the objectives are solved
        together by the
        vectorised simplex of :mod:`robustsets._simplex_batch` — on a fresh model whose
        origin is feasible a crash per objective (n batched steps), otherwise a screen of
        the cached optimal bases (``λ = c G_B^{-1} >= 0`` certifies a cached vertex with
        no pivot); then batched pivots with one numpy call per step for all objectives,
        then the batched certificate.  Its cost is O(n k (m n + n²)) for the crash or
        O(k q n²) for the screen (q <= 64 cached bases), plus O(k (m n + n²)) per batched
        pivot, in O(1) numpy calls per step instead of O(k).  An objective the batch
        does not certify (suspected unboundedness, degenerate stalls, pivot cap, failed
        certificate), and every objective when the dense simplex does not apply, is
        solved by :meth:`maximize` — the reference path, with its HiGHS fallback.
        Every returned point is re-checked against the original constraints.
        """
        C = np.asarray(C, dtype=float).reshape(-1, self.n)
        out: list[LPResult | None] = [None] * C.shape[0]
        fast = self._fast
        if (C.shape[0] >= BATCH_MIN and fast is not None and fast.usable
                and fast.m <= BATCH_MAX_ROWS_PER_VAR * fast.n):
            N = self._N
            ok, Z = _dense_batch(fast, C if N is None else C @ N)
            if ok.any():
                Xs = Z[ok] if N is None else self._x0 + Z[ok] @ N.T
                good = self._violations(Xs) <= self.tolerance.lp_residual * self._scale
                vals = np.einsum("ij,ij->i", C[ok], Xs)
                for i, x, v, g in zip(np.flatnonzero(ok).tolist(), Xs, vals, good,
                                      strict=True):
                    if g:
                        out[i] = LPResult("optimal", x, float(v))
                self.fast_solves += int(good.sum())
        return [r if r is not None else self.maximize(c) for r, c in zip(out, C, strict=True)]

    def _violations(self, X: np.ndarray) -> np.ndarray:
        """Largest violation of the original constraints at each row of X (k,)."""
        viol = np.zeros(X.shape[0])
        if self.A.shape[0]:
            viol = np.maximum(viol, (X @ self.A.T - self.b).max(axis=1))
        if self.Aeq.shape[0]:
            viol = np.maximum(viol, np.abs(X @ self.Aeq.T - self.beq).max(axis=1))
        if self._bounded_vars:
            viol = np.maximum(viol, np.maximum(self.lower - X, X - self.upper).max(axis=1))
        return viol

    def _bounds_only(self, c: np.ndarray) -> LPResult:
        if np.any(self.lower > self.upper):
            return LPResult("infeasible", None, np.inf)
        x = np.where(c > 0, self.lower, self.upper)
        x = np.where(c == 0, np.where(np.isfinite(self.lower), self.lower,
                                      np.where(np.isfinite(self.upper), self.upper, 0.0)), x)
        if not np.all(np.isfinite(x)):
            return LPResult("unbounded", None, -np.inf)
        return LPResult("optimal", x, float(c @ x))

    def _empty_dim_result(self) -> LPResult:
        feasible = bool(np.all(self.b >= -self.tolerance.lp_residual) and
                        np.all(np.abs(self.beq) <= self.tolerance.lp_residual))
        return LPResult("optimal", np.zeros(0), 0.0) if feasible else LPResult(
            "infeasible", None, np.inf)

    def _violation(self, x: np.ndarray) -> float:
        """Largest violation of the original constraints (inequalities, equalities,
        bounds) at ``x``, a point (n,) or a batch of points (k, n)."""
        viol = float((x @ self.A.T - self.b).max()) if self.A.shape[0] else 0.0
        if self.Aeq.shape[0]:
            viol = max(viol, float(np.abs(x @ self.Aeq.T - self.beq).max()))
        if self._bounded_vars:
            viol = max(viol, float(np.max(self.lower - x, initial=0.0)),
                       float(np.max(x - self.upper, initial=0.0)))
        return viol

    def _check(self, x: np.ndarray) -> None:
        viol = self._violation(x)
        if viol > self.tolerance.lp_residual * self._scale:
            raise NumericalError(
                f"LP solution violates its constraints by {viol:.3e} "
                f"(accepted: {self.tolerance.lp_residual * self._scale:.3e}); the data is badly "
                "scaled or nearly degenerate")


def solve_lp(c: np.ndarray, A: np.ndarray, b: np.ndarray, Aeq: np.ndarray | None = None,
             beq: np.ndarray | None = None, lower: np.ndarray | None = None,
             upper: np.ndarray | None = None, *, tolerance: Tolerance | None = None,
             tol: Tolerance | None = None) -> LPResult:
    """Solve one LP ``min c·x  s.t.  A x <= b, Aeq x = beq, lower <= x <= upper``.

    Parameters
    ----------
    c : array_like
        Objective (n,).
    A : array_like
        Inequality matrix (m, n).
    b : array_like
        Inequality right-hand side (m,).
    Aeq : array_like, optional
        Equality matrix (p, n).
    beq : array_like, optional
        Equality right-hand side (p,).
    lower : array_like, optional
        Variable lower bounds (n,).
    upper : array_like, optional
        Variable upper bounds (n,).
    tolerance : Tolerance, optional
        Tolerance policy.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Returns
    -------
    LPResult
        Status, optimal point and value.

    Notes
    -----
    One :class:`LinearProgram` built and solved once (see its cost).
    """
    c = np.asarray(c, dtype=float)
    tolerance = tolerance_argument("solve_lp", tolerance, tol=tol)
    return LinearProgram(A, b, Aeq, beq, lower, upper, tolerance=tolerance,
                         n=c.size).minimize(c)
