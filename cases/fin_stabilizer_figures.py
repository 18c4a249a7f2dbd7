"""Figures 4.2–4.6 and 5.2 of the dissertation: the fin-stabilizer case.

Two kinds of functions live here:

* ``plot_fig_*`` — pure plotting functions.  They receive plain arrays (vertices of each
  set, trajectories, bounds) and return a matplotlib Figure; they compute no sets.
* generators registered with :func:`cases.figures.register` under the dissertation
  number; each takes its numbers from :mod:`cases.fin_stabilizer` (which caches the set
  computations), draws, and writes ``fig_<n>.png`` and ``fig_<n>.json``.

All figures use the default reading "b" of :class:`cases.fin_stabilizer.FinStabilizer`
(``B_d -> -B_d``, printed K), which reproduces the thesis's simulations.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cases.figures import FigureOutput, register, save_figure
from robustsets.tolerance import resolve

__all__ = [
    "plot_fig_4_2", "plot_fig_4_3", "plot_fig_4_4_4_5", "plot_fig_4_6", "plot_fig_5_2",
    "polygon_order",
]

_SET_STYLE = {
    "X_N": dict(color="tab:gray", ls="--", lw=1.2, fill=False),
    "X_f": dict(color="tab:green", ls="-", lw=1.5, alpha=0.18),
    "X_t": dict(color="tab:orange", ls="-", lw=1.5, alpha=0.25),
    "F_K": dict(color="tab:red", ls="-", lw=1.2, alpha=0.45),
    "R": dict(color="tab:blue", ls="-", lw=1.5, alpha=0.15),
}
_LABELS = {
    "X_N": r"$\mathbb{X}_N$ (4.54)",
    "X_f": r"$\mathbb{X}_f$ (maximal RPI)",
    "X_t": r"$\mathbb{X}_t$ (target)",
    "F_K": r"$F_K$ (mRPI)",
    "R": "region of attraction $R$",
}


def _plt() -> Any:
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo"):
        try:
            matplotlib.use("Agg", force=False)
        except Exception:  # pragma: no cover - backend already in use
            pass
    import matplotlib.pyplot as plt

    return plt


def polygon_order(V: Any) -> np.ndarray:
    """Vertices of a convex polygon in counter-clockwise order.

    Parameters
    ----------
    V
        (k, 2) array, the vertices in any order.

    Returns
    -------
    numpy.ndarray
        The same rows sorted by angle about their mean (``V`` itself when k < 3).

    Notes
    -----
    Cost O(k log k).
    """
    V = np.asarray(V, dtype=float)
    if V.shape[0] < 3:
        return V
    c = V.mean(axis=0)
    ang = np.arctan2(V[:, 1] - c[1], V[:, 0] - c[0])
    return V[np.argsort(ang)]


def _draw_polygon(ax: Any, V: Any, key: str, label: str | None = None) -> None:
    from matplotlib.patches import Polygon

    st = dict(_SET_STYLE[key])
    fill = st.pop("fill", True)
    alpha = st.pop("alpha", 0.2)
    P = polygon_order(V)
    if P.shape[0] < 3:  # degenerate: a segment or point
        ax.plot(P[:, 0], P[:, 1], color=st["color"], lw=st["lw"],
                label=_LABELS[key] if label is None else label)
        return
    if fill:
        ax.add_patch(Polygon(P, closed=True, facecolor=st["color"], alpha=alpha,
                             edgecolor="none"))
    ax.add_patch(Polygon(P, closed=True, fill=False, edgecolor=st["color"], ls=st["ls"],
                         lw=st["lw"], label=_LABELS[key] if label is None else label))


def plot_fig_4_2(sets: dict[str, Any], trajectory: Any, *, x0: Any) -> Any:
    """Fig. 4.2: closed-loop trajectory in the (phi, p) plane with X_N, X_f, X_t, F_K.

    The right panel zooms on the target set.

    Parameters
    ----------
    sets : mapping of "X_N", "X_f", "X_t", "F_K" to (k, 2) vertex arrays.
    trajectory : (T+1, 2) array of states.
    x0 : (2,) initial state.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown; the caller saves or closes it).
    """
    plt = _plt()
    X = np.asarray(trajectory, dtype=float)
    fig, (ax, az) = plt.subplots(1, 2, figsize=(11.5, 5.0),
                                 gridspec_kw=dict(width_ratios=[1.35, 1]))
    for key in ("X_N", "X_f", "X_t", "F_K"):
        if key in sets:
            _draw_polygon(ax, sets[key], key)
            _draw_polygon(az, sets[key], key)
    for a in (ax, az):
        a.plot(X[:, 0], X[:, 1], "-", color="k", lw=1.0, marker=".", ms=3,
               label="closed-loop trajectory")
        a.plot(*np.asarray(x0), "o", color="tab:purple", ms=7, label=r"$x_0 = (0, 0.45)$")
        a.set_xlabel(r"roll angle $\phi$ [rad]")
        a.set_ylabel(r"roll rate $p$ [rad/s]")
        a.grid(True, alpha=0.3)
    ax.autoscale_view()
    ax.set_title("Trajectory from $x_0$ and the sets of the design")
    xt = np.asarray(sets["X_t"])
    lo, hi = xt.min(axis=0), xt.max(axis=0)
    pad = 0.6 * (hi - lo)
    az.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    az.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
    az.set_title("Zoom: target set and mRPI set")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    return fig


def plot_fig_4_3(t: Any, alpha_e: Any, alpha_m: Any, *, alpha_stall: float,
                 alpha_sat: float) -> Any:
    """Fig. 4.3: angle of attack and fin angle against time with their bounds.

    Parameters
    ----------
    t
        (T,) times [s].
    alpha_e, alpha_m
        (T,) angle of attack and fin angle [rad].
    alpha_stall, alpha_sat
        The bounds of (4.47)-(4.48) [rad], drawn as dashed lines.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown; the caller saves or closes it).
    """
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8.0, 5.6), sharex=True)
    a1.plot(t, alpha_e, color="tab:blue", lw=1.3, label=r"angle of attack $\alpha_e$")
    a2.plot(t, alpha_m, color="tab:green", lw=1.3, label=r"fin angle $\alpha_m$")
    for a, bound, name in ((a1, alpha_stall, r"$\pm\alpha_{\mathrm{stall}}$"),
                           (a2, alpha_sat, r"$\pm\alpha_{\mathrm{sat}}$")):
        a.axhline(bound, color="tab:red", ls="--", lw=1.0, label=f"{name} = ±{bound:g} rad")
        a.axhline(-bound, color="tab:red", ls="--", lw=1.0)
        # the legend sits in the band above the bound, clear of the curve and the line
        a.set_ylim(-1.25 * bound, 1.6 * bound)
        a.grid(True, alpha=0.3)
        a.legend(loc="upper center", ncol=2, fontsize=8, frameon=False)
    a1.set_ylabel(r"$\alpha_e$ [rad]")
    a2.set_ylabel(r"$\alpha_m$ [rad]")
    a2.set_xlabel("time [s]")
    a1.set_title("Angle of attack and fin angle, optimization-free controller")
    fig.tight_layout()
    return fig


def plot_fig_4_4_4_5(t: Any, series: dict[str, Any], *, bound: float, quantity: str,
                     unit: str) -> Any:
    """Figs. 4.4/4.5: roll angle or roll rate against time for several controllers.

    Parameters
    ----------
    t
        (T,) times [s].
    series
        Legend label -> (T,) array of the quantity (at most three series).
    bound
        Half-width of the target set in this coordinate (dotted lines).
    quantity, unit
        Name and unit of the quantity, for the axis label and title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown; the caller saves or closes it).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8.0, 4.2))
    styles = [dict(color="tab:blue", lw=1.6), dict(color="tab:red", lw=1.2, ls="--"),
              dict(color="tab:green", lw=1.0, ls=":")]
    for (label, y), st in zip(series.items(), styles, strict=False):
        ax.plot(t, y, label=label, **st)
    ax.axhline(bound, color="tab:orange", ls=":", lw=1.2,
               label=rf"target set $\mathbb{{X}}_t$: ±{bound:g} {unit}")
    ax.axhline(-bound, color="tab:orange", ls=":", lw=1.2)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{quantity} [{unit}]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{quantity.capitalize()} from $x_0 = (0, 0.45)$ under the sinusoidal wave")
    fig.tight_layout()
    return fig


