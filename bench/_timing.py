"""Shared timing helper of the benchmark modules."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

#: a call slower than this is timed once (its first run) instead of ``repeats`` times
SLOW_CALL_S = 5.0


def time_call(fn: Callable[[], object], repeats: int) -> tuple[float, float, object]:
    """``(median, p95, result)`` of ``repeats`` timed calls after one warm-up call.

    A warm-up slower than :data:`SLOW_CALL_S` is reported alone (slow peers are not
    rerun)."""
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    if first > SLOW_CALL_S:
        return first, first, out
    ts = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), float(np.percentile(ts, 95)), out


def fastest(fn: Callable[[], object], n: int) -> float:
    """The shortest of ``n`` timed calls of ``fn``, in seconds (a per-call cost without the
    machine's noise; ``fn`` must not change what the next call does)."""
    best = np.inf
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)
