"""Compiled (numba) array glue of the SQP loop.

Driven by :mod:`controllers.nmpc.engine.sqp` (with the compiled path on); importing this
module imports numba.  Each kernel does what a handful of small NumPy calls do in the
reference path -- one call instead of six to eight -- with results bitwise those of the
reference (comparisons, and maxima, which do not depend on the order):

* :func:`abs_maxima`: the three max-norms of the merit penalty's lower bound.

(The working-set update of the violated constraints, once a kernel here, is done by
:func:`~controllers.nmpc.compiled.kkt_kernels.kkt_reductions` in the same pass as the
KKT test that follows it: one kernel call and one compile fewer.)

Cost: O(N (nx + nc + ncs)) each, no allocation.  Compile cost matters here (the kernels
are compiled once per machine, ``cache=True``): each kernel is one function with its
loops written out (no helper functions, whose every dtype is another compile).  The MPC
shift's row moves and the line search's trial point stay in NumPy, written into the
workspace's buffers: kernels for them saved ~5 us per shift or trial and took ~0.6 s
each to compile (measured, see the report of issue 18; measured again on the DC/DC
shift, where the kernel call with the layout checks that keep it to one signature took
as long as the slice copies it replaced).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["abs_maxima"]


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
