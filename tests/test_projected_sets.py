"""Tests of ProjectedPolytope (the implicit projection) and the implicit N-step / pre-sets.

Every query of the implicit set is compared with an independent computation: the
explicit projection by the vertex route and by Fourier–Motzkin, brute force over the
vertices of the lifted set, points sampled in the lifted set, closed-form support
functions of linear images of boxes, and the explicit N-step sets of reach.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import robustsets as rs
from robustsets.errors import (
    DimensionMismatchError,
    EmptySetError,
    FileFormatError,
    InvalidInputError,
    UnboundedSetError,
)

A2 = np.array([[1.0, 1.0], [0.0, 1.0]])       # double integrator
B2 = np.array([[0.5], [1.0]])
X2 = rs.Polytope.box([-5.0, -2.0], [5.0, 2.0])
U2 = rs.Polytope.box([-1.0], [1.0])
W2 = rs.Polytope.box([-0.1, -0.1], [0.1, 0.1])

# a 3-state plant (sampled triple integrator, dt = 0.2) and its constraints
_dt = 0.2
A3 = np.array([[1.0, _dt, _dt ** 2 / 2], [0.0, 1.0, _dt], [0.0, 0.0, 1.0]])
B3 = np.array([[_dt ** 3 / 6], [_dt ** 2 / 2], [_dt]])
X3 = rs.Polytope.box(-np.array([4.0, 2.0, 1.0]), np.array([4.0, 2.0, 1.0]))
U3 = rs.Polytope.box([-1.0], [1.0])
W3 = rs.Zonotope.from_box(-0.01 * np.ones(3), 0.01 * np.ones(3))
T3 = rs.Polytope.box(-0.5 * np.ones(3), 0.5 * np.ones(3))


def _random_lifted(seed: int) -> tuple[rs.Polytope, np.ndarray, list[int]]:
    """A random full-dimensional polytope in R^N by inequalities only, its vertices, and
    a random list of kept coordinates (1 to N − 1 of them, in random order)."""
    rng = np.random.default_rng(seed)
    N = int(rng.integers(3, 5))
    V = rng.normal(size=(int(rng.integers(N + 2, 12)), N))
    Pv = rs.Polytope.from_vrep(V)
    A, b = Pv.A, Pv.b
    # a few redundant rows, shifted outwards, so the stored rows are not minimal
    extra = rng.normal(size=(3, N))
    A = np.vstack([A, extra])
    b = np.r_[b, np.max(V @ extra.T, axis=0) + 0.5]
    k = int(rng.integers(1, N))
    keep = [int(i) for i in rng.permutation(N)[:k]]
    return rs.Polytope.from_hrep(A, b), Pv.vertices, keep


def _scaled_violation(P: rs.Polytope, X: np.ndarray) -> np.ndarray:
    """``max_i (a_i·x − b_i) / max(1, |b_i|)`` on P's minimal unit rows (explicit set)."""
    A, b = P.A, P.b
    if P.Aeq.shape[0]:
        A = np.vstack([A, P.Aeq, -P.Aeq])
        b = np.r_[b, P.beq, -P.beq]
    return np.max((X @ A.T - b) / np.maximum(1.0, np.abs(b)), axis=1)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000))
def test_queries_agree_with_explicit_projections(seed):
    L, VL, keep = _random_lifted(seed)
    S = rs.ProjectedPolytope(L, keep)
    assert isinstance(S, rs.ConvexSet)
    assert S.dim == len(keep) and S.keep == tuple(keep)
    P_vert = L.project(keep, method="vertex")
    P_fm = L.project(keep, method="fourier-motzkin")
    rng = np.random.default_rng(seed + 1)
    D = rng.normal(size=(30, len(keep)))
    brute = np.max(D @ VL[:, keep].T, axis=1)          # over the vertices of L
    h = S.support(D)
    assert np.allclose(h, brute, atol=1e-7)
    assert np.allclose(h, P_vert.support(D), atol=1e-7)
    assert np.allclose(h, P_fm.support(D), atol=1e-7)
    assert np.isclose(S.support(D[0]), brute[0], atol=1e-7)
    lo, hi = S.bounding_box()
    lo_v, hi_v = P_vert.bounding_box()
    assert np.allclose(lo, lo_v, atol=1e-7) and np.allclose(hi, hi_v, atol=1e-7)
    # points of L project into S
    lam = rng.dirichlet(np.ones(VL.shape[0]), size=40)
    inside = (lam @ VL)[:, keep]
    assert np.all(S.contains(inside))
    # sampled points: those clearly outside the explicit projection are rejected, those
    # clearly inside accepted (FM's inequalities as the reference)
    Y = rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo), size=(60, len(keep)))
    v = _scaled_violation(P_fm, Y)
    got = S.contains(Y)
    assert np.all(~got[v > 1e-6])
    assert np.all(got[v < -1e-6])
    assert bool(P_fm.contains(S.interior_point()))
    assert S.to_polytope().equals(P_vert)


