"""Compiled (numba) reductions of the KKT residual ‖Λ‖ (2.83).

Driven by :func:`controllers.nmpc.engine.kkt.kkt_components`; importing this module
imports numba.  :func:`kkt_reductions` computes the ten max-reductions that the
reference takes with one NumPy call each, with NumPy's semantics: a NaN anywhere in a
reduction makes it NaN.  A maximum does not depend on the order of its terms, so the
values are the reference's exactly.

The same call can first let the violated non-working constraints join the working sets
(``Wc |= C > add_tol``, ``Wb[1:] |= C-bar[1:] > add_tol``), which the SQP iteration
does just before its KKT test on the same arrays; ``add_tol = inf`` adds nothing (a
comparison with a NaN is false, as in the reference).  The reductions do not read the
working sets, so the order of the two does not matter.

Cost: O(N (n + m + l)), one pass over each array.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)
# helpers only kkt_reductions calls: no CPython or cfunc wrapper
_inner = _nb.njit(cache=True, fastmath=False, no_cpython_wrapper=True, no_cfunc_wrapper=True)

__all__ = ["kkt_reductions"]


@_inner
def _max_abs(A, r0):
    """max |A[r0:]| (NaN if any entry is NaN); -inf for no entries."""
    m = -np.inf
    for k in range(r0, A.shape[0]):
        for j in range(A.shape[1]):
            a = abs(A[k, j])
            if a != a:
                return np.nan
            if a > m:
                m = a
    return m


@_njit
def kkt_reductions(Hu, hx, xs0, x0, defect, C, mu, Cb, mub, Wc, Wb, add_tol, out):
    """The max-reductions of :func:`~controllers.nmpc.engine.kkt.kkt_components`.

    Parameters
    ----------
    Hu, hx, defect
        H_u (N, nu), the x-stationarity residuals (N+1, nx), the dynamics defects (N, nx).
    xs0, x0
        The iterate's x(0) and the problem's x0.
    C, mu
        Mixed constraint values and multipliers (N, nc).
    Cb, mub
        State constraint values and multipliers (N+1, ncs); row 0 is not used.
    Wc, Wb
        Working sets (bool, the shapes of C and C-bar): ``Wc |= C > add_tol`` and
        ``Wb[1:] |= Cb[1:] > add_tol``, in place (node 0 is fixed by x(0)).
    add_tol
        Violation threshold of that update (``inf``: no update).
    out
        float64 (10,): max|H_u|, max|hx|, max|x(0) - x0|, max|defect|, max C, max -μ,
        max|μ C|, max C̄[1:], max -μ̄[1:], max|μ̄ C̄|[1:] (-inf for no entries).
    """
    if Wc.shape != C.shape or Wb.shape != Cb.shape:
        raise ValueError("kkt_reductions: the working sets' shapes do not match the values")
    for k in range(C.shape[0]):
        for i in range(C.shape[1]):
            if C[k, i] > add_tol:
                Wc[k, i] = True
    for k in range(1, Cb.shape[0]):
        for i in range(Cb.shape[1]):
            if Cb[k, i] > add_tol:
                Wb[k, i] = True
    out[0] = _max_abs(Hu, 0)
    out[1] = _max_abs(hx, 0)
    m = -np.inf
    for i in range(x0.shape[0]):
        a = abs(xs0[i] - x0[i])
        if a != a:
            m = np.nan
            break
        if a > m:
            m = a
    out[2] = m
    out[3] = _max_abs(defect, 0)
    for t in range(4, 10):
        out[t] = -np.inf
    for part in range(2):
        V = C if part == 0 else Cb
        W = mu if part == 0 else mub
        r0 = 0 if part == 0 else 1
        o = 4 if part == 0 else 7
        for k in range(r0, V.shape[0]):
            for j in range(V.shape[1]):
                v = V[k, j]
                w = -W[k, j]
                p = abs(W[k, j] * v)
                if v != v or out[o] != out[o]:
                    out[o] = np.nan
                elif v > out[o]:
                    out[o] = v
                if w != w or out[o + 1] != out[o + 1]:
                    out[o + 1] = np.nan
                elif w > out[o + 1]:
                    out[o + 1] = w
                if p != p or out[o + 2] != out[o + 2]:
                    out[o + 2] = np.nan
                elif p > out[o + 2]:
                    out[o + 2] = p
