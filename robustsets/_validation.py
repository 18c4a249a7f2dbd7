"""Input validation shared by every public entry point.

Each helper names the argument it checks, so that messages read, e.g.,
``"A must be a 2-D array of shape (m, 3); got shape (4,)"``.  NaN and inf in data are
errors, never sets.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import DimensionMismatchError, InvalidInputError

__all__ = ["as_matrix", "as_vector", "as_points", "as_square", "check_dims"]


def _to_float_array(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric array data; {exc}") from None
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or inf; sets are described by finite data")
    return arr


def as_matrix(name: str, value: Any, *, rows: int | None = None, cols: int | None = None,
              allow_empty_rows: bool = True) -> np.ndarray:
    """Return ``value`` as a finite float array of shape (rows, cols) or raise."""
    arr = _to_float_array(name, value)
    if arr.ndim == 1 and cols is not None and arr.size == 0:
        arr = arr.reshape(0, cols)
    if arr.ndim != 2:
        want = f"({'m' if rows is None else rows}, {'n' if cols is None else cols})"
        raise InvalidInputError(
            f"{name} must be a 2-D array of shape {want}; got shape {arr.shape}")
    if rows is not None and arr.shape[0] != rows:
        raise DimensionMismatchError(f"{name} must have {rows} rows; got shape {arr.shape}")
    if cols is not None and arr.shape[1] != cols:
        raise DimensionMismatchError(f"{name} must have {cols} columns; got shape {arr.shape}")
    if not allow_empty_rows and arr.shape[0] == 0:
        raise InvalidInputError(f"{name} must have at least one row; got shape {arr.shape}")
    return arr


def as_vector(name: str, value: Any, *, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite 1-D float array (of length ``size``) or raise.

    A scalar is accepted when ``size`` is 1 or None.
    """
    arr = _to_float_array(name, value)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise InvalidInputError(f"{name} must be a 1-D array; got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise DimensionMismatchError(f"{name} must have length {size}; got length {arr.shape[0]}")
    return arr


def as_points(name: str, value: Any, dim: int) -> tuple[np.ndarray, bool]:
    """Return ``value`` as a (k, dim) array and whether a single point (dim,) was given."""
    arr = _to_float_array(name, value)
    if arr.ndim == 0 and dim == 1:
        return arr.reshape(1, 1), True
    if arr.ndim == 1:
        if arr.shape[0] != dim:
            raise DimensionMismatchError(
                f"{name} must have length {dim} (the set's dimension); got length {arr.shape[0]}")
        return arr.reshape(1, dim), True
    if arr.ndim == 2:
        if arr.shape[1] != dim:
            raise DimensionMismatchError(
                f"{name} must have {dim} columns (the set's dimension); got shape {arr.shape}")
        return arr, False
    raise InvalidInputError(f"{name} must be a point (n,) or a batch (k, n); got shape {arr.shape}")


def as_square(name: str, value: Any, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite square matrix (of order ``size``) or raise."""
    arr = as_matrix(name, value)
    if arr.shape[0] != arr.shape[1]:
        raise DimensionMismatchError(f"{name} must be square; got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise DimensionMismatchError(f"{name} must have shape ({size}, {size}); got {arr.shape}")
    return arr


def check_dims(operation: str, first: tuple[str, int], second: tuple[str, int]) -> None:
    """Raise DimensionMismatchError unless two named dimensions agree."""
    (n1, d1), (n2, d2) = first, second
    if d1 != d2:
        raise DimensionMismatchError(
            f"{operation} requires sets of the same dimension; {n1} has dimension {d1} "
            f"but {n2} has dimension {d2}")