def test_linear_image_of_a_box_through_equalities():
    """S = {M x : x ∈ [−1, 1]^3} as the projection of {(x, y) : y = M x, |x| <= 1}:
    its support function is ‖Mᵀ d‖_1 and its points are those of the zonotope (0, M)."""
    rng = np.random.default_rng(4)
    M = rng.normal(size=(2, 3))
    L = rs.Polytope.from_hrep(np.hstack([np.vstack([np.eye(3), -np.eye(3)]), np.zeros((6, 2))]),
                              np.ones(6), Aeq=np.hstack([M, -np.eye(2)]), beq=np.zeros(2))
    S = rs.ProjectedPolytope(L, [3, 4])
    D = rng.normal(size=(40, 2))
    assert np.allclose(S.support(D), np.abs(D @ M).sum(axis=1), atol=1e-8)
    Z = rs.Zonotope(np.zeros(2), M)
    Y = rng.uniform(-3, 3, size=(200, 2))
    assert np.array_equal(S.contains(Y), Z.contains(Y))


def test_intersection_and_preimage_stay_implicit_and_exact():
    seed = next(s for s in range(100) if len(_random_lifted(s)[2]) == 2)
    L, _, keep = _random_lifted(seed)
    S = rs.ProjectedPolytope(L, keep)
    P = S.to_polytope()
    c = S.interior_point()
    Q = rs.Polytope.box(c - 0.3, c + 0.3)
    rng = np.random.default_rng(3)
    D = rng.normal(size=(30, 2))
    for R in (S & Q, Q & S, S.intersect(Q)):
        assert isinstance(R, rs.ProjectedPolytope)
        assert np.allclose(R.support(D), (P & Q).support(D), atol=1e-7)
    S2 = S.preimage(np.eye(2), c)  # {x : x + c ∈ S} = S − c
    R2 = S & S2
    assert np.allclose(R2.support(D), (P & (P - c)).support(D), atol=1e-7)
    M = np.array([[1.0, 0.5], [-0.2, 1.5]])
    Pre = S.preimage(M, c)
    assert np.allclose(Pre.support(D), P.preimage(M, c).support(D), atol=1e-7)
    assert S <= P and not S <= Q


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_support_is_sublinear(seed):
    """h_S(a d) = a h_S(d) for a >= 0 and h_S(d1 + d2) <= h_S(d1) + h_S(d2)."""
    L, _, keep = _random_lifted(seed)
    S = rs.ProjectedPolytope(L, keep)
    rng = np.random.default_rng(seed)
    d1, d2 = rng.normal(size=(2, len(keep)))
    a = float(rng.uniform(0.1, 10.0))
    assert np.isclose(S.support(a * d1), a * S.support(d1), rtol=1e-9, atol=1e-9)
    assert S.support(d1 + d2) <= S.support(d1) + S.support(d2) + 1e-9


def test_pontryagin_difference_by_an_implicit_set():
    """X ⊖ S needs only h_S: the implicit set gives the explicit set's difference."""
    K = rs.n_step_controllable_set(A3, B3, X3, U3, T3, 2, W3, method="lifted",
                                   representation="implicit")
    big = rs.Polytope.box(-10.0 * np.ones(3), 10.0 * np.ones(3))
    tight = rs.Tolerance(equality=1e-7)
    assert (big - K).equals(big - K.to_polytope(), tolerance=tight)


def test_empty_and_unbounded_sets():
    E = rs.ProjectedPolytope(rs.Polytope.empty(3), [0, 2])
    assert E.is_empty and E.support([1.0, 0.0]) == -np.inf
    assert not E.contains([0.0, 0.0]) and E.to_polytope().is_empty
    with pytest.raises(EmptySetError):
        E.bounding_box()
    with pytest.raises(EmptySetError):
        E.interior_point()
    # a slab {|x| <= 1, y + z <= 1}: unbounded in y after eliminating z
    L = rs.Polytope.from_hrep(np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 1]]), np.ones(3))
    S = rs.ProjectedPolytope(L, [0, 1])
    assert np.array_equal(S.support(np.array([[1.0, 0], [0, 1], [0, -1]])), [1.0, np.inf, np.inf])
    assert not S.is_bounded
    assert S.contains([0.5, 1e3])
    with pytest.raises(UnboundedSetError):
        S.support_vector([0.0, 1.0])


