"""The comparison problems of the NMPC loop bench (issue 18): one definition, two transcriptions.

Each :class:`LoopProblem` is written once -- right-hand side, stage and terminal cost with
:mod:`controllers.nmpc.ops` and element arithmetic, so the same Python functions evaluate
on numbers, on sympy symbols (our tracing) and on CasADi ``SX`` elements -- and turned into

* :meth:`LoopProblem.ocp`: an :class:`~controllers.nmpc.OptimalControlProblem` (one RK4
  or explicit-Euler step per sample, :attr:`LoopProblem.method`; input bounds as mixed
  constraints ``C(x, u) <= 0`` at k = 0..N-1,
  state bounds as ``Cbar(x) <= 0`` at k = 1..N);
* :func:`casadi_nlp`: the multiple-shooting NLP of the *same* per-step problem for CasADi
  (the same RK4 or Euler step, the same costs; the input and state bounds as simple bounds
  ``lbx/ubx`` on the same stages, the initial state as the parameter ``p``).

The closed loop (bench/nmpc_loop_bench.py) drives :meth:`LoopProblem.plant` -- the model
with a 10 % weaker input gain, integrated with four RK4 substeps -- and adds the
disturbances :attr:`LoopProblem.kicks` (state jumps) so that bounds become active again
after the first transient.  Problems are bench material, not cases (``cases/`` holds
the dissertation's examples).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cases.ship_steering import GLOBALIZATIONS, ship_ode
from controllers.nmpc import OptimalControlProblem, integrate, ops

# the cart-pole's right-hand side is the robustness tests' (one model, as
# bench/nmpc_robustness_bench.py reads it)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "nmpc"))
from robustness_problems import cart_ode

#: input gain of the plant relative to the model (10 % plant mismatch)
MISMATCH = 0.9


@dataclass(frozen=True)
class LoopProblem:
    """One closed-loop comparison problem (see the module docstring)."""

    name: str
    nx: int
    nu: int
    N: int
    dt: float
    ode: Callable[[Any, Any], Any]
    stage_cost: Callable[[Any, Any], Any]
    terminal_cost: Callable[[Any], Any]
    u_lo: np.ndarray
    u_hi: np.ndarray
    x0: np.ndarray
    #: lower bounds on the states at k = 1..N (-inf: none)
    x_lo: np.ndarray | None = None
    #: step index -> state jump added to the plant state before that step's measurement
    kicks: dict[int, np.ndarray] = field(default_factory=dict)
    #: cold-start rule of the off-line k = 0 solve (the solvers' ``initialization``)
    initialization: str = "auto"
    #: the model's discretisation, one step per sample: "rk4" or "euler"
    method: str = "rk4"
    #: further options of our two solvers (e.g. the ship's globalisation)
    options: dict[str, str] = field(default_factory=dict)

    def ocp(self) -> OptimalControlProblem:
        """The per-step problem as an OptimalControlProblem (traced, generated derivatives)."""
        lo, hi = self.u_lo, self.u_hi

        def cons(x: Any, u: Any) -> Any:
            return np.array([u[i] - hi[i] for i in range(self.nu)]
                            + [lo[i] - u[i] for i in range(self.nu)])

        state = None
        if self.x_lo is not None:
            idx = [i for i in range(self.nx) if np.isfinite(self.x_lo[i])]
            xl = self.x_lo

            def state(x: Any) -> Any:
                return np.array([xl[i] - x[i] for i in idx])

        return OptimalControlProblem.from_continuous(
            self.nx, self.nu, self.N, self.ode, self.stage_cost, self.terminal_cost,
            cons, state, dt=self.dt, method=self.method)

    def plant(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The true system: input gain :data:`MISMATCH`, four RK4 substeps per sample."""
        return np.asarray(integrate(lambda xx, uu: self.ode(xx, MISMATCH * uu), x, u,
                                    self.dt, "rk4", 4), float)


# ---------------------------------------------------------------------------- Van der Pol
def _vdp_ode(x: Any, u: Any) -> Any:
    return np.array([(1 - x[1] * x[1]) * x[0] - x[1] + u[0], x[0]])


