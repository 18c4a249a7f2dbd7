"""InPA-SQP (section 2.2.2) and its MPC use (section 2.2.3)."""

from __future__ import annotations

import numpy as np

from .sqp import ActiveSetSQP, Iterate

__all__ = ["InPASQP"]


class InPASQP(ActiveSetSQP):
    """Integrated perturbation analysis and SQP (2.79)-(2.83).

    Same parameters, iteration and stopping rule as
    :class:`~controllers.nmpc.ActiveSetSQP`; the difference is the start.  A warm
    start keeps the previous (shifted) optimal trajectory, whose first state is the
    prediction x̂, so that H_u ≈ 0 and δx0 = x0 - x̂ ≠ 0 (Remark 2.2.2).  The first
    iteration is then (2.79): the neighboring-extremal correction δu = K*(k)δx(k) of
    Theorem 2.1.2 combined with the SQP descent term; blocking constraints are handled
    as in the path algorithm of 2.1.5 (2.72)-(2.73) and the active-set rules of 2.2.1.

    MPC loop (2.84)-(2.86)::

        solver = InPASQP(ocp, tol=1e-6)
        res = solver.solve(x0)                 # first problem, from scratch
        for k in range(steps):
            x = plant(x, res.u[0])             # apply h(x) = u*_0 (2.85)
            res = solver.step(x)               # δx0 = x - predicted, warm started

    Cost per iteration as for ActiveSetSQP: O(N (n + m)^3).
    """

    method = "inpa-sqp"

    def _prepare(self, x0: np.ndarray, it: Iterate) -> Iterate:
        """Keep the predicted trajectory: the perturbation x0 - x(0) enters (2.79)."""
        return it
