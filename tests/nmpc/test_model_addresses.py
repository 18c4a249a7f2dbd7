"""An engine kernel calling a model's compiled merit function by its address.

* ``full_step_merit`` (the line search's full step and its merit parts in one compiled
  call through the model's ``merit_entry``) against ``full_step_into`` followed by
  ``OptimalControlProblem.merit_parts``: the same trial arrays and bitwise the same two
  numbers, on random iterates and steps of a Runge-Kutta model with sub-steps and state
  rows, a discrete model with mixed and state rows, and an unconstrained one; a NaN in
  the step gives merit_parts' (inf, inf);
* the entry point refuses a trajectory of other dimensions (nothing written), the
  kernel refuses inconsistent shapes;
* ``merit_entry`` is 0 (the caller's NumPy or driver call) when the arrays cannot go to
  the entry point as they are, when the compiled path is off, and for a model without
  generated kernels;
* the address is an argument, not a constant: one kernel signature serves two models;
* ``ModelKernels.built`` (the by-address paths' test for a built module) does not count
  towards ``jit_after``, so those paths do not move the evaluation at which a model
  compiles;
* the start kernel (``ne_correction`` with the model's shift entry point) raises on a
  trajectory whose dimensions the entry point refuses, or of inconsistent shapes;
* the SQP baseline's start (``mpc_start.rollout``) takes its one kernel call
  (``rollout_merits``) in an MPC loop of a generated model (its numbers against the
  previous code: ``test_step_start.py``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import (
    generated_ocp,
    pendulum_ocp,
    random_point,
    rk4_substeps_ocp,
    scalar_model_derivatives,
)

from controllers.nmpc import OptimalControlProblem, compiled
from controllers.nmpc.engine import line_search as ls_module
from controllers.nmpc.engine.iterate import Direction, Iterate

jit = pytest.mark.skipif(not compiled.enabled(), reason="numba missing or ROBUSTSETS_JIT=0")

#: test problems (nmpc_testlib.GENERATED_MODELS) and their horizons
_PROBLEMS = {"rk4-2substeps-nc0": 5, "discrete": 4, "discrete-unconstrained": 4,
             "pendulum-rk4-ncs": 6}


def _ocp(name: str) -> OptimalControlProblem:
    """The named problem with its compiled kernels built."""
    ocp = generated_ocp(name, _PROBLEMS[name])
    ocp.model.kernels.build()
    return ocp


def _iterate(ocp: OptimalControlProblem, seed: int, scale: float = 1.0) -> Iterate:
    x, u, lam, mu, mub = random_point(ocp, seed, scale)
    rng = np.random.default_rng(seed + 1)
    return Iterate(x, u, lam, mu, mub, rng.random(mu.shape) < 0.5, rng.random(mub.shape) < 0.5)


@jit
@settings(max_examples=40, deadline=None)
@given(name=st.sampled_from(sorted(_PROBLEMS)), seed=st.integers(0, 2**31 - 1),
       scale=st.sampled_from([0.1, 1.0, 3.0]), nan=st.booleans())
def test_full_step_merit_equals_the_step_and_merit_parts(name, seed, scale, nan):
    ocp = _ocp(name)
    it = _iterate(ocp, seed, scale)
    d = _iterate(ocp, seed + 7, scale)
    step = Direction(d.x, d.u, d.lam, d.mu, d.mub)
    if nan:
        step.du[-1, 0] = np.nan
    x0 = np.random.default_rng(seed + 3).standard_normal(ocp.nx)
    buf = _iterate(ocp, seed + 11)  # (stale contents: all overwritten)
    entry = ocp.merit_entry(buf.x, buf.u, x0)
    assert entry != 0
    got, parts = ls_module.full_step_merit(it, step, buf, entry, x0)
    want = ls_module.full_step_into(it, step, _iterate(ocp, seed + 13))
    for f in ("x", "u", "lam", "mu", "mub", "Wc", "Wb"):
        assert getattr(got, f) is getattr(buf, f)
        assert getattr(got, f).tobytes() == getattr(want, f).tobytes(), f
    assert parts == ocp.merit_parts(want.x, want.u, x0)
    if nan:
        assert parts == (np.inf, np.inf)
    assert all(type(p) is float for p in parts)


@jit
def test_the_entry_point_refuses_other_dimensions():
    from controllers.nmpc.compiled import step_kernels

    ocp = _ocp("rk4-2substeps-nc0")  # nx = 2, nu = 1
    entry = ocp.merit_entry(*random_point(ocp, 0)[:2], np.zeros(2))
    it = _iterate(rk4_substeps_ocp(), 1)
    # a trajectory with 3 states and 2 inputs: consistent in itself, not the model's
    it3 = Iterate(np.zeros((6, 3)), np.zeros((5, 2)), np.zeros((6, 3)), it.mu, it.mub,
                  it.Wc, it.Wb)
    step = Direction(it3.x + 1.0, it3.u, it3.lam, it3.mu, it3.mub)
    buf = Iterate(*(a.copy() for a in (it3.x, it3.u, it3.lam, it3.mu, it3.mub, it3.Wc,
                                       it3.Wb)))
    got, parts = ls_module.full_step_merit(it3, step, buf, entry, np.zeros(3))
    assert parts is None
    assert np.array_equal(got.x, np.ones((6, 3)))  # (the step itself was made)
    out = np.full(2, -7.0)
    with pytest.raises(ValueError, match="shape"):  # x0 of another length than x's rows
        step_kernels.full_step_merit(entry, it3.x, it3.u, it3.lam, it3.mu, it3.mub, it3.Wc,
                                     it3.Wb, step.dx, step.du, step.dlam, step.dmu,
                                     step.dmub, buf.x, buf.u, buf.lam, buf.mu, buf.mub,
                                     buf.Wc, buf.Wb, np.zeros(2), out)
    assert np.array_equal(out, [-7.0, -7.0])


@jit
def test_merit_entry_is_zero_when_the_arrays_cannot_go_by_address():
    ocp = _ocp("discrete")
    x, u = random_point(ocp, 2)[:2]
    x0 = np.zeros(ocp.nx)
    assert ocp.merit_entry(x, u, x0) != 0
    assert ocp.merit_entry(np.asfortranarray(x), u, x0) == 0  # not C-contiguous
    assert ocp.merit_entry(x[:-1], u, x0) == 0  # not the horizon's shape
    assert ocp.merit_entry(x, u.astype(np.float32), x0) == 0
    assert ocp.merit_entry(x, u, np.zeros(ocp.nx, np.float32)) == 0
    assert ocp.merit_entry(x, u, np.zeros((ocp.nx, 2))[:, 0]) == 0  # a strided view
    assert ocp.merit_entry(x, u, [0.0] * ocp.nx) == 0
    with compiled.disabled():
        assert ocp.merit_entry(x, u, x0) == 0


def test_merit_entry_is_zero_without_generated_kernels():
    ocp = OptimalControlProblem(  # user derivatives: a CallableModel
        1, 1, 5, lambda x, u: np.array([x[0] + 0.1 * np.sin(u[0])]),
        lambda x, u: x @ x + u @ u, lambda x: x @ x, derivatives=scalar_model_derivatives())
    x, u = random_point(ocp, 3)[:2]
    assert ocp.merit_entry(x, u, np.zeros(1)) == 0


@jit
def test_one_kernel_signature_serves_two_models():
    from controllers.nmpc.compiled import step_kernels

    signatures = None
    for name in ("discrete", "discrete-unconstrained"):
        ocp = _ocp(name)
        it, d = _iterate(ocp, 5), _iterate(ocp, 6)
        buf = _iterate(ocp, 7)
        x0 = np.zeros(ocp.nx)
        got, parts = ls_module.full_step_merit(
            it, Direction(d.x, d.u, d.lam, d.mu, d.mub), buf,
            ocp.merit_entry(buf.x, buf.u, x0), x0)
        assert parts == ocp.merit_parts(got.x, got.u, x0)
        if signatures is None:
            signatures = list(step_kernels.full_step_merit.signatures)
    assert step_kernels.full_step_merit.signatures == signatures  # (no new compile)


@jit
def test_the_line_search_takes_the_one_call_for_a_generated_model(monkeypatch):
    from controllers.nmpc import InPASQP

    calls = []
    real = ls_module.full_step_merit

    def spy(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(ls_module, "full_step_merit", spy)
    ocp = pendulum_ocp(N=10)
    res = InPASQP(ocp, tol=1e-8).solve(np.array([0.3, 0.0, 0.0, 0.0]))
    assert res.status == "converged"
    # one call per line search (every one starts at the full step), each accepted there
    assert len(calls) == res.extra["sqp_iterations"] > 0


@jit
def test_built_does_not_count_towards_jit_after():
    ocp = rk4_substeps_ocp()  # a fresh model: not built, jit_after not reached
    kernels = ocp.model.kernels
    ocp.model.jit_after = 3
    x, u = random_point(ocp, 4)[:2]
    for _ in range(5):
        assert kernels.built() is None
        assert ocp.merit_entry(x, u, np.zeros(ocp.nx)) == 0
    assert kernels.calls == 0
    for _ in range(4):  # (the fourth evaluation builds the module)
        ocp.merit_parts(x, u, np.zeros(ocp.nx))
    assert kernels.built() is not None and kernels.calls == 4
    assert ocp.merit_entry(x, u, np.zeros(ocp.nx)) != 0


@jit
def test_the_start_kernel_refuses_a_trajectory_the_shift_entry_does_not_fit():
    from controllers.nmpc.compiled.ne_kernels import ne_correction

    ocp = _ocp("rk4-2substeps-nc0")  # nx = 2, nu = 1, nc = 0, ncs = 2
    entry = ocp.model.kernels.entry_address(ocp.model.kernels.built(), "shift")
    N, nx, nu, nc, ncs = 4, 3, 1, 0, 2  # three states: consistent arrays, not the model's
    rng = np.random.default_rng(0)

    def r(*shape):
        return rng.standard_normal(shape)

    def args(x_rows):
        b = np.zeros
        return (True, entry, r(x_rows, nx), r(N, nu), r(nu), b(nx), r(N + 1, nx), r(N, nc),
                r(N + 1, ncs), b((N, nc), bool), b((N + 1, ncs), bool), b(nx), r(N, nx, nx),
                r(N, nx, nu), r(N, nu, nx), r(N + 1, (nx + 1) ** 2), r(nx, nx),
                r(N, nc, nx), r(N, nc, nu), b((N, nc)), r(N + 1, ncs, nx), b((N + 1, ncs)),
                r(nx), 1e-12, True, b((x_rows, nx)), b((N, nu)), b((N + 1, nx)),
                b((N, nc)), b((N + 1, ncs)), b((N, nc), bool), b((N + 1, ncs), bool),
                b((N + 1, nx)), b((N, nu)))

    with pytest.raises(ValueError, match="refused"):  # the model's nx is 2
        ne_correction(*args(N + 1))
    with pytest.raises(ValueError, match="shape"):  # x of N rows, not N + 1
        ne_correction(*args(N))


@jit
def test_the_sqp_start_takes_the_one_call_for_a_generated_model(monkeypatch):
    from controllers.nmpc import ActiveSetSQP
    from controllers.nmpc.engine import mpc_start

    calls = []
    real = mpc_start._compiled_rollout

    def spy(*args):
        out = real(*args)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(mpc_start, "_compiled_rollout", spy)
    ocp = pendulum_ocp(N=10)
    ocp.model.kernels.build()
    solver = ActiveSetSQP(ocp, tol=1e-8)
    res = solver.solve(np.array([0.3, 0.0, 0.0, 0.0]))
    for _ in range(3):
        res = solver.step(res.x[1] + 0.01)
        assert res.converged
    assert calls == [True, True, True]
