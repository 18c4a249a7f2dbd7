"""Any :class:`~controllers.nmpc.OptimalControlProblem` transcribed for CasADi's ``nlpsol``.

The problem's own Python functions (``dynamics``, ``stage_cost``, ``terminal_cost``,
``constraints``, ``state_constraints``) are evaluated on CasADi ``SX`` elements, so the
multiple-shooting NLP is the *same* per-step problem as ours, whatever the case:

    w = (x_0, u_0, x_1, u_1, ..., x_N),   p = the measured state,
    min  sum_k L(x_k, u_k) + Phi(x_N)
    s.t. x_0 - p = 0,  f(x_k, u_k) - x_{k+1} = 0            (k < N),
         C(x_k, u_k) <= 0  (k < N),   Cbar(x_k) <= 0           (1 <= k <= N),

with every constraint row a general constraint ``g`` (no simple bounds: a case's rows
are not bounds in general, e.g. the DC/DC converter's peak-current row).  The loop
bench's problems (bench/_nmpc_problems.py) keep their own transcription with simple
bounds, which is how a CasADi user would write those.

:class:`CasadiPeer` runs one ``nlpsol`` in an MPC loop at given measured states,
warm-started from its own shifted solution (primal and multipliers), as the loop bench
does.
"""

from __future__ import annotations

import time
from typing import Any, cast

import numpy as np

from controllers.nmpc import OptimalControlProblem

#: the peers' names, as the bench rows print them
SQPMETHOD, IPOPT = "CasADi sqpmethod+qrqp", "CasADi IPOPT (warm)"

#: IPOPT's ``tol`` relative to the stopping tolerance of our solvers and sqpmethod.  An
#: interior-point solution holds an active bound at a distance of about mu / z (z its
#: multiplier), so at the same ``tol`` its inputs miss a weakly active bound by far more
#: than the active-set solutions do: at tol = 1e-8 (loop bench, inputs u0 against
#: InPA-SQP's) cart-pole 3.9e-5, unicycle 1.2e-5, Van der Pol 6.8e-7; at 1e-10 1.1e-6,
#: 8.1e-8, 1.2e-8; at 1e-11 the cart-pole 7.0e-8, for 0.0-1.0 more IPOPT iterations
#: per step (measured, issue 18).  Issue 18 compares solvers at the same accuracy
#: (inputs agree to 1e-6), so IPOPT runs 1000 times tighter.
IPOPT_TIGHTER = 1e-3


def ipopt_tol(tol: float) -> float:
    """IPOPT's ``tol`` for a comparison at our stopping tolerance ``tol``
    (:data:`IPOPT_TIGHTER` times it)."""
    return tol * IPOPT_TIGHTER


def tol_note(name: str, tol: float) -> str:
    """The part of a peer row's note that names its tolerance: IPOPT's (see
    :data:`IPOPT_TIGHTER`) for an IPOPT row, nothing for the others (they run at ``tol``)."""
    return f"; IPOPT tol {ipopt_tol(tol):g} (ours {tol:g})" if "IPOPT" in name else ""


def casadi_module() -> Any:
    """``casadi``, set to keep its legacy NumPy result types (the models call NumPy on SX
    values)."""
    import casadi as ca

    try:  # the models call NumPy on SX values: keep CasADi's legacy result types
        ca.GlobalOptions.setNumpyMode(-1)  # (silently; casadi >= 3.8 warns otherwise)
    except AttributeError:
        pass
    return ca


def _rows(v: Any) -> list[Any]:
    """A function's value as a list of scalar elements (empty for None / no rows)."""
    if v is None:
        return []
    return list(np.asarray(v, dtype=object).ravel())


