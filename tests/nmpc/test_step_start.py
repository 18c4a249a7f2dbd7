"""The start of an MPC step (``ActiveSetSQP._start_step``, ``InPASQP._start_step``: the
shift of engine/iterate.py, the NE correction of engine/inpa.py on the compiled kernel
``shifted_ne_correction``, the SQP baseline's rollout of engine/mpc_start.py).

Two independent references:

* the reference path (``compiled.disabled()``): the NumPy shift with the model's Python
  ``dynamics_point`` and the NumPy NE correction of ``InPASQP._prepare_step`` -- agreement
  to 1e-12;
* the session-start code, copied below (``_previous_*``: the NumPy row copies of the
  shift with ``dynamics_point`` and the C̄ term of λ(N) always evaluated, then
  ``_compiled_ne_correction`` -- whose kernel is ``ne_correction`` without its
  ``shift``, the session-start kernel's arithmetic unchanged; the penalty maxima by
  ``np.abs(a).max()``) -- equal entry by entry (``assert_array_equal``: the only allowed
  difference is the sign of an exact zero, from adding the zero C̄ term when μ̄(N) = 0).

Problems: the pendulum (RK4, mixed and state rows), a ship (Euler), a linear discrete
model with mixed and state rows, a model with user derivatives (no rows).  Random stored
iterates and working sets (state rows included), random previous factorisations (step
lengths limited by either constraint kind, zero or one), stored arrays of other dtypes
and layouts, non-finite rollouts; and closed loops on each problem run with the new start
against the same loops driven by the previous code's start: identical QP counts and
bitwise identical results at every step.
"""

from __future__ import annotations

import copy
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import fake_factorization, pendulum_ocp, scalar_model_derivatives, ship_ocp

from controllers.nmpc import ActiveSetSQP, InPASQP, OptimalControlProblem, compiled
from controllers.nmpc.engine.iterate import Iterate, model_step
from controllers.nmpc.engine.line_search import exact_penalty
from controllers.nmpc.engine.mpc_start import merit_penalty

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)

PEND = pendulum_ocp(N=6, umax=2.0, cart_max=0.35)  # RK4; mixed rows and a state row
SHIP = ship_ocp(N=5)  # Euler (a discrete generated model); mixed rows only


def _user_ocp():
    """A model with user derivatives (CallableModel: no generated rollout)."""
    f = lambda x, u: np.array([x[0] + 0.1 * np.sin(u[0])])  # noqa: E731
    d = scalar_model_derivatives()
    return OptimalControlProblem(1, 1, 5, f, lambda x, u: x @ x + u @ u, lambda x: x @ x,
                                 derivatives=d)


USER = _user_ocp()
_A, _B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]])
LQ = OptimalControlProblem(  # linear discrete (generated), mixed rows and a state row
    2, 1, 7, lambda x, u: _A @ x + _B @ u, lambda x, u: x @ x + 0.1 * u @ u,
    lambda x: 5.0 * (x @ x), constraints=lambda x, u: np.array([u[0] - 1.0, -1.0 - u[0]]),
    state_constraints=lambda x: np.array([-0.5 - x[1]]))
PROBLEMS = {"pend": PEND, "ship": SHIP, "user": USER, "lq": LQ}


# ------------------------------------------------------------ the session-start code
def _previous_shifted_into(self, ocp, gain, tail, out):
    x, u, lam, mub = out.x, out.u, out.lam, out.mub
    x[:-1] = self.x[1:]
    u[:-1] = self.u[1:]
    lam[:-1] = self.lam[1:]
    for a, o in ((self.mu, out.mu), (self.mub, mub), (self.Wc, out.Wc), (self.Wb, out.Wb)):
        if a.size:
            o[:-1] = a[1:]
            o[-1] = a[-1]
    if not tail:
        lam[-1] = self.lam[-1]
    if gain is None:
        u[-1] = self.u[-1]
    else:
        prev = self.x[-2] if self.x.shape[0] > 1 else self.x[-1]
        u[-1] = self.u[-1] + gain @ (self.x[-1] - prev)
    x[-1] = ocp.model.dynamics_point(self.x[-1], u[-1])
    if tail:
        lamN = ocp.model.terminal_full(x[-1:])[1][0]
        if ocp.ncs:
            lamN = lamN + ocp.model.state_full(x[-1:], mub[-1:])[1][0].T @ mub[-1]
        lam[-1] = lamN
    return Iterate(x, u, lam, out.mu, mub, out.Wc, out.Wb)


