"""H → V conversion routes against each other and against cddlib (issue 3, case 4).

The LP-based iterative route (``_iterative_facets_vertices``) must give the same vertex set
and the same minimal facets as the dual-Qhull route (``_bounded_facets_vertices``) and as
cddlib's double description, on degenerate (vertices on many rows) and simple polytopes
in 2-8 dimensions, and must decline (None / unbounded marker) where it cannot certify.
"""

from __future__ import annotations

import cdd
import numpy as np
import pytest

import robustsets as rs
from robustsets import conversion as cv
from robustsets.tolerance import DEFAULT as TOL


def same_point_sets(X, Y, tol=1e-6):
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    if X.shape != Y.shape:
        return False
    D = np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=2)
    return bool(np.all(D.min(axis=1) < tol) and np.all(D.min(axis=0) < tol))


def same_sets(X, Y, tol=1e-6):
    """Equal as sets (multiplicity ignored: cddlib's float arithmetic repeats vertices)."""
    X, Y = np.asarray(X, float), np.asarray(Y, float)
    D = np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=2)
    return bool(np.all(D.min(axis=1) < tol) and np.all(D.min(axis=0) < tol))


def same_rows(A1, b1, A2, b2, tol=1e-6):
    """Same set of hyperplanes a·x <= b (rows unit norm) up to order."""
    return same_point_sets(np.hstack([A1, b1[:, None]]), np.hstack([A2, b2[:, None]]), tol)


def cdd_vertices(A, b):
    mat = cdd.matrix_from_array(np.hstack([b[:, None], -A]), rep_type=cdd.RepType.INEQUALITY)
    G = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array, dtype=float)
    assert np.all(G[:, 0] > 0.5), "cddlib found rays: test polytope is unbounded"
    return G[:, 1:] / G[:, :1]


def cdd_facets(A, b):
    mat = cdd.matrix_from_array(np.hstack([b[:, None], -A]), rep_type=cdd.RepType.INEQUALITY)
    cdd.matrix_canonicalize(mat)
    H = np.array(mat.array, dtype=float)
    Af, bf = -H[:, 1:], H[:, 0]
    nrm = np.linalg.norm(Af, axis=1)
    return Af / nrm[:, None], bf / nrm


def normalized(A, b):
    nrm = np.linalg.norm(A, axis=1)
    return A / nrm[:, None], b / nrm


def degenerate_polytope(rng, k, r, redundant=0):
    """Facets of the hull of k random points (vertices on many rows), plus redundant rows."""
    P = rs.Polytope.from_vrep(rng.normal(size=(k, r)))
    A, b = P.A, P.b
    if redundant:
        Ar = rng.normal(size=(redundant, r))
        Ar /= np.linalg.norm(Ar, axis=1, keepdims=True)
        br = np.max(Ar @ P.vertices.T, axis=1) + rng.uniform(0.01, 1.0, redundant)
        A, b = np.vstack([A, Ar]), np.r_[b, br]
    return A, b, P.vertices


def simple_polytope(rng, m, r):
    A = rng.normal(size=(m, r))
    return normalized(A, np.ones(m))


def routes(A, b):
    """Results of both routes (budget off for the iterative one) on {y : A y <= b}."""
    A, b = normalized(A, b)
    center, depth = cv._relative_interior(A, b, TOL)
    assert depth > 0
    it = cv._iterative_facets_vertices(A, b, center, TOL, budget=False)
    du = cv._bounded_facets_vertices(A, b, center, TOL)
    return A, b, it, du


CASES_DEGENERATE = [(2, 9), (3, 10), (3, 25), (4, 9), (4, 20), (5, 10), (5, 16),
                    (6, 10), (6, 14), (7, 11), (8, 11)]


