"""Drawing polytopes with matplotlib (imported only inside these functions).

``plot(P, ax=None, **style)`` draws a 1-D, 2-D or 3-D set on ``ax`` and returns the
created artists; it never calls ``show()``.  Lower-dimensional sets are drawn as what
they are: a point as a marker, a segment as a line, a flat polygon in 3-D as a polygon.
3-D sets are shaded surfaces (``Poly3DCollection`` of the facets).

Unbounded sets are clipped to a view box before drawing: the box of ``view`` if given
(``(lower, upper)`` arrays), otherwise the bounding box of the set's vertices enlarged
by ``VIEW_MARGIN`` (default 1 unit, or the vertices' extent if larger) in every
coordinate; the drawn region is ``P ∩ box``, so edges on the box are artefacts of the
clipping, not facets of P.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import InvalidInputError
from .polytope import Polytope

__all__ = ["plot", "plot_sets", "VIEW_MARGIN", "DEFAULT_EDGECOLOR"]

#: margin added around the vertices when an unbounded set is clipped (see module doc)
VIEW_MARGIN = 1.0

#: edge colour of filled sets when neither ``color`` nor ``edgecolor`` is given
DEFAULT_EDGECOLOR = "black"


def _clip(P: Polytope, view: Any) -> Polytope:
    if P.is_bounded:
        return P
    n = P.dim
    if view is not None:
        lo, hi = (np.asarray(v, dtype=float).reshape(n) for v in view)
    else:
        V, _ = P.generators
        if V.shape[0] == 0:
            V = P.interior_point()[None, :]
        lo, hi = V.min(axis=0), V.max(axis=0)
        pad = max(VIEW_MARGIN, float(np.max(hi - lo)))
        lo, hi = lo - pad, hi + pad
    return P & Polytope.box(lo, hi)


def _ordered_polygon(V: np.ndarray, normal: np.ndarray | None = None) -> np.ndarray:
    """Vertices of a convex polygon (2-D or planar in 3-D) in angular order."""
    c = V.mean(axis=0)
    if V.shape[1] == 2:
        ang = np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0])
        return V[np.argsort(ang)]
    X = V - c
    _, _, vt = np.linalg.svd(X, full_matrices=False)
    u, w = vt[0], vt[1]
    ang = np.arctan2(X @ w, X @ u)
    return V[np.argsort(ang)]


def _split_colors(style: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The keywords of a filled artist and of a line artist for the same ``style``.

    ``color`` means what it means in matplotlib, face and edge: it becomes the default
    ``facecolor`` and ``edgecolor`` of a filled set (explicit ones win) and the colour of
    a line or marker, so matplotlib never sees ``color`` beside ``facecolor``/``edgecolor``
    (which it warns about).  Without both, the edge is :data:`DEFAULT_EDGECOLOR`.
    """
    st = dict(style)
    color = st.pop("color", None)
    fill = dict(st)
    if color is not None:
        fill.setdefault("facecolor", color)
        fill.setdefault("edgecolor", color)
    fill.setdefault("alpha", 0.5)
    fill.setdefault("edgecolor", DEFAULT_EDGECOLOR)
    line = {k: v for k, v in st.items() if k not in ("facecolor", "edgecolor", "hatch",
                                                       "fill")}
    line_color = color if color is not None else st.get("edgecolor", st.get("facecolor"))
    if line_color is not None:
        line["color"] = line_color
    return fill, line


