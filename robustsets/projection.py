"""Projection of polyhedra onto coordinate subspaces.

``project(P, dims, method)`` returns ``{x_dims : x ∈ P}`` in the coordinates listed in
``dims`` (in that order).  Methods:

``"vertex"``
    Project the vertices and take their hull.  Needs a bounded P; cost of one vertex
    enumeration plus one hull in the target space.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import DimensionMismatchError, InvalidInputError, UnboundedSetError
from .polytope import Polytope

__all__ = ["project", "METHODS"]

METHODS = ("auto", "vertex")


def _check_dims(P: Polytope, dims: Any) -> np.ndarray:
    try:
        d = np.asarray(list(dims), dtype=int).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError("project: dims must be a sequence of coordinate indices") from None
    if d.size == 0:
        raise InvalidInputError("project: dims must not be empty")
    if np.any(d < 0) or np.any(d >= P.dim):
        raise DimensionMismatchError(
            f"project: dims must lie in 0..{P.dim - 1} for a set of dimension {P.dim}; got {d}")
    if np.unique(d).size != d.size:
        raise InvalidInputError(f"project: dims contains repeated indices: {d}")
    return d


def project(P: Polytope, dims: Any, method: str = "auto") -> Polytope:
    """Projection of P onto the coordinates ``dims``; see the module docstring."""
    d = _check_dims(P, dims)
    if method not in METHODS:
        raise InvalidInputError(f"project: method must be one of {METHODS}; got {method!r}")
    if P.is_empty:
        return Polytope.empty(d.size)
    if not P.is_bounded:
        raise UnboundedSetError("project: unbounded polyhedra are not supported by 'vertex'")
    return Polytope.from_vrep(P.vertices[:, d], tol=P.tol)
