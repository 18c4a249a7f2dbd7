"""Issue 17: cold starts on unstable plants, inconsistent linearisations, infeasibility.

Every solve is checked against an independent solver of the same problem: one QP in
(x, u) by cvxpy/Clarabel for the LQ problems, multiple-shooting SLSQP for the nonlinear
ones (``robustness_problems.py``).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from robustness_problems import (
    cart_pole,
    lq_reference,
    nlp_reference,
    unstable_lq,
    van_der_pol,
)

from controllers.nmpc import ActiveSetSQP, InPASQP
from controllers.nmpc.engine.initialization import cold_start, growth_limit, rollout_growth
from controllers.nmpc.engine.restoration import restore_feasibility, violation
from robustsets.errors import (
    DimensionMismatchError,
    InfeasibleError,
    InvalidInputError,
    NotConvergedError,
)

SOLVERS = [InPASQP, ActiveSetSQP]


# ----------------------------------------------------------------- unstable LQ, cold start
@pytest.mark.parametrize("N", [100, 200, 400, 1000])
@pytest.mark.parametrize("cls", SOLVERS, ids=["inpa", "sqp"])
def test_unstable_lq_cold_start_matches_qp(cls, N):
    p = unstable_lq(N)
    u_ref, J_ref = lq_reference(p, N)
    res = cls(p.ocp, tol=1e-9, max_iter=200).solve(p.x0)
    assert res.converged and res.extra["start"] == "lifted"
    assert np.abs(res.u - u_ref).max() < 1e-6
    assert res.objective == pytest.approx(J_ref, rel=1e-9)
    # QP solves bounded by the working-set changes, not by N
    active = int((np.abs(u_ref) > 0.4 - 1e-6).sum())
    assert res.iterations <= 2 * active + 5


def test_unstable_lq_short_horizon_keeps_the_rollout():
    p = unstable_lq(15)
    u_ref, _ = lq_reference(p, 15)
    res = ActiveSetSQP(p.ocp, tol=1e-9).solve(p.x0)
    assert res.extra["start"] == "rollout"
    assert int((np.abs(u_ref) > 0.4 - 1e-6).sum()) == 15  # 15 of the 30 bounds active
    assert np.abs(res.u - u_ref).max() < 1e-6


def test_rollout_growth_decides_the_start():
    p = unstable_lq(100)
    start = cold_start(p.ocp, p.x0, tol=1e-6)
    x = p.ocp.simulate(p.x0, np.zeros((100, 2)))
    g = rollout_growth(x, p.x0)
    # the unstable mode grows like 1.22^N: far beyond sqrt(tol / eps)
    assert g > 1.22**90 and g == start.growth
    assert growth_limit(1e-6) == pytest.approx(np.sqrt(1e-6 / np.finfo(float).eps))
    assert start.kind == "lifted" and np.all(start.x == p.x0)
    short = unstable_lq(10)
    assert cold_start(short.ocp, short.x0, tol=1e-6).kind == "rollout"
    forced = cold_start(short.ocp, short.x0, initialization="lifted")
    assert forced.kind == "lifted"


def test_forced_rollout_reproduces_the_failure_it_avoids():
    """The thesis's rollout start at N = 100: the QP data lose their digits (issue 17)."""
    p = unstable_lq(100)
    with np.errstate(all="ignore"), pytest.raises(NotConvergedError):
        ActiveSetSQP(p.ocp, tol=1e-9, max_iter=100, initialization="rollout").solve(p.x0)


def test_initialization_bad_input():
    p = unstable_lq(10)
    with pytest.raises(InvalidInputError, match="initialization"):
        ActiveSetSQP(p.ocp, initialization="zeros")
    with pytest.raises(DimensionMismatchError, match="u_init"):
        ActiveSetSQP(p.ocp).solve(p.x0, u_init=np.zeros((9, 2)))
    with pytest.raises(InvalidInputError, match="u_init"):
        ActiveSetSQP(p.ocp).solve(p.x0, u_init=np.full((10, 2), np.nan))
    big = unstable_lq(4000)
    with np.errstate(all="ignore"), pytest.raises(InvalidInputError, match="overflows"):
        cold_start(big.ocp, big.x0, initialization="rollout")


# ----------------------------------------------------------------- Van der Pol (x1 >= -0.4)
@pytest.fixture(scope="module")
def vdp():
    ocp, x0 = van_der_pol(-0.4)
    # SLSQP from u = 0 stops on its line search (as our solvers' LP (A.1) did); from
    # u = 0.5 it converges: that is the reference optimum
    ref = nlp_reference(ocp, x0, np.full((ocp.N, 1), 0.5))
    assert ref.success
    return ocp, x0, ref


