"""The data a problem evaluation returns (linearisation, derivative check) and the
explicit integrators of continuous-time models."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robustsets.errors import InvalidInputError

from .. import compiled

__all__ = ["Linearization", "DerivativeCheck", "integrate", "hamiltonian_gradients",
           "reference_hamiltonian_gradients"]


def integrate(
    ode: Callable[[Any, Any], Any],
    x: Any,
    u: Any,
    dt: float,
    method: str = "rk4",
    substeps: int = 1,
) -> Any:
    """One integration step of ``xdot = ode(x, u)`` over ``dt`` (zero-order hold on u).

    Parameters
    ----------
    ode
        Right-hand side, written with array operations (works on symbols and numbers).
    x, u
        State and input (arrays, possibly symbolic).
    dt
        Step length.
    method
        ``"euler"`` (explicit Euler, as used for the ship model in 2.2.4) or ``"rk4"``.
    substeps
        Number of equal sub-steps.

    Returns
    -------
    The state after ``dt``.  Cost: ``substeps`` (Euler) or ``4 * substeps`` (RK4) calls
    of ``ode``.
    """
    h = dt / substeps
    xk = np.asarray(x) if not isinstance(x, np.ndarray) else x
    for _ in range(substeps):
        if method == "euler":
            xk = xk + h * np.asarray(ode(xk, u))
        elif method == "rk4":
            k1 = np.asarray(ode(xk, u))
            k2 = np.asarray(ode(xk + (h / 2) * k1, u))
            k3 = np.asarray(ode(xk + (h / 2) * k2, u))
            k4 = np.asarray(ode(xk + h * k3, u))
            xk = xk + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        else:
            raise InvalidInputError(f"integrate: method must be 'euler' or 'rk4', got {method!r}")
    return xk


_KERNEL: list[Any] = []  # the compiled kernel once imported (a per-call import costs ~1 us)


def hamiltonian_gradients(
    fx: np.ndarray, fu: np.ndarray, Cx: np.ndarray, Cu: np.ndarray, Cbx: np.ndarray,
    Lx: np.ndarray, Lu: np.ndarray, Phix: np.ndarray, F: np.ndarray, x: np.ndarray,
    lam: np.ndarray, mu: np.ndarray, mub: np.ndarray, *, compiled_path: bool | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""First-order conditions along a trajectory: :math:`H_u`, :math:`H_x - \lambda`, defect.

    Parameters
    ----------
    fx, fu
        Dynamics Jacobians (N, nx, nx), (N, nx, nu).
    Cx, Cu
        Mixed-constraint Jacobians (N, nc, nx), (N, nc, nu).
    Cbx
        State-constraint Jacobians at the nodes (N+1, ncs, nx).
    Lx, Lu
        Stage-cost gradients (N, nx), (N, nu).
    Phix
        Terminal-cost gradient (nx,).
    F
        f(x_k, u_k), (N, nx).
    x
        States (N+1, nx).
    lam
        Co-states (N+1, nx); λ(k+1) multiplies f at stage k.
    mu, mub
        Multipliers of C (N, nc) and C̄ (N+1, ncs).
    compiled_path
        False: the reference; True: the compiled kernel when :func:`compiled.enabled()
        <controllers.nmpc.compiled.enabled>`; None (default): as True.  The problem passes
        whether its model evaluates on compiled kernels, so that a model still on its
        NumPy path (a short use) does not import numba for this.

    Returns
    -------
    tuple
        (Hu (N, nu), hx (N+1, nx), defect (N, nx)) with
        :math:`H_u(k) = L_u + f_u^T\lambda(k+1) + C_u^T\mu(k)`,
        :math:`h_x(k) = L_x + f_x^T\lambda(k+1) + C_x^T\mu(k) + \bar C_x^T\bar\mu(k)
        - \lambda(k)` for k = 1..N-1 (the adjoint equation (2.8)),
        :math:`h_x(N) = \Phi_x + \bar C_x(N)^T\bar\mu(N) - \lambda(N)`,
        :math:`h_x(0) = 0` (λ(0) is defined by H_x(0)) and
        :math:`f(x_k, u_k) - x_{k+1}`.

    Notes
    -----
    Cost O(N n (n + m + l)).  With the compiled path on, one kernel
    (:mod:`controllers.nmpc.compiled.gradient_kernels`) does it; the reference is
    :func:`reference_hamiltonian_gradients` (the same sums in the same term order).
    """
    if compiled_path is False or not compiled.enabled():
        return reference_hamiltonian_gradients(fx, fu, Cx, Cu, Cbx, Lx, Lu, Phix, F, x, lam,
                                               mu, mub)
    if not _KERNEL:  # imported on first use: importing the kernels imports numba
        from ..compiled.gradient_kernels import hamiltonian_gradients as kernel

        _KERNEL.append(kernel)
    kernel = _KERNEL[0]

    def f(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=np.float64)

    N, nx, nu = fu.shape
    Hu, hx, defect = np.empty((N, nu)), np.empty((N + 1, nx)), np.empty((N, nx))
    kernel(f(fx), f(fu), f(Cx), f(Cu), f(Cbx), f(Lx), f(Lu), f(Phix), f(F), f(x), f(lam),
           f(mu), f(mub), Hu, hx, defect)
    return Hu, hx, defect


