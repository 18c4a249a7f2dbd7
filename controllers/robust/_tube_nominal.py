"""The nominal problem both tube controllers solve, and their nominal terminal set.

:class:`~controllers.robust.tube.TubeMPC` and
:class:`~controllers.robust.mria_tube.MRIATubeMPC` both minimise a quadratic cost over a
nominal trajectory whose initial state is a decision variable tied to the measured state
by the tube; ``_NominalProblem`` is that problem as one cvxpy DPP problem (parameter: the
measurement), built once and warm started, solved by Clarabel or OSQP.
``_nominal_terminal`` checks a given terminal set (inside the tightened constraints,
positively invariant for the nominal closed loop) or computes the maximal one.

Siblings: :mod:`controllers.robust.tube` and :mod:`controllers.robust.mria_tube`.
"""


from __future__ import annotations

from typing import Any

import numpy as np

from robustsets import Polytope
from robustsets.errors import InfeasibleError, InvalidInputError, SolverError
from robustsets.tolerance import Tolerance

from ..lqr import psd_factor
from .constraints import default_terminal_set, halfspaces, hrep_support

__all__: list[str] = []

_TUBE_SOLVERS = ("clarabel", "osqp")


def _margin(b: np.ndarray, tol: Tolerance) -> np.ndarray:
    return tol.feasibility * np.maximum(1.0, np.abs(b))


class _NominalProblem:
    """min Σ y_iᵀQy_i + v_iᵀRv_i + y_NᵀPy_N  s.t.  y+ = A y + B v, G_u v_i + G_x y_i <= ḡ,
    F y_N <= f, and the tube constraint on y_0 (θ: the measurement), as a cvxpy DPP problem.

    The tube constraint is ``Hy y_0 <= h0 − Hθ θ`` (an H-polytope tube), or, with
    ``generators`` = (c, G) of a zonotope tube, ``θ − y_0 = c + G ξ, ‖ξ‖∞ <= 1`` (Hy, h0
    unused; Hθ must then be None): p extra variables instead of the zonotope's
    (exponentially many) facets.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, Gu: np.ndarray, Gx: np.ndarray,
                 gbar: np.ndarray, F: np.ndarray, f: np.ndarray, N: int, Q: np.ndarray,
                 R: np.ndarray, P: np.ndarray, Hy: np.ndarray | None,
                 Htheta: np.ndarray | None, h0: np.ndarray | None, solver: str, eps: float,
                 generators: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        import cvxpy as cp
        n, m = B.shape
        dim_theta = n if generators is not None else np.asarray(Htheta).shape[1]
        self.theta = cp.Parameter(dim_theta, name="theta")
        Y = cp.Variable((N + 1, n), name="y")
        V = cp.Variable((N, m), name="v")
        Lq, Lr, Lp = psd_factor("Q", Q), psd_factor("R", R), psd_factor("P", P)
        cost = (cp.sum_squares(Y[:N] @ Lq.T) + cp.sum_squares(V @ Lr.T)
                + cp.sum_squares(Lp @ Y[N]))
        cons = [Y[1:] == Y[:N] @ A.T + V @ B.T,
                V @ Gu.T + Y[:N] @ Gx.T <= np.broadcast_to(gbar, (N, gbar.size)),
                F @ Y[N] <= f]
        if generators is not None:
            c, G = generators
            xi = cp.Variable(G.shape[1], name="xi")
            cons += [self.theta - Y[0] == c + G @ xi, xi <= 1, xi >= -1]
        else:
            cons.append(np.asarray(Hy) @ Y[0] <= np.asarray(h0) - np.asarray(Htheta)
                        @ self.theta)
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        if not self.prob.is_dpp():  # pragma: no cover - structure fixed above
            raise SolverError("internal: the tube MPC problem is not DPP")
        self.Y, self.V = Y, V
        self.kwargs: dict[str, Any] = (
            {"solver": cp.CLARABEL, "warm_start": True} if solver == "clarabel" else
            {"solver": cp.OSQP, "warm_start": True, "eps_abs": eps, "eps_rel": eps,
             "max_iter": 100000, "polishing": False})

    def solve(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import cvxpy as cp
        self.theta.value = theta
        try:
            self.prob.solve(**self.kwargs)
        except cp.error.SolverError as exc:
            raise SolverError(f"tube MPC: solver failed: {exc}") from None
        st = self.prob.status
        if st in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            raise InfeasibleError("tube MPC: the nominal problem (5.46) is infeasible: the "
                                  "state lies outside the region of attraction")
        if st not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            raise SolverError(f"tube MPC: solver status {st!r}")
        return np.asarray(self.Y.value, float), np.asarray(self.V.value, float)


def _nominal_terminal(AL: np.ndarray, rows: np.ndarray, gbar: np.ndarray,
                      terminal_set: Polytope | None, tol: Tolerance,
                      options: dict | None) -> Polytope:
    """Y_f: positively invariant for y+ = A_L y inside {y : rows y <= ḡ} (given or maximal)."""
    Xbar = Polytope.from_hrep(rows, gbar, tolerance=tol)
    if terminal_set is None:
        return default_terminal_set(AL, Xbar, None, tol, **(options or {}))
    if not isinstance(terminal_set, Polytope) or terminal_set.dim != AL.shape[0]:
        raise InvalidInputError(f"terminal_set must be a Polytope in R^{AL.shape[0]}")
    F, f = halfspaces(terminal_set, tol)
    h = hrep_support(F, f, rows, tol)
    if np.any(h > gbar + _margin(gbar, tol)):
        raise InvalidInputError("terminal_set is not inside the tightened constraints")
    if np.any(hrep_support(F, f, F @ AL, tol) > f + _margin(f, tol)):
        raise InvalidInputError("terminal_set is not positively invariant for the nominal "
                                "closed loop")
    return terminal_set
