"""ModelKernels.build (the benchmarks' warm-up): it builds the compiled model kernels
whatever ``jit_after`` says, the next evaluation uses them without building again, it
does nothing on the NumPy path, and a failing build keeps the NumPy kernels (with the
same warning as a build at the ``jit_after``-th evaluation)."""

from __future__ import annotations

import numpy as np
import pytest
from nmpc_testlib import pendulum_ocp

from bench._nmpc_warm import warm_kernels
from controllers.nmpc import compiled

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _point(ocp):
    N = ocp.N
    return np.full((N, ocp.nx), 0.1), np.full((N, ocp.nu), 0.2)


def test_build_ignores_jit_after_and_is_used_next(monkeypatch):
    ocp = pendulum_ocp(N=5)
    m = ocp.model
    m.jit_after = 10**6  # would never build by counting
    mod = m.kernels.build()
    assert mod is not None and m.kernels.mod is mod
    built = []
    monkeypatch.setattr(type(m.kernels), "_build", lambda self: built.append(1))
    X, U = _point(ocp)
    got = m.stage_values(X, U)
    assert not built and m.kernels.module() is mod  # no second build
    with compiled.disabled():
        ref = m.stage_values(X, U)
        assert m.kernels.build() is None  # the NumPy path asks for nothing
    for a, b in zip(got, ref, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-14)


def test_warm_kernels_of_the_benchmarks(monkeypatch):
    ocp = pendulum_ocp(N=4)
    assert warm_kernels(ocp)
    with compiled.disabled():
        assert not warm_kernels(pendulum_ocp(N=4))


def test_failed_build_keeps_numpy(monkeypatch):
    ocp = pendulum_ocp(N=3)

    def broken(src, tag):
        raise RuntimeError("no compiler today")

    monkeypatch.setattr(compiled, "module_from_source", broken)
    with pytest.warns(RuntimeWarning, match="no compiler today"):
        assert ocp.model.kernels.build() is None
    assert ocp.model.kernels.failed and ocp.model.kernels.build() is None
