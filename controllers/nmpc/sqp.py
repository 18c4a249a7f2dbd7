"""Active-set SQP in closed form (section 2.2.1) and the shared iteration engine.

Each iteration linearises the problem along the current iterate (one vectorised pass),
solves the equality-constrained QP (2.75) of the working set by the recursion
(2.76)-(2.77) (module :mod:`~controllers.nmpc.recursion`), and then

1. takes the largest step ``alpha <= 1`` that keeps the linearised non-working
   constraints feasible (2.78); the blocking constraint joins the working set;
2. after a full step, drops the working constraint with the most negative multiplier
   (section 2.2.1, last paragraph);
3. stops when ‖Λ‖ (2.83, :mod:`~controllers.nmpc.kkt`) is below ``tol``.

The iterate holds x, u and the multipliers; the QP carries the defects of the dynamics
and of the working constraints, so steps from infeasible points (e.g. the InPA-SQP
start with δx0 = x0 - x(0) ≠ 0, (2.79)) are the same recursion.  Steps are safeguarded
by an ℓ1 merit line search; a full step is also accepted when it reduces ‖Λ‖
(avoids the Maratos effect).  A working set whose linearisation is inconsistent
(:math:`\\hat C_x(0)\\delta x_0 \\neq -\\hat c(0)`, Appendix A) is handled by the LP (A.1).

:class:`ActiveSetSQP` starts from a trajectory that satisfies the dynamics from the
measured state (the thesis's SQP baseline, "x0 - x(0) = 0, H_u ≠ 0");
:class:`~controllers.nmpc.InPASQP` starts from the predicted trajectory and lets the
first step carry the neighboring-extremal correction.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustsets.errors import (
    InfeasibleError,
    InvalidInputError,
    NotConvergedError,
    NumericalError,
)
from robustsets.tolerance import Tolerance, resolve

from .kkt import kkt_components, kkt_residual
from .lp import lp_direction
from .multipliers import adjoint_costates
from .problem import Linearization, OptimalControlProblem
from .recursion import EQPData, Factorization, factorize
from .result import NMPCResult

__all__ = ["ActiveSetSQP", "Iterate", "build_eqp", "project_hessians"]


@dataclass
class Iterate:
    """Primal-dual iterate with working sets."""

    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    mub: np.ndarray
    Wc: np.ndarray
    Wb: np.ndarray

    def copy(self) -> Iterate:
        return Iterate(*(a.copy() for a in (self.x, self.u, self.lam, self.mu, self.mub,
                                             self.Wc, self.Wb)))

    def shifted(self, ocp: OptimalControlProblem) -> Iterate:
        """Shift by one stage; the last input and multipliers are repeated."""
        u = np.vstack([self.u[1:], self.u[-1:]])
        x = np.vstack([self.x[1:], ocp.model.dynamics_point(self.x[-1], u[-1])[None]])
        return Iterate(
            x=x, u=u,
            lam=np.vstack([self.lam[1:], self.lam[-1:]]),
            mu=np.vstack([self.mu[1:], self.mu[-1:]]),
            mub=np.vstack([self.mub[1:], self.mub[-1:]]),
            Wc=np.vstack([self.Wc[1:], self.Wc[-1:]]),
            Wb=np.vstack([self.Wb[1:], self.Wb[-1:]]),
        )


def build_eqp(lin: Linearization, it: Iterate, affine: bool = True) -> EQPData:
    """QP data (2.75)/(2.79) at a linearisation for the iterate's working set."""
    N = lin.fx.shape[0]
    nx = lin.fx.shape[1]
    z = 1.0 if affine else 0.0
    return EQPData(
        fx=lin.fx, fu=lin.fu, Hxx=lin.Hxx, Hxu=lin.Hxu, Huu=lin.Huu, S_N=lin.Sxx_N,
        hx=lin.hx * z if not affine else lin.hx, hu=lin.Hu if affine else np.zeros_like(lin.Hu),
        d=lin.defect if affine else np.zeros((N, nx)),
        Cx=lin.Cx, Cu=lin.Cu, c=lin.C if affine else np.zeros_like(lin.C),
        Cbx=lin.Cbx, cb=lin.Cb if affine else np.zeros_like(lin.Cb), Wc=it.Wc, Wb=it.Wb,
    )


