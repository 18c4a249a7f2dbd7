r"""Compiled (numba) exchange phase of one QP: every solve, exchange and test in one call.

Driven by :func:`controllers.nmpc.compiled.qp.compiled_exchange`; importing this module
imports numba.  :func:`exchange_phase` is the loop that ``compiled_exchange`` used to run
in Python around the stage kernels, now compiled: per working set

1. :func:`.recursion_kernels.setup` (the terminal block), the terminal rows
   (:func:`.back_propagation_kernels.terminal`) and the determined candidates
   (:func:`.recursion_kernels.determined`);
2. the backward run, :func:`.recursion_kernels.backward` down to a stage it cannot take,
   :func:`.back_propagation_kernels.chain` for the back-propagated stages under it, and
   so on down to stage 0 -- without convexification;
3. the forward run (:func:`.recursion_kernels.forward`, and
   :func:`.back_propagation_kernels.multipliers` when some stage was back-propagated);
4. the consistency tests of Appendix A (the residual of dependent rows, the initial
   violation :math:`|\hat C_x(0)\delta x_0 + \hat c(0)|_\infty`) and the exchange with its
   repetition test (:func:`.qp_kernels.exchange`).

The same kernels in the same order as the Python loop they replace, so the results are
bitwise those of the Python loop (the initial violation is summed in index order here;
the caller recomputes the value it reports with the reference expression).  The kernels
are linked into this one and optimised again (``cache=True`` keeps the result on disk):
that is the compile cost this call pays for making one call from Python per QP instead
of five or six per solve.

Cost: as the solves (O(N (n + m)^3) each) plus O(S N (nc + ncs)) for the repetition test
after S solves; one call from Python.
"""

from __future__ import annotations

from typing import Any

from . import numba as _numba
from .back_propagation_kernels import chain, multipliers, terminal
from .qp_kernels import EXCHANGED, OPTIMAL, _remember, exchange
from .recursion_kernels import backward, determined, forward, prepare, setup

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["exchange_phase", "exchange_phase_free", "SOLVED", "ENDED", "NOT_CONVEX", "HANDOFF"]

#: return codes of :func:`exchange_phase`
SOLVED, ENDED, NOT_CONVEX, HANDOFF = 0, 1, 2, 3


@_njit
def _initial_violation(CH, q, x0):
    """max_i |Ĉ_x(0)_i δx_0 + ĉ(0)_i| over the q rows stage 0 sends back (index order)."""
    nx = x0.shape[0]
    worst = 0.0
    for i in range(q):
        acc = 0.0
        for j in range(nx):
            acc += CH[0, i, j] * x0[j]
        v = abs(acc + CH[0, i, nx])
        if v > worst or v != v:
            worst = v
    return worst


