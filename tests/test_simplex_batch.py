"""The vectorised simplex (many objectives at once) against the sequential reference
(``LinearProgram.maximize`` in a loop), HiGHS through scipy, and vertex enumeration."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

import robustsets as rs
from robustsets._simplex import DenseSimplex
from robustsets._simplex_batch import maximize_batch
from robustsets.lp import BATCH_MIN, LinearProgram
from robustsets.tolerance import DEFAULT

P_ = rs.Polytope


def highs_max(c, A, b, Aeq=None, beq=None, bounds=(None, None)):
    """max c·x by scipy's HiGHS: the value (inf unbounded, -inf infeasible)."""
    r = linprog(-np.asarray(c), A_ub=A, b_ub=b, A_eq=Aeq, b_eq=beq, bounds=bounds,
                method="highs")
    return {0: -r.fun if r.status == 0 else None, 2: -np.inf, 3: np.inf}[r.status]


def values(results):
    return np.array([r.value for r in results])


def assert_same(batch, ref, scale=1.0):
    b, r = values(batch), values(ref)
    assert [x.status for x in batch] == [x.status for x in ref]
    fin = np.isfinite(r)
    assert np.array_equal(np.isfinite(b), fin)
    assert np.allclose(b[fin], r[fin], atol=1e-7 * scale, rtol=1e-9)
    assert np.array_equal(b[~fin], r[~fin])


def check_points(lp: LinearProgram, C, results):
    """Every returned maximiser is feasible and attains its value."""
    for c, res in zip(C, results, strict=True):
        if res.x is not None:
            assert lp._violation(res.x) <= 1e-7 * lp._scale
            assert np.isclose(c @ res.x, res.value, atol=1e-9 * (1 + abs(res.value)))


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 12), extra=st.integers(0, 30), k=st.integers(1, 40),
       shift=st.floats(0.0, 5.0), seed=st.integers(0, 2**31 - 1))
def test_batch_equals_sequential_and_highs_on_random_polytopes(n, extra, k, shift, seed):
    rng = np.random.default_rng(seed)
    m = 2 * n + 2 + extra
    A = rng.standard_normal((m, n))
    x0 = shift * rng.standard_normal(n)  # origin infeasible when shifted: phase 1
    b = rng.uniform(0.2, 2.0, m) + A @ x0
    C = rng.standard_normal((k, n))
    lp = LinearProgram(A, b, tolerance=DEFAULT)
    batch = lp.maximize_batch(C)
    ref_lp = LinearProgram(A, b, tolerance=DEFAULT)
    ref = [ref_lp.maximize(c) for c in C]
    assert_same(batch, ref, 1.0 + float(np.max(np.abs(b))))
    check_points(lp, C, batch)
    for c, res in list(zip(C, batch, strict=True))[:5]:
        h = highs_max(c, A, b)
        if np.isfinite(h):
            assert res.value == pytest.approx(h, abs=1e-7 * (1 + abs(h)))
        else:
            assert res.value == h


def test_batch_is_used_and_certifies_random_polytopes():
    """On simple random polytopes the batch itself (not the sequential fallback)
    answers almost every objective: the fast path cannot silently be dead code."""
    rng = np.random.default_rng(1)
    for n in (2, 4, 8, 16, 20):
        A = rng.standard_normal((4 * n, n))
        b = rng.uniform(1.0, 2.0, 4 * n)
        S = DenseSimplex(A, b, DEFAULT)
        assert S.maximize(np.ones(n))[0] == "optimal"
        C = rng.standard_normal((30, n))
        ok, X = maximize_batch(S, C)
        assert ok.sum() >= 27
        for c, x in zip(C[ok], X[ok], strict=True):
            assert np.all(A @ x <= b + 1e-9 * 3)
            assert c @ x == pytest.approx(highs_max(c, A, b), abs=1e-8)
        assert np.all(np.isnan(X[~ok]))
        # the same objectives again: answered by the cached bases, no pivot
        ok2, X2 = maximize_batch(S, C[ok])
        assert ok2.all() and S.iterations == 0
        assert np.allclose(np.einsum("ij,ij->i", C[ok], X2), np.einsum("ij,ij->i", C[ok], X[ok]))


def test_batch_on_degenerate_duplicate_and_redundant_rows():
    rng = np.random.default_rng(5)
    for n in (3, 4, 6):
        X = rng.standard_normal((n + 10, n))
        h = ConvexHull(X)
        A, b = h.equations[:, :-1], -h.equations[:, -1]  # degenerate: many rows per vertex
        A2 = np.vstack([A, A[:4], 3.0 * A[:3], A + 0.05])
        b2 = np.r_[b, b[:4], 3.0 * b[:3], b + 1.0]
        C = np.vstack([rng.standard_normal((25, n)), A[:5], -A[:5]])
        for AA, bb in ((A, b), (A2, b2)):
            lp = LinearProgram(AA, bb, tolerance=DEFAULT)
            batch = lp.maximize_batch(C)
            ref_lp = LinearProgram(AA, bb, tolerance=DEFAULT)
            assert_same(batch, [ref_lp.maximize(c) for c in C])
            check_points(lp, C, batch)
            V = X[h.vertices]
            assert np.allclose(values(batch), np.max(C @ V.T, axis=1), atol=1e-8)


