"""Robust MPC with the tightened constraints of chapter 4 and a quadratic cost (4.4).

At each step, for the measured state x,

    min_u  Σ_{i=0}^{N−1} (x_iᵀ Q x_i + u_iᵀ R u_i) + x_Nᵀ S_f x_N
    s.t.   x_0 = x,  x_{i+1} = A x_i + B u_i,  (u_i, x_i) ∈ Ω_i (4.6),  x_N ∈ X_f (4.7),

with S_f the solution of the discrete-time algebraic Riccati equation (4.4).  The
feasible set is C(x) of the optimization-free controller, so both have the same region
of attraction R (4.4); the shifted optimal plan corrected by K is feasible at the next
step (Thm 4.2.1), hence recursive feasibility.

Solvers (all built once at construction, warm started):

``"clarabel"`` / ``"osqp"``
    cvxpy, a parameterised (DPP) problem with the state as the only parameter — condensed
    in u (default) or sparse in (x, u) — solved by Clarabel or by OSQP through cvxpy.
``"osqp-direct"``
    OSQP called directly on the condensed QP in u = (u_0, ..., u_{N−1}): the Hessian and
    constraint matrix are factorised once; each step only updates q and the upper bounds
    (both affine in x) and re-solves from the previous solution.
"""

from __future__ import annotations

import warnings
from typing import Any, Literal, overload

import numpy as np

from robustsets import Polytope, ProjectedPolytope
from robustsets.errors import InfeasibleError, SolverError
from robustsets.tolerance import Tolerance, resolve
from robustsets.validation import as_vector, check_choice, tolerance_argument

from ..lqr import check_weights, psd_factor
from .constraints import SetLike, backward_region, halfspaces, tightened_design

__all__ = ["RobustMPC", "SOLVERS"]

SOLVERS = ("clarabel", "osqp", "osqp-direct")


