r"""The end of an SQP run: its result, the stored warm start and the failure policy.

:func:`finish_run` builds the :class:`~controllers.nmpc.result.NMPCResult` of a run (its
own copies of the iterate), stores the iterate and the last factorisation for the next
MPC step (2.84)-(2.86), and raises on a failure when the solver's ``raise_on_failure`` is
set.  ``ActiveSetSQP._finish`` calls it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from robustsets.errors import InfeasibleError, NotConvergedError

from ..problem import Linearization
from ..result import NMPCResult
from .iterate import Iterate
from .kkt import RESIDUAL, components_of, kkt_components, kkt_residual
from .progress import Progress

if TYPE_CHECKING:
    from .sqp import ActiveSetSQP

__all__ = ["finish_run"]


def finish_run(solver: ActiveSetSQP, x0: np.ndarray, it: Iterate, lin: Linearization | None,
               test: np.ndarray | None, status: str, message: str, prog: Progress,
               seconds: float) -> NMPCResult:
    """The result of a run, the stored warm start, and the failure policy.

    Parameters
    ----------
    solver
        The solver (``last_result``, ``_last_iterate`` and ``_last_fac`` are updated).
    x0
        The initial state of the problem.
    it
        The final iterate.
    lin, test
        The linearisation and the KKT test's vector at ``it``
        (:func:`~controllers.nmpc.engine.kkt.kkt_test`; a converged run has them; else
        None and the components are evaluated here, one linearisation).
    status, message
        How the iteration ended.
    prog
        The run's book-keeping (counts, timing, trace, last factorisation).
    seconds
        Wall time of the run.

    Returns
    -------
    NMPCResult
        The result (copies of the iterate's arrays).  A converged run (or any run when
        ``raise_on_failure`` is off) becomes the stored solution; the last
        factorisation is kept for the next shift and NE correction (a converged run
        that solved no QP keeps the previous one, or gets the backward run at its
        solution when there is none).  Cost O(N (n + m + l)) plus that backward run.

    Raises
    ------
    InfeasibleError
        On status ``"infeasible"``/``"infeasible_linearization"`` with
        ``raise_on_failure``.
    NotConvergedError
        On any other failure with ``raise_on_failure``.
    """
    ocp = solver.ocp
    if test is None or lin is None:  # (a converged run has them at its final iterate)
        lin = ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub, second_order=False)
        comp = kkt_components(lin, it.x, x0, it.mu, it.mub)
        residual = kkt_residual(comp)
    else:
        comp, residual = components_of(test), test.item(RESIDUAL)
    fac = prog.fac
    converged = status == "converged"
    method = solver.method
    res = NMPCResult(
        u=it.u.copy(), x=it.x.copy(), lam=it.lam.copy(), mu=it.mu.copy(),
        mubar=it.mub.copy(), active=it.Wc.copy(), active_state=it.Wb.copy(),
        iterations=prog.iterations, kkt_residual=residual, kkt_components=comp,
        converged=converged, status=status, message=message, objective=lin.objective,
        seconds=seconds, timing=prog.timing, history=prog.history, x0=x0.copy(),
        method=method, gains=fac.gains if fac is not None else None,
        extra={"sqp_iterations": prog.outer, "trace": prog.trace,
               "working_set_changes": prog.changes, "anti_cycling": prog.any_bland,
               "start": solver._start, "restorations": prog.restorations,
               "restoration_lps": prog.restoration_lps},
    )
    solver.last_result = res
    if converged or not solver.raise_on_failure:  # (a raised failure keeps the old one)
        solver._last_iterate = it
    # (a step that converged at its warm start solved no QP: the previous gains stay,
    # the best first-order information there is for the next shift; with no previous
    # gains at all -- a first solve that converged at its start -- the backward run at
    # the solution gives them, so the next step gets its NE correction (2.84)-(2.86))
    if not converged:
        solver._last_fac = None
    elif fac is not None:
        solver._last_fac = fac
    elif solver._last_fac is None or solver._last_fac.N != ocp.N:
        solver._last_fac = solver._solution_factorization(lin, it)
    if not converged and solver.raise_on_failure:
        if status == "infeasible":
            raise InfeasibleError(message)
        if status == "infeasible_linearization":
            raise InfeasibleError(f"{method}: {message}")
        raise NotConvergedError(f"{method}: {status}: {message}", last_iterate=res,
                                diagnostics=res)
    return res