def casadi_nlp_of(ocp: OptimalControlProblem) -> dict[str, Any]:
    """The multiple-shooting NLP of ``ocp`` (see the module docstring).

    Returns the ``nlp`` dict (``x``, ``f``, ``g``, ``p``) and the ``lbg, ubg`` arrays,
    plus ``rows``: the number of constraint rows per stage after the defects (mixed rows
    at k < N, state rows at 1 <= k <= N), which :func:`shift` needs."""
    ca = casadi_module()
    nx, nu, N = ocp.nx, ocp.nu, ocp.N
    X, U = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    xe = np.array([X[i] for i in range(nx)], dtype=object)
    ue = np.array([U[i] for i in range(nu)], dtype=object)
    F = ca.Function("F", [X, U], [ca.vertcat(*_rows(ocp.dynamics(xe, ue)))])
    L = ca.Function("L", [X, U], [ca.vertcat(*_rows(ocp.stage_cost(xe, ue)))])
    Phi = ca.Function("Phi", [X], [ca.vertcat(*_rows(ocp.terminal_cost(xe)))])
    crows = _rows(ocp.constraints(xe, ue)) if ocp.constraints is not None else []
    srows = _rows(ocp.state_constraints(xe)) if ocp.state_constraints is not None else []
    C = ca.Function("C", [X, U], [ca.vertcat(*crows)]) if crows else None
    Cb = ca.Function("Cb", [X], [ca.vertcat(*srows)]) if srows else None
    P = ca.SX.sym("p", nx)
    xs = [ca.SX.sym(f"x{k}", nx) for k in range(N + 1)]
    us = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
    J: Any = Phi(xs[N])
    eq: list[Any] = [xs[0] - P]
    ineq: list[Any] = []
    w: list[Any] = []
    for k in range(N):
        J += L(xs[k], us[k])
        eq.append(F(xs[k], us[k]) - xs[k + 1])
        w += [xs[k], us[k]]
        if C is not None:
            ineq.append(C(xs[k], us[k]))
        if Cb is not None:
            ineq.append(Cb(xs[k + 1]))
    w.append(xs[N])
    n_eq, n_in = nx * (N + 1), N * (len(crows) + len(srows))
    return {"nlp": {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*eq, *ineq), "p": P},
            "lbg": np.concatenate([np.zeros(n_eq), np.full(n_in, -np.inf)]),
            "ubg": np.zeros(n_eq + n_in), "rows": len(crows) + len(srows)}


