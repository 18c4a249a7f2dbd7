r"""Globalisation of the SQP iteration far from a solution (issue 17, the ship loop).

Three pieces, used by :class:`~controllers.nmpc.ActiveSetSQP` when asked for
(``convexify="inertia"``, ``globalization="filter"``); the defaults are unchanged.

* **Inertia-correcting regularisation** (:class:`InertiaCorrection`; the rule of
  Wächter and Biegler 2006, *Math. Program.* 106, section 3.1, applied to the
  recursion).  The exact Hessian of the Lagrangian is used while every reduced
  :math:`Z_{uu}(k)` of the working set is positive definite.  When one is not, every
  stage Hessian and :math:`S(N)` get the same shift :math:`\delta I`,

  .. math::

      \begin{bmatrix} H_{xx} + \delta I & H_{xu}\\ H_{ux} & H_{uu} + \delta I\end{bmatrix},
      \qquad S(N) + \delta I,

  with the smallest :math:`\delta` of the sequence
  :math:`\delta_0, \kappa_+\delta_0, \kappa_+^2\delta_0, \dots` that makes the working
  set's QP strictly convex; the next QP starts from :math:`\kappa_-\delta` (and from 0
  once that is below :math:`\delta_0`), so :math:`\delta \to 0` near a solution and the
  local convergence is that of the exact Hessian.  Unlike the eigenvalue projection of
  ``convexify="auto"`` (every negative curvature of :math:`\lambda^T f_{xx}` lifted to
  a floor, the model's curvature in those directions lost), the shift keeps the exact
  curvature's shape and only adds a trust-region-like damping :math:`\delta`.  Cost:
  one backward run per trial :math:`\delta` (each counted as a QP solve).
* **Filter line search** (:class:`Filter`, :func:`filter_line_search`; Fletcher and
  Leyffer 2002, *Math. Program.* 91; the switching rule of Wächter and Biegler 2006).
  A trial point is judged by the pair (constraint violation :math:`\theta`, cost
  :math:`J`) instead of the :math:`\ell_1` merit :math:`J + \rho\theta`: it is
  acceptable when, against every filter entry :math:`(\theta_j, J_j)` and the current
  point, :math:`\theta \le (1-\gamma)\theta_j` or :math:`J \le J_j - \gamma\theta`, and
  :math:`\theta \le \theta_{\max}`.  When the violation is small
  (:math:`\theta \le \theta_{\min}`) and the step's model predicts enough decrease
  (:math:`-\alpha\nabla J^T p > \theta^{s_\theta}`, an "f-type" step) the cost must also
  satisfy Armijo's condition (with a round-off allowance); other accepted steps add the
  current point to the filter.  A large penalty :math:`\rho` (large multipliers) no
  longer forbids a step that lowers the cost while the violation grows a little.
* **Second-order correction** (:func:`corrected_constants`; Fletcher 1982; Nocedal and
  Wright, *Numerical Optimization*, 2nd ed., 15.5 and 18.3).  When the full step is
  rejected, the QP is solved once more with the same Hessians and working set and the
  constants replaced by the values at the trial point minus their linear prediction,

  .. math::

      d^{soc}_k = d_k + r_k,\qquad
      r_k = F(x_k+\delta x_k, u_k+\delta u_k) - F(x_k, u_k) - f_x\delta x_k
            - f_u\delta u_k,

  (the same for the mixed and state constraint rows); the corrected step lands on the
  constraint manifold to third order (the Maratos effect).  One backward and one
  forward run (one counted QP solve) plus one evaluation of the stage values.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from robustsets.errors import NumericalError
from robustsets.tolerance import Tolerance

from ..problem import OptimalControlProblem
from .eqp import EQPData
from .iterate import Direction, Iterate
from .recursion import Factorization, factorize

__all__ = [
    "InertiaCorrection",
    "Filter",
    "filter_line_search",
    "corrected_constants",
    "corrected_direction",
    "shifted_hessians",
]

#: inertia correction: first shift, growth factor while failing, decrease per QP
#: (the values measured best on the ship loop, docs/reproduction_ch2_3.md)
_DELTA_0 = 1e-4
_GROW = 3.0
_DECREASE = 0.2
#: largest shift tried before the QP is declared numerically singular
_DELTA_MAX = 1e12
#: filter: envelope margin gamma, switching exponent s_theta, theta_max = max(1, 10 theta_0)
_GAMMA = 1e-5
_S_THETA = 1.1
_THETA_MAX_FACTOR = 10.0
#: f-type steps (Armijo on the cost) only at violations below
#: theta_min = 1e-4 max(1, theta_0) (Wächter and Biegler 2006, (21))
_THETA_MIN_FACTOR = 1e-4
#: round-off allowance of the Armijo test, 10 eps |J| (Wächter and Biegler 2006, 3.9):
#: near a solution the predicted decrease can be below the resolution of J
_ROUNDING = 10.0 * float(np.finfo(float).eps)
#: both line searches (this filter search and the SQP's l1-merit one): Armijo constant,
#: smallest step length
ARMIJO = 1e-4
MIN_STEP = 1e-12


def shifted_hessians(data: EQPData, delta: float) -> EQPData:
    r"""The QP ``data`` with every stage Hessian and S(N) shifted by ``delta * I``.

    Parameters
    ----------
    data
        The QP.
    delta
        The shift :math:`\delta \ge 0` (0 returns ``data`` itself).

    Returns
    -------
    EQPData
        :math:`H_{xx} + \delta I`, :math:`H_{uu} + \delta I`, :math:`S(N) + \delta I`,
        the rest shared; O(N (n^2 + m^2)).
    """
    if delta == 0.0:
        return data
    ix, iu = np.eye(data.nx), np.eye(data.nu)
    return replace(data, Hxx=data.Hxx + delta * ix, Huu=data.Huu + delta * iu,
                   S_N=data.S_N + delta * ix)


@dataclass
class InertiaCorrection:
    r"""The shift rule of the inertia-correcting regularisation (module docstring).

    Attributes
    ----------
    last
        The shift :math:`\delta` of the last QP that needed one (0: none yet, or the
        last QP had the exact Hessian).
    """

    last: float = 0.0

    def factorize(self, data: EQPData, tolerance: Tolerance, regularization: float
                  ) -> Factorization:
        r"""Backward run of one working set under the shift rule.

        Parameters
        ----------
        data
            The QP of one working set (its derived data holds the QP's current shift,
            so every working set of one QP starts from the shift the QP reached).
        tolerance
            Tolerance policy of the recursion.
        regularization
            Relative floor passed to the recursion (not used for the shift itself).

        Returns
        -------
        Factorization
            The factorisation of the (shifted) QP; ``fac.data`` is the shifted QP.

        Raises
        ------
        NumericalError
            When no shift up to ``1e12`` makes the working set's QP strictly convex.

        Notes
        -----
        The first QP of a run tries :math:`\delta = \kappa_- \delta_{last}` (0 when that
        is below :math:`\delta_0`, i.e. the exact Hessian); each failure multiplies
        :math:`\delta` by :math:`\kappa_+` (starting at :math:`\delta_0`).  Cost: one
        backward run O(N (n + m)^3) per trial shift.
        """
        state = self._state(data)
        while True:
            delta = state["delta"]
            model = self.shifted(data)
            try:
                return factorize(model.with_working_set(data.Wc, data.Wb), tolerance,
                                 convexify=False, regularization=regularization,
                                 reuse=True)
            except NumericalError:
                delta = _DELTA_0 if delta == 0.0 else _GROW * delta
                if delta > _DELTA_MAX:
                    raise
                state["delta"] = self.last = delta

    def shifted(self, data: EQPData) -> EQPData:
        r"""The QP ``data`` with its current shift: :math:`\delta = 0` returns ``data``
        itself, else :func:`shifted_hessians` (built once per QP and shift).

        Parameters
        ----------
        data
            The QP (any of its working sets: they share the derived data).  Its shift
            record is made at this call when none of its working sets was factorised
            yet (the shift it starts from).

        Returns
        -------
        EQPData
            The shifted QP (with ``data``'s working sets only when δ = 0: the
            working-set loop sets its own); O(1) after the first call for a shift.
        """
        delta = self._state(data)["delta"]
        if delta == 0.0:
            return data
        return data.cached(("inertia", delta), functools.partial(shifted_hessians, data,
                                                                 delta))

    def _state(self, data: EQPData) -> dict[str, float]:
        """The QP's shift record, made by :meth:`_start` at the first use for the QP."""
        return data.cached(("inertia",), self._start)

    def _start(self) -> dict[str, float]:
        """The shift a new QP starts from (decreased from the last one)."""
        delta = _DECREASE * self.last
        if delta < _DELTA_0:
            delta = 0.0
        self.last = delta
        return {"delta": delta}