def project_hessians(data: EQPData, regularization: float) -> EQPData:
    """Eigenvalue projection of each stage Hessian and of S(N) onto ``>= delta I``.

    ``delta = regularization * max(1, ||H_k||_max)`` per stage.  Vectorised over the
    horizon (one batched ``eigh``), O(N (n + m)^3).
    """
    nx = data.Hxx.shape[1]
    H = np.concatenate(
        [np.concatenate([data.Hxx, data.Hxu], axis=2),
         np.concatenate([np.swapaxes(data.Hxu, 1, 2), data.Huu], axis=2)], axis=1)
    w, V = np.linalg.eigh(H)
    floor = regularization * np.maximum(1.0, np.abs(H).max(axis=(1, 2)))
    w = np.maximum(w, floor[:, None])
    Hp = (V * w[:, None, :]) @ np.swapaxes(V, 1, 2)
    wN, VN = np.linalg.eigh(data.S_N)
    wN = np.maximum(wN, regularization * max(1.0, float(np.abs(data.S_N).max())))
    SN = (VN * wN) @ VN.T
    return EQPData(
        fx=data.fx, fu=data.fu, Hxx=Hp[:, :nx, :nx], Hxu=Hp[:, :nx, nx:], Huu=Hp[:, nx:, nx:],
        S_N=SN, hx=data.hx, hu=data.hu, d=data.d, Cx=data.Cx, Cu=data.Cu, c=data.c,
        Cbx=data.Cbx, cb=data.cb, Wc=data.Wc, Wb=data.Wb,
    )


def _result_from(
    ocp: OptimalControlProblem, it: Iterate, lin: Linearization, x0: np.ndarray, **kw: Any
) -> NMPCResult:
    comp = kkt_components(lin, it.x, x0, it.mu, it.mub)
    return NMPCResult(
        u=it.u.copy(), x=it.x.copy(), lam=it.lam.copy(), mu=it.mu.copy(), mubar=it.mub.copy(),
        active=it.Wc.copy(), active_state=it.Wb.copy(), kkt_residual=kkt_residual(comp),
        kkt_components=comp, objective=lin.objective, x0=x0.copy(), **kw,
    )


