"""The operator protocol of :class:`~robustsets.zonotope.Zonotope` (a mixin).

``+``, ``-``, ``@``, ``*``, unary ``-``, ``==`` and ``!=``, in closed form on the centre
and the generators where the result is a zonotope: ``Z1 + Z2`` stacks the generators,
``M @ Z`` and ``s * Z`` map centre and generators, ``Z ± v`` moves the centre (O(n p)
each, exact, nothing converted).  A Polytope operand goes through
:meth:`Zonotope.to_polytope <robustsets.zonotope.Zonotope.to_polytope>` (``Z + P`` and
``Z − S`` are polytopes); ``==`` is :meth:`Zonotope.equals
<robustsets.zonotope.Zonotope.equals>`, set equality under the tolerance policy, so
zonotopes are unhashable.  Operands of a wrong type give ``NotImplemented``.

Sibling of :mod:`robustsets._polytope_algebra` (the same protocol for Polytope); the
value type :mod:`robustsets.zonotope` inherits this class, and keeps every public method.
"""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .errors import InvalidInputError
from .polytope import Polytope
from .validation import as_matrix, as_vector, check_dims

if TYPE_CHECKING:
    from .zonotope import Zonotope

__all__ = ["ZonotopeAlgebra"]


def _is_vector_like(x: Any) -> bool:
    return isinstance(x, (np.ndarray, list, tuple, numbers.Real))


class ZonotopeAlgebra:
    """Operators of the Zonotope value type (its one subclass)."""

    __slots__ = ()

    # ------------------------------------------------------------------ set algebra
    def __add__(self, other: Any) -> Any:
        from .zonotope import Zonotope
        Z = _me(self)
        if isinstance(other, Zonotope):
            check_dims("minkowski_sum", ("Z", Z.dim), ("other", other.dim))
            return Zonotope._trusted(Z._c + other._c, np.hstack([Z._G, other._G]),
                                     Z._tol)
        if isinstance(other, Polytope):
            check_dims("minkowski_sum", ("Z", Z.dim), ("P", other.dim))
            return other + Z.to_polytope()
        if _is_vector_like(other):
            v = as_vector("other", other, size=Z.dim)
            return Zonotope._trusted(Z._c + v, Z._G, Z._tol)
        return NotImplemented

    __radd__ = __add__

    def __sub__(self, other: Any) -> Any:
        from .zonotope import Zonotope
        Z = _me(self)
        if isinstance(other, (Zonotope, Polytope)):
            check_dims("pontryagin_difference", ("Z", Z.dim), ("other", other.dim))
            from .operations import pontryagin_difference
            return pontryagin_difference(Z.to_polytope(), other)
        if _is_vector_like(other):
            v = as_vector("other", other, size=Z.dim)
            return Zonotope._trusted(Z._c - v, Z._G, Z._tol)
        return NotImplemented

    def __rsub__(self, other: Any) -> Any:
        Z = _me(self)
        if isinstance(other, Polytope):
            check_dims("pontryagin_difference", ("P", other.dim), ("Z", Z.dim))
            from .operations import pontryagin_difference
            return pontryagin_difference(other, Z)
        return NotImplemented

    def __rmatmul__(self, M: Any) -> Any:
        from .zonotope import Zonotope
        Z = _me(self)
        if not _is_vector_like(M) or isinstance(M, numbers.Real):
            return NotImplemented
        M = as_matrix("M", M, cols=Z.dim)
        return Zonotope._trusted(M @ Z._c, M @ Z._G, Z._tol)

    def __matmul__(self, M: Any) -> Any:
        raise TypeError("Z @ M is not defined; use M @ Z for the image {M x : x in Z}")

    def __mul__(self, s: Any) -> Any:
        from .zonotope import Zonotope
        Z = _me(self)
        if isinstance(s, np.ndarray) and s.ndim == 0:
            s = float(s)
        if not isinstance(s, numbers.Real) or isinstance(s, bool):
            return NotImplemented
        s = float(s)
        if not math.isfinite(s):
            raise InvalidInputError(f"scale: s must be finite; got {s}")
        return Zonotope._trusted(s * Z._c, s * Z._G, Z._tol)

    __rmul__ = __mul__

    def __neg__(self) -> Zonotope:
        from .zonotope import Zonotope
        Z = _me(self)
        return Zonotope._trusted(-Z._c, Z._G, Z._tol)

    # ------------------------------------------------------------------ equality
    def __eq__(self, other: object) -> bool:
        from .zonotope import Zonotope
        Z = _me(self)
        if not isinstance(other, (Zonotope, Polytope)):
            return NotImplemented
        return other.dim == Z.dim and Z.equals(other)

    def __ne__(self, other: object) -> bool:
        from .zonotope import Zonotope
        if not isinstance(other, (Zonotope, Polytope)):
            return NotImplemented
        return not self == other


def _me(obj: ZonotopeAlgebra) -> Zonotope:
    """The receiver as the Zonotope it is (the mixin has one subclass)."""
    return cast("Zonotope", obj)
