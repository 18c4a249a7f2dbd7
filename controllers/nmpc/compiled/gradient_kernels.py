"""Compiled (numba) assembly of the first-order conditions of a linearisation.

Driven by :func:`controllers.nmpc.model.linearization.hamiltonian_gradients`, whose NumPy
code is the reference; importing this module imports numba.  :func:`hamiltonian_gradients`
computes in one call what the reference computes with four to six ``einsum`` calls and
their temporaries: :math:`H_u(k)`, the stationarity residual :math:`H_x(k) - \\lambda(k)`
and the dynamics defect.  Each sum is accumulated in the reference's term order (row
index ascending), so the values agree with the reference to rounding.

Cost: O(N n (n + m + l)), one pass over the Jacobians.
"""

from __future__ import annotations

from typing import Any

from . import numba as _numba

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["hamiltonian_gradients"]


@_njit
def hamiltonian_gradients(fx, fu, Cx, Cu, Cbx, Lx, Lu, Phix, F, x, lam, mu, mub, Hu, hx,
                          defect):
    """Fill ``Hu``, ``hx`` and ``defect`` (see the module and the reference).

    Parameters
    ----------
    fx, fu, Cx, Cu
        Stage Jacobians (N, nx, nx), (N, nx, nu), (N, nc, nx), (N, nc, nu).
    Cbx
        State-constraint Jacobians (N+1, ncs, nx).
    Lx, Lu, Phix
        Stage-cost gradients (N, nx), (N, nu) and the terminal gradient (nx,).
    F, x
        f(x_k, u_k) (N, nx) and the states (N+1, nx).
    lam, mu, mub
        Co-states (N+1, nx) and multipliers (N, nc), (N+1, ncs).
    Hu, hx, defect
        Outputs (N, nu), (N+1, nx), (N, nx): H_u = L_u + f_u^T λ(k+1) + C_u^T μ,
        hx(k) = L_x + f_x^T λ(k+1) + C_x^T μ + C̄_x^T μ̄ - λ(k) (k = 1..N-1),
        hx(N) = Φ_x + C̄_x(N)^T μ̄(N) - λ(N), hx(0) = 0, defect = F - x[1:].
    """
    N, nx = fx.shape[0], fx.shape[1]
    nu, nc, ncs = fu.shape[2], Cx.shape[1], Cbx.shape[1]
    for k in range(N):
        for j in range(nu):
            s = 0.0
            for i in range(nx):
                s += fu[k, i, j] * lam[k + 1, i]
            v = Lu[k, j] + s
            if nc:
                s = 0.0
                for i in range(nc):
                    s += Cu[k, i, j] * mu[k, i]
                v += s
            Hu[k, j] = v
        for j in range(nx):
            s = 0.0
            for i in range(nx):
                s += fx[k, i, j] * lam[k + 1, i]
            v = Lx[k, j] + s - lam[k, j]
            if nc:
                s = 0.0
                for i in range(nc):
                    s += Cx[k, i, j] * mu[k, i]
                v += s
            hx[k, j] = v
            defect[k, j] = F[k, j] - x[k + 1, j]
    for j in range(nx):
        hx[N, j] = Phix[j] - lam[N, j]
    if ncs:
        for k in range(1, N + 1):
            for j in range(nx):
                s = 0.0
                for i in range(ncs):
                    s += Cbx[k, i, j] * mub[k, i]
                hx[k, j] += s
    for j in range(nx):
        hx[0, j] = 0.0
