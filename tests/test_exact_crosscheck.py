"""Cross-check of float results against exact rational arithmetic (issue 10).

A tiny exact vertex enumerator for small 2-D/3-D H-polytopes: every n-subset of the
rows is solved by Fraction Gaussian elimination and the solutions satisfying all rows
exactly are kept.  The library's vertices (of the set and of H-defined operations:
intersection, Pontryagin difference by a box, preimage) must match them one to one.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest

import robustsets as rs

Q = Fraction


def solve_exact(M: list[list[Fraction]], r: list[Fraction]) -> list[Fraction] | None:
    """Solve the square system M x = r exactly; None if singular."""
    n = len(M)
    aug = [row[:] + [rhs] for row, rhs in zip(M, r, strict=True)]
    for col in range(n):
        piv = next((i for i in range(col, n) if aug[i][col] != 0), None)
        if piv is None:
            return None
        aug[col], aug[piv] = aug[piv], aug[col]
        p = aug[col][col]
        aug[col] = [v / p for v in aug[col]]
        for i in range(n):
            if i != col and aug[i][col] != 0:
                f = aug[i][col]
                aug[i] = [a - f * c for a, c in zip(aug[i], aug[col], strict=True)]
    return [aug[i][n] for i in range(n)]


def exact_vertices(A: list[list[Fraction]], b: list[Fraction]) -> list[tuple[Fraction, ...]]:
    """All vertices of {x : A x <= b} (exact; assumes a bounded polytope)."""
    n = len(A[0])
    out: set[tuple[Fraction, ...]] = set()
    for rows in itertools.combinations(range(len(A)), n):
        x = solve_exact([A[i] for i in rows], [b[i] for i in rows])
        if x is None:
            continue
        if all(sum(a * v for a, v in zip(A[i], x, strict=True)) <= b[i] for i in range(len(A))):
            out.add(tuple(x))
    return sorted(out)


def to_q(M: np.ndarray) -> list:
    """Exact Fractions of float data (every float is a dyadic rational)."""
    if M.ndim == 1:
        return [Q(float(v)) for v in M]
    return [[Q(float(v)) for v in row] for row in M]


def assert_same_vertices(P: rs.Polytope, exact: list[tuple[Fraction, ...]],
                         rtol: float = 1e-9) -> None:
    V = P.vertices
    E = np.array([[float(v) for v in p] for p in exact])
    assert V.shape == E.shape, f"{V.shape[0]} float vertices, {E.shape[0]} exact ones"
    scale = max(1.0, float(np.abs(E).max()))
    d = np.linalg.norm(V[:, None, :] - E[None, :, :], axis=2)
    assert d.min(axis=1).max() <= rtol * scale
    assert d.min(axis=0).max() <= rtol * scale


def random_hrep(rng: np.random.Generator, n: int, m: int, integer: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
    """m random rows plus a bounding box, b > 0 so that 0 is interior."""
    if integer:
        A = rng.integers(-5, 6, size=(m, n)).astype(float)
        b = rng.integers(1, 10, size=m).astype(float)
    else:
        A = rng.standard_normal((m, n))
        b = rng.uniform(0.5, 2.0, m)
    keep = np.any(A != 0, axis=1)
    A, b = A[keep], b[keep]
    A = np.vstack([A, np.eye(n), -np.eye(n)])
    b = np.concatenate([b, np.full(2 * n, 20.0)])
    return A, b


@pytest.mark.parametrize("n,m,seed,integer", [
    (2, 6, 0, True), (2, 9, 1, True), (2, 7, 2, False), (3, 6, 3, True),
    (3, 8, 4, False), (3, 5, 5, True),
])
def test_vertices_match_exact_enumeration(n: int, m: int, seed: int, integer: bool) -> None:
    A, b = random_hrep(np.random.default_rng(seed), n, m, integer)
    assert_same_vertices(rs.Polytope.from_hrep(A, b), exact_vertices(to_q(A), to_q(b)))


def test_degenerate_vertices_match() -> None:
    """A square pyramid: four facets through the apex (a degenerate vertex in 3-D),
    plus duplicated and redundant rows."""
    A = np.array([[1, 0, 1], [-1, 0, 1], [0, 1, 1], [0, -1, 1], [0, 0, -1],
                  [1, 0, 1], [2, 0, 2], [0, 0, 1]], float)
    b = np.array([1, 1, 1, 1, 0, 1, 2, 5], float)
    exact = exact_vertices(to_q(A), to_q(b))
    assert len(exact) == 5
    assert_same_vertices(rs.Polytope.from_hrep(A, b), exact)


@pytest.mark.parametrize("seed", [10, 11, 12])
def test_intersection_matches_exact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    A1, b1 = random_hrep(rng, 2, 5)
    A2, b2 = random_hrep(rng, 2, 5)
    b2 = b2 * 0.5
    P = rs.Polytope.from_hrep(A1, b1) & rs.Polytope.from_hrep(A2, b2)
    exact = exact_vertices(to_q(np.vstack([A1, A2])), to_q(np.concatenate([b1, b2])))
    assert_same_vertices(P, exact)


@pytest.mark.parametrize("seed", [20, 21])
def test_pontryagin_difference_matches_exact(seed: int) -> None:
    """P ⊖ W = {x : a_i x <= b_i − h_W(a_i)}, with h_W from W's vertices exactly."""
    rng = np.random.default_rng(seed)
    A, b = random_hrep(rng, 2, 6)
    lo, hi = np.array([-0.25, -0.5]), np.array([0.5, 0.25])
    W = rs.Polytope.box(lo, hi)
    Wv = [(Q(x), Q(y)) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]
    Aq, bq = to_q(A), to_q(b)
    shrunk = [bi - max(a[0] * w[0] + a[1] * w[1] for w in Wv) for a, bi in zip(Aq, bq,
                                                                             strict=True)]
    assert_same_vertices(rs.Polytope.from_hrep(A, b) - W, exact_vertices(Aq, shrunk))


def test_preimage_matches_exact() -> None:
    """{x : M x + c ∈ P} = {x : A M x <= b − A c} for an integer M."""
    rng = np.random.default_rng(30)
    A, b = random_hrep(rng, 3, 5)
    M = np.array([[1, 1, 0], [0, 2, -1], [1, 0, 3]], float)
    c = np.array([0.5, -0.25, 0.125])
    Aq, bq, Mq, cq = to_q(A), to_q(b), to_q(M), to_q(c)
    AM = [[sum(a[k] * Mq[k][j] for k in range(3)) for j in range(3)] for a in Aq]
    rhs = [bi - sum(a[k] * cq[k] for k in range(3)) for a, bi in zip(Aq, bq, strict=True)]
    assert_same_vertices(rs.Polytope.from_hrep(A, b).preimage(M, c), exact_vertices(AM, rhs))


def test_exact_volume_of_a_polygon() -> None:
    """Shoelace formula in Fractions on the exact vertices (sorted by angle)."""
    A, b = random_hrep(np.random.default_rng(40), 2, 8)
    ex = exact_vertices(to_q(A), to_q(b))
    cx = sum(p[0] for p in ex) / len(ex)
    cy = sum(p[1] for p in ex) / len(ex)
    ring = sorted(ex, key=lambda p: np.arctan2(float(p[1] - cy), float(p[0] - cx)))
    area = abs(sum(p[0] * q[1] - q[0] * p[1]
                   for p, q in zip(ring, ring[1:] + ring[:1], strict=True))) / 2
    assert rs.Polytope.from_hrep(A, b).volume() == pytest.approx(float(area), rel=1e-12)
