"""A tiny progress bar for long invariant-set iterations (stderr only, opt-in).

The library never prints; ``progress=True`` on an iterative routine draws this bar on
``sys.stderr`` and erases nothing else.  No third-party dependency.
"""

from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar"]


class ProgressBar:
    """``with ProgressBar(total, enabled, label) as bar: bar.update(i, info)``.

    ``total`` is the iteration cap (the bar shows ``i/total``); ``info`` is a short text
    such as the current Hausdorff change.  Disabled bars cost one attribute test.
    """

    def __init__(self, total: int, enabled: bool, label: str, width: int = 30):
        self.total = max(int(total), 1)
        self.enabled = bool(enabled)
        self.label = label
        self.width = width
        self._t0 = time.perf_counter()
        self._last = 0.0

    def __enter__(self) -> ProgressBar:
        return self

    def update(self, i: int, info: str = "") -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < 0.05 and i < self.total:
            return
        self._last = now
        frac = min(i / self.total, 1.0)
        fill = int(round(frac * self.width))
        bar = "#" * fill + "-" * (self.width - fill)
        sys.stderr.write(f"\r{self.label} [{bar}] {i}/{self.total} "
                         f"{now - self._t0:6.2f}s {info}")
        sys.stderr.flush()

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
