"""The vectorised closed loop behind ``OptimizationFreeController.simulate_batch``.

T trials advance together in the (n, T) layout: per step one product for the mixed
constraint rows (margins and violations), optionally the plan-feasibility rows of C(x) of
(4.7), the disturbance check against W, and the update ``x+ = A_K x + B c_k + E w`` of
(4.11)–(4.13).  Cost per step O((r + n)(n + m) T); memory O(T (n + r)), plus the stored
trajectories when asked.  ``batch_setup`` checks the arguments of ``simulate_batch`` and
solves the plan LPs of the resets before the loop.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from robustsets.errors import (
    DimensionMismatchError,
    DisturbanceOutOfBoundsError,
    InvalidInputError,
)
from robustsets.validation import as_points

if TYPE_CHECKING:
    from .disturbances import Disturbance
    from .optimization_free import BatchResult, OptimizationFreeController

__all__ = ["batch_loop", "batch_setup"]


def batch_loop(ctrl: OptimizationFreeController, X: np.ndarray, C: np.ndarray, single: bool,
               gen: Disturbance | None, seed: Any, Wseq: np.ndarray | None, Em: np.ndarray,
               T: int, steps: int, *, check_plans: bool, check_disturbance: bool,
               track_error: bool, store: bool) -> BatchResult:
    """Run the validated batch: X (T, n) initial states, C (T, N, m) plan corrections."""
    from .optimization_free import BatchResult
    n, m, N = ctrl.n, ctrl.m, ctrl.N
    # work in the (n, T) layout: einsum over a long trailing axis is ~20x faster than
    # (T, n) @ (n, k) matrix products with tiny inner dimensions
    Ct = np.ascontiguousarray(np.moveaxis(C, 0, -1))          # (N, m, T)
    shared = single
    if gen is not None:
        gen.reset(T, seed)
    tol = ctrl.tolerance
    Gu, GK, g = ctrl.omega.Gu, ctrl._GK, ctrl.omega.g
    gcol = g[:, None]
    gmarg = (tol.feasibility * np.maximum(1.0, np.abs(g)))[:, None]
    Hw, hwc = ctrl._Hw, ctrl._hw[:, None]
    AK, K, B = ctrl.AK, ctrl.K, ctrl.B
    Xt = np.ascontiguousarray(X.T)
    min_margin = np.full(T, np.inf)
    violations = 0
    infeasible = 0 if check_plans else None
    hmarg = (tol.feasibility * np.maximum(1.0, np.abs(ctrl.h)))[:, None]
    hcol = ctrl.h[:, None]
    e = np.zeros((n, T)) if track_error else None
    xs = np.empty((T, steps + 1, n)) if store else None
    us = np.empty((T, steps, m)) if store else None
    if xs is not None:
        xs[:, 0] = X
    Nm = N * m
    C0 = C[0] if shared else None                               # (N, m)
    ein = np.einsum
    t0 = time.perf_counter()
    for k in range(steps):
        if k < N:
            if C0 is not None:                                  # shared plan
                ck = C0[k][:, None]                             # (m, 1)
                Z = ein("rn,nt->rt", GK, Xt) + (Gu @ ck)
            else:
                ck = Ct[k]                                      # (m, T)
                Z = ein("rn,nt->rt", GK, Xt) + ein("rm,mt->rt", Gu, ck)
        else:
            ck = None
            Z = ein("rn,nt->rt", GK, Xt)
        np.minimum(min_margin, (gcol - Z).min(axis=0), out=min_margin)
        violations += int(np.count_nonzero((Z - gcol > gmarg).any(axis=0)))
        if infeasible is not None:
            # plan at time k: corrections c_k..c_{N−1} shifted to the front, zeros after
            S = ein("rn,nt->rt", ctrl.Hx, Xt) - hcol
            if k < N:
                Hc_k = ctrl.Hc[:, : Nm - k * m]
                if C0 is not None:
                    S += (Hc_k @ C0[k:].reshape(-1))[:, None]
                else:
                    S += ein("rc,ct->rt", Hc_k, Ct[k:].reshape(Nm - k * m, T))
            infeasible += int(np.count_nonzero((S > hmarg).any(axis=0)))
        if gen is not None:
            w = gen(k, Xt.T)
        else:
            assert Wseq is not None  # the array branch above set it (mypy narrowing)
            w = Wseq[:, k, :]
        Wx = ein("np,tp->nt", Em, w)
        if check_disturbance and not Hw.shape[0]:
            # no rows of W (a W known by its support function, or a zonotope with
            # on_violation="ignore"): the set's own membership test, one call per step
            inside = np.atleast_1d(np.asarray(ctrl.W.contains(Wx.T), dtype=bool))
            if not np.all(inside):
                i = int(np.argmin(inside))
                raise DisturbanceOutOfBoundsError(
                    f"simulate_batch: trial {i}, step {k}: disturbance {Wx[:, i]} lies "
                    "outside W (by W.contains)")
        elif check_disturbance:
            ex = (ein("rn,nt->rt", Hw, Wx) - hwc).max(axis=0)
            if np.any(ex > ctrl.disturbance_tol):
                i = int(np.argmax(ex))
                raise DisturbanceOutOfBoundsError(
                    f"simulate_batch: trial {i}, step {k}: disturbance {Wx[:, i]} lies "
                    f"outside W by {ex[i]:.3e}")
        if us is not None:
            U = ein("mn,nt->mt", K, Xt)
            if ck is not None:
                U = U + ck
            us[:, k] = U.T
        Xn = ein("ij,jt->it", AK, Xt) + Wx
        if ck is not None:
            Xn += B @ ck if shared else ein("nm,mt->nt", B, ck)
        Xt = Xn
        if e is not None:
            e = ein("ij,jt->it", AK, e) + Wx
        if xs is not None:
            xs[:, k + 1] = Xt.T
    X = np.ascontiguousarray(Xt.T)
    seconds = time.perf_counter() - t0
    err = None if e is None else np.linalg.norm(Xt - e, axis=0)
    return BatchResult(X, min_margin, violations, infeasible, err, xs, us, seconds)


def batch_setup(ctrl: OptimizationFreeController, x0: Any, disturbance: Any,
                steps: int | None, trials: int | None, E: Any
                ) -> tuple[np.ndarray, np.ndarray, bool, Disturbance | None,
                           np.ndarray | None, np.ndarray, int, int]:
    """Check the arguments of ``simulate_batch`` and solve the plan LPs of the resets.

    Returns ``(X, C, single, gen, Wseq, Em, T, steps)``: the (T, n) initial states, the
    (T, N, m) plan corrections (one LP for a common x0, one per trial otherwise), whether
    x0 is common, the generator or the (T, steps, p) disturbance array, the (n, p)
    disturbance input matrix, the number of trials and of steps.
    """
    n, m, N = ctrl.n, ctrl.m, ctrl.N
    X0, single = as_points("x0", x0, n)
    from .disturbances import Disturbance
    gen: Disturbance | None = None
    if isinstance(disturbance, Disturbance):
        gen = disturbance
        if steps is None:
            raise InvalidInputError("simulate_batch: give steps with a generator")
        if single:
            if trials is None:
                raise InvalidInputError("simulate_batch: give trials with a common x0 "
                                        "and a generator")
            T = int(trials)
        else:
            T = X0.shape[0]
        Wseq = None
    else:
        Wseq = np.asarray(disturbance, dtype=float)
        if Wseq.ndim != 3:
            raise InvalidInputError("simulate_batch: disturbance must have shape "
                                    f"(T, steps, p); got {Wseq.shape}")
        T = Wseq.shape[0]
        if steps is None:
            steps = Wseq.shape[1]
        if Wseq.shape[1] < steps:
            raise InvalidInputError(f"simulate_batch: disturbance has {Wseq.shape[1]} "
                                    f"steps, fewer than steps = {steps}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise InvalidInputError(f"simulate_batch: steps must be a non-negative integer; "
                                f"got {steps!r}")
    steps = int(steps)
    p = n if E is None else np.asarray(E).shape[1]
    Em = np.eye(n) if E is None else np.asarray(E, dtype=float).reshape(n, p)
    if Wseq is not None and Wseq.shape[2] != p:
        raise DimensionMismatchError(
            f"simulate_batch: disturbance has {Wseq.shape[2]} components but E has {p} "
            "columns")
    if single:
        C = np.broadcast_to(ctrl.solve_plan(X0[0]).c, (T, N, m))
        X = np.repeat(X0, T, axis=0)
    else:
        if X0.shape[0] != T:
            raise DimensionMismatchError(
                f"simulate_batch: {X0.shape[0]} initial states for {T} trials")
        C = np.stack([ctrl.solve_plan(x).c for x in X0])
        X = X0.copy()
    return X, C, single, gen, Wseq, Em, T, steps
