"""Shared helpers of the NMPC tests: random QP data, dense KKT reference, small models."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace
from typing import Any

import numpy as np

from cases.inverted_pendulum import benchmark_ocp
from cases.inverted_pendulum import pendulum_ode as pendulum_ode  # re-exported for the tests
from controllers.nmpc import ops
from controllers.nmpc.engine.active_set import QPOptions, solve_qp
from controllers.nmpc.engine.eqp import EQPData
from controllers.nmpc.engine.factorization import StageKind
from controllers.nmpc.engine.iterate import Iterate
from controllers.nmpc.engine.recursion import factorize
from robustsets.tolerance import DEFAULT


def assert_close(a: np.ndarray, b: np.ndarray, name: str, rel: float = 1e-12) -> None:
    """max|a - b| <= rel * max(1, max|b|), with the error in the message."""
    scale = max(1.0, float(np.abs(b).max(initial=0.0)))
    err = float(np.abs(a - b).max(initial=0.0))
    assert err <= rel * scale, f"{name}: {err:.3e} > {rel:.0e} * {scale:.3g}"


def determined(fac) -> set[int]:
    """The stages a (compiled) factorisation solved as DETERMINED."""
    return set(np.flatnonzero(fac.kinds == StageKind.DETERMINED).tolist())


def random_eqp(
    rng: np.random.Generator,
    N: int,
    nx: int,
    nu: int,
    nc: int,
    ncs: int,
    Wc: np.ndarray | None = None,
    Wb: np.ndarray | None = None,
    affine: bool = True,
) -> EQPData:
    """Random convex EQP data with the given working sets (Z_uu > 0 by construction)."""

    def spd(n: int, shift: float = 0.5) -> np.ndarray:
        A = rng.standard_normal((n, n))
        return A @ A.T / n + shift * np.eye(n)

    fx = 0.7 * rng.standard_normal((N, nx, nx)) / np.sqrt(nx)
    fu = rng.standard_normal((N, nx, nu))
    Hxx = np.empty((N, nx, nx))
    Hxu = np.empty((N, nx, nu))
    Huu = np.empty((N, nu, nu))
    for k in range(N):
        M = spd(nx + nu)
        Hxx[k], Hxu[k], Huu[k] = M[:nx, :nx], M[:nx, nx:], M[nx:, nx:]
    scale = 1.0 if affine else 0.0
    return EQPData(
        fx=fx, fu=fu, Hxx=Hxx, Hxu=Hxu, Huu=Huu, S_N=spd(nx),
        hx=scale * rng.standard_normal((N + 1, nx)) * np.r_[0.0, np.ones(N)][:, None],
        hu=scale * rng.standard_normal((N, nu)),
        d=scale * rng.standard_normal((N, nx)),
        Cx=rng.standard_normal((N, nc, nx)), Cu=rng.standard_normal((N, nc, nu)),
        c=scale * rng.standard_normal((N, nc)),
        Cbx=rng.standard_normal((N + 1, ncs, nx)), cb=scale * rng.standard_normal((N + 1, ncs)),
        Wc=np.zeros((N, nc), bool) if Wc is None else Wc,
        Wb=np.zeros((N + 1, ncs), bool) if Wb is None else Wb,
    )


def dense_eqp_solve(data: EQPData, dx0: np.ndarray):
    """Solve the EQP as one dense KKT system; returns (dx, du, dlam, dmu, dmub)."""
    N, nx, _ = data.fx.shape
    nu = data.fu.shape[2]
    nz = (N + 1) * nx + N * nu

    def ix(k: int) -> slice:
        return slice(k * nx, (k + 1) * nx)

    def iu(k: int) -> slice:
        o = (N + 1) * nx
        return slice(o + k * nu, o + (k + 1) * nu)

    H = np.zeros((nz, nz))
    g = np.zeros(nz)
    for k in range(N):
        H[ix(k), ix(k)] = data.Hxx[k]
        H[ix(k), iu(k)] = data.Hxu[k]
        H[iu(k), ix(k)] = data.Hxu[k].T
        H[iu(k), iu(k)] = data.Huu[k]
        g[ix(k)] = data.hx[k]
        g[iu(k)] = data.hu[k]
    H[ix(N), ix(N)] = data.S_N
    g[ix(N)] = data.hx[N]
    rows: list[np.ndarray] = []
    rhs: list[float] = []
    tags: list[tuple[str, int, int]] = []  # (kind, stage or index, row)
    for i in range(nx):  # dx(0) = dx0
        r = np.zeros(nz)
        r[k0 := i] = 1.0
        del k0
        rows.append(r)
        rhs.append(dx0[i])
        tags.append(("x0", i, 0))
    for k in range(N):  # dx(k+1) - fx dx - fu du = d
        for i in range(nx):
            r = np.zeros(nz)
            r[ix(k + 1).start + i] = 1.0
            r[ix(k)] -= data.fx[k, i]
            r[iu(k)] -= data.fu[k, i]
            rows.append(r)
            rhs.append(data.d[k, i])
            tags.append(("dyn", k, i))
        for j in np.flatnonzero(data.Wc[k]):
            r = np.zeros(nz)
            r[ix(k)] = data.Cx[k, j]
            r[iu(k)] = data.Cu[k, j]
            rows.append(r)
            rhs.append(-data.c[k, j])
            tags.append(("c", k, int(j)))
    for k in range(1, N + 1):
        for j in np.flatnonzero(data.Wb[k]):
            r = np.zeros(nz)
            r[ix(k)] = data.Cbx[k, j]
            rows.append(r)
            rhs.append(-data.cb[k, j])
            tags.append(("b", k, int(j)))
    A = np.array(rows)
    b = np.array(rhs)
    m = A.shape[0]
    KKT = np.block([[H, A.T], [A, np.zeros((m, m))]])
    sol = np.linalg.solve(KKT, np.concatenate([-g, b]))
    z, nu_ = sol[:nz], sol[nz:]
    dx = z[: (N + 1) * nx].reshape(N + 1, nx)
    du = z[(N + 1) * nx :].reshape(N, nu)
    dlam = np.zeros((N + 1, nx))
    dmu = np.zeros(data.c.shape)
    dmub = np.zeros(data.cb.shape)
    for t, v in zip(tags, nu_, strict=True):
        if t[0] == "x0":
            dlam[0, t[1]] = -v
        elif t[0] == "dyn":
            dlam[t[1] + 1, t[2]] = -v
        elif t[0] == "c":
            dmu[t[1], t[2]] = v
        else:
            dmub[t[1], t[2]] = v
    return dx, du, dlam, dmu, dmub, np.linalg.matrix_rank(A) == m


# ---------------------------------------------------------------- small test problems
# the pendulum model and its test problem are the case's (one definition)


def pendulum_ocp(N: int = 12, umax: float = 2.0, cart_max: float | None = 0.35):
    """Small upright-pendulum problem: RK4 at 0.1 s, |u| <= umax, optional x3 <= cart_max."""
    return benchmark_ocp(N, umax, cart_max)


SHIP = {"a": 1.084, "b": 0.62, "c": 3.553, "r1": -0.0375, "r3": 0.0, "f": 0.86, "W": 0.067}


def ship_ode(x, u):
    """Ship model (2.87) with the parameters of Table I (time in minutes)."""
    p = SHIP
    turn = p["r1"] * x[3] + p["r3"] * x[3] ** 3
    return np.array([
        x[4] * ops.cos(x[2]) - turn * ops.sin(x[2]),
        x[4] * ops.sin(x[2]) + turn * ops.cos(x[2]),
        x[3],
        -p["a"] * x[3] - p["b"] * x[3] ** 3 + p["c"] * u[0],
        -p["f"] * x[4] - p["W"] * x[3] ** 2 + u[1],
    ])


def ship_ocp(N: int = 25, dt: float = 0.1):
    """Ship-steering-like problem (2.88)-(2.90): Euler, smooth |u_t|^{3/2}, rudder bounds."""
    from controllers.nmpc import OptimalControlProblem

    return OptimalControlProblem.from_continuous(
        5, 2, N, ship_ode,
        stage_cost=lambda x, u: 0.1 * u[0] ** 2 + 10.0 * ops.smooth_pow_abs(u[1], 1.5, 1e-2),
        terminal_cost=lambda x: 20.0 * (x[0] ** 2 + x[1] ** 2),
        constraints=lambda x, u: np.array([0.02 - u[0], u[0] - 0.61, u[1] - 0.215,
                                           -u[1] - 0.215]),
        dt=dt, method="euler",
    )


def independent_kkt(ocp, res, h: float = 1e-6):
    """KKT check with the user's functions and central differences (not the solver's code).

    Returns the max-norms of stationarity of the Lagrangian, primal infeasibility
    (dynamics, initial state, inequalities), dual infeasibility and complementarity.
    """
    N, nx, nu = ocp.N, ocp.nx, ocp.nu
    x, u, lam, mu, mub = res.x, res.u, res.lam, res.mu, res.mubar
    f = ocp.model.dynamics_point
    L, Phi = ocp.stage_cost, ocp.terminal_cost
    C, Cb = ocp.constraints, ocp.state_constraints

    def lag(z):
        xx = z[: (N + 1) * nx].reshape(N + 1, nx)
        uu = z[(N + 1) * nx :].reshape(N, nu)
        v = float(Phi(xx[N]))
        for k in range(N):
            v += float(L(xx[k], uu[k]))
            v += lam[k + 1] @ (f(xx[k], uu[k]) - xx[k + 1])
            if C is not None:
                v += mu[k] @ np.asarray(C(xx[k], uu[k]), float)
        if Cb is not None:
            for k in range(1, N + 1):
                v += mub[k] @ np.asarray(Cb(xx[k]), float)
        return v

    z = np.concatenate([x.ravel(), u.ravel()])
    g = np.empty_like(z)
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = h
        g[i] = (lag(z + e) - lag(z - e)) / (2 * h)
    g[:nx] = 0.0  # x(0) is fixed by x(0) = x0 (its multiplier lambda(0) is free)
    defects = np.array([f(x[k], u[k]) - x[k + 1] for k in range(N)])
    cv = np.array([np.asarray(C(x[k], u[k]), float) for k in range(N)]) if C else np.zeros((N, 0))
    bv = (np.array([np.asarray(Cb(x[k]), float) for k in range(1, N + 1)]) if Cb
          else np.zeros((N, 0)))
    primal = max(np.max(np.abs(defects)), np.max(np.abs(x[0] - res.x0)),
                 np.max(cv, initial=0.0), np.max(bv, initial=0.0))
    dual = max(np.max(-mu, initial=0.0), np.max(-mub[1:], initial=0.0))
    comp = max(np.max(np.abs(mu * cv), initial=0.0), np.max(np.abs(mub[1:] * bv), initial=0.0))
    return {"stationarity": float(np.max(np.abs(g))), "primal": float(primal),
            "dual": float(dual), "complementarity": float(comp)}


def scipy_single_shooting(ocp, x0, u_guess):
    """Independent NLP solve: SLSQP over the inputs, states by simulation."""
    from scipy.optimize import minimize

    N, nu = ocp.N, ocp.nu

    def roll(v):
        return ocp.simulate(x0, v.reshape(N, nu))

    def obj(v):
        xx = roll(v)
        uu = v.reshape(N, nu)
        return sum(float(ocp.stage_cost(xx[k], uu[k])) for k in range(N)) + float(
            ocp.terminal_cost(xx[N]))

    def cons(v):
        xx = roll(v)
        uu = v.reshape(N, nu)
        out = []
        if ocp.constraints is not None:
            out += [np.asarray(ocp.constraints(xx[k], uu[k]), float) for k in range(N)]
        if ocp.state_constraints is not None:
            out += [np.asarray(ocp.state_constraints(xx[k]), float) for k in range(1, N + 1)]
        return -np.concatenate(out) if out else np.zeros(0)

    r = minimize(obj, u_guess.ravel(), method="SLSQP",
                 constraints=[{"type": "ineq", "fun": cons}],
                 options={"ftol": 1e-13, "maxiter": 500})
    return r.x.reshape(N, nu), r


#: the fields of a Linearization that are arrays
LINEARIZATION_FIELDS = ("F", "L", "C", "fx", "fu", "Lx", "Lu", "Cx", "Cu", "Hxx", "Hxu", "Huu",
                        "Cb", "Cbx", "Phix", "Sxx_N", "Hu", "hx", "defect")


def discrete_ocp(N: int = 4):
    """Discrete dynamics, nu = 2, mixed and state constraints (the ``lin_full`` driver)."""
    from controllers.nmpc import OptimalControlProblem

    return OptimalControlProblem(
        2, 2, N,
        dynamics=lambda x, u: np.array([x[0] + 0.1 * x[1] * u[1],
                                        0.9 * x[1] + 0.2 * ops.sin(x[0]) + u[0]]),
        stage_cost=lambda x, u: x @ x + u[0] ** 2 + 0.5 * u[1] ** 2 + x[0] * u[1],
        terminal_cost=lambda x: 2.0 * x @ x + ops.cos(x[1]),
        constraints=lambda x, u: np.array([u[0] - 1.0, x[0] * u[1] - 0.5]),
        state_constraints=lambda x: np.array([x[1] ** 2 - 1.0]),
    )


def discrete_unconstrained_ocp(N: int = 4):
    """Discrete dynamics without any constraints (nc = ncs = 0)."""
    from controllers.nmpc import OptimalControlProblem

    return OptimalControlProblem(
        1, 1, N, dynamics=lambda x, u: np.array([x[0] + 0.1 * ops.tanh(u[0])]),
        stage_cost=lambda x, u: x[0] ** 2 + u[0] ** 2, terminal_cost=lambda x: x[0] ** 4,
    )


def rk4_substeps_ocp(N: int = 5):
    """RK4 with 2 sub-steps and two state rows, no mixed constraint (nc = 0)."""
    from controllers.nmpc import OptimalControlProblem

    return OptimalControlProblem.from_continuous(
        2, 1, N, lambda x, u: np.array([x[1], -ops.sin(x[0]) + u[0] * x[1]]),
        stage_cost=lambda x, u: x @ x + 0.1 * u[0] ** 2,
        terminal_cost=lambda x: 5.0 * x @ x,
        state_constraints=lambda x: np.array([x[0] * x[1] - 1.0, -x[0] - 2.0]),
        dt=0.2, method="rk4", substeps=2,
    )


def random_point(ocp, seed, scale=1.0):
    """A random (x, u, λ, μ ≥ 0, μ̄ ≥ 0) of ``ocp``'s shapes (states and inputs scaled by
    ``scale``), for evaluating a linearisation away from any solution."""
    rng = np.random.default_rng(seed)
    N, nx, nu, nc, ncs = ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs
    return (scale * 0.5 * rng.standard_normal((N + 1, nx)),
            scale * 0.5 * rng.standard_normal((N, nu)), rng.standard_normal((N + 1, nx)),
            np.abs(rng.standard_normal((N, nc))), np.abs(rng.standard_normal((N + 1, ncs))))


# ------------------------------------------------ random QPs of the working-set loop
def _none_rule(data: Any, force_project: bool = False) -> tuple[Any, bool]:
    """The SQP's "none" rule: the QP as it is (NumericalError when not convex)."""
    return factorize(data, DEFAULT, convexify=False, regularization=1e-8, reuse=True), False


