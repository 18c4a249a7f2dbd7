"""The working-set loop that solves one QP (2.75)/(2.79) of an SQP iteration (2.2.1).

Every working set is one equality-constrained QP, solved by the recursion
(2.76)-(2.77) (:mod:`~controllers.nmpc.engine.recursion`).  The loop has two phases:

1. exchange phase: at the solution of the working set, every violated linearised
   constraint joins and every negative multiplier leaves at once (a primal-dual
   active-set step); it ends at a KKT point of the QP, or when a working set repeats
   or ``exchange_limit`` solves are used;
2. primal phase (the method of 2.2.1): from the QP point 0 move towards the working
   set's solution up to the blocking constraints (ratio test (2.78)) -- all that are
   reached at the same step length join --, and at a full step drop the negative
   multipliers (all of them, or the most negative one); a repeated working set
   switches to Bland's rule (one change per solve, first stage first), which makes
   the loop finite.

It ends when no multiplier is negative (the QP is solved), when the budget of solves
is used, or when the working set's linearisation is inconsistent (Appendix A: the
caller then takes the LP (A.1)).

With the compiled kernels on (and a convexification rule that first tries the QP as it
is), the solves of both phases run on the compiled stage kernels
(:mod:`controllers.nmpc.compiled.qp`): the exchange phase with its exchange kernel, the
primal phase with this module's step after each solve (:func:`_primal_update`, the same
code for both paths); the loops below stay the definition and take over at any working
set the kernels hand back.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustsets.errors import NumericalError
from robustsets.tolerance import Tolerance

from .. import compiled
from ..problem import Linearization, OptimalControlProblem
from .eqp import EQPData
from .iterate import Iterate
from .recursion import Factorization, StepSolution

__all__ = ["QPOptions", "QPOutcome", "solve_qp", "first_only"]

#: factorize(data, force_project) -> (factorization, projected): one backward run
_Factorize = Callable[[EQPData, bool], tuple[Factorization, bool]]


@dataclass(frozen=True)
class QPOptions:
    """The options of the working-set loop (see :class:`~controllers.nmpc.ActiveSetSQP`).

    Attributes
    ----------
    tol
        Multiplier and feasibility threshold of the loop (the solver's ``tol``).
    tolerance
        Tolerance policy (``zero`` for the ratio test, ``feasibility``).
    strategy
        ``"exchange"`` or ``"primal"``.
    exchange_limit
        Solves spent in the exchange phase before the primal phase takes over.
    multi_add, multi_drop
        Add (drop) every blocking constraint (negative multiplier) at once.
    block_tol
        Relative tolerance deciding which ratios are reached at the same step length.
    compiled_exchange
        The exchange phase may run in the compiled kernel
        (:func:`~controllers.nmpc.compiled.qp.compiled_exchange`), and the primal
        phase's solves on the compiled stage kernels, when the compiled path is on.
        Only valid when ``factorize`` first tries each working set without
        convexification (the SQP's ``"auto"`` and ``"none"`` rules), or with the shift
        ``shifted`` gives (``"inertia"``): the kernels hand every Z_uu that is not
        positive definite back to this loop.
    project_on_failure
        What ``factorize`` does when the QP as it is fails (with ``compiled_exchange``):
        True -- it projects the Hessians (``"auto"``), so after the kernel found a Z_uu
        that is not positive definite the loop asks for the projection at once; False
        -- it raises (``"none"``), so the exchange phase ends there, as the loop's own
        failed solve would end it.  Not read when ``shifted`` is given.
    shifted
        For a ``factorize`` that shifts the Hessians of a QP until the working set's
        QP is convex and keeps the shift for the QP's later solves (the ``"inertia"``
        rule): ``shifted(base)`` is the QP ``base`` with the shift ``factorize`` applies
        now (``base`` itself without one; the first call for a QP sets its starting
        shift, as ``factorize``'s first call would).  The compiled solves solve that QP,
        and a Z_uu they find not positive definite goes to this loop's ``factorize``
        (which shifts further) instead of ending the phase.  None: ``factorize`` keeps
        no such state.
    """

    tol: float
    tolerance: Tolerance
    strategy: str = "exchange"
    exchange_limit: int = 100
    multi_add: bool = True
    multi_drop: bool = True
    block_tol: float = 1e-8
    compiled_exchange: bool = False
    project_on_failure: bool = True
    shifted: Callable[[EQPData], EQPData] | None = None

    def current(self, base: EQPData) -> EQPData:
        """The QP the compiled solves take for ``base`` now.

        Parameters
        ----------
        base
            The QP (any working set of it).

        Returns
        -------
        EQPData
            ``shifted(base)``, or ``base`` without ``shifted``; O(1) (the shifted QP
            is built once per QP and shift).
        """
        return base if self.shifted is None else self.shifted(base)


@dataclass
class QPOutcome:
    """What the working-set loop did.

    Attributes
    ----------
    status
        ``"optimal"`` (no negative multiplier at the working set's solution),
        ``"budget"`` (the solves ran out; ``point`` is the last QP point),
        ``"degenerate"`` (inconsistent linearisation, Appendix A) or
        ``"numerical_error"`` (``message`` says why).
    solves
        Number of equality-constrained solves (recursions).
    work
        The iterate with the final working sets.
    sol, fac
        The last solution and factorisation (None when none was computed).
    adds, drops
        Working-set changes.
    bland
        True when Bland's anti-cycling rule was engaged.
    point
        For ``"budget"``: the QP point (δx, δu) reached.
    message
        Reason of a ``"numerical_error"``.
    """

    status: str
    solves: int
    work: Iterate
    sol: StepSolution | None = None
    fac: Factorization | None = None
    adds: int = 0
    drops: int = 0
    bland: bool = False
    point: tuple[np.ndarray, np.ndarray] | None = None
    message: str = ""


@dataclass
class _Loop:
    """State of one working-set loop (working sets, counters, visited sets)."""

    Wc: np.ndarray
    Wb: np.ndarray
    work: Iterate
    seen: set[bytes] = field(default_factory=set)
    solves: int = 0
    adds: int = 0
    drops: int = 0
    bland: bool = False
    force_project: bool = False
    start: tuple[np.ndarray, np.ndarray] | None = None  # the working sets given

    def key(self) -> bytes:
        return self.Wc.tobytes() + self.Wb.tobytes()

    def outcome(self, status: str, **kw: object) -> QPOutcome:
        return QPOutcome(status=status, solves=self.solves, work=self.work, adds=self.adds,
                         drops=self.drops, bland=self.bland, **kw)  # type: ignore[arg-type]


def solve_qp(
    ocp: OptimalControlProblem,
    lin: Linearization,
    it: Iterate,
    x0: np.ndarray,
    base: EQPData,
    budget: int,
    options: QPOptions,
    factorize: _Factorize,
) -> QPOutcome:
    """Active-set solution of the QP (2.75)/(2.79) at one linearisation.

    Parameters
    ----------
    ocp
        The problem.
    lin
        Linearisation at the iterate.
    it
        The iterate; its working sets are the start (not changed).
    x0
        Initial state of the problem (δx0 = x0 - x(0)).
    base
        The QP data at ``lin`` (its working sets are replaced per solve).
    budget
        Largest number of solves.
    options
        The loop's options.
    factorize
        ``factorize(data, force_project) -> (factorization, projected)``: the backward
        run of one working set under the solver's convexification rule, and whether it
        projected the Hessians (the rest of the loop then projects too); raises
        NumericalError when it fails.

    Returns
    -------
    QPOutcome
        What happened, with the last solution.

    Notes
    -----
    Each solve costs one backward run, O(N (n + m)^3), and one forward run; the ratio
    tests (2.78) and multiplier checks are O(N (n + m) (nc + ncs)).
    """
    Wc, Wb = it.Wc.copy(), it.Wb.copy()
    # (the given working sets are not changed while the loop runs: no copy for the start)
    loop = _Loop(Wc, Wb, Iterate(it.x, it.u, it.lam, it.mu, it.mub, Wc, Wb),
                 start=(it.Wc, it.Wb))
    dx0 = x0 - it.x[0]
    if options.strategy != "exchange":
        loop.seen.add(loop.key())
    else:
        done = _exchange_phase(ocp, lin, dx0, base, budget, options, factorize, loop)
        if done is not None:
            return done
    return _primal_phase(ocp, lin, dx0, base, budget, options, factorize, loop)


def _exchange_phase(
    ocp: OptimalControlProblem, lin: Linearization, dx0: np.ndarray, base: EQPData,
    budget: int, options: QPOptions, factorize: _Factorize,
    loop: _Loop,
) -> QPOutcome | None:
    """Primal-dual exchanges: every violated constraint in, every negative multiplier
    out, at once.  Returns the outcome at a KKT point of the QP, else None (a working
    set repeated, the phase is too long, or a solve failed): the primal phase then
    restarts from the QP point 0 with the constraints active there."""
    tol = options.tol
    feas = max(tol, options.tolerance.feasibility)
    Wc, Wb = loop.Wc, loop.Wb
    limit = min(budget - 1, options.exchange_limit)
    ended = False
    # (N > 0 and nu > 0 read from the shapes: EQPData.N and .nu)
    kernels = (options.compiled_exchange and base.fx.shape[0] > 0 and base.fu.shape[2] > 0
               and compiled.enabled() and loop.solves < limit and not loop.force_project)
    if not kernels:
        loop.seen.add(loop.key())
    while not ended and loop.solves < limit:
        if kernels:
            # the same solves on the compiled kernels without objects (compiled/qp.py,
            # which records the start as visited); this loop takes over at a working set
            # the kernels hand back
            end = _compiled_qp().compiled_exchange(
                lin, dx0, options.current(base), Wc, Wb, loop.seen, loop.solves, loop.adds,
                loop.drops, limit, tol, feas, options.tolerance.rank)
            loop.solves, loop.adds, loop.drops = end.solves, end.adds, end.drops
            loop.seen = end.seen
            if end.status == "optimal":  # (QPOutcome's fields in order: loop.outcome's)
                return QPOutcome("optimal", loop.solves, loop.work, end.sol, end.fac,
                                 loop.adds, loop.drops, loop.bland)
            # a working set whose QP is not convex: the loop's own try would fail the same
            # way (then project, or end the phase), so it is not repeated -- unless
            # factorize shifts the Hessians (``shifted``): then this loop solves that
            # working set with a larger shift, makes its exchange and hands the next
            # working set back to the kernels (with the QP's new shift)
            kernels = end.status == "not_convex" and options.shifted is not None
            not_convex = end.status == "not_convex" and not kernels
            loop.force_project = not_convex and options.project_on_failure
            ended = end.status == "ended" or (not_convex and not options.project_on_failure)
            if ended or loop.solves >= limit:
                break
        step = _exchange_step(ocp, lin, dx0, base, options, factorize, loop)
        if isinstance(step, QPOutcome):
            return step
        ended = not step
    # a start for the primal phase: the constraints active at the QP point 0 (violated
    # ones stay in) and those of the given working set.  (A given working constraint
    # that is inactive at 0 is held as an equality of the target, which the path from
    # 0 reaches feasibly; dropping it would make the primal phase add the warm working
    # set back one blocking constraint per solve -- the DC/DC cascade of issue 17.)
    start_c, start_b = loop.start if loop.start is not None else (Wc, Wb)
    if ocp.nc:
        Wc &= (lin.C >= -feas) | start_c
    if ocp.ncs:
        Wb &= (lin.Cb >= -feas) | start_b
    loop.seen = {loop.key()}
    return None


def _exchange_step(
    ocp: OptimalControlProblem, lin: Linearization, dx0: np.ndarray, base: EQPData,
    options: QPOptions, factorize: _Factorize, loop: _Loop,
) -> QPOutcome | bool:
    """One solve of the exchange phase at the loop's working set and its exchange: the
    outcome at a KKT point of the QP, True when the loop moved to a new working set,
    False when the phase ends (a failed or degenerate solve, a repeated working set)."""
    tol = options.tol
    feas = max(tol, options.tolerance.feasibility)
    Wc, Wb = loop.Wc, loop.Wb
    try:
        fac, projected = factorize(base.with_working_set(Wc, Wb), loop.force_project)
    except NumericalError:
        return False
    loop.solves += 1
    loop.force_project = loop.force_project or projected
    sol = fac.forward(dx0)
    if sol.initial_violation > tol or fac.inconsistent > tol:
        return False
    vin_c = vout_c = vin_b = vout_b = None
    if ocp.nc:  # linearised constraint values at the solution
        cval = (lin.C + np.einsum("kij,kj->ki", lin.Cx, sol.dx[:-1])
                + np.einsum("kij,kj->ki", lin.Cu, sol.du))
        vin_c = (~Wc) & (cval > feas)
        vout_c = Wc & (sol.dmu < -tol)
    if ocp.ncs:
        bval = lin.Cb + np.einsum("kij,kj->ki", lin.Cbx, sol.dx)
        vin_b = (~Wb) & (bval > feas)
        vout_b = Wb & (sol.dmub < -tol)
        vin_b[0] = vout_b[0] = False
    n_in = sum(int(np.count_nonzero(v)) for v in (vin_c, vin_b) if v is not None)
    n_out = sum(int(np.count_nonzero(v)) for v in (vout_c, vout_b) if v is not None)
    if not (n_in or n_out):
        return loop.outcome("optimal", sol=sol, fac=fac)
    nWc, nWb = Wc.copy(), Wb.copy()
    if vin_c is not None and vout_c is not None:
        nWc |= vin_c
        nWc &= ~vout_c
    if vin_b is not None and vout_b is not None:
        nWb |= vin_b
        nWb &= ~vout_b
    key = nWc.tobytes() + nWb.tobytes()
    if key in loop.seen:
        return False
    loop.seen.add(key)
    loop.adds += n_in
    loop.drops += n_out
    Wc[...] = nWc
    Wb[...] = nWb
    return True


def _primal_phase(
    ocp: OptimalControlProblem, lin: Linearization, dx0: np.ndarray, base: EQPData,
    budget: int, options: QPOptions, factorize: _Factorize,
    loop: _Loop,
) -> QPOutcome:
    """The primal active-set method of 2.2.1 from the QP point 0 (see the module)."""
    tol = options.tol
    N = ocp.N
    Wc, Wb = loop.Wc, loop.Wb
    # the QP point and the linearised constraint values there
    point = (np.zeros((N + 1, ocp.nx)), np.zeros((N, ocp.nu)), lin.C.copy(), lin.Cb.copy())
    sol: StepSolution | None = None
    fac: Factorization | None = None
    if (options.compiled_exchange and N > 0 and ocp.nu > 0 and not loop.force_project
            and compiled.enabled()):
        # the same solves on the compiled kernels (compiled/qp.py), each followed by this
        # module's update; this loop goes on at a working set they hand back, not solved
        end = _compiled_qp().compiled_primal(
            lin, dx0, options.current(base), Wc, Wb, loop.solves, budget, tol,
            options.tolerance.rank,
            lambda dx, du, dmu, dmub: _primal_update(ocp, lin, dx, du, dmu, dmub, point,
                                                     options, loop))
        loop.solves = end.solves
        if end.status in ("optimal", "budget"):
            return loop.outcome(end.status, sol=end.sol, fac=end.fac,
                                point=point[:2] if end.status == "budget" else None)
    while True:
        if loop.solves >= budget and sol is not None:
            return loop.outcome("budget", sol=sol, fac=fac, point=point[:2])
        try:
            fac, projected = factorize(base.with_working_set(Wc, Wb), loop.force_project)
        except NumericalError as exc:
            return loop.outcome("numerical_error", message=str(exc))
        loop.solves += 1
        loop.force_project = loop.force_project or projected
        sol = fac.forward(dx0)
        if sol.initial_violation > tol or fac.inconsistent > tol:
            return loop.outcome("degenerate", fac=fac)
        if _primal_update(ocp, lin, sol.dx, sol.du, sol.dmu, sol.dmub, point, options, loop):
            return loop.outcome("optimal", sol=sol, fac=fac)


def _primal_update(
    ocp: OptimalControlProblem, lin: Linearization, dx: np.ndarray, du: np.ndarray,
    dmu: np.ndarray, dmub: np.ndarray,
    point: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], options: QPOptions,
    loop: _Loop,
) -> bool:
    """One step of the primal method after the solve (dx, du, dmu, dmub) of the loop's
    working sets: the ratio test (2.78) from the QP point ``point = (pdx, pdu, Cp, Cbp)``
    (updated in place), then the constraints added at a blocked step or dropped at a full
    one (the loop's working sets and counts updated); True when the QP is solved (a full
    step that drops nothing)."""
    tol = options.tol
    zero = options.tolerance.zero
    Wc, Wb = loop.Wc, loop.Wb
    pdx, pdu, Cp, Cbp = point
    ddx = dx - pdx
    ddu = du - pdu
    # ratio test (2.78): the largest step towards the solution that keeps the
    # non-working linearised constraints feasible
    alpha_b = 1.0
    ratio_c = ratio_b = None
    dC = dB = None
    if ocp.nc:
        dC = np.einsum("kij,kj->ki", lin.Cx, ddx[:-1]) + np.einsum("kij,kj->ki", lin.Cu,
                                                                   ddu)
        cand = (~Wc) & (dC > zero)
        if cand.any():
            ratio_c = np.where(cand, -Cp / np.where(cand, dC, 1.0), np.inf)
            alpha_b = min(alpha_b, max(float(ratio_c.min()), 0.0))
    if ocp.ncs:
        dB = np.einsum("kij,kj->ki", lin.Cbx, ddx)
        cand = (~Wb) & (dB > zero)
        cand[0] = False
        if cand.any():
            ratio_b = np.where(cand, -Cbp / np.where(cand, dB, 1.0), np.inf)
            alpha_b = min(alpha_b, max(float(ratio_b.min()), 0.0))
    changed = False
    if alpha_b < 1.0:  # blocked: move to the blocking constraints, add them
        pdx += alpha_b * ddx
        pdu += alpha_b * ddu
        if dC is not None:
            Cp += alpha_b * dC
        if dB is not None:
            Cbp += alpha_b * dB
        reach = alpha_b + options.block_tol * max(1.0, alpha_b)
        add_c = (ratio_c <= reach) if ratio_c is not None else None
        add_b = (ratio_b <= reach) if ratio_b is not None else None
        if loop.bland or not options.multi_add:
            add_c, add_b = first_only(add_c, add_b, ratio_c, ratio_b, loop.bland)
        for W, add in ((Wc, add_c), (Wb, add_b)):
            if add is not None and add.any():
                W |= add
                loop.adds += int(np.count_nonzero(add))
                changed = True
    else:  # full step: drop the working constraints with negative multipliers
        pdx[...] = dx
        pdu[...] = du
        if dC is not None:
            Cp += dC
        if dB is not None:
            Cbp += dB
        neg_c = Wc & (dmu < -tol) if ocp.nc else None
        neg_b = Wb & (dmub < -tol) if ocp.ncs else None
        if neg_b is not None:
            neg_b[0] = False
        if loop.bland or not options.multi_drop:
            neg_c, neg_b = first_only(neg_c, neg_b, dmu if ocp.nc else None,
                                      dmub if ocp.ncs else None, loop.bland)
        for W, neg in ((Wc, neg_c), (Wb, neg_b)):
            if neg is not None and neg.any():
                W &= ~neg
                loop.drops += int(np.count_nonzero(neg))
                changed = True
        if not changed:
            return True
    if changed:
        key = loop.key()
        if key in loop.seen:
            loop.bland = True
        loop.seen.add(key)
    return False


def _compiled_qp() -> Any:
    """:mod:`controllers.nmpc.compiled.qp` (imported on first use, then kept)."""
    if not _COMPILED_QP:
        from ..compiled import qp

        _COMPILED_QP.append(qp)
    return _COMPILED_QP[0]


_COMPILED_QP: list[Any] = []


def first_only(
    a: np.ndarray | None,
    b: np.ndarray | None,
    va: np.ndarray | None,
    vb: np.ndarray | None,
    bland: bool,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Keep one entry of the masks ``a`` (mixed) and ``b`` (state constraints).

    Parameters
    ----------
    a, b
        Boolean masks of candidates (or None).
    va, vb
        Values ranking the candidates: ratios or multipliers (or None).
    bland
        Bland's rule: the first candidate in the stage-major order (mixed before state
        constraints at equal stage); otherwise the one with the smallest value
        (smallest ratio, or most negative multiplier: the classic rule).

    Returns
    -------
    tuple
        The two masks with at most one True entry in total; O(size of the masks).
    """
    best: tuple[float, str, int] | None = None
    for tag, m, v in (("a", a, va), ("b", b, vb)):
        if m is None or v is None or not m.any():
            continue
        flat = np.flatnonzero(m)
        if bland:
            j = int(flat[0])
            k = j // m.shape[1]
            score = float(k) + (0.0 if tag == "a" else 0.5)
        else:
            vals = v.ravel()[flat]
            j = int(flat[int(np.argmin(vals))])
            score = float(v.flat[j])
        if best is None or score < best[0]:
            best = (score, tag, j)
    oa = np.zeros_like(a) if a is not None else None
    ob = np.zeros_like(b) if b is not None else None
    if best is not None:
        if best[1] == "a" and oa is not None:
            oa.flat[best[2]] = True
        elif ob is not None:
            ob.flat[best[2]] = True
    return oa, ob
