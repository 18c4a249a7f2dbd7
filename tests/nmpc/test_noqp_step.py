"""The MPC step that needs no QP, and the glue around it (issue 18).

References, each independent of the code under test:

* the fused working-set update and KKT reductions
  (:func:`~controllers.nmpc.engine.kkt.add_violated_and_components`, one kernel call)
  against an explicit double loop over the stages and rows and against the two separate
  NumPy steps they replace (hypothesis: NaNs, signed zeros, empty constraint sets, N = 1,
  working sets of another layout);
* the workspace's buffer choice against ``np.shares_memory`` over every pair of arrays,
  on iterates that mix arrays of several buffers and fresh arrays;
* whole MPC steps of random constrained LQ problems with a Riccati terminal weight: a small
  perturbation is corrected exactly by the neighboring-extremal step (the closed-form LQR
  rollout, no QP), a large one drives an input bound active and still solves QPs -- the
  compiled path against the reference (``compiled.disabled()``) to 1e-12 on states,
  inputs, multipliers, working sets and KKT components, with equal QP counts.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from robustness_problems import random_lq

from controllers.nmpc import InPASQP, compiled
from controllers.nmpc.engine.iterate import Iterate
from controllers.nmpc.engine.kkt import add_violated_and_components, kkt_components
from controllers.nmpc.engine.workspace import SQPWorkspace

jit = pytest.mark.skipif(not compiled.enabled(), reason="numba missing or ROBUSTSETS_JIT=0")


def _array(rng, shape, nan, zeros):
    a = rng.standard_normal(shape)
    if zeros and a.size:
        a[rng.random(shape) < 0.4] = 0.0
        a[rng.random(shape) < 0.2] = -0.0
    if nan and a.size:
        a.flat[int(rng.integers(a.size))] = np.nan
    return a


def _loop_reference(lin, x, x0, mu, mub, Wc, Wb, tol):
    """The update and the components written out entry by entry (no NumPy reduction)."""
    Wc, Wb = Wc.copy(), Wb.copy()
    for k in range(lin.C.shape[0]):
        for j in range(lin.C.shape[1]):
            if lin.C[k, j] > tol:
                Wc[k, j] = True
    for k in range(1, lin.Cb.shape[0]):
        for j in range(lin.Cb.shape[1]):
            if lin.Cb[k, j] > tol:
                Wb[k, j] = True

    def mx(vals):
        vals = list(vals)
        if any(math.isnan(v) for v in vals):
            return math.nan
        return max(vals) if vals else None

    def entries(A, r0=0):
        return [float(A[k, j]) for k in range(r0, A.shape[0]) for j in range(A.shape[1])]

    comp = {"stationarity_u": mx(abs(v) for v in entries(lin.Hu)) or 0.0,
            "stationarity_x": mx(abs(v) for v in entries(lin.hx)) or 0.0,
            "initial": mx(abs(float(a) - float(b)) for a, b in zip(x[0], x0, strict=True)),
            "dynamics": mx(abs(v) for v in entries(lin.defect)) or 0.0}
    primal = dual = compl = 0.0
    for V, M, r0 in ((lin.C, mu, 0), (lin.Cb, mub, 1)):
        if V.shape[1] and V.shape[0] > r0:
            primal = _pmax(primal, mx(entries(V, r0)))
            dual = _pmax(dual, mx(-v for v in entries(M, r0)))
            compl = _pmax(compl, mx(abs(m * v) for m, v in zip(entries(M, r0),
                                                               entries(V, r0), strict=True)))
    comp["primal"] = _pmax(primal, 0.0)
    comp["dual"] = _pmax(dual, 0.0)
    comp["complementarity"] = compl
    return comp, Wc, Wb


def _pmax(a, b):
    """Python's max(a, b) (keeps a unless b is greater; a NaN a stays)."""
    return max(a, b)


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert (math.isnan(a[k]) and math.isnan(b[k])) or a[k] == b[k], (k, a[k], b[k])


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 6), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(0, 3), ncs=st.integers(0, 2),
       nan=st.sampled_from(["none", "Hu", "C", "Cb", "mu", "defect"]),
       zeros=st.booleans(), tol=st.sampled_from([0.0, 0.3, 1e-9, math.inf]),
       layout=st.sampled_from(["C", "strided", "int"]))
