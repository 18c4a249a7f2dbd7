r"""The SQP iteration's fallbacks when a QP's working set has no consistent linearisation.

Appendix A: the LP (A.1) gives a direction that meets the linearised working
constraints within a trust region; when that LP is infeasible too, the
feasibility-restoration phase of :mod:`~controllers.nmpc.engine.restoration` runs, and
its failure becomes the run's status.  The solver's methods ``_lp_step``, ``_restore`` and
``_restoration_failure`` call these functions.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..problem import Linearization
from .active_set import QPOutcome
from .iterate import Iterate
from .lp import lp_direction
from .progress import Progress, record
from .restoration import RestorationResult, infeasible_message, restore_feasibility

if TYPE_CHECKING:
    from .sqp import ActiveSetSQP

__all__ = ["lp_step", "restore", "restoration_failure"]


def lp_step(solver: ActiveSetSQP, lin: Linearization, qp: QPOutcome, it: Iterate,
            x0: np.ndarray) -> bool:
    """Appendix A: the LP (A.1) direction for an inconsistent working set.

    Parameters
    ----------
    solver
        The solver (trust region, tolerance).
    lin
        The linearisation at ``it``.
    qp
        The degenerate QP outcome (its working set).
    it
        The iterate, moved in place.
    x0
        The initial state.

    Returns
    -------
    bool
        False when the LP is infeasible; else True, with ``it`` moved by the LP step,
        its working sets those rows the LP keeps and the other multipliers zero.
    """
    work = qp.work
    step = lp_direction(solver.ocp, lin, work, x0, solver.lp_trust_region, solver.tolerance)
    if step is None:
        return False
    dx, du, keep_c, keep_b = step
    it.x = it.x + dx
    it.u = it.u + du
    it.Wc = work.Wc & keep_c
    it.Wb = work.Wb & keep_b
    it.mu = np.where(it.Wc, it.mu, 0.0)
    it.mub = np.where(it.Wb, it.mub, 0.0)
    return True


def restore(solver: ActiveSetSQP, it: Iterate, x0: np.ndarray, max_iter: int,
            prog: Progress) -> RestorationResult:
    """The feasibility-restoration phase from ``it``.

    Parameters
    ----------
    solver
        The solver (``tol``, trust region).
    it
        The iterate where the LP failed.
    x0
        The initial state.
    max_iter
        The run's QP-solve cap (the phase gets what is left, at least one).
    prog
        The run's book-keeping: the phase's LPs count as QP solves.

    Returns
    -------
    RestorationResult
        The phase's outcome (:func:`~.restoration.restore_feasibility`).
    """
    rest = restore_feasibility(solver.ocp, it.x, it.u, x0, tol=solver.tol,
                               max_iter=max(max_iter - prog.iterations, 1),
                               trust_region=solver.lp_trust_region,
                               stop_when_consistent=True)
    prog.iterations += rest.iterations
    prog.restoration_lps += rest.iterations
    prog.restorations += 1
    record(prog, rest.iterations, 0, 0, -2.0)
    return rest


def restoration_failure(solver: ActiveSetSQP, rest: RestorationResult, x0: np.ndarray,
                        max_iter: int) -> tuple[str, str]:
    """(status, message) of a restoration phase that did not lead back to the SQP.

    Parameters
    ----------
    solver
        The solver (its method name and problem, for the message).
    rest
        The phase's outcome.
    x0
        The initial state.
    max_iter
        The run's QP-solve cap.

    Returns
    -------
    tuple
        ``"infeasible"``, ``"max_iter"`` or ``"infeasible_linearization"`` with its
        message.
    """
    if rest.status == "infeasible":
        return "infeasible", infeasible_message(solver.method, solver.ocp, rest, x0)
    if rest.status == "max_iter":
        return "max_iter", (
            f"{max_iter} QP solves used, the last {rest.iterations} in the feasibility "
            "restoration, which had not reached a feasible point (largest violation "
            f"{rest.violation.largest:.3g}); pass a larger max_iter or a u_init nearer "
            "a feasible trajectory")
    return "infeasible_linearization", (
        "at a feasible iterate, the active constraints' linearisation leaves no "
        "feasible direction (the LP of Appendix A is infeasible); try another u_init")
