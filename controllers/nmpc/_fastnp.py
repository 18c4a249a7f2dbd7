"""Call-overhead-free aliases of NumPy routines used in the per-iteration hot paths.

``einsum`` is NumPy's C kernel ``c_einsum`` when it is available: ``np.einsum`` with the
default ``optimize=False`` forwards its operands to exactly this function, so the
results are identical; the alias only skips the Python wrapper (~1 us per call, tens of
calls per MPC step).  On a NumPy without it, ``np.einsum`` itself is used.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["einsum"]

einsum: Callable[..., Any]
try:  # NumPy >= 2: numpy._core; 1.x: numpy.core
    from numpy._core.multiarray import c_einsum as einsum
except ImportError:  # pragma: no cover - depends on the NumPy version
    try:
        from numpy.core.multiarray import c_einsum as einsum  # type: ignore[no-redef]
    except ImportError:
        einsum = np.einsum
