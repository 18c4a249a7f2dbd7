r"""Feasibility restoration for inconsistent linearisations (elastic ℓ1 phase).

The SQP of :mod:`~controllers.nmpc.sqp` moves in the null space of its working set.  At
an infeasible iterate whose violated constraints cannot all be met by the linearisation
(e.g. several stages of a state bound violated by more than one input can repair, so
that :math:`\hat C_x(0)` is non-empty), the QP (2.75) of that working set has no
solution and the LP (A.1) of Appendix A, which imposes *every* linearised constraint,
is infeasible as well.  This module then minimises the violation itself:

.. math::

    \theta(x, u) = \|x(0) - x_0\|_1 + \sum_{k=0}^{N-1}\|f(x_k, u_k) - x_{k+1}\|_1
    + \sum_{k=0}^{N-1}\|\max(C(x_k, u_k), 0)\|_1
    + \sum_{k=1}^{N}\|\max(\bar C(x_k), 0)\|_1 ,

by sequential linear programming on its elastic model with a trust region — the
phase-1 / elastic mode of Sℓ1QP (Fletcher, *Practical Methods of Optimization*, 2nd ed.,
1987, §12.4; Fletcher 1985, "An ℓ1 penalty method for nonlinear constraints") and of
SNOPT's elastic mode (Gill, Murray and Saunders, *SIAM Review* 47, 2005, §6), the
restoration phase of filter SQP (Fletcher and Leyffer, *Math. Program.* 91, 2002).
Each step solves

.. math::

    \min\ w\,\mathbf 1^T(p + n) + \mathbf 1^T s + \mathbf 1^T \bar s
    \ \text{s.t.}\ \delta x_{k+1} - f_x\delta x_k - f_u\delta u_k - p_k + n_k = d_k,\
    C + C_x\delta x + C_u\delta u \le s,\ \bar C + \bar C_x\delta x \le \bar s,\
    \delta x_0 = x_0 - x(0),\ |\delta x|, |\delta u| \le \Delta,\ p, n, s, \bar s \ge 0,

one sparse LP (HiGHS) whose value is the linearised θ (with the defects weighted by
:math:`w` = :data:`DEFECT_WEIGHT`, also in θ); the step is accepted when the
actual decrease of θ is at least a tenth of the predicted one, and Δ is doubled or
halved by the usual ratio test.  The phase ends

* *feasible* when every constraint and defect is within the solver's tolerance;
* *consistent* (when asked for, as the SQP does) when, after at least one accepted
  step, the LP's value is zero: some step in the box meets every linearised constraint,
  so the LP (A.1) of the SQP has a solution again and the SQP can take over (the return
  rule of the filter-SQP restoration phase, Fletcher and Leyffer 2002: the QP subproblem
  is compatible).  The SLP would otherwise creep to feasibility with vertex steps at the
  edge of a shrinking box (on the Van der Pol problem of issue 17 its last 22-25 LPs);
* *infeasible* at a stationary point of θ that is not feasible: no step of the model
  decreases θ although the trust region is not small — a local minimiser of the
  violation, reported with the largest remaining violation and where it is.

The SQP resumes after the first two.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix

from ..problem import OptimalControlProblem

#: weight of the dynamics defects and of the initial-state residual in the phase's θ
#: relative to a constraint violation: the phase keeps the dynamics (nearly) exact and
#: puts what cannot be met into the constraints, which a report can then name (on the
#: infeasible Van der Pol: weight 1 ends with defects, 10 with the input bound at stage
#: 2, the same from every start; 100 slows the phase down by 5x)
DEFECT_WEIGHT = 10.0

__all__ = ["Violation", "RestorationResult", "violation", "restore_feasibility",
           "describe_violation", "rolled_out_violation", "infeasible_message",
           "DEFECT_WEIGHT"]


@dataclass
class Violation:
    """The constraint violation of a trajectory and its largest entry.

    Attributes
    ----------
    l1
        θ of the module notes (sum of all violations).
    largest
        The largest single violation (0 when feasible).
    kind
        Where it is: ``"initial state"``, ``"dynamics"``, ``"constraint"`` (a mixed
        constraint C(x, u) <= 0) or ``"state constraint"`` (C̄(x) <= 0); ``""`` when
        feasible.
    stage, index
        Stage k and the entry's index (the constraint's row, or the state component of a
        defect; for dynamics the stage is that of x(k+1)).
    """

    l1: float
    largest: float
    kind: str = ""
    stage: int = -1
    index: int = -1


def violation(ocp: OptimalControlProblem, x: np.ndarray, u: np.ndarray, x0: np.ndarray,
              defect_weight: float = 1.0) -> Violation:
    r"""θ(x, u) and its largest entry (see the module notes).

    Parameters
    ----------
    ocp
        The problem.
    x, u
        States (N+1, nx) and inputs (N, nu).
    x0
        The problem's initial state.
    defect_weight
        Weight of the defects and of the initial-state residual in ``l1`` (the
        restoration phase uses :data:`DEFECT_WEIGHT`); ``largest`` is unweighted.

    Returns
    -------
    Violation
        Cost: one vectorised evaluation of the stage and state functions, O(N).
    """
    F, _, Cv = ocp.model.stage_values(x[:-1], u)
    parts: list[tuple[str, int, np.ndarray]] = [
        ("initial state", 0, np.abs(x[0] - x0)[None]),
        ("dynamics", 1, np.abs(F - x[1:])),
    ]
    if ocp.nc:
        parts.append(("constraint", 0, np.maximum(Cv, 0.0)))
    if ocp.ncs:
        parts.append(("state constraint", 1, np.maximum(ocp.model.state_values(x[1:]), 0.0)))
    total = float(sum(float(p.sum()) * (defect_weight if kind in ("initial state", "dynamics")
                                        else 1.0) for kind, _, p in parts))
    if not np.isfinite(total):
        return Violation(float("inf"), float("inf"), "dynamics", -1, -1)
    out = Violation(total, 0.0)
    for kind, first, p in parts:
        if p.size and float(p.max()) > out.largest:
            k, j = np.unravel_index(int(np.argmax(p)), p.shape)
            out = Violation(total, float(p[k, j]), kind, int(k) + first, int(j))
    return out


def describe_violation(v: Violation, nx: int) -> str:
    """The location of a violation in the user's words (stage, constraint, state).

    Parameters
    ----------
    v
        A :class:`Violation` with a non-empty ``kind``.
    nx
        State dimension (unused for constraints; kept for the defect wording).

    Returns
    -------
    str
        For example ``"state constraint 0 (state_constraints(x)[0] <= 0) at stage 5"``.
    """
    if v.kind == "constraint":
        return f"constraint {v.index} (constraints(x, u)[{v.index}] <= 0) at stage {v.stage}"
    if v.kind == "state constraint":
        return (f"state constraint {v.index} (state_constraints(x)[{v.index}] <= 0) at "
                f"stage {v.stage}")
    if v.kind == "dynamics":
        return (f"the dynamics: state x[{v.index}] at stage {v.stage} differs from "
                f"f(x, u) of stage {v.stage - 1} (of {nx} states)")
    if v.kind == "initial state":
        return f"the initial state x[{v.index}]"
    return "nowhere"


@dataclass
class RestorationResult:
    """Outcome of :func:`restore_feasibility`.

    Attributes
    ----------
    x, u
        The last accepted trajectory (the least violating one met).
    status
        ``"feasible"``, ``"consistent"`` (not yet feasible, but the linearisation at
        ``x, u`` has a solution in the trust region: the SQP can resume),
        ``"infeasible"`` (a stationary point of θ with θ > 0) or ``"max_iter"`` (the LP
        cap was reached first).
    violation
        :class:`Violation` at ``x, u``.
    iterations
        LPs solved.
    history
        θ after each accepted step (the first entry at the start).
    """

    x: np.ndarray
    u: np.ndarray
    status: str
    violation: Violation
    iterations: int
    history: list[float] = field(default_factory=list)


def _elastic_lp(ocp: OptimalControlProblem, x: np.ndarray, u: np.ndarray, x0: np.ndarray,
                delta: float) -> tuple[np.ndarray, np.ndarray, float] | None:
    """One elastic LP of the module notes; (dx, du, linearised θ) or None on failure."""
    N, nx, nu, nc, ncs = ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs
    lin = ocp.linearize(x, u, np.zeros((N + 1, nx)), np.zeros((N, nc)),
                        np.zeros((N + 1, ncs)), second_order=False)
    nX, nU = (N + 1) * nx, N * nu
    oP = nX + nU
    oN = oP + N * nx
    oS = oN + N * nx
    oB = oS + N * nc
    nz = oB + N * ncs
    k = np.arange(N)
    i = np.arange(nx)
    rows = (k[:, None] * nx + i[None, :])  # (N, nx) dynamics row of (k, i)
    # +dx(k+1), -fx dx(k), -fu du(k), -p, +n
    r_parts = [rows.ravel(),
               np.repeat(rows[:, :, None], nx, axis=2).ravel(),
               np.repeat(rows[:, :, None], nu, axis=2).ravel(),
               rows.ravel(), rows.ravel()]
    c_parts = [((k[:, None] + 1) * nx + i[None, :]).ravel(),
               np.broadcast_to((k[:, None, None] * nx + i[None, None, :]), (N, nx, nx)).ravel(),
               np.broadcast_to(nX + k[:, None, None] * nu + np.arange(nu)[None, None, :],
                               (N, nx, nu)).ravel(),
               oP + rows.ravel(), oN + rows.ravel()]
    v_parts = [np.ones(N * nx), -lin.fx.ravel(), -lin.fu.ravel(), -np.ones(N * nx),
               np.ones(N * nx)]
    A_eq = coo_matrix((np.concatenate(v_parts), (np.concatenate(r_parts),
                                                 np.concatenate(c_parts))),
                      shape=(N * nx, nz)).tocsr()
    b_eq = lin.defect.ravel()
    ir: list[np.ndarray] = []
    ic: list[np.ndarray] = []
    iv: list[np.ndarray] = []
    ib: list[np.ndarray] = []
    nrow = 0
    if nc:
        rc = (k[:, None] * nc + np.arange(nc)[None, :])  # (N, nc)
        ir += [np.repeat(rc[:, :, None], nx, axis=2).ravel(),
               np.repeat(rc[:, :, None], nu, axis=2).ravel(), rc.ravel()]
        ic += [np.broadcast_to(k[:, None, None] * nx + i[None, None, :], (N, nc, nx)).ravel(),
               np.broadcast_to(nX + k[:, None, None] * nu + np.arange(nu)[None, None, :],
                               (N, nc, nu)).ravel(), oS + rc.ravel()]
        iv += [lin.Cx.ravel(), lin.Cu.ravel(), -np.ones(N * nc)]
        ib.append(-lin.C.ravel())
        nrow += N * nc
    if ncs:
        rb = nrow + (k[:, None] * ncs + np.arange(ncs)[None, :])  # stages 1..N
        ir += [np.repeat(rb[:, :, None], nx, axis=2).ravel(), rb.ravel()]
        ic += [np.broadcast_to((k[:, None, None] + 1) * nx + i[None, None, :],
                               (N, ncs, nx)).ravel(), oB + (rb - nrow).ravel()]
        iv += [lin.Cbx[1:].ravel(), -np.ones(N * ncs)]
        ib.append(-lin.Cb[1:].ravel())
        nrow += N * ncs
    A_ub = b_ub = None
    if nrow:
        A_ub = coo_matrix((np.concatenate(iv), (np.concatenate(ir), np.concatenate(ic))),
                          shape=(nrow, nz)).tocsr()
        b_ub = np.concatenate(ib)
    lo = np.full(nz, -delta)
    hi = np.full(nz, delta)
    lo[oP:] = 0.0
    hi[oP:] = np.inf
    lo[:nx] = hi[:nx] = x0 - x[0]
    cost = np.zeros(nz)
    cost[oP:oS] = DEFECT_WEIGHT
    cost[oS:] = 1.0
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq,
                  bounds=np.column_stack([lo, hi]), method="highs")
    if res.status != 0 or res.x is None:
        return None
    z = res.x
    return z[:nX].reshape(N + 1, nx), z[nX:oP].reshape(N, nu), float(res.fun)


def restore_feasibility(
    ocp: OptimalControlProblem,
    x: np.ndarray,
    u: np.ndarray,
    x0: np.ndarray,
    *,
    tol: float,
    max_iter: int,
    trust_region: float = 1.0,
    stop_when_consistent: bool = False,
) -> RestorationResult:
    r"""Minimise the violation θ from (x, u) until feasible or stationary (module notes).

    Parameters
    ----------
    ocp
        The problem.
    x, u
        Start: states (N+1, nx) and inputs (N, nu).
    x0
        The problem's initial state.
    tol
        Feasibility threshold: the phase ends feasible when the largest violation is
        at most ``tol``; a predicted decrease of θ below ``tol`` with a trust region
        not smaller than ``tol`` marks a stationary point of θ.
    max_iter
        Cap on LP solves.
    trust_region
        Initial half-width Δ of the box on δx, δu.
    stop_when_consistent
        End with status ``"consistent"`` as soon as, after an accepted step, the LP's
        value is zero (the SQP's choice, module notes); False (default): continue to a
        feasible point.

    Returns
    -------
    RestorationResult
        The outcome; ``status`` ``"consistent"`` (only with ``stop_when_consistent``) is
        returned only after at least one accepted step, so that an SQP resuming from it
        cannot re-enter the phase at the same point.

    Notes
    -----
    Trust-region SLP on the exact ℓ1 violation (a convex composite of the smooth
    model functions, so the method converges to a stationary point of θ; Fletcher,
    *Practical Methods of Optimization*, §14.3).  Cost per iteration: one linearisation,
    O(N), and one sparse LP with (N+1) n + N m + N(2n + q + q̄) variables.
    """
    x = x.copy()
    u = u.copy()
    v = violation(ocp, x, u, x0, DEFECT_WEIGHT)
    hist = [v.l1]
    delta = float(trust_region)
    lps = 0
    while True:
        if v.largest <= tol:
            return RestorationResult(x, u, "feasible", v, lps, hist)
        if lps >= max_iter:
            return RestorationResult(x, u, "max_iter", v, lps, hist)
        step = _elastic_lp(ocp, x, u, x0, delta)
        lps += 1
        if step is None:
            delta *= 0.5
            if delta < tol:
                return RestorationResult(x, u, "infeasible", v, lps, hist)
            continue
        dx, du, model = step
        if stop_when_consistent and model <= tol and len(hist) > 1:
            # the linearisation is consistent again after progress: back to the SQP
            return RestorationResult(x, u, "consistent", v, lps, hist)
        pred = v.l1 - model
        if pred <= tol:
            # no first-order decrease inside the box: stationary unless the box is tiny
            if delta >= tol or pred <= 0.0:
                return RestorationResult(x, u, "infeasible", v, lps, hist)
            delta *= 2.0
            continue
        xt, ut = x + dx, u + du
        vt = violation(ocp, xt, ut, x0, DEFECT_WEIGHT)
        ratio = (v.l1 - vt.l1) / pred if np.isfinite(vt.l1) else -np.inf
        at_edge = max(float(np.abs(dx[1:]).max(initial=0.0)),
                      float(np.abs(du).max(initial=0.0))) >= 0.99 * delta
        if ratio >= 0.1:
            x, u, v = xt, ut, vt
            hist.append(v.l1)
            if ratio >= 0.75 and at_edge:
                delta *= 2.0
        else:
            delta *= 0.5
            if delta < tol:
                return RestorationResult(x, u, "infeasible", v, lps, hist)


def rolled_out_violation(ocp: OptimalControlProblem, u: np.ndarray, x0: np.ndarray
                         ) -> tuple[np.ndarray, Violation]:
    """The rollout of ``u`` from ``x0`` and its violation (dynamics hold exactly).

    Parameters
    ----------
    ocp
        The problem.
    u
        Inputs (N, nu).
    x0
        Initial state.

    Returns
    -------
    (x, Violation)
        The states (N+1, nx) and their violation, which lies in the constraints only
        (so that a report names a stage and a constraint, not a defect).  Cost: one
        rollout and one evaluation, O(N).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        x = ocp.simulate(x0, u)
    return x, violation(ocp, x, u, x0)


def infeasible_message(method: str, ocp: OptimalControlProblem, rest: RestorationResult,
                       x0: np.ndarray) -> str:
    """The message of an :class:`~robustsets.errors.InfeasibleError` after restoration.

    Parameters
    ----------
    method
        Solver name for the prefix.
    ocp
        The problem.
    rest
        The restoration phase's outcome (status ``"infeasible"``).
    x0
        The problem's initial state.

    Returns
    -------
    str
        Says that no feasible point was found, the smallest violation reached and where
        (the least violating inputs rolled out from x0: stage, constraint index), and
        what to try.
    """
    _, vr = rolled_out_violation(ocp, rest.u, x0)
    v = vr if np.isfinite(vr.l1) and vr.kind in ("constraint", "state constraint") else (
        rest.violation)
    return (
        f"{method}: no feasible point was found. The least violating inputs met still "
        f"violate {describe_violation(v, ocp.nx)} by {v.largest:.3g} (total violation "
        f"{v.l1:.3g}), and no nearby change of the inputs and states reduces the "
        f"violation (a local minimum of it, after {rest.iterations} restoration LPs). "
        "The problem is probably infeasible from this initial state: loosen that bound, "
        "or, if you expect it to be feasible, try another u_init (a start nearer a "
        "feasible trajectory) or a longer cap (max_iter)."
    )
