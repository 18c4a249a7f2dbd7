"""InPA-SQP (section 2.2.2) and its MPC use (section 2.2.3)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import compiled
from ..model.derivatives import CompiledModel
from .factorization import Factorization
from .iterate import Iterate
from .sqp import ActiveSetSQP
from .workspace import SQPWorkspace

__all__ = ["InPASQP", "shifted_ne_rollout", "reference_ne_rollout"]


def shifted_ne_rollout(fac: Factorization, dx0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""First-order correction of the shifted solution from δx(0) (Theorem 2.1.2).

    Parameters
    ----------
    fac
        The previous solve's last factorisation (its QP data gives f_x, f_u).
    dx0
        :math:`\delta x(0) = x_0 - \hat x(0)`, (nx,).

    Returns
    -------
    tuple
        (δx (N+1, nx), δu (N, nu)): with the gains shifted by one stage (the last one
        repeated), :math:`s = \min(k+1, N-1)`,
        :math:`\delta u(k) = K^*(s)\delta x(k)` and
        :math:`\delta x(k+1) = (f_x(s) + f_u(s) K^*(s))\delta x(k)`.

    Notes
    -----
    O(N n^2 m).  With the compiled path on, one kernel
    (:mod:`controllers.nmpc.compiled.ne_kernels`) does the loop over the stages; the
    reference is :func:`reference_ne_rollout` (the same numbers to rounding).
    """
    if not compiled.enabled():
        return reference_ne_rollout(fac, dx0)
    from ..compiled.ne_kernels import ne_rollout

    N, nu, nx = fac.K.shape
    dx, du = np.empty((N + 1, nx)), np.empty((N, nu))
    x0 = np.empty(nx)
    x0[...] = dx0
    f64 = np.ascontiguousarray
    ne_rollout(f64(fac.data.fx, dtype=np.float64), f64(fac.data.fu, dtype=np.float64),
               f64(fac.K, dtype=np.float64), x0, dx, du)
    return dx, du


