"""Bring-your-own set: a user-defined ellipsoid and box, known only by their closed-form
support functions, drive the controllers' tightening, max_rpi, pre_set and rpi_template
through the ``rs.ConvexSet`` protocol.

Each result is compared with an independent computation: the closed form
``h(d) = d·c + ‖Lᵀd‖₂`` summed by hand, the Polytope route on the same box, scipy's
``linprog`` on the rows of the resulting sets, and closed loops with disturbances sampled
in the ellipsoid (uniformly and on its boundary against the most active constraint).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

import robustsets as rs
from cases.chain_of_masses import chain_of_masses
from controllers import OptimizationFreeController, RobustMPC, TubeMPC, simulate
from controllers.robust import LinearPlant, UniformInW
from controllers.robust.constraints import tightening_offsets
from controllers.robust.disturbances import sample_uniform
from robustsets._set_protocol import LinearImage, check_convex_set
from robustsets.errors import (
    DimensionMismatchError,
    DisturbanceOutOfBoundsError,
    EmptySetError,
    InvalidInputError,
    UnboundedSetError,
)

STEPS = 300


# ------------------------------------------------------------------ the user's types
class Ellipsoid:
    """``{c + L u : ‖u‖₂ <= 1}`` with an invertible L (defined here, not in the library)."""

    def __init__(self, c: Any, L: Any):
        self.c = np.asarray(c, dtype=float)
        self.L = np.asarray(L, dtype=float)

    @property
    def dim(self) -> int:
        return int(self.c.size)

    def support(self, d: Any) -> float | np.ndarray:
        D = np.asarray(d, dtype=float)
        if D.ndim == 1:
            return float(D @ self.c + np.linalg.norm(self.L.T @ D))
        return D @ self.c + np.linalg.norm(D @ self.L, axis=1)

    def contains(self, x: Any) -> bool | np.ndarray:
        X = np.atleast_2d(np.asarray(x, dtype=float))
        U = np.linalg.solve(self.L, (X - self.c).T).T
        inside = np.linalg.norm(U, axis=1) <= 1 + 1e-9
        return bool(inside[0]) if np.ndim(x) == 1 else inside

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        r = np.linalg.norm(self.L, axis=1)
        return self.c - r, self.c + r

    def plot(self, ax: Any = None, **style: Any) -> Any:
        import matplotlib.pyplot as plt
        ax = ax or plt.gca()
        t = np.linspace(0, 2 * np.pi, 200)
        P = self.c[:2, None] + self.L[:2, :2] @ np.vstack([np.cos(t), np.sin(t)])
        return ax.plot(P[0], P[1], **style)

    def to_dict(self) -> dict:
        return {"type": "ellipsoid", "c": self.c.tolist(), "L": self.L.tolist()}

    def sample(self, count: int, rng: np.random.Generator, boundary: bool = False
               ) -> np.ndarray:
        g = rng.normal(size=(count, self.dim))
        g /= np.linalg.norm(g, axis=1, keepdims=True)
        if not boundary:
            g *= rng.uniform(size=(count, 1)) ** (1.0 / self.dim)
        return self.c + g @ self.L.T

    def maximizer(self, a: np.ndarray) -> np.ndarray:
        v = self.L.T @ a
        return self.c + self.L @ (v / np.linalg.norm(v))


class Box:
    """``{x : lo <= x <= hi}`` by its closed-form support ``d·mid + |d|·half``."""

    def __init__(self, lo: Any, hi: Any):
        self.lo, self.hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)

    @property
    def dim(self) -> int:
        return int(self.lo.size)

    def support(self, d: Any) -> float | np.ndarray:
        D = np.asarray(d, dtype=float)
        mid, half = (self.lo + self.hi) / 2, (self.hi - self.lo) / 2
        out = D @ mid + np.abs(D) @ half
        return float(out) if D.ndim == 1 else out

    def contains(self, x: Any) -> bool | np.ndarray:
        X = np.atleast_2d(np.asarray(x, dtype=float))
        inside = np.all((X >= self.lo) & (X <= self.hi), axis=1)
        return bool(inside[0]) if np.ndim(x) == 1 else inside

    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lo.copy(), self.hi.copy()

    def plot(self, ax: Any = None, **style: Any) -> Any:
        return rs.Polytope.box(self.lo, self.hi).plot(ax=ax, **style)

    def to_dict(self) -> dict:
        return rs.Polytope.box(self.lo, self.hi).to_dict()


def _chain_ellipsoid(n: int = 4, size: float = 0.01) -> Ellipsoid:
    """A tilted ellipsoid inside the chain's box of half-width ``size``."""
    rng = np.random.default_rng(1)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    L = size * Q @ np.diag(np.linspace(1.0, 0.4, n)) @ Q.T
    return Ellipsoid(np.zeros(n), L)


