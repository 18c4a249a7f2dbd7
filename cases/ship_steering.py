"""Ship steering (2.87)-(2.90): MPC with SQP and with InPA-SQP, N = 140.

Model (2.87), state ``x = (x1, x2, x3, x4, x5)`` = (position X1 [nm], position X2 [nm],
heading [rad], yaw rate [rad/min], forward speed [nm/min]), inputs
``u = (u_r, u_t)`` = (rudder angle [rad], thrust [nm/min^2]), time in minutes:

.. math::

    \\dot x_1 = x_5\\cos x_3 - (r_1x_4 + r_3x_4^3)\\sin x_3,\\quad
    \\dot x_2 = x_5\\sin x_3 + (r_1x_4 + r_3x_4^3)\\cos x_3,\\quad
    \\dot x_3 = x_4,\\quad
    \\dot x_4 = -a x_4 - b x_4^3 + c u_r,\\quad
    \\dot x_5 = -f x_5 - W x_4^2 + u_t,

with Table I (a = 1.084, b = 0.62, c = 3.553, r1 = -0.0375, r3 = 0, f = 0.86,
W = 0.067), Euler discretisation with step T, cost (2.88)-(2.89)
``sum 0.1 u_r^2 + 10 u_t^{3/2} + 2000 (x1^2 + x2^2)`` at N = 140, bounds (2.90)
``0.02 <= u_r <= 0.61`` and ``|u_t| <= 0.215``, ``x(0) = (3, 0, π/3, 0, 0.25)``.

Readings of the data (see ``docs/data_readings.md``, 'Ship steering'):

* **Time step.**  The dynamics are in minutes but T is printed as 0.1 s.  With
  T = 0.1 s (= 1/600 min) the N = 140 horizon spans 14 s and the ship moves about
  0.06 nm, so it cannot approach the target; T = 0.1 min (14 min horizon) is the likely
  intent and our default (``time_step="0.1min"``); ``time_step="0.1s"`` is the
  printed value.
* **Rudder bound** ``0.02 <= u_r <= 0.61`` is used as printed (it forces a left turn;
  the ship ends circling the target).
* **Thrust cost.**  ``10 u_t^{3/2}`` is undefined for ``u_t < 0`` and ``|u_t|^{3/2}``
  has an unbounded second derivative at 0; we use the smooth
  ``10 (u_t^2 + eps^2)^{3/4}`` with ``eps = 0.01`` nm/min² (5 % of the thrust bound).
* **Non-convexity.**  The problem is non-convex.  The MPC steps use the solvers'
  ``convexify="inertia"`` (exact Hessian; a shift :math:`\\delta I` of the stage
  Hessians only when the QP is not strictly convex) and ``globalization="filter"``
  (``ShipSetup.globalization``, issue 17): with the defaults (eigenvalue projection,
  ℓ1 merit) steps 28-38 of the 0.1 min loop need 316-503 QP solves instead of at most
  39, for the same closed loop to plotting accuracy.
* **Plant.**  The closed loop runs on the *continuous* model (2.87) integrated by RK4
  with 20 sub-steps per sample, so the Euler prediction model leaves a small
  initial-state perturbation each step, which is what InPA-SQP exploits; all states are
  measured.
* **"280 % reduction"** of computation time is read as "SQP takes about 3.8 times as
  long as InPA-SQP".

Figures: 2.5 (trajectory in the X1-X2 plane and thrust) and 2.6 (computation time per
step), each for both time-step readings.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from controllers.nmpc import ops
from controllers.nmpc.problem import OptimalControlProblem, integrate
from robustsets.errors import InvalidInputError
from robustsets.validation import check_choice

from .figures import FigureOutput, register, save_figure
from .nmpc_common import SLSQPReference, SolveLog, make_solver, step_times, warm_start_result

__all__ = [
    "SHIP_PARAMETERS",
    "TIME_STEPS",
    "GLOBALIZATIONS",
    "ShipSetup",
    "ShipRun",
    "ship_ode",
    "make_ocp",
    "simulate",
    "offline_plan",
    "compare_solvers",
    "plot_trajectory",
    "plot_step_times",
]

#: Table I of 2.2.4
SHIP_PARAMETERS: dict[str, float] = {
    "a": 1.084, "b": 0.62, "c": 3.553, "r1": -0.0375, "r3": 0.0, "f": 0.86, "W": 0.067,
}
#: the two readings of the sampling period, in minutes
TIME_STEPS: dict[str, float] = {"0.1min": 0.1, "0.1s": 0.1 / 60.0}
#: ShipSetup.globalization -> options of the chapter-2 solvers (not used by "slsqp")
GLOBALIZATIONS: dict[str, dict[str, str]] = {
    "filter": {"convexify": "inertia", "globalization": "filter"},
    "merit": {"convexify": "auto", "globalization": "merit"},
}
#: how the figures write the two readings
TIME_STEP_LABELS: dict[str, str] = {"0.1min": "0.1 min", "0.1s": "0.1 s"}


def ship_ode(x: Any, u: Any, p: dict[str, float] | None = None) -> Any:
    r"""Right-hand side of (2.87) (time in minutes).

    Parameters
    ----------
    x : array_like, shape (5,)
        State (X1 [nm], X2 [nm], heading [rad], yaw rate [rad/min], speed [nm/min]);
        numbers or sympy symbols.
    u : array_like, shape (2,)
        Input (rudder angle [rad], thrust [nm/min^2]).
    p : dict of str to float, optional
        Model parameters ``a, b, c, r1, r3, f, W`` (default :data:`SHIP_PARAMETERS`,
        Table I).

    Returns
    -------
    numpy.ndarray, shape (5,)
        :math:`\dot x`, of the element type of ``x`` and ``u``.

    Notes
    -----
    Cost: O(1).
    """
    p = p or SHIP_PARAMETERS
    s, c = ops.sin(x[2]), ops.cos(x[2])
    side = p["r1"] * x[3] + p["r3"] * x[3] ** 3
    return np.array([
        x[4] * c - side * s,
        x[4] * s + side * c,
        x[3],
        -p["a"] * x[3] - p["b"] * x[3] ** 3 + p["c"] * u[0],
        -p["f"] * x[4] - p["W"] * x[3] * x[3] + u[1],
    ])


@dataclass(frozen=True)
class ShipSetup:
    """Scenario and MPC data of the ship-steering case (defaults: the readings above).

    Attributes
    ----------
    time_step : {"0.1min", "0.1s"}
        Reading of the sampling period (see docs/data_readings.md, 'Ship steering: time
        step').
    N : int
        Horizon.
    eps : float
        Smoothing width of the thrust cost ``10 (u_t^2 + eps^2)^{3/4}`` [nm/min^2].
    x0 : tuple of float
        Initial state (2.90).
    rudder : (float, float)
        Rudder bounds ``(lower, upper)`` [rad].
    thrust : float
        Thrust bound ``|u_t| <= thrust``.
    steps : int
        Closed-loop length (MPC steps).
    tol : float
        KKT stopping threshold of the solvers.
    plant_substeps : int
        RK4 sub-steps per sample of the continuous plant.
    globalization : {"filter", "merit"}
        Solver settings of the MPC steps (issue 17): ``"filter"`` (default)
        ``convexify="inertia", globalization="filter"`` -- inertia-correcting
        regularisation and the filter line search with second-order correction, which
        keeps the slow steps 28-38 of the 0.1 min loop under 40 QP solves; ``"merit"``
        the solvers' defaults (eigenvalue projection, ℓ1 merit; steps 28-38 then need
        316-503 QP solves).  See :data:`GLOBALIZATIONS`.

    Raises
    ------
    InvalidInputError
        When ``time_step`` or ``globalization`` is unknown, ``eps <= 0`` or
        ``steps < 1``.
    """

    time_step: str = "0.1min"
    N: int = 140
    eps: float = 0.01
    x0: tuple[float, ...] = (3.0, 0.0, np.pi / 3, 0.0, 0.25)
    rudder: tuple[float, float] = (0.02, 0.61)
    thrust: float = 0.215
    steps: int = 100
    tol: float = 1e-6
    plant_substeps: int = 20
    globalization: str = "filter"

    def __post_init__(self) -> None:
        check_choice("time_step", self.time_step, sorted(TIME_STEPS), where="ShipSetup")
        check_choice("globalization", self.globalization, sorted(GLOBALIZATIONS),
                     where="ShipSetup")
        if self.eps <= 0:
            raise InvalidInputError(f"ShipSetup: eps must be positive, got {self.eps}")
        if self.steps < 1:
            raise InvalidInputError(f"ShipSetup: steps must be >= 1, got {self.steps}")

    @property
    def T(self) -> float:
        """Sampling period in minutes."""
        return TIME_STEPS[self.time_step]


def make_ocp(setup: ShipSetup | None = None) -> OptimalControlProblem:
    """The MPC problem (2.89)-(2.90) with the Euler model and the smoothed thrust cost.

    Parameters
    ----------
    setup : ShipSetup, optional
        Scenario (default :class:`ShipSetup()`).

    Returns
    -------
    OptimalControlProblem
        Five states, two inputs, horizon ``setup.N``, the four input bounds as mixed
        constraints.
    """
    setup = setup or ShipSetup()
    lo, hi = setup.rudder
    ut, eps = setup.thrust, setup.eps

    def stage(x: Any, u: Any) -> Any:
        return 0.1 * u[0] * u[0] + 10.0 * ops.smooth_pow_abs(u[1], 1.5, eps)

    def terminal(x: Any) -> Any:
        return 2000.0 * (x[0] * x[0] + x[1] * x[1])

    def cons(x: Any, u: Any) -> Any:
        return np.array([u[0] - hi, lo - u[0], u[1] - ut, -ut - u[1]])

    return OptimalControlProblem.from_continuous(
        5, 2, setup.N, ship_ode, stage, terminal, cons, dt=setup.T, method="euler")


@dataclass
class ShipRun:
    """Closed-loop record of one ship-steering MPC run.

    Attributes
    ----------
    t : numpy.ndarray, shape (steps + 1,)
        Sample times [min].
    x : numpy.ndarray, shape (steps + 1, 5)
        Plant states.
    u : numpy.ndarray, shape (steps, 2)
        Applied inputs.
    log : SolveLog
        The solver's per-step record.
    cost : float
        :func:`closed_loop_cost` of the applied inputs.
    solver : str
        The solver's name (``"inpa"``, ``"sqp"`` or ``"slsqp"``).
    first_plan : numpy.ndarray, shape (N + 1, 5)
        The predicted states of the first MPC step.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    log: SolveLog
    cost: float
    solver: str
    first_plan: np.ndarray


