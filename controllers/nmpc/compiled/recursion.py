r"""The backward and forward runs of :mod:`controllers.nmpc.engine.recursion`, compiled.

:func:`factorize_compiled` does the arithmetic of
:func:`~controllers.nmpc.engine.recursion.reference_factorize` with the numba stage
loops of :mod:`.recursion_kernels`.  One kernel call runs the backward recursion down
from a stage through every stage it can take -- FREE, DETERMINED (nu working mixed rows
with a nonsingular C_u) and NULL_SPACE (fewer working mixed rows than inputs, full
rank) -- and stops at the first stage that needs the SVD back-propagation (rows from
k+1, working state rows, dependent or more rows than inputs) or a convexification with
nu > 1.  The back-propagated stages run in
:func:`.back_propagation_kernels.chain` (the terminal rows in
:func:`.back_propagation_kernels.terminal`) and the stage kernel resumes under them.
Only a back-propagated stage whose reduced Hessian needs the convexification shift (or
has non-finite rows) and a nu > 1 free stage to convexify take the reference routines
(:func:`~controllers.nmpc.engine.recursion.constrained_stage`), recorded into the same
buffers.  The results agree with the reference to rounding, and every error is raised
with the same message.

Buffer layouts (:class:`CompiledStages`, shared with the kernels):

* ``SB`` (N+1, (nx+1)^2 + 1): row k holds :math:`S_a(k) = [[S, T], [T^T, *]]`
  row-major, then a 1;
* ``KA`` (N, nu, nx+1): :math:`[K^*(k) | k(k)]`;
* ``kind`` (N,) int8: the :class:`~controllers.nmpc.engine.factorization.StageKind`;
* ``R`` (N, nu, 3 (nx+1) + nz): per stage [Ka | E | W | Om] with Ka = -C_u^{-1}[C_x | c]
  (determined stages), E the working rows [C_x | c | C_u], W = Z_uu Ka + Z_ua and Om
  the multiplier map of the working rows (ω = Om [δx; 1]);
* ``rowidx`` (N, nu+1) int64: the working row indices of a DETERMINED/NULL_SPACE stage
  and, in the last column, their number;
* ``BPF``, ``BPG``, ``CH``, ``BPI``
  (:class:`~controllers.nmpc.compiled.back_propagation.BackPropagation`): the
  BACK_PROPAGATED stages and the terminal rows, layouts in
  :mod:`.back_propagation_kernels`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustsets.errors import NumericalError
from robustsets.tolerance import Tolerance

from ..engine.eqp import EQPData
from ..engine.factorization import (
    Factorization,
    StageFactor,
    StageKind,
    StepSolution,
    TerminalRows,
)
from ..engine.recursion import (
    StageBlocks,
    constrained_stage,
    convexification_shift,
    stage_rows,
    terminal_rows,
)
from .back_propagation import BackPropagation

__all__ = ["CompiledStages", "factorize_compiled", "compiled_stage_blocks", "stage_buffers",
           "determined_stages"]


_KERNELS: list[Any] = []
_BP_KERNELS: list[Any] = []


def _kernels() -> Any:
    """The numba kernels (imported, and compiled or loaded from the disk cache, on first
    use)."""
    if not _KERNELS:
        from . import recursion_kernels

        _KERNELS.append(recursion_kernels)
    return _KERNELS[0]


def _bp_kernels() -> Any:
    """The back-propagated stage kernels (compiled or loaded at the first such stage)."""
    if not _BP_KERNELS:
        from . import back_propagation_kernels

        _BP_KERNELS.append(back_propagation_kernels)
    return _BP_KERNELS[0]


#: the stage kinds as plain ints (the kernels' codes; comparisons in the hot path)
_CANDIDATE = int(StageKind.CANDIDATE)
_BACK_PROPAGATED = int(StageKind.BACK_PROPAGATED)


_EMPTY = np.zeros(0)
_EMPTY_2D = np.zeros((0, 0))
_EMPTY_IDX = np.zeros(0, np.intp)
for _a in (_EMPTY, _EMPTY_2D, _EMPTY_IDX):
    _a.flags.writeable = False


def _f64(a: Any) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (no copy when it is one already)."""
    return np.ascontiguousarray(a, dtype=np.float64)