def random_qp_args(seed: int, N: int, nx: int, nu: int, nc: int, ncs: int,
                   bounds: bool = False):
    """A random convex QP with violated linearised rows, as solve_qp's arguments
    (``bounds``: the mixed rows are input bounds |δu_i + u_i| <= b_i, nc = 2 nu)."""
    rng = np.random.default_rng(seed)
    data = random_eqp(rng, N, nx, nu, nc, ncs)
    if bounds:
        assert nc == 2 * nu
        data.Cx[...] = 0.0
        data.Cu[...] = np.concatenate([np.eye(nu), -np.eye(nu)])
        data.c[...] = -rng.uniform(0.05, 1.0, (N, nc))
    return qp_args_of(rng, data, 0.3)


def qp_args_of(rng: np.random.Generator, data: EQPData, x0_noise: float):
    """solve_qp's (ocp, lin, it, x0, data) for the QP ``data``: its rows and values as the
    linearisation, a random iterate with empty working sets and zero multipliers, and x0
    its x(0) plus ``x0_noise`` times a standard normal vector."""
    N, nx, nu = data.fx.shape[0], data.fx.shape[1], data.fu.shape[2]
    nc, ncs = data.Cx.shape[1], data.Cbx.shape[1]
    lin = SimpleNamespace(C=data.c.copy(), Cx=data.Cx, Cu=data.Cu, Cb=data.cb.copy(),
                          Cbx=data.Cbx)
    ocp = SimpleNamespace(N=N, nx=nx, nu=nu, nc=nc, ncs=ncs)
    x = rng.standard_normal((N + 1, nx))
    it = Iterate(x, np.zeros((N, nu)), np.zeros((N + 1, nx)), np.zeros((N, nc)),
                 np.zeros((N + 1, ncs)), np.zeros((N, nc), bool),
                 np.zeros((N + 1, ncs), bool))
    x0 = x[0] + x0_noise * rng.standard_normal(nx)
    return ocp, lin, it, x0, data


