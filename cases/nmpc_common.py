"""Shared tools of the NMPC case studies of chapters 2 and 3.

* exact Jacobians of a model written with :mod:`controllers.nmpc.ops`
  (:func:`jacobians`), zero-order-hold discretisation (:func:`zoh`) and the Riccati
  terminal weight (:func:`riccati_terminal`);
* :class:`SLSQPReference`, an independent single-shooting solver of the problem
  (2.1)-(2.6) built on :func:`scipy.optimize.minimize` (method SLSQP) with the same
  ``solve``/``step`` interface as :class:`controllers.InPASQP`; the tests and the
  benchmark use it to check the chapter-2 solvers against a different algorithm
  (defined in ``cases/_slsqp_reference.py`` with :class:`ReferenceResult`, re-exported
  here);
* :class:`SolveLog`, the per-step record of a closed loop (iterations, KKT residual,
  convergence, measured wall time), and :func:`make_solver`.

Nothing here prints; timings are measured with :func:`time.perf_counter` and only
reported, never asserted (the benchmark repeats them, see ``bench/nmpc_cases_bench.py``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import sympy as sp

from controllers.lqr import riccati
from robustsets.errors import InvalidInputError, NotConvergedError
from robustsets.validation import as_matrix, as_square, check_choice

from ._slsqp_reference import ReferenceResult, SLSQPReference

__all__ = [
    "jacobians",
    "jacobian_function",
    "rk4_jacobians",
    "zoh",
    "riccati_terminal",
    "SLSQPReference",
    "ReferenceResult",
    "SolveLog",
    "make_solver",
    "total_variation",
    "SOLVER_KINDS",
    "step_times",
    "require_converged",
    "warm_start_result",
]

#: solver names accepted by :func:`make_solver`
SOLVER_KINDS = ("inpa", "sqp", "slsqp")


def jacobian_function(fun: Callable[[Any, Any], Any], n: int, m: int
                      ) -> Callable[[Any, Any], tuple[np.ndarray, np.ndarray]]:
    r"""Compiled exact Jacobians ``(x, u) -> (df/dx, df/du)`` of a model function.

    ``fun(x, u)`` must be written with array arithmetic and :mod:`controllers.nmpc.ops`
    (so that it accepts sympy symbols); it is traced once, differentiated symbolically
    and turned into NumPy code with :func:`sympy.lambdify`.

    Parameters
    ----------
    fun
        Vector function of the state (length n) and the input (length m).
    n, m
        Dimensions.

    Returns
    -------
    Callable returning arrays of shapes (p, n) and (p, m).  Cost: one trace plus p(n+m)
    symbolic derivatives at construction; O(p(n+m)) per call.
    """
    xs = sp.symbols(f"_jx0:{n}", real=True)
    us = sp.symbols(f"_ju0:{m}", real=True)
    out = sp.Matrix(list(np.asarray(fun(np.array(xs, dtype=object),
                                        np.array(us, dtype=object)), dtype=object).ravel()))
    fa = sp.lambdify([xs, us], out.jacobian(list(xs)), "numpy")
    fb = sp.lambdify([xs, us], out.jacobian(list(us)), "numpy")

    def jac(x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
        xv = np.atleast_1d(np.asarray(x, dtype=float))
        uv = np.atleast_1d(np.asarray(u, dtype=float))
        return (np.array(fa(xv, uv), dtype=float).reshape(out.shape[0], n),
                np.array(fb(xv, uv), dtype=float).reshape(out.shape[0], m))

    return jac


def jacobians(fun: Callable[[Any, Any], Any], x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact Jacobians of ``fun`` at one point (see :func:`jacobian_function`).

    Parameters
    ----------
    fun : callable
        Vector function ``fun(x, u)`` written with array arithmetic and
        :mod:`controllers.nmpc.ops`.
    x : array_like, shape (n,)
        State at which to differentiate.
    u : array_like, shape (m,)
        Input at which to differentiate.

    Returns
    -------
    fx : numpy.ndarray, shape (p, n)
        :math:`\partial f / \partial x` at ``(x, u)``.
    fu : numpy.ndarray, shape (p, m)
        :math:`\partial f / \partial u` at ``(x, u)``.

    Notes
    -----
    Traces and differentiates ``fun`` on every call (one symbolic pass, p(n+m)
    derivatives); use :func:`jacobian_function` to evaluate at many points.
    """
    xv = np.atleast_1d(np.asarray(x, dtype=float))
    uv = np.atleast_1d(np.asarray(u, dtype=float))
    return jacobian_function(fun, xv.size, uv.size)(xv, uv)