@dataclass(frozen=True)
class _Offsets:
    """Column offsets of the blocks [Ka | E | W | Om] in a row of ``R``."""

    n1: int
    nz: int

    @property
    def E(self) -> slice:
        return slice(self.n1, self.n1 + self.nz)

    @property
    def W(self) -> slice:
        return slice(self.n1 + self.nz, 2 * self.n1 + self.nz)

    @property
    def Om(self) -> slice:
        return slice(2 * self.n1 + self.nz, 3 * self.n1 + self.nz)


@dataclass
class CompiledStages:
    """Buffers of a compiled backward run (layouts in the module docstring).

    Attributes
    ----------
    SB, KA, kind, R, rowidx
        The kernel buffers.
    blocks
        The stage blocks the run used.
    fwd
        (f_x, f_u, d) as C-contiguous float64, read by the forward kernel.
    thr_rel
        Relative rank threshold of the run.
    bp
        The back-propagated stages and terminal rows.
    """

    SB: np.ndarray
    KA: np.ndarray
    kind: np.ndarray
    R: np.ndarray
    rowidx: np.ndarray
    blocks: StageBlocks
    fwd: tuple[np.ndarray, np.ndarray, np.ndarray]
    thr_rel: float
    bp: BackPropagation

    def stage_factors(self, fac: Factorization) -> dict[int, StageFactor]:
        """StageFactors of every stage with working rows, including those the kernels
        solved (built here: DETERMINED from ``R``, NULL_SPACE by the reference stage
        routine from the stored S(k+1), with the kernel's K, k, S, T, Z_uu and Om,
        BACK_PROPAGATED from the back-propagation buffers).

        Parameters
        ----------
        fac
            The factorisation these buffers belong to.

        Returns
        -------
        dict
            Stage -> StageFactor; O(N (n + m)^3) for the rebuilt stages.
        """
        N, nu, nx = fac.K.shape
        off = _Offsets(nx + 1, nx + 1 + nu)
        out = dict(fac.solved)
        for k in np.flatnonzero(self.kind == StageKind.DETERMINED).tolist():
            out[k] = self._determined_factor(fac, k, off)
        for k in np.flatnonzero(self.kind == StageKind.NULL_SPACE).tolist():
            out[k] = self._null_space_factor(fac, k, off)
        for k in np.flatnonzero(self.kind == StageKind.BACK_PROPAGATED).tolist():
            if k not in out:
                out[k] = self.bp.stage_factor(fac, k)
        return dict(sorted(out.items()))

    def _determined_factor(self, fac: Factorization, k: int, off: _Offsets) -> StageFactor:
        nu, nx = fac.K.shape[1:]
        n1 = nx + 1
        E = self.R[k, :, off.E]
        Eu = E[:, n1:]
        Ma = -self.R[k, :, off.W]  # multipliers of C~_u = I rows: -(Z_uu Ka + Z_ua)
        return StageFactor(
            K=fac.K[k], kff=fac.kff[k], Kmu=Ma[:, :nx], kmu=Ma[:, nx], S=fac.Sa[k, :nx, :nx],
            s=fac.Sa[k, :nx, nx], Chat=np.zeros((0, nx)), chat=np.zeros(0),
            Ar=np.linalg.solve(Eu.T, np.eye(nu)), Bq=np.zeros((nu, 0)),
            Om=self.R[k, :, off.Om], idx_c=np.array(self.rowidx[k, :nu], dtype=np.intp),
            idx_b=np.zeros(0, np.intp), p2=0, Ctil_u=np.eye(nu),
            Ctil_x=np.linalg.solve(Eu, E[:, :nx]), V0=np.zeros((nu, 0)),
            Zuu=np.atleast_2d(fac.Zuu[k]), tau=0.0, reduced_pd=True,
        )

    def _null_space_factor(self, fac: Factorization, k: int, off: _Offsets) -> StageFactor:
        nu, nx = fac.K.shape[1:]
        n1 = nx + 1
        p = int(self.rowidx[k, nu])
        idx_c = np.array(self.rowidx[k, :p], dtype=np.intp)
        Sn = self.SB[k + 1, : n1 * n1].reshape(n1, n1)
        Ga = self.blocks.Ga[k]
        Z = Ga.T @ Sn @ Ga + self.blocks.Ha[k]
        st, _ = constrained_stage(k, Z, self.blocks.Ca[k, idx_c], idx_c, np.zeros(0, np.intp),
                                  0, nx, nu, self.thr_rel, True, 0.0)
        return dataclasses.replace(
            st, K=fac.K[k], kff=fac.kff[k], Zuu=fac.Zuu[k], S=fac.Sa[k, :nx, :nx],
            s=fac.Sa[k, :nx, nx], Om=self.R[k, :p, off.Om])

    def rows_at_start(self) -> tuple[np.ndarray, np.ndarray]:
        r""":math:`(\hat C_x(0), \hat c(0))`: the rows stage 0 sends back (empty unless stage
        0 is back-propagated).

        Returns
        -------
        tuple of ndarray
            (q, nx) and (q,); O(q n).
        """
        if self.kind.shape[0] and self.kind[0] == _BACK_PROPAGATED:
            return self.bp.sent_rows(0)
        nx = self.KA.shape[2] - 1
        return np.zeros((0, nx)), np.zeros(0)

    def forward(self, fac: Factorization, dx0: np.ndarray, affine: bool) -> StepSolution:
        """:meth:`Factorization.forward` on the compiled stage loop.

        Parameters
        ----------
        fac
            The factorisation these buffers belong to.
        dx0
            Initial-state perturbation δx(0).
        affine
            Keep the affine terms.

        Returns
        -------
        StepSolution
            As the reference forward run (to rounding); O(N (n + m)^2).
        """
        data = fac.data
        N, nu, nx = fac.K.shape
        x0 = np.empty(nx)
        x0[...] = dx0
        dx = np.empty((N + 1, nx))
        du = np.empty((N, nu))
        dlam = np.empty((N + 1, nx))
        dmu = np.zeros((N, data.Cx.shape[1]))
        dmub = np.zeros((N + 1, data.Cbx.shape[1]))
        term = fac.terminal
        bp = self.bp
        _kernels().forward(self.KA, *self.fwd, self.SB, term.S, term.s, self.kind, self.R,
                           self.rowidx, affine, x0, dx, du, dlam, dmu)
        if term.idx_b.shape[0] or (self.kind == _BACK_PROPAGATED).any():
            _bp_kernels().multipliers(self.kind, bp.BPF, bp.CH, bp.BPI, affine, dx, dlam, dmu,
                                      dmub)
        return StepSolution(dx, du, dlam, dmu, dmub, fac.initial_violation(x0, affine))


