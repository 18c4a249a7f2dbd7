r"""Data of the equality-constrained QP that every solve of chapter 2 reduces to.

One QP serves the neighboring-extremal problem (2.9)-(2.14), the SQP subproblem (2.75)
and the InPA-SQP step (2.79):

.. math::

    \min_{\delta x, \delta u}\ \sum_{k=0}^{N-1}\Big(\tfrac12
    \begin{bmatrix}\delta x_k\\ \delta u_k\end{bmatrix}^T
    \begin{bmatrix}H_{xx} & H_{xu}\\ H_{ux} & H_{uu}\end{bmatrix}
    \begin{bmatrix}\delta x_k\\ \delta u_k\end{bmatrix}
    + h_x(k)^T\delta x_k + h_u(k)^T\delta u_k\Big)
    + \tfrac12 \delta x_N^T S(N)\delta x_N + h_x(N)^T\delta x_N

subject to :math:`\delta x_{k+1} = f_x\delta x_k + f_u\delta u_k + d_k`, a given
:math:`\delta x_0`, the working mixed rows
:math:`C_x\delta x_k + C_u\delta u_k + c_k = 0` and the working state rows
:math:`\bar C_x\delta x_k + \bar c_k = 0`.  With :math:`h = 0, d = 0, c = 0` it is
(2.9)-(2.14); with :math:`\delta x_0 = 0` it is (2.75); with both it is (2.79).  The
affine terms (zero at the thesis's feasible iterates) make the same recursion valid at
infeasible iterates.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from ..problem import Linearization
from .iterate import Iterate

__all__ = ["EQPData", "build_eqp", "project_hessians"]

_T = TypeVar("_T")


@dataclass
class EQPData:
    """Data of the equality-constrained QP (module docstring), stacked over the horizon.

    Attributes
    ----------
    fx, fu
        Dynamics Jacobians, (N, nx, nx) and (N, nx, nu).
    Hxx, Hxu, Huu
        Stage Hessian blocks, (N, nx, nx), (N, nx, nu), (N, nu, nu).
    S_N
        Terminal Hessian S(N), (nx, nx).
    hx, hu
        Gradients, (N+1, nx) (row N: the terminal gradient) and (N, nu).
    d
        Dynamics defects, (N, nx).
    Cx, Cu, c
        Mixed constraint rows and values, (N, nc, nx), (N, nc, nu), (N, nc).
    Cbx, cb
        State constraint rows and values, (N+1, ncs, nx), (N+1, ncs).
    Wc, Wb
        Working sets, boolean (N, nc) and (N+1, ncs) (row 0 of ``Wb`` is ignored).
    _derived
        The derived data of :meth:`cached` (not a constructor argument).

    Notes
    -----
    The solves of one active-set loop differ only in ``Wc``/``Wb``; derived data that
    depends on the other arrays only (the augmented stage blocks, projected Hessians)
    is kept by :meth:`cached`, so those arrays must not be changed in place once a
    solve has used them.
    """

    fx: np.ndarray
    fu: np.ndarray
    Hxx: np.ndarray
    Hxu: np.ndarray
    Huu: np.ndarray
    S_N: np.ndarray
    hx: np.ndarray
    hu: np.ndarray
    d: np.ndarray
    Cx: np.ndarray
    Cu: np.ndarray
    c: np.ndarray
    Cbx: np.ndarray
    cb: np.ndarray
    Wc: np.ndarray
    Wb: np.ndarray
    _derived: dict[Any, Any] = field(default_factory=dict, init=False, repr=False,
                                     compare=False)

    @property
    def N(self) -> int:
        """Horizon length."""
        return int(self.fx.shape[0])

    @property
    def nx(self) -> int:
        """State dimension."""
        return int(self.fx.shape[1])

    @property
    def nu(self) -> int:
        """Input dimension."""
        return int(self.fu.shape[2])

    def cached(self, key: Any, build: Callable[[], _T]) -> _T:
        """Derived data of the working-set independent arrays, built once per key.

        Parameters
        ----------
        key
            A hashable name of the derived quantity.
        build
            Called without arguments the first time ``key`` is asked for.

        Returns
        -------
        object
            ``build()``'s value, stored on this object for later calls.
        """
        if key not in self._derived:
            self._derived[key] = build()
        return self._derived[key]  # type: ignore[no-any-return]

    def lookup(self, key: Any) -> Any:
        """The derived data stored under ``key`` by :meth:`cached`, or None.

        Parameters
        ----------
        key
            A hashable name of the derived quantity.

        Returns
        -------
        object or None
            The stored value (nothing is built); O(1).
        """
        return self._derived.get(key)

    def with_working_set(self, Wc: np.ndarray, Wb: np.ndarray) -> EQPData:
        """The same QP with other working sets (the derived data is shared).

        Parameters
        ----------
        Wc, Wb
            Working sets, boolean (N, nc) and (N+1, ncs).

        Returns
        -------
        EQPData
            A new object sharing every array except the working sets; O(1).
        """
        new = object.__new__(type(self))  # shallow: the arrays and derived data are shared
        fields = self.__dict__.copy()  # (one copy, then two keys: faster than update)
        fields["Wc"] = Wc
        fields["Wb"] = Wb
        new.__dict__ = fields
        return new


def build_eqp(lin: Linearization, it: Iterate, affine: bool = True,
              gradients: tuple[np.ndarray, np.ndarray] | None = None) -> EQPData:
    """QP data (2.75)/(2.79) at a linearisation for the iterate's working set.

    Parameters
    ----------
    lin
        Linearisation along the iterate.
    it
        The iterate (its working sets are used).
    affine
        Keep the affine terms h, d, c (False: the homogeneous NE problem (2.9)-(2.14)).
    gradients
        (h_x, h_u) to use instead of the linearisation's ``hx`` and ``Hu`` (with
        ``affine``; the SQP's gradients without the inequality multipliers' terms).

    Returns
    -------
    EQPData
        The QP; the arrays of ``lin`` are shared, not copied (O(1) without the affine
        terms' zero arrays).
    """
    if affine:
        hx, hu = (lin.hx, lin.Hu) if gradients is None else gradients
        d, c, cb = lin.defect, lin.C, lin.Cb
    else:
        N, nx = lin.fx.shape[0], lin.fx.shape[1]
        hx, hu, d = np.zeros_like(lin.hx), np.zeros_like(lin.Hu), np.zeros((N, nx))
        c, cb = np.zeros_like(lin.C), np.zeros_like(lin.Cb)
    # (positional: the field order of EQPData)
    return EQPData(lin.fx, lin.fu, lin.Hxx, lin.Hxu, lin.Huu, lin.Sxx_N, hx, hu, d, lin.Cx,
                   lin.Cu, c, lin.Cbx, cb, it.Wc, it.Wb)


def project_hessians(data: EQPData, regularization: float) -> EQPData:
    r"""Eigenvalue projection of each stage Hessian and of S(N) onto ``>= delta I``.

    Parameters
    ----------
    data
        The QP.
    regularization
        Relative floor: ``delta = regularization * max(1, ||H_k||_max)`` per stage.

    Returns
    -------
    EQPData
        The QP with projected Hessians (same working sets).

    Notes
    -----
    :math:`H_k = V \Lambda V^T \mapsto V \max(\Lambda, \delta I) V^T`, so the QP is
    strictly convex.  Vectorised over the horizon (one batched ``eigh``),
    O(N (n + m)^3).
    """
    nx = data.Hxx.shape[1]
    H = np.concatenate(
        [np.concatenate([data.Hxx, data.Hxu], axis=2),
         np.concatenate([data.Hxu.swapaxes(1, 2), data.Huu], axis=2)], axis=1)
    w, V = np.linalg.eigh(H)
    floor = regularization * np.maximum(1.0, np.abs(H).max(axis=(1, 2)))
    w = np.maximum(w, floor[:, None])
    Hp = (V * w[:, None, :]) @ V.swapaxes(1, 2)
    wN, VN = np.linalg.eigh(data.S_N)
    wN = np.maximum(wN, regularization * max(1.0, float(np.abs(data.S_N).max())))
    SN = (VN * wN) @ VN.T
    return EQPData(
        fx=data.fx, fu=data.fu, Hxx=Hp[:, :nx, :nx], Hxu=Hp[:, :nx, nx:], Huu=Hp[:, nx:, nx:],
        S_N=SN, hx=data.hx, hu=data.hu, d=data.d, Cx=data.Cx, Cu=data.Cu, c=data.c,
        Cbx=data.Cbx, cb=data.cb, Wc=data.Wc, Wb=data.Wb,
    )
