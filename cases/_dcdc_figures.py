"""DC/DC converter figures: 3.3 and the simulated 3.5–3.7 (section 3.1).

The pure plotting functions (:func:`plot_mode_curves`, :func:`plot_waveforms`: plain
arrays in, a matplotlib Figure out) and the generators registered with
:func:`cases.figures.register` (``fig_3_3``, ``fig_3_5``, ``fig_3_6``, ``fig_3_7``), which
evaluate the curves or run the closed loop and write ``fig_<n>.png`` and ``fig_<n>.json``.

Separate from :mod:`cases.dcdc_converter` (the converter model, its readings, the MPC
problem, the closed-loop simulation and the scenarios), which imports this module, so
that importing the case registers the figures, and re-exports its public names.  The
generators therefore import the case's functions when called.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from .figures import FigureOutput, register, save_figure

__all__ = ["plot_mode_curves", "plot_waveforms", "fig_3_3", "fig_3_5", "fig_3_6", "fig_3_7"]


def plot_mode_curves(v: np.ndarray, curves: dict[str, np.ndarray],
                     points: dict[str, tuple[float, float]]):
    """Fig. 3.3: L_βb, L_βd, L_βc against V_o (β clipped to [0, 1]).

    Parameters
    ----------
    v : numpy.ndarray
        Output voltages [V] (the horizontal axis).
    curves : dict of str to numpy.ndarray
        β curves over ``v``, by label.
    points : dict of str to (float, float)
        Marked points ``(V_o, β)``, by label.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for lab, c in curves.items():
        ax.plot(v, c, label=lab)
    for lab, (x, y) in points.items():
        ax.plot(x, y, "o", label=lab)
    ax.set_xlim(v[0], v[-1])
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("output voltage $V_o$ [V]")
    ax.set_ylabel("phase shift β [-]")
    ax.set_title("DCM/CCM boundary and peak-current curves ($V_1$ = 60 V, $i_{pk}$ = 75 A)")
    ax.text(5, 0.9, "CCM (above $L_{\\beta b}$)", fontsize=8)
    ax.text(60, 0.15, "DCM (below $L_{\\beta b}$)", fontsize=8)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, 0.85))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_waveforms(t_ms: np.ndarray, v: np.ndarray, i: np.ndarray, i_hat: np.ndarray,
                   peak: np.ndarray, beta: np.ndarray, beta_limit: np.ndarray,
                   R: np.ndarray, ipk: float, title: str):
    """Figs 3.5-3.7: voltage, currents against the 75 A limit, β against its bounds.

    Parameters
    ----------
    t_ms : numpy.ndarray
        Time [ms].
    v : numpy.ndarray
        Output voltage [V].
    i : numpy.ndarray
        Averaged inductor current of the model [A].
    i_hat : numpy.ndarray
        Observer's current estimate [A].
    peak : numpy.ndarray
        Ideal peak current [A].
    beta : numpy.ndarray
        Applied phase shift.
    beta_limit : numpy.ndarray
        Peak-current limit on β.
    R : numpy.ndarray
        Load resistance [Ω].
    ipk : float
        Peak-current limit [A].
    title : str
        Title of the figure.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (voltage, currents, phase shift).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    ax = axes[0]
    ax.plot(t_ms, v, label="$V_o$")
    ax.axhline(80.0, color="0.5", ls="--", lw=0.8, label="reference 80 V")
    ax.set_ylabel("output voltage [V]")
    ax2 = ax.twinx()
    ax2.step(t_ms, R, where="post", color="0.6", lw=0.8)
    ax2.set_ylabel("load R [Ω]", color="0.5")
    ax.legend(fontsize=8, loc="lower right")
    ax = axes[1]
    ax.plot(t_ms, i, label="$\\bar i_L$ (model)")
    ax.plot(t_ms, i_hat, ":", label="$\\hat i_L$ (observer)")
    ax.plot(t_ms, peak, label="peak current (3.1)/(3.2)")
    ax.axhline(ipk, color="r", lw=1.0, label=f"limit {ipk:g} A")
    ax.set_ylabel("current [A]")
    top = max(ipk * 1.3, min(float(np.max(i)) * 1.05, 4 * ipk))
    ax.set_ylim(min(0.0, float(np.min(i))), top)
    ax.legend(fontsize=8, loc="upper right")
    ax = axes[2]
    ax.step(t_ms, beta, where="post", label="β applied")
    ax.plot(t_ms, beta_limit, "r--", lw=0.9, label="peak-current limit (3.14) at $\\hat V_o$")
    ax.axhline(1.0, color="r", lw=1.0, label="upper limit 1")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("phase shift β [-]")
    ax.set_xlabel("time [ms]")
    ax.legend(fontsize=8, loc="lower right")
    for a in axes:
        a.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


@register("3.3", "DC/DC converter: mode boundary and peak-current curves")
def fig_3_3(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of Fig. 3.3 (pure computation from (3.3)-(3.5)).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        46 voltages instead of 451 (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    from cases.dcdc_converter import (
        beta_boundary,
        beta_ccm_limit,
        beta_dcm_limit,
        equilibrium_beta,
        peak_current,
    )

    v = np.linspace(0.0, 90.0, 46 if quick else 451)
    curves = {"$L_{\\beta b}$ boundary (3.3)": beta_boundary(v),
              "$L_{\\beta d}$ DCM peak limit (3.5)": np.clip(beta_dcm_limit(v), 0, 1),
              "$L_{\\beta c}$ CCM peak limit (3.4)": np.clip(beta_ccm_limit(v), 0, 1)}
    ueq = equilibrium_beta(80.0, 6.4)[1]
    points = {"text's nominal (80 V, 0.62)": (80.0, 0.62),
              f"model equilibrium (80 V, {ueq:.3f})": (80.0, ueq)}
    fig = plot_mode_curves(v, curves, points)
    gap = beta_dcm_limit(v) - beta_boundary(v)
    headline = {"boundary_at_80V": float(beta_boundary(80.0)),
                "min_gap_dcm_limit_minus_boundary": float(np.min(gap)),
                "v_at_min_gap": float(v[int(np.argmin(gap))]),
                "model_equilibrium_beta_80V_6.4ohm": ueq,
                "peak_current_at_nominal_A": float(peak_current(0.62, 80.0)),
                "peak_current_at_model_equilibrium_A": float(peak_current(ueq, 80.0))}
    data = {"V_o": v, "L_beta_b": beta_boundary(v), "L_beta_d": beta_dcm_limit(v),
            "L_beta_c": beta_ccm_limit(v)}
    return save_figure(fig, "3.3", "DC/DC converter: mode boundary and peak-current curves",
                       out_dir, data, headline)


def _scenario_figure(number: str, out_dir: Path, quick: bool) -> FigureOutput:
    from cases.dcdc_converter import SCENARIOS, simulate

    setup = SCENARIOS[number]
    if quick:
        setup = replace(setup, duration=8e-3,
                        load_steps=tuple((min(t0, 2e-3), r) for t0, r in setup.load_steps))
    run = simulate(setup)
    t_ms = run.t * 1e3
    title = (f"DC/DC converter, {setup.name} (simulated, sampling time "
             f"{setup.Ts * 1e6:.0f} µs)")
    fig = plot_waveforms(t_ms, run.v, run.i, run.i_hat, run.peak, run.beta, run.beta_limit,
                         run.R, setup.ipk, title)
    ss = run.steady_state()
    headline = {
        "final_voltage_V": float(run.v[-1]), "min_voltage_V": float(np.min(run.v)),
        "max_peak_current_A": float(np.max(run.peak)),
        "steady_peak_current_A": float(np.max(run.peak[ss])),
        "max_avg_current_A": float(np.max(run.i)),
        "max_observer_current_error_A": float(np.max(np.abs(run.i - run.i_hat)[ss])),
        "mean_iterations": float(np.mean(run.log.iterations)),
        "all_converged": bool(all(run.log.converged)),
    }
    data = {"t_s": run.t, "V_o": run.v, "i_L": run.i, "i_hat": run.i_hat, "V_hat": run.v_hat,
            "peak": run.peak, "beta": run.beta, "beta_limit": run.beta_limit, "R": run.R,
            "iterations": np.array(run.log.iterations)}
    return save_figure(fig, number, title, out_dir, data, headline)


@register("3.5", "DC/DC converter: load step 12.8 → 6.4 Ω (simulated)")
def fig_3_5(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of the simulated Fig. 3.5 (load step 12.8 → 6.4 Ω).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        An 8 ms run with the load change at 2 ms instead of the full run (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    return _scenario_figure("3.5", out_dir, quick)


@register("3.6", "DC/DC converter: start-up (simulated)")
def fig_3_6(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of the simulated Fig. 3.6 (start-up at 6.4 Ω).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        An 8 ms run with the load change at 2 ms instead of the full run (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    return _scenario_figure("3.6", out_dir, quick)


@register("3.7", "DC/DC converter: overload 1.6 Ohm (simulated)")
def fig_3_7(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of the simulated Fig. 3.7 (overload 1.6 Ω).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        An 8 ms run with the load change at 2 ms instead of the full run (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    return _scenario_figure("3.7", out_dir, quick)