@pytest.mark.parametrize("u0", [0.0, 0.5, 0.75])
@pytest.mark.parametrize("cls", SOLVERS, ids=["inpa", "sqp"])
def test_van_der_pol_recovers_from_inconsistent_linearisation(vdp, cls, u0):
    ocp, x0, ref = vdp
    res = cls(ocp, tol=1e-8, max_iter=500).solve(x0, u_init=np.full((ocp.N, 1), u0))
    assert res.converged
    assert res.extra["restorations"] >= 1  # the first linearisation is inconsistent
    assert res.objective == pytest.approx(ref.objective, rel=1e-8)
    assert np.abs(res.u - ref.u).max() < 1e-5
    _, Cb = ocp.constraint_values(res.x, res.u)
    assert Cb[1:].max() <= 1e-8


def test_restoration_phase_reaches_a_feasible_point(vdp):
    ocp, x0, _ = vdp
    u = np.zeros((ocp.N, 1))
    x = ocp.simulate(x0, u)
    rest = restore_feasibility(ocp, x, u, x0, tol=1e-8, max_iter=200)
    assert rest.status == "feasible" and rest.violation.largest <= 1e-8
    assert all(b < a for a, b in zip(rest.history, rest.history[1:], strict=False))
    C, Cb = ocp.constraint_values(rest.x, rest.u)
    assert C.max() <= 1e-8 and Cb[1:].max() <= 1e-8


def _linearisation_is_consistent(ocp, x, u, x0) -> bool:
    """Independent check: the LP "every linearised constraint holds" has a solution
    (dense, written out from the linearisation, no box)."""
    from scipy.optimize import linprog

    N, nx, nu = ocp.N, ocp.nx, ocp.nu
    z = np.zeros
    lin = ocp.linearize(x, u, z((N + 1, nx)), z((N, ocp.nc)), z((N + 1, ocp.ncs)))
    nX = (N + 1) * nx
    n = nX + N * nu
    Aeq, beq = [np.eye(nx, n)], [x0 - x[0]]
    Aub, bub = [], []
    for k in range(N):
        r = np.zeros((nx, n))
        r[:, (k + 1) * nx:(k + 2) * nx] = np.eye(nx)
        r[:, k * nx:(k + 1) * nx] = -lin.fx[k]
        r[:, nX + k * nu:nX + (k + 1) * nu] = -lin.fu[k]
        Aeq.append(r)
        beq.append(lin.defect[k])
        c = np.zeros((ocp.nc, n))
        c[:, k * nx:(k + 1) * nx] = lin.Cx[k]
        c[:, nX + k * nu:nX + (k + 1) * nu] = lin.Cu[k]
        Aub.append(c)
        bub.append(-lin.C[k])
    for k in range(1, N + 1):
        c = np.zeros((ocp.ncs, n))
        c[:, k * nx:(k + 1) * nx] = lin.Cbx[k]
        Aub.append(c)
        bub.append(-lin.Cb[k])
    res = linprog(np.zeros(n), A_ub=np.vstack(Aub), b_ub=np.concatenate(bub),
                  A_eq=np.vstack(Aeq), b_eq=np.concatenate(beq),
                  bounds=(None, None), method="highs")
    return bool(res.status == 0)


@pytest.mark.parametrize("u0", [0.0, 0.5, 0.75])
def test_restoration_stops_when_the_linearisation_is_consistent(vdp, u0):
    ocp, x0, _ = vdp
    u = np.full((ocp.N, 1), u0)
    x = ocp.simulate(x0, u)
    assert not _linearisation_is_consistent(ocp, x, u, x0)  # why the phase is entered
    full = restore_feasibility(ocp, x, u, x0, tol=1e-8, max_iter=200)
    early = restore_feasibility(ocp, x, u, x0, tol=1e-8, max_iter=200,
                                stop_when_consistent=True)
    assert full.status == "feasible"
    assert early.status == "consistent" and early.violation.largest > 1e-8
    assert _linearisation_is_consistent(ocp, early.x, early.u, x0)
    assert early.iterations < full.iterations
    # the early stop is on the path of the full phase (the same LPs up to there)
    assert early.history == full.history[:len(early.history)]


