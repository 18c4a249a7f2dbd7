r"""The working-set loop's solves on the compiled kernels, without objects.

:func:`compiled_exchange` runs the solves of the exchange phase of
:func:`controllers.nmpc.engine.active_set.solve_qp` on preallocated buffers
(the stage, back-propagation and solution arrays that the result keeps come from a
per-thread set that no earlier result refers to any more, :mod:`.qp_buffers`; the work
arrays that no result keeps are shared by the QPs of a thread, :class:`_Scratch`): per
working set the
stage kernels of the backward and forward runs (:mod:`.recursion_kernels`, as
:func:`~controllers.nmpc.compiled.recursion.factorize_compiled` calls them, without
convexification), the back-propagated stages and terminal rows
(:mod:`.back_propagation_kernels`) and the exchange kernel (:func:`.qp_kernels.exchange`:
constraint values, exchange, repetition test); no
:class:`~controllers.nmpc.engine.factorization.Factorization` and no NumPy expression
per solve.  A solved QP becomes the same Factorization and
:class:`~controllers.nmpc.engine.factorization.StepSolution` that factorize_compiled and
its forward run give; a working set the kernels cannot take alone (a Z_uu or reduced
Z_uu that is not positive definite -- ``"not_convex"`` for the stage kernels' Z_uu, so
the loop projects at once, or under the inertia rule -- whose QP with its current
shift the kernels solve -- shifts further and goes on --,
non-finite rows, nu > 2 determined stages) goes back to the reference loop unsolved
(with the counts and the visited working sets); a
repeated working set, an inconsistent linearisation or the solve limit ends the phase as
in the reference.  The reference loop stays the definition; the tests compare the two
on random problems and the cases.

:func:`compiled_primal` runs the solves of the primal phase the same way, each followed
by the reference loop's own step (the ratio test (2.78), the QP point and the working
sets, NumPy code shared by both paths); a working set the kernels cannot take alone, or
an inconsistent linearisation, goes back to the reference loop unsolved.

:func:`multiplier_gradients` gives the QP gradients of
``ActiveSetSQP._qp_data`` (without the inequality multipliers' terms) in one kernel call
(:func:`.qp_kernels.multiplier_gradients`) instead of the reference's NumPy expressions.

Why not one compiled call per QP: :mod:`.qp_kernels` records the measurement (the
cold-compile cost of a kernel that calls the stage kernels is far larger than the few
microseconds per solve it saves).  What the Python side does per QP instead: the stage
blocks are filled by one ``prepare`` call into the QP's cache (read by the reference
path's later solves of the same QP), the start working set is recorded as visited in
the buffer (no bytes key unless the phase hands back), a problem without state rows and
with at most 2 nu mixed rows starts on shared read-only back-propagation buffers (real
ones are made at its first back-propagated stage), the result objects share
read-only empty arrays, and the back-propagation buffers are zeroed again, reset per
solve and read for the result only when a kernel wrote them in this QP.

Cost: O(N (n + m)^3) per solve, as the stage kernels, plus four or five kernel calls from
Python per solve (one more per run of back-propagated stages and one for their
multipliers) and O(N (n + m)^2) of preparation per QP (the stage blocks, shared with the
reference path's solves).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..engine.eqp import EQPData
from ..engine.factorization import Factorization, StepSolution
from ..problem import Linearization
from .back_propagation import BackPropagation
from .qp_buffers import QPBuffers, take
from .recursion import CompiledStages, _bp_kernels
from .recursion import _kernels as _recursion_kernels

__all__ = ["ExchangeEnd", "compiled_exchange", "compiled_primal", "multiplier_gradients"]

_KERNELS: list[Any] = []


def _kernels() -> Any:
    """The numba kernel module (compiled or loaded from the disk cache on first use)."""
    if not _KERNELS:
        from . import qp_kernels

        _KERNELS.append(qp_kernels)
    return _KERNELS[0]


#: the key of the compiled stage blocks in EQPData.cached (as factorize_compiled's)
_BLOCKS_KEY = ("compiled stage blocks", True)


_asc = np.ascontiguousarray
_F8 = np.dtype(np.float64)  # (a dtype object: ascontiguousarray's fastest argument)


@dataclass
class ExchangeEnd:
    """How the compiled exchange phase ended.

    Attributes
    ----------
    status
        ``"optimal"`` (``fac`` and ``sol`` hold the solution of the working set),
        ``"ended"`` (a working set repeated or the solve limit was reached: the
        reference's end of the phase follows), ``"not_convex"`` (a Z_uu of the current
        working set, not solved, is not positive definite: the reference's factorisation
        without convexification would raise) or ``"handoff"`` (the reference loop
        continues at the current working set, which is not solved yet).
    solves, adds, drops
        Counts after the kernel (including those passed in).
    seen
        The visited working sets as the reference's keys (``Wc.tobytes() +
        Wb.tobytes()``); on an ``"optimal"`` end (the loop is over) the set passed in.
    fac, sol
        The factorisation and solution of an ``"optimal"`` end (and of the primal phase's
        ``"budget"`` end: its last solve), else None.
    """

    status: str
    solves: int
    adds: int
    drops: int
    seen: set[bytes]
    fac: Factorization | None = None
    sol: StepSolution | None = None


@dataclass(eq=False)
class _Scratch:
    """Work arrays of :func:`compiled_exchange` that no result refers to, kept per thread
    for one set of dimensions (written before they are read in every call).

    Attributes
    ----------
    dims
        (N, nx, nu, nc, ncs).
    nWc, nWb, Zbuf, info
        Work arrays of the exchange kernel (the next working sets) and of the backward
        kernel (a stage's Z block, its status words).
    counts
        int64 (4,): the exchange kernel's counts.
    x0
        float64 (nx,): the initial-state perturbation.
    seen
        bool (rows, N nc + (N+1) ncs): the visited working sets (grown on demand).
    idle
        The read-only back-propagation buffers of :meth:`idle_bp` (made on first use).
    pool
        The kept result buffers of these dimensions (:mod:`.qp_buffers`).
    """

    dims: tuple[int, int, int, int, int]
    nWc: np.ndarray
    nWb: np.ndarray
    Zbuf: np.ndarray
    info: np.ndarray
    counts: np.ndarray
    x0: np.ndarray
    seen: np.ndarray
    idle: BackPropagation | None = None
    pool: list[QPBuffers] = field(default_factory=list)

    @classmethod
    def of(cls, N: int, nx: int, nu: int, nc: int, ncs: int) -> _Scratch:
        """The calling thread's scratch for these dimensions (allocated when they change)."""
        dims = (N, nx, nu, nc, ncs)
        sc: _Scratch | None = getattr(_LOCAL, "scratch", None)
        if sc is None or sc.dims != dims:
            nz = nx + 1 + nu
            sc = cls(dims, np.empty((N, nc), np.bool_), np.empty((N + 1, ncs), np.bool_),
                     np.empty((nz, nz)), np.zeros(4, np.int64), np.zeros(4, np.int64),
                     np.empty(nx), np.empty((0, N * nc + (N + 1) * ncs), np.bool_))
            _LOCAL.scratch = sc
        return sc

    def idle_bp(self) -> BackPropagation:
        """Zero, read-only back-propagation buffers of these dimensions (shared by the
        results of the QPs without back-propagated stages)."""
        if self.idle is None:
            self.idle = BackPropagation.allocate(*self.dims)
            for a in (self.idle.BPF, self.idle.BPG, self.idle.CH, self.idle.BPI,
                      self.idle.status, self.idle.worst):
                a.flags.writeable = False
        return self.idle

    def seen_rows(self, rows: int) -> np.ndarray:
        """``seen`` with at least ``rows`` rows (contents of new rows undefined)."""
        if self.seen.shape[0] < rows:
            self.seen = np.empty((max(rows, 2 * self.seen.shape[0]), self.seen.shape[1]),
                                 np.bool_)
        return self.seen


_LOCAL = threading.local()


def compiled_exchange(
    lin: Linearization, dx0: np.ndarray, base: EQPData, Wc: np.ndarray, Wb: np.ndarray,
    seen: set[bytes], solves: int, adds: int, drops: int, limit: int, tol: float,
    feas: float, rank: float,
) -> ExchangeEnd:
    r"""The exchange phase of one QP (see the module) from the working sets ``Wc``/``Wb``.

    Parameters
    ----------
    lin
        Linearisation at the iterate (constraint values and rows).
    dx0
        :math:`\delta x_0 = x_0 - x(0)`.
    base
        The QP data (2.75)/(2.79); its compiled stage blocks are shared through
        :meth:`~controllers.nmpc.engine.eqp.EQPData.cached` with the reference path.
    Wc, Wb
        The loop's working sets: C-contiguous bool, changed in place.
    seen
        The working sets visited so far (the reference's keys); empty: only the start
        ``Wc``/``Wb`` (the kernel records it, without a key built here).
    solves, adds, drops
        The loop's counts so far.
    limit
        The phase's solve limit (``min(budget - 1, exchange_limit)``).
    tol, feas
        Multiplier and feasibility thresholds.
    rank
        ``tolerance.rank`` (relative rank threshold of the determined stages).

    Returns
    -------
    ExchangeEnd
        The end of the phase and the new counts.

    Notes
    -----
    Only for the convexification rules that first try the QP as it is (``"auto"``,
    ``"none"``): this path never convexifies, it hands a Z_uu that is not positive
    definite to the reference.  Cost: see the module.
    """
    return _run_phase(lin, dx0, base, Wc, Wb, seen, solves, adds, drops, limit, tol, feas,
                      rank, None)


def compiled_primal(
    lin: Linearization, dx0: np.ndarray, base: EQPData, Wc: np.ndarray, Wb: np.ndarray,
    solves: int, budget: int, tol: float, rank: float,
    update: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], bool],
) -> ExchangeEnd:
    r"""The solves of the primal phase of one QP (2.2.1) on the compiled kernels.

    Parameters
    ----------
    lin, dx0, base
        As :func:`compiled_exchange`.
    Wc, Wb
        The loop's working sets (C-contiguous bool; ``update`` changes them).
    solves
        The loop's solves so far.
    budget
        The solve budget of the QP: past it the phase ends with its last solution (the
        first working set is solved in any case).
    tol
        Threshold of an inconsistent linearisation.
    rank
        ``tolerance.rank``.
    update
        ``update(dx, du, dmu, dmub) -> solved``: the reference loop's step after a solve
        (the ratio test, the QP point and the working sets; the arrays are this phase's
        buffers, overwritten by the next solve).

    Returns
    -------
    ExchangeEnd
        ``"optimal"`` or ``"budget"`` with the factorisation and solution of the last
        solve, or ``"handoff"``/``"not_convex"``: the reference loop continues at the
        current working set, not solved here (a working set the kernels cannot take
        alone, as in :func:`compiled_exchange`, or an inconsistent linearisation, whose
        ``"degenerate"`` end the reference gives with its own factorisation).  Its
        ``adds``, ``drops`` and ``seen`` are not this phase's (``update`` keeps those).

    Notes
    -----
    The update stays the reference's NumPy code
    (:func:`~controllers.nmpc.engine.active_set._primal_update`).  A compiled update
    (the same arithmetic as one kernel) was measured for issue 18 on the DC/DC overload
    loop, in a slow phase of the 2-core VM: the primal phases of two solves took 459 us
    on the reference loop, 314 us with these compiled solves and 121 us with the update
    compiled too, but that kernel's cold compile took 5.9-7.7 CPU s (the exchange kernel:
    2.7-3.0 s), which the cold compile of a pendulum MPC (18.2 s of the 20 s target)
    cannot take.  Cost per solve: that of :func:`compiled_exchange`'s, plus the update's
    NumPy expressions.
    """
    return _run_phase(lin, dx0, base, Wc, Wb, set(), solves, 0, 0, budget, tol, tol, rank,
                      update)


