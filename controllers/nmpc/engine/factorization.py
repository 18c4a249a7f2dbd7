r"""Result of the backward run (2.20)-(2.27) and the forward run (2.76)/(2.79) on it.

The backward run (:func:`~controllers.nmpc.engine.recursion.factorize`) leaves, per
stage k, the feedback :math:`\delta u(k) = K^*(k)\delta x(k) + k(k)` ((2.47), (2.76)),
the value function :math:`\tfrac12\delta x^T S(k)\delta x + T(k)^T\delta x` ((2.26),
(2.77)) and, at stages with working rows, the maps from :math:`[\delta x(k); 1]` to the
multipliers of those rows ((2.57), (2.65)).  :class:`Factorization` holds them;
:meth:`Factorization.forward` runs the recursion forwards for any
:math:`\delta x_0`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np

from .. import compiled
from .eqp import EQPData

if TYPE_CHECKING:  # the compiled backend imports this module
    from ..compiled.recursion import CompiledStages

__all__ = ["StageKind", "StageFactor", "TerminalRows", "StepSolution", "Factorization"]


class StageKind(IntEnum):
    r"""How the backward run solved a stage (the codes of the compiled kernels too).

    Attributes
    ----------
    FREE
        No working rows and none received from k+1: the unconstrained stage,
        :math:`K = -Z_{uu}^{-1} Z_{ux}` and the Schur complement (2.26).
    DETERMINED
        Exactly nu working mixed rows with a nonsingular :math:`C_u` and nothing else:
        :math:`\delta u = -C_u^{-1}(C_x\delta x + c)` whatever S(k+1) is (compiled path).
    NULL_SPACE
        Fewer working mixed rows than inputs, of full rank, nothing received: the
        null-space solution of (2.27) (compiled path).
    BACK_PROPAGATED
        The general stage of (2.21)-(2.27): SVD of the working rows, rows that
        δu(k) cannot meet sent back to k-1 (the reference routine).
    CANDIDATE
        Compiled kernels only: a stage found determined before the backward run,
        turned into DETERMINED when it is taken (never left in a result).
    """

    FREE = 0
    DETERMINED = 1
    NULL_SPACE = 2
    BACK_PROPAGATED = 3
    CANDIDATE = 5


@dataclass
class StageFactor:
    r"""Per-stage quantities of a stage with working rows ((2.21)-(2.27), (2.47), (2.65)).

    Attributes
    ----------
    K, kff
        :math:`K^*(k)` (2.47), (nu, nx), and the affine part k(k) of δu (2.76), (nu,).
    Kmu, kmu
        :math:`\tilde\mu = K_\mu \delta x + k_\mu` (2.65), (r, nx) and (r,).
    S, s
        S(k) (2.26), (nx, nx), and T(k) of (2.77), (nx,).
    Chat, chat
        :math:`\hat C_x(k)` (orthonormal rows, (q, nx)) and :math:`\hat c(k)` (q,): the
        rows δu(k) cannot meet, passed to stage k-1 (2.23).
    Ar, Bq
        Multipliers of the p working rows from :math:`\tilde\mu` (p, r) and from
        :math:`\hat\mu(k)` (p, q_k) (2.57).
    Om
        Augmented multiplier map (p, nx+1): ω = Om [δx; 1] = Ar [K_μ | k_μ] [δx; 1].
    idx_c, idx_b
        Working mixed and state constraint indices at k.
    p2
        Number of rows received from stage k+1.
    Ctil_u, Ctil_x
        :math:`\tilde C_u(k) = V_r^T` (orthonormal rows) and :math:`\tilde C_x(k)` (2.24).
    V0
        Null-space basis of :math:`\tilde C_u` (nu, nu - r).
    Zuu
        :math:`Z_{uu}(k)` (2.25) before any convexification shift.
    tau
        Convexification shift added to :math:`Z_{uu}` (0 when none).
    reduced_pd
        :math:`V_0^T Z_{uu} V_0 \succ 0` without shift (Theorem 2.1.1).
    """

    K: np.ndarray
    kff: np.ndarray
    Kmu: np.ndarray
    kmu: np.ndarray
    S: np.ndarray
    s: np.ndarray
    Chat: np.ndarray
    chat: np.ndarray
    Ar: np.ndarray
    Bq: np.ndarray
    Om: np.ndarray
    idx_c: np.ndarray
    idx_b: np.ndarray
    p2: int
    Ctil_u: np.ndarray
    Ctil_x: np.ndarray
    V0: np.ndarray
    Zuu: np.ndarray
    tau: float
    reduced_pd: bool


@dataclass(frozen=True)
class TerminalRows:
    r"""The terminal stage (2.20): value function and working state rows at N.

    Attributes
    ----------
    S, s
        S(N) and the terminal gradient h_x(N) (0 without affine terms).
    Chat, chat
        Orthonormal rows :math:`\hat C_x(N)` spanning the working state rows at N, and
        their right-hand side.
    B
        Multipliers of the raw working rows from :math:`\hat\mu(N)`.
    idx_b
        Indices of the working state rows at N.
    inconsistent
        Residual of dependent, inconsistent rows (0 when consistent).
    """

    S: np.ndarray
    s: np.ndarray
    Chat: np.ndarray
    chat: np.ndarray
    B: np.ndarray
    idx_b: np.ndarray
    inconsistent: float = 0.0


@dataclass
class StepSolution:
    """Primal and dual increments of one QP solve.

    Attributes
    ----------
    dx, du, dlam
        δx (N+1, nx), δu (N, nu), δλ (N+1, nx).
    dmu, dmub
        Multipliers of the working rows (N, nc) and (N+1, ncs), zero off the working set.
    initial_violation
        :math:`|\\hat C_x(0)\\delta x_0 + \\hat c(0)|_\\infty` (0 when Ĉ_x(0) is empty).
    """

    dx: np.ndarray
    du: np.ndarray
    dlam: np.ndarray
    dmu: np.ndarray
    dmub: np.ndarray
    initial_violation: float


@dataclass
class Factorization:
    r"""Result of the backward run; :meth:`forward` gives the step for any δx0.

    Attributes
    ----------
    K, kff
        Gains :math:`K^*(k)` (N, nu, nx) and affine parts k(k) (N, nu) ((2.47), (2.76)).
    Sa
        Augmented value functions :math:`[[S(k), T(k)], [T(k)^T, \cdot]]`, (N, nx+1,
        nx+1) ((2.26), (2.77)); the corner entry is read by nobody (0 on the NumPy path,
        the value function's constant on the compiled path).
    Zuu
        :math:`Z_{uu}(k)` (2.25), (N, nu, nu).
    tau
        Convexification shift per stage (N,).
    reduced_pd
        Reduced Hessian positive definite without shift, per stage (N,).
    kinds
        :class:`StageKind` of every stage, (N,) int8.
    solved
        :class:`StageFactor` of the stages solved by the reference stage routine
        (BACK_PROPAGATED), by stage (on the compiled path only those the kernels left to
        it; :attr:`constrained` has every stage with rows).
    terminal
        The terminal stage (2.20).
    data
        The QP that was factorised.
    inconsistent
        Largest residual of dependent, inconsistent rows (Appendix A).
    regularized
        True when some stage was convexified.
    backend
        The compiled run's buffers (None for the reference run); the forward run uses
        them when the compiled path is enabled.
    """

    K: np.ndarray
    kff: np.ndarray
    Sa: np.ndarray
    Zuu: np.ndarray
    tau: np.ndarray
    reduced_pd: np.ndarray
    kinds: np.ndarray
    solved: dict[int, StageFactor]
    terminal: TerminalRows
    data: EQPData
    inconsistent: float = 0.0
    regularized: bool = False
    backend: CompiledStages | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ views
    @property
    def N(self) -> int:
        """Horizon length."""
        return int(self.K.shape[0])

    @property
    def S_N(self) -> np.ndarray:
        """S(N)."""
        return self.terminal.S

    @property
    def s_N(self) -> np.ndarray:
        """The terminal gradient (T(N))."""
        return self.terminal.s

    @property
    def Chat_N(self) -> np.ndarray:
        r""":math:`\hat C_x(N)`."""
        return self.terminal.Chat

    @property
    def B_N(self) -> np.ndarray:
        r"""Multipliers of the working state rows at N from :math:`\hat\mu(N)`."""
        return self.terminal.B

    @property
    def idx_b_N(self) -> np.ndarray:
        """Indices of the working state rows at N."""
        return self.terminal.idx_b

    @property
    def gains(self) -> np.ndarray:
        """Feedback gains K*(k) of (2.47), shape (N, nu, nx) (a copy)."""
        return self.K.copy()

    @functools.cached_property
    def constrained(self) -> dict[int, StageFactor]:
        """StageFactor of every stage with working or received rows (O(N), built once;
        the stages the compiled run solved in its kernels are built from its buffers)."""
        if self.backend is None:
            return self.solved
        return self.backend.stage_factors(self)

    @functools.cached_property
    def stages(self) -> list[StageFactor]:
        """Every stage's :class:`StageFactor` (built on first access, O(N))."""
        N, nu, nx = self.K.shape
        out: list[StageFactor] = []
        for k in range(N):
            st = self.constrained.get(k)
            if st is None:  # a free stage: no rows, the whole input space
                st = StageFactor(
                    K=self.K[k], kff=self.kff[k], Kmu=np.zeros((0, nx)), kmu=np.zeros(0),
                    S=self.Sa[k, :nx, :nx], s=self.Sa[k, :nx, nx], Chat=np.zeros((0, nx)),
                    chat=np.zeros(0), Ar=np.zeros((0, 0)), Bq=np.zeros((0, 0)),
                    Om=np.zeros((0, nx + 1)), idx_c=np.zeros(0, np.intp),
                    idx_b=np.zeros(0, np.intp), p2=0, Ctil_u=np.zeros((0, nu)),
                    Ctil_x=np.zeros((0, nx)), V0=np.eye(nu), Zuu=self.Zuu[k],
                    tau=float(self.tau[k]), reduced_pd=bool(self.reduced_pd[k]),
                )
            out.append(st)
        return out

    @property
    def Chat0(self) -> np.ndarray:
        r""":math:`\hat C_x(0)`; empty (0 rows) when the working set is regular (Thm 2.1.1)."""
        if self.N == 0:
            return self.Chat_N
        return self._rows_at_start()[0]

    def _rows_at_start(self) -> tuple[np.ndarray, np.ndarray]:
        """(Ĉ_x(0), ĉ(0)) for N > 0 (only back-propagated stages send rows back)."""
        if self.backend is not None:
            return self.backend.rows_at_start()
        st = self.solved.get(0)
        if st is None:
            return np.zeros((0, self.K.shape[2])), np.zeros(0)
        return st.Chat, st.chat

    def closed_loop_maps(self) -> np.ndarray:
        """Closed-loop maps of the stages.

        Returns
        -------
        numpy.ndarray
            :math:`f_x(k) + f_u(k) K^*(k)`, shape (N, nx, nx); O(N n^2 m).
        """
        return self.data.fx + self.data.fu @ self.K

    # ------------------------------------------------------------------ forward run
    def forward(self, dx0: np.ndarray, affine: bool = True) -> StepSolution:
        r"""Forward run (2.76)/(2.79) from δx(0).

        Parameters
        ----------
        dx0
            Initial-state perturbation δx(0), (nx,).
        affine
            When False the affine terms are dropped (the pure NE solution (2.46)).

        Returns
        -------
        StepSolution
            δx, δu, δλ and the multipliers of the working rows.

        Notes
        -----
        Per stage: :math:`\delta u(k) = K^*(k)\delta x(k) + k(k)`,
        :math:`\delta x(k+1) = f_x\delta x + f_u\delta u + d` (2.76),
        :math:`\delta\lambda(k) = S(k)\delta x(k) + T(k) + \hat C_x(k)^T\hat\mu(k)`, and
        at the stages with working rows the multipliers
        :math:`\omega = \Omega [\delta x; 1] + B_q \hat\mu(k)` (2.57), (2.65), whose
        last rows are :math:`\hat\mu(k+1)`.  O(N (n + m)^2).  With the compiled path
        enabled and a compiled backward run, one kernel call does the stage loop.
        """
        if self.backend is not None and self.N > 0 and compiled.enabled():
            return self.backend.forward(self, dx0, affine)
        return self.reference_forward(dx0, affine)

    def reference_forward(self, dx0: np.ndarray, affine: bool = True) -> StepSolution:
        """The forward run of :meth:`forward` in plain NumPy (the reference).

        Parameters
        ----------
        dx0
            Initial-state perturbation δx(0), (nx,).
        affine
            Keep the affine terms k(k), d(k), T(k).

        Returns
        -------
        StepSolution
            As :meth:`forward`; O(N (n + m)^2).
        """
        data = self.data
        N, nu, nx = self.K.shape
        a = 1.0 if affine else 0.0
        # the state recursion on the closed loop: δx(k+1) = (f_x + f_u K*) δx(k)
        # + (f_u k + d) (2.76), one matrix-vector product per stage
        A = self.closed_loop_maps()
        b = a * (data.d + np.einsum("kij,kj->ki", data.fu, self.kff))
        dx = np.empty((N + 1, nx))
        dx[0] = dx0
        for k in range(N):
            dx[k + 1] = A[k] @ dx[k] + b[k]
        # δu(k) = K*(k) δx(k) + k(k) and δλ(k) = S(k) δx(k) + T(k) (2.26), (2.77)
        du = np.einsum("kij,kj->ki", self.K, dx[:N]) + a * self.kff
        dlam = np.empty((N + 1, nx))
        dlam[:N] = (np.einsum("kij,kj->ki", self.Sa[:, :nx, :nx], dx[:N])
                    + a * self.Sa[:, :nx, nx])
        dmu = np.zeros((N, data.Cx.shape[1]))
        dmub = np.zeros((N + 1, data.Cbx.shape[1]))
        # multipliers of the working rows, stage by stage (μ̂ flows from k to k+1)
        muhat = np.zeros(0)  # multipliers of the rows Chat(k) received by stage k-1
        prev = -2
        for k, st in sorted(self.constrained.items()):
            if prev != k - 1 or muhat.shape[0] != st.Chat.shape[0]:
                muhat = np.zeros(st.Chat.shape[0])
            om = st.Om[:, :nx] @ dx[k] + a * st.Om[:, nx]  # (2.65)
            if muhat.shape[0]:
                dlam[k] += st.Chat.T @ muhat
                om = om + st.Bq @ muhat  # (2.57)
            p1 = st.idx_c.shape[0]
            dmu[k, st.idx_c] = om[:p1]
            muhat = om[p1 : p1 + st.p2]
            dmub[k, st.idx_b] = om[p1 + st.p2 :]
            prev = k
        if prev != N - 1:
            muhat = np.zeros(0)
        term = self.terminal
        dlam[N] = term.S @ dx[N] + a * term.s
        if muhat.shape[0] and muhat.shape[0] == term.Chat.shape[0]:
            dlam[N] += term.Chat.T @ muhat
            dmub[N, term.idx_b] = term.B @ muhat
        return StepSolution(dx, du, dlam, dmu, dmub, self.initial_violation(dx0, affine))

    def initial_violation(self, dx0: np.ndarray, affine: bool = True) -> float:
        r""":math:`|\hat C_x(0)\delta x_0 + \hat c(0)|_\infty` (0 when Ĉ_x(0) is empty).

        Parameters
        ----------
        dx0
            Initial-state perturbation δx(0).
        affine
            Include :math:`\hat c(0)`.

        Returns
        -------
        float
            The violation of the rows that restrict δx(0) (Appendix A); O(q n).
        """
        if self.N == 0:
            rows, rhs = self.terminal.Chat, self.terminal.chat
        else:
            rows, rhs = self._rows_at_start()
        if rows.shape[0] == 0:
            return 0.0
        r0 = rows @ dx0 + (rhs if affine else 0.0)
        return float(np.abs(r0).max())