def _previous_shifted_start(solver, last):
    ocp = solver.ocp
    fac = solver._last_fac
    gain = (fac.K[-1] if solver.shift_feedback and fac is not None and fac.N == ocp.N
            else None)
    ws = solver._workspace()
    out = ws.free_slot(None, last)
    return _previous_shifted_into(last, ocp, gain, solver.shift_costates, out)


def _previous_ne_correction(solver, fac, it, x0):
    from controllers.nmpc.compiled.ne_kernels import ne_correction

    ocp = solver.ocp
    ws = solver._workspace()
    a = ws.ne_arguments(fac)
    Cv = ocp.model.stage_constraints(it.x[:-1], it.u) if ocp.nc else ws.no_c
    Cb = ocp.model.state_values(it.x) if ocp.ncs else ws.no_cb
    f = lambda v: np.ascontiguousarray(v, dtype=np.float64)  # noqa: E731
    dx0 = np.subtract(x0, it.x[0], out=ws.ne_dx0)
    x, u, lam = f(it.x), f(it.u), f(it.lam)
    # (the session-start kernel's arithmetic, in place; it is ``ne_correction`` without
    # its ``shift``, the rows being shifted by the NumPy copies above)
    mu, mub = f(it.mu), f(it.mub)
    Wc = np.ascontiguousarray(it.Wc, dtype=np.bool_)
    Wb = np.ascontiguousarray(it.Wb, dtype=np.bool_)
    # (the kernel's entry argument 0 and its four shift arrays unread: the session-start
    # signature's arithmetic)
    alpha = ne_correction(False, 0, x, u, dx0, dx0, lam, mu, mub, Wc, Wb, lam[-1], a.fx,
                          a.fu, a.K, a.Sa, a.S_N, a.Cx, a.Cu, f(Cv), a.Cbx, f(Cb), dx0,
                          float(solver.tolerance.zero), bool(solver.ne_costates), x, u,
                          lam, mu, mub, Wc, Wb, ws.ne_dx, ws.ne_du)
    if alpha > 0.0:
        it.x, it.u = x, u
        if solver.ne_costates:
            it.lam = lam
    return it


def _previous_rollout(ocp, x0, it):
    with np.errstate(over="ignore", invalid="ignore"):
        x = ocp.simulate(x0, it.u)
    it.x[0] = x0
    if not np.isfinite(x).all():
        return it
    big = max(float(np.abs(a).max()) if a.size else 0.0 for a in (it.lam, it.mu, it.mub))
    rho = exact_penalty(big)
    J_r, theta_r = ocp.merit_parts(x, it.u, x0)
    J_s, theta_s = ocp.merit_parts(it.x, it.u, x0)
    if J_r + rho * theta_r <= J_s + rho * theta_s:
        it.x = x
    return it


def _previous_start_step(solver, x0, last, shift):
    """``step``'s code before ``_run`` at the session start (compiled path)."""
    it = _previous_shifted_start(solver, last) if shift else last.copy()
    predicted = it.x[0].copy()
    if not isinstance(solver, InPASQP):
        return _previous_rollout(solver.ocp, x0, it), predicted
    fac = solver._last_fac
    if not (solver.ne_warm_start and shift and fac is not None and fac.N == solver.ocp.N):
        return it, predicted
    return _previous_ne_correction(solver, fac, it, x0), predicted


# ------------------------------------------------------------ helpers
def _arrays(it):
    return (it.x, it.u, it.lam, it.mu, it.mub, it.Wc, it.Wb)


