"""Model-ship figures: 3.9–3.12, 3.16 and 3.17 (section 3.2).

The pure plotting function :func:`plot_series` (arrays in, a matplotlib Figure out),
the closed loops the figures show (the LMPC/NLMPC pair, cached per length, and
:func:`delay_pair`, the delayed loop without and with the compensation (3.35)), and the
generators registered with :func:`cases.figures.register` (``fig_3_9`` … ``fig_3_17``),
which write ``fig_<n>.png`` and ``fig_<n>.json``.

Separate from :mod:`cases.model_ship` (the plant and MPC models, their readings, the
problem and the closed-loop simulation), which imports this module, so that importing
the case registers the figures, and re-exports its public names.  The functions here
therefore import the case's setup and simulation when called.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .figures import FigureOutput, register, save_figure

if TYPE_CHECKING:
    from cases.model_ship import ShipLoop

__all__ = ["plot_series", "delay_pair", "fig_3_9", "fig_3_10", "fig_3_11", "fig_3_12",
           "fig_3_16", "fig_3_17"]


def plot_series(t: np.ndarray, series: dict[str, np.ndarray], ylabel: str, title: str,
                bounds: tuple[float, float] | None = None, second: dict[str, Any] | None = None):
    """One or two stacked time plots (pure plotting of arrays).

    Parameters
    ----------
    t : numpy.ndarray
        Time axis; each series is plotted against its first ``len(series)`` entries.
    series : dict of str to numpy.ndarray
        Curves of the first plot, by label.
    ylabel : str
        Label of the first plot's vertical axis.
    title : str
        Title of the figure.
    bounds : (float, float), optional
        Horizontal lines for the rudder bound in the first plot.
    second : dict, optional
        A second plot below: ``series``, ``ylabel`` and optionally ``bounds``.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    import matplotlib.pyplot as plt

    rows = 2 if second else 1
    fig, axes = plt.subplots(rows, 1, figsize=(7, 3.3 * rows), sharex=True, squeeze=False)
    panels = [(series, ylabel, bounds)]
    if second:
        panels.append((second["series"], second["ylabel"], second.get("bounds")))
    styles = [{"ls": "-"}, {"ls": "--"}, {"ls": ":"}]
    for ax, (ser, lab, bd) in zip(axes[:, 0], panels, strict=True):
        for st, (name, y) in zip(styles, ser.items(), strict=False):
            tt = t[: len(y)]
            ax.plot(tt, y, label=name, **st)
        if bd is not None:
            ax.axhline(bd[0], color="r", lw=0.8, label="rudder bound ±30°")
            ax.axhline(bd[1], color="r", lw=0.8)
            # headroom above the bound for the legend, so that it covers no line
            span = bd[1] - bd[0]
            ax.set_ylim(bd[0] - 0.08 * span, bd[1] + 0.3 * span)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        if bd is not None:
            ax.legend(fontsize=8, loc="upper center", ncol=len(ser) + 1, frameon=False)
        else:
            ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    return fig


def _duration(quick: bool) -> float:
    return 1.0 if quick else 20.0


_BOUNDS_DEG = (-30.0, 30.0)


