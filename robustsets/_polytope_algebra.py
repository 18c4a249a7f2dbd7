"""The operator protocol of :class:`~robustsets.polytope.Polytope` (a mixin).

``+``, ``-``, ``@``, ``*``, ``&``, ``<=``, ``>=``, ``==`` and the methods that only
dispatch to :mod:`robustsets.operations`, :mod:`robustsets.projection`,
:mod:`robustsets.plotting` and :mod:`robustsets.io`.  Operands of a wrong type give
``NotImplemented`` (Python then raises TypeError, or lets the other operand's reflected
method decide — a Zonotope's ``__radd__`` for ``P + Z``); ``==`` is set equality under
the tolerance policy, so sets are unhashable.
"""

from __future__ import annotations

import numbers
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .tolerance import Tolerance
from .validation import as_vector, tolerance_argument

if TYPE_CHECKING:
    from .polytope import Polytope

__all__ = ["PolytopeAlgebra"]


class PolytopeAlgebra:
    """Operators and dispatching methods shared by the Polytope value type."""

    __slots__ = ()

    # set equality is __eq__: sets are not hashable
    __hash__ = None  # type: ignore[assignment]

    @property
    def dim(self) -> int:
        """Ambient dimension n (defined by the subclass)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ set algebra
    def _vector_operand(self, other: Any) -> np.ndarray | None:
        """``other`` as a translation vector (n,), or None when it is not numeric data."""
        if not _is_numeric(other):
            return None
        return as_vector("v", other, size=self.dim)

    def __add__(self, other: Any) -> Polytope:
        from . import operations
        if isinstance(other, PolytopeAlgebra):
            return operations.minkowski_sum(_me(self), _me(other))
        v = self._vector_operand(other)
        if v is None:
            return NotImplemented  # another set type (its __radd__ decides) or bad type
        return operations.translate(_me(self), v)

    __radd__ = __add__

    def __sub__(self, other: Any) -> Polytope:
        from . import operations
        if isinstance(other, PolytopeAlgebra) or _is_set(other):
            return operations.pontryagin_difference(_me(self), other)
        v = self._vector_operand(other)
        if v is None:
            return NotImplemented
        return operations.translate(_me(self), -v)

    def __rmatmul__(self, M: Any) -> Polytope:
        from . import operations
        if not _is_numeric(M):
            return NotImplemented
        return operations.linear_map(M, _me(self))

    def __matmul__(self, M: Any) -> Polytope:
        raise TypeError("P @ M is not defined; use M @ P for the image {M x : x in P} "
                        "or P.preimage(M) for {x : M x in P}")

    def __mul__(self, s: Any) -> Polytope:
        from . import operations
        if isinstance(s, numbers.Real) or (
                isinstance(s, np.ndarray) and s.ndim == 0 and s.dtype.kind in "biuf"):
            return operations.scale(_me(self), s)
        return NotImplemented

    __rmul__ = __mul__

    def __neg__(self) -> Polytope:
        return self * -1.0

    def __and__(self, other: Any) -> Polytope:
        from . import operations
        if not isinstance(other, PolytopeAlgebra):
            return NotImplemented
        return operations.intersection(_me(self), _me(other))

    def __le__(self, other: Any) -> bool:
        from . import operations
        if not isinstance(other, PolytopeAlgebra):
            return NotImplemented
        return operations.is_subset(_me(self), _me(other))

    def __ge__(self, other: Any) -> bool:
        from . import operations
        if not isinstance(other, PolytopeAlgebra):
            return NotImplemented
        return operations.is_subset(_me(other), _me(self))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PolytopeAlgebra):
            return NotImplemented
        if other.dim != self.dim:
            return False
        return self.equals(_me(other))

    def equals(self, other: Polytope, *, tolerance: Tolerance | None = None,
               tol: Tolerance | None = None) -> bool:
        """Set equality ``P = Q`` within the policy's ``equality`` margin (``P == Q``).

        Parameters
        ----------
        other : Polytope
            The set Q (same dimension).
        tolerance : Tolerance, optional
            Policy for this call (default: P's).
        tol : Tolerance, optional
            Deprecated spelling of ``tolerance``.

        Returns
        -------
        bool
            Whether each set lies in the other enlarged by the margin.

        Raises
        ------
        DimensionMismatchError
            When the dimensions differ.

        Notes
        -----
        Mutual containment, :func:`robustsets.operations.equals`: one support
        evaluation of each set per inequality of the other (LPs on H-data).
        """
        from . import operations
        t = tolerance_argument("Polytope.equals", tolerance, tol=tol)
        return operations.equals(_me(self), other, tolerance=t)

    def preimage(self, M: Any, c: Any = None) -> Polytope:
        """The preimage ``{x : M x + c ∈ P}``.

        Parameters
        ----------
        M : array_like
            Matrix (n, n'), n = dim P; any n', no inverse is formed.
        c : array_like, optional
            Offset (n,).

        Returns
        -------
        Polytope
            A set in R^n' known by inequalities.

        Notes
        -----
        ``A M x <= b − A c`` from P's stored inequalities, O(m n n'); see
        :func:`robustsets.operations.preimage`.
        """
        from . import operations
        return operations.preimage(_me(self), M, c)

    def affine_map(self, M: Any, c: Any = None) -> Polytope:
        """The image ``{M x + c : x ∈ P}``.

        Parameters
        ----------
        M : array_like
            Matrix (k, n).
        c : array_like, optional
            Offset (k,).

        Returns
        -------
        Polytope
            The image.

        Notes
        -----
        See :func:`robustsets.operations.linear_map` for the methods and their cost.
        """
        from . import operations
        return operations.affine_map(_me(self), M, c)

    def project(self, dims: Any, method: str = "auto") -> Polytope:
        """Projection onto the coordinates ``dims``.

        Parameters
        ----------
        dims : sequence of int
            Coordinates kept, in this order.
        method : str, optional
            ``"auto"``, ``"fourier-motzkin"``, ``"lp"`` or ``"vertex"``.

        Returns
        -------
        Polytope
            ``{x_dims : x ∈ P}``.

        Notes
        -----
        See :mod:`robustsets.projection` for the methods and their cost.
        """
        from . import projection
        return projection.project(_me(self), dims, method=method)

    def plot(self, ax: Any = None, **style: Any) -> Any:
        """Draw the set (see :func:`robustsets.plotting.plot`).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Target axes (a new figure's when None).
        **style
            Matplotlib style keywords.

        Returns
        -------
        object
            The matplotlib artist(s).

        Notes
        -----
        Needs the vertices (vertex enumeration of an H-set, in 1 to 3 dimensions).
        """
        from . import plotting
        return plotting.plot(_me(self), ax=ax, **style)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (see :mod:`robustsets.io`).

        Returns
        -------
        dict
            The representations at hand, no conversion.
        """
        from . import io
        return io.to_dict(_me(self))

    @classmethod
    def from_dict(cls, d: dict) -> Polytope:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            A dictionary written by :meth:`to_dict`.

        Returns
        -------
        Polytope
            The set.

        Raises
        ------
        FileFormatError
            Naming the malformed field.
        """
        from . import io
        return io.polytope_from_dict(d)


def _me(obj: PolytopeAlgebra) -> Polytope:
    """The receiver as the Polytope it is (the mixin has one subclass)."""
    return cast("Polytope", obj)


def _is_set(obj: Any) -> bool:
    """Whether ``obj`` is a set type of the protocol (has ``dim`` and ``support``)."""
    return not isinstance(obj, np.ndarray) and hasattr(obj, "dim") and hasattr(obj, "support")


def _is_numeric(obj: Any) -> bool:
    """Whether ``obj`` is numeric array data (numbers, lists of numbers, arrays)."""
    if obj is None or isinstance(obj, (str, bytes)) or _is_set(obj):
        return False
    try:
        return np.asarray(obj).dtype.kind in "biuf"
    except (TypeError, ValueError):
        return False
