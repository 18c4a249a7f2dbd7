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


def _case_problems():
    from cases import dcdc_converter as dc
    from cases.inverted_pendulum import benchmark_ocp

    return [("dcdc", lambda: dc.make_ocp(dc.DCDCSetup())[0]),
            ("pendulum", lambda: benchmark_ocp(6)),
            ("van der pol (state rows)", lambda: P.van_der_pol(N=5).ocp())]


@pytest.mark.parametrize("name,make", _case_problems())
def test_generic_transcription_is_the_problem(name, make):
    """bench/_casadi_ocp.py: along our rollout the defects vanish, the objective is our
    cost, and the inequality rows are our constraint values (mixed k < N, state 1..N)."""
    from bench import _casadi_ocp as C

    ocp = make()
    d = C.casadi_nlp_of(ocp)
    nlp = d["nlp"]
    f = ca.Function("f", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    rng = np.random.default_rng(2)
    x0 = rng.normal(size=ocp.nx) * 0.3
    us = rng.normal(size=(ocp.N, ocp.nu)) * 0.3
    xs = np.asarray(ocp.simulate(x0, us))
    J, g = (np.asarray(v).ravel() for v in f(C.stacked(xs, us), x0))
    n_eq = ocp.nx * (ocp.N + 1)
    assert np.abs(g[:n_eq]).max() <= 1e-9
    J_ours = sum(float(ocp.stage_cost(xs[k], us[k])) for k in range(ocp.N))
    J_ours += float(ocp.terminal_cost(xs[ocp.N]))
    assert J[0] == pytest.approx(J_ours, rel=1e-12, abs=1e-12)
    rows = []
    for k in range(ocp.N):
        if ocp.constraints is not None:
            rows += list(np.ravel(ocp.constraints(xs[k], us[k])))
        if ocp.state_constraints is not None:
            rows += list(np.ravel(ocp.state_constraints(xs[k + 1])))
    np.testing.assert_allclose(g[n_eq:], rows, rtol=1e-12, atol=1e-12)
    assert d["rows"] * ocp.N == len(rows)
    assert np.all(d["lbg"][:n_eq] == 0) and np.all(np.isneginf(d["lbg"][n_eq:]))


def test_generic_shift_moves_stage_blocks_and_row_blocks():
    from bench import _casadi_ocp as C

    ocp = P.van_der_pol(N=4).ocp()
    rows = 3  # two input rows and the state row per stage
    s, nx, N = ocp.nx + ocp.nu, ocp.nx, ocp.N
    w = np.arange(N * s + nx, dtype=float)
    lg = np.arange(nx * (N + 1) + rows * N, dtype=float)
    w2, lg2 = C.shift(ocp, rows, w, lg)
    np.testing.assert_array_equal(w2[: (N - 1) * s + nx], w[s:])
    n_eq = nx * (N + 1)
    np.testing.assert_array_equal(lg2[: n_eq - nx], lg[nx:n_eq])
    np.testing.assert_array_equal(lg2[n_eq: n_eq + rows * (N - 1)], lg[n_eq + rows:])
    np.testing.assert_array_equal(lg2[-rows:], lg[-rows:])