def _compare(Ki: rs.ProjectedPolytope, Ke: rs.Polytope, seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = Ke.dim
    D = rng.normal(size=(40, n))
    assert np.allclose(Ki.support(D), Ke.support(D), atol=1e-7)
    lo, hi = Ke.bounding_box()
    Y = rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo), size=(150, n))
    v = _scaled_violation(Ke, Y)
    got = Ki.contains(Y)
    assert np.all(~got[v > 1e-6]) and np.all(got[v < -1e-6])
    assert np.all(Ki.contains(Ke.vertices))
    # boundary points: the support vectors of the implicit set lie on the explicit one's
    # boundary, and are accepted by both
    Sv = np.atleast_2d(Ki.support_vector(D))
    assert np.all(Ki.contains(Sv))
    assert np.all(Ke.contains(Sv, tolerance=rs.Tolerance(feasibility=1e-7)))
    assert np.allclose(np.sum(D * Sv, axis=1), Ke.support(D), atol=1e-7)


@pytest.mark.parametrize("method,W", [("lifted", W2), ("lifted", None), ("recursive", None)])
def test_n_step_implicit_matches_explicit_n2(method, W):
    T = rs.Polytope.box([-1.0, -1.0], [1.0, 1.0])
    for N in (1, 3):
        Ke = rs.n_step_controllable_set(A2, B2, X2, U2, T, N, W, method=method,
                                        stop_early=False)
        Ki, res = rs.n_step_controllable_set(A2, B2, X2, U2, T, N, W, method=method,
                                             representation="implicit",
                                             return_diagnostics=True)
        assert isinstance(Ki, rs.ProjectedPolytope) and res.set is Ki
        assert Ki.lifted_dim == 2 + N * 1
        _compare(Ki, Ke, N)
        assert Ki.to_polytope().equals(Ke, tolerance=rs.Tolerance(equality=1e-6))


@pytest.mark.parametrize("method,W", [("lifted", W3), ("recursive", None)])
def test_n_step_implicit_matches_explicit_n3(method, W):
    N = 2
    Ke = rs.n_step_controllable_set(A3, B3, X3, U3, T3, N, W, method=method, stop_early=False)
    Ki = rs.n_step_controllable_set(A3, B3, X3, U3, T3, N, W, method=method,
                                    representation="implicit")
    assert isinstance(Ki, rs.ProjectedPolytope)
    _compare(Ki, Ke, 11)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000), st.integers(1, 3), st.booleans())