def reference_ne_rollout(fac: Factorization, dx0: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`shifted_ne_rollout` in plain NumPy (the reference).

    Parameters
    ----------
    fac
        The previous solve's last factorisation.
    dx0
        δx(0), (nx,).

    Returns
    -------
    tuple
        (δx, δu) as :func:`shifted_ne_rollout`; O(N n^2 m).
    """
    data = fac.data
    N, _, nx = fac.K.shape
    K = np.concatenate([fac.K[1:], fac.K[-1:]], axis=0)  # the gains of the shifted stages
    # closed-loop maps f_x + f_u K*(k) of the shifted stages: one product per stage
    M = np.empty((N, nx, nx))
    M[:-1] = fac.closed_loop_maps()[1:]
    M[-1] = M[-2] if N > 1 else data.fx[-1] + data.fu[-1] @ fac.K[-1]
    dx = np.empty((N + 1, nx))
    dx[0] = dx0
    for k in range(N):  # δx(k+1) = (f_x + f_u K*) δx(k)
        dx[k + 1] = M[k] @ dx[k]
    du = np.einsum("kij,kj->ki", K, dx[:-1])
    return dx, du


class InPASQP(ActiveSetSQP):
    """Integrated perturbation analysis and SQP (2.79)-(2.83).

    Same parameters, iteration and stopping rule as
    :class:`~controllers.nmpc.ActiveSetSQP`; the difference is the start.  A warm
    start keeps the previous (shifted) optimal trajectory, whose first state is the
    prediction x̂, so that H_u ≈ 0 and δx0 = x0 - x̂ ≠ 0 (Remark 2.2.2).  In
    :meth:`step` the shifted trajectory is first moved by the neighboring-extremal
    correction of the previous solve's gains (Theorem 2.1.2, no new factorisation),
    as far as the linearised non-working constraints allow (2.1.5); the working set
    and multipliers are the shifted previous ones.  The iterations are then (2.79):
    the NE correction of the remaining δx0 combined with the SQP descent term, with
    the active-set rules of :class:`~controllers.nmpc.ActiveSetSQP`.

    MPC loop (2.84)-(2.86)::

        solver = InPASQP(ocp, tol=1e-6)
        res = solver.solve(x0)                 # first problem, from scratch
        for k in range(steps):
            x = plant(x, res.u[0])             # apply h(x) = u*_0 (2.85)
            res = solver.step(x)               # δx0 = x - predicted, warm started

    Cost per iteration as for ActiveSetSQP: O(N (n + m)^3).
    """

    method = "inpa-sqp"

    #: apply the shifted neighboring-extremal correction before the first QP of a step
    ne_warm_start: bool = True
    #: include the co-state part δλ = S δx in that correction
    ne_costates: bool = True

    def _prepare(self, x0: np.ndarray, it: Iterate) -> Iterate:
        """Keep the predicted trajectory: the perturbation x0 - x(0) enters (2.79)."""
        return it

    def _start_step(self, x0: np.ndarray, last: Iterate, shift: bool
                    ) -> tuple[Iterate, np.ndarray]:
        """The shifted start with its NE correction (:meth:`_prepare_step`); with the
        compiled path on and the correction to make, the shift and the correction in one
        kernel call after the model evaluations (:func:`_compiled_shifted_start`: the same
        numbers as :meth:`~controllers.nmpc.ActiveSetSQP._start_step` with this class's
        :meth:`_prepare_step`, which it then does not call; that pair is the reference)."""
        fac = self._last_fac
        if (shift and self.ne_warm_start and fac is not None and fac.N == self.ocp.N
                and compiled.enabled()):
            ws = self._workspace()
            if ws.fits(last):
                return _compiled_shifted_start(self, fac, ws, last, x0)
        return super()._start_step(x0, last, shift)

    def _prepare_step(self, x0: np.ndarray, it: Iterate, shift: bool) -> Iterate:
        """Shifted previous solution plus its neighboring-extremal correction (2.84)-(2.86).

        The gains K*(k) (2.47) of the previous solve's last recursion, shifted by one
        stage like the solution (the last gain repeated), give the first-order
        correction δu(k) = K*(k)δx(k), δx(k+1) = f_xδx + f_uδu, δλ(k) = S(k)δx(k) from
        δx(0) = x0 - x̂ (Theorem 2.1.2) without a new linearisation or factorisation.
        It is applied with the largest length α <= 1 that keeps the linearised non-working
        constraints feasible (the first segment of the path algorithm of 2.1.5); the
        remaining (1 - α)δx(0) is left to the iteration (2.79).  Cost O(N n^2) plus one
        evaluation of the constraint values.  With the compiled path on, one kernel
        (:func:`controllers.nmpc.compiled.ne_kernels.ne_correction`) does everything
        after the constraint evaluations; the code below is the reference.
        """
        fac = self._last_fac
        ocp = self.ocp
        if not (self.ne_warm_start and shift and fac is not None and fac.N == ocp.N):
            return it
        if compiled.enabled():
            return _compiled_ne_correction(self, fac, it, x0)
        dx0 = x0 - it.x[0]
        data = fac.data

        def sh(a: np.ndarray) -> np.ndarray:
            return np.concatenate([a[1:], a[-1:]], axis=0)

        N, nx = ocp.N, ocp.nx
        dx, du = shifted_ne_rollout(fac, dx0)
        if not (np.isfinite(dx).all() and np.isfinite(du).all()):
            return it
        alpha = 1.0
        zero = self.tolerance.zero
        if ocp.nc:
            Cv = ocp.model.stage_constraints(it.x[:-1], it.u)
            dC = np.einsum("kij,kj->ki", sh(data.Cx), dx[:-1]) + np.einsum(
                "kij,kj->ki", sh(data.Cu), du)
            cand = (~it.Wc) & (dC > zero) & (Cv <= 0.0)
            if cand.any():
                alpha = min(alpha, float((-Cv[cand] / dC[cand]).min()))
        if ocp.ncs:
            Cb = ocp.model.state_values(it.x)
            dB = np.einsum("kij,kj->ki", sh(data.Cbx), dx)
            cand = (~it.Wb) & (dB > zero) & (Cb <= 0.0)
            cand[0] = False
            if cand.any():
                alpha = min(alpha, float((-Cb[cand] / dB[cand]).min()))
        alpha = max(alpha, 0.0)
        if alpha > 0.0:
            it.x = it.x + alpha * dx
            it.u = it.u + alpha * du
        if alpha > 0.0 and self.ne_costates:
            # co-state part of the same correction, δλ(k) = S(k) δx(k) (2.26): the
            # multiplier perturbation of Theorem 2.1.2 on the shifted stages (the last
            # S repeated, as the gains); the constraint multipliers keep their values
            S = np.empty((N + 1, nx, nx))
            S[: N - 1] = fac.Sa[1:, :nx, :nx]
            S[N - 1] = fac.S_N
            S[N] = fac.S_N
            it.lam = it.lam + alpha * np.einsum("kij,kj->ki", S, dx)
        return it


def _compiled_ne_correction(solver: InPASQP, fac: Factorization, it: Iterate,
                            x0: np.ndarray) -> Iterate:
    """:meth:`InPASQP._prepare_step` after its checks, on the compiled kernel.

    δx(0) = x0 - x̂(0) and the rollout go to the solver's workspace, the factorisation's
    arrays come from the workspace's cache (the same object over the steps that solve no
    QP), and x, u, λ are corrected in place (the kernel reads and writes each entry
    once)."""
    kernel = _ne_kernel()
    ocp = solver.ocp
    ws = solver._workspace()
    a = ws.ne_arguments(fac)
    Cv = ocp.model.stage_constraints(it.x[:-1], it.u) if ocp.nc else ws.no_c
    Cb = ocp.model.state_values(it.x) if ocp.ncs else ws.no_cb
    f = _f64
    dx0 = np.subtract(x0, it.x[0], out=ws.ne_dx0)
    x, u, lam = f(it.x), f(it.u), f(it.lam)
    # (shift=False: the rows are shifted already; the kernel reads none of the first six
    # arrays and writes neither μ, μ̄ nor the working sets)
    mu, mub = f(it.mu), f(it.mub)
    Wc = np.ascontiguousarray(it.Wc, dtype=np.bool_)
    Wb = np.ascontiguousarray(it.Wb, dtype=np.bool_)
    # (entry 0: the four arrays after it are not read; C-contiguous float64 for one
    # signature)
    alpha = kernel(False, 0, x, u, dx0, dx0, lam, mu, mub, Wc, Wb, lam[-1], a.fx, a.fu, a.K,
                   a.Sa, a.S_N, a.Cx, a.Cu, f(Cv), a.Cbx, f(Cb), dx0,
                   float(solver.tolerance.zero), bool(solver.ne_costates), x, u, lam, mu,
                   mub, Wc, Wb, ws.ne_dx, ws.ne_du)
    if alpha > 0.0:  # (NaN: a non-finite rollout leaves the iterate as it is)
        it.x, it.u = x, u
        if solver.ne_costates:
            it.lam = lam
    return it


def _compiled_shifted_start(solver: InPASQP, fac: Factorization, ws: SQPWorkspace,
                            last: Iterate, x0: np.ndarray) -> tuple[Iterate, np.ndarray]:
    """``ActiveSetSQP._start_step`` (shift, then :meth:`InPASQP._prepare_step`) on the
    compiled kernel ``ne_correction`` with its ``shift``.

    The same operations on the same values.  With a generated model whose kernels are
    built, and μ̄(N) = 0 (no C̄ term in λ(N)): one kernel call shifts the states and
    inputs into a free workspace buffer (the new last input, u(N-1) + K δ, computed
    here as :meth:`Iterate.shifted_input` does), makes the model evaluations there by
    the model's shift entry point (x(N), Φ_x, C and C̄: the numbers of
    ``CompiledModel.shift_values``, into workspace buffers), moves the rows of λ, μ, μ̄
    and the working sets (λ(N) = Φ_x, or the stored λ(N) without ``shift_costates``)
    and makes the NE correction of ``_compiled_ne_correction`` in place.  Otherwise the
    slice copies, the new last stage (:meth:`Iterate.shift_tail`, or one
    ``shift_values`` call) and the constraint values are made here, and the kernel
    does the rest.  δx(0) = x0 - x̂(0) in both.  Returns (iterate, x̂(0))."""
    ocp = solver.ocp
    model = ocp.model
    out = ws.free_slot(None, last)
    gain = fac.K[-1] if solver.shift_feedback else None
    x, u = out.x, out.u
    c, f8, b1 = np.ascontiguousarray, np.float64, np.bool_
    kernels, mod = ocp.built_kernels()
    if mod is not None and not (ocp.ncs and np.count_nonzero(last.mub[-1])):
        # the row moves, the model's evaluations (by the model's shift entry point) and
        # the NE correction in one kernel call; λ(N) = Φ_x(x(N)) (μ̄(N) = 0:
        # ``Iterate.terminal_costate`` without its C̄ term) or the stored λ(N)
        x_p, u_p = c(last.x, f8), c(last.u, f8)
        u_N = c(last.shifted_input(gain), f8)
        phix, Cv, Cb = ws.shift_values
        predicted = x_p[1].copy()
        dx0 = np.subtract(x0, x_p[1], out=ws.ne_dx0)
        a = ws.ne_arguments(fac)
        lam_p = c(last.lam, f8)
        _ne_kernel()(True, kernels.entry_address(mod, "shift"), x_p, u_p, u_N, phix, lam_p,
                     c(last.mu, f8), c(last.mub, f8), c(last.Wc, b1), c(last.Wb, b1),
                     phix if solver.shift_costates else lam_p[-1], a.fx, a.fu, a.K, a.Sa,
                     a.S_N, a.Cx, a.Cu, Cv, a.Cbx, Cb, dx0, float(solver.tolerance.zero),
                     bool(solver.ne_costates), x, u, out.lam, out.mu, out.mub, out.Wc,
                     out.Wb, ws.ne_dx, ws.ne_du)
        return out, predicted
    x[:-1] = last.x[1:]
    u[:-1] = last.u[1:]
    if isinstance(model, CompiledModel):
        # x(N), Φ_x(x(N)) and the constraint values in one model call
        u[-1] = last.shifted_input(gain)
        phix, Cv, Cb = model.shift_values(x, u)
        lam_last = (last.terminal_costate(ocp, x[-1:], phix) if solver.shift_costates
                    else last.lam[-1])
    else:
        u_last, x_last, lam_last = last.shift_tail(ocp, gain, solver.shift_costates)
        x[-1] = x_last
        u[-1] = u_last
        Cv = model.stage_constraints(x[:-1], u) if ocp.nc else ws.no_c
        Cb = model.state_values(x) if ocp.ncs else ws.no_cb
    predicted = x[0].copy()
    dx0 = np.subtract(x0, x[0], out=ws.ne_dx0)
    a = ws.ne_arguments(fac)
    # C-contiguous float64/bool (the arrays themselves when they are: one signature);
    # entry 0: the rows are shifted and the model evaluated above
    _ne_kernel()(True, 0, x, u, dx0, dx0, c(last.lam, f8), c(last.mu, f8), c(last.mub, f8),
                 c(last.Wc, b1), c(last.Wb, b1), c(lam_last, f8), a.fx, a.fu, a.K, a.Sa,
                 a.S_N, a.Cx, a.Cu, c(Cv, f8), a.Cbx, c(Cb, f8), dx0,
                 float(solver.tolerance.zero), bool(solver.ne_costates), x, u, out.lam,
                 out.mu, out.mub, out.Wc, out.Wb, ws.ne_dx, ws.ne_du)
    return out, predicted


def _f64(v: np.ndarray) -> np.ndarray:
    """``v`` as a C-contiguous float64 array (itself when it is one)."""
    return np.ascontiguousarray(v, dtype=np.float64)


def _ne_kernel() -> Any:
    """The compiled kernel ``ne_correction``, imported on first use (importing the kernels
    imports numba)."""
    if not _KERNEL:
        from ..compiled.ne_kernels import ne_correction

        _KERNEL.append(ne_correction)
    return _KERNEL[0]


_KERNEL: list[Any] = []  # the compiled kernel once imported
