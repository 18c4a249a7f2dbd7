"""Compiled (numba) array glue of the SQP loop.

Driven by :mod:`controllers.nmpc.engine.sqp` (with the compiled path on); importing this
module imports numba.  Each kernel does what a handful of small NumPy calls do in the
reference path -- one call instead of six to eight -- with results bitwise those of the
reference (comparisons, and maxima, which do not depend on the order):

* :func:`add_violated`: violated non-working constraints join the working set;
* :func:`abs_maxima`: the three max-norms of the merit penalty's lower bound.

Cost: O(N (nx + nc + ncs)) each, no allocation.  Compile cost matters here (the kernels
are compiled once per machine, ``cache=True``): each kernel is one function with its
loops written out (no helper functions, whose every dtype is another compile).  The MPC
shift's row moves and the line search's trial point stay in NumPy, written into the
workspace's buffers: kernels for them saved ~5 us per shift or trial and took ~0.6 s
each to compile (measured, see the report of issue 18).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["add_violated", "abs_maxima"]


@_njit
def add_violated(C, Wc, Cb, Wb, tol):
    """``Wc |= C > tol``; ``Wb |= C̄ > tol`` on nodes 1..N (node 0 is fixed by x(0)), in place.

    Parameters
    ----------
    C, Wc
        Mixed-constraint values (N, nc) and their working set (bool, updated).
    Cb, Wb
        State-constraint values (N+1, ncs) and their working set (bool, updated).
    tol
        Violation threshold.
    """
    if Wc.shape != C.shape or Wb.shape != Cb.shape:
        raise ValueError("add_violated: the working sets' shapes do not match the values")
    for k in range(C.shape[0]):
        for i in range(C.shape[1]):
            if C[k, i] > tol:
                Wc[k, i] = True
    for k in range(1, Cb.shape[0]):
        for i in range(Cb.shape[1]):
            if Cb[k, i] > tol:
                Wb[k, i] = True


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
    if dlam.shape != lam.shape:
        raise ValueError("abs_maxima: lam and dlam differ in shape")
    # a NaN entry makes the maximum NaN and keeps it (NumPy's max): ``not v <= m`` is
    # true for v > m and for a NaN v, and a NaN m is never replaced
    a = 0.0
    for k in range(lam.shape[0]):
        for i in range(lam.shape[1]):
            v = abs(lam[k, i] + dlam[k, i])
            if not v <= a and not np.isnan(a):
                a = v
    b = 0.0
    for k in range(dmu.shape[0]):
        for i in range(dmu.shape[1]):
            v = abs(dmu[k, i])
            if not v <= b and not np.isnan(b):
                b = v
    c = 0.0
    for k in range(dmub.shape[0]):
        for i in range(dmub.shape[1]):
            v = abs(dmub[k, i])
            if not v <= c and not np.isnan(c):
                c = v
    return a, b, c