class RobustMPC:
    """Robust MPC on the tightened constraints (4.6)–(4.7) with the quadratic cost of 4.4.

    Parameters
    ----------
    A, B, K, W, Omega, N, terminal_set
        As for :class:`~controllers.robust.OptimizationFreeController` (K defines the
        tightening and the default terminal set; it is not the MPC's feedback).
    Q : (n, n) array_like, optional
        Stage state weight (default identity).
    R : (m, m) array_like, optional
        Stage input weight (default identity).
    P : (n, n) array_like, optional
        Terminal weight (default: the Riccati solution S_f of (A, B, Q, R),
        :func:`controllers.lqr.riccati`).
    solver : {"clarabel", "osqp", "osqp-direct"}
        See the module docstring.
    formulation : {"condensed", "sparse"}
        cvxpy model: in the inputs only (default; the smallest DPP problem) or in
        (x_0..x_N, u_0..u_{N−1}) with the dynamics as equalities.
    eps : float
        Absolute and relative tolerance of OSQP (both paths), default 1e-7.
    tolerance : Tolerance, optional
        Tolerance policy.
    terminal_options : dict, optional
        Passed to ``robustsets.max_rpi`` for the default X_f.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Raises
    ------
    InvalidInputError
        Bad shapes, options or weights (see :func:`controllers.lqr.check_weights`).

    Notes
    -----
    One QP per call with N m inputs (condensed) or N (n + m) + n variables (cvxpy), and
    N r + q inequality rows.  ``u = ctrl(x)`` returns the first optimal input;
    :attr:`last_solution` holds the optimal (u, x) sequences.  InfeasibleError when
    x ∉ R.
    """

    def __init__(self, A: Any, B: Any, K: Any, W: SetLike, Omega: Polytope, N: int,
                 Q: Any = None, R: Any = None, terminal_set: Polytope | None = None, *,
                 P: Any = None, solver: str = "clarabel", formulation: str = "condensed",
                 eps: float = 1e-7,
                 tolerance: Tolerance | None = None, terminal_options: dict | None = None,
                 tol: Tolerance | None = None):
        self.tolerance = resolve(tolerance_argument("RobustMPC", tolerance, tol=tol))
        check_choice("solver", solver, SOLVERS)
        d = tightened_design(A, B, K, W, Omega, N, terminal_set, self.tolerance, terminal_options)
        self.design = d
        self.A, self.B, self.K = d.A, d.B, d.K
        self.n, self.m, self.N = d.n, d.m, d.N
        self.Omega = Omega
        self.terminal_set = d.terminal_set
        self.bounds = d.bounds
        self.Q, self.R, self.P = check_weights(Q, R, P, self.A, self.B, self.tolerance)
        self.solver = solver
        check_choice("formulation", formulation, ("condensed", "sparse"))
        self.formulation = formulation
        self.eps = float(eps)
        self._F, self._f = halfspaces(self.terminal_set, self.tolerance)
        self._region: Polytope | None = None
        self.last_solution: tuple[np.ndarray, np.ndarray] | None = None
        self._condense()
        if solver == "osqp-direct":
            self._build_osqp()
        else:
            self._build_cvxpy()

    @property
    def tol(self) -> Tolerance:
        """Deprecated alias of :attr:`tolerance` (the tolerance policy)."""
        warnings.warn("RobustMPC.tol is deprecated; use .tolerance", DeprecationWarning,
                      stacklevel=2)
        return self.tolerance

    # ------------------------------------------------------------------ condensed data
    def _condense(self) -> None:
        """x = Sx x0 + Su U over the horizon; constraints Acon U <= bcon − Dcon x0."""
        n, m, N = self.n, self.m, self.N
        A, B = self.A, self.B
        Sx = np.zeros((N + 1, n, n))
        Su = np.zeros((N + 1, n, N * m))
        Sx[0] = np.eye(n)
        for i in range(N):
            Sx[i + 1] = A @ Sx[i]
            Su[i + 1] = A @ Su[i]
            Su[i + 1][:, i * m:(i + 1) * m] += B
        Gu, Gx = self.design.omega.Gu, self.design.omega.Gx
        rows_A, rows_D, rows_b = [], [], []
        for i in range(N):
            Ai = Gx @ Su[i]
            Ai[:, i * m:(i + 1) * m] += Gu
            rows_A.append(Ai)
            rows_D.append(Gx @ Sx[i])
            rows_b.append(self.bounds[i])
        rows_A.append(self._F @ Su[N])
        rows_D.append(self._F @ Sx[N])
        rows_b.append(self._f)
        self.Acon = np.vstack(rows_A)
        self.Dcon = np.vstack(rows_D)
        self.bcon = np.concatenate(rows_b)
        Qbar = np.zeros(((N + 1) * n, (N + 1) * n))
        for i in range(N):
            Qbar[i * n:(i + 1) * n, i * n:(i + 1) * n] = self.Q
        Qbar[N * n:, N * n:] = self.P
        SxS = Sx.reshape((N + 1) * n, n)
        SuS = Su.reshape((N + 1) * n, N * m)
        Rbar = np.kron(np.eye(N), self.R)
        self.H = SuS.T @ Qbar @ SuS + Rbar                  # ½ Uᵀ (2H) U + (2 Fq x0)ᵀ U
        self.H = 0.5 * (self.H + self.H.T)
        self.Fq = SuS.T @ Qbar @ SxS
        self._Sx, self._Su = Sx, Su

    @overload
    def region_of_attraction(self, representation: Literal["polytope"] = ...) -> Polytope: ...

    @overload
    def region_of_attraction(self, representation: str) -> Polytope | ProjectedPolytope: ...

    def region_of_attraction(self, representation: str = "polytope"
                             ) -> Polytope | ProjectedPolytope:
        """{x : the QP is feasible}, from this problem's own (x, u) constraints.

        Parameters
        ----------
        representation : {"polytope", "implicit"}
            The explicit Polytope (default) or the QP's own feasible set kept implicit,
            ``{x : ∃U, Dcon x + Acon U <= bcon}`` as a
            :class:`~robustsets.ProjectedPolytope` in ``(x, u_0, ..., u_{N−1})``.

        Returns
        -------
        Polytope or ProjectedPolytope
            R (the Polytope is cached; projections, low dimension only).

        Notes
        -----
        ``"polytope"``: backward recursion R_N = X_f, R_i = proj_x{(x, u) : (u, x) ∈ Ω_i,
        A x + B u ∈ R_{i+1}} in the input parametrisation of this QP (not the correction
        form of the optimization-free controller); equal to that controller's R (4.4).
        ``"implicit"``: no projection, O(1) (the condensed rows are those of the QP);
        membership and support are then one LP each in n + N m variables, so it scales
        to plants whose explicit R has thousands of facets.
        """
        check_choice("representation", representation, ("polytope", "implicit"),
                     where="RobustMPC.region_of_attraction")
        if representation == "implicit":
            return ProjectedPolytope.from_rows(self.Dcon, self.Acon, self.bcon,
                                               tolerance=self.tolerance)
        if self._region is None:
            om = self.design.omega
            sets = backward_region(self.terminal_set, om.Gx, om.Gu, self.bounds[: self.N],
                                   self.A, self.B, self.tolerance)
            self._region = sets[0]
        return self._region

    # ------------------------------------------------------------------ cvxpy (DPP)
    def _build_cvxpy(self) -> None:
        import cvxpy as cp
        n, m, N = self.n, self.m, self.N
        x0 = cp.Parameter(n, name="x0")
        if self.formulation == "condensed":
            Uf = cp.Variable(N * m, name="u")
            L = psd_factor("H", self.H, self.tolerance)
            cost = cp.sum_squares(L @ Uf) + 2 * (self.Fq @ x0) @ Uf
            cons = [self.Acon @ Uf <= self.bcon - self.Dcon @ x0]
            self._U = Uf
        else:
            om = self.design.omega
            X = cp.Variable((N + 1, n), name="x")
            U = cp.Variable((N, m), name="u")
            t = self.tolerance
            Lq, Lr = psd_factor("Q", self.Q, t), psd_factor("R", self.R, t)
            Lp = psd_factor("P", self.P, t)
            cost = (cp.sum_squares(X[:N] @ Lq.T) + cp.sum_squares(U @ Lr.T)
                    + cp.sum_squares(Lp @ X[N]))
            cons = [X[0] == x0,
                    X[1:] == X[:N] @ self.A.T + U @ self.B.T,
                    U @ om.Gu.T + X[:N] @ om.Gx.T <= self.bounds[:N],
                    self._F @ X[N] <= self._f]
            self._U = U
        self._prob = cp.Problem(cp.Minimize(cost), cons)
        if not self._prob.is_dpp():  # pragma: no cover - structure fixed above
            raise SolverError("internal: the robust MPC problem is not DPP")
        self._x0p = x0
        if self.solver == "clarabel":
            self._solve_kwargs: dict[str, Any] = {"solver": cp.CLARABEL, "warm_start": True}
        else:
            self._solve_kwargs = {"solver": cp.OSQP, "warm_start": True, "eps_abs": self.eps,
                                  "eps_rel": self.eps, "max_iter": 100000, "polishing": False}

    def _solve_cvxpy(self, x: np.ndarray) -> np.ndarray:
        import cvxpy as cp
        self._x0p.value = x
        try:
            self._prob.solve(**self._solve_kwargs)
        except cp.error.SolverError as exc:
            raise SolverError(f"robust MPC: {self.solver} failed: {exc}") from None
        st = self._prob.status
        if st in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            raise InfeasibleError(f"robust MPC: infeasible at x = {x}: the state lies "
                                  "outside the region of attraction R")
        if st not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            raise SolverError(f"robust MPC: solver status {st!r} at x = {x}")
        U = np.asarray(self._U.value, dtype=float).reshape(self.N, self.m)
        self._check(x, U.reshape(-1))
        return U

    # ------------------------------------------------------------------ OSQP direct
    def _build_osqp(self) -> None:
        import osqp
        import scipy.sparse as sp
        self._osqp = osqp.OSQP()
        Pm = sp.csc_matrix(np.triu(2.0 * self.H))
        Am = sp.csc_matrix(self.Acon)
        lo = np.full(self.bcon.size, -np.inf)
        self._osqp.setup(Pm, np.zeros(self.N * self.m), Am, lo, self.bcon.copy(),
                         verbose=False, eps_abs=self.eps, eps_rel=self.eps, max_iter=100000,
                         polishing=False, warm_starting=True)
        self._q = np.empty(self.N * self.m)
        self._ub = np.empty(self.bcon.size)

    def _solve_osqp(self, x: np.ndarray) -> np.ndarray:
        np.dot(self.Fq, x, out=self._q)
        self._q *= 2.0
        np.dot(self.Dcon, x, out=self._ub)
        np.subtract(self.bcon, self._ub, out=self._ub)
        self._osqp.update(q=self._q, u=self._ub)
        res = self._osqp.solve(raise_error=False)
        st = res.info.status_val
        if st in (3, 4):  # primal infeasible (inaccurate)
            raise InfeasibleError(f"robust MPC: infeasible at x = {x}: the state lies "
                                  "outside the region of attraction R")
        if st not in (1, 2):
            raise SolverError(f"robust MPC: OSQP status {res.info.status!r} at x = {x}")
        U = np.asarray(res.x, dtype=float)
        self._check(x, U)
        return U.reshape(self.N, self.m)

    def _check(self, x: np.ndarray, U: np.ndarray) -> None:
        viol = float(np.max(self.Acon @ U - (self.bcon - self.Dcon @ x)))
        accept = max(10 * self.eps, self.tolerance.lp_residual) * (1 + float(np.max(np.abs(
            self.bcon))))
        if viol > accept:
            raise SolverError(f"robust MPC: the {self.solver} solution violates the "
                              f"tightened constraints by {viol:.3e}")

    # ------------------------------------------------------------------ interface
    def solve(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """Optimal (u, x) sequences, shapes (N, m) and (N+1, n), for the state x.

        Parameters
        ----------
        x : (n,) array_like
            The measured state.

        Returns
        -------
        tuple of numpy.ndarray
            ``(U, X)``; also kept in :attr:`last_solution`.

        Raises
        ------
        InfeasibleError
            x ∉ R.
        SolverError
            The QP solver failed or returned a point violating the constraints.
        """
        xv = as_vector("x", x, size=self.n)
        U = self._solve_osqp(xv) if self.solver == "osqp-direct" else self._solve_cvxpy(xv)
        Xs = (self._Sx @ xv) + self._Su @ U.reshape(-1)
        self.last_solution = (U, Xs)
        return U, Xs

    def reset(self, x0: Any) -> tuple[np.ndarray, np.ndarray]:
        """Solve for x0 (InfeasibleError outside R) and return the optimal sequences.

        Parameters
        ----------
        x0 : (n,) array_like
            The initial state.

        Returns
        -------
        tuple of numpy.ndarray
            ``(U, X)`` as :meth:`solve`.
        """
        return self.solve(x0)

    def __call__(self, x: Any) -> np.ndarray:
        """u(k): the first input of the optimal plan for the measured state.

        Parameters
        ----------
        x : (n,) array_like
            The measured state.

        Returns
        -------
        numpy.ndarray
            (m,) input.
        """
        return self.solve(x)[0][0].copy()

    def cost(self, x: Any, U: Any) -> float:
        """The objective of the QP for state x and input sequence U (N, m).

        Parameters
        ----------
        x : (n,) array_like
            Initial state.
        U : (N, m) array_like
            Input sequence.

        Returns
        -------
        float
            Σ x_iᵀ Q x_i + u_iᵀ R u_i + x_Nᵀ P x_N.
        """
        xv = as_vector("x", x, size=self.n)
        Uv = np.asarray(U, dtype=float).reshape(-1)
        Xs = (self._Sx @ xv) + self._Su @ Uv
        return float(sum(Xs[i] @ self.Q @ Xs[i] for i in range(self.N))
                     + Uv @ np.kron(np.eye(self.N), self.R) @ Uv + Xs[-1] @ self.P @ Xs[-1])