def reference_hamiltonian_gradients(
    fx: np.ndarray, fu: np.ndarray, Cx: np.ndarray, Cu: np.ndarray, Cbx: np.ndarray,
    Lx: np.ndarray, Lu: np.ndarray, Phix: np.ndarray, F: np.ndarray, x: np.ndarray,
    lam: np.ndarray, mu: np.ndarray, mub: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`hamiltonian_gradients` in plain NumPy (the reference).

    Parameters
    ----------
    fx, fu, Cx, Cu, Cbx
        Jacobians, as :func:`hamiltonian_gradients`.
    Lx, Lu, Phix
        Cost gradients.
    F, x
        Dynamics values (N, nx) and states (N+1, nx).
    lam, mu, mub
        Co-states and multipliers.

    Returns
    -------
    tuple
        (Hu, hx, defect) as :func:`hamiltonian_gradients`; O(N n (n + m + l)).
    """
    N, nx = fx.shape[0], fx.shape[1]
    nc, ncs = Cx.shape[1], Cbx.shape[1]
    # H_u(k) = L_u + f_u^T lam(k+1) + C_u^T mu(k)
    Hu = Lu + np.einsum("kij,ki->kj", fu, lam[1:])
    if nc:
        Hu += np.einsum("kij,ki->kj", Cu, mu)
    # adjoint equation (2.8): H_x(k) - lam(k), and the terminal condition at k = N
    hx = np.zeros((N + 1, nx))
    hx[:N] = Lx + np.einsum("kij,ki->kj", fx, lam[1:]) - lam[:N]
    if nc:
        hx[:N] += np.einsum("kij,ki->kj", Cx, mu)
    hx[N] = Phix - lam[N]
    if ncs:
        hx[1:] += np.einsum("kij,ki->kj", Cbx[1:], mub[1:])
    hx[0] = 0.0  # lambda(0) = H_x(0) defines lambda(0); no condition on it
    return Hu, hx, F - x[1:]


@dataclass
class Linearization:
    r"""Values and derivatives of the problem along a trajectory (one vectorised pass).

    Shapes: stages ``k = 0..N-1`` lead with N, nodes ``k = 0..N`` with N+1.

    Attributes
    ----------
    F, L, C
        f(x_k, u_k) (N, nx), L (N,), C (N, nc).
    fx, fu
        Dynamics Jacobians (N, nx, nx), (N, nx, nu).
    Lx, Lu
        Stage-cost gradients (N, nx), (N, nu).
    Cx, Cu
        Mixed-constraint Jacobians (N, nc, nx), (N, nc, nu).
    Hxx, Hxu, Huu
        Hessians of the Hamiltonian (2.7) including :math:`\bar\mu^T\bar C` (k >= 1);
        computed on first access for a linearisation without second order.
    Cb, Cbx
        State constraints and their Jacobians at the nodes (N+1, ncs), (N+1, ncs, nx).
    Phi, Phix
        Terminal cost and gradient.
    Sxx_N
        :math:`\Phi_{xx} + \partial_x(\bar C_x^T\bar\mu(N))` of (2.20).
    Hu
        :math:`H_u(k)` (N, nu).
    hx
        The stationarity residual :math:`H_x(k) - \lambda(k)` (N+1, nx); ``hx[N]`` for the
        terminal condition of (2.8).
    defect
        :math:`f(x_k, u_k) - x_{k+1}` (N, nx).
    objective
        J of (2.2).
    extra
        Further data of the evaluation.
    """

    F: np.ndarray
    L: np.ndarray
    C: np.ndarray
    fx: np.ndarray
    fu: np.ndarray
    Lx: np.ndarray
    Lu: np.ndarray
    Cx: np.ndarray
    Cu: np.ndarray
    Hxx: np.ndarray
    Hxu: np.ndarray
    Huu: np.ndarray
    Cb: np.ndarray
    Cbx: np.ndarray
    Phi: float
    Phix: np.ndarray
    Sxx_N: np.ndarray
    Hu: np.ndarray
    hx: np.ndarray
    defect: np.ndarray
    objective: float
    extra: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        # Hxx/Hxu/Huu of a linearisation built with second_order=False: computed on
        # first access (a KKT test needs only the first-order part)
        if name in ("Hxx", "Hxu", "Huu"):
            d = self.__dict__
            thunk = d.get("_hessians")
            if thunk is not None:
                d["Hxx"], d["Hxu"], d["Huu"] = thunk()
                del d["_hessians"]
                return d[name]
        raise AttributeError(name)


@dataclass(frozen=True)
class DerivativeCheck:
    """Result of :meth:`OptimalControlProblem.check_derivatives`.

    Attributes
    ----------
    errors
        Each derivative name to its largest absolute deviation from a central finite
        difference, relative to ``max(1, |value|)``.
    threshold
        The acceptance threshold.
    ok
        True when all errors are below ``threshold``.
    """

    errors: Mapping[str, float]
    threshold: float
    ok: bool