def solve_random_qp(args: tuple[Any, ...], on: bool, budget: int = 60,
                    strategy: str = "exchange") -> Any:
    """solve_qp on :func:`random_qp_args` with the compiled loops on or off (the "none"
    convexification rule)."""
    ocp, lin, it, x0, data = args
    opts = QPOptions(tol=1e-9, tolerance=DEFAULT, compiled_exchange=on,
                     project_on_failure=False, strategy=strategy)  # (the "none" rule)
    fresh = dataclasses.replace(data, Wc=data.Wc.copy(), Wb=data.Wb.copy())  # own cache
    return solve_qp(ocp, lin, it, x0, fresh, budget, opts, _none_rule)


def same_qp_outcome(a: Any, b: Any) -> None:
    """Assert two QPOutcomes agree: status, counts and working sets exactly, the solution
    and gains to 1e-12 (relative)."""
    assert (a.status, a.solves, a.adds, a.drops, a.bland) == (
        b.status, b.solves, b.adds, b.drops, b.bland)
    assert np.array_equal(a.work.Wc, b.work.Wc) and np.array_equal(a.work.Wb, b.work.Wb)
    if b.sol is None:
        assert a.sol is None
        return
    for f in ("dx", "du", "dlam", "dmu", "dmub"):
        assert_close(getattr(a.sol, f), getattr(b.sol, f), f)
    assert_close(a.fac.K, b.fac.K, "K")
    assert_close(a.fac.kff, b.fac.kff, "kff")
    assert_close(a.fac.Sa, b.fac.Sa, "Sa")
    assert np.array_equal(a.fac.kinds, b.fac.kinds)
    if a.point is not None:
        assert_close(a.point[0], b.point[0], "point dx")


