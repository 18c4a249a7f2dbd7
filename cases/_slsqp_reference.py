"""An independent reference solver of the NMPC problem: single shooting with SciPy SLSQP.

:class:`SLSQPReference` solves the problem (2.1)-(2.6) of an
:class:`~controllers.OptimalControlProblem` by eliminating the states (single shooting)
and handing the inputs to :func:`scipy.optimize.minimize` (method SLSQP), with the same
``solve``/``step`` interface as :class:`controllers.InPASQP`; :class:`ReferenceResult`
is its result.  The tests and the benchmark use it to check the chapter-2 solvers
against a different algorithm.

Separate from :mod:`cases.nmpc_common` (the Jacobians, discretisation, terminal weight,
solve log and solver factory the case studies share), which re-exports both names and
offers this solver as ``make_solver("slsqp", ...)``: the reference is a solver of its
own, with nothing of the engine in it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

__all__ = ["SLSQPReference", "ReferenceResult"]


@dataclass
class ReferenceResult:
    """Result of :class:`SLSQPReference` (same attribute names as the chapter-2 solvers).

    Attributes
    ----------
    u : numpy.ndarray, shape (N, m)
        The optimal inputs.
    x : numpy.ndarray, shape (N + 1, n)
        The states along them.
    iterations : int
        SLSQP iterations.
    kkt_residual : float
        Not computed by SLSQP: NaN.
    converged : bool
        SLSQP succeeded and no constraint is violated by more than 1e-6.
    status : str
        SLSQP's message, or the constraint violation found.
    objective : float
        The cost J of the solution.
    """

    u: np.ndarray
    x: np.ndarray
    iterations: int
    kkt_residual: float
    converged: bool
    status: str
    objective: float


class SLSQPReference:
    """Single-shooting SQP (SciPy SLSQP) for an :class:`~controllers.OptimalControlProblem`.

    The decision variables are the inputs only; the states are eliminated by the
    dynamics (2.3), the gradient of J and the Jacobian of the constraints are computed
    exactly by forward sensitivities :math:`S_{k+1} = f_x S_k + f_u E_k` from the
    problem's generated derivatives.  State constraints :math:`\\bar C(x_k) \\le 0` are
    imposed for k = 1..N, as in the problem definition.

    Parameters
    ----------
    ocp
        The problem.
    tol
        SLSQP ``ftol``.
    maxiter
        Iteration cap.

    Notes
    -----
    Cost per iteration: :math:`O(N^2 n (n + m))` for the sensitivities plus SLSQP's
    dense :math:`O((Nm)^3)` QP; meant for small horizons and as a check.
    """

    def __init__(self, ocp: Any, tol: float = 1e-10, maxiter: int = 500):
        self.ocp = ocp
        self.tol = float(tol)
        self.maxiter = int(maxiter)
        self._last: ReferenceResult | None = None

    # ---- problem pieces along a single-shooting trajectory
    def _evaluate(self, x0: np.ndarray, w: np.ndarray) -> dict[str, Any]:
        ocp = self.ocp
        N, nx, nu = ocp.N, ocp.nx, ocp.nu
        u = w.reshape(N, nu)
        x = ocp.simulate(x0, u)
        zeros = np.zeros
        lin = ocp.linearize(x, u, zeros((N + 1, nx)), zeros((N, ocp.nc)), zeros((N + 1, ocp.ncs)))
        S = np.zeros((N + 1, nx, N * nu))
        for k in range(N):
            S[k + 1] = lin.fx[k] @ S[k]
            S[k + 1][:, k * nu:(k + 1) * nu] += lin.fu[k]
        grad = np.einsum("kn,knj->j", lin.Lx, S[:N]) + lin.Phix @ S[N]
        grad += lin.Lu.reshape(-1)
        cons, jac = [], []
        if ocp.nc:
            for k in range(N):
                Jk = lin.Cx[k] @ S[k]
                Jk[:, k * nu:(k + 1) * nu] += lin.Cu[k]
                cons.append(lin.C[k])
                jac.append(Jk)
        if ocp.ncs:
            for k in range(1, N + 1):
                cons.append(lin.Cb[k])
                jac.append(lin.Cbx[k] @ S[k])
        c = np.concatenate(cons) if cons else np.zeros(0)
        J = np.vstack(jac) if jac else np.zeros((0, N * nu))
        return {"x": x, "u": u, "f": lin.objective, "g": grad, "c": c, "J": J}

    def solve(self, x0: Any, warm_start: Any = None) -> ReferenceResult:
        """Solve the problem for ``x0`` (warm start: a previous result or an (N, m) array).

        Parameters
        ----------
        x0 : array_like, shape (n,)
            Initial state.
        warm_start : ReferenceResult, NMPCResult or array_like of shape (N, m), optional
            Initial guess of the inputs (zeros when None).

        Returns
        -------
        ReferenceResult
            The solution; ``converged`` is False when SLSQP failed or left a constraint
            violated by more than 1e-6.
        """
        ocp = self.ocp
        x0 = ocp.check_state(x0)
        if warm_start is None:
            w0 = np.zeros(ocp.N * ocp.nu)
        else:
            u0 = warm_start.u if hasattr(warm_start, "u") else warm_start
            w0 = np.asarray(u0, dtype=float).reshape(-1)
        cache: dict[str, Any] = {}

        def ev(w: np.ndarray) -> dict[str, Any]:
            if "w" not in cache or not np.array_equal(cache["w"], w):
                cache["w"] = w.copy()
                cache["v"] = self._evaluate(x0, w)
            return cache["v"]

        constraints = []
        if ocp.nc or ocp.ncs:
            constraints.append({"type": "ineq", "fun": lambda w: -ev(w)["c"],
                                "jac": lambda w: -ev(w)["J"]})
        sol = minimize(lambda w: ev(w)["f"], w0, jac=lambda w: ev(w)["g"], method="SLSQP",
                       constraints=constraints,
                       options={"ftol": self.tol, "maxiter": self.maxiter})
        v = ev(sol.x)
        viol = float(np.max(v["c"], initial=0.0))
        res = ReferenceResult(u=v["u"].copy(), x=v["x"].copy(), iterations=int(sol.nit),
                              kkt_residual=float("nan"), converged=bool(sol.success),
                              status=str(sol.message), objective=float(v["f"]))
        if viol > 1e-6:
            res.converged = False
            res.status = f"constraint violation {viol:.2e} ({sol.message})"
        self._last = res
        return res

    def step(self, x_measured: Any) -> ReferenceResult:
        """One MPC step: solve for ``x_measured`` warm-started from the shifted last plan.

        Parameters
        ----------
        x_measured : array_like, shape (n,)
            The measured state.

        Returns
        -------
        ReferenceResult
            The solution (the first call solves from scratch).
        """
        if self._last is None:
            return self.solve(x_measured)
        u = np.vstack([self._last.u[1:], self._last.u[-1:]])
        return self.solve(x_measured, warm_start=u)