def closed_loop_cost(u: np.ndarray, setup: ShipSetup) -> float:
    r"""Accumulated stage cost of the applied inputs (the energy part of (2.88)).

    Parameters
    ----------
    u : numpy.ndarray, shape (steps, 2)
        Applied inputs (rudder, thrust).
    setup : ShipSetup
        Scenario (for the smoothing width ``eps``).

    Returns
    -------
    float
        :math:`\sum_k 0.1 u_{r,k}^2 + 10 (u_{t,k}^2 + \varepsilon^2)^{3/4}`.
    """
    return float(np.sum(0.1 * u[:, 0] ** 2 + 10 * (u[:, 1] ** 2 + setup.eps**2) ** 0.75))


@functools.lru_cache(maxsize=8)
def offline_plan(setup: ShipSetup) -> np.ndarray:
    """The initial optimal inputs for k = 0, computed off-line (as in the text).

    Single-shooting SLSQP (:class:`~cases.nmpc_common.SLSQPReference`) from the
    constant guess ``(u_r, u_t) = (0.1, 0.1)``; the chapter-2 solvers then polish it
    (their cold start from zero inputs stalls on the rudder bound, see the docs page).
    Cached per setup.

    Parameters
    ----------
    setup : ShipSetup
        Scenario.

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        The input sequence.
    """
    ocp = make_ocp(setup)
    guess = np.tile([0.1, 0.1], (setup.N, 1))
    return SLSQPReference(ocp, tol=1e-10, maxiter=1000).solve(np.array(setup.x0), guess).u


