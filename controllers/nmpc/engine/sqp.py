r"""Active-set SQP in closed form (section 2.2.1): the SQP iteration shared by both methods.

Each SQP iteration linearises the problem along the current iterate (one vectorised
pass), solves the QP (2.75) of that linearisation by the working-set loop of
:mod:`~controllers.nmpc.engine.active_set` (every working set one equality-constrained
QP, solved by the recursion (2.76)-(2.77)), and takes the QP step with an
:math:`\ell_1` merit line search (a full step is also accepted when it reduces
:math:`\|\Lambda\|`, the Maratos safeguard).  The loop stops when :math:`\|\Lambda\|`
(2.83, :mod:`~controllers.nmpc.engine.kkt`, absolute max-norm, the same ``tol`` for
every method) is below ``tol``.  ``iterations`` counts QP solves (recursions),
``result.extra["sqp_iterations"]`` the linearisations.

The iterate holds x, u and the multipliers; the QP carries the defects of the dynamics
and of the working constraints, so steps from infeasible points (e.g. the InPA-SQP
start with :math:`\delta x_0 = x_0 - x(0) \neq 0`, (2.79)) are the same recursion.  A
working set whose linearisation is inconsistent
(:math:`\hat C_x(0)\delta x_0 \neq -\hat c(0)`, Appendix A) is handled by the LP (A.1);
when that LP is infeasible too, by the feasibility-restoration phase of
:mod:`~controllers.nmpc.engine.restoration`.  Cold starts follow the rule of
:mod:`~controllers.nmpc.engine.initialization`.

:class:`ActiveSetSQP` starts an MPC step from the shifted previous solution rolled out
from the measured state (the thesis's SQP baseline, "x0 - x(0) = 0, H_u ≠ 0", with the
shifted working set and multipliers), unless that rollout has the higher ℓ1 merit than
the shifted states with x(0) = x0 -- on an unstable plant it can diverge -- which it
then keeps (:func:`.mpc_start.rollout`); :class:`~controllers.nmpc.InPASQP` starts from
the shifted solution plus its neighboring-extremal correction and lets the first step
carry the rest of δx0.

Memory: the shifted start of a step and the trial points of the merit line search are
written into the solver's preallocated iterate buffers
(:class:`~controllers.nmpc.engine.workspace.SQPWorkspace`), never into an array of the
stored solution; each result holds its own copies.  A first solve that converges
without a QP (e.g. at a steady state) still leaves the gains of one backward run at its
solution, so the next step gets its NE correction.

Modules by role: this one holds the solver (options, ``solve``/``step``, the iteration
``_run``); the QP of one linearisation (its data, the options of the working-set loop,
the backward run under the convexification rule) is the mixin
:class:`~controllers.nmpc.engine.subproblem.QPSubproblem`, the starts and the MPC shift
are in :mod:`~controllers.nmpc.engine.mpc_start`, the merit and filter line searches in
:mod:`~controllers.nmpc.engine.line_search`, the LP step and the restoration phase in
:mod:`~controllers.nmpc.engine.fallbacks`, the run's book-keeping in
:mod:`~controllers.nmpc.engine.progress` and its result in
:mod:`~controllers.nmpc.engine.outcome` (the methods of the class call them).
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np

from robustsets.errors import InvalidInputError
from robustsets.tolerance import Tolerance, resolve
from robustsets.validation import check_choice, tolerance_argument

from .. import compiled
from ..problem import Linearization, OptimalControlProblem, finite_merit_parts
from ..result import NMPCResult
from .active_set import QPOutcome
from .eqp import build_eqp, project_hessians
from .fallbacks import lp_step, restoration_failure, restore
from .globalization import InertiaCorrection
from .initialization import INITIALIZATIONS
from .iterate import Direction, Iterate
from .kkt import RESIDUAL, kkt_test
from .line_search import (
    drop_inactive_multipliers,
    exact_penalty,
    filter_search,
    merit_line_search,
    multiplier_maxima,
)
from .mpc_start import (
    cold_iterate,
    result_iterate,
    rollout,
    shifted_start,
    solver_workspace,
)
from .outcome import finish_run
from .progress import Progress, record
from .recursion import Factorization
from .restoration import RestorationResult
from .subproblem import QPSubproblem
from .workspace import SQPWorkspace

__all__ = ["ActiveSetSQP", "Iterate", "build_eqp", "project_hessians"]

_CONVEXIFY = ("auto", "reduced", "project", "none", "inertia")
_GLOBALIZATIONS = ("merit", "filter")
_STRATEGIES = ("exchange", "primal")

def _count(name: str, value: Any) -> int:
    """``value`` as a non-negative int (iteration caps), else InvalidInputError."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InvalidInputError(f"{name} must be a non-negative int, got {value!r}")
    return value