def stage_buffers(N: int, nx: int, nu: int) -> tuple[np.ndarray, ...]:
    """Uninitialised work arrays of one compiled backward/forward run (layouts above).

    Parameters
    ----------
    N : int
        Horizon.
    nx, nu : int
        State and input dimensions.

    Returns
    -------
    tuple of ndarray
        ``(S_N, s_N, SB, KA, Zuu, tau, pd, kind, R, rowidx)``: the terminal S(N) (nx, nx)
        and s(N) (nx,), the stage blocks SB (N+1, (nx+1)²+1), the gains KA (N, nu, nx+1),
        the reduced Hessians Zuu (N, nu, nu), tau (N,), the positive-definiteness flags pd
        (N,) bool, the stage kinds (N,) int8, the determined-stage rows R
        (N, nu, 3(nx+1)+nx+1+nu) and their indices rowidx (N, nu+1).
    """
    n1 = nx + 1
    nz = n1 + nu
    return (np.empty((nx, nx)), np.empty(nx), np.empty((N + 1, n1 * n1 + 1)),
            np.empty((N, nu, n1)), np.empty((N, nu, nu)), np.empty(N),
            np.empty(N, np.bool_), np.empty(N, np.int8), np.empty((N, nu, 3 * n1 + nz)),
            np.empty((N, nu + 1), np.intp))


