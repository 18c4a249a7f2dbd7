"""The compiled assembly of H_u, H_x - λ and the defects (compiled/gradient_kernels.py)
against the NumPy reference of model/linearization.py, to 1e-12, on random arrays with
empty constraint sets and one-stage horizons (hypothesis), on non-contiguous inputs, and
in whole linearisations and SQP runs of the test problems."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import pendulum_ocp, ship_ocp

from controllers.nmpc import ActiveSetSQP, compiled
from controllers.nmpc.model.linearization import (
    hamiltonian_gradients,
    reference_hamiltonian_gradients,
)

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _args(rng, N, nx, nu, nc, ncs):
    r = rng.standard_normal
    return (r((N, nx, nx)), r((N, nx, nu)), r((N, nc, nx)), r((N, nc, nu)),
            r((N + 1, ncs, nx)), r((N, nx)), r((N, nu)), r(nx), r((N, nx)), r((N + 1, nx)),
            r((N + 1, nx)), r((N, nc)), r((N + 1, ncs)))


def _close(a, b):
    for p, q in zip(a, b, strict=True):
        assert p.shape == q.shape
        np.testing.assert_allclose(p, q, rtol=1e-12, atol=1e-12)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 8), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(0, 3), ncs=st.integers(0, 2))
def test_random_arrays(seed, N, nx, nu, nc, ncs):
    args = _args(np.random.default_rng(seed), N, nx, nu, nc, ncs)
    got = hamiltonian_gradients(*args)
    _close(got, reference_hamiltonian_gradients(*args))
    with compiled.disabled():
        _close(got, hamiltonian_gradients(*args))


def test_hand_computed_stage():
    # N = 1, nx = 1, nu = 1, one mixed and one state constraint: every term by hand
    fx, fu, Cx, Cu = (np.array([[[v]]]) for v in (2.0, 3.0, 5.0, 7.0))
    Cbx = np.array([[[0.0]], [[11.0]]])
    Lx, Lu, Phix = np.array([[1.0]]), np.array([[-1.0]]), np.array([4.0])
    F, x = np.array([[0.5]]), np.array([[0.0], [0.25]])
    lam, mu, mub = np.array([[9.0], [0.5]]), np.array([[2.0]]), np.array([[0.0], [3.0]])
    Hu, hx, defect = hamiltonian_gradients(fx, fu, Cx, Cu, Cbx, Lx, Lu, Phix, F, x, lam, mu,
                                           mub)
    assert Hu[0, 0] == -1.0 + 3.0 * 0.5 + 7.0 * 2.0
    assert hx[0, 0] == 0.0
    assert hx[1, 0] == 4.0 - 0.5 + 11.0 * 3.0
    assert defect[0, 0] == 0.25


def test_reference_when_asked_or_switched_off():
    args = _args(np.random.default_rng(5), 4, 2, 1, 1, 1)
    ref = reference_hamiltonian_gradients(*args)
    for got in (hamiltonian_gradients(*args, compiled_path=False),
                hamiltonian_gradients(*args, compiled_path=True)):
        _close(got, ref)


def test_non_contiguous_and_integer_inputs():
    rng = np.random.default_rng(3)
    args = list(_args(rng, 5, 3, 2, 2, 1))
    args[0] = np.asfortranarray(args[0])
    args[9] = np.repeat(args[9], 2, axis=1)[:, ::2]  # a strided view
    args[5] = np.ones((5, 3), dtype=np.int64)
    _close(hamiltonian_gradients(*args), reference_hamiltonian_gradients(*args))


@pytest.mark.parametrize("make", [pendulum_ocp, ship_ocp])
def test_linearizations_and_runs_agree(make):
    ocp = make()
    assert ocp.model.kernels.build() is not None  # linearize takes the kernel with the model
    rng = np.random.default_rng(0)
    N, nx = ocp.N, ocp.nx
    x = rng.standard_normal((N + 1, nx)) * 0.1
    u = rng.standard_normal((N, ocp.nu)) * 0.1
    lam, mu = rng.standard_normal((N + 1, nx)), np.abs(rng.standard_normal((N, ocp.nc)))
    mub = np.abs(rng.standard_normal((N + 1, ocp.ncs)))
    a = ocp.linearize(x, u, lam, mu, mub)
    with compiled.disabled():
        b = ocp.linearize(x, u, lam, mu, mub)
    _close((a.Hu, a.hx, a.defect), (b.Hu, b.hx, b.defect))
    x0 = x[0]
    ra = ActiveSetSQP(ocp, tol=1e-8).solve(x0)
    with compiled.disabled():
        rb = ActiveSetSQP(ocp, tol=1e-8).solve(x0)
    assert ra.iterations == rb.iterations
    _close((ra.x, ra.u, ra.lam, ra.mu), (rb.x, rb.u, rb.lam, rb.mu))
