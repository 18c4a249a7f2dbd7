"""Problems outside the project's cases that the chapter-2 solvers must not give up on.

Each builder returns an :class:`~controllers.nmpc.OptimalControlProblem` and its initial
state; each reference is an independent solver of the same problem:

* :func:`unstable_lq` -- a convex LQ problem with one open-loop eigenvalue 1.22 per step,
  |u| <= 0.4 and an initial state inside the null-controllable region; reference
  :func:`lq_reference`, one sparse QP solved by cvxpy/Clarabel;
* :func:`van_der_pol` -- the state-constrained Van der Pol oscillator (x1 >= -0.4,
  u in [-1, 0.75], N = 20, RK4 over 10 s); ``bound=-0.25`` is the truly infeasible variant;
* :func:`cart_pole` -- a force-limited cart-pole balanced from a 0.5 rad tilt;
* :func:`random_lq` -- random stable or unstable LQ problems with random input bounds;
* :func:`nlp_reference` -- multiple-shooting SLSQP (scipy) for the nonlinear problems.

Used by ``tests/nmpc/test_robustness*.py`` and ``bench/nmpc_robustness_bench.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from scipy.optimize import minimize

from controllers.nmpc import OptimalControlProblem, ops

#: open-loop matrices of the unstable LQ problem (eigenvalues 1.22, 0.8, 0.6)
LQ_A = np.array([[1.22, 0.3, 0.0], [0.0, 0.8, 0.2], [0.0, 0.0, 0.6]])
LQ_B = np.array([[1.0, 0.0], [0.3, 1.0], [0.0, 0.5]])
LQ_Q = np.eye(3)
LQ_R = 0.1 * np.eye(2)
LQ_UMAX = 0.4
#: initial state: w^T x0 = 2.01 for the unstable left eigenvector w (unit norm), 68 % of
#: the null-controllable limit max |w^T B u| / (1.22 - 1) = 2.97; 15 of the 30 input
#: bounds are active at the solution for N = 15
LQ_X0 = np.array([4.05, -2.7, 1.6875])


@dataclass
class LQProblem:
    """A linear-quadratic problem: data and its OptimalControlProblem."""

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    umax: np.ndarray
    x0: np.ndarray
    ocp: OptimalControlProblem


def _lq_ocp(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, P: np.ndarray,
            umax: np.ndarray, N: int) -> OptimalControlProblem:
    nx, nu = B.shape
    hi = np.asarray(umax, float)

    def cons(x: Any, u: Any) -> Any:
        return np.concatenate([u - hi, -u - hi])

    return OptimalControlProblem(
        nx, nu, N, dynamics=lambda x, u: A @ x + B @ u,
        stage_cost=lambda x, u: 0.5 * (x @ Q @ x) + 0.5 * (u @ R @ u),
        terminal_cost=lambda x: 0.5 * (x @ P @ x), constraints=cons)


def unstable_lq(N: int, x0: np.ndarray | None = None) -> LQProblem:
    """The unstable LQ problem of issue 17 with horizon N (Riccati terminal weight)."""
    P = sla.solve_discrete_are(LQ_A, LQ_B, LQ_Q, LQ_R)
    umax = np.full(2, LQ_UMAX)
    return LQProblem(LQ_A, LQ_B, LQ_Q, LQ_R, P, umax,
                     LQ_X0.copy() if x0 is None else np.asarray(x0, float),
                     _lq_ocp(LQ_A, LQ_B, LQ_Q, LQ_R, P, umax, N))


def random_lq(rng: np.random.Generator, N: int, nx: int, nu: int, radius: float
              ) -> LQProblem:
    """A random LQ problem: A with spectral radius ``radius``, random bounds and x0.

    For unstable draws (radius > 1) the initial state is scaled into the
    null-controllable region of the unstable modes (a fraction of the limit
    ``|w^T B| umax / (|lambda| - 1)`` for each real unstable left eigenvector w), so
    that the problem is feasible; with a Riccati terminal weight the QP is then
    solvable for every N.  Stable draws start anywhere.
    """
    A = rng.standard_normal((nx, nx))
    A *= radius / max(np.abs(np.linalg.eigvals(A)).max(), 1e-9)
    B = rng.standard_normal((nx, nu))
    Q = np.eye(nx)
    R = (0.05 + rng.random()) * np.eye(nu)
    umax = 0.2 + rng.random(nu)
    x0 = rng.standard_normal(nx)
    w, V = np.linalg.eig(A.T)
    scale = 1.0
    for lam, v in zip(w, V.T, strict=True):
        if abs(lam) > 1.0:
            # modal growth |w^H x(k+1)| <= |lam| |w^H x(k)| + |w^H B| umax
            reach = float(np.abs(v.conj() @ B) @ umax) / (abs(lam) - 1.0)
            wx = abs(v.conj() @ x0)
            if wx > 0:
                scale = min(scale, 0.3 * reach / wx)
    x0 = x0 * scale
    P = sla.solve_discrete_are(A, B, Q, R)
    return LQProblem(A, B, Q, R, P, umax, x0, _lq_ocp(A, B, Q, R, P, umax, N))


def lq_reference(p: LQProblem, N: int) -> tuple[np.ndarray, float]:
    """Independent solution of an LQ problem: one QP in (x, u) by cvxpy with Clarabel.

    Returns the inputs (N, nu) and the optimal cost.
    """
    import cvxpy as cp

    nx, nu = p.B.shape
    X = cp.Variable((N + 1, nx))
    U = cp.Variable((N, nu))
    Lq = np.linalg.cholesky(p.Q)
    Lr = np.linalg.cholesky(p.R)
    Lp = np.linalg.cholesky(p.P)
    cost = 0.5 * (cp.sum_squares(X[:-1] @ Lq) + cp.sum_squares(U @ Lr)
                  + cp.sum_squares(Lp.T @ X[N]))
    cons = [X[0] == p.x0, X[1:] == X[:-1] @ p.A.T + U @ p.B.T,
            U <= np.tile(p.umax, (N, 1)), -U <= np.tile(p.umax, (N, 1))]
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    if prob.status != "optimal":
        raise RuntimeError(f"reference QP: {prob.status}")
    return np.asarray(U.value), float(prob.value)


def _vdp_ode(x: Any, u: Any) -> Any:
    return np.array([(1 - x[1] * x[1]) * x[0] - x[1] + u[0], x[0]])


def van_der_pol(bound: float = -0.4, N: int = 20, T: float = 10.0
                ) -> tuple[OptimalControlProblem, np.ndarray]:
    """Van der Pol with x1 >= ``bound``, u in [-1, 0.75], RK4 steps of T/N, x0 = (0, 1).

    Stage cost (T/N)(|x|^2 + u^2).  The largest reachable min_k x1(k) is about -0.361,
    so ``bound = -0.4`` is feasible and ``bound = -0.25`` is not.
    """
    dt = T / N
    ocp = OptimalControlProblem.from_continuous(
        2, 1, N, _vdp_ode, stage_cost=lambda x, u: dt * (x @ x + u @ u),
        terminal_cost=lambda x: 0.0 * x[0],
        constraints=lambda x, u: np.array([u[0] - 0.75, -u[0] - 1.0]),
        state_constraints=lambda x: np.array([bound - x[0]]), dt=dt)
    return ocp, np.array([0.0, 1.0])


CART = {"mc": 1.0, "mp": 0.1, "l": 0.5, "g": 9.81, "fmax": 4.0}


def cart_ode(x: Any, u: Any) -> Any:
    """Cart-pole right-hand side (cart position, pole angle from upright, their rates;
    force input), written with :mod:`controllers.nmpc.ops` so that it traces, evaluates
    and transcribes to CasADi (bench/_nmpc_problems.py uses it too)."""
    mc, mp, ll, g = CART["mc"], CART["mp"], CART["l"], CART["g"]
    s, c = ops.sin(x[1]), ops.cos(x[1])
    tmp = (u[0] + mp * ll * x[3] * x[3] * s) / (mc + mp)
    thdd = (g * s - c * tmp) / (ll * (4.0 / 3.0 - mp * c * c / (mc + mp)))
    pdd = tmp - mp * ll * thdd * c / (mc + mp)
    return np.array([x[2], x[3], pdd, thdd])


def cart_pole(N: int = 20, dt: float = 0.1) -> tuple[OptimalControlProblem, np.ndarray]:
    """Cart-pole (angle 0 upright) from a 0.25 rad tilt, |F| <= 4 N, RK4, horizon N dt.

    Open-loop unstable (upright) and non-convex: under u = 0 the pole falls, and from
    that rollout local solvers reach a local minimum with the pole down; from the lifted
    start (every node at x0) they reach the balancing one.  The force limit is active
    over the first stages of the balancing solution.
    """
    fmax = CART["fmax"]
    W = np.diag([1.0, 10.0, 0.1, 0.1])
    ocp = OptimalControlProblem.from_continuous(
        4, 1, N, cart_ode,
        stage_cost=lambda x, u: dt * (x @ W @ x + 0.01 * u @ u),
        terminal_cost=lambda x: 10.0 * (x @ W @ x),
        constraints=lambda x, u: np.array([u[0] - fmax, -u[0] - fmax]), dt=dt)
    return ocp, np.array([0.0, 0.25, 0.0, 0.0])


@dataclass
class NLPSolution:
    """Outcome of :func:`nlp_reference`."""

    u: np.ndarray
    x: np.ndarray
    objective: float
    success: bool
    message: str


def nlp_reference(ocp: OptimalControlProblem, x0: np.ndarray, u_guess: np.ndarray,
                  x_guess: np.ndarray | None = None, maxiter: int = 500) -> NLPSolution:
    """Multiple-shooting SLSQP (scipy): variables (x(1..N), u), dynamics as equalities.

    An algorithm independent of the project's (a dense quasi-Newton SQP), with analytic
    gradients from the problem's linearisation.  ``x_guess`` defaults to the rollout of
    ``u_guess`` where it is finite, else x0 at every node.
    """
    N, nx, nu, nc, ncs = ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs
    if x_guess is None:
        with np.errstate(all="ignore"):
            x_guess = ocp.simulate(x0, u_guess)
        if not np.isfinite(x_guess).all():
            x_guess = np.tile(x0, (N + 1, 1))
    nX = N * nx

    def split(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.vstack([x0, w[:nX].reshape(N, nx)]), w[nX:].reshape(N, nu)

    zeros = (np.zeros((N + 1, nx)), np.zeros((N, nc)), np.zeros((N + 1, ncs)))

    memo: dict[bytes, Any] = {}

    def lin(w: np.ndarray) -> Any:
        key = w.tobytes()
        if key not in memo:
            memo.clear()
            x, u = split(w)
            memo[key] = ocp.linearize(x, u, *zeros, second_order=False)
        return memo[key]

    def f(w: np.ndarray) -> float:
        x, u = split(w)
        return ocp.objective(x, u)

    def g(w: np.ndarray) -> np.ndarray:
        li = lin(w)
        return np.concatenate([np.vstack([li.Lx[1:], li.Phix[None]]).ravel(), li.Lu.ravel()])

    def ceq(w: np.ndarray) -> np.ndarray:
        x, u = split(w)
        return ocp.dynamics_defect(x, u).ravel()

    def ceq_jac(w: np.ndarray) -> np.ndarray:
        li = lin(w)
        J = np.zeros((N * nx, nX + N * nu))
        for k in range(N):
            r = slice(k * nx, (k + 1) * nx)
            J[r, k * nx:(k + 1) * nx] = -np.eye(nx)
            if k:
                J[r, (k - 1) * nx:k * nx] = li.fx[k]
            J[r, nX + k * nu:nX + (k + 1) * nu] = li.fu[k]
        return J

    def cin(w: np.ndarray) -> np.ndarray:
        x, u = split(w)
        C, Cb = ocp.constraint_values(x, u)
        return -np.concatenate([C.ravel(), Cb[1:].ravel()])

    def cin_jac(w: np.ndarray) -> np.ndarray:
        li = lin(w)
        J = np.zeros((N * nc + N * ncs, nX + N * nu))
        for k in range(N):
            for j in range(nc):
                r = k * nc + j
                if k:
                    J[r, (k - 1) * nx:k * nx] = -li.Cx[k, j]
                J[r, nX + k * nu:nX + (k + 1) * nu] = -li.Cu[k, j]
            for j in range(ncs):
                J[N * nc + k * ncs + j, k * nx:(k + 1) * nx] = -li.Cbx[k + 1, j]
        return J

    cons = [{"type": "eq", "fun": ceq, "jac": ceq_jac}]
    if nc or ncs:
        cons.append({"type": "ineq", "fun": cin, "jac": cin_jac})
    w0 = np.concatenate([x_guess[1:].ravel(), np.asarray(u_guess, float).ravel()])
    r = minimize(f, w0, jac=g, constraints=cons, method="SLSQP",
                 options={"ftol": 1e-13, "maxiter": maxiter})
    x, u = split(r.x)
    return NLPSolution(u, x, float(r.fun), bool(r.success), str(r.message))
