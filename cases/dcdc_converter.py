"""Full-bridge DC/DC converter (section 3.1): peak-current constrained MPC with InPA-SQP.

* Peak current (3.1)-(3.2), mode boundary (3.3) and peak-current curves (3.4)-(3.5);
  Table 3.1: L = 10.5 µH, C_o = 1410 µF, n = 2, switching period T = 100 µs,
  V1 = 60 V, V_o* = 80 V, nominal load R = 6.4 Ω, i_pk = 75 A.
* Averaged model (3.6)-(3.7), state ``(i_L, V_o)``, input the phase shift β:
  ``di/dt = βV1/L - 4 i V_o / (β T (n V1 - V_o))``, ``dV_o/dt = i/(n C_o) - V_o/(R C_o)``.
* Nonlinear observer (3.9)-(3.11) with the stated gains H1 = 2759, H2 = 2859; only
  ``V_o`` is measured.
* MPC of 3.1.3: the model linearised at ``x° = (25, 80)``, ``u°`` and discretised
  (zero-order hold) at the sampling time, ``x = (i - 25, V_o - 80)``, ``u = β - u°``,
  N = 10, ``G = x^T Q x + W u^2`` with ``Q = diag(0, 0.01)``, ``W = 1``, ``Φ = 0``, and
  the constraints (3.25): ``0 <= β <= 1`` and the CCM peak-current constraint
  ``E1 <= 0`` (3.14)-(3.16), nonlinear in ``(x2, u)``.

Readings of the data (see ``docs/data_readings.md``, 'DC/DC converter'):

* **Sampling time**: 150 µs is the value chosen in 3.1.3 and our default
  (``sampling="150us"``); the introduction of 3.1 says 300 µs, offered as
  ``sampling="300us"``.
* **Nominal phase shift**: the text linearises at ``u° = 0.62``, but the averaged model
  (3.6)-(3.7) has its equilibrium for V_o = 80 V, R = 6.4 Ω at
  ``β° = sqrt(4 i V L / (T V1 (n V1 - V))) = 0.5916``; (25, 80, 0.62) is not an
  equilibrium of the model.  Default ``nominal="equilibrium"`` linearises at
  ``(25, 80, 0.5916)``; ``nominal="printed"`` at ``(25, 80, 0.62)`` as (3.12) states
  (dropping the drift term, as the printed ``f = Ax + Bu`` does).
* **Observer gains** are used as printed; with this model they do not put the observer
  eigenvalues at -2000 (the linearisation has a fast eigenvalue near -1.3e5, not -800);
  :func:`observer_eigenvalues` reports the actual values.  The observer uses the
  actual load R (it is measured on the testbed's electronic load).
* **Peak current shown** in the closed-loop figures is the ideal peak of (3.1) (DCM,
  β below the boundary (3.3)) or (3.2) (CCM) at the applied β and the actual V_o; the
  MPC constrains the CCM formula (3.14) everywhere, as the text does.  The averaged
  current of (3.6) is not bounded by it (the model knows no peak current).
* **Plant**: (3.6)-(3.7) integrated with 1 µs sub-steps, the stiff current equation
  solved exactly over each sub-step (it is linear in i for frozen V_o); the controller
  applies β over the whole sampling interval (no computation delay).

Figures: 3.3 (mode boundary and peak-current curves) and simulated versions of 3.5
(load step 12.8 → 6.4 Ω), 3.6 (start-up at 6.4 Ω) and 3.7 (overload 1.6 Ω); their
plotting functions and generators are in ``cases/_dcdc_figures.py``, imported (so
registered) with this module and re-exported here.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from controllers.nmpc.problem import OptimalControlProblem
from robustsets.errors import InvalidInputError, NumericalError
from robustsets.validation import check_choice

from ._dcdc_figures import fig_3_3 as fig_3_3
from ._dcdc_figures import fig_3_5 as fig_3_5
from ._dcdc_figures import fig_3_6 as fig_3_6
from ._dcdc_figures import fig_3_7 as fig_3_7
from ._dcdc_figures import plot_mode_curves, plot_waveforms
from .nmpc_common import SolveLog, jacobians, make_solver, zoh

__all__ = [
    "CONVERTER",
    "SAMPLING",
    "DCDCSetup",
    "DCDCRun",
    "averaged_ode",
    "peak_current",
    "beta_boundary",
    "beta_ccm_limit",
    "beta_dcm_limit",
    "equilibrium_beta",
    "linear_model",
    "observer_eigenvalues",
    "make_ocp",
    "simulate",
    "SCENARIOS",
    "plot_mode_curves",
    "plot_waveforms",
]

#: Table 3.1, the peak-current limit and the observer gains of 3.1.2
CONVERTER: dict[str, float] = {
    "L": 10.5e-6, "Co": 1410e-6, "n": 2.0, "T": 100e-6, "V1": 60.0, "Vref": 80.0,
    "R": 6.4, "ipk": 75.0, "H1": 2759.0, "H2": 2859.0,
}
#: the two readings of the controller sampling time [s]
SAMPLING: dict[str, float] = {"150us": 150e-6, "300us": 300e-6}


def averaged_ode(x: Any, beta: Any, R: float, p: dict[str, float] | None = None) -> Any:
    """Averaged model (3.6)-(3.7): derivatives of ``(i_L, V_o)``.

    Parameters
    ----------
    x : array_like, shape (2,)
        State ``(i_L [A], V_o [V])``; numbers or sympy symbols.
    beta : float
        Phase shift β, in (0, 1].
    R : float
        Load resistance [Ω].
    p : dict of str to float, optional
        Converter data (default :data:`CONVERTER`, Table 3.1).

    Returns
    -------
    numpy.ndarray, shape (2,)
        ``(di_L/dt, dV_o/dt)``.

    Notes
    -----
    Cost: O(1).
    """
    p = p or CONVERTER
    i, v = x[0], x[1]
    nv1 = p["n"] * p["V1"]
    di = beta * p["V1"] / p["L"] - 4.0 * i * v / (beta * p["T"] * (nv1 - v))
    dv = i / (p["n"] * p["Co"]) - v / (R * p["Co"])
    return np.array([di, dv])


def peak_current(beta: Any, v: Any, p: dict[str, float] | None = None) -> np.ndarray:
    """Ideal inductor peak current: (3.1) in DCM (β <= V_o/(nV1)), (3.2) in CCM.

    Parameters
    ----------
    beta : float or array_like
        Phase shift β.
    v : float or array_like
        Output voltage V_o [V].
    p : dict of str to float, optional
        Converter data (default :data:`CONVERTER`, Table 3.1).

    Returns
    -------
    numpy.ndarray
        The peak current [A], broadcast over ``beta`` and ``v``.
    """
    p = p or CONVERTER
    b, vv = np.asarray(beta, dtype=float), np.asarray(v, dtype=float)
    n, V1, L, T = p["n"], p["V1"], p["L"], p["T"]
    dcm = (n * V1 - vv) * b * T / (2 * n * L)
    ccm = (n * V1 - vv) * (vv + n * V1 * b) * T / (8 * n * L * V1)
    return np.where(b <= vv / (n * V1), dcm, ccm)


def beta_boundary(v: Any, p: dict[str, float] | None = None) -> np.ndarray:
    """DCM/CCM boundary L_βb (3.3): β = V_o / (n V1).

    Parameters
    ----------
    v : float or array_like
        Output voltage V_o [V].
    p : dict of str to float, optional
        Converter data (default :data:`CONVERTER`, Table 3.1).

    Returns
    -------
    numpy.ndarray
        β on the boundary, of the shape of ``v``.
    """
    p = p or CONVERTER
    return np.asarray(v, dtype=float) / (p["n"] * p["V1"])


def beta_ccm_limit(v: Any, ipk: float | None = None, p: dict[str, float] | None = None
                   ) -> np.ndarray:
    """CCM peak-current curve L_βc (3.4): β = 8 L i_pk / (T (nV1 - V_o)) - V_o/(nV1).

    Parameters
    ----------
    v : float or array_like
        Output voltage V_o [V].
    ipk : float, optional
        Peak-current limit [A] (default ``p["ipk"]``, 75 A).
    p : dict of str to float, optional
        Converter data (default :data:`CONVERTER`, Table 3.1).

    Returns
    -------
    numpy.ndarray
        The largest β whose CCM peak current is at most ``ipk``, of the shape of ``v``.
    """
    p = p or CONVERTER
    ipk = p["ipk"] if ipk is None else ipk
    vv = np.asarray(v, dtype=float)
    nv1 = p["n"] * p["V1"]
    return 8 * p["L"] * ipk / (p["T"] * (nv1 - vv)) - vv / nv1


def beta_dcm_limit(v: Any, ipk: float | None = None, p: dict[str, float] | None = None
                   ) -> np.ndarray:
    """DCM peak-current curve L_βd (3.5): β = 2 n L i_pk / (T (nV1 - V_o)).

    Parameters
    ----------
    v : float or array_like
        Output voltage V_o [V].
    ipk : float, optional
        Peak-current limit [A] (default ``p["ipk"]``, 75 A).
    p : dict of str to float, optional
        Converter data (default :data:`CONVERTER`, Table 3.1).

    Returns
    -------
    numpy.ndarray
        The largest β whose DCM peak current is at most ``ipk``, of the shape of ``v``.
    """
    p = p or CONVERTER
    ipk = p["ipk"] if ipk is None else ipk
    vv = np.asarray(v, dtype=float)
    return 2 * p["n"] * p["L"] * ipk / (p["T"] * (p["n"] * p["V1"] - vv))


def equilibrium_beta(v: float, R: float, p: dict[str, float] | None = None) -> tuple[float, float]:
    """Steady state of (3.6)-(3.7) at output voltage ``v``.

    Parameters
    ----------
    v : float
        Output voltage V_o [V], below ``n V1``.
    R : float
        Load resistance [Ω].
    p : dict of str to float, optional
        Converter data (default :data:`CONVERTER`, Table 3.1).

    Returns
    -------
    i_L : float
        The averaged inductor current ``n v / R`` [A].
    beta : float
        The phase shift that holds ``v`` (see docs/data_readings.md, 'DC/DC converter:
        nominal phase shift').
    """
    p = p or CONVERTER
    i = p["n"] * v / R
    b2 = 4 * i * v * p["L"] / (p["T"] * p["V1"] * (p["n"] * p["V1"] - v))
    return i, math.sqrt(b2)


def _u_nominal(nominal: str) -> float:
    if nominal == "equilibrium":
        return equilibrium_beta(CONVERTER["Vref"], CONVERTER["R"])[1]
    if nominal == "printed":
        return 0.62
    raise InvalidInputError(f"nominal must be 'equilibrium' or 'printed', got {nominal!r}")


def linear_model(Ts: float, nominal: str = "equilibrium") -> tuple[np.ndarray, np.ndarray, float]:
    """(A, B, u°) of (3.12): exact linearisation at (25, 80, u°), zero-order hold at Ts.

    Parameters
    ----------
    Ts : float
        Sampling time [s].
    nominal : {"equilibrium", "printed"}
        The nominal phase shift u°: the model's equilibrium 0.5916 or the printed 0.62.

    Returns
    -------
    A : numpy.ndarray, shape (2, 2)
        Discrete-time state matrix.
    B : numpy.ndarray, shape (2, 1)
        Discrete-time input matrix.
    u0 : float
        The nominal phase shift u°.

    Raises
    ------
    InvalidInputError
        When ``nominal`` is not one of the two readings.
    """
    u0 = _u_nominal(nominal)
    Ac, Bc = jacobians(lambda x, u: averaged_ode(x, u[0], CONVERTER["R"]),
                       np.array([25.0, 80.0]), np.array([u0]))
    A, B = zoh(Ac, Bc, Ts)
    return A, B, u0


def observer_eigenvalues(nominal: str = "equilibrium") -> dict[str, np.ndarray]:
    """Eigenvalues of the linearised plant and of the observer error with H1, H2.

    Parameters
    ----------
    nominal : {"equilibrium", "printed"}
        The nominal phase shift of the linearisation.

    Returns
    -------
    dict of str to numpy.ndarray
        ``"plant"``: eigenvalues of the continuous linearisation at (25, 80, u°);
        ``"observer"``: those of ``A_c - H C`` with the printed gains (real parts,
        sorted).

    Raises
    ------
    InvalidInputError
        When ``nominal`` is not one of the two readings.
    """
    u0 = _u_nominal(nominal)
    Ac, _ = jacobians(lambda x, u: averaged_ode(x, u[0], CONVERTER["R"]),
                      np.array([25.0, 80.0]), np.array([u0]))
    H = np.array([[CONVERTER["H1"]], [CONVERTER["H2"]]])
    C = np.array([[0.0, 1.0]])
    return {"plant": np.sort(np.linalg.eigvals(Ac).real),
            "observer": np.sort(np.linalg.eigvals(Ac - H @ C).real)}


@dataclass(frozen=True)
class DCDCSetup:
    """Scenario and MPC data (defaults: 150 µs, u° at the model equilibrium).

    Attributes
    ----------
    sampling : {"150us", "300us"}
        Reading of the controller sampling time (see docs/data_readings.md, 'DC/DC
        converter: sampling time').
    nominal : {"equilibrium", "printed"}
        Reading of the nominal phase shift u°.
    N : int
        Horizon.
    Q : (float, float)
        Diagonal of the state weight.
    W : float
        Input weight.
    ipk : float
        Peak-current limit [A] of the constraint (3.14).
    duration : float
        Closed-loop length [s].
    load_steps : tuple of (float, float)
        Piecewise-constant load: ``(start time [s], R [Ω])`` pairs in time order.
    x_init : (float, float)
        Initial plant state ``(i_L, V_o)``.
    observer_init : (float, float) or None
        Initial observer state (None: ``x_init``).
    substep : float
        Plant and observer integration step [s].
    tol : float
        KKT stopping threshold of the solver.
    name : str
        Label of the scenario.
    options : dict
        Free-form extra data (not compared, not hashed).

    Raises
    ------
    InvalidInputError
        When ``sampling`` or ``nominal`` is not one of the readings.
    """

    sampling: str = "150us"
    nominal: str = "equilibrium"
    N: int = 10
    Q: tuple[float, float] = (0.0, 0.01)
    W: float = 1.0
    ipk: float = 75.0
    duration: float = 20e-3
    load_steps: tuple[tuple[float, float], ...] = ((0.0, 6.4),)
    x_init: tuple[float, float] = (25.0, 80.0)
    observer_init: tuple[float, float] | None = None
    substep: float = 1e-6
    tol: float = 1e-8
    name: str = ""
    options: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    def __post_init__(self) -> None:
        check_choice("sampling", self.sampling, sorted(SAMPLING), where="DCDCSetup")
        _u_nominal(self.nominal)

    @property
    def Ts(self) -> float:
        """Controller sampling time [s]."""
        return SAMPLING[self.sampling]

    def load(self, t: float) -> float:
        """Load resistance at time t (piecewise constant).

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        float
            The resistance [Ω] of the last load step that started at or before ``t``.
        """
        R = self.load_steps[0][1]
        for t0, r in self.load_steps:
            if t >= t0 - 1e-12:
                R = r
        return R


def make_ocp(setup: DCDCSetup | None = None) -> tuple[OptimalControlProblem, float]:
    """The MPC problem (3.17)-(3.25) and u°.

    Parameters
    ----------
    setup : DCDCSetup, optional
        Scenario (default :class:`DCDCSetup()`).

    Returns
    -------
    ocp : OptimalControlProblem
        Two states ``(i_L - 25, V_o - 80)``, one input ``β - u°``, the bounds
        ``0 <= β <= 1`` and the CCM peak-current constraint ``E1 <= 0`` (3.14)-(3.16).
    u0 : float
        The nominal phase shift u°.
    """
    setup = setup or DCDCSetup()
    A, B, u0 = linear_model(setup.Ts, setup.nominal)
    p = CONVERTER
    nv1 = p["n"] * p["V1"]
    lim = 8 * p["n"] * p["L"] * setup.ipk / p["T"]
    Q, W = np.diag(setup.Q), setup.W

    def dyn(x: Any, u: Any) -> Any:
        return A @ x + B @ u

    def stage(x: Any, u: Any) -> Any:
        return x @ (Q @ x) + W * u[0] * u[0]

    def terminal(x: Any) -> Any:
        return 0.0 * x[0]

    def cons(x: Any, u: Any) -> Any:
        v = p["Vref"] + x[1]
        e1 = (nv1 - v) * v / p["V1"] + (nv1 - v) * (nv1 * (u0 + u[0])) / p["V1"] - lim
        return np.array([u[0] - (1.0 - u0), -u[0] - u0, e1])

    return OptimalControlProblem(2, 1, setup.N, dyn, stage, terminal, cons), u0


def _substep(i: float, v: float, beta: float, R: float, h: float, inj_i: float = 0.0,
             inj_v: float = 0.0) -> tuple[float, float]:
    """One sub-step: exact for the current (linear in i at frozen V_o), Euler for V_o."""
    p = CONVERTER
    nv1 = p["n"] * p["V1"]
    if not (0.0 <= v < nv1):
        raise NumericalError(f"DC/DC plant left the model's range: V_o = {v:.3f} V")
    b = max(beta, 1e-9)
    k = 4.0 * v / (b * p["T"] * (nv1 - v))
    src = b * p["V1"] / p["L"] + inj_i
    kh = k * h
    decay = math.exp(-kh)
    gain = h if kh < 1e-12 else -math.expm1(-kh) / k
    i_new = i * decay + src * gain
    v_new = v + h * (i_new / (p["n"] * p["Co"]) - v / (R * p["Co"]) + inj_v)
    return i_new, v_new


@dataclass
class DCDCRun:
    """Closed-loop record (arrays over sampling instants k = 0..K-1).

    Attributes
    ----------
    name : str
        Label of the scenario.
    t : numpy.ndarray
        Sampling instants [s].
    i, v : numpy.ndarray
        Plant current [A] and voltage [V].
    i_hat, v_hat : numpy.ndarray
        Observer estimates.
    beta : numpy.ndarray
        Applied phase shift.
    R : numpy.ndarray
        Load resistance [Ω].
    peak : numpy.ndarray
        Ideal peak current (3.1)/(3.2) at the applied β [A].
    beta_limit : numpy.ndarray
        The CCM peak-current limit (3.4) at the estimated voltage, capped at 1.
    log : SolveLog
        The solver's per-step record.
    sampling : str
        The sampling reading of the run.
    """

    name: str
    t: np.ndarray
    i: np.ndarray
    v: np.ndarray
    i_hat: np.ndarray
    v_hat: np.ndarray
    beta: np.ndarray
    R: np.ndarray
    peak: np.ndarray
    beta_limit: np.ndarray
    log: SolveLog
    sampling: str

    def steady_state(self, fraction: float = 0.25) -> slice:
        """Slice of the last ``fraction`` of the run.

        Parameters
        ----------
        fraction : float, default 0.25
            Share of the run, from its end.

        Returns
        -------
        slice
            Index range into the record's arrays.
        """
        return slice(int(len(self.beta) * (1 - fraction)), None)


def simulate(setup: DCDCSetup | None = None, solver: str = "inpa") -> DCDCRun:
    """Closed loop: averaged plant, nonlinear observer (3.9)-(3.11), MPC each Ts.

    Parameters
    ----------
    setup : DCDCSetup, optional
        Scenario (default :class:`DCDCSetup()`).
    solver : str, default "inpa"
        Solver name for :func:`cases.nmpc_common.make_solver`.

    Returns
    -------
    DCDCRun.  Cost: ``duration / Ts`` solver steps plus ``duration / substep``
    plant/observer sub-steps.
    """
    setup = setup or DCDCSetup()
    ocp, u0 = make_ocp(setup)
    opt = make_solver(solver, ocp, tol=setup.tol)
    p = CONVERTER
    K = int(round(setup.duration / setup.Ts))
    nsub = max(1, int(round(setup.Ts / setup.substep)))
    h = setup.Ts / nsub
    i, v = setup.x_init
    ih, vh = setup.observer_init if setup.observer_init is not None else setup.x_init
    rec = {k: np.empty(K) for k in ("t", "i", "v", "ih", "vh", "beta", "R", "peak", "blim")}
    log = SolveLog()
    for k in range(K):
        t = k * setup.Ts
        R = setup.load(t)
        xk = np.array([ih - 25.0, vh - p["Vref"]])
        res = log.call(functools.partial(opt.solve if k == 0 else opt.step, xk))
        beta = float(np.clip(u0 + res.u[0, 0], 0.0, 1.0))
        for name, val in (("t", t), ("i", i), ("v", v), ("ih", ih), ("vh", vh),
                          ("beta", beta), ("R", R)):
            rec[name][k] = val
        rec["peak"][k] = float(peak_current(beta, v))
        rec["blim"][k] = min(1.0, float(beta_ccm_limit(vh, setup.ipk)))
        for j in range(nsub):
            Rj = setup.load(t + j * h)
            e = v - vh
            i, v = _substep(i, v, beta, Rj, h)
            ih, vh = _substep(ih, vh, beta, Rj, h, p["H1"] * e, p["H2"] * e)
    return DCDCRun(setup.name, rec["t"], rec["i"], rec["v"], rec["ih"], rec["vh"], rec["beta"],
                   rec["R"], rec["peak"], rec["blim"], log, setup.sampling)


def _steady(R: float) -> tuple[float, float]:
    return equilibrium_beta(CONVERTER["Vref"], R)[0], CONVERTER["Vref"]


#: the three scenarios of 3.1.4 (figure number -> setup)
SCENARIOS: dict[str, DCDCSetup] = {
    "3.5": DCDCSetup(name="load step 12.8 → 6.4 Ω", load_steps=((0.0, 12.8), (5e-3, 6.4)),
                     x_init=_steady(12.8)),
    "3.6": DCDCSetup(name="start-up at 6.4 Ω", load_steps=((0.0, 6.4),), x_init=(0.0, 0.0)),
    "3.7": DCDCSetup(name="overload 6.4 → 1.6 Ω", load_steps=((0.0, 6.4), (5e-3, 1.6)),
                     x_init=_steady(6.4)),
}
