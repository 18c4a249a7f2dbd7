"""Compiled (numba) exchange step of the working-set loop.

Driven by :mod:`controllers.nmpc.compiled.qp`; importing this module imports numba.
:func:`exchange` does, after one solve of the exchange phase, what the reference loop
:func:`controllers.nmpc.engine.active_set._exchange_phase` does with its NumPy
expressions: the linearised constraint values at the solution,
:math:`c + C_x\\delta x + C_u\\delta u` and :math:`\\bar c + \\bar C_x \\delta x`
(each product summed in index order), the exchange (violated non-working rows, value
> ``feas``, join; working rows with a multiplier below ``-tol`` leave; all at once; the
state rows of stage 0 stay as they are) and
the test whether the new working sets were met before.

It calls no other compiled function on purpose: numba links a callee's code into the
caller's module and optimises it again, so a kernel that called the stage kernels of
:mod:`.recursion_kernels` would cost their compile time a second time; the driver calls
the stage kernels from Python instead, a few microseconds per solve.  Measured for
issue 18 (cold caches, CPU seconds of the engine warm-up's solves, then of
``warm_back_propagation``; 2 cores, load 2-4), for the whole exchange phase of a QP as
one compiled call:

* linked callees (a driver kernel calling setup, determined, backward, chain, forward,
  multipliers, exchange; a second one without the back-propagated stage kernels for
  problems that cannot need them): 23.1 -> 29.6 s and 13.4 -> 22.3 s, i.e. +6.5 s for
  a pendulum MPC and +15 s with back-propagated stages, for 5-9 us less per QP than the
  Python loop (about 70 against 78 us for a DC/DC or pendulum one-solve QP);
* the stage kernels inlined at numba-IR level (``inline="always"``) into the driver:
  worse (33.0 s, and 46.4 s with back-propagated stages), because the reference path's
  solves (the primal phase, the solution factorisation) still call them standalone, so
  they are compiled twice;
* first-class functions (a cfunc or dispatcher passed to the driver): cacheable, but the
  conversion of the function object at each call from Python costs 18 us (cfunc) or
  115 us (dispatcher) per function, more than a whole QP.

So the exchange phase stays a Python loop around these kernels
(:func:`controllers.nmpc.compiled.qp.compiled_exchange`).  Measured again after
``backward``'s single-input signature lost the null-space stage (5.1 instead of 13.4 CPU
s, :func:`~.recursion_kernels.null_space_argument`): a driver of the exchange phase for
the QPs that signature serves (setup, determined, backward, forward, exchange; a working
set needing more handed back before it is counted; bitwise the same loops) compiled in
13.0 CPU s against the 9.1 s of those five roots, the cold pendulum compile went from
15.2 to 16.7 s wall, and the loops' median steps from 358-361 to 335-346 us (DC/DC),
345-350 to 332-351 us (cart-pole) and 383 to 382-383 us (Van der Pol).  Not adopted: the
primal phase, the hand-backs and the reference path still call those kernels from
Python, and compiled only inside the driver they leave the signature table (which lists
the roots the warm-up loads), so their first direct call would load them in a timed
step, or the two warm-up processes would compile them twice.

Cost: O(N (nc + ncs) n) for the constraint values plus O(S N (nc + ncs)) for the
repetition test after S solves.
"""

from __future__ import annotations

from typing import Any

from . import numba as _numba

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["exchange", "multiplier_gradients", "OPTIMAL", "ENDED", "EXCHANGED"]

#: return codes of :func:`exchange`
OPTIMAL, ENDED, EXCHANGED = 0, 1, 2


@_njit
def _seen_before(seen, nseen, nWc, nWb):
    """True when the working sets (nWc, nWb) are one of the first ``nseen`` rows of
    ``seen`` (each row: nWc then nWb, flattened)."""
    N, nc = nWc.shape
    ncs = nWb.shape[1]
    off = N * nc
    for s in range(nseen):
        same = True
        for k in range(N):
            for r in range(nc):
                if seen[s, k * nc + r] != nWc[k, r]:
                    same = False
                    break
            if not same:
                break
        if same:
            for k in range(N + 1):
                for r in range(ncs):
                    if seen[s, off + k * ncs + r] != nWb[k, r]:
                        same = False
                        break
                if not same:
                    break
        if same:
            return True
    return False


@_njit
def _remember(seen, row, Wc, Wb):
    """Store the working sets as row ``row`` of ``seen``."""
    N, nc = Wc.shape
    ncs = Wb.shape[1]
    off = N * nc
    for k in range(N):
        for r in range(nc):
            seen[row, k * nc + r] = Wc[k, r]
    for k in range(N + 1):
        for r in range(ncs):
            seen[row, off + k * ncs + r] = Wb[k, r]