@pytest.mark.parametrize("r,k", CASES_DEGENERATE)
@pytest.mark.parametrize("seed", [0, 1])
def test_iterative_matches_dual_and_cdd_on_degenerate_polytopes(r, k, seed):
    rng = np.random.default_rng(1000 * r + 10 * k + seed)
    A, b, Vref = degenerate_polytope(rng, k, r, redundant=3 * seed)
    A, b, it, du = routes(A, b)
    assert it is not None and it is not cv._UNBOUNDED
    assert du is not None
    Ai, bi, Vi = it
    Ad, bd, Vd = du
    assert same_point_sets(Vi, Vd)
    assert same_point_sets(Vi, Vref)
    assert same_sets(Vi, cdd_vertices(A, b))
    assert same_rows(Ai, bi, Ad, bd)
    assert same_rows(Ai, bi, *cdd_facets(A, b))
    # output points are exact vertices: r affinely independent tight rows each
    slack = b[:, None] - A @ Vi.T
    assert slack.min() > -1e-9
    for j in range(Vi.shape[0]):
        tight = slack[:, j] < 1e-9
        assert np.linalg.matrix_rank(A[tight]) == r


@pytest.mark.parametrize("r,m", [(2, 7), (3, 12), (4, 12), (5, 14), (6, 13)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_iterative_matches_dual_and_cdd_on_simple_polytopes(r, m, seed):
    rng = np.random.default_rng(500 + 10 * r + seed)
    A, b = simple_polytope(rng, m, r)
    A, b, it, du = routes(A, b)
    if du is None:  # too few random normals to bound the set: both routes must agree
        assert it is cv._UNBOUNDED
        return
    Ai, bi, Vi = it
    Ad, bd, Vd = du
    assert same_point_sets(Vi, Vd)
    assert same_sets(Vi, cdd_vertices(A, b))
    assert same_rows(Ai, bi, Ad, bd)
    assert same_rows(Ai, bi, *cdd_facets(A, b))


@pytest.mark.parametrize("r", [3, 5, 6])
def test_iterative_on_cube_cross_polytope_and_duplicates(r):
    # cube: non-simplicial facets (the primal hull is triangulated); cross-polytope:
    # every vertex on 2^(r-1) rows; both with duplicated and scaled copies of rows
    cube_A = np.vstack([np.eye(r), -np.eye(r)])
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * r)).reshape(r, -1).T
    for A, b in [(cube_A, np.ones(2 * r)), (signs, np.ones(signs.shape[0]))]:
        A2 = np.vstack([A, 3.0 * A[:2]])
        b2 = np.r_[b, 3.0 * b[:2]]
        A2, b2, it, du = routes(A2, b2)
        Ai, bi, Vi = it
        assert same_point_sets(Vi, du[2])
        assert same_sets(Vi, cdd_vertices(A2, b2))
        assert same_rows(Ai, bi, du[0], du[1])
        assert Ai.shape[0] == A.shape[0]  # duplicates merged


def test_iterative_on_badly_scaled_and_thin_polytopes():
    rng = np.random.default_rng(7)
    A, b, V = degenerate_polytope(rng, 12, 6)
    for scale in ([1e-4, 1, 1e4, 1, 1, 1], [1, 1, 1, 1, 1, 1e-6]):
        s = np.asarray(scale)
        # x = s * y: {x : (A / s) x <= b}
        As, bs = A / s, b.copy()
        As, bs, it, du = routes(As, bs)
        Ai, bi, Vi = it
        Vs = V * s
        assert same_point_sets(Vi / s, Vs / s)
        assert same_point_sets(Vi / s, du[2] / s)
        assert Ai.shape[0] == A.shape[0] == du[0].shape[0]


