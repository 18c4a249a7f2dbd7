"""The primal-dual iterate of the SQP loops and its MPC shift (2.84)-(2.86)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.derivatives import CompiledModel
from ..problem import OptimalControlProblem
from ..result import NMPCResult

__all__ = ["Iterate", "Direction", "model_step"]


@dataclass
class Iterate:
    """Primal-dual iterate with working sets.

    Attributes
    ----------
    x, u
        States (N+1, nx) and inputs (N, nu).
    lam
        Co-states λ(k), (N+1, nx).
    mu, mub
        Multipliers of the mixed constraints C (N, nc) and of the state constraints
        C̄ (N+1, ncs; row 0 unused).
    Wc, Wb
        Working sets, boolean arrays of the shapes of ``mu`` and ``mub``.
    """

    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    mub: np.ndarray
    Wc: np.ndarray
    Wb: np.ndarray

    @classmethod
    def from_result(cls, res: NMPCResult) -> Iterate:
        """The iterate of a result (arrays shared, not copied).

        Parameters
        ----------
        res
            A solver result.

        Returns
        -------
        Iterate
            Its x, u, λ, μ, μ̄ and working sets.
        """
        return cls(res.x, res.u, res.lam, res.mu, res.mubar, res.active, res.active_state)

    def copy(self) -> Iterate:
        """A deep copy (every array copied).

        Returns
        -------
        Iterate
            The copy; O(N (n + m + l)).
        """
        return Iterate(*(a.copy() for a in (self.x, self.u, self.lam, self.mu, self.mub,
                                             self.Wc, self.Wb)))

    def advanced(self, step: Direction, alpha: float) -> Iterate:
        """The iterate moved by ``alpha`` along ``step`` (working sets copied).

        Parameters
        ----------
        step
            Primal-dual direction.
        alpha
            Step length.

        Returns
        -------
        Iterate
            x + α δx, u + α δu, λ + α δλ, μ + α δμ, μ̄ + α δμ̄; O(N (n + m + l)).
        """
        return Iterate(
            x=self.x + alpha * step.dx, u=self.u + alpha * step.du,
            lam=self.lam + alpha * step.dlam, mu=self.mu + alpha * step.dmu,
            mub=self.mub + alpha * step.dmub, Wc=self.Wc.copy(), Wb=self.Wb.copy(),
        )

    def advanced_into(self, step: Direction, alpha: float, out: Iterate) -> Iterate:
        """:meth:`advanced` written into the arrays of ``out`` (a preallocated buffer).

        Parameters
        ----------
        step
            Primal-dual direction.
        alpha
            Step length.
        out
            Buffer of this iterate's shapes, sharing no array with it or ``step``.

        Returns
        -------
        Iterate
            A new Iterate over ``out``'s arrays holding x + α δx, u + α δu, λ + α δλ,
            μ + α δμ, μ̄ + α δμ̄ and copies of the working sets (bitwise the values of
            :meth:`advanced`); O(N (n + m + l)), no allocation of the seven arrays.
        """
        if alpha == 1.0:  # (the full step: 1.0 * d == d exactly, no product needed)
            np.add(self.x, step.dx, out=out.x)
            np.add(self.u, step.du, out=out.u)
            np.add(self.lam, step.dlam, out=out.lam)
            if self.mu.size:
                np.add(self.mu, step.dmu, out=out.mu)
            if self.mub.size:
                np.add(self.mub, step.dmub, out=out.mub)
        else:
            np.add(self.x, alpha * step.dx, out=out.x)
            np.add(self.u, alpha * step.du, out=out.u)
            np.add(self.lam, alpha * step.dlam, out=out.lam)
            if self.mu.size:
                np.add(self.mu, alpha * step.dmu, out=out.mu)
            if self.mub.size:
                np.add(self.mub, alpha * step.dmub, out=out.mub)
        if self.Wc.size:
            np.copyto(out.Wc, self.Wc)
        if self.Wb.size:
            np.copyto(out.Wb, self.Wb)
        return Iterate(out.x, out.u, out.lam, out.mu, out.mub, out.Wc, out.Wb)

    def shifted(self, ocp: OptimalControlProblem, gain: np.ndarray | None = None,
                tail: bool = True) -> Iterate:
        """Shift by one stage for the next MPC problem (2.84)-(2.86).

        Parameters
        ----------
        ocp
            The problem (its model gives the new last state and terminal co-state).
        gain
            K*(N-1) of (2.47), the feedback gain of the last stage, or None.
        tail
            Recompute the terminal co-state at the new end point.

        Returns
        -------
        Iterate
            The shifted iterate (new arrays; :meth:`shifted_into` writes a buffer).

        Notes
        -----
        Stages 1..N become 0..N-1.  The appended stage N-1 starts at the old x(N) with
        the input u(N-1) + K (x(N) - x(N-1)) when ``gain`` is given (the first-order
        optimal input there if the last stage's policy were stationary; along an input
        bound in the working set the gain is zero), else u(N-1) repeated; the new x(N)
        is the model's step from it.  Working sets and multipliers of the last stage
        are repeated.  With ``tail`` the terminal co-state is the one of (2.8) at the
        new end point, λ(N) = Φ_x(x(N)) + C̄_x(N)^T μ̄(N); λ(N-1) keeps the old
        terminal co-state, which is exact when Φ is the cost-to-go (e.g. a Riccati
        terminal weight of a linear-quadratic problem: the shifted solution is then
        optimal).  Cost O(N n) plus one step of the model and one terminal evaluation.
        """
        out = Iterate(*(np.empty_like(a) for a in (self.x, self.u, self.lam, self.mu,
                                                    self.mub, self.Wc, self.Wb)))
        return self.shifted_into(ocp, gain, tail, out)

    def shifted_into(self, ocp: OptimalControlProblem, gain: np.ndarray | None, tail: bool,
                     out: Iterate) -> Iterate:
        """:meth:`shifted` written into the arrays of ``out`` (a preallocated buffer).

        Parameters
        ----------
        ocp
            The problem.
        gain
            K*(N-1) or None (see :meth:`shifted`).
        tail
            Recompute the terminal co-state.
        out
            Buffer of this iterate's shapes sharing no array with it.

        Returns
        -------
        Iterate
            A new Iterate over ``out``'s arrays: o(k) = a(k+1), the last row repeated,
            then the new last input, state and (with ``tail``) λ(N) as in
            :meth:`shifted` (:meth:`shift_tail`).  O(N n) plus the model evaluations
            (eleven slice copies and the three rows of the new stage; no allocation of
            the seven arrays).
        """
        x, u, lam, mub = out.x, out.u, out.lam, out.mub
        # stages 1..N become 0..N-1, the last one repeated; the last rows of x, u and λ
        # are the new stage's (:meth:`shift_tail`), written below, so not copied here
        x[:-1] = self.x[1:]
        u[:-1] = self.u[1:]
        lam[:-1] = self.lam[1:]
        for a, o in ((self.mu, out.mu), (self.mub, mub), (self.Wc, out.Wc), (self.Wb, out.Wb)):
            if a.size:  # (a problem without C or C̄ has empty multipliers)
                o[:-1] = a[1:]
                o[-1] = a[-1]
        u[-1], x[-1], lam[-1] = self.shift_tail(ocp, gain, tail)
        return Iterate(x, u, lam, out.mu, mub, out.Wc, out.Wb)

    def shift_tail(self, ocp: OptimalControlProblem, gain: np.ndarray | None, tail: bool
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The last input, state and co-state of the shifted iterate (see :meth:`shifted`).

        Parameters
        ----------
        ocp
            The problem (its model's step and terminal derivatives).
        gain
            K*(N-1) or None.
        tail
            Recompute the terminal co-state.

        Returns
        -------
        tuple
            (u(N-1), x(N), λ(N)) of the shifted iterate:
            :math:`u(N-1) = u(N-1) + K (x(N) - x(N-1))` (u(N-1) itself without ``gain``),
            :math:`x(N) = f(x(N), u(N-1))` from the old x(N), and with ``tail``
            :math:`\lambda(N) = \Phi_x(x(N)) + \bar C_x(N)^T \bar\mu(N)` at the new
            x(N) (the old λ(N) without; the C̄ term only when μ̄(N) has a non-zero entry:
            for μ̄(N) = 0 it adds exact zeros, so λ(N) is the same number -- up to the
            sign of an exact zero -- for a finite C̄_x).  Arrays that may be views of
            this iterate's.  O(n m) plus one model step (:func:`model_step`), one
            terminal and (with μ̄(N) ≠ 0) one state-constraint evaluation.
        """
        u_last = self.shifted_input(gain)
        X = model_step(ocp, self.x[-1], u_last)  # (1, nx): the new x(N)
        if not tail:
            return u_last, X[0], self.lam[-1]
        return u_last, X[0], self.terminal_costate(ocp, X, ocp.model.terminal_full(X)[1][0])

    def shifted_input(self, gain: np.ndarray | None) -> np.ndarray:
        r"""The last input of the shifted iterate (see :meth:`shift_tail`).

        Parameters
        ----------
        gain
            K*(N-1) or None.

        Returns
        -------
        numpy.ndarray
            :math:`u(N-1) + K (x(N) - x(N-1))`, or u(N-1) itself (a view) without
            ``gain``; (nu,).  O(n m).
        """
        if gain is None:
            return self.u[-1]
        prev = self.x[-2] if self.x.shape[0] > 1 else self.x[-1]
        return self.u[-1] + gain @ (self.x[-1] - prev)

    def terminal_costate(self, ocp: OptimalControlProblem, X: np.ndarray,
                         phix: np.ndarray) -> np.ndarray:
        r"""λ(N) of the shifted iterate at its new last state (see :meth:`shift_tail`).

        Parameters
        ----------
        ocp
            The problem (its state constraints).
        X
            The new x(N) as a (1, nx) array.
        phix
            :math:`\Phi_x` there, (nx,).

        Returns
        -------
        numpy.ndarray
            :math:`\Phi_x + \bar C_x(N)^T \bar\mu(N)` with this iterate's μ̄(N); ``phix``
            itself when μ̄(N) = 0 (the term is not evaluated).  O(n l), plus one
            state-constraint evaluation when μ̄(N) ≠ 0.
        """
        mubN = self.mub[-1]
        if ocp.ncs and np.count_nonzero(mubN):  # (μ̄(N) = 0: a zero term, not evaluated)
            return phix + ocp.model.state_full(X, self.mub[-1:])[1][0].T @ mubN
        return phix


@dataclass
class Direction:
    """Primal-dual direction of a line search (increments of an :class:`Iterate`).

    Attributes
    ----------
    dx, du, dlam, dmu, dmub
        Increments of x, u, λ, μ and μ̄ (shapes as in :class:`Iterate`).
    """

    dx: np.ndarray
    du: np.ndarray
    dlam: np.ndarray
    dmu: np.ndarray
    dmub: np.ndarray


def model_step(ocp: OptimalControlProblem, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One step of the model, :math:`f(x, u)`, as a (1, nx) array.

    Parameters
    ----------
    ocp
        The problem.
    x, u
        State (nx,) and input (nu,), float64.

    Returns
    -------
    numpy.ndarray
        f(x, u), shape (1, nx).  A generated model takes its one-stage rollout
        (:meth:`~controllers.nmpc.model.derivatives.CompiledModel.rollout`: one compiled
        call with the compiled path on, the same operations as ``dynamics_point``, which
        it runs with the compiled path off); any other model its ``dynamics_point``.
        O(1) model evaluations.
    """
    model = ocp.model
    if isinstance(model, CompiledModel):
        return model.rollout(x, u.reshape(1, -1))[1:]
    return model.dynamics_point(x, u).reshape(1, -1)
