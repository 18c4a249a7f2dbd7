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
from robustsets.hrep import relative_interior
from robustsets.lp import LinearProgram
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
    center, depth = relative_interior(A, b, TOL)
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
    if du is None:  # too few random normals to bound the set: the iterative route
        assert it is None or it is cv._UNBOUNDED  # declines or reports it
        assert not rs.Polytope.from_hrep(A, b).is_bounded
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
    center, _ = relative_interior(Au, bu, TOL)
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
    center, _ = relative_interior(A, b, TOL)
    calls = []
    real = LinearProgram.maximize

    def counting(self, c):
        calls.append(1)
        return real(self, c)
    monkeypatch.setattr(LinearProgram, "maximize", counting)
    assert cv._iterative_facets_vertices(A, b, center, TOL) is None
    assert not calls
    # few rows: never tried (no LP)
    A, b, _ = degenerate_polytope(rng, 8, 5)
    center, _ = relative_interior(A, b, TOL)
    calls.clear()
    assert cv._iterative_facets_vertices(A, b, center, TOL) is None
    assert not calls
    # the degenerate benchmark shape: taken, and the public conversion uses it
    A, b, V = degenerate_polytope(rng, 16, 6)
    center, _ = relative_interior(A, b, TOL)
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


def test_weakly_redundant_rows_reported_by_qhull_are_not_facets():
    # Fourier–Motzkin output (found by hypothesis in test_projection_commutes_with_linear_
    # image): 25 rows, a pentagon; Qhull's dual hull reported three rows through a single
    # vertex as facets, and the conversion raised "a facet touches fewer than 2 vertices"
    A = np.array([[-0.4835298255592526, 0.8753278858774229],
                  [-0.6245665205222712, 0.780971613724022],
                  [-0.9923264385022151, 0.12364562042187104],
                  [-0.25884014322908755, 0.9659201728161315],
                  [-0.16971311707638254, 0.9854935098174001],
                  [-0.5599841222715628, 0.8285033390420025],
                  [-0.7932832941465754, 0.6088527040491468],
                  [-0.9933583932354647, -0.11506129926546035],
                  [0.04570538966223806, 0.9989549626263553],
                  [0.5784935816790422, 0.815686935016219],
                  [-0.6507823593088233, 0.7592643286843137],
                  [-0.9322755270693396, 0.3617490036303972],
                  [-0.971588818392512, -0.23667523734992246],
                  [0.8675580954143525, -0.49733585340393593],
                  [0.8186084964586094, -0.5743519213215662],
                  [-0.9989141590519856, -0.0465886557593651],
                  [-0.6933788575200518, -0.7205732162273224],
                  [-0.880571141924262, -0.47391398376730903],
                  [0.48449342529664213, -0.8747949021595445],
                  [0.5302974776326143, -0.8478116448931843],
                  [0.5484354511754845, -0.8361928939508771],
                  [0.5224829226868904, -0.8526497496044696],
                  [0.31469108901118104, -0.9491941416259146],
                  [0.561940363434834, -0.8271777486989884],
                  [0.5649260479579815, -0.825141539578863]])
    b = np.array([0.8645729228703333, 1.472930285094818, 3.4781890005338347,
                  0.9416308551835809, 0.9564452243378037, 1.1899508346896897,
                  2.2610309253736336, 3.725084156288398, 2.5891646918702507,
                  2.8077687154614366, 1.5902574023406297, 3.0175514642367696,
                  3.7698930232880525, 4.431395566254056, 1.8732860315304163,
                  4.914900586186071, 3.8625829841588204, 3.8019700509851786,
                  0.7480729074724816, 0.5444762823598449, 0.5131401016877939,
                  0.5797981304123453, 1.4387321547620129, 0.39884090083480334,
                  0.3848760860965167])
    P = rs.Polytope.from_hrep(A, b)
    assert same_sets(P.vertices, cdd_vertices(A, b))
    assert P.vertices.shape == (5, 2)
    assert same_rows(P.A, P.b, *cdd_facets(A, b))


@pytest.mark.parametrize("seed,n,k", [(35696546, 3, 1), (40775, 4, 1)])
def test_dual_hull_answers_that_fail_the_check_are_repaired(seed, n, k):
    # hypothesis cases of test_projection_commutes_with_linear_image: Fourier–Motzkin
    # projections whose H-data made the dual hull keep rows touching only an edge (the
    # 3-D one: 8 vertices, 14 "facets", 10 true ones; cddlib's float run misses a vertex)
    from robustsets.operations import linear_map
    from robustsets.projection import project

    def h_only(P):
        A, b, E, e = P.hrep()
        return rs.Polytope.from_hrep(A, b, Aeq=E, beq=e)
    rng = np.random.default_rng(seed)
    P = h_only(rs.Polytope.from_vrep(rng.standard_normal((n + 4, n))))
    M = rng.standard_normal((n, n))
    dims_ = sorted(rng.permutation(n)[:k])
    left = project(h_only(linear_map(M, P)), dims_, method="fourier-motzkin")
    right = linear_map(M[dims_], P)
    assert left.equals(right)
    # the 3-D intermediate set directly: the repaired answer is conv(vertices), minimal
    Q = h_only(linear_map(M, P))
    V = Q.vertices
    R = rs.Polytope.from_vrep(V)
    assert same_rows(Q.A, Q.b, R.A, R.b)