def test_iterative_reports_unbounded_and_public_path_gives_rays():
    rng = np.random.default_rng(3)
    A, b, _ = degenerate_polytope(rng, 14, 6)
    # keep the rows with a positive first component: every one is slack along -e0
    keep = A[:, 0] > 0
    Au, bu = A[keep], b[keep]
    Au, bu = normalized(Au, bu)
    center, _ = cv._relative_interior(Au, bu, TOL)
    assert cv._iterative_facets_vertices(Au, bu, center, TOL, budget=False) is cv._UNBOUNDED
    P = rs.Polytope.from_hrep(Au, bu)
    assert not P.is_bounded
    mat = cdd.matrix_from_array(np.hstack([bu[:, None], -Au]), rep_type=cdd.RepType.INEQUALITY)
    G = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array, dtype=float)
    pts = G[G[:, 0] > 0.5]
    rays = G[G[:, 0] < 0.5, 1:]
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    pts, rays_ours = P.generators
    assert same_point_sets(pts, G[G[:, 0] > 0.5, 1:] / G[G[:, 0] > 0.5, :1])
    assert same_point_sets(rays_ours, rays)


def test_lower_dimensional_input_goes_through_reduced_coordinates():
    # a degenerate 6-D polytope embedded in the hyperplane x6 = 0.5 of R^7, once with an
    # explicit equality and once as two opposite inequalities (implicit equality)
    rng = np.random.default_rng(11)
    A, b, V = degenerate_polytope(rng, 16, 6)
    A7 = np.hstack([A, np.zeros((A.shape[0], 1))])
    V7 = np.hstack([V, np.full((V.shape[0], 1), 0.5)])
    e = np.eye(7)[6]
    P1 = rs.Polytope.from_hrep(A7, b, Aeq=e[None], beq=[0.5])
    P2 = rs.Polytope.from_hrep(np.vstack([A7, e, -e]), np.r_[b, 0.5, -0.5])
    for P in (P1, P2):
        assert P.affine_dim == 6
        assert same_point_sets(P.vertices, V7)
        assert P.A.shape[0] == A.shape[0]


def test_rule_declines_simple_and_small_inputs_and_takes_degenerate_ones(monkeypatch):
    rng = np.random.default_rng(5)
    # simple polytope with many rows: leaves after the first vertex (ray shooting, no LP)
    A, b = simple_polytope(rng, 60, 6)
    center, _ = cv._relative_interior(A, b, TOL)
    calls = []
    real = cv.LinearProgram.maximize

    def counting(self, c):
        calls.append(1)
        return real(self, c)
    monkeypatch.setattr(cv.LinearProgram, "maximize", counting)
    assert cv._iterative_facets_vertices(A, b, center, TOL) is None
    assert not calls
    # few rows: never tried (no LP)
    A, b, _ = degenerate_polytope(rng, 8, 5)
    center, _ = cv._relative_interior(A, b, TOL)
    calls.clear()
    assert cv._iterative_facets_vertices(A, b, center, TOL) is None
    assert not calls
    # the degenerate benchmark shape: taken, and the public conversion uses it
    A, b, V = degenerate_polytope(rng, 16, 6)
    center, _ = cv._relative_interior(A, b, TOL)
    out = cv._iterative_facets_vertices(A, b, center, TOL)
    assert out is not None and same_point_sets(out[2], V)
    used = []
    real_it = cv._iterative_facets_vertices

    def spy(*args, **kw):
        res = real_it(*args, **kw)
        used.append(res is not None)
        return res
    monkeypatch.setattr(cv, "_iterative_facets_vertices", spy)
    P = rs.Polytope.from_hrep(A, b)
    assert same_point_sets(P.vertices, V)
    assert used == [True]
    assert same_rows(P.A, P.b, *cdd_facets(A, b))


@pytest.mark.slow
def test_public_conversion_on_many_degenerate_polytopes_matches_cdd():
    rng = np.random.default_rng(21)
    for r, k in [(5, 22), (6, 13), (6, 17), (7, 12), (8, 12)]:
        for redundant in (0, 10):
            A, b, V = degenerate_polytope(rng, k, r, redundant)
            P = rs.Polytope.from_hrep(A, b)
            An, bn = normalized(A, b)
            assert same_point_sets(P.vertices, V)
            assert same_sets(P.vertices, cdd_vertices(An, bn))
            assert same_rows(P.A, P.b, *cdd_facets(An, bn))
