"""The optimization-free robust controller of chapter 4, (4.5)–(4.13).

Offline (construction): the tightened sets Ω_i of (4.6) by support functions (4.52), the
terminal set X_f (4.9)–(4.10), the stacked constraint system of C(x) and the fused
matrices of the online step.  At ``reset(x0)``: the one LP that finds a feasible plan.
Online: the shift-and-correct update (4.11)–(4.12), which is pure arithmetic.

A useful identity behind the online step
----------------------------------------
Write the plan in correction form, ``u_i* = K x_i* + c_i``.  Then (4.11) says exactly
that the corrections shift, ``c_i(k+1) = c_{i+1}(k)`` with ``c_{N−1}(k+1) = 0``:

    u_i*(x(k+1)) − K x_i*(x(k+1)) = u_{i+1}*(x(k)) − K x_{i+1}*(x(k)),

so after the LP at k = 0 the law (4.13) is ``u(k) = K x(k) + c_k`` with ``c_k = 0`` for
k ≥ N, and the whole plan at time k is determined by x(k) and the remaining corrections.
The online step therefore evaluates one fused affine map of the measured state: the
input ``K x + c_k``, the predicted successor ``A_K x + B c_k`` (for the consistency check
of the next measurement) and nothing else.

Modules
-------
This module holds the controller and its result types.  The stacked rows of C(x), the
plan LP and the rows of W for the online check are in
:mod:`controllers.robust._plan_lp`; the online step in
:mod:`controllers.robust._online_step`; the batch verification (argument checks and the
vectorised loop of :meth:`OptimizationFreeController.simulate_batch`) in
:mod:`controllers.robust._batch_loop`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, overload

import numpy as np

from robustsets import Polytope, ProjectedPolytope
from robustsets.errors import (
    DisturbanceOutOfBoundsError,
    InvalidInputError,
)
from robustsets.tolerance import Tolerance, resolve
from robustsets.validation import as_vector, check_choice, tolerance_argument

from ._batch_loop import batch_loop, batch_setup
from ._online_step import numpy_step, python_step
from ._plan_lp import disturbance_rows, plan_corrections, stacked_system
from .constraints import SetLike, backward_region, halfspaces, tightened_design

__all__ = ["OptimizationFreeController", "Plan", "OutOfBounds", "BatchResult"]

OBJECTIVES = ("l1", "linf", "margin")
ON_VIOLATION = ("raise", "flag", "ignore")
FAST_PATHS = ("auto", "python", "numpy")
#: largest (m + n + rows of W) · n for which ``fast_path="auto"`` picks the unrolled step
PYTHON_STEP_MAX_WORK = 256


@dataclass(frozen=True)
class Plan:
    """A feasible plan of C(x) (4.5)–(4.7).

    Attributes
    ----------
    u : numpy.ndarray
        (N, m) inputs, ``u[i] = K x[i] + c[i]``.
    x : numpy.ndarray
        (N+1, n) predicted states, ``x[i+1] = A x[i] + B u[i]``.
    c : numpy.ndarray
        (N, m) corrections.
    margin : float
        Smallest slack of the constraints of C(x) (rows of unit norm in (u, x)).
    """

    u: np.ndarray
    x: np.ndarray
    c: np.ndarray
    margin: float


@dataclass(frozen=True)
class OutOfBounds:
    """A measured disturbance outside W, recorded with ``on_violation="flag"``.

    Attributes
    ----------
    step : int
        Step index k of the measurement.
    w : numpy.ndarray
        The measured disturbance x(k+1) − A x(k) − B u(k).
    excess : float
        Its largest excess over W's unit-row inequalities.
    """

    step: int
    w: np.ndarray
    excess: float


@dataclass
class BatchResult:
    """Outcome of :meth:`OptimizationFreeController.simulate_batch`.

    Attributes
    ----------
    x_final : numpy.ndarray
        (T, n) final states.
    margins : numpy.ndarray
        (T,) smallest slack of the original constraints Ω over each run (negative means
        a violation).
    violations : int
        Number of (trial, step) pairs with a constraint violation beyond the tolerance
        policy.
    plan_infeasible : int or None
        Number of (trial, step) pairs at which the shifted plan violated C(x(k))
        (recursive feasibility, Thm 4.2.1); ``None`` if not checked.
    error_bound : numpy.ndarray or None
        (T,) final ``‖x(k) − e(k)‖``, where e(k+1) = A_K e(k) + w(k), e(0) = 0, lies in
        F_K: an upper bound on the distance d(x(k), F_K) (Thm 4.2.2); ``None`` if not
        tracked.
    x : numpy.ndarray or None
        (T, steps+1, n) trajectories when ``store=True``.
    u : numpy.ndarray or None
        (T, steps, m) inputs when ``store=True``.
    seconds : float
        Wall time of the loop.
    """

    x_final: np.ndarray
    margins: np.ndarray
    violations: int
    plan_infeasible: int | None
    error_bound: np.ndarray | None
    x: np.ndarray | None = None
    u: np.ndarray | None = None
    seconds: float = 0.0

    @property
    def min_margin(self) -> float:
        """Smallest constraint margin over all runs and steps (negative = violated)."""
        return float(np.min(self.margins)) if self.margins.size else float("inf")

    @property
    def status(self) -> str:
        """``"satisfied"`` when no constraint was violated, else ``"violated"``."""
        return "satisfied" if self.violations == 0 else "violated"


class OptimizationFreeController:
    """Robust controller of chapter 4: one LP at start-up, then shift-and-correct.

    For x(k+1) = A x(k) + B u(k) + w(k), w ∈ W, (u, x) ∈ Ω (4.1)–(4.2), with u = K x and
    A_K = A + B K Schur stable, the controller keeps a plan satisfying C(x(k)):

    * (4.5) x_0 = x, x_{i+1} = A x_i + B u_i;
    * (4.6) (u_i, x_i) ∈ Ω_i,  Ω_0 = Ω,  Ω_{i+1} = Ω_i ⊖ [K; I] A_K^i W;
    * (4.7) x_N ∈ X_f, with X_f robust invariant for x+ = A_K x + w, w ∈ A_K^N W (4.9)
      and [K; I] X_f ⊆ Ω_N (4.10).

    ``reset(x0)`` solves one LP for a feasible plan; each later call applies (4.11)–(4.13)
    without optimisation.  Thm 4.2.1: the constraints (4.2) hold and C(x(k)) stays
    feasible for every disturbance sequence in W; Thm 4.2.2: d(x(k), F_K) → 0, where F_K
    is the minimal RPI set of x+ = A_K x + w, from every x0 in R = {x : C(x) feasible}.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    B : (n, m) array_like
        Input matrix.
    K : (m, n) array_like
        Feedback gain, u = K x convention; A + B K Schur stable.
    W : ConvexSet in R^n
        Disturbance set (bounded; may be lower-dimensional, e.g. {B_w w : |w| <= 0.2}).
        A Zonotope (e.g. ``rs.Zonotope.from_box``) keeps every offline step closed-form
        or LP-only, which is what 10-state plants need.  Any other
        :class:`robustsets.ConvexSet` (an ellipsoid, a norm ball) works too: the design
        uses only its support function; the online check of the measured disturbance
        needs inequalities of W, so such a W requires ``on_violation="ignore"``.
    Omega : Polytope in R^{m+n}
        Mixed constraints on (u, x), u first (4.2).
    N : int >= 1
        Horizon.
    terminal_set : Polytope in R^n, optional
        X_f; checked against (4.9)–(4.10).  Default: the maximal RPI set of
        x+ = A_K x + w, w ∈ A_K^N W, inside X_N = {x : (K x, x) ∈ Ω_N} (as in 4.4), from
        ``robustsets.max_rpi``.
    objective : {"l1", "linf", "margin"}
        Objective of the reset LP over the corrections c (u_i = K x_i + c_i):
        ``"l1"`` minimises Σ|c_i| (default: sparse corrections, c = 0 whenever the pure
        K-law is feasible), ``"linf"`` minimises max|c_i|, ``"margin"`` maximises the
        smallest slack of C(x) (a plan deep inside the constraints).
    on_violation : {"raise", "flag", "ignore"}
        What to do when a measured disturbance x(k+1) − A x(k) − B u(k) leaves W (by
        more than ``disturbance_tol``): raise DisturbanceOutOfBoundsError, record an
        :class:`OutOfBounds` in :attr:`out_of_bounds` and go on, or skip the check.  The
        guarantees hold only inside W.
    disturbance_tol : float, optional
        Accepted excess of the measured disturbance over W's (unit-row) inequalities.
        Default ``10^3 · tol.feasibility · max(1, max |h_W|)`` (1e-6 for unit-scale
        data): room for the rounding of plant and controller arithmetic.
    fast_path : {"auto", "python", "numpy"}
        Implementation of the online step: unrolled float arithmetic generated for this
        system (fastest for small n, m) or preallocated NumPy buffers.  ``"auto"`` picks
        the former when (m + n + rows of W) · n <= :data:`PYTHON_STEP_MAX_WORK` (256:
        measured on the chain of masses, the unrolled step is 3x faster at n = 6, equal at
        n = 8, and the fused NumPy product faster from n = 12 on).
    tolerance : Tolerance, optional
        Tolerance policy.
    terminal_options : dict, optional
        Keyword arguments passed to ``robustsets.max_rpi`` for the default X_f.
    tol : Tolerance, optional
        Deprecated spelling of ``tolerance``.

    Raises
    ------
    InvalidInputError, DimensionMismatchError
        Bad shapes, options or sets; a given terminal set violating (4.9)–(4.10).
    UnstableSystemError
        A + B K not Schur stable.
    InfeasibleError
        Ω_N or the default terminal set is empty.

    Notes
    -----
    Offline cost: N batched support evaluations of W (4.52), the terminal set, and the
    stacked system of C(x) with N r + q rows.  ``reset``: one LP with 2 N m variables.
    Online: O((m + n + r_W) n) flops, no set operation, solver or allocation beyond the
    returned input.
    """

    def __init__(self, A: Any, B: Any, K: Any, W: SetLike, Omega: Polytope, N: int,
                 terminal_set: Polytope | None = None, *, objective: str = "l1",
                 on_violation: str = "raise", disturbance_tol: float | None = None,
                 fast_path: str = "auto", tolerance: Tolerance | None = None,
                 terminal_options: dict | None = None, tol: Tolerance | None = None):
        self.tolerance = resolve(tolerance_argument("OptimizationFreeController", tolerance,
                                                    tol=tol))
        check_choice("objective", objective, OBJECTIVES)
        check_choice("on_violation", on_violation, ON_VIOLATION)
        check_choice("fast_path", fast_path, FAST_PATHS)
        self.objective = objective
        self.on_violation = on_violation
        d = tightened_design(A, B, K, W, Omega, N, terminal_set, self.tolerance, terminal_options)
        self.design = d
        self.A, self.B, self.K, self.AK = d.A, d.B, d.K, d.AK
        self.n, self.m, self.N = d.n, d.m, d.N
        n, m, N = self.n, self.m, self.N
        self.W, self.W_N, self.X_N = d.W, d.W_N, d.X_N
        self.spectral_radius = d.spectral_radius
        self.omega = d.omega
        self.Omega = Omega
        self._AKpow = d.AK_powers
        self._GK = d.GK
        self.offsets, self.bounds = d.offsets, d.bounds
        self.terminal_set = d.terminal_set
        self._F, self._f = halfspaces(self.terminal_set, self.tolerance)

        self._build_stacked()
        self._build_consistency(disturbance_tol)
        self._region: Polytope | None = None
        self.out_of_bounds: list[OutOfBounds] = []
        self._c: np.ndarray | None = None
        self._x0: np.ndarray | None = None
        self._want_python = fast_path == "python" or (
            fast_path == "auto" and (m + n + self._Hw.shape[0]) * n <= PYTHON_STEP_MAX_WORK)
        self._step: Callable[[Any], np.ndarray] = self._unset_step
        self._state: Callable[[], tuple[int, bool, np.ndarray]] | None = None

    # ------------------------------------------------------------------ offline data
    def _build_stacked(self) -> None:
        """Stack C(x) as ``Hx x + Hc c <= h`` in the corrections c = (c_0, ..., c_{N−1})."""
        self.Hx, self.Hc, self.h, self._Gam = stacked_system(
            self.AK, self.B, self.omega.Gu, self._GK, self._AKpow, self.bounds, self._F,
            self._f, self.N)
        self._Phi = self._AKpow
        self._stage_rows = self.omega.rows

    @property
    def tol(self) -> Tolerance:
        """Deprecated alias of :attr:`tolerance` (the tolerance policy)."""
        warnings.warn("OptimizationFreeController.tol is deprecated; use .tolerance",
                      DeprecationWarning, stacklevel=2)
        return self.tolerance

    def _build_consistency(self, disturbance_tol: float | None) -> None:
        """Inequalities of W for the online check of the measured disturbance (which W
        give rows: ``_plan_lp.disturbance_rows``), and the tolerance of that check."""
        Hw, hw = disturbance_rows(self.W, self.on_violation, self.n, self.tolerance)
        self._Hw, self._hw = Hw, hw
        if disturbance_tol is None:
            scale = max(1.0, float(np.max(np.abs(hw)))) if hw.size else 1.0
            disturbance_tol = 1e3 * self.tolerance.feasibility * scale
        if not np.isfinite(disturbance_tol) or disturbance_tol < 0:
            raise InvalidInputError(
                f"disturbance_tol must be a non-negative number; got {disturbance_tol}")
        self.disturbance_tol = float(disturbance_tol)

    def tightened_sets(self) -> list[Polytope]:
        """``[Ω_0, ..., Ω_N]`` of (4.6) as Polytopes in (u, x) (same rows, shifted bounds).

        Returns
        -------
        list of Polytope
            N + 1 H-polytopes (no conversion).
        """
        G = np.hstack([self.omega.Gu, self.omega.Gx])
        return [Polytope.from_hrep(G, self.bounds[i], tolerance=self.tolerance)
                for i in range(self.N + 1)]

    def lifted_polyhedron(self) -> Polytope:
        """The polyhedron of C(x) in (x, c_0, ..., c_{N−1}) space (dimension n + N m).

        Returns
        -------
        Polytope
            ``{(x, c) : Hx x + Hc c <= h}`` (stored rows, no conversion).
        """
        return Polytope.from_hrep(np.hstack([self.Hx, self.Hc]), self.h,
                                  tolerance=self.tolerance)

    @overload
    def region_of_attraction(self, representation: Literal["polytope"] = ...) -> Polytope: ...

    @overload
    def region_of_attraction(self, representation: str) -> Polytope | ProjectedPolytope: ...

    def region_of_attraction(self, representation: str = "polytope"
                             ) -> Polytope | ProjectedPolytope:
        """R = {x : C(x) feasible} of Thm 4.2.2 (the Polytope is computed once, cached).

        Parameters
        ----------
        representation : {"polytope", "implicit"}
            The explicit Polytope (default), or the lifted polyhedron of C(x) kept
            implicit: ``{x : ∃c, H_x x + H_c c <= h}`` as a
            :class:`~robustsets.ProjectedPolytope` in ``(x, c_0, ..., c_{N−1})``.

        Returns
        -------
        Polytope or ProjectedPolytope
            R, the projection onto x of the lifted polyhedron of C(x).

        Notes
        -----
        ``"polytope"``: the exact backward recursion R_N = X_f, R_i = proj_x{(x, c) :
        ((K x + c, x) ∈ Ω_i, A_K x + B c ∈ R_{i+1}} (N projections from R^{n+m});
        projections are exponential in n, so this is for low-dimensional plants (the
        controller itself never needs R: its reset LP decides x0 ∈ R).
        ``"implicit"``: no projection, O(1) (the rows of the reset LP); membership and
        support are one LP each in n + N m variables, at any plant size.
        """
        check_choice("representation", representation, ("polytope", "implicit"),
                     where="OptimizationFreeController.region_of_attraction")
        if representation == "implicit":
            return ProjectedPolytope.from_rows(self.Hx, self.Hc, self.h,
                                               tolerance=self.tolerance)
        if self._region is None:
            stage = np.broadcast_to(self.omega.Gu, (self.omega.rows, self.m))
            sets = backward_region(self.terminal_set, self._GK, np.asarray(stage),
                                   self.bounds[: self.N], self.AK, self.B, self.tolerance)
            self._region = sets[0]
        return self._region

    # ------------------------------------------------------------------ the one LP
    def solve_plan(self, x0: Any) -> Plan:
        """The LP (4.5)–(4.7) for state x0 with the chosen objective; no state change.

        Parameters
        ----------
        x0 : (n,) array_like
            The state.

        Returns
        -------
        Plan
            A feasible plan of C(x0).

        Raises
        ------
        InfeasibleError
            x0 ∉ R.

        Notes
        -----
        One LP in 2 N m (or N m + 1) variables with N r + q + 2 N m rows.
        """
        x0 = as_vector("x0", x0, size=self.n)
        c = plan_corrections(self.Hx, self.Hc, self.h, x0, self.objective, self.tolerance)
        return self._plan_from(x0, c.reshape(self.N, self.m))

    def _plan_from(self, x0: np.ndarray, c: np.ndarray) -> Plan:
        N, n = self.N, self.n
        x = np.empty((N + 1, n))
        u = np.empty((N, self.m))
        x[0] = x0
        for i in range(N):
            u[i] = self.K @ x[i] + c[i]
            x[i + 1] = self.A @ x[i] + self.B @ u[i]
        slack = self.h - self.Hx @ x0 - self.Hc @ c.reshape(-1)
        return Plan(u, x, c.copy(), float(np.min(slack)))

    def reset(self, x0: Any) -> Plan:
        """Solve the one LP for the current state x0 and start a new run.

        Parameters
        ----------
        x0 : (n,) array_like
            The current state.

        Returns
        -------
        Plan
            The feasible plan; the next call ``ctrl(x0)`` returns its first input u_0.

        Raises
        ------
        InfeasibleError
            x0 ∉ R.
        """
        plan = self.solve_plan(x0)
        self._c = plan.c.copy()
        self._x0 = plan.x[0].copy()
        self.out_of_bounds = []
        self._make_step()
        self._step = self._first_step
        return plan

    # ------------------------------------------------------------------ online step
    def __call__(self, x: Any) -> np.ndarray:
        """u(k) = κ_N*(x(k)) (4.13): the first input of the plan for the measured state.

        Parameters
        ----------
        x : (n,) array_like
            The measured state.

        Returns
        -------
        numpy.ndarray
            (m,) input.

        Notes
        -----
        The first call after :meth:`reset` must pass the same state x0; each later call
        passes the next measured state and performs one step of (4.11)–(4.12) (with the
        consistency check of the measured disturbance).  Calling without a reset first
        runs :meth:`reset` on x.
        """
        return self._step(x)

    def _unset_step(self, x: Any) -> np.ndarray:
        self.reset(x)
        return self._step(x)

    def _first_step(self, x: Any) -> np.ndarray:
        xv = as_vector("x", x, size=self.n)
        x0 = self._x0
        assert x0 is not None
        if np.max(np.abs(xv - x0)) > self.tolerance.equality * max(1.0, float(np.max(np.abs(x0)))):
            raise InvalidInputError(
                "the first call after reset(x0) must pass the same state x0; call "
                "reset(x) to start from a new state")
        self._step = self._fast
        return self._fast(xv)

    def _report(self, k: int, w: Any, excess: float) -> None:
        w = np.asarray(w, dtype=float)
        if self.on_violation == "raise":
            raise DisturbanceOutOfBoundsError(
                f"step {k}: the measured disturbance x(k+1) − A x(k) − B u(k) = {w} lies "
                f"outside W by {excess:.3e} (tolerance {self.disturbance_tol:.1e}); the "
                "guarantees of Thm 4.2.1–4.2.2 hold only for w ∈ W")
        self.out_of_bounds.append(OutOfBounds(k, w, float(excess)))

    def _offsets(self) -> np.ndarray:
        """Per-step constants [c_k; B c_k] for k = 0..N−1 and zeros for k >= N: (N+1, m+n)."""
        assert self._c is not None
        off = np.zeros((self.N + 1, self.m + self.n))
        off[: self.N, : self.m] = self._c
        off[: self.N, self.m:] = self._c @ self.B.T
        return off

    def _make_step(self) -> None:
        check = self.on_violation != "ignore"
        if self._want_python:
            self._fast, self._state = python_step(
                self.K, self.AK, self._Hw, self._hw, self._offsets(), self.N,
                self.disturbance_tol, check, self._report)
        else:
            self._fast, self._state = numpy_step(
                self.K, self.AK, self._Hw, self._hw, self._offsets(), self.N,
                self.disturbance_tol, check, self._report)

    @property
    def step_index(self) -> int:
        """Number of inputs computed since the last reset."""
        return 0 if self._state is None else self._state()[0]

    def current_plan(self) -> Plan:
        """The plan (4.11)–(4.12) for the last measured state (after at least one call).

        Returns
        -------
        Plan
            The shifted plan with the remaining corrections.

        Raises
        ------
        InvalidInputError
            Before the first call after a reset.
        """
        if self._state is None or self._c is None or not self._state()[1]:
            raise InvalidInputError("current_plan: call reset(x0) and ctrl(x0) first")
        k, _, x = self._state()
        t = k - 1
        c = np.zeros((self.N, self.m))
        rem = max(0, self.N - t)
        if rem:
            c[:rem] = self._c[t:t + rem]
        return self._plan_from(x, c)

    # ------------------------------------------------------------------ batch verification
    def simulate_batch(self, x0: Any, disturbance: Any, steps: int | None = None, *,
                       trials: int | None = None, E: Any = None, check_plans: bool = False,
                       track_error: bool = False, store: bool = False, seed: int | None = None,
                       check_disturbance: bool = True) -> BatchResult:
        """Closed loop for many disturbance sequences at once, as array arithmetic.

        Parameters
        ----------
        x0 : (n,) or (T, n)
            A common initial state (one LP) or one per trial (one LP each).
        disturbance : (T, steps, p) array, or a generator from
            :mod:`controllers.robust.disturbances` (called as ``gen(k, X)`` on the (T, n)
            batch of states after ``gen.reset(T, seed)``).
        steps : int
            Number of steps (taken from the array when omitted).
        trials : int
            Number of runs T for a common x0 and a generator.
        E : (n, p), optional
            Disturbance input matrix: the state receives ``E w``; default identity.
        check_plans : bool
            Check at every step that the shifted plan satisfies C(x(k)) (Thm 4.2.1):
            ``Hx x(k) + Hc c(k) <= h`` for all trials.
        track_error : bool
            Propagate e(k+1) = A_K e(k) + w(k), e(0) = 0 (so e(k) ∈ F_K) and return
            ``‖x(k) − e(k)‖`` at the end: an upper bound on d(x(k), F_K) (Thm 4.2.2).
        store : bool
            Keep the (T, steps+1, n) trajectories and (T, steps, m) inputs.
        seed : int, optional
            Seed of the generator (with a generator).
        check_disturbance : bool
            Raise DisturbanceOutOfBoundsError if a sampled disturbance lies outside W: by
            W's rows (within ``disturbance_tol``), or by ``W.contains`` when the
            controller holds no rows of W (``on_violation="ignore"``).

        Returns
        -------
        BatchResult
            Margins, violation counts and (optionally) trajectories.

        Notes
        -----
        Each step costs a few (T, n) × (n, ·) matrix products: u = X Kᵀ + c_k,
        X ← X A_Kᵀ + B c_k + W_k, margins X (G_u K + G_x)ᵀ.  No LP after the resets.
        """
        X, C, single, gen, Wseq, Em, T, steps = batch_setup(self, x0, disturbance, steps,
                                                            trials, E)
        return batch_loop(self, X, C, single, gen, seed, Wseq, Em, T, steps,
                          check_plans=check_plans, check_disturbance=check_disturbance,
                          track_error=track_error, store=store)