def test_update_and_components_against_loops(seed, N, nx, nu, nc, ncs, nan, zeros, tol,
                                             layout):
    rng = np.random.default_rng(seed)
    lin = SimpleNamespace(
        Hu=_array(rng, (N, nu), nan == "Hu", zeros), hx=_array(rng, (N + 1, nx), False, zeros),
        defect=_array(rng, (N, nx), nan == "defect", zeros),
        C=_array(rng, (N, nc), nan == "C", zeros),
        Cb=_array(rng, (N + 1, ncs), nan == "Cb", zeros))
    x = rng.standard_normal((N + 1, nx))
    x0 = x[0] + (0.0 if zeros else rng.standard_normal(nx))
    mu = _array(rng, (N, nc), nan == "mu", zeros)
    mub = _array(rng, (N + 1, ncs), False, zeros)
    Wc0, Wb0 = rng.random((N, nc)) < 0.3, rng.random((N + 1, ncs)) < 0.3
    ref, Wc_ref, Wb_ref = _loop_reference(lin, x, x0, mu, mub, Wc0, Wb0, tol)
    for off in (False, True):
        if layout == "strided":  # views of every other column of a wider array
            Wc, Wb = np.zeros((N, 2 * nc), bool)[:, ::2], np.zeros((N + 1, 2 * ncs), bool)[:, ::2]
            Wc[...], Wb[...] = Wc0, Wb0
        elif layout == "int":
            Wc, Wb = Wc0.astype(np.int8), Wb0.astype(np.int8)
        else:
            Wc, Wb = Wc0.copy(), Wb0.copy()
        if off:
            with compiled.disabled():
                got = add_violated_and_components(lin, x, x0, mu, mub, Wc, Wb, tol)
        else:
            got = add_violated_and_components(lin, x, x0, mu, mub, Wc, Wb, tol)
        _same(got, ref)
        np.testing.assert_array_equal(Wc.astype(bool), Wc_ref)
        np.testing.assert_array_equal(Wb.astype(bool), Wb_ref)
        # the update is the one of the two separate steps it replaces
        _same(got, kkt_components(lin, x, x0, mu, mub))


@jit
def test_components_alone_leave_every_working_set_alone():
    """kkt_components runs the same kernel with no update (add_tol = inf)."""
    rng = np.random.default_rng(4)
    lin = SimpleNamespace(Hu=rng.standard_normal((3, 1)), hx=rng.standard_normal((4, 2)),
                          defect=rng.standard_normal((3, 2)), C=np.full((3, 2), 5.0),
                          Cb=np.full((4, 1), 5.0))
    z = np.zeros
    kkt_components(lin, z((4, 2)), z(2), z((3, 2)), z((4, 1)))
    kkt_components(lin, z((4, 2)), z(2), z((3, 2)), z((4, 1)))
    from controllers.nmpc.engine import kkt

    for Wc, Wb in kkt._NO_W.values():
        assert not Wc.any() and not Wb.any()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nc=st.integers(0, 2), ncs=st.integers(0, 2))
def test_free_slot_shares_no_memory(seed, nc, ncs):
    """Iterates mixing arrays of several buffers with fresh ones: the buffer handed out
    shares memory with neither (checked by np.shares_memory on every pair)."""
    rng = np.random.default_rng(seed)
    N, nx, nu = 4, 3, 2
    ws = SQPWorkspace.for_dims(N, nx, nu, nc, ncs)
    fresh = Iterate(np.zeros((N + 1, nx)), np.zeros((N, nu)), np.zeros((N + 1, nx)),
                    np.zeros((N, nc)), np.zeros((N + 1, ncs)), np.zeros((N, nc), bool),
                    np.zeros((N + 1, ncs), bool))
    names = ("x", "u", "lam", "mu", "mub", "Wc", "Wb")
    sources = [*ws.slots, fresh]

    def mixed():
        # arrays from at most one buffer plus fresh ones (at most two buffers are busy)
        pick = sources[int(rng.integers(len(sources)))]
        return Iterate(*(getattr(pick if rng.random() < 0.7 else fresh, n) for n in names))

    for _ in range(10):
        busy = mixed() if rng.random() < 0.8 else None
        stored = mixed() if rng.random() < 0.8 else None
        got = ws.free_slot(busy, stored)
        for it in (busy, stored):
            if it is None:
                continue
            for a in (getattr(got, n) for n in names):
                for b in (getattr(it, n) for n in names):
                    assert not (a.size and b.size and np.shares_memory(a, b))
        assert ws.fits(got) and ws.fits(fresh)
    wrong = Iterate(np.zeros((N + 2, nx)), *(getattr(fresh, n) for n in names[1:]))
    assert not ws.fits(wrong)


