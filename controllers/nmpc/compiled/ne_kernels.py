"""Compiled (numba) neighboring-extremal rollout of the MPC shift.

Driven by :func:`controllers.nmpc.engine.inpa.shifted_ne_rollout`; importing this module
imports numba.  :func:`ne_rollout` computes what the reference does with one stacked
matrix product and a Python loop over the stages: the first-order correction of the
shifted solution (Theorem 2.1.2) with the previous solve's gains shifted by one stage,
the last one repeated.  Each entry is summed in index order.

:func:`ne_correction` does the whole correction of
:meth:`controllers.nmpc.engine.inpa.InPASQP._prepare_step` after its model evaluations: the
rollout, the largest step length that keeps the linearised non-working constraints
feasible (2.1.5) and the update of x, u and λ -- one call instead of about twenty NumPy
calls.

Cost: O(N nx (nx + nu) nu) for the maps and O(N nx (nx + nu)) for the rollout;
:func:`ne_correction` adds O(N (nc + ncs)(nx + nu) + N nx^2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["ne_rollout", "ne_correction"]


@_njit
def ne_rollout(fx, fu, K, dx0, dx, du):
    """δx(k+1) = (f_x + f_u K*)(s) δx(k), δu(k) = K*(s) δx(k), s = min(k + 1, N - 1).

    Parameters
    ----------
    fx, fu
        Dynamics Jacobians of the previous solve's QP, (N, nx, nx) and (N, nx, nu).
    K
        Its gains K*(k), (N, nu, nx).
    dx0
        δx(0), (nx,).
    dx, du
        Outputs, (N+1, nx) and (N, nu).
    """
    N = fx.shape[0]
    nx = fx.shape[1]
    nu = fu.shape[2]
    M = np.empty((nx, nx))
    for i in range(nx):
        dx[0, i] = dx0[i]
    for k in range(N):
        s = k + 1 if k + 1 < N else N - 1
        for i in range(nx):
            for j in range(nx):
                g = 0.0
                for u in range(nu):
                    g += fu[s, i, u] * K[s, u, j]
                M[i, j] = fx[s, i, j] + g
        for i in range(nx):
            acc = 0.0
            for j in range(nx):
                acc += M[i, j] * dx[k, j]
            dx[k + 1, i] = acc
        for u in range(nu):
            acc = 0.0
            for j in range(nx):
                acc += K[s, u, j] * dx[k, j]
            du[k, u] = acc


@_njit
def ne_correction(fx, fu, K, Sa, S_N, Cx, Cu, Cv, Wc, Cbx, Cb, Wb, dx0, zero, costates,
                  x, u, lam, dx, du, xo, uo, lamo):
    """The NE correction of a warm start: rollout, step length, update (see the module).

    Parameters
    ----------
    fx, fu, K
        As :func:`ne_rollout` (the previous solve's QP Jacobians and gains).
    Sa, S_N
        Its :math:`S_a(k)` (N, nx+1, nx+1) and S(N) (nx, nx).
    Cx, Cu
        Its mixed-constraint Jacobians (N, nc, nx), (N, nc, nu).
    Cv, Wc
        C at the shifted iterate (N, nc) and its working set (N, nc) bool.
    Cbx
        Its state-constraint Jacobians (N+1, ncs, nx).
    Cb, Wb
        C̄ at the shifted iterate (N+1, ncs) and its working set (node 0 not used).
    dx0
        δx(0), (nx,).
    zero
        ``Tolerance.zero``: rates dC <= zero do not limit the step.
    costates
        Also correct λ by δλ(k) = S(k) δx(k) (the last S repeated).
    x, u, lam
        The shifted iterate (N+1, nx), (N, nu), (N+1, nx).
    dx, du
        Outputs: the rollout (N+1, nx), (N, nu).
    xo, uo, lamo
        Outputs: x + α δx, u + α δu, λ + α S δx (written only when α > 0; ``lamo`` only
        with ``costates``).  They may be ``x``, ``u``, ``lam`` themselves (an in-place
        correction: each entry is read once, just before it is written).

    Returns
    -------
    float
        α = max(0, min(1, min over the candidates of -C / dC)) with the rates
        dC(k) = C_x(s) δx(k) + C_u(s) δu(k) and dC̄(k) = C̄_x(s) δx(k) of the shifted
        stages s = min(k + 1, N - 1) (nodes: min(k + 1, N)), candidates being the
        non-working rows with dC > zero and C <= 0 (node 0 excluded); NaN when the
        rollout is not finite (nothing is written to the iterate outputs then).
    """
    N = fx.shape[0]
    nx = fx.shape[1]
    nu = fu.shape[2]
    nc = Cx.shape[1]
    ncs = Cbx.shape[1]
    ne_rollout(fx, fu, K, dx0, dx, du)
    for k in range(N + 1):
        for i in range(nx):
            if not np.isfinite(dx[k, i]):
                return np.nan
    for k in range(N):
        for j in range(nu):
            if not np.isfinite(du[k, j]):
                return np.nan
    alpha = 1.0
    if nc:
        m = np.inf
        found = False
        for k in range(N):
            s = k + 1 if k + 1 < N else N - 1
            for r in range(nc):
                if Wc[k, r]:
                    continue
                a = 0.0
                for j in range(nx):
                    a += Cx[s, r, j] * dx[k, j]
                b = 0.0
                for j in range(nu):
                    b += Cu[s, r, j] * du[k, j]
                rate = a + b
                if rate > zero and Cv[k, r] <= 0.0:
                    q = -Cv[k, r] / rate
                    if not found or q < m:
                        m = q
                    found = True
        if found and m < alpha:
            alpha = m
    if ncs:
        m = np.inf
        found = False
        for k in range(1, N + 1):
            s = k + 1 if k + 1 < N + 1 else N
            for r in range(ncs):
                if Wb[k, r]:
                    continue
                a = 0.0
                for j in range(nx):
                    a += Cbx[s, r, j] * dx[k, j]
                if a > zero and Cb[k, r] <= 0.0:
                    q = -Cb[k, r] / a
                    if not found or q < m:
                        m = q
                    found = True
        if found and m < alpha:
            alpha = m
    if 0.0 > alpha:
        alpha = 0.0
    if alpha > 0.0:
        for k in range(N + 1):
            for i in range(nx):
                xo[k, i] = x[k, i] + alpha * dx[k, i]
        for k in range(N):
            for j in range(nu):
                uo[k, j] = u[k, j] + alpha * du[k, j]
        if costates:
            for k in range(N + 1):
                for i in range(nx):
                    acc = 0.0
                    for j in range(nx):
                        if k < N - 1:
                            acc += Sa[k + 1, i, j] * dx[k, j]
                        else:
                            acc += S_N[i, j] * dx[k, j]
                    lamo[k, i] = lam[k, i] + alpha * acc
    return alpha
