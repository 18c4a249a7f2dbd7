"""region_of_attraction(representation="implicit") of RobustMPC and of the
optimization-free controller: the QP's / the reset LP's own feasible set as a
ProjectedPolytope, against the explicit backward recursion (support functions) and
against the controllers themselves (membership vs. a feasible solve / reset)."""

from __future__ import annotations

import numpy as np
import pytest
from robust_testlib import fin_system

import robustsets as rs
from cases.chain_of_masses import chain_of_masses
from controllers import OptimizationFreeController, RobustMPC
from robustsets.errors import InfeasibleError, InvalidInputError


def test_fin_implicit_region_equals_the_explicit_one():
    mpc = RobustMPC(**fin_system(), solver="osqp-direct")
    R = mpc.region_of_attraction()
    Ri = mpc.region_of_attraction(representation="implicit")
    assert isinstance(Ri, rs.ProjectedPolytope) and Ri.lifted_dim == 2 + mpc.N * mpc.m
    D = np.random.default_rng(0).normal(size=(40, 2))
    assert np.allclose(Ri.support(D), R.support(D), atol=1e-7)
    lo, hi = R.bounding_box()
    X = np.random.default_rng(1).uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo),
                                         size=(100, 2))
    A, b = R.A, R.b
    v = np.max((X @ A.T - b) / np.maximum(1.0, np.abs(b)), axis=1)
    got = Ri.contains(X)
    assert np.all(got[v < -1e-6]) and not np.any(got[v > 1e-6])
    with pytest.raises(InvalidInputError, match="representation"):
        mpc.region_of_attraction(representation="lazy")


def test_chain_membership_agrees_with_the_qp():
    """n = 6: the explicit region is out of reach; the implicit one answers by LP, and
    its answer agrees with the QP's feasibility (a clearly inside point is solved, a
    clearly outside point is infeasible)."""
    c = chain_of_masses(6)
    mpc = RobustMPC(c.A, c.B, c.K, c.W, c.Omega, N=5, solver="osqp-direct")
    Ri = mpc.region_of_attraction(representation="implicit")
    rng = np.random.default_rng(2)
    ctr = Ri.interior_point()
    S = np.atleast_2d(Ri.support_vector(rng.normal(size=(6, 6))))
    for s in S:
        inside, outside = ctr + 0.8 * (s - ctr), ctr + 1.3 * (s - ctr)
        assert Ri.contains(inside) and not Ri.contains(outside)
        mpc.solve(inside)
        with pytest.raises(InfeasibleError):
            mpc.solve(outside)


def test_optimization_free_implicit_region():
    data = fin_system()
    ctrl = OptimizationFreeController(**data)
    R = ctrl.region_of_attraction()
    Ri = ctrl.region_of_attraction(representation="implicit")
    assert isinstance(Ri, rs.ProjectedPolytope)
    D = np.random.default_rng(3).normal(size=(40, 2))
    assert np.allclose(Ri.support(D), R.support(D), atol=1e-7)
    # membership against the reset LP (another LP formulation of C(x0) ≠ ∅)
    ctr = Ri.interior_point()
    for s in np.atleast_2d(Ri.support_vector(D[:6])):
        inside, outside = ctr + 0.8 * (s - ctr), ctr + 1.2 * (s - ctr)
        assert Ri.contains(inside) and not Ri.contains(outside)
        ctrl.solve_plan(inside)
        with pytest.raises(InfeasibleError):
            ctrl.solve_plan(outside)
    with pytest.raises(InvalidInputError, match="representation"):
        ctrl.region_of_attraction(representation="lazy")
