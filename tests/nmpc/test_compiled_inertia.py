"""The compiled working-set loops under the inertia rule (``convexify="inertia"``).

The inertia rule solves each working set of a QP with the QP's current shift δ (the
exact Hessians at δ = 0) and grows δ at a working set that is not convex.  The compiled
exchange and primal phases (controllers/nmpc/compiled/qp.py) solve the QP with its
current shift (``QPOptions.shifted``); at a working set whose Z_uu is not positive
definite they hand the QP back and the loop's own factorisation shifts further.  Random
QPs whose stage Hessians are indefinite at some stages (so some working sets are not
convex and the shift grows inside the QP) and convex ones, starting unshifted or with
the shift of an earlier QP, are solved with the compiled loops on and off: the same
outcome (status, counts, working sets), the same solution and gains to 1e-12 and the
same shift record; the ship case's closed loop with its default "filter" settings
(inertia, filter line search) gives the same results step by step with the kernels
taking part.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nmpc_testlib import PhaseEnds, random_qp_args, same_qp_outcome

from controllers.nmpc import ActiveSetSQP, InPASQP, compiled
from controllers.nmpc.engine.active_set import QPOptions, solve_qp
from controllers.nmpc.engine.globalization import InertiaCorrection
from robustsets.tolerance import DEFAULT

pytestmark = pytest.mark.skipif(
    not compiled.enabled(), reason="numba is not installed or ROBUSTSETS_JIT=0"
)


def _solve(args, on: bool, last: float, strategy: str):
    ocp, lin, it, x0, data = args
    inertia = InertiaCorrection(last)
    opts = QPOptions(tol=1e-9, tolerance=DEFAULT, strategy=strategy, compiled_exchange=on,
                     project_on_failure=False,
                     shifted=inertia.shifted)

    def fz(d, force_project=False):
        return inertia.factorize(d, DEFAULT, 1e-8), False

    fresh = dataclasses.replace(data, Wc=data.Wc.copy(), Wb=data.Wb.copy())  # own cache
    out = solve_qp(ocp, lin, it, x0, fresh, 60, opts, fz)
    return out, inertia.last


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.integers(2, 12), nx=st.integers(1, 4),
       nu=st.integers(1, 3), indefinite=st.booleans(), last=st.sampled_from([0.0, 1e-3]),
       strategy=st.sampled_from(["exchange", "primal"]))
def test_inertia_rule_on_the_compiled_loops_is_the_loops(seed, N, nx, nu, indefinite, last,
                                                         strategy):
    args = random_qp_args(seed, N, nx, nu, 2 * nu, 0, bounds=True)
    data = args[4]
    if indefinite:  # negative curvature in u at some stages: some working sets not convex
        rng = np.random.default_rng(seed + 1)
        for k in rng.choice(N, max(1, N // 3), replace=False):
            data.Huu[k] -= 3.0 * np.eye(nu)
    with pytest.MonkeyPatch.context() as m:
        ends = PhaseEnds(m)
        a, last_a = _solve(args, True, last, strategy)
        b, last_b = _solve(args, False, last, strategy)
    same_qp_outcome(a, b)
    assert last_a == last_b  # the same shift record for the next QP
    if strategy == "exchange":  # the compiled phase took part, on the exact Hessians
        assert ends.ends  # or (last = 1e-3: a starting shift 2e-4 >= delta_0) shifted ones


def test_not_convex_working_sets_go_back_to_the_shifting_loop(monkeypatch):
    """The hand-back path is taken: a compiled exchange phase that meets a working set
    that is not convex, after which the loop shifts and solves the QP."""
    seen = 0
    for seed in range(40):
        args = random_qp_args(seed, 8, 3, 1, 2, 0, bounds=True)
        data = args[4]
        data.Huu[2:5] -= 3.0
        ends = PhaseEnds(monkeypatch)
        a, last_a = _solve(args, True, 0.0, "exchange")
        b, last_b = _solve(args, False, 0.0, "exchange")
        same_qp_outcome(a, b)
        assert last_a == last_b
        if "not_convex" in ends.ends:
            assert last_a > 0.0 and a.status in ("optimal", "budget")
            seen += 1
    assert seen >= 5, seen


def _closed_loop(setup, kind: str, ocp, on: bool) -> tuple[list, list[str]]:
    """The ship case's results with the compiled loops on or off, and the kernel ends."""
    from cases import ship_steering as ss

    got: list = []
    finish, options = ActiveSetSQP._finish, ActiveSetSQP._qp_options

    def rec(self, *a, **kw):
        res = finish(self, *a, **kw)
        got.append(res)
        return res

    def opts(self):
        o = options(self)
        return o if on else dataclasses.replace(o, compiled_exchange=False)

    with pytest.MonkeyPatch.context() as m:
        ends = PhaseEnds(m)
        m.setattr(ActiveSetSQP, "_finish", rec)
        m.setattr(ActiveSetSQP, "_qp_options", opts)
        ss.simulate(setup, kind, ocp)
    return got, ends.ends


@pytest.mark.parametrize("cls", [InPASQP, ActiveSetSQP])
def test_ship_closed_loop_with_inertia_is_unchanged(cls):
    """The ship case's default settings (inertia shift, filter line search): the closed
    loop with the compiled loops on and off, step by step the same results."""
    from cases import ship_steering as ss

    setup = ss.ShipSetup(N=40, steps=8)
    ocp = ss.make_ocp(setup)
    kind = "inpa" if cls is InPASQP else "sqp"
    on, ends = _closed_loop(setup, kind, ocp, True)
    off, _ = _closed_loop(setup, kind, ocp, False)
    assert ends  # the kernels took part
    assert len(on) == len(off)
    for a, b in zip(on, off, strict=True):
        assert (a.iterations, a.status) == (b.iterations, b.status)
        for f in ("x", "u", "lam", "mu"):
            np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=0, atol=1e-12)