def _run_phase(
    lin: Linearization, dx0: np.ndarray, base: EQPData, Wc: np.ndarray, Wb: np.ndarray,
    seen: set[bytes], solves: int, adds: int, drops: int, limit: int, tol: float,
    feas: float, rank: float, update: Callable[..., bool] | None,
) -> ExchangeEnd:
    """:func:`compiled_exchange` (``update`` None) or :func:`compiled_primal` (``update``
    its step after a solve, ``limit`` its budget)."""
    stage = _recursion_kernels()
    fx = base.fx
    N, nx, nu = fx.shape[0], fx.shape[1], base.fu.shape[2]
    nc, ncs = base.Cx.shape[1], base.Cbx.shape[1]
    full = ncs > 0 or nc > 2 * nu  # (warmup.can_back_propagate's rule)
    scratch = _Scratch.of(N, nx, nu, nc, ncs)
    # the arrays the result keeps: a set of the thread's that no earlier result refers
    # to any more (qp_buffers), else new ones
    buf = take(scratch.pool, scratch.dims, full)
    # the stage blocks are shared with the reference path's solves of this QP (the
    # cache of factorize_compiled): filled here when they are not there yet
    cached = base.lookup(_BLOCKS_KEY)
    fill = cached is None
    if fill:
        blocks = buf.blocks
        fwd = (_asc(fx, _F8), _asc(base.fu, _F8), _asc(base.d, _F8))
    else:
        blocks, fwd = cached
    S_N, s_N, SB, KA, Zuu, tau, pd, kind, R, rowidx = buf.stages
    # without back-propagated stages nothing writes or reads these buffers (all zero,
    # read-only): the thread's shared set serves
    bp = buf.bp if buf.bp is not None else scratch.idle_bp()
    thr = float(rank)
    # one row per visited working set (rows from counts[3] on are written before read)
    rows = max(limit, solves) + 2 + len(seen)
    seen_buf = scratch.seen if scratch.seen.shape[0] >= rows else scratch.seen_rows(rows)
    for i, key in enumerate(seen):
        seen_buf[i] = np.frombuffer(key, dtype=np.bool_)
    counts = scratch.counts
    counts[0], counts[1], counts[2], counts[3] = solves, adds, drops, len(seen)
    dx, du, dlam, dmu, dmub = buf.solution
    x0 = scratch.x0
    x0[...] = dx0
    a, F8 = _asc, _F8
    # (fx, fu, d, Hxx, Hxu, Huu, hx, hu, Cx, Cu, c, Cbx, cb) of the QP, S(N), the stage
    # blocks, the linearisation's constraint values and rows, and the stage buffers
    qCx, qCu, qc, qCbx, qcb = (a(base.Cx, F8), a(base.Cu, F8), a(base.c, F8),
                               a(base.Cbx, F8), a(base.cb, F8))
    # (the SQP's QP shares the linearisation's rows and values: converted once)
    lC = qc if lin.C is base.c else a(lin.C, F8)
    lCx = qCx if lin.Cx is base.Cx else a(lin.Cx, F8)
    lCu = qCu if lin.Cu is base.Cu else a(lin.Cu, F8)
    lCb = qcb if lin.Cb is base.cb else a(lin.Cb, F8)
    lCbx = qCbx if lin.Cbx is base.Cbx else a(lin.Cbx, F8)
    qp_arrays = (*fwd, a(base.Hxx, F8), a(base.Hxu, F8), a(base.Huu, F8), a(base.hx, F8),
                 a(base.hu, F8), qCx, qCu, qc, qCbx, qcb, a(base.S_N, F8), blocks.Ga,
                 blocks.Ha, blocks.Ca, blocks.Cba, lC, lCx, lCu, lCb, lCbx, x0, S_N, s_N, SB,
                 KA, Zuu, tau, pd, kind, R, rowidx)
    if fill:  # (the stage blocks of compiled_stage_blocks, into the QP's cache below)
        stage.prepare(*qp_arrays[:13], True, blocks.Ga, blocks.Ha, blocks.Ca, blocks.Cba)
    if not seen:  # the start counts as visited (solve_qp's loop has it in its keys)
        _kernels()._remember(seen_buf, 0, Wc, Wb)
        counts[3] = 1
    buf.written = True  # (until _solves says that no kernel wrote the bp buffers)
    status, bp, written = _solves(stage, qp_arrays, bp, full, scratch, dx, du, dlam, dmu,
                                  dmub, Wc, Wb, seen_buf, counts, float(tol), float(feas),
                                  thr, int(limit), update)
    buf.written = written
    BPI = bp.BPI
    if fill:
        base.cached(_BLOCKS_KEY, lambda: (blocks, fwd))
    if status not in ("optimal", "budget"):
        keys = {seen_buf[i].tobytes() for i in range(int(counts[3]))}
        return ExchangeEnd(status, int(counts[0]), int(counts[1]), int(counts[2]), keys)
    # a KKT point of the QP, or the primal phase's last solve within its budget: its
    # Factorization and StepSolution (the loop is over, so the visited sets are not
    # needed: ``seen`` is returned as it came)
    # (bp buffers no kernel wrote are zero: no terminal rows, no back-propagated stage)
    if written and (BPI[N, 3] > 0 or BPI[N, 2] > 0):
        term = bp.terminal(S_N, s_N)
    else:
        term = buf.no_rows  # (S_N, s_N and shared empty rows)
    K, kff, Sa = buf.gains
    fac = Factorization(
        K, kff, Sa, Zuu, tau, pd, kind, {}, term, base.with_working_set(Wc, Wb),
        float(bp.worst[0]) if written else 0.0, False,
        CompiledStages(SB, KA, kind, R, rowidx, blocks, fwd, thr, bp))
    viol = (_initial_violation(bp.CH, BPI, x0)
            if written and kind[0] == 3 and BPI[0, 3] > 0 else 0.0)
    return ExchangeEnd(status, int(counts[0]), int(counts[1]), int(counts[2]), seen, fac,
                       StepSolution(dx, du, dlam, dmu, dmub, viol))