def _stored(rng, ocp, working, mub_end_zero):
    N, nx, nu, nc, ncs = ocp.N, ocp.nx, ocp.nu, ocp.nc, ocp.ncs
    r = rng.standard_normal
    it = Iterate(0.2 * r((N + 1, nx)), r((N, nu)), r((N + 1, nx)), r((N, nc)),
                 r((N + 1, ncs)), rng.random((N, nc)) < working,
                 rng.random((N + 1, ncs)) < working)
    if mub_end_zero:
        it.mub[-1] = 0.0
    return it


def _three_starts(solver, x0, last, shift=True):
    """(new, reference, previous) starts from the same stored solution, each as copies;
    the stored solution must come out untouched."""
    keep = [a.copy() for a in _arrays(last)]

    def run(f):
        it, pred = f()
        return [a.copy() for a in _arrays(it)], pred.copy()

    new = run(lambda: solver._start_step(x0, last, shift))
    with compiled.disabled():
        ref = run(lambda: solver._start_step(x0, last, shift))
    prev = run(lambda: _previous_start_step(solver, x0, last, shift))
    for a, b in zip(_arrays(last), keep, strict=True):
        np.testing.assert_array_equal(a, b)
    return new, ref, prev


def _check(new, ref, prev):
    for (a, b, c) in zip(new[0], ref[0], prev[0], strict=True):
        assert a.shape == b.shape == c.shape and a.dtype == c.dtype
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(new[1], ref[1])
    np.testing.assert_array_equal(new[1], prev[1])


# ------------------------------------------------------------ random stored solutions
@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), problem=st.sampled_from(sorted(PROBLEMS)),
       costates=st.booleans(), feedback=st.booleans(), tail=st.booleans(),
       scale_c=st.sampled_from([0.0, 1.0, 100.0]), dx_scale=st.sampled_from([0.0, 0.1, 10.0]),
       working=st.floats(0.0, 1.0), mub_end_zero=st.booleans())
def test_inpa_start_equals_reference_and_previous_code(seed, problem, costates, feedback,
                                                       tail, scale_c, dx_scale, working,
                                                       mub_end_zero):
    rng = np.random.default_rng(seed)
    ocp = PROBLEMS[problem]
    solver = InPASQP(ocp, tol=1e-8)
    solver.ne_costates, solver.shift_feedback, solver.shift_costates = (costates, feedback,
                                                                         tail)
    solver._last_fac = fake_factorization(rng, ocp, scale_c)
    last = _stored(rng, ocp, working, mub_end_zero)
    x0 = last.x[1] + dx_scale * rng.standard_normal(ocp.nx)
    _check(*_three_starts(solver, x0, last))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), problem=st.sampled_from(sorted(PROBLEMS)),
       feedback=st.booleans(), dx_scale=st.sampled_from([0.0, 0.01, 1.0]),
       mub_end_zero=st.booleans(), shift=st.booleans())
def test_sqp_start_equals_reference_and_previous_code(seed, problem, feedback, dx_scale,
                                                      mub_end_zero, shift):
    rng = np.random.default_rng(seed)
    ocp = PROBLEMS[problem]
    solver = ActiveSetSQP(ocp, tol=1e-8)
    solver.shift_feedback = feedback
    solver._last_fac = fake_factorization(rng, ocp, 1.0)
    last = _stored(rng, ocp, 0.3, mub_end_zero)
    last.x *= 0.1
    x0 = last.x[1] + dx_scale * rng.standard_normal(ocp.nx)
    _check(*_three_starts(solver, x0, last, shift))


def test_inpa_start_without_a_correction_to_make():
    """No factorisation, a horizon it does not fit, ne_warm_start off, shift=False: the
    plain shift (or the stored solution), the same in the three codes."""
    rng = np.random.default_rng(3)
    for case in ("no_fac", "other_N", "off", "no_shift"):
        solver = InPASQP(PEND, tol=1e-8)
        fac = fake_factorization(rng, PEND, 1.0)
        if case == "other_N":
            fac.N = PEND.N + 1
        solver._last_fac = None if case == "no_fac" else fac
        solver.ne_warm_start = case != "off"
        last = _stored(rng, PEND, 0.5, False)
        x0 = last.x[1] + 0.1
        new, ref, prev = _three_starts(solver, x0, last, shift=case != "no_shift")
        _check(new, ref, prev)
        if case == "no_shift":
            for a, b in zip(new[0], _arrays(last), strict=True):
                np.testing.assert_array_equal(a, b)