class PhaseEnds:
    """Records how every call of one compiled phase of ``controllers.nmpc.compiled.qp``
    (``"compiled_exchange"`` or ``"compiled_primal"``) ended: its status, in ``ends``.
    The phase is wrapped through ``monkeypatch`` (undone with it)."""

    def __init__(self, monkeypatch: Any, phase: str = "compiled_exchange") -> None:
        from controllers.nmpc.compiled import qp as qp_driver

        self.ends: list[str] = []
        real = getattr(qp_driver, phase)

        def spy(*args: Any, **kw: Any) -> Any:
            end = real(*args, **kw)
            self.ends.append(end.status)
            return end

        monkeypatch.setattr(qp_driver, phase, spy)


# --------------------------------------------- the step start's and NE tests' stand-ins
def fake_factorization(rng: np.random.Generator, ocp: Any, scale_c: float) -> Any:
    """A random stand-in for a previous solve's factorisation, with the fields the shift
    and the NE correction read (QP Jacobians, gains, [S | T], S(N), the closed loop);
    ``scale_c`` scales the constraint Jacobians."""
    N, nx, nu, nc, ncs = ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs
    r = rng.standard_normal
    data = SimpleNamespace(fx=0.5 * r((N, nx, nx)), fu=r((N, nx, nu)),
                           Cx=scale_c * r((N, nc, nx)), Cu=scale_c * r((N, nc, nu)),
                           Cbx=scale_c * r((N + 1, ncs, nx)))
    K = 0.3 * r((N, nu, nx))
    Sa = r((N, nx + 1, nx + 1))
    return SimpleNamespace(data=data, K=K, Sa=Sa, S_N=r((nx, nx)), N=N, backend=None,
                           closed_loop_maps=lambda: data.fx + data.fu @ K)


