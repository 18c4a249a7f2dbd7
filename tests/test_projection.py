"""Projection: the three methods agree with each other and with projected vertices."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import robustsets as rs
from robustsets.errors import DimensionMismatchError, InvalidInputError
from robustsets.projection import choose_method, fourier_motzkin, project

P_ = rs.Polytope
METHODS = ["vertex", "fourier-motzkin", "lp"]


def h_only(P):
    A, b, E, e = P.hrep()
    return P_.from_hrep(A, b, Aeq=E, beq=e)


def is_minimal(S):
    """No redundant rows: every stored row is tight at >= r affinely independent vertices."""
    A, b, _, _ = S.hrep(minimal=False)
    if not S.is_bounded or A.shape[0] == 0:
        return True
    V = S.vertices
    r = S.affine_dim
    for a, beta in zip(A, b, strict=True):
        T = V[np.abs(V @ a - beta) <= 1e-7]
        if T.shape[0] < r or (r > 1 and np.linalg.matrix_rank(T[1:] - T[0], tol=1e-7) < r - 1):
            return False
    return True


@pytest.fixture
def rng():
    return np.random.default_rng(7)


@pytest.mark.parametrize("n,k,npts", [(3, 2, 15), (4, 2, 20), (4, 3, 20), (5, 2, 14), (3, 1, 10)])
def test_methods_agree_with_vertex_projection(rng, n, k, npts):
    X = rng.standard_normal((npts, n))
    P = h_only(P_.from_vrep(X))
    dims = list(rng.permutation(n)[:k])
    ref = X[:, dims]
    for method in METHODS:
        if method == "fourier-motzkin" and n - k > 2 and P.A.shape[0] > 60:
            continue
        S = project(h_only(P), dims, method=method)
        assert S.dim == k
        assert S.equals(P_.from_vrep(ref)), method
        if k >= 2:
            qh = ConvexHull(ref)
            assert S.vertices.shape[0] == len(qh.vertices), method
        assert is_minimal(S), method


def test_auto_rule_and_choices(rng):
    X = rng.standard_normal((20, 4))
    P = P_.from_vrep(X)
    assert choose_method(P, [0, 1]) == "vertex"
    H = h_only(P)
    assert choose_method(H, [0, 1]) == "lp"  # H-data to 2-D: the shadow walk
    assert choose_method(H, [0, 1, 2]) == "vertex"  # bounded H-data in <= 4 dimensions
    assert project(H, [0, 1]).equals(P_.from_vrep(X[:, :2]))
    assert project(H, [0, 1, 3]).equals(P_.from_vrep(X[:, [0, 1, 3]]))
    X5 = rng.standard_normal((20, 5))
    H5 = h_only(P_.from_vrep(X5))
    assert choose_method(H5, [0, 1, 2, 3]) == "fourier-motzkin"
    assert choose_method(H5, [0]) == "lp"
    assert project(H5, [0, 1]).equals(P_.from_vrep(X5[:, :2]))


@pytest.mark.parametrize("method", METHODS)
def test_unbounded_projection(method):
    # {x >= 1, y >= 1, z >= x + y}: the x,y shadow is {x >= 1, y >= 1}
    A = np.array([[-1, 0, 0], [0, -1, 0], [1, 1, -1.0]])
    P = P_.from_hrep(A, [-1, -1, 0])
    S = P.project([0, 1], method=method)
    assert S.equals(P_.from_hrep([[-1, 0], [0, -1]], [-1, -1]))
    assert not S.is_bounded
    # a slab with a line: its shadow on an axis is the whole line
    slab = P_.from_hrep([[1, 1], [-1, -1]], [1, 1])
    S1 = slab.project([0], method=method)
    assert S1.A.shape[0] == 0 and not S1.is_bounded and not S1.is_empty
    T = P_.from_hrep([[1, 0, 0], [-1, 0, 0]], [1, 1])  # |x| <= 1, y, z free
    assert T.project([0], method=method).equals(P_.box([-1], [1]))
    assert not T.project([1, 2], method=method).is_bounded


@pytest.mark.parametrize("method", METHODS)
def test_lower_dimensional_projection(method):
    # a triangle in the plane z = x + y, projected to (x, z): a segment-free triangle
    V = np.array([[0, 0, 0], [1, 0, 1], [0, 1, 1.0]])
    P = h_only(P_.from_vrep(V))
    S = P.project([0, 2], method=method)
    assert S.equals(P_.from_vrep(V[:, [0, 2]]))
    # a segment, projected onto the plane: still a segment
    seg = h_only(P_.from_vrep([[0, 0, 0], [1, 2, 3.0]]))
    S2 = seg.project([1, 2], method=method)
    assert S2.affine_dim == 1 and S2.equals(P_.from_vrep([[0, 0], [2, 3.0]]))
    # a point
    pt = h_only(P_.point([1.0, 2.0, 3.0]))
    assert pt.project([2, 0], method=method).equals(P_.point([3.0, 1.0]))


@pytest.mark.parametrize("method", METHODS)
def test_empty_and_parallel_facets(method):
    E = P_.from_hrep([[1, 0, 0], [-1, 0, 0]], [-1, 0])  # x <= -1 and x >= 0
    assert E.project([1, 2], method=method).is_empty
    # many parallel (redundant) rows
    A = np.vstack([np.eye(3), -np.eye(3), np.eye(3), [[1, 1, 1]]])
    b = np.r_[np.ones(6), 2 * np.ones(3), 10]
    S = P_.from_hrep(A, b).project([0, 1], method=method)
    assert S.equals(P_.box([-1, -1], [1, 1]))
    assert S.A.shape[0] == 4


def test_order_of_dims_and_errors():
    B = P_.box([0, 10, 20], [1, 11, 21])
    S = B.project([2, 0], method="lp")
    assert S.equals(P_.box([20, 0], [21, 1]))
    with pytest.raises(DimensionMismatchError):
        B.project([3])
    with pytest.raises(InvalidInputError, match="repeated"):
        B.project([0, 0])
    with pytest.raises(InvalidInputError, match="method"):
        B.project([0], method="magic")


def test_fourier_motzkin_function_with_equalities():
    # x + y + z = 1, x, y, z >= 0  -> (x, y) simplex
    A = -np.eye(3)
    A2, b2, E2, e2, empty = fourier_motzkin(A, np.zeros(3), [[1, 1, 1]], [1], [0, 1])
    assert not empty
    S = P_.from_hrep(A2, b2, Aeq=E2, beq=e2)
    assert S.equals(P_.from_vrep([[0, 0], [1, 0], [0, 1.0]]))


@pytest.mark.parametrize("seed", range(6))
def test_shadow_projection_agrees_with_vertex_projection(seed):
    # the lp route to 2-D (shadow walk) vs projected vertices, on shifted hulls (origin
    # outside: phase 1), random coordinate pairs in either order, 3-6 dimensions
    rng = np.random.default_rng(100 + seed)
    n = 3 + seed % 4
    X = rng.standard_normal((8 + 4 * n, n)) + 4.0 * rng.standard_normal(n)
    P = h_only(P_.from_vrep(X))
    dims = list(rng.permutation(n)[:2])
    S = project(h_only(P), dims, method="lp")
    T = project(h_only(P), dims, method="vertex")
    assert S.equals(T) and S.equals(P_.from_vrep(X[:, dims]))
    assert S.vertices.shape[0] == len(ConvexHull(X[:, dims]).vertices)
    assert S.A.shape[0] == S.vertices.shape[0]
    assert is_minimal(S)


def test_shadow_projection_of_lower_dimensional_and_boxy_sets():
    # a 2-D polygon lying in a plane of R^4 (equality constraints in the H-data)
    rng = np.random.default_rng(9)
    Y = rng.standard_normal((12, 2))
    M = rng.standard_normal((4, 2))
    X = Y @ M.T + 1.0
    P = h_only(P_.from_vrep(X))
    assert P.affine_dim == 2
    for dims in ([0, 1], [2, 3], [3, 1]):
        S = project(h_only(P), dims, method="lp")
        assert S.equals(P_.from_vrep(X[:, dims]))
    # a box: every vertex is degenerate in the projection direction
    B = P_.box(-np.ones(5), 2 * np.ones(5))
    S = project(h_only(B), [4, 0], method="lp")
    assert S.equals(P_.box([-1, -1], [2, 2])) and S.A.shape[0] == 4


@pytest.mark.slow
def test_six_dimensional_lp_projection(rng):
    X = rng.standard_normal((40, 6))
    P = h_only(P_.from_vrep(X))
    assert P.A.shape[0] > 300
    S = project(P, [0, 1], method="lp")
    assert S.equals(P_.from_vrep(X[:, :2]))
    S3 = project(h_only(P), [1, 3, 5], method="lp")
    assert S3.equals(P_.from_vrep(X[:, [1, 3, 5]]))
