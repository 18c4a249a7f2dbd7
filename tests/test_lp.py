"""The LP module: every status mapped, solutions re-checked, reuse across objectives."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from robustsets.lp import LinearProgram, solve_lp


def test_statuses():
    box = (np.vstack([np.eye(2), -np.eye(2)]), np.ones(4))
    assert solve_lp([1, 1], *box).status == "optimal"
    assert solve_lp([1, 1], [[1.0, 0.0]], [1.0]).status == "unbounded"
    res = solve_lp([1, 1], [[1.0, 0.0], [-1.0, 0.0]], [-1.0, 0.0])
    assert res.status == "infeasible" and res.value == np.inf and res.x is None


def test_reused_model_matches_scipy():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(40, 5))
    b = rng.uniform(0.5, 1.5, size=40)
    lp = LinearProgram(A, b)
    for _ in range(30):
        c = rng.normal(size=5)
        ref = linprog(c, A_ub=A, b_ub=b, bounds=(None, None), method="highs")
        ours = lp.minimize(c)
        if ref.status == 3:
            assert ours.status == "unbounded"
        else:
            assert ours.status == "optimal"
            assert ours.value == pytest.approx(ref.fun, abs=1e-8)
            assert np.max(A @ ours.x - b) <= 1e-8


def test_maximize_and_equalities_and_bounds():
    lp = LinearProgram(np.zeros((0, 3)), np.zeros(0), Aeq=[[1.0, 1.0, 1.0]], beq=[1.0],
                       lower=np.zeros(3))
    res = lp.maximize([1.0, 2.0, 3.0])
    assert res.status == "optimal"
    assert res.value == pytest.approx(3.0)
    np.testing.assert_allclose(res.x, [0, 0, 1], atol=1e-9)
    assert lp.maximize([-1.0, 0.0, 0.0]).value == pytest.approx(0.0, abs=1e-12)
