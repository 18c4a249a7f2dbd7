"""The MPC shift (2.84)-(2.86): terminal-feedback tail, tail co-states, NE co-state step.

Independent references: on a linear-quadratic problem whose terminal weight is the
discrete Riccati solution the shifted optimal solution plus its neighboring-extremal
correction is exactly the optimum of the next problem (the LQR solution u = K x), so
InPA-SQP must stop without a QP solve and equal the closed-form LQR trajectory; the
tail co-states must equal the backward run (2.8) of :func:`adjoint_costates` on the
shifted trajectory of a constrained nonlinear problem.
"""

from __future__ import annotations

import numpy as np
import pytest
from nmpc_testlib import pendulum_ocp
from scipy.linalg import solve_discrete_are

from controllers.nmpc import ActiveSetSQP, InPASQP, OptimalControlProblem
from controllers.nmpc.engine.multipliers import adjoint_costates

A = np.array([[1.05, 0.1, 0.0], [0.0, 0.98, 0.1], [0.02, 0.0, 0.9]])
B = np.array([[0.0, 0.1], [0.1, 0.0], [0.05, 0.08]])
Q = np.diag([1.0, 0.5, 2.0])
R = np.diag([0.3, 0.7])


def _lq_problem(N: int = 8) -> tuple[OptimalControlProblem, np.ndarray]:
    P = solve_discrete_are(A, B, Q, R)
    ocp = OptimalControlProblem(
        3, 2, N, lambda x, u: A @ x + B @ u, lambda x, u: x @ Q @ x + u @ R @ u,
        lambda x: x @ P @ x)
    K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return ocp, K


def _lqr_rollout(K: np.ndarray, x0: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    x = [x0]
    u = []
    for _ in range(N):
        u.append(K @ x[-1])
        x.append(A @ x[-1] + B @ u[-1])
    return np.array(x), np.array(u)


def test_lq_inpa_step_is_exact_without_a_qp():
    ocp, K = _lq_problem()
    inpa = InPASQP(ocp, tol=1e-9)
    r0 = inpa.solve(np.array([1.0, -0.5, 0.3]))
    xs, us = _lqr_rollout(K, np.array([1.0, -0.5, 0.3]), ocp.N)
    np.testing.assert_allclose(r0.u, us, atol=1e-9)
    rng = np.random.default_rng(3)
    x = r0.x[1].copy()
    for _ in range(4):
        x = x + 0.2 * rng.standard_normal(3)  # a real perturbation of the prediction
        r = inpa.step(x)
        assert r.converged and r.iterations == 0
        xs, us = _lqr_rollout(K, x, ocp.N)
        np.testing.assert_allclose(r.u, us, atol=1e-9)
        np.testing.assert_allclose(r.x, xs, atol=1e-9)
        np.testing.assert_allclose(r.lam[-1], 2 * solve_discrete_are(A, B, Q, R) @ xs[-1],
                                   atol=1e-8)
        x = r.x[1]


def test_first_solve_without_a_qp_leaves_the_gains_for_the_ne_correction():
    """A first solve that converges at its start (the DC/DC loop's k = 0 solve at the
    steady state) solves no QP; the gains of the backward run at its solution must still
    be kept, so the next step gets its NE correction (2.84)-(2.86): here the LQR gain at
    every stage (Riccati terminal weight) and a step that is exact without a QP."""
    ocp, K = _lq_problem()
    inpa = InPASQP(ocp, tol=1e-9)
    r0 = inpa.solve(np.zeros(3))
    assert r0.converged and r0.iterations == 0
    fac = inpa._last_fac
    assert fac is not None
    np.testing.assert_allclose(fac.K, np.broadcast_to(K, fac.K.shape), atol=1e-10)
    x = np.array([0.4, -0.3, 0.2])
    r = inpa.step(x)
    assert r.converged and r.iterations == 0
    xs, us = _lqr_rollout(K, x, ocp.N)
    np.testing.assert_allclose(r.u, us, atol=1e-9)
    np.testing.assert_allclose(r.x, xs, atol=1e-9)


@pytest.mark.parametrize("off", ["ne_costates", "shift_feedback", "shift_costates"])
def test_lq_each_part_of_the_shift_is_needed(off):
    """Without any one of the three parts the warm start is not optimal: a QP is needed."""
    ocp, _ = _lq_problem()
    inpa = InPASQP(ocp, tol=1e-9)
    setattr(inpa, off, False)
    r0 = inpa.solve(np.array([1.0, -0.5, 0.3]))
    r = inpa.step(r0.x[1] + np.array([0.1, -0.2, 0.05]))
    assert r.converged and r.iterations >= 1


def test_lq_sqp_baseline_needs_a_qp():
    """The SQP baseline rolls the shifted open-loop inputs out: H_u != 0, one QP."""
    ocp, K = _lq_problem()
    sqp = ActiveSetSQP(ocp, tol=1e-9)
    r0 = sqp.solve(np.array([1.0, -0.5, 0.3]))
    x = r0.x[1] + np.array([0.1, -0.2, 0.05])
    r = sqp.step(x)
    assert r.converged and r.iterations == 1
    np.testing.assert_allclose(r.u, _lqr_rollout(K, x, ocp.N)[1], atol=1e-9)


def test_shift_tail_against_adjoint_run():
    """Constrained nonlinear problem (input bounds, a state constraint): the appended
    input is u(N-1) + K*(N-1)(x(N) - x(N-1)), x(N) the model's step, λ(N) that of the
    backward run (2.8) on the shifted trajectory, the other co-states shifted."""
    ocp = pendulum_ocp(N=12, umax=2.0, cart_max=0.35)
    x0 = np.array([np.pi - 0.4, 0.0, 0.2, 0.0])
    sqp = ActiveSetSQP(ocp, tol=1e-9)
    res = sqp.solve(x0)
    assert res.converged
    old = sqp._last_iterate
    old.mub[-1] = 0.7  # a (fictitious) terminal state-constraint multiplier enters λ(N)
    gain = sqp._last_fac.K[-1]
    sh = old.shifted(ocp, gain)
    np.testing.assert_allclose(sh.u[-1], old.u[-1] + gain @ (old.x[-1] - old.x[-2]),
                               rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(sh.x[-1], ocp.model.dynamics_point(old.x[-1], sh.u[-1]))
    np.testing.assert_array_equal(sh.x[:-1], old.x[1:])
    np.testing.assert_array_equal(sh.lam[:-1], old.lam[1:])
    lin = ocp.linearize(sh.x, sh.u, sh.lam, sh.mu, sh.mub)
    ref = adjoint_costates(lin, sh.mu, sh.mub)
    np.testing.assert_allclose(sh.lam[-1], ref[-1], rtol=1e-12, atol=1e-12)
    assert abs(lin.hx[-1]).max() < 1e-12
    # without the options: everything repeated, as a plain shift
    plain = old.shifted(ocp, None, tail=False)
    np.testing.assert_array_equal(plain.u[-1], old.u[-1])
    np.testing.assert_array_equal(plain.lam[-1], old.lam[-1])