def rk4_jacobians(ode: Callable[[Any, Any], Any], x: Any, u: Any, dt: float,
                  substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact Jacobians of the RK4 map of :func:`controllers.nmpc.problem.integrate`.

    The chain rule through the four stages of each sub-step, with the exact Jacobians
    of ``ode`` (no symbolic expansion of the whole map).

    Parameters
    ----------
    ode : callable
        Right-hand side ``ode(x, u)`` of :math:`\dot x = f(x, u)`, written with
        :mod:`controllers.nmpc.ops`.
    x : array_like, shape (n,)
        State at the start of the step.
    u : array_like, shape (m,)
        Input, held constant over the step (zero-order hold).
    dt : float
        Length of the step.
    substeps : int, default 1
        Number of RK4 sub-steps of length ``dt / substeps``.

    Returns
    -------
    A : numpy.ndarray, shape (n, n)
        Jacobian of the RK4 map with respect to ``x``.
    B : numpy.ndarray, shape (n, m)
        Jacobian of the RK4 map with respect to ``u``.

    Notes
    -----
    Cost: one symbolic differentiation of ``ode`` plus ``4 * substeps`` Jacobian
    evaluations and :math:`O(n^2 (n + m))` products per stage.
    """
    xv = np.atleast_1d(np.asarray(x, dtype=float))
    uv = np.atleast_1d(np.asarray(u, dtype=float))
    n, m = xv.size, uv.size
    jac = jacobian_function(ode, n, m)

    def f(xx: np.ndarray) -> np.ndarray:
        return np.asarray(ode(xx, uv), dtype=float)

    h = dt / substeps
    X, D = xv.copy(), np.hstack([np.eye(n), np.zeros((n, m))])
    E = np.hstack([np.zeros((m, n)), np.eye(m)])
    for _ in range(substeps):
        pts, ds, ks, dks = [X], [D], [], []
        for c in (0.5, 0.5, 1.0, None):
            Jx, Ju = jac(pts[-1], uv)
            ks.append(f(pts[-1]))
            dks.append(Jx @ ds[-1] + Ju @ E)
            if c is not None:
                pts.append(X + c * h * ks[-1])
                ds.append(D + c * h * dks[-1])
        X = X + (h / 6) * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
        D = D + (h / 6) * (dks[0] + 2 * dks[1] + 2 * dks[2] + dks[3])
    return D[:, :n], D[:, n:]


def zoh(Ac: Any, Bc: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Zero-order hold: :math:`A = e^{A_c dt}`, :math:`B = \int_0^{dt} e^{A_c s} ds\, B_c`.

    Parameters
    ----------
    Ac : array_like, shape (n, n)
        Continuous-time state matrix.
    Bc : array_like, shape (n, m)
        Continuous-time input matrix.
    dt : float
        Sampling period, positive.

    Returns
    -------
    A : numpy.ndarray, shape (n, n)
        Discrete-time state matrix.
    B : numpy.ndarray, shape (n, m)
        Discrete-time input matrix.

    Raises
    ------
    InvalidInputError
        When ``dt`` is not a positive finite number, or the shapes do not agree.

    Notes
    -----
    Computed from the matrix exponential of the block matrix ``[[Ac, Bc], [0, 0]] dt``
    (exact for stiff ``Ac``).  Cost: one ``(n+m)``-dimensional ``expm``,
    :math:`O((n+m)^3)`.
    """
    A = as_square("Ac", Ac)
    B = as_matrix("Bc", Bc, rows=A.shape[0])
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidInputError(f"zoh: dt must be positive, got {dt!r}")
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * dt)
    return E[:n, :n], E[:n, n:]


