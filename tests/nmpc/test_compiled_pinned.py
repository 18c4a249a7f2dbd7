"""compiled.pinned: the switch read once per solver call (controllers/nmpc/compiled)."""

from __future__ import annotations

import numpy as np
import pytest
from nmpc_testlib import pendulum_ocp

from controllers.nmpc import ActiveSetSQP, InPASQP, compiled


def test_environment_is_read_at_entry_and_seen_by_the_next_call(monkeypatch):
    monkeypatch.delenv("ROBUSTSETS_JIT", raising=False)
    seen = []

    @compiled.pinned
    def body():
        seen.append(compiled.enabled())
        monkeypatch.setenv("ROBUSTSETS_JIT", "0")
        seen.append(compiled.enabled())  # pinned: the entry's verdict holds
        with compiled.disabled():
            seen.append(compiled.enabled())  # a disabled block still acts
        seen.append(compiled.enabled())
        return 7

    assert body() == 7
    avail = compiled.available()
    assert seen == [avail, avail, False, avail]
    assert not compiled.enabled()  # outside the call the change is seen at once
    seen.clear()
    body()
    assert seen == [False, False, False, False]


def test_nested_calls_keep_the_outer_verdict_and_exceptions_unpin(monkeypatch):
    monkeypatch.setenv("ROBUSTSETS_JIT", "0")

    @compiled.pinned
    def inner():
        return compiled.enabled()

    @compiled.pinned
    def outer():
        monkeypatch.delenv("ROBUSTSETS_JIT")
        return inner()

    assert outer() is False
    assert compiled.enabled() == compiled.available()

    @compiled.pinned
    def fails():
        raise ValueError("boom")

    monkeypatch.setenv("ROBUSTSETS_JIT", "0")
    with pytest.raises(ValueError, match="boom"):
        fails()
    monkeypatch.delenv("ROBUSTSETS_JIT")
    assert compiled.enabled() == compiled.available()


def test_pinned_keeps_the_docstring_and_name():
    assert ActiveSetSQP.step.__name__ == "step"
    assert "MPC step" in (ActiveSetSQP.step.__doc__ or "")
    assert ActiveSetSQP.solve.__wrapped__ is not None


@pytest.mark.parametrize("cls", [ActiveSetSQP, InPASQP])
def test_solver_runs_under_the_environment_switch(monkeypatch, cls):
    # the same closed loop with the kernels on and with ROBUSTSETS_JIT=0 set before the
    # solver calls (the pinned verdict must follow the variable between calls)
    ocp = pendulum_ocp()
    x0 = np.array([0.2, 0.0, 0.0, 0.0])[: ocp.nx]
    out = []
    for value in ("1", "0"):
        monkeypatch.setenv("ROBUSTSETS_JIT", value)
        s = cls(ocp, tol=1e-8)
        res = [s.solve(x0)]
        res.append(s.step(res[-1].x[1]))
        out.append(res)
    for a, b in zip(out[0], out[1], strict=True):
        assert a.iterations == b.iterations
        for p, q in ((a.x, b.x), (a.u, b.u), (a.lam, b.lam), (a.mu, b.mu)):
            np.testing.assert_allclose(p, q, rtol=1e-12, atol=1e-12)