def test_non_finite_rollout_leaves_the_shifted_iterate():
    rng = np.random.default_rng(1)
    solver = InPASQP(PEND, tol=1e-8)
    fac = fake_factorization(rng, PEND, 1.0)
    fac.K[2, 0, 0] = np.inf
    solver._last_fac = fac
    last = _stored(rng, PEND, 0.3, False)
    with np.errstate(invalid="ignore", over="ignore"):  # (the reference's inf * 0)
        new, ref, prev = _three_starts(solver, last.x[1] + 0.1, last)
    _check(new, ref, prev)
    solver.ne_warm_start = False  # the plain shift: what a NaN rollout must leave
    plain = _three_starts(solver, last.x[1] + 0.1, last)[0]
    for a, b in zip(new[0], plain[0], strict=True):
        np.testing.assert_array_equal(a, b)


def test_stored_arrays_of_other_dtypes_and_layouts():
    """int8 working sets, float32 multipliers, Fortran-ordered and strided co-states: the
    same start as from the float64/bool C-contiguous copies."""
    rng = np.random.default_rng(7)
    solver = InPASQP(PEND, tol=1e-8)
    solver._last_fac = fake_factorization(rng, PEND, 1.0)
    last = _stored(rng, PEND, 0.4, False)
    odd = Iterate(last.x.copy(), last.u.copy(), np.asfortranarray(last.lam),
                  last.mu.astype(np.float32), np.repeat(last.mub, 2, axis=1)[:, ::2],
                  last.Wc.astype(np.int8), last.Wb.astype(np.int8))
    plain = Iterate(*(np.ascontiguousarray(a) for a in (
        odd.x, odd.u, odd.lam, odd.mu.astype(np.float64), odd.mub)),
        odd.Wc.astype(bool), odd.Wb.astype(bool))
    x0 = last.x[1] + 0.05
    a, b, c = _three_starts(solver, x0, odd)
    _check(a, b, c)
    d = _three_starts(solver, x0, plain)[0]
    for p, q in zip(a[0], d[0], strict=True):
        np.testing.assert_array_equal(p, q)


# ------------------------------------------------------------ the pieces
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), problem=st.sampled_from(sorted(PROBLEMS)),
       scale=st.sampled_from([0.01, 1.0, 5.0]))
def test_model_step_is_the_model_s_dynamics_point(seed, problem, scale):
    ocp = PROBLEMS[problem]
    rng = np.random.default_rng(seed)
    x, u = scale * rng.standard_normal(ocp.nx), scale * rng.standard_normal(ocp.nu)
    got = model_step(ocp, x, u)
    assert got.shape == (1, ocp.nx)
    np.testing.assert_array_equal(got[0], ocp.model.dynamics_point(x, u))
    with compiled.disabled():
        np.testing.assert_array_equal(model_step(ocp, x, u)[0], got[0])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), mub_end_zero=st.booleans())