@dataclass
class Filter:
    r"""The filter of one SQP run: pairs (violation θ, cost J) no trial may be dominated by.

    Attributes
    ----------
    entries
        The filter's pairs :math:`(\theta_j, J_j)` (already with the margins).
    theta_max
        Upper bound on the violation of an acceptable point (set at the first use).
    theta_min
        Violation below which a descent step must satisfy Armijo's condition on the
        cost (an f-type step; set at the first use).
    """

    entries: list[tuple[float, float]] = field(default_factory=list)
    theta_max: float | None = None
    theta_min: float = np.inf

    def acceptable(self, theta: float, J: float, current: tuple[float, float]) -> bool:
        r"""Whether (θ, J) is acceptable to the filter and to the current point.

        Parameters
        ----------
        theta, J
            Violation and cost of the trial point.
        current
            (θ, J) of the current iterate.

        Returns
        -------
        bool
            :math:`\theta \le \theta_{\max}` and, for every entry, :math:`\theta \le
            (1-\gamma)\theta_j` or :math:`J \le J_j - \gamma\theta`; O(entries).
        """
        if not np.isfinite(theta + J):
            return False
        if self.theta_max is not None and theta > self.theta_max:
            return False
        return all(theta <= (1.0 - _GAMMA) * tj or J <= fj - _GAMMA * theta
                   for tj, fj in (*self.entries, current))

    def add(self, theta: float, J: float) -> None:
        r"""Add the current point (with the margins) after a step that was not f-type.

        Parameters
        ----------
        theta, J
            Violation and cost of the current iterate; the entry is
            :math:`((1-\gamma)\theta, J - \gamma\theta)`.
        """
        self.entries.append(((1.0 - _GAMMA) * theta, J - _GAMMA * theta))


