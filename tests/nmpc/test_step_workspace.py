"""The SQP loop's buffers and the compiled step glue (engine/workspace.py,
compiled/step_kernels.py) against the allocating NumPy reference.

References: the shift written as ``np.concatenate([a[1:], a[-1:]])`` row moves (the
formula of (2.84)-(2.86) as the engine wrote it before the buffers), the trial point as
:meth:`Iterate.advanced` (fresh arrays), the working-set update and the penalty maxima as
plain NumPy expressions -- each compiled kernel bitwise equal to them on random data
(hypothesis), NaNs and empty constraint sets included; and whole closed loops (pendulum
with a state constraint, merit line search; ship, filter line search) run with the
buffers against the same loops forced onto freshly allocated iterates: identical QP
counts, statuses and bitwise identical trajectories and multipliers.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import pendulum_ocp, ship_ocp

from controllers.nmpc import ActiveSetSQP, InPASQP, compiled
from controllers.nmpc.engine.iterate import Direction, Iterate
from controllers.nmpc.engine.kkt import add_violated_and_components
from controllers.nmpc.engine.line_search import multiplier_maxima
from controllers.nmpc.engine.workspace import SQPWorkspace
from robustsets.errors import NotConvergedError

OCP = pendulum_ocp(N=6, umax=2.0, cart_max=0.35)
jit = pytest.mark.skipif(not compiled.enabled(), reason="numba missing or ROBUSTSETS_JIT=0")


def _random_iterate(rng, N, nx, nu, nc, ncs, nan=False):
    r = rng.standard_normal
    it = Iterate(r((N + 1, nx)), r((N, nu)), r((N + 1, nx)), r((N, nc)), r((N + 1, ncs)),
                 rng.random((N, nc)) < 0.4, rng.random((N + 1, ncs)) < 0.4)
    if nan:
        it.lam[rng.integers(N + 1), rng.integers(nx)] = np.nan
    return it


def _arrays(it):
    return (it.x, it.u, it.lam, it.mu, it.mub, it.Wc, it.Wb)


def _assert_same(a, b):
    for p, q in zip(_arrays(a), _arrays(b), strict=True):
        assert p.dtype == q.dtype and p.shape == q.shape
        np.testing.assert_array_equal(p, q)  # bitwise (NaN == NaN here)


def _concat_shift(it, ocp, gain, tail):
    """The shift as the engine computed it with fresh arrays (the reference formula)."""
    def sh(a):
        return np.concatenate([a[1:], a[-1:]], axis=0)

    u = sh(it.u)
    if gain is not None:
        u[-1] = it.u[-1] + gain @ (it.x[-1] - it.x[-2])
    x = np.concatenate([it.x[1:], ocp.model.dynamics_point(it.x[-1], u[-1])[None]], axis=0)
    lam, mub = sh(it.lam), sh(it.mub)
    if tail:
        lamN = ocp.model.terminal_full(x[-1:])[1][0]
        if ocp.ncs:
            lamN = lamN + ocp.model.state_full(x[-1:], mub[-1:])[1][0].T @ mub[-1]
        lam[-1] = lamN
    return Iterate(x, u, lam, sh(it.mu), mub, sh(it.Wc), sh(it.Wb))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), with_gain=st.booleans(), tail=st.booleans())
def test_shift_into_a_buffer_equals_the_concatenated_shift(seed, with_gain, tail):
    rng = np.random.default_rng(seed)
    ocp = OCP
    it = _random_iterate(rng, ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs)
    it.x *= 0.1
    gain = 0.3 * rng.standard_normal((ocp.nu, ocp.nx)) if with_gain else None
    ref = _concat_shift(it, ocp, gain, tail)
    ws = SQPWorkspace.for_dims(ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs)
    _assert_same(it.shifted_into(ocp, gain, tail, ws.free_slot(None, it)), ref)
    with compiled.disabled():
        _assert_same(it.shifted_into(ocp, gain, tail, ws.free_slot(None, it)), ref)
        _assert_same(it.shifted(ocp, gain, tail), ref)
    _assert_same(it.shifted(ocp, gain, tail), ref)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), alpha=st.sampled_from([1.0, 0.5, 2.0**-20, 0.3]),
       nc=st.integers(0, 3), ncs=st.integers(0, 2), nan=st.booleans())
def test_trial_point_in_a_buffer_equals_advanced(seed, alpha, nc, ncs, nan):
    rng = np.random.default_rng(seed)
    N, nx, nu = 5, 3, 2
    it = _random_iterate(rng, N, nx, nu, nc, ncs, nan)
    d = _random_iterate(rng, N, nx, nu, nc, ncs)
    step = Direction(d.x, d.u, d.lam, d.mu, d.mub)
    ref = it.advanced(step, alpha)
    ws = SQPWorkspace.for_dims(N, nx, nu, nc, ncs)
    _assert_same(it.advanced_into(step, alpha, ws.free_slot(it, None)), ref)
    with compiled.disabled():
        _assert_same(it.advanced_into(step, alpha, ws.free_slot(it, None)), ref)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nc=st.integers(0, 3), ncs=st.integers(0, 2))
def test_add_violated_and_penalty_maxima_against_numpy(seed, nc, ncs):
    rng = np.random.default_rng(seed)
    N, nx, nu, tol = 5, 3, 2, 0.1
    it = _random_iterate(rng, N, nx, nu, nc, ncs)
    lin = type("Lin", (), {})()
    lin.C, lin.Cb = rng.standard_normal((N, nc)), rng.standard_normal((N + 1, ncs))
    lin.Hu, lin.hx = rng.standard_normal((N, nu)), rng.standard_normal((N + 1, nx))
    lin.defect = rng.standard_normal((N, nx))
    Wc = it.Wc | (lin.C > tol)
    Wb = it.Wb.copy()
    Wb[1:] |= lin.Cb[1:] > tol
    for off in (False, True):
        w = Iterate(it.x, it.u, it.lam, it.mu, it.mub, it.Wc.copy(), it.Wb.copy())
        args = (lin, w.x, w.x[0], w.mu, w.mub, w.Wc, w.Wb, tol)
        if off:
            with compiled.disabled():
                add_violated_and_components(*args)
        else:
            add_violated_and_components(*args)
        np.testing.assert_array_equal(w.Wc, Wc)
        np.testing.assert_array_equal(w.Wb, Wb)
    d = _random_iterate(rng, N, nx, nu, nc, ncs)
    full = Direction(d.x, d.u, d.lam, d.mu, d.mub)
    ref = (float(np.abs(it.lam + full.dlam).max()),
           float(np.abs(full.dmu).max()) if nc else 0.0,
           float(np.abs(full.dmub).max()) if ncs else 0.0)
    assert multiplier_maxima(it, full) == ref
    with compiled.disabled():
        assert multiplier_maxima(it, full) == ref
    full.dmu[...] = np.nan  # NumPy's max propagates NaN; so must the kernel
    got = multiplier_maxima(it, full)
    assert (np.isnan(got[1]) if nc else got[1] == 0.0) and got[0] == ref[0]


def test_free_slot_never_shares_an_array_with_the_busy_iterates():
    ws = SQPWorkspace.for_dims(3, 2, 1, 1, 1)
    a = ws.free_slot(None, None)
    b = ws.free_slot(a, None)
    c = ws.free_slot(a, b)
    c.mu = np.zeros_like(c.mu)  # a rebound field: the buffer's other arrays stay busy
    d = ws.free_slot(b, c)
    for p, q in ((a, b), (a, c), (b, c), (b, d), (c, d)):
        assert not {id(v) for v in _arrays(p)} & {id(v) for v in _arrays(q)}


def _loop(cls, ocp, x0, steps, fits, **options):
    """Closed loop with 10 % input mismatch; ``fits=False`` forces fresh iterates."""
    orig = SQPWorkspace.fits
    if not fits:
        SQPWorkspace.fits = lambda self, it: False
    try:
        s = cls(ocp, tol=1e-8, max_iter=300, raise_on_failure=False, **options)
        res = s.solve(x0)
        out = []
        x = x0.copy()
        for _ in range(steps):
            x = ocp.model.dynamics_point(x, 0.9 * res.u[0])
            res = s.step(x)
            out.append(res)
        return out
    finally:
        SQPWorkspace.fits = orig


@pytest.mark.parametrize("cls", [InPASQP, ActiveSetSQP])
@pytest.mark.parametrize("case", ["pendulum", "ship"])
def test_closed_loops_with_buffers_equal_allocating_loops(cls, case):
    if case == "pendulum":
        ocp, x0, opts = (pendulum_ocp(N=12, umax=2.0, cart_max=0.35),
                         np.array([np.pi - 0.4, 0.0, 0.2, 0.0]), {})
    else:
        ocp, x0, opts = (ship_ocp(N=20), np.array([3.0, 0.0, np.pi / 3, 0.0, 0.25]),
                         {"convexify": "inertia", "globalization": "filter"})
    a = _loop(cls, ocp, x0, 12, True, **opts)
    b = _loop(cls, ocp, x0, 12, False, **opts)
    assert sum(r.iterations for r in a) > 0
    for p, q in zip(a, b, strict=True):
        assert (p.iterations, p.status) == (q.iterations, q.status)
        assert p.extra["trace"] == q.extra["trace"]
        for f in ("u", "x", "lam", "mu", "mubar", "active", "active_state"):
            np.testing.assert_array_equal(getattr(p, f), getattr(q, f))


def test_a_raised_failure_keeps_the_stored_solution_intact():
    """The trial buffers never alias the stored solution: a step that raises leaves it
    as it was (the next step starts from it)."""
    ocp = pendulum_ocp(N=12, umax=2.0, cart_max=0.35)
    s = InPASQP(ocp, tol=1e-8, max_iter=300)
    s.solve(np.array([np.pi - 0.4, 0.0, 0.2, 0.0]))
    for _ in range(2):
        s.step(s.last_result.x[1] + 0.01)
    kept = s._last_iterate
    before = [a.copy() for a in _arrays(kept)]
    s.max_iter = 1
    with pytest.raises(NotConvergedError):
        s.step(s.last_result.x[1] + np.array([0.4, 0.0, 0.1, 0.0]))
    assert s._last_iterate is kept
    for p, q in zip(before, _arrays(kept), strict=True):
        np.testing.assert_array_equal(p, q)


@jit
def test_the_kernels_take_non_contiguous_arrays():
    """The switch does not check memory layouts: the kernels must take strided views."""
    from controllers.nmpc.compiled import step_kernels

    rng = np.random.default_rng(1)
    C, Cb = rng.standard_normal((5, 6))[:, ::2], rng.standard_normal((6, 4))[:, ::2]
    lam, dlam = rng.standard_normal((6, 6))[:, ::2], rng.standard_normal((6, 3))
    got = step_kernels.abs_maxima(lam, dlam, C, Cb)
    assert got == (np.abs(lam + dlam).max(), np.abs(C).max(), np.abs(Cb).max())
    with pytest.raises(ValueError, match="shape"):
        step_kernels.abs_maxima(lam, dlam[:-1], C, Cb)
