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
shifted working set and multipliers); :class:`~controllers.nmpc.InPASQP` starts from
the shifted solution plus its neighboring-extremal correction and lets the first step
carry the rest of δx0.

Memory: the shifted start of a step and the trial points of the merit line search are
written into the solver's preallocated iterate buffers
(:class:`~controllers.nmpc.engine.workspace.SQPWorkspace`), never into an array of the
stored solution; each result holds its own copies.  A first solve that converges
without a QP (e.g. at a steady state) still leaves the gains of one backward run at its
solution, so the next step gets its NE correction.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from robustsets.errors import (
    InfeasibleError,
    InvalidInputError,
    NotConvergedError,
    NumericalError,
)
from robustsets.tolerance import Tolerance, resolve
from robustsets.validation import check_choice, tolerance_argument

from .. import compiled
from ..problem import Linearization, OptimalControlProblem
from ..result import NMPCResult
from .active_set import QPOptions, QPOutcome, _compiled_qp, solve_qp
from .eqp import EQPData, build_eqp, project_hessians
from .globalization import (
    ARMIJO,
    MIN_STEP,
    Filter,
    InertiaCorrection,
    corrected_direction,
    filter_line_search,
)
from .initialization import INITIALIZATIONS, cold_start
from .iterate import Direction, Iterate
from .kkt import kkt_components, kkt_residual
from .lp import lp_direction
from .multipliers import adjoint_costates
from .recursion import Factorization, StepSolution, factorize
from .restoration import RestorationResult, infeasible_message, restore_feasibility
from .workspace import SQPWorkspace

__all__ = ["ActiveSetSQP", "Iterate", "build_eqp", "project_hessians"]

_CONVEXIFY = ("auto", "reduced", "project", "none", "inertia")
_GLOBALIZATIONS = ("merit", "filter")
_STRATEGIES = ("exchange", "primal")

#: merit line search: halvings before giving up (the Armijo constant and the smallest
#: step length are the globalization module's, shared by both line searches)
_MAX_HALVINGS = 30


