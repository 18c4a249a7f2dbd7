"""Compiled (numba) array glue of the SQP loop.

Driven by :mod:`controllers.nmpc.engine.sqp` (with the compiled path on); importing this
module imports numba.  Each kernel does what a handful of small NumPy calls do in the
reference path -- one call instead of six to eight -- with results bitwise those of the
reference (comparisons, and maxima, which do not depend on the order):

* :func:`abs_maxima`: the three max-norms of the merit penalty's lower bound.
* :func:`full_step_into`: the line search's first trial point (α = 1) written into a
  workspace buffer: five element-wise sums and two working-set copies in one call (the
  sums are exact IEEE additions, bitwise NumPy's ``np.add``).
* :func:`full_step_merit`: the same trial point and the merit function's two parts there
  in one call: the kernel calls the model's compiled merit function by its address
  (:mod:`.addresses`), so it is compiled once for every model.
* :func:`rollout_merits`: the SQP baseline's MPC start up to its choice -- the rollout,
  the penalty's maxima and the two merit evaluations -- in one call, the model's code
  called by address.
* :func:`zero_off_working_set`: the accepted full step's μ zeroed off the working set in
  place (the values of ``np.where(Wc, mu, 0.0)``).

(The working-set update of the violated constraints, once a kernel here, is done by
:func:`~controllers.nmpc.compiled.kkt_kernels.kkt_reductions` in the same pass as the
KKT test that follows it: one kernel call and one compile fewer.)

Cost: O(N (nx + nc + ncs)) each, no allocation.  Compile cost matters here (the kernels
are compiled once per machine, ``cache=True``): each kernel is one function with its
loops written out (no helper functions, whose every dtype is another compile).  The MPC
shift's row moves stay in NumPy, written into the workspace's buffers: a kernel for them
saved ~5 us per shift and took ~0.6 s to compile (measured, see the report of issue 18;
measured again on the DC/DC shift, where the kernel call with the layout checks that
keep it to one signature took as long as the slice copies it replaced).  The trial point
at α = 1 is a kernel (issue 18): the line search's seven NumPy calls were a fifth
of its glue, and its arrays are the solver's own (C-contiguous float64 and bool by
construction), so the call needs no layout checks; other step lengths stay in NumPy
(:meth:`~controllers.nmpc.engine.iterate.Iterate.advanced_into`), whose ``a + α δa``
is two roundings that a compiled loop might fuse.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import numba as _numba
from .addresses import call_entry

_nb: Any = _numba()
_njit = _nb.njit(cache=True, fastmath=False)

__all__ = ["abs_maxima", "full_step_into", "full_step_merit", "rollout_merits",
           "zero_off_working_set"]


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


@_njit
def full_step_into(x, u, lam, mu, mub, Wc, Wb, dx, du, dlam, dmu, dmub, ox, ou, olam, omu,
                   omub, oWc, oWb):
    """The iterate moved by the full step, written into the ``o*`` buffers.

    Parameters
    ----------
    x, u, lam, mu, mub
        The iterate's states (N+1, nx), inputs (N, nu), co-states (N+1, nx) and
        multipliers (N, nc), (N+1, ncs).
    Wc, Wb
        Its working sets (bool, the multipliers' shapes).
    dx, du, dlam, dmu, dmub
        The step (the shapes of x, u, lam, mu, mub).
    ox, ou, olam, omu, omub, oWc, oWb
        Outputs of the same shapes, sharing no array with the inputs: ``ox = x + dx``,
        ..., ``omub = mub + dmub`` (element-wise, exact IEEE sums as ``np.add``),
        ``oWc = Wc``, ``oWb = Wb`` (copied).

    Returns
    -------
    None
        Raises ValueError when a shape differs.
    """
    if (dx.shape != x.shape or ox.shape != x.shape or lam.shape != x.shape
            or Wc.shape != mu.shape or Wb.shape != mub.shape or du.shape != u.shape
            or ou.shape != u.shape or dlam.shape != lam.shape or olam.shape != lam.shape
            or dmu.shape != mu.shape or omu.shape != mu.shape or dmub.shape != mub.shape
            or omub.shape != mub.shape or oWc.shape != Wc.shape or oWb.shape != Wb.shape):
        raise ValueError("full_step_into: the iterate, step and buffer differ in shape")
    for k in range(x.shape[0]):
        for i in range(x.shape[1]):
            ox[k, i] = x[k, i] + dx[k, i]
            olam[k, i] = lam[k, i] + dlam[k, i]
    for k in range(u.shape[0]):
        for i in range(u.shape[1]):
            ou[k, i] = u[k, i] + du[k, i]
    for k in range(mu.shape[0]):
        for i in range(mu.shape[1]):
            omu[k, i] = mu[k, i] + dmu[k, i]
            oWc[k, i] = Wc[k, i]
    for k in range(mub.shape[0]):
        for i in range(mub.shape[1]):
            omub[k, i] = mub[k, i] + dmub[k, i]
            oWb[k, i] = Wb[k, i]


@_njit
def full_step_merit(merit, x, u, lam, mu, mub, Wc, Wb, dx, du, dlam, dmu, dmub, ox, ou,
                    olam, omu, omub, oWc, oWb, x0, parts):
    """:func:`full_step_into`, then the merit function's two parts at the trial point, by
    the model's merit entry point at the address ``merit`` (:mod:`.addresses`).

    Parameters
    ----------
    merit
        The address of the model's ``merit_entry``
        (``OptimalControlProblem.merit_entry``), int64.
    x, u, lam, mu, mub, Wc, Wb, dx, du, dlam, dmu, dmub, ox, ou, olam, omu, omub, oWc, oWb
        As :func:`full_step_into`.
    x0
        The initial state (nx,).
    parts
        Output (2,): (J, l1 violation) at ``(ox, ou)``, the values of the model's
        ``merit`` driver (bitwise: the same compiled function on the same arrays).

    Returns
    -------
    int
        0, or -1 when the entry point refused the dimensions (``parts`` not written).
        Raises ValueError when a shape differs.
    """
    if (x0.shape[0] != x.shape[1] or ou.shape[0] + 1 != ox.shape[0] or parts.shape[0] != 2
            or not (ox.flags.c_contiguous and ou.flags.c_contiguous
                    and x0.flags.c_contiguous and parts.flags.c_contiguous)):
        raise ValueError("full_step_merit: x0, the trial point or parts has a wrong shape "
                         "or is not C-contiguous")
    full_step_into(x, u, lam, mu, mub, Wc, Wb, dx, du, dlam, dmu, dmub, ox, ou, olam, omu,
                   omub, oWc, oWb)
    return call_entry(merit, (ox.ctypes.data, ou.ctypes.data, x0.ctypes.data, ou.shape[0],
                              ox.shape[1], ou.shape[1], parts.ctypes.data))


@_njit
def rollout_merits(rollout, merit, x0, u, xs, lam, mu, mub, xr, out):
    """The SQP baseline's start (``engine/mpc_start.rollout``) up to its choice: the
    rollout, x(0) = x0 of the kept states, the penalty's maxima and both merits.

    Parameters
    ----------
    rollout, merit
        The addresses of the model's ``rollout_entry`` and ``merit_entry`` (int64).
    x0
        The initial state (nx,).
    u
        The inputs (N, nu).
    xs
        The (shifted) iterate's states (N+1, nx); xs[0] is set to x0.
    lam, mu, mub
        The iterate's co-states (N+1, nx) and multipliers (N, nc), (N+1, ncs).
    xr
        Output (N+1, nx): the rollout x(0) = x0, x(k+1) = f(x(k), u(k)) (the numbers of
        ``OptimalControlProblem.simulate``).
    out
        Output (7,), written only when the rollout is finite: (J, violation) of the
        merit function at (xr, u), then at (xs, u), then max|λ|, max|μ|, max|μ̄|
        (:func:`abs_maxima` of a zero step: the numbers of ``merit_penalty``'s kernel).

    Returns
    -------
    int
        1 when the rollout is finite, else 0.  Raises ValueError on a wrong shape or a
        dimension the model's entry points refuse.
    """
    N = u.shape[0]
    nx = xs.shape[1]
    nu = u.shape[1]
    if (xs.shape[0] != N + 1 or xr.shape[0] != N + 1 or xr.shape[1] != nx
            or x0.shape[0] != nx or out.shape[0] != 7 or lam.shape != xs.shape
            or not (x0.flags.c_contiguous and u.flags.c_contiguous
                    and xs.flags.c_contiguous and xr.flags.c_contiguous
                    and out.flags.c_contiguous)):
        raise ValueError("rollout_merits: an array has a wrong shape or is not C-contiguous")
    for k in range(N + 1):
        for i in range(nx):
            xr[k, i] = 0.0
    if call_entry(rollout, (x0.ctypes.data, u.ctypes.data, xr.ctypes.data, N, nx,
                            nu)) != 0:
        raise ValueError("rollout_merits: the model's rollout entry point refused the "
                         "dimensions")
    for i in range(nx):
        xs[0, i] = x0[i]
    for k in range(N + 1):
        for i in range(nx):
            if not np.isfinite(xr[k, i]):
                return 0
    a, b, c = abs_maxima(np.zeros(lam.shape), lam, mu, mub)
    parts = np.empty(2)
    for n, x in enumerate((xr, xs)):
        if call_entry(merit, (x.ctypes.data, u.ctypes.data, x0.ctypes.data, N, nx, nu,
                              parts.ctypes.data)) != 0:
            raise ValueError("rollout_merits: the model's merit entry point refused the "
                             "dimensions")
        out[2 * n] = parts[0]
        out[2 * n + 1] = parts[1]
    out[4] = a
    out[5] = b
    out[6] = c
    return 1


@_njit
def zero_off_working_set(mu, Wc):
    """``mu[~Wc] = 0`` in place: the values of ``np.where(Wc, mu, 0.0)``.

    Parameters
    ----------
    mu
        Multipliers (N, nc), overwritten.
    Wc
        The working set (bool, the shape of ``mu``).

    Returns
    -------
    None
        Raises ValueError when the shapes differ.
    """
    if Wc.shape != mu.shape:
        raise ValueError("zero_off_working_set: mu and Wc differ in shape")
    for k in range(mu.shape[0]):
        for i in range(mu.shape[1]):
            if not Wc[k, i]:
                mu[k, i] = 0.0
