"""Neighboring extremal: first-order accuracy, multipliers (App. B), SSC verdict, path."""

from __future__ import annotations

import numpy as np
import pytest
from nmpc_testlib import pendulum_ocp

from controllers.nmpc import (
    ActiveSetSQP,
    NMPCResult,
    OptimalControlProblem,
    check_ssc,
    lagrange_multipliers,
    ne_path,
    neighboring_extremal,
)

X0 = np.array([np.pi - 0.4, 0.1, 0.1, 0.0])


@pytest.fixture(scope="module")
def setup():
    ocp = pendulum_ocp(N=10, umax=1.5, cart_max=0.3)
    nominal = ActiveSetSQP(ocp, tol=1e-12).solve(X0)
    return ocp, nominal


def test_ne_error_is_second_order(setup):
    """|u_NE(x0 + δ) - u*(x0 + δ)| = O(δ²): fitted log-log slope ≈ 2."""
    ocp, nominal = setup
    assert nominal.active.any() or nominal.active_state.any()
    d = np.array([0.6, -0.5, 0.4, 0.5])
    deltas = np.array([2e-2, 1e-2, 5e-3, 2.5e-3])
    errs, first = [], []
    for dl in deltas:
        ne = neighboring_extremal(ocp, nominal, dl * d)
        exact = ActiveSetSQP(ocp, tol=1e-12).solve(X0 + dl * d)
        assert np.array_equal(exact.active, nominal.active)  # activity unchanged
        assert np.array_equal(exact.active_state, nominal.active_state)
        errs.append(np.max(np.abs(ne.u - exact.u)))
        first.append(np.max(np.abs(nominal.u - exact.u)))
    slope = np.polyfit(np.log(deltas), np.log(errs), 1)[0]
    slope0 = np.polyfit(np.log(deltas), np.log(first), 1)[0]
    assert 1.7 < slope < 2.3, (slope, errs)
    assert 0.8 < slope0 < 1.2  # without the correction the error is first order
    # gains (2.47) and the forward run agree
    ne = neighboring_extremal(ocp, nominal, 1e-3 * d)
    np.testing.assert_allclose(ne.du[0], ne.gains[0] @ ne.dx[0], atol=1e-14)


def test_appendix_b_multipliers(setup):
    ocp, nominal = setup
    m = lagrange_multipliers(ocp, nominal.x, nominal.u, nominal.active, nominal.active_state)
    assert m.regular
    assert m.stationarity < 1e-9
    scale = max(1.0, np.abs(nominal.lam).max())
    np.testing.assert_allclose(m.lam[1:], nominal.lam[1:], atol=1e-8 * scale)
    np.testing.assert_allclose(m.mu, nominal.mu, atol=1e-8 * scale)
    np.testing.assert_allclose(m.mubar[1:], nominal.mubar[1:], atol=1e-8 * scale)


def test_ssc_verdict(setup):
    ocp, nominal = setup
    v = check_ssc(ocp, nominal)
    assert v.satisfied and bool(v) and not v.reasons
    assert v.chat0_rows == 0 and np.all(v.reduced_min_eig > 0)
    # a stationary point that is a maximum in u: L = x² - 2u², x+ = x + u
    ocp2 = OptimalControlProblem(
        1, 1, 3, dynamics=lambda x, u: x + u, stage_cost=lambda x, u: x @ x - 2.0 * (u @ u),
        terminal_cost=lambda x: x @ x)
    N = 3
    fake = NMPCResult(
        u=np.zeros((N, 1)), x=np.zeros((N + 1, 1)), lam=np.zeros((N + 1, 1)),
        mu=np.zeros((N, 0)), mubar=np.zeros((N + 1, 0)), active=np.zeros((N, 0), bool),
        active_state=np.zeros((N + 1, 0), bool), iterations=0, kkt_residual=0.0,
        kkt_components={}, converged=True, status="converged", message="", objective=0.0)
    v2 = check_ssc(ocp2, fake)
    assert not v2.satisfied and v2.first_failing_stage is not None
    assert "not positive definite" in v2.reasons[0]


def test_path_algorithm_handles_activity_changes(setup):
    """A large perturbation changes the active set; the path of 2.1.5 tracks it."""
    ocp, nominal = setup
    dx0 = np.array([0.15, 0.3, 0.0, 0.0])
    exact = ActiveSetSQP(ocp, tol=1e-12).solve(X0 + dx0)
    assert not (np.array_equal(exact.active, nominal.active)
                and np.array_equal(exact.active_state, nominal.active_state))
    path = ne_path(ocp, nominal, dx0)
    assert len(path.alphas) > 1 and path.changes
    single = neighboring_extremal(ocp, nominal, dx0)
    err_path = np.max(np.abs(path.u - exact.u))
    err_single = np.max(np.abs(single.u - exact.u))
    assert err_path < err_single
    np.testing.assert_allclose(path.x[0], X0 + dx0, atol=1e-12)