def _lp_support(H: np.ndarray, h: np.ndarray, d: np.ndarray) -> float:
    """max d·x over {H x <= h} by scipy's HiGHS (independent of robustsets.lp)."""
    res = linprog(-d, A_ub=H, b_ub=h, bounds=[(None, None)] * H.shape[1], method="highs")
    assert res.status == 0, res.message
    return float(-res.fun)


def _hand_offsets(rows: np.ndarray, AK: np.ndarray, E: Ellipsoid, N: int) -> np.ndarray:
    """Σ_{j<i} h_E((A_K^j)ᵀ a_r) from the closed form, one row and one power at a time."""
    off = np.zeros((N + 1, rows.shape[0]))
    for i in range(1, N + 1):
        for r, a in enumerate(rows):
            total = 0.0
            for j in range(i):
                d = np.linalg.matrix_power(AK, j).T @ a
                total += float(d @ E.c) + float(np.sqrt(np.sum((E.L.T @ d) ** 2)))
            off[i, r] = total
    return off


# ------------------------------------------------------------------ protocol checks
def test_user_types_follow_the_protocol():
    E = _chain_ellipsoid()
    assert isinstance(E, rs.ConvexSet) and isinstance(Box([0], [1]), rs.ConvexSet)
    assert check_convex_set("op", "W", E, 4) is E
    lo, up = E.bounding_box()
    np.testing.assert_allclose(up, E.support(np.eye(4)))
    np.testing.assert_allclose(lo, -E.support(-np.eye(4)))


class _Broken(Ellipsoid):
    def __init__(self, values: Any, is_empty: Any = None):
        super().__init__(np.zeros(2), np.eye(2))
        self._values = values
        if is_empty is not None:
            self.is_empty = is_empty

    def support(self, d: Any) -> Any:
        return self._values


class _Unbounded4(Ellipsoid):
    """A half-space-like set in R^4: support +inf in e_1."""

    def __init__(self):
        super().__init__(np.zeros(4), np.eye(4))

    def support(self, d: Any) -> Any:
        D = np.atleast_2d(np.asarray(d, dtype=float))
        return np.where(D[:, 0] > 0, np.inf, np.linalg.norm(D, axis=1))


@pytest.mark.parametrize("W, exc, match", [
    (object(), InvalidInputError, "ConvexSet members"),
    (np.zeros(2), InvalidInputError, "ConvexSet members"),
    (_Broken(np.r_[1.0, np.inf, 1.0, 1.0]), UnboundedSetError, "bounded"),
    (_Broken(np.r_[1.0, -np.inf, 1.0, 1.0]), EmptySetError, "empty"),
    (_Broken(np.r_[-1.0, 1.0, -1.0, 1.0]), EmptySetError, "empty"),   # lo = 1 > up = -1
    (_Broken(np.r_[1.0, 1.0, 1.0, 1.0], is_empty=True), EmptySetError, "empty"),
    (_Broken(np.r_[1.0, np.nan, 1.0, 1.0]), InvalidInputError, "NaN"),
    (_Broken(np.ones(3)), InvalidInputError, "shape"),
    (_Broken("abc"), InvalidInputError, "real values"),
])
def test_protocol_validation_names_the_problem(W, exc, match):
    with pytest.raises(exc, match=match):
        check_convex_set("max_rpi", "W", W, 2)


