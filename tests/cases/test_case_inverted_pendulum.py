"""Inverted pendulum case (2.2.4): model, readings, plant, closed loop with both solvers."""

import numpy as np
import pytest

from cases import inverted_pendulum as ip
from cases.nmpc_common import SLSQPReference, rk4_jacobians, total_variation
from controllers import InPASQP
from controllers.nmpc.problem import integrate
from robustsets.errors import InvalidInputError


def test_printed_model_values():
    # x1 = 0.3, x2 = 0.2, u = 1: evaluate the printed formulas by hand
    x, u = np.array([0.3, 0.2, 1.0, -0.5]), np.array([1.0])
    s, c = np.sin(0.3), np.cos(0.3)
    den = 1 + 0.5 * s**2
    dx2 = -0.5 * (0.04 * s * c + s) / den - c / den * 1.0
    dx4 = 1.5 * (0.04 * s - c * s) / den + 3 / den * 1.0
    np.testing.assert_allclose(ip.pendulum_ode(x, u), [0.2, dx2, -0.5, dx4], rtol=1e-14)


def test_hanging_is_stable_and_upright_unstable():
    for xe in (np.zeros(4), ip.X_UP):
        np.testing.assert_allclose(ip.pendulum_ode(xe, np.zeros(1)), 0.0, atol=1e-15)
    from cases.nmpc_common import jacobians
    A0, _ = jacobians(ip.pendulum_ode, np.zeros(4), np.zeros(1))
    Au, _ = jacobians(ip.pendulum_ode, ip.X_UP, np.zeros(1))
    assert np.max(np.linalg.eigvals(A0).real) < 1e-12          # hanging: marginal
    assert np.max(np.linalg.eigvals(Au).real) > 0.5              # upright: unstable


def test_rk4_jacobians_match_finite_differences():
    x, u, dt = np.array([2.9, 0.3, 0.1, -0.2]), np.array([0.7]), 0.1
    A, B = rk4_jacobians(ip.pendulum_ode, x, u, dt, 2)
    h = 1e-6
    An = np.column_stack([(integrate(ip.pendulum_ode, x + h * e, u, dt, "rk4", 2)
                           - integrate(ip.pendulum_ode, x - h * e, u, dt, "rk4", 2)) / (2 * h)
                          for e in np.eye(4)])
    Bn = (integrate(ip.pendulum_ode, x, u + h, dt, "rk4", 2)
          - integrate(ip.pendulum_ode, x, u - h, dt, "rk4", 2)) / (2 * h)
    np.testing.assert_allclose(A, An, atol=1e-8)
    np.testing.assert_allclose(B[:, 0], Bn, atol=1e-8)


def test_terminal_weight_solves_riccati():
    s = ip.PendulumSetup()
    A, B = rk4_jacobians(ip.pendulum_ode, ip.X_UP, np.zeros(1), s.dt, s.substeps)
    P, Q, R = ip.terminal_weight(s), np.diag(s.Q), s.R
    rhs = Q + A.T @ (P - P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P)) @ A
    np.testing.assert_allclose(P, rhs, rtol=1e-9, atol=1e-9)


def test_plant_delay_and_length_ratio():
    s0 = ip.PendulumSetup(rho=1.0, delay=0.0)
    x = np.array([3.0, 0.1, 0.0, 0.0])
    ref = integrate(ip.pendulum_ode, x, np.array([2.0]), 0.1, "rk4", 200)
    np.testing.assert_allclose(ip.plant_step(x, -5.0, 2.0, s0), ref, atol=1e-8)
    sd = ip.PendulumSetup(rho=1.0, delay=0.06)
    mid = integrate(ip.pendulum_ode, x, np.array([-5.0]), 0.06, "rk4", 200)
    ref = integrate(ip.pendulum_ode, mid, np.array([2.0]), 0.04, "rk4", 200)
    np.testing.assert_allclose(ip.plant_step(x, -5.0, 2.0, sd), ref, atol=1e-7)
    # rho scales the gravity and input terms of the angular equation by 1/rho
    f1 = ip.pendulum_ode(np.array([2.5, 0.0, 0, 0]), np.array([1.0]), 1.0)
    f2 = ip.pendulum_ode(np.array([2.5, 0.0, 0, 0]), np.array([1.0]), 1.4)
    np.testing.assert_allclose(f2[1], f1[1] / 1.4)
    with pytest.raises(InvalidInputError, match="delay"):
        ip.PendulumSetup(delay=0.2)


def test_inpa_matches_independent_slsqp_on_first_problem():
    s = ip.PendulumSetup()
    ocp = ip.make_ocp(s)
    r1 = InPASQP(ocp, tol=1e-8).solve(np.array(s.x0))
    r2 = SLSQPReference(ocp, tol=1e-12).solve(np.array(s.x0), warm_start=r1.u * 0.9)
    assert r1.converged and r2.converged
    assert abs(r1.objective - r2.objective) <= 1e-6 * max(1.0, abs(r2.objective))
    np.testing.assert_allclose(r1.u, r2.u, atol=1e-3)


@pytest.fixture(scope="module")
def mismatch_runs():
    s = ip.PendulumSetup(steps=40, rho=1.4, delay=0.06)
    return s, ip.compare_solvers(s)


def test_pendulum_stays_upright_under_mismatch_and_delay(mismatch_runs):
    s, runs = mismatch_runs
    for r in runs.values():
        assert np.all(np.abs(r.x[:, 0] - np.pi) < np.pi / 2)      # never falls over
        assert np.all(np.abs(r.u) <= s.u_max + 1e-9)
        assert all(r.log.converged)
    # the shorter pendulum (rho = 0.6) too
    s6 = ip.PendulumSetup(steps=40, rho=0.6, delay=0.06)
    r6 = ip.simulate(s6, "inpa")
    assert np.all(np.abs(r6.x[:, 0] - np.pi) < np.pi / 2)
    assert abs(r6.x[-1, 0] - np.pi) < 0.2


def test_inpa_and_sqp_same_closed_loop(mismatch_runs):
    _, runs = mismatch_runs
    a, b = runs["inpa"], runs["sqp"]
    assert abs(a.cost - b.cost) <= 1e-4 * b.cost
    np.testing.assert_allclose(a.x, b.x, atol=1e-4)
    # InPA-SQP needs no more QP solves than SQP in total
    assert sum(a.log.iterations) <= sum(b.log.iterations)
    assert total_variation(a.u) > 0


def test_figures_quick(tmp_path):
    out = ip.fig_2_3(tmp_path, quick=True)
    assert out.png.exists() and out.headline["max_state_difference"] < 1e-3
    out4 = ip.fig_2_4(tmp_path, quick=True)
    assert out4.json.exists() and out4.headline["mean_step_s_inpa"] > 0
