r"""The QP subproblem of one SQP linearisation: its data, options and backward run.

At an iterate of :class:`~controllers.nmpc.engine.sqp.ActiveSetSQP` the QP (2.75) (with
the initial defect of (2.79)) is built from the linearisation with a gradient that
omits the inequality multipliers, so that the recursion (2.76)-(2.77) returns the QP's
own multipliers of the working set; it is solved by the working-set loop of
:mod:`~controllers.nmpc.engine.active_set` under the solver's options
(:class:`~controllers.nmpc.engine.active_set.QPOptions`), each working set one backward
run (2.20)-(2.27) under the convexification rule (``convexify``: the exact Hessian,
the reduced shift, the eigenvalue projection of
:func:`~controllers.nmpc.engine.eqp.project_hessians` or the inertia correction of
:mod:`~controllers.nmpc.engine.globalization`).  The QP's solution gives the
primal-dual direction of the line search, and at a converged iterate that solved no QP
one backward run gives the gains the next MPC step uses.

:class:`QPSubproblem` holds these methods as a mixin of ``ActiveSetSQP`` (and so of
:class:`~controllers.nmpc.InPASQP`): it reads the options the solver's constructor sets
and is called from the SQP iteration (``ActiveSetSQP._run``), the result's book-keeping
(:mod:`~controllers.nmpc.engine.outcome`), the benchmarks and the tests.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from robustsets.errors import NumericalError
from robustsets.tolerance import Tolerance

from .. import compiled
from ..problem import Linearization, OptimalControlProblem
from .active_set import QPOptions, QPOutcome, _compiled_qp, solve_qp
from .eqp import EQPData, build_eqp, project_hessians
from .globalization import InertiaCorrection
from .iterate import Direction, Iterate
from .recursion import Factorization, StepSolution, factorize

__all__ = ["QPSubproblem"]


class QPSubproblem:
    """The QP of one linearisation of an SQP solver (a mixin of ActiveSetSQP).

    Its methods read the solver's problem ``ocp`` and options (``tol``, ``tolerance``,
    ``strategy``, ``exchange_limit``, ``multi_add``, ``multi_drop``, ``block_tol``,
    ``convexify``, ``regularization``; see :class:`~controllers.nmpc.ActiveSetSQP`) and
    its inertia-correction state.  Cost of one QP: its working-set solves, each one
    backward and one forward run, O(N (n + m)^3).
    """

    ocp: OptimalControlProblem
    tol: float
    tolerance: Tolerance
    strategy: str
    exchange_limit: int
    multi_add: bool
    multi_drop: bool
    block_tol: float
    convexify: str
    regularization: float
    _inertia: InertiaCorrection

    # ------------------------------------------------------------------ the QP
    def _qp_data(self, lin: Linearization, it: Iterate) -> EQPData:
        """QP data (2.75)/(2.79) whose gradient omits the inequality multipliers.

        H_u and the x-stationarity terms are taken without C_u^T μ, C_x^T μ and
        C̄_x^T μ̄, so the multipliers returned by the recursion are the QP's own (total)
        multipliers of the working set, whatever the working set is; λ stays an
        increment.  The Hessians keep the current multipliers.
        """
        if compiled.enabled():  # the same terms in one kernel call (compiled/qp.py)
            return build_eqp(lin, it, True,
                             _compiled_qp().multiplier_gradients(lin, it.mu, it.mub))
        data = build_eqp(lin, it)
        hu = lin.Hu
        hx = lin.hx
        if self.ocp.nc and it.mu.any():
            hu = hu - np.einsum("kij,ki->kj", lin.Cu, it.mu)
            hx = hx.copy()
            hx[1 : self.ocp.N] -= np.einsum("kij,ki->kj", lin.Cx[1:], it.mu[1:])
        if self.ocp.ncs and it.mub[1:].any():
            hx = hx.copy() if hx is lin.hx else hx
            hx[1:] -= np.einsum("kij,ki->kj", lin.Cbx[1:], it.mub[1:])
        data.hu = hu
        data.hx = hx
        return data

    def _qp_options(self) -> QPOptions:
        # (built again only when one of the attributes it reads changed)
        key = (self.tol, self.tolerance, self.strategy, self.exchange_limit, self.multi_add,
               self.multi_drop, self.block_tol, self.convexify)
        kept = self.__dict__.get("_qp_options_kept")
        if kept is not None and kept[0] == key:
            return kept[1]  # type: ignore[no-any-return]
        opts = QPOptions(tol=self.tol, tolerance=self.tolerance, strategy=self.strategy,
                         exchange_limit=self.exchange_limit, multi_add=self.multi_add,
                         multi_drop=self.multi_drop, block_tol=self.block_tol,
                         compiled_exchange=self.convexify in ("auto", "none", "inertia"),
                         project_on_failure=self.convexify == "auto",
                         shifted=self._inertia_shifted if self.convexify == "inertia" else None)
        self.__dict__["_qp_options_kept"] = (key, opts)
        return opts

    def _qp(self, lin: Linearization, it: Iterate, x0: np.ndarray, budget: int) -> QPOutcome:
        """The QP (2.75)/(2.79) at one linearisation, by the working-set loop."""
        return solve_qp(self.ocp, lin, it, x0, self._qp_data(lin, it), budget,
                        self._qp_options(), self._factorize)

    def _inertia_shifted(self, data: EQPData) -> EQPData:
        """The QP ``data`` with the inertia shift its ``_factorize`` applies now (the
        first call for a QP sets its starting shift, as that call would)."""
        return self._inertia.shifted(data)

    def _factorize(self, data: EQPData, force_project: bool = False
                   ) -> tuple[Factorization, bool]:
        """Backward run under the convexification rule; returns (factorisation, projected)."""
        mode, pol, reg = self.convexify, self.tolerance, self.regularization
        if mode == "inertia":
            return self._inertia.factorize(data, pol, reg), False
        if mode in ("auto", "none") and not force_project:
            try:
                return factorize(data, pol, convexify=False, regularization=reg,
                                 reuse=True), False
            except NumericalError:
                if mode == "none":
                    raise
        if mode == "reduced" and not force_project:
            return factorize(data, pol, convexify=True, regularization=reg, reuse=True), False
        # the projection depends on the Hessians only, the same for every solve of one
        # QP: computed once per QP and kept with the QP's derived data
        proj = data.cached(("projected", reg), lambda: project_hessians(data, reg))
        fac = factorize(proj.with_working_set(data.Wc, data.Wb), pol, convexify=True,
                        regularization=reg, reuse=True)
        return fac, True

    def _qp_direction(self, it: Iterate, qp: QPOutcome) -> tuple[Direction, Direction]:
        """(QP solution, primal-dual direction from the iterate) of a QP outcome."""
        sol = cast(StepSolution, qp.sol)  # "optimal" and "budget" outcomes carry one
        dx, du = qp.point if qp.point is not None else (sol.dx, sol.du)
        full = Direction(dx, du, sol.dlam, sol.dmu, sol.dmub)
        return full, Direction(dx, du, sol.dlam, sol.dmu - it.mu, sol.dmub - it.mub)

    def _solution_factorization(self, lin: Linearization, it: Iterate
                                ) -> Factorization | None:
        r"""The backward run (2.20)-(2.27) at a converged iterate that solved no QP.

        The gains :math:`K^*(k)` (2.47) and :math:`S(k)` of the QP (2.75) at the solution
        with its working set: the neighboring-extremal feedback of Theorem 2.1.2 that the
        next MPC step's shift and NE correction use (section 2.2.3).  None when the
        factorisation fails (a non-convex reduced Hessian under ``convexify="none"``).
        Cost: one backward run, O(N (n + m)^3), paid only when no previous gains exist.
        """
        try:
            return self._factorize(self._qp_data(lin, it))[0]
        except NumericalError:
            return None
