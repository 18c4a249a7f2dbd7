"""The SQP iteration's glue (session 8): the KKT test as one vector, the trial point of
the full step in one kernel, and the line search around them.

References, each computed independently of the code under test:

* :func:`kkt_test` against the definitions of the components of (2.83) written here as
  plain NumPy reductions and Python ``max`` in the documented order (NaN rules included),
  the working-set update as boolean expressions, and :math:`\\|x(0) - x_0\\|_1` as
  ``np.abs(x[0] - x0).sum()`` -- bitwise, compiled and reference path, on random arrays
  with NaNs, signed zeros, empty constraint sets, one-stage horizons and up to 300
  states (the kernel's sum below 8 states, NumPy's above);
* :func:`full_step_into` against ``Iterate.advanced(step, 1.0)`` (fresh arrays), bitwise;
* :func:`merit_line_search` against a copy of the search as it stood at the start of the
  session (allocating trial points, the merit parts re-evaluated at the iterate): the
  same accepted α and bitwise the same trial iterate on random iterates and steps of a
  constrained pendulum, halvings and the Maratos test included;
* :func:`zero_off_working_set` against ``np.where(Wc, mu, 0.0)``, bitwise;
* whole SQP runs with the kernels replaced by their NumPy references (and the zeroed
  multipliers as np.where's new array): the same histories, traces and bitwise the same
  solutions.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import pendulum_ocp

from controllers.nmpc import ActiveSetSQP, InPASQP, compiled
from controllers.nmpc.engine import line_search as ls_module
from controllers.nmpc.engine import sqp as sqp_module
from controllers.nmpc.engine.globalization import ARMIJO, MIN_STEP
from controllers.nmpc.engine.iterate import Direction, Iterate
from controllers.nmpc.engine.kkt import (
    COMPONENTS,
    INITIAL_L1,
    RESIDUAL,
    components_of,
    kkt_components,
    kkt_residual,
    kkt_test,
)
from controllers.nmpc.engine.line_search import MAX_HALVINGS, cost_slope, merit_line_search
from controllers.nmpc.engine.progress import Progress

jit = pytest.mark.skipif(not compiled.enabled(), reason="numba missing or ROBUSTSETS_JIT=0")


# ------------------------------------------------------------------ the KKT test
def _array(rng, shape, nan, zeros):
    a = rng.standard_normal(shape) * 10.0 ** rng.integers(-3, 3, shape)
    if zeros and a.size:
        a[rng.random(shape) < 0.4] = 0.0
        a[rng.random(shape) < 0.2] = -0.0
    if nan and a.size:
        a.flat[int(rng.integers(a.size))] = np.nan
    return a


def _pymax(values):
    """Python's max: the first value unless a later one is greater (a NaN first stays,
    a NaN later is passed over)."""
    best = values[0]
    for v in values[1:]:
        if v > best:
            best = v
    return best


def _definitions(lin, x, x0, mu, mub):
    """The seven components of (2.83) extended to infeasible iterates, from the
    definitions: max-norms of H_u, of H_x - λ, of x(0) - x0 and of the defects; the
    largest violation, the most negative multiplier and the largest |μ C| over the mixed
    rows and the state rows of nodes 1..N (a part with no entries contributes 0)."""
    def amax(a):
        return float(np.max(np.abs(a))) if a.size else 0.0

    C, Cb = lin.C, lin.Cb[1:]
    primal, dual, compl = [0.0], [0.0], [0.0]
    if C.size:
        primal.append(float(np.max(C)))
        dual.append(float(np.max(-mu)))
        compl.append(float(np.max(np.abs(mu * C))))
    if Cb.size:
        primal.append(float(np.max(Cb)))
        dual.append(float(np.max(-mub[1:])))
        compl.append(float(np.max(np.abs(mub[1:] * Cb))))
    comp = [amax(lin.Hu), amax(lin.hx), float(np.max(np.abs(x[0] - x0))), amax(lin.defect),
            _pymax(primal + [0.0]), _pymax(dual + [0.0]), _pymax(compl)]
    return comp, _pymax(comp), float(np.abs(x[0] - x0).sum())


def _same(a, b):
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) ==
                                                   math.copysign(1, b))


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 6),
       nx=st.sampled_from([1, 2, 3, 7, 8, 9, 17, 64, 127, 128, 129, 300]),
       nu=st.integers(0, 2), nc=st.integers(0, 3), ncs=st.integers(0, 2),
       nan=st.sampled_from(["none", "Hu", "hx", "x", "defect", "C", "mu", "Cb", "mub"]),
       zeros=st.booleans(), reference=st.booleans())
def test_kkt_test_against_the_definitions(seed, N, nx, nu, nc, ncs, nan, zeros, reference):
    if not reference and not compiled.enabled():
        reference = True
    rng = np.random.default_rng(seed)
    lin = SimpleNamespace(
        Hu=_array(rng, (N, nu), nan == "Hu", zeros), hx=_array(rng, (N + 1, nx), nan == "hx",
                                                              zeros),
        defect=_array(rng, (N, nx), nan == "defect", zeros),
        C=_array(rng, (N, nc), nan == "C", zeros), Cb=_array(rng, (N + 1, ncs), nan == "Cb",
                                                            zeros))
    x = _array(rng, (N + 1, nx), nan == "x", zeros)
    x0 = x[0] + (0.0 if zeros and rng.random() < 0.3 else rng.standard_normal(nx))
    mu = _array(rng, (N, nc), nan == "mu", zeros)
    mub = _array(rng, (N + 1, ncs), nan == "mub", zeros)
    Wc, Wb = rng.random((N, nc)) < 0.3, rng.random((N + 1, ncs)) < 0.3
    tol = float(rng.choice([1e-8, 0.5]))
    want_c = Wc | (lin.C > tol)
    want_b = Wb | (lin.Cb > tol)
    want_b[0] = Wb[0]
    comp, res, l1 = _definitions(lin, x, x0, mu, mub)
    if reference:
        with compiled.disabled():
            v = kkt_test(lin, x, x0, mu, mub, Wc, Wb, tol)
    else:
        v = kkt_test(lin, x, x0, mu, mub, Wc, Wb, tol)
    np.testing.assert_array_equal(Wc, want_c)
    np.testing.assert_array_equal(Wb, want_b)
    got = v[:RESIDUAL].tolist()
    assert all(_same(p, q) for p, q in zip(got, comp, strict=True)), (got, comp)
    assert _same(v.item(RESIDUAL), res)
    assert _same(v.item(INITIAL_L1), l1)
    # the dict of the result, in the order of COMPONENTS, and the public functions
    d = components_of(v)
    assert tuple(d) == COMPONENTS
    assert all(_same(d[k], c) for k, c in zip(COMPONENTS, comp, strict=True))
    ref = kkt_components(lin, x, x0, mu, mub)
    assert tuple(ref) == COMPONENTS
    assert all(_same(d[k], ref[k]) for k in COMPONENTS)
    assert _same(kkt_residual(ref), res)


@jit
def test_kkt_test_updates_working_sets_of_another_layout_in_numpy():
    """Working sets the kernel cannot write in place (another dtype) get the update in
    NumPy; the vector is the same."""
    rng = np.random.default_rng(3)
    N, nx, nc, ncs = 4, 2, 2, 1
    lin = SimpleNamespace(Hu=rng.standard_normal((N, 1)), hx=rng.standard_normal((N + 1, nx)),
                          defect=rng.standard_normal((N, nx)), C=rng.standard_normal((N, nc)),
                          Cb=rng.standard_normal((N + 1, ncs)))
    x, x0 = rng.standard_normal((N + 1, nx)), rng.standard_normal(nx)
    mu, mub = rng.standard_normal((N, nc)), rng.standard_normal((N + 1, ncs))
    Wc, Wb = np.zeros((N, nc), bool), np.zeros((N + 1, ncs), bool)
    a = kkt_test(lin, x, x0, mu, mub, Wc, Wb, 0.1)
    Wc2, Wb2 = np.zeros((N, nc), np.int8), np.zeros((N + 1, ncs), np.int8)
    b = kkt_test(lin, x, x0, mu, mub, Wc2, Wb2, 0.1)
    np.testing.assert_array_equal(a[:INITIAL_L1 + 1], b[:INITIAL_L1 + 1])
    np.testing.assert_array_equal(Wc, Wc2.astype(bool))
    np.testing.assert_array_equal(Wb, Wb2.astype(bool))


# ------------------------------------------------------------------ the full step
def _random_iterate(rng, N, nx, nu, nc, ncs):
    r = rng.standard_normal
    return Iterate(r((N + 1, nx)), r((N, nu)), r((N + 1, nx)), r((N, nc)), r((N + 1, ncs)),
                   rng.random((N, nc)) < 0.4, rng.random((N + 1, ncs)) < 0.4)


@jit
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 6), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(0, 3), ncs=st.integers(0, 2),
       nan=st.booleans())
def test_full_step_into_equals_the_allocating_step(seed, N, nx, nu, nc, ncs, nan):
    rng = np.random.default_rng(seed)
    it = _random_iterate(rng, N, nx, nu, nc, ncs)
    d = _random_iterate(rng, N, nx, nu, nc, ncs)
    step = Direction(d.x, d.u, d.lam, d.mu, d.mub)
    if nan:
        step.dx[rng.integers(N + 1), rng.integers(nx)] = np.nan
        it.lam[0, 0] = -0.0
        step.dlam[0, 0] = 0.0
    buf = _random_iterate(rng, N, nx, nu, nc, ncs)  # (stale contents: all overwritten)
    got = ls_module.full_step_into(it, step, buf)
    want = it.advanced(step, 1.0)
    for f in ("x", "u", "lam", "mu", "mub", "Wc", "Wb"):
        a, b = getattr(got, f), getattr(want, f)
        assert a is getattr(buf, f)
        assert a.tobytes() == b.tobytes(), f


@jit
def test_full_step_into_checks_shapes():
    from controllers.nmpc.compiled import step_kernels

    rng = np.random.default_rng(0)
    it = _random_iterate(rng, 3, 2, 1, 1, 1)
    buf = _random_iterate(rng, 3, 2, 1, 1, 1)
    bad = _random_iterate(rng, 2, 2, 1, 1, 1)
    with pytest.raises(ValueError, match="shape"):
        step_kernels.full_step_into(it.x, it.u, it.lam, it.mu, it.mub, it.Wc, it.Wb, bad.x,
                                    it.u, it.lam, it.mu, it.mub, buf.x, buf.u, buf.lam,
                                    buf.mu, buf.mub, buf.Wc, buf.Wb)


@jit
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 6), nc=st.integers(0, 3))
def test_zero_off_working_set_equals_np_where(seed, N, nc):
    from controllers.nmpc.compiled import step_kernels

    rng = np.random.default_rng(seed)
    mu = _array(rng, (N, nc), True, True)
    if mu.size:
        mu.flat[0] = np.inf
    Wc = rng.random((N, nc)) < 0.5
    want = np.where(Wc, mu, 0.0)
    step_kernels.zero_off_working_set(mu, Wc)
    assert mu.tobytes() == want.tobytes()
    with pytest.raises(ValueError, match="shape"):
        step_kernels.zero_off_working_set(mu, np.zeros((N + 1, nc), bool))


# ------------------------------------------------------------------ the line search
def _session_start_search(solver, lin, it, step, x0, res_now, prog):
    """The merit line search as it stood at the start of session 8 (allocating trial
    points; φ(0) from the linearisation's sums and a fresh |x(0) - x0| sum)."""
    ocp = solver.ocp
    alpha = 1.0
    J0, viol0 = (prog.merit_parts if prog.merit_at is it.x
                 else solver._merit_parts_from(lin, it, x0))
    phi0 = J0 + prog.rho * viol0
    D = cost_slope(lin, step) - prog.rho * viol0
    for ls in range(MAX_HALVINGS):
        trial = it.advanced(step, alpha)
        prog.merit_parts = solver._merit_parts(trial, x0)
        prog.merit_at = trial.x
        phi = prog.merit_parts[0] + prog.rho * prog.merit_parts[1]
        if math.isfinite(phi) and phi <= phi0 + ARMIJO * alpha * min(D, 0.0):
            return trial, alpha
        if ls == 0:
            tl = ocp.linearize(trial.x, trial.u, trial.lam, trial.mu, trial.mub,
                               second_order=False)
            rt = kkt_residual(kkt_components(tl, trial.x, x0, trial.mu, trial.mub))
            if np.isfinite(rt) and rt < 0.9 * res_now:
                prog.cached = tl
                return trial, alpha
        alpha *= 0.5
        if alpha < MIN_STEP:
            break
    return None, alpha


OCP = pendulum_ocp(N=8, umax=2.0, cart_max=0.35)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.sampled_from([1e-3, 0.1, 1.0, 30.0]),
       rho=st.sampled_from([1.0, 50.0]), known=st.booleans(), res_now=st.floats(1e-3, 1e3))