def plot_fig_4_6(sets: dict[str, Any], *, x0: Any) -> Any:
    """Fig. 4.6: region of attraction R with X_N, X_f, X_t and the initial state.

    Parameters
    ----------
    sets
        Mapping of ``"R"``, ``"X_N"``, ``"X_f"``, ``"X_t"`` to (k, 2) vertex arrays.
    x0
        (2,) initial state.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown; the caller saves or closes it).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.0, 5.6))
    for key in ("R", "X_N", "X_f", "X_t"):
        if key in sets:
            _draw_polygon(ax, sets[key], key)
    ax.plot(*np.asarray(x0), "o", color="tab:purple", ms=7, label=r"$x_0 = (0, 0.45)$")
    ax.autoscale_view()
    ax.set_xlabel(r"roll angle $\phi$ [rad]")
    ax.set_ylabel(r"roll rate $p$ [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)     # the corner that R leaves empty
    ax.set_title("Region of attraction of the optimization-free controller (N = 10)")
    fig.tight_layout()
    return fig


def _draw_polytope_3d(ax: Any, V: np.ndarray, color: str, alpha: float, label: str) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
    from scipy.spatial import ConvexHull

    hull = ConvexHull(V)
    # draw each hull triangle without edges, and the edges between non-coplanar facets
    # once (coplanar triangles merge visually into one facet)
    ax.add_collection3d(Poly3DCollection(V[hull.simplices], facecolor=color, alpha=alpha,
                                         edgecolor="none"))
    # scipy's ConvexHull: neighbors[f, i] is the facet opposite vertex i of simplex f,
    # i.e. across the edge made of the other two vertices; keep each edge once (f < g)
    # two triangles lie in one facet when their unit-normal equations agree within the
    # policy's set-equality margin (the same edges as a 1e-10 or 1e-5 threshold on fig 5.2)
    simp, nb, eq = hull.simplices, hull.neighbors, hull.equations
    margin = resolve(None).equality * np.maximum(1.0, np.abs(eq))
    segments = []
    for i in range(3):
        f = np.arange(simp.shape[0])
        g = nb[:, i]
        keep = (f < g) & ~np.all(np.abs(eq[f] - eq[g]) <= margin[f], axis=1)
        ends = simp[keep][:, [j for j in range(3) if j != i]]           # (k, 2)
        segments.append(V[ends])                                         # (k, 2, 3)
    if segments:
        ax.add_collection3d(Line3DCollection(np.concatenate(segments), colors=color,
                                             linewidths=0.35, alpha=0.6))
    ax.plot([], [], color=color, lw=4, alpha=0.6, label=label)


def _math_label(label: str) -> str:
    """A legend label in mathematics: ``"r_w = inf"`` -> ``"$r_w = \\infty$"``."""
    if label.startswith("r_w = "):
        value = label.removeprefix("r_w = ")
        return "$r_w = \\infty$" if value == "inf" else f"$r_w = {value}$"
    return label


def plot_fig_5_2(lifted: dict[str, Any], projected: dict[str, Any]) -> Any:
    r"""Fig. 5.2: MRIA sets in the lifted space :math:`(\phi, p, w(k-1))`, an oblique view,
    and as the dissertation shows them, viewed from above (third axis not shown).

    Parameters
    ----------
    lifted
        Legend label (``"r_w = inf"``, ``"r_w = 0.1"``) -> (k, 3) vertex array of the
        MRIA set in the lifted space.  The first entry is drawn blue, the second red.
    projected
        The same labels -> (k, 2) vertex arrays of the projections onto :math:`(\phi, p)`.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels: the oblique 3-D view and the view from above.

    Notes
    -----
    Seen from above, a convex set in the lifted space shows exactly its projection onto
    the :math:`(\phi, p)` plane, so the right panel draws the projections as polygons
    (crisp edges, plain 2-D axes) rather than a 3-D plot turned to elevation 90°.  Labels
    ``r_w = ...`` become :math:`r_w = \infty` and :math:`r_w = 0.1` in the legends.
    """
    plt = _plt()
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Polygon
    from matplotlib.ticker import MaxNLocator

    colors = ["tab:blue", "tab:red"]
    fig = plt.figure(figsize=(10.0, 4.4))
    a_obl = fig.add_axes((-0.03, 0.0, 0.58, 0.93), projection="3d")
    a_2d = fig.add_axes((0.62, 0.13, 0.37, 0.76))
    for (label, V), c in zip(lifted.items(), colors, strict=False):
        _draw_polytope_3d(a_obl, np.asarray(V, dtype=float), c, 0.25, _math_label(label))
    allv = np.vstack([np.asarray(V, dtype=float) for V in lifted.values()])
    lo, hi = allv.min(axis=0), allv.max(axis=0)
    a_obl.set_xlim(lo[0], hi[0])
    a_obl.set_ylim(lo[1], hi[1])
    a_obl.set_zlim(lo[2], hi[2])
    a_obl.xaxis.set_major_locator(MaxNLocator(4))
    a_obl.yaxis.set_major_locator(MaxNLocator(4))
    a_obl.zaxis.set_major_locator(MaxNLocator(5))
    a_obl.set_xlabel(r"$\phi$ [rad]", labelpad=6)
    a_obl.set_ylabel(r"$p$ [rad/s]", labelpad=6)
    a_obl.set_zlabel(r"$w(k-1)$ (normalized)", labelpad=6)
    a_obl.tick_params(labelsize=8, pad=1)
    a_obl.view_init(elev=22, azim=-60)
    a_obl.set_box_aspect(None, zoom=0.95)
    a_obl.set_title(r"Lifted space $(\phi, p, w(k-1))$, oblique view", fontsize=11)
    a_obl.legend(loc="upper left", bbox_to_anchor=(0.1, 0.93), fontsize=9, frameon=False)
    for (label, V), c in zip(projected.items(), colors, strict=False):
        P = polygon_order(np.asarray(V, dtype=float))
        a_2d.add_patch(Polygon(P, closed=True, facecolor=to_rgba(c, 0.2), edgecolor=c, lw=1.5,
                               label=_math_label(label)))
    a_2d.autoscale_view()
    a_2d.margins(0.05)
    a_2d.xaxis.set_major_locator(MaxNLocator(5))
    a_2d.set_xlabel(r"roll angle $\phi$ [rad]")
    a_2d.set_ylabel(r"roll rate $p$ [rad/s]")
    a_2d.grid(True, alpha=0.3)
    a_2d.legend(loc="upper right", fontsize=9)
    a_2d.set_title("Viewed from above (third axis not shown)", fontsize=11)
    return fig


# ============================================================================ generators


def _fs() -> Any:
    from cases import fin_stabilizer

    return fin_stabilizer


@register("4.2", "Trajectory from [0, 0.45] with X_t, F_K, X_f and X_N")
def gen_4_2(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Fig. 4.2 from the cached chapter-4 design and the optimization-free closed loop.

    Parameters
    ----------
    out_dir
        Folder for ``fig_4_2.png`` and ``fig_4_2.json``.
    quick
        Shorter closed loops and looser set tolerances (the same figure).

    Returns
    -------
    FigureOutput
        The files written and the figure's headline numbers.
    """
    fs = _fs()
    design = fs.chapter4_design(quick=quick)
    loop = fs.chapter4_loops(quick=quick)["optimization-free"]
    sets = design.vertex_dict(("X_N", "X_f", "X_t", "F_K"))
    fig = plot_fig_4_2(sets, loop.x, x0=design.case.x0)
    data = {"case": design.case.as_dict(), "sets": sets, "trajectory": loop.x, "t": loop.t_x}
    headline = {"area_F_K": design.areas["F_K"], "area_X_t": design.areas["X_t"],
                "area_X_f": design.areas["X_f"], "area_X_N": design.areas["X_N"],
                "F_K_inside_X_t": design.F_K_inside_X_t,
                "entry_time_X_t_s": loop.entry_time, "max_abs_alpha_e": loop.max_alpha_e,
                "max_abs_alpha_m": loop.max_alpha_m}
    return save_figure(fig, "4.2", "Trajectory from [0, 0.45] with X_t, F_K, X_f and X_N",
                       out_dir, data, headline)


