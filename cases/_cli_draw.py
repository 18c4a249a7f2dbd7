"""The pictures of the command line: figures, set layers, axis labels (cases.cli)."""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from robustsets import Polytope, ProjectedPolytope, Zonotope

from .problems import AnySet


def keep_coordinates(S: AnySet, dims: Sequence[int]) -> AnySet:
    """The set of the points ``(x_{d_1}, ..., x_{d_k})`` of S, each type its cheap way.

    A Polytope is projected (:meth:`Polytope.project`: the shadow-vertex walk for two
    coordinates of H-data); a Zonotope is mapped by the selection matrix (its generator
    rows, exact); a ProjectedPolytope keeps the coordinates of its lifted polyhedron
    (no LP, still implicit).  ``dims`` are 0-based and valid (checked by the caller).
    """
    d = [int(i) for i in dims]
    if d == list(range(S.dim)):
        return S
    if isinstance(S, Zonotope):
        return S.linear_map(np.eye(S.dim)[d])
    if isinstance(S, ProjectedPolytope):
        return ProjectedPolytope(S.lifted, [S.keep[i] for i in d], tolerance=S.tolerance)
    return S.project(d)


def drawable(S: AnySet) -> Polytope:
    """The explicit polytope drawn for a set of dimension 1 to 3.

    A Polytope as it is; a Zonotope through its vertices (the angular walk in 2-D);
    a ProjectedPolytope through :meth:`ProjectedPolytope.to_polytope` (in 2-D the
    shadow-vertex walk over its lifted rows).  This is where a picture needs the
    explicit set, and the only place.
    """
    if isinstance(S, Zonotope):
        return Polytope.from_vrep(S.vertices, tolerance=S.tolerance)
    if isinstance(S, ProjectedPolytope):
        return S.to_polytope()
    return S


def has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def interactive_backend() -> bool:
    """Whether pyplot picked a backend that can open a window (it falls back to Agg)."""
    import matplotlib.pyplot as plt
    return plt.get_backend().lower() not in ("agg", "pdf", "ps", "svg", "pgf", "cairo",
                                              "template")


def new_figure(ndim: int) -> tuple[Any, Any]:
    """A figure (not registered with pyplot) and axes suited to ``ndim`` (1..3)."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(6.0, 5.0) if ndim > 1 else (6.0, 2.4), layout="constrained")
    ax = fig.add_subplot(projection="3d") if ndim == 3 else fig.add_subplot()
    return fig, ax


def plot_sets(ax: Any, sets: Sequence[tuple[Polytope, str, dict]], ndim: int) -> None:
    """Draw the sets, larger ones first (so that none hides a smaller one); colours and
    legend entries follow the given order."""
    import matplotlib as mpl
    cycle = mpl.rcParams["axes.prop_cycle"].by_key().get("color", ["C0", "C1", "C2"])

    def size(P: Polytope) -> float:
        return float(P.volume()) if P.is_fulldim else 0.0

    handles: dict[int, Any] = {}
    if ndim == 3:
        ax.set_autoscale_on(False)   # limits are set below (see the 3-D note)
    for i in sorted(range(len(sets)), key=lambda j: -size(sets[j][0])):
        P, label, style = sets[i]
        st = {"label": label, **style}
        color = st.pop("color", cycle[i % len(cycle)])
        solid = P.dim >= 2 and P.affine_dim >= 2   # a patch: colour its face, keep edges
        st.setdefault("facecolor" if solid else "color", color)
        with np.errstate(over="ignore", invalid="ignore"):   # see the 3-D note below
            artists = P.plot(ax=ax, **st)
        if artists:
            handles[i] = artists[0]
    if ndim == 3 and handles:
        # matplotlib 3.11's add_collection3d autoscales over Poly3DCollection._faces,
        # whose padding for faces with fewer vertices is np.empty memory: limits of 1e7
        # or inf (and a singular projection at savefig) for polytopes whose facets have
        # different vertex counts (the limit setter may even raise on a NaN).
        # robustsets.plotting adds its collections with autolim=False; the limits of the
        # whole picture are set here from the drawn vertices, with a margin.
        V = np.vstack([sets[i][0].vertices for i in handles])
        lo, hi = V.min(axis=0), V.max(axis=0)
        pad = 0.05 * np.maximum(hi - lo, np.max(hi - lo))
        ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
        ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
        ax.set_zlim(lo[2] - pad[2], hi[2] + pad[2])
    if ndim == 1:
        ax.set_yticks([])
    order = [i for i in range(len(sets)) if i in handles and sets[i][1]]
    if order:
        with np.errstate(over="ignore", invalid="ignore"):   # projects the 3-D padding
            ax.legend([handles[i] for i in order], [sets[i][1] for i in order], loc="best",
                      fontsize="small")


def save_figure(fig: Any, path: Any, dpi: int) -> None:
    """``fig.savefig(path, dpi=dpi)``, without the overflow warnings that matplotlib 3.11
    emits while projecting the uninitialised padding of 3-D face arrays (masked, not
    drawn; see :func:`plot_sets`)."""
    with np.errstate(over="ignore", invalid="ignore"):
        fig.savefig(path, dpi=dpi)


def axis_labels(ax: Any, dims: Sequence[int]) -> None:
    """Label the axes x1, x2, x3 (as the documentation names coordinates)."""
    ax.set_xlabel(f"x{dims[0] + 1}")
    if len(dims) > 1:
        ax.set_ylabel(f"x{dims[1] + 1}")
    if len(dims) > 2:
        ax.set_zlabel(f"x{dims[2] + 1}")