@_njit
def exchange_phase(fill, fx, fu, d, Hxx, Hxu, Huu, hx, hu, qCx, qCu, qc, Cbx, cb, S_N_in, Ga,
                   Ha, Ca, Cba, C, Cx, Cu, Cb, lCbx, x0, tol, feas, thr, limit, affine,
                   convexify, reg, S_N, s_N, SB, KA, Zall, tau, pd, kind, R, rowidx, BPF, BPG,
                   CH, BPI, bstat, worst, Zbuf, info, dx, du, dlam, dmu, dmub, Wc, Wb, seen,
                   counts, nWc, nWb, out):
    """The exchange phase of one QP from the working sets ``Wc``/``Wb``.

    Parameters
    ----------
    fill
        Fill the stage blocks ``Ga, Ha, Ca, Cba`` from the QP's arrays first
        (:func:`.recursion_kernels.prepare` with the affine terms); else they hold them.
    fx, fu, d, Hxx, Hxu, Huu, hx, hu, qCx, qCu, qc, Cbx, cb, S_N_in
        The QP's arrays (:class:`~controllers.nmpc.engine.eqp.EQPData`: dynamics,
        Hessian blocks, gradients, mixed rows and values, state rows and values, S(N)).
    Ga, Ha, Ca, Cba
        The stage blocks (read, or written first with ``fill``).
    C, Cx, Cu, Cb, lCbx
        The linearisation's mixed-row values and rows, state-row values and rows (the
        exchange's constraint values).
    x0
        δx(0).
    tol, feas
        Multiplier and feasibility thresholds.
    thr
        Relative rank threshold.
    limit
        The phase's solve limit.
    affine, convexify, reg
        True, False and 0.0 (the affine terms on, no convexification): run-time values,
        because the literal constants would give the stage kernels a second compiled
        signature (``Literal[bool]``) beside the one the reference path's solves use.
    S_N, s_N, SB, KA, Zall, tau, pd, kind, R, rowidx
        The stage buffers (:func:`~controllers.nmpc.compiled.recursion.stage_buffers`).
    BPF, BPG, CH, BPI, bstat, worst
        The back-propagation buffers
        (:class:`~controllers.nmpc.compiled.back_propagation.BackPropagation`).
    Zbuf, info
        Work arrays of the backward kernel.
    dx, du, dlam, dmu, dmub
        The last solve's solution (outputs).
    Wc, Wb
        The loop's working sets (bool, changed in place by the exchanges).
    seen, counts, nWc, nWb
        As :func:`.qp_kernels.exchange` (``counts[0]``, the solves, is updated here); with
        ``counts[3] = 0`` the start working sets are stored as the first visited row.
    out
        float64 (2,) output: the initial violation of the last solve (index order) and
        1.0 when some stage of it was back-propagated (else 0.0).

    Returns
    -------
    int
        :data:`SOLVED` (the last solve is a KKT point of the QP: the buffers hold it),
        :data:`ENDED` (a repeated working set, the solve limit, or an inconsistent
        linearisation), :data:`NOT_CONVEX` (a Z_uu of the current working set, not
        solved, is not positive definite) or :data:`HANDOFF` (a working set these
        kernels cannot take alone -- non-finite terminal rows, nu > 2 determined
        stages, a back-propagated stage for the reference routine --, not solved).
    """
    N = KA.shape[0]
    nu = KA.shape[1]
    if fill:
        prepare(fx, fu, d, Hxx, Hxu, Huu, hx, hu, qCx, qCu, qc, Cbx, cb, affine, Ga, Ha, Ca,
                Cba)
    if counts[3] == 0:  # the start counts as visited (as in the reference loop)
        _remember(seen, counts[3], Wc, Wb)
        counts[3] = 1
    out[0] = 0.0
    out[1] = 0.0
    while counts[0] < limit:
        code = setup(Wc, Wb, S_N_in, hx, affine, S_N, s_N, SB, tau, pd, kind)
        worst[0] = 0.0
        BPI[N, 3] = 0
        if code & 1 and terminal(Wb, Cbx, cb, affine, thr, CH, BPF, BPI, worst) < 0:
            return HANDOFF  # non-finite terminal rows: the reference's errors
        if code > 1:
            if nu > 2:  # the batched NumPy determined rule: the reference loop
                return HANDOFF
            determined(Wc, Ca, thr, kind, rowidx, R)
        for i in range(info.shape[0]):
            info[i] = 0
        k = N - 1
        rows_in = BPI[N, 3] > 0
        back_propagated = (code & 1) != 0  # (terminal rows, or a chain below)
        while k >= 0:
            if not rows_in:
                k = backward(k, Ga, Ha, SB, KA, Zall, tau, pd, kind, Wc, Wb, Ca, R, rowidx,
                             Zbuf, convexify, reg, thr, info)
                if k < 0:  # -1: done; below: a Z_uu that is not positive definite
                    break
            back_propagated = True
            chain(k, Ga, Ha, Ca, Cba, Wc, Wb, SB, KA, Zall, tau, pd, kind, BPF, BPG, CH,
                  BPI, thr, bstat, worst)
            if bstat[0] != 0:  # a stage for the reference routine (and its messages)
                k = -2
                break
            k = bstat[1]
            rows_in = False
        if k != -1:  # below -1: a Z_uu that is not positive definite (-2: for the chain)
            return NOT_CONVEX if k < -2 else HANDOFF
        counts[0] += 1
        for i in range(dmu.shape[0]):
            for j in range(dmu.shape[1]):
                dmu[i, j] = 0.0
        for i in range(dmub.shape[0]):
            for j in range(dmub.shape[1]):
                dmub[i, j] = 0.0
        forward(KA, fx, fu, d, SB, S_N, s_N, kind, R, rowidx, affine, x0, dx, du, dlam, dmu)
        if back_propagated:
            multipliers(kind, BPF, CH, BPI, affine, dx, dlam, dmu, dmub)
        viol = 0.0
        if kind[0] == 3 and BPI[0, 3] > 0:
            viol = _initial_violation(CH, BPI[0, 3], x0)
        out[0] = viol
        out[1] = 1.0 if back_propagated else 0.0
        if worst[0] > tol or viol > tol:
            return ENDED  # an inconsistent linearisation: the reference's end of the phase
        code = exchange(C, Cx, Cu, Cb, lCbx, Wc, Wb, dx, du, dmu, dmub, tol, feas, seen,
                        counts, nWc, nWb)
        if code != EXCHANGED:
            return SOLVED if code == OPTIMAL else ENDED
    return ENDED


