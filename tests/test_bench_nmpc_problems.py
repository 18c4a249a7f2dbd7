"""The NMPC loop bench's comparison problems: CasADi's transcription is the same problem.

bench/_nmpc_problems.py writes each problem once and transcribes it twice (our
OptimalControlProblem, CasADi's multiple-shooting NLP).  Compared here on random
trajectories: CasADi's dynamics constraints vanish along our discrete rollout, its
objective equals the cost our problem's functions give, and its simple bounds hold exactly
when our constraints do; the shift moves every stage block by one.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench import _nmpc_problems as P

ca = pytest.importorskip("casadi")


def _w(p, xs, us):
    return np.concatenate([np.concatenate([xs[k], us[k]]) for k in range(p.N)] + [xs[p.N]])


@pytest.mark.parametrize("make", [P.van_der_pol, P.cart_pole, P.unicycle,
                                  lambda: P.ship(N=12)])
def test_casadi_transcription_is_our_problem(make):
    p = make()
    ocp = p.ocp()
    data = P.casadi_nlp(p)
    nlp = data["nlp"]
    f = ca.Function("f", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    rng = np.random.default_rng(1)
    for widen in (0.0, 0.0, 0.3, 0.3):  # inputs within their bounds, then beyond
        us = rng.uniform(p.u_lo - widen, p.u_hi + widen, size=(p.N, p.nu))
        xs = np.asarray(ocp.simulate(p.x0, us))
        w = _w(p, xs, us)
        J, g = (np.asarray(v).ravel() for v in f(w, p.x0))
        assert np.abs(g).max() <= 1e-9  # same RK4/Euler step, same initial-state constraint
        J_ours = sum(float(p.stage_cost(xs[k], us[k])) for k in range(p.N))
        J_ours += float(p.terminal_cost(xs[p.N]))
        assert J[0] == pytest.approx(J_ours, rel=1e-12, abs=1e-12)
        inside = bool(np.all(data["lbx"] <= w) and np.all(w <= data["ubx"]))
        cons = np.array([ocp.constraints(xs[k], us[k]) for k in range(p.N)])
        ok = bool(np.all(cons <= 0))
        if ocp.state_constraints is not None:
            ok &= bool(np.all([np.asarray(ocp.state_constraints(xs[k])) <= 0
                               for k in range(1, p.N + 1)]))
        assert inside == ok
        if widen == 0.0 and p.x_lo is None:
            assert inside  # the bounds do not constrain more than our constraints


def test_shift_moves_every_stage_block_by_one():
    p = P.unicycle(N=4)
    s = p.nx + p.nu
    w = np.arange(p.N * s + p.nx, dtype=float)
    lg = np.arange(p.nx * (p.N + 1), dtype=float)
    w2, lx2, lg2 = P.casadi_shift(p, w, -w, lg)
    assert w2.size == w.size and lg2.size == lg.size
    np.testing.assert_array_equal(w2[: (p.N - 1) * s + p.nx], w[s:])
    np.testing.assert_array_equal(w2[-s:], w[-s:])  # last stage repeated
    np.testing.assert_array_equal(lx2, -w2)
    np.testing.assert_array_equal(lg2[: p.nx * p.N], lg[p.nx:])
