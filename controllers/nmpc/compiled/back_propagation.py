r"""The BACK_PROPAGATED stages and terminal rows of a compiled run: buffers and warm-up.

:class:`BackPropagation` holds the arrays that
:mod:`.back_propagation_kernels` (the SVD stages of (2.21)-(2.27) and the terminal rows
(2.20)) and their multiplier kernel share, and turns them back into the reference's
:class:`~controllers.nmpc.engine.factorization.StageFactor` and
:class:`~controllers.nmpc.engine.factorization.TerminalRows` when a caller asks;
:func:`warm_back_propagation` compiles (or loads) those kernels before a timed loop.

Costs: O(N pmax (n + m)) memory with ``pmax = nc + nx + ncs`` working rows per stage;
O((n + m + p)^2) per StageFactor built.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..engine.factorization import StageFactor, TerminalRows

if TYPE_CHECKING:
    from ..engine.factorization import Factorization

__all__ = ["BackPropagation", "warm_back_propagation"]


@dataclass
class BackPropagation:
    r"""Buffers of the back-propagated stages and the terminal rows of one compiled run.

    Attributes
    ----------
    BPF, BPG, CH, BPI
        Layouts in :mod:`.back_propagation_kernels`: per stage [Om | B_q | A_r] (row N:
        the terminal B), [V^T | M_a | C~_a], :math:`[\hat C_x | \hat c]` of the rows sent
        to k-1, and [p1, p2, pb, q, r, idx_c, idx_b].
    status
        int64 (2,): the chain kernel's [code, stage].
    worst
        float64 (1,): the largest residual of dependent inconsistent rows.
    """

    BPF: np.ndarray
    BPG: np.ndarray
    CH: np.ndarray
    BPI: np.ndarray
    status: np.ndarray
    worst: np.ndarray

    @classmethod
    def allocate(cls, N: int, nx: int, nu: int, nc: int, ncs: int) -> BackPropagation:
        """Buffers for horizon N (no terminal rows, no back-propagated stage yet).

        Parameters
        ----------
        N : int
            Horizon.
        nx, nu, nc, ncs : int
            State, input, mixed-row and state-row dimensions.

        Returns
        -------
        BackPropagation
            With ``pmax = nc + nx + ncs`` rows per stage; O(N pmax (n + m)).
        """
        (bpf, bpg, ch, worst), (bpi, status) = cls.shapes(N, nx, nu, nc, ncs)
        return cls(np.zeros(bpf), np.zeros(bpg), np.zeros(ch), np.zeros(bpi, np.int64),
                   np.zeros(status, np.int64), np.zeros(worst))

    @staticmethod
    def shapes(N: int, nx: int, nu: int, nc: int, ncs: int
               ) -> tuple[tuple[tuple[int, ...], ...], tuple[tuple[int, ...], ...]]:
        """The buffers' shapes: the one statement of their layout.

        Parameters
        ----------
        N : int
            Horizon.
        nx, nu, nc, ncs : int
            State, input, mixed-row and state-row dimensions.

        Returns
        -------
        tuple
            ``((BPF, BPG, CH, worst), (BPI, status))``: the shapes of the float64 and of
            the int64 buffers, with ``pmax = nc + nx + ncs`` rows per stage; O(1).
        """
        n1 = nx + 1
        pmax = nc + nx + ncs
        return (((N + 1, pmax, n1 + nx + nu), (N, nu, nu + 2 * n1), (N + 1, nx, n1), (1,)),
                ((N + 1, 5 + pmax), (2,)))

    def sent_rows(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        r""":math:`(\hat C_x(k), \hat c(k))`: the rows stage k sends to k-1 (k = N: the
        terminal rows); only meaningful at BACK_PROPAGATED stages and N.

        Parameters
        ----------
        k : int
            The stage.

        Returns
        -------
        tuple of ndarray
            (q, nx) and (q,) copies; O(q n).
        """
        q = int(self.BPI[k, 3])
        nx = self.CH.shape[1]
        return self.CH[k, :q, :nx].copy(), self.CH[k, :q, nx].copy()

    def terminal(self, S_N: np.ndarray, s_N: np.ndarray) -> TerminalRows:
        """The terminal stage from row N of the buffers (after the terminal kernel).

        Parameters
        ----------
        S_N, s_N
            S(N) and the terminal gradient.

        Returns
        -------
        TerminalRows
            O(ncs n).
        """
        N = self.CH.shape[0] - 1
        pb, q = int(self.BPI[N, 2]), int(self.BPI[N, 3])
        nx = self.CH.shape[1]
        Chat, chat = self.sent_rows(N)
        B = self.BPF[N, :pb, nx + 1 : nx + 1 + q].copy()
        idx = np.array(self.BPI[N, 5 : 5 + pb], dtype=np.intp)
        return TerminalRows(S_N, s_N, Chat, chat, B, idx, float(self.worst[0]))

    def record_terminal(self, term: TerminalRows) -> None:
        """Row N of the buffers from the reference's terminal rows.

        Parameters
        ----------
        term
            The reference :func:`~controllers.nmpc.engine.recursion.terminal_rows`.
        """
        N = self.CH.shape[0] - 1
        nx = self.CH.shape[1]
        pb, q = term.idx_b.shape[0], term.Chat.shape[0]
        self.BPI[N, :5] = (0, 0, pb, q, 0)
        self.BPI[N, 5 : 5 + pb] = term.idx_b
        self.CH[N, :q, :nx] = term.Chat
        self.CH[N, :q, nx] = term.chat
        self.BPF[N, :pb, nx + 1 : nx + 1 + q] = term.B
        self.worst[0] = term.inconsistent

    def record(self, k: int, st: StageFactor) -> None:
        """A stage the reference routine solved, into the buffers the multiplier kernel reads.

        Parameters
        ----------
        k : int
            The stage.
        st
            Its :class:`StageFactor`.
        """
        nx = st.K.shape[1]
        n1 = nx + 1
        p1, pb, p2 = st.idx_c.shape[0], st.idx_b.shape[0], st.p2
        p, q = p1 + p2 + pb, st.Chat.shape[0]
        self.BPI[k, :5] = (p1, p2, pb, q, st.Ar.shape[1])
        self.BPI[k, 5 : 5 + p1] = st.idx_c
        self.BPI[k, 5 + p1 : 5 + p1 + pb] = st.idx_b
        self.CH[k, :q, :nx] = st.Chat
        self.CH[k, :q, nx] = st.chat
        self.BPF[k, :p, :n1] = st.Om
        self.BPF[k, :p, n1 : n1 + q] = st.Bq

    def stage_factor(self, fac: Factorization, k: int) -> StageFactor:
        """The :class:`StageFactor` of a BACK_PROPAGATED stage the kernel solved.

        Parameters
        ----------
        fac
            The factorisation these buffers belong to.
        k : int
            The stage.

        Returns
        -------
        StageFactor
            Built from the buffers (copies); O((n + m + p)^2).
        """
        N, nu, nx = fac.K.shape
        n1 = nx + 1
        p1, p2, pb, q, r = (int(v) for v in self.BPI[k, :5])
        p = p1 + p2 + pb
        Vt = self.BPG[k, :, :nu]
        Ma = self.BPG[k, :r, nu : nu + n1]
        Chat, chat = self.sent_rows(k)
        return StageFactor(
            K=fac.K[k], kff=fac.kff[k], Kmu=Ma[:, :nx].copy(), kmu=Ma[:, nx].copy(),
            S=fac.Sa[k, :nx, :nx], s=fac.Sa[k, :nx, nx], Chat=Chat, chat=chat,
            Ar=self.BPF[k, :p, n1 + nx : n1 + nx + r].copy(),
            Bq=self.BPF[k, :p, n1 : n1 + q].copy(), Om=self.BPF[k, :p, :n1].copy(),
            idx_c=np.array(self.BPI[k, 5 : 5 + p1], dtype=np.intp),
            idx_b=np.array(self.BPI[k, 5 + p1 : 5 + p1 + pb], dtype=np.intp), p2=p2,
            Ctil_u=Vt[:r].copy(), Ctil_x=self.BPG[k, :r, nu + n1 : nu + n1 + nx].copy(),
            V0=Vt[r:].T.copy(), Zuu=fac.Zuu[k], tau=float(fac.tau[k]),
            reduced_pd=bool(fac.reduced_pd[k]),
        )


def warm_back_propagation() -> None:
    """Compile (or load from the disk cache) the back-propagated stage kernels now.

    :mod:`.back_propagation_kernels` is compiled at the first back-propagated stage or
    working terminal row of a process, which can fall inside a timed MPC step; a warm-up
    calls this first.  It factorises and solves a two-stage QP whose stage 1 holds two
    rows on one input and whose terminal state row works (one signature of ``chain``,
    ``terminal`` and ``multipliers``; the kernels take float64/bool/int64 arrays only).

    Returns
    -------
    None
        Seconds when compiled, about a millisecond when loaded; O(1) after the first call.
    """
    from robustsets.tolerance import DEFAULT

    from ..engine.eqp import EQPData
    from .recursion import factorize_compiled

    N, nx, nu, nc, ncs = 2, 2, 1, 2, 1
    eye = np.broadcast_to(np.eye(nx), (N, nx, nx)).copy()
    data = EQPData(
        fx=eye, fu=np.ones((N, nx, nu)), Hxx=eye.copy(), Hxu=np.zeros((N, nx, nu)),
        Huu=np.ones((N, nu, nu)), S_N=np.eye(nx), hx=np.zeros((N + 1, nx)),
        hu=np.zeros((N, nu)), d=np.zeros((N, nx)), Cx=np.ones((N, nc, nx)),
        Cu=np.ones((N, nc, nu)), c=np.zeros((N, nc)), Cbx=np.ones((N + 1, ncs, nx)),
        cb=np.zeros((N + 1, ncs)), Wc=np.array([[False, False], [True, True]]),
        Wb=np.array([[False], [False], [True]]),
    )
    data.Cx[1, 1, 0] = -1.0
    fac = factorize_compiled(data, DEFAULT, False, 1e-8, True, False)
    fac.forward(np.zeros(nx))  # (the multiplier kernel)
