r"""MRIA-based tube MPC of 5.4, (5.41)–(5.47).

Lifted state z = (x, w(k−1)), with w(k) = F w(k−1) + G v(k−1), v ∈ V, w ∈ W, and
u = L x + M w(k−1) + v on the deviation; the tube is the MRIA set Γ* of (5.28)
(``rs.mria``).  The nominal lifted state is taken as y = (y_x, 0): its disturbance
part is zero, so the deviation z − y = (x − y_x, w(k−1)) follows exactly the lifted
closed loop (5.19)–(5.21) for which Γ* is robust invariant (Thm 5.3.1), and
z ∈ y ⊕ Γ* is kept for ever.  (With a free nominal disturbance part the deviation's
disturbance component would no longer be w(k−1), and the invariance of Γ* under the
state-dependent set g of (5.16) would not apply; this is the reading of "an analysis
similar to [53]" in 5.4.)  The constraints are (u, x) ∈ Ω, tightened by the support
function of Γ* along [G_u L + G_x, G_u M]; the measured w(k−1) is recovered from
consecutive states by Remark 5.2.1, w(k−1) = C⁺(x(k) − A x(k−1) − B u(k−1)).

Siblings: :mod:`controllers.robust.tube` (the tube MPC of Mayne, Seron & Raković, which
re-exports :class:`MRIATubeMPC`) and :mod:`controllers.robust._tube_nominal` (the nominal
problem both solve).
"""


from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from robustsets import Polytope, Zonotope
from robustsets.errors import (
    DimensionMismatchError,
    DisturbanceOutOfBoundsError,
    InfeasibleError,
    InvalidInputError,
)
from robustsets.lp import LinearProgram
from robustsets.tolerance import Tolerance, resolve
from robustsets.validation import as_matrix, as_square, as_vector, check_choice, tolerance_argument

from ..lqr import check_weights
from ._tube_nominal import _TUBE_SOLVERS, _nominal_terminal, _NominalProblem
from .constraints import SetLike, halfspaces, mixed_constraints, require_schur, system_matrices

__all__ = ["MRIATubeMPC"]


def _as_polytope(name: str, S: Any) -> Polytope:
    """A Polytope argument of the MRIA tube, converting a Zonotope exactly (its facets)."""
    if isinstance(S, Zonotope):
        try:
            return S.to_polytope()
        except InvalidInputError as exc:
            raise InvalidInputError(f"{name}: the MRIA tube works on polytopes and this "
                                    f"zonotope has too many facets ({exc})") from None
    if not isinstance(S, Polytope):
        raise InvalidInputError(f"{name} must be a Polytope or a Zonotope; got "
                                f"{type(S).__name__}")
    return S


