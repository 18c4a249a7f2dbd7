"""The primal phase's solves on the compiled kernels (compiled/qp.py, compiled_primal)
against the reference loop of engine/active_set.py.

Both runs of a comparison share the primal step after each solve (the ratio test, the QP
point and the working sets: ``active_set._primal_update``); what differs is who solves:
the compiled stage kernels driven without objects, or the reference loop's
factorisation and forward run.  The outcomes must agree as the exchange phase's do
(status, counts, working sets exactly; the solution and gains to 1e-12), on random QPs
solved by the primal phase alone (``strategy="primal"``, with solve budgets that end it
early) and on the DC/DC converter's closed loop, whose overload steps reach the primal
phase after the exchange phase; a QP the compiled phase reports solved is checked
against a dense KKT solve of its final working set.
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import (
    PhaseEnds,
    assert_close,
    dense_eqp_solve,
    random_qp_args,
    same_qp_outcome,
    solve_random_qp,
)

from controllers.nmpc import compiled
from controllers.nmpc.compiled import qp as qp_driver

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(1, 12), nx=st.integers(1, 4),
       nu=st.integers(1, 3), nc=st.integers(0, 4), ncs=st.integers(0, 2),
       budget=st.sampled_from([2, 5, 60]))
def test_random_primal_qps_same_outcome_as_the_reference_loop(seed, N, nx, nu, nc, ncs,
                                                             budget):
    args = random_qp_args(seed, N, nx, nu, nc, ncs)
    same_qp_outcome(solve_random_qp(args, True, budget, "primal"),
                    solve_random_qp(args, False, budget, "primal"))


def test_every_end_occurs_and_matches(monkeypatch):
    """Optimal and budget ends and hand-backs (nu = 3 determined stages) all give the
    reference's outcome; the optimal ones solve the QP (dense KKT solve of the final
    working set, feasible rows, non-negative multipliers)."""
    spy = PhaseEnds(monkeypatch, "compiled_primal")
    checked = 0
    for seed in range(60):
        nu = 1 + seed % 3
        args = random_qp_args(seed, 10, 3, nu, 2 * nu, seed % 2, bounds=seed % 4 != 3)
        for budget in (60, 2):
            n = len(spy.ends)
            out = solve_random_qp(args, True, budget, "primal")
            assert len(spy.ends) == n + 1  # one compiled phase per QP
            same_qp_outcome(out, solve_random_qp(args, False, budget, "primal"))
            if spy.ends[-1] != "optimal":
                continue
            ocp, lin, it, x0, data = args
            final = dataclasses.replace(data, Wc=out.work.Wc, Wb=out.work.Wb)
            dx, du, _dlam, dmu, _dmub, regular = dense_eqp_solve(final, x0 - it.x[0])
            if not regular:
                continue
            assert_close(out.sol.dx, dx, "dx", 1e-8)
            assert_close(out.sol.du, du, "du", 1e-8)
            assert_close(out.sol.dmu, dmu, "dmu", 1e-8)
            cval = (lin.C + np.einsum("kij,kj->ki", lin.Cx, out.sol.dx[:-1])
                    + np.einsum("kij,kj->ki", lin.Cu, out.sol.du))
            assert cval[~out.work.Wc].max(initial=-1.0) <= 1e-8
            assert out.sol.dmu[out.work.Wc].min(initial=0.0) >= -1e-9
            checked += 1
    assert {"optimal", "budget", "handoff"} <= set(spy.ends), set(spy.ends)
    assert checked >= 20, checked


@pytest.mark.parametrize("kind", ["inpa", "sqp"])
def test_dcdc_overload_loop_identical(kind, monkeypatch):
    """The DC/DC overload loop at 150 us: the steps whose exchange phase ends reach the
    compiled primal phase, and every step's solution is the reference's, bit for bit."""
    from cases import dcdc_converter as dc
    from cases.nmpc_common import make_solver

    s = replace(dc.SCENARIOS["3.7"], sampling="150us", duration=4.5e-3,
                load_steps=((0.0, 6.4), (2e-3, 1.6)))
    run = dc.simulate(s, kind)
    states = np.column_stack([run.i_hat - 25.0, run.v_hat - dc.CONVERTER["Vref"]])
    spy = PhaseEnds(monkeypatch, "compiled_primal")

    def loop() -> list[Any]:
        sol = make_solver(kind, dc.make_ocp(s)[0], tol=s.tol)
        return [sol.solve(states[0])] + [sol.step(x) for x in states[1:]]

    compiled_run = loop()
    assert "optimal" in spy.ends  # the compiled primal phase solved QPs of this loop
    monkeypatch.setattr(qp_driver, "compiled_primal",
                        lambda lin, dx0, base, Wc, Wb, solves, *a:
                        qp_driver.ExchangeEnd("handoff", solves, 0, 0, set()))
    reference_run = loop()
    for a, b in zip(compiled_run, reference_run, strict=True):
        assert (a.iterations, a.extra["trace"]) == (b.iterations, b.extra["trace"])
        for f in ("u", "x", "lam", "mu", "mubar"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
