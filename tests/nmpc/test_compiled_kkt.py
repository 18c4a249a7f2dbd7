"""The compiled reductions of the KKT residual (compiled/kkt_kernels.py) against the
NumPy reference of engine/kkt.py: every component equal (a maximum does not depend on
the order of its terms), NaN where the reference has NaN, on random arrays with NaNs,
signed zeros, empty constraint sets and one-stage horizons (hypothesis), and the same
residual histories in SQP runs of the test problems."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import pendulum_ocp, ship_ocp

from controllers.nmpc import ActiveSetSQP, compiled
from controllers.nmpc.engine.kkt import kkt_components, kkt_residual

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _same(a: dict[str, float], b: dict[str, float]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert (math.isnan(a[k]) and math.isnan(b[k])) or a[k] == b[k], (k, a[k], b[k])


def _array(rng: np.random.Generator, shape: tuple[int, ...], nan: bool, zeros: bool):
    a = rng.standard_normal(shape)
    if zeros and a.size:
        a[rng.random(shape) < 0.5] = 0.0
        a[rng.random(shape) < 0.2] = -0.0
    if nan and a.size:
        a.flat[int(rng.integers(a.size))] = np.nan
    return a


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 8), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(0, 3), ncs=st.integers(0, 2),
       nan=st.sampled_from(["none", "Hu", "C", "mu", "Cb", "defect"]),
       zeros=st.booleans())
def test_random_arrays(seed, N, nx, nu, nc, ncs, nan, zeros):
    rng = np.random.default_rng(seed)
    lin = SimpleNamespace(
        Hu=_array(rng, (N, nu), nan == "Hu", zeros), hx=_array(rng, (N + 1, nx), False, zeros),
        defect=_array(rng, (N, nx), nan == "defect", zeros),
        C=_array(rng, (N, nc), nan == "C", zeros), Cb=_array(rng, (N + 1, ncs), nan == "Cb",
                                                            zeros))
    x = rng.standard_normal((N + 1, nx))
    x0 = x[0] + (0.0 if zeros else rng.standard_normal(nx))
    mu = _array(rng, (N, nc), nan == "mu", zeros)
    mub = _array(rng, (N + 1, ncs), False, zeros)
    a = kkt_components(lin, x, x0, mu, mub)
    with compiled.disabled():
        b = kkt_components(lin, x, x0, mu, mub)
    _same(a, b)
    ra, rb = kkt_residual(a), kkt_residual(b)
    assert (math.isnan(ra) and math.isnan(rb)) or ra == rb


@pytest.mark.parametrize("case", ["pendulum", "ship"])
def test_sqp_residual_histories(case):
    if case == "pendulum":
        ocp, x0 = pendulum_ocp(N=15), np.array([np.pi - 0.4, 0.0, 0.2, 0.0])
    else:
        ocp, x0 = ship_ocp(N=20), np.array([3.0, 0.0, np.pi / 3, 0.0, 0.25])
    a = ActiveSetSQP(ocp, tol=1e-9).solve(x0)
    b_hist = []
    from controllers.nmpc.engine import sqp as sqp_module

    real = sqp_module.kkt_test

    def reference(*args, **kw):
        with compiled.disabled():
            out = real(*args, **kw)
        b_hist.append(out)
        return out

    sqp_module.kkt_test = reference
    try:
        b = ActiveSetSQP(ocp, tol=1e-9).solve(x0)
    finally:
        sqp_module.kkt_test = real
    assert b_hist
    assert a.history == b.history
    _same(a.kkt_components, b.kkt_components)