def shift(ocp: OptimalControlProblem, rows: int, w: np.ndarray, lam_g: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """The shifted warm start: every stage block one stage forward, the last repeated.

    ``w`` and the constraint multipliers ``lam_g`` in the layout of :func:`casadi_nlp_of`
    (``rows`` constraint rows per stage); the same shift as our solvers' ``step``."""
    nx, s, N = ocp.nx, ocp.nx + ocp.nu, ocp.N
    w, lam_g = (np.asarray(a, float).ravel() for a in (w, lam_g))
    w_new = np.concatenate([w[s:], w[-s:]])
    eq, ineq = lam_g[: nx * (N + 1)], lam_g[nx * (N + 1):]
    lg = np.concatenate([eq[nx:], eq[-nx:]])
    if rows:
        lg = np.concatenate([lg, ineq[rows:], ineq[-rows:]])
    return w_new, lg


def nlpsols(nlp: dict[str, Any], tol: float) -> dict[str, Any]:
    """sqpmethod+qrqp and warm-started IPOPT for the NLP ``nlp`` at tolerance ``tol``
    (``tol_pr = tol_du = tol``; IPOPT ``tol`` :func:`ipopt_tol` (tol), warm start,
    mu_init 1e-4), silent."""
    ca = casadi_module()
    return {
        SQPMETHOD: ca.nlpsol("sq", "sqpmethod", nlp, cast(Any, {
            "qpsol": "qrqp", "print_time": False, "print_header": False,
            "print_iteration": False, "print_status": False, "error_on_fail": False,
            "max_iter": 200, "tol_pr": tol, "tol_du": tol,
            "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                              "error_on_fail": False}})),
        IPOPT: ca.nlpsol("ip", "ipopt", nlp, cast(Any, {
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
            "error_on_fail": False, "ipopt.tol": ipopt_tol(tol), "ipopt.max_iter": 500,
            "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4,
            "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6})),
    }


def solvers(ocp: OptimalControlProblem, tol: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """:func:`nlpsols` for the transcription of ``ocp``, and the transcription's data."""
    data = casadi_nlp_of(ocp)
    return nlpsols(data["nlp"], tol), data


class CasadiPeer:
    """One CasADi ``nlpsol`` in an MPC loop of ``ocp`` (warm-started from its shifted
    solution); :meth:`step` solves at a measured state and returns (u_0, iterations,
    success) with its wall time in :attr:`seconds`."""

    def __init__(self, ocp: OptimalControlProblem, solver: Any, data: dict[str, Any],
                 x0: np.ndarray, w0: np.ndarray | None = None) -> None:
        self.ocp, self.solver, self.d = ocp, solver, data
        self.seconds: list[float] = []
        n = ocp.N * (ocp.nx + ocp.nu) + ocp.nx
        self.sol = self._solve(np.asarray(x0, float), np.zeros(n) if w0 is None else w0,
                               None, None)

    def _solve(self, x: np.ndarray, w0: np.ndarray, lx: Any, lg: Any) -> Any:
        kw: dict[str, Any] = {"x0": w0, "p": x, "lbg": self.d["lbg"], "ubg": self.d["ubg"]}
        if lx is not None:
            kw.update(lam_x0=lx, lam_g0=lg)
        return self.solver(**kw)

    def step(self, x: np.ndarray) -> tuple[np.ndarray, float, bool]:
        """Solve at the measured state ``x`` from the shifted last solution."""
        w0, lg = shift(self.ocp, self.d["rows"], np.asarray(self.sol["x"]),
                       np.asarray(self.sol["lam_g"]))
        lx = np.zeros(w0.size)  # no simple bounds: their multipliers are zero
        t0 = time.perf_counter()
        self.sol = self._solve(np.asarray(x, float), w0, lx, lg)
        self.seconds.append(time.perf_counter() - t0)
        st = self.solver.stats()
        wv = np.asarray(self.sol["x"]).ravel()
        nx, nu = self.ocp.nx, self.ocp.nu
        return (wv[nx: nx + nu].copy(), float(st.get("iter_count", np.nan)),
                bool(st.get("success")))


def stacked(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``w = (x_0, u_0, ..., x_N)`` from state (N+1, n) and input (N, m) trajectories."""
    N = u.shape[0]
    return np.concatenate([np.concatenate([x[k], u[k]]) for k in range(N)] + [x[N]])


def peer_loops(ocp: OptimalControlProblem, states: np.ndarray, x0: np.ndarray,
               w0: np.ndarray | None, tol: float) -> dict[str, dict[str, Any]] | str:
    """Both peers (:func:`solvers`) in an MPC loop of ``ocp`` at the measured ``states``.

    Each first solves (untimed) at ``x0`` from ``w0`` (e.g. our off-line solution,
    :func:`stacked`; zeros when None), then steps at every row of ``states`` from its own
    shifted solution.  Returns per peer ``times``, ``iters``, ``u`` (u_0 per step) and
    ``fails``; or a message when casadi is not installed."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return "casadi not installed (pip install casadi) -- skipped"
    made, data = solvers(ocp, tol)
    out: dict[str, dict[str, Any]] = {}
    for name, solver in made.items():
        peer = CasadiPeer(ocp, solver, data, x0, w0)
        steps = [peer.step(x) for x in states]
        out[name] = {"times": np.array(peer.seconds),
                     "iters": np.array([i for _, i, _ in steps]),
                     "u": np.array([u for u, _, _ in steps]),
                     "fails": sum(not ok for _, _, ok in steps)}
    return out

