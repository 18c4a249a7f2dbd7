r"""The starts of a solve and of an MPC step: shifted, warm and cold initial iterates.

An MPC step (2.84)-(2.86) starts from the previous solution shifted by one stage
(:meth:`~controllers.nmpc.engine.iterate.Iterate.shifted_into`, written into a buffer of
the solver's :class:`~controllers.nmpc.engine.workspace.SQPWorkspace` that the stored
solution does not use), the appended stage with the last feedback gain :math:`K^*(N-1)`.
A warm start copies a given result; a cold start follows
:mod:`~controllers.nmpc.engine.initialization`; the SQP baseline rolls the inputs out
from the measured state.  The solver's methods (``step``, ``_workspace``,
``_iterate_from_result``, ``_cold_iterate``, ``_prepare``) call these functions;
:class:`~controllers.nmpc.InPASQP` overrides the methods of its own start.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..problem import OptimalControlProblem
from ..result import NMPCResult
from .initialization import cold_start
from .iterate import Iterate
from .multipliers import adjoint_costates
from .workspace import SQPWorkspace

if TYPE_CHECKING:
    from .sqp import ActiveSetSQP

__all__ = ["shifted_start", "solver_workspace", "result_iterate", "cold_iterate",
           "rollout"]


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


def rollout(ocp: OptimalControlProblem, x0: np.ndarray, it: Iterate) -> Iterate:
    """The SQP baseline's start: the inputs rolled out from x0, so x(0) = x0 and (2.3) hold.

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
        ``it`` with the rolled-out states, or with only x(0) = x0 when the rollout is not
        finite; O(N) model steps.
    """
    x = ocp.simulate(x0, it.u)
    if np.isfinite(x).all():
        it.x = x
    else:
        it.x[0] = x0
    return it