@register("3.9", "Model ship: open-loop optimal commands, nonlinear and linear model")
def fig_3_9(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of Fig. 3.9 (N = 200 open-loop solutions, same weights).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        Horizon N = 40 instead of 200 (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    from cases.model_ship import ModelShipSetup, open_loop

    N = 40 if quick else 200
    res = {c: open_loop(ModelShipSetup(controller=c, R=0.5), N) for c in ("nlmpc", "lmpc")}
    t = np.arange(N) * 0.01
    ser = {"nonlinear model (3.28)": np.degrees(res["nlmpc"].u[:, 0]),
           "linearised model": np.degrees(res["lmpc"].u[:, 0])}
    fig = plot_series(t, ser, "rudder δ [deg]",
                      f"Open-loop optimal commands, N = {N}, Ts = 0.01 s", _BOUNDS_DEG)
    diff = float(np.max(np.abs(res["nlmpc"].u - res["lmpc"].u)))
    headline = {"max_difference_deg": math.degrees(diff),
                "objective_nlmpc": res["nlmpc"].objective,
                "objective_lmpc": res["lmpc"].objective,
                "iterations_nlmpc": res["nlmpc"].iterations,
                "iterations_lmpc": res["lmpc"].iterations}
    return save_figure(fig, "3.9", "Model ship: open-loop optimal commands", out_dir,
                       {"t": t, "delta_deg": ser}, headline)


@functools.lru_cache(maxsize=2)
def _loops(quick: bool) -> dict[str, ShipLoop]:
    from cases.model_ship import ModelShipSetup, simulate

    dur = _duration(quick)
    return {c: simulate(ModelShipSetup(controller=c, duration=dur)) for c in ("nlmpc", "lmpc")}


def _loop_headline(loops: dict[str, ShipLoop]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, lp in loops.items():
        e = lp.x[:, 0]
        settle = np.nonzero(np.abs(e) > 0.05)[0]
        out[k] = {"final_e_m": float(e[-1]), "min_e_m": float(np.min(e)),
                  "settling_time_5cm_s": float(lp.t[settle[-1] + 1]) if settle.size and
                  settle[-1] + 1 < len(lp.t) else float("nan"),
                  "max_abs_delta_deg": float(np.degrees(np.max(np.abs(lp.delta)))),
                  "rudder_total_variation_rad": lp.rudder_total_variation,
                  "mean_iterations": float(np.mean(lp.log.iterations))}
    return out


@register("3.10", "Model ship: cross-track error and command, NLMPC, N = 7")
def fig_3_10(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of Fig. 3.10 (NLMPC closed loop on (3.26)).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        A 1 s closed loop instead of 20 s (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    from cases.model_ship import ModelShipSetup, simulate

    lp = simulate(ModelShipSetup(controller="nlmpc", duration=_duration(quick)))
    fig = plot_series(lp.t, {"NLMPC": lp.x[:, 0]}, "cross-track error e [m]",
                      "NLMPC (N = 7) on the model ship (3.26)",
                      second={"series": {"NLMPC": np.degrees(lp.delta)},
                              "ylabel": "rudder δ [deg]", "bounds": _BOUNDS_DEG})
    return save_figure(fig, "3.10", "Model ship: NLMPC closed loop", out_dir,
                       {"t": lp.t, "x": lp.x, "delta_rad": lp.delta},
                       _loop_headline({"nlmpc": lp}))


@register("3.11", "Model ship: cross-track error, LMPC vs NLMPC")
def fig_3_11(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of Fig. 3.11 (cross-track error, LMPC vs NLMPC).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        A 1 s closed loop instead of 20 s (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    loops = _loops(quick)
    t = loops["nlmpc"].t
    fig = plot_series(t, {"NLMPC (R = 0.5)": loops["nlmpc"].x[:, 0],
                          "LMPC (R = 0.8)": loops["lmpc"].x[:, 0]},
                      "cross-track error e [m]", "Cross-track error, MPC on (3.26), N = 7")
    return save_figure(fig, "3.11", "Model ship: cross-track error, LMPC vs NLMPC", out_dir,
                       {"t": t, **{k: lp.x[:, 0] for k, lp in loops.items()}},
                       _loop_headline(loops))


@register("3.12", "Model ship: rudder command, LMPC vs NLMPC")
def fig_3_12(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of Fig. 3.12 (rudder command, LMPC vs NLMPC).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        A 1 s closed loop instead of 20 s (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    loops = _loops(quick)
    t = loops["nlmpc"].t
    fig = plot_series(t, {"NLMPC (R = 0.5)": np.degrees(loops["nlmpc"].delta),
                          "LMPC (R = 0.8)": np.degrees(loops["lmpc"].delta)},
                      "rudder δ [deg]", "Rudder command, MPC on (3.26), N = 7", _BOUNDS_DEG)
    return save_figure(fig, "3.12", "Model ship: rudder command, LMPC vs NLMPC", out_dir,
                       {"t": t, **{k: lp.delta for k, lp in loops.items()}},
                       _loop_headline(loops))


@functools.lru_cache(maxsize=4)
def delay_pair(quick: bool = False, delay: float = 0.3) -> dict[str, ShipLoop]:
    """NLMPC with a 0.3 s observation delay, without and with the compensation (3.35).

    Parameters
    ----------
    quick : bool, default False
        A 2 s closed loop instead of 20 s (for tests).
    delay : float, default 0.3
        Observation delay [s].

    Returns
    -------
    dict of str to ShipLoop
        The two closed loops, keyed ``"without compensation"`` and
        ``"with compensation (3.35)"``.
    """
    from cases.model_ship import ModelShipSetup, simulate

    base = ModelShipSetup(controller="nlmpc", duration=_duration(quick) * (2 if quick else 1),
                          delay=delay)
    return {"without compensation": simulate(base),
            "with compensation (3.35)": simulate(replace(base, compensate=True))}


@register("3.16", "Model ship: rudder command with and without delay compensation")
def fig_3_16(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of Fig. 3.16 (rudder command with and without delay compensation).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        A 2 s closed loop instead of 20 s (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    pair = delay_pair(quick)
    t = next(iter(pair.values())).t
    fig = plot_series(t, {k: np.degrees(v.delta) for k, v in pair.items()}, "rudder δ [deg]",
                      "Rudder command, 0.3 s observation delay", _BOUNDS_DEG)
    headline = {k: {"rudder_total_variation_rad": v.rudder_total_variation}
                for k, v in pair.items()}
    return save_figure(fig, "3.16", "Model ship: rudder command with/without delay compensation",
                       out_dir, {"t": t, **{k: v.delta for k, v in pair.items()}}, headline)


@register("3.17", "Model ship: cross-track error with and without delay compensation")
def fig_3_17(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of Fig. 3.17 (cross-track error with and without delay compensation).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        A 2 s closed loop instead of 20 s (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    pair = delay_pair(quick)
    t = next(iter(pair.values())).t
    fig = plot_series(t, {k: v.x[:, 0] for k, v in pair.items()}, "cross-track error e [m]",
                      "Cross-track error, 0.3 s observation delay")
    return save_figure(fig, "3.17", "Model ship: cross-track error with/without compensation",
                       out_dir, {"t": t, **{k: v.x[:, 0] for k, v in pair.items()}},
                       _loop_headline({k.split()[0]: v for k, v in pair.items()}))