class MRIATubeMPC:
    """MRIA-based tube MPC of 5.4, (5.41)–(5.47), on z = (x, w(k−1)).

    Parameters
    ----------
    A : (n, n) array_like
        State matrix of x(k+1) = A x + B u + C w(k) (5.12).
    B : (n, m) array_like
        Input matrix.
    C : (n, p) array_like
        Disturbance input matrix, full column rank.
    L : (m, n) array_like
        Feedback on the deviation, u = L x + M w(k−1) (5.18); A_L = A + B L Schur.
    M : (m, p) array_like
        Feedforward of the measured w(k−1).
    W : Polytope or Zonotope in R^p
        Disturbance set, w(k) ∈ W (a Zonotope is converted to its facets: the MRIA
        iteration of chapter 5 is polytopic).
    V : Polytope or Zonotope in R^l
        Innovation set of w(k) = F w(k−1) + G v(k−1), v ∈ V.
    Omega : Polytope in R^{m+n}
        The (u, x) constraints, u first.
    N : int
        Horizon.
    F : (p, p) array_like, optional
        Disturbance model (default identity: a rate bound).
    G : (p, l) array_like, optional
        Disturbance model (default identity).
    Q, R, P : array_like, optional
        Nominal cost weights (P default: Riccati solution).
    Gamma : Polytope in R^{n+p}, optional
        The tube; default ``rs.mria(A_L, C, W, V, F=F, G=G, BM=B M, **mria_options)``.
        Checked for robust invariance of the lifted closed loop (5.21): one LP per facet,
        accepted within ``tol.lp_residual``.  Note that ``rs.mria`` iterates from {0}
        and returns an iterate within its Hausdorff ``tol`` (default 1e-6) of Γ*, so the
        tube property x ∈ y ⊕ Γ holds up to that amount; pass an RPI superset for an
        exact guarantee.
    terminal_set : Polytope in R^n, optional
        Nominal terminal set (default: maximal PI set of y+ = A_L y in the tightened set).
    w_prev0 : (p,), optional
        w(−1) for the first call (default 0).
    on_violation : {"raise", "ignore"}
        Raise DisturbanceOutOfBoundsError when a measured w(k−1) leaves W (or the
        residual is not in the range of C) by more than ``disturbance_tol``.
    disturbance_tol : float
        Accepted excess of a measured w(k−1) over W.
    mria_options : dict, optional
        Keyword arguments of ``rs.mria`` for the default Γ.
    solver : {"clarabel", "osqp"}
        QP solver behind cvxpy.
    eps : float
        Absolute and relative tolerance of OSQP.
    tolerance : Tolerance, optional
        Tolerance policy.
    terminal_options : dict, optional
        Keyword arguments of ``rs.max_rpi`` for the default terminal set.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Notes
    -----
    ``u = ctrl(x)`` measures w(k−1) from the previous state and input, solves (5.46)
    with (x − y_0, w(k−1)) ∈ Γ* and returns u = v_0* + L (x − y_0*) + M w(k−1) (5.47).
    """

    def __init__(self, A: Any, B: Any, C: Any, L: Any, M: Any, W: SetLike, V: SetLike,
                 Omega: Polytope, N: int, F: Any = None, G: Any = None, Q: Any = None,
                 R: Any = None, *, P: Any = None, Gamma: Polytope | None = None,
                 terminal_set: Polytope | None = None, w_prev0: Any = None,
                 on_violation: str = "raise", disturbance_tol: float = 1e-6,
                 mria_options: dict | None = None, solver: str = "clarabel",
                 eps: float = 1e-7, tolerance: Tolerance | None = None,
                 terminal_options: dict | None = None, tol: Tolerance | None = None):
        self.tolerance = t = resolve(tolerance_argument("MRIATubeMPC", tolerance, tol=tol))
        self.A, self.B, self.L = system_matrices(A, B, L)
        n, m = self.B.shape
        self.n, self.m = n, m
        self.C = as_matrix("C", C, rows=n)
        p = self.C.shape[1]
        self.p = p
        if np.linalg.matrix_rank(self.C) < p:
            raise InvalidInputError("C must have full column rank (Remark 5.2.1: w(k−1) is "
                                    "recovered from consecutive states)")
        self.M = as_matrix("M", M, rows=m, cols=p)
        W, V = _as_polytope("W", W), _as_polytope("V", V)
        if W.dim != p:
            raise DimensionMismatchError(f"W must be a Polytope of dimension p = {p}")
        self.W, self.V = W, V
        self.F = np.eye(p) if F is None else as_square("F", F, p)
        self.G = np.eye(p, V.dim) if G is None else as_matrix("G", G, rows=p, cols=V.dim)
        if G is None and V.dim != p:
            raise DimensionMismatchError(f"G is needed: V has dimension {V.dim}, W has {p}")
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
            raise InvalidInputError(f"N must be a positive integer; got {N!r}")
        self.N = int(N)
        check_choice("solver", solver, _TUBE_SOLVERS)
        check_choice("on_violation", on_violation, ("raise", "ignore"))
        self.on_violation = on_violation
        self.disturbance_tol = float(disturbance_tol)
        self.AL = self.A + self.B @ self.L
        require_schur("A_L = A + B L", self.AL, t)
        self.omega = mixed_constraints(Omega, n, m, t)
        self.Omega = Omega
        if Gamma is None:
            from robustsets import mria

            options = dict(mria_options or {})
            options.pop("return_diagnostics", None)
            Gamma = mria(self.AL, self.C, W, V, F=self.F, G=self.G, BM=self.B @ self.M,
                         return_diagnostics=False, **options)
        if not isinstance(Gamma, Polytope) or Gamma.dim != n + p:
            raise InvalidInputError(f"Gamma must be a Polytope in R^{n + p} (x, w_prev)")
        self.Gamma = Gamma
        self._check_gamma()
        rows_e = np.hstack([self.omega.Gu @ self.L + self.omega.Gx, self.omega.Gu @ self.M])
        self.gbar = self.omega.g - np.asarray(Gamma.support(rows_e), dtype=float)
        if np.any(self.gbar < -t.feasibility):
            raise InfeasibleError("the constraints tightened by Γ* are empty: the MRIA tube "
                                  "is too large for Ω")
        GL = self.omega.Gu @ self.L + self.omega.Gx
        self.terminal_set = _nominal_terminal(self.AL, GL, self.gbar, terminal_set, t,
                                              terminal_options)
        self.Q, self.R, self.P = check_weights(Q, R, P, self.A, self.B, t)
        Hg, hg = halfspaces(Gamma, t)
        Hx, Hw = Hg[:, :n], Hg[:, n:]
        Ff, ff = halfspaces(self.terminal_set, t)
        self._nominal = _NominalProblem(self.A, self.B, self.omega.Gu, self.omega.Gx,
                                        self.gbar, Ff, ff, self.N, self.Q, self.R, self.P,
                                        -Hx, np.hstack([Hx, Hw]), hg, solver, eps)
        self._Hw, self._hw = halfspaces(W, t)
        self._Cpinv = np.linalg.pinv(self.C)
        self.w_prev0 = np.zeros(p) if w_prev0 is None else as_vector("w_prev0", w_prev0,
                                                                     size=p)
        self.last_nominal: tuple[np.ndarray, np.ndarray] | None = None
        self.last_w_prev: np.ndarray | None = None
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def tol(self) -> Tolerance:
        """Deprecated alias of :attr:`tolerance` (the tolerance policy)."""
        warnings.warn("MRIATubeMPC.tol is deprecated; use .tolerance", DeprecationWarning,
                      stacklevel=2)
        return self.tolerance

    def _check_gamma(self) -> None:
        """R(Γ) ⊆ Γ for the lifted loop (5.21): max over {z ∈ Γ, w ∈ (F z_w + G V) ∩ W} of
        each facet's a·(Ã z + B̃ w) is at most its bound (one LP per facet)."""
        n, p, t = self.n, self.p, self.tolerance
        Hg, hg = halfspaces(self.Gamma, t)
        Hv, hv = halfspaces(self.V, t)
        Hw, hw = halfspaces(self.W, t)
        l = self.V.dim
        # variables (z (n+p), w (p), v (l))
        nz = n + p
        rows = [np.hstack([Hg, np.zeros((Hg.shape[0], p + l))]),
                np.hstack([np.zeros((Hw.shape[0], nz)), Hw, np.zeros((Hw.shape[0], l))]),
                np.hstack([np.zeros((Hv.shape[0], nz + p)), Hv])]
        Aeq = np.hstack([np.zeros((p, n)), self.F, -np.eye(p), self.G])
        lp = LinearProgram(np.vstack(rows), np.r_[hg, hw, hv], Aeq, np.zeros(p), tolerance=t)
        At = np.block([[self.AL, self.B @ self.M], [np.zeros((p, n)), np.zeros((p, p))]])
        Bt = np.vstack([self.C, np.eye(p)])
        for a, b in zip(Hg, hg, strict=True):
            c = np.r_[a @ At, a @ Bt, np.zeros(l)]
            res = lp.maximize(c)
            # LP optima are accurate to the solver's feasibility tolerance: accept lp_residual
            if res.status != "optimal" or res.value > b + t.lp_residual * max(1.0, abs(b)):
                raise InvalidInputError("Gamma is not robust invariant for the lifted closed "
                                        "loop (5.21): R(Γ) ⊄ Γ")

    def reset(self, x0: Any, w_prev: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Start at x0 with w(−1) = w_prev (default ``w_prev0``); solve (5.46).

        Parameters
        ----------
        x0 : (n,) array_like
            Initial state.
        w_prev : (p,) array_like, optional
            w(−1).

        Returns
        -------
        tuple of numpy.ndarray
            Nominal states (N+1, n) and inputs (N, m).
        """
        xv = as_vector("x0", x0, size=self.n)
        w = self.w_prev0 if w_prev is None else as_vector("w_prev", w_prev, size=self.p)
        self._prev = None
        self.last_w_prev = w.copy()
        return self._solve(xv, w)

    def _solve(self, x: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Y, V = self._nominal.solve(np.r_[x, w])
        self.last_nominal = (Y, V)
        return Y, V

    def measure_w_prev(self, x: np.ndarray) -> np.ndarray:
        """w(k−1) = C⁺ (x(k) − A x(k−1) − B u(k−1)) (Remark 5.2.1), checked against W.

        Parameters
        ----------
        x : (n,) array
            The measured state x(k).

        Returns
        -------
        numpy.ndarray
            (p,) w(k−1) (``w_prev0`` before the first step).

        Raises
        ------
        DisturbanceOutOfBoundsError
            With ``on_violation="raise"``, when w(k−1) leaves W or C's range.
        """
        if self._prev is None:
            return self.w_prev0 if self.last_w_prev is None else self.last_w_prev
        xp, up = self._prev
        r = x - self.A @ xp - self.B @ up
        w = self._Cpinv @ r
        if self.on_violation == "raise":
            off_range = float(np.max(np.abs(self.C @ w - r), initial=0.0))
            excess = max(float(np.max(self._Hw @ w - self._hw)), off_range)
            if excess > self.disturbance_tol:
                raise DisturbanceOutOfBoundsError(
                    f"the measured disturbance w(k−1) = {w} leaves W (or C's range) by "
                    f"{excess:.3e}")
        return w

    def __call__(self, x: Any) -> np.ndarray:
        """(5.47): u = v_0* + L (x − y_0*) + M w(k−1).

        Parameters
        ----------
        x : (n,) array_like
            The measured state.

        Returns
        -------
        numpy.ndarray
            (m,) input.
        """
        xv = as_vector("x", x, size=self.n)
        w = self.measure_w_prev(xv)
        Y, V = self._solve(xv, w)
        u = V[0] + self.L @ (xv - Y[0]) + self.M @ w
        self.last_w_prev = w
        self._prev = (xv.copy(), u.copy())
        return u
