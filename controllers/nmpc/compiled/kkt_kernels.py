r"""Compiled (numba) reductions of the KKT residual ‖Λ‖ (2.83).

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

The same call also assembles what the SQP iteration reads (entries 0-8 of ``out``; the
reductions themselves follow in 9-18): the seven components of ``kkt_components`` (an
empty part is 0), the residual ‖Λ‖ as their maximum in that order (a later value replaces
an earlier one only when it is greater, as Python's ``max`` does, so a NaN component
stays where it is taken), and :math:`\|x(0) - x_0\|_1` summed in NumPy's order (below
8 states NumPy's pairwise sum is one running sum; from 8 on the caller sums in NumPy),
the x(0) part of the ℓ1 merit violation.  These are bitwise the values the Python
assembly computed before.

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
        float64 (19,): [0:7] the components stationarity_u, stationarity_x, initial,
        dynamics, primal, dual, complementarity of ``kkt_components``; [7] their
        maximum ‖Λ‖; [8] sum|x(0) - x0| (see the module; NaN for 8 states or more,
        which the caller sums itself); [9:19] the reductions
        max|H_u|, max|hx|, max|x(0) - x0|, max|defect|, max C, max -μ, max|μ C|,
        max C̄[1:], max -μ̄[1:], max|μ̄ C̄|[1:] (-inf for no entries).
    """
    if Wc.shape != C.shape or Wb.shape != Cb.shape:
        raise ValueError("kkt_reductions: the working sets' shapes do not match the values")
    if out.shape[0] < 19:
        raise ValueError("kkt_reductions: out needs 19 entries")
    for k in range(C.shape[0]):
        for i in range(C.shape[1]):
            if C[k, i] > add_tol:
                Wc[k, i] = True
    for k in range(1, Cb.shape[0]):
        for i in range(Cb.shape[1]):
            if Cb[k, i] > add_tol:
                Wb[k, i] = True
    r = 9  # the reductions from out[9]
    out[r] = _max_abs(Hu, 0)
    out[r + 1] = _max_abs(hx, 0)
    m = -np.inf
    for i in range(x0.shape[0]):
        a = abs(xs0[i] - x0[i])
        if a != a:
            m = np.nan
            break
        if a > m:
            m = a
    out[r + 2] = m
    out[r + 3] = _max_abs(defect, 0)
    for t in range(r + 4, r + 10):
        out[t] = -np.inf
    for part in range(2):
        V = C if part == 0 else Cb
        W = mu if part == 0 else mub
        r0 = 0 if part == 0 else 1
        o = r + 4 if part == 0 else r + 7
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
    # the components, in the order and with the empty-part rules of kkt_components;
    # "if b > a: a = b" is Python's max(a, b) (a NaN a stays, a NaN b is passed over)
    out[0] = out[r] if Hu.size else 0.0
    out[1] = out[r + 1] if hx.size else 0.0
    out[2] = out[r + 2]
    out[3] = out[r + 3] if defect.size else 0.0
    primal = dual = compl = 0.0
    for part in range(2):
        if (C.size if part == 0 else (Cb.shape[1] and Cb.shape[0] > 1)):
            o = r + 4 if part == 0 else r + 7
            if out[o] > primal:
                primal = out[o]
            if out[o + 1] > dual:
                dual = out[o + 1]
            if out[o + 2] > compl:
                compl = out[o + 2]
    out[4] = primal if not 0.0 > primal else 0.0
    out[5] = dual if not 0.0 > dual else 0.0
    out[6] = compl
    res = out[0]
    for t in range(1, 7):
        if out[t] > res:
            res = out[t]
    out[7] = res
    # sum |x(0) - x0| in NumPy's order: below 8 terms NumPy's pairwise summation is one
    # running sum from 0 (from 8 terms on it keeps eight running sums; not done here, to
    # keep the compile short: NaN, and the caller sums those itself)
    t1 = 0.0
    if x0.shape[0] < 8:  # (engine.kkt._KERNEL_SUM_STATES: the caller sums the others)
        for i in range(x0.shape[0]):
            t1 += abs(xs0[i] - x0[i])
    else:
        t1 = np.nan
    out[8] = t1