def test_batch_unbounded_infeasible_equalities_and_bounds():
    rng = np.random.default_rng(9)
    # a cone-like unbounded set: +inf in the directions it recedes in
    A = np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, -1.0]])
    b = np.array([0.0, 0.0, 1.0])
    C = np.array([[1.0, 1.0], [-1.0, -1.0], [0.0, 1.0], [-1.0, 0.5], [1.0, -2.0]])
    C = np.vstack([C, C[::-1] * 2.0])  # at least BATCH_MIN objectives: the batched path
    assert C.shape[0] >= BATCH_MIN
    lp = LinearProgram(A, b, tolerance=DEFAULT)
    got = lp.maximize_batch(C)
    assert [r.status for r in got] == [r.status for r in
                                       (LinearProgram(A, b).maximize(c) for c in C)]
    assert values(got)[0] == np.inf and values(got)[1] == pytest.approx(0.0)
    # empty set: every objective infeasible
    lp = LinearProgram(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0]))
    assert all(r.status == "infeasible" and r.value == -np.inf
               for r in lp.maximize_batch(rng.standard_normal((BATCH_MIN + 2, 2))))
    # equalities (a flat set) and variable bounds
    n = 5
    A = rng.standard_normal((12, n))
    b = rng.uniform(0.5, 1.5, 12)
    Aeq = rng.standard_normal((2, n))
    beq = Aeq @ (0.01 * rng.standard_normal(n))
    lo, up = -np.full(n, 0.7), np.full(n, 0.4)
    C = rng.standard_normal((20, n))
    lp = LinearProgram(A, b, Aeq, beq, lo, up, tolerance=DEFAULT)
    batch = lp.maximize_batch(C)
    assert_same(batch, [LinearProgram(A, b, Aeq, beq, lo, up).maximize(c) for c in C])
    check_points(lp, C, batch)
    for c, res in zip(C, batch, strict=True):
        assert res.value == pytest.approx(
            highs_max(c, A, b, Aeq, beq, list(zip(lo, up, strict=True))), abs=1e-7)
    # no rows at all, and an empty batch
    assert LinearProgram(np.zeros((0, 2)), np.zeros(0), n=2).maximize_batch(
        np.eye(2))[0].status == "unbounded"
    assert LinearProgram(A, b).maximize_batch(np.zeros((0, n))) == []


def test_polytope_support_batch_against_vertices():
    rng = np.random.default_rng(11)
    for n in (2, 3, 4, 6):
        A = rng.standard_normal((4 * n, n))
        b = rng.uniform(1.0, 2.0, 4 * n)
        D = rng.standard_normal((40, n))
        P = P_.from_hrep(A, b)
        h = P.support(D)
        assert P._canon is None  # LP only: no vertex enumeration behind the support
        V = P_.from_hrep(A, b).vertices
        assert np.allclose(h, np.max(D @ V.T, axis=1), atol=1e-8)
        S = P.support_vector(D)
        assert np.allclose(np.einsum("ij,ij->i", D, S), h, atol=1e-8)
        assert np.all(P.contains(S))
        lo, hi = P.bounding_box()
        assert np.allclose(lo, V.min(axis=0), atol=1e-8)
        assert np.allclose(hi, V.max(axis=0), atol=1e-8)


def test_batched_crash_on_fresh_systems():
    """A fresh system with the origin inside: every objective crashes on its own (the
    spanned-objective branch included: axis directions on a box) and is certified."""
    rng = np.random.default_rng(21)
    for n in (2, 3, 5, 9):
        I = np.eye(n)
        box_A = np.vstack([I, -I])
        box_b = rng.uniform(0.5, 2.0, 2 * n)
        rand_A = rng.standard_normal((5 * n, n))
        rand_b = rng.uniform(0.5, 1.5, 5 * n)
        C = np.vstack([I, -I, rng.standard_normal((12, n))])
        for A, b in ((box_A, box_b), (rand_A, rand_b), (np.vstack([box_A, rand_A]),
                                                        np.r_[box_b, rand_b])):
            S = DenseSimplex(A, b, DEFAULT)
            assert S.basis is None
            ok, X = maximize_batch(S, C)
            assert ok.all()
            for c, x in zip(C, X, strict=True):
                assert c @ x == pytest.approx(highs_max(c, A, b), abs=1e-8)
            assert S.basis is not None and S._nc > 0  # the certified bases are cached
    # a slab has no vertex: the batch certifies nothing, the caller's fallback decides
    S = DenseSimplex(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.ones(2), DEFAULT)
    ok, _ = maximize_batch(S, rng.standard_normal((10, 2)))
    assert not ok.any()
    lp = LinearProgram(np.array([[1.0, 0.0], [-1.0, 0.0]]), np.ones(2))
    res = lp.maximize_batch(np.vstack([np.array([[1.0, 0.0]] * 5), [[0.0, 1.0]] * 5]))
    assert [r.value for r in res] == [1.0] * 5 + [np.inf] * 5