@_njit
def exchange_phase_free(fill, fx, fu, d, Hxx, Hxu, Huu, hx, hu, qCx, qCu, qc, Cbx, cb, S_N_in,
                        Ga, Ha, Ca, Cba, C, Cx, Cu, Cb, lCbx, x0, tol, feas, thr, limit,
                        affine, convexify, reg, S_N, s_N, SB, KA, Zall, tau, pd, kind, R,
                        rowidx, Zbuf, info, dx, du, dlam, dmu, dmub, Wc, Wb, seen, counts, nWc,
                        nWb):
    """:func:`exchange_phase` for a problem without back-propagated stages.

    For problems whose working sets cannot hold more rows at a stage than it has inputs
    (no state rows, at most 2 nu mixed rows:
    :func:`~controllers.nmpc.compiled.warmup.can_back_propagate` is False), so that
    compiling it does not compile the SVD stage kernels; a stage that needs one (dependent
    rows) hands the working set back.

    Parameters
    ----------
    fill, fx, fu, d, Hxx, Hxu, Huu, hx, hu, qCx, qCu, qc, Cbx, cb, S_N_in
        As :func:`exchange_phase`.
    Ga, Ha, Ca, Cba, C, Cx, Cu, Cb, lCbx, x0, tol, feas, thr, limit, affine, convexify, reg
        As :func:`exchange_phase` (``Cbx`` also gives the exchange's state rows).
    S_N, s_N, SB, KA, Zall, tau, pd, kind, R, rowidx, Zbuf, info
        As :func:`exchange_phase`.
    dx, du, dlam, dmu, dmub, Wc, Wb, seen, counts, nWc, nWb
        As :func:`exchange_phase`.

    Returns
    -------
    int
        As :func:`exchange_phase` (:data:`HANDOFF` also for a back-propagated stage).
    """
    N = KA.shape[0]
    nu = KA.shape[1]
    if fill:
        prepare(fx, fu, d, Hxx, Hxu, Huu, hx, hu, qCx, qCu, qc, Cbx, cb, affine, Ga, Ha, Ca,
                Cba)
    if counts[3] == 0:  # the start counts as visited (as in the reference loop)
        _remember(seen, counts[3], Wc, Wb)
        counts[3] = 1
    while counts[0] < limit:
        code = setup(Wc, Wb, S_N_in, hx, affine, S_N, s_N, SB, tau, pd, kind)
        if code & 1:  # working state rows at N: the back-propagated kernels' job
            return HANDOFF
        if code > 1:
            if nu > 2:  # the batched NumPy determined rule: the reference loop
                return HANDOFF
            determined(Wc, Ca, thr, kind, rowidx, R)
        for i in range(info.shape[0]):
            info[i] = 0
        k = backward(N - 1, Ga, Ha, SB, KA, Zall, tau, pd, kind, Wc, Wb, Ca, R, rowidx, Zbuf,
                     convexify, reg, thr, info)
        if k != -1:  # k >= 0: a back-propagated stage; below -1: Z_uu not PD
            return NOT_CONVEX if k < -1 else HANDOFF
        counts[0] += 1
        for i in range(dmu.shape[0]):
            for j in range(dmu.shape[1]):
                dmu[i, j] = 0.0
        for i in range(dmub.shape[0]):
            for j in range(dmub.shape[1]):
                dmub[i, j] = 0.0
        forward(KA, fx, fu, d, SB, S_N, s_N, kind, R, rowidx, affine, x0, dx, du, dlam, dmu)
        code = exchange(C, Cx, Cu, Cb, lCbx, Wc, Wb, dx, du, dmu, dmub, tol, feas, seen,
                        counts, nWc, nWb)
        if code != EXCHANGED:
            return SOLVED if code == OPTIMAL else ENDED
    return ENDED
