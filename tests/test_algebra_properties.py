"""Algebraic laws of the set operations, checked with hypothesis (modest example counts)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import robustsets as rs
from robustsets.operations import linear_map, minkowski_sum
from robustsets.projection import project

P_ = rs.Polytope
SETTINGS = settings(max_examples=30, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

dims = st.sampled_from([2, 3])
seeds = st.integers(0, 2**32 - 1)


def random_polytope(rng, n, kind):
    """A random polytope: 'full' (hull of points), 'segment', or 'box'."""
    if kind == "segment":
        return P_.from_vrep(rng.standard_normal((2, n)))
    if kind == "box":
        lo = rng.standard_normal(n)
        return P_.box(lo, lo + rng.random(n) + 0.1)
    return P_.from_vrep(rng.standard_normal((int(rng.integers(n + 2, 10)), n)))


def h_only(P):
    A, b, E, e = P.hrep()
    return P_.from_hrep(A, b, Aeq=E, beq=e)


kinds = st.sampled_from(["full", "full", "segment", "box"])


@SETTINGS
@given(seeds, dims, kinds, kinds, st.sampled_from(["vertex", "projection"]))
def test_support_of_sum_is_sum_of_supports(seed, n, k1, k2, method):
    rng = np.random.default_rng(seed)
    P, Q = random_polytope(rng, n, k1), random_polytope(rng, n, k2)
    if method == "projection":
        P = h_only(P)
    S = minkowski_sum(P, Q, method=method)
    D = rng.standard_normal((20, n))
    assert np.allclose(S.support(D), P.support(D) + Q.support(D), atol=1e-6)


@SETTINGS
@given(seeds, dims, kinds)
def test_difference_then_sum_is_inside(seed, n, k2):
    rng = np.random.default_rng(seed)
    P = P_.from_vrep(2.0 * rng.standard_normal((8, n)))
    Q = 0.3 * random_polytope(rng, n, k2)
    D = P - Q
    if D.is_empty:
        return
    assert (D + Q) <= P


@SETTINGS
@given(seeds, dims, kinds, kinds)
def test_sum_then_difference_gives_back_polytope(seed, n, k1, k2):
    rng = np.random.default_rng(seed)
    P, Q = random_polytope(rng, n, k1), random_polytope(rng, n, k2)
    R = (P + Q) - Q
    assert P <= R  # always ⊇
    assert R.equals(P)  # and = for polytopes (P convex and closed)


@SETTINGS
@given(seeds, st.sampled_from([3, 4]), st.sampled_from([1, 2, 3]),
       st.sampled_from(["vertex", "fourier-motzkin", "lp"]))
def test_projection_commutes_with_linear_image(seed, n, k, method):
    rng = np.random.default_rng(seed)
    P = h_only(P_.from_vrep(rng.standard_normal((n + 4, n))))
    M = rng.standard_normal((n, n))
    dims_ = sorted(rng.permutation(n)[:k])
    left = project(h_only(linear_map(M, P)), dims_, method=method)
    right = linear_map(M[dims_], P)
    assert left.equals(right)


@SETTINGS
@given(seeds, dims, st.sampled_from([1, 2, 3]), st.floats(0.3, 3.0))
def test_image_subset_iff_preimage_superset(seed, n, k, size):
    rng = np.random.default_rng(seed)
    P = random_polytope(rng, n, "full")
    M = rng.standard_normal((k, n))
    Q = P_.box(-size * np.ones(k), size * np.ones(k))
    assert ((M @ P) <= Q) == (P <= Q.preimage(M))
