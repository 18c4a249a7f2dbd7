r"""The exchange phase of the working-set loop on the compiled kernels, without objects.

:func:`compiled_exchange` runs the solves of the exchange phase of
:func:`controllers.nmpc.engine.active_set.solve_qp` on preallocated buffers: per
working set the stage kernels of the backward and forward runs
(:mod:`.recursion_kernels`, as :func:`~controllers.nmpc.compiled.recursion.factorize_compiled`
calls them, without convexification) and the exchange kernel
(:func:`.qp_kernels.exchange`: constraint values, exchange, repetition test); no
:class:`~controllers.nmpc.engine.factorization.Factorization` and no NumPy expression
per solve.  A solved QP becomes the same Factorization and
:class:`~controllers.nmpc.engine.factorization.StepSolution` that factorize_compiled and
its forward run give; a working set the stage kernels cannot take alone goes back to the
reference loop unsolved (with the counts and the visited working sets); a repeated
working set or the solve limit ends the phase as in the reference.  The reference loop
stays the definition; the tests compare the two on random problems and the cases.

Cost: O(N (n + m)^3) per solve, as the stage kernels, plus four or five kernel calls from
Python per solve and O(N (n + m)^2) of array preparation per QP.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..engine.eqp import EQPData
from ..engine.factorization import Factorization, StepSolution, TerminalRows
from ..problem import Linearization
from .recursion import CompiledStages, compiled_stage_blocks, stage_buffers

__all__ = ["ExchangeEnd", "compiled_exchange"]

_KERNELS: list[Any] = []


def _kernels() -> Any:
    """The numba kernel module (compiled or loaded from the disk cache on first use)."""
    if not _KERNELS:
        from . import qp_kernels

        _KERNELS.append(qp_kernels)
    return _KERNELS[0]


def _stage_kernels() -> Any:
    """The stage kernels of the recursion (:mod:`.recursion_kernels`)."""
    from .recursion import _kernels as recursion_kernels

    return recursion_kernels()


def _f64(a: Any) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (no copy when it is one already)."""
    return np.ascontiguousarray(a, dtype=np.float64)


@dataclass
class ExchangeEnd:
    """How the compiled exchange phase ended.

    Attributes
    ----------
    status
        ``"optimal"`` (``fac`` and ``sol`` hold the solution of the working set),
        ``"ended"`` (a working set repeated or the solve limit was reached: the
        reference's end of the phase follows) or ``"handoff"`` (the reference loop
        continues at the current working set, which is not solved yet).
    solves, adds, drops
        Counts after the kernel (including those passed in).
    seen
        The visited working sets as the reference's keys (``Wc.tobytes() +
        Wb.tobytes()``).
    fac, sol
        The factorisation and solution of an ``"optimal"`` end, else None.
    """

    status: str
    solves: int
    adds: int
    drops: int
    seen: set[bytes]
    fac: Factorization | None = None
    sol: StepSolution | None = None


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
        The working sets visited so far (the reference's keys).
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
    kern = _kernels()
    stage = _stage_kernels()
    N, nx, nu = base.N, base.nx, base.nu
    n1 = nx + 1
    nz = n1 + nu
    nc, ncs = base.Cx.shape[1], base.Cbx.shape[1]
    blocks, fwd = base.cached(("compiled stage blocks", True),
                              lambda: compiled_stage_blocks(base, True))
    Ga, Ha, Ca = blocks.Ga, blocks.Ha, blocks.Ca
    S_N_in, hx = _f64(base.S_N), _f64(base.hx)
    C, Cx, Cu = _f64(lin.C), _f64(lin.Cx), _f64(lin.Cu)
    Cb, Cbx = _f64(lin.Cb), _f64(lin.Cbx)
    width = N * nc + (N + 1) * ncs
    # one row per visited working set (rows from counts[3] on are written before read)
    seen_buf = np.empty((max(limit, solves) + 2 + len(seen), width), np.bool_)
    for i, key in enumerate(seen):
        seen_buf[i] = np.frombuffer(key, dtype=np.bool_)
    counts = np.array([solves, adds, drops, len(seen)], np.int64)
    nWc, nWb = np.empty_like(Wc), np.empty_like(Wb)
    S_N, s_N, SB, KA, Zuu, tau, pd, kind, R, rowidx = stage_buffers(N, nx, nu)
    Zbuf = np.empty((nz, nz))
    info = np.zeros(4, np.int64)
    dx = np.empty((N + 1, nx))
    du = np.empty((N, nu))
    dlam = np.empty((N + 1, nx))
    dmu = np.zeros((N, nc))
    x0 = np.empty(nx)
    x0[...] = dx0
    status = "ended"
    while counts[0] < limit:
        # the backward run of factorize_compiled without convexification; a working set
        # it cannot take alone goes back to the reference loop unsolved
        code = stage.setup(Wc, Wb, S_N_in, hx, True, S_N, s_N, SB, tau, pd, kind)
        if code & 1 or (code > 1 and nu > 2):  # terminal rows; nu > 2 determined rule
            status = "handoff"
            break
        if code > 1:
            stage.determined(Wc, Ca, rank, kind, rowidx, R)
        info[:] = 0
        r = stage.backward(N - 1, Ga, Ha, SB, KA, Zuu, tau, pd, kind, Wc, Wb, Ca, R,
                           rowidx, Zbuf, False, 0.0, rank, info)
        if r != -1:  # a back-propagated stage, or a Z_uu that is not positive definite
            status = "handoff"
            break
        counts[0] += 1
        dmu[...] = 0.0
        stage.forward(KA, *fwd, SB, S_N, s_N, kind, R, rowidx, True, x0, dx, du, dlam, dmu)
        # (no back-propagated stage, no terminal rows: the initial violation and the
        # inconsistency of this solve are 0, the state-row multipliers too)
        code = kern.exchange(C, Cx, Cu, Cb, Cbx, Wc, Wb, dx, du, dmu, float(tol),
                             float(feas), seen_buf, counts, nWc, nWb)
        if code != kern.EXCHANGED:
            status = "optimal" if code == kern.OPTIMAL else "ended"
            break
    keys = {seen_buf[i].tobytes() for i in range(int(counts[3]))}
    end = ExchangeEnd(status, int(counts[0]), int(counts[1]), int(counts[2]), keys)
    if status == "optimal":
        term = TerminalRows(S_N, s_N, np.zeros((0, nx)), np.zeros(0), np.zeros((0, 0)),
                            np.zeros(0, np.intp))
        end.fac = Factorization(
            K=KA[:, :, :nx], kff=KA[:, :, nx], Sa=SB[:N, : n1 * n1].reshape(N, n1, n1),
            Zuu=Zuu, tau=tau, reduced_pd=pd, kinds=kind, solved={}, terminal=term,
            data=base.with_working_set(Wc, Wb), inconsistent=0.0, regularized=False,
            backend=CompiledStages(SB, KA, kind, R, rowidx, blocks, fwd, float(rank)),
        )
        end.sol = StepSolution(dx, du, dlam, dmu, np.zeros((N + 1, ncs)), 0.0)
    return end
