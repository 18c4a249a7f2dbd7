"""Shortcuts of the NMPC hot paths against the plain computations they replace."""

from __future__ import annotations

import numpy as np
import pytest
from nmpc_testlib import determined, random_eqp

from controllers.nmpc import compiled
from controllers.nmpc.engine.recursion import factorize, reference_factorize
from controllers.nmpc.model.runge_kutta import _weighted_sum
from robustsets.tolerance import DEFAULT


@pytest.mark.parametrize("shape", [(4, 20, 4), (4, 50, 4, 5), (3, 7, 2), (1, 5, 3), (4, 1, 4, 5),
                                   (2, 1, 1), (4, 100, 5, 7)])
def test_weighted_sum_is_tensordot(shape):
    rng = np.random.default_rng(sum(shape))
    A = rng.standard_normal(shape)
    w = rng.standard_normal(shape[0])
    out = _weighted_sum(w, A)
    ref = np.tensordot(w, A, axes=1)
    assert out.shape == ref.shape
    assert np.array_equal(out, ref)  # the same single dot: bitwise equal


def _riccati(data, affine):
    """Plain Riccati recursion (2.25)-(2.26)/(2.77) of an EQP without working rows."""
    N, nx, _ = data.fx.shape
    S = data.S_N.copy()
    s = data.hx[N].copy() if affine else np.zeros(nx)
    Ss, ss, Ks, ks = [None] * N, [None] * N, [None] * N, [None] * N
    for k in range(N - 1, -1, -1):
        A, B = data.fx[k], data.fu[k]
        d = data.d[k] if affine else np.zeros(nx)
        hx = data.hx[k] if affine else np.zeros(nx)
        hu = data.hu[k] if affine else np.zeros(B.shape[1])
        Zxx = data.Hxx[k] + A.T @ S @ A
        Zxu = data.Hxu[k] + A.T @ S @ B
        Zuu = data.Huu[k] + B.T @ S @ B
        zx = hx + A.T @ (S @ d + s)
        zu = hu + B.T @ (S @ d + s)
        K = -np.linalg.solve(Zuu, Zxu.T)
        kf = -np.linalg.solve(Zuu, zu)
        S = Zxx + Zxu @ K
        S = 0.5 * (S + S.T)
        s = zx + Zxu @ kf
        Ss[k], ss[k], Ks[k], ks[k] = S, s, K, kf
    return np.array(Ss), np.array(ss), np.array(Ks), np.array(ks)


