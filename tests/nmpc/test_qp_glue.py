"""The per-QP glue of the compiled path against the reference (issue 18, round 2).

- ``compiled.qp.multiplier_gradients`` (the QP gradients of ``ActiveSetSQP._qp_data``
  without the inequality multipliers' terms, one kernel call) against the reference
  NumPy expressions of ``_qp_data`` under ``compiled.disabled()`` and against an
  independent per-stage matrix-vector formula, on random data (hypothesis) with
  multipliers that are zero everywhere, only at some stages, or only in row 0 of the
  state rows (which the reference ignores); when a correction is zero the
  linearisation's own array is returned, as in the reference.
- The same on a real linearisation of the pendulum with nonzero multipliers.
- The exchange phase's per-thread scratch: a QP solved after another one of the same
  dimensions leaves the first one's solution and factorisation unchanged (no result
  refers to the shared arrays), and another thread gets its own scratch.
"""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import assert_close
from test_compiled_exchange import _qp, _solve

from controllers.nmpc import ActiveSetSQP, compiled
from controllers.nmpc.compiled import qp as qp_driver
from controllers.nmpc.engine.iterate import Iterate

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _random_lin(rng: np.random.Generator, N: int, nx: int, nu: int, nc: int, ncs: int
                ) -> SimpleNamespace:
    """A linearisation-shaped namespace with every field build_eqp reads."""
    r = rng.standard_normal
    return SimpleNamespace(
        fx=r((N, nx, nx)), fu=r((N, nx, nu)), Hxx=r((N, nx, nx)), Hxu=r((N, nx, nu)),
        Huu=r((N, nu, nu)), Sxx_N=r((nx, nx)), hx=r((N + 1, nx)), Hu=r((N, nu)),
        defect=r((N, nx)), Cx=r((N, nc, nx)), Cu=r((N, nc, nu)), C=r((N, nc)),
        Cbx=r((N + 1, ncs, nx)), Cb=r((N + 1, ncs)))


def _multipliers(rng: np.random.Generator, shape: tuple[int, int], pattern: str
                 ) -> np.ndarray:
    m = np.abs(rng.standard_normal(shape))
    if pattern == "zero":
        m[...] = 0.0
    elif pattern == "sparse":
        m[rng.random(shape) < 0.7] = 0.0
    elif pattern == "row0":  # only stage 0 (ignored for the state rows)
        m[1:] = 0.0
    return m


def _reference(lin: SimpleNamespace, mu: np.ndarray, mub: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """``_qp_data``'s gradients on the reference path."""
    N, nc = mu.shape
    ncs = mub.shape[1]
    solver = SimpleNamespace(ocp=SimpleNamespace(N=N, nc=nc, ncs=ncs))
    it = Iterate(np.zeros((N + 1, lin.hx.shape[1])), np.zeros((N, lin.Hu.shape[1])),
                 np.zeros_like(lin.hx), mu, mub, np.zeros((N, nc), bool),
                 np.zeros((N + 1, ncs), bool))
    with compiled.disabled():
        data = ActiveSetSQP._qp_data(solver, lin, it)  # type: ignore[arg-type]
    return data.hx, data.hu


def _independent(lin: SimpleNamespace, mu: np.ndarray, mub: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """h_u(k) - C_u(k)^T mu(k); h_x(k) - C_x(k)^T mu(k) (0 < k < N) - Cb_x(k)^T mub(k)
    (0 < k <= N), stage by stage with matrix-vector products."""
    N = mu.shape[0]
    hu = np.array([lin.Hu[k] - lin.Cu[k].T @ mu[k] for k in range(N)])
    hx = lin.hx.copy()
    for k in range(1, N + 1):
        if k < N:
            hx[k] -= lin.Cx[k].T @ mu[k]
        hx[k] -= lin.Cbx[k].T @ mub[k]
    return hx, hu.reshape(lin.Hu.shape)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 8), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(0, 4), ncs=st.integers(0, 3),
       pat_mu=st.sampled_from(["zero", "sparse", "row0", "dense"]),
       pat_mub=st.sampled_from(["zero", "sparse", "row0", "dense"]))
