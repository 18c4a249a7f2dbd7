"""The stacked per-kernel evaluations of a compiled model (a part of
:class:`~.model_backend.ModelKernels`).

Each method evaluates one generated kernel -- or, for a Runge-Kutta model, the
Runge-Kutta sweep and its derivatives -- on stacked rows ``X`` (K, nx), ``U`` (K, nu):
what ``CompiledModel.stage_values``, ``state_values``, ``stage_constraints``,
``state_full``, ``terminal_values``/``terminal_full``, ``stage_first``/``stage_full``
call on their compiled path.  The drivers of a whole trajectory (a linearisation, the
merit values, the rollout) are in :mod:`.model_backend`.  Every method's inputs are
stacked float64 arrays of the model's widths (the callers check them); outputs are
fresh, zero-filled before the loop writes the nonzero entries.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..model.derivatives import CompiledModel

__all__ = ["StackedLoops", "f64"]


_F64 = np.dtype(np.float64)  # (native byte order)


def f64(a: np.ndarray) -> np.ndarray:
    """``a`` as a writeable C-contiguous float64 array (no copy when it is one).

    Parameters
    ----------
    a
        An array.

    Returns
    -------
    numpy.ndarray
        ``a`` itself or a float64 copy, so that every kernel sees one numba signature.
    """
    if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=np.float64, order="C")


class StackedLoops:
    """The stacked per-kernel evaluations of :class:`~.model_backend.ModelKernels`.

    Attributes
    ----------
    model
        The model whose kernels are evaluated.
    """

    model: CompiledModel
    _sweep: dict[str, Any]  # the last compiled Runge-Kutta sweep (see _sweep_cached)

    def discrete(self, mod: Any, X: np.ndarray, U: np.ndarray, LAM: np.ndarray | None,
                 MU: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """Stage values, and with multipliers the derivatives, of a discrete-time model.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X, U
            Stacked states and inputs.
        LAM, MU
            Multipliers, or None for the values only.

        Returns
        -------
        tuple
            As ``CompiledModel.stage_values`` (multipliers None) or ``stage_full``.
        """
        K, nx, nu, nc = X.shape[0], self.model.nx, self.model.nu, self.model.nc
        X, U = f64(X), f64(U)
        F, Lv, Cv = np.zeros((K, nx)), np.zeros(K), np.zeros((K, nc))
        if LAM is None or MU is None:
            mod.stage_values(X, U, F, Lv, Cv)
            return F, Lv, Cv
        out = (F, Lv, Cv, np.zeros((K, nx, nx)), np.zeros((K, nx, nu)), np.zeros((K, nx)),
               np.zeros((K, nu)), np.zeros((K, nc, nx)), np.zeros((K, nc, nu)),
               np.zeros((K, nx, nx)), np.zeros((K, nx, nu)), np.zeros((K, nu, nu)))
        mod.stage_full(X, U, f64(LAM), f64(MU), *out)
        return out

    def state_values(self, mod: Any, X: np.ndarray) -> np.ndarray:
        """Compiled ``CompiledModel.state_values``.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X
            Stacked states, as :meth:`ready_rows` asks (the caller converts with
            :func:`f64` otherwise).

        Returns
        -------
        numpy.ndarray
            (K, ncs), fresh; one compiled loop call and one allocation.
        """
        out = np.zeros((X.shape[0], self.model.ncs))
        mod.state_values(X, out)
        return out

    def stage_constraints(self, mod: Any, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Compiled ``CompiledModel.stage_constraints``: C(x_k, u_k) of every row.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X, U
            Stacked states (K, nx) and inputs (K, nu), as :meth:`ready_rows` asks (the
            caller converts with :func:`f64` otherwise).

        Returns
        -------
        numpy.ndarray
            (K, nc), fresh.  One compiled loop: ``cost_values`` for a Runge-Kutta model
            (L and C share their CSE; L goes to a scratch array), ``stage_values`` for a
            discrete one (f, L and C share theirs); no integration of an ODE.
        """
        m = self.model
        K = X.shape[0]
        z = np.zeros
        Cv = z((K, m.nc))
        if m.integrator is not None:
            mod.cost_values(X, U, z(K), Cv)
        else:
            mod.stage_values(X, U, z((K, m.nx)), z(K), Cv)
        return Cv

    def state_full(self, mod: Any, X: np.ndarray, MUB: np.ndarray) -> tuple[np.ndarray, ...]:
        """Compiled ``CompiledModel.state_full``.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X
            Stacked states.
        MUB
            State-constraint multipliers.

        Returns
        -------
        tuple
            (Cbar, Cbar_x, Hessian of μ̄ᵀC̄).
        """
        K, nx, ncs = X.shape[0], self.model.nx, self.model.ncs
        out = (np.zeros((K, ncs)), np.zeros((K, ncs, nx)), np.zeros((K, nx, nx)))
        mod.state_full(f64(X), f64(MUB), *out)
        return out

    def terminal(self, mod: Any, X: np.ndarray, full: bool) -> tuple[np.ndarray, ...]:
        """Compiled terminal cost (and derivatives).

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X
            Stacked states.
        full
            Also the gradient and Hessian.

        Returns
        -------
        tuple
            (Phi,) or (Phi, Phi_x, Phi_xx).
        """
        K, nx = X.shape[0], self.model.nx
        X = f64(X)
        if not full:
            P = np.zeros(K)
            mod.terminal_values(X, P)
            return (P,)
        out = (np.zeros(K), np.zeros((K, nx)), np.zeros((K, nx, nx)))
        mod.terminal_full(X, *out)
        return out

    def _sweep_cached(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, ...] | None:
        """Stage points and x+ of the last compiled sweep when it was at (X, U).

        The point is compared by its float64 bytes (a tenth of the time of ``==``); where
        that differs from ``==`` (signed zeros, NaN) the sweep is recomputed or reused
        with the same numbers either way."""
        c = self._sweep
        key = c.get("key")
        if key is not None and key == self._key(X, U):
            return c["Y"], c["XK"]
        return None

    @staticmethod
    def _key(X: np.ndarray, U: np.ndarray) -> tuple[Any, ...]:
        return (X.shape, U.shape, np.asarray(X, dtype=np.float64).tobytes(),
                np.asarray(U, dtype=np.float64).tobytes())

    def _rk_values(self, mod: Any, X: np.ndarray, U: np.ndarray,
                   hit: tuple[np.ndarray, ...] | None) -> tuple[np.ndarray, ...]:
        K = X.shape[0]
        X, U = f64(X), f64(U)
        Lv, Cv = np.zeros(K), np.zeros((K, self.model.nc))
        if hit is None:
            Y = np.zeros((self.model.substeps * len(self.model.tableau[1]) * K, self.model.nx))
            XK = np.zeros((K, self.model.nx))
        else:
            Y, XK = hit
        mod.rk_values(X, U, Y, XK, hit is not None, Lv, Cv)
        return XK, Lv, Cv, Y

    def _rk_first(self, mod: Any, X: np.ndarray, U: np.ndarray,
                  hit: tuple[np.ndarray, ...] | None) -> tuple[Any, ...]:
        K, nx, nu, nc = X.shape[0], self.model.nx, self.model.nu, self.model.nc
        X, U = f64(X), f64(U)
        rows = self.model.substeps * len(self.model.tableau[1]) * K
        if hit is None:
            Y, XK = np.zeros((rows, nx)), np.zeros((K, nx))
        else:
            Y, XK = hit
        FX, FU = np.zeros((K, nx, nx)), np.zeros((K, nx, nu))
        DY, GX = np.zeros((rows, nx, nx + nu)), np.zeros((rows, nx, nx))
        Lv, Cv, Lx, Lu = np.zeros(K), np.zeros((K, nc)), np.zeros((K, nx)), np.zeros((K, nu))
        Cx, Cu = np.zeros((K, nc, nx)), np.zeros((K, nc, nu))
        mod.rk_first(X, U, Y, XK, hit is not None, FX, FU, DY, GX, Lv, Cv, Lx, Lu, Cx, Cu)
        return XK, Lv, Cv, FX, FU, Lx, Lu, Cx, Cu, (X, U, Y, XK, DY, GX)

    def _rk_second(self, mod: Any, X: np.ndarray, U: np.ndarray, tape: tuple[Any, ...],
                   LAM: np.ndarray, MU: np.ndarray) -> tuple[np.ndarray, ...]:
        K, nx, nu = X.shape[0], self.model.nx, self.model.nu
        Xt, Ut, Y, _, DY, GX = tape
        out = (np.zeros((K, nx, nx)), np.zeros((K, nx, nu)), np.zeros((K, nu, nu)))
        mod.rk_second(Xt, Ut, Y, DY, GX, f64(LAM), f64(MU), *out)
        return out

    def stage_values(self, mod: Any, X: np.ndarray, U: np.ndarray
                          ) -> tuple[np.ndarray, ...]:
        """Compiled ``CompiledModel.stage_values`` (the RK sweep is cached by its point).

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X, U
            Stacked states and inputs.

        Returns
        -------
        tuple
            (F, L, C).
        """
        if self.model.integrator is None:
            return self.discrete(mod, X, U, None, None)
        hit = self._sweep_cached(X, U)
        XK, Lv, Cv, Y = self._rk_values(mod, X, U, hit)
        if hit is None:
            c = self._sweep
            c["key"], c["Y"], c["XK"] = self._key(X, U), Y, XK
        return XK.copy(), Lv, Cv

    def stage_first(self, mod: Any, X: np.ndarray, U: np.ndarray, LAM: np.ndarray,
                    MU: np.ndarray) -> tuple[Any, ...]:
        """Compiled ``CompiledModel.stage_first``.

        Parameters
        ----------
        mod
            The kernel module (from :meth:`module`).
        X, U
            Stacked states and inputs.
        LAM, MU
            Multipliers.

        Returns
        -------
        tuple
            (F, L, C, fx, fu, Lx, Lu, Cx, Cu, hessians) with ``hessians()`` the compiled
            reverse sweep.
        """
        if self.model.integrator is None:
            r = self.discrete(mod, X, U, LAM, MU)
            return (*r[:9], lambda: r[9:])
        # private copies: the second-order pass may run after the caller's arrays have
        # been reused
        X, U = np.array(X, dtype=float), np.array(U, dtype=float)
        LAM, MU = np.array(LAM, dtype=float), np.array(MU, dtype=float)
        hit = self._sweep_cached(X, U)
        *first, tape = self._rk_first(mod, X, U, hit)
        if hit is None:
            c = self._sweep
            c["key"], c["Y"], c["XK"] = self._key(X, U), tape[2], tape[3]
        first[0] = first[0].copy()
        return (*first, lambda: self._rk_second(mod, X, U, tape, LAM, MU))
