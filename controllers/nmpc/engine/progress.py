"""Book-keeping of one SQP run: times, counters, the trace and what the line search left.

One :class:`Progress` per :meth:`~controllers.nmpc.engine.sqp.ActiveSetSQP._run`; the
iteration (:mod:`~controllers.nmpc.engine.sqp`), the line searches
(:mod:`~controllers.nmpc.engine.line_search`) and the fallbacks
(:mod:`~controllers.nmpc.engine.fallbacks`) read and update it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..problem import Linearization
from .factorization import Factorization
from .globalization import Filter

__all__ = ["Progress", "record"]


@dataclass(slots=True)
class Progress:
    r"""Book-keeping of one :meth:`ActiveSetSQP._run` (times, counters, trace).

    Attributes
    ----------
    timing
        Seconds of the evaluations, the QPs and the line searches (one clock read
        before and after each).
    history
        ‖Λ‖ at the start of every SQP iteration.
    trace
        One ``(QP solves, added, dropped, step length)`` per SQP iteration.
    iterations, outer, changes
        QP solves, linearisations, working-set changes summed over ``trace``.
    any_bland
        Whether Bland's rule was engaged in some QP.
    rho
        Penalty parameter of the ℓ1 merit function.
    merit_at, merit_parts
        The merit parts (J, violation) known at the iterate whose x is ``merit_at``.
    cached
        A linearisation at the accepted trial point (computed by the Maratos test).
    fac
        The last QP's factorisation.
    restorations, restoration_lps
        Feasibility-restoration phases and their LPs.
    filter
        The filter of ``globalization="filter"`` (created at the first line search).
    test, test_at
        The last KKT test's vector (:func:`~controllers.nmpc.engine.kkt.kkt_test`) and
        the states it was taken at (the line search reuses its
        :math:`\|x(0) - x_0\|_1` while the iterate's x is that array).
    """

    timing: dict[str, float] = field(
        default_factory=lambda: {"evaluate": 0.0, "qp": 0.0, "line_search": 0.0})
    history: list[float] = field(default_factory=list)
    trace: list[tuple[int, int, int, float]] = field(default_factory=list)
    iterations: int = 0
    outer: int = 0
    changes: int = 0
    any_bland: bool = False
    rho: float = 1.0
    merit_at: np.ndarray | None = None
    merit_parts: tuple[float, float] = (np.inf, np.inf)
    cached: Linearization | None = None
    fac: Factorization | None = None
    restorations: int = 0
    restoration_lps: int = 0
    filter: Filter | None = None
    test: np.ndarray | None = None
    test_at: np.ndarray | None = None


def record(prog: Progress, solves: int, adds: int, drops: int, alpha: float) -> None:
    """One entry of the trace and the working-set change count.

    Parameters
    ----------
    prog
        The run's book-keeping (updated in place).
    solves, adds, drops
        QP solves, constraints added and dropped in the SQP iteration.
    alpha
        Its step length; -1 marks an LP step (Appendix A), -2 a restoration phase.

    Returns
    -------
    None
        ``prog.trace`` gains ``(solves, adds, drops, alpha)``, ``prog.changes`` grows by
        ``adds + drops``; O(1).
    """
    prog.trace.append((solves, adds, drops, alpha))
    prog.changes += adds + drops