@register("4.3", "Angle of attack and fin angle with their bounds")
def gen_4_3(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Fig. 4.3: alpha_e and alpha_m of the optimization-free closed loop.

    Parameters
    ----------
    out_dir
        Folder for ``fig_4_3.png`` and ``fig_4_3.json``.
    quick
        Shorter closed loops and looser set tolerances (the same figure).

    Returns
    -------
    FigureOutput
        The files written and the figure's headline numbers.
    """
    fs = _fs()
    case = fs.chapter4_design(quick=quick).case
    loop = fs.chapter4_loops(quick=quick)["optimization-free"]
    fig = plot_fig_4_3(loop.t_u, loop.alpha_e, loop.alpha_m, alpha_stall=case.alpha_stall,
                       alpha_sat=case.alpha_sat)
    data = {"t": loop.t_u, "alpha_e": loop.alpha_e, "alpha_m": loop.alpha_m,
            "alpha_stall": case.alpha_stall, "alpha_sat": case.alpha_sat}
    headline = {"max_abs_alpha_e": loop.max_alpha_e, "max_abs_alpha_m": loop.max_alpha_m,
                "margin_alpha_e": case.alpha_stall - loop.max_alpha_e,
                "margin_alpha_m": case.alpha_sat - loop.max_alpha_m}
    return save_figure(fig, "4.3", "Angle of attack and fin angle with their bounds", out_dir,
                       data, headline)


def _gen_4_4_4_5(out_dir: Path, quick: bool, number: str, index: int) -> FigureOutput:
    fs = _fs()
    loops = fs.chapter4_loops(quick=quick)
    of = loops["optimization-free"]
    mpc = loops["robust-mpc"]
    quantity, unit, bound = (("roll angle", "rad", fs.XT_PHI) if index == 0
                             else ("roll rate", "rad/s", fs.XT_P))
    series = {"optimization-free controller (4.11)–(4.13)": of.x[:, index],
              "robust MPC (tightened constraints, LQR cost)": mpc.x[:, index]}
    fig = plot_fig_4_4_4_5(of.t_x, series, bound=bound, quantity=quantity, unit=unit)
    title = f"{quantity.capitalize()}, optimization-free controller against RobustMPC"
    data: dict[str, Any] = {"t": of.t_x, "optimization_free": of.x[:, index],
                            "robust_mpc": mpc.x[:, index], "target_half_width": bound}
    headline: dict[str, Any] = {
        "entry_time_X_t_s_optimization_free": of.entry_time,
        "time_per_step_s_optimization_free": of.time_per_step,
        "reset_lp_s_optimization_free": of.init_s,
        "entry_time_X_t_s_robust_mpc": mpc.entry_time,
        "time_per_step_s_robust_mpc": mpc.time_per_step,
        "time_ratio_robust_mpc_over_optimization_free": (
            mpc.time_per_step / of.time_per_step if of.time_per_step else None),
        "max_abs_difference": float(np.max(np.abs(of.x[:, index] - mpc.x[:, index]))),
    }
    return save_figure(fig, number, title, out_dir, data, headline)


@register("4.4", "Roll angle, optimization-free controller against RobustMPC")
def gen_4_4(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Fig. 4.4: roll angle of both controllers.

    Parameters
    ----------
    out_dir
        Folder for ``fig_4_4.png`` and ``fig_4_4.json``.
    quick
        Shorter closed loops and looser set tolerances (the same figure).

    Returns
    -------
    FigureOutput
        The files written and the figure's headline numbers.
    """
    return _gen_4_4_4_5(out_dir, quick, "4.4", 0)


@register("4.5", "Roll rate, optimization-free controller against RobustMPC")
def gen_4_5(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Fig. 4.5: roll rate of both controllers.

    Parameters
    ----------
    out_dir
        Folder for ``fig_4_5.png`` and ``fig_4_5.json``.
    quick
        Shorter closed loops and looser set tolerances (the same figure).

    Returns
    -------
    FigureOutput
        The files written and the figure's headline numbers.
    """
    return _gen_4_4_4_5(out_dir, quick, "4.5", 1)


@register("4.6", "Region of attraction of the optimization-free controller")
def gen_4_6(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Fig. 4.6: the region of attraction (Thm 4.2.2).

    Parameters
    ----------
    out_dir
        Folder for ``fig_4_6.png`` and ``fig_4_6.json``.
    quick
        Shorter closed loops and looser set tolerances (the same figure).

    Returns
    -------
    FigureOutput
        The files written and the figure's headline numbers.
    """
    fs = _fs()
    design = fs.chapter4_design(quick=quick)
    sets = design.vertex_dict(("R", "X_N", "X_f", "X_t"))
    fig = plot_fig_4_6(sets, x0=design.case.x0)
    data = {"case": design.case.as_dict(), "sets": sets}
    headline = {"area_R": design.areas["R"], "area_X_f": design.areas["X_f"],
                "area_X_N": design.areas["X_N"], "x0_in_R": design.x0_in_R,
                "bounding_box_R": design.bounding_box_R}
    return save_figure(fig, "4.6", "Region of attraction of the optimization-free controller",
                       out_dir, data, headline)


@register("5.2", "MRIA sets for r_w = inf and r_w = 0.1, lifted and viewed from above")
def gen_5_2(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Fig. 5.2: MRIA sets of (5.53) for the two rate bounds.

    Parameters
    ----------
    out_dir
        Folder for ``fig_5_2.png`` and ``fig_5_2.json``.
    quick
        Shorter closed loops and looser set tolerances (the same figure).

    Returns
    -------
    FigureOutput
        The files written and the figure's headline numbers.
    """
    fs = _fs()
    res = fs.chapter5_mria(quick=quick)
    lifted = {"r_w = inf": res.lifted["inf"].vertices, "r_w = 0.1": res.lifted["0.1"].vertices}
    projected = {"r_w = inf": res.projected["inf"].vertices,
                 "r_w = 0.1": res.projected["0.1"].vertices}
    fig = plot_fig_5_2(lifted, projected)
    data = {"case": res.case.as_dict(), "lifted": lifted, "projected": projected,
            "diagnostics": res.diagnostics}
    headline = dict(res.headline)
    return save_figure(fig, "5.2",
                       "MRIA sets for r_w = inf and r_w = 0.1, lifted and viewed from above",
                       out_dir, data, headline)
