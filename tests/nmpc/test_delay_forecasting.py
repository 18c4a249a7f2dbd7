"""Delay compensation (3.30)-(3.35) and forecasting MPC (2.91)-(2.92)."""

from __future__ import annotations

import numpy as np
import pytest
from nmpc_testlib import pendulum_ocp

from controllers.nmpc import (
    ActiveSetSQP,
    DelayCompensator,
    ForecastingMPC,
    OptimalControlProblem,
    augment_input_delay,
    ops,
)
from robustsets.errors import DimensionMismatchError, InvalidInputError


def _f(x, u):
    return np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * (-ops.sin(x[0]) + u[0])])


def test_delay_prediction_recovers_current_state():
    rng = np.random.default_rng(0)
    d = 3
    comp = DelayCompensator(_f, 2, 1, d)
    xs = [np.array([0.5, -0.2])]
    us = []
    for k in range(10):
        u = rng.standard_normal(1)
        us.append(u)
        comp.record(u)
        xs.append(_f(xs[-1], u))
        if k + 1 >= d:
            np.testing.assert_allclose(comp.predict(xs[k + 1 - d]), xs[k + 1], atol=1e-14)
    assert comp.history.shape == (3, 1)
    np.testing.assert_allclose(comp.history[-1], us[-1])
    with pytest.raises(DimensionMismatchError, match="y"):
        comp.predict(np.zeros(3))
    with pytest.raises(InvalidInputError):
        DelayCompensator(_f, 2, 1, -1)
    assert np.allclose(DelayCompensator(_f, 2, 1, 0).predict([1.0, 2.0]), [1.0, 2.0])


def test_augmented_delay_model_is_traceable():
    fa = augment_input_delay(_f, 2, 1, 2)
    ocp = OptimalControlProblem(4, 1, 5, fa, lambda z, u: z @ z + u @ u, lambda z: z @ z)
    assert ocp.check_derivatives().ok
    z = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(fa(z, np.array([0.5])), np.r_[_f(z[:2], z[2:3]), 0.4, 0.5])


def test_forecasting_compensation_is_second_order():
    ocp = pendulum_ocp(N=10, umax=5.0, cart_max=None)
    x0 = np.array([np.pi - 0.3, 0.0, 0.1, 0.0])
    errs_c, errs_n = [], []
    for delta in (2e-2, 1e-2, 5e-3):
        out = {}
        for comp in (True, False):
            f = ForecastingMPC(ocp, ActiveSetSQP(ocp, tol=1e-11), compensate=comp)
            u0 = f.start(x0)
            x1 = f.forecast + delta * np.array([1.0, -1.0, 0.5, 0.5])  # model mismatch
            out[comp] = f(x1)
            assert u0.shape == (1,)
        exact = ActiveSetSQP(ocp, tol=1e-11).solve(x1).u[0]
        errs_c.append(abs(out[True] - exact)[0])
        errs_n.append(abs(out[False] - exact)[0])
    assert all(c < n for c, n in zip(errs_c, errs_n, strict=True))
    slope = np.polyfit(np.log([2e-2, 1e-2, 5e-3]), np.log(errs_c), 1)[0]
    assert slope > 1.7
    with pytest.raises(InvalidInputError):
        ForecastingMPC(ocp)(x0)
