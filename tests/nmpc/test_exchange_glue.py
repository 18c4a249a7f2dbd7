"""The per-QP glue of the compiled exchange phase (issue 18, session 7) against the
reference working-set loop and against its own documented behaviour.

- Problems without state rows and at most 2 nu mixed rows (so the exchange phase starts
  on the shared, read-only "idle" back-propagation buffers) whose start working set puts
  two rows on one input: the stage is back-propagated, real buffers are made for it,
  and the outcome equals the reference loop's (status, counts, working sets, δx ... δμ̄,
  K, S to 1e-12); the idle buffers stay zero.  A QP that ends at a KKT point of the
  kernels is also checked against a dense KKT solve of its final working set.
- ``compiled_exchange`` with an empty ``seen`` (the start recorded by the loop itself,
  without a bytes key) gives the same outcome and the same visited keys as with the
  start's key passed in, on every end of the phase.
- ``EQPData.lookup`` returns what ``cached`` stored, and nothing is built by it.
- ``ActiveSetSQP._qp_options`` is rebuilt when an attribute it reads changes.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import assert_close, dense_eqp_solve, pendulum_ocp
from test_compiled_exchange import _qp, _same_outcome, _solve

from controllers.nmpc import ActiveSetSQP, compiled
from controllers.nmpc.compiled import qp as qp_driver
from controllers.nmpc.engine.factorization import StageKind
from robustsets.tolerance import DEFAULT

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _two_rows_on_one_input(seed: int, N: int, nx: int, binding: bool = False
                           ) -> tuple[Any, ...]:
    """nu = 1, nc = 2 mixed rows, no state rows; both rows work at one stage k of the
    start working set (a back-propagated stage: more rows than inputs).  ``binding``:
    row 1 of stage k is twice its row 0 and violated at 0, the other rows are far from
    active, so both rows of k stay in the working set at the QP's solution."""
    args = _qp(seed, N, nx, 1, 2, 0)
    ocp, lin, it, x0, data = args
    k = seed % N
    it.Wc[k] = True
    if binding:
        for a in (lin.C, data.c):
            a[...] = -50.0
            a[k] = (1.0, 2.0)
        data.Cx[k, 1] = 2.0 * data.Cx[k, 0]
        data.Cu[k, 1] = 2.0 * data.Cu[k, 0]
    return args


def _kernel_end(args: tuple[Any, ...], seen: set[bytes], limit: int = 59) -> Any:
    ocp, lin, it, x0, data = args
    base = dataclasses.replace(data, Wc=data.Wc.copy(), Wb=data.Wb.copy())
    return qp_driver.compiled_exchange(lin, x0 - it.x[0], base, it.Wc.copy(), it.Wb.copy(),
                                       seen, 0, 0, 0, limit, 1e-9, 1e-9, DEFAULT.rank)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(2, 10), nx=st.integers(1, 4))
def test_back_propagated_stage_without_state_rows_same_as_reference(seed, N, nx):
    args = _two_rows_on_one_input(seed, N, nx)
    _same_outcome(_solve(args, True), _solve(args, False))
    idle = qp_driver._Scratch.of(N, nx, 1, 2, 0).idle
    if idle is not None:  # (nothing wrote the shared buffers)
        for a in (idle.BPF, idle.BPG, idle.CH, idle.BPI, idle.status, idle.worst):
            assert not a.flags.writeable and not a.any()


def test_back_propagated_stage_without_state_rows_dense_kkt():
    """A kernel end at a KKT point whose factorisation has a back-propagated stage (made
    on fresh buffers of a problem that starts on the idle ones): the dense KKT solve of
    the final working set without the duplicated row gives the same step, and its
    multiplier the two rows' combined one."""
    checked = 0
    for seed in range(60):
        args = _two_rows_on_one_input(seed, 6, 2, binding=True)
        end = _kernel_end(args, set())
        if end.status != "optimal" or not (end.fac.kinds == StageKind.BACK_PROPAGATED).any():
            continue
        ocp, lin, it, x0, data = args
        k = seed % 6
        Wc = end.fac.data.Wc.copy()
        if not Wc[k].all():
            continue
        Wc[k, 1] = False  # (row 1 = 2 row 0: the same constraint, a regular KKT system)
        final = dataclasses.replace(data, Wc=Wc, Wb=end.fac.data.Wb)
        dx, du, dlam, dmu, dmub, regular = dense_eqp_solve(final, x0 - it.x[0])
        if not regular:
            continue
        mu = end.sol.dmu.copy()
        mu[k] = (mu[k, 0] + 2.0 * mu[k, 1], 0.0)  # the two rows' force on row 0
        for name, a, b in (("dx", end.sol.dx, dx), ("du", end.sol.du, du),
                           ("dlam", end.sol.dlam, dlam), ("dmu", mu, dmu)):
            assert_close(a, b, name, 1e-8)
        assert end.fac.backend.bp.BPF.flags.writeable  # real buffers, not the idle set
        checked += 1
    assert checked >= 20, checked


@pytest.mark.parametrize("ncs", [0, 1])
def test_empty_seen_records_the_start(ncs):
    """seen = {} and seen = {start key}: the same end, counts and visited keys."""
    ends = set()
    for seed in range(30):
        nu = 1 + seed % 2
        args = _qp(seed, 8, 3, nu, 2 * nu, ncs, bounds=seed % 3 != 0)
        ocp, lin, it, x0, data = args
        start = it.Wc.tobytes() + it.Wb.tobytes()
        for limit in (59, 2):
            a = _kernel_end(args, set(), limit)
            b = _kernel_end(args, {start}, limit)
            ends.add(a.status)
            assert (a.status, a.solves, a.adds, a.drops) == (b.status, b.solves, b.adds,
                                                             b.drops)
            if a.status == "optimal":
                assert a.seen == set() and b.seen == {start}  # (returned as given)
                for f in ("dx", "du", "dlam", "dmu", "dmub"):
                    assert np.array_equal(getattr(a.sol, f), getattr(b.sol, f))
            else:
                assert a.seen == b.seen and start in a.seen
    assert {"optimal", "ended"} <= ends, ends


def test_lookup_returns_only_what_cached_stored():
    rng = np.random.default_rng(3)
    args = _qp(3, 4, 2, 1, 2, 0)
    data = args[4]
    assert data.lookup("x") is None
    value = rng.standard_normal(3)
    assert data.cached("x", lambda: value) is value
    assert data.lookup("x") is value
    assert data.with_working_set(data.Wc, data.Wb).lookup("x") is value  # (shared)


def test_qp_options_follow_the_solver_attributes():
    solver = ActiveSetSQP(pendulum_ocp(N=6), tol=1e-8)
    first = solver._qp_options()
    assert solver._qp_options() is first
    solver.tol = 1e-7
    second = solver._qp_options()
    assert second.tol == 1e-7 and second is not first
    solver.convexify = "project"
    third = solver._qp_options()
    assert not third.compiled_exchange and not third.project_on_failure
    solver.convexify = "inertia"  # the compiled solves with the QP's current shift
    fourth = solver._qp_options()
    assert fourth.compiled_exchange and fourth.shifted is not None
    assert third.shifted is None and first.shifted is None
