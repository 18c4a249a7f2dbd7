"""Exact derivatives of an optimal control model, generated once at construction.

The user's functions ``f(x, u)``, ``L(x, u)``, ``Phi(x)``, ``C(x, u)`` and
``Cbar(x)`` are traced with sympy symbols (:func:`trace_model`); sympy then gives the
Jacobians and the Hessians of the stage Hamiltonian (2.7)

.. math:: H = L + \\lambda^T f + \\mu^T C

and of the state-constraint term :math:`\\bar\\mu^T \\bar C`.  After common
subexpression elimination the expressions are printed as NumPy code that evaluates all
``K`` stages of a horizon at once (inputs are stacked ``(K, n)`` arrays, outputs
``(K, ...)`` arrays), plus a scalar ``math`` version of the dynamics for sequential
simulation.  Nothing symbolic happens after construction.

When numba is available (see :mod:`controllers.nmpc.compiled`), a model that is
evaluated often (more than ``jit_after`` times, see :class:`CompiledModel`) switches to
the same expressions compiled as loops over the stages, with the Runge-Kutta chain of a
continuous model in compiled code as well
(:mod:`controllers.nmpc.compiled.model_backend`); the NumPy code stays the reference.
The NumPy Runge-Kutta chain of a continuous model (the discrete dynamics and its exact
derivatives by the chain rule) is :mod:`.runge_kutta`, a mixin of :class:`CompiledModel`.

:class:`CallableModel` is the alternative for user-supplied derivative callables; it has
the same interface but loops over stages.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy as sp

from robustsets.errors import InvalidInputError

from ..compiled.model_backend import ModelKernels, f64
from .codegen import TABLEAUS, generate, generate_point, jac
from .runge_kutta import RungeKuttaChain
from .tracing import TracedModel

__all__ = ["CompiledModel", "compile_model", "JIT_AFTER"]


JIT_AFTER = 500
"""Number of evaluations of a :class:`CompiledModel` that use the NumPy kernels before its
compiled (numba) kernels are built, when they were never built on this machine (no
disk cache); with a disk cache they are loaded at the first evaluation."""


class CompiledModel(RungeKuttaChain):
    """Vectorised evaluation of a traced model and its exact derivatives.

    All evaluation methods take stacked inputs: ``X`` of shape ``(K, nx)``, ``U`` of
    shape ``(K, nu)``, multipliers ``LAM`` ``(K, nx)``, ``MU`` ``(K, nc)``, ``MUB``
    ``(K, ncs)``, and return arrays with leading dimension ``K``.

    Two implementations compute the same numbers (to rounding, ~1e-16 relative): the
    generated NumPy code (the reference and fallback; O(K) work in one NumPy operation
    per nonzero derivative entry after CSE, so ~1 us of call overhead per entry), and,
    when numba is installed and :func:`controllers.nmpc.compiled.enabled` says so, the same
    expressions as
    compiled loops over the K stages, with the Runge-Kutta chain of a continuous model
    over the whole horizon in compiled code (a few us per call at N = 20).

    When the compiled kernels are built: ``jit_after`` (an attribute, may be changed
    later) is the number of evaluations that use the NumPy kernels first; 0 compiles on
    the first evaluation.  The default ``None`` means: at the first evaluation when this
    model's kernels were compiled on this machine before (numba's disk cache is there:
    loading costs 0.03-0.1 s per model, plus 0.3-0.5 s once per process for importing
    and setting up numba), else after :data:`JIT_AFTER` evaluations (compiling costs
    4-5 s, which a model evaluated only a few times should not pay).

    Parameters
    ----------
    traced
        The traced model.
    integrator
        ``(method, dt, substeps)`` when the traced f is an ODE right-hand side
        (``"euler"`` or ``"rk4"``), else None (f is the discrete dynamics).
    jit_after
        When the compiled kernels are built (see above).

    Raises
    ------
    InvalidInputError
        On an unknown integrator method.
    """

    def __init__(
        self, traced: TracedModel, integrator: tuple[str, float, int] | None = None, *,
        jit_after: int | None = None,
    ):
        t = traced
        self.traced = t
        self.nx, self.nu = len(t.xs), len(t.us)
        self.nc, self.ncs = len(t.C), len(t.Cbar)
        nx, nu, nc, ncs = self.nx, self.nu, self.nc, self.ncs
        xs, us = list(t.xs), list(t.us)
        lam = [sp.Symbol(f"_l{i}", real=True) for i in range(nx)]
        mu = [sp.Symbol(f"_m{i}", real=True) for i in range(nc)]
        mub = [sp.Symbol(f"_b{i}", real=True) for i in range(ncs)]
        stage_args = [("X", xs), ("U", us)]
        self.integrator = integrator
        self.jit_after: int | None = None if jit_after is None else int(jit_after)
        #: the compiled kernels (numba), built on first use
        self.kernels = ModelKernels(self, JIT_AFTER)
        if integrator is None:
            H = t.L + sum((li * fi for li, fi in zip(lam, t.f, strict=True)), sp.Integer(0))
            H = H + sum((mi * ci for mi, ci in zip(mu, t.C, strict=True)), sp.Integer(0))
            Hx = [sp.diff(H, s) for s in xs]
            Hu = [sp.diff(H, s) for s in us]
            self._stage_values = generate(
                "stage_values",
                stage_args,
                [((nx,), t.f, False), ((), [t.L], False), ((nc,), t.C, False)],
            )
            self._stage_full = generate(
                "stage_full",
                stage_args + [("LAM", lam), ("MU", mu)],
                [
                    ((nx,), t.f, False),
                    ((), [t.L], False),
                    ((nc,), t.C, False),
                    ((nx, nx), jac(t.f, xs), False),
                    ((nx, nu), jac(t.f, us), False),
                    ((nx,), [sp.diff(t.L, s) for s in xs], False),
                    ((nu,), [sp.diff(t.L, s) for s in us], False),
                    ((nc, nx), jac(t.C, xs), False),
                    ((nc, nu), jac(t.C, us), False),
                    ((nx, nx), [sp.diff(h, s) for h in Hx for s in xs], True),
                    ((nx, nu), [sp.diff(h, s) for h in Hx for s in us], False),
                    ((nu, nu), [sp.diff(h, s) for h in Hu for s in us], True),
                ],
            )
            self._dyn_point = generate_point("dyn_point", [("x", xs), ("u", us)], t.f)
            # f alone, for the compiled rollout (its point kernel; the CSE of f alone, as
            # dyn_point's, not the one shared with L and C of stage_values)
            self._dyn_values = generate("dyn_values", stage_args, [((nx,), t.f, False)])
        else:
            method, dt, substeps = integrator
            if method not in TABLEAUS:
                raise InvalidInputError(f"integrator method must be one of {sorted(TABLEAUS)}")
            self.tableau = TABLEAUS[method]
            self.h = float(dt) / int(substeps)
            self._hb = np.array(self.tableau[1]) * self.h  # h b_i of the RK step
            self.substeps = int(substeps)
            # t.f holds the ODE right-hand side g(x, u)
            W = lam
            G = sum((wi * gi for wi, gi in zip(W, t.f, strict=True)), sp.Integer(0))
            self._ode_values = generate("ode_values", stage_args, [((nx,), t.f, False)])
            zs = xs + us
            Gz = [sp.diff(G, s) for s in zs]
            self._ode_jac = generate(
                "ode_jac", stage_args,
                [((nx, nx), jac(t.f, xs), False), ((nx, nu), jac(t.f, us), False)],
            )
            # Hessian of ω^T g in z = (x, u), one symmetric (nx+nu)^2 output
            self._ode_hess_z = generate(
                "ode_hess_z", stage_args + [("LAM", W)],
                [((nx + nu, nx + nu), [sp.diff(g, s) for g in Gz for s in zs], True)],
            )
            Hc = t.L + sum((mi * ci for mi, ci in zip(mu, t.C, strict=True)), sp.Integer(0))
            Hcz = [sp.diff(Hc, s) for s in zs]
            self._cost_values = generate(
                "cost_values", stage_args, [((), [t.L], False), ((nc,), t.C, False)]
            )
            self._cost_first = generate(
                "cost_first",
                stage_args,
                [
                    ((), [t.L], False),
                    ((nc,), t.C, False),
                    ((nx,), [sp.diff(t.L, s) for s in xs], False),
                    ((nu,), [sp.diff(t.L, s) for s in us], False),
                    ((nc, nx), jac(t.C, xs), False),
                    ((nc, nu), jac(t.C, us), False),
                ],
            )
            self._cost_hess_z = generate(
                "cost_hess_z", stage_args + [("MU", mu)],
                [((nx + nu, nx + nu), [sp.diff(h, s) for h in Hcz for s in zs], True)],
            )
            self._rk_cache: dict[Any, Any] = {}
            self._ode_point = generate_point("ode_point", [("x", xs), ("u", us)], t.f)
            self._stage_values = self._rk_stage_values
            self._stage_full = self._rk_stage_full
            self._dyn_point = self._rk_point
        G = sum((bi * ci for bi, ci in zip(mub, t.Cbar, strict=True)), sp.Integer(0))
        Gx = [sp.diff(G, s) for s in xs]
        self._state_values = generate("state_values", [("X", xs)], [((ncs,), t.Cbar, False)])
        self._state_full = generate(
            "state_full",
            [("X", xs), ("MUB", mub)],
            [
                ((ncs,), t.Cbar, False),
                ((ncs, nx), jac(t.Cbar, xs), False),
                ((nx, nx), [sp.diff(g, s) for g in Gx for s in xs], True),
            ],
        )
        Px = [sp.diff(t.Phi, s) for s in xs]
        self._terminal_full = generate(
            "terminal_full",
            [("X", xs)],
            [((), [t.Phi], False), ((nx,), Px, False), ((nx, nx), jac(Px, xs), True)],
        )
        self._terminal_values = generate("terminal_values", [("X", xs)], [((), [t.Phi], False)])

    @property
    def generated(self) -> dict[str, Any]:
        """The generated NumPy kernels by name (each with its ``source`` and ``plan``)."""
        names = ["state_values", "state_full", "terminal_values", "terminal_full"]
        if self.integrator is None:
            names += ["stage_values", "stage_full", "dyn_values"]
        else:
            names += ["ode_values", "ode_jac", "ode_hess_z", "cost_values", "cost_first",
                      "cost_hess_z"]
        return {name: getattr(self, "_" + name) for name in names}

    # -- public evaluation API (same for CallableModel) --------------------------------
    # Each method takes the compiled kernels when :func:`..compiled.enabled` (the same values
    # to rounding) and the inputs are stacked real arrays of the model's widths, else the
    # vectorised NumPy kernels (which then broadcast or raise as they always did).
    def stage_values(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, ...]:
        """Stage values ``(F, L, C)``: f(x_k, u_k) (K, nx), L (K,), C (K, nc).

        Parameters
        ----------
        X, U
            Stacked states (K, nx) and inputs (K, nu).

        Returns
        -------
        tuple
            (F, L, C).
        """
        mod = self.kernels.module()
        if mod is not None and self.kernels.stacked((X, self.nx), (U, self.nu)):
            return self.kernels.stage_values(mod, X, U)
        return self._stage_values(X, U)

    def stage_full(
        self, X: np.ndarray, U: np.ndarray, LAM: np.ndarray, MU: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """Values and derivatives of the stage Hamiltonian H = L + λᵀf + μᵀC (2.7).

        Parameters
        ----------
        X, U
            Stacked states (K, nx) and inputs (K, nu).
        LAM, MU
            Co-states λ(k+1) (K, nx) and mixed-constraint multipliers (K, nc).

        Returns
        -------
        tuple
            (F, L, C, fx, fu, Lx, Lu, Cx, Cu, Hxx, Hxu, Huu) with leading dimension K.
        """
        mod = self.kernels.module()
        if mod is not None and self.kernels.stacked((X, self.nx), (U, self.nu), (LAM, self.nx),
                                             (MU, self.nc)):
            *first, hess = self.kernels.stage_first(mod, X, U, LAM, MU)
            return (*first, *hess())
        return self._stage_full(X, U, LAM, MU)

    def stage_first(
        self, X: np.ndarray, U: np.ndarray, LAM: np.ndarray, MU: np.ndarray
    ) -> tuple[Any, ...]:
        """The first-order part of :meth:`stage_full`, with the Hessians on demand.

        Parameters
        ----------
        X, U
            Stacked states (K, nx) and inputs (K, nu).
        LAM, MU
            Co-states λ(k+1) (K, nx) and mixed-constraint multipliers (K, nc).

        Returns
        -------
        tuple
            (F, L, C, fx, fu, Lx, Lu, Cx, Cu, hessians): ``hessians()`` returns
            (Hxx, Hxu, Huu) when called (for an RK discretisation the reverse sweep runs only
            then).
        """
        mod = self.kernels.module()
        if mod is not None and self.kernels.stacked((X, self.nx), (U, self.nu), (LAM, self.nx),
                                             (MU, self.nc)):
            return self.kernels.stage_first(mod, X, U, LAM, MU)
        if self.integrator is not None:
            # private copies: the second-order pass may run after the caller's arrays
            # have been reused
            X, U, LAM, MU = X.copy(), U.copy(), LAM.copy(), MU.copy()
            *first, tape = self._rk_stage_first(X, U)
            return (*first, lambda: self._rk_stage_second(tape, LAM, MU))
        r = self._stage_full(X, U, LAM, MU)
        return (*r[:9], lambda: r[9:])

    def stage_constraints(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """C(x_k, u_k) only (no integration of the dynamics).

        Parameters
        ----------
        X, U
            Stacked states (K, nx) and inputs (K, nu).

        Returns
        -------
        numpy.ndarray
            (K, nc).
        """
        kernels = self.kernels
        mod = kernels.module()
        if mod is not None:
            if kernels.ready_rows(X, self.nx, U, self.nu):  # (the usual case: no copies)
                return kernels.stage_constraints(mod, X, U)
            if kernels.stacked((X, self.nx), (U, self.nu)):
                return kernels.stage_constraints(mod, f64(X), f64(U))
        if self.integrator is not None:
            return self._cost_values(X, U)[1]
        return self._stage_values(X, U)[2]

    def state_values(self, X: np.ndarray) -> np.ndarray:
        """C̄(x_k) of every row.

        Parameters
        ----------
        X
            Stacked states (K, nx).

        Returns
        -------
        numpy.ndarray
            (K, ncs).
        """
        kernels = self.kernels
        mod = kernels.module() if self.ncs else None  # ncs = 0: NumPy's zeros are faster
        if mod is not None:
            if kernels.ready_rows(X, self.nx):  # (the usual case: no copy)
                return kernels.state_values(mod, X)
            if kernels.stacked((X, self.nx)):
                return kernels.state_values(mod, f64(X))
        return self._state_values(X)[0]

    def state_full(self, X: np.ndarray, MUB: np.ndarray) -> tuple[np.ndarray, ...]:
        """Values, Jacobians and the Hessian of μ̄ᵀC̄ of the state constraints.

        Parameters
        ----------
        X
            Stacked states (K, nx).
        MUB
            Multipliers (K, ncs).

        Returns
        -------
        tuple
            (Cbar (K, ncs), Cbar_x (K, ncs, nx), d²(μ̄ᵀC̄)/dx² (K, nx, nx)).
        """
        mod = self.kernels.module() if self.ncs else None
        if mod is not None and self.kernels.stacked((X, self.nx), (MUB, self.ncs)):
            return self.kernels.state_full(mod, X, MUB)
        return self._state_full(X, MUB)

    def terminal_values(self, X: np.ndarray) -> np.ndarray:
        """Φ(x) of every row.

        Parameters
        ----------
        X
            Stacked states (K, nx).

        Returns
        -------
        numpy.ndarray
            (K,).
        """
        mod = self.kernels.module()
        if mod is not None and self.kernels.stacked((X, self.nx)):
            return self.kernels.terminal(mod, X, False)[0]
        return self._terminal_values(X)[0]

    def terminal_full(self, X: np.ndarray) -> tuple[np.ndarray, ...]:
        """Φ and its first and second derivatives.

        Parameters
        ----------
        X
            Stacked states (K, nx).

        Returns
        -------
        tuple
            (Phi (K,), Phi_x (K, nx), Phi_xx (K, nx, nx)).
        """
        mod = self.kernels.module()
        if mod is not None and self.kernels.stacked((X, self.nx)):
            return self.kernels.terminal(mod, X, True)
        return self._terminal_full(X)

    def shift_values(self, X: np.ndarray, U: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The model evaluations of a shifted start: its new last state and the values
        along it.

        Parameters
        ----------
        X
            States (N+1, nx) of the shifted trajectory: rows 0..N-1 written by the caller
            (x(1..N) of the previous solution); row N is overwritten with
            :math:`x(N) = f(x(N-1), u(N-1))`.
        U
            Inputs (N, nu), the last one the new u(N-1).

        Returns
        -------
        tuple
            :math:`(\Phi_x(x(N))` (nx,), :math:`C(x_k, u_k)` (N, nc),
            :math:`\bar C(x_k)` (N+1, ncs)), fresh arrays: the numbers of
            :meth:`rollout` from x(N-1) over one stage, :meth:`terminal_full`,
            :meth:`stage_constraints` and :meth:`state_values`, which compute them on
            the NumPy path (the reference).  Cost O(N): with the compiled kernels on
            and float64 C-contiguous arrays of the horizon's shapes, one driver call
            (``shift_tail`` of :mod:`controllers.nmpc.compiled.driver_source`) instead
            of those four evaluations.
        """
        kernels = self.kernels
        mod = kernels.module()
        if mod is not None and kernels.ready_pair(U.shape[0], X, U):
            return kernels.shift_values(mod, X, U)
        X[-1] = self.rollout(X[-2], U[-1:])[1]
        return (self.terminal_full(X[-1:])[1][0], self.stage_constraints(X[:-1], U),
                self.state_values(X))

    def dynamics_point(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """f(x, u) for one point (scalar code, for sequential simulation).

        Parameters
        ----------
        x, u
            State (nx,) and input (nu,).

        Returns
        -------
        numpy.ndarray
            The next state (nx,).
        """
        return np.asarray(self._dyn_point(x, u), dtype=float)

    def rollout(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        r"""The states of :math:`x(0) = x_0,\ x(k+1) = f(x(k), u(k))`, k < K.

        Parameters
        ----------
        x0
            Initial state (nx,), float.
        U
            Inputs (K, nu), float.

        Returns
        -------
        numpy.ndarray
            States (K+1, nx).  Cost O(K) scalar model steps: one compiled call (the
            ``rollout`` driver of :mod:`controllers.nmpc.compiled.driver_source`) when the
            compiled kernels are on, else a Python loop of :meth:`dynamics_point` (the
            reference); the same operations in the same order, so the same numbers up to
            the library functions (``math`` in Python vs numba's, see the tests).  On
            overflow the compiled call gives inf/NaN entries as NumPy would, where the
            reference can raise ``OverflowError`` (``math.exp``, ``**``) or ``ValueError``
            (``math.sqrt`` of a negative number).
        """
        kernels = self.kernels
        mod = kernels.module()
        if (mod is not None and type(x0) is np.ndarray and x0.dtype.char == "d"
                and x0.shape == (self.nx,)):
            if kernels.ready_rows(U, self.nu) and x0.flags.carray and x0.dtype.isnative:
                return kernels.rollout(mod, x0, U)  # (the usual case: no copies)
            if kernels.stacked((U, self.nu)):
                return kernels.rollout(mod, f64(x0), f64(U))
        x = np.empty((U.shape[0] + 1, self.nx))
        x[0] = x0
        step = self.dynamics_point
        for k in range(U.shape[0]):
            x[k + 1] = step(x[k], U[k])
        return x



def compile_model(
    traced: TracedModel, integrator: tuple[str, float, int] | None = None, *,
    jit_after: int | None = None,
) -> CompiledModel:
    """Generate the vectorised derivative code of a traced model (done once).

    Parameters
    ----------
    traced
        The traced model.
    integrator
        ``(method, dt, substeps)``: the traced ``f`` is an ODE right-hand side and the
        discrete dynamics is its explicit Runge-Kutta step (``"euler"`` or ``"rk4"``) with
        exact derivatives by the chain rule (no symbolic nesting); None: f is discrete.
    jit_after
        When the compiled kernels are built, see :class:`CompiledModel`.

    Returns
    -------
    CompiledModel
        The model; cost: symbolic differentiation and CSE, once.
    """
    return CompiledModel(traced, integrator, jit_after=jit_after)