def test_line_search_equals_the_session_start_search(seed, scale, rho, known, res_now):
    rng = np.random.default_rng(seed)
    ocp = OCP
    N, nx, nu, nc, ncs = ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs
    solver = InPASQP(ocp, tol=1e-8)
    x0 = np.array([np.pi - 0.3, 0.0, 0.1, 0.0])
    it = _random_iterate(rng, N, nx, nu, nc, ncs)
    it.x = it.x * 0.2 + x0
    d = _random_iterate(rng, N, nx, nu, nc, ncs)
    step = Direction(scale * d.x, scale * d.u, d.lam, d.mu, d.mub)
    lin = ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub, second_order=False)
    results = []
    for search in (merit_line_search, _session_start_search):
        prog = Progress(rho=rho)
        if known:  # the previous search's merit parts at this iterate
            prog.merit_parts, prog.merit_at = solver._merit_parts(it, x0), it.x
        # the iteration's KKT test at the iterate (its x(0) sum is what the search reuses)
        prog.test = kkt_test(lin, it.x, x0, it.mu, it.mub, it.Wc.copy(), it.Wb.copy(),
                             solver.tol)
        prog.test_at = it.x
        trial, alpha = search(solver, lin, it, step, x0, res_now, prog)
        results.append((trial, alpha, prog.merit_parts, prog.cached is not None))
    (t1, a1, p1, c1), (t2, a2, p2, c2) = results
    assert a1 == a2 and c1 == c2 and p1 == p2
    assert (t1 is None) == (t2 is None)
    if t1 is not None:
        for f in ("x", "u", "lam", "mu", "mub", "Wc", "Wb"):
            assert getattr(t1, f).tobytes() == getattr(t2, f).tobytes(), f


