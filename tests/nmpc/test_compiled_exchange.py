"""The compiled exchange phase (controllers/nmpc/compiled/qp.py) against the reference
working-set loop of engine/active_set.py.

Every comparison runs the same QP (or the same closed loop) twice: with
``QPOptions.compiled_exchange`` (the kernel does the exchange solves) and without it
(the Python loop, on the same compiled stage kernels).  The outcomes must agree: status,
solve/add/drop counts, working sets exactly, and δx, δu, δλ, δμ, δμ̄ and the gains to
1e-12 (relative to their scale).  Independently, a QP the kernel reports solved is
checked against a dense KKT solve of its final working set and against the QP's
optimality conditions (feasible linearised rows, non-negative multipliers).  The random
problems cover nu = 1, 2, 3, mixed rows with and without state rows (the kernel hands
nu = 3 determined stages back to the loop), and the four cases' closed loops must give
the same iterates to 1e-12.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import PhaseEnds, assert_close, dense_eqp_solve
from nmpc_testlib import random_qp_args as _qp
from nmpc_testlib import same_qp_outcome as _same_outcome
from nmpc_testlib import solve_random_qp as _solve

from controllers.nmpc import ActiveSetSQP, compiled
from controllers.nmpc.engine.active_set import QPOptions

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 12), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(0, 4), ncs=st.integers(0, 2))
def test_random_qps_same_outcome_as_the_reference_loop(seed, N, nx, nu, nc, ncs):
    args = _qp(seed, N, nx, nu, nc, ncs)
    _same_outcome(_solve(args, True), _solve(args, False))


def test_kernel_solutions_satisfy_the_qp_optimality_conditions(monkeypatch):
    """The "optimal" ends of the kernel: the dense KKT solution of the final working set,
    feasible linearised rows and non-negative multipliers (an independent check)."""
    counter = PhaseEnds(monkeypatch)
    checked = 0
    for seed in range(40):
        nu = 1 + seed % 2
        args = _qp(seed, 8, 3, nu, 2 * nu, 0, bounds=True)
        out = _solve(args, True)
        if counter.ends[-1] != "optimal":
            continue
        ocp, lin, it, x0, data = args
        final = dataclasses.replace(data, Wc=out.work.Wc, Wb=out.work.Wb)
        dx, du, dlam, dmu, dmub, regular = dense_eqp_solve(final, x0 - it.x[0])
        assert regular
        for name, a, b in (("dx", out.sol.dx, dx), ("du", out.sol.du, du),
                           ("dlam", out.sol.dlam, dlam), ("dmu", out.sol.dmu, dmu)):
            assert_close(a, b, name, 1e-8)
        cval = (lin.C + np.einsum("kij,kj->ki", lin.Cx, out.sol.dx[:-1])
                + np.einsum("kij,kj->ki", lin.Cu, out.sol.du))
        assert cval[~out.work.Wc].max(initial=-1.0) <= 1e-9
        assert out.sol.dmu[out.work.Wc].min(initial=0.0) >= -1e-9
        checked += 1
    assert checked >= 20, checked  # the kernel solved most of these QPs itself


def test_every_end_of_the_kernel_occurs_and_matches(monkeypatch):
    """Optimal ends, hand-backs (nu = 3 determined stages) and ended
    phases (repetition or the solve limit) all give the reference's outcome."""
    counter = PhaseEnds(monkeypatch)
    cases = [(s, 10, 3, 1 + s % 3, 2 * (1 + s % 3), s % 2) for s in range(60)]
    for seed, N, nx, nu, nc, ncs in cases:
        args = _qp(seed, N, nx, nu, nc, ncs, bounds=seed % 4 != 3)
        for budget in (60, 3):
            n = len(counter.ends)
            a = _solve(args, True, budget)
            assert len(counter.ends) == n + 1  # one kernel call per QP
            _same_outcome(a, _solve(args, False, budget))
    assert {"optimal", "handoff", "ended"} <= set(counter.ends), set(counter.ends)
    # (working state rows and terminal rows are solved in the kernels now; the hand-backs
    # left are the nu = 3 determined stages)


def test_compiled_loop_off_for_projecting_rules(monkeypatch):
    """The "project"/"reduced" rules convexify before the first solve: no kernel call."""
    counter = PhaseEnds(monkeypatch)
    from nmpc_testlib import pendulum_ocp

    ocp = pendulum_ocp(N=10)
    x0 = np.array([np.pi - 0.5, 0.0, 0.2, 0.0])
    ActiveSetSQP(ocp, tol=1e-8, convexify="project", max_iter=10,
                 raise_on_failure=False).solve(x0)
    assert counter.ends == []
    ActiveSetSQP(ocp, tol=1e-8).solve(x0)
    assert counter.ends


# ------------------------------------------------------------------ the four cases
def _record(monkeypatch: pytest.MonkeyPatch, on: bool) -> list[Any]:
    """Collect every result the solvers return, with the compiled loop on or off."""
    results: list[Any] = []
    finish, options = ActiveSetSQP._finish, ActiveSetSQP._qp_options

    def rec(self: Any, *a: Any, **kw: Any) -> Any:
        res = finish(self, *a, **kw)
        results.append(res)
        return res

    def opts(self: Any) -> QPOptions:
        o = options(self)
        return o if on else dataclasses.replace(o, compiled_exchange=False)

    monkeypatch.setattr(ActiveSetSQP, "_finish", rec)
    monkeypatch.setattr(ActiveSetSQP, "_qp_options", opts)
    return results


def _run_case(name: str, kind: str) -> None:
    if name == "pendulum":
        from cases import inverted_pendulum as ip

        s = ip.PendulumSetup(steps=12)
        ip.simulate(s, kind, ip.make_ocp(s))
    elif name == "ship":
        from cases import ship_steering as ss

        # the "merit" setting projects the stage Hessians (convexify="auto"); the case's
        # default inertia shift on the compiled loops: tests/nmpc/test_compiled_inertia.py
        s = ss.ShipSetup(N=40, steps=3, globalization="merit")
        ss.simulate(s, kind, ss.make_ocp(s))
    elif name == "dcdc":
        from cases import dcdc_converter as dc

        s = dataclasses.replace(dc.SCENARIOS["3.7"], duration=2.4e-3,
                                load_steps=((0.0, 6.4), (0.6e-3, 1.6)))
        dc.simulate(s, kind)
    else:
        from cases import model_ship as ms

        s = ms.ModelShipSetup(controller="nlmpc", duration=0.3)
        ms.simulate(s, kind, ms.make_ocp(s))


@pytest.mark.parametrize("case", ["pendulum", "ship", "dcdc", "model_ship"])
@pytest.mark.parametrize("kind", ["inpa", "sqp"])
def test_cases_closed_loops_agree(case, kind, monkeypatch):
    with monkeypatch.context() as m:
        on = _record(m, True)
        counter = PhaseEnds(m)
        _run_case(case, kind)
    with monkeypatch.context() as m:
        off = _record(m, False)
        _run_case(case, kind)
    assert counter.ends  # the kernel took part
    assert len(on) == len(off)
    for a, b in zip(on, off, strict=True):
        assert (a.iterations, a.status) == (b.iterations, b.status)
        assert np.array_equal(a.active, b.active)
        for f in ("x", "u", "lam", "mu", "mubar"):
            assert_close(getattr(a, f), getattr(b, f), f)
