"""Warm-up of the NMPC benchmarks: compile (or load) every kernel before a timed loop.

A :class:`~controllers.nmpc.model.derivatives.CompiledModel` builds its numba kernels
after ``jit_after`` NumPy evaluations when they were never compiled on this machine (and
at the first evaluation otherwise).  Without a warm-up that compile -- seconds -- can fall
inside a timed MPC step; :func:`warm_kernels` builds them before the clock starts, with
:func:`~controllers.nmpc.compiled.warmup.warm_up`: on a machine where the engine kernels
(plain ``cache=True`` numba functions compiled at their first call) were never compiled,
a child process compiles them meanwhile.  An untimed solve (the benchmarks' off-line
k = 0 solve) then loads them.
"""

from __future__ import annotations

from typing import Any

from controllers.nmpc import compiled
from controllers.nmpc.compiled.warmup import warm_up


def warm_kernels(ocp: Any) -> bool:
    """Build the compiled model kernels of ``ocp`` now, and the engine's in a child
    process when they are not in the disk cache (no-op on the NumPy path).

    Returns True when the model has compiled kernels after the call."""
    if not compiled.enabled():
        return False
    warm_up(ocp)
    kernels = getattr(ocp.model, "kernels", None)  # a CallableModel has none
    return kernels is not None and kernels.mod is not None
