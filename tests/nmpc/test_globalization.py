"""Issue 17 item 3: inertia correction, filter line search, second-order correction.

The shift rule is checked against a dense reduced-Hessian eigenvalue test and a dense
KKT solve; the correction's constants against their Taylor order; the solver options
against SLSQP (``robustness_problems.nlp_reference``) on non-convex problems.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla
from nmpc_testlib import dense_eqp_solve, random_eqp
from robustness_problems import cart_pole, nlp_reference, unstable_lq, van_der_pol

from controllers.nmpc import ActiveSetSQP, InPASQP
from controllers.nmpc.engine.globalization import (
    Filter,
    InertiaCorrection,
    corrected_constants,
    filter_line_search,
    shifted_hessians,
)
from controllers.nmpc.engine.iterate import Direction, Iterate
from robustsets.errors import InvalidInputError
from robustsets.tolerance import resolve

SOLVERS = [InPASQP, ActiveSetSQP]
TOL = resolve(None)


def _reduced_min_eig(data) -> float:
    """Smallest eigenvalue of the dense Hessian on the null space of the equalities."""
    N, nx, nu = data.N, data.nx, data.nu
    nz = (N + 1) * nx + N * nu
    H = np.zeros((nz, nz))
    rows = [np.eye(nx, nz)]  # dx(0) fixed
    for k in range(N):
        xs, us = slice(k * nx, (k + 1) * nx), slice((N + 1) * nx + k * nu,
                                                     (N + 1) * nx + (k + 1) * nu)
        H[xs, xs], H[xs, us], H[us, xs], H[us, us] = (
            data.Hxx[k], data.Hxu[k], data.Hxu[k].T, data.Huu[k])
        r = np.zeros((nx, nz))
        r[:, (k + 1) * nx:(k + 2) * nx] = np.eye(nx)
        r[:, xs] = -data.fx[k]
        r[:, us] = -data.fu[k]
        rows.append(r)
        for j in np.flatnonzero(data.Wc[k]):
            c = np.zeros((1, nz))
            c[0, xs], c[0, us] = data.Cx[k, j], data.Cu[k, j]
            rows.append(c)
    H[N * nx:(N + 1) * nx, N * nx:(N + 1) * nx] = data.S_N
    Z = sla.null_space(np.vstack(rows))
    return float(np.linalg.eigvalsh(Z.T @ H @ Z).min())


def _indefinite_eqp(seed: int, dip: float):
    rng = np.random.default_rng(seed)
    data = random_eqp(rng, N=6, nx=3, nu=2, nc=2, ncs=0)
    Huu = data.Huu.copy()
    Huu[2] -= dip * np.eye(2)  # one stage's input curvature made negative
    return replace(data, Huu=Huu)


@pytest.mark.parametrize("seed", range(4))
def test_inertia_correction_picks_the_smallest_shift_of_its_sequence(seed):
    data = _indefinite_eqp(seed, dip=30.0)
    assert _reduced_min_eig(data) < 0  # the exact QP is not convex
    ic = InertiaCorrection()
    fac = ic.factorize(data, TOL, 1e-8)
    delta = ic.last
    assert delta > 0
    # the chosen shift makes the QP strictly convex (dense test) ...
    assert _reduced_min_eig(shifted_hessians(data, delta)) > 0
    # ... and the one before it in the sequence delta_0 * 3^j does not
    assert _reduced_min_eig(shifted_hessians(data, delta / 3.0)) <= 1e-9 or delta == 1e-4
    # the step is the dense KKT solution of the shifted QP (independent solve)
    dx0 = np.random.default_rng(seed).standard_normal(data.nx)
    sol = fac.forward(dx0)
    dense = dense_eqp_solve(shifted_hessians(data, delta), dx0)
    np.testing.assert_allclose(sol.dx, dense[0], atol=1e-8)
    np.testing.assert_allclose(sol.du, dense[1], atol=1e-8)


def test_inertia_correction_keeps_the_exact_hessian_of_a_convex_qp_and_decays():
    rng = np.random.default_rng(7)
    convex = random_eqp(rng, N=5, nx=3, nu=2, nc=2, ncs=0)
    ic = InertiaCorrection()
    fac = ic.factorize(convex, TOL, 1e-8)
    assert ic.last == 0.0
    dense = dense_eqp_solve(convex, np.ones(3))
    np.testing.assert_allclose(fac.forward(np.ones(3)).du, dense[1], atol=1e-8)
    # a shift needed once decays by 0.2 per QP and returns to the exact Hessian
    ic.factorize(_indefinite_eqp(0, dip=30.0), TOL, 1e-8)
    first = ic.last
    ic.factorize(replace(convex), TOL, 1e-8)  # a new QP (fresh derived data)
    assert ic.last == pytest.approx(0.2 * first) or ic.last == 0.0
    for _ in range(40):
        ic.factorize(replace(convex), TOL, 1e-8)
    assert ic.last == 0.0


def _ship_like_point(seed: int):
    ocp, x0 = van_der_pol(-0.4)
    rng = np.random.default_rng(seed)
    u = rng.uniform(-0.5, 0.5, (ocp.N, 1))
    x = ocp.simulate(x0, u)
    z = np.zeros
    it = Iterate(x, u, z((ocp.N + 1, ocp.nx)), z((ocp.N, ocp.nc)), z((ocp.N + 1, ocp.ncs)),
                 z((ocp.N, ocp.nc), bool), z((ocp.N + 1, ocp.ncs), bool))
    lin = ocp.linearize(x, u, it.lam, it.mu, it.mub)
    from controllers.nmpc.engine.eqp import build_eqp
    return ocp, it, build_eqp(lin, it), rng


@pytest.mark.parametrize("seed", range(3))
def test_second_order_correction_constants_are_second_order_remainders(seed):
    ocp, it, data, rng = _ship_like_point(seed)
    dx = rng.standard_normal(it.x.shape)
    du = rng.standard_normal(it.u.shape)
    dx[0] = 0.0
    sizes, rem = [0.01, 0.005, 0.0025], []
    for h in sizes:
        step = Direction(h * dx, h * du, 0 * it.lam, 0 * it.mu, 0 * it.mub)
        soc = corrected_constants(ocp, data, it, step)
        rem.append(np.abs(soc.d - data.d).max())
        # direct: F(x+dx, u+du) - F(x, u) - f_x dx - f_u du
        F1, _, _ = ocp.model.stage_values(it.x[:-1] + h * dx[:-1], it.u + h * du)
        F0, _, _ = ocp.model.stage_values(it.x[:-1], it.u)
        direct = (F1 - F0 - np.einsum("kij,kj->ki", data.fx, h * dx[:-1])
                  - np.einsum("kij,kj->ki", data.fu, h * du))
        np.testing.assert_allclose(soc.d - data.d, direct, atol=1e-12)
        # the state bound x1 >= -0.4 is linear: no remainder
        np.testing.assert_allclose(soc.cb[1:], data.cb[1:], atol=1e-12)
    # halving the step quarters the remainder (second order)
    assert rem[0] / rem[1] == pytest.approx(4.0, rel=0.1)
    assert rem[1] / rem[2] == pytest.approx(4.0, rel=0.1)


def test_second_order_correction_of_linear_dynamics_is_no_change():
    p = unstable_lq(10)
    ocp = p.ocp
    u = np.full((ocp.N, 2), 0.1)
    x = ocp.simulate(p.x0, u)
    z = np.zeros
    it = Iterate(x, u, z((ocp.N + 1, ocp.nx)), z((ocp.N, ocp.nc)), z((ocp.N + 1, ocp.ncs)),
                 z((ocp.N, ocp.nc), bool), z((ocp.N + 1, ocp.ncs), bool))
    from controllers.nmpc.engine.eqp import build_eqp
    data = build_eqp(ocp.linearize(x, u, it.lam, it.mu, it.mub), it)
    rng = np.random.default_rng(1)
    step = Direction(rng.standard_normal(x.shape), rng.standard_normal(u.shape),
                     0 * it.lam, 0 * it.mu, 0 * it.mub)
    soc = corrected_constants(ocp, data, it, step)
    np.testing.assert_allclose(soc.d, data.d, atol=1e-10)
    np.testing.assert_allclose(soc.c, data.c, atol=1e-12)


def test_filter_acceptability_rules():
    f = Filter(theta_max=5.0)
    cur = (1.0, 10.0)  # (theta, J) of the current point
    assert f.acceptable(0.5, 11.0, cur)  # less violation
    assert f.acceptable(2.0, 9.0, cur)  # lower cost
    assert not f.acceptable(1.0, 10.0, cur)  # the current point itself: no progress
    assert not f.acceptable(6.0, 0.0, cur)  # above theta_max
    assert not f.acceptable(np.nan, 0.0, cur)
    f.add(0.5, 9.0)
    assert not f.acceptable(0.6, 9.5, cur)  # dominated by the new entry
    assert f.acceptable(0.4, 9.5, cur)


def test_filter_line_search_accepts_a_cost_decrease_with_more_violation():
    """The case the ℓ1 merit rejects when ρ is large: J falls, θ grows a little."""
    x = np.zeros((2, 1))
    it = Iterate(x, np.zeros((1, 1)), x.copy(), np.zeros((1, 0)), np.zeros((2, 0)),
                 np.zeros((1, 0), bool), np.zeros((2, 0), bool))
    step = Direction(np.ones((2, 1)), np.ones((1, 1)), 0 * x, np.zeros((1, 0)),
                     np.zeros((2, 0)))

    def parts(t):  # J = 10 - u, theta = 0.01 u^2
        u = float(t.u[0, 0])
        return 10.0 - u, 0.01 * u * u

    flt = Filter()
    trial, alpha, (J, th) = filter_line_search(flt, it, step, (10.0, 0.0), -1.0, parts,
                                               lambda: None)
    assert alpha == 1.0 and J == 9.0 and th == pytest.approx(0.01)
    # the ℓ1 merit with rho = 200 rejects the same full step
    assert 9.0 + 200 * 0.01 > 10.0


@pytest.mark.parametrize("cls", SOLVERS, ids=["inpa", "sqp"])
def test_bad_globalization_is_named(cls):
    ocp, _ = van_der_pol(-0.4)
    with pytest.raises(InvalidInputError, match="globalization"):
        cls(ocp, globalization="trust")


@pytest.mark.parametrize("u0", [0.0, 0.5])
@pytest.mark.parametrize("cls", SOLVERS, ids=["inpa", "sqp"])
def test_van_der_pol_with_inertia_and_filter_matches_slsqp(cls, u0):
    ocp, x0 = van_der_pol(-0.4)
    ref = nlp_reference(ocp, x0, np.full((ocp.N, 1), 0.5))
    assert ref.success
    res = cls(ocp, tol=1e-8, max_iter=500, convexify="inertia",
              globalization="filter").solve(x0, u_init=np.full((ocp.N, 1), u0))
    assert res.converged
    assert res.objective == pytest.approx(ref.objective, rel=1e-8)
    assert np.abs(res.u - ref.u).max() < 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("cls", SOLVERS, ids=["inpa", "sqp"])
def test_cart_pole_lifted_with_inertia_and_filter_matches_slsqp(cls):
    ocp, x0 = cart_pole()
    zero = np.zeros((ocp.N, 1))
    ref = nlp_reference(ocp, x0, zero, x_guess=np.tile(x0, (ocp.N + 1, 1)))
    res = cls(ocp, tol=1e-8, max_iter=500, initialization="lifted", convexify="inertia",
              globalization="filter").solve(x0)
    assert res.converged
    assert res.objective == pytest.approx(ref.objective, rel=1e-8)
    assert np.abs(res.u - ref.u).max() < 1e-3


def test_filter_line_search_allows_for_the_rounding_of_a_large_cost():
    """Near a solution of a problem with a large cost (the model ship's LMPC, J = 5.7e5)
    the predicted decrease (1e-10) is below the resolution of J: the full step is
    accepted, not cut in half at every iteration."""
    x = np.zeros((2, 1))
    it = Iterate(x, np.zeros((1, 1)), x.copy(), np.zeros((1, 0)), np.zeros((2, 0)),
                 np.zeros((1, 0), bool), np.zeros((2, 0), bool))
    step = Direction(np.ones((2, 1)), np.ones((1, 1)), 0 * x, np.zeros((1, 0)),
                     np.zeros((2, 0)))
    J0 = 566269.0
    J1 = float(np.nextafter(J0, np.inf))  # the trial's cost, one rounding unit above
    trial, alpha, _ = filter_line_search(Filter(), it, step, (J0, 3e-16), -9e-11,
                                         lambda t: (J1, 0.0), lambda: None)
    assert trial is not None and alpha == 1.0


def test_filter_option_keeps_the_model_ship_lmpc_loop(monkeypatch):
    """Regression: the first version of the filter stalled on this linear MPC loop."""
    import cases.model_ship as ms
    from cases import nmpc_common

    s = ms.ModelShipSetup(controller="lmpc", duration=5.0)
    ref = ms.simulate(s)

    def with_filter(kind, ocp, tol=1e-6, **options):
        return nmpc_common.make_solver(kind, ocp, tol=tol, convexify="inertia",
                                       globalization="filter", **options)

    monkeypatch.setattr(ms, "make_solver", with_filter)
    run = ms.simulate(s)
    assert all(run.log.converged)
    assert run.log.iterations == ref.log.iterations
    np.testing.assert_allclose(run.delta, ref.delta, atol=1e-9)