class ActiveSetSQP(QPSubproblem):
    r"""Active-set SQP with the closed-form QP solution (2.74)-(2.78).

    Parameters
    ----------
    ocp
        The problem.
    tol
        Stopping tolerance on ‖Λ‖_∞ (2.83); default ``tolerance.kkt``.
    max_iter
        Iteration cap: QP solves (recursions) per call, summed over the SQP
        iterations.  A warm MPC step needs a few; a cold start of a problem with many
        switching bounds (the ship at N = 140: about 1000) needs many more.
    tolerance
        :class:`~robustsets.tolerance.Tolerance` (rank decisions, feasibility).
    line_search
        Safeguard steps with the ℓ1 merit line search (default True).
    convexify
        Hessian convexification rule for non-convex problems:

        ``"auto"`` (default): use the exact Hessian of the Lagrangian whenever the QP is
        strictly convex on its feasible set (every reduced :math:`Z_{uu}(k) \succ 0`, the
        condition of Theorem 2.1.1 -- always true near a solution satisfying it, so the
        local convergence stays quadratic); otherwise replace every stage Hessian
        :math:`[H_{xx}, H_{xu}; H_{ux}, H_{uu}]` and :math:`S(N)` by its eigenvalue
        projection onto :math:`\succeq \delta I` with
        :math:`\delta = \text{regularization}\cdot\max(1, \|H\|)`.
        ``"reduced"``: shift only the failing reduced :math:`Z_{uu}(k)` by
        :math:`\tau_k I` (:func:`~controllers.nmpc.engine.recursion.factorize`).
        ``"project"``: always project.  ``"none"``: raise on a non-convex QP.
        ``"inertia"``: exact Hessian while the QP is strictly convex, otherwise every
        stage Hessian and :math:`S(N)` shifted by the smallest :math:`\delta I` of a
        growing sequence that makes it so, :math:`\delta` decreasing from QP to QP
        (inertia correction, :mod:`~controllers.nmpc.engine.globalization`).
    regularization
        Relative floor δ of the convexification.
    raise_on_failure
        Raise :class:`~robustsets.errors.NotConvergedError` (or
        :class:`~robustsets.errors.InfeasibleError`) instead of returning an
        unconverged result (default True: never a silently wrong control).
    lp_trust_region
        Box half-width of the LP (A.1) direction.
    multi_add
        Primal phase: add every non-working constraint whose ratio (2.78) is within
        ``block_tol`` of the step length at once (default True); False: only the first.
    multi_drop
        Primal phase: at a full step drop every working constraint with a negative
        multiplier at once (default True); False: only the most negative one (2.2.1).
    block_tol
        Relative tolerance deciding which ratios are "reached" at the same step length.
    strategy
        ``"exchange"`` (default): start each QP with primal-dual exchanges (every
        violated constraint in, every negative multiplier out, per solve), then the
        primal phase; ``"primal"``: the primal phase only (the method of 2.2.1).
    exchange_limit
        Solves spent in the exchange phase of one QP before the primal phase takes over.
    initialization
        Cold-start rule (:mod:`~controllers.nmpc.engine.initialization`): ``"auto"``
        (default) rolls ``u_init`` out from x0 unless the rollout grows so much that its
        rounding error would exceed ``tol`` in the QP data (unstable plants, long
        horizons), and then lifts: every node state starts at x0, the co-states at
        zero, the defects go to the first QP; ``"rollout"`` or ``"lifted"`` force one
        rule.  ``result.extra["start"]`` says which start was used (``"warm"`` for warm
        starts and MPC steps).
    globalization
        Step acceptance of the line search: ``"merit"`` (default) the :math:`\ell_1`
        merit function with the Maratos safeguard; ``"filter"`` a filter line search on
        (violation, cost) with one second-order correction of a rejected full step
        (:mod:`~controllers.nmpc.engine.globalization`; the ℓ1 merit search is the
        fallback when no trial is acceptable to the filter).
    tol_policy
        Deprecated spelling of ``tolerance`` (warns with DeprecationWarning).

    Raises
    ------
    InvalidInputError
        When ``ocp`` is not an OptimalControlProblem, ``tol`` is not positive, a cap is
        not a non-negative int, or ``convexify``/``strategy``/``globalization`` is not one
        of its options.

    Notes
    -----
    Inconsistent linearisations: when the working set's linearisation has no solution
    and the LP (A.1) is infeasible too, the solver enters the feasibility-restoration
    phase of :mod:`~controllers.nmpc.engine.restoration` (an elastic ℓ1 phase of the
    Sℓ1QP kind), leaves it when the iterate is feasible, and ends with status
    ``"infeasible"`` (:class:`~robustsets.errors.InfeasibleError`) when the violation
    reaches a local minimum above ``tol``.  Its LPs count as QP solves in
    ``iterations``; ``result.extra["restorations"]`` counts the phases and
    ``result.extra["restoration_lps"]`` their LPs.

    Anti-cycling: a working set met twice within one QP ends the exchange phase, and in
    the primal phase switches the rest of that QP to Bland's rule (one change per
    solve, the first blocking constraint / negative multiplier in stage order), so the
    loop is finite for the (convexified, strictly convex) QP.  ``result.extra`` holds
    ``sqp_iterations``, the per-SQP-iteration ``trace`` ``(QP solves, added, dropped,
    step length)``, ``working_set_changes`` and ``anti_cycling`` (the rule engaged).

    Cost per iteration: O(N (n + m)^3) for the recursion plus one vectorised evaluation
    of the derivatives; memory O(N (n + m)^2).
    """

    method = "sqp"
    #: MPC shift: append the last stage with its feedback gain (see Iterate.shifted)
    shift_feedback: bool = True
    #: MPC shift: terminal co-state of (2.8) at the new end point (see Iterate.shifted)
    shift_costates: bool = True

    def __init__(
        self,
        ocp: OptimalControlProblem,
        tol: float | None = None,
        *,
        max_iter: int = 100,
        tolerance: Tolerance | None = None,
        line_search: bool = True,
        convexify: str = "auto",
        regularization: float = 1e-8,
        raise_on_failure: bool = True,
        lp_trust_region: float = 1.0,
        multi_add: bool = True,
        multi_drop: bool = True,
        block_tol: float = 1e-8,
        strategy: str = "exchange",
        exchange_limit: int = 100,
        initialization: str = "auto",
        globalization: str = "merit",
        tol_policy: Tolerance | None = None,
    ):
        where = type(self).__name__
        if not isinstance(ocp, OptimalControlProblem):
            raise InvalidInputError(
                f"ocp must be an OptimalControlProblem, got {type(ocp).__name__}"
            )
        self.ocp = ocp
        self.tolerance = resolve(tolerance_argument(where, tolerance, tol_policy=tol_policy))
        self.tol = float(self.tolerance.kkt if tol is None else tol)
        if not (np.isfinite(self.tol) and self.tol > 0):
            raise InvalidInputError(f"tol must be positive, got {tol!r}")
        self.max_iter = _count("max_iter", max_iter)
        self.line_search = line_search
        self.convexify = check_choice("convexify", convexify, _CONVEXIFY, where=where)
        self.regularization = float(regularization)
        self.raise_on_failure = raise_on_failure
        self.lp_trust_region = float(lp_trust_region)
        self.multi_add = bool(multi_add)
        self.multi_drop = bool(multi_drop)
        self.block_tol = float(block_tol)
        self.strategy = check_choice("strategy", strategy, _STRATEGIES, where=where)
        self.exchange_limit = _count("exchange_limit", exchange_limit)
        self.initialization = check_choice("initialization", initialization,
                                           INITIALIZATIONS, where=where)
        self.globalization = check_choice("globalization", globalization, _GLOBALIZATIONS,
                                          where=where)
        self._inertia = InertiaCorrection()
        self._start = "warm"
        self.last_result: NMPCResult | None = None
        self._last_iterate: Iterate | None = None
        self._last_fac: Factorization | None = None
        self._ws: SQPWorkspace | None = None
        self._ws_problem: OptimalControlProblem | None = None

    @property
    def tol_policy(self) -> Tolerance:
        """Deprecated alias of :attr:`tolerance` (warns with DeprecationWarning)."""
        warnings.warn(f"{type(self).__name__}.tol_policy is deprecated; use .tolerance",
                      DeprecationWarning, stacklevel=2)
        return self.tolerance

    # ------------------------------------------------------------------ public API
    @compiled.pinned
    def solve(
        self,
        x0: Any,
        warm_start: NMPCResult | None = None,
        *,
        u_init: Any = None,
        max_iter: int | None = None,
    ) -> NMPCResult:
        """Solve P(x0) (2.1).

        Parameters
        ----------
        x0
            Initial state, shape (nx,).
        warm_start
            A previous result of the same problem (not shifted).
        u_init
            Initial input sequence (N, nu) for a cold start (default zeros).
        max_iter
            QP-solve cap for this call only (default: the solver's ``max_iter``); e.g. a
            larger one for the off-line k = 0 solve of an MPC loop.

        Returns
        -------
        NMPCResult
            The solution; ``status`` says how the iteration ended.

        Raises
        ------
        InvalidInputError
            On a bad ``x0``, ``u_init`` or ``max_iter``.
        NotConvergedError
            When the iteration does not converge and ``raise_on_failure`` is set.
        InfeasibleError
            When no feasible point is found: the feasibility restoration ends at a local
            minimum of the constraint violation (and ``raise_on_failure`` is set).

        Notes
        -----
        Cost: O(N (n + m)^3) per QP solve (the recursion), plus one vectorised
        linearisation per SQP iteration.
        """
        x0 = self.ocp.check_state(x0, "x0")
        cap = self.max_iter if max_iter is None else _count("max_iter", max_iter)
        self._start = "warm"
        if warm_start is not None:
            it = self._iterate_from_result(warm_start)
            it = self._prepare(x0, it)
        else:
            it = self._cold_iterate(x0, u_init)
        return self._run(x0, it, cap)

    @compiled.pinned
    def step(self, x_measured: Any, *, shift: bool = True) -> NMPCResult:
        """One MPC step (2.84)-(2.86): warm start from the previous solution.

        Parameters
        ----------
        x_measured
            The measured state, shape (nx,).
        shift
            Shift the previous solution by one stage (False: re-solve from it as it is).

        Returns
        -------
        NMPCResult
            The solution; ``predicted_x0`` is the first state of the (shifted) previous
            solution x̂ and ``dx0`` = x_measured - x̂.  Without a previous solution this
            is :meth:`solve`.

        Raises
        ------
        InvalidInputError
            On a bad ``x_measured``.
        NotConvergedError
            As :meth:`solve`.

        Notes
        -----
        Cost: as :meth:`solve`; a warm step typically makes one to three QP solves.
        """
        x0 = self.ocp.check_state(x_measured, "x_measured")
        if self._last_iterate is None:
            return self.solve(x0)
        self._start = "warm"
        it, predicted = self._start_step(x0, self._last_iterate, shift)
        res = self._run(x0, it)
        res.predicted_x0 = predicted
        res.dx0 = x0 - predicted
        return res

    def reset(self) -> None:
        """Forget the stored solution (the next :meth:`step` solves from scratch)."""
        self.last_result = None
        self._last_iterate = None
        self._last_fac = None
        self._inertia = InertiaCorrection()
        self._ws = None

    def _workspace(self) -> SQPWorkspace:
        """The solver's buffers for its problem's dimensions
        (:func:`.mpc_start.solver_workspace`; its O(1) case, the same problem, inline)."""
        ws = self._ws
        if ws is not None and self._ws_problem is self.ocp:
            return ws
        return solver_workspace(self)

    # ------------------------------------------------------------------ starts
    def _iterate_from_result(self, res: NMPCResult) -> Iterate:
        """A warm start's iterate (:func:`.mpc_start.result_iterate`)."""
        return result_iterate(self.ocp, res)

    def _cold_iterate(self, x0: np.ndarray, u_init: Any) -> Iterate:
        """A cold start's iterate (:func:`.mpc_start.cold_iterate`); sets ``_start``."""
        it, self._start = cold_iterate(self, x0, u_init)
        return it

    def _start_step(self, x0: np.ndarray, last: Iterate, shift: bool
                    ) -> tuple[Iterate, np.ndarray]:
        """(initial iterate, predicted x̂(0)) of an MPC step from the stored solution
        ``last``: shifted (:mod:`.mpc_start`) or as it is, then :meth:`_prepare_step`."""
        it = shifted_start(self, last) if shift else last.copy()
        predicted = it.x[0].copy()
        return self._prepare_step(x0, it, shift), predicted

    def _prepare_step(self, x0: np.ndarray, it: Iterate, shift: bool) -> Iterate:
        """Initial iterate of an MPC step from the (shifted) previous solution."""
        return self._prepare(x0, it)

    def _prepare(self, x0: np.ndarray, it: Iterate) -> Iterate:
        """SQP baseline: the (shifted) inputs rolled out from x0, or the shifted states
        when that rollout has the higher merit (:func:`.mpc_start.rollout`)."""
        return rollout(self.ocp, x0, it)

    # ------------------------------------------------------------------ merit function
    def _merit_parts(self, it: Iterate, x0: np.ndarray) -> tuple[float, float]:
        """(J, ℓ1 violation) of the merit function; depends on x and u only
        (:meth:`OptimalControlProblem.merit_parts`)."""
        return self.ocp.merit_parts(it.x, it.u, x0)

    def _merit_parts_from(
        self, lin: Linearization, it: Iterate, x0: np.ndarray,
        initial_l1: float | None = None,
    ) -> tuple[float, float]:
        """:meth:`_merit_parts` from the linearisation at the iterate (no evaluation); a
        compiled linearisation carries the sums of its defects and violations, and
        ``initial_l1``, when given, is ``np.abs(it.x[0] - x0).sum()`` (the KKT test's)."""
        ocp = self.ocp
        J = lin.objective
        if initial_l1 is None:
            initial_l1 = np.abs(it.x[0] - x0).sum()
        sums = lin.extra.get("merit_sums")
        if sums is not None:
            s_defect, s_c, s_cb = sums
            viol = float(initial_l1 + s_defect)
            if ocp.nc:
                viol += s_c
            if ocp.ncs:
                viol += s_cb
        else:
            viol = float(initial_l1 + np.abs(lin.defect).sum())
            if ocp.nc:
                viol += float(np.maximum(lin.C, 0.0).sum())
            if ocp.ncs:
                viol += float(np.maximum(lin.Cb[1:], 0.0).sum())
        return finite_merit_parts(J, viol)

    # ------------------------------------------------------------------ the iteration
    def _linearization(self, it: Iterate, prog: Progress) -> Linearization:
        """The linearisation at the iterate (the one the line search made, if any)."""
        t0 = time.perf_counter()
        if prog.cached is not None:
            lin, prog.cached = prog.cached, None
        else:
            lin = self.ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub, second_order=False)
        prog.timing["evaluate"] += time.perf_counter() - t0
        return lin

    def _lp_step(self, lin: Linearization, qp: QPOutcome, it: Iterate, x0: np.ndarray
                 ) -> bool:
        """Appendix A's LP step, in place; False when the LP is infeasible
        (:func:`.fallbacks.lp_step`)."""
        return lp_step(self, lin, qp, it, x0)

    def _line_search(self, lin: Linearization, it: Iterate, step: Direction,
                     x0: np.ndarray, res_now: float, prog: Progress
                     ) -> tuple[Iterate | None, float]:
        """ℓ1 merit line search along the QP step (:func:`.line_search.merit_line_search`)."""
        return merit_line_search(self, lin, it, step, x0, res_now, prog)

    def _filter_search(self, lin: Linearization, it: Iterate, step: Direction,
                       x0: np.ndarray, prog: Progress) -> tuple[Iterate | None, float]:
        """globalization="filter" (:func:`.line_search.filter_search`)."""
        return filter_search(self, lin, it, step, x0, prog)

    def _restore(self, it: Iterate, x0: np.ndarray, max_iter: int, prog: Progress
                 ) -> RestorationResult:
        """The feasibility-restoration phase from ``it`` (:func:`.fallbacks.restore`)."""
        return restore(self, it, x0, max_iter, prog)

    def _restoration_failure(self, rest: RestorationResult, x0: np.ndarray, max_iter: int
                             ) -> tuple[str, str]:
        """(status, message) of a failed restoration (:func:`.fallbacks.restoration_failure`)."""
        return restoration_failure(self, rest, x0, max_iter)

    #: one entry of the trace and the working-set change count (:func:`.progress.record`)
    _record = staticmethod(record)

    def _run(self, x0: np.ndarray, it: Iterate, cap: int | None = None) -> NMPCResult:
        """The SQP iteration from ``it`` until ‖Λ‖ <= tol or the cap (see the module)."""
        ocp = self.ocp
        tol = self.tol
        t_start = time.perf_counter()
        max_iter = self.max_iter if cap is None else cap
        prog = Progress()
        status, message = "max_iter", ""
        lin: Linearization | None = None
        test = None
        # (the iterate's arrays are the solver's own, C-contiguous, and so is this x0)
        x0c = x0 if x0.flags.c_contiguous else np.ascontiguousarray(x0)
        while True:
            lin = self._linearization(it, prog)
            # violated constraints join the working set, then the KKT test (one pass)
            test = kkt_test(lin, it.x, x0c, it.mu, it.mub, it.Wc, it.Wb, tol,
                            own_arrays=True)
            res_now = test.item(RESIDUAL)
            prog.history.append(res_now)
            prog.test, prog.test_at = test, it.x
            if not math.isfinite(res_now):
                status, message = "numerical_error", "non-finite values along the iterate"
                break
            if res_now <= tol:
                status, message = "converged", f"||Lambda|| = {res_now:.3e} <= tol = {tol:.1e}"
                break
            if prog.iterations >= max_iter:
                message = f"{max_iter} QP solves, ||Lambda|| = {res_now:.3e} > tol"
                break
            prog.outer += 1
            t0 = time.perf_counter()
            qp = self._qp(lin, it, x0, max_iter - prog.iterations)
            prog.timing["qp"] += time.perf_counter() - t0
            prog.iterations += qp.solves
            prog.any_bland = prog.any_bland or qp.bland
            if qp.status == "numerical_error":
                status, message = "numerical_error", qp.message
                break
            if qp.status == "degenerate":
                if self._lp_step(lin, qp, it, x0):
                    self._record(prog, qp.solves, qp.adds, qp.drops, -1.0)
                    continue
                # no direction meets every linearised constraint: restoration phase
                rest = self._restore(it, x0, max_iter, prog)
                if rest.status in ("feasible", "consistent") and rest.iterations:
                    it = Iterate(rest.x, rest.u, it.lam, np.zeros_like(it.mu),
                                 np.zeros_like(it.mub), np.zeros_like(it.Wc),
                                 np.zeros_like(it.Wb))
                    continue
                status, message = self._restoration_failure(rest, x0, max_iter)
                if rest.status != "feasible":
                    it.x, it.u = rest.x, rest.u
                break
            prog.fac = qp.fac
            full, step = self._qp_direction(it, qp)
            it = Iterate(it.x, it.u, it.lam, it.mu, it.mub, qp.work.Wc, qp.work.Wb)
            # penalty parameter of the merit function above the new multipliers
            lam_max, mu_max, mub_max = multiplier_maxima(it, full)
            new_mult = max(lam_max, mu_max if ocp.nc else 0.0, mub_max if ocp.ncs else 0.0)
            prog.rho = max(prog.rho, exact_penalty(new_mult))
            t0 = time.perf_counter()
            trial, alpha = self._line_search(lin, it, step, x0, res_now, prog)
            prog.timing["line_search"] += time.perf_counter() - t0
            self._record(prog, qp.solves, qp.adds, qp.drops, alpha)
            if trial is None:
                status = "line_search_failed"
                message = f"no step decreased the merit function (||Lambda|| = {res_now:.3e})"
                break
            it = trial
            if alpha == 1.0 and ocp.nc:
                # the QP's zero multipliers leave the working set exactly; in place when
                # nothing else holds μ: the merit search's trial (a workspace buffer or
                # fresh arrays) without a Maratos linearisation, which holds it
                drop_inactive_multipliers(it, prog.cached is None and
                                          self.globalization == "merit")
        return self._finish(x0, it, lin, test if status == "converged" else None, status,
                            message, prog, time.perf_counter() - t_start)

    def _finish(self, x0: np.ndarray, it: Iterate, lin: Linearization | None,
                test: np.ndarray | None, status: str, message: str, prog: Progress,
                seconds: float) -> NMPCResult:
        """The result of a run, the stored warm start, and the failure policy
        (:func:`.outcome.finish_run`)."""
        return finish_run(self, x0, it, lin, test, status, message, prog, seconds)