def test_shift_tail_against_the_formula(seed, mub_end_zero):
    """u(N-1) + K (x(N) - x(N-1)), f(x(N), ·) and Φ_x + C̄_x^T μ̄ at the new end point,
    from the model's point evaluations (λ(N) to rounding; equal when μ̄(N) = 0)."""
    rng = np.random.default_rng(seed)
    ocp = PEND
    last = _stored(rng, ocp, 0.3, mub_end_zero)
    K = rng.standard_normal((ocp.nu, ocp.nx))
    u_last, x_last, lam_last = last.shift_tail(ocp, K, True)
    u_ref = last.u[-1] + K @ (last.x[-1] - last.x[-2])
    x_ref = ocp.model.dynamics_point(last.x[-1], u_ref)
    Cbx = ocp.model.state_full(x_ref[None], last.mub[-1:])[1][0]
    lam_ref = ocp.model.terminal_full(x_ref[None])[1][0] + Cbx.T @ last.mub[-1]
    np.testing.assert_array_equal(u_last, u_ref)
    np.testing.assert_array_equal(x_last, x_ref)
    if mub_end_zero:
        np.testing.assert_array_equal(lam_last, lam_ref)
    else:
        np.testing.assert_allclose(lam_last, lam_ref, rtol=1e-14, atol=1e-14)
    u_plain, _, lam_plain = last.shift_tail(ocp, None, False)
    np.testing.assert_array_equal(u_plain, last.u[-1])
    np.testing.assert_array_equal(lam_plain, last.lam[-1])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nc=st.integers(0, 3), ncs=st.integers(0, 2),
       bad=st.sampled_from([None, np.nan, np.inf, -np.inf]), where=st.integers(0, 2))
def test_merit_penalty_compiled_equals_numpy(seed, nc, ncs, bad, where):
    rng = np.random.default_rng(seed)
    N, nx = 5, 3
    it = Iterate(np.zeros((N + 1, nx)), np.zeros((N, 1)), rng.standard_normal((N + 1, nx)),
                 rng.standard_normal((N, nc)), rng.standard_normal((N + 1, ncs)),
                 np.zeros((N, nc), bool), np.zeros((N + 1, ncs), bool))
    target = (it.lam, it.mu, it.mub)[where]
    if bad is not None and target.size:
        target.flat[rng.integers(target.size)] = bad
    big = max(float(np.abs(a).max()) if a.size else 0.0 for a in (it.lam, it.mu, it.mub))
    got = merit_penalty(it)
    with compiled.disabled():
        ref = merit_penalty(it)
    assert (np.isnan(got) and np.isnan(ref)) or got == ref
    assert (np.isnan(ref) and np.isnan(exact_penalty(big))) or ref == exact_penalty(big)


# ------------------------------------------------------------ closed loops
def _loop(ocp, cls, x0, steps, previous, **options):
    solver = cls(ocp, tol=1e-8, max_iter=300, raise_on_failure=False, **options)
    if previous:
        solver._start_step = types.MethodType(_previous_start_step, solver)
    res = solver.solve(x0)
    x, out = np.array(x0, float), []
    rng = np.random.default_rng(11)
    for k in range(steps):
        # the model with a 10 % weaker input, plus a kick at step 4
        x = ocp.model.dynamics_point(x, 0.9 * res.u[0]) + (
            0.05 * rng.standard_normal(ocp.nx) if k == 4 else 0.0)
        res = solver.step(x)
        out.append(copy.deepcopy((res.x, res.u, res.lam, res.mu, res.mubar, res.active,
                                  res.active_state, res.predicted_x0, res.dx0,
                                  res.iterations, res.status)))
    return out


@pytest.mark.parametrize("cls", [InPASQP, ActiveSetSQP])
@pytest.mark.parametrize("problem", ["pend", "ship", "user", "lq"])
def test_closed_loops_equal_the_previous_code_s(cls, problem):
    ocp, x0, options = {
        "pend": (pendulum_ocp(N=10, umax=2.0, cart_max=0.35), np.array([0.0, 0.0, 0.2, 0.0]),
                 {}),
        "ship": (SHIP, np.array([0.3, -0.2, 0.1, 0.0, 0.5]), {"globalization": "filter"}),
        "user": (USER, np.array([1.0]), {}),
        "lq": (LQ, np.array([1.0, -0.3]), {}),
    }[problem]
    new = _loop(ocp, cls, x0, 12, False, **options)
    old = _loop(ocp, cls, x0, 12, True, **options)
    assert sum(s[-2] for s in new) > 0  # the loops solve QPs
    for a, b in zip(new, old, strict=True):
        assert a[-2:] == b[-2:]
        for p, q in zip(a[:-2], b[:-2], strict=True):
            np.testing.assert_array_equal(p, q)