def _solves(stage: Any, qp_arrays: tuple[np.ndarray, ...], bp: BackPropagation, full: bool,
            scratch: _Scratch, dx: np.ndarray, du: np.ndarray, dlam: np.ndarray,
            dmu: np.ndarray, dmub: np.ndarray, Wc: np.ndarray, Wb: np.ndarray,
            seen: np.ndarray, counts: np.ndarray, tol: float, feas: float, thr: float,
            limit: int, update: Callable[..., bool] | None = None
            ) -> tuple[str, BackPropagation, bool]:
    """The solves and exchanges of :func:`compiled_exchange` (``update`` None), or the
    solves and updates of :func:`compiled_primal` (``limit`` the budget: the first
    working set is solved whatever the count), on the stage kernels; returns the end's
    status, the back-propagation buffers of the last solve (``bp`` itself, or real ones
    made at the first back-propagated stage when ``bp`` is the idle set) and whether a
    kernel wrote them (else they are still all zero, as on entry)."""
    (fx, fu, d, _Hxx, _Hxu, _Huu, hx, _hu, _qCx, _qCu, _qc, Cbx, cb, S_N_in, Ga, Ha, Ca,
     Cba, C, Cx, Cu, Cb, lCbx, x0, S_N, s_N, SB, KA, Zuu, tau, pd, kind, R,
     rowidx) = qp_arrays
    kern = _kernels()
    N, nu = KA.shape[0], KA.shape[1]
    Zbuf, info = scratch.Zbuf, scratch.info
    null_space = stage.null_space_argument(nu, Ca.shape[1])
    written = False  # (bp is zero until the terminal or chain kernel writes it)
    first = update is not None  # (the primal phase solves its start in any case)
    while counts[0] < limit or first:
        first = False
        # the backward run of factorize_compiled without convexification; a working set
        # it cannot take alone goes back to the reference loop unsolved
        code = stage.setup(Wc, Wb, S_N_in, hx, True, S_N, s_N, SB, tau, pd, kind)
        if written:  # (no terminal rows until the terminal kernel finds some again)
            bp.worst[0] = 0.0
            bp.BPI[N, 2] = 0
            bp.BPI[N, 3] = 0
        if code & 1:
            written = True
            if _bp_kernels().terminal(Wb, Cbx, cb, True, thr, bp.CH, bp.BPF, bp.BPI,
                                      bp.worst) < 0:
                return "handoff", bp, written  # non-finite terminal rows: the reference's
        if code > 1:
            if nu > 2:  # the batched NumPy determined rule: the reference loop
                return "handoff", bp, written
            stage.determined(Wc, Ca, thr, kind, rowidx, R)
        info.fill(0)
        k = N - 1
        rows_in = bool(code & 1) and bp.BPI[N, 3] > 0
        back_propagated = bool(code & 1)  # (terminal rows, or a chain below)
        while k >= 0:
            if not rows_in:
                k = stage.backward(k, Ga, Ha, SB, KA, Zuu, tau, pd, kind, Wc, Wb, Ca, R,
                                   rowidx, Zbuf, False, 0.0, thr, info, null_space)
                if k < 0:  # -1: done; below: a Z_uu that is not positive definite
                    break
            if not full:  # the first back-propagated stage of this QP: real buffers
                bp = BackPropagation.allocate(*scratch.dims)
                full = True
            back_propagated = written = True
            _bp_kernels().chain(k, Ga, Ha, Ca, Cba, Wc, Wb, SB, KA, Zuu, tau, pd, kind,
                                bp.BPF, bp.BPG, bp.CH, bp.BPI, thr, bp.status, bp.worst)
            if bp.status[0] != 0:  # a stage for the reference routine (and its messages)
                k = -2
                break
            k = int(bp.status[1])
            rows_in = False
        if k != -1:  # below -1: a Z_uu that is not positive definite (-2: for the chain)
            return ("not_convex" if k < -2 else "handoff"), bp, written
        counts[0] += 1
        dmu.fill(0.0)
        dmub.fill(0.0)
        stage.forward(KA, fx, fu, d, SB, S_N, s_N, kind, R, rowidx, True, x0, dx, du, dlam,
                      dmu)
        if back_propagated:
            _bp_kernels().multipliers(kind, bp.BPF, bp.CH, bp.BPI, True, dx, dlam, dmu, dmub)
        # (stage 0 is back-propagated only when the chain ran in this solve)
        viol = (_initial_violation(bp.CH, bp.BPI, x0)
                if back_propagated and kind[0] == 3 and bp.BPI[0, 3] > 0 else 0.0)
        if written and (bp.worst[0] > tol or viol > tol):
            if update is None:
                return "ended", bp, written  # an inconsistent linearisation: the reference's
            counts[0] -= 1  # (the reference solves it again for its "degenerate" end)
            return "handoff", bp, written
        if update is not None:
            if update(dx, du, dmu, dmub):
                return "optimal", bp, written
            continue
        code = kern.exchange(C, Cx, Cu, Cb, lCbx, Wc, Wb, dx, du, dmu, dmub, tol, feas, seen,
                             counts, scratch.nWc, scratch.nWb)
        if code != kern.EXCHANGED:
            return ("optimal" if code == kern.OPTIMAL else "ended"), bp, written
    return ("ended" if update is None else "budget"), bp, written