def riccati_terminal(A: Any, B: Any, Q: Any, R: Any) -> np.ndarray:
    r"""Solution :math:`P` of the discrete algebraic Riccati equation.

    :math:`P = Q + A^T(P - PB(R + B^TPB)^{-1}B^TP)A`, the terminal weight of (3.29)
    and of the pendulum MPC (see docs/data_readings.md, 'Inverted pendulum: weights,
    horizon and terminal weight').

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight.
    R : float or array_like, shape (m, m)
        Input weight.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        The symmetric stabilising solution :math:`P`.

    Raises
    ------
    DimensionMismatchError
        When the shapes do not agree.

    Notes
    -----
    Cost: one ``solve_discrete_are``, :math:`O(n^3)`.
    """
    A = as_square("A", A)
    B = as_matrix("B", B, rows=A.shape[0])
    Q = as_square("Q", Q, size=A.shape[0])
    R = as_square("R", np.atleast_2d(R), size=B.shape[1])
    return riccati(A, B, Q, R)


def total_variation(u: Any) -> float:
    r"""Total variation :math:`\sum_k \|u_{k+1} - u_k\|_1` of a command sequence (rows).

    Parameters
    ----------
    u : array_like, shape (T,) or (T, m)
        The commands, one row per step.

    Returns
    -------
    float
        The total variation; 0 for fewer than two steps.
    """
    arr = np.asarray(u, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    return float(np.sum(np.abs(np.diff(arr, axis=0))))


# --------------------------------------------------------------------------- logging


@dataclass
class SolveLog:
    """Per-step record of the optimiser in a closed loop.

    Attributes
    ----------
    iterations : list of int
        Iterations of each step's solve.
    kkt : list of float
        KKT residual of each step's solution.
    converged : list of bool
        Whether each step's solve converged.
    seconds : list of float
        Wall time of each step's solve.
    status : list of str
        Status of each step's solve.
    """

    iterations: list[int] = field(default_factory=list)
    kkt: list[float] = field(default_factory=list)
    converged: list[bool] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    status: list[str] = field(default_factory=list)

    def call(self, fn: Callable[[], Any]) -> Any:
        """Run ``fn()`` (a solve or step), time it and record its result.

        Parameters
        ----------
        fn : callable
            A function of no arguments returning a solver result.

        Returns
        -------
        object
            What ``fn()`` returned.
        """
        t0 = time.perf_counter()
        res = fn()
        self.seconds.append(time.perf_counter() - t0)
        self.iterations.append(int(getattr(res, "iterations", 0)))
        self.kkt.append(float(getattr(res, "kkt_residual", float("nan"))))
        self.converged.append(bool(getattr(res, "converged", False)))
        self.status.append(str(getattr(res, "status", "")))
        return res

    def as_dict(self) -> dict[str, np.ndarray]:
        """Arrays of the record (for figure data).

        Returns
        -------
        dict of str to numpy.ndarray
            ``iterations``, ``kkt``, ``converged`` and ``seconds``, one entry per step.
        """
        return {"iterations": np.array(self.iterations), "kkt": np.array(self.kkt),
                "converged": np.array(self.converged), "seconds": np.array(self.seconds)}


def make_solver(kind: str, ocp: Any, tol: float = 1e-6, **options: Any) -> Any:
    """The solver named ``kind`` for ``ocp``.

    Parameters
    ----------
    kind : {"inpa", "sqp", "slsqp"}
        ``"inpa"`` -> :class:`controllers.InPASQP`, ``"sqp"`` ->
        :class:`controllers.ActiveSetSQP`, ``"slsqp"`` -> :class:`SLSQPReference`.
    ocp : OptimalControlProblem
        The problem.
    tol : float, default 1e-6
        Stopping threshold on the KKT residual (not used by ``"slsqp"``).
    **options
        Further keyword arguments of the solver's constructor.

    Returns
    -------
    InPASQP, ActiveSetSQP or SLSQPReference
        The solver.

    Raises
    ------
    InvalidInputError
        When ``kind`` is not one of :data:`SOLVER_KINDS`.
    """
    check_choice("kind", kind, SOLVER_KINDS, where="make_solver")
    if kind == "inpa":
        from controllers import InPASQP
        return InPASQP(ocp, tol=tol, **options)
    if kind == "sqp":
        from controllers import ActiveSetSQP
        return ActiveSetSQP(ocp, tol=tol, **options)
    return SLSQPReference(ocp, **options)  # kind == "slsqp"


def require_converged(res: Any, where: str) -> Any:
    """Raise :class:`NotConvergedError` naming ``where`` if ``res`` did not converge.

    Parameters
    ----------
    res : object
        A solver result with a ``converged`` attribute.
    where : str
        What was solved, for the message.

    Returns
    -------
    object
        ``res`` itself, when it converged.

    Raises
    ------
    NotConvergedError
        When ``res.converged`` is false (the result is its ``last_iterate``).
    """
    if not getattr(res, "converged", False):
        raise NotConvergedError(f"{where}: solver did not converge ({getattr(res, 'status', '')})",
                                last_iterate=res)
    return res


def step_times(run: Callable[[], SolveLog], repeats: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Per-step solver wall time of a closed loop: the median over ``repeats`` runs.

    ``run()`` performs the whole closed loop and returns its :class:`SolveLog`; the
    loops must be deterministic (same iterations each run; checked).  This is the
    timing protocol shared by the figure generators and ``bench/nmpc_cases_bench.py``.

    Parameters
    ----------
    run : callable
        Runs the whole closed loop and returns its :class:`SolveLog`.
    repeats : int, default 5
        Number of runs; at least 1.

    Returns
    -------
    (seconds, iterations)
        Median seconds per step (steps,) and the iteration counts of the first run.

    Raises
    ------
    InvalidInputError
        When ``repeats < 1``.
    NotConvergedError
        When the repeated closed loops take different iterations (not deterministic).
    """
    if repeats < 1:
        raise InvalidInputError(f"step_times: repeats must be >= 1, got {repeats}")
    logs = [run() for _ in range(repeats)]
    its = np.array(logs[0].iterations)
    for lg in logs[1:]:
        if not np.array_equal(np.array(lg.iterations), its):
            raise NotConvergedError("step_times: repeated closed loops differ (not deterministic)")
    secs = np.median(np.array([lg.seconds for lg in logs]), axis=0)
    return secs, its


def warm_start_result(ocp: Any, x0: Any, u: Any, tol: float = 1e-7) -> Any:
    """An :class:`~controllers.nmpc.NMPCResult` to warm-start a solver from inputs ``u``.

    States are rolled out from ``x0``; every constraint with ``C >= -tol`` starts in the
    working set (the solvers' cold start begins with an empty working set and adds one
    blocking constraint per iteration, which is slow when many bounds are active at
    the guess, e.g. the ship's rudder bound along the whole horizon); co-states from
    the adjoint recursion, multipliers zero.

    Parameters
    ----------
    ocp : OptimalControlProblem
        The problem.
    x0 : array_like, shape (n,)
        Initial state.
    u : array_like, shape (N, m)
        The guessed inputs.
    tol : float, default 1e-7
        A constraint with value at least ``-tol`` at the guess starts in the working set.

    Returns
    -------
    NMPCResult
        The guess as a (not converged) result, to pass as ``warm_start=``.

    Notes
    -----
    Cost: one rollout and one linearisation, :math:`O(N)`.
    """
    from controllers.nmpc import NMPCResult, adjoint_costates

    x0 = ocp.check_state(x0)
    ua = np.asarray(u, dtype=float).reshape(ocp.N, ocp.nu)
    x = ocp.simulate(x0, ua)
    N, nx = ocp.N, ocp.nx
    mu, mub = np.zeros((N, ocp.nc)), np.zeros((N + 1, ocp.ncs))
    lin = ocp.linearize(x, ua, np.zeros((N + 1, nx)), mu, mub)
    lam = adjoint_costates(lin, mu, mub)
    Cv, Cb = ocp.constraint_values(x, ua)
    Wc = Cv >= -tol
    Wb = Cb >= -tol
    Wb[0] = False
    return NMPCResult(u=ua.copy(), x=x, lam=lam, mu=mu, mubar=mub, active=Wc, active_state=Wb,
                      iterations=0, kkt_residual=float("nan"), kkt_components={},
                      converged=False, status="approximation", message="warm start (not a solve)",
                      objective=ocp.objective(x, ua), x0=x0.copy())
