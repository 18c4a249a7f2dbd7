"""Verification at scale: many closed loops of a controller design, one report.

``verify(design, plant, disturbance, trials, steps, x0=..., seed=..., batch_size=...,
backend="local" | "dask", scheduler=None)`` returns a :class:`VerificationReport`
(violations, worst margins, time to reach the target set, failing disturbance sequences
for :func:`replay`).  Local runs are vectorised batches; the optional ``dask`` extra
(``pip install "robustsets[dask]"``, i.e. ``dask[distributed]``) runs the same batches
on a ``dask.distributed`` cluster with the same result for the same seed.
:func:`verify_problem` runs a ``"verify"`` problem file (``robustsets verify FILE``).
"""

from __future__ import annotations

from .core import (
    BACKENDS,
    Failure,
    VerificationReport,
    batch_seeds,
    load_report,
    replay,
    verify,
)
from .problem import GENERATORS, verify_problem

__all__ = ["verify", "VerificationReport", "Failure", "replay", "load_report", "batch_seeds",
           "BACKENDS", "verify_problem", "GENERATORS"]
