"""Compiled (numba) neighboring-extremal rollout of the MPC shift.

Driven by :func:`controllers.nmpc.engine.inpa.shifted_ne_rollout`; importing this module
imports numba.  :func:`ne_rollout` computes what the reference does with one stacked
matrix product and a Python loop over the stages: the first-order correction of the
shifted solution (Theorem 2.1.2) with the previous solve's gains shifted by one stage,
the last one repeated.  Each entry is summed in index order.

Cost: O(N nx (nx + nu) nu) for the maps and O(N nx (nx + nu)) for the rollout.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["ne_rollout"]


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