# ------------------------------------------------------------------ whole runs
def _numpy_full_step(it, step, buf):
    return it.advanced_into(step, 1.0, buf)


def _reference_test(*args, **kw):
    with compiled.disabled():
        return kkt_test(*args, **kw)


@jit
@pytest.mark.parametrize("cls", [ActiveSetSQP, InPASQP])
def test_runs_with_the_numpy_references_are_bitwise_the_same(cls, monkeypatch):
    """A closed loop of the constrained pendulum with the KKT vector, the full step and
    the zeroed multipliers from NumPy (new arrays) instead of the kernels (in place):
    identical histories, traces, counts and bitwise identical solutions (the kernels
    compute the same values, and nothing else reads the arrays written in place)."""
    ocp = pendulum_ocp(N=12, umax=2.0, cart_max=0.35)
    x0 = np.array([np.pi - 0.4, 0.0, 0.2, 0.0])

    def loop():
        s = cls(ocp, tol=1e-8, max_iter=300, raise_on_failure=False)
        res = [s.solve(x0)]
        x = x0.copy()
        for _ in range(10):
            x = ocp.model.dynamics_point(x, 0.9 * res[-1].u[0])
            res.append(s.step(x))
        return res

    a = loop()
    monkeypatch.setattr(ls_module, "full_step_into", _numpy_full_step)
    monkeypatch.setattr(sqp_module, "kkt_test", _reference_test)
    drop = sqp_module.drop_inactive_multipliers
    in_place = []

    def new_arrays(it, flag):  # np.where's new array, as at the start of the session
        in_place.append(flag)
        drop(it, False)

    monkeypatch.setattr(sqp_module, "drop_inactive_multipliers", new_arrays)
    b = loop()
    assert any(in_place)  # (the in-place path was taken in the first loop)
    assert sum(r.iterations for r in a) > 10
    for p, q in zip(a, b, strict=True):
        assert (p.iterations, p.status, p.extra["sqp_iterations"]) == (
            q.iterations, q.status, q.extra["sqp_iterations"])
        assert p.history == q.history and p.extra["trace"] == q.extra["trace"]
        assert p.kkt_components == q.kkt_components and p.kkt_residual == q.kkt_residual
        for f in ("u", "x", "lam", "mu", "mubar", "active", "active_state"):
            assert getattr(p, f).tobytes() == getattr(q, f).tobytes(), f


