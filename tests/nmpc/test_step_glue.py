"""The MPC step's trimmed glue against independent references.

* The shift and the trial point written into buffers holding stale values (NaN, every
  working-set flag set) equal the allocating references (the shift as ``np.concatenate``
  row moves, the trial point as fresh sums): the shift skips the rows it overwrites
  afterwards, so every row must still be written (every combination of ``gain``/``tail``,
  empty constraint sets included);
* the merit function's slope (three dot products) equals the element-wise products
  summed, the line search's formula before, to rounding (hypothesis).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import pendulum_ocp
from test_step_workspace import _concat_shift

from controllers.nmpc.engine import line_search
from controllers.nmpc.engine.iterate import Direction, Iterate
from controllers.nmpc.engine.workspace import SQPWorkspace

OCP = pendulum_ocp(N=5, umax=2.0, cart_max=0.35)


def _random_iterate(rng, N, nx, nu, nc, ncs):
    r = rng.standard_normal
    return Iterate(r((N + 1, nx)), r((N, nu)), r((N + 1, nx)), r((N, nc)), r((N + 1, ncs)),
                   rng.random((N, nc)) < 0.4, rng.random((N + 1, ncs)) < 0.4)


def _spoiled(ws: SQPWorkspace) -> SQPWorkspace:
    for s in ws.slots:
        for a in (s.x, s.u, s.lam, s.mu, s.mub):
            a.fill(np.nan)
        s.Wc.fill(True)
        s.Wb.fill(True)
    return ws


def _same(a: Iterate, b: Iterate) -> None:
    for p, q in zip((a.x, a.u, a.lam, a.mu, a.mub, a.Wc, a.Wb),
                    (b.x, b.u, b.lam, b.mu, b.mub, b.Wc, b.Wb), strict=True):
        assert p.shape == q.shape and p.dtype == q.dtype
        np.testing.assert_array_equal(p, q)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), with_gain=st.booleans(), tail=st.booleans())
def test_shift_into_a_spoiled_buffer_writes_every_row(seed, with_gain, tail):
    rng = np.random.default_rng(seed)
    ocp = OCP
    it = _random_iterate(rng, ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs)
    it.x *= 0.1
    gain = 0.3 * rng.standard_normal((ocp.nu, ocp.nx)) if with_gain else None
    ref = _concat_shift(it, ocp, gain, tail)  # np.concatenate row moves, fresh arrays
    ws = _spoiled(SQPWorkspace.for_dims(ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs))
    got = it.shifted_into(ocp, gain, tail, ws.free_slot(None, it))
    _same(got, ref)
    assert all(np.isfinite(a).all() for a in (got.x, got.u, got.lam, got.mu, got.mub))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), alpha=st.sampled_from([1.0, 0.5, 0.3]),
       nc=st.integers(0, 2), ncs=st.integers(0, 2))
def test_trial_point_in_a_spoiled_buffer_equals_the_fresh_one(seed, alpha, nc, ncs):
    rng = np.random.default_rng(seed)
    N, nx, nu = 4, 3, 2
    it = _random_iterate(rng, N, nx, nu, nc, ncs)
    d = _random_iterate(rng, N, nx, nu, nc, ncs)
    step = Direction(d.x, d.u, d.lam, d.mu, d.mub)
    ws = _spoiled(SQPWorkspace.for_dims(N, nx, nu, nc, ncs))
    got = it.advanced_into(step, alpha, ws.free_slot(it, None))
    ref = Iterate(it.x + alpha * d.x, it.u + alpha * d.u, it.lam + alpha * d.lam,
                  it.mu + alpha * d.mu, it.mub + alpha * d.mub, it.Wc.copy(), it.Wb.copy())
    _same(got, ref)


class _Lin:
    def __init__(self, Lx, Lu, Phix):
        self.Lx, self.Lu, self.Phix = Lx, Lu, Phix


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 30), nx=st.integers(1, 6),
       nu=st.integers(1, 3))
def test_cost_slope_equals_the_summed_products(seed, N, nx, nu):
    rng = np.random.default_rng(seed)
    r = rng.standard_normal
    lin = _Lin(r((N, nx)), r((N, nu)), r(nx))
    step = Direction(r((N + 1, nx)), r((N, nu)), r((N + 1, nx)), r((N, 0)), r((N + 1, 0)))
    ref = (float((lin.Lx * step.dx[:-1]).sum() + (lin.Lu * step.du).sum())
           + float(lin.Phix @ step.dx[-1]))
    scale = (np.abs(lin.Lx * step.dx[:-1]).sum() + np.abs(lin.Lu * step.du).sum()
             + np.abs(lin.Phix * step.dx[-1]).sum())
    got = line_search.cost_slope(lin, step)  # type: ignore[arg-type]
    assert abs(got - ref) <= 1e-13 * scale