class ActiveSetSQP:
    """Active-set SQP with the closed-form QP solution (2.74)-(2.78).

    Parameters
    ----------
    ocp
        The problem.
    tol
        Stopping tolerance on ‖Λ‖_∞ (2.83); default ``tol_policy.kkt``.
    max_iter
        Iteration cap (QP solves per call).
    tol_policy
        :class:`~robustsets.tolerance.Tolerance` (rank decisions, feasibility).
    line_search
        Safeguard steps with the ℓ1 merit line search (default True).
    convexify
        Hessian convexification rule for non-convex problems:

        ``"auto"`` (default): use the exact Hessian of the Lagrangian whenever the QP is
        strictly convex on its feasible set (every reduced :math:`Z_{uu}(k) \\succ 0`, the
        condition of Theorem 2.1.1 -- always true near a solution satisfying it, so the
        local convergence stays quadratic); otherwise replace every stage Hessian
        :math:`[H_{xx}, H_{xu}; H_{ux}, H_{uu}]` and :math:`S(N)` by its eigenvalue
        projection onto :math:`\\succeq \\delta I` with
        :math:`\\delta = \text{regularization}\\cdot\\max(1, \\|H\\|)`.
        ``"reduced"``: shift only the failing reduced :math:`Z_{uu}(k)` by
        :math:`\tau_k I` (:func:`~controllers.nmpc.recursion.factorize`).
        ``"project"``: always project.  ``"none"``: raise on a non-convex QP.
    regularization
        Relative floor δ of the convexification.
    raise_on_failure
        Raise :class:`~robustsets.errors.NotConvergedError` (or
        :class:`~robustsets.errors.InfeasibleError`) instead of returning an
        unconverged result (default True: never a silently wrong control).
    lp_trust_region
        Box half-width of the LP (A.1) direction.

    Notes
    -----
    Cost per iteration: O(N (n + m)^3) for the recursion plus one vectorised evaluation
    of the derivatives; memory O(N (n + m)^2).
    """

    method = "sqp"

    def __init__(
        self,
        ocp: OptimalControlProblem,
        tol: float | None = None,
        *,
        max_iter: int = 100,
        tol_policy: Tolerance | None = None,
        line_search: bool = True,
        convexify: str = "auto",
        regularization: float = 1e-8,
        raise_on_failure: bool = True,
        lp_trust_region: float = 1.0,
    ):
        if not isinstance(ocp, OptimalControlProblem):
            raise InvalidInputError(
                f"ocp must be an OptimalControlProblem, got {type(ocp).__name__}"
            )
        self.ocp = ocp
        self.tol_policy = resolve(tol_policy)
        self.tol = float(self.tol_policy.kkt if tol is None else tol)
        if not (np.isfinite(self.tol) and self.tol > 0):
            raise InvalidInputError(f"tol must be positive, got {tol!r}")
        if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 0:
            raise InvalidInputError(f"max_iter must be a non-negative int, got {max_iter!r}")
        self.max_iter = max_iter
        self.line_search = line_search
        if convexify not in ("auto", "reduced", "project", "none"):
            raise InvalidInputError(
                f"convexify must be 'auto', 'reduced', 'project' or 'none', got {convexify!r}"
            )
        self.convexify = convexify
        self.regularization = float(regularization)
        self.raise_on_failure = raise_on_failure
        self.lp_trust_region = float(lp_trust_region)
        self.last_result: NMPCResult | None = None
        self._last_iterate: Iterate | None = None

    # ------------------------------------------------------------------ public API
    def solve(
        self,
        x0: Any,
        warm_start: NMPCResult | None = None,
        *,
        u_init: Any = None,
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

        Returns
        -------
        NMPCResult
        """
        x0 = self.ocp.check_state(x0, "x0")
        if warm_start is not None:
            it = self._iterate_from_result(warm_start)
            it = self._prepare(x0, it)
        else:
            it = self._cold_iterate(x0, u_init)
        return self._run(x0, it)

    def step(self, x_measured: Any, *, shift: bool = True) -> NMPCResult:
        """One MPC step (2.84)-(2.86): warm start from the previous solution.

        The previous solution is shifted by one stage (``shift=True``); its first state
        is the prediction x̂ and δx0 = x_measured - x̂.  Without a previous solution this
        is :meth:`solve`.
        """
        x0 = self.ocp.check_state(x_measured, "x_measured")
        if self._last_iterate is None:
            return self.solve(x0)
        it = self._last_iterate.shifted(self.ocp) if shift else self._last_iterate.copy()
        predicted = it.x[0].copy()
        it = self._prepare(x0, it)
        res = self._run(x0, it)
        res.predicted_x0 = predicted
        res.dx0 = x0 - predicted
        return res

    def reset(self) -> None:
        """Forget the stored solution (the next :meth:`step` solves from scratch)."""
        self.last_result = None
        self._last_iterate = None

    # ------------------------------------------------------------------ guesses
    def _iterate_from_result(self, res: NMPCResult) -> Iterate:
        ocp = self.ocp
        x, u = ocp.check_trajectory(res.x, res.u)
        return Iterate(x.copy(), u.copy(), res.lam.copy(), res.mu.copy(), res.mubar.copy(),
                       res.active.copy(), res.active_state.copy())

    def _cold_iterate(self, x0: np.ndarray, u_init: Any) -> Iterate:
        ocp = self.ocp
        N, nu, nx = ocp.N, ocp.nu, ocp.nx
        if u_init is None:
            u = np.zeros((N, nu))
        else:
            u = np.asarray(u_init, dtype=float)
            if u.shape != (N, nu):
                raise InvalidInputError(f"u_init must have shape {(N, nu)}, got {u.shape}")
        x = ocp.simulate(x0, u)
        if not np.all(np.isfinite(x)):
            raise NumericalError("the initial rollout diverged; pass a better u_init")
        it = Iterate(x, u, np.zeros((N + 1, nx)), np.zeros((N, ocp.nc)),
                     np.zeros((N + 1, ocp.ncs)), np.zeros((N, ocp.nc), bool),
                     np.zeros((N + 1, ocp.ncs), bool))
        lin = ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub)
        it.lam = adjoint_costates(lin, it.mu, it.mub)
        return it

    def _prepare(self, x0: np.ndarray, it: Iterate) -> Iterate:
        """SQP baseline: roll the (shifted) inputs out from x0, i.e. x(0) = x0, (2.3) holds."""
        x = self.ocp.simulate(x0, it.u)
        if np.all(np.isfinite(x)):
            it.x = x
        else:
            it.x[0] = x0
        return it

    # ------------------------------------------------------------------ engine
    def _merit(self, it: Iterate, x0: np.ndarray, rho: float) -> tuple[float, float]:
        ocp = self.ocp
        F, Lv, Cv = ocp.model.stage_values(it.x[:-1], it.u)
        Phi = ocp.model.terminal_values(it.x[-1:])[0]
        J = float(np.sum(Lv) + Phi)
        viol = float(np.sum(np.abs(it.x[0] - x0)) + np.sum(np.abs(F - it.x[1:])))
        if ocp.nc:
            viol += float(np.sum(np.abs(Cv[it.Wc])) + np.sum(np.maximum(Cv[~it.Wc], 0.0)))
        if ocp.ncs:
            Cb = ocp.model.state_values(it.x[1:])
            Wb = it.Wb[1:]
            viol += float(np.sum(np.abs(Cb[Wb])) + np.sum(np.maximum(Cb[~Wb], 0.0)))
        if not np.isfinite(J + viol):
            return np.inf, np.inf
        return J + rho * viol, viol

    def _run(self, x0: np.ndarray, it: Iterate) -> NMPCResult:
        ocp = self.ocp
        tol = self.tol
        pol = self.tol_policy
        timing = {"evaluate": 0.0, "factorize": 0.0, "forward": 0.0, "line_search": 0.0}
        t_start = time.perf_counter()
        history: list[float] = []
        rho = 1.0
        status = "max_iterations"
        message = ""
        lin: Linearization | None = None
        cached: Linearization | None = None
        fac: Factorization | None = None
        iterations = 0
        for k_iter in range(self.max_iter + 1):
            t0 = time.perf_counter()
            if cached is not None:
                lin, cached = cached, None
            else:
                lin = ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub)
            timing["evaluate"] += time.perf_counter() - t0
            # violated non-working constraints join the working set
            if ocp.nc:
                newc = (lin.C > tol) & ~it.Wc
                if newc.any():
                    it.Wc |= newc
            if ocp.ncs:
                newb = (lin.Cb > tol) & ~it.Wb
                newb[0] = False
                if newb.any():
                    it.Wb |= newb
            comp = kkt_components(lin, it.x, x0, it.mu, it.mub)
            res_now = kkt_residual(comp)
            history.append(res_now)
            if not np.isfinite(res_now):
                status, message = "numerical_error", "non-finite values along the iterate"
                break
            if res_now <= tol:
                status, message = "converged", f"||Lambda|| = {res_now:.3e} <= tol = {tol:.1e}"
                break
            if k_iter == self.max_iter:
                message = f"{self.max_iter} iterations, ||Lambda|| = {res_now:.3e} > tol"
                break
            iterations += 1
            t0 = time.perf_counter()
            try:
                fac = self._factorize(build_eqp(lin, it))
            except NumericalError as exc:
                status, message = "numerical_error", str(exc)
                break
            timing["factorize"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            dx0 = x0 - it.x[0]
            sol = fac.forward(dx0)
            timing["forward"] += time.perf_counter() - t0
            degenerate = sol.initial_violation > tol or fac.inconsistent > tol
            if degenerate:
                # Appendix A: LP (A.1) for a feasible descent direction
                step = lp_direction(ocp, lin, it, x0, self.lp_trust_region, pol)
                if step is None:
                    status = "infeasible_linearization"
                    message = ("the working set's linearisation is inconsistent "
                               "(Chat_x(0) non-empty) and the LP (A.1) is infeasible")
                    break
                dx, du, keep_c, keep_b = step
                it.x = it.x + dx
                it.u = it.u + du
                drop_c = it.Wc & ~keep_c
                drop_b = it.Wb & ~keep_b
                it.mu[drop_c] = 0.0
                it.mub[drop_b] = 0.0
                it.Wc &= keep_c
                it.Wb &= keep_b
                continue
            dx, du = sol.dx, sol.du
            # blocking constraints (2.78) among non-working constraints
            alpha_b = 1.0
            block: tuple[str, int, int] | None = None
            if ocp.nc:
                dC = np.einsum("kij,kj->ki", lin.Cx, dx[:-1]) + np.einsum("kij,kj->ki", lin.Cu, du)
                cand = (~it.Wc) & (dC > pol.zero)
                if cand.any():
                    a = np.where(cand, -lin.C / np.where(cand, dC, 1.0), np.inf)
                    j = int(np.argmin(a))
                    if a.flat[j] < alpha_b:
                        alpha_b = max(float(a.flat[j]), 0.0)
                        block = ("c", *np.unravel_index(j, a.shape))
            if ocp.ncs:
                dB = np.einsum("kij,kj->ki", lin.Cbx, dx)
                cand = (~it.Wb) & (dB > pol.zero)
                cand[0] = False
                if cand.any():
                    a = np.where(cand, -lin.Cb / np.where(cand, dB, 1.0), np.inf)
                    j = int(np.argmin(a))
                    if a.flat[j] < alpha_b:
                        alpha_b = max(float(a.flat[j]), 0.0)
                        block = ("b", *np.unravel_index(j, a.shape))
            # line search on the l1 merit function
            t0 = time.perf_counter()
            alpha = alpha_b
            new_mult = max(
                float(np.max(np.abs(it.lam + sol.dlam))),
                float(np.max(np.abs(it.mu + sol.dmu))) if ocp.nc else 0.0,
                float(np.max(np.abs(it.mub + sol.dmub))) if ocp.ncs else 0.0,
            )
            rho = max(rho, 1.5 * new_mult + 1.0)
            accepted = True
            trial: Iterate | None = None
            if self.line_search and alpha > 0.0:
                phi0, viol0 = self._merit(it, x0, rho)
                grad = (float(np.sum(lin.Lx * dx[:-1]) + np.sum(lin.Lu * du))
                        + float(lin.Phix @ dx[-1]))
                D = grad - rho * viol0
                accepted = False
                for ls in range(30):
                    trial = self._advance(it, sol, alpha)
                    phi, _ = self._merit(trial, x0, rho)
                    if np.isfinite(phi) and phi <= phi0 + 1e-4 * alpha * min(D, 0.0):
                        accepted = True
                        break
                    if ls == 0 and alpha == 1.0:
                        # accept a full step that reduces ||Lambda|| (Maratos safeguard)
                        tl = ocp.linearize(trial.x, trial.u, trial.lam, trial.mu, trial.mub)
                        rt = kkt_residual(kkt_components(tl, trial.x, x0, trial.mu, trial.mub))
                        if np.isfinite(rt) and rt < 0.9 * res_now:
                            cached = tl
                            accepted = True
                            break
                    alpha *= 0.5
                    if alpha < 1e-12:
                        break
            else:
                trial = self._advance(it, sol, alpha)
            timing["line_search"] += time.perf_counter() - t0
            if not accepted or trial is None:
                status = "line_search_failed"
                message = f"no step decreased the merit function (||Lambda|| = {res_now:.3e})"
                break
            it = trial
            if block is not None and alpha == alpha_b:
                kind, kk, jj = block
                cached = None  # working set changed
                if kind == "c":
                    it.Wc[kk, jj] = True
                    it.mu[kk, jj] = 0.0
                else:
                    it.Wb[kk, jj] = True
                    it.mub[kk, jj] = 0.0
            elif alpha == 1.0:
                # drop the most negative multiplier of the working set
                worst, where = -tol, None
                if ocp.nc and it.Wc.any():
                    m = np.where(it.Wc, it.mu, np.inf)
                    j = int(np.argmin(m))
                    if m.flat[j] < worst:
                        worst, where = float(m.flat[j]), ("c", *np.unravel_index(j, m.shape))
                if ocp.ncs and it.Wb.any():
                    m = np.where(it.Wb, it.mub, np.inf)
                    j = int(np.argmin(m))
                    if m.flat[j] < worst:
                        worst, where = float(m.flat[j]), ("b", *np.unravel_index(j, m.shape))
                if where is not None:
                    kind, kk, jj = where
                    cached = None
                    if kind == "c":
                        it.Wc[kk, jj] = False
                        it.mu[kk, jj] = 0.0
                    else:
                        it.Wb[kk, jj] = False
                        it.mub[kk, jj] = 0.0
        timing["total"] = time.perf_counter() - t_start
        if status != "converged" or lin is None:
            lin = ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub)
        res = _result_from(
            ocp, it, lin, x0, iterations=iterations, converged=status == "converged",
            status=status, message=message, timing=timing, history=history,
            method=self.method, gains=fac.gains if fac is not None else None,
        )
        self.last_result = res
        if res.converged:
            self._last_iterate = it
        if not res.converged and self.raise_on_failure:
            if status == "infeasible_linearization":
                raise InfeasibleError(f"{self.method}: {message}")
            raise NotConvergedError(f"{self.method}: {status}: {message}", last_iterate=res,
                                    diagnostics=res)
        if not res.converged:
            self._last_iterate = it
        return res

    def _factorize(self, data: EQPData) -> Factorization:
        mode, pol, reg = self.convexify, self.tol_policy, self.regularization
        if mode in ("auto", "none"):
            try:
                return factorize(data, pol, convexify=False, regularization=reg)
            except NumericalError:
                if mode == "none":
                    raise
        if mode == "reduced":
            return factorize(data, pol, convexify=True, regularization=reg)
        return factorize(project_hessians(data, reg), pol, convexify=True, regularization=reg)

    @staticmethod
    def _advance(it: Iterate, sol: Any, alpha: float) -> Iterate:
        return Iterate(
            x=it.x + alpha * sol.dx, u=it.u + alpha * sol.du, lam=it.lam + alpha * sol.dlam,
            mu=it.mu + alpha * sol.dmu, mub=it.mub + alpha * sol.dmub, Wc=it.Wc.copy(),
            Wb=it.Wb.copy(),
        )