@jit
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), tol=st.sampled_from([1e-8, 0.05]))
def test_the_iterations_unchecked_call_equals_the_checked_and_reference_calls(seed, tol):
    """``own_arrays=True`` (no layout checks, the SQP iteration's call) on a compiled
    linearisation of the constrained pendulum: the vector and the updated working sets
    equal those of the checked call and of the NumPy reference, bitwise."""
    rng = np.random.default_rng(seed)
    ocp = OCP
    it = _random_iterate(rng, ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs)
    it.x = it.x * 0.3 + np.array([np.pi, 0.0, 0.0, 0.0])
    x0 = it.x[0] + 0.1 * rng.standard_normal(ocp.nx)
    lin = ocp.linearize(it.x, it.u, it.lam, it.mu, it.mub, second_order=False)
    assert "merit_sums" in lin.extra  # (the compiled driver's linearisation)
    got = []
    for mode in ("own", "checked", "reference"):
        Wc, Wb = it.Wc.copy(), it.Wb.copy()
        if mode == "reference":
            with compiled.disabled():
                v = kkt_test(lin, it.x, x0, it.mu, it.mub, Wc, Wb, tol)
        else:
            v = kkt_test(lin, it.x, x0, it.mu, it.mub, Wc, Wb, tol,
                         own_arrays=mode == "own")
        got.append((v[:INITIAL_L1 + 1].tobytes(), Wc.tobytes(), Wb.tobytes()))
    assert got[0] == got[1] == got[2]
