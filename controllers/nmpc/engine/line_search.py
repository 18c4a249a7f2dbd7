r"""The step acceptance of the SQP iteration: the :math:`\ell_1` merit line search.

Along the QP step :math:`(\delta x, \delta u, \ldots)` the trial points
:math:`x + \alpha\delta x` (α = 1, 1/2, ...) are tested against the Armijo condition of
the merit function :math:`\phi = J + \rho\,\|c\|_1` (violation of the dynamics, of
:math:`x(0) = x_0` and of the constraints), with its directional derivative
:math:`D = \nabla J^T\delta - \rho\,\|c\|_1`; a rejected full step is still accepted when
it reduces :math:`\|\Lambda\|` by a tenth (Maratos safeguard; its linearisation is kept
for the next iteration).  ``globalization="filter"`` tries the filter line search of
:mod:`~controllers.nmpc.engine.globalization` first.  The trial points are written into
the solver's workspace buffers when the shapes fit (the full step, α = 1, by one compiled
call with the compiled path on: :func:`full_step_into`, or :func:`full_step_merit`, which
also evaluates the merit there by a generated model's compiled merit function), and φ(0)'s
:math:`\|x(0) - x_0\|_1` is the iteration's KKT test's
(:func:`~controllers.nmpc.engine.kkt.kkt_test`, the same sum).

The functions take the solver (:class:`~controllers.nmpc.engine.sqp.ActiveSetSQP`) whose
methods ``_line_search``/``_filter_search`` call them.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import compiled
from ..problem import Linearization, finite_merit_parts
from .globalization import ARMIJO, MIN_STEP, Filter, corrected_direction, filter_line_search
from .iterate import Direction, Iterate
from .kkt import INITIAL_L1, kkt_components, kkt_residual
from .progress import Progress

if TYPE_CHECKING:
    from .sqp import ActiveSetSQP

__all__ = ["merit_line_search", "filter_search", "cost_slope", "multiplier_maxima",
           "exact_penalty", "full_step_into", "full_step_merit", "drop_inactive_multipliers",
           "MAX_HALVINGS"]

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
    alpha = 1.0
    if not solver.line_search:
        return it.advanced(step, alpha), alpha
    if solver.globalization == "filter":
        trial, alpha = solver._filter_search(lin, it, step, x0, prog)
        if trial is not None:
            return trial, alpha
    J0, viol0 = (prog.merit_parts if prog.merit_at is it.x
                 else solver._merit_parts_from(lin, it, x0, _initial_l1(prog, it)))
    rho = prog.rho
    phi0 = J0 + rho * viol0
    D = cost_slope(lin, step) - rho * viol0  # directional derivative of the merit
    ws = solver._workspace()
    buf = ws.free_slot(it, solver._last_iterate) if ws.fits(it) else None
    merit_parts = solver._merit_parts
    for ls in range(MAX_HALVINGS):
        # the trial point x + α δx, ... (written into a buffer when the shapes fit)
        parts = None
        if buf is None:
            trial = it.advanced(step, alpha)
        elif alpha == 1.0 and compiled.enabled():
            entry = solver.ocp.merit_entry(buf.x, buf.u, x0)
            if entry:  # with its merit parts, in one compiled call
                trial, parts = full_step_merit(it, step, buf, entry, x0)
            else:
                trial = full_step_into(it, step, buf)
        else:
            trial = it.advanced_into(step, alpha, buf)
        if parts is None:
            parts = merit_parts(trial, x0)
        prog.merit_parts = parts
        prog.merit_at = trial.x
        phi = parts[0] + rho * parts[1]
        if math.isfinite(phi) and phi <= phi0 + ARMIJO * alpha * min(D, 0.0):
            return trial, alpha
        if ls == 0:
            # accept a full step that reduces ||Lambda|| (Maratos safeguard)
            tl = solver.ocp.linearize(trial.x, trial.u, trial.lam, trial.mu, trial.mub,
                                      second_order=False)
            rt = kkt_residual(kkt_components(tl, trial.x, x0, trial.mu, trial.mub))
            if np.isfinite(rt) and rt < 0.9 * res_now:
                prog.cached = tl
                return trial, alpha
        alpha *= 0.5
        if alpha < MIN_STEP:
            break
    return None, alpha


def _initial_l1(prog: Progress, it: Iterate) -> float | None:
    r""":math:`\|x(0) - x_0\|_1` at ``it`` from the run's last KKT test, when that test was
    taken at ``it.x`` (the same array; nothing writes an iterate's x in place), else None."""
    test = prog.test
    if test is None or prog.test_at is not it.x:
        return None
    return test.item(INITIAL_L1)  # type: ignore[no-any-return]


def full_step_into(it: Iterate, step: Direction, buf: Iterate) -> Iterate:
    """:meth:`Iterate.advanced_into` at α = 1 in one compiled call.

    Parameters
    ----------
    it
        The iterate.
    step
        The primal-dual direction (the shapes of ``it``).
    buf
        A workspace buffer of those shapes sharing no array with ``it`` or ``step``.

    Returns
    -------
    Iterate
        A new Iterate over ``buf``'s arrays holding x + δx, u + δu, λ + δλ, μ + δμ,
        μ̄ + δμ̄ and copies of the working sets: bitwise the values of
        ``it.advanced_into(step, 1.0, buf)`` (exact sums), from one kernel call
        (:func:`controllers.nmpc.compiled.step_kernels.full_step_into`) instead of
        seven NumPy calls.  O(N (n + m + l)).
    """
    step_kernels().full_step_into(it.x, it.u, it.lam, it.mu, it.mub, it.Wc, it.Wb, step.dx,
                                  step.du, step.dlam, step.dmu, step.dmub, buf.x, buf.u,
                                  buf.lam, buf.mu, buf.mub, buf.Wc, buf.Wb)
    return Iterate(buf.x, buf.u, buf.lam, buf.mu, buf.mub, buf.Wc, buf.Wb)


def full_step_merit(it: Iterate, step: Direction, buf: Iterate, entry: int, x0: np.ndarray
                    ) -> tuple[Iterate, tuple[float, float] | None]:
    """:func:`full_step_into` and the merit function's parts at the trial point, in one
    compiled call.

    Parameters
    ----------
    it, step, buf
        As :func:`full_step_into`.
    entry
        ``ocp.merit_entry(buf.x, buf.u, x0)``, nonzero: the address of the model's
        compiled merit function, which the kernel calls
        (:func:`controllers.nmpc.compiled.step_kernels.full_step_merit`).
    x0
        The initial state (C-contiguous float64, as ``merit_entry`` asked).

    Returns
    -------
    tuple
        (the trial iterate of :func:`full_step_into`, ``ocp.merit_parts`` there): the
        same arrays and the same two numbers, bitwise (the same compiled merit driver
        on the same arrays), with its rule that a non-finite J + violation gives
        ``(inf, inf)``; the parts are None when the entry point refused the dimensions
        (the caller evaluates them).  O(N (n + m + l)).
    """
    parts = np.empty(2)
    if step_kernels().full_step_merit(entry, it.x, it.u, it.lam, it.mu, it.mub, it.Wc,
                                      it.Wb, step.dx, step.du, step.dlam, step.dmu,
                                      step.dmub, buf.x, buf.u, buf.lam, buf.mu, buf.mub,
                                      buf.Wc, buf.Wb, x0, parts) != 0:
        return Iterate(buf.x, buf.u, buf.lam, buf.mu, buf.mub, buf.Wc, buf.Wb), None
    trial = Iterate(buf.x, buf.u, buf.lam, buf.mu, buf.mub, buf.Wc, buf.Wb)
    return trial, finite_merit_parts(parts.item(0), parts.item(1))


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
               else solver._merit_parts_from(lin, it, x0, _initial_l1(prog, it)))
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


def drop_inactive_multipliers(it: Iterate, in_place: bool) -> None:
    """μ := 0 off the working set after a full step (the QP's zero multipliers leave it).

    Parameters
    ----------
    it
        The accepted iterate (``it.mu`` replaced or overwritten).
    in_place
        The caller's proof that nothing else holds ``it.mu`` (the merit search's trial
        without a Maratos linearisation, whose Hessians are evaluated from it later).

    Returns
    -------
    None
        ``it.mu = np.where(it.Wc, it.mu, 0.0)``, a new array; with ``in_place`` and the
        compiled path on, the same values written into ``it.mu`` by one kernel call
        (:func:`~controllers.nmpc.compiled.step_kernels.zero_off_working_set`).
        O(N nc).
    """
    if in_place and compiled.enabled():
        step_kernels().zero_off_working_set(it.mu, it.Wc)
    else:
        it.mu = np.where(it.Wc, it.mu, 0.0)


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