def test_protocol_validation_dimension_and_empty_allowed():
    with pytest.raises(DimensionMismatchError, match="dimension n = 3"):
        check_convex_set(None, "W", _chain_ellipsoid(2), 3)
    empty = _Broken(np.full(4, -np.inf))
    assert check_convex_set(None, "S", empty, 2, nonempty=False) is empty


def test_linear_image_support_contains_and_box():
    E = _chain_ellipsoid(3)
    M = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, -1.0], [0.5, 0.0, 2.0]])
    img = LinearImage(E, M)
    assert isinstance(img, rs.ConvexSet) and img.dim == 3
    image_of_ellipsoid = Ellipsoid(M @ E.c, M @ E.L)     # M E is again an ellipsoid
    D = np.random.default_rng(2).normal(size=(20, 3))
    np.testing.assert_allclose(img.support(D), image_of_ellipsoid.support(D), rtol=1e-12)
    assert img.support(D[0]) == pytest.approx(image_of_ellipsoid.support(D[0]))
    pts = image_of_ellipsoid.sample(50, np.random.default_rng(3))
    assert np.all(img.contains(pts))
    far = M @ E.maximizer(np.ones(3)) * 1.05
    assert not img.contains(far)
    lo, up = img.bounding_box()
    np.testing.assert_allclose((lo, up), image_of_ellipsoid.bounding_box(), rtol=1e-12)
    wide = LinearImage(E, M[:2])      # 2 × 3: not of full column rank
    with pytest.raises(InvalidInputError, match="full column rank"):
        wide.contains(np.zeros(2))
    for call in (img.plot, img.to_dict):
        with pytest.raises(InvalidInputError):
            call()


# ---------------------------------------------------------- tightening of controllers
@pytest.fixture(scope="module")
def chain4():
    return chain_of_masses(4)