def test_violation_matches_a_direct_evaluation():
    ocp, x0 = van_der_pol(-0.4)
    rng = np.random.default_rng(3)
    x = rng.standard_normal((ocp.N + 1, 2))
    u = 2 * rng.standard_normal((ocp.N, 1))
    v = violation(ocp, x, u, x0)
    parts = [np.abs(x[0] - x0)]
    for k in range(ocp.N):
        parts.append(np.abs(ocp.model.dynamics_point(x[k], u[k]) - x[k + 1]))
        parts.append(np.maximum([u[k, 0] - 0.75, -u[k, 0] - 1.0], 0.0))
        parts.append(np.maximum([-0.4 - x[k + 1, 0]], 0.0))
    flat = np.concatenate(parts)
    assert v.l1 == pytest.approx(flat.sum(), rel=1e-12)
    assert v.largest == pytest.approx(flat.max(), rel=1e-12)


# ----------------------------------------------------------------- truly infeasible
@pytest.mark.parametrize("u0", [0.0, 0.75])
@pytest.mark.parametrize("cls", SOLVERS, ids=["inpa", "sqp"])
def test_infeasible_van_der_pol_says_so(cls, u0):
    ocp, x0 = van_der_pol(-0.25)
    solver = cls(ocp, tol=1e-8, max_iter=500)
    with pytest.raises(InfeasibleError) as info:
        solver.solve(x0, u_init=np.full((ocp.N, 1), u0))
    msg = str(info.value)
    assert not isinstance(info.value, NotConvergedError)
    assert "no feasible point was found" in msg
    for hint in ("u_init", "bound", "max_iter"):
        assert hint in msg
    for symbol in ("Chat", "(A.1)", "Lambda"):
        assert symbol not in msg
    res = solver.last_result
    assert res is not None and res.status == "infeasible" and not res.converged
    # the report names a real violation: "violate <kind> j (...) at stage k by v"
    m = re.search(r"violate (state constraint|constraint) (\d+) \(.*?\) at stage (\d+) by "
                  r"([0-9.e+-]+)", msg)
    assert m is not None, msg
    kind, j, k, worst = m.group(1), int(m.group(2)), int(m.group(3)), float(m.group(4))
    x = ocp.simulate(x0, res.u)
    C, Cb = ocp.constraint_values(x, res.u)
    values = Cb[1:].max(axis=1) if kind == "state constraint" else C.max(axis=1)
    assert (Cb[:, j] if kind == "state constraint" else C[:, j])[k] == pytest.approx(
        worst, rel=1e-2)
    assert max(float(C.max()), float(Cb[1:].max())) == pytest.approx(worst, rel=1e-2)
    assert values.max() > 0.05  # (not a rounding-size residue)
    # the same diagnosis from every start: the input bound u <= 0.75 at stage 2
    assert (kind, j, k) == ("constraint", 0, 2)


def test_infeasible_without_raising_returns_the_status():
    ocp, x0 = van_der_pol(-0.25)
    res = ActiveSetSQP(ocp, tol=1e-8, max_iter=500, raise_on_failure=False).solve(x0)
    assert res.status == "infeasible" and not res.converged
    assert "no feasible point" in res.message


# ----------------------------------------------------------------- cart-pole from u = 0
@pytest.mark.slow
def test_cart_pole_from_zero_matches_slsqp_from_the_same_start():
    ocp, x0 = cart_pole()
    zero = np.zeros((ocp.N, 1))
    # default start: the rollout of u = 0 (the pole falls); both reach SLSQP's optimum
    # from that rollout, a local minimum with the pole down
    ref = nlp_reference(ocp, x0, zero)
    for cls in SOLVERS:
        res = cls(ocp, tol=1e-8, max_iter=500).solve(x0)
        assert res.converged and res.extra["start"] == "rollout"
        assert res.objective == pytest.approx(ref.objective, rel=1e-8)
        assert np.abs(res.u - ref.u).max() < 1e-3
    # lifted start (every node at x0): the balancing optimum, also SLSQP's from there
    ref_l = nlp_reference(ocp, x0, zero, x_guess=np.tile(x0, (ocp.N + 1, 1)))
    for cls in SOLVERS:
        res = cls(ocp, tol=1e-8, max_iter=500, initialization="lifted").solve(x0)
        assert res.converged and res.extra["start"] == "lifted"
        assert res.objective == pytest.approx(ref_l.objective, rel=1e-8)
        assert np.abs(res.u - ref_l.u).max() < 1e-3
        assert abs(res.x[-1, 1]) < 0.05  # upright at the end
        assert (np.abs(res.u) > 4.0 - 1e-9).sum() >= 3  # the force limit is active
    assert ref_l.objective < 0.01 * ref.objective