def _arrays(res):
    return (res.x, res.u, res.lam, res.mu, res.mubar)


def _step_pair(p, x_next, warm_x0):
    """The same two-step MPC run on the compiled and the reference path."""
    out = []
    for off in (False, True):
        solver = InPASQP(p.ocp, tol=1e-9, max_iter=200)
        if off:
            with compiled.disabled():
                solver.solve(warm_x0)
                out.append(solver.step(x_next))
        else:
            solver.solve(warm_x0)
            out.append(solver.step(x_next))
    return out


def _assert_close(a, b):
    assert a.iterations == b.iterations and a.status == b.status
    assert a.extra["sqp_iterations"] == b.extra["sqp_iterations"]
    for p, q in zip(_arrays(a), _arrays(b), strict=True):
        np.testing.assert_allclose(p, q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.active, b.active)
    np.testing.assert_array_equal(a.active_state, b.active_state)
    for k in a.kkt_components:
        assert abs(a.kkt_components[k] - b.kkt_components[k]) <= 1e-12
    assert a.message == f"||Lambda|| = {a.kkt_residual:.3e} <= tol = {1e-9:.1e}"


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nx=st.integers(2, 4), nu=st.integers(1, 2))
def test_no_qp_step_fast_path_against_reference(seed, nx, nu):
    """A small perturbation of a stable LQ problem's prediction: the NE correction is the
    next optimum (Riccati terminal weight, bounds inactive), so the step solves no QP on
    either path, and equals the closed-form LQR rollout."""
    rng = np.random.default_rng(seed)
    p = random_lq(rng, 8, nx, nu, radius=0.9)
    x0 = 0.05 * p.x0
    solver = InPASQP(p.ocp, tol=1e-9)
    r0 = solver.solve(x0)
    x_next = r0.x[1] + 1e-3 * rng.standard_normal(nx)
    a, b = _step_pair(p, x_next, x0)
    _assert_close(a, b)
    if np.abs(a.u).max() < 0.9 * p.umax.min():  # bounds inactive: LQR is the optimum
        assert a.iterations == 0
        K = -np.linalg.solve(p.R + p.B.T @ p.P @ p.B, p.B.T @ p.P @ p.A)
        xs = [x_next]
        for _ in range(8):
            xs.append(p.A @ xs[-1] + p.B @ (K @ xs[-1]))
        np.testing.assert_allclose(a.x, np.array(xs), atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nx=st.integers(2, 4), nu=st.integers(1, 2))
def test_step_whose_correction_is_not_enough_still_solves_qps(seed, nx, nu):
    """A large perturbation drives an input bound active along the NE path: the
    correction stops at the bound (α < 1) and the step solves QPs, on both paths alike."""
    rng = np.random.default_rng(seed)
    p = random_lq(rng, 8, nx, nu, radius=0.9)
    x0 = 0.05 * p.x0
    solver = InPASQP(p.ocp, tol=1e-9)
    r0 = solver.solve(x0)
    K = -np.linalg.solve(p.R + p.B.T @ p.P @ p.B, p.B.T @ p.P @ p.A)
    # a perturbation whose LQR input exceeds the bound threefold
    d = rng.standard_normal(nx)
    d *= 3.0 * p.umax.max() / max(np.abs(K @ d).max(), 1e-12)
    a, b = _step_pair(p, r0.x[1] + d, x0)
    _assert_close(a, b)
    assert a.converged and a.iterations >= 1
    assert np.abs(a.u).max() <= p.umax.max() + 1e-9
