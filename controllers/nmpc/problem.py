"""The discrete-time optimal control problem (2.1)-(2.6) of chapter 2.

.. math::

    \\min_{u, x}\\ \\sum_{k=0}^{N-1} L(x_k, u_k) + \\Phi(x_N)
    \\quad\\text{s.t.}\\quad x_{k+1} = f(x_k, u_k),\\ x_0 = \\bar x_0,\\
    C(x_k, u_k) \\le 0\\ (k = 0..N-1),\\ \\bar C(x_k) \\le 0\\ (k = 1..N).

State-only constraints are imposed for ``k = 1..N``: ``x_0`` is data, not a decision
variable (a state constraint active at ``k = 0`` would make :math:`\\hat C_x(0)`
non-empty, Remark 2.1.7).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from robustsets.errors import DimensionMismatchError, InvalidInputError

from .compiled.model_backend import f64
from .model.callable_model import CallableModel
from .model.derivatives import CompiledModel, compile_model
from .model.linearization import (
    DerivativeCheck,
    Linearization,
    hamiltonian_gradients,
    integrate,
)
from .model.tracing import trace_model

__all__ = ["OptimalControlProblem", "Linearization", "DerivativeCheck", "integrate",
           "finite_merit_parts"]

#: placeholder of the Hessians of a first-order linearisation (computed on first access)
_NOT_YET = np.zeros(0)
#: an instance without ``__init__`` (the compiled linearisation fills its dictionary)
_new_object = object.__new__


class OptimalControlProblem:
    """Optimal control problem (2.1)-(2.6) with exact, vectorised derivatives.

    Parameters
    ----------
    nx, nu
        State and input dimensions n and m.
    N
        Horizon length.
    dynamics
        ``f(x, u) -> x_next`` (2.3), written with array operations and
        :mod:`controllers.nmpc.ops`.
    stage_cost
        ``L(x, u) -> scalar``.
    terminal_cost
        ``Phi(x) -> scalar``.
    constraints
        Mixed constraints ``C(x, u) -> vector``, feasible when ``<= 0`` (2.5).
    state_constraints
        State-only constraints ``Cbar(x) -> vector <= 0`` (2.6), imposed at k = 1..N.
    derivatives
        Optional mapping of derivative callables (see :class:`CallableModel`); when
        given, the functions are not traced and are evaluated with plain numbers.
    model
        A model already generated from these functions (shared, e.g. by
        :meth:`with_horizon` and :meth:`from_continuous`); it is not checked against
        them.

    Raises
    ------
    InvalidInputError
        When a dimension is not a positive int, a function is not callable, or the
        functions cannot be traced.

    Notes
    -----
    Construction traces the functions once with sympy and generates NumPy code for all
    first and second derivatives (cost grows with the size of the expressions, typically
    well below a second).  Each later evaluation along a horizon is O(N) vectorised work.

    Examples
    --------
    >>> ocp = OptimalControlProblem(
    ...     2, 1, 20,
    ...     dynamics=lambda x, u: np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]]),
    ...     stage_cost=lambda x, u: x @ x + 0.1 * u @ u,
    ...     terminal_cost=lambda x: 10 * (x @ x),
    ...     constraints=lambda x, u: np.array([u[0] - 1.0, -u[0] - 1.0]))
    """

    def __init__(
        self,
        nx: int,
        nu: int,
        N: int,
        dynamics: Callable[[Any, Any], Any],
        stage_cost: Callable[[Any, Any], Any],
        terminal_cost: Callable[[Any], Any],
        constraints: Callable[[Any, Any], Any] | None = None,
        state_constraints: Callable[[Any], Any] | None = None,
        *,
        derivatives: Mapping[str, Callable[..., Any]] | None = None,
        model: CompiledModel | CallableModel | None = None,
    ):
        for name, v in (("nx", nx), ("nu", nu), ("N", N)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InvalidInputError(
                    f"OptimalControlProblem: {name} must be a positive int, got {v!r}"
                )
        self.nx, self.nu, self.N = int(nx), int(nu), int(N)
        self._state_shape = (self.nx,)
        for name, fn, required in (("dynamics", dynamics, True),
                                   ("stage_cost", stage_cost, True),
                                   ("terminal_cost", terminal_cost, True),
                                   ("constraints", constraints, False),
                                   ("state_constraints", state_constraints, False)):
            if (fn is not None or required) and not callable(fn):
                raise InvalidInputError(
                    f"OptimalControlProblem: {name} must be a callable; got "
                    f"{type(fn).__name__}")
        self.dynamics = dynamics
        self.stage_cost = stage_cost
        self.terminal_cost = terminal_cost
        self.constraints = constraints
        self.state_constraints = state_constraints
        if model is not None:
            self.model = model
        elif derivatives is not None:
            nc = ncs = 0
            x0, u0 = np.zeros(self.nx), np.zeros(self.nu)
            if constraints is not None:
                nc = int(np.asarray(constraints(x0, u0), float).size)
            if state_constraints is not None:
                ncs = int(np.asarray(state_constraints(x0), float).size)
            self.model = CallableModel(
                self.nx, self.nu, nc, ncs, dynamics, stage_cost, terminal_cost,
                constraints, state_constraints, dict(derivatives),
            )
        else:
            traced = trace_model(
                self.nx, self.nu, dynamics, stage_cost, terminal_cost, constraints,
                state_constraints,
            )
            self.model = compile_model(traced)
        self.nc = self.model.nc
        self.ncs = self.model.ncs

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_continuous(
        cls,
        nx: int,
        nu: int,
        N: int,
        ode: Callable[[Any, Any], Any],
        stage_cost: Callable[[Any, Any], Any],
        terminal_cost: Callable[[Any], Any],
        constraints: Callable[[Any, Any], Any] | None = None,
        state_constraints: Callable[[Any], Any] | None = None,
        *,
        dt: float,
        method: str = "rk4",
        substeps: int = 1,
    ) -> OptimalControlProblem:
        """Discretise ``xdot = ode(x, u)`` with :func:`integrate` and build the problem.

        Parameters
        ----------
        nx, nu, N
            Dimensions and horizon.
        ode
            Right-hand side ``g(x, u)``, written with array operations.
        stage_cost, terminal_cost, constraints, state_constraints
            As for the constructor.  The stage cost is used as given (multiply by ``dt``
            yourself for a quadrature of an integral cost).
        dt
            Sampling period.
        method
            ``"euler"`` or ``"rk4"``.
        substeps
            Integrator steps per sample.

        Returns
        -------
        OptimalControlProblem
            With exact derivatives of the discrete step by the chain rule through the
            Runge-Kutta stages; ``ocp.ode`` and ``ocp.dt`` are kept.

        Raises
        ------
        InvalidInputError
            On a bad ``dt``, ``method`` or ``substeps``.
        """
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidInputError(f"from_continuous: dt must be positive, got {dt!r}")
        if method not in ("euler", "rk4"):
            raise InvalidInputError(
                f"from_continuous: method must be 'euler' or 'rk4', got {method!r}"
            )

        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise InvalidInputError(
                f"from_continuous: substeps must be a positive int, got {substeps!r}"
            )

        def dyn(x: Any, u: Any) -> Any:
            return integrate(ode, x, u, dt, method, substeps)

        traced = trace_model(nx, nu, ode, stage_cost, terminal_cost, constraints, state_constraints)
        model = compile_model(traced, (method, float(dt), int(substeps)))
        ocp = cls(nx, nu, N, dyn, stage_cost, terminal_cost, constraints, state_constraints,
                  model=model)
        ocp.ode = ode  # type: ignore[attr-defined]
        ocp.dt = float(dt)  # type: ignore[attr-defined]
        return ocp

    def with_horizon(self, N: int) -> OptimalControlProblem:
        """The same model with another horizon; the generated code is shared (no retrace).

        Parameters
        ----------
        N
            The new horizon length.

        Returns
        -------
        OptimalControlProblem
            A new problem; O(1).
        """
        return OptimalControlProblem(
            self.nx, self.nu, N, self.dynamics, self.stage_cost, self.terminal_cost,
            self.constraints, self.state_constraints, model=self.model,
        )

    # ------------------------------------------------------------------ validation
    def check_state(self, x0: Any, name: str = "x0") -> np.ndarray:
        """Return ``x0`` as a float vector of length nx or raise (naming ``name``).

        Parameters
        ----------
        x0
            The state.
        name
            The argument's name for the messages.

        Returns
        -------
        numpy.ndarray
            (nx,) float array: ``x0`` itself when it is a valid float64 vector (as
            ``numpy.asarray``), else a converted copy.  O(nx).

        Raises
        ------
        InvalidInputError
            When ``x0`` is not numeric or not finite.
        DimensionMismatchError
            When its shape is not (nx,).
        """
        if (type(x0) is np.ndarray and x0.dtype.char == "d" and x0.shape == self._state_shape
                and math.isfinite(sum(x0.tolist()))):
            # fast path, the same verdict: the sum is finite only if every entry is (a NaN
            # or inf entry makes it NaN or inf); an overflow takes the full check below
            return x0
        try:
            arr = np.asarray(x0, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"{name} must be a numeric vector ({exc})") from exc
        if arr.ndim != 1 or arr.shape[0] != self.nx:
            raise DimensionMismatchError(
                f"{name} must have shape ({self.nx},), got {arr.shape}"
            )
        if not np.isfinite(arr).all():
            raise InvalidInputError(f"{name} contains NaN or inf: {arr}")
        return arr

    def check_trajectory(self, x: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:
        """Validate ``x`` of shape (N+1, nx) and ``u`` of shape (N, nu).

        Parameters
        ----------
        x, u
            States and inputs.

        Returns
        -------
        tuple
            (x, u) as float arrays.

        Raises
        ------
        DimensionMismatchError
            On a wrong shape.
        InvalidInputError
            On NaN or inf entries.
        """
        xa = np.asarray(x, dtype=float)
        ua = np.asarray(u, dtype=float)
        if xa.shape != (self.N + 1, self.nx):
            raise DimensionMismatchError(
                f"x must have shape {(self.N + 1, self.nx)}, got {xa.shape}"
            )
        if ua.shape != (self.N, self.nu):
            raise DimensionMismatchError(f"u must have shape {(self.N, self.nu)}, got {ua.shape}")
        if not (np.isfinite(xa).all() and np.isfinite(ua).all()):
            raise InvalidInputError("x or u contains NaN or inf")
        return xa, ua

    # ------------------------------------------------------------------ evaluation
    def simulate(self, x0: Any, u: Any) -> np.ndarray:
        """Roll out (2.3) from ``x0`` with inputs ``u``.

        Parameters
        ----------
        x0
            Initial state (nx,).
        u
            Inputs (K, nu).

        Returns
        -------
        numpy.ndarray
            States (K+1, nx); O(K) scalar model steps: for a generated model
            (:meth:`CompiledModel.rollout`) one compiled call when the compiled kernels
            are on (the same operations as the Python loop of ``dynamics_point``, the
            reference), else that loop.
        """
        x0 = self.check_state(x0)
        ua = np.asarray(u, dtype=float)
        if ua.ndim != 2 or ua.shape[1] != self.nu:  # (a (K, nu) array is used as it is)
            ua = ua.reshape(-1, self.nu)
        if isinstance(self.model, CompiledModel):
            return self.model.rollout(x0, ua)
        x = np.empty((ua.shape[0] + 1, self.nx))
        x[0] = x0
        step = self.model.dynamics_point
        for k in range(ua.shape[0]):
            x[k + 1] = step(x[k], ua[k])
        return x

    def objective(self, x: np.ndarray, u: np.ndarray) -> float:
        """J of (2.2) along (x, u) (the dynamics are not enforced).

        Parameters
        ----------
        x, u
            States (N+1, nx) and inputs (N, nu).

        Returns
        -------
        float
            The cost; one vectorised evaluation.
        """
        _, Lv, _ = self.model.stage_values(x[:-1], u)
        return float(Lv.sum() + self.model.terminal_values(x[-1:])[0])

    def constraint_values(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Constraint values along (x, u).

        Parameters
        ----------
        x, u
            States (N+1, nx) and inputs (N, nu).

        Returns
        -------
        tuple
            (C, Cbar): C(x_k, u_k) (N, nc) and C̄(x_k) (N+1, ncs); row 0 of C̄ is not imposed.
        """
        _, _, Cv = self.model.stage_values(x[:-1], u)
        return Cv, self.model.state_values(x)

    def merit_parts(self, x: np.ndarray, u: np.ndarray, x0: np.ndarray) -> tuple[float, float]:
        r"""The two parts of the :math:`\ell_1` merit function of the SQP line search.

        .. math::

            J(x, u),\qquad \|x(0) - x_0\|_1 + \sum_{k<N} \|f(x_k, u_k) - x_{k+1}\|_1
            + \sum_{k<N} \|\max(C(x_k, u_k), 0)\|_1
            + \sum_{k=1}^{N} \|\max(\bar C(x_k), 0)\|_1 .

        Parameters
        ----------
        x, u
            States (N+1, nx) and inputs (N, nu).
        x0
            The initial state (nx,).

        Returns
        -------
        tuple
            (J, violation) as floats; ``(inf, inf)`` when either is not finite.  Cost
            O(N): one compiled driver call with the model's compiled kernels (the same
            values to rounding), else one evaluation of the stage, terminal and state
            kernels (the reference); no derivatives.
        """
        m = self.model
        kernels, mod = self._kernels()
        if mod is not None and type(x0) is np.ndarray and x0.shape == self._state_shape:
            if not kernels.ready_pair(self.N, x, u):  # (usually ready: no copies)
                if kernels.trajectory(self.N, x, u):
                    x, u = f64(x), f64(u)
                else:
                    mod = None
        else:
            mod = None
        if mod is not None:
            J, viol = kernels.merit(mod, x, u, x0)
        else:
            F, Lv, Cv = m.stage_values(x[:-1], u)
            Phi = m.terminal_values(x[-1:])[0]
            J = float(Lv.sum() + Phi)
            viol = float(np.abs(x[0] - x0).sum() + np.abs(F - x[1:]).sum())
            if self.nc:
                viol += float(np.maximum(Cv, 0.0).sum())
            if self.ncs:
                Cb = m.state_values(x[1:])
                viol += float(np.maximum(Cb, 0.0).sum())
        return finite_merit_parts(J, viol)

    def merit_entry(self, x: np.ndarray, u: np.ndarray, x0: np.ndarray) -> int:
        r"""The address of the compiled merit function for a compiled kernel that
        evaluates :meth:`merit_parts` itself (:mod:`controllers.nmpc.compiled.addresses`).

        Parameters
        ----------
        x, u
            The arrays the kernel will evaluate at: states (N+1, nx) and inputs (N, nu).
        x0
            The initial state (nx,).

        Returns
        -------
        int
            The entry point's address when the model's compiled kernels are built (this
            call does not count towards their ``jit_after``) and ``x``,
            ``u`` and ``x0`` are C-contiguous float64 arrays of these shapes (the kernel
            may then read them by address), else 0: the caller uses :meth:`merit_parts`.
            The parts the entry point gives are those of :meth:`merit_parts`'s compiled
            branch before its non-finite rule (:func:`finite_merit_parts`), which the
            caller applies.  O(1).
        """
        kernels, mod = self.built_kernels()
        if (mod is None or type(x0) is not np.ndarray or x0.shape != self._state_shape
                or x0.dtype != np.float64 or not x0.flags.c_contiguous
                or not kernels.ready_pair(self.N, x, u)):
            return 0
        return kernels.entry_address(mod, "merit")  # type: ignore[no-any-return]

    def dynamics_defect(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """f(x_k, u_k) - x_{k+1} along (x, u).

        Parameters
        ----------
        x, u
            States (N+1, nx) and inputs (N, nu).

        Returns
        -------
        numpy.ndarray
            (N, nx).
        """
        F, _, _ = self.model.stage_values(x[:-1], u)
        return F - x[1:]

    def linearize(
        self,
        x: np.ndarray,
        u: np.ndarray,
        lam: np.ndarray,
        mu: np.ndarray,
        mubar: np.ndarray,
        *,
        second_order: bool = True,
    ) -> Linearization:
        """All values, Jacobians and Hamiltonian Hessians along a trajectory.

        Parameters
        ----------
        x, u
            Trajectory, (N+1, nx) and (N, nu).
        lam
            Co-states λ(k), (N+1, nx); λ(k+1) multiplies f at stage k.
        mu, mubar
            Multipliers of C (N, nc) and C̄ (N+1, ncs); zero for inactive constraints.
        second_order
            When False, the stage Hessians ``Hxx``/``Hxu``/``Huu`` are computed on their
            first access (the same values); a stopping test that needs only ``Hu``,
            ``hx`` and the residuals then skips the second-order pass.

        Returns
        -------
        Linearization
            Fresh arrays (C-contiguous float64 on the compiled path).  Cost O(N): with
            the model's compiled kernels one driver call (values, Jacobians, H_u, the
            residuals, J; the Hessians in a second call, at their first access when
            ``second_order`` is False), else one vectorised evaluation of each generated
            NumPy kernel (the reference, :meth:`_linearize_reference`).
        """
        kernels, mod = self._kernels()
        if mod is not None:
            if kernels.ready(self.N, x, u, lam, mu, mubar):  # (the usual case: no copies)
                return self._linearize_compiled(kernels, mod, x, u, lam, mu, mubar,
                                                second_order)
            if kernels.trajectory(self.N, x, u, lam, mu, mubar):
                return self._linearize_compiled(kernels, mod, f64(x), f64(u), f64(lam),
                                                f64(mu), f64(mubar), second_order)
        return self._linearize_reference(x, u, lam, mu, mubar, second_order)

    def built_kernels(self) -> tuple[Any, Any]:
        """The model's compiled kernels and their module, when the module is built and the
        compiled path is on (the entry points of :mod:`controllers.nmpc.compiled.addresses`
        are then callable), else ``(kernels or None, None)``.

        Returns
        -------
        tuple
            ``(ModelKernels or None, module or None)``; a CallableModel has no kernels.
            Does not count an evaluation towards the model's ``jit_after``
            (``ModelKernels.built``), so a by-address path does not move the evaluation
            at which a model compiles.  O(1).
        """
        kernels: Any = getattr(self.model, "kernels", None)  # (a CallableModel has none)
        return kernels, kernels.built() if kernels is not None else None

    def _kernels(self) -> tuple[Any, Any]:
        """(the model's compiled kernels, their module or None when the NumPy path runs)."""
        kernels: Any = getattr(self.model, "kernels", None)  # (a CallableModel has none)
        return kernels, kernels.module() if kernels is not None else None

    def _linearize_compiled(self, kernels: Any, mod: Any, x: np.ndarray, u: np.ndarray,
                            lam: np.ndarray, mu: np.ndarray, mubar: np.ndarray,
                            second_order: bool) -> Linearization:
        """:meth:`linearize` by the model's compiled driver (the same quantities as the
        reference, to rounding); ``extra["merit_sums"]`` keeps the l1 sums of the defects
        and of the constraint violations for the merit function.

        The :class:`Linearization` is filled as the dataclass's ``__init__`` fills it (the
        same instance dictionary, field by field in field order; without second order
        the Hessian fields are left out and ``_hessians`` computes them on first access,
        see ``Linearization.__getattr__``), without the ``__init__`` call and its 22
        keyword arguments (1.1 instead of 2.8 us; measured, issue 18)."""
        (F, Lv, Cv, fx, fu, Lx, Lu, Cx, Cu, Cb, Cbx, Phix, Sxx_N, Hu, hx, defect, scal,
         hessians) = kernels.linearize(mod, x, u, lam, mu, mubar)
        Phi, objective, s_defect, s_c, s_cb = scal
        lin = _new_object(Linearization)
        if second_order:
            Hxx, Hxu, Huu = hessians()
            lin.__dict__.update(
                F=F, L=Lv, C=Cv, fx=fx, fu=fu, Lx=Lx, Lu=Lu, Cx=Cx, Cu=Cu, Hxx=Hxx,
                Hxu=Hxu, Huu=Huu, Cb=Cb, Cbx=Cbx, Phi=Phi, Phix=Phix, Sxx_N=Sxx_N, Hu=Hu,
                hx=hx, defect=defect, objective=objective,
                extra={"merit_sums": (s_defect, s_c, s_cb)})
        else:
            lin.__dict__.update(
                F=F, L=Lv, C=Cv, fx=fx, fu=fu, Lx=Lx, Lu=Lu, Cx=Cx, Cu=Cu, Cb=Cb, Cbx=Cbx,
                Phi=Phi, Phix=Phix, Sxx_N=Sxx_N, Hu=Hu, hx=hx, defect=defect,
                objective=objective, extra={"merit_sums": (s_defect, s_c, s_cb)},
                _hessians=hessians)
        return lin

    def _linearize_reference(self, x: np.ndarray, u: np.ndarray, lam: np.ndarray,
                             mu: np.ndarray, mubar: np.ndarray, second_order: bool
                             ) -> Linearization:
        """:meth:`linearize` by the model's per-kernel evaluations (the reference)."""
        N, m = self.N, self.model
        F, Lv, Cv, fx, fu, Lx, Lu, Cx, Cu, hess = m.stage_first(x[:-1], u, lam[1:], mu)
        Cb, Cbx, Gxx = m.state_full(x, mubar)
        Phi, Phix, Phixx = m.terminal_full(x[-1:])

        def hessians() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            Hxx, Hxu, Huu = hess()
            Hxx = Hxx.copy()
            Hxx[1:] += Gxx[1:N]
            return Hxx, Hxu, Huu

        Sxx_N = Phixx[0] + Gxx[N]
        # H_u, the adjoint residuals H_x - lambda (2.8) and the defects f - x(k+1); compiled
        # when the model's kernels are (numba is loaded then)
        kernels = getattr(m, "kernels", None)
        Hu, hx, defect = hamiltonian_gradients(
            fx, fu, Cx, Cu, Cbx, Lx, Lu, Phix[0], F, x, lam, mu, mubar,
            compiled_path=kernels is not None and kernels.mod is not None)
        if second_order:
            Hxx, Hxu, Huu = hessians()
        else:
            Hxx = Hxu = Huu = _NOT_YET  # removed below: computed on first access
        lin = Linearization(
            F=F, L=Lv, C=Cv, fx=fx, fu=fu, Lx=Lx, Lu=Lu, Cx=Cx, Cu=Cu, Hxx=Hxx, Hxu=Hxu,
            Huu=Huu, Cb=Cb, Cbx=Cbx, Phi=float(Phi[0]), Phix=Phix[0], Sxx_N=Sxx_N, Hu=Hu,
            hx=hx, defect=defect, objective=float(Lv.sum() + Phi[0]),
        )
        if not second_order:
            d = lin.__dict__
            del d["Hxx"], d["Hxu"], d["Huu"]
            d["_hessians"] = hessians
        return lin

    # ------------------------------------------------------------------ checking
    def check_derivatives(
        self,
        x: Any = None,
        u: Any = None,
        *,
        lam: Any = None,
        mu: Any = None,
        mubar: Any = None,
        step: float = 1e-6,
        threshold: float = 1e-5,
        seed: int = 0,
    ) -> DerivativeCheck:
        """Compare the exact derivatives with central finite differences (a checker only).

        Parameters
        ----------
        x, u
            Point of one stage, shapes (nx,) and (nu,); random (seeded) when omitted.
        lam, mu, mubar
            Multipliers for the Hessian check; random when omitted.
        step
            Finite-difference step.
        threshold
            Pass threshold on the relative error.
        seed
            Seed of the random point.

        Returns
        -------
        DerivativeCheck
            Cost: O(nx + nu) evaluations of the value kernels.
        """
        from .model.derivative_check import finite_difference_check

        return finite_difference_check(self, x, u, lam=lam, mu=mu, mubar=mubar, step=step,
                                       threshold=threshold, seed=seed)


def finite_merit_parts(J: float, viol: float) -> tuple[float, float]:
    r"""The two parts of the :math:`\ell_1` merit function as the line searches compare
    them: ``(inf, inf)`` when :math:`J + \theta` is not finite, else ``(J, viol)``.

    Parameters
    ----------
    J, viol
        The objective and the violation of :meth:`OptimalControlProblem.merit_parts`
        (from any evaluation: the NumPy one, a compiled driver, an entry point called by
        a kernel, the sums of a linearisation).

    Returns
    -------
    tuple
        Two floats; O(1).
    """
    if not math.isfinite(J + viol):
        return np.inf, np.inf
    return J, viol
