"""The explicit Runge-Kutta discretisation of a continuous model, with exact derivatives.

For a model given by an ODE right-hand side ``g(x, u)`` (``integrator=(method, dt,
substeps)`` of :class:`~controllers.nmpc.model.derivatives.CompiledModel`) the discrete
dynamics is ``substeps`` explicit Runge-Kutta steps of length h = dt / substeps with the
Butcher tableau (A, b) of :data:`~controllers.nmpc.model.codegen.TABLEAUS`::

    y_i = x + h Σ_{j<i} A_ij k_j,   k_i = g(y_i, u),   x+ = x + h Σ_i b_i k_i,

and its first derivatives (forward mode) and the Hessians of λᵀx+ (a second-order
adjoint sweep) follow by the chain rule from the generated kernels of g, never by
nesting the expressions symbolically.  This module is that chain in NumPy, the
reference of the compiled RK drivers (:mod:`controllers.nmpc.compiled.driver_source`,
:mod:`controllers.nmpc.compiled.model_loops`): :class:`RungeKuttaChain` is a mixin of
:class:`~controllers.nmpc.model.derivatives.CompiledModel`, whose constructor generates
the kernels and sets the attributes the mixin reads, and whose evaluation methods call
the mixin's on the NumPy path.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["RungeKuttaChain"]


def _weighted_sum(w: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Σ_i w_i A[i] for a C-contiguous stack A: the single product ``np.tensordot(w, A,
    axes=1)`` performs (the same ``dot`` of a (1, s) by an (s, M) matrix, so the same
    numbers), without its Python-level axis bookkeeping."""
    return np.dot(w.reshape(1, -1), A.reshape(A.shape[0], -1)).reshape(A.shape[1:])


def _stage_point(out: np.ndarray, base: np.ndarray, parts: np.ndarray, row: Any,
                 h: float) -> None:
    """``out = base + Σ_{j<i} h a_ij parts[j]`` for one RK stage i (``row`` = the first i
    Butcher coefficients ``a_ij``), in place, skipping zero coefficients; used for the
    stage points and, with the same operation order, for their tangents."""
    first = True
    for j, a in enumerate(row):
        if a:
            if first:
                np.multiply(parts[j], h * a, out=out)
                first = False
            else:
                out += (h * a) * parts[j]
    if first:
        out[...] = base
    else:
        out += base


