"""The small-case routes of issue 16: the LP-free interior point of ``reduce_halfspaces``
and the halfspace-intersection engine of the dual hull, each against the route it
replaces and against cddlib's double description (independent)."""

from __future__ import annotations

import cdd
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

import robustsets as rs
from robustsets import conversion as cv
from robustsets import hrep
from robustsets.errors import InvalidInputError
from robustsets.tolerance import DEFAULT as TOL

P_ = rs.Polytope
Z0 = (np.zeros((0, 1)), np.zeros(0))


def no_eq(n):
    return np.zeros((0, n)), np.zeros(0)


def same_point_sets(X, Y, tol=1e-9):
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    if X.shape != Y.shape:
        return False
    D = np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=2)
    return bool(np.all(D.min(axis=1) < tol) and np.all(D.min(axis=0) < tol))


def same_rows(A1, b1, A2, b2, tol=1e-9):
    return same_point_sets(np.hstack([A1, b1[:, None]]), np.hstack([A2, b2[:, None]]), tol)


def cdd_vertices(A, b):
    mat = cdd.matrix_from_array(np.hstack([b[:, None], -A]), rep_type=cdd.RepType.INEQUALITY)
    G = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array, dtype=float)
    assert np.all(G[:, 0] > 0.5)
    return G[:, 1:] / G[:, :1]


def check_vertices(A, b, V, rng, k=30):
    """Independent check of a vertex list: every point feasible with r linearly
    independent tight rows (a vertex, listed once), and the support function of the
    points equal to HiGHS's LP maximum (scipy) in k random directions."""
    r = A.shape[1]
    An, bn = A / np.linalg.norm(A, axis=1)[:, None], b / np.linalg.norm(A, axis=1)
    slack = bn[:, None] - An @ V.T
    assert slack.min() > -1e-9
    for j in range(V.shape[0]):
        assert np.linalg.matrix_rank(An[slack[:, j] < 1e-8]) == r
    assert same_point_sets(V, unique_rows(V, 1e-9))
    for d in rng.standard_normal((k, r)):
        res = linprog(-d, A_ub=A, b_ub=b, bounds=(None, None), method="highs")
        assert res.status == 0
        assert np.max(V @ d) == pytest.approx(-res.fun, abs=1e-8)


def unique_rows(X, tol=1e-7):
    out: list[np.ndarray] = []
    for x in X:
        if not any(np.linalg.norm(x - y) < tol for y in out):
            out.append(x)
    return np.array(out)


def polytopes(rng):
    """(name, A, b): random rows, hulls of points (degenerate vertices), duplicate and
    redundant rows, an off-centre copy (origin near a facet), boxes."""
    out = []
    for r in (2, 3, 4, 5):
        A = rng.standard_normal((4 * r, r))
        out.append((f"random{r}", A, rng.uniform(1.0, 2.0, 4 * r)))
        P = P_.from_vrep(rng.standard_normal((5 * r, r)))
        out.append((f"hull{r}", P.A, P.b))
        out.append((f"dup{r}", np.vstack([P.A, P.A[:3], 2 * P.A[:2]]),
                    np.r_[P.b, P.b[:3], 2 * P.b[:2]]))
        out.append((f"redundant{r}", np.vstack([P.A, P.A + 0.05]), np.r_[P.b, P.b + 1.0]))
        v = P.vertices[0]  # shift so that the origin is just inside, next to a vertex
        out.append((f"off-centre{r}", P.A, P.b - P.A @ (0.999 * v)))
        I = np.eye(r)
        out.append((f"box{r}", np.vstack([I, -I]), np.r_[np.ones(r), 3 * np.ones(r)]))
    return out


def test_lp_free_center_rule():
    n = 3
    I = np.eye(n)
    box = np.vstack([I, -I])
    red = hrep.reduce_halfspaces(box, np.ones(2 * n), *no_eq(n), TOL)
    assert np.array_equal(red.center, np.zeros(n)) and red.depth == pytest.approx(0.5)
    # origin inside, but within 5% of the chord from a facet: the LP decides
    b = np.r_[np.ones(n), 0.05, 1.0, 1.0]
    red = hrep.reduce_halfspaces(box, b, *no_eq(n), TOL)
    assert not np.array_equal(red.center, np.zeros(n))
    assert np.all(box @ red.center < b)
    # unbounded chord (a half-space set): the LP decides, emptiness unchanged
    red = hrep.reduce_halfspaces(np.eye(n), np.ones(n), *no_eq(n), TOL)
    assert not red.empty
    # origin outside: the LP finds the interior point or emptiness
    red = hrep.reduce_halfspaces(box, np.r_[-0.5, 1, 1, 1.0, 1, 1], *no_eq(n), TOL)
    assert not red.empty and red.center[0] < -0.5
    red = hrep.reduce_halfspaces(box, np.r_[-1.5, 1, 1, 1.0, 1, 1], *no_eq(n), TOL)
    assert red.empty
    # above CENTER_MAX_ROWS rows the Gram product costs more than the LP: the LP decides
    rng = np.random.default_rng(3)
    m = hrep.CENTER_MAX_ROWS + 1
    red = hrep.reduce_halfspaces(rng.standard_normal((m, n)), np.ones(m), *no_eq(n), TOL)
    assert red.lp_center and np.all(red.b - red.A @ red.center > 0)
    red = hrep.reduce_halfspaces(rng.standard_normal((m - 1, n)), np.ones(m - 1), *no_eq(n),
                                 TOL)
    assert not red.lp_center
    with pytest.raises(InvalidInputError, match="center"):
        hrep.reduce_halfspaces(box, np.ones(2 * n), *no_eq(n), TOL, center="fast")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_conversion_identical_with_either_center_and_engine(seed):
    rng = np.random.default_rng(seed)
    for name, A, b in polytopes(rng):
        n = A.shape[1]
        results = []
        for center in ("auto", "lp"):
            red = hrep.reduce_halfspaces(A, b, *no_eq(n), TOL, center=center)
            assert not red.empty and red.affine_dim == n
            assert np.all(red.b - red.A @ red.center > 0), name
            for engine in ("halfspaces", "hull"):
                res = cv._bounded_facets_vertices(red.A, red.b, red.center, TOL, engine=engine)
                assert res is not None, (name, center, engine)
                results.append(res)
            results.append(cv.canonical_from_halfspaces(A, b, *no_eq(n), TOL, reduction=red))
        A0, b0, V0 = results[0]
        for Ak, bk, Vk in results[1:2] + results[3:5]:
            assert same_rows(A0, b0, Ak, bk), name
            assert same_point_sets(V0, Vk), name
        for c in (results[2], results[5]):
            assert same_rows(A0, b0, c.A, c.b) and same_point_sets(V0, c.V), name
        # independent: vertices with r tight rows, support = HiGHS's LP maxima
        check_vertices(A, b, V0, rng, 10)