def compiled_stage_blocks(data: EQPData, affine: bool) -> tuple[StageBlocks, tuple[Any, ...]]:
    """The stage blocks of :func:`~controllers.nmpc.engine.recursion.stage_blocks` from one
    compiled loop, and (f_x, f_u, d) as float64 for the forward kernel.

    Parameters
    ----------
    data
        The QP.
    affine
        Include the affine terms.

    Returns
    -------
    tuple
        (StageBlocks, (f_x, f_u, d)); O(N (n + m)^2).
    """
    N, nx, nu = data.N, data.nx, data.nu
    n1 = nx + 1
    nz = n1 + nu
    nc, ncs = data.Cx.shape[1], data.Cbx.shape[1]
    Ga = np.empty((N, n1, nz))
    Ha = np.empty((N, nz, nz))
    Ca = np.empty((N, nc, nz))
    Cba = np.empty((N, ncs, nz))
    fwd = (_f64(data.fx), _f64(data.fu), _f64(data.d))
    _kernels().prepare(*fwd, _f64(data.Hxx), _f64(data.Hxu), _f64(data.Huu), _f64(data.hx),
                       _f64(data.hu), _f64(data.Cx), _f64(data.Cu), _f64(data.c),
                       _f64(data.Cbx), _f64(data.cb), bool(affine), Ga, Ha, Ca, Cba)
    return StageBlocks(Ga, Ha, Ca, Cba, affine), fwd