def filter_line_search(
    flt: Filter,
    it: Iterate,
    step: Direction,
    current: tuple[float, float],
    grad: float,
    merit_parts: Callable[[Iterate], tuple[float, float]],
    correction: Callable[[], Direction | None],
) -> tuple[Iterate | None, float, tuple[float, float]]:
    r"""Backtracking filter line search along ``step`` with one second-order correction.

    Parameters
    ----------
    flt
        The run's filter (updated in place).
    it
        The current iterate.
    step
        The QP's primal-dual direction.
    current
        (J, θ) of the current iterate.
    grad
        Directional derivative of the cost along the step, :math:`\nabla J^T p`.
    merit_parts
        ``merit_parts(trial) -> (J, θ)`` of a trial iterate.
    correction
        Called once when the full step is rejected: the second-order-corrected
        direction (:func:`corrected_constants`), or None.

    Returns
    -------
    tuple
        (accepted iterate or None, step length, its (J, θ)).  α = 1 with the corrected
        direction when the correction was accepted.

    Notes
    -----
    Trial lengths 1, 1/2, 1/4, ... down to 1e-12.  A trial is accepted when the filter
    accepts it and, for an f-type step (:math:`\theta_0 \le \theta_{\min}`,
    :math:`\nabla J^T p < 0` and :math:`-\alpha\nabla J^T p > \theta_0^{s_\theta}`), when
    :math:`J \le J_0 + \eta\alpha\nabla J^T p + 10\varepsilon|J_0|` (round-off
    allowance); an accepted step that is not f-type adds the current point to the
    filter.  Cost: one evaluation of the stage values per trial
    and at most one extra QP solve (the correction).
    """
    J0, th0 = current
    if flt.theta_max is None:
        flt.theta_max = max(1.0, _THETA_MAX_FACTOR * th0)
        flt.theta_min = _THETA_MIN_FACTOR * max(1.0, th0)

    def accepts(parts: tuple[float, float], alpha: float) -> bool:
        J, th = parts
        if not flt.acceptable(th, J, (th0, J0)):
            return False
        if (th0 <= flt.theta_min and grad < 0.0
                and alpha * -grad > th0**_S_THETA):  # f-type: Armijo on the cost
            return J <= J0 + ARMIJO * alpha * grad + _ROUNDING * abs(J0)
        flt.add(th0, J0)
        return True

    alpha = 1.0
    parts = (np.inf, np.inf)
    while alpha >= MIN_STEP:
        trial = it.advanced(step, alpha)
        parts = merit_parts(trial)
        if accepts(parts, alpha):
            return trial, alpha, parts
        if alpha == 1.0:
            soc = correction()
            if soc is not None:
                trial = it.advanced(soc, 1.0)
                soc_parts = merit_parts(trial)
                if accepts(soc_parts, 1.0):
                    return trial, 1.0, soc_parts
        alpha *= 0.5
    return None, alpha, parts


