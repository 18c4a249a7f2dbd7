"""The compiled NE rollout of the MPC shift (compiled/ne_kernels.py) against the NumPy
reference (engine/inpa.py) and against an independent stage-by-stage computation.

Random factorisations (hypothesis: N, nx, nu) and the factorisations of a pendulum and a
ship MPC loop: δx and δu must agree to 1e-12 relative to their scale; the independent
check rebuilds each closed-loop map from f_x, f_u and the gains with explicit indices.
The InPA-SQP loops of both paths must give the same iterates to 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import assert_close, pendulum_ocp, random_eqp, ship_ocp

from controllers.nmpc import InPASQP, compiled
from controllers.nmpc.engine.inpa import reference_ne_rollout, shifted_ne_rollout
from controllers.nmpc.engine.recursion import factorize
from robustsets.tolerance import DEFAULT

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _independent(fac, dx0):
    """δx, δu by explicit sums: stage k of the shifted problem is old stage min(k+1, N-1)."""
    fx, fu, K = fac.data.fx, fac.data.fu, fac.K
    N, nu, nx = K.shape
    dx = np.zeros((N + 1, nx))
    du = np.zeros((N, nu))
    dx[0] = dx0
    for k in range(N):
        s = min(k + 1, N - 1)
        for u in range(nu):
            du[k, u] = sum(K[s, u, j] * dx[k, j] for j in range(nx))
        for i in range(nx):
            dx[k + 1, i] = (sum(fx[s, i, j] * dx[k, j] for j in range(nx))
                            + sum(fu[s, i, u] * du[k, u] for u in range(nu)))
    return dx, du


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 15), nx=st.integers(1, 5),
       nu=st.integers(1, 3))
def test_random_factorizations(seed, N, nx, nu):
    rng = np.random.default_rng(seed)
    fac = factorize(random_eqp(rng, N, nx, nu, 0, 0), DEFAULT)
    dx0 = rng.standard_normal(nx)
    a = shifted_ne_rollout(fac, dx0)
    b = reference_ne_rollout(fac, dx0)
    c = _independent(fac, dx0)
    for name, x, y, z in (("dx", a[0], b[0], c[0]), ("du", a[1], b[1], c[1])):
        assert_close(x, y, name)
        assert_close(x, z, name + " (independent)", 1e-10)


@pytest.mark.parametrize("case", ["pendulum", "ship"])
def test_mpc_loops_same_iterates(case):
    if case == "pendulum":
        ocp, x0 = pendulum_ocp(N=20), np.array([np.pi - 0.5, 0.0, 0.3, 0.0])
    else:
        ocp, x0 = ship_ocp(N=25), np.array([3.0, 0.0, np.pi / 3, 0.0, 0.25])
    rng = np.random.default_rng(1)
    kicks = 0.02 * rng.standard_normal((6, x0.size))

    def loop():
        s = InPASQP(ocp, tol=1e-8, raise_on_failure=False)
        res = s.solve(x0)
        out, x = [], x0.copy()
        for kick in kicks:
            fac = s._last_fac
            x = res.x[1] + kick
            if fac is not None:  # the rollout the step will start from
                out.append(shifted_ne_rollout(fac, x - res.x[1]))
            res = s.step(x)
            out.append((res.x, res.u, res.lam, res.mu))
        return out

    a = loop()
    with compiled.disabled():
        b = loop()
    assert len(a) == len(b)
    for ta, tb in zip(a, b, strict=True):
        for xa, xb in zip(ta, tb, strict=True):
            assert_close(xa, xb, "iterate")