def test_small_vertex_enumeration_matches_cddlib_on_the_bench_case():
    """The foundation bench row: 4-D hull of 20 points, 53 facets, 16 vertices."""
    rng = np.random.default_rng(2024)
    X = rng.normal(size=(20, 4))
    ref = P_.from_vrep(X)
    A, b = ref.A, ref.b
    P = P_.from_hrep(A, b)
    assert same_point_sets(P.vertices, ref.vertices)
    assert same_point_sets(P.vertices, unique_rows(cdd_vertices(A, b)), 1e-7)
    assert same_rows(P.A, P.b, A, b)


def test_unbounded_and_empty_still_detected_by_both_engines():
    A = np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, -1.0]])  # a wedge around the origin
    b = np.array([1.0, 1.0, 1.0])
    red = hrep.reduce_halfspaces(A, b, *no_eq(2), TOL)
    for engine in ("halfspaces", "hull"):
        assert cv._bounded_facets_vertices(red.A, red.b, red.center, TOL, engine=engine) is None
    c = P_.from_hrep(A, b)
    assert not c.is_bounded and c.support(np.array([1.0, 1.0])) == np.inf
    assert P_.from_hrep(np.array([[1.0, 0], [-1.0, 0]]), np.array([-1.0, -1.0])).is_empty


@settings(max_examples=40, deadline=None)
@given(r=st.integers(2, 5), extra=st.integers(0, 20), shift=st.floats(0.0, 0.95),
       seed=st.integers(0, 2**31 - 1))
def test_vertices_from_hrep_against_cddlib(r, extra, shift, seed):
    """Random polytopes, the origin anywhere inside (shift → its boundary): the vertices
    (whichever centre and engine the rules pick) pass the independent check (cddlib's
    float arithmetic is not a reference here: it misses vertices near a shifted
    origin), and the LP-only support agrees with them."""
    rng = np.random.default_rng(seed)
    m = r + 2 + extra
    A = rng.standard_normal((m, r))
    b = rng.uniform(0.5, 1.5, m)
    P0 = P_.from_hrep(A, b)
    if not P0.is_bounded:
        return
    v = P0.vertices[0]
    b = b - A @ (shift * v)  # the origin moves towards a vertex
    P = P_.from_hrep(A, b)
    V = P.vertices
    check_vertices(A, b, V, rng, 10)
    D = rng.standard_normal((10, r))
    assert np.allclose(P_.from_hrep(A, b).support(D), np.max(D @ V.T, axis=1), atol=1e-8)


def reference_unique(X, tol):
    """The grid merge of ``unique_points`` written plainly: keys per coordinate spread,
    the first point of every key (np.unique on the key rows)."""
    if X.shape[0] <= 1:
        return X
    spread = np.ptp(X, axis=0)
    scale = np.where(spread > 0, spread, np.maximum(1.0, np.abs(X).max(axis=0)))
    key = np.round(X / (scale * max(tol.redundancy, tol.zero) * 1e3))
    _, first = np.unique(key, axis=0, return_index=True)
    return X[np.sort(first)]


@settings(max_examples=80, deadline=None)
@given(k=st.integers(0, 30), n=st.integers(1, 5), copies=st.integers(0, 5),
       near=st.integers(0, 5), constant=st.booleans(), seed=st.integers(0, 2**31 - 1))
def test_unique_points_fast_path_equals_the_plain_grid_merge(k, n, copies, near, constant,
                                                             seed):
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((k, n))
    if k:
        X = np.vstack([X, X[rng.integers(0, k, copies)],
                       X[rng.integers(0, k, near)] + 1e-12 * rng.standard_normal((near, n))])
        if constant:
            X[:, 0] = 0.5  # the first coordinate is constant: no first-column shortcut
    assert np.array_equal(cv.unique_points(X, TOL), reference_unique(X, TOL))
    if X.shape[0] > 1:
        A, b = X[:, :-1] if n > 1 else X, X[:, -1]
        Am, bm = cv._merge_rows(A, b, TOL)
        ref = reference_unique(np.hstack([A, b[:, None]]), TOL)
        assert np.array_equal(np.hstack([Am, bm[:, None]]), ref)
