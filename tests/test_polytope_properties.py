"""Hypothesis properties of conversions and queries."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import robustsets as rs

coords = st.floats(-10, 10, allow_nan=False, allow_infinity=False).map(lambda v: round(v, 3))


@st.composite
def point_clouds(draw, min_dim=1, max_dim=4):
    n = draw(st.integers(min_dim, max_dim))
    k = draw(st.integers(1, 12))
    return draw(arrays(float, (k, n), elements=coords))


@settings(max_examples=60, deadline=None)
@given(point_clouds())
def test_vertices_are_a_subset_and_hull_contains_points(X):
    P = rs.Polytope.from_vrep(X)
    V = P.vertices
    # every vertex is one of the given points
    D = np.linalg.norm(V[:, None, :] - X[None, :, :], axis=2)
    assert np.all(D.min(axis=1) < 1e-8)
    # every given point is in the set, by the H-representation
    assert np.all(P.contains(X))
    # the H-representation converts back to the same vertices
    if P.is_fulldim:
        Q = rs.Polytope.from_hrep(P.A, P.b)
        assert Q.vertices.shape == V.shape
        assert Q.equals(P)


@settings(max_examples=60, deadline=None)
@given(point_clouds(), st.integers(0, 2**31 - 1))
def test_support_matches_brute_force(X, seed):
    P = rs.Polytope.from_vrep(X)
    rng = np.random.default_rng(seed)
    D = rng.normal(size=(6, X.shape[1]))
    brute = np.max(D @ X.T, axis=1)
    np.testing.assert_allclose(P.support(D), brute, atol=1e-9 * (1 + np.abs(brute).max()))
    if P.is_fulldim and X.shape[1] > 1:
        H = rs.Polytope.from_hrep(P.A, P.b)
        np.testing.assert_allclose(H.support(D), brute, atol=1e-6 * (1 + np.abs(brute).max()))


@settings(max_examples=40, deadline=None)
@given(point_clouds(min_dim=2, max_dim=3), st.integers(0, 2**31 - 1))
def test_membership_agrees_between_representations(X, seed):
    P = rs.Polytope.from_vrep(X)
    if not P.is_fulldim:
        return
    rng = np.random.default_rng(seed)
    lo, hi = P.bounding_box()
    Y = rng.uniform(lo - 1, hi + 1, size=(50, X.shape[1]))
    H = rs.Polytope.from_hrep(P.A, P.b)
    # a point strictly away from the boundary is classified equally
    slack = np.min(P.b[:, None] - P.A @ Y.T, axis=0)
    clear = np.abs(slack) > 1e-6
    assert np.array_equal(P.contains(Y)[clear], H.contains(Y)[clear])
    assert np.array_equal(P.contains(Y)[clear], slack[clear] > 0)


@settings(max_examples=40, deadline=None)
@given(point_clouds(min_dim=1, max_dim=3))
def test_bounding_box_and_chebyshev(X):
    P = rs.Polytope.from_vrep(X)
    lo, hi = P.bounding_box()
    np.testing.assert_allclose(lo, X.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(hi, X.max(axis=0), atol=1e-9)
    c, r = P.chebyshev_center()
    assert P.contains(c)
    assert r >= 0
