r"""The step acceptance of the SQP iteration: the :math:`\ell_1` merit line search.

Along the QP step :math:`(\delta x, \delta u, \ldots)` the trial points
:math:`x + \alpha\delta x` (α = 1, 1/2, ...) are tested against the Armijo condition of
the merit function :math:`\phi = J + \rho\,\|c\|_1` (violation of the dynamics, of
:math:`x(0) = x_0` and of the constraints), with its directional derivative
:math:`D = \nabla J^T\delta - \rho\,\|c\|_1`; a rejected full step is still accepted when
it reduces :math:`\|\Lambda\|` by a tenth (Maratos safeguard; its linearisation is kept
for the next iteration).  ``globalization="filter"`` tries the filter line search of
:mod:`~controllers.nmpc.engine.globalization` first.  The trial points are written into
the solver's workspace buffers when the shapes fit.

The functions take the solver (:class:`~controllers.nmpc.engine.sqp.ActiveSetSQP`) whose
methods ``_line_search``/``_filter_search`` call them.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import compiled
from ..problem import Linearization
from .globalization import ARMIJO, MIN_STEP, Filter, corrected_direction, filter_line_search
from .iterate import Direction, Iterate
from .kkt import kkt_components, kkt_residual
from .progress import Progress

if TYPE_CHECKING:
    from .sqp import ActiveSetSQP

__all__ = ["merit_line_search", "filter_search", "cost_slope", "multiplier_maxima",
           "exact_penalty", "MAX_HALVINGS"]

#: merit line search: halvings before giving up (the Armijo constant and the smallest
#: step length are the globalization module's, shared by both line searches)
MAX_HALVINGS = 30


def merit_line_search(solver: ActiveSetSQP, lin: Linearization, it: Iterate, step: Direction,
                      x0: np.ndarray, res_now: float, prog: Progress
                      ) -> tuple[Iterate | None, float]:
    r"""ℓ1 merit line search along the QP step.

    Parameters
    ----------
    solver
        The solver (its options, workspace and merit evaluation).
    lin
        The linearisation at ``it``.
    it
        The current iterate.
    step
        The primal-dual QP direction.
    x0
        The initial state of the problem.
    res_now
        ‖Λ‖ at ``it`` (the Maratos test's reference).
    prog
        The run's book-keeping (merit parts, ρ, the cached linearisation; updated).

    Returns
    -------
    tuple
        (accepted iterate, α), or (None, α) when no step length
        :math:`\alpha \ge` ``MIN_STEP`` satisfied
        :math:`\phi(\alpha) \le \phi(0) + c\,\alpha\,\min(D, 0)`.  Cost: one merit
        evaluation per trial, plus one linearisation and KKT test when the full step is
        rejected.
    """
    ocp = solver.ocp
    alpha = 1.0
    if not solver.line_search:
        return it.advanced(step, alpha), alpha
    if solver.globalization == "filter":
        trial, alpha = solver._filter_search(lin, it, step, x0, prog)
        if trial is not None:
            return trial, alpha
    J0, viol0 = (prog.merit_parts if prog.merit_at is it.x
                 else solver._merit_parts_from(lin, it, x0))
    phi0 = J0 + prog.rho * viol0
    D = cost_slope(lin, step) - prog.rho * viol0  # directional derivative of the merit
    ws = solver._workspace()
    buf = ws.free_slot(it, solver._last_iterate) if ws.fits(it) else None
    for ls in range(MAX_HALVINGS):
        # the trial point x + α δx, ... (written into a buffer when the shapes fit)
        trial = it.advanced(step, alpha) if buf is None else it.advanced_into(
            step, alpha, buf)
        prog.merit_parts = solver._merit_parts(trial, x0)
        prog.merit_at = trial.x
        phi = prog.merit_parts[0] + prog.rho * prog.merit_parts[1]
        if math.isfinite(phi) and phi <= phi0 + ARMIJO * alpha * min(D, 0.0):
            return trial, alpha
        if ls == 0:
            # accept a full step that reduces ||Lambda|| (Maratos safeguard)
            tl = ocp.linearize(trial.x, trial.u, trial.lam, trial.mu, trial.mub,
                               second_order=False)
            rt = kkt_residual(kkt_components(tl, trial.x, x0, trial.mu, trial.mub))
            if np.isfinite(rt) and rt < 0.9 * res_now:
                prog.cached = tl
                return trial, alpha
        alpha *= 0.5
        if alpha < MIN_STEP:
            break
    return None, alpha


def filter_search(solver: ActiveSetSQP, lin: Linearization, it: Iterate, step: Direction,
                  x0: np.ndarray, prog: Progress) -> tuple[Iterate | None, float]:
    """``globalization="filter"``: the filter line search with one second-order correction.

    Parameters
    ----------
    solver
        The solver.
    lin
        The linearisation at ``it``.
    it
        The current iterate.
    step
        The primal-dual QP direction.
    x0
        The initial state.
    prog
        The run's book-keeping (the filter, the merit parts; the correction's QP solve
        counts in ``iterations``).

    Returns
    -------
    tuple
        (accepted iterate, α) of :func:`~.globalization.filter_line_search`, or
        (None, α) when no trial was acceptable to the filter (the merit search follows).
    """
    current = (prog.merit_parts if prog.merit_at is it.x
               else solver._merit_parts_from(lin, it, x0))
    grad = cost_slope(lin, step)
    if prog.filter is None:
        prog.filter = Filter()

    def correction() -> Direction | None:
        soc = corrected_direction(solver.ocp, prog.fac, it, step, x0, solver.tolerance,
                                  solver.regularization)
        prog.iterations += int(soc is not None)
        return soc

    trial, alpha, parts = filter_line_search(
        prog.filter, it, step, current, grad, lambda t: solver._merit_parts(t, x0),
        correction)
    if trial is not None:
        prog.merit_parts, prog.merit_at = parts, trial.x
    return trial, alpha


def cost_slope(lin: Linearization, step: Direction) -> float:
    r"""The directional derivative of J along the step.

    Parameters
    ----------
    lin
        The linearisation (``Lx`` (N, nx), ``Lu`` (N, nu), ``Phix`` (nx,)).
    step
        The direction (``dx`` (N+1, nx), ``du`` (N, nu)).

    Returns
    -------
    float
        :math:`\sum_k L_x(k)^T \delta x(k) + L_u(k)^T \delta u(k) + \Phi_x^T \delta x(N)`
        as three dot products (``np.vdot`` flattens without copying): the element-wise
        products summed, up to the order of the additions.  O(N (nx + nu)).
    """
    dx = step.dx
    return (float(np.vdot(lin.Lx, dx[:-1])) + float(np.vdot(lin.Lu, step.du))
            + float(np.vdot(lin.Phix, dx[-1])))


def exact_penalty(multiplier_max: float) -> float:
    r"""The ℓ1 merit function's penalty for multipliers of magnitude up to ``multiplier_max``.

    Parameters
    ----------
    multiplier_max
        :math:`\max(\|\lambda\|_\infty, \|\mu\|_\infty, \|\bar\mu\|_\infty)`.

    Returns
    -------
    float
        :math:`\rho = 1.5 m + 1`, above every multiplier, so that :math:`\phi_\rho` is an
        exact penalty function near a KKT point with those multipliers; the SQP
        iteration raises its ρ to at least this after each QP.  O(1).
    """
    return 1.5 * multiplier_max + 1.0


def multiplier_maxima(it: Iterate, full: Direction) -> tuple[float, float, float]:
    """The lower bound of the merit penalty's ρ.

    Parameters
    ----------
    it
        The iterate (its co-states λ).
    full
        The QP solution (its δλ and the QP's own multipliers μ, μ̄).

    Returns
    -------
    tuple
        (max|λ + δλ|, max|μ_QP|, max|μ̄_QP|); a maximum over an empty array is 0 (the
        caller ignores it then).  One compiled call with the compiled path on; O(N n).
    """
    lam, dlam, dmu, dmub = it.lam, full.dlam, full.dmu, full.dmub
    if compiled.enabled():
        a, b, c = step_kernels().abs_maxima(lam, dlam, dmu, dmub)
        return float(a), float(b), float(c)
    return (float(np.abs(lam + dlam).max()),
            float(np.abs(dmu).max()) if dmu.size else 0.0,
            float(np.abs(dmub).max()) if dmub.size else 0.0)


def step_kernels() -> Any:
    """The compiled step kernels, imported on first use (importing them imports numba).

    Returns
    -------
    module
        :mod:`controllers.nmpc.compiled.step_kernels`; O(1) after the first call.
    """
    if not _STEP_KERNELS:
        from ..compiled import step_kernels as kernels

        _STEP_KERNELS.append(kernels)
    return _STEP_KERNELS[0]


_STEP_KERNELS: list[Any] = []