def corrected_constants(ocp: OptimalControlProblem, data: EQPData, it: Iterate,
                        step: Direction) -> EQPData:
    r"""The QP ``data`` with the second-order-corrected constants (module docstring).

    Parameters
    ----------
    ocp
        The problem.
    data
        The QP whose solution gave ``step`` (Hessians, Jacobians, working sets kept).
    it
        The iterate the QP was built at.
    step
        The QP step (only ``dx`` and ``du`` are used).

    Returns
    -------
    EQPData
        The same QP with :math:`d + r`, :math:`c + r_c`, :math:`\bar c + r_{\bar c}` (the
        remainders of the dynamics, mixed and state constraint rows at the trial point
        ``x + dx, u + du``); its derived data is rebuilt on first use.

    Notes
    -----
    Cost: one evaluation of the stage values along the trial point, O(N).
    """
    xt, ut = it.x + step.dx, it.u + step.du
    dx, du = step.dx, step.du
    m = ocp.model
    F, _, Cv = m.stage_values(xt[:-1], ut)
    # d(trial) minus its linear prediction f_x dx + f_u du - dx_{k+1}
    lin_d = (np.einsum("kij,kj->ki", data.fx, dx[:-1])
             + np.einsum("kij,kj->ki", data.fu, du) - dx[1:])
    d = (F - xt[1:]) - lin_d
    c, cb = data.c, data.cb
    if ocp.nc:
        c = Cv - (np.einsum("kij,kj->ki", data.Cx, dx[:-1])
                  + np.einsum("kij,kj->ki", data.Cu, du))
    if ocp.ncs:
        cb = data.cb.copy()
        cb[1:] = m.state_values(xt[1:]) - np.einsum("kij,kj->ki", data.Cbx[1:], dx[1:])
    return replace(data, d=d, c=c, cb=cb)


def corrected_direction(ocp: OptimalControlProblem, fac: Factorization | None, it: Iterate,
                        step: Direction, x0: np.ndarray, tolerance: Tolerance,
                        regularization: float) -> Direction | None:
    r"""The second-order-corrected step: the QP of ``fac`` re-solved with
    :func:`corrected_constants`.

    Parameters
    ----------
    ocp
        The problem.
    fac
        The factorisation of the QP's last working set (its ``data`` holds the model
        actually solved); None gives None.
    it
        The iterate the QP was built at.
    step
        The rejected QP step.
    x0
        The problem's initial state (:math:`\delta x_0 = x_0 - x(0)`).
    tolerance
        Tolerance policy of the recursion.
    regularization
        Relative floor of the recursion's convexification.

    Returns
    -------
    Direction or None
        The corrected primal-dual direction from ``it`` (multipliers as increments),
        or None when there is no factorisation or the backward run fails.

    Notes
    -----
    Same Hessians and working set, so :math:`\delta x, \delta u` satisfy
    :math:`\delta x_{k+1} = f_x\delta x_k + f_u\delta u_k + d_k + r_k`.  Cost: one
    evaluation of the stage values, one backward and one forward run,
    O(N (n + m)^3).
    """
    if fac is None:
        return None
    data = corrected_constants(ocp, fac.data, it, step)
    try:
        soc = factorize(data, tolerance, convexify=True, regularization=regularization)
    except NumericalError:
        return None
    sol = soc.forward(x0 - it.x[0])
    return Direction(sol.dx, sol.du, sol.dlam, sol.dmu - it.mu, sol.dmub - it.mub)
