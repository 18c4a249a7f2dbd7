"""Warm-up of the NMPC benchmarks: compile (or load) every kernel before a timed loop.

A :class:`~controllers.nmpc.model.derivatives.CompiledModel` builds its numba kernels
after ``jit_after`` NumPy evaluations when they were never compiled on this machine (and
at the first evaluation otherwise).  Without a warm-up that compile -- seconds -- can fall
inside a timed MPC step; :func:`warm_kernels` builds them before the clock starts.  The
recursion kernels are plain ``cache=True`` numba functions compiled at their first call;
an untimed solve (the benchmarks' off-line k = 0 solve) compiles or loads them.
"""

from __future__ import annotations

from typing import Any

from controllers.nmpc import compiled


def warm_kernels(ocp: Any) -> bool:
    """Build the compiled model kernels of ``ocp`` now (no-op on the NumPy path).

    Returns True when the model has compiled kernels after the call."""
    if not compiled.enabled():
        return False
    kernels = getattr(ocp.model, "kernels", None)  # a CallableModel has none
    if kernels is None:
        return False
    return kernels.build() is not None
