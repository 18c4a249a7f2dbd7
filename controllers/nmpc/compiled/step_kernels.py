"""Compiled (numba) array glue of the SQP loop and the MPC step.

Driven by :mod:`controllers.nmpc.engine.iterate` and :mod:`controllers.nmpc.engine.sqp`
(with the compiled path on); importing this module imports numba.  Each kernel does what a
handful of small NumPy calls do in the reference path -- one call instead of seven to
fourteen -- with the same floating-point operations in the same order, so the results are
bitwise those of the reference:

* :func:`shift_arrays`: the array part of the MPC shift (2.84)-(2.86), rows 1..end moved
  to 0..end-1 and the last row repeated, for the seven arrays of an iterate;
* :func:`advance_arrays`: the trial point of the line search, z + α δz, written into a
  buffer (the working sets copied);
* :func:`add_violated`: violated non-working constraints join the working set;
* :func:`abs_maxima`: the three max-norms of the merit penalty's lower bound.

Cost: O(N (nx + nu + nc + ncs)) each, no allocation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["shift_arrays", "advance_arrays", "add_violated", "abs_maxima"]


@_njit
def _shift2(a, o):
    """o[:-1] = a[1:], o[-1] = a[-1] for a 2-d array (any dtype)."""
    n = a.shape[0]
    for k in range(n - 1):
        for i in range(a.shape[1]):
            o[k, i] = a[k + 1, i]
    for i in range(a.shape[1]):
        o[n - 1, i] = a[n - 1, i]


@_njit
def shift_arrays(x, u, lam, mu, mub, Wc, Wb, ox, ou, olam, omu, omub, oWc, oWb):
    """Every array of an iterate shifted by one row, the last row repeated.

    Parameters
    ----------
    x, u, lam, mu, mub, Wc, Wb
        The iterate: states (N+1, nx), inputs (N, nu), co-states (N+1, nx), multipliers
        (N, nc) and (N+1, ncs), working sets (bool, the shapes of the multipliers).
    ox, ou, olam, omu, omub, oWc, oWb
        Outputs of the same shapes (not aliasing the inputs): o[k] = a[k+1] for
        k < last, o[last] = a[last].  The caller then writes the new last state and
        input and, for the tail co-state, the new λ(N).
    """
    _shift2(x, ox)
    _shift2(u, ou)
    _shift2(lam, olam)
    _shift2(mu, omu)
    _shift2(mub, omub)
    _shift2(Wc, oWc)
    _shift2(Wb, oWb)


@_njit
def _axpy2(a, d, alpha, o):
    """o = a + alpha * d for 2-d arrays (the reference's ``a + alpha * d``)."""
    for k in range(a.shape[0]):
        for i in range(a.shape[1]):
            o[k, i] = a[k, i] + alpha * d[k, i]


@_njit
def advance_arrays(x, u, lam, mu, mub, Wc, Wb, dx, du, dlam, dmu, dmub, alpha,
                   ox, ou, olam, omu, omub, oWc, oWb):
    """The iterate moved by α along a direction, written into output buffers.

    Parameters
    ----------
    x, u, lam, mu, mub, Wc, Wb
        The iterate (shapes as :func:`shift_arrays`).
    dx, du, dlam, dmu, dmub
        The direction (shapes of x, u, lam, mu, mub).
    alpha
        Step length.
    ox, ou, olam, omu, omub, oWc, oWb
        Outputs: x + α δx, ..., μ̄ + α δμ̄, and copies of the working sets.
    """
    _axpy2(x, dx, alpha, ox)
    _axpy2(u, du, alpha, ou)
    _axpy2(lam, dlam, alpha, olam)
    _axpy2(mu, dmu, alpha, omu)
    _axpy2(mub, dmub, alpha, omub)
    for k in range(Wc.shape[0]):
        for i in range(Wc.shape[1]):
            oWc[k, i] = Wc[k, i]
    for k in range(Wb.shape[0]):
        for i in range(Wb.shape[1]):
            oWb[k, i] = Wb[k, i]


@_njit
def add_violated(C, Wc, Cb, Wb, tol):
    """Wc |= C > tol; Wb |= C̄ > tol on nodes 1..N (node 0 is fixed by x(0)), in place.

    Parameters
    ----------
    C, Wc
        Mixed-constraint values (N, nc) and their working set (bool, updated).
    Cb, Wb
        State-constraint values (N+1, ncs) and their working set (bool, updated).
    tol
        Violation threshold.
    """
    for k in range(C.shape[0]):
        for i in range(C.shape[1]):
            if C[k, i] > tol:
                Wc[k, i] = True
    for k in range(1, Cb.shape[0]):
        for i in range(Cb.shape[1]):
            if Cb[k, i] > tol:
                Wb[k, i] = True


@_njit
def _abs_max(a):
    """max |a| of a 2-d array as NumPy's ``np.abs(a).max()``: NaN when any entry is NaN;
    0 for an empty array (the caller uses 0 then)."""
    m = 0.0
    first = True
    for k in range(a.shape[0]):
        for i in range(a.shape[1]):
            v = abs(a[k, i])
            if np.isnan(v):
                return np.nan
            if first or v > m:
                m = v
                first = False
    return m


@_njit
def abs_maxima(lam, dlam, dmu, dmub):
    """(max |λ + δλ|, max |δμ|, max |δμ̄|) with NumPy's NaN propagation.

    Parameters
    ----------
    lam, dlam
        Co-states and their step (N+1, nx).
    dmu, dmub
        The new multipliers of the QP (N, nc) and (N+1, ncs).

    Returns
    -------
    tuple
        The three maxima (0.0 for an empty array).
    """
    m = 0.0
    first = True
    for k in range(lam.shape[0]):
        for i in range(lam.shape[1]):
            v = abs(lam[k, i] + dlam[k, i])
            if np.isnan(v):
                m = np.nan
                break
            if first or v > m:
                m = v
                first = False
        if np.isnan(m):
            break
    return m, _abs_max(dmu), _abs_max(dmub)
