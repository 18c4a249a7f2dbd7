"""The set protocol: what every set type of robustsets answers.

:class:`ConvexSet` is a runtime-checkable :class:`typing.Protocol`.  Code that needs only
support functions and membership (constraint tightening, invariance checks, tubes) is
written against it, so it accepts a :class:`~robustsets.polytope.Polytope`, a
:class:`~robustsets.zonotope.Zonotope`, a :class:`~robustsets.projected.ProjectedPolytope`
or any user type with these members::

    isinstance(W, rs.ConvexSet)   # True for Polytope, Zonotope and ProjectedPolytope
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["ConvexSet"]


@runtime_checkable
class ConvexSet(Protocol):
    r"""A closed convex subset of R^n known through its support function.

    Parameters
    ----------
    *args, **kwargs
        None: a Protocol is not instantiated; any class with the members below is a
        ConvexSet.

    Notes
    -----
    Members: ``dim`` (the ambient dimension n); ``support(d)``, the support function
    ``h_S(d) = sup{d·x : x ∈ S}`` for one direction (n,) → float or a batch (k, n) →
    (k,); ``contains(x)`` for a point (n,) → bool or a batch (k, n) → (k,) bools;
    ``bounding_box()`` → ``(lower, upper)``; ``plot(ax=None, **style)`` → artists;
    ``to_dict()`` → a JSON-ready dict that :func:`robustsets.io.from_dict` reads back.
    A Pontryagin difference ``P ⊖ S = {x : a_i·x <= b_i − h_S(a_i)}`` and the tightening
    sums of robust MPC need only ``support``.  ``isinstance`` checks only that the
    members exist (the :class:`typing.Protocol` rule), not their signatures.
    """

    @property
    def dim(self) -> int:
        """Ambient dimension n."""
        ...

    def support(self, d: Any) -> float | np.ndarray:
        """Support function ``h_S(d)``; (n,) → float, (k, n) → (k,) array.

        Parameters
        ----------
        d : array_like
            One direction (n,) or a batch (k, n).

        Returns
        -------
        float or ndarray
            ``sup{d·x : x ∈ S}`` per direction.
        """
        ...

    def contains(self, x: Any) -> bool | np.ndarray:
        """Membership of a point (n,) or each row of a batch (k, n).

        Parameters
        ----------
        x : array_like
            One point (n,) or a batch (k, n).

        Returns
        -------
        bool or ndarray of bool
            One answer per point.
        """
        ...

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Tightest axis-aligned box ``(lower, upper)``.

        Returns
        -------
        tuple of ndarray
            Lower and upper bounds, each (n,).
        """
        ...

    def plot(self, ax: Any = None, **style: Any) -> Any:
        """Draw the set; returns the matplotlib artist(s).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Where to draw.
        **style
            matplotlib keywords.

        Returns
        -------
        list
            The created artists.
        """
        ...

    def to_dict(self) -> dict:
        """JSON-ready dictionary of the set.

        Returns
        -------
        dict
            Readable by :func:`robustsets.io.from_dict`.
        """
        ...