@_njit
def exchange(C, Cx, Cu, Cb, Cbx, Wc, Wb, dx, du, dmu, dmub, tol, feas, seen, counts, nWc,
             nWb):
    """The exchange after one solve: violated rows in, negative multipliers out.

    Parameters
    ----------
    C, Cx, Cu, Cb, Cbx
        Linearised mixed (N, nc) and state (N+1, ncs) constraints at the iterate.
    Wc, Wb
        Working sets of the solve (replaced by the new ones unless the return is 0 or 1).
    dx, du, dmu, dmub
        The solve's δx, δu and mixed- and state-row multipliers.
    tol, feas
        Multiplier and feasibility thresholds.
    seen
        bool (rows, N nc + (N+1) ncs): the working sets met so far, ``counts[3]`` rows of
        them (the new one is appended).
    counts
        int64 (4,): solves, additions, removals, rows of ``seen`` (additions, removals and
        rows are updated).
    nWc, nWb
        Work arrays of the shapes of Wc, Wb.

    Returns
    -------
    int
        :data:`OPTIMAL`: no violated row and no negative multiplier (nothing changed);
        :data:`ENDED`: the new working sets were met before (nothing changed); 2: the
        working sets were exchanged.
    """
    N, nc = Wc.shape
    ncs = Wb.shape[1]
    nx = dx.shape[1]
    nu = du.shape[1]
    n_in = 0
    n_out = 0
    for k in range(N):
        for r in range(nc):
            if Wc[k, r]:
                out = dmu[k, r] < -tol
                nWc[k, r] = not out
                if out:
                    n_out += 1
            else:
                a = 0.0
                for j in range(nx):
                    a += Cx[k, r, j] * dx[k, j]
                b = 0.0
                for j in range(nu):
                    b += Cu[k, r, j] * du[k, j]
                enter = (C[k, r] + a) + b > feas
                nWc[k, r] = enter
                if enter:
                    n_in += 1
    for r in range(ncs):
        nWb[0, r] = Wb[0, r]
    for k in range(1, N + 1):
        for r in range(ncs):
            if Wb[k, r]:
                out = dmub[k, r] < -tol
                nWb[k, r] = not out
                if out:
                    n_out += 1
            else:
                a = 0.0
                for j in range(nx):
                    a += Cbx[k, r, j] * dx[k, j]
                enter = Cb[k, r] + a > feas
                nWb[k, r] = enter
                if enter:
                    n_in += 1
    if n_in == 0 and n_out == 0:
        return OPTIMAL
    if _seen_before(seen, counts[3], nWc, nWb):
        return ENDED
    _remember(seen, counts[3], nWc, nWb)
    counts[3] += 1
    counts[1] += n_in
    counts[2] += n_out
    for k in range(N):
        for r in range(nc):
            Wc[k, r] = nWc[k, r]
    for k in range(N + 1):
        for r in range(ncs):
            Wb[k, r] = nWb[k, r]
    return EXCHANGED


@_njit
def multiplier_gradients(hx, Hu, Cx, Cu, Cbx, mu, mub, hx_out, hu_out):
    r"""The QP gradients without the inequality multipliers' terms (``_qp_data``).

    :math:`h_u(k) - C_u(k)^T\mu(k)` for every k, and
    :math:`h_x(k) - C_x(k)^T\mu(k)` (1 <= k <= N-1) :math:`- \bar C_x(k)^T\bar\mu(k)`
    (1 <= k <= N), each product summed in row order; a term is applied only when some
    of its multipliers is nonzero (mixed: any of ``mu``; state: any of ``mub[1:]``), as
    the reference expressions of
    :meth:`controllers.nmpc.engine.sqp.ActiveSetSQP._qp_data` are.

    Parameters
    ----------
    hx, Hu
        The linearisation's gradients, (N+1, nx) and (N, nu).
    Cx, Cu, Cbx
        Mixed rows (N, nc, nx), (N, nc, nu) and state rows (N+1, ncs, nx).
    mu, mub
        Multipliers, (N, nc) and (N+1, ncs).
    hx_out, hu_out
        Outputs of the shapes of ``hx`` and ``Hu`` (written only where the return says).

    Returns
    -------
    int
        Bit 1: ``hu_out`` holds the corrected h_u; bit 2: ``hx_out`` holds the
        corrected h_x (else the gradient is unchanged and the output not written).
        O(N (nc + ncs)(nx + nu)).
    """
    N, nc = mu.shape
    ncs = mub.shape[1]
    nx = hx.shape[1]
    nu = Hu.shape[1]
    any_mu = False
    for k in range(N):
        for r in range(nc):
            if mu[k, r] != 0.0:
                any_mu = True
    any_mub = False
    for k in range(1, N + 1):
        for r in range(ncs):
            if mub[k, r] != 0.0:
                any_mub = True
    code = 0
    if any_mu:
        code = 3
        for k in range(N):
            for j in range(nu):
                s = 0.0
                for r in range(nc):
                    s += Cu[k, r, j] * mu[k, r]
                hu_out[k, j] = Hu[k, j] - s
    if any_mub:
        code |= 2
    if code & 2:
        for j in range(nx):
            hx_out[0, j] = hx[0, j]
        for k in range(1, N + 1):
            for j in range(nx):
                v = hx[k, j]
                if any_mu and k < N:
                    s = 0.0
                    for r in range(nc):
                        s += Cx[k, r, j] * mu[k, r]
                    v = v - s
                if any_mub:
                    s = 0.0
                    for r in range(ncs):
                        s += Cbx[k, r, j] * mub[k, r]
                    v = v - s
                hx_out[k, j] = v
    return code