def multiplier_gradients(
    lin: Linearization, mu: np.ndarray, mub: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    r"""The gradients of the QP of ``ActiveSetSQP._qp_data`` in one kernel call.

    Parameters
    ----------
    lin
        The linearisation (gradients h_x, H_u and the constraint rows).
    mu, mub
        The iterate's multipliers, (N, nc) and (N+1, ncs).

    Returns
    -------
    tuple of ndarray
        :math:`(h_x - [C_x^T\mu]_{1..N-1} - [\bar C_x^T\bar\mu]_{1..N},\
        H_u - C_u^T\mu)`, each the linearisation's own array when its correction is
        zero (all its multipliers are); the same values as the reference expressions to
        rounding (:func:`.qp_kernels.multiplier_gradients`).  O(N (nc + ncs)(n + m)).
    """
    hx, hu = lin.hx, lin.Hu
    hx_out = np.empty(hx.shape)
    hu_out = np.empty(hu.shape)
    a, F8 = _asc, _F8
    code = _kernels().multiplier_gradients(a(hx, F8), a(hu, F8), a(lin.Cx, F8), a(lin.Cu, F8),
                                           a(lin.Cbx, F8), a(mu, F8), a(mub, F8), hx_out,
                                           hu_out)
    return (hx_out if code & 2 else hx), (hu_out if code & 1 else hu)


def _initial_violation(CH: np.ndarray, BPI: np.ndarray, x0: np.ndarray) -> float:
    r""":math:`|\hat C_x(0)\delta x_0 + \hat c(0)|_\infty` from the buffers."""
    q = int(BPI[0, 3])
    nx = x0.shape[0]
    return float(np.abs(CH[0, :q, :nx] @ x0 + CH[0, :q, nx]).max())
