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
calls.  InPA-SQP's MPC step has it first move the rows of λ, μ, μ̄ and the working sets
by one stage (``shift``: the elementwise copies of
:meth:`~controllers.nmpc.engine.iterate.Iterate.shifted_into`), and with a generated model
also shift the states and inputs and make the model evaluations of the shift itself,
through the model's shift entry point (``entry``, :mod:`.addresses`), so that the start of
a step is one kernel call.  (One kernel with a flag, not a
second one calling it: a kernel that calls another compiles and optimises the callee
again inside itself, +1.2-1.4 CPU s of cold compile measured for this pair.)

Cost: O(N nx (nx + nu) nu) for the maps and O(N nx (nx + nu)) for the rollout;
:func:`ne_correction` adds O(N (nc + ncs)(nx + nu) + N nx^2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba
from .addresses import call_entry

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
        Its gains K*(k), (N, nu, nx) (or wider in the last axis: its first nx columns
        are read).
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
def ne_correction(shift, entry, x_p, u_p, u_N, phix, lam_p, mu_p, mub_p, Wc_p, Wb_p, lam_N,
                  fx, fu, K, Sa, S_N, Cx, Cu, Cv, Cbx, Cb, dx0, zero, costates, x, u, lam,
                  mu, mub, Wc, Wb, dx, du):
    """The NE correction of a warm start: (shift, model evaluations,) rollout, step length,
    update (see the module).

    Parameters
    ----------
    shift
        First move the rows of λ, μ, μ̄ and the working sets by one stage:
        o(k) = a(k+1), the last row repeated, from ``lam_p``, ``mu_p``, ``mub_p``,
        ``Wc_p``, ``Wb_p`` into ``lam``, ``mu``, ``mub``, ``Wc``, ``Wb``, with
        λ(N) = ``lam_N`` (the copies of ``Iterate.shifted_into``).  False: those
        outputs already hold the shifted iterate (the seven inputs are not read).
    entry
        With ``shift``, the address of the model's shift entry point (``shift_entry``
        of :mod:`.driver_source`, int64), or 0.  Nonzero: before anything else the
        kernel shifts the states and inputs, x(k) = ``x_p``(k+1) (k < N),
        u(k) = ``u_p``(k+1) (k < N-1), u(N-1) = ``u_N``, and the model writes x(N),
        Φ_x(x(N)) into ``phix``, C into ``Cv`` and C̄ into ``Cb`` (the numbers of
        ``CompiledModel.shift_values``; the kernel zeroes the three outputs first).  0:
        ``x``, ``u``, ``Cv`` and ``Cb`` already hold them (``x_p``, ``u_p``, ``u_N``
        and ``phix`` are not read).
    x_p, u_p
        The stored solution's states (N+1, nx) and inputs (N, nu).
    u_N
        The shifted iterate's last input (nu,).
    phix
        Output (nx,) of the model's Φ_x; ``lam_N`` may be this array (then
        λ(N) = Φ_x(x(N)), read after the model wrote it).
    lam_p, mu_p, mub_p, Wc_p, Wb_p
        The stored solution's λ (N+1, nx), μ (N, nc), μ̄ (N+1, ncs) and working sets.
    lam_N
        λ(N) of the shifted iterate (nx,).
    fx, fu, K
        As :func:`ne_rollout` (the previous solve's QP Jacobians and gains; K may be
        wider than nx in its last axis, as the compiled run's [K k] buffer: only the
        first nx columns are read).
    Sa, S_N
        Its :math:`S_a(k)` flattened by rows, ``Sa[k, i (nx+1) + j]`` =
        :math:`S_a(k)_{ij}` (at least N rows and (nx+1)^2 columns: the compiled run's
        stage buffer SB as it is, or a reshaped (N, nx+1, nx+1) array), and S(N)
        (nx, nx).
    Cx, Cu
        Its mixed-constraint Jacobians (N, nc, nx), (N, nc, nu).
    Cv
        C at the shifted states and inputs (N, nc).
    Cbx
        Its state-constraint Jacobians (N+1, ncs, nx).
    Cb
        C̄ at the shifted states (N+1, ncs).
    dx0
        δx(0), (nx,).
    zero
        ``Tolerance.zero``: rates dC <= zero do not limit the step.
    costates
        Also correct λ by δλ(k) = S(k) δx(k) (the last S repeated).
    x, u
        The shifted states and inputs (N+1, nx), (N, nu); corrected in place to
        x + α δx, u + α δu (only when α > 0).
    lam, mu, mub, Wc, Wb
        The shifted λ (N+1, nx), μ, μ̄ and working sets (N, nc), (N+1, ncs) bool (node 0
        of Wb not used); written by the shift, then λ corrected in place to
        λ + α S δx (only when α > 0 and with ``costates``).
    dx, du
        Outputs: the rollout (N+1, nx), (N, nu).

    Returns
    -------
    float
        α = max(0, min(1, min over the candidates of -C / dC)) with the rates
        dC(k) = C_x(s) δx(k) + C_u(s) δu(k) and dC̄(k) = C̄_x(s) δx(k) of the shifted
        stages s = min(k + 1, N - 1) (nodes: min(k + 1, N)), candidates being the
        non-working rows with dC > zero and C <= 0 (node 0 excluded); NaN when the
        rollout is not finite (x, u and λ are left as shifted then).  Each entry of x,
        u and λ is read once, just before it is written.
    """
    N = fx.shape[0]
    nx = fx.shape[1]
    nu = fu.shape[2]
    nc = Cx.shape[1]
    ncs = Cbx.shape[1]
    if shift and entry != 0:
        if (x.shape[0] != N + 1 or u.shape[0] != N or x_p.shape != x.shape
                or u_p.shape != u.shape or u_N.shape[0] != nu or phix.shape[0] != nx
                or Cv.shape[0] != N or Cb.shape[0] != N + 1
                or not (x.flags.c_contiguous and u.flags.c_contiguous
                        and phix.flags.c_contiguous and Cv.flags.c_contiguous
                        and Cb.flags.c_contiguous)):
            raise ValueError("ne_correction: the shifted trajectory has a wrong shape or "
                             "is not C-contiguous")
        for k in range(N):  # x(k) = x(k+1) of the stored solution, k < N
            for i in range(nx):
                x[k, i] = x_p[k + 1, i]
        for k in range(N - 1):
            for j in range(nu):
                u[k, j] = u_p[k + 1, j]
        for j in range(nu):
            u[N - 1, j] = u_N[j]
        for i in range(nx):
            phix[i] = 0.0
        for k in range(N):
            for r in range(nc):
                Cv[k, r] = 0.0
        for k in range(N + 1):
            for r in range(ncs):
                Cb[k, r] = 0.0
        # x(N), Φ_x(x(N)), C and C̄ by the model's compiled code (addresses.py)
        if call_entry(entry, (x.ctypes.data, u.ctypes.data, phix.ctypes.data,
                              Cv.ctypes.data, Cb.ctypes.data, N, nx, nu, nc, ncs)) != 0:
            raise ValueError("ne_correction: the model's shift entry point refused the "
                             "dimensions")
    if shift:
        for k in range(N):  # λ(k) = λ(k+1), k < N; λ(N) given
            for i in range(nx):
                lam[k, i] = lam_p[k + 1, i]
        for i in range(nx):
            lam[N, i] = lam_N[i]
        for k in range(N):  # (N, .) rows: o(k) = a(min(k+1, N-1))
            s = k + 1 if k + 1 < N else N - 1
            for r in range(mu.shape[1]):
                mu[k, r] = mu_p[s, r]
                Wc[k, r] = Wc_p[s, r]
        for k in range(N + 1):  # (N+1, .) rows: o(k) = a(min(k+1, N))
            s = k + 1 if k + 1 < N + 1 else N
            for r in range(mub.shape[1]):
                mub[k, r] = mub_p[s, r]
                Wb[k, r] = Wb_p[s, r]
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
                x[k, i] = x[k, i] + alpha * dx[k, i]
        for k in range(N):
            for j in range(nu):
                u[k, j] = u[k, j] + alpha * du[k, j]
        if costates:
            for k in range(N + 1):
                for i in range(nx):
                    acc = 0.0
                    for j in range(nx):
                        if k < N - 1:
                            acc += Sa[k + 1, i * (nx + 1) + j] * dx[k, j]
                        else:
                            acc += S_N[i, j] * dx[k, j]
                    lam[k, i] = lam[k, i] + alpha * acc
    return alpha

