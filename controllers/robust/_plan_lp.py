"""The constraint system C(x) of (4.5)–(4.7) in the corrections, and its one LP.

:class:`~controllers.robust.optimization_free.OptimizationFreeController` builds, once per
design, the stacked rows ``Hx x + Hc c <= h`` of C(x) in the corrections
``c = (c_0, ..., c_{N−1})`` (:func:`stacked_system`) and the rows of W for the online
check of the measured disturbance (:func:`disturbance_rows`); at ``reset`` it solves the
plan LP (:func:`plan_corrections`) with the chosen objective.

Siblings: :mod:`controllers.robust.optimization_free` (the controller),
:mod:`controllers.robust._online_step` (its online step) and
:mod:`controllers.robust._batch_loop` (its batch verification).
"""

from __future__ import annotations

import numpy as np

from robustsets import Polytope, Zonotope
from robustsets.errors import InfeasibleError, InvalidInputError
from robustsets.lp import LinearProgram
from robustsets.tolerance import Tolerance

from .constraints import SetLike, halfspaces

__all__ = ["stacked_system", "disturbance_rows", "plan_corrections"]


def stacked_system(AK: np.ndarray, B: np.ndarray, Gu: np.ndarray, GK: np.ndarray,
                   AK_powers: np.ndarray, bounds: np.ndarray, F: np.ndarray, f: np.ndarray,
                   N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(Hx, Hc, h, Gam)``: C(x) stacked as ``Hx x + Hc c <= h``, and the maps ``Gam[i]``.

    ``x_i = A_K^i x0 + Gam[i] c`` with ``Gam[i] c = Σ_{j<i} A_K^{i−1−j} B c_j``; the stage
    rows ``G_K x_i + G_u c_i <= bounds[i]`` for i < N and the terminal rows
    ``F x_N <= f``.  O(N² r n m).
    """
    n, m = B.shape
    # x_i = A_K^i x0 + Σ_{j<i} A_K^{i−1−j} B c_j
    Phi = AK_powers
    Gam = np.zeros((N + 1, n, N * m))
    for i in range(1, N + 1):
        Gam[i] = AK @ Gam[i - 1]
        Gam[i][:, (i - 1) * m:i * m] += B
    Hx_rows, Hc_rows, h_rows = [], [], []
    for i in range(N):
        Hx_rows.append(GK @ Phi[i])
        Hc = GK @ Gam[i]
        Hc[:, i * m:(i + 1) * m] += Gu
        Hc_rows.append(Hc)
        h_rows.append(bounds[i])
    Hx_rows.append(F @ Phi[N])
    Hc_rows.append(F @ Gam[N])
    h_rows.append(f)
    return np.vstack(Hx_rows), np.vstack(Hc_rows), np.concatenate(h_rows), Gam


def disturbance_rows(W: SetLike, on_violation: str, n: int, tol: Tolerance
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Inequalities ``Hw w <= hw`` of W for the online check of the measured disturbance.

    A Polytope W gives its stored rows; a Zonotope W its exact facets
    (:meth:`~robustsets.Zonotope.to_polytope`, 2n rows for a box), refused with a
    clear error above the facet limit unless ``on_violation="ignore"`` (the check
    must stay a few multiply-adds per row); any other ConvexSet W has no rows and is
    refused unless ``on_violation="ignore"``.
    """
    if not isinstance(W, (Polytope, Zonotope)):
        if on_violation != "ignore":
            raise InvalidInputError(
                f"W: the online disturbance check is a few multiply-adds on inequalities "
                f"of W, and a {type(W).__name__} W is known only by its support "
                "function; pass on_violation='ignore' (the design itself needs only "
                "h_W), or a Polytope or Zonotope W")
        return np.zeros((0, n)), np.zeros(0)
    if isinstance(W, Zonotope):
        if on_violation == "ignore":
            return np.zeros((0, n)), np.zeros(0)
        try:
            Wp = W.to_polytope()
        except InvalidInputError as exc:
            raise InvalidInputError(
                f"W: the online disturbance check needs the facets of the zonotope "
                f"W ({exc}); pass on_violation='ignore' or a W with fewer generators"
            ) from None
        return halfspaces(Wp, tol)
    return halfspaces(W, tol)


def plan_corrections(Hx: np.ndarray, Hc: np.ndarray, h: np.ndarray, x0: np.ndarray,
                     objective: str, tol: Tolerance) -> np.ndarray:
    """Corrections c (N m,) of a feasible plan of C(x0), by the LP of the objective.

    ``"l1"``: min ‖c‖_1; ``"linf"``: min ‖c‖_∞; ``"margin"``: max t with
    ``Hc c + t ‖row‖ <= h − Hx x0``, t capped at 1 + max|h|.  Raises InfeasibleError
    when x0 ∉ R.  One LP in 2 N m (or N m + 1) variables.
    """
    Nm = Hc.shape[1]
    rhs = h - Hx @ x0
    eye = np.eye(Nm)
    if objective == "l1":
        A = np.vstack([np.hstack([Hc, np.zeros((Hc.shape[0], Nm))]),
                       np.hstack([eye, -eye]), np.hstack([-eye, -eye])])
        b = np.r_[rhs, np.zeros(2 * Nm)]
        cost = np.r_[np.zeros(Nm), np.ones(Nm)]
        lower = None
        upper = None
    elif objective == "linf":
        one = np.ones((Nm, 1))
        A = np.vstack([np.hstack([Hc, np.zeros((Hc.shape[0], 1))]),
                       np.hstack([eye, -one]), np.hstack([-eye, -one])])
        b = np.r_[rhs, np.zeros(2 * Nm)]
        cost = np.r_[np.zeros(Nm), 1.0]
        lower = None
        upper = None
    else:  # margin: max t s.t. Hc c + t‖row‖ <= rhs, t <= cap
        norms = np.linalg.norm(np.hstack([Hx, Hc]), axis=1)
        A = np.hstack([Hc, norms[:, None]])
        b = rhs
        cost = np.r_[np.zeros(Nm), -1.0]
        cap = 1.0 + float(np.max(np.abs(h)))
        lower = np.r_[np.full(Nm, -np.inf), -np.inf]
        upper = np.r_[np.full(Nm, np.inf), cap]
    res = LinearProgram(A, b, lower=lower, upper=upper, tolerance=tol).minimize(cost)
    if res.status != "optimal" or res.x is None:
        raise InfeasibleError(
            f"reset: C(x0) is infeasible for x0 = {x0}: the state lies outside the "
            "region of attraction R (Thm 4.2.2)")
    z = res.x
    if objective == "margin" and z[Nm] < -tol.feasibility:
        raise InfeasibleError(
            f"reset: C(x0) is infeasible for x0 = {x0} (best margin {z[Nm]:.3g}); "
            "the state lies outside the region of attraction R (Thm 4.2.2)")
    return z[:Nm].copy()