def test_ofc_and_robust_mpc_tightening_with_ellipsoid_equals_closed_form(chain4):
    c, E, N = chain4, _chain_ellipsoid(), 6
    ofc = OptimizationFreeController(c.A, c.B, c.K, E, c.Omega, N=N, on_violation="ignore")
    mpc = RobustMPC(c.A, c.B, c.K, E, c.Omega, N=N, solver="osqp-direct")
    hand = _hand_offsets(ofc.design.GK, c.A_K, E, N)
    np.testing.assert_allclose(ofc.offsets, hand, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(mpc.design.offsets, hand, rtol=1e-10, atol=1e-14)
    # the terminal set satisfies (4.9) with h_{A_K^N E} from the closed form, by scipy LPs
    F, f = ofc.terminal_set.hrep()[:2]
    ANK = np.linalg.matrix_power(c.A_K, N)
    for j in range(F.shape[0]):
        lhs = _lp_support(F, f, c.A_K.T @ F[j]) + E.support(ANK.T @ F[j])
        assert lhs <= f[j] + 1e-7


def test_box_as_user_type_gives_the_polytope_tightening(chain4):
    c, N = chain4, 6
    box = Box(-c.w_max * np.ones(4), c.w_max * np.ones(4))
    user = OptimizationFreeController(c.A, c.B, c.K, box, c.Omega, N=N, on_violation="ignore")
    poly = OptimizationFreeController(c.A, c.B, c.K, c.W_polytope, c.Omega, N=N)
    np.testing.assert_allclose(user.offsets, poly.offsets, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(user.bounds, poly.bounds, rtol=1e-12, atol=1e-15)
    assert user.terminal_set.equals(poly.terminal_set)
    x0 = c.x0(0.1)
    np.testing.assert_allclose(user.solve_plan(x0).c, poly.solve_plan(x0).c, atol=1e-7)
    np.testing.assert_allclose(tightening_offsets(user.design.GK, c.A_K, box, N),
                               tightening_offsets(user.design.GK, c.A_K, c.W, N), atol=1e-15)


def test_projected_polytope_W_gives_the_zonotope_tightening(chain4):
    """W = {x : ∃z, x = G z, |z|∞ <= 1} as a ProjectedPolytope (LPs on the lifted rows)
    against the same set as a Zonotope (closed-form support)."""
    c, N = chain4, 5
    G = 0.004 * np.random.default_rng(4).normal(size=(4, 6))
    lifted = rs.Polytope.from_hrep(np.hstack([np.zeros((12, 4)), np.vstack([np.eye(6),
                                                                             -np.eye(6)])]),
                                   np.ones(12), Aeq=np.hstack([np.eye(4), -G]),
                                   beq=np.zeros(4))
    Wp = rs.ProjectedPolytope(lifted, range(4))
    proj = RobustMPC(c.A, c.B, c.K, Wp, c.Omega, N=N, solver="osqp-direct")
    zono = RobustMPC(c.A, c.B, c.K, rs.Zonotope(np.zeros(4), G), c.Omega, N=N,
                     solver="osqp-direct")
    np.testing.assert_allclose(proj.design.offsets, zono.design.offsets, atol=1e-8)
    assert proj.terminal_set.equals(zono.terminal_set)


def test_batch_disturbance_check_uses_membership_without_rows(chain4):
    c, E = chain4, _chain_ellipsoid()
    ofc = OptimizationFreeController(c.A, c.B, c.K, E, c.Omega, N=4, on_violation="ignore")
    w = np.zeros((2, 5, 4))
    w[1, 3] = 1.01 * E.maximizer(np.ones(4))          # just outside E
    with pytest.raises(DisturbanceOutOfBoundsError, match="trial 1, step 3"):
        ofc.simulate_batch(c.x0(0.1), w, 5)
    assert ofc.simulate_batch(c.x0(0.1), w, 5, check_disturbance=False).violations == 0
    zono = OptimizationFreeController(c.A, c.B, c.K, c.W, c.Omega, N=4, on_violation="ignore")
    ok = zono.simulate_batch(c.x0(0.1), np.full((1, 5, 4), c.w_max), 5)   # a corner of W
    assert ok.violations == 0


# ------------------------------------------------------------------------- max_rpi
def _contained(inner: rs.Polytope, outer: rs.Polytope, tol: float = 1e-7) -> bool:
    """inner ⊆ outer: every row of outer bounds inner (scipy LPs on inner's rows)."""
    Hi, hi = inner.hrep()[:2]
    Ho, ho = outer.hrep()[:2]
    return all(_lp_support(Hi, hi, Ho[j]) <= ho[j] + tol * max(1.0, abs(ho[j]))
               for j in range(Ho.shape[0]))


def test_max_rpi_with_ellipsoid_is_sandwiched_by_boxes(chain4):
    """Inner box ⊆ E ⊆ outer box  ⇒  O∞(outer) ⊆ O∞(E) ⊆ O∞(inner): a larger disturbance
    leaves fewer robustly admissible states.  And O∞(E) is RPI by the closed form."""
    c = chain4
    E = _chain_ellipsoid(size=0.03)     # at 0.05 the outer box already empties O∞
    AK = c.A_K
    X = rs.Polytope.from_hrep(np.vstack([np.eye(4), -np.eye(4), c.K, -c.K]),
                              np.r_[np.full(8, c.x_max), np.full(2 * c.m, c.u_max)])
    lo, up = E.bounding_box()
    r_in = 1.0 / np.max(np.linalg.norm(np.linalg.inv(E.L), axis=0)) / np.sqrt(4)
    O_E = rs.max_rpi(AK, X, W=E)
    O_out = rs.max_rpi(AK, X, W=rs.Polytope.box(lo, up))
    O_in = rs.max_rpi(AK, X, W=rs.Polytope.box(-r_in * np.ones(4), r_in * np.ones(4)))
    assert E.contains(np.full((16, 4), r_in) * np.array(
        [[(-1) ** (k >> b & 1) for b in range(4)] for k in range(16)])).all()  # inner ⊆ E
    assert not (O_out.is_empty or O_E.is_empty or O_in.is_empty)
    assert _contained(O_out, O_E) and _contained(O_E, O_in)
    assert not _contained(O_in, O_out)       # the sandwich is not trivial
    F, f = O_E.hrep()[:2]
    for j in range(F.shape[0]):
        assert _lp_support(F, f, AK.T @ F[j]) + E.support(F[j]) <= f[j] + 1e-7


def test_pre_set_and_template_use_only_the_support_function(chain4):
    c = chain4
    E = _chain_ellipsoid(size=0.05)
    S = rs.Polytope.box(-np.ones(4), np.ones(4))
    P = rs.pre_set(S, c.A_K, W=E)
    H, h = S.hrep()[:2]
    expected = rs.Polytope.from_hrep(H @ c.A_K, h - E.support(H))   # {x : A x ∈ S ⊖ E}
    assert P.equals(expected)
    T = rs.rpi_template(c.A_K, E)
    G, g = T.hrep()[:2]
    for j in range(G.shape[0]):                                      # A_K T ⊕ E ⊆ T
        assert _lp_support(G, g, c.A_K.T @ G[j]) + E.support(G[j]) <= g[j] + 1e-7
    box = Box(*E.bounding_box())
    assert rs.rpi_template(c.A_K, box).equals(rs.rpi_template(c.A_K, rs.Polytope.box(
        *E.bounding_box())))


def test_n_step_sets_and_determination_with_user_box_equal_the_polytope_box():
    """Double integrator: the user box and rs.Polytope.box give the same robust N-step
    sets (both methods) and the same max_rpi with the same a-priori determination flag
    (for a user W the flag is computed from the mRPI set of W's bounding box)."""
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    B = np.array([[0.5], [1.0]])
    K = np.array([[-0.4, -1.0]])
    X = rs.Polytope.box([-5.0, -2.0], [5.0, 2.0])
    U = rs.Polytope.box([-1.0], [1.0])
    T = rs.Polytope.box([-1.0, -0.5], [1.0, 0.5])
    user, poly = Box([-0.1, -0.1], [0.1, 0.1]), rs.Polytope.box([-0.1, -0.1], [0.1, 0.1])
    for method in ("recursive", "lifted"):
        Ku = rs.n_step_controllable_set(A, B, X, U, T, 3, W=user, method=method)
        Kp = rs.n_step_controllable_set(A, B, X, U, T, 3, W=poly, method=method)
        assert Ku.equals(Kp)
    Ou, iu = rs.max_rpi(A + B @ K, X, W=user, return_diagnostics=True)
    Op, ip = rs.max_rpi(A + B @ K, X, W=poly, return_diagnostics=True)
    assert Ou.equals(Op) and iu.finitely_determined == ip.finitely_determined is True
    assert iu.determination_index == ip.determination_index and iu.verified


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4), st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_linear_image_support_equals_the_zonotope_image(n, k, p, seed):
    """h_{M Z}(d) = h_Z(Mᵀ d): the wrapper against the closed form of the image zonotope
    (M c, M G), for random zonotopes, maps and directions."""
    rng = np.random.default_rng(seed)
    Z = rs.Zonotope(rng.normal(size=n), rng.normal(size=(n, p)))
    M = rng.normal(size=(k, n))
    D = rng.normal(size=(7, k))
    img, exact = LinearImage(Z, M), M @ Z
    np.testing.assert_allclose(img.support(D), exact.support(D), rtol=1e-10, atol=1e-10)
    lo, up = img.bounding_box()
    elo, eup = exact.bounding_box()
    np.testing.assert_allclose(lo, elo, atol=1e-10)
    np.testing.assert_allclose(up, eup, atol=1e-10)


# ------------------------------------------------------------------ closed loops
def _adversary(E: Ellipsoid, GK: np.ndarray, g: np.ndarray):
    """The boundary point of E pushing the state toward its least-margin row of Ω."""
    def gen(_k: int, x: np.ndarray) -> np.ndarray:
        r = int(np.argmin((g - GK @ x) / np.linalg.norm(GK, axis=1)))
        return E.maximizer(GK[r])
    return gen


def test_closed_loops_with_ellipsoidal_disturbances_stay_feasible(chain4):
    c, E, N = chain4, _chain_ellipsoid(), 8
    plant = LinearPlant(c.A, c.B)
    rng = np.random.default_rng(7)
    ofc = OptimizationFreeController(c.A, c.B, c.K, E, c.Omega, N=N, on_violation="ignore")
    mpc = RobustMPC(c.A, c.B, c.K, E, c.Omega, N=N, solver="osqp-direct")
    GK, g = ofc.design.GK, ofc.design.omega.g
    x0 = c.x0(0.2)
    for ctrl in (ofc, mpc):
        for w in (E.sample(STEPS, rng), E.sample(STEPS, rng, boundary=True),
                  _adversary(E, GK, g)):
            sim = simulate(ctrl, plant, x0, STEPS, w)
            assert sim.violations == 0 and sim.min_margin > -1e-7
            assert np.all(E.contains(sim.w))
    batch = ofc.simulate_batch(x0, np.stack([E.sample(STEPS, rng) for _ in range(10)]),
                               STEPS)
    assert batch.violations == 0 and batch.min_margin >= -1e-9


def test_tube_mpc_with_ellipsoid_and_a_template_tube(chain4):
    """TubeMPC with a user W needs a Polytope tube: rpi_template gives one from h_E only."""
    c, E = chain4, _chain_ellipsoid()
    Z = rs.rpi_template(c.A_K, E)
    tube = TubeMPC(c.A, c.B, c.K, E, c.Omega, N=8, Z=Z)
    plant = LinearPlant(c.A, c.B)
    rng = np.random.default_rng(11)
    for w in (E.sample(STEPS, rng, boundary=True),
              _adversary(E, tube.omega.closed_loop(c.K), tube.omega.g)):
        sim = simulate(tube, plant, c.x0(0.2), STEPS, w)
        assert sim.violations == 0 and sim.min_margin > -1e-7


# --------------------------------------------------- where more than h_W is needed
def test_representation_needs_are_refused_clearly(chain4):
    c, E = chain4, _chain_ellipsoid()
    with pytest.raises(InvalidInputError, match="on_violation='ignore'"):
        OptimizationFreeController(c.A, c.B, c.K, E, c.Omega, N=4)
    with pytest.raises(DimensionMismatchError, match="W must have dimension n = 4"):
        RobustMPC(c.A, c.B, c.K, _chain_ellipsoid(2), c.Omega, N=4)
    with pytest.raises(UnboundedSetError, match="max_rpi: W must be bounded"):
        rs.max_rpi(c.A_K, rs.Polytope.box(-np.ones(4), np.ones(4)),
                   W=_Unbounded4())
    with pytest.raises(EmptySetError, match="pre_set: W is empty"):
        rs.pre_set(rs.Polytope.box(-np.ones(4), np.ones(4)), c.A_K,
                   W=Box(np.ones(4), -np.ones(4)))
    with pytest.raises(InvalidInputError, match="Polytope tube Z"):
        TubeMPC(c.A, c.B, c.K, E, c.Omega, N=4)
    with pytest.raises(InvalidInputError, match="vertices or generators"):
        rs.mrpi(c.A_K, E, 1e-3)
    with pytest.raises(InvalidInputError, match="vertices or generators"):
        rs.reach_set(rs.Polytope.box(-np.ones(4), np.ones(4)), c.A_K, W=E)
    with pytest.raises(InvalidInputError, match="a support function does not give"):
        sample_uniform(E, 3, np.random.default_rng(0))
    with pytest.raises(InvalidInputError, match="a support function does not give"):
        UniformInW(E)