def simulate(setup: ShipSetup | None = None, solver: str = "inpa",
             ocp: OptimalControlProblem | None = None) -> ShipRun:
    """MPC closed loop on the continuous ship model (RK4 plant).

    Parameters
    ----------
    setup
        Scenario.
    solver
        ``"inpa"``, ``"sqp"`` or ``"slsqp"``.
    ocp
        Re-use a built problem.

    Returns
    -------
    ShipRun.  Cost: ``steps`` solver steps, each O(N (n+m)^3) per iteration.
    """
    setup = setup or ShipSetup()
    ocp = ocp or make_ocp(setup)
    # per-step cap on QP solves: with globalization="merit" one step of the full
    # N = 140, 100-step loop (0.1 min) needs 503 (measured); with "filter" at most 39
    options = GLOBALIZATIONS[setup.globalization] if solver in ("inpa", "sqp") else {}
    opt = make_solver(solver, ocp, tol=setup.tol, max_iter=1000, **options)
    log = SolveLog()
    x = np.empty((setup.steps + 1, 5))
    u = np.empty((setup.steps, 2))
    x[0] = setup.x0
    first: np.ndarray | None = None
    plan0 = offline_plan(setup)
    for k in range(setup.steps):
        xk = x[k]
        if k == 0:
            ws = warm_start_result(ocp, xk, plan0)
            # the first problem starts far from its solution (about 935 QP solves from
            # cold); later steps are warm started and need a handful
            res = log.call(functools.partial(opt.solve, xk, warm_start=ws, max_iter=2000))
        else:
            res = log.call(functools.partial(opt.step, xk))
        if first is None:
            first = res.x.copy()
        u[k] = res.u[0]
        x[k + 1] = integrate(ship_ode, x[k], u[k], setup.T, "rk4", setup.plant_substeps)
    t = np.arange(setup.steps + 1) * setup.T
    if first is None:  # unreachable: ShipSetup requires steps >= 1
        raise InvalidInputError("simulate: the closed loop made no step")
    return ShipRun(t, x, u, log, closed_loop_cost(u, setup), solver, first)