def van_der_pol(N: int = 20, dt: float = 0.2) -> LoopProblem:
    """Van der Pol oscillator regulated to 0 with x1 >= -0.4 and u in [-1, 0.75].

    Stage cost dt (|x|^2 + u^2), terminal cost 5 |x|^2; start (0, 0.7); kicks of +0.6
    in x2 at steps 20 and 40 (each drives x1 onto its bound and u onto a limit)."""
    return LoopProblem(
        "Van der Pol x1 >= -0.4", 2, 1, N, dt, _vdp_ode,
        lambda x, u: dt * (x[0] * x[0] + x[1] * x[1] + u[0] * u[0]),
        lambda x: 5.0 * (x[0] * x[0] + x[1] * x[1]),
        np.array([-1.0]), np.array([0.75]), np.array([0.0, 0.7]),
        x_lo=np.array([-0.4, -np.inf]),
        kicks={20: np.array([0.0, 0.6]), 40: np.array([0.0, 0.6])})


# ------------------------------------------------------------------------------ cart-pole
CART_W = (1.0, 10.0, 0.1, 0.1)


def _cart_quad(x: Any) -> Any:
    return sum(w * x[i] * x[i] for i, w in enumerate(CART_W))


def cart_pole(N: int = 30, dt: float = 0.1) -> LoopProblem:
    """Cart-pole (angle 0 upright) balanced from a 0.25 rad tilt with |F| <= 4 N.

    Stage cost dt (x^T W x + 0.01 F^2), W = diag(1, 10, 0.1, 0.1), terminal 10 x^T W x;
    kicks of 0.5 rad/s on the pole at steps 20 and 40.  The k = 0 solve starts lifted
    (every node at x0): from the rollout of u = 0 the pole falls and local solvers find
    the pole-down minimum (tests/nmpc/robustness_problems.py, cart_pole)."""
    return LoopProblem(
        "cart-pole |F| <= 4", 4, 1, N, dt, cart_ode,
        lambda x, u: dt * (_cart_quad(x) + 0.01 * u[0] * u[0]),
        lambda x: 10.0 * _cart_quad(x),
        np.array([-4.0]), np.array([4.0]), np.array([0.0, 0.2, 0.0, 0.0]),
        kicks={20: np.array([0.0, 0.0, 0.0, 0.8]), 40: np.array([0.0, 0.0, 0.0, -0.8])},
        initialization="lifted")


# ------------------------------------------------------------------------------- unicycle
#: reference speed and turn rate of the tracked unicycle
V_REF, W_REF = 1.0, 0.3


def _unicycle_ode(x: Any, u: Any) -> Any:
    """Tracking error (e_x, e_y, e_theta) of a unicycle in the reference's frame."""
    return np.array([u[1] * x[1] + V_REF * ops.cos(x[2]) - u[0],
                     -u[1] * x[0] + V_REF * ops.sin(x[2]),
                     W_REF - u[1]])


def unicycle(N: int = 25, dt: float = 0.1) -> LoopProblem:
    """Unicycle tracking a circle (v_r = 1, w_r = 0.3), inputs v in [0, 1.5], |w| <= 1.

    State: the tracking error in the reference's frame; stage cost dt (|e|^2 + 0.1
    |u - u_r|^2), terminal 5 |e|^2; start (-1, 1, 0.5); lateral kicks at 20 and 40."""
    def stage(x: Any, u: Any) -> Any:
        return dt * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
                     + 0.1 * ((u[0] - V_REF) ** 2 + (u[1] - W_REF) ** 2))

    return LoopProblem(
        "unicycle (2 inputs)", 3, 2, N, dt, _unicycle_ode, stage,
        lambda x: 5.0 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]),
        np.array([0.0, -1.0]), np.array([1.5, 1.0]), np.array([-1.0, 1.0, 0.5]),
        kicks={20: np.array([0.0, 0.8, 0.0]), 40: np.array([0.0, -0.8, 0.0])})


# ------------------------------------------------------------------------------- the ship
def ship(N: int = 140, dt: float = 0.1) -> LoopProblem:
    """The ship-steering problem of the NMPC bench's "ship MPC step N=140" row, in a loop.

    The per-step problem of ``bench/nmpc_bench.py::ship_ocp`` -- (2.87)-(2.90), explicit
    Euler with T = 0.1 min, stage cost 0.1 u_r^2 + 10 (u_t^2 + 0.01^2)^{3/4}, terminal cost
    2000 |p|^2, 0.02 <= u_r <= 0.61, |u_t| <= 0.215 -- with this module's plant (10 %
    weaker inputs, RK4 substeps of the ODE, so the Euler model is a second mismatch) and
    kicks of the heading at steps 20 and 40.  The largest problem of the loop bench
    (5 states, 2 inputs, N = 140).  Our solvers use the ship case's "filter" options
    (inertia convexification, filter line search): with the default merit line search
    the k = 0 solve from the rollout needs 889 QP solves and a step of the loop 2373.
    The problem is not convex and has several local minima: after the kick at step 40
    every solver still converges, but warm-started from different iterates IPOPT reaches
    other KKT points than our two solvers (measured: InPA-SQP's cost at the same state
    above IPOPT's by up to 0.24 of ~75-90), so IPOPT's input agreement to 1e-6 is not
    expected there."""
    return LoopProblem(
        "ship steering", 5, 2, N, dt, ship_ode,
        lambda x, u: 0.1 * u[0] ** 2 + 10.0 * ops.smooth_pow_abs(u[1], 1.5, 1e-2),
        lambda x: 2000.0 * (x[0] ** 2 + x[1] ** 2),
        np.array([0.02, -0.215]), np.array([0.61, 0.215]),
        np.array([3.0, 0.0, np.pi / 3, 0.0, 0.25]),
        kicks={20: np.array([0.0, 0.0, 0.3, 0.0, 0.0]),
               40: np.array([0.0, 0.0, -0.3, 0.0, 0.0])},
        method="euler", options=dict(GLOBALIZATIONS["filter"]))