def determined_stages(
    Wc: np.ndarray, Ca: np.ndarray, nx: int, nu: int, thr_rel: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Stages whose working mixed rows fix δu alone (the compiled run's DETERMINED).

    Parameters
    ----------
    Wc
        Working mixed rows, (N, nc).
    Ca
        Augmented mixed rows [C_x | c | C_u], (N, nc, nz).
    nx, nu
        Dimensions.
    thr_rel
        Relative rank threshold (as in the reference stage routine).

    Returns
    -------
    tuple
        (stages F, row indices (F, nu), rows (F, nu, nz), gains
        :math:`-C_u^{-1}[C_x | c]` (F, nu, nx+1)).

    Notes
    -----
    Exactly nu working rows with :math:`\sigma_{min}(C_u) >` ``thr_rel`` times the row
    scale.  Batched over the horizon (the kernel ``determined`` does the same for
    nu <= 2 in compiled code); O(N nu^3).
    """
    n1 = nx + 1
    cand = np.flatnonzero(Wc.sum(axis=1) == nu)
    if cand.size == 0:
        return (cand, np.zeros((0, nu), np.intp), np.zeros((0, nu, Ca.shape[2])),
                np.zeros((0, nu, n1)))
    idx = np.argsort(~Wc[cand], axis=1, kind="stable")[:, :nu]  # the nu working rows
    E = Ca[cand[:, None], idx]
    Eu = E[:, :, n1:]
    a = np.abs(E)
    a[:, :, nx] = 0.0
    scale = np.maximum(1.0, a.max(axis=(1, 2)))
    ok = np.linalg.svd(Eu, compute_uv=False)[:, -1] > thr_rel * scale
    cand, idx, E, Eu = cand[ok], idx[ok], E[ok], Eu[ok]
    return cand, idx, E, -np.linalg.solve(Eu, E[:, :, :n1])


def factorize_compiled(
    data: EQPData, tolerance: Tolerance, convexify: bool, regularization: float,
    affine: bool, reuse: bool,
) -> Factorization:
    """:func:`~controllers.nmpc.engine.recursion.factorize` on the compiled stage loops.

    Parameters
    ----------
    data, tolerance, convexify, regularization, affine, reuse
        As :func:`~controllers.nmpc.engine.recursion.factorize`.

    Returns
    -------
    Factorization
        The same factors as the reference (to rounding), with ``backend`` set.

    Raises
    ------
    NumericalError
        With the reference's messages.
    """
    kern = _kernels()
    N, nx, nu = data.N, data.nx, data.nu
    n1 = nx + 1
    nz = n1 + nu
    nc, ncs = data.Cx.shape[1], data.Cbx.shape[1]
    if reuse:
        blocks, fwd = data.cached(("compiled stage blocks", affine),
                                  lambda: compiled_stage_blocks(data, affine))
    else:
        blocks, fwd = compiled_stage_blocks(data, affine)
    thr_rel = float(tolerance.rank)
    S_N, s_N, SB, KA, Zuu, tau, pd, kind, R, rowidx = stage_buffers(N, nx, nu)
    bp = BackPropagation.allocate(N, nx, nu, nc, ncs)
    Wc = np.ascontiguousarray(data.Wc, dtype=np.bool_)
    Wb = np.ascontiguousarray(data.Wb, dtype=np.bool_)
    code = kern.setup(Wc, Wb, _f64(data.S_N), _f64(data.hx), bool(affine), S_N, s_N, SB, tau,
                      pd, kind)
    if code & 1:  # working state rows at N (S(N), T(N) as the kernel copied them)
        if _bp_kernels().terminal(Wb, _f64(data.Cbx), _f64(data.cb), bool(affine), thr_rel,
                                  bp.CH, bp.BPF, bp.BPI, bp.worst) < 0:
            bp.record_terminal(terminal_rows(data, affine, thr_rel))
        term = bp.terminal(S_N, s_N)
    else:
        term = TerminalRows(S_N, s_N, np.zeros((0, nx)), _EMPTY, _EMPTY_2D, _EMPTY_IDX)
    if code > 1:  # working mixed rows: mark the determined candidates
        if nu <= 2:
            kern.determined(Wc, blocks.Ca, thr_rel, kind, rowidx, R)
        else:
            cand, idx_f, E_f, KA_f = determined_stages(Wc, blocks.Ca, nx, nu, thr_rel)
            kind[cand] = _CANDIDATE
            rowidx[cand, :nu] = idx_f
            R[cand, :, n1 : n1 + nz] = E_f
            R[cand, :, :n1] = KA_f
    run = _BackwardRun(data, blocks, SB, KA, Zuu, tau, pd, kind, R, rowidx, Wc, Wb, bp,
                       thr_rel, bool(convexify), float(regularization))
    solved, shifted = run.run(term)  # (no candidate is left after a full run)
    Sa = SB[:N, : n1 * n1].reshape(N, n1, n1)
    return Factorization(
        K=KA[:, :, :nx], kff=KA[:, :, nx], Sa=Sa, Zuu=Zuu, tau=tau, reduced_pd=pd,
        kinds=kind, solved=solved, terminal=term, data=data,
        inconsistent=float(bp.worst[0]), regularized=shifted,
        backend=CompiledStages(SB, KA, kind, R, rowidx, blocks, fwd, thr_rel, bp),
    )


@dataclass
class _BackwardRun:
    """The backward loop of :func:`factorize_compiled`: stage-kernel runs, chains of
    back-propagated stages, and the stages the reference routines take."""

    data: EQPData
    blocks: StageBlocks
    SB: np.ndarray
    KA: np.ndarray
    Zuu: np.ndarray
    tau: np.ndarray
    pd: np.ndarray
    kind: np.ndarray
    R: np.ndarray
    rowidx: np.ndarray
    Wc: np.ndarray
    Wb: np.ndarray
    bp: BackPropagation
    thr_rel: float
    convexify: bool
    regularization: float

    def run(self, term: TerminalRows) -> tuple[dict[int, StageFactor], bool]:
        """Stages N-1..0; returns (the StageFactors the reference routine made, some stage
        shifted).  The worst inconsistency is left in ``bp.worst``."""
        kern = _kernels()
        data, blocks, bp = self.data, self.blocks, self.bp
        N = data.N
        n1 = data.nx + 1
        Sall = self.SB[:N, : n1 * n1].reshape(N, n1, n1)
        info = np.zeros(4, np.int64)
        Z = np.empty((n1 + data.nu, n1 + data.nu))
        null_space = kern.null_space_argument(data.nu, blocks.Ca.shape[1])
        solved: dict[int, StageFactor] = {}
        shifted = False
        k = N - 1
        rows_in = term.Chat.shape[0] > 0  # stage k receives rows from k+1
        while k >= 0:
            if not rows_in:  # the kernel runs down to the next stage it cannot take
                r = kern.backward(k, blocks.Ga, blocks.Ha, self.SB, self.KA, self.Zuu,
                                  self.tau, self.pd, self.kind, self.Wc, self.Wb, blocks.Ca,
                                  self.R, self.rowidx, Z, self.convexify, self.regularization,
                                  self.thr_rel, info, null_space)
                if r == -1:
                    break
                if r < -1:
                    what = "reduced Z_uu" if info[0] == 2 else "Z_uu"
                    raise NumericalError(
                        f"{what}({-2 - r}) is not positive definite (Theorem 2.1.1)")
                k = r
                if info[2] == 1:  # nu > 1, no working rows, Z_uu not PD: convexify here
                    shifted = True
                    self._convexified_free_stage(k, Z, Sall)
                    k -= 1
                    continue
            # stage k is back-propagated: the chain kernel takes it and those under it
            # that receive rows
            _bp_kernels().chain(k, blocks.Ga, blocks.Ha, blocks.Ca, blocks.Cba, self.Wc,
                                self.Wb, self.SB, self.KA, self.Zuu, self.tau, self.pd,
                                self.kind, bp.BPF, bp.BPG, bp.CH, bp.BPI, self.thr_rel,
                                bp.status, bp.worst)
            k = int(bp.status[1])
            if bp.status[0] == 0:
                rows_in = False
                continue
            st = self._reference_stage(k, Z, rows_in=k + 1 == N or self.kind[k + 1] == 3)
            shifted = shifted or st.tau > 0.0
            solved[k] = st
            rows_in = st.Chat.shape[0] > 0
            k -= 1
        return solved, shifted or bool(info[1])

    def _reference_stage(self, k: int, Z: np.ndarray, rows_in: bool) -> StageFactor:
        """Stage k by the reference routine (a reduced Hessian to convexify, or non-finite
        rows), recorded into the kernel buffers."""
        data, blocks, bp = self.data, self.blocks, self.bp
        nx = data.nx
        _kernels().stage_z(k, blocks.Ga, blocks.Ha, self.SB, Z)
        if rows_in:
            Chat, chat = bp.sent_rows(k + 1)
        else:
            Chat, chat = np.zeros((0, nx)), np.zeros(0)
        E, idx_c, idx_b = stage_rows(data, blocks, k, Chat, chat)
        st, incons = constrained_stage(k, Z, E, idx_c, idx_b, Chat.shape[0], nx, data.nu,
                                       self.thr_rel, self.convexify, self.regularization)
        bp.worst[0] = max(float(bp.worst[0]), incons)
        self.KA[k, :, :nx] = st.K
        self.KA[k, :, nx] = st.kff
        self.Zuu[k] = st.Zuu
        self.tau[k] = st.tau
        self.pd[k] = st.reduced_pd
        self.kind[k] = _BACK_PROPAGATED
        Sk = self.SB[k, : (nx + 1) ** 2].reshape(nx + 1, nx + 1)
        Sk[:nx, :nx] = st.S
        Sk[:nx, nx] = Sk[nx, :nx] = st.s
        Sk[nx, nx] = 0.0
        bp.record(k, st)
        return st

    def _convexified_free_stage(self, k: int, Z: np.ndarray, Sall: np.ndarray) -> None:
        """A stage without working rows whose Z_uu (nu > 1) is not positive definite."""
        nu = self.data.nu
        n1 = Z.shape[0] - nu
        Zs = 0.5 * (Z[n1:, n1:] + Z[n1:, n1:].T)
        tau = convexification_shift(Zs, Zs, self.regularization)
        try:
            L = np.linalg.cholesky(Zs + tau * np.eye(nu))
        except np.linalg.LinAlgError:
            raise NumericalError(f"convexification of Z_uu({k}) failed") from None
        sol = np.linalg.solve(L.T, np.linalg.solve(L, Z[n1:, :n1]))
        self.tau[k] = tau
        self.pd[k] = False
        self.KA[k] = -sol
        Sw = Z[:n1, :n1] - Z[:n1, n1:] @ sol
        Sall[k] = 0.5 * (Sw + Sw.T)