def compare_solvers(setup: ShipSetup | None = None,
                    solvers: tuple[str, ...] = ("sqp", "inpa")) -> dict[str, ShipRun]:
    """The same closed loop with each solver (one problem shared).

    Parameters
    ----------
    setup : ShipSetup, optional
        Scenario (default :class:`ShipSetup()`).
    solvers : tuple of str
        Solver names for :func:`cases.nmpc_common.make_solver`.

    Returns
    -------
    dict of str to ShipRun
        One closed-loop record per solver.
    """
    setup = setup or ShipSetup()
    ocp = make_ocp(setup)
    return {s: simulate(setup, s, ocp) for s in solvers}


# --------------------------------------------------------------------------- figures

_LABELS = {"sqp": "SQP (active set)", "inpa": "InPA-SQP"}


def plot_trajectory(panels: list[dict[str, Any]], target_radius: float):
    """Fig. 2.5: X1-X2 paths and thrust per solver; one column per time-step reading.

    Parameters
    ----------
    panels : list of dict
        One dict per column, holding ``title``, ``t`` (min), ``paths``
        {label: (k, 2)}, ``thrust`` {label: (k,)}, ``rudder`` {label: (k,)}, ``bounds``
        (thrust bound, rudder lo, hi) and optionally ``plan`` (the first open-loop plan).
    target_radius : float
        Radius [nm] of the target circle drawn around the origin.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (three rows: path, thrust, rudder).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, len(panels), figsize=(6 * len(panels), 10), squeeze=False)
    styles = [{"ls": "-", "lw": 1.5}, {"ls": ":", "lw": 2.5}]
    for j, pn in enumerate(panels):
        ax, axt, axr = axes[0, j], axes[1, j], axes[2, j]
        for st, (lab, xy) in zip(styles, pn["paths"].items(), strict=False):
            ax.plot(xy[:, 0], xy[:, 1], label=lab, **st)
            axt.step(pn["t"][:-1], pn["thrust"][lab], where="post", label=lab, **st)
            axr.step(pn["t"][:-1], pn["rudder"][lab], where="post", label=lab, **st)
        first = next(iter(pn["paths"].values()))
        ax.plot(first[0, 0], first[0, 1], "ko", label="start")
        th = np.linspace(0, 2 * np.pi, 200)
        ax.plot(target_radius * np.cos(th), target_radius * np.sin(th), "g--",
                label=f"target circle r = {target_radius} nm")
        if "plan" in pn:
            ax.plot(pn["plan"][:, 0], pn["plan"][:, 1], color="0.6", lw=0.8,
                    label="first open-loop plan")
        ax.set_xlabel("$X_1$ [nm]")
        ax.set_ylabel("$X_2$ [nm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(pn["title"])
        ax.legend(fontsize=8)
        tb, rlo, rhi = pn["bounds"]
        for v in (tb, -tb):
            axt.axhline(v, color="r", lw=0.8)
        axt.set_ylabel("thrust $u_t$ [nm/min$^2$]")
        for v in (rlo, rhi):
            axr.axhline(v, color="r", lw=0.8)
        axr.set_ylabel("rudder $u_r$ [rad]")
        axr.set_xlabel("time [min]")
        axt.legend(fontsize=8, title="bounds in red", title_fontsize=8)
        for a in (ax, axt, axr):
            a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_step_times(panels: list[dict[str, Any]]):
    """Fig. 2.6: computation time per MPC step for each solver and reading.

    Parameters
    ----------
    panels : list of dict
        One dict per row, holding ``title`` and ``seconds`` {label: (k,) array}.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (logarithmic time axis).
    """
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogFormatter

    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 3.2 * len(panels)), squeeze=False)
    for ax, pn in zip(axes[:, 0], panels, strict=True):
        for lab, sec in pn["seconds"].items():
            ax.plot(np.arange(sec.size), sec * 1e3, label=f"{lab} (mean {np.mean(sec)*1e3:.1f} ms)")
        ax.set_yscale("log")
        # plain numbers (2, 3, 4; 10, 100) instead of 2 x 10^0 on the logarithmic axis
        ax.yaxis.set_major_formatter(LogFormatter())
        ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.4)))
        ax.set_xlabel("MPC step k")
        ax.set_ylabel("computation time [ms]")
        ax.set_title(pn["title"])
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


def _loop_log(setup: ShipSetup, solver: str, ocp: OptimalControlProblem) -> SolveLog:
    """The :class:`SolveLog` of one closed loop (the unit timed by :func:`step_times`)."""
    return simulate(setup, solver, ocp).log


def _setups(quick: bool) -> list[ShipSetup]:
    base = [ShipSetup(time_step="0.1min"), ShipSetup(time_step="0.1s")]
    return [replace(s, steps=4) for s in base] if quick else base


@register("2.5", "Ship steering: trajectory and thrust, SQP vs InPA-SQP")
def fig_2_5(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of Fig. 2.5 for both time-step readings.

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        Four closed-loop steps instead of the full run (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    panels, data, headline = [], {}, {}
    for s in _setups(quick):
        runs = compare_solvers(s)
        key = s.time_step
        panels.append({
            "title": f"T = {TIME_STEP_LABELS[key]} (horizon {s.N * s.T:.3g} min)",
            "t": runs["inpa"].t,
            "paths": {_LABELS[k]: r.x[:, :2] for k, r in runs.items()},
            "thrust": {_LABELS[k]: r.u[:, 1] for k, r in runs.items()},
            "rudder": {_LABELS[k]: r.u[:, 0] for k, r in runs.items()},
            "bounds": (s.thrust, *s.rudder),
            "plan": runs["inpa"].first_plan[:, :2],
        })
        data[key] = {"t_min": runs["inpa"].t,
                     **{k: {"x": r.x, "u": r.u} for k, r in runs.items()},
                     "first_plan": runs["inpa"].first_plan}
        r = runs["inpa"]
        headline[key] = {
            "final_distance_nm": float(np.hypot(*r.x[-1, :2])),
            "min_distance_nm": float(np.min(np.hypot(r.x[:, 0], r.x[:, 1]))),
            "plan_terminal_distance_nm": float(np.hypot(*r.first_plan[-1, :2])),
            "max_path_difference_nm": float(np.max(np.abs(runs["sqp"].x - r.x)[:, :2])),
            "cost_sqp": runs["sqp"].cost, "cost_inpa": r.cost,
            "mean_iterations_sqp": float(np.mean(runs["sqp"].log.iterations)),
            "mean_iterations_inpa": float(np.mean(r.log.iterations)),
        }
    fig = plot_trajectory(panels, 0.1)
    return save_figure(fig, "2.5", "Ship steering: trajectory and thrust, SQP vs InPA-SQP",
                       out_dir, data, headline)


@register("2.6", "Ship steering: computation time per step")
def fig_2_6(out_dir: Path, *, quick: bool = False) -> FigureOutput:
    """Generator of Fig. 2.6 (times measured with the bench protocol, median of repeats).

    Parameters
    ----------
    out_dir : pathlib.Path
        Directory for the PNG and JSON files.
    quick : bool, default False
        Four closed-loop steps and one repeat instead of three (for tests).

    Returns
    -------
    FigureOutput
        The files written and the headline numbers.
    """
    repeats = 1 if quick else 3
    panels: list[dict[str, Any]] = []
    data: dict[str, Any] = {}
    headline: dict[str, Any] = {}
    for s in _setups(quick):
        ocp = make_ocp(s)
        secs, its = {}, {}
        for kind in ("sqp", "inpa"):
            secs[_LABELS[kind]], its[_LABELS[kind]] = step_times(
                functools.partial(_loop_log, s, kind, ocp), repeats)
        panels.append({"title": f"T = {TIME_STEP_LABELS[s.time_step]}", "seconds": secs})
        m_sqp = float(np.mean(secs[_LABELS["sqp"]][1:]))
        m_inpa = float(np.mean(secs[_LABELS["inpa"]][1:]))
        data[s.time_step] = {"seconds_median": secs, "iterations": its}
        headline[s.time_step] = {
            "mean_step_s_sqp": m_sqp, "mean_step_s_inpa": m_inpa,
            "ratio_sqp_over_inpa": m_sqp / m_inpa,
            "mean_iterations_sqp": float(np.mean(its[_LABELS["sqp"]][1:])),
            "mean_iterations_inpa": float(np.mean(its[_LABELS["inpa"]][1:])),
            "repeats": repeats, "note": "step 0 (the off-line first solve) excluded from means",
        }
    headline["thesis_ratio"] = 3.8
    fig = plot_step_times(panels)
    return save_figure(fig, "2.6", "Ship steering: computation time per step", out_dir, data,
                       headline)
