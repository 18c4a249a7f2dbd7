"""The Polytope value type against independent computations (issue: foundation)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import robustsets as rs
from robustsets.errors import (
    DimensionMismatchError,
    EmptySetError,
    InvalidInputError,
    UnboundedSetError,
)


def random_hull(rng, k, n):
    return rs.Polytope.from_vrep(rng.normal(size=(k, n)))


def same_point_sets(X, Y, tol=1e-7):
    if X.shape != Y.shape:
        return False
    D = np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=2)
    return bool(np.all(D.min(axis=1) < tol) and np.all(D.min(axis=0) < tol))


# ---------------------------------------------------------------- representations
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_vrep_to_hrep_and_back(n):
    rng = np.random.default_rng(100 + n)
    X = rng.normal(size=(12 + 4 * n, n))
    P = rs.Polytope.from_vrep(X)
    A, b = P.A, P.b
    # every point satisfies the H-rep; vertices are exactly qhull's extreme points
    assert np.all(A @ X.T <= b[:, None] + 1e-9)
    if n >= 2:
        hull = ConvexHull(X)
        assert same_point_sets(P.vertices, X[np.sort(hull.vertices)])
        # facets: qhull's unique hyperplanes
        eq = np.unique(np.round(hull.equations, 9), axis=0)
        assert A.shape[0] == eq.shape[0]
    # H -> V recovers the same vertices
    Q = rs.Polytope.from_hrep(A, b)
    assert same_point_sets(Q.vertices, P.vertices, tol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0)


def test_box_has_both_representations():
    B = rs.Polytope.box([-1, 0, 2], [1, 3, 5])
    V = B.vertices
    assert V.shape == (8, 3)
    corners = np.array(list(itertools.product([-1, 1], [0, 3], [2, 5])), float)
    assert same_point_sets(V, corners)
    assert B.volume() == pytest.approx(2 * 3 * 3)


def test_box_rejects_crossed_bounds():
    with pytest.raises(InvalidInputError, match=r"lower\[1\]"):
        rs.Polytope.box([0, 2], [1, 1])


def test_redundant_and_duplicate_rows_are_removed():
    A = np.vstack([np.eye(2), -np.eye(2), np.eye(2), [[1, 1]], [[2, 0]]])
    b = np.array([1, 1, 1, 1, 1, 1, 5, 2])
    P = rs.Polytope.from_hrep(A, b)
    assert P.A.shape == (4, 2)
    assert P.vertices.shape == (4, 2)


def test_point_segment_and_face_in_r3():
    pt = rs.Polytope.point([1.0, 2.0, 3.0])
    assert pt.affine_dim == 0 and pt.volume() == 0.0 and not pt.is_fulldim
    assert pt.contains([1, 2, 3]) and not pt.contains([1, 2, 3.1])
    seg = rs.Polytope.from_vrep([[0, 0, 0], [1, 1, 1], [0.5, 0.5, 0.5]])
    assert seg.affine_dim == 1
    assert seg.vertices.shape == (2, 3)
    assert seg.Aeq.shape == (2, 3)
    assert seg.support([1, 0, 0]) == pytest.approx(1.0)
    # the same segment from H-data with equalities
    segH = rs.Polytope.from_hrep([[1, 0, 0], [-1, 0, 0]], [1, 0],
                                 Aeq=[[1, -1, 0], [0, 1, -1]], beq=[0, 0])
    assert same_point_sets(segH.vertices, np.array([[0, 0, 0], [1, 1, 1.0]]))
    assert segH.equals(seg)
    # a square face in R^3 found from implicit equalities (z <= 0 and z >= 0)
    face = rs.Polytope.from_hrep(np.vstack([np.eye(3), -np.eye(3)]), [1, 1, 0, 1, 1, 0])
    assert face.affine_dim == 2
    assert face.vertices.shape == (4, 3)
    assert face.volume() == 0.0


def test_empty_sets():
    E = rs.Polytope.from_hrep([[1.0], [-1.0]], [-1.0, 0.0])
    assert E.is_empty and E.is_bounded and E.affine_dim == -1
    assert E.support([1.0]) == -np.inf
    assert not E.contains([0.0])
    assert rs.Polytope.empty(3).is_empty
    assert rs.Polytope.from_vrep(np.zeros((0, 2))).is_empty
    with pytest.raises(EmptySetError):
        E.chebyshev_center()
    # contradictory equality
    E2 = rs.Polytope.from_hrep(np.zeros((0, 2)), np.zeros(0), Aeq=[[1, 0], [1, 0]], beq=[0, 1])
    assert E2.is_empty


def test_empty_h_system_is_the_whole_space():
    F = rs.Polytope.from_hrep(np.zeros((0, 2)), np.zeros(0))
    assert not F.is_bounded and not F.is_empty and F.is_fulldim
    assert F.support([1, 0]) == np.inf
    assert F.contains([1e6, -1e6])


def test_unbounded_polyhedron():
    H = rs.Polytope.from_hrep([[-1, 0], [0, -1], [-1, -1]], [0, 0, -1])  # quadrant minus corner
    assert not H.is_bounded
    assert H.support([-1, -1]) == pytest.approx(-1.0)
    assert H.support([1, 0]) == np.inf
    with pytest.raises(UnboundedSetError):
        _ = H.vertices
    with pytest.raises(UnboundedSetError):
        H.volume()
    pts, rays = H.generators
    assert same_point_sets(pts, np.array([[1.0, 0.0], [0.0, 1.0]]))
    assert same_point_sets(rays, np.eye(2))


# ---------------------------------------------------------------- queries
@pytest.mark.parametrize("n", [2, 3, 4])
def test_support_lp_vs_vertices(n):
    rng = np.random.default_rng(7 + n)
    P = random_hull(rng, 20, n)
    D = rng.normal(size=(25, n))
    brute = np.max(D @ P.vertices.T, axis=1)
    H = rs.Polytope.from_hrep(P.A, P.b)  # H only: support by LPs
    np.testing.assert_allclose(H.support(D), brute, atol=1e-7)
    np.testing.assert_allclose(P.support(D), brute, atol=1e-12)
    sv = H.support_vector(D)
    np.testing.assert_allclose(np.sum(sv * D, axis=1), brute, atol=1e-7)
    assert isinstance(H.support(D[0]), float)


def test_containment_vs_sampling():
    rng = np.random.default_rng(3)
    P = random_hull(rng, 15, 3)
    lo, hi = P.bounding_box()
    X = rng.uniform(lo - 0.5, hi + 0.5, size=(2000, 3))
    inside = P.contains(X)
    # independent membership: X in hull iff it is a convex combination (qhull Delaunay)
    from scipy.spatial import Delaunay
    ref = Delaunay(P.vertices).find_simplex(X) >= 0
    assert np.array_equal(inside, ref)
    assert inside.dtype == bool and inside.shape == (2000,)


def test_volume_closed_forms():
    for n in range(1, 7):
        simplex = rs.Polytope.from_vrep(np.vstack([np.zeros(n), np.eye(n)]))
        assert simplex.volume() == pytest.approx(1 / math.factorial(n))
        cross = rs.Polytope.from_vrep(np.vstack([np.eye(n), -np.eye(n)]))
        assert cross.volume() == pytest.approx(2 ** n / math.factorial(n))
        box = rs.Polytope.box(-np.ones(n), 2 * np.ones(n))
        assert box.volume() == pytest.approx(3.0 ** n)
    # H-rep cross-polytope in 4-D: |x|_1 <= 1
    S = np.array(list(itertools.product([-1, 1], repeat=4)), float)
    cross4 = rs.Polytope.from_hrep(S, np.ones(16))
    assert cross4.volume() == pytest.approx(16 / 24)


def test_volume_vs_qhull_random():
    rng = np.random.default_rng(11)
    for n in (2, 3, 4, 5):
        X = rng.normal(size=(30, n))
        assert rs.Polytope.from_vrep(X).volume() == pytest.approx(ConvexHull(X).volume)


def test_chebyshev_center_and_bounding_box():
    B = rs.Polytope.box([0, 0], [4, 2])
    c, r = B.chebyshev_center()
    assert r == pytest.approx(1.0)
    assert B.contains(c)
    lo, hi = B.bounding_box()
    np.testing.assert_allclose(lo, [0, 0], atol=1e-12)
    np.testing.assert_allclose(hi, [4, 2])
    seg = rs.Polytope.from_vrep([[0, 0], [2, 2]])
    c, r = seg.chebyshev_center()
    np.testing.assert_allclose(c, [1, 1], atol=1e-9)
    assert r == pytest.approx(math.sqrt(2))  # relative radius within the segment
    assert seg.contains(seg.interior_point())


# ---------------------------------------------------------------- validation
def test_bad_input_messages_name_the_argument():
    with pytest.raises(InvalidInputError, match="A contains NaN"):
        rs.Polytope.from_hrep([[np.nan, 1.0]], [1.0])
    with pytest.raises(DimensionMismatchError, match="b must have length 2"):
        rs.Polytope.from_hrep(np.eye(2), [1.0, 2.0, 3.0])
    with pytest.raises(InvalidInputError, match="V must be a 2-D array"):
        rs.Polytope.from_vrep([1.0, 2.0])
    with pytest.raises(InvalidInputError, match="Aeq and beq"):
        rs.Polytope.from_hrep(np.eye(2), [1, 1], Aeq=[[1, 0]])
    B = rs.Polytope.box([0, 0], [1, 1])
    with pytest.raises(DimensionMismatchError, match="x must have length 2"):
        B.contains([1.0, 2.0, 3.0])
    with pytest.raises(DimensionMismatchError, match="d must have 2 columns"):
        B.support(np.ones((3, 3)))
    with pytest.raises(InvalidInputError, match="x contains NaN or inf"):
        B.contains([np.inf, 0.0])
    with pytest.raises(DimensionMismatchError, match="same dimension"):
        _ = B & rs.Polytope.box([0], [1])
    with pytest.raises(TypeError, match="M @ P"):
        _ = B @ np.eye(2)


def test_dimensions_up_to_eight():
    n = 8
    rng = np.random.default_rng(8)
    B = rs.Polytope.box(-np.ones(n), np.ones(n))
    assert B.vertices.shape == (256, 8)
    d = rng.normal(size=(5, n))
    np.testing.assert_allclose(B.support(d), np.abs(d).sum(axis=1))
    P = rs.Polytope.from_vrep(rng.normal(size=(20, n)))
    assert P.A.shape[1] == n
    assert np.all(P.contains(P.vertices))


def test_immutable_queries_return_copies():
    B = rs.Polytope.box([0, 0], [1, 1])
    V = B.vertices
    V[:] = 99.0
    assert np.max(B.vertices) == pytest.approx(1.0)
    A = B.A
    A[:] = 0
    assert np.linalg.norm(B.A) > 0


def test_import_does_not_load_matplotlib():
    import subprocess
    import sys
    code = "import sys, robustsets, controllers; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_pointed_cone_keeps_its_apex():
    # cddlib lists no point for a homogeneous system; the apex must still be a generator
    Q = rs.Polytope.from_hrep(-np.eye(2), np.zeros(2))
    pts, rays = Q.generators
    np.testing.assert_allclose(pts, [[0.0, 0.0]])
    assert same_point_sets(rays, np.eye(2))
    assert Q.support([-1.0, -1.0]) == pytest.approx(0.0)
    assert Q.support([1.0, 0.0]) == np.inf