@pytest.mark.parametrize("nu", [1, 2])
@pytest.mark.parametrize("affine", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_backward_run_equals_plain_riccati(nu, affine, seed):
    """The backward loop keeps 2 S(k) and halves once at the end: S(k), T(k) and the
    gains equal a plain Riccati recursion."""
    rng = np.random.default_rng(100 + seed)
    N, nx = 15, 4
    data = random_eqp(rng, N, nx, nu, 2, 1, affine=affine)
    fac = factorize(data, DEFAULT, convexify=False, affine=affine)
    S, s, K, kf = _riccati(data, affine)
    sc = max(1.0, float(np.abs(S).max()))
    np.testing.assert_allclose(fac.Sa[:, :nx, :nx], S, atol=1e-11 * sc, rtol=0)
    np.testing.assert_allclose(fac.K, K, atol=1e-11 * max(1.0, np.abs(K).max()), rtol=0)
    if affine:
        np.testing.assert_allclose(fac.Sa[:, :nx, nx], s, atol=1e-11 * max(sc, np.abs(s).max()),
                                   rtol=0)
        np.testing.assert_allclose(fac.kff, kf, atol=1e-11 * max(1.0, np.abs(kf).max()), rtol=0)
    # the terminal block is returned unscaled
    np.testing.assert_array_equal(fac.S_N, data.S_N)


@pytest.mark.skipif(not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0")
def test_determined_stages_all_and_some_candidates():
    """Every candidate stage determined, or only some (rows received from k+1 block a
    candidate): the compiled run equals the reference (SVD path everywhere)."""
    rng = np.random.default_rng(7)
    N, nx, nu, nc, ncs = 20, 3, 1, 2, 1
    Wc = np.zeros((N, nc), bool)
    Wc[::2, 0] = True
    Wb = np.zeros((N + 1, ncs), bool)
    for block in (False, True):
        if block:
            Wb[5, 0] = True  # a state row at 5 is back-propagated to stage 4
        data = random_eqp(rng, N, nx, nu, nc, ncs, Wc.copy(), Wb.copy())
        data.Cu[:] = np.where(np.abs(data.Cu) < 0.5, 0.5, data.Cu)
        fac = factorize(data, DEFAULT, convexify=False)
        cand = set(np.flatnonzero(Wc[:, 0]).tolist())
        assert (determined(fac) == cand) != block
        ref = reference_factorize(data, DEFAULT, convexify=False)
        dx0 = rng.standard_normal(nx)
        a, b = fac.forward(dx0), ref.forward(dx0)
        pairs = ((fac.K, ref.K), (fac.Sa[:, :nx, :], ref.Sa[:, :nx, :]), (fac.Zuu, ref.Zuu),
                 (a.dx, b.dx), (a.du, b.du), (a.dlam, b.dlam), (a.dmu, b.dmu), (a.dmub, b.dmub))
        for x, y in pairs:
            np.testing.assert_allclose(x, y, atol=1e-9 * max(1.0, np.abs(y).max()), rtol=0)


@pytest.mark.parametrize("method", ["inpa", "sqp"])
def test_converged_result_reuses_the_stopping_components(method):
    """A converged result carries the stopping test's KKT components: the same as a
    fresh evaluation at the returned iterate."""
    from nmpc_testlib import pendulum_ocp

    from controllers.nmpc import ActiveSetSQP, InPASQP
    from controllers.nmpc.engine.kkt import kkt_components, kkt_residual

    ocp = pendulum_ocp(N=10)
    cls = InPASQP if method == "inpa" else ActiveSetSQP
    s = cls(ocp, tol=1e-8)
    x0 = np.array([np.pi - 0.4, 0.1, 0.1, 0.0])
    results = [s.solve(x0)]
    for _ in range(3):
        results.append(s.step(results[-1].x[1] + np.array([0.01, -0.005, 0.0, 0.002])))
    for res in results:
        assert res.converged
        lin = ocp.linearize(res.x, res.u, res.lam, res.mu, res.mubar, second_order=False)
        ref = kkt_components(lin, res.x, res.x0, res.mu, res.mubar)
        assert res.kkt_components == ref
        assert res.kkt_residual == kkt_residual(ref) <= 1e-8


def test_projected_hessians_cached_per_qp_equal_fresh_projection():
    """Solves of one QP on projected Hessians reuse one projection: each equals the
    factorisation of a freshly projected copy with that working set."""
    from nmpc_testlib import pendulum_ocp

    from controllers.nmpc import ActiveSetSQP
    from controllers.nmpc.engine.eqp import project_hessians

    s = ActiveSetSQP(pendulum_ocp(N=8), convexify="project")
    rng = np.random.default_rng(5)
    N, nx, nu, nc, ncs = 8, 4, 1, 2, 1
    data = random_eqp(rng, N, nx, nu, nc, ncs)
    data.Hxx[2] -= 3.0 * np.eye(nx)  # indefinite stage Hessian
    for _ in range(4):
        Wc = rng.random((N, nc)) < 0.3
        Wc[:, 1] &= ~Wc[:, 0]
        one = data.with_working_set(Wc, np.zeros((N + 1, ncs), bool))
        fac, projected = s._factorize(one)
        assert projected
        ref = factorize(project_hessians(one, s.regularization), s.tolerance,
                        convexify=True, regularization=s.regularization)
        dx0 = rng.standard_normal(nx)
        a, b = fac.forward(dx0), ref.forward(dx0)
        for x, y in ((fac.K, ref.K), (fac.Sa, ref.Sa), (a.dx, b.dx), (a.du, b.du),
                     (a.dlam, b.dlam), (a.dmu, b.dmu)):
            np.testing.assert_array_equal(x, y)
    # one projection for all four working sets
    assert sum(key[0] == "projected" for key in data._derived) == 1
