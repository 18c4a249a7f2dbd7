"""Problem construction, exact derivatives, user derivative callables, ops."""

from __future__ import annotations

import numpy as np
import pytest
from nmpc_testlib import pendulum_ocp, scalar_model_derivatives, ship_ocp

from controllers.nmpc import ActiveSetSQP, OptimalControlProblem, integrate, ops
from robustsets.errors import DimensionMismatchError, InvalidInputError


@pytest.mark.parametrize("make", [pendulum_ocp, ship_ocp])
def test_exact_derivatives_pass_the_checker(make):
    ocp = make()
    for seed in range(3):
        chk = ocp.check_derivatives(seed=seed)
        assert chk.ok, chk.errors


def test_checker_detects_wrong_derivatives():
    f = lambda x, u: np.array([x[0] + 0.1 * ops.sin(u[0])])  # noqa: E731
    good = scalar_model_derivatives()
    args = (1, 1, 5, f, lambda x, u: x @ x + u @ u, lambda x: x @ x)
    traced = OptimalControlProblem(*args)
    user = OptimalControlProblem(*args, derivatives=good)
    assert user.check_derivatives().ok
    bad = dict(good, f_u=lambda x, u: np.array([[0.1]]))
    assert not OptimalControlProblem(*args, derivatives=bad).check_derivatives(u=[1.0]).ok
    # both routes give the same solution
    r1 = ActiveSetSQP(traced, tol=1e-10).solve([1.0])
    r2 = ActiveSetSQP(user, tol=1e-10).solve([1.0])
    np.testing.assert_allclose(r1.u, r2.u, atol=1e-9)


def test_ops_dispatch_and_integrators():
    x = np.array([0.3, -0.2])
    np.testing.assert_allclose(ops.sin(x), np.sin(x))
    np.testing.assert_allclose(ops.smooth_abs(x, 1e-9), np.abs(x), atol=1e-8)
    np.testing.assert_allclose(ops.arctan2(x[0], x[1]), np.arctan2(x[0], x[1]))
    ode = lambda x, u: np.array([x[1], -x[0] + u[0]])  # noqa: E731
    ocp = OptimalControlProblem.from_continuous(
        2, 1, 4, ode, lambda x, u: x @ x, lambda x: x @ x, dt=0.2, method="rk4", substeps=2)
    u = np.array([[0.5], [0.1], [-0.2], [0.0]])
    xs = ocp.simulate(x, u)
    ref = x.copy()
    for k in range(4):
        ref = integrate(ode, ref, u[k], 0.2, "rk4", 2)
        np.testing.assert_allclose(xs[k + 1], ref, atol=1e-14)
    assert ocp.with_horizon(7).model is ocp.model


def test_construction_errors():
    with pytest.raises(InvalidInputError, match="N"):
        OptimalControlProblem(1, 1, 0, lambda x, u: x, lambda x, u: x @ x, lambda x: x @ x)
    with pytest.raises(InvalidInputError, match="dynamics returned 2"):
        OptimalControlProblem(1, 1, 3, lambda x, u: np.array([x[0], u[0]]),
                              lambda x, u: x @ x, lambda x: x @ x)
    with pytest.raises(InvalidInputError, match="ops"):
        OptimalControlProblem(1, 1, 3, lambda x, u: np.sin(x), lambda x, u: x @ x,
                              lambda x: x @ x)
    ocp = pendulum_ocp(N=3)
    with pytest.raises(DimensionMismatchError, match="x must have shape"):
        ocp.check_trajectory(np.zeros((3, 4)), np.zeros((3, 1)))
    with pytest.raises(InvalidInputError, match="method"):
        OptimalControlProblem.from_continuous(1, 1, 3, lambda x, u: x, lambda x, u: x @ x,
                                              lambda x: x @ x, dt=0.1, method="rk45")