def plot(P: Polytope, ax: Any = None, *, view: Any = None, **style: Any) -> list:
    """Draw ``P`` (dimension 1, 2 or 3) on ``ax``.

    Parameters
    ----------
    P : Polytope
        The set, of dimension 1, 2 or 3.
    ax : matplotlib Axes, optional
        Where to draw (a 3-D Axes for 3-D sets); ``plt.gca()`` (or a new 3-D subplot of
        the current figure) when None.
    view : (lower, upper) pair of arrays, optional
        Clipping box for unbounded sets (see the module docstring).
    **style
        Matplotlib keywords (``color``, ``facecolor``, ``edgecolor``, ``alpha``,
        ``label``, ``linewidth``, ...) for the patch, line or collection.  ``color`` sets
        face and edge of a filled set, as in matplotlib (an explicit ``facecolor`` or
        ``edgecolor`` wins); filled sets default to ``alpha=0.5`` and a black edge.

    Returns
    -------
    list
        The created artists (``[]`` for the empty set).

    Raises
    ------
    InvalidInputError
        If ``P`` is not a Polytope or its dimension is not 1, 2 or 3.

    Notes
    -----
    A set is drawn as what it is: a point as a marker, a segment as a line, a polygon as
    a patch, a 3-D polytope as its facets (``Poly3DCollection``), a flat polygon in 3-D as
    one polygon; 1-D sets lie on the x-axis (an interval as a thick segment at y = 0).
    Unbounded sets are drawn as ``P ∩ box``.  Cost: one vertex enumeration of the
    (clipped) set, and for 3-D polytopes one pass over the facets (H-representation) to
    collect the vertices of each.  Never calls ``show()``.
    """
    if not isinstance(P, Polytope):
        raise InvalidInputError(f"plot: P must be a Polytope; got {type(P).__name__}")
    if P.dim not in (1, 2, 3):
        raise InvalidInputError(f"plot: only sets of dimension 1, 2 or 3 can be drawn; "
                                f"got dimension {P.dim} (project first)")
    import matplotlib.pyplot as plt
    if P.is_empty:
        return []
    S = _clip(P, view)
    if S.is_empty:
        return []
    V = S.vertices
    r = S.affine_dim
    if ax is None:
        if P.dim == 3:
            fig = plt.gcf()
            ax = fig.add_subplot(projection="3d")
        else:
            ax = plt.gca()
    fill_style, line_style = _split_colors(style)
    if P.dim == 1:
        xs = np.sort(V[:, 0])
        if r == 0:
            return ax.plot(xs, [0.0], marker="o", linestyle="none", **line_style)
        line_style.setdefault("linewidth", 3.0)
        return ax.plot([xs[0], xs[-1]], [0.0, 0.0], **line_style)
    if r == 0:
        return ax.plot(*V.T, marker="o", linestyle="none", **line_style)
    if r == 1:
        ends = V[[int(np.argmin(V @ (V[-1] - V[0]))), int(np.argmax(V @ (V[-1] - V[0])))]]
        return ax.plot(*ends.T, **line_style)
    if P.dim == 2:
        from matplotlib.patches import Polygon
        patch = Polygon(_ordered_polygon(V), closed=True, **fill_style)
        ax.add_patch(patch)
        ax.update_datalim(V)
        ax.autoscale_view()
        return [patch]
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    faces = []
    if r == 2:
        faces.append(_ordered_polygon(V))
    else:
        A, b = S.A, S.b
        scale = 1.0 + float(np.max(np.abs(b)))
        for a, beta in zip(A, b, strict=True):
            F = V[np.abs(V @ a - beta) <= S.tolerance.lp_residual * scale]
            if F.shape[0] >= 3:
                faces.append(_ordered_polygon(F))
    coll = Poly3DCollection(faces, **fill_style)
    # autolim=False: matplotlib 3.11 autoscales over the collection's face array, whose
    # padding for faces with fewer vertices is uninitialised memory (limits of 1e7, inf
    # or NaN); the limits are set from the vertices below instead
    ax.add_collection3d(coll, autolim=False)
    lo, hi = V.min(axis=0), V.max(axis=0)
    if hasattr(ax, "auto_scale_xyz"):
        ax.auto_scale_xyz([lo[0], hi[0]], [lo[1], hi[1]], [lo[2], hi[2]], had_data=True)
    return [coll]


def plot_sets(sets: Any, ax: Any = None, *, view: Any = None, labels: Any = None,
              colors: Any = None, **style: Any) -> list:
    """Draw many sets with a shared style.

    Parameters
    ----------
    sets : sequence of Polytope
        The sets, of one dimension (1, 2 or 3).
    ax : matplotlib Axes, optional
        Where to draw; as in :func:`plot` when None.
    view : (lower, upper) pair of arrays, optional
        Clipping box for unbounded sets.
    labels : sequence of str, optional
        One legend label per set.
    colors : sequence of colours, optional
        One face colour per set (default matplotlib's colour cycle); lines and points
        take it as their colour.
    **style
        Keywords shared by every set (see :func:`plot`).

    Returns
    -------
    list
        The artists of all sets, concatenated in the order of ``sets``.

    Raises
    ------
    InvalidInputError
        If a set cannot be drawn (see :func:`plot`).

    Notes
    -----
    Calls :func:`plot` once per set: one vertex enumeration each.
    """
    import matplotlib.pyplot as plt
    sets = list(sets)
    if not sets:
        return []
    dim = sets[0].dim if isinstance(sets[0], Polytope) else None
    if ax is None:
        ax = plt.figure().add_subplot(projection="3d") if dim == 3 else plt.gca()
    cycle = plt.rcParams["axes.prop_cycle"].by_key().get("color", ["C0"])
    out: list = []
    for i, S in enumerate(sets):
        st = dict(style)
        c = colors[i] if colors is not None else cycle[i % len(cycle)]
        if S.dim >= 2 and (S.is_empty or S.affine_dim >= 2):
            st.setdefault("facecolor", c)
        else:
            st.setdefault("color", c)
        if labels is not None:
            st["label"] = labels[i]
        out.extend(plot(S, ax=ax, view=view, **st))
    return out