class RungeKuttaChain:
    """The NumPy Runge-Kutta chain of a continuous model (a mixin of CompiledModel).

    Its methods read the attributes set by
    :class:`~controllers.nmpc.model.derivatives.CompiledModel` for an ``integrator``:
    the tableau, the step length ``h`` (and ``h b_i``), the number of sub-steps, the
    generated kernels of the right-hand side g (values, Jacobians, the Hessian of
    ωᵀg in z = (x, u), the scalar point kernel) and of the cost and mixed constraints,
    and the cache of the last sweep.  Cost of a stacked evaluation of K stages:
    O(K · s · substeps) evaluations of g (s = the number of RK stages), and as many of
    its derivatives for the first and second derivatives of the step.
    """

    nx: int
    nu: int
    tableau: tuple[tuple[tuple[float, ...], ...], tuple[float, ...]]
    h: float
    substeps: int
    _hb: np.ndarray
    _rk_cache: dict[Any, Any]
    _ode_point: Callable[..., list[float]]
    _ode_values: Callable[..., tuple[np.ndarray, ...]]
    _ode_jac: Callable[..., tuple[np.ndarray, ...]]
    _ode_hess_z: Callable[..., tuple[np.ndarray, ...]]
    _cost_values: Callable[..., tuple[np.ndarray, ...]]
    _cost_first: Callable[..., tuple[np.ndarray, ...]]
    _cost_hess_z: Callable[..., tuple[np.ndarray, ...]]

    # -- explicit Runge-Kutta discretisation with exact derivatives ---------------------
    def _rk_point(self, x: np.ndarray, u: np.ndarray) -> list[float]:
        """One RK step from one point in plain floats (the scalar ``math`` kernel; no
        small-array NumPy calls in a sequential rollout)."""
        A, b = self.tableau
        h = self.h
        g = self._ode_point
        uu = [float(v) for v in np.asarray(u, dtype=float).ravel()]
        xk = [float(v) for v in np.asarray(x, dtype=float).ravel()]
        n = len(xk)
        for _ in range(self.substeps):
            ks: list[list[float]] = []
            for i in range(len(b)):
                y = xk
                for j in range(i):
                    c = A[i][j]
                    if c:
                        hc = h * c
                        kj = ks[j]
                        y = [y[r] + hc * kj[r] for r in range(n)]
                ks.append(g(y, uu))
            for bi, ki in zip(b, ks, strict=True):
                hb = h * bi
                xk = [xk[r] + hb * ki[r] for r in range(n)]
        return xk

    def _rk_sweep(self, X: np.ndarray, U: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
        """Stage points y_i of every sub-step, stacked (s*K, nx) per sub-step, and x+.

        The last call's inputs and results are kept: a linearisation at the point of the
        preceding merit evaluation reuses them (the same numbers, not recomputed)."""
        c = self._rk_cache
        Xc = c.get("X")
        if (Xc is not None and Xc.shape == X.shape and c["U"].shape == U.shape
                and bool((Xc == X).all()) and bool((c["U"] == U).all())):  # array_equal
            return c["Ys"], c["xk"].copy()
        A, b = self.tableau
        h = self.h
        K, nx = X.shape[0], self.nx
        s, hb = len(b), self._hb
        xk = X
        Ys_all: list[np.ndarray] = []
        for _ in range(self.substeps):
            Ys = np.empty((s * K, nx))
            Ks = np.empty((s, K, nx))
            for i in range(s):
                y = Ys[i * K : (i + 1) * K]
                _stage_point(y, xk, Ks, A[i][:i], h)
                self._ode_values(y, U, out=Ks[i])
            Ys_all.append(Ys)
            xk = xk + _weighted_sum(hb, Ks)
        c["X"], c["U"], c["Ys"], c["xk"] = X.copy(), U.copy(), Ys_all, xk
        return Ys_all, xk.copy()

    def _rk_values(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return self._rk_sweep(X, U)[1]

    def _rk_stage_values(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, ...]:
        Lv, Cv = self._cost_values(X, U)
        return self._rk_values(X, U), Lv, Cv

    def _rk_workspace(self, K: int) -> dict[str, np.ndarray]:
        ws = self._rk_cache.get(("ws", K))
        if ws is None:
            nx, nu = self.nx, self.nu
            J = nx + nu
            s = len(self.tableau[1])
            Dx0 = np.zeros((K, nx, J))
            Dx0[:, :, :nx] = np.eye(nx)
            Dz = np.zeros((s * K, J, J))
            Dz[:, nx:, nx:] = np.eye(nu)
            ws = {"Dx0": Dx0, "Dz": Dz}
            self._rk_cache[("ws", K)] = ws
        return ws

    def _rk_stage_full(
        self, X: np.ndarray, U: np.ndarray, LAM: np.ndarray, MU: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        *first, tape = self._rk_stage_first(X, U)
        return (*first, *self._rk_stage_second(tape, LAM, MU))

    def _rk_stage_first(self, X: np.ndarray, U: np.ndarray) -> tuple[Any, ...]:
        """Exact Jacobians (forward mode) and λ-weighted Hessians (second-order adjoint).

        For an explicit RK step y_i = x + h Σ_j A_ij k_j, k_i = g(y_i, u),
        x+ = x + h Σ b_i k_i, the Hessian of λᵀx+ is Σ_i D_iᵀ ∇²(ω_iᵀ g)(y_i, u) D_i with
        D_i the Jacobian of (y_i, u) and ω_i the adjoint of k_i.  Cost per stage:
        2·s·substeps kernel evaluations (s = number of RK stages); every RK stage of a
        sub-step is one kernel call on the stacked points and one batched product.
        """
        A, b = self.tableau
        h = self.h
        K, nx, nu = X.shape[0], self.nx, self.nu
        J, s, hb = nx + nu, len(b), self._hb
        ws = self._rk_workspace(K)
        Us = np.concatenate([U] * s, axis=0) if s > 1 else U
        Ys_all, xk = self._rk_sweep(X, U)
        Dx = ws["Dx0"]
        tape: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (Ys, Dz, GX) per sub-step
        mm = np.matmul
        for sub in range(self.substeps):
            Ys = Ys_all[sub]
            GX, GU = self._ode_jac(Ys, Us)
            Dz = ws["Dz"].copy()  # kept on the tape for the second-order pass
            DK = np.empty((s, K, nx, J))
            for i in range(s):
                Dy = Dz[i * K : (i + 1) * K, :nx, :]
                _stage_point(Dy, Dx, DK, A[i][:i], h)
                mm(GX[i * K : (i + 1) * K], Dy, out=DK[i])
                DK[i, :, :, nx:] += GU[i * K : (i + 1) * K]
            tape.append((Ys, Dz, GX))
            Dx = Dx + _weighted_sum(hb, DK)
        Lv, Cv, Lx, Lu, Cx, Cu = self._cost_first(X, U)
        return (xk, Lv, Cv, Dx[:, :, :nx].copy(), Dx[:, :, nx:].copy(), Lx, Lu, Cx, Cu,
                (X, U, Us, tape))

    def _rk_stage_second(
        self, tape_in: tuple[Any, ...], LAM: np.ndarray, MU: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """(Hxx, Hxu, Huu) from the tape of :meth:`_rk_stage_first` (reverse sweep)."""
        X, U, Us, tape = tape_in
        A, b = self.tableau
        h = self.h
        K, nx, nu = X.shape[0], self.nx, self.nu
        J, s, hb = nx + nu, len(b), self._hb
        mm = np.matmul
        # reverse sweep for the adjoints ω of each k
        a = LAM
        Hzz: np.ndarray | None = None
        for sub in range(self.substeps - 1, -1, -1):
            Ys, Dz, GX = tape[sub]
            Om = np.empty((s * K, nx))
            YB = np.empty((s, K, nx))
            for i in range(s - 1, -1, -1):
                om = Om[i * K : (i + 1) * K]
                np.multiply(a, hb[i], out=om)
                for l in range(i + 1, s):
                    if A[l][i]:
                        om += (h * A[l][i]) * YB[l]
                np.einsum("kij,ki->kj", GX[i * K : (i + 1) * K], om, out=YB[i])
            # all RK stages of the sub-step in one kernel call and one batched product
            (Hl,) = self._ode_hess_z(Ys, Us, Om)
            Hs = mm(Dz.swapaxes(1, 2), mm(Hl, Dz))
            Hs = Hs.reshape(s, K, J, J).sum(axis=0) if s > 1 else Hs
            Hzz = Hs if Hzz is None else Hzz + Hs
            a = a + YB.sum(axis=0)
        (Hc,) = self._cost_hess_z(X, U, MU)
        H = Hc + Hzz
        H += H.swapaxes(1, 2).copy()
        H *= 0.5
        return H[:, :nx, :nx], H[:, :nx, nx:], H[:, nx:, nx:]
