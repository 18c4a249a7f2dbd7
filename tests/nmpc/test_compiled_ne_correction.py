"""The compiled NE correction of a warm start (compiled/ne_kernels.py ``ne_correction``)
against the NumPy reference of InPASQP._prepare_step: random previous factorisations and
iterates on a problem with mixed and state constraints (step lengths limited by either
kind, zero, or one; with and without the co-state part; non-finite rollouts), and the
prepared iterates of every step of InPA-SQP closed loops, to 1e-12."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import fake_factorization, pendulum_ocp, ship_ocp

from controllers.nmpc import InPASQP, compiled

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)

OCP = pendulum_ocp(N=6, umax=2.0, cart_max=0.35)


def _both(solver, x0, it):
    a = solver._prepare_step(x0, copy.deepcopy(it), True)
    with compiled.disabled():
        b = solver._prepare_step(x0, copy.deepcopy(it), True)
    for p, q in ((a.x, b.x), (a.u, b.u), (a.lam, b.lam), (a.mu, b.mu), (a.mub, b.mub)):
        np.testing.assert_allclose(p, q, rtol=1e-12, atol=1e-12)
    return a, b


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), costates=st.booleans(),
       scale_c=st.sampled_from([0.0, 1.0, 100.0]), dx_scale=st.sampled_from([0.0, 0.1, 10.0]),
       working=st.floats(0.0, 1.0))
def test_random_factorizations(seed, costates, scale_c, dx_scale, working):
    rng = np.random.default_rng(seed)
    ocp = OCP
    solver = InPASQP(ocp, tol=1e-8)
    solver.ne_costates = costates
    solver._last_fac = fake_factorization(rng, ocp, scale_c)
    N, nx = ocp.N, ocp.nx
    it = solver._cold_iterate(np.zeros(nx), None)
    it.x = 0.2 * rng.standard_normal((N + 1, nx))
    it.u = rng.standard_normal((N, ocp.nu))
    it.lam = rng.standard_normal((N + 1, nx))
    it.Wc = rng.random((N, ocp.nc)) < working
    it.Wb = rng.random((N + 1, ocp.ncs)) < working
    x0 = it.x[0] + dx_scale * rng.standard_normal(nx)
    _both(solver, x0, it)


def test_non_finite_rollout_leaves_the_iterate():
    rng = np.random.default_rng(1)
    solver = InPASQP(OCP, tol=1e-8)
    fac = fake_factorization(rng, OCP, 1.0)
    fac.K[2, 0, 0] = np.inf
    solver._last_fac = fac
    it = solver._cold_iterate(np.zeros(OCP.nx), None)
    x_before = it.x.copy()
    with np.errstate(invalid="ignore", over="ignore"):  # (the reference's inf * 0)
        a, _ = _both(solver, it.x[0] + 0.1, it)
    np.testing.assert_array_equal(a.x, x_before)


@pytest.mark.parametrize("make,x0", [(lambda: pendulum_ocp(umax=1.0),
                                      np.array([np.pi - 0.4, 0.0, 0.0, 0.0])),
                                     (ship_ocp, None)])
def test_closed_loop_steps(make, x0):
    ocp = make()
    x0 = np.zeros(ocp.nx) + 0.3 if x0 is None else x0
    solver = InPASQP(ocp, tol=1e-8, raise_on_failure=False)
    rng = np.random.default_rng(2)
    res = solver.solve(x0)
    moved = 0
    for _ in range(12):
        x = res.x[1] + 0.05 * rng.standard_normal(ocp.nx)
        if solver._last_fac is not None and solver._last_iterate is not None:
            fac = solver._last_fac
            it = solver._last_iterate.shifted(ocp, fac.K[-1], solver.shift_costates)
            a, _ = _both(solver, x, it)
            moved += int(not np.array_equal(a.x, it.x))
        res = solver.step(x)
    assert moved > 0  # the correction ran (not only the early returns)