def scalar_model_derivatives() -> dict[str, Any]:
    """User derivatives of the scalar model x+ = x + 0.1 sin(u), cost x^2 + u^2, terminal
    cost x^2 (the ``derivatives=`` of a problem with a CallableModel)."""
    return {
        "f_x": lambda x, u: np.eye(1), "f_u": lambda x, u: np.array([[0.1 * np.cos(u[0])]]),
        "L_x": lambda x, u: 2 * x, "L_u": lambda x, u: 2 * u, "L_xx": lambda x, u: 2 * np.eye(1),
        "L_xu": lambda x, u: np.zeros((1, 1)), "L_uu": lambda x, u: 2 * np.eye(1),
        "Phi_x": lambda x: 2 * x, "Phi_xx": lambda x: 2 * np.eye(1),
        "f_hess": lambda x, u, lam: (np.zeros((1, 1)), np.zeros((1, 1)),
                                     np.array([[-0.1 * np.sin(u[0]) * lam[0]]])),
    }


# ------------------------------------------- generated models that compile at once
#: builders of the generated models the compiled-evaluation tests run over (several
#: integrators, constraint kinds and discrete models)
GENERATED_MODELS: dict[str, Any] = {
    "pendulum-rk4-ncs": lambda: pendulum_ocp(N=6),  # nc = 2, ncs = 1
    "pendulum-rk4-ncs0": lambda: pendulum_ocp(N=6, cart_max=None),
    "ship-euler": lambda: ship_ocp(N=5),
    "rk4-2substeps-nc0": rk4_substeps_ocp,
    "discrete": discrete_ocp,
    "discrete-unconstrained": discrete_unconstrained_ocp,
}
_GENERATED: dict[str, Any] = {}


def generated_ocp(name: str, N: int, builders: dict[str, Any] = GENERATED_MODELS) -> Any:
    """The problem ``builders[name]`` at horizon N, its model compiling at the first
    evaluation (``jit_after = 0``); built once per name and process."""
    if name not in _GENERATED:
        ocp = builders[name]()
        ocp.model.jit_after = 0
        _GENERATED[name] = ocp
    return _GENERATED[name].with_horizon(N)