def problems() -> list[LoopProblem]:
    """The three problem classes of issue 18, in the order of its table, then the ship."""
    return [van_der_pol(), cart_pole(), unicycle(), ship()]


# ----------------------------------------------------------------- CasADi transcription
def casadi_nlp(p: LoopProblem) -> dict[str, Any]:
    """The multiple-shooting NLP of ``p``'s per-step problem for CasADi.

    Variables w = (x_0, u_0, x_1, u_1, ..., x_N), constraints g = (x_0 - p,
    F(x_k, u_k) - x_{k+1} for k < N) = 0 with F one RK4 step of ``p.ode`` (one Euler step
    when ``p.method`` is "euler"); the bounds of
    u_k (k < N) and of x_k (k >= 1) as ``lbx/ubx``.  Returns the ``nlp`` dict and the
    ``lbx, ubx, lbg, ubg`` arrays (NumPy)."""
    from bench._casadi_ocp import casadi_module

    ca = casadi_module()
    nx, nu, N, dt = p.nx, p.nu, p.N, p.dt
    X, U = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    xe, ue = [X[i] for i in range(nx)], [U[i] for i in range(nu)]
    ode = ca.Function("ode", [X, U], [ca.vertcat(*p.ode(xe, ue))])
    if p.method == "euler":
        F = ca.Function("F", [X, U], [X + dt * ode(X, U)])
    else:
        k1 = ode(X, U)
        k2 = ode(X + dt / 2 * k1, U)
        k3 = ode(X + dt / 2 * k2, U)
        k4 = ode(X + dt * k3, U)
        F = ca.Function("F", [X, U], [X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    L = ca.Function("L", [X, U], [p.stage_cost(xe, ue)])
    Phi = ca.Function("Phi", [X], [p.terminal_cost(xe)])
    P = ca.SX.sym("p", nx)
    xs = [ca.SX.sym(f"x{k}", nx) for k in range(N + 1)]
    us = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
    J: Any = Phi(xs[N])
    g = [xs[0] - P]
    w: list[Any] = []
    x_lo = p.x_lo if p.x_lo is not None else np.full(nx, -np.inf)
    lbx: list[float] = []
    ubx: list[float] = []
    for k in range(N):
        J += L(xs[k], us[k])
        g.append(F(xs[k], us[k]) - xs[k + 1])
        w += [xs[k], us[k]]
        lbx += ([-np.inf] * nx if k == 0 else list(x_lo)) + list(p.u_lo)
        ubx += [np.inf] * (nx + nu)
        ubx[-nu:] = list(p.u_hi)
    w.append(xs[N])
    lbx += list(x_lo)
    ubx += [np.inf] * nx
    return {"nlp": {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": P},
            "lbx": np.array(lbx), "ubx": np.array(ubx),
            "lbg": np.zeros(nx * (N + 1)), "ubg": np.zeros(nx * (N + 1))}


def casadi_shift(p: LoopProblem, wv: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The shifted warm start (primal w, bound multipliers, constraint multipliers).

    Every stage block moves one stage forward, the last stage is repeated (the same
    shift as the solvers' ``step``)."""
    s = p.nx + p.nu
    wv, lam_x, lam_g = (np.asarray(a, float).ravel() for a in (wv, lam_x, lam_g))
    w_new = np.concatenate([wv[s:], wv[-s:]])  # (x_1, u_1, ..., x_N, u_{N-1}, x_N)
    lx = np.concatenate([lam_x[s:], lam_x[-s:]])
    lg = np.concatenate([lam_g[p.nx:], lam_g[-p.nx:]])
    return w_new, lx, lg
