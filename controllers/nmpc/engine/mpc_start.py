r"""The starts of a solve and of an MPC step: shifted, warm and cold initial iterates.

An MPC step (2.84)-(2.86) starts from the previous solution shifted by one stage
(:meth:`~controllers.nmpc.engine.iterate.Iterate.shifted_into`, written into a buffer of
the solver's :class:`~controllers.nmpc.engine.workspace.SQPWorkspace` that the stored
solution does not use), the appended stage with the last feedback gain :math:`K^*(N-1)`.
A warm start copies a given result; a cold start follows
:mod:`~controllers.nmpc.engine.initialization`; the SQP baseline rolls the inputs out
from the measured state unless that rollout has the higher :math:`\ell_1` merit (an
open-loop unstable plant: then the shifted states are kept, :func:`rollout`).  The
solver's methods (``step`` through ``_start_step``, ``_workspace``,
``_iterate_from_result``, ``_cold_iterate``, ``_prepare``) call these functions;
:class:`~controllers.nmpc.InPASQP` overrides the methods of its own start (with the
compiled path on, its ``_start_step`` makes the shift's row copies inside the kernel of
its NE correction).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .. import compiled
from ..problem import OptimalControlProblem, finite_merit_parts
from ..result import NMPCResult
from .initialization import cold_start
from .iterate import Iterate
from .line_search import exact_penalty, step_kernels
from .multipliers import adjoint_costates
from .workspace import SQPWorkspace

if TYPE_CHECKING:
    from .sqp import ActiveSetSQP

__all__ = ["shifted_start", "solver_workspace", "result_iterate", "cold_iterate",
           "rollout", "merit_penalty"]


def shifted_start(solver: ActiveSetSQP, last: Iterate) -> Iterate:
    """The stored solution shifted by one stage for the next MPC step.

    Parameters
    ----------
    solver
        The solver (its problem, last factorisation, workspace and shift options).
    last
        The stored solution of the last run.

    Returns
    -------
    Iterate
        :meth:`Iterate.shifted` with the gain :math:`K^*(N-1)` of the last factorisation
        (when ``shift_feedback`` and it fits the horizon), written into a free workspace
        buffer when the shapes fit (else fresh arrays).  O(N n) plus one model step and
        one terminal evaluation.
    """
    ocp = solver.ocp
    fac = solver._last_fac
    gain = (fac.K[-1] if solver.shift_feedback and fac is not None and fac.N == ocp.N
            else None)
    ws = solver._workspace()
    if ws.fits(last):  # written into a buffer that the stored solution does not use
        return last.shifted_into(ocp, gain, solver.shift_costates, ws.free_slot(None, last))
    return last.shifted(ocp, gain, solver.shift_costates)


def solver_workspace(solver: ActiveSetSQP) -> SQPWorkspace:
    """The solver's buffers for its problem's dimensions.

    Parameters
    ----------
    solver
        The solver (``_ws`` and ``_ws_problem`` are updated).

    Returns
    -------
    SQPWorkspace
        Allocated at the first call and again when the dimensions change; O(1) while the
        problem object is the same (a problem's dimensions are fixed).
    """
    ocp = solver.ocp
    ws = solver._ws
    if ws is not None and solver._ws_problem is ocp:
        return ws
    dims = (ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs)
    if ws is None or ws.dims != dims:
        ws = solver._ws = SQPWorkspace.for_dims(*dims)
    solver._ws_problem = ocp
    return ws


def result_iterate(ocp: OptimalControlProblem, res: NMPCResult) -> Iterate:
    """The iterate of a warm-start result (checked, every array copied).

    Parameters
    ----------
    ocp
        The problem (checks the trajectory's shapes).
    res
        A previous result of the same problem.

    Returns
    -------
    Iterate
        Copies of its x, u, λ, μ, μ̄ and working sets; O(N (n + m + l)).
    """
    x, u = ocp.check_trajectory(res.x, res.u)
    return Iterate(x.copy(), u.copy(), res.lam.copy(), res.mu.copy(), res.mubar.copy(),
                   res.active.copy(), res.active_state.copy())


def cold_iterate(solver: ActiveSetSQP, x0: np.ndarray, u_init: Any) -> tuple[Iterate, str]:
    """The cold start of :mod:`~controllers.nmpc.engine.initialization`.

    Parameters
    ----------
    solver
        The solver (its ``initialization`` rule and ``tol``).
    x0
        The initial state, (nx,).
    u_init
        Initial inputs (N, nu) or None.

    Returns
    -------
    tuple
        (iterate, start kind): zero multipliers and working sets; a rollout start gets
        the co-states of the adjoint equations (2.8) (one linearisation), a lifted one
        keeps them zero (the backward pass through :math:`f_x^T` grows like the rollout).
    """
    ocp = solver.ocp
    N, nx = ocp.N, ocp.nx
    start = cold_start(ocp, x0, u_init, initialization=solver.initialization, tol=solver.tol)
    it = Iterate(start.x, start.u, np.zeros((N + 1, nx)), np.zeros((N, ocp.nc)),
                 np.zeros((N + 1, ocp.ncs)), np.zeros((N, ocp.nc), bool),
                 np.zeros((N + 1, ocp.ncs), bool))
    if start.kind == "rollout":
        lin = ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub)
        it.lam = adjoint_costates(lin, it.mu, it.mub)
    return it, start.kind


def merit_penalty(it: Iterate) -> float:
    r"""The :math:`\ell_1` merit penalty that the iterate's multipliers call for.

    Parameters
    ----------
    it
        The iterate (its co-states λ and multipliers μ, μ̄).

    Returns
    -------
    float
        :math:`\rho = 1.5\max(\|\lambda\|_\infty, \|\mu\|_\infty, \|\bar\mu\|_\infty) + 1`,
        the rule by which the SQP iteration raises its penalty after each QP
        (:func:`.line_search.exact_penalty`, applied in
        :meth:`~controllers.nmpc.engine.sqp.ActiveSetSQP._run`), here from the stored
        multipliers; above every multiplier, so that :math:`\phi_\rho` is an exact
        penalty function near the stored solution.  O(N (n + m + l)); with the compiled
        path on, the maxima by the kernel of :func:`.line_search.multiplier_maxima` (the
        same numbers, NaN propagated as NumPy's max).
    """
    if compiled.enabled():  # the three maxima in one kernel call: max|0 + λ| = max|λ|
        c, f8 = np.ascontiguousarray, np.float64
        lam = c(it.lam, f8)
        big = max(float(m) for m in step_kernels().abs_maxima(
            np.zeros(lam.shape), lam, c(it.mu, f8), c(it.mub, f8)))
    else:
        big = max(float(np.abs(a).max()) if a.size else 0.0 for a in (it.lam, it.mu, it.mub))
    return exact_penalty(big)


def rollout(ocp: OptimalControlProblem, x0: np.ndarray, it: Iterate) -> Iterate:
    r"""The SQP baseline's start: the inputs rolled out from x0, unless the rollout diverges.

    Parameters
    ----------
    ocp
        The problem.
    x0
        The initial state.
    it
        The (shifted) iterate, updated in place.

    Returns
    -------
    Iterate
        ``it`` with x(0) = x0 and either the rolled-out states
        :math:`x(k+1) = f(x(k), u(k))` (the thesis's baseline: (2.3) hold and
        :math:`\delta x_0 = x_0 - x(0) = 0`), or its own states
        :math:`x(1..N)` kept (the shifted multiple-shooting start; the defect
        :math:`f(x_0, u(0)) - x(1)` goes to the first QP).

    Notes
    -----
    The rollout is kept when its :math:`\ell_1` merit is not above the kept states',

    .. math::

        J(x^r, u) + \rho\,\theta(x^r, u) \le J(\hat x, u) + \rho\,\theta(\hat x, u),

    with θ the violation of :meth:`OptimalControlProblem.merit_parts` (dynamics, x(0) =
    x0, constraints), :math:`\hat x` the iterate's states with x(0) = x0, and ρ of
    :func:`merit_penalty`: the function the line search judges points by, so the start
    is the better of the two by the solver's own measure.  For a small prediction error
    the rollout wins to first order: :math:`\hat x` has the defect
    :math:`d = f(x_0, u(0)) - x(1)`, the shifted states are nearly stationary (the
    principle of optimality, up to the appended stage), so the rollout, :math:`\hat x`
    plus the response to d, changes J by about :math:`\lambda(1)^T d`, less than
    :math:`\rho\|d\|_1`.  On an open-loop unstable plant over a long
    horizon the open-loop inputs applied from a perturbed state drive the rollout far
    from the prediction, and the shifted states are kept (the bench's cart-pole loop,
    N = 30, first step: a prediction error of 0.06 rad/s turns the pole over, up to 8.6
    rad, rollout J = 8.0e3 against J = 0.50 and θ = 0.12 (ρ = 10) kept; from the
    rollout the SQP took 402 QP solves, and at later steps ended in pole-down minima).
    A rollout that is not finite is never kept.  Cost: O(N) model steps (the rollout,
    as before) and two merit evaluations (no derivatives); with a generated model's
    compiled kernels built, the rollout, the penalty's maxima and both merits in one
    kernel call (:func:`_compiled_rollout`: the same numbers, the choice made here).
    """
    if compiled.enabled():
        chosen = _compiled_rollout(ocp, x0, it)
        if chosen is not None:
            return chosen
    with np.errstate(over="ignore", invalid="ignore"):
        x = ocp.simulate(x0, it.u)
    it.x[0] = x0
    if not np.isfinite(x).all():
        return it
    rho = merit_penalty(it)
    J_r, theta_r = ocp.merit_parts(x, it.u, x0)
    J_s, theta_s = ocp.merit_parts(it.x, it.u, x0)
    if J_r + rho * theta_r <= J_s + rho * theta_s:
        it.x = x
    return it


def _compiled_rollout(ocp: OptimalControlProblem, x0: np.ndarray, it: Iterate
                      ) -> Iterate | None:
    """:func:`rollout` with its evaluations in one kernel call
    (:func:`controllers.nmpc.compiled.step_kernels.rollout_merits`, which calls the
    model's rollout and merit functions by address); None when the arrays or the model
    do not allow it (the caller then evaluates as the reference does).  The choice
    itself -- ρ from the three maxima, the non-finite rule of
    :meth:`OptimalControlProblem.merit_parts`, the comparison -- is made here, as in
    :func:`rollout`."""
    kernels, mod = ocp.built_kernels()
    merit = ocp.merit_entry(it.x, it.u, x0) if mod is not None else 0
    if not merit:
        return None
    c, f8 = np.ascontiguousarray, np.float64
    x = np.empty(it.x.shape)
    out = np.empty(7)
    if not step_kernels().rollout_merits(kernels.entry_address(mod, "rollout"), merit, x0, it.u,
                                         it.x, c(it.lam, f8), c(it.mu, f8), c(it.mub, f8),
                                         x, out):
        return it  # (x(0) = x0 written; a rollout that is not finite is not kept)
    J_r, theta_r, J_s, theta_s = (finite_merit_parts(out.item(0), out.item(1)) +
                                  finite_merit_parts(out.item(2), out.item(3)))
    rho = exact_penalty(max(out.item(4), out.item(5), out.item(6)))
    if J_r + rho * theta_r <= J_s + rho * theta_s:
        it.x = x
    return it