def _count(name: str, value: Any) -> int:
    """``value`` as a non-negative int (iteration caps), else InvalidInputError."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InvalidInputError(f"{name} must be a non-negative int, got {value!r}")
    return value


@dataclass(slots=True)
class _Progress:
    """Book-keeping of one :meth:`ActiveSetSQP._run` (times, counters, trace).

    ``timing`` holds the seconds of the evaluations, the QPs and the line searches (one
    clock read before and after each); ``changes`` the working-set changes summed over
    ``trace``."""

    timing: dict[str, float] = field(
        default_factory=lambda: {"evaluate": 0.0, "qp": 0.0, "line_search": 0.0})
    history: list[float] = field(default_factory=list)
    trace: list[tuple[int, int, int, float]] = field(default_factory=list)
    iterations: int = 0
    outer: int = 0
    changes: int = 0
    any_bland: bool = False
    rho: float = 1.0
    # merit parts (J, violation) known at the iterate whose x is ``merit_at``
    merit_at: np.ndarray | None = None
    merit_parts: tuple[float, float] = (np.inf, np.inf)
    # a linearisation at the accepted trial point (computed by the Maratos test)
    cached: Linearization | None = None
    fac: Factorization | None = None
    restorations: int = 0
    restoration_lps: int = 0
    # the filter of globalization="filter" (created at the first line search)
    filter: Filter | None = None


class ActiveSetSQP:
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
        if shift:
            fac = self._last_fac
            gain = (fac.K[-1] if self.shift_feedback and fac is not None
                    and fac.N == self.ocp.N else None)
            last = self._last_iterate
            ws = self._workspace()
            if ws.fits(last):  # written into a buffer that the stored solution does not use
                it = last.shifted_into(self.ocp, gain, self.shift_costates,
                                       ws.free_slot(None, last))
            else:
                it = last.shifted(self.ocp, gain, self.shift_costates)
        else:
            it = self._last_iterate.copy()
        predicted = it.x[0].copy()
        it = self._prepare_step(x0, it, shift)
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
        """The solver's buffers (:class:`~.workspace.SQPWorkspace`) for its problem's
        dimensions, allocated at the first call and again when the dimensions change."""
        ocp = self.ocp
        ws = self._ws
        if ws is not None and self._ws_problem is ocp:  # (a problem's dimensions are fixed)
            return ws
        dims = (ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs)
        if ws is None or ws.dims != dims:
            ws = self._ws = SQPWorkspace.for_dims(*dims)
        self._ws_problem = ocp
        return ws

    # ------------------------------------------------------------------ starts
    def _iterate_from_result(self, res: NMPCResult) -> Iterate:
        x, u = self.ocp.check_trajectory(res.x, res.u)
        return Iterate(x.copy(), u.copy(), res.lam.copy(), res.mu.copy(), res.mubar.copy(),
                       res.active.copy(), res.active_state.copy())

    def _cold_iterate(self, x0: np.ndarray, u_init: Any) -> Iterate:
        ocp = self.ocp
        N, nx = ocp.N, ocp.nx
        start = cold_start(ocp, x0, u_init, initialization=self.initialization, tol=self.tol)
        self._start = start.kind
        it = Iterate(start.x, start.u, np.zeros((N + 1, nx)), np.zeros((N, ocp.nc)),
                     np.zeros((N + 1, ocp.ncs)), np.zeros((N, ocp.nc), bool),
                     np.zeros((N + 1, ocp.ncs), bool))
        if start.kind == "rollout":
            # co-states of the adjoint equations (2.8); a lifted start keeps them zero
            # (the backward pass through f_x^T grows like the rollout, see the module)
            lin = ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub)
            it.lam = adjoint_costates(lin, it.mu, it.mub)
        return it

    def _prepare_step(self, x0: np.ndarray, it: Iterate, shift: bool) -> Iterate:
        """Initial iterate of an MPC step from the (shifted) previous solution."""
        return self._prepare(x0, it)

    def _prepare(self, x0: np.ndarray, it: Iterate) -> Iterate:
        """SQP baseline: roll the (shifted) inputs out from x0, i.e. x(0) = x0, (2.3) holds."""
        x = self.ocp.simulate(x0, it.u)
        if np.isfinite(x).all():
            it.x = x
        else:
            it.x[0] = x0
        return it

    # ------------------------------------------------------------------ merit function
    def _merit_parts(self, it: Iterate, x0: np.ndarray) -> tuple[float, float]:
        """(J, ℓ1 violation) of the merit function; depends on x and u only
        (:meth:`OptimalControlProblem.merit_parts`)."""
        return self.ocp.merit_parts(it.x, it.u, x0)

    def _merit_parts_from(
        self, lin: Linearization, it: Iterate, x0: np.ndarray
    ) -> tuple[float, float]:
        """:meth:`_merit_parts` from the linearisation at the iterate (no evaluation); a
        compiled linearisation carries the sums of its defects and violations."""
        ocp = self.ocp
        J = lin.objective
        sums = lin.extra.get("merit_sums")
        if sums is not None:
            s_defect, s_c, s_cb = sums
            viol = float(np.abs(it.x[0] - x0).sum() + s_defect)
            if ocp.nc:
                viol += s_c
            if ocp.ncs:
                viol += s_cb
        else:
            viol = float(np.abs(it.x[0] - x0).sum() + np.abs(lin.defect).sum())
            if ocp.nc:
                viol += float(np.maximum(lin.C, 0.0).sum())
            if ocp.ncs:
                viol += float(np.maximum(lin.Cb[1:], 0.0).sum())
        if not np.isfinite(J + viol):
            return np.inf, np.inf
        return J, viol

    # ------------------------------------------------------------------ the QP
    def _qp_data(self, lin: Linearization, it: Iterate) -> EQPData:
        """QP data (2.75)/(2.79) whose gradient omits the inequality multipliers.

        H_u and the x-stationarity terms are taken without C_u^T μ, C_x^T μ and
        C̄_x^T μ̄, so the multipliers returned by the recursion are the QP's own (total)
        multipliers of the working set, whatever the working set is; λ stays an
        increment.  The Hessians keep the current multipliers.
        """
        data = build_eqp(lin, it)
        if compiled.enabled():  # the same terms in one kernel call (compiled/qp.py)
            data.hx, data.hu = _compiled_qp().multiplier_gradients(lin, it.mu, it.mub)
            return data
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
        return QPOptions(tol=self.tol, tolerance=self.tolerance, strategy=self.strategy,
                         exchange_limit=self.exchange_limit, multi_add=self.multi_add,
                         multi_drop=self.multi_drop, block_tol=self.block_tol,
                         compiled_exchange=self.convexify in ("auto", "none"),
                         project_on_failure=self.convexify == "auto")

    def _qp(self, lin: Linearization, it: Iterate, x0: np.ndarray, budget: int) -> QPOutcome:
        """The QP (2.75)/(2.79) at one linearisation, by the working-set loop."""
        return solve_qp(self.ocp, lin, it, x0, self._qp_data(lin, it), budget,
                        self._qp_options(), self._factorize)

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

    # ------------------------------------------------------------------ the iteration
    def _linearization(self, it: Iterate, prog: _Progress) -> Linearization:
        """The linearisation at the iterate (the one the line search made, if any)."""
        t0 = time.perf_counter()
        if prog.cached is not None:
            lin, prog.cached = prog.cached, None
        else:
            lin = self.ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub, second_order=False)
        prog.timing["evaluate"] += time.perf_counter() - t0
        return lin

    def _add_violated(self, lin: Linearization, it: Iterate) -> None:
        """Violated non-working constraints join the working set (in place)."""
        tol = self.tol
        if compiled.enabled():  # (the kernel accepts any memory layout)
            _step_kernels().add_violated(lin.C, it.Wc, lin.Cb, it.Wb, tol)
            return
        if self.ocp.nc:
            newc = (lin.C > tol) & ~it.Wc
            if newc.any():
                it.Wc |= newc
        if self.ocp.ncs:
            newb = (lin.Cb > tol) & ~it.Wb
            newb[0] = False
            if newb.any():
                it.Wb |= newb

    def _lp_step(self, lin: Linearization, qp: QPOutcome, it: Iterate, x0: np.ndarray
                 ) -> bool:
        """Appendix A: the LP (A.1) direction for an inconsistent working set, applied
        to ``it`` in place; False when the LP is infeasible."""
        work = qp.work
        step = lp_direction(self.ocp, lin, work, x0, self.lp_trust_region, self.tolerance)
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

    def _line_search(self, lin: Linearization, it: Iterate, step: Direction,
                     x0: np.ndarray, res_now: float, prog: _Progress
                     ) -> tuple[Iterate | None, float]:
        """ℓ1 merit line search along the QP step; returns (accepted iterate, α), or
        (None, α) when no step length decreased the merit function."""
        ocp = self.ocp
        alpha = 1.0
        if not self.line_search:
            return it.advanced(step, alpha), alpha
        if self.globalization == "filter":
            trial, alpha = self._filter_search(lin, it, step, x0, prog)
            if trial is not None:
                return trial, alpha
        J0, viol0 = (prog.merit_parts if prog.merit_at is it.x
                     else self._merit_parts_from(lin, it, x0))
        phi0 = J0 + prog.rho * viol0
        grad = (float((lin.Lx * step.dx[:-1]).sum() + (lin.Lu * step.du).sum())
                + float(lin.Phix @ step.dx[-1]))
        D = grad - prog.rho * viol0  # directional derivative of the merit function
        ws = self._workspace()
        buf = ws.free_slot(it, self._last_iterate) if ws.fits(it) else None
        for ls in range(_MAX_HALVINGS):
            # the trial point x + α δx, ... (written into a buffer when the shapes fit)
            trial = it.advanced(step, alpha) if buf is None else it.advanced_into(
                step, alpha, buf)
            prog.merit_parts = self._merit_parts(trial, x0)
            prog.merit_at = trial.x
            phi = prog.merit_parts[0] + prog.rho * prog.merit_parts[1]
            if np.isfinite(phi) and phi <= phi0 + ARMIJO * alpha * min(D, 0.0):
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

    def _filter_search(self, lin: Linearization, it: Iterate, step: Direction,
                       x0: np.ndarray, prog: _Progress) -> tuple[Iterate | None, float]:
        """globalization="filter": the filter line search with one second-order
        correction (:func:`~.globalization.filter_line_search`); its extra QP solve
        counts in ``iterations``."""
        current = (prog.merit_parts if prog.merit_at is it.x
                   else self._merit_parts_from(lin, it, x0))
        grad = (float((lin.Lx * step.dx[:-1]).sum() + (lin.Lu * step.du).sum())
                + float(lin.Phix @ step.dx[-1]))
        if prog.filter is None:
            prog.filter = Filter()

        def correction() -> Direction | None:
            soc = corrected_direction(self.ocp, prog.fac, it, step, x0, self.tolerance,
                                      self.regularization)
            prog.iterations += int(soc is not None)
            return soc

        trial, alpha, parts = filter_line_search(
            prog.filter, it, step, current, grad, lambda t: self._merit_parts(t, x0),
            correction)
        if trial is not None:
            prog.merit_parts, prog.merit_at = parts, trial.x
        return trial, alpha

    def _restore(self, it: Iterate, x0: np.ndarray, max_iter: int, prog: _Progress
                 ) -> RestorationResult:
        """The feasibility-restoration phase from ``it`` (its LPs count as QP solves)."""
        rest = restore_feasibility(self.ocp, it.x, it.u, x0, tol=self.tol,
                                   max_iter=max(max_iter - prog.iterations, 1),
                                   trust_region=self.lp_trust_region,
                                   stop_when_consistent=True)
        prog.iterations += rest.iterations
        prog.restoration_lps += rest.iterations
        prog.restorations += 1
        self._record(prog, rest.iterations, 0, 0, -2.0)
        return rest

    def _restoration_failure(self, rest: RestorationResult, x0: np.ndarray, max_iter: int
                             ) -> tuple[str, str]:
        """(status, message) of a restoration phase that did not lead back to the SQP."""
        if rest.status == "infeasible":
            return "infeasible", infeasible_message(self.method, self.ocp, rest, x0)
        if rest.status == "max_iter":
            return "max_iter", (
                f"{max_iter} QP solves used, the last {rest.iterations} in the feasibility "
                "restoration, which had not reached a feasible point (largest violation "
                f"{rest.violation.largest:.3g}); pass a larger max_iter or a u_init nearer "
                "a feasible trajectory")
        return "infeasible_linearization", (
            "at a feasible iterate, the active constraints' linearisation leaves no "
            "feasible direction (the LP of Appendix A is infeasible); try another u_init")

    def _qp_direction(self, it: Iterate, qp: QPOutcome) -> tuple[Direction, Direction]:
        """(QP solution, primal-dual direction from the iterate) of a QP outcome."""
        sol = cast(StepSolution, qp.sol)  # "optimal" and "budget" outcomes carry one
        dx, du = qp.point if qp.point is not None else (sol.dx, sol.du)
        full = Direction(dx, du, sol.dlam, sol.dmu, sol.dmub)
        return full, Direction(dx, du, sol.dlam, sol.dmu - it.mu, sol.dmub - it.mub)

    @staticmethod
    def _record(prog: _Progress, solves: int, adds: int, drops: int, alpha: float) -> None:
        """One entry of the trace (QP solves, added, dropped, step length; α = -1 an LP
        step, -2 a restoration phase) and the working-set change count."""
        prog.trace.append((solves, adds, drops, alpha))
        prog.changes += adds + drops

    def _run(self, x0: np.ndarray, it: Iterate, cap: int | None = None) -> NMPCResult:
        """The SQP iteration from ``it`` until ‖Λ‖ <= tol or the cap (see the module)."""
        ocp = self.ocp
        tol = self.tol
        t_start = time.perf_counter()
        max_iter = self.max_iter if cap is None else cap
        prog = _Progress()
        status, message = "max_iter", ""
        lin: Linearization | None = None
        comp: dict[str, float] = {}
        while True:
            lin = self._linearization(it, prog)
            self._add_violated(lin, it)
            comp = kkt_components(lin, it.x, x0, it.mu, it.mub)
            res_now = kkt_residual(comp)
            prog.history.append(res_now)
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
            lam_max, mu_max, mub_max = _multiplier_maxima(it, full)
            new_mult = max(lam_max, mu_max if ocp.nc else 0.0, mub_max if ocp.ncs else 0.0)
            prog.rho = max(prog.rho, 1.5 * new_mult + 1.0)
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
                # the QP's zero multipliers leave the working set exactly
                it.mu = np.where(it.Wc, it.mu, 0.0)
        return self._finish(x0, it, lin, comp if status == "converged" else None, status,
                            message, prog, time.perf_counter() - t_start)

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

    def _finish(self, x0: np.ndarray, it: Iterate, lin: Linearization | None,
                comp: dict[str, float] | None, status: str, message: str, prog: _Progress,
                seconds: float) -> NMPCResult:
        """The result of a run, the stored warm start, and the failure policy."""
        ocp = self.ocp
        if comp is None or lin is None:  # (a converged run has them at its final iterate)
            lin = ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub, second_order=False)
            comp = kkt_components(lin, it.x, x0, it.mu, it.mub)
        fac = prog.fac
        converged = status == "converged"
        res = NMPCResult(
            u=it.u.copy(), x=it.x.copy(), lam=it.lam.copy(), mu=it.mu.copy(),
            mubar=it.mub.copy(), active=it.Wc.copy(), active_state=it.Wb.copy(),
            iterations=prog.iterations, kkt_residual=kkt_residual(comp), kkt_components=comp,
            converged=converged, status=status, message=message, objective=lin.objective,
            seconds=seconds, timing=prog.timing, history=prog.history, x0=x0.copy(),
            method=self.method, gains=fac.gains if fac is not None else None,
        )
        res.extra.update(sqp_iterations=prog.outer, trace=prog.trace,
                         working_set_changes=prog.changes, anti_cycling=prog.any_bland,
                         start=self._start, restorations=prog.restorations,
                         restoration_lps=prog.restoration_lps)
        self.last_result = res
        if converged or not self.raise_on_failure:  # (a raised failure keeps the old one)
            self._last_iterate = it
        # (a step that converged at its warm start solved no QP: the previous gains stay,
        # the best first-order information there is for the next shift; with no previous
        # gains at all -- a first solve that converged at its start -- the backward run at
        # the solution gives them, so the next step gets its NE correction (2.84)-(2.86))
        if not converged:
            self._last_fac = None
        elif fac is not None:
            self._last_fac = fac
        elif self._last_fac is None or self._last_fac.N != ocp.N:
            self._last_fac = self._solution_factorization(lin, it)
        if not converged and self.raise_on_failure:
            if status == "infeasible":
                raise InfeasibleError(message)
            if status == "infeasible_linearization":
                raise InfeasibleError(f"{self.method}: {message}")
            raise NotConvergedError(f"{self.method}: {status}: {message}", last_iterate=res,
                                    diagnostics=res)
        return res


def _multiplier_maxima(it: Iterate, full: Direction) -> tuple[float, float, float]:
    """(max|λ + δλ|, max|μ_QP|, max|μ̄_QP|), the lower bound of the merit penalty; a
    maximum over an empty array is 0 (the caller ignores it then)."""
    lam, dlam, dmu, dmub = it.lam, full.dlam, full.dmu, full.dmub
    if compiled.enabled():
        a, b, c = _step_kernels().abs_maxima(lam, dlam, dmu, dmub)
        return float(a), float(b), float(c)
    return (float(np.abs(lam + dlam).max()),
            float(np.abs(dmu).max()) if dmu.size else 0.0,
            float(np.abs(dmub).max()) if dmub.size else 0.0)


def _step_kernels() -> Any:
    """The compiled step kernels (imported on first use: importing them imports numba)."""
    if not _STEP_KERNELS:
        from ..compiled import step_kernels

        _STEP_KERNELS.append(step_kernels)
    return _STEP_KERNELS[0]


_STEP_KERNELS: list[Any] = []
