"""Path following of the model ship (section 3.2): LMPC and NLMPC with InPA-SQP, delay.

* Plant: the 3-DoF model (3.26), state ``(e, ψ, u, v, r)`` (cross-track error [m],
  heading [rad], surge, sway [m/s], yaw rate [rad/s]) with Table 3.3, rudder bound
  (3.27) ``|δ| <= 30°``.
* MPC model: the simplified model (3.28), state ``x = (v, r, e, ψ)`` at the nominal
  surge ``u = 0.4`` m/s; NLMPC uses (3.28) discretised by RK4, LMPC its linearisation
  at the origin (zero-order hold), both at ``Ts = 0.01`` s with ``N = 7``.
* Cost (3.29): ``x^T Q x + R δ^2`` with ``Q = diag(0, 0, 100, 800)``, terminal
  ``α x^T S_f x`` with S_f the Riccati solution of the linearised model;
  ``R = 0.5`` (NLMPC) and ``R = 0.8`` (LMPC), ``α = 1.5`` (3.2.3).
* Delay (3.2.4): the measurement is ``y(k) = x(k - d)`` with ``d = 0.3 s / Ts = 30``;
  the compensation predicts ``x(k)`` by (3.35) with the stored inputs
  (:class:`controllers.nmpc.DelayCompensator`).

Readings of the data (see ``docs/data_readings.md``, 'Model ship'):

* **Sign of the cross-track equation.**  (3.26) has ``ė = u sin ψ + v cos ψ``,
  (3.28) ``ė = u cos ψ + v sin ψ``.  With the printed (3.28) the origin is not an
  equilibrium (``ė = u`` at ``ψ = 0``) and no controller can regulate ``e`` to zero, so
  we use ``ė = u sin ψ + v cos ψ`` in both (``kinematics="sin"``, default);
  ``kinematics="printed"`` keeps (3.28) as printed (for the record).
* **Initial state** ``x0 = [2, 0, 0.5, 0, 0]`` has five entries: it is the state of
  (3.26) in its printed order ``(e, ψ, u, v, r)``, i.e. ``e = 2`` m, surge 0.5 m/s; the
  MPC state is ``(v, r, e, ψ) = (0, 0, 2, 0)``.
* **Rudder units.**  The rudder coefficients of (3.26) are two orders of magnitude
  below those of (3.28); they agree when δ is in degrees in (3.26) and in radians in
  (3.28) (yaw acceleration per radian: -0.181 vs -0.132), so the plant receives the
  MPC's δ converted to degrees.  The bound (3.27) is ``|δ| <= π/6`` rad in the MPC.
* **Propeller speed.**  U_p is not given; the "× 350" in the rudder terms suggests
  350, which would give a steady surge of 0.61 m/s.  Assumption 3.2.1 holds the surge
  constant, so we choose U_p so that the initial surge 0.5 m/s is the steady state
  (U_p ≈ 269); ``propeller_speed=350.0`` is an option.
* The heading state is written φ in the second line of (3.26) and ψ elsewhere: the
  same variable.
* Figure 3.9 compares the open-loop N = 200 solutions of the two models with the same
  weights (R = 0.5, α = 1.5).

Figures: 3.9 (open-loop commands), 3.10 (NLMPC closed loop), 3.11 (cross-track error,
LMPC vs NLMPC), 3.12 (rudder command, LMPC vs NLMPC), 3.16 (rudder with and without
delay compensation), 3.17 (cross-track error with and without); their plotting
function, closed loops and generators are in ``cases/_ship_figures.py``, imported (so
registered) with this module and re-exported here.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.nmpc import DelayCompensator, ops
from controllers.nmpc.problem import OptimalControlProblem, integrate
from robustsets.errors import InvalidInputError

from ._ship_figures import delay_pair as delay_pair
from ._ship_figures import fig_3_9 as fig_3_9
from ._ship_figures import fig_3_10 as fig_3_10
from ._ship_figures import fig_3_11 as fig_3_11
from ._ship_figures import fig_3_12 as fig_3_12
from ._ship_figures import fig_3_16 as fig_3_16
from ._ship_figures import fig_3_17 as fig_3_17
from ._ship_figures import plot_series
from .nmpc_common import SolveLog, jacobians, make_solver, riccati_terminal, total_variation, zoh

__all__ = [
    "SHIP_TABLE",
    "ModelShipSetup",
    "ShipLoop",
    "plant_ode",
    "mpc_ode",
    "steady_propeller_speed",
    "make_ocp",
    "open_loop",
    "simulate",
    "to_mpc_state",
    "plot_series",
]

#: Table 3.3
SHIP_TABLE: dict[str, float] = {
    "m": 38.0, "Iz": 2.7, "Xud": -6.8558, "Xu": 3.0211, "Xuu": -12.9059, "Xuuu": 2.7759,
    "Yvd": -17.5, "Yv": -20.5, "Yr": -0.835, "Yvv": -24.2, "Nrd": -1.2, "Nv": 1.1965,
    "Nr": -1.2522,
}
DELTA_MAX = math.radians(30.0)


def steady_propeller_speed(u: float, p: dict[str, float] | None = None) -> float:
    """Propeller speed U_p holding the surge ``u`` (> 0) constant in (3.26) (v = r = 0).

    Parameters
    ----------
    u : float
        Surge speed [m/s], positive.
    p : dict of str to float, optional
        Hydrodynamic coefficients (default :data:`SHIP_TABLE`, Table 3.3).

    Returns
    -------
    float
        The U_p whose thrust ``1.8902e-5 U_p^2`` balances the surge drag.

    Raises
    ------
    InvalidInputError
        When no positive thrust balances ``u`` (the drag is not negative).
    """
    p = p or SHIP_TABLE
    drag = p["Xu"] * u + p["Xuu"] * abs(u) * u + p["Xuuu"] * u**3
    if drag >= 0:
        raise InvalidInputError(f"steady_propeller_speed: no thrust balances u = {u}")
    return math.sqrt(-drag / 1.8902e-5)


def plant_ode(x: Any, delta_deg: Any, Up: float, p: dict[str, float] | None = None) -> Any:
    """Right-hand side of (3.26); state (e, ψ, u, v, r), rudder in degrees.

    Parameters
    ----------
    x : array_like, shape (5,)
        Plant state (cross-track error [m], heading [rad], surge, sway [m/s], yaw rate
        [rad/s]).
    delta_deg : float
        Rudder angle [deg] (see docs/data_readings.md, 'Model ship: rudder units and
        propeller speed').
    Up : float
        Propeller speed.
    p : dict of str to float, optional
        Hydrodynamic coefficients (default :data:`SHIP_TABLE`, Table 3.3).

    Returns
    -------
    numpy.ndarray, shape (5,)
        The state derivative.

    Notes
    -----
    Cost: O(1).
    """
    p = p or SHIP_TABLE
    _, psi, u, v, r = x
    d = delta_deg
    m = p["m"]
    de = u * ops.sin(psi) + v * ops.cos(psi)
    du = (m * v * r + p["Xu"] * u + p["Xuu"] * abs(u) * u + p["Xuuu"] * u**3
          + 1.8902e-5 * abs(Up) * Up) / (m - p["Xud"])
    dv = (-m * u * r + p["Yv"] * v + p["Yr"] * r + p["Yvv"] * abs(v) * v
          + (-0.0298 + 1.435e-4 * 350) * d) / (m - p["Yvd"])
    dr = (p["Nv"] * v + p["Nr"] * r + (0.0227 - 1.0002e-4 * 350) * d) / (p["Iz"] - p["Nrd"])
    return np.array([de, r, du, dv, dr])


def mpc_ode(x: Any, u_in: Any, surge: float = 0.4, kinematics: str = "sin") -> Any:
    """Right-hand side of (3.28); state (v, r, e, ψ), rudder in radians.

    Parameters
    ----------
    x : array_like, shape (4,)
        MPC state (sway, yaw rate, cross-track error, heading); numbers or sympy symbols.
    u_in : array_like, shape (1,)
        Rudder angle [rad].
    surge : float, default 0.4
        The nominal surge speed [m/s] of the simplified model.
    kinematics : {"sin", "printed"}
        Form of the cross-track equation (see docs/data_readings.md, 'Model ship:
        cross-track equation').

    Returns
    -------
    numpy.ndarray, shape (4,)
        The state derivative.

    Raises
    ------
    InvalidInputError
        When ``kinematics`` is neither ``"sin"`` nor ``"printed"``.

    Notes
    -----
    Cost: O(1).
    """
    v, r, psi = x[0], x[1], x[3]
    d = u_in[0]
    dv = 0.029975 * d - 0.31755 * v - 0.47213 * surge * r
    dr = -0.13155 * d - 0.2841 * r + 1.654175 * surge * v
    if kinematics == "sin":
        de = surge * ops.sin(psi) + v * ops.cos(psi)
    elif kinematics == "printed":
        de = surge * ops.cos(psi) + v * ops.sin(psi)
    else:
        raise InvalidInputError(f"kinematics must be 'sin' or 'printed', got {kinematics!r}")
    return np.array([dv, dr, de, r])


def to_mpc_state(xp: np.ndarray) -> np.ndarray:
    """Plant state (e, ψ, u, v, r) -> MPC state (v, r, e, ψ).

    Parameters
    ----------
    xp : numpy.ndarray, shape (5,)
        Plant state of (3.26).

    Returns
    -------
    numpy.ndarray, shape (4,)
        The MPC state of (3.28) (the surge is dropped).
    """
    return np.array([xp[3], xp[4], xp[0], xp[1]])


@dataclass(frozen=True)
class ModelShipSetup:
    """Scenario and MPC data (defaults: the readings above).

    Attributes
    ----------
    controller : {"nlmpc", "lmpc"}
        Nonlinear MPC on (3.28) or linear MPC on its linearisation.
    N : int
        Horizon.
    Ts : float
        Sampling period [s].
    R : float or None
        Rudder weight of (3.29); None: 0.5 for NLMPC, 0.8 for LMPC.
    alpha : float
        Factor of the terminal weight ``alpha * S_f``.
    Q : tuple of float
        Diagonal of the state weight of (3.29).
    surge : float
        Nominal surge speed [m/s] of the MPC model.
    kinematics : {"sin", "printed"}
        Form of the cross-track equation of the MPC model.
    x0 : tuple of float
        Initial plant state (e, ψ, u, v, r).
    propeller_speed : float or None
        Propeller speed of the plant; None: the speed that holds the initial surge.
    duration : float
        Closed-loop length [s].
    delay : float
        Observation delay [s] (3.2.4).
    compensate : bool
        Whether the delay is compensated by prediction (3.35).
    tol : float
        KKT stopping threshold of the solver.

    Raises
    ------
    InvalidInputError
        When ``controller`` is unknown, ``x0`` does not have five entries, or
        ``delay < 0``.
    """

    controller: str = "nlmpc"
    N: int = 7
    Ts: float = 0.01
    R: float | None = None
    alpha: float = 1.5
    Q: tuple[float, ...] = (0.0, 0.0, 100.0, 800.0)
    surge: float = 0.4
    kinematics: str = "sin"
    x0: tuple[float, ...] = (2.0, 0.0, 0.5, 0.0, 0.0)
    propeller_speed: float | None = None
    duration: float = 20.0
    delay: float = 0.0
    compensate: bool = False
    tol: float = 1e-8

    def __post_init__(self) -> None:
        if self.controller not in ("nlmpc", "lmpc"):
            raise InvalidInputError(
                f"ModelShipSetup: controller must be 'nlmpc' or 'lmpc', got {self.controller!r}")
        if len(self.x0) != 5:
            raise InvalidInputError("ModelShipSetup: x0 is the 5-state (e, psi, u, v, r) of (3.26)")
        if self.delay < 0:
            raise InvalidInputError(f"ModelShipSetup: delay must be >= 0, got {self.delay}")

    @property
    def rudder_weight(self) -> float:
        """R of (3.29): 0.5 for NLMPC, 0.8 for LMPC unless given."""
        if self.R is not None:
            return self.R
        return 0.5 if self.controller == "nlmpc" else 0.8

    @property
    def Up(self) -> float:
        """Propeller speed of the plant."""
        if self.propeller_speed is not None:
            return self.propeller_speed
        return steady_propeller_speed(self.x0[2])

    @property
    def delay_steps(self) -> int:
        """d of (3.30) in samples."""
        return int(round(self.delay / self.Ts))


def linearized(setup: ModelShipSetup) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of (3.28) linearised at the origin.

    Parameters
    ----------
    setup : ModelShipSetup
        Scenario (surge, kinematics and sampling period are used).

    Returns
    -------
    A : numpy.ndarray, shape (4, 4)
        Discrete-time state matrix.
    B : numpy.ndarray, shape (4, 1)
        Discrete-time input matrix.
    """
    Ac, Bc = jacobians(lambda x, u: mpc_ode(x, u, setup.surge, setup.kinematics),
                       np.zeros(4), np.zeros(1))
    return zoh(Ac, Bc, setup.Ts)


def make_ocp(setup: ModelShipSetup | None = None, N: int | None = None
             ) -> OptimalControlProblem:
    """The MPC problem (3.29) for NLMPC (RK4 of (3.28)) or LMPC (its linearisation).

    Cached on the fields the problem depends on (controller, N, Ts, R, alpha, Q, surge,
    kinematics; not x0, duration, delay, ...): the problem is compiled once (about a
    second of symbolic differentiation) and the returned object is shared, as between
    the solvers of one closed loop; treat it as read-only.

    Parameters
    ----------
    setup : ModelShipSetup, optional
        Scenario (default :class:`ModelShipSetup()`).
    N : int, optional
        Horizon, overriding ``setup.N``.

    Returns
    -------
    OptimalControlProblem
        Four states, one input, the rudder bound (3.27) as two mixed constraints.
    """
    setup = setup or ModelShipSetup()
    N = setup.N if N is None else int(N)
    return _build_ocp(ModelShipSetup(
        controller=setup.controller, N=N, Ts=setup.Ts, R=setup.rudder_weight,
        alpha=setup.alpha, Q=tuple(setup.Q), surge=setup.surge, kinematics=setup.kinematics))


@functools.lru_cache(maxsize=16)
def _build_ocp(setup: ModelShipSetup) -> OptimalControlProblem:
    N = setup.N
    A, B = linearized(setup)
    Q = np.diag(setup.Q)
    R = setup.rudder_weight
    Sf = setup.alpha * riccati_terminal(A, B, Q, np.array([[R]]))

    def stage(x: Any, u: Any) -> Any:
        return x @ (Q @ x) + R * u[0] * u[0]

    def terminal(x: Any) -> Any:
        return x @ (Sf @ x)

    def cons(x: Any, u: Any) -> Any:
        return np.array([u[0] - DELTA_MAX, -u[0] - DELTA_MAX])

    if setup.controller == "lmpc":
        return OptimalControlProblem(4, 1, N, lambda x, u: A @ x + B @ u, stage, terminal, cons)

    def ode(x: Any, u: Any) -> Any:
        return mpc_ode(x, u, setup.surge, setup.kinematics)

    return OptimalControlProblem.from_continuous(4, 1, N, ode, stage, terminal, cons,
                                                 dt=setup.Ts, method="rk4")


def open_loop(setup: ModelShipSetup, N: int = 200) -> Any:
    """The open-loop optimal command for the initial state (Fig. 3.9).

    Parameters
    ----------
    setup : ModelShipSetup
        Scenario.
    N : int, default 200
        Horizon.

    Returns
    -------
    NMPCResult
        InPA-SQP's solution from the MPC state of ``setup.x0``.
    """
    ocp = make_ocp(setup, N)
    opt = make_solver("inpa", ocp, tol=1e-8, max_iter=300)
    return opt.solve(to_mpc_state(np.array(setup.x0)))


@dataclass
class ShipLoop:
    """Closed-loop record of one model-ship MPC run.

    Attributes
    ----------
    t : numpy.ndarray, shape (K + 1,)
        Sample times [s].
    x : numpy.ndarray, shape (K + 1, 5)
        Plant states of (3.26).
    delta : numpy.ndarray, shape (K,)
        Rudder commands [rad].
    log : SolveLog
        The solver's per-step record.
    setup : ModelShipSetup
        The scenario that was run.
    """

    t: np.ndarray
    x: np.ndarray
    delta: np.ndarray
    log: SolveLog
    setup: ModelShipSetup

    @property
    def rudder_total_variation(self) -> float:
        """Total variation of the rudder command [rad]."""
        return total_variation(self.delta)


def simulate(setup: ModelShipSetup | None = None, solver: str = "inpa",
             ocp: OptimalControlProblem | None = None) -> ShipLoop:
    """Closed loop of the MPC on the plant (3.26), with optional observation delay.

    Parameters
    ----------
    setup : ModelShipSetup, optional
        Scenario (default :class:`ModelShipSetup()`).
    solver : str, default "inpa"
        Solver name for :func:`cases.nmpc_common.make_solver`.
    ocp : OptimalControlProblem, optional
        A problem built by :func:`make_ocp` for this setup, to re-use.

    Returns
    -------
    ShipLoop.  Cost: ``duration / Ts`` solver steps (+ d model steps each with the
    delay compensation).
    """
    setup = setup or ModelShipSetup()
    ocp = ocp or make_ocp(setup)
    opt = make_solver(solver, ocp, tol=setup.tol)
    K = int(round(setup.duration / setup.Ts))
    d = setup.delay_steps
    Up = setup.Up
    comp = DelayCompensator(ocp.model.dynamics_point, 4, 1, d) if setup.compensate else None
    x = np.empty((K + 1, 5))
    delta = np.empty(K)
    x[0] = setup.x0
    log = SolveLog()

    def pode(xx: Any, uu: Any) -> Any:
        return plant_ode(xx, uu[0], Up)

    for k in range(K):
        y = to_mpc_state(x[max(k - d, 0)])
        x_est = comp.predict(y) if comp is not None else y
        res = log.call(functools.partial(opt.solve if k == 0 else opt.step, x_est))
        delta[k] = float(res.u[0, 0])
        if comp is not None:
            comp.record(np.array([delta[k]]))
        x[k + 1] = integrate(pode, x[k], np.array([math.degrees(delta[k])]), setup.Ts, "rk4")
    return ShipLoop(np.arange(K + 1) * setup.Ts, x, delta, log, setup)