def test_multiplier_gradients_match_reference(seed: int, N: int, nx: int, nu: int, nc: int,
                                              ncs: int, pat_mu: str, pat_mub: str) -> None:
    rng = np.random.default_rng(seed)
    lin = _random_lin(rng, N, nx, nu, nc, ncs)
    mu = _multipliers(rng, (N, nc), pat_mu)
    mub = _multipliers(rng, (N + 1, ncs), pat_mub)
    hx, hu = qp_driver.multiplier_gradients(lin, mu, mub)  # type: ignore[arg-type]
    rx, ru = _reference(lin, mu, mub)
    ix, iu = _independent(lin, mu, mub)
    for got, ref, ind, name in ((hx, rx, ix, "hx"), (hu, ru, iu, "hu")):
        assert got.shape == ref.shape
        assert_close(got, ref, f"{name} vs reference")
        assert_close(got, ind, f"{name} vs matrix-vector formula", rel=1e-11)
    # a zero correction returns the linearisation's own array, as the reference does
    mixed = nc > 0 and bool(mu.any())
    state = ncs > 0 and bool(mub[1:].any())
    assert (hu is lin.Hu) == (not mixed) == (ru is lin.Hu)
    assert (hx is lin.hx) == (not (mixed or state)) == (rx is lin.hx)


def test_qp_data_compiled_equals_reference_on_pendulum() -> None:
    from nmpc_testlib import assert_close, pendulum_ocp

    ocp = pendulum_ocp(N=12)
    solver = ActiveSetSQP(ocp, tol=1e-8)
    rng = np.random.default_rng(3)
    x = rng.standard_normal((ocp.N + 1, ocp.nx)) * 0.3
    u = rng.standard_normal((ocp.N, ocp.nu))
    lam = rng.standard_normal((ocp.N + 1, ocp.nx))
    mu = np.abs(rng.standard_normal((ocp.N, ocp.nc)))
    mub = np.abs(rng.standard_normal((ocp.N + 1, ocp.ncs)))
    assert ocp.nc and mu.any()
    lin = ocp.linearize(x, u, lam, mu, mub)
    it = Iterate(x, u, lam, mu, mub, np.zeros((ocp.N, ocp.nc), bool),
                 np.zeros((ocp.N + 1, ocp.ncs), bool))
    fast = solver._qp_data(lin, it)
    with compiled.disabled():
        ref = solver._qp_data(lin, it)
    assert_close(fast.hu, ref.hu, "hu")
    assert_close(fast.hx, ref.hx, "hx")
    assert not np.array_equal(fast.hu, lin.Hu)  # (the correction is not trivial)


def _snapshot(out: Any) -> list[np.ndarray]:
    sol = out.sol
    return [a.copy() for a in (sol.dx, sol.du, sol.dlam, sol.dmu, sol.dmub, out.fac.K,
                               out.fac.kff, out.fac.Sa, out.fac.Zuu)]


def test_scratch_shared_by_qps_is_not_kept_by_results() -> None:
    first = _qp(10, 6, 2, 1, 2, 0)
    second = _qp(12, 6, 2, 1, 2, 0)  # the same dimensions: the same scratch
    a = _solve(first, on=True)
    assert a.status == "optimal" and a.solves >= 2  # (exchanges happened)
    assert a.fac.backend is not None  # (solved in the compiled exchange)
    before = _snapshot(a)
    dx0 = first[3] - first[2].x[0]
    fwd_before = a.fac.forward(dx0).dx.copy()
    b = _solve(second, on=True)
    assert b.status == "optimal"
    for x, y in zip(before, _snapshot(a), strict=True):
        assert np.array_equal(x, y)
    assert np.array_equal(fwd_before, a.fac.forward(dx0).dx)
    # and the second QP is the one the reference loop solves
    ref = _solve(second, on=False)
    assert (ref.work.Wc == b.work.Wc).all() and (ref.work.Wb == b.work.Wb).all()
    assert_close(b.sol.du, ref.sol.du, "du")


def test_scratch_is_per_thread() -> None:
    mine = qp_driver._Scratch.of(5, 2, 1, 2, 1)
    assert qp_driver._Scratch.of(5, 2, 1, 2, 1) is mine
    other: list[Any] = []
    t = threading.Thread(target=lambda: other.append(qp_driver._Scratch.of(5, 2, 1, 2, 1)))
    t.start()
    t.join()
    assert other[0] is not mine
