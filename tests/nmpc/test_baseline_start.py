"""The SQP baseline's MPC start (``mpc_start.rollout``): the rollout unless it diverges.

The bench's cart-pole loop (bench/nmpc_loop_bench.py, N = 30) made ActiveSetSQP take 135
QP solves per step and end at other local minima (u_0 up to 8.0 away from InPA-SQP's):
the open-loop inputs of the shifted solution, rolled out from the measured state of a
plant with a 10 % weaker input gain, let the pole fall over.  The start now keeps the
shifted states when the rollout's l1 merit is higher.  The loop below is the reduced
version (N = 20, four steps; on the old start step 3 ends 8.0 away, in a pole-down
minimum with J = 868 instead of 1.63).  Independent references: InPA-SQP (another start:
shifted solution plus the neighbouring-extremal correction) and multiple-shooting SLSQP
(scipy's dense quasi-Newton SQP, ``robustness_problems.nlp_reference``) started from the
shifted previous SLSQP solution; the merit of each start is recomputed here from the
objective and the defects, not from ``merit_parts``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from robustness_problems import cart_ode, cart_pole, nlp_reference

from controllers.nmpc import ActiveSetSQP, InPASQP, integrate
from controllers.nmpc.engine.iterate import Iterate
from controllers.nmpc.engine.mpc_start import merit_penalty, rollout

#: the plant's input gain relative to the model's (the bench's mismatch)
GAIN = 0.9


def _plant(x: np.ndarray, u: np.ndarray, dt: float = 0.1) -> np.ndarray:
    """The cart-pole with a 10 % weaker input, four RK4 substeps per sample."""
    return np.asarray(integrate(lambda xx, uu: cart_ode(xx, GAIN * uu), x, u, dt, "rk4", 4),
                      float)


def _merit(ocp, x: np.ndarray, u: np.ndarray, x0: np.ndarray, rho: float) -> float:
    """J + rho (|x(0) - x0|_1 + sum |f(x_k, u_k) - x_{k+1}|_1 + input-bound violations)."""
    C, _ = ocp.constraint_values(x, u)
    theta = (np.abs(x[0] - x0).sum() + np.abs(ocp.dynamics_defect(x, u)).sum()
             + np.maximum(C, 0.0).sum())
    return float(ocp.objective(x, u) + rho * theta)


def _shifted(res) -> Iterate:
    """The result shifted by one stage (last stage repeated), as plain arrays."""
    def sh(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a[1:], a[-1:]], axis=0)

    return Iterate(sh(res.x), sh(res.u), sh(res.lam), sh(res.mu), sh(res.mubar),
                   sh(res.active), sh(res.active_state))


@pytest.fixture(scope="module")
def cart():
    ocp, x0 = cart_pole(20)
    first = InPASQP(ocp, tol=1e-8, max_iter=500, initialization="lifted").solve(x0)
    assert first.converged
    return ocp, x0, first


def test_cart_pole_loop_sqp_agrees_with_inpa_and_slsqp(cart):
    ocp, x0, first = cart
    inpa = InPASQP(ocp, tol=1e-8, max_iter=500, raise_on_failure=False)
    inpa.solve(x0, warm_start=first)
    sqp = ActiveSetSQP(ocp, tol=1e-8, max_iter=500, raise_on_failure=False)
    sqp.solve(x0, warm_start=first)
    x, u = x0.copy(), first.u[0]
    ref_prev = first
    for k in range(4):
        x = _plant(x, u)
        ra, rb = inpa.step(x), sqp.step(x)
        assert ra.converged and rb.converged, (k, rb.status, rb.message)
        assert rb.iterations <= 12, (k, rb.iterations)  # the old start: 82-138
        assert np.abs(rb.u - ra.u).max() < 1e-6, k
        assert rb.objective == pytest.approx(ra.objective, rel=1e-9)
        # SLSQP from the shifted previous SLSQP-confirmed solution
        sh = _shifted(ref_prev)
        ref = nlp_reference(ocp, x, sh.u, x_guess=np.vstack([x, sh.x[1:]]))
        assert ref.success, ref.message
        # u_0 (the applied input, the bench's agreement measure) to 1e-6; SLSQP's
        # quasi-Newton stop leaves up to ~1e-5 in the flat tail inputs (the other local
        # minima of the old start differ by O(1))
        assert np.abs(rb.u[0] - ref.u[0]).max() < 1e-6, k
        assert np.abs(rb.u - ref.u).max() < 1e-4, k
        assert rb.objective == pytest.approx(ref.objective, rel=1e-9)
        assert abs(rb.x[-1, 1]) < 0.1  # the pole is balanced, not swung down
        ref_prev, u = rb, ra.u[0]


def test_rollout_kept_where_it_is_the_better_start(cart):
    ocp, x0, first = cart
    it = _shifted(first)
    x_meas = it.x[0] + np.array([1e-4, -1e-4, 2e-4, 0.0])  # a small prediction error
    u_before = it.u.copy()
    out = rollout(ocp, x_meas, it)
    np.testing.assert_array_equal(out.x, ocp.simulate(x_meas, u_before))
    np.testing.assert_array_equal(out.u, u_before)


def test_rollout_that_diverges_keeps_the_shifted_states(cart):
    ocp, x0, first = cart
    it = _shifted(first)
    x_hat = it.x.copy()
    x_meas = it.x[0] + np.array([0.0, 0.0, -0.04, 0.06])  # about the bench's mismatch
    xr = ocp.simulate(x_meas, it.u)
    assert np.abs(xr[:, 1]).max() > 1.0  # the open-loop rollout lets the pole fall
    rho = merit_penalty(it)
    kept = np.vstack([x_meas, x_hat[1:]])
    assert _merit(ocp, xr, it.u, x_meas, rho) > _merit(ocp, kept, it.u, x_meas, rho)
    out = rollout(ocp, x_meas, it)
    np.testing.assert_array_equal(out.x[0], x_meas)
    np.testing.assert_array_equal(out.x[1:], x_hat[1:])


def test_merit_penalty_closed_form(cart):
    _, _, first = cart
    it = Iterate.from_result(first)
    big = max(np.abs(first.lam).max(), np.abs(first.mu).max())
    assert merit_penalty(it) == pytest.approx(1.5 * big + 1.0, rel=1e-15)
    N = it.u.shape[0]
    empty = Iterate(it.x, it.u, np.zeros_like(it.lam), np.zeros((N, 0)), np.zeros((N + 1, 0)),
                    np.zeros((N, 0), bool), np.zeros((N + 1, 0), bool))
    assert merit_penalty(empty) == 1.0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-0.08, 0.08), min_size=4, max_size=4))
def test_start_has_the_smaller_merit(cart, dx):
    """Whatever the perturbation, the start is the candidate of the smaller merit."""
    ocp, _, first = cart
    it = _shifted(first)
    x_meas = it.x[0] + np.asarray(dx)
    rho = merit_penalty(it)
    cand = [_merit(ocp, ocp.simulate(x_meas, it.u), it.u, x_meas, rho),
            _merit(ocp, np.vstack([x_meas, it.x[1:]]), it.u, x_meas, rho)]
    out = rollout(ocp, x_meas, it)
    got = _merit(ocp, out.x, out.u, x_meas, rho)
    assert got == pytest.approx(min(cand), rel=1e-9, abs=1e-12)
    np.testing.assert_array_equal(out.x[0], x_meas)