def test_random_planar_systems_implicit_vs_explicit(seed, N, robust):
    """Random 2-state systems: the implicit open-loop set (with or without W) and the
    implicit nominal recursion agree with the explicit projections."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(2, 2))
    A = 1.1 * A / max(1.0, float(np.max(np.abs(np.linalg.eigvals(A)))))
    B = rng.normal(size=(2, 1))
    X = rs.Polytope.box(-rng.uniform(2, 4, 2), rng.uniform(2, 4, 2))
    U = rs.Polytope.box([-1.0], [1.0])
    T = rs.Polytope.box(-rng.uniform(0.5, 1, 2), rng.uniform(0.5, 1, 2))
    W = rs.Zonotope.from_box(-0.02 * np.ones(2), 0.02 * np.ones(2)) if robust else None
    D = rng.normal(size=(20, 2))
    cases = [("lifted", W)] + ([("recursive", None)] if not robust else [])
    for method, Wm in cases:
        Ke = rs.n_step_controllable_set(A, B, X, U, T, N, Wm, method=method,
                                        stop_early=False)
        Ki = rs.n_step_controllable_set(A, B, X, U, T, N, Wm, method=method,
                                        representation="implicit")
        assert Ki.is_empty == Ke.is_empty
        if not Ke.is_empty:
            assert np.allclose(Ki.support(D), Ke.support(D), atol=1e-7)


def test_recursive_implicit_equals_lifted_without_disturbance():
    """Two different lifted polyhedra (nested recursion, open-loop stack) of one set."""
    Kr, res = rs.n_step_controllable_set(A3, B3, X3, U3, T3, 4, representation="implicit",
                                         return_diagnostics=True)
    Kl = rs.n_step_controllable_set(A3, B3, X3, U3, T3, 4, method="lifted",
                                    representation="implicit")
    D = np.random.default_rng(5).normal(size=(40, 3))
    assert np.allclose(Kr.support(D), Kl.support(D), atol=1e-7)
    assert res.iterations == 4 and res.status == "steps" and not res.converged
    assert len(res.sets) == 5 and isinstance(res.sets[0], rs.Polytope)
    # the open-loop robust set lies inside the nominal one
    Kw = rs.n_step_controllable_set(A3, B3, X3, U3, T3, 4, W3, method="lifted",
                                    representation="implicit")
    assert np.all(Kw.support(D) <= Kl.support(D) + 1e-9)


def test_zero_steps_pickling_and_from_rows():
    import pickle
    for method in ("recursive", "lifted"):
        K0 = rs.n_step_controllable_set(A2, B2, X2, U2, W2, 0, method=method,
                                        representation="implicit")
        assert isinstance(K0, rs.ProjectedPolytope) and K0.lifted_dim == 2
        assert K0.to_polytope().equals(W2)
    K = rs.n_step_controllable_set(A3, B3, X3, U3, T3, 2, W3, method="lifted",
                                   representation="implicit")
    x = K.interior_point()
    assert K.contains(x)  # builds the membership LP, which pickling must leave out
    K2 = pickle.loads(pickle.dumps(K))
    assert K2.contains(x) and K2.keep == K.keep
    # from_rows: {x : ∃z, F x + G z <= g}, and with no z at all
    F = np.vstack([np.eye(2), -np.eye(2)])
    S = rs.ProjectedPolytope.from_rows(F, np.zeros((4, 0)), np.ones(4))
    assert S.lifted_dim == 2 and S.to_polytope().equals(rs.Polytope.box([-1, -1], [1, 1]))
    # {x : ∃z, |x_i − z| <= 1, |z| <= 1}: the box [−2, 2]² cut by |x1 − x2| <= 2
    S = rs.ProjectedPolytope.from_rows(np.vstack([F, np.zeros((2, 2))]),
                                       np.r_[-np.ones(2), np.ones(2), 1.0, -1.0][:, None],
                                       np.ones(6))
    assert np.allclose(S.support(np.array([[1.0, 0], [1, 1], [1, -1]])), [2.0, 4.0, 2.0])
    with pytest.raises(DimensionMismatchError):
        rs.ProjectedPolytope.from_rows(F, np.zeros((3, 1)), np.ones(4))


def test_implicit_recursion_stops_when_empty():
    T = rs.Polytope.box([6.0, -0.1], [7.0, 0.1])   # outside X: K_0 = ∅
    K, res = rs.n_step_controllable_set(A2, B2, X2, U2, T, 3, representation="implicit",
                                        return_diagnostics=True)
    assert K.is_empty and res.status == "empty"


def test_pre_set_implicit():
    S = rs.Polytope.box([-1.0, -1.0], [1.0, 1.0])
    for W in (None, W2):
        Pe = rs.pre_set(S, A2, B2, U2, W)
        Pi = rs.pre_set(S, A2, B2, U2, W, representation="implicit")
        assert isinstance(Pi, rs.ProjectedPolytope)
        _compare(Pi, Pe, 2)
    # autonomous: a preimage, with no auxiliary variable
    Pa = rs.pre_set(S, A2, W=W2, representation="implicit")
    assert Pa.lifted_dim == 2
    _compare(Pa, rs.pre_set(S, A2, W=W2), 3)
    # Pre of an implicit set (no disturbance) against Pre of its explicit projection
    K1 = rs.pre_set(S, A2, B2, U2, representation="implicit") & X2
    K2e = X2 & rs.pre_set(K1.to_polytope(), A2, B2, U2)
    K2i = rs.pre_set(K1, A2, B2, U2, representation="implicit") & X2
    _compare(K2i, K2e, 4)
    assert rs.pre_set(K1, A2, B2, U2).equals(rs.pre_set(K1.to_polytope(), A2, B2, U2))
    assert rs.pre_set(rs.Polytope.empty(2), A2, B2, U2, representation="implicit").is_empty


def test_auto_rule():
    T = rs.Polytope.box([-1.0, -1.0], [1.0, 1.0])
    assert isinstance(rs.n_step_controllable_set(A2, B2, X2, U2, T, 2, W2, method="lifted",
                                                 representation="auto"), rs.Polytope)
    assert isinstance(rs.n_step_controllable_set(A3, B3, X3, U3, T3, 2, W3, method="lifted",
                                                 representation="auto"),
                      rs.ProjectedPolytope)
    assert isinstance(rs.n_step_controllable_set(A3, B3, X3, U3, T3, 1, W3,
                                                 representation="auto"), rs.Polytope)
    assert isinstance(rs.pre_set(T3, A3, B3, U3, W3, representation="auto"),
                      rs.ProjectedPolytope)
    assert isinstance(rs.pre_set(T, A2, B2, U2, W2, representation="auto"), rs.Polytope)


def test_io_round_trip(tmp_path):
    K = rs.n_step_controllable_set(A3, B3, X3, U3, T3, 2, W3, method="lifted",
                                   representation="implicit")
    d = K.to_dict()
    assert d["type"] == "ProjectedPolytope" and rs.io.to_dict(K) == d
    K2 = rs.ProjectedPolytope.from_dict(d)
    path = tmp_path / "k.json"
    rs.save(K, path)
    K3 = rs.load(path)
    assert isinstance(K3, rs.ProjectedPolytope)
    D = np.random.default_rng(0).normal(size=(10, 3))
    for other in (K2, K3):
        assert other.keep == K.keep
        assert np.array_equal(other.support(D), K.support(D))
    with pytest.raises(FileFormatError, match="keep"):
        rs.ProjectedPolytope.from_dict({**d, "keep": [0, 1]})
    with pytest.raises(FileFormatError, match="keep"):
        rs.ProjectedPolytope.from_dict({**d, "keep": [0, 1, 9]})
    with pytest.raises(FileFormatError, match="lifted"):
        rs.ProjectedPolytope.from_dict({k: v for k, v in d.items() if k != "lifted"})
    with pytest.raises(FileFormatError, match="schema_version"):
        rs.ProjectedPolytope.from_dict({**d, "schema_version": 7})


def test_plot_2d():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    K = rs.n_step_controllable_set(A2, B2, X2, U2, X2, 2, W2, method="lifted",
                                   representation="implicit")
    fig, ax = plt.subplots()
    assert K.plot(ax=ax, color="C1")
    plt.close(fig)
    K4 = rs.ProjectedPolytope(rs.Polytope.box(-np.ones(5), np.ones(5)), [0, 1, 2, 3])
    with pytest.raises(InvalidInputError, match="dimension 4"):
        K4.plot()


def test_bad_input():
    L = rs.Polytope.box(-np.ones(3), np.ones(3))
    with pytest.raises(DimensionMismatchError, match="keep must lie in 0..2"):
        rs.ProjectedPolytope(L, [0, 3])
    with pytest.raises(InvalidInputError, match="repeated"):
        rs.ProjectedPolytope(L, [1, 1])
    with pytest.raises(InvalidInputError, match="empty"):
        rs.ProjectedPolytope(L, [])
    with pytest.raises(InvalidInputError, match="integer"):
        rs.ProjectedPolytope(L, [0.5])
    with pytest.raises(InvalidInputError, match="sequence"):
        rs.ProjectedPolytope(L, 3)
    with pytest.raises(InvalidInputError, match="lifted must be a Polytope"):
        rs.ProjectedPolytope(np.eye(3), [0])
    S = rs.ProjectedPolytope(L, [0, 2])
    with pytest.raises(DimensionMismatchError):
        S.support([1.0, 0.0, 0.0])
    with pytest.raises(DimensionMismatchError):
        S.contains(np.zeros((4, 3)))
    with pytest.raises(DimensionMismatchError):
        S & rs.Polytope.box(-np.ones(3), np.ones(3))
    with pytest.raises(InvalidInputError, match="other must be"):
        S.intersect(rs.Zonotope.from_box(-np.ones(2), np.ones(2)))
    with pytest.raises(DimensionMismatchError):
        S.preimage(np.eye(3))
    with pytest.raises(InvalidInputError, match="representation"):
        rs.n_step_controllable_set(A2, B2, X2, U2, X2, 2, representation="lazy")
    with pytest.raises(InvalidInputError, match="representation"):
        rs.pre_set(X2, A2, B2, U2, representation="lazy")
    with pytest.raises(InvalidInputError, match="closed-loop robust recursion"):
        rs.n_step_controllable_set(A2, B2, X2, U2, X2, 2, W2, representation="implicit")
    K = rs.pre_set(X2, A2, B2, U2, representation="implicit")
    with pytest.raises(InvalidInputError, match="S is implicit"):
        rs.pre_set(K, A2, B2, U2, W2)
    with pytest.raises(DimensionMismatchError):
        rs.pre_set(K, A3, B3, U3)
    with pytest.raises(TypeError):
        _ = S & "x"
